//! Bounding volume hierarchy over world-space triangles, for picking the
//! surface under the cursor while sculpting.
//!
//! The tree does not own the mesh: every call takes the current `positions`
//! and `triangles`, so a sculpt stroke can move vertices and [`Bvh::refit`]
//! without copying geometry. Ray hits are bitwise identical to
//! [`raycast_brute_force`], which makes the brute force a trustworthy oracle.

use glam::{DVec3, Vec3, Vec3A};
use rayon::prelude::*;

mod near;

/// Largest number of triangles in a leaf. Sixteen: each halving of the leaves removed the
/// build's most expensive level (small nodes are mostly fixed cost; 10M vertices: 2.10-2.47 s
/// -> 1.71-1.98 s at 8 -> 16, 3 alternated pairs) and half the nodes (24 bytes a vertex at 4
/// -> 8, 6 more at 8 -> 16), and neither a pick (4-5 µs), the brush's region search nor the
/// refit (dominated by the triangles' own boxes) measured slower at 1M vertices.
const MAX_LEAF: usize = 16;
/// SAH bins along a node's longest axis.
const BINS: usize = 16;
/// Past this depth splits switch from SAH to object median, which halves the
/// triangle count and so bounds the depth (and the traversal stack) for any input.
const MAX_SAH_DEPTH: u32 = 40;
/// Nodes this large bin into interleaved bin sets.
const INTERLEAVE_MIN: usize = 256;
/// Interleaved bin sets.
const SETS: usize = 4;
/// Nodes this large choose their split from the bins of a sample of their triangles (every
/// [`sample_stride`]-th), and their partition finds each side's box: one pass over the
/// records where binning them all and partitioning took two.
const SAMPLE_MIN: usize = 4096;
/// Subtrees with more triangles than this are built on separate rayon tasks.
const PAR_BUILD: usize = 16 * 1024;
/// Subtrees with more nodes than this are refitted on separate rayon tasks.
const PAR_REFIT: usize = 8 * 1024;
/// The most a tree's summed [`Bvh::refit_region`] slack may grow, relative to the size of its
/// root box, before a full refit: looser boxes make picks visit more nodes.
pub const MAX_SLACK: f32 = 1e-4;
/// Traversal stack size; the depth bound above keeps trees well below it.
const STACK: usize = 128;
/// Multiple of the rounding-error bound by which a barycentric may be negative.
const BARY_TOLERANCE: f32 = 16.0 * f32::EPSILON;
/// Relative widening of ray/box intervals, so that box tests never reject a
/// hit the triangle test accepts.
const BOX_SLACK: f32 = 1e-3;

/// Acceleration structure for nearest-hit ray queries against a triangle mesh.
///
/// Nodes live in one flat depth-first `Vec`; leaves index a permutation of the
/// triangle indices, so the caller's triangle order is never changed.
#[derive(Debug, Clone, Default)]
pub struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
    /// How far any triangle may reach outside its leaf's box (and so every box's), per
    /// coordinate: what [`Bvh::refit_region`] left unrefitted. Ray tests grow every box by it.
    slack: f32,
    /// The vertices no triangle names, ascending (usually none): [`Bvh::vertices_near`]
    /// cannot find them through the boxes, so it tests each.
    loose: Vec<u32>,
}

/// The nearest surface point along a ray, with what a brush needs to act on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Index into the `triangles` slice, so callers can find the vertices.
    pub triangle: u32,
    /// Ray parameter `t` with `point = origin + t * direction`, in units of
    /// `|direction|` so that unnormalised picking rays need no rescaling.
    pub distance: f32,
    /// Weights `[w0, w1, w2]` of the triangle's corners at `point`, for
    /// interpolating vertex attributes.
    pub barycentric: [f32; 3],
    /// `origin + distance * direction`: where the brush lands.
    pub point: Vec3,
    /// Unit geometric normal facing the ray origin, so brushes push the side
    /// the user sees.
    pub normal: Vec3,
}

/// What an edit moved, for the tree's refit ([`Bvh::follow`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refit {
    /// Refit everything (a mirrored stroke, a set drawn more than once, a non-finite vertex).
    All,
    /// Every world vertex outside the preview moved by at most `drift` in each coordinate;
    /// those of the preview were inside `region` (min, max) at the stroke's start.
    Region {
        /// The preview's vertices' box at the stroke's start, in world space.
        region: (Vec3, Vec3),
        /// The largest per-coordinate motion of any other world vertex.
        drift: f32,
    },
}

impl Refit {
    /// Nothing moved.
    pub const NOTHING: Refit = Refit::Region {
        region: (Vec3::INFINITY, Vec3::NEG_INFINITY),
        drift: 0.0,
    };

    /// Both edits' refits as one (what moved in either).
    pub fn merge(self, other: Refit) -> Refit {
        match (self, other) {
            (
                Refit::Region {
                    region: a,
                    drift: x,
                },
                Refit::Region {
                    region: b,
                    drift: y,
                },
            ) => Refit::Region {
                region: (a.0.min(b.0), a.1.max(b.1)),
                drift: x.max(y),
            },
            _ => Refit::All,
        }
    }
}

/// A [`Refit::Region`] gathered while an edit runs (in pieces, then merged): the box of the
/// vertices the edit moved far, as they were, and the largest motion of the others.
#[derive(Debug, Clone, Copy)]
pub struct Motion {
    lo: Vec3,
    hi: Vec3,
    drift: f32,
    finite: bool,
}

impl Default for Motion {
    fn default() -> Self {
        Motion {
            lo: Vec3::INFINITY,
            hi: Vec3::NEG_INFINITY,
            drift: 0.0,
            finite: true,
        }
    }
}

impl Motion {
    /// A vertex that moved far, from `before`: its leaf is refitted.
    pub fn far(&mut self, before: Vec3) {
        self.finite &= before.is_finite();
        self.lo = self.lo.min(before);
        self.hi = self.hi.max(before);
    }

    /// A vertex that moved a little, from `before` to `after`: the slack covers it.
    pub fn near(&mut self, before: Vec3, after: Vec3) {
        self.finite &= before.is_finite() && after.is_finite();
        self.drift = self.drift.max((after - before).abs().max_element());
    }

    /// Both pieces' motion.
    pub fn merge(self, o: Motion) -> Motion {
        Motion {
            lo: self.lo.min(o.lo),
            hi: self.hi.max(o.hi),
            drift: self.drift.max(o.drift),
            finite: self.finite && o.finite,
        }
    }

    /// The refit it calls for (everything when a position was not finite).
    pub fn refit(self) -> Refit {
        if self.finite {
            Refit::Region {
                region: (self.lo, self.hi),
                drift: self.drift,
            }
        } else {
            Refit::All
        }
    }
}

/// One 32-byte tree node: two fit a cache line.
#[derive(Debug, Clone, Copy)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// Leaf: first position in `Bvh::order`. Interior: offset from this node
    /// to its right child (the left child follows directly), which keeps
    /// subtrees relocatable so parallel builds can concatenate them.
    index: u32,
    /// Triangles in a leaf; zero marks an interior node.
    count: u32,
}

const _: () = assert!(size_of::<Node>() == 32);

impl Node {
    fn new(bounds: Aabb, index: u32, count: u32) -> Self {
        Node {
            min: bounds.min.into(),
            max: bounds.max.into(),
            index,
            count,
        }
    }
}

/// Axis-aligned box; the empty box is inverted so unions need no special
/// case. SIMD lanes keep build-time binning fast.
#[derive(Debug, Clone, Copy)]
struct Aabb {
    min: Vec3A,
    max: Vec3A,
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        min: Vec3A::INFINITY,
        max: Vec3A::NEG_INFINITY,
    };

    fn union(self, other: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// Half the surface area: the SAH only compares costs.
    fn half_area(self) -> f32 {
        let e = self.max - self.min;
        e.x * e.y + e.y * e.z + e.z * e.x
    }

    fn is_empty(self) -> bool {
        self.min.x > self.max.x
    }
}

/// Corner positions of a usable triangle; `None` for bad indices or
/// non-finite positions, which are skipped everywhere rather than panicking.
fn corners(positions: &[Vec3], tri: [u32; 3]) -> Option<[Vec3; 3]> {
    let p = [
        *positions.get(tri[0] as usize)?,
        *positions.get(tri[1] as usize)?,
        *positions.get(tri[2] as usize)?,
    ];
    p.iter().all(|v| v.is_finite()).then_some(p)
}

/// The one box formula used by build, refit and the triangle test, so that
/// node boxes contain exactly the boxes the triangle test checks against.
fn triangle_box(p: &[Vec3; 3]) -> (Vec3, Vec3) {
    (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]))
}

fn triangle_bounds(positions: &[Vec3], triangles: &[[u32; 3]], index: u32) -> Aabb {
    triangles
        .get(index as usize)
        .and_then(|&t| corners(positions, t))
        .map_or(Aabb::EMPTY, |p| {
            let (min, max) = triangle_box(&p);
            Aabb {
                min: min.into(),
                max: max.into(),
            }
        })
}

/// Triangle count the tree can index with `u32`.
fn indexable(triangles: &[[u32; 3]]) -> usize {
    triangles.len().min(u32::MAX as usize)
}

/// Build-time triangle record: its box and original index, packed in 28
/// bytes because every split level streams the whole array.
#[derive(Debug, Clone, Copy)]
struct Prim {
    min: Vec3,
    max: Vec3,
    index: u32,
}

impl Prim {
    fn new(bounds: Aabb, index: u32) -> Self {
        Prim {
            min: bounds.min.into(),
            max: bounds.max.into(),
            index,
        }
    }

