//! The world triangles with a corner on some world vertices, found through each vertex set's
//! group → triangles rows (which the normals keep anyway), in time that grows with the
//! vertices asked about, not with the mesh: how a stroke's press finds the triangles it can
//! turn (the viewport draws them two-sided) with no vertex → triangle adjacency of its own,
//! which at 10M vertices would be 28 bytes a vertex for the whole session.

use super::Geometry;
use super::bits::{AtomicBits, RunBits};
use std::ops::Range;

impl Geometry {
    /// The world triangles (indices into `world_triangles`, ascending, each once) with a
    /// corner in the sorted, disjoint world vertex `runs`. None of the sets taken out by a
    /// stroke's end on its worker (a stroke in progress has them all).
    pub fn triangles_around(&self, runs: &[Range<u32>]) -> Vec<u32> {
        // world triangles are laid out instance by instance: each instance's first
        let mut next = 0u32;
        let first: Vec<u32> = self
            .instances
            .iter()
            .map(|inst| {
                let at = next;
                next += inst.triangles.len() as u32;
                at
            })
            .collect();
        let in_runs = RunBits::new(self.world_positions.len(), runs);
        // the slice once (a view of a file's buffer derefs with a check)
        let world_triangles = self.world_triangles.as_slice();
        // the instances grouped by world copy (they share its vertices and split its
        // triangles), by sorting: a scene of thousands of nodes costs no pairwise search
        let copy_of = |i: usize| (self.instances[i].world_offset, self.instances[i].set);
        let mut by_copy: Vec<usize> = (0..self.instances.len()).collect();
        by_copy.sort_by_key(|&i| (copy_of(i), i));
        // the runs cut into pieces of a copy's vertices, searched in parallel
        let mut pieces: Vec<(&[usize], Range<u32>)> = Vec::new();
        for sharing in by_copy.chunk_by(|&a, &b| copy_of(a) == copy_of(b)) {
            let (offset, s) = copy_of(sharing[0]);
            let end = offset.saturating_add(self.sets[s].positions.len() as u32);
            let first_run = runs.partition_point(|r| r.end <= offset);
            for run in runs[first_run..].iter().take_while(|r| r.start < end) {
                let (mut at, to) = (run.start.max(offset), run.end.min(end));
                while at < to {
                    let piece_end = to.min(at.saturating_add(PIECE));
                    pieces.push((sharing, at..piece_end));
                    at = piece_end;
                }
            }
        }
        // each triangle marked as a bit, so that it is listed once and in order however
        // many of its corners are in the runs (at 10M vertices, a 1% press spent 13 ms
        // finding each triangle's first corner in the runs by binary searches, then sorting)
        let found = AtomicBits::new(world_triangles.len());
        found
            .mark(&pieces, 1, |(sharing, piece), marker| {
                let (offset, s) = copy_of(sharing[0]);
                let set = &self.sets[s];
                for w in piece.clone() {
                    for &t in set.group_triangles_of(w - offset) {
                        for &i in *sharing {
                            let placed = &self.instances[i].triangles;
                            if !placed.contains(&(t as usize)) {
                                continue;
                            }
                            let world = first[i] + (t - placed.start as u32);
                            // the group's rows also hold triangles of the vertex's fellow
                            // members, which may have no corner in the runs
                            let around = world_triangles
                                .get(world as usize)
                                .is_some_and(|tri| tri.iter().any(|&u| in_runs.contains(u)));
                            if around {
                                marker.set(world as usize);
                            }
                        }
                    }
                }
            })
            .ones(0)
    }
}

/// Vertices per parallel piece of [`Geometry::triangles_around`].
const PIECE: u32 = 4096;

#[cfg(test)]
mod tests {
    use super::PIECE;
    use crate::document::geometry::{Geometry, Instance, VertexSet};
    use glam::{Mat4, Vec3};
    use std::ops::Range;

    /// A strip of quads over a 2 × `n` grid, its last column repeated as seam vertices (same
    /// positions, so one normal group each with the column they copy).
    fn seamed_strip(n: u32) -> VertexSet {
        let mut positions: Vec<Vec3> = (0..2 * n)
            .map(|v| Vec3::new((v % n) as f32, (v / n) as f32, ((v * 7) % 5) as f32 * 0.1))
            .collect();
        positions.push(positions[(n - 1) as usize]);
        positions.push(positions[(2 * n - 1) as usize]);
        let (s0, s1) = (2 * n, 2 * n + 1);
        let mut triangles: Vec<[u32; 3]> = (0..n - 1)
            .flat_map(|i| [[i, i + n, i + 1], [i + 1, i + n, i + n + 1]])
            .collect();
        // a flap on the seam copies
        triangles.push([s0, s1, 0]);
        VertexSet::new(positions, triangles, None)
    }

