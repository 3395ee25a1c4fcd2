//! Smooth subdivision of triangle meshes, for the built-in default mesh: a sharp cusp needs many
//! vertices under a small brush, and Spot ships with 2.9k.
//!
//! Loop subdivision (Loop 1987) quadruples the triangles; √3 subdivision (Kobbelt 2000) triples
//! them. Mixing the two reaches a vertex count between Loop's powers of four. Both keep the
//! winding, so outward normals stay outward, and both handle boundary edges.
//!
//! Texture coordinates ride along per triangle corner ([`CornerUvs`]), interpolated linearly
//! inside each parent triangle, so a UV seam (an edge whose two sides map to different places
//! in the texture) stays a seam. √3 flips every edge, which would put a triangle across a seam,
//! so the `_uv` variant treats seams as Kobbelt treats boundaries: not flipped in the first of
//! two steps, split in three in the second (the pair refines them 1-to-3 like every other edge).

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

/// The vertices of a √3 step: the old ones relaxed towards their ring (boundary ones kept),
/// then one at every face centre, whose index starts at the second value.
fn sqrt3_vertices(positions: &[Vec3], triangles: &[[u32; 3]], edges: &Edges) -> (Vec<Vec3>, u32) {
    let (ring, boundary) = neighbourhoods(positions, edges);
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
    (out, first_centre)
}

/// One step of √3 subdivision: a vertex at every face centre, every old edge flipped to join
/// the centres on either side, old vertices relaxed towards their ring.
pub fn sqrt3_step(positions: &[Vec3], triangles: &[[u32; 3]]) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let edges = Edges::new(triangles);
    let (out, first_centre) = sqrt3_vertices(positions, triangles, &edges);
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

/// Texture coordinates of each triangle's three corners.
pub type CornerUvs = Vec<[[f32; 2]; 3]>;

/// The midpoint, the same bits whichever end comes first (a + b = b + a), so that an edge
/// shared by two triangles gets one coordinate and no seam appears where there was none.
fn mid2(a: [f32; 2], b: [f32; 2]) -> [f32; 2] {
    [(a[0] + b[0]) * 0.5, (a[1] + b[1]) * 0.5]
}

/// The point a third of the way from `a` to `b`.
fn third2(a: [f32; 2], b: [f32; 2]) -> [f32; 2] {
    [(2.0 * a[0] + b[0]) / 3.0, (2.0 * a[1] + b[1]) / 3.0]
}

