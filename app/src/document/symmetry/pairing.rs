//! Each vertex's mirror partner under each flip of a symmetry.
//!
//! Three mirror axes make seven flips, and a partner list a flip (4 bytes a vertex) made the
//! pairing of a 10M-vertex mesh 280 MB, the largest array of a mirrored stroke. A flip of two
//! or three axes is the composition of one-axis flips, and on a mesh that is symmetric the
//! composed partner is the one the search finds; so only the one-axis flips keep whole lists,
//! and each composed flip keeps the vertices where the search disagrees (none on an exactly
//! symmetric mesh; the whole list again where they would not be fewer).

use super::grid::{Cursor, Grid};
use super::{Flip, PAIRING_TOLERANCE, same_point};
use crate::document::geometry::bits;
use glam::Vec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// No partner.
pub(super) const NONE: u32 = u32::MAX;

/// One flip's partners.
#[derive(Debug, Clone)]
enum Partners {
    /// The partner of every vertex, as searched.
    Listed(Vec<u32>),
    /// The partner through the listed flips `through` in turn (one-axis flips), except the
    /// `(vertex, partner)` pairs of `differ` (sorted by vertex), where the search found
    /// another vertex (or none).
    Composed {
        through: Vec<usize>,
        differ: Vec<(u32, u32)>,
    },
}

/// Each vertex's mirror partner under each flip, found once per set (see the module docs).
#[derive(Debug, Clone)]
pub struct Pairing {
    flips: Vec<Flip>,
    /// Flip g's partners: of vertex v, the vertex nearest v's image under flip g, or
    /// [`NONE`]; see [`Pairing::raw`].
    partners: Vec<Partners>,
    vertices: usize,
    unpaired: usize,
    tolerance: f32,
}

/// Whether vertex `a` orders before `b`: by position (−0 as +0), then by index.
fn comes_first(positions: &[Vec3], a: usize, b: usize) -> bool {
    let key = |v: usize| positions[v].to_array().map(|c| c + 0.0);
    let (ka, kb) = (key(a), key(b));
    for k in 0..3 {
        match ka[k].total_cmp(&kb[k]) {
            std::cmp::Ordering::Less => return true,
            std::cmp::Ordering::Greater => return false,
            std::cmp::Ordering::Equal => {}
        }
    }
    a < b
}

/// The one-axis flips among `flips` whose composition is `flip` (the same centre on each of
/// its axes), lowest axis first; `None` for a one-axis flip or one without them.
fn factors(flips: &[Flip], flip: &Flip) -> Option<Vec<usize>> {
    let axes: Vec<usize> = (0..3).filter(|&k| flip.axes[k]).collect();
    if axes.len() < 2 {
        return None;
    }
    axes.iter()
        .map(|&k| {
            flips.iter().position(|f| {
                let mut only = [false; 3];
                only[k] = true;
                f.axes == only && bits(f.twice_center)[k] == bits(flip.twice_center)[k]
            })
        })
        .collect()
}

/// Each vertex's rank among the vertices at its exact position (−0 as +0) in index order,
/// where it is not 0 (coincident vertices, as at UV seams), sorted by vertex: coincident
/// vertices pair one to one with their coincident images.
fn ranks(positions: &[Vec3], grid: &Grid) -> Vec<(u32, u32)> {
    let mut ranks: Vec<(u32, u32)> = grid
        .cubes()
        .flat_map_iter(|cube| {
            cube.iter().enumerate().filter_map(move |(i, &v)| {
                let p = positions[v as usize];
                let rank = cube[..i]
                    .iter()
                    .filter(|&&u| same_point(positions[u as usize], p))
                    .count() as u32;
                (rank > 0).then_some((v, rank))
            })
        })
        .collect();
    ranks.par_sort_unstable();
    ranks
}

/// The value `v` has in a sorted `(vertex, value)` list.
fn look_up(list: &[(u32, u32)], v: u32) -> Option<u32> {
    if list.is_empty() {
        return None;
    }
    list.binary_search_by_key(&v, |&(u, _)| u)
        .ok()
        .map(|i| list[i].1)
}