    fn instance(set: usize, triangles: Range<usize>, at: Vec3) -> Instance {
        let m = Mat4::from_translation(at);
        Instance {
            set,
            world_from_local: m,
            local_from_world: m.inverse(),
            triangles,
            world_offset: 0,
            label: String::new(),
        }
    }

    /// Two sets; the first placed twice, one placement split into two instances that share
    /// its vertices, the second set once.
    fn geometry() -> Geometry {
        let (a, b) = (seamed_strip(6), seamed_strip(4));
        let (na, nb) = (a.triangles.len(), b.triangles.len());
        Geometry::new(
            vec![a, b],
            vec![
                instance(0, 0..4, Vec3::ZERO),
                instance(1, 0..nb, Vec3::Y * 5.0),
                instance(0, 4..na, Vec3::ZERO),
                instance(0, 0..na, Vec3::X * 10.0),
            ],
        )
    }

    // lists of runs, some of one
    #[allow(clippy::single_range_in_vec_init)]
    #[test]
    fn the_triangles_around_runs_are_those_a_scan_finds() {
        let g = geometry();
        let n = g.world_positions.len() as u32;
        assert_eq!(g.instances[2].world_offset, 0, "a placement shared");
        let mut cases: Vec<Vec<Range<u32>>> = vec![
            vec![],
            vec![0..n],
            vec![0..1],
            vec![12..13], // a seam copy: its group's other triangles are not its own
            vec![5..6, 13..14], // a seam column and its copy
            vec![3..9, 20..23, 30..n + 5],
        ];
        // every single vertex, and every window of three
        cases.extend((0..n).map(|v| vec![v..v + 1]));
        cases.extend((0..n).map(|v| vec![v..v + 3]));
        for runs in cases {
            let in_runs = |v: &u32| runs.iter().any(|r| r.contains(v));
            let expected: Vec<u32> = (0..g.world_triangles.len() as u32)
                .filter(|&t| g.world_triangles[t as usize].iter().any(in_runs))
                .collect();
            assert_eq!(g.triangles_around(&runs), expected, "{runs:?}");
        }
    }

    /// Runs longer than a parallel piece, cut across pieces and copies, on a strip placed
    /// twice: the same triangles as the scan.
    #[allow(clippy::single_range_in_vec_init)]
    #[test]
    fn runs_longer_than_a_piece_find_what_a_scan_finds() {
        let strip = seamed_strip(3 * PIECE);
        let nt = strip.triangles.len();
        let g = Geometry::new(
            vec![strip],
            vec![
                instance(0, 0..nt / 3, Vec3::ZERO),
                instance(0, nt / 3..nt, Vec3::ZERO),
                instance(0, 0..nt, Vec3::X * 10.0),
            ],
        );
        let n = g.world_positions.len() as u32;
        for runs in [
            vec![0..n],
            vec![1..PIECE + 3, 2 * PIECE - 1..5 * PIECE, 6 * PIECE + 1..n - 2],
            vec![PIECE - 1..PIECE + 1, 3 * PIECE..3 * PIECE + 2, n - 1..n],
        ] {
            let in_runs = |v: &u32| runs.iter().any(|r| r.contains(v));
            let expected: Vec<u32> = (0..g.world_triangles.len() as u32)
                .filter(|&t| g.world_triangles[t as usize].iter().any(in_runs))
                .collect();
            assert!(!expected.is_empty(), "{runs:?}");
            assert_eq!(g.triangles_around(&runs), expected, "{runs:?}");
        }
    }

    #[allow(clippy::single_range_in_vec_init)]
    #[test]
    fn a_set_taken_out_has_no_triangles_around() {
        let mut g = geometry();
        let taken = g.sets[0].take_out();
        let n = g.world_positions.len() as u32;
        let found = g.triangles_around(&[0..n]);
        // only the second set's
        let second = g.instances[1].world_offset;
        assert!(!found.is_empty());
        assert!(found.iter().all(|&t| {
            g.world_triangles[t as usize]
                .iter()
                .all(|&v| v >= second && v < second + 10)
        }));
        g.sets[0].put_back(taken);
    }
}
