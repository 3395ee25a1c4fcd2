//! The sculptable geometry of a document, in the form the brush, the picker and the renderer use.
//!
//! A file's positions live in *vertex sets*, one per distinct position array (an OBJ's `v` lines;
//! a glTF POSITION accessor, however many meshes or nodes use it). An *instance* places a set's
//! triangles in the world (a glTF node × primitive). The world mesh concatenates every
//! instance's vertices, so linked duplicates share their set: editing one instance writes the
//! set, and the others follow in their own frames.

use super::bits::AtomicBits;
use super::per_triangle::PerTriangle;
use super::shared::SharedArray;
use glam::{Mat3, Mat4, Vec3};
use rayon::prelude::*;
use std::borrow::Cow;
use std::collections::HashMap;
use std::ops::Range;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Compressed rows: `items[starts[i]..starts[i + 1]]` belong to row i.
#[derive(Debug, Clone, Default)]
pub struct Csr {
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl Csr {
    /// Groups `(row, item)` pairs by row (rows 0..num_rows).
    pub fn from_pairs(num_rows: usize, pairs: impl Iterator<Item = (u32, u32)> + Clone) -> Self {
        let mut counts = vec![0u32; num_rows + 1];
        for (row, _) in pairs.clone() {
            counts[row as usize + 1] += 1;
        }
        for i in 0..num_rows {
            counts[i + 1] += counts[i];
        }
        let mut fill = counts.clone();
        let mut items = vec![0u32; counts[num_rows] as usize];
        for (row, item) in pairs {
            let slot = &mut fill[row as usize];
            items[*slot as usize] = item;
            *slot += 1;
        }
        Self {
            starts: counts,
            items,
        }
    }

    /// The items of `row`.
    pub fn row(&self, row: usize) -> &[u32] {
        &self.items[self.starts[row] as usize..self.starts[row + 1] as usize]
    }

    /// Number of rows.
    pub fn num_rows(&self) -> usize {
        self.starts.len().saturating_sub(1)
    }
}

/// A triangle's corners. Written out, and inlined always: as an `array::map` this was left
/// out of line by one build's partition of the crate (an extra call per triangle doubled a
/// stroke update's normals).
#[inline(always)]
fn corners(positions: &[Vec3], [a, b, c]: [u32; 3]) -> [Vec3; 3] {
    [
        positions[a as usize],
        positions[b as usize],
        positions[c as usize],
    ]
}

/// The cross products of the triangles a run of consecutive vertices visits, kept by
/// triangle index in a small direct-mapped table: neighbouring vertices share most of their
/// triangles, and each lookup gives the bits of computing it again.
struct FaceCache<'a> {
    positions: &'a [Vec3],
    triangles: &'a [[u32; 3]],
    slots: Vec<(u32, Vec3)>,
}

/// Entries of a [`FaceCache`] (a power of two; 256 KiB, within a core's L2 cache).
const FACE_CACHE: usize = 16384;

impl<'a> FaceCache<'a> {
    fn new(positions: &'a [Vec3], triangles: &'a [[u32; 3]]) -> Self {
        Self {
            positions,
            triangles,
            slots: vec![(u32::MAX, Vec3::ZERO); FACE_CACHE],
        }
    }

    /// Triangle `t`'s cross product `(b - a) × (c - a)`.
    fn face(&mut self, t: u32) -> Vec3 {
        let slot = &mut self.slots[t as usize % FACE_CACHE];
        if slot.0 != t {
            let [a, b, c] = corners(self.positions, self.triangles[t as usize]);
            *slot = (t, (b - a).cross(c - a));
        }
        slot.1
    }

    /// The sum of the cross products of a group of vertices' triangles: its area-weighted
    /// normal before normalising.
    fn group_sum(&mut self, group_triangles: &Csr, group: usize) -> Vec3 {
        let mut sum = Vec3::ZERO;
        for &t in group_triangles.row(group) {
            sum += self.face(t);
        }
        sum
    }
}

/// Vertices that [`VertexSet::recompute_all_normals`] sums before normalising them together.
const NORMALISE_BATCH: usize = 64;

/// `normals[j]` = the sum in lane `j` of `sums` normalised, operation for operation as
/// `Vec3::try_normalize` (so the same bits as [`VertexSet::update_normals_in`]); a sum that
/// cancels or degenerates leaves its normal as it was.
fn normalise_into(sums: &[[f32; NORMALISE_BATCH]; 3], normals: &mut [Vec3]) {
    let [x, y, z] = sums;
    // the reciprocal lengths as one loop the compiler vectorises
    let mut recip = [0.0f32; NORMALISE_BATCH];
    for (j, r) in recip.iter_mut().enumerate() {
        *r = 1.0 / ((x[j] * x[j] + y[j] * y[j]) + z[j] * z[j]).sqrt();
    }
    for (j, n) in normals.iter_mut().enumerate() {
        let r = recip[j];
        if r.is_finite() && r > 0.0 {
            *n = Vec3::new(x[j], y[j], z[j]) * r;
        }
    }
}

/// Numbers the vertices that share a position and a loaded normal (bit for bit) as one group,
/// groups in the order of their first vertex; returns each vertex's group and the count.
fn number_groups(positions: &[Vec3], normals: Option<&[Vec3]>) -> (Vec<u32>, usize) {
    let mut first = first_with_equal_key(positions.len(), |v| {
        let p = bits(positions[v]);
        let m = normals
            .and_then(|ns| ns.get(v))
            .map_or([0; 3], |&m| bits(m));
        [p[0], p[1], p[2], m[0], m[1], m[2]]
    });
    let mut count = 0u32;
    for v in 0..first.len() {
        let f = first[v] as usize;
        first[v] = if f == v {
            count += 1;
            count - 1
        } else {
            first[f]
        };
    }
    (first, count as usize)
}

/// For each of `n` items, the first item whose key is the same (itself when it is the first).
///
/// By sorting, not hashing: the items ordered by a 64-bit hash of their key (then index) in
/// parallel, equal keys found within each run of equal hashes. A hash map of 10M keys was
/// half of a 10M-vertex import (its probes miss the cache) and 400 MB while it lived.
pub(crate) fn first_with_equal_key<const N: usize>(
    n: usize,
    key: impl Fn(usize) -> [u32; N] + Sync,
) -> Vec<u32> {
    let hash = |k: [u32; N]| {
        k.iter().fold(0x243f_6a88_85a3_08d3u64, |h, &w| {
            (h ^ u64::from(w))
                .wrapping_mul(0x9e37_79b9_7f4a_7c15)
                .rotate_left(29)
        })
    };
    let mut order: Vec<(u64, u32)> = (0..n)
        .into_par_iter()
        .map(|v| (hash(key(v)), v as u32))
        .collect();
    order.par_sort_unstable();
    let mut first: Vec<u32> = (0..n as u32).collect();
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && order[end].0 == order[start].0 {
            end += 1;
        }
        // a run of one hash: usually one key (indices increasing), rarely a collision
        for i in start + 1..end {
            let v = order[i].1;
            if let Some(&(_, u)) = order[start..i]
                .iter()
                .find(|&&(_, u)| key(u as usize) == key(v as usize))
            {
                first[v as usize] = first[u as usize];
            }
        }
        start = end;
    }
    first
}