    fn bounds(&self) -> Aabb {
        Aabb {
            min: self.min.into(),
            max: self.max.into(),
        }
    }

    /// Box centre on one axis, halved first so huge coordinates cannot overflow.
    fn centre(&self, axis: usize) -> f32 {
        self.min[axis] * 0.5 + self.max[axis] * 0.5
    }
}

/// How a node's triangles map to SAH bins: by box centre along the node's
/// longest axis. Using the node box, known from the parent's bins, rather
/// than the centroid range saves a pass; for meshes of small triangles the
/// two ranges nearly coincide.
struct Binning {
    axis: usize,
    start: f32,
    scale: f32,
    used: usize,
}

/// Box and triangle count per bin.
type Bins = [(Aabb, u32); BINS];

impl Binning {
    /// `None` when the box has no usable extent (empty or non-finite boxes,
    /// or all triangles are points); such nodes are split by count.
    fn new(bounds: Aabb, count: usize) -> Option<Binning> {
        let extent = bounds.max - bounds.min;
        let axis = extent.max_position();
        let length = extent[axis];
        // Few bins for small nodes: they are the majority and fixed costs dominate.
        let used = (count / 2).clamp(2, BINS);
        (length > 0.0 && length.is_finite()).then(|| Binning {
            axis,
            start: bounds.min[axis],
            scale: used as f32 / length,
            used,
        })
    }

    /// Bins `prims`, recording each one's bin in `keys` for the partition: first every
    /// key, then the bins from the keys. Two passes, not one, so that no triangle's box waits
    /// on its key's conversion: one pass was 3.8–4.3 ns a triangle on Zen 3, two are 2.6–3.0.
    fn fill(&self, prims: &[Prim], keys: &mut [u8]) -> Bins {
        let keys = &mut keys[..prims.len()];
        match self.axis {
            0 => self.keys_along::<0>(prims, keys),
            1 => self.keys_along::<1>(prims, keys),
            _ => self.keys_along::<2>(prims, keys),
        }
        let mut bins = [(Aabb::EMPTY, 0u32); BINS];
        if prims.len() < INTERLEAVE_MIN {
            for (p, &key) in prims.iter().zip(keys.iter()) {
                add_to_bin(&mut bins, p, key);
            }
            return bins;
        }
        // Neighbouring triangles mostly share a bin, so a single set of bins
        // serialises on store-to-load forwarding; interleaved sets do not.
        let mut sets = [[(Aabb::EMPTY, 0u32); BINS]; SETS];
        let (groups, tail) = prims.as_chunks::<SETS>();
        let (key_groups, key_tail) = keys.as_chunks::<SETS>();
        for (group, keys) in groups.iter().zip(key_groups) {
            for ((set, p), &key) in sets.iter_mut().zip(group).zip(keys) {
                add_to_bin(set, p, key);
            }
        }
        for (p, &key) in tail.iter().zip(key_tail) {
            add_to_bin(&mut sets[0], p, key);
        }
        for set in &sets {
            merge_bins(&mut bins, set);
        }
        bins
    }

    /// Each triangle's [`Binning::key_along`].
    fn keys_along<const AXIS: usize>(&self, prims: &[Prim], keys: &mut [u8]) {
        for (p, key) in prims.iter().zip(keys.iter_mut()) {
            *key = self.key_along::<AXIS>(p);
        }
    }

    /// A triangle's bin by its box centre on `AXIS` (known at compile time: no dispatch per
    /// triangle), clamped in f32 so the conversion is in range (NaN goes to bin 0).
    fn key_along<const AXIS: usize>(&self, p: &Prim) -> u8 {
        let x = (p.centre(AXIS) - self.start) * self.scale;
        x.max(0.0).min((self.used - 1) as f32) as u8
    }

    /// The bins of every `stride`-th triangle of `prims`.
    fn fill_sample(&self, prims: &[Prim], stride: usize) -> Bins {
        let mut bins = [(Aabb::EMPTY, 0u32); BINS];
        for p in prims.iter().step_by(stride) {
            let key = match self.axis {
                0 => self.key_along::<0>(p),
                1 => self.key_along::<1>(p),
                _ => self.key_along::<2>(p),
            };
            add_to_bin(&mut bins, p, key);
        }
        bins
    }

    /// Partitions `prims` into the bins below `k` and the rest, in parts of `part` records
    /// on the rayon threads: the left count and each side's box.
    fn partition_at(&self, prims: &mut [Prim], k: u8, part: usize) -> (usize, Aabb, Aabb) {
        match self.axis {
            0 => partition_by(prims, &|p: &Prim| self.key_along::<0>(p) < k, part),
            1 => partition_by(prims, &|p: &Prim| self.key_along::<1>(p) < k, part),
            _ => partition_by(prims, &|p: &Prim| self.key_along::<2>(p) < k, part),
        }
    }

    fn fill_par(&self, prims: &[Prim], keys: &mut [u8]) -> Bins {
        prims
            .par_chunks(PAR_BUILD)
            .zip(keys.par_chunks_mut(PAR_BUILD))
            .map(|(p, k)| self.fill(p, k))
            .reduce(
                || [(Aabb::EMPTY, 0); BINS],
                |mut a, b| {
                    merge_bins(&mut a, &b);
                    a
                },
            )
    }
}

/// Counts `p` in bin `key`, growing the bin's box by its box.
fn add_to_bin(bins: &mut Bins, p: &Prim, key: u8) {
    // the mask cannot change a key (each is below `used`), only drop a bounds check
    let bin = &mut bins[key as usize & (BINS - 1)];
    *bin = (bin.0.union(p.bounds()), bin.1 + 1);
}

/// Adds `from`'s counts and boxes into `into`'s, bin by bin.
fn merge_bins(into: &mut Bins, from: &Bins) {
    for (x, y) in into.iter_mut().zip(from) {
        *x = (x.0.union(y.0), x.1 + y.1);
    }
}

/// Bin index where the cheapest SAH split starts the right side, if any
/// split leaves both sides non-empty at finite cost.
fn best_split(bins: &[(Aabb, u32)]) -> Option<usize> {
    // right_cost[i]: SAH cost of bins i.. as one child.
    let mut right_cost = [f32::INFINITY; BINS];
    let (mut acc, mut n) = (Aabb::EMPTY, 0u32);
    for i in (1..bins.len()).rev() {
        acc = acc.union(bins[i].0);
        n += bins[i].1;
        if n > 0 {
            right_cost[i] = acc.half_area() * n as f32;
        }
    }
    let (mut acc, mut n) = (Aabb::EMPTY, 0u32);
    let mut best = (f32::INFINITY, 0);
    for i in 1..bins.len() {
        acc = acc.union(bins[i - 1].0);
        n += bins[i - 1].1;
        let cost = acc.half_area() * n as f32 + right_cost[i];
        if n > 0 && cost < best.0 {
            best = (cost, i);
        }
    }
    (best.1 > 0).then_some(best.1)
}

/// Unstable in-place partition of `prims` by `keys[i] < k`; returns the
/// left count. Each index is examined once, so `keys` need not move along.
fn partition(prims: &mut [Prim], keys: &[u8], k: u8) -> usize {
    let (mut i, mut j) = (0, prims.len());
    // Invariant: prims[..i] go left, prims[j..] go right.
    while i < j {
        if keys[i] < k {
            i += 1;
            continue;
        }
        loop {
            j -= 1;
            if j == i {
                return i;
            }
            if keys[j] < k {
                break;
            }
        }
        prims.swap(i, j);
        i += 1;
    }
    i
}

/// A sampled node of `len` triangles bins every `sample_stride(len)`-th: at least 1 in 8,
/// and about 16K in all for the largest nodes (the root's 20M records at 10M vertices are
/// sampled on every 1220th). The sample follows the records' order, which the parallel
/// partition's parts change, so the tree's shape depends on the number of threads; what a
/// pick or a region search finds does not.
fn sample_stride(len: usize) -> usize {
    (len >> 14).max(8)
}

/// Unstable in-place partition of `prims` by `left`, each record examined once: the left
/// count and the boxes of either side. Large slices are split in parts of at least `part`
/// records on the rayon threads: each half partitioned on its own, then the right part of
/// the first half and the left part of the second, which lie side by side, trade places by
/// swapping the shorter one's worth of records in parallel. Each halving adds up to a
/// quarter of the records' worth of swaps, so the parts are as few as the idle threads (see
/// [`split_node`]). Which records go left does not depend on the parts; their order within a
/// side does.
fn partition_by<F>(prims: &mut [Prim], left: &F, part: usize) -> (usize, Aabb, Aabb)
where
    F: Fn(&Prim) -> bool + Sync,
{
    if prims.len() < 2 * part.max(1) {
        return partition_serial(prims, left);
    }
    let mid = prims.len() / 2;
    let (a, b) = prims.split_at_mut(mid);
    let ((left_a, la, ra), (left_b, lb, rb)) = rayon::join(
        || partition_by(a, left, part),
        || partition_by(b, left, part),
    );
    // prims[left_a..mid] go right, prims[mid..mid + left_b] go left
    let swapped = (mid - left_a).min(left_b);
    let region = &mut prims[left_a..mid + left_b];
    let len = region.len();
    let (head, rest) = region.split_at_mut(swapped);
    let tail = &mut rest[len - 2 * swapped..];
    head.par_chunks_mut(PAR_BUILD)
        .zip(tail.par_chunks_mut(PAR_BUILD))
        .for_each(|(h, t)| h.swap_with_slice(t));
    (left_a + left_b, la.union(lb), ra.union(rb))
}

