//! Smooth subdivision of triangle meshes (positions only), for the built-in default mesh: a
//! sharp cusp needs many vertices under a small brush, and Spot ships with 2.9k.
//!
//! Loop subdivision (Loop 1987) quadruples the triangles; √3 subdivision (Kobbelt 2000) triples
//! them. Mixing the two reaches a vertex count between Loop's powers of four. Both keep the
//! winding, so outward normals stay outward, and both handle boundary edges.

use glam::Vec3;
use std::collections::HashMap;

/// Undirected edges of a triangle list, each with the vertex opposite it in the triangle that
/// traverses it a→b (`left`) and in the one that traverses it b→a (`right`).
struct Edges {
    index: HashMap<(u32, u32), u32>,
    ends: Vec<(u32, u32)>,
    /// Faces on either side: the one with the directed edge (lo→hi), and (hi→lo).
    faces: Vec<[Option<u32>; 2]>,
}

impl Edges {
    fn new(triangles: &[[u32; 3]]) -> Self {
        let mut edges = Edges {
            index: HashMap::with_capacity(triangles.len() * 3 / 2),
            ends: Vec::with_capacity(triangles.len() * 3 / 2),
            faces: Vec::with_capacity(triangles.len() * 3 / 2),
        };
        for (f, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                let next = edges.ends.len() as u32;
                let e = *edges.index.entry(key).or_insert(next);
                if e == next {
                    edges.ends.push(key);
                    edges.faces.push([None, None]);
                }
                let side = usize::from(a > b);
                edges.faces[e as usize][side].get_or_insert(f as u32);
            }
        }
        edges
    }

    fn get(&self, a: u32, b: u32) -> u32 {
        self.index[&(a.min(b), a.max(b))]
    }

    fn is_boundary(&self, e: usize) -> bool {
        self.faces[e].iter().any(Option::is_none)
    }
}

fn opposite(tri: [u32; 3], a: u32, b: u32) -> u32 {
    tri.into_iter()
        .find(|&v| v != a && v != b)
        .unwrap_or(tri[0])
}

/// Per vertex: the sum of some neighbours' positions, and how many.
type NeighbourSums = Vec<(Vec3, u32)>;

/// Per vertex: the sum and number of its edge neighbours, and of its boundary neighbours.
fn neighbourhoods(positions: &[Vec3], edges: &Edges) -> (NeighbourSums, NeighbourSums) {
    let mut all = vec![(Vec3::ZERO, 0u32); positions.len()];
    let mut boundary = vec![(Vec3::ZERO, 0u32); positions.len()];
    for (e, &(a, b)) in edges.ends.iter().enumerate() {
        let (pa, pb) = (positions[a as usize], positions[b as usize]);
        for (v, q) in [(a, pb), (b, pa)] {
            all[v as usize].0 += q;
            all[v as usize].1 += 1;
            if edges.is_boundary(e) {
                boundary[v as usize].0 += q;
                boundary[v as usize].1 += 1;
            }
        }
    }
    (all, boundary)
}

/// One step of Loop subdivision.
pub fn loop_step(positions: &[Vec3], triangles: &[[u32; 3]]) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let edges = Edges::new(triangles);
    let (ring, boundary) = neighbourhoods(positions, &edges);
    let mut out: Vec<Vec3> = positions
        .iter()
        .enumerate()
        .map(|(v, &p)| {
            let (bsum, bn) = boundary[v];
            if bn >= 2 {
                return 0.75 * p + 0.125 * bsum * (2.0 / bn as f32);
            }
            let (sum, n) = ring[v];
            if n == 0 {
                return p;
            }
            let beta = if n == 3 {
                3.0 / 16.0
            } else {
                3.0 / (8.0 * n as f32)
            };
            (1.0 - n as f32 * beta) * p + beta * sum
        })
        .collect();
    let first_edge_vertex = out.len() as u32;
    for (e, &(a, b)) in edges.ends.iter().enumerate() {
        let (pa, pb) = (positions[a as usize], positions[b as usize]);
        out.push(match edges.faces[e] {
            [Some(f), Some(g)] => {
                let c = positions[opposite(triangles[f as usize], a, b) as usize];
                let d = positions[opposite(triangles[g as usize], a, b) as usize];
                0.375 * (pa + pb) + 0.125 * (c + d)
            }
            _ => 0.5 * (pa + pb),
        });
    }
    let mid = |a: u32, b: u32| first_edge_vertex + edges.get(a, b);
    let mut tris = Vec::with_capacity(triangles.len() * 4);
    for &[a, b, c] in triangles {
        let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
        tris.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
    }
    (out, tris)
}