/// A point's bits, for exact comparisons (−0 and 0 differ, as they do in a file).
pub(crate) fn bits(p: Vec3) -> [u32; 3] {
    p.to_array().map(f32::to_bits)
}

/// [`Geometry::update_set_normals`] recomputes every normal of a set once at least
/// 1/`DENSE_FRACTION` of its vertices moved.
const DENSE_FRACTION: usize = 4;

/// Vertices (or groups) per parallel task of [`VertexSet::normal_region`].
const REGION_TASK: usize = 4096;

/// Vertices per parallel task of [`VertexSet::recompute_all_normals`], and per piece of the
/// normals a stroke's end leaves to a worker (see [`VertexSet::recompute_owed_normals`]).
pub const NORMALS_PIECE: usize = 1 << 16;

/// Vertices per parallel task of a world copy's refresh.
const COPY_TASK: usize = 1 << 14;

/// `to.copy_from_slice(from)` in parallel: at 10M vertices one thread's copy of a world
/// copy's positions or normals was 15 ms of a frame.
fn par_copy(to: &mut [Vec3], from: &[Vec3]) {
    to.par_chunks_mut(COPY_TASK)
        .zip(from.par_chunks(COPY_TASK))
        .for_each(|(to, from)| to.copy_from_slice(from));
}

/// One position array of the file and everything derived from it, in the file's local frame.
#[derive(Debug, Clone)]
pub struct VertexSet {
    /// Current positions (local frame).
    pub positions: Vec<Vec3>,
    /// Positions as loaded: what "edited" and the displacement heat map compare against
    /// (never written: often a view of the source file's buffer, see [`SharedArray`]).
    pub original: SharedArray<Vec3>,
    /// Current smooth vertex normals (local frame).
    pub normals: Vec<Vec3>,
    /// Every triangle list drawn from this set, concatenated (indices into `positions`; never
    /// written, often shared with the world triangles and the source file's buffer).
    pub triangles: SharedArray<[u32; 3]>,
    /// The painted mask, a value in [0, 1] per vertex (empty: nothing masked); see
    /// [`super::mask`]. Never written into a file.
    pub mask: Vec<f32>,
    /// Vertices that share a position and a loaded normal share one normal (so UV seams stay
    /// smooth and hard edges stay hard): vertex → group.
    /// Vertex → group; empty when every vertex is its own group (no two share a position
    /// and a loaded normal: most meshes without seams), which saves 12 bytes a vertex.
    group_of: Vec<u32>,
    /// Group → its vertices; empty in the same case.
    group_members: Csr,
    group_triangles: Csr,
}

impl VertexSet {
    /// A set from its positions, its triangles and, if the file had them, its normals.
    pub fn new(
        positions: Vec<Vec3>,
        triangles: impl Into<SharedArray<[u32; 3]>>,
        loaded_normals: Option<&[Vec3]>,
    ) -> Self {
        let original = SharedArray::from(positions.clone());
        Self::from_loaded(positions, original, triangles.into(), loaded_normals)
    }

    /// A set whose loaded positions and triangles are shared arrays (views of the file's
    /// buffer, say); `positions` are the current ones, equal to `original` at a load.
    pub fn from_loaded(
        positions: Vec<Vec3>,
        original: SharedArray<Vec3>,
        triangles: SharedArray<[u32; 3]>,
        loaded_normals: Option<&[Vec3]>,
    ) -> Self {
        let n = positions.len();
        let (group_of, num_groups) = number_groups(&positions, loaded_normals);
        let group_triangles = Csr::from_pairs(
            num_groups,
            triangles.iter().enumerate().flat_map(|(t, tri)| {
                let mut gs = tri.map(|v| group_of[v as usize]);
                gs.sort_unstable();
                // one entry per distinct group of the triangle
                let [a, b, c] = gs;
                let t = t as u32;
                [(a, t), (b, t), (c, t)]
                    .into_iter()
                    .enumerate()
                    .filter(move |&(k, (g, _))| k == 0 || (k == 1 && g != a) || (k == 2 && g != b))
                    .map(|(_, pair)| pair)
            }),
        );
        // groups are numbered in vertex order, so all singletons means the identity
        let (group_of, group_members) = if num_groups == n {
            (Vec::new(), Csr::default())
        } else {
            let members =
                Csr::from_pairs(num_groups, (0..n as u32).map(|v| (group_of[v as usize], v)));
            (group_of, members)
        };
        let fallback = loaded_normals.map(<[Vec3]>::to_vec);
        let mut set = Self {
            original,
            normals: fallback.unwrap_or_else(|| vec![Vec3::Z; n]),
            positions,
            triangles,
            mask: Vec::new(),
            group_of,
            group_members,
            group_triangles,
        };
        set.recompute_all_normals();
        set
    }

    /// The normal group of vertex `v`.
    fn group(&self, v: u32) -> u32 {
        self.group_of.get(v as usize).copied().unwrap_or(v)
    }

    /// How many normal groups there are.
    fn num_groups(&self) -> usize {
        if self.group_of.is_empty() {
            self.positions.len()
        } else {
            self.group_members.num_rows()
        }
    }

    /// The triangles (indices into `triangles`) of vertex `v`'s normal group: every one with
    /// a corner on `v`, and those on the other members of its group; none while the set is
    /// taken out (see [`Self::take_out`]) or past its vertices.
    pub(crate) fn group_triangles_of(&self, v: u32) -> &[u32] {
        if v as usize >= self.positions.len() {
            return &[];
        }
        let g = self.group(v) as usize;
        if g >= self.group_triangles.num_rows() {
            return &[];
        }
        self.group_triangles.row(g)
    }