/// [`partition_by`] on one thread. [`partition`]'s loop, tallying each side's box as it goes
/// (which the keyed partition does not need: its sides' boxes come from the bins).
fn partition_serial(prims: &mut [Prim], left: &impl Fn(&Prim) -> bool) -> (usize, Aabb, Aabb) {
    let (mut i, mut j) = (0, prims.len());
    let (mut l, mut r) = (Aabb::EMPTY, Aabb::EMPTY);
    // Invariant: prims[..i] go left and are in `l`, prims[j..] go right and are in `r`.
    while i < j {
        if left(&prims[i]) {
            l = l.union(prims[i].bounds());
            i += 1;
            continue;
        }
        r = r.union(prims[i].bounds());
        loop {
            j -= 1;
            if j == i {
                return (i, l, r);
            }
            if left(&prims[j]) {
                break;
            }
            r = r.union(prims[j].bounds());
        }
        l = l.union(prims[j].bounds());
        prims.swap(i, j);
        i += 1;
    }
    (i, l, r)
}

/// A node's triangles split in two: left count and each side's box.
struct Split {
    mid: usize,
    left: Aabb,
    right: Aabb,
}

/// Chooses a split: binned SAH where it is meaningful, count median otherwise. Large nodes
/// bin a sample ([`SAMPLE_MIN`]); where the sample cannot be split, all their triangles are
/// binned.
fn split_node(prims: &mut [Prim], keys: &mut [u8], bounds: Aabb, depth: u32) -> Split {
    let binning = Binning::new(bounds, prims.len()).filter(|_| depth < MAX_SAH_DEPTH);
    if let Some(binning) = binning {
        let used = binning.used;
        if prims.len() >= SAMPLE_MIN {
            let sample = binning.fill_sample(prims, sample_stride(prims.len()));
            // both sides hold sampled triangles, so neither is empty
            if let Some(k) = best_split(&sample[..used]) {
                // the threads the build's split into subtrees leaves idle at this depth
                let ways = rayon::current_num_threads().checked_shr(depth).unwrap_or(0);
                let part = match ways {
                    ways if ways >= 2 => (prims.len() / ways).max(PAR_BUILD),
                    _ => prims.len(),
                };
                let (mid, left, right) = binning.partition_at(prims, k as u8, part);
                return Split { mid, left, right };
            }
        }
        let keys = &mut keys[..prims.len()];
        let bins = if prims.len() > PAR_BUILD {
            binning.fill_par(prims, keys)
        } else {
            binning.fill(prims, keys)
        };
        let bins = &bins[..used];
        if let Some(k) = best_split(bins) {
            let side = |b: &[(Aabb, u32)]| b.iter().fold(Aabb::EMPTY, |a, c| a.union(c.0));
            return Split {
                mid: partition(prims, keys, k as u8),
                left: side(&bins[..k]),
                right: side(&bins[k..]),
            };
        }
    }
    median_split(prims, bounds)
}

/// Halves the triangles, ordered by centre where the box has an extent.
/// Bounds the depth whatever the input, since SAH may split very unevenly.
fn median_split(prims: &mut [Prim], bounds: Aabb) -> Split {
    let mid = prims.len() / 2;
    let extent = bounds.max - bounds.min;
    let axis = extent.max_position();
    if extent[axis] > 0.0 {
        prims.select_nth_unstable_by(mid, |a, b| a.centre(axis).total_cmp(&b.centre(axis)));
    }
    let (l, r) = prims.split_at(mid);
    let side = |half: &[Prim]| half.iter().fold(Aabb::EMPTY, |b, p| b.union(p.bounds()));
    Split {
        mid,
        left: side(l),
        right: side(r),
    }
}

/// A subtree's share of the build: its triangles, matching scratch keys, their part of the
/// final order (written as the leaves are made), and where that part starts.
struct Task<'a> {
    prims: &'a mut [Prim],
    keys: &'a mut [u8],
    order: &'a mut [u32],
    first: u32,
    bounds: Aabb,
    depth: u32,
}

impl<'a> Task<'a> {
    /// Splits into the two child tasks.
    fn split(self) -> (Task<'a>, Task<'a>) {
        let s = split_node(self.prims, self.keys, self.bounds, self.depth);
        let (lp, rp) = self.prims.split_at_mut(s.mid);
        let (lk, rk) = self.keys.split_at_mut(s.mid);
        let (lo, ro) = self.order.split_at_mut(s.mid);
        let depth = self.depth + 1;
        (
            Task {
                prims: lp,
                keys: lk,
                order: lo,
                first: self.first,
                bounds: s.left,
                depth,
            },
            Task {
                prims: rp,
                keys: rk,
                order: ro,
                first: self.first + s.mid as u32,
                bounds: s.right,
                depth,
            },
        )
    }

    fn build_seq(self, out: &mut Vec<Node>) {
        if self.prims.len() <= MAX_LEAF {
            for (o, p) in self.order.iter_mut().zip(self.prims.iter()) {
                *o = p.index;
            }
            out.push(Node::new(self.bounds, self.first, self.prims.len() as u32));
            return;
        }
        let me = out.len();
        out.push(Node::new(self.bounds, 0, 0));
        let (left, right) = self.split();
        left.build_seq(out);
        out[me].index = (out.len() - me) as u32;
        right.build_seq(out);
    }

    /// Builds large subtrees in parallel; each returns its nodes as chunks
    /// in depth-first order, which concatenate into the final array
    /// unchanged because child links are relative.
    fn build_par(self) -> Vec<Vec<Node>> {
        if self.prims.len() <= PAR_BUILD {
            let mut out = Vec::with_capacity(self.prims.len());
            self.build_seq(&mut out);
            return vec![out];
        }
        let bounds = self.bounds;
        let (left, right) = self.split();
        let (left, right) = rayon::join(|| left.build_par(), || right.build_par());
        let left_len: usize = left.iter().map(Vec::len).sum();
        let mut chunks = Vec::with_capacity(1 + left.len() + right.len());
        chunks.push(vec![Node::new(bounds, 1 + left_len as u32, 0)]);
        chunks.extend(left);
        chunks.extend(right);
        chunks
    }
}

/// Builds a whole tree over `prims`, writing their order into `order`, which starts at
/// `first` in the whole order array.
fn build_tree(prims: &mut [Prim], order: &mut [u32], first: u32) -> Vec<Vec<Node>> {
    let bounds = prims
        .par_chunks(PAR_BUILD)
        .map(|c| c.iter().fold(Aabb::EMPTY, |b, p| b.union(p.bounds())))
        .reduce(|| Aabb::EMPTY, Aabb::union);
    let mut keys = Vec::new();
    crate::memory::prefault(&mut keys, prims.len());
    keys.resize(prims.len(), 0u8);
    let task = Task {
        prims,
        keys: &mut keys,
        order,
        first,
        bounds,
        depth: 0,
    };
    task.build_par()
}

/// [`refit_nodes`] restricted to the subtrees whose boxes, grown by `slack`, meet `region`;
/// returns the subtree's box either way.
fn refit_region_nodes(
    nodes: &mut [Node],
    order: &[u32],
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    region: Aabb,
    slack: f32,
) -> Aabb {
    let Some((head, rest)) = nodes.split_first_mut() else {
        return Aabb::EMPTY;
    };
    let old = Aabb {
        min: head.min.into(),
        max: head.max.into(),
    };
    let reaches =
        old.min.cmple(region.max + slack).all() && old.max.cmpge(region.min - slack).all();
    // an empty box (a subtree of unusable triangles) may hold any of them now
    if !reaches && !old.is_empty() {
        return old;
    }
    if head.count > 0 {
        return refit_nodes(std::slice::from_mut(head), order, positions, triangles);
    }
    let split = (head.index as usize).saturating_sub(1).min(rest.len());
    let parallel = rest.len() > PAR_REFIT;
    let (l, r) = rest.split_at_mut(split);
    let side =
        |nodes: &mut [Node]| refit_region_nodes(nodes, order, positions, triangles, region, slack);
    let (a, b) = if parallel {
        rayon::join(|| side(l), || side(r))
    } else {
        (side(l), side(r))
    };
    let bounds = a.union(b);
    head.min = bounds.min.into();
    head.max = bounds.max.into();
    bounds
}

/// Recomputes boxes of the subtree rooted at `nodes[0]`, which spans the
/// whole slice; splitting the slice lets rayon refit siblings safely.
fn refit_nodes(
    nodes: &mut [Node],
    order: &[u32],
    positions: &[Vec3],
    triangles: &[[u32; 3]],
) -> Aabb {
    let Some((head, rest)) = nodes.split_first_mut() else {
        return Aabb::EMPTY;
    };
    let bounds = if head.count > 0 {
        let range = head.index as usize..(head.index + head.count) as usize;
        order
            .get(range)
            .unwrap_or_default()
            .iter()
            .fold(Aabb::EMPTY, |b, &i| {
                b.union(triangle_bounds(positions, triangles, i))
            })
    } else {
        let split = (head.index as usize).saturating_sub(1).min(rest.len());
        let parallel = rest.len() > PAR_REFIT;
        let (l, r) = rest.split_at_mut(split);
        let (a, b) = if parallel {
            rayon::join(
                || refit_nodes(l, order, positions, triangles),
                || refit_nodes(r, order, positions, triangles),
            )
        } else {
            (
                refit_nodes(l, order, positions, triangles),
                refit_nodes(r, order, positions, triangles),
            )
        };
        a.union(b)
    };
    head.min = bounds.min.into();
    head.max = bounds.max.into();
    bounds
}