fn centre2([a, b, c]: [[f32; 2]; 3]) -> [f32; 2] {
    [(a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0]
}

/// [`loop_step`] with corner texture coordinates: each child corner is a parent corner or the
/// midpoint of a parent edge, in the parent's own coordinates.
pub fn loop_step_uv(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    uvs: &[[[f32; 2]; 3]],
) -> (Vec<Vec3>, Vec<[u32; 3]>, CornerUvs) {
    let (p, t) = loop_step(positions, triangles);
    let children = uvs
        .iter()
        .flat_map(|&[a, b, c]| {
            let (ab, bc, ca) = (mid2(a, b), mid2(b, c), mid2(c, a));
            // the same four children, in the same order, as loop_step makes
            [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        })
        .collect();
    (p, t, children)
}

/// What a √3 step does with the seams of [`sqrt3_step_uv`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seams {
    /// Leave seam edges unflipped (the first of two steps).
    Keep,
    /// Split seam edges in three (the second of two steps).
    Trisect,
}

/// [`sqrt3_step`] with corner texture coordinates: face centres take the centre of their
/// face's coordinates, and seam edges are kept or trisected (see the module docs) instead of
/// flipped. Without seams it makes the same mesh as [`sqrt3_step`].
pub fn sqrt3_step_uv(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    uvs: &[[[f32; 2]; 3]],
    seams: Seams,
) -> (Vec<Vec3>, Vec<[u32; 3]>, CornerUvs) {
    let edges = Edges::new(triangles);
    let (mut out, first_centre) = sqrt3_vertices(positions, triangles, &edges);
    let corner = |f: u32, v: u32| -> [f32; 2] {
        let t = triangles[f as usize];
        let k = t.iter().position(|&x| x == v).unwrap_or(0);
        uvs[f as usize][k]
    };
    let centre = |f: u32| centre2(uvs[f as usize]);
    let same = |a: [f32; 2], b: [f32; 2]| a.map(f32::to_bits) == b.map(f32::to_bits);
    let mut tris = Vec::with_capacity(triangles.len() * 3);
    let mut corners: CornerUvs = Vec::with_capacity(triangles.len() * 3);
    for (e, &(lo, hi)) in edges.ends.iter().enumerate() {
        match edges.faces[e] {
            // faces[0] traverses lo→hi, faces[1] hi→lo
            [Some(left), Some(right)] => {
                let (ml, mr) = (first_centre + left, first_centre + right);
                let seam = !same(corner(left, lo), corner(right, lo))
                    || !same(corner(left, hi), corner(right, hi));
                if !seam {
                    tris.push([lo, mr, ml]);
                    corners.push([corner(left, lo), centre(right), centre(left)]);
                    tris.push([hi, ml, mr]);
                    corners.push([corner(left, hi), centre(left), centre(right)]);
                    continue;
                }
                match seams {
                    Seams::Keep => {
                        tris.push([lo, hi, ml]);
                        corners.push([corner(left, lo), corner(left, hi), centre(left)]);
                        tris.push([hi, lo, mr]);
                        corners.push([corner(right, hi), corner(right, lo), centre(right)]);
                    }
                    Seams::Trisect => {
                        let (a, b) = (positions[lo as usize], positions[hi as usize]);
                        let (e1, e2) = (out.len() as u32, out.len() as u32 + 1);
                        out.push((2.0 * a + b) / 3.0);
                        out.push((a + 2.0 * b) / 3.0);
                        let (l0, l1) = (corner(left, lo), corner(left, hi));
                        let (l13, l23) = (third2(l0, l1), third2(l1, l0));
                        let cl = centre(left);
                        tris.extend([[lo, e1, ml], [e1, e2, ml], [e2, hi, ml]]);
                        corners.extend([[l0, l13, cl], [l13, l23, cl], [l23, l1, cl]]);
                        let (r0, r1) = (corner(right, lo), corner(right, hi));
                        let (r13, r23) = (third2(r0, r1), third2(r1, r0));
                        let cr = centre(right);
                        tris.extend([[hi, e2, mr], [e2, e1, mr], [e1, lo, mr]]);
                        corners.extend([[r1, r23, cr], [r23, r13, cr], [r13, r0, cr]]);
                    }
                }
            }
            [Some(left), None] => {
                tris.push([lo, hi, first_centre + left]);
                corners.push([corner(left, lo), corner(left, hi), centre(left)]);
            }
            [None, Some(right)] => {
                tris.push([hi, lo, first_centre + right]);
                corners.push([corner(right, hi), corner(right, lo), centre(right)]);
            }
            [None, None] => {}
        }
    }
    (out, tris, corners)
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

    /// Corner coordinates of a per-vertex map (no seams), and of the same map with the +x
    /// face given its own chart (a seam around that face).
    fn cube_uvs(p: &[Vec3], t: &[[u32; 3]], seam: bool) -> CornerUvs {
        t.iter()
            .map(|tri| {
                let on_px = tri.iter().all(|&v| p[v as usize].x > 0.0);
                tri.map(|v| {
                    let q = p[v as usize];
                    if seam && on_px {
                        [5.0 + q.y, 5.0 + q.z]
                    } else {
                        [q.x + 2.0 * q.y, q.z - 0.5 * q.x]
                    }
                })
            })
            .collect()
    }

    /// Edges whose two triangles give an end different coordinates.
    fn seam_edges(t: &[[u32; 3]], uv: &[[[f32; 2]; 3]]) -> usize {
        let mut at: HashMap<(u32, u32), Vec<[u32; 4]>> = HashMap::new();
        for (tri, c) in t.iter().zip(uv) {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let (ua, ub) = (c[k].map(f32::to_bits), c[(k + 1) % 3].map(f32::to_bits));
                let (key, val) = if a < b {
                    ((a, b), [ua[0], ua[1], ub[0], ub[1]])
                } else {
                    ((b, a), [ub[0], ub[1], ua[0], ua[1]])
                };
                at.entry(key).or_default().push(val);
            }
        }
        at.values().filter(|v| v.iter().any(|x| *x != v[0])).count()
    }

    #[test]
    fn corner_coordinates_without_seams_make_the_plain_mesh_and_no_seam() {
        let (p, t) = cube();
        let uv = cube_uvs(&p, &t, false);
        let (p1, t1, uv1) = loop_step_uv(&p, &t, &uv);
        assert_eq!((p1.clone(), t1.clone()), loop_step(&p, &t));
        let (p2, t2, uv2) = sqrt3_step_uv(&p1, &t1, &uv1, Seams::Keep);
        assert_eq!((p2.clone(), t2.clone()), sqrt3_step(&p1, &t1));
        let (p3, t3, uv3) = sqrt3_step_uv(&p2, &t2, &uv2, Seams::Trisect);
        assert_eq!((p3, t3.clone()), sqrt3_step(&p2, &t2));
        assert_eq!(seam_edges(&t3, &uv3), 0);
        // a face centre takes the centre of its parent's coordinates (the map is linear)
        let (_, _, uvc) = sqrt3_step_uv(&p, &t, &uv, Seams::Keep);
        let first = sqrt3_step(&p, &t).1;
        let centre0 = centre2(uv[0]);
        let c0 = p.len() as u32;
        let found = first
            .iter()
            .zip(&uvc)
            .any(|(tri, c)| tri.iter().zip(c).any(|(&v, &x)| v == c0 && x == centre0));
        assert!(
            found,
            "face 0's centre carries its parent's centre coordinate"
        );
    }

    #[test]
    fn a_seam_stays_a_seam_and_is_refined_like_every_other_edge() {
        let (p, t) = cube();
        let uv = cube_uvs(&p, &t, true);
        let seams = seam_edges(&t, &uv);
        assert_eq!(seams, 4, "the +x face's outline");
        let (p1, t1, uv1) = loop_step_uv(&p, &t, &uv);
        assert_eq!(seam_edges(&t1, &uv1), 2 * seams);
        let (p2, t2, uv2) = sqrt3_step_uv(&p1, &t1, &uv1, Seams::Keep);
        assert_closed_and_oriented(&t2);
        assert_eq!(t2.len(), 3 * t1.len());
        assert_eq!(seam_edges(&t2, &uv2), 2 * seams, "kept, not flipped across");
        let (p3, t3, uv3) = sqrt3_step_uv(&p2, &t2, &uv2, Seams::Trisect);
        assert_closed_and_oriented(&t3);
        assert_eq!(t3.len(), 3 * t2.len() + 4 * 2 * seams);
        assert_eq!(p3.len(), p2.len() + t2.len() + 2 * 2 * seams);
        assert_eq!(
            seam_edges(&t3, &uv3),
            6 * seams,
            "each seam edge split in three"
        );
        assert!(volume(&p3, &t3) > 0.0);
        // no triangle straddles the seam: inside the +x chart every coordinate is ≥ 4
        for c in &uv3 {
            let in_chart = c.iter().filter(|x| x[0] > 3.5).count();
            assert!(
                in_chart == 0 || in_chart == 3,
                "a triangle across the seam: {c:?}"
            );
        }
    }
}