    /// The vertices of group `g`.
    fn members(&self, g: u32) -> impl Iterator<Item = u32> + '_ {
        let (row, itself) = if self.group_of.is_empty() {
            (&[][..], Some(g))
        } else {
            (self.group_members.row(g as usize), None)
        };
        row.iter().copied().chain(itself)
    }

    /// Whether a vertex differs (bitwise) from its loaded position.
    pub fn is_edited(&self, vertex: usize) -> bool {
        self.positions[vertex].to_array().map(f32::to_bits)
            != self.original[vertex].to_array().map(f32::to_bits)
    }

    /// Whether any vertex was edited.
    pub fn any_edited(&self) -> bool {
        (0..self.positions.len()).any(|v| self.is_edited(v))
    }

    /// Area-weighted normals of every vertex, in parallel and in place (each vertex sums its
    /// group's triangles: the same sums as [`Self::update_normals_in`], so the same bits).
    ///
    /// A batch of [`NORMALISE_BATCH`] vertices is summed first and normalised after, in one
    /// loop of square roots and divisions: normalised one by one, each vertex's division
    /// waited on its chain of loads, and the processor's window held only a few vertices
    /// (measured at 10M vertices, 2 threads: a third of the time sat on those two operations).
    pub fn recompute_all_normals(&mut self) {
        let mut owed = vec![true; self.num_normal_pieces()];
        self.recompute_owed_normals(&mut owed, &AtomicBool::new(false));
    }

    /// How many pieces of [`NORMALS_PIECE`] vertices [`Self::recompute_owed_normals`] counts.
    pub fn num_normal_pieces(&self) -> usize {
        self.normals.len().div_ceil(NORMALS_PIECE)
    }

    /// Recomputes the normals of the pieces of [`NORMALS_PIECE`] vertices that `owed` marks
    /// (in parallel, each vertex the same bits as [`Self::recompute_all_normals`]), and
    /// clears each piece's mark once done; once `stop` is set no piece starts, so that a
    /// worker doing this lets go within one piece's time (about a millisecond). A mark past
    /// the set's pieces is ignored.
    pub fn recompute_owed_normals(&mut self, owed: &mut [bool], stop: &AtomicBool) {
        let (positions, triangles, adjacency) = (
            &self.positions,
            self.triangles.as_slice(),
            &self.group_triangles,
        );
        let group_of = &self.group_of;
        self.normals
            .par_chunks_mut(NORMALS_PIECE)
            .zip(owed.par_iter_mut())
            .enumerate()
            .for_each(|(k, (normals, owed))| {
                if !*owed || stop.load(Ordering::Relaxed) {
                    return;
                }
                let mut faces = FaceCache::new(positions, triangles);
                let mut sums = [[0.0f32; NORMALISE_BATCH]; 3];
                for (b, batch) in normals.chunks_mut(NORMALISE_BATCH).enumerate() {
                    let first = k * NORMALS_PIECE + b * NORMALISE_BATCH;
                    for (j, v) in (first..first + batch.len()).enumerate() {
                        let g = group_of.get(v).map_or(v, |&g| g as usize);
                        let sum = faces.group_sum(adjacency, g);
                        (sums[0][j], sums[1][j], sums[2][j]) = (sum.x, sum.y, sum.z);
                    }
                    normalise_into(&sums, batch);
                }
                *owed = false;
            });
    }

    /// The normals that depend on `moved` vertices: the groups of every triangle touching
    /// them. A stroke computes this once and reuses it for every drag update.
    ///
    /// The groups and triangles come out ascending, whichever thread found them first. Its
    /// maps over all groups and triangles are zeroed bits, of which only the pages the region
    /// writes cost anything (a map filled with a marker cost ~80 ms at 10M vertices).
    pub fn normal_region(&self, moved: &[u32]) -> NormalRegion {
        let triangles = self.triangles.as_slice();
        // every group with a triangle that touches a moved vertex's group, as bits (in
        // parallel: at 10M vertices a 1% stroke's region took ~11 ms on one thread)
        let reached = AtomicBits::new(self.num_groups());
        let groups = reached
            .mark(moved, REGION_TASK, |&v, marker| {
                for &t in self.group_triangles.row(self.group(v) as usize) {
                    for w in triangles[t as usize] {
                        marker.set(self.group(w) as usize);
                    }
                }
            })
            .ones(0);
        drop(reached);
        let vertices = groups
            .par_iter()
            .flat_map_iter(|&g| self.members(g))
            .collect();
        // each triangle around the region once (ascending), and per group the places of its
        // triangles in that list
        let around = AtomicBits::new(self.triangles.len());
        let marked = around.mark(&groups, REGION_TASK, |&g, marker| {
            for &t in self.group_triangles.row(g as usize) {
                marker.set(t as usize);
            }
        });
        let (triangles, ranks) = marked.ones_ranked();
        let mut slot_starts = Vec::with_capacity(groups.len() + 1);
        slot_starts.push(0);
        for &g in &groups {
            let len = self.group_triangles.row(g as usize).len() as u32;
            slot_starts.push(slot_starts[slot_starts.len() - 1] + len);
        }
        // the slots of each task's groups into their own part of one array
        let mut slots = vec![0u32; slot_starts[groups.len()] as usize];
        let mut parts = Vec::with_capacity(groups.len().div_ceil(REGION_TASK));
        let mut rest = slots.as_mut_slice();
        for (k, chunk) in groups.chunks(REGION_TASK).enumerate() {
            let end = slot_starts[(k * REGION_TASK + chunk.len()).min(groups.len())];
            let start = slot_starts[k * REGION_TASK];
            let (part, tail) = rest.split_at_mut((end - start) as usize);
            parts.push((chunk, part));
            rest = tail;
        }
        parts.into_par_iter().for_each(|(chunk, part)| {
            let rows = chunk
                .iter()
                .flat_map(|&g| self.group_triangles.row(g as usize));
            for (slot, &t) in part.iter_mut().zip(rows) {
                *slot = ranks.rank(t as usize);
            }
        });
        NormalRegion {
            groups,
            vertices,
            triangles,
            slot_starts,
            slots,
        }
    }

    /// Recomputes the normals of `region` (in parallel): each triangle's area-weighted normal
    /// once, then each group's sum (in the same order as [`Self::recompute_all_normals`], so
    /// the result is the same to the bit).
    pub fn update_normals_in(&mut self, region: &NormalRegion) {
        // the slice once, not per triangle (a view of a file's buffer derefs with a check)
        let triangles = self.triangles.as_slice();
        let face: Vec<Vec3> = region
            .triangles
            .par_iter()
            .map(|&t| {
                let [a, b, c] = corners(&self.positions, triangles[t as usize]);
                (b - a).cross(c - a)
            })
            .collect();
        let normals: Vec<Option<Vec3>> = region
            .slot_starts
            .par_windows(2)
            .map(|w| {
                let mut sum = Vec3::ZERO;
                for &s in &region.slots[w[0] as usize..w[1] as usize] {
                    sum += face[s as usize];
                }
                sum.try_normalize()
            })
            .collect();
        for (&g, n) in region.groups.iter().zip(normals) {
            if let Some(n) = n {
                if self.group_of.is_empty() {
                    self.normals[g as usize] = n;
                } else {
                    for &v in self.group_members.row(g as usize) {
                        self.normals[v as usize] = n;
                    }
                }
            }
        }
    }

    /// Recomputes the normals that depend on `moved` vertices (sorted): all at once past
    /// 1/[`DENSE_FRACTION`] of the set (see [`Geometry::update_set_normals`]), else a region's.
    pub fn update_normals_after(&mut self, moved: &[u32]) -> Rewritten {
        self.update_normals_after_listing(moved.len(), || Cow::Borrowed(moved))
    }

    /// [`Self::update_normals_after`] for `count` moved vertices that `list` gives (sorted)
    /// only when the update is a region's: a far field moves nearly every vertex of a large
    /// mesh, and listing 10M of them only to recompute everything cost 40 MB and a pass.
    pub fn update_normals_after_listing<'m>(
        &mut self,
        count: usize,
        list: impl FnOnce() -> Cow<'m, [u32]>,
    ) -> Rewritten {
        if count == 0 {
            Rewritten::Nothing
        } else if self.is_dense(count) {
            self.recompute_all_normals();
            Rewritten::All
        } else {
            let region = self.normal_region(&list());
            self.update_normals_in(&region);
            Rewritten::Vertices(region.vertices)
        }
    }

    /// Whether `moved` vertices are enough to recompute all the normals at once rather than
    /// a region's (see [`Geometry::update_set_normals`]).
    pub fn is_dense(&self, moved: usize) -> bool {
        moved >= self.positions.len() / DENSE_FRACTION
    }

    /// Moves out everything a stroke's end needs (positions, normals, triangles, normal
    /// groups), leaving the loaded positions and the mask, which the window still reads while
    /// the end runs on another thread. [`Self::put_back`] undoes it. No array is copied.
    pub(crate) fn take_out(&mut self) -> VertexSet {
        VertexSet {
            positions: std::mem::take(&mut self.positions),
            original: SharedArray::default(),
            normals: std::mem::take(&mut self.normals),
            triangles: std::mem::take(&mut self.triangles),
            mask: Vec::new(),
            group_of: std::mem::take(&mut self.group_of),
            group_members: std::mem::take(&mut self.group_members),
            group_triangles: std::mem::take(&mut self.group_triangles),
        }
    }

    /// Puts back what [`Self::take_out`] took (with its changes).
    pub(crate) fn put_back(&mut self, mut taken: VertexSet) {
        taken.original = std::mem::take(&mut self.original);
        taken.mask = std::mem::take(&mut self.mask);
        *self = taken;
    }

    /// Recomputes the normals that depend on `moved` vertices; returns the vertices whose
    /// normal may have changed.
    pub fn update_normals(&mut self, moved: &[u32]) -> Vec<u32> {
        let region = self.normal_region(moved);
        self.update_normals_in(&region);
        region.vertices
    }
}