/// Ray with per-ray constants for the slab test.
struct Ray {
    origin: Vec3,
    dir: Vec3,
    inv: Vec3,
    /// Per axis, whether the ray runs towards -inf, so the near plane is `max`.
    neg: [bool; 3],
}

impl Ray {
    /// `None` for inputs that cannot hit anything (or would only produce NaN).
    fn new(origin: Vec3, dir: Vec3, max_distance: f32) -> Option<Ray> {
        if !origin.is_finite()
            || !dir.is_finite()
            || dir == Vec3::ZERO
            || max_distance.is_nan()
            || max_distance < 0.0
        {
            return None;
        }
        let inv = dir.recip();
        Some(Ray {
            origin,
            dir,
            inv,
            neg: [
                inv.x.is_sign_negative(),
                inv.y.is_sign_negative(),
                inv.z.is_sign_negative(),
            ],
        })
    }

    /// Widened parameter interval inside the box. Every step is monotone in
    /// the box planes, so a box containing another yields a containing
    /// interval; that is what keeps BVH culling consistent with brute force.
    fn interval(&self, min: Vec3, max: Vec3) -> (f32, f32) {
        let pick = |neg: bool, lo: f32, hi: f32| if neg { (hi, lo) } else { (lo, hi) };
        let (nx, fx) = pick(self.neg[0], min.x, max.x);
        let (ny, fy) = pick(self.neg[1], min.y, max.y);
        let (nz, fz) = pick(self.neg[2], min.z, max.z);
        let near = (Vec3::new(nx, ny, nz) - self.origin) * self.inv;
        let far = (Vec3::new(fx, fy, fz) - self.origin) * self.inv;
        // NaN comes only from 0 * inf: a ray parallel to an axis that starts
        // on a box plane, which must not constrain the interval. f32::max/min
        // return the non-NaN operand, so such axes are simply ignored.
        let t_near = f32::NEG_INFINITY.max(near.x).max(near.y).max(near.z);
        let t_far = f32::INFINITY.min(far.x).min(far.y).min(far.z);
        (widen_down(t_near), widen_up(t_far))
    }

    /// Entry parameter if the box overlaps `[0, limit]` along the ray.
    fn enter(&self, node: &Node, limit: f32, slack: f32) -> Option<f32> {
        let (near, far) = self.interval(node.min - slack, node.max + slack);
        (near <= far && near <= limit && far >= 0.0).then_some(near)
    }
}

fn widen_down(t: f32) -> f32 {
    if t > 0.0 {
        t * (1.0 - BOX_SLACK)
    } else {
        t * (1.0 + BOX_SLACK)
    }
}

fn widen_up(t: f32) -> f32 {
    if t > 0.0 {
        t * (1.0 + BOX_SLACK)
    } else {
        t * (1.0 - BOX_SLACK)
    }
}

/// Component-wise bound on `|a x b|` from absolute values, for error bounds.
fn abs_cross(a: Vec3, b: Vec3) -> Vec3 {
    Vec3::new(
        a.y * b.z + a.z * b.y,
        a.z * b.x + a.x * b.z,
        a.x * b.y + a.y * b.x,
    )
}

struct TriangleHit {
    t: f32,
    barycentric: [f32; 3],
    normal: Vec3,
}

/// Double-sided Möller–Trumbore with `0 <= t <= limit`.
///
/// Barycentrics may be negative by a bound on their rounding error, so rays
/// through a shared edge or vertex hit at least one of its triangles. The
/// hit must also lie in the triangle's own box interval; node boxes contain
/// that box, so the BVH never culls a hit this function accepts.
fn intersect(ray: &Ray, p: &[Vec3; 3], limit: f32) -> Option<TriangleHit> {
    let e1 = p[1] - p[0];
    let e2 = p[2] - p[0];
    let pvec = ray.dir.cross(e2);
    let det = e1.dot(pvec);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let sign = if det < 0.0 { -1.0 } else { 1.0 };
    let det = det * sign;
    let tvec = ray.origin - p[0];
    let qvec = tvec.cross(e1);
    let u = tvec.dot(pvec) * sign;
    let v = ray.dir.dot(qvec) * sign;
    let w = det - u - v;
    if !(u >= 0.0 && v >= 0.0 && w >= 0.0) {
        // Rare path: compute rounding-error bounds only for near misses.
        let (ad, at, a1, a2) = (ray.dir.abs(), tvec.abs(), e1.abs(), e2.abs());
        let pb = abs_cross(ad, a2);
        let mag_u = at.dot(pb);
        let mag_v = ad.dot(abs_cross(at, a1));
        let mag_w = a1.dot(pb) + mag_u + mag_v;
        let ok = |x: f32, mag: f32| x >= -BARY_TOLERANCE * mag;
        if !(mag_w.is_finite() && ok(u, mag_u) && ok(v, mag_v) && ok(w, mag_w)) {
            return None;
        }
    }
    let t = e2.dot(qvec) * sign / det;
    if !(t >= 0.0 && t <= limit && t.is_finite()) {
        return None;
    }
    let (min, max) = triangle_box(p);
    let (near, far) = ray.interval(min, max);
    if !(near <= t && t <= far) {
        return None;
    }
    // Area test in f64, where products of f32 coordinates are exact enough
    // that collinear corners give exactly zero and nothing under/overflows.
    let [q0, q1, q2] = p.map(|v| v.as_dvec3());
    let n: DVec3 = (q1 - q0).cross(q2 - q0);
    if n == DVec3::ZERO {
        return None;
    }
    let normal = n.normalize().as_vec3();
    let normal = if normal.dot(ray.dir) > 0.0 {
        -normal
    } else {
        normal
    };
    let clamped = [w.max(0.0), u.max(0.0), v.max(0.0)];
    let sum = clamped[0] + clamped[1] + clamped[2];
    let barycentric = if sum > 0.0 {
        clamped.map(|x| x / sum)
    } else {
        [1.0 / 3.0; 3]
    };
    Some(TriangleHit {
        t,
        barycentric,
        normal,
    })
}

/// Running nearest hit. Ties in `t` go to the lower triangle index so the
/// result does not depend on visiting order.
struct Nearest {
    limit: f32,
    triangle: u32,
    hit: Option<TriangleHit>,
}

impl Nearest {
    fn new(max_distance: f32) -> Self {
        Nearest {
            limit: max_distance,
            triangle: u32::MAX,
            hit: None,
        }
    }

    fn test(&mut self, ray: &Ray, positions: &[Vec3], triangles: &[[u32; 3]], index: u32) {
        let Some(p) = triangles
            .get(index as usize)
            .and_then(|&t| corners(positions, t))
        else {
            return;
        };
        if let Some(h) = intersect(ray, &p, self.limit) {
            // `intersect` guarantees h.t <= limit.
            if h.t < self.limit || index < self.triangle {
                self.limit = h.t;
                self.triangle = index;
                self.hit = Some(h);
            }
        }
    }

    fn finish(self, ray: &Ray) -> Option<Hit> {
        let h = self.hit?;
        Some(Hit {
            triangle: self.triangle,
            distance: h.t,
            barycentric: h.barycentric,
            point: ray.origin + ray.dir * h.t,
            normal: h.normal,
        })
    }
}

impl Bvh {
    /// Builds with binned SAH, splitting large subtrees across rayon tasks so
    /// rebuilding a million-triangle mesh after a topology edit stays
    /// interactive. Unusable triangles get an empty box (and their own
    /// subtree) until a refit finds them valid.
    pub fn build(positions: &[Vec3], triangles: &[[u32; 3]]) -> Bvh {
        let count = indexable(triangles);
        let mut prims: Vec<Prim> = Vec::new();
        crate::memory::prefault(&mut prims, count);
        prims.par_extend(
            (0..count as u32)
                .into_par_iter()
                .map(|index| Prim::new(triangle_bounds(positions, triangles, index), index)),
        );
        // Empty boxes have no usable centre; keeping them out of the SAH
        // stops them from distorting the valid part of the tree.
        let valid = if prims.par_iter().all(|p| !p.bounds().is_empty()) {
            prims.len()
        } else {
            partition_serial(&mut prims, &|p: &Prim| !p.bounds().is_empty()).0
        };
        // The large arrays' pages are made resident before they are written (`prefault`: at
        // 10M vertices, 190 ms less of faulting in the records, the order and the nodes).
        // The order is written as the leaves are made, not read back from the records after.
        let mut order = Vec::new();
        crate::memory::prefault(&mut order, prims.len());
        order.resize(prims.len(), 0);
        let (good, bad) = prims.split_at_mut(valid);
        let (good_order, bad_order) = order.split_at_mut(valid);
        // which vertices no triangle names depends on the triangles alone: found while the
        // tree is built
        let tree = || {
            if bad.is_empty() {
                build_tree(good, good_order, 0)
            } else if good.is_empty() {
                build_tree(bad, bad_order, 0)
            } else {
                let (left, right) = rayon::join(
                    || build_tree(good, good_order, 0),
                    || build_tree(bad, bad_order, valid as u32),
                );
                let left_len: usize = left.iter().map(Vec::len).sum();
                let root_box = left
                    .first()
                    .and_then(|c| c.first())
                    .map_or(Aabb::EMPTY, |n| Aabb {
                        min: n.min.into(),
                        max: n.max.into(),
                    });
                let root = vec![Node::new(root_box, 1 + left_len as u32, 0)];
                std::iter::once(root).chain(left).chain(right).collect()
            }
        };
        let (chunks, loose) =
            rayon::join(tree, || near::loose_vertices(positions.len(), triangles));
        // the build records (28 bytes a triangle) let go before the nodes are joined: the
        // peak is the chunks and their concatenation, not those plus the records
        drop(prims);
        let mut nodes = Vec::new();
        crate::memory::prefault(&mut nodes, chunks.iter().map(Vec::len).sum());
        for c in &chunks {
            nodes.extend_from_slice(c);
        }
        drop(chunks);
        // the subtrees' node arrays were mid-sized heap blocks: give their pages back
        crate::memory::release_free_pages();
        Bvh {
            nodes,
            order,
            slack: 0.0,
            loose,
        }
    }

