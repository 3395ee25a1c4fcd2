//! Where a mirror image lands: the vertices bucketed in cubes a little over twice the pairing
//! tolerance, each cube found by hashing its key.
//!
//! The pairing asks, for every vertex and every flip, which vertex is nearest the vertex's
//! image within the tolerance. With cubes of the tolerance's side, sorted keys and a binary
//! search per cube, an image looked in 27 cubes, ~20 cache misses each where nearly every
//! vertex has a cube of its own: 6.8 s at 1M vertices and ~150 s at 10M for three mirror
//! axes, on the UI thread at the first mirrored stroke. Cubes of 2¼ tolerances put the ball
//! around an image in at most 2 × 2 × 2 of them, a hash finds each in about two misses, the
//! vertices are asked in cube order (neighbours' images are neighbours), and an image that
//! *is* a vertex (every pair of an exactly symmetric mesh) needs only its own cube: 2.0 s at
//! 1M, 18 s at 10M (the benchmark's sphere, whose pairs are near, not exact).
//!
//! It is the largest transient of a mirrored session (the pairing's phase was the 10M
//! benchmark's high-water mark, +560 MB), so it keeps 4 bytes a vertex and ~6 a cube: the
//! vertices sorted by cube, and a table of where each cube starts; a cube's key is its first
//! vertex's, computed again, and it ends where the key changes.

use super::same_point;
use glam::Vec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// An empty slot of the hash table.
const EMPTY: u32 = u32::MAX;

/// Cube side ÷ tolerance: the search box (`REACH` tolerances either side) is narrower than a
/// cube, so it spans at most two along each axis.
const SIDE: f32 = 2.25;
/// Half the search box's side ÷ tolerance: a margin over 1 that no rounding of `q ± reach`
/// narrows below the ball of one tolerance.
const REACH: f32 = 1.0625;

/// The vertices of one vertex set in cubes.
pub(super) struct Grid<'p> {
    positions: &'p [Vec3],
    /// The pairing tolerance: how near a partner must be.
    tolerance: f32,
    /// The side of a cube.
    cell: f32,
    /// Every finite vertex, cube after cube (cubes in key order), each cube's in index order.
    items: Vec<u32>,
    /// Open addressing: where in `items` a cube starts, at (or after) its key's hash, or
    /// [`EMPTY`].
    slots: Vec<AtomicU32>,
    /// Whether every vertex is [`tame`], so that a distance of 0 means the same point.
    all_tame: bool,
}

/// Whether every coordinate is 0 or at least 2⁻⁴⁰ in magnitude. Two such numbers that
/// differ, differ by at least 2⁻⁶³ (both are multiples of it), whose square 2⁻¹²⁶ is still a
/// normal `f32`: between tame points a squared distance of 0 means the same point, where
/// between tiny ones (1e-30 and −1e-30) it can underflow to 0.
fn tame(p: Vec3) -> bool {
    p.to_array()
        .iter()
        .all(|&c| c == 0.0 || c.abs() >= f32::from_bits(0x2B80_0000))
}