/// Which normals of a set a change rewrote (see [`VertexSet::update_normals_after`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Rewritten {
    /// None.
    Nothing,
    /// Every one.
    All,
    /// None, though every position may have changed: the normals were left as they were,
    /// to be recomputed after (see [`super::stroke::Ending::leaving_far_normals`]).
    PositionsOnly,
    /// Those of these vertices.
    Vertices(Vec<u32>),
}

/// The normal groups (and their vertices) that a set of moved vertices affects.
#[derive(Debug, Clone, Default)]
pub struct NormalRegion {
    groups: Vec<u32>,
    /// Every vertex whose normal the region rewrites.
    pub vertices: Vec<u32>,
    /// The triangles around the groups, each once.
    triangles: Vec<u32>,
    /// Group k's triangles are `slots[slot_starts[k]..slot_starts[k + 1]]` (into `triangles`).
    slot_starts: Vec<u32>,
    slots: Vec<u32>,
}

impl NormalRegion {
    /// The set's triangles with a corner among [`Self::vertices`], ascending, each once.
    pub fn triangles(&self) -> &[u32] {
        &self.triangles
    }
}

/// A placement of a set's triangles in the world.
#[derive(Debug, Clone)]
pub struct Instance {
    /// Which vertex set.
    pub set: usize,
    /// Local → world.
    pub world_from_local: Mat4,
    /// World → local (the inverse, kept so strokes can map edits back).
    pub local_from_world: Mat4,
    /// The instance's triangles: a range of `sets[set].triangles`.
    pub triangles: Range<usize>,
    /// Index of this instance's first vertex in the world arrays: it has all of its set's,
    /// shared with the other instances of the same set and placement.
    pub world_offset: u32,
    /// A name for messages and `info` (node and primitive).
    pub label: String,
}

impl Instance {
    fn normal_matrix(&self) -> Mat3 {
        Mat3::from_mat4(self.world_from_local).inverse().transpose()
    }
}

/// Sorted indices as ranges; a hole of at most `gap` indices is bridged (so one upload covers
/// both sides).
pub fn merge_runs(sorted: &[u32], gap: u32) -> Vec<Range<u32>> {
    let mut runs: Vec<Range<u32>> = Vec::new();
    for &i in sorted {
        match runs.last_mut() {
            Some(r) if i <= r.end.saturating_add(gap) => r.end = r.end.max(i + 1),
            _ => runs.push(i..i + 1),
        }
    }
    runs
}

/// The vertices of `runs` as ascending runs, each vertex once: runs that overlap or touch
/// become one.
pub fn union_of_runs(mut runs: Vec<Range<u32>>) -> Vec<Range<u32>> {
    runs.sort_unstable_by_key(|r| r.start);
    runs.dedup_by(|next, run| {
        let joins = next.start <= run.end;
        if joins {
            run.end = run.end.max(next.end);
        }
        joins
    });
    runs
}

/// A material as the viewport draws it: the file's name for it and its base colour.
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    /// The material's name in the file (empty when it had none).
    pub name: String,
    /// Linear RGBA (glTF `baseColorFactor`, OBJ `Kd`); textures are not drawn.
    pub base_color: [f32; 4],
}

impl Surface {
    /// The colour of surfaces whose file names no material: a light clay.
    pub const CLAY: [f32; 4] = [0.57, 0.51, 0.45, 1.0];

    /// A named surface in the default colour.
    pub fn clay(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            base_color: Self::CLAY,
        }
    }
}

/// All sets and instances, and the concatenated world-space mesh.
#[derive(Debug, Clone, Default)]
pub struct Geometry {
    /// The position arrays.
    pub sets: Vec<VertexSet>,
    /// Their placements.
    pub instances: Vec<Instance>,
    /// World positions of every instance's vertices. Shared, so that a reader on another
    /// thread (the viewport's layout worker) needs no copy: a write clones them only while
    /// such a reader still holds them (see [`Self::refresh_instance`]).
    pub world_positions: Arc<Vec<Vec3>>,
    /// World normals, same indexing.
    pub world_normals: Vec<Vec3>,
    /// World triangles (indices into the world arrays): the set's own array when the world
    /// draws one set's triangles once, in order, at offset 0 (most files).
    pub world_triangles: SharedArray<[u32; 3]>,
    /// Instance of each world triangle.
    pub triangle_instance: PerTriangle,
    /// The materials (at least one).
    pub surfaces: Vec<Surface>,
    /// Surface of each world triangle (an index into `surfaces`).
    pub triangle_surface: PerTriangle,
}

impl Geometry {
    /// Lays out the world mesh for `sets` placed by `instances` (whose `world_offset` is
    /// assigned here).
    pub fn new(sets: Vec<VertexSet>, mut instances: Vec<Instance>) -> Self {
        // Instances with the same set and placement (a mesh's primitives sharing one POSITION
        // accessor) share their world vertices: one surface, not one copy per material.
        let mut offset = 0u32;
        let mut placed: HashMap<(usize, [u32; 16]), u32> = HashMap::new();
        for inst in &mut instances {
            let key = (
                inst.set,
                inst.world_from_local.to_cols_array().map(f32::to_bits),
            );
            inst.world_offset = *placed.entry(key).or_insert_with(|| {
                let at = offset;
                offset += sets[inst.set].positions.len() as u32;
                at
            });
        }
        let triangle_instance = instances
            .iter()
            .enumerate()
            .flat_map(|(i, inst)| std::iter::repeat_n(i as u32, inst.triangles.len()))
            .collect();
        let world_triangles = Self::lay_out_triangles(&sets, &instances);
        let mut geometry = Self {
            surfaces: vec![Surface::clay("")],
            triangle_surface: PerTriangle::uniform(0, world_triangles.len()),
            world_positions: Arc::new(vec![Vec3::ZERO; offset as usize]),
            world_normals: vec![Vec3::Z; offset as usize],
            sets,
            instances,
            world_triangles,
            triangle_instance,
        };
        for i in 0..geometry.instances.len() {
            geometry.refresh_instance(i, None);
        }
        geometry
    }