    /// Updates boxes for moved vertices in parallel, keeping the topology:
    /// far cheaper than a rebuild during a stroke, at the cost of looser
    /// boxes as the shape drifts from the one the tree was built for.
    /// `triangles` must be the slice the tree was built with.
    pub fn refit(&mut self, positions: &[Vec3], triangles: &[[u32; 3]]) {
        refit_nodes(&mut self.nodes, &self.order, positions, triangles);
        self.slack = 0.0;
    }

    /// Follows an edit: [`Refit::All`] refits everything, [`Refit::Region`] what it names.
    pub fn follow(&mut self, positions: &[Vec3], triangles: &[[u32; 3]], refit: Refit) {
        match refit {
            Refit::All => self.refit(positions, triangles),
            Refit::Region { region, drift } => {
                self.refit_region(positions, triangles, region, drift)
            }
        }
    }

    /// A refit of only the part of the tree a local edit moved: every leaf whose box meets
    /// `region` (and the nodes above it) gets exact boxes; every other box is left as it was
    /// and ray tests grow all boxes by the `drift` of what it did not refit, summed over such
    /// refits (past [`MAX_SLACK`] of the tree's size a full refit runs instead).
    ///
    /// The caller's promise: since the last refit, every vertex that moved by more than
    /// `drift` in some coordinate was, before it moved, inside `region`, and no other moved
    /// further than `drift`. Then a triangle that moved further has a vertex in `region`, so
    /// its leaf box (which held that vertex, up to the earlier slack) meets it and is refitted,
    /// and every other triangle lies within the summed slack of its old box: the tree stays
    /// conservative and hits stay identical to [`raycast_brute_force`]. A stroke's far field
    /// moves every vertex of a large mesh by a few units in the last place; this refits the
    /// brush's neighbourhood instead of the whole tree (10M vertices: a full refit reads
    /// 20M triangles' corners, ~200 ms).
    pub fn refit_region(
        &mut self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        region: (Vec3, Vec3),
        drift: f32,
    ) {
        let (lo, hi) = self.bounds();
        let size = (hi - lo).max_element();
        let magnitude = lo.abs().max(hi.abs()).max_element();
        // the drift as measured, widened for the rounding of the box arithmetic
        let drift = drift * (1.0 + 1e-3) + 4.0 * f32::EPSILON * magnitude;
        let slack = self.slack + drift;
        // an inverted box (nothing listed) reaches no node; any other non-finite corner is
        // no promise at all
        let empty = region.0.cmpgt(region.1).any() && !region.0.is_nan() && !region.1.is_nan();
        let finite = region.0.is_finite() && region.1.is_finite();
        // (a NaN drift or size fails the first test too)
        let within = slack <= MAX_SLACK * size;
        if !within || !(finite || empty) {
            self.refit(positions, triangles);
            return;
        }
        let region = Aabb {
            min: region.0.into(),
            max: region.1.into(),
        };
        let grown = self.slack;
        refit_region_nodes(
            &mut self.nodes,
            &self.order,
            positions,
            triangles,
            region,
            grown,
        );
        self.slack = slack;
    }