/// How near a partner must be: [`PAIRING_TOLERANCE`] of the finite vertices' bounding-box
/// diagonal (at least the smallest normal `f32`).
fn tolerance_of(positions: &[Vec3]) -> f32 {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for p in positions.iter().filter(|p| p.is_finite()) {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let diagonal = if lo.cmple(hi).all() {
        (hi - lo).length()
    } else {
        0.0
    };
    (diagonal * PAIRING_TOLERANCE).max(f32::MIN_POSITIVE)
}

impl Pairing {
    /// Pairs `positions` (one vertex set, in its frame) under every flip.
    pub fn build(positions: &[Vec3], flips: &[Flip]) -> Pairing {
        match Self::build_unless(positions, flips, &|| false) {
            Some(pairing) => pairing,
            None => unreachable!("a search never told to stop finishes"),
        }
    }

    /// [`Self::build`], given up (`None`) once `stop` says so; it is asked between chunks of
    /// the search: a worker whose result nobody waits for any more stops within a chunk
    /// rather than searching on for seconds.
    pub fn build_unless(
        positions: &[Vec3],
        flips: &[Flip],
        stop: &(dyn Fn() -> bool + Sync),
    ) -> Option<Pairing> {
        let tolerance = tolerance_of(positions);
        let grid = Grid::new(positions, tolerance);
        let ranks = ranks(positions, &grid);
        // asked in cube order, so that neighbouring vertices look up neighbouring cubes
        let search = |flip: &Flip| -> Option<Vec<u32>> {
            let found: Vec<AtomicU32> = (0..positions.len())
                .into_par_iter()
                .map(|_| AtomicU32::new(NONE))
                .collect();
            grid.in_cube_order().par_chunks(1 << 12).for_each(|chunk| {
                if stop() {
                    return;
                }
                let mut cursor = Cursor::default();
                for &v in chunk {
                    let rank = look_up(&ranks, v).unwrap_or(0) as usize;
                    let q = flip.point(positions[v as usize]);
                    let partner = grid.nearest(q, rank, &mut cursor).unwrap_or(NONE);
                    found[v as usize].store(partner, Relaxed);
                }
            });
            (!stop()).then(|| found.into_iter().map(AtomicU32::into_inner).collect())
        };
        let mut pairing = Pairing {
            flips: flips.to_vec(),
            partners: Vec::with_capacity(flips.len()),
            vertices: positions.len(),
            unpaired: 0,
            tolerance,
        };
        // the one-axis flips first: the others are composed of them
        pairing.partners = flips
            .iter()
            .map(|f| match factors(flips, f) {
                None => search(f).map(Partners::Listed),
                Some(_) => Some(Partners::Listed(Vec::new())),
            })
            .collect::<Option<_>>()?;
        for (g, flip) in flips.iter().enumerate() {
            let Some(through) = factors(flips, flip) else {
                continue;
            };
            let found = search(flip)?;
            let differ: Vec<(u32, u32)> = found
                .par_iter()
                .enumerate()
                .filter(|&(v, &p)| pairing.through(&through, v as u32) != p)
                .map(|(v, &p)| (v as u32, p))
                .collect();
            // a pair takes 8 bytes, a listed partner 4
            pairing.partners[g] = if 2 * differ.len() < found.len() {
                Partners::Composed { through, differ }
            } else {
                Partners::Listed(found)
            };
        }
        pairing.unpaired = (0..positions.len())
            .into_par_iter()
            .filter(|&v| (0..flips.len()).any(|g| pairing.raw(g, v as u32) == NONE))
            .count();
        Some(pairing)
    }

    /// The partner of `v` through the one-axis flips `through` in turn.
    fn through(&self, through: &[usize], v: u32) -> u32 {
        let mut u = v;
        for &h in through {
            let Partners::Listed(list) = &self.partners[h] else {
                return NONE;
            };
            u = list[u as usize];
            if u == NONE {
                return NONE;
            }
        }
        u
    }

    /// The partner of vertex `v` (below the set's vertex count) under flip `g`, or [`NONE`].
    fn raw(&self, g: usize, v: u32) -> u32 {
        match &self.partners[g] {
            Partners::Listed(list) => list[v as usize],
            Partners::Composed { through, differ } => {
                look_up(differ, v).unwrap_or_else(|| self.through(through, v))
            }
        }
    }

    /// How many vertices have no mirror partner under at least one flip (they take the field
    /// as it comes, without the exactness guarantee).
    pub fn unpaired(&self) -> usize {
        self.unpaired
    }

    /// The distance within which partners were searched (the set's units).
    pub fn tolerance(&self) -> f32 {
        self.tolerance
    }

    /// The partner of `v` under flip `g` (in the order of the flips given to `build`).
    pub fn partner(&self, g: usize, v: u32) -> Option<u32> {
        (g < self.flips.len() && (v as usize) < self.vertices)
            .then(|| self.raw(g, v))
            .filter(|&p| p != NONE)
    }

    /// Bytes the partners take (the one-axis flips' lists and the composed flips'
    /// exceptions).
    #[cfg(test)]
    fn bytes(&self) -> usize {
        self.partners
            .iter()
            .map(|p| match p {
                Partners::Listed(list) => 4 * list.len(),
                Partners::Composed { through, differ } => 8 * (through.len() + differ.len()),
            })
            .sum()
    }

    /// Makes `after` (the stroke's result for the vertices that were at `before`) as
    /// symmetric as `before` is: every orbit takes its representative's result, mirrored.
    /// Where `weights` (a mask) differ between partners, each keeps its own result.
    pub fn enforce(&self, before: &[Vec3], after: &mut [Vec3], weights: Option<&[f32]>) {
        let n = before.len().min(after.len()).min(self.vertices);
        let flips = self.flips.len();
        let mut done = vec![false; n];
        let weight = |v: usize| weights.and_then(|w| w.get(v)).map(|x| x.to_bits());
        let valid = |p: u32| p != NONE && (p as usize) < n;
        let mut orbit: Vec<usize> = Vec::with_capacity(flips + 1);
        for r in 0..n {
            if done[r] {
                continue;
            }
            // the representative comes first in the orbit by position (then index): coincident
            // vertices (a seam) are in orbits of the same positions, so they choose
            // representatives at the same point, which the field moves alike, bit for bit
            let partners = |v: usize| (0..flips).map(move |g| self.raw(g, v as u32));
            if partners(r).any(|p| valid(p) && comes_first(before, p as usize, r)) {
                continue;
            }
            orbit.clear();
            orbit.push(r);
            for e in partners(r) {
                if valid(e) && !done[e as usize] && !orbit.contains(&(e as usize)) {
                    orbit.push(e as usize);
                }
            }
            orbit.sort_by(|&a, &b| {
                if a == b {
                    std::cmp::Ordering::Equal
                } else if comes_first(before, a, b) {
                    std::cmp::Ordering::Less
                } else {
                    std::cmp::Ordering::Greater
                }
            });
            // each class of equal mask weight takes its first member's result mirrored (a
            // mask painted without this stroke's mirrors protects each side as painted)
            for k in 0..orbit.len() {
                let lead = orbit[k];
                if done[lead] {
                    continue;
                }
                done[lead] = true;
                // a vertex that is its own image may only slide in that mirror's plane
                for (g, p) in partners(lead).enumerate() {
                    if p as usize == lead {
                        after[lead] = self.flips[g].project(before[lead], after[lead]);
                    }
                }
                let moved = bits(after[lead]) != bits(before[lead]);
                for &e in &orbit[k + 1..] {
                    if done[e] || weight(e) != weight(lead) {
                        continue;
                    }
                    let Some(g) = (0..flips).find(|&g| {
                        self.raw(g, lead as u32) as usize == e
                            && self.raw(g, e as u32) as usize == lead
                    }) else {
                        continue;
                    };
                    let flip = &self.flips[g];
                    after[e] = if !moved {
                        before[e]
                    } else if same_point(before[e], flip.point(before[lead])) {
                        flip.point(after[lead])
                    } else {
                        before[e] + flip.vector(after[lead] - before[lead])
                    };
                    done[e] = true;
                }
            }
        }
    }
}

/// The largest distance, over paired vertices, between a vertex and its partner's mirror
/// image (0 for an exactly symmetric mesh; −0 and +0 count as equal).
pub fn asymmetry(positions: &[Vec3], pairing: &Pairing) -> f32 {
    let mut worst = 0.0f32;
    for (g, flip) in pairing.flips.iter().enumerate() {
        for v in 0..pairing.vertices.min(positions.len()) {
            let p = pairing.raw(g, v as u32);
            if p != NONE {
                let image = flip.point(positions[v]);
                let q = positions[p as usize];
                if !same_point(image, q) {
                    worst = worst.max((image - q).length().max(f32::MIN_POSITIVE));
                }
            }
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::super::{MirrorCenter, Symmetry, flips_for};
    use super::*;
    use proptest::prelude::*;

    /// The pairing as first written (stop 23), the definition the faster search must keep:
    /// sorted cube keys with a binary search for each of the cubes around an image, the
    /// nearest point's vertices gathered in a list, every flip searched.
    fn searched_one_by_one(positions: &[Vec3], flips: &[Flip]) -> Vec<Vec<u32>> {
        let cell = tolerance_of(positions);
        let key = |p: Vec3| (p / cell).floor().as_ivec3().to_array();
        let mut placed: Vec<([i32; 3], u32)> = (0..positions.len())
            .filter(|&v| positions[v].is_finite())
            .map(|v| (key(positions[v]), v as u32))
            .collect();
        placed.sort_unstable();
        let in_cube = |k: [i32; 3]| -> Vec<u32> {
            let from = placed.partition_point(|&(c, _)| c < k);
            placed[from..]
                .iter()
                .take_while(|&&(c, _)| c == k)
                .map(|&(_, v)| v)
                .collect()
        };
        let rank: Vec<usize> = (0..positions.len())
            .map(|v| {
                let p = positions[v];
                if !p.is_finite() {
                    return 0;
                }
                in_cube(key(p))
                    .iter()
                    .filter(|&&u| (u as usize) < v && same_point(positions[u as usize], p))
                    .count()
            })
            .collect();
        let nearest_group = |q: Vec3| -> Vec<u32> {
            let (a, b) = (key(q - Vec3::splat(cell)), key(q + Vec3::splat(cell)));
            let mut best = f32::INFINITY;
            let mut group: Vec<u32> = Vec::new();
            for x in a[0]..=b[0] {
                for y in a[1]..=b[1] {
                    for z in a[2]..=b[2] {
                        for v in in_cube([x, y, z]) {
                            let p = positions[v as usize];
                            let d2 = (p - q).length_squared();
                            if d2 > cell * cell || d2 > best {
                                continue;
                            }
                            if d2 < best {
                                best = d2;
                                group.clear();
                                group.push(v);
                            } else if same_point(positions[group[0] as usize], p) {
                                group.push(v);
                            }
                        }
                    }
                }
            }
            group.sort_unstable();
            group
        };
        flips
            .iter()
            .map(|flip| {
                (0..positions.len())
                    .map(|v| {
                        let p = positions[v];
                        if !p.is_finite() {
                            return NONE;
                        }
                        let group = nearest_group(flip.point(p));
                        let k = rank[v].min(group.len().saturating_sub(1));
                        group.get(k).copied().unwrap_or(NONE)
                    })
                    .collect()
            })
            .collect()
    }

    fn assert_pairs_as_searched(positions: &[Vec3], symmetry: &Symmetry) -> Pairing {
        let flips = flips_for(symmetry, &[positions]);
        let pairing = Pairing::build(positions, &flips);
        let expected = searched_one_by_one(positions, &flips);
        for (g, list) in expected.iter().enumerate() {
            for (v, &p) in list.iter().enumerate() {
                let got = pairing.partner(g, v as u32);
                assert_eq!(got, (p != NONE).then_some(p), "flip {g} vertex {v}");
            }
        }
        let unpaired = (0..positions.len())
            .filter(|&v| expected.iter().any(|l| l[v] == NONE))
            .count();
        assert_eq!(pairing.unpaired(), unpaired);
        pairing
    }

    /// Points mirrored into every octant, some exactly, some nearly, with seam duplicates,
    /// points on the planes (±0), tiny coordinates whose differences square to 0, and loners.
    fn cloud(seeds: &[(f32, f32, f32, u8)]) -> Vec<Vec3> {
        let mut out = Vec::new();
        for &(x, y, z, kind) in seeds {
            let p = Vec3::new(x, y, z);
            match kind % 8 {
                // exact images in all octants
                0 | 1 => {
                    for m in 0..8u8 {
                        let s = |k: u8| if m & (1 << k) != 0 { -1.0 } else { 1.0 };
                        out.push(p * Vec3::new(s(0), s(1), s(2)));
                    }
                }
                // an exact X pair, duplicated (a seam)
                2 => out.extend([p, p, Vec3::new(-x, y, z), Vec3::new(-x, y, z)]),
                // a nearly symmetric pair, within the tolerance or not
                3 => out.extend([p, Vec3::new(-x * 1.000_01, y, z), Vec3::new(x, -y * 1.3, z)]),
                // on the mirror planes, with signed zeros
                4 => out.extend([Vec3::new(0.0, y, z), Vec3::new(-0.0, y, -z), Vec3::ZERO]),
                // tiny coordinates, whose squared differences underflow
                5 => out.extend([
                    Vec3::new(1e-30, y, z),
                    Vec3::new(-1e-30, y, z),
                    Vec3::new(0.0, y, z),
                ]),
                // a loner
                6 => out.push(p),
                // two points at the same distance from an image
                _ => out.extend([Vec3::new(-x, y, z + 1e-5), Vec3::new(-x, y, z - 1e-5), p]),
            }
        }
        out
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn partners_are_the_nearest_image_as_searched_one_by_one(
            seeds in prop::collection::vec(
                (-2.0f32..2.0, -2.0f32..2.0, -2.0f32..2.0, any::<u8>()), 1..40),
            axes in 1u8..8,
            boxed in any::<bool>(),
            shuffle in any::<u64>(),
        ) {
            let mut positions = cloud(&seeds);
            // vertices in an arbitrary order, not as generated
            let n = positions.len();
            for i in (1..n).rev() {
                let j = (shuffle.wrapping_mul(6364136223846793005).wrapping_add(i as u64) >> 33)
                    as usize % (i + 1);
                positions.swap(i, j);
            }
            let symmetry = Symmetry {
                axes: [axes & 1 != 0, axes & 2 != 0, axes & 4 != 0],
                center: if boxed { MirrorCenter::BoundingBox } else { MirrorCenter::Origin },
            };
            assert_pairs_as_searched(&positions, &symmetry);
        }
    }

    #[test]
    fn an_exactly_symmetric_mesh_keeps_three_lists_for_seven_flips() {
        let seeds: Vec<(f32, f32, f32, u8)> = (0..300)
            .map(|i| {
                let t = i as f32 * 0.731;
                (
                    t.sin() + 1.5,
                    (1.3 * t).cos() + 1.5,
                    0.1 + (i % 11) as f32 * 0.2,
                    0,
                )
            })
            .collect();
        let positions = cloud(&seeds);
        let pairing = assert_pairs_as_searched(
            &positions,
            &Symmetry {
                axes: [true; 3],
                center: MirrorCenter::Origin,
            },
        );
        assert_eq!(pairing.unpaired(), 0);
        // XY, XZ and YZ through two one-axis flips each, XYZ through three; no exceptions
        assert_eq!(
            pairing.bytes(),
            3 * 4 * positions.len() + 8 * (2 + 2 + 2 + 3)
        );
    }

    #[test]
    fn where_composing_disagrees_with_the_search_the_search_wins() {
        // a's nearest X image is b, b's Y image is exactly c, but a's XY image is exactly d
        let positions = vec![
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.00001, 1.0, 0.0),
            Vec3::new(-1.00001, -1.0, 0.0),
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
        ];
        let pairing = assert_pairs_as_searched(
            &positions,
            &Symmetry {
                axes: [true, true, false],
                center: MirrorCenter::Origin,
            },
        );
        // flips in order X, Y, XY
        assert_eq!(pairing.partner(0, 0), Some(1));
        assert_eq!(pairing.partner(1, 1), Some(2));
        assert_eq!(pairing.through(&[0, 1], 0), 2, "composed: c");
        assert_eq!(pairing.partner(2, 0), Some(3), "searched: d");
        assert_eq!(pairing.partner(3, 0), None, "no fourth flip");
        assert_eq!(pairing.partner(0, 5), None, "no sixth vertex");
    }

    #[test]
    fn a_search_told_to_stop_gives_up_and_one_never_told_finds_what_build_finds() {
        let seeds: Vec<(f32, f32, f32, u8)> = (0..2000)
            .map(|i| {
                (
                    1.0 + (i % 37) as f32 * 0.1,
                    (i % 13) as f32 * 0.2,
                    i as f32 * 0.01,
                    i as u8,
                )
            })
            .collect();
        let positions = cloud(&seeds);
        let flips = flips_for(
            &Symmetry {
                axes: [true, true, false],
                center: MirrorCenter::Origin,
            },
            &[&positions],
        );
        assert!(Pairing::build_unless(&positions, &flips, &|| true).is_none());
        // told to stop halfway: after the first flip's chunks
        let asked = std::sync::atomic::AtomicUsize::new(0);
        let chunks = positions.len().div_ceil(1 << 12);
        let halfway = || asked.fetch_add(1, Relaxed) > chunks + 1;
        assert!(Pairing::build_unless(&positions, &flips, &halfway).is_none());
        let whole = Pairing::build_unless(&positions, &flips, &|| false).expect("not stopped");
        let built = Pairing::build(&positions, &flips);
        for g in 0..flips.len() {
            for v in 0..positions.len() as u32 {
                assert_eq!(whole.partner(g, v), built.partner(g, v));
            }
        }
        assert_eq!(whole.unpaired(), built.unpaired());
    }
}