    /// The world triangles: each instance's triangles shifted to its world offset, in instance
    /// order. When that is one set's whole list unchanged (its instances at offset 0 covering
    /// it in order), the set's array itself.
    fn lay_out_triangles(sets: &[VertexSet], instances: &[Instance]) -> SharedArray<[u32; 3]> {
        if let Some(first) = instances.first() {
            let list = &sets[first.set].triangles;
            let mut next = 0;
            let covers = instances.iter().all(|inst| {
                let fits =
                    inst.set == first.set && inst.world_offset == 0 && inst.triangles.start == next;
                next = inst.triangles.end;
                fits
            }) && next == list.len();
            if covers {
                return list.clone();
            }
        }
        let mut world = Vec::with_capacity(instances.iter().map(|i| i.triangles.len()).sum());
        for inst in instances {
            let shift = inst.world_offset;
            world.extend(
                sets[inst.set].triangles[inst.triangles.clone()]
                    .iter()
                    .map(|tri| tri.map(|v| v + shift)),
            );
        }
        world.into()
    }

    /// Sets the materials: `surface_of(instance, triangle of its set)` names each world
    /// triangle's surface. Out-of-range indices fall back to a clay surface appended here, so a
    /// bad material reference in a file never stops it from loading.
    pub fn set_surfaces(
        &mut self,
        mut surfaces: Vec<Surface>,
        surface_of: impl Fn(usize, usize) -> Option<u32>,
    ) {
        let fallback = surfaces.len() as u32;
        let mut used_fallback = false;
        let mut out = Vec::new();
        for (i, inst) in self.instances.iter().enumerate() {
            for t in inst.triangles.clone() {
                let s = surface_of(i, t).filter(|&s| (s as usize) < surfaces.len());
                used_fallback |= s.is_none();
                out.push(s.unwrap_or(fallback));
            }
        }
        if used_fallback || surfaces.is_empty() {
            surfaces.push(Surface::clay(""));
        }
        self.surfaces = surfaces;
        self.triangle_surface = out.into_iter().collect();
    }

    /// [`Self::refresh_instance`] of every vertex's position, not its normal.
    fn refresh_instance_positions(&mut self, i: usize) {
        let inst = &self.instances[i];
        let set = &self.sets[inst.set];
        let m = inst.world_from_local;
        let off = inst.world_offset as usize;
        let n = set.positions.len();
        let world_p = &mut Arc::make_mut(&mut self.world_positions)[off..off + n];
        if m == Mat4::IDENTITY {
            par_copy(world_p, &set.positions);
        } else {
            world_p
                .par_iter_mut()
                .zip(&set.positions)
                .for_each(|(w, &p)| *w = m.transform_point3(p));
        }
    }

    /// Recomputes instance `i`'s world positions and normals from its set (all vertices, or
    /// only `vertices`).
    pub fn refresh_instance(&mut self, i: usize, vertices: Option<&[u32]>) {
        let inst = &self.instances[i];
        let set = &self.sets[inst.set];
        let m = inst.world_from_local;
        let nm = inst.normal_matrix();
        let identity = m == Mat4::IDENTITY;
        let off = inst.world_offset as usize;
        let n = set.positions.len();
        // a copy only if a reader still holds the positions (it should have let go first)
        let world_p = &mut Arc::make_mut(&mut self.world_positions)[off..off + n];
        let world_n = &mut self.world_normals[off..off + n];
        let map = |v: usize, wp: &mut Vec3, wn: &mut Vec3| {
            if identity {
                *wp = set.positions[v];
                *wn = set.normals[v];
            } else {
                *wp = m.transform_point3(set.positions[v]);
                *wn = (nm * set.normals[v]).normalize_or_zero();
            }
        };
        match vertices {
            None => world_p
                .par_iter_mut()
                .zip(world_n.par_iter_mut())
                .enumerate()
                .for_each(|(v, (wp, wn))| map(v, wp, wn)),
            Some(vs) => {
                for &v in vs {
                    let v = v as usize;
                    map(v, &mut world_p[v], &mut world_n[v]);
                }
            }
        }
    }

    /// Refreshes the normals (not the positions) of every world copy of `set` at the vertices
    /// of the pieces of [`NORMALS_PIECE`] that `pieces` marks: the same operations as
    /// [`Self::refresh_instance`]. Returns the world vertices rewritten, as sorted runs.
    pub fn refresh_set_normals(&mut self, set: usize, pieces: &[bool]) -> Vec<Range<u32>> {
        let n = self.sets[set].normals.len();
        let ranges: Vec<Range<usize>> = pieces
            .iter()
            .enumerate()
            .filter(|&(_, &marked)| marked)
            .map(|(k, _)| k * NORMALS_PIECE..((k + 1) * NORMALS_PIECE).min(n))
            .filter(|r| !r.is_empty())
            .collect();
        let mut runs = Vec::new();
        for i in self.world_copies(set) {
            let inst = &self.instances[i];
            let (m, nm) = (inst.world_from_local, inst.normal_matrix());
            let off = inst.world_offset as usize;
            let local = &self.sets[set].normals;
            let world = &mut self.world_normals[off..off + n];
            for r in &ranges {
                let (from, to) = (&local[r.clone()], &mut world[r.clone()]);
                if m == Mat4::IDENTITY {
                    par_copy(to, from);
                } else {
                    to.par_iter_mut()
                        .zip(from)
                        .for_each(|(w, &l)| *w = (nm * l).normalize_or_zero());
                }
                runs.push((off + r.start) as u32..(off + r.end) as u32);
            }
        }
        // neighbouring pieces as one run
        union_of_runs(runs)
    }

    /// Recomputes the normals of `set` that depend on its `moved` vertices and refreshes its
    /// world copies; returns the world vertices rewritten, as sorted runs (holes of at most
    /// `gap` bridged). Past a quarter of the set, all normals at once: a slowly decaying
    /// kernel's far field moves every vertex a little, and building the region of a whole
    /// mesh costs several times the parallel pass over it (measured at 1M vertices: 100 ms
    /// against ~15 ms), which gives the same bits.
    pub fn update_set_normals(&mut self, set: usize, moved: &[u32], gap: u32) -> Vec<Range<u32>> {
        let rewritten = self.sets[set].update_normals_after(moved);
        self.refresh_rewritten(set, &rewritten, gap)
    }

    /// Refreshes the world copies of `set` where its normals were `rewritten` (their
    /// positions with them); returns the world vertices rewritten, as sorted runs.
    pub fn refresh_rewritten(
        &mut self,
        set: usize,
        rewritten: &Rewritten,
        gap: u32,
    ) -> Vec<Range<u32>> {
        match rewritten {
            Rewritten::Nothing => Vec::new(),
            Rewritten::All => {
                self.refresh_set_at(set, None);
                self.world_runs_all(set)
            }
            Rewritten::PositionsOnly => {
                for i in self.world_copies(set) {
                    self.refresh_instance_positions(i);
                }
                self.world_runs_all(set)
            }
            Rewritten::Vertices(vertices) => {
                self.refresh_set(set, vertices);
                self.world_runs(set, vertices, gap)
            }
        }
    }

    /// Whether `moved` vertices of `set` are enough to recompute all its normals at once
    /// rather than a region's (see [`Self::update_set_normals`]).
    pub fn is_dense(&self, set: usize, moved: usize) -> bool {
        self.sets[set].is_dense(moved)
    }

    /// Recomputes every normal of `set` and refreshes its world copies; returns their runs.
    pub fn update_all_set_normals(&mut self, set: usize) -> Vec<Range<u32>> {
        self.sets[set].recompute_all_normals();
        self.refresh_set_at(set, None);
        self.world_runs_all(set)
    }