    /// Nearest hit with `0 <= distance <= max_distance`, identical to
    /// [`raycast_brute_force`] but visiting only boxes along the ray.
    pub fn raycast(
        &self,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
        origin: Vec3,
        direction: Vec3,
        max_distance: f32,
    ) -> Option<Hit> {
        let ray = Ray::new(origin, direction, max_distance)?;
        let mut nearest = Nearest::new(max_distance);
        let root = self.nodes.first()?;
        ray.enter(root, nearest.limit, self.slack)?;
        // Far children waiting to be visited, with their entry parameter so
        // they can be dropped once a closer hit is known.
        let mut stack = [(0u32, 0.0f32); STACK];
        let mut len = 0;
        let mut current = 0usize;
        loop {
            let node = &self.nodes[current];
            if node.count > 0 {
                let range = node.index as usize..(node.index + node.count) as usize;
                for &index in self.order.get(range).unwrap_or_default() {
                    nearest.test(&ray, positions, triangles, index);
                }
            } else {
                let (l, r) = (current + 1, current + node.index as usize);
                let hit_l = ray.enter(&self.nodes[l], nearest.limit, self.slack);
                let hit_r = ray.enter(&self.nodes[r], nearest.limit, self.slack);
                match (hit_l, hit_r) {
                    (Some(tl), Some(tr)) => {
                        let (near, far, t_far) = if tl <= tr { (l, r, tr) } else { (r, l, tl) };
                        stack[len] = (far as u32, t_far);
                        len += 1;
                        current = near;
                        continue;
                    }
                    (Some(_), None) => {
                        current = l;
                        continue;
                    }
                    (None, Some(_)) => {
                        current = r;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            loop {
                if len == 0 {
                    return nearest.finish(&ray);
                }
                len -= 1;
                let (index, t_near) = stack[len];
                if t_near <= nearest.limit {
                    current = index as usize;
                    break;
                }
            }
        }
    }

    /// Triangle count at build time, so callers can tell a stale tree.
    pub fn num_triangles(&self) -> usize {
        self.order.len()
    }

    /// Root box `(min, max)` for framing the camera; `(Vec3::ZERO, Vec3::ZERO)`
    /// when no triangle is usable, as there is nothing to frame.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        match self.nodes.first() {
            Some(n) if n.min.x <= n.max.x => (n.min, n.max),
            _ => (Vec3::ZERO, Vec3::ZERO),
        }
    }
}

/// Tests every triangle: the reference the BVH must reproduce exactly, and a
/// fallback for meshes too small to be worth a tree.
pub fn raycast_brute_force(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    origin: Vec3,
    direction: Vec3,
    max_distance: f32,
) -> Option<Hit> {
    let ray = Ray::new(origin, direction, max_distance)?;
    let mut nearest = Nearest::new(max_distance);
    for index in 0..indexable(triangles) as u32 {
        nearest.test(&ray, positions, triangles, index);
    }
    nearest.finish(&ray)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::collections::HashMap;

    type Mesh = (Vec<Vec3>, Vec<[u32; 3]>);

    /// xorshift64*: deterministic rays without extra dependencies.
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }
        fn unit(&mut self) -> f32 {
            (self.next() >> 40) as f32 / (1u64 << 24) as f32
        }
        fn range(&mut self, lo: f32, hi: f32) -> f32 {
            lo + (hi - lo) * self.unit()
        }
        fn vec(&mut self, r: f32) -> Vec3 {
            Vec3::new(self.range(-r, r), self.range(-r, r), self.range(-r, r))
        }
        fn dir(&mut self) -> Vec3 {
            loop {
                let v = self.vec(1.0);
                if v.length_squared() > 1e-3 && v.length_squared() <= 1.0 {
                    return v.normalize();
                }
            }
        }
    }

    fn icosphere(subdivisions: u32) -> Mesh {
        let t = (1.0 + 5.0f32.sqrt()) / 2.0;
        let mut pos: Vec<Vec3> = [
            (-1.0, t, 0.0),
            (1.0, t, 0.0),
            (-1.0, -t, 0.0),
            (1.0, -t, 0.0),
            (0.0, -1.0, t),
            (0.0, 1.0, t),
            (0.0, -1.0, -t),
            (0.0, 1.0, -t),
            (t, 0.0, -1.0),
            (t, 0.0, 1.0),
            (-t, 0.0, -1.0),
            (-t, 0.0, 1.0),
        ]
        .iter()
        .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
        .collect();
        let mut tris: Vec<[u32; 3]> = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        for _ in 0..subdivisions {
            let mut cache = HashMap::new();
            let mut mid = |a: u32, b: u32, pos: &mut Vec<Vec3>| {
                *cache.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    pos.push(((pos[a as usize] + pos[b as usize]) * 0.5).normalize());
                    pos.len() as u32 - 1
                })
            };
            let mut next = Vec::with_capacity(tris.len() * 4);
            for [a, b, c] in tris {
                let (ab, bc, ca) = (
                    mid(a, b, &mut pos),
                    mid(b, c, &mut pos),
                    mid(c, a, &mut pos),
                );
                next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
            }
            tris = next;
        }
        (pos, tris)
    }

    /// `n` x `n` cells over [-1, 1]^2, two triangles each, alternating diagonals.
    fn grid(n: u32, height: impl Fn(f32, f32) -> f32) -> Mesh {
        let coord = |i: u32| -1.0 + 2.0 * i as f32 / n as f32;
        let mut pos = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                pos.push(Vec3::new(coord(i), coord(j), height(coord(i), coord(j))));
            }
        }
        let id = |i: u32, j: u32| j * (n + 1) + i;
        let mut tris = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                if (i + j) % 2 == 0 {
                    tris.extend([[a, b, c], [a, c, d]]);
                } else {
                    tris.extend([[a, b, d], [b, c, d]]);
                }
            }
        }
        (pos, tris)
    }

    fn wave(x: f32, y: f32) -> f32 {
        0.2 * (3.0 * x).sin() * (2.0 * y).cos()
    }

    /// The BVH promises bitwise-identical results to brute force (same
    /// triangle test, index tie-break), so compare exactly; this is stricter
    /// than "same triangle or same distance within tolerance".
    fn agree(bvh: &Bvh, mesh: &Mesh, o: Vec3, d: Vec3, max: f32) -> Option<Hit> {
        let fast = bvh.raycast(&mesh.0, &mesh.1, o, d, max);
        let slow = raycast_brute_force(&mesh.0, &mesh.1, o, d, max);
        assert_eq!(fast, slow, "origin {o:?} direction {d:?} max {max}");
        if let Some(h) = fast {
            assert!((0.0..=max).contains(&h.distance));
            assert!((h.normal.length() - 1.0).abs() < 1e-5);
            assert!(h.normal.dot(d) <= 0.0);
            // Grazing rays make t (and so `point`) ill-conditioned along the
            // ray; only check the barycentric point where that is mild.
            if h.normal.dot(d).abs() < 0.05 * d.length() {
                return fast;
            }
            let p = mesh.1[h.triangle as usize].map(|i| mesh.0[i as usize]);
            let b = h.barycentric;
            let q = p[0] * b[0] + p[1] * b[1] + p[2] * b[2];
            let scale = 1.0 + o.length() + (d * h.distance).length();
            assert!(
                (q - h.point).length() < 1e-4 * scale,
                "{q:?} vs {:?}",
                h.point
            );
        }
        fast
    }

    /// The partition by a predicate sends the records [`partition`] sends left to the left,
    /// every one of them once, on one thread and in parallel parts, for keys that put few,
    /// half or most of a large node to the left (and so swap either side's part across the
    /// middle), and returns each side's box.
    #[test]
    fn partition_by_sends_the_same_records_left_and_boxes_each_side() {
        let n = 5 * PAR_BUILD + 123;
        let mut rng = Rng(3);
        let prims: Vec<Prim> = (0..n as u32)
            .map(|i| {
                let min = rng.vec(1.0);
                let bounds = Aabb {
                    min: min.into(),
                    max: (min + rng.vec(0.1).abs()).into(),
                };
                Prim::new(bounds, i)
            })
            .collect();
        for (case, k) in [(0u64, 1u8), (1, 8), (2, 15)] {
            let keys: Vec<u8> = (0..n as u64)
                .map(|i| ((i.wrapping_mul(2654435761) ^ case) >> 7) as u8 % 16)
                .collect();
            let mut serial = prims.clone();
            let left = partition(&mut serial, &keys, k);
            assert_eq!(left, keys.iter().filter(|&&x| x < k).count());
            let sorted = |p: &[Prim]| {
                let mut v: Vec<u32> = p.iter().map(|p| p.index).collect();
                v.sort_unstable();
                v
            };
            let boxed = |p: &[Prim]| p.iter().fold(Aabb::EMPTY, |b, p| b.union(p.bounds()));
            let same = |a: Aabb, b: Aabb| {
                a.min.to_array() == b.min.to_array() && a.max.to_array() == b.max.to_array()
            };
            // one part, two, five, and as many as 16K-record parts make
            for part in [n, n / 2, n / 5, PAR_BUILD] {
                let mut parted = prims.clone();
                let goes_left = |p: &Prim| keys[p.index as usize] < k;
                let (left_by, l, r) = partition_by(&mut parted, &goes_left, part);
                assert_eq!(left_by, left, "k {k} part {part}");
                let (lp, rp) = parted.split_at(left);
                assert_eq!(sorted(lp), sorted(&serial[..left]), "k {k} part {part}");
                assert_eq!(sorted(rp), sorted(&serial[left..]), "k {k} part {part}");
                assert!(
                    same(l, boxed(lp)) && same(r, boxed(rp)),
                    "k {k} part {part}"
                );
            }
        }
    }

    /// The binning's keys and bins are those of each triangle taken on its own (its centre's
    /// bin on the axis, clamped; NaN to the first), whatever the node's size and its
    /// remainder of the interleaved sets.
    #[test]
    fn binning_puts_each_triangle_in_its_centres_bin() {
        let mut rng = Rng(7);
        for n in [
            1,
            5,
            INTERLEAVE_MIN - 1,
            INTERLEAVE_MIN + 3,
            3 * INTERLEAVE_MIN + 7,
        ] {
            let mut prims: Vec<Prim> = (0..n as u32)
                .map(|i| {
                    let min = rng.vec(2.0);
                    let max = min + Vec3::new(rng.unit(), rng.unit(), rng.unit());
                    Prim::new(
                        Aabb {
                            min: min.into(),
                            max: max.into(),
                        },
                        i,
                    )
                })
                .collect();
            // a NaN centre, and one beyond the node's box on each side
            prims[0].min.y = f32::NAN;
            prims[n / 2].min.y = -50.0;
            prims[n - 1].max.y = 50.0;
            let node = Aabb {
                min: Vec3A::new(-1.0, -2.0, -1.0),
                max: Vec3A::new(1.0, 2.0, 1.0),
            };
            let binning = Binning::new(node, n).expect("the node has an extent");
            assert_eq!(binning.axis, 1);
            let mut keys = vec![u8::MAX; n];
            let bins = binning.fill(&prims, &mut keys);
            let mut expected = [(Aabb::EMPTY, 0u32); BINS];
            for (p, &key) in prims.iter().zip(&keys) {
                let centre = (p.min.y + p.max.y) / 2.0;
                let bin = ((centre + 2.0) / 4.0 * binning.used as f32).floor();
                let bin = if bin.is_nan() {
                    0
                } else {
                    bin.clamp(0.0, (binning.used - 1) as f32) as usize
                };
                assert_eq!(key as usize, bin, "n {n}, centre {centre}");
                expected[bin] = (expected[bin].0.union(p.bounds()), expected[bin].1 + 1);
            }
            for (i, (got, want)) in bins.iter().zip(&expected).enumerate() {
                assert_eq!(got.1, want.1, "n {n}, bin {i}");
                let same = |a: Vec3A, b: Vec3A| a.to_array() == b.to_array();
                assert!(same(got.0.min, want.0.min) && same(got.0.max, want.0.max));
            }
        }
    }

    #[test]
    fn random_rays_match_brute_force() {
        let mesh = icosphere(3);
        let bvh = Bvh::build(&mesh.0, &mesh.1);
        assert_eq!(bvh.num_triangles(), mesh.1.len());
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..2000 {
            // Outside, random direction and length: mostly misses.
            let o = rng.dir() * rng.range(1.5, 4.0);
            let d = rng.dir() * rng.range(0.1, 10.0);
            match agree(&bvh, &mesh, o, d, f32::INFINITY) {
                Some(_) => hits += 1,
                None => misses += 1,
            }
            // Outside, aimed at the sphere.
            let target = rng.vec(1.0);
            agree(&bvh, &mesh, o, target - o, f32::INFINITY);
        }
        assert!(hits > 50 && misses > 50, "{hits} hits, {misses} misses");
        for _ in 0..2000 {
            // Inside a closed mesh every ray must hit: no gaps at shared edges.
            let o = rng.dir() * rng.range(0.0, 0.9);
            let d = rng.dir() * rng.range(0.01, 100.0);
            assert!(agree(&bvh, &mesh, o, d, f32::INFINITY).is_some());
        }
    }

    #[test]
    fn grazing_rays_match_brute_force() {
        let sphere = icosphere(3);
        let bvh = Bvh::build(&sphere.0, &sphere.1);
        let mut rng = Rng(42);
        for _ in 0..2000 {
            let q = rng.dir();
            let tangent = q.cross(rng.dir()).normalize();
            for tilt in [0.0, 1e-6, 1e-4, 1e-2] {
                let d = (tangent - q * tilt).normalize();
                let r = rng.range(0.995, 1.0);
                agree(&bvh, &sphere, q * r - d * 3.0, d, f32::INFINITY);
            }
        }
        let terrain = grid(40, wave);
        let bvh = Bvh::build(&terrain.0, &terrain.1);
        for _ in 0..2000 {
            let o = Vec3::new(-1.5, rng.range(-1.0, 1.0), rng.range(-0.2, 0.3));
            let d = Vec3::new(1.0, rng.range(-0.3, 0.3), rng.range(-0.05, 0.05));
            agree(&bvh, &terrain, o, d, f32::INFINITY);
        }
    }

    /// Strokes as the document makes them: a neighbourhood moved far, every other vertex by
    /// at most a small drift. Refitting only the neighbourhood keeps every hit identical to the
    /// brute force, stroke after stroke, with rays aimed at what moved; the summed slack
    /// eventually forces a full refit, which clears it.
    #[test]
    fn a_region_refit_keeps_hits_exact_through_many_local_strokes() {
        let mut rng = Rng(23);
        let mut mesh = icosphere(4);
        let mut bvh = Bvh::build(&mesh.0, &mesh.1);
        let mut full_refits = 0;
        for round in 0..60 {
            let center = rng.dir();
            let radius = rng.range(0.1, 0.4);
            let pull = rng.vec(0.3);
            // some strokes drift below, some above the full-refit limit
            // (rays start close to the surface, where the boxes' relative widening along the
            // ray is far smaller than the drift, so the slack is what keeps them conservative)
            let drift = if round % 10 == 9 {
                1e-3
            } else {
                rng.range(0.0, 3e-5)
            };
            let mut lo = Vec3::INFINITY;
            let mut hi = Vec3::NEG_INFINITY;
            let mut measured: f32 = 0.0;
            for p in &mut mesh.0 {
                let old = *p;
                if old.distance(center) < radius {
                    lo = lo.min(old);
                    hi = hi.max(old);
                    *p += pull * (1.0 - old.distance(center) / radius);
                } else {
                    *p += rng.vec(drift);
                    measured = measured.max((*p - old).abs().max_element());
                }
            }
            let before = bvh.slack;
            bvh.refit_region(&mesh.0, &mesh.1, (lo, hi), measured);
            if bvh.slack < before || (bvh.slack == 0.0 && measured > 0.0) {
                full_refits += 1;
            }
            for _ in 0..150 {
                let target = center + rng.vec(radius);
                let o = target + rng.dir() * 3.0;
                agree(&bvh, &mesh, o, target - o, f32::INFINITY);
                let target = rng.dir();
                let o = target * rng.range(1.001, 1.02);
                agree(&bvh, &mesh, o, target * 0.9 - o, f32::INFINITY);
            }
        }
        assert!(full_refits >= 3, "{full_refits} full refits");
        assert!(bvh.slack <= MAX_SLACK * 3.0);
    }

    /// A drift the tree did not refit is what the ray tests grow the boxes by: a plane lifted
    /// by δ is still hit by a ray from 2δ above the old plane that stops at 1.5δ, short of the
    /// unrefitted boxes (at z = 0).
    #[test]
    fn the_drift_grows_every_box_in_the_ray_test() {
        let mut mesh = grid(16, |_, _| 0.0);
        let mut bvh = Bvh::build(&mesh.0, &mesh.1);
        let lift = 5e-5;
        for p in &mut mesh.0 {
            p.z += lift;
        }
        let nothing = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        bvh.refit_region(&mesh.0, &mesh.1, nothing, lift);
        assert!(bvh.slack >= lift && bvh.bounds().1.z == 0.0, "not refitted");
        let mut rng = Rng(5);
        for _ in 0..200 {
            let o = Vec3::new(rng.range(-0.9, 0.9), rng.range(-0.9, 0.9), 2.0 * lift);
            let hit = agree(&bvh, &mesh, o, -Vec3::Z, 1.5 * lift);
            assert!(hit.is_some(), "missed from {o}");
        }
    }

    /// The region refit leaves the boxes away from the region as they were (though a small
    /// drift moved their triangles), and gives the leaves in it the boxes a full refit gives.
    #[test]
    fn a_region_refit_touches_only_the_region() {
        let mut mesh = grid(64, |_, _| 0.0);
        let mut bvh = Bvh::build(&mesh.0, &mesh.1);
        let (lo, hi) = (Vec3::new(-0.2, -0.2, -1.0), Vec3::new(0.2, 0.2, 1.0));
        for p in &mut mesh.0 {
            if p.cmpge(lo).all() && p.cmple(hi).all() {
                p.z += 0.1;
            } else {
                p.z += 1e-6;
            }
        }
        let untouched = bvh.clone();
        bvh.refit_region(&mesh.0, &mesh.1, (lo, hi), 1e-6);
        let mut full = untouched.clone();
        full.refit(&mesh.0, &mesh.1);
        let (mut kept, mut refitted) = (0, 0);
        for ((a, b), f) in bvh.nodes.iter().zip(&untouched.nodes).zip(&full.nodes) {
            let meets = b.min.cmple(hi).all() && b.max.cmpge(lo).all();
            if !meets {
                assert_eq!((a.min, a.max), (b.min, b.max));
                assert_ne!((a.min, a.max), (f.min, f.max));
                kept += 1;
            } else if a.count > 0 {
                assert_eq!((a.min, a.max), (f.min, f.max));
                refitted += 1;
            }
        }
        assert!(
            kept > refitted && refitted > 10,
            "{kept} kept, {refitted} refitted"
        );
        assert!(bvh.slack >= 1e-6);
    }

    #[test]
    fn rays_at_grid_edges_and_vertices_never_fall_through() {
        let mut rng = Rng(7);
        for mesh in [grid(16, |_, _| 0.0), grid(16, wave)] {
            let bvh = Bvh::build(&mesh.0, &mesh.1);
            let mut targets: Vec<(Vec3, bool)> = Vec::new();
            for &[a, b, c] in &mesh.1 {
                let p = [a, b, c].map(|i| mesh.0[i as usize]);
                let inside = |v: Vec3| v.x.abs() < 1.0 && v.y.abs() < 1.0;
                for k in 0..3 {
                    let (s, e) = (p[k], p[(k + 1) % 3]);
                    let m = (s + e) * 0.5;
                    targets.push((s, inside(s)));
                    targets.push((m, inside(m)));
                }
            }
            for (target, interior) in targets {
                for side in [1.0, -1.0] {
                    let straight = Vec3::new(0.0, 0.0, -side);
                    let o = target - straight * 2.0;
                    let oblique = Vec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), 2.0 * side);
                    let rays = [
                        (o, straight),
                        (o, Vec3::new(-0.0, -0.0, -side)),
                        (target + oblique, -oblique),
                    ];
                    for (o, d) in rays {
                        let hit = agree(&bvh, &mesh, o, d, f32::INFINITY);
                        if interior {
                            assert!(hit.is_some(), "fell through at {target:?} from {o:?}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn near_misses_at_open_borders_agree() {
        // Barycentric tolerance accepts rays just outside a border edge; the
        // BVH must accept exactly the same ones as brute force.
        let mesh = grid(2, |x, y| 0.1 * x * y);
        let bvh = Bvh::build(&mesh.0, &mesh.1);
        let mut rng = Rng(17);
        let corners = [
            (-1.0, -1.0),
            (1.0, -1.0),
            (1.0, 1.0),
            (-1.0, 1.0),
            (0.0, 1.0),
            (1.0, 0.3),
        ];
        for (cx, cy) in corners {
            let (mut hits, mut misses) = (0, 0);
            for k in 0..40 {
                let offset = 2.0f32.powi(-(k % 20) - 4);
                let out = Vec3::new(cx, cy, 0.0).normalize() * offset;
                let target = Vec3::new(cx, cy, 0.1 * cx * cy) + out;
                for distance in [1.0, 10.0, 100.0, 1000.0] {
                    let o = target + rng.dir() * distance;
                    match agree(&bvh, &mesh, o, target - o, f32::INFINITY) {
                        Some(_) => hits += 1,
                        None => misses += 1,
                    }
                }
            }
            assert!(hits > 0 && misses > 0, "{hits} {misses}");
        }
    }

    #[test]
    fn refit_matches_brute_force_on_moved_vertices() {
        let mut mesh = icosphere(3);
        let mut bvh = Bvh::build(&mesh.0, &mesh.1);
        for p in &mut mesh.0 {
            let warp = Vec3::new((2.0 * p.y).sin(), (3.0 * p.z).cos(), (1.5 * p.x).sin());
            *p = *p * 1.3 + warp * 0.4;
        }
        bvh.refit(&mesh.0, &mesh.1);
        let fresh = Bvh::build(&mesh.0, &mesh.1);
        assert_eq!(bvh.bounds(), fresh.bounds());
        let mut rng = Rng(3);
        for _ in 0..3000 {
            let o = rng.dir() * rng.range(0.0, 4.0);
            let d = rng.dir();
            let hit = agree(&bvh, &mesh, o, d, f32::INFINITY);
            assert_eq!(hit, fresh.raycast(&mesh.0, &mesh.1, o, d, f32::INFINITY));
        }
    }

    #[test]
    fn empty_mesh() {
        let mut bvh = Bvh::build(&[], &[]);
        assert_eq!(bvh.num_triangles(), 0);
        assert_eq!(bvh.bounds(), (Vec3::ZERO, Vec3::ZERO));
        bvh.refit(&[], &[]);
        assert_eq!(
            bvh.raycast(&[], &[], Vec3::ZERO, Vec3::X, f32::INFINITY),
            None
        );
        assert_eq!(
            raycast_brute_force(&[], &[], Vec3::ZERO, Vec3::X, 1.0),
            None
        );
    }

    fn one_triangle() -> Mesh {
        (vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![[0, 1, 2]])
    }

    #[test]
    fn one_triangle_hit_details() {
        let mesh = one_triangle();
        let bvh = Bvh::build(&mesh.0, &mesh.1);
        assert_eq!(bvh.bounds(), (Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0)));
        let from_above = Vec3::new(0.25, 0.25, 2.0);
        let hit = agree(
            &bvh,
            &mesh,
            from_above,
            Vec3::new(0.0, 0.0, -2.0),
            f32::INFINITY,
        );
        let hit = hit.expect("hit from above");
        assert_eq!(hit.triangle, 0);
        assert_eq!(hit.distance, 1.0);
        assert_eq!(hit.barycentric, [0.5, 0.25, 0.25]);
        assert_eq!(hit.point, Vec3::new(0.25, 0.25, 0.0));
        assert_eq!(hit.normal, Vec3::Z);
        // Double-sided, normal facing the origin.
        let from_below = Vec3::new(0.25, 0.25, -1.0);
        let hit = agree(&bvh, &mesh, from_below, Vec3::Z, f32::INFINITY);
        assert_eq!(hit.map(|h| h.normal), Some(-Vec3::Z));
        // Pointing away, parallel, zero or non-finite direction: no hit.
        for d in [Vec3::Z, Vec3::X, Vec3::ZERO, Vec3::NAN, Vec3::INFINITY] {
            assert_eq!(agree(&bvh, &mesh, from_above, d, f32::INFINITY), None);
        }
        assert_eq!(agree(&bvh, &mesh, Vec3::NAN, -Vec3::Z, f32::INFINITY), None);
    }

    #[test]
    fn max_distance_is_respected() {
        let mesh = one_triangle();
        let bvh = Bvh::build(&mesh.0, &mesh.1);
        let o = Vec3::new(0.2, 0.2, 1.0);
        let d = Vec3::new(0.0, 0.0, -0.5); // hits at t = 2
        assert_eq!(agree(&bvh, &mesh, o, d, 2.0).map(|h| h.distance), Some(2.0));
        assert_eq!(agree(&bvh, &mesh, o, d, 1.999), None);
        assert_eq!(agree(&bvh, &mesh, o, d, 0.0), None);
        assert_eq!(agree(&bvh, &mesh, o, d, -1.0), None);
        assert_eq!(agree(&bvh, &mesh, o, d, f32::NAN), None);
        // The nearest of two layers, unless it is beyond the limit.
        let sphere = icosphere(2);
        let bvh = Bvh::build(&sphere.0, &sphere.1);
        let far = Vec3::new(0.0, 0.0, -3.0);
        let near = agree(&bvh, &sphere, far, Vec3::Z, f32::INFINITY).map(|h| h.point.z);
        assert!(near.is_some_and(|z| z < -0.9));
        let beyond = agree(&bvh, &sphere, Vec3::new(0.0, 0.0, -0.5), Vec3::Z, 0.1);
        assert_eq!(beyond, None);
        let mut rng = Rng(11);
        for _ in 0..500 {
            let o = rng.dir() * 3.0;
            agree(&bvh, &sphere, o, -o, rng.range(0.0, 1.0));
        }
    }

    #[test]
    fn degenerate_triangles_never_hit() {
        let positions = vec![
            Vec3::ZERO,
            Vec3::ONE,
            Vec3::splat(2.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let zero_area = (
            positions.clone(),
            vec![[0, 1, 2], [0, 0, 0], [3, 3, 4], [1, 0, 2]],
        );
        let bvh = Bvh::build(&zero_area.0, &zero_area.1);
        let mut rng = Rng(5);
        for _ in 0..500 {
            let o = rng.vec(3.0);
            let target = rng.vec(2.0).abs();
            assert_eq!(agree(&bvh, &zero_area, o, target - o, f32::INFINITY), None);
        }
        // Mixed with a real triangle, only the real one is ever hit.
        let mixed = (positions, vec![[0, 1, 2], [0, 3, 4], [3, 3, 4]]);
        let bvh = Bvh::build(&mixed.0, &mixed.1);
        let hit = agree(
            &bvh,
            &mixed,
            Vec3::new(0.1, 0.1, 1.0),
            -Vec3::Z,
            f32::INFINITY,
        );
        assert_eq!(hit.map(|h| h.triangle), Some(1));
    }

    #[test]
    fn bad_indices_and_nan_vertices_are_skipped() {
        let mut positions = vec![
            Vec3::ZERO,
            Vec3::X,
            Vec3::Y,
            Vec3::new(f32::NAN, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
        ];
        let triangles = vec![
            [0, 1, 2],
            [1, 4, 99],
            [u32::MAX, 0, 1],
            [1, 3, 2],
            [1, 4, 2],
        ];
        let mut bvh = Bvh::build(&positions, &triangles);
        assert_eq!(bvh.num_triangles(), 5);
        assert_eq!(bvh.bounds(), (Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0)));
        let mesh = (positions.clone(), triangles.clone());
        let mut rng = Rng(9);
        for _ in 0..500 {
            let o = rng.vec(2.0) + Vec3::Z * 3.0;
            if let Some(h) = agree(&bvh, &mesh, o, rng.vec(1.0) - o, f32::INFINITY) {
                assert!(h.triangle == 0 || h.triangle == 4);
            }
        }
        // The NaN vertex becomes valid: refit must make its triangle pickable.
        positions[3] = Vec3::ONE;
        bvh.refit(&positions, &triangles);
        let mesh = (positions, triangles);
        let o = Vec3::new(0.7, 0.7, 2.0);
        let hit = agree(&bvh, &mesh, o, -Vec3::Z, f32::INFINITY);
        assert_eq!(hit.map(|h| h.triangle), Some(3));
        // Only unusable triangles: nothing to frame or hit, and no panic.
        let nan_only = (vec![Vec3::NAN; 3], vec![[0, 1, 2], [0, 1, 7]]);
        let mut bvh = Bvh::build(&nan_only.0, &nan_only.1);
        assert_eq!(bvh.bounds(), (Vec3::ZERO, Vec3::ZERO));
        assert_eq!(
            agree(&bvh, &nan_only, Vec3::Z, -Vec3::Z, f32::INFINITY),
            None
        );
        bvh.refit(&[], &[]);
        assert_eq!(
            bvh.raycast(&[], &[], Vec3::Z, -Vec3::Z, f32::INFINITY),
            None
        );
    }

    #[test]
    fn corrupted_mesh_matches_brute_force_and_recovers_on_refit() {
        let (clean, mut tris) = grid(120, wave);
        let mut pos = clean.clone();
        let mut rng = Rng(21);
        for _ in 0..400 {
            let v = (rng.next() % pos.len() as u64) as usize;
            pos[v] = Vec3::new(f32::NAN, 0.0, f32::INFINITY);
        }
        for _ in 0..200 {
            let t = (rng.next() % tris.len() as u64) as usize;
            tris[t][(rng.next() % 3) as usize] = u32::MAX - (rng.next() % 5) as u32;
        }
        let mut bvh = Bvh::build(&pos, &tris);
        let rays: Vec<(Vec3, Vec3)> = (0..500)
            .map(|_| {
                let o = rng.vec(1.5) + Vec3::Z * 2.0;
                (o, rng.vec(1.0) - o)
            })
            .collect();
        let corrupted = (pos, tris.clone());
        for &(o, d) in &rays {
            agree(&bvh, &corrupted, o, d, f32::INFINITY);
        }
        // Repaired vertices become pickable after a refit alone.
        bvh.refit(&clean, &tris);
        let repaired = (clean, tris);
        for &(o, d) in &rays {
            agree(&bvh, &repaired, o, d, f32::INFINITY);
        }
    }

    #[test]
    fn stacked_duplicates_and_extreme_coordinates() {
        // Identical centroids defeat SAH; the median fallback must cope.
        let mut mesh = one_triangle();
        mesh.1 = vec![[0, 1, 2]; 3000];
        let bvh = Bvh::build(&mesh.0, &mesh.1);
        let hit = agree(
            &bvh,
            &mesh,
            Vec3::new(0.2, 0.2, 1.0),
            -Vec3::Z,
            f32::INFINITY,
        );
        assert_eq!(hit.map(|h| h.triangle), Some(0));
        // Coordinates near the f32 limits must not panic or overflow the build.
        let big = f32::MAX / 4.0;
        let pos = vec![
            Vec3::new(-big, -big, 0.0),
            Vec3::new(big, -big, 0.0),
            Vec3::new(0.0, big, 0.0),
            Vec3::new(-1e-30, 0.0, 1e-30),
            Vec3::new(1e-30, 0.0, 1e-30),
            Vec3::new(0.0, 1e-30, 1e-30),
        ];
        let mesh = (pos, vec![[0, 1, 2], [3, 4, 5], [0, 4, 2]]);
        let bvh = Bvh::build(&mesh.0, &mesh.1);
        let mut rng = Rng(23);
        for _ in 0..200 {
            let o = rng.vec(2.0);
            agree(&bvh, &mesh, o, rng.dir(), f32::INFINITY);
            agree(&bvh, &mesh, o * 1e30, rng.dir(), f32::INFINITY);
        }
    }

    #[test]
    fn large_grid_smoke_test() {
        let mesh = grid(317, wave); // 200,978 triangles
        let mut bvh = Bvh::build(&mesh.0, &mesh.1);
        assert_eq!(bvh.num_triangles(), mesh.1.len());
        let (min, max) = bvh.bounds();
        assert_eq!((min.x, min.y, max.x, max.y), (-1.0, -1.0, 1.0, 1.0));
        let mut rng = Rng(13);
        for _ in 0..10 {
            let o = Vec3::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5), 2.0);
            let d = Vec3::new(rng.range(-0.2, 0.2), rng.range(-0.2, 0.2), -1.0);
            assert!(agree(&bvh, &mesh, o, d, f32::INFINITY).is_some());
        }
        bvh.refit(&mesh.0, &mesh.1);
        assert_eq!(bvh.bounds(), (min, max));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Small integer coordinates make shared edges, coplanar and
        /// degenerate triangles, and axis-aligned rays common.
        #[test]
        fn soups_match_brute_force(
            verts in prop::collection::vec((-3i8..=3, -3i8..=3, -3i8..=3), 1..12),
            tris in prop::collection::vec((0u32..14, 0u32..14, 0u32..14), 0..40),
            rays in prop::collection::vec(
                ((-4i8..=4, -4i8..=4, -4i8..=4), (-2i8..=2, -2i8..=2, -2i8..=2), 0u8..4),
                1..40,
            ),
        ) {
            let v = |(x, y, z): (i8, i8, i8)| Vec3::new(x as f32, y as f32, z as f32);
            let positions: Vec<Vec3> = verts.into_iter().map(v).collect();
            let triangles: Vec<[u32; 3]> = tris.into_iter().map(|(a, b, c)| [a, b, c]).collect();
            let mesh = (positions, triangles);
            let bvh = Bvh::build(&mesh.0, &mesh.1);
            for (o, d, m) in rays {
                let max = [f32::INFINITY, 0.5, 1.0, 3.0][m as usize];
                let o = v(o) * 0.5;
                agree(&bvh, &mesh, o, v(d), max);
            }
        }
    }
}