/// A cube key's hash (a multiply–xor-shift mix of the three coordinates).
fn hash(key: [i32; 3]) -> u64 {
    let mut h = (key[0] as u32 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    h ^= (key[1] as u32 as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h ^= (key[2] as u32 as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^ (h >> 32)
}

/// The finite vertices of `positions` sorted by `key` and then by index. Where the keys'
/// spans and the index fit one `u64` (always for sets below ~2²⁵ vertices: the tolerance
/// makes at most ~4,500 cubes along an axis), it sorts those, 8 bytes a vertex; otherwise
/// (key, index) records of 16.
fn sorted_by_cube(positions: &[Vec3], key: impl Fn(Vec3) -> [i32; 3] + Sync) -> Vec<u32> {
    let finite = |(_, p): &(usize, &Vec3)| p.is_finite();
    let (lo, hi) = positions
        .par_iter()
        .enumerate()
        .filter(finite)
        .map(|(_, &p)| (key(p), key(p)))
        .reduce(
            || ([i32::MAX; 3], [i32::MIN; 3]),
            |(a, b), (c, d)| {
                (
                    std::array::from_fn(|k| a[k].min(c[k])),
                    std::array::from_fn(|k| b[k].max(d[k])),
                )
            },
        );
    let bits = |span: u64| 64 - span.leading_zeros();
    let span = |k: usize| (hi[k] as i64 - lo[k] as i64).max(0) as u64;
    let axis_bits: [u32; 3] = std::array::from_fn(|k| bits(span(k)));
    let index_bits = bits(positions.len().saturating_sub(1) as u64);
    if axis_bits.iter().sum::<u32>() + index_bits <= 64 {
        let shift = [
            axis_bits[1] + axis_bits[2] + index_bits,
            axis_bits[2] + index_bits,
            index_bits,
        ];
        let mut packed: Vec<u64> = positions
            .par_iter()
            .enumerate()
            .filter(finite)
            .map(|(v, &p)| {
                let c = key(p);
                (0..3).fold(v as u64, |acc, k| {
                    acc | ((c[k] as i64 - lo[k] as i64) as u64) << shift[k]
                })
            })
            .collect();
        packed.par_sort_unstable();
        let low = (1u64 << index_bits).wrapping_sub(1);
        packed.par_iter().map(|&r| (r & low) as u32).collect()
    } else {
        let mut placed: Vec<([i32; 3], u32)> = positions
            .par_iter()
            .enumerate()
            .filter(finite)
            .map(|(v, &p)| (key(p), v as u32))
            .collect();
        placed.par_sort_unstable();
        placed.par_iter().map(|&(_, v)| v).collect()
    }
}

/// The cube a search last found, as a range of [`Grid`]'s items: the images of vertices in
/// cube order mostly land in that cube or the one just after or before it (a flip reverses
/// one axis, or none of the axes the order runs along first), found there by comparing one
/// key, without the table's cache misses (10M vertices, 3 axes: 32 → 18 s; 71% of the
/// 1M sphere's lookups).
#[derive(Default, Clone, Copy)]
pub(super) struct Cursor {
    start: usize,
    end: usize,
}

/// The search of [`Grid::nearest`] so far.
struct Near<'g> {
    /// The squared tolerance.
    r2: f32,
    /// The least squared distance met.
    best: f32,
    /// The point at it, its vertex and its cube.
    winner: Option<(Vec3, u32, &'g [u32])>,
}

impl<'p> Grid<'p> {
    /// The key of the cube holding `p`.
    pub(super) fn key(&self, p: Vec3) -> [i32; 3] {
        (p / self.cell).floor().as_ivec3().to_array()
    }

    /// The key of the cube holding vertex `v`.
    fn key_of(&self, v: u32) -> [i32; 3] {
        self.key(self.positions[v as usize])
    }

    /// The finite ones of `positions`, to be searched within `tolerance`.
    pub(super) fn new(positions: &'p [Vec3], tolerance: f32) -> Grid<'p> {
        let mut grid = Grid {
            positions,
            tolerance,
            cell: SIDE * tolerance,
            items: Vec::new(),
            slots: Vec::new(),
            all_tame: positions.par_iter().all(|&p| !p.is_finite() || tame(p)),
        };
        grid.items = sorted_by_cube(positions, |p| grid.key(p));
        // at most 5 cubes in 8 slots: ~1.8 probes to find a cube, ~3.6 to find none
        let cubes = grid.cubes().count();
        let size = (cubes + cubes / 2 + cubes / 10).max(16);
        grid.slots = (0..size).map(|_| AtomicU32::new(EMPTY)).collect();
        let base = grid.items.as_ptr() as usize;
        grid.cubes().for_each(|cube| {
            let start = (cube.as_ptr() as usize - base) / size_of::<u32>();
            let mut h = grid.slot(grid.key_of(cube[0]));
            while grid.slots[h]
                .compare_exchange(EMPTY, start as u32, Relaxed, Relaxed)
                .is_err()
            {
                h = if h + 1 == size { 0 } else { h + 1 };
            }
        });
        grid
    }

    /// The slot a key's search starts at.
    fn slot(&self, key: [i32; 3]) -> usize {
        ((hash(key) as u128 * self.slots.len() as u128) >> 64) as usize
    }

    /// Every cube's vertices (in index order), in parallel.
    pub(super) fn cubes(&self) -> impl ParallelIterator<Item = &[u32]> {
        self.items
            .par_chunk_by(|&a, &b| self.key_of(a) == self.key_of(b))
    }

    /// The cube at `key`, looked for at `cursor` and beside it first; `cursor` is moved to it
    /// where it has vertices.
    fn cube_near(&self, key: [i32; 3], cursor: &mut Cursor) -> &[u32] {
        let (start, end) = (cursor.start, cursor.end);
        let is_key = |i: usize| self.key_of(self.items[i]) == key;
        let found = if end > start && is_key(start) {
            Some((start, end))
        } else if end < self.items.len() && is_key(end) {
            let len = self.items[end..]
                .iter()
                .take_while(|&&v| self.key_of(v) == key)
                .count();
            Some((end, end + len))
        } else if start > 0 && is_key(start - 1) {
            let len = self.items[..start]
                .iter()
                .rev()
                .take_while(|&&v| self.key_of(v) == key)
                .count();
            Some((start - len, start))
        } else {
            None
        };
        let (start, end) = match found {
            Some(range) => range,
            None => {
                let cube = self.cube(key);
                if cube.is_empty() {
                    return cube;
                }
                let start =
                    (cube.as_ptr() as usize - self.items.as_ptr() as usize) / size_of::<u32>();
                (start, start + cube.len())
            }
        };
        *cursor = Cursor { start, end };
        &self.items[start..end]
    }

    /// The vertices in the cube at `key` (none where it is empty), in index order.
    fn cube(&self, key: [i32; 3]) -> &[u32] {
        let mut h = self.slot(key);
        loop {
            let start = self.slots[h].load(Relaxed);
            if start == EMPTY {
                return &[];
            }
            let start = start as usize;
            if self.key_of(self.items[start]) == key {
                let len = self.items[start + 1..]
                    .iter()
                    .take_while(|&&v| self.key_of(v) == key)
                    .count();
                return &self.items[start..start + 1 + len];
            }
            h = if h + 1 == self.slots.len() { 0 } else { h + 1 };
        }
    }

    /// Every finite vertex, cube after cube: an order in which neighbours follow each other.
    pub(super) fn in_cube_order(&self) -> &[u32] {
        &self.items
    }

    /// Among the vertices at the point nearest `q` within the tolerance (several where the
    /// mesh has coincident vertices, as at UV seams), in index order, the `rank`-th, or the
    /// last where there are fewer; `None` where no vertex is that near.
    ///
    /// Of points at the same least squared distance, the nearest is the first by
    /// [`Grid::tie_order`] and then by index, the order the first search met them in.
    pub(super) fn nearest(&self, q: Vec3, rank: usize, cursor: &mut Cursor) -> Option<u32> {
        let own = self.key(q);
        let own_cube = self.cube_near(own, cursor);
        if self.all_tame && tame(q) {
            // a vertex at q is at distance 0, and only the same point is (see `tame`)
            if let Some(v) = self.at_point(own_cube, q, rank) {
                return Some(v);
            }
        }
        let mut near = Near {
            r2: self.tolerance * self.tolerance,
            best: f32::INFINITY,
            winner: None,
        };
        // q's own cube first: its nearest vertex is mostly nearer than any other cube
        self.visit(q, own_cube, &mut near);
        let reach = Vec3::splat(REACH * self.tolerance);
        let (lo, hi) = (self.key(q - reach), self.key(q + reach));
        for x in lo[0]..=hi[0] {
            for y in lo[1]..=hi[1] {
                for z in lo[2]..=hi[2] {
                    let key = [x, y, z];
                    if key != own && self.may_hold(key, q, near.best.min(near.r2)) {
                        self.visit(q, self.cube(key), &mut near);
                    }
                }
            }
        }
        // every vertex at the winning point is in the winner's cube
        let (w, _, cube) = near.winner?;
        self.at_point(cube, w, rank)
    }

    /// Keeps the vertex of `cube` nearest `q` in `near` where it is nearer than its winner
    /// (or as near and first in [`Grid::tie_order`], then by index).
    fn visit<'g>(&self, q: Vec3, cube: &'g [u32], near: &mut Near<'g>) {
        for &v in cube {
            let p = self.positions[v as usize];
            let d2 = (p - q).length_squared();
            if d2 > near.r2 || d2 > near.best {
                continue;
            }
            let first = match near.winner {
                Some((w, u, _)) if d2 == near.best => {
                    (self.tie_order(p), v) < (self.tie_order(w), u)
                }
                _ => true,
            };
            if first {
                near.best = d2;
                near.winner = Some((p, v, cube));
            }
        }
    }

    /// Whether cube `key` may hold a vertex within squared distance `d2` of `q`: its box is
    /// that near, with a margin over the roundings of the box's corners, of `p / cell` and
    /// of the squared distances (relative 2⁻¹⁰ and 2⁻²⁰ of a side), so that no cube it
    /// skips holds a vertex the squared distances of `nearest` would keep.
    fn may_hold(&self, key: [i32; 3], q: Vec3, d2: f32) -> bool {
        let slack = self.cell * (1.0 / (1u32 << 20) as f32);
        let mut gap2 = 0.0;
        for k in 0..3 {
            let lo = key[k] as f32 * self.cell;
            let hi = (key[k] as f32 + 1.0) * self.cell;
            let gap = (lo - q[k]).max(q[k] - hi).max(0.0) - slack;
            gap2 += gap.max(0.0) * gap.max(0.0);
        }
        gap2 <= d2 * (1.0 + 1.0 / 1024.0)
    }

    /// The order of points at equal distances: by the key of the tolerance-sided cube they are
    /// in, which is the order the first search (cubes of that side in key order) met them in.
    fn tie_order(&self, p: Vec3) -> [i32; 3] {
        (p / self.tolerance).floor().as_ivec3().to_array()
    }

    /// The `rank`-th (or the last) of the vertices of `cube` at exactly `w` (−0 as +0).
    fn at_point(&self, cube: &[u32], w: Vec3, rank: usize) -> Option<u32> {
        let mut last = None;
        let at_w = cube
            .iter()
            .filter(|&&v| same_point(self.positions[v as usize], w));
        for (k, &v) in at_w.enumerate() {
            if k == rank {
                return Some(v);
            }
            last = Some(v);
        }
        last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tame_is_zero_or_at_least_two_to_the_minus_forty() {
        let limit = 2f32.powi(-40);
        assert_eq!(f32::from_bits(0x2B80_0000), limit);
        assert!(tame(Vec3::new(0.0, -0.0, limit)));
        assert!(tame(Vec3::new(-limit, 1e30, 3.0)));
        assert!(!tame(Vec3::new(0.0, 0.0, limit * 0.75)));
        assert!(!tame(Vec3::new(-1e-30, 1.0, 1.0)));
        // the reason: distinct tame coordinates never square to 0, tiny ones do
        let next = f32::from_bits(limit.to_bits() + 1);
        assert!((next - limit) * (next - limit) > 0.0);
        assert_eq!((1e-30f32 - -1e-30) * (1e-30f32 - -1e-30), 0.0);
    }

    #[test]
    fn every_vertex_is_in_the_cube_of_its_key_once() {
        let positions: Vec<Vec3> = (0..500)
            .map(|i| {
                let t = i as f32 * 0.37;
                Vec3::new(t.sin(), (2.0 * t).cos(), (i % 7) as f32 * 0.1)
            })
            .chain([Vec3::NAN, Vec3::new(0.0, f32::INFINITY, 0.0)])
            .collect();
        let grid = Grid::new(&positions, 0.05 / SIDE);
        let mut seen = vec![0; positions.len()];
        let cubes: Vec<&[u32]> = grid.cubes().collect();
        assert!(cubes.len() > 50, "{} cubes", cubes.len());
        for &cube in &cubes {
            assert!(cube.windows(2).all(|w| w[0] < w[1]), "index order");
            let key = grid.key(positions[cube[0] as usize]);
            assert_eq!(grid.cube(key), cube);
            for &v in cube {
                assert_eq!(grid.key(positions[v as usize]), key);
                seen[v as usize] += 1;
            }
        }
        assert_eq!(&seen[..500], &[1; 500][..]);
        assert_eq!(
            &seen[500..],
            &[0, 0],
            "the non-finite vertices are in no cube"
        );
        assert!(grid.cube([1000, 1000, 1000]).is_empty());
    }
}