    /// Refreshes every instance of `set` at `vertices` (once per distinct world copy).
    pub fn refresh_set(&mut self, set: usize, vertices: &[u32]) {
        self.refresh_set_at(set, Some(vertices));
    }

    /// Refreshes every instance of `set` at `vertices`, or at all of them with `None`.
    pub fn refresh_set_at(&mut self, set: usize, vertices: Option<&[u32]>) {
        for i in self.world_copies(set) {
            self.refresh_instance(i, vertices);
        }
    }

    /// One instance of `set` per distinct world copy (instances sharing a copy share its
    /// offset): those whose copies a refresh of the set rewrites.
    fn world_copies(&self, set: usize) -> Vec<usize> {
        let mut offsets = Vec::new();
        (0..self.instances.len())
            .filter(|&i| {
                let inst = &self.instances[i];
                let first = inst.set == set && !offsets.contains(&inst.world_offset);
                if first {
                    offsets.push(inst.world_offset);
                }
                first
            })
            .collect()
    }

    /// The world vertices of every instance of `set`, as sorted runs: one per distinct world
    /// copy (instances sharing a copy share its offset; copies never overlap).
    pub fn world_runs_all(&self, set: usize) -> Vec<Range<u32>> {
        let n = self.sets[set].positions.len() as u32;
        let mut runs: Vec<Range<u32>> = self
            .instances
            .iter()
            .filter(|inst| inst.set == set)
            .map(|inst| inst.world_offset..inst.world_offset + n)
            .collect();
        runs.sort_unstable_by_key(|r| r.start);
        runs.dedup();
        runs
    }

    /// [`Self::world_original_positions`] without a copy where the world is one set placed
    /// in place (most files): that set's `original` itself, the bits the world copy was
    /// made from (see [`Self::refresh_instance`]). At 10M vertices that saves 120 MB.
    pub fn world_original(&self) -> SharedArray<Vec3> {
        match self.instances.as_slice() {
            [inst]
                if inst.world_offset == 0
                    && inst.world_from_local == Mat4::IDENTITY
                    && self.sets[inst.set].original.len() == self.world_positions.len() =>
            {
                self.sets[inst.set].original.clone()
            }
            _ => self.world_original_positions().into(),
        }
    }

    /// World positions as loaded (each instance's set's `original`, placed): what the
    /// displacement heat map measures against.
    pub fn world_original_positions(&self) -> Vec<Vec3> {
        let mut out = vec![Vec3::ZERO; self.world_positions.len()];
        for inst in &self.instances {
            let set = &self.sets[inst.set];
            let off = inst.world_offset as usize;
            let m = inst.world_from_local;
            let out = &mut out[off..off + set.original.len()];
            if m == Mat4::IDENTITY {
                // as the world copy is made: the bits themselves
                out.copy_from_slice(&set.original);
            } else {
                out.par_iter_mut()
                    .zip(&set.original)
                    .for_each(|(w, &p)| *w = m.transform_point3(p));
            }
        }
        out
    }

    /// The world vertices of every instance of `set` at `vertices`, as sorted runs (bridging
    /// holes of at most `gap`; see [`merge_runs`]).
    pub fn world_runs(&self, set: usize, vertices: &[u32], gap: u32) -> Vec<Range<u32>> {
        let mut world: Vec<u32> = self
            .instances
            .iter()
            .filter(|inst| inst.set == set)
            .flat_map(|inst| vertices.iter().map(move |&v| inst.world_offset + v))
            .collect();
        world.sort_unstable();
        world.dedup();
        merge_runs(&world, gap)
    }

    /// Number of world vertices.
    pub fn num_world_vertices(&self) -> usize {
        self.world_positions.len()
    }

