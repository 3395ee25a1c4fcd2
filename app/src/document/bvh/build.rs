//! Building the tree: binned SAH over triangle records, the large nodes' splits chosen from
//! a sample and partitioned in parallel, the subtrees built on rayon tasks.

use super::{Aabb, Bvh, Node, indexable, near, triangle_bounds};
use glam::Vec3;
use rayon::prelude::*;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::bvh::tests::Rng;
    use glam::Vec3A;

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
}