/// One step of √3 subdivision: a vertex at every face centre, every old edge flipped to join
/// the centres on either side, old vertices relaxed towards their ring.
pub fn sqrt3_step(positions: &[Vec3], triangles: &[[u32; 3]]) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let edges = Edges::new(triangles);
    let (ring, boundary) = neighbourhoods(positions, &edges);
    let mut out: Vec<Vec3> = positions
        .iter()
        .enumerate()
        .map(|(v, &p)| {
            let (sum, n) = ring[v];
            if boundary[v].1 > 0 || n == 0 {
                return p;
            }
            let n = n as f32;
            let alpha = (4.0 - 2.0 * (std::f32::consts::TAU / n).cos()) / 9.0;
            (1.0 - alpha) * p + alpha / n * sum
        })
        .collect();
    let first_centre = out.len() as u32;
    out.extend(
        triangles
            .iter()
            .map(|t| t.iter().map(|&v| positions[v as usize]).sum::<Vec3>() / 3.0),
    );
    let mut tris = Vec::with_capacity(triangles.len() * 3);
    for (e, &(lo, hi)) in edges.ends.iter().enumerate() {
        match edges.faces[e] {
            // faces[0] traverses lo→hi, faces[1] hi→lo
            [Some(left), Some(right)] => {
                let (ml, mr) = (first_centre + left, first_centre + right);
                tris.push([lo, mr, ml]);
                tris.push([hi, ml, mr]);
            }
            [Some(left), None] => tris.push([lo, hi, first_centre + left]),
            [None, Some(right)] => tris.push([hi, lo, first_centre + right]),
            [None, None] => {}
        }
    }
    (out, tris)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cube of side 2 about the origin, wound outwards: far from round.
    fn cube() -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let p: Vec<Vec3> = (0..8)
            .map(|i| {
                let bit = |b: u32| if i & (1 << b) != 0 { 1.0 } else { -1.0 };
                Vec3::new(bit(0), bit(1), bit(2))
            })
            .collect();
        // each face as a quad (counter-clockwise seen from outside), split in two
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let t = quads
            .iter()
            .flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]])
            .collect();
        (p, t)
    }

    /// Closed and consistently wound: every directed edge appears exactly once, and its
    /// reverse too.
    fn assert_closed_and_oriented(tris: &[[u32; 3]]) {
        let mut directed = HashMap::new();
        for t in tris {
            for k in 0..3 {
                *directed.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        for (&(a, b), &n) in &directed {
            assert_eq!(n, 1, "edge {a}→{b} used {n} times");
            assert_eq!(directed.get(&(b, a)), Some(&1), "edge {a}→{b} has no twin");
        }
    }

    fn volume(p: &[Vec3], t: &[[u32; 3]]) -> f32 {
        t.iter()
            .map(|&[a, b, c]| p[a as usize].dot(p[b as usize].cross(p[c as usize])) / 6.0)
            .sum()
    }

    /// How far from a sphere: the spread of distances to the origin over vertices and face
    /// centres, relative to the largest.
    fn radius_spread(p: &[Vec3], t: &[[u32; 3]]) -> f32 {
        let centres = t
            .iter()
            .map(|tri| tri.iter().map(|&v| p[v as usize]).sum::<Vec3>() / 3.0);
        let r: Vec<f32> = p.iter().copied().chain(centres).map(Vec3::length).collect();
        let max = r.iter().copied().fold(f32::MIN, f32::max);
        let min = r.iter().copied().fold(f32::MAX, f32::min);
        (max - min) / max
    }

    #[test]
    fn loop_quadruples_faces_and_rounds_a_cube() {
        let (mut p, mut t) = cube();
        let first = radius_spread(&p, &t);
        let mut spread = first;
        for _ in 0..4 {
            let (v, e, f) = (p.len(), t.len() * 3 / 2, t.len());
            (p, t) = loop_step(&p, &t);
            assert_eq!((p.len(), t.len()), (v + e, 4 * f));
            assert_closed_and_oriented(&t);
            assert!(volume(&p, &t) > 0.0, "still wound outwards");
            let s = radius_spread(&p, &t);
            assert!(s < spread, "rounder: {s} < {spread}");
            spread = s;
        }
        // the limit of a cube is a rounded blob, not a sphere
        assert!(spread < first / 2.0, "rounder: {spread} vs {first}");
    }

    #[test]
    fn sqrt3_triples_faces_and_rounds_a_cube() {
        let (mut p, mut t) = cube();
        let first = radius_spread(&p, &t);
        for _ in 0..5 {
            let (v, f) = (p.len(), t.len());
            (p, t) = sqrt3_step(&p, &t);
            assert_eq!((p.len(), t.len()), (v + f, 3 * f));
            assert_closed_and_oriented(&t);
            assert!(volume(&p, &t) > 0.0, "still wound outwards");
        }
        let spread = radius_spread(&p, &t);
        assert!(spread < first / 3.0, "rounder: {spread} vs {first}");
    }

    #[test]
    fn boundaries_stay_open_and_keep_their_winding() {
        // a square of two triangles, both facing +z
        let p = vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        let t = vec![[0, 1, 2], [0, 2, 3]];
        for step in [loop_step, sqrt3_step] {
            let (q, s) = step(&p, &t);
            for &[a, b, c] in &s {
                let n = (q[b as usize] - q[a as usize]).cross(q[c as usize] - q[a as usize]);
                assert!(n.z > 0.0, "every new triangle faces +z");
                assert!(q.iter().all(|v| v.z == 0.0), "a flat mesh stays flat");
            }
        }
    }
}