    /// World-space bounds (min, max) of all instances.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut it = self
            .world_triangles
            .iter()
            .flatten()
            .map(|&v| self.world_positions[v as usize]);
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| (lo.min(p), hi.max(p))))
    }

    /// Whether any set has edits.
    pub fn any_edited(&self) -> bool {
        self.sets.iter().any(VertexSet::any_edited)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    fn quad() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        (
            vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            vec![[0, 1, 2], [0, 2, 3]],
        )
    }

    /// An `n` × `n` grid of vertices at heights `z(i, j)`, two triangles per cell.
    fn bumpy_grid(n: u32, z: impl Fn(u32, u32) -> f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        for j in 0..n {
            for i in 0..n {
                p.push(Vec3::new(i as f32, j as f32, z(i, j)));
            }
        }
        let mut t = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = j * n + i;
                t.push([a, a + 1, a + n + 1]);
                t.push([a, a + n + 1, a + n]);
            }
        }
        (p, t)
    }

    #[test]
    fn normals_are_area_weighted_and_unit() {
        let (p, t) = quad();
        let set = VertexSet::new(p, t, None);
        for n in &set.normals {
            assert!((*n - Vec3::Z).length() < 1e-6);
        }
    }

    /// The full recompute normalises in batches: a vertex whose triangles all collapsed keeps
    /// the normal it had, wherever it falls in a batch, and every normal has the bits of the
    /// regional update (which normalises vertex by vertex).
    #[test]
    fn collapsed_vertices_keep_their_normals_in_a_full_recompute() {
        // 144 vertices: two whole batches and part of a third
        let (p, t) = bumpy_grid(12, |i, j| ((i * 7 + j * 3) % 5) as f32 * 0.1);
        assert!(p.len() > 2 * NORMALISE_BATCH && p.len() % NORMALISE_BATCH != 0);
        let mut set = VertexSet::new(p.clone(), t, None);
        let loaded = set.normals.clone();
        // rows 4 to 7 (vertices 48..96, across the batch boundary at 64) onto one point: rows
        // 5 and 6 have only collapsed triangles, rows 4 and 7 some whole ones
        for q in &mut set.positions[48..96] {
            *q = Vec3::new(3.0, 5.0, 0.0);
        }
        let mut regional = set.clone();
        set.recompute_all_normals();
        let every: Vec<u32> = (0..p.len() as u32).collect();
        let region = regional.normal_region(&every);
        regional.update_normals_in(&region);
        let all_bits = |s: &VertexSet| s.normals.iter().map(|&n| bits(n)).collect::<Vec<_>>();
        assert_eq!(all_bits(&set), all_bits(&regional));
        for (v, (n, was)) in set.normals.iter().zip(&loaded).enumerate() {
            if (60..84).contains(&v) {
                assert_eq!(bits(*n), bits(*was), "vertex {v} kept");
            } else {
                assert!((n.length() - 1.0).abs() < 1e-6, "vertex {v} unit");
            }
        }
        // and the collapse changed the normals of the rows beside it
        assert_ne!(bits(set.normals[50]), bits(loaded[50]));
    }

    #[test]
    fn incremental_normals_match_a_full_recompute() {
        let (p, t) = bumpy_grid(12, |i, j| ((i * 7 + j * 3) % 5) as f32 * 0.1);
        let mut set = VertexSet::new(p, t, None);
        let moved = [17u32, 18, 40];
        for &v in &moved {
            set.positions[v as usize].z += 0.7;
        }
        set.update_normals(&moved);
        let mut full = set.clone();
        full.recompute_all_normals();
        assert_eq!(set.normals, full.normals);
    }

    /// A region found in parallel (many tasks of moved vertices and of groups, on a mesh
    /// with a seam, so with stored groups): its vertices are exactly those of the groups a
    /// triangle joins to a moved vertex's group, ascending by group, and its normals are a
    /// full recompute's to the bit.
    #[test]
    fn a_region_found_in_parallel_is_the_whole_neighbourhood_and_exact() {
        let n = 160u32;
        let (mut p, t) = bumpy_grid(n, |i, j| ((i * 7 + j * 3) % 5) as f32 * 0.1);
        // a seam down column 80: the right half's triangles use copies of its vertices
        let copies: Vec<u32> = (0..n)
            .map(|j| {
                p.push(p[(j * n + 80) as usize]);
                p.len() as u32 - 1
            })
            .collect();
        let t: Vec<[u32; 3]> = t
            .iter()
            .map(|tri| {
                let right = tri.iter().all(|&c| c % n >= 80);
                tri.map(|c| {
                    if c % n == 80 && right {
                        copies[(c / n) as usize]
                    } else {
                        c
                    }
                })
            })
            .collect();
        let mut set = VertexSet::new(p, t.clone(), None);
        assert!(!set.group_of.is_empty());
        // ~9000 moved vertices across the seam: several tasks of vertices and of groups
        let mut moved: Vec<u32> = (10..110)
            .flat_map(|j| (30..120).map(move |i| j * n + i))
            .chain(copies[10..110].iter().copied())
            .collect();
        moved.sort_unstable();
        assert!(moved.len() > 2 * REGION_TASK);
        for &v in &moved {
            set.positions[v as usize].z += 0.3 + (v % 7) as f32 * 0.01;
        }
        let region = set.normal_region(&moved);
        // the expected neighbourhood, by brute force over the triangles
        let moved_groups: HashSet<u32> = moved.iter().map(|&v| set.group(v)).collect();
        let mut near_groups: Vec<u32> = t
            .iter()
            .filter(|tri| tri.iter().any(|&c| moved_groups.contains(&set.group(c))))
            .flatten()
            .map(|&c| set.group(c))
            .collect();
        near_groups.sort_unstable();
        near_groups.dedup();
        assert_eq!(region.groups, near_groups);
        let want: Vec<u32> = near_groups.iter().flat_map(|&g| set.members(g)).collect();
        assert_eq!(region.vertices, want);
        set.update_normals_in(&region);
        let mut full = set.clone();
        full.recompute_all_normals();
        assert_eq!(set.normals, full.normals);
    }

    /// A mesh of more triangles than the face cache holds, in an order that scatters each
    /// vertex's triangles (so cached faces are evicted and computed again, across the
    /// parallel tasks too): the normals are each vertex's sum of its triangles' cross
    /// products in ascending triangle order, computed here directly, to the bit.
    #[test]
    fn full_normals_past_the_face_cache_are_the_direct_sums_to_the_bit() {
        let n = 300u32;
        let (p, mut t) = bumpy_grid(n, |i, j| ((i * 13 + j * 7) % 9) as f32 * 0.15);
        // a fixed scatter of the triangle order: a stride coprime to the count
        let len = t.len();
        assert!(len > 4 * FACE_CACHE && p.len() > NORMALS_PIECE);
        let stride = (0..)
            .map(|k| 7919 + k)
            .find(|s| gcd(*s, len) == 1)
            .unwrap_or(1);
        t = (0..len).map(|k| t[k * stride % len]).collect();
        let mut around = vec![Vec::new(); p.len()];
        for (k, tri) in t.iter().enumerate() {
            for &c in tri {
                around[c as usize].push(k);
            }
        }
        let set = VertexSet::new(p.clone(), t.clone(), None);
        for (v, got) in set.normals.iter().enumerate() {
            let mut sum = Vec3::ZERO;
            for &k in &around[v] {
                let [a, b, c] = t[k].map(|i| p[i as usize]);
                sum += (b - a).cross(c - a);
            }
            assert_eq!(got.to_array(), sum.normalize().to_array(), "vertex {v}");
        }
    }

    /// Owed pieces are recomputed to the bits of a full recompute and their marks cleared;
    /// the others keep their normals as they were, to the bit; a stop set before the start
    /// recomputes nothing and leaves every mark; a world copy refreshed at the done pieces
    /// gets their normals (placed by its transform) and nothing else.
    #[test]
    fn owed_normal_pieces_are_recomputed_exactly_and_the_others_kept() {
        let n = 400u32;
        let (p, t) = bumpy_grid(n, |i, j| ((i * 5 + j * 11) % 7) as f32 * 0.2);
        let before = VertexSet::new(p.clone(), t.clone(), None);
        // the positions move everywhere (a far field), the normals stay stale
        let mut set = before.clone();
        for (v, q) in set.positions.iter_mut().enumerate() {
            q.z += (v % 13) as f32 * 0.01;
        }
        let mut exact = set.clone();
        exact.recompute_all_normals();
        let pieces = set.num_normal_pieces();
        assert_eq!(pieces, (n * n) as usize / NORMALS_PIECE + 1);
        assert!(pieces >= 3 && exact.normals != before.normals);

        let mut stopped = set.clone();
        let mut owed = vec![true; pieces];
        stopped.recompute_owed_normals(&mut owed, &AtomicBool::new(true));
        assert_eq!(owed, vec![true; pieces], "nothing done once stopped");
        assert_eq!(stopped.normals, before.normals);

        let mut owed: Vec<bool> = (0..pieces).map(|k| k % 2 == 0).collect();
        let marked = owed.clone();
        set.recompute_owed_normals(&mut owed, &AtomicBool::new(false));
        assert_eq!(owed, vec![false; pieces], "every owed piece done");
        for (v, got) in set.normals.iter().enumerate() {
            let want = if marked[v / NORMALS_PIECE] {
                exact.normals[v]
            } else {
                before.normals[v]
            };
            assert_eq!(bits(*got), bits(want), "vertex {v}");
        }

        // placed by a rotation: the world copy's normals at the done pieces, nothing else
        let world_from_local = Mat4::from_rotation_z(0.7);
        let mut g = Geometry::new(
            vec![set.clone()],
            vec![Instance {
                set: 0,
                world_from_local,
                local_from_world: world_from_local.inverse(),
                triangles: 0..t.len(),
                world_offset: 0,
                label: "grid".into(),
            }],
        );
        let shown = g.world_normals.clone();
        g.sets[0].normals = exact.normals.clone();
        let runs = g.refresh_set_normals(0, &marked);
        let want: Vec<Range<u32>> = (0..pieces)
            .filter(|&k| marked[k])
            .map(|k| (k * NORMALS_PIECE) as u32..((k + 1) * NORMALS_PIECE).min(p.len()) as u32)
            .collect();
        assert_eq!(runs, want);
        let nm = Mat3::from_mat4(world_from_local).inverse().transpose();
        for v in 0..p.len() {
            let want = if marked[v / NORMALS_PIECE] {
                (nm * exact.normals[v]).normalize_or_zero()
            } else {
                shown[v]
            };
            assert_eq!(bits(g.world_normals[v]), bits(want), "world vertex {v}");
        }
    }

    fn gcd(a: usize, b: usize) -> usize {
        if b == 0 { a } else { gcd(b, a % b) }
    }

    /// Without shared vertices the groups are not stored at all, and the normals are still
    /// each vertex's own area-weighted sum, computed here directly from the triangles; with
    /// a seam (one vertex doubled) the map is kept and both copies get their joint sum.
    #[test]
    fn normals_without_stored_groups_are_the_area_weighted_sums() {
        let n = 9u32;
        let (p, t) = bumpy_grid(n, |i, j| ((i * 5 + j * 7) % 4) as f32 * 0.2);
        let direct = |p: &[Vec3], t: &[[u32; 3]], same: &dyn Fn(usize) -> Vec<usize>| {
            (0..p.len())
                .map(|v| {
                    let mut sum = Vec3::ZERO;
                    for tri in t {
                        if tri.iter().any(|&c| same(v).contains(&(c as usize))) {
                            let [a, b, c] = tri.map(|i| p[i as usize]);
                            sum += (b - a).cross(c - a);
                        }
                    }
                    sum.normalize()
                })
                .collect::<Vec<_>>()
        };
        let set = VertexSet::new(p.clone(), t.clone(), None);
        assert!(set.group_of.is_empty() && set.num_groups() == p.len());
        for (got, want) in set.normals.iter().zip(direct(&p, &t, &|v| vec![v])) {
            assert!((*got - want).length() < 1e-6, "{got} vs {want}");
        }
        // a seam: vertex 40 doubled as a new last vertex, which the right half's triangles use
        let mut p2 = p.clone();
        p2.push(p[40]);
        let last = p2.len() as u32 - 1;
        let t2: Vec<[u32; 3]> = t
            .iter()
            .map(|tri| {
                let right = tri.iter().all(|&c| c % n >= 4);
                tri.map(|c| if c == 40 && right { last } else { c })
            })
            .collect();
        let seam = VertexSet::new(p2.clone(), t2.clone(), None);
        assert!(!seam.group_of.is_empty());
        let both = |v: usize| {
            if v == 40 || v == last as usize {
                vec![40, last as usize]
            } else {
                vec![v]
            }
        };
        for (got, want) in seam.normals.iter().zip(direct(&p2, &t2, &both)) {
            assert!((*got - want).length() < 1e-6, "{got} vs {want}");
        }
        assert_eq!(seam.normals[40], seam.normals[last as usize]);
    }

    /// The sort-based numbering gives exactly what numbering first occurrences in a hash map
    /// of the bits gives: many coincident vertices, signed zeros and NaN payloads kept apart,
    /// with and without loaded normals.
    #[test]
    fn groups_are_numbered_as_first_occurrences_of_the_bits() {
        let values = [
            0.0,
            -0.0,
            1.0,
            0.5,
            f32::from_bits(0x7fc0_0001),
            f32::from_bits(0x7fc0_0002),
        ];
        let mut seed = 12345u64;
        let mut pick = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            values[(seed % values.len() as u64) as usize]
        };
        let positions: Vec<Vec3> = (0..3000)
            .map(|_| Vec3::new(pick(), pick(), pick()))
            .collect();
        let normals: Vec<Vec3> = (0..3000).map(|_| Vec3::new(pick(), 0.0, 0.0)).collect();
        for loaded in [None, Some(&normals[..])] {
            let mut seen: HashMap<([u32; 3], [u32; 3]), u32> = HashMap::new();
            let want: Vec<u32> = (0..positions.len())
                .map(|v| {
                    let m = loaded.map_or([0; 3], |ns| bits(ns[v]));
                    let next = seen.len() as u32;
                    *seen.entry((bits(positions[v]), m)).or_insert(next)
                })
                .collect();
            let (got, count) = number_groups(&positions, loaded);
            assert_eq!(count, seen.len());
            assert_eq!(got, want);
        }
    }

    #[test]
    fn seams_stay_smooth_and_hard_edges_stay_hard() {
        // two vertices at one position with one loaded normal (a UV seam) share a normal;
        // with different loaded normals (a hard edge) they keep their own faces' normals.
        let p = vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::ZERO, Vec3::Z];
        let t = vec![[0, 1, 2], [3, 4, 1]];
        let seam = VertexSet::new(p.clone(), t.clone(), Some(&[Vec3::Y; 5]));
        assert_eq!(seam.normals[0], seam.normals[3]);
        let mut hard_normals = [Vec3::Y; 5];
        hard_normals[3] = Vec3::X;
        let hard = VertexSet::new(p, t, Some(&hard_normals));
        assert!((hard.normals[0] - Vec3::Z).length() < 1e-6);
        assert!((hard.normals[3].abs() - Vec3::Y).length() < 1e-6);
    }

    #[test]
    fn runs_cover_exactly_the_indices_up_to_the_gap() {
        assert_eq!(merge_runs(&[], 4), Vec::<Range<u32>>::new());
        assert_eq!(merge_runs(&[3, 4, 5, 9], 0), [3..6, 9..10]);
        assert_eq!(merge_runs(&[3, 4, 5, 9], 2), [3..6, 9..10]);
        assert_eq!(merge_runs(&[3, 4, 5, 9], 3), [Range { start: 3, end: 10 }]);
        assert_eq!(merge_runs(&[0, 0, 2], 0), [0..1, 2..3]);
    }

    /// Overlapping, touching, nested and repeated runs, in any order, become one each; a
    /// hole keeps them apart.
    #[test]
    fn a_union_of_runs_covers_each_vertex_once() {
        assert_eq!(union_of_runs(Vec::new()), Vec::<Range<u32>>::new());
        assert_eq!(union_of_runs(vec![9..12, 0..4, 4..6, 2..3]), [0..6, 9..12]);
        assert_eq!(
            union_of_runs(vec![5..8, 0..10, 5..8]),
            [Range { start: 0, end: 10 }]
        );
        assert_eq!(union_of_runs(vec![3..5, 6..7]), [3..5, 6..7]);
    }

    #[test]
    fn linked_instances_follow_their_set() {
        let (p, t) = quad();
        let set = VertexSet::new(p, t, None);
        let m = Mat4::from_translation(Vec3::new(5.0, 0.0, 0.0));
        let inst = |world_from_local: Mat4| Instance {
            set: 0,
            world_from_local,
            local_from_world: world_from_local.inverse(),
            triangles: 0..2,
            world_offset: 0,
            label: String::new(),
        };
        let mut g = Geometry::new(vec![set], vec![inst(Mat4::IDENTITY), inst(m)]);
        assert_eq!(g.triangle_surface, [0; 4]);
        let red = Surface {
            name: "red".into(),
            base_color: [1.0, 0.0, 0.0, 1.0],
        };
        // instance 1's second triangle names a material that does not exist
        g.set_surfaces(vec![red.clone()], |i, t| Some((i * t) as u32));
        assert_eq!(g.triangle_surface, [0, 0, 0, 1]);
        assert_eq!(g.surfaces, [red, Surface::clay("")]);
        assert_eq!(g.world_positions.len(), 8);
        assert_eq!(g.world_triangles.len(), 4);
        g.sets[0].positions[2].z = 1.0;
        g.refresh_set(0, &[2]);
        assert_eq!(g.world_positions[2], Vec3::new(1.0, 1.0, 1.0));
        assert_eq!(g.world_positions[6], Vec3::new(6.0, 1.0, 1.0));
        assert_eq!(g.world_runs(0, &[2], 0), [2..3, 6..7]);
        assert_eq!(g.world_original_positions()[6], Vec3::new(6.0, 1.0, 0.0));
    }
}
