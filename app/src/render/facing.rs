//! Back faces dropped on the CPU, before the draw (and the wireframe's edges along with them).
//!
//! The GPU culls the back faces of the culled draws anyway, but a software rasteriser
//! (llvmpipe) has shaded their vertices and set up each triangle on one thread by the time it
//! finds out. Testing the built-in mesh's 210k triangles against the eye here costs 2–4 ms on
//! one core (`bench --mesh builtin`, "drop back faces") and spares the rasteriser's single
//! queue thread that work for about half of them, about 7 ms a frame.
//!
//! Only triangles that are clearly back-facing go; one within [`EDGE_ON`] of edge-on stays, so
//! rounding can never drop a triangle the GPU would have drawn. What is left is drawn
//! two-sided: the GPU's own culling would test each triangle's winding after snapping its
//! corners to the sub-pixel grid, and a front-facing sliver along a contour (Spot's horn base)
//! can flip there and leave a one-pixel hole that shows the surface behind. The back faces
//! left are within [`EDGE_ON`] of edge-on and, on the closed surfaces whose draws are culled,
//! lie behind front faces, so the picture is otherwise the same.

use super::order::Draw;
use glam::Vec3;
use rayon::prelude::*;

/// A triangle is dropped only when the eye sees its back at more than this sine of an angle
/// (about 0.06°) away from edge-on.
pub const EDGE_ON: f32 = 1e-3;

/// Triangles per rayon task.
const CHUNK: usize = 16_384;

/// Whether the eye at `eye` clearly sees the back of the counter-clockwise triangle `t`.
///
/// Under a perspective projection, a triangle's winding on screen is the side of its plane
/// the eye is on, so this needs no matrix.
pub fn is_back_facing(positions: &[Vec3], [a, b, c]: [u32; 3], eye: Vec3) -> bool {
    let (Some(&a), Some(&b), Some(&c)) = (
        positions.get(a as usize),
        positions.get(b as usize),
        positions.get(c as usize),
    ) else {
        return false;
    };
    let normal = (b - a).cross(c - a);
    let to_triangle = a - eye;
    let side = normal.dot(to_triangle);
    // side² > EDGE_ON²·|n|²·|a − eye|² without the square roots; NaN compares false and stays
    side > 0.0
        && side * side > EDGE_ON * EDGE_ON * normal.length_squared() * to_triangle.length_squared()
}

/// `triangles` and their `draws` with the back faces seen from `eye` dropped from every culled
/// draw, which comes out two-sided (see the module docs); two-sided draws are kept whole.
/// Draws that lose every triangle are left out.
/// `parallel` spreads the work over rayon's threads, for a caller that waits on it; one
/// that runs beside the rasteriser's threads does better to leave them the other cores.
pub fn drop_back_faces(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    draws: &[Draw],
    eye: Vec3,
    parallel: bool,
) -> (Vec<[u32; 3]>, Vec<Draw>) {
    let mut front = Default::default();
    drop_back_faces_while(
        positions,
        triangles,
        draws,
        eye,
        parallel,
        &|| true,
        &mut front,
    );
    front
}

/// [`drop_back_faces`] into `front`, asking `go_on` every [`CHUNK`] triangles whether to go
/// on: false once it says no, with part of the result in `front` (the caller frees it when it
/// likes). On this thread, a worker's facing stops soon after it is told to.
pub fn drop_back_faces_while(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    draws: &[Draw],
    eye: Vec3,
    parallel: bool,
    go_on: &dyn Fn() -> bool,
    front: &mut (Vec<[u32; 3]>, Vec<Draw>),
) -> bool {
    let (out, kept) = front;
    out.clear();
    out.reserve(triangles.len());
    kept.clear();
    for draw in draws {
        if !go_on() {
            return false;
        }
        let range = draw.indices.start as usize / 3..draw.indices.end as usize / 3;
        let Some(source) = triangles.get(range) else {
            continue;
        };
        let start = out.len();
        if draw.culled {
            let front = |chunk: &[[u32; 3]]| -> Vec<[u32; 3]> {
                chunk
                    .iter()
                    .copied()
                    .filter(|&t| !is_back_facing(positions, t, eye))
                    .collect()
            };
            if parallel {
                // in order, so the Morton order that llvmpipe's vertex cache relies on stays
                let parts: Vec<Vec<[u32; 3]>> = source.par_chunks(CHUNK).map(front).collect();
                parts.iter().for_each(|part| out.extend_from_slice(part));
            } else {
                for chunk in source.chunks(CHUNK) {
                    if !go_on() {
                        return false;
                    }
                    out.extend(
                        chunk
                            .iter()
                            .copied()
                            .filter(|&t| !is_back_facing(positions, t, eye)),
                    );
                }
            }
        } else {
            out.extend_from_slice(source);
        }
        if out.len() > start {
            kept.push(Draw {
                surface: draw.surface,
                indices: (start * 3) as u32..(out.len() * 3) as u32,
                culled: false,
            });
        }
    }
    true
}

/// The `edges` with both ends on a triangle of `kept` (what [`drop_back_faces`] left), for the
/// wireframe. An edge whose two ends lie only on dropped triangles lies on dropped triangles
/// itself, hidden like them; an edge kept although both its triangles were dropped (its ends
/// are on kept ones) is hidden by the depth test, so the picture is the same. `parallel` as
/// for [`drop_back_faces`].
pub fn edges_on(
    num_vertices: usize,
    kept: &[[u32; 3]],
    edges: &[[u32; 2]],
    parallel: bool,
) -> Vec<[u32; 2]> {
    edges_on_vertices(&vertices_on(num_vertices, kept), edges, parallel)
}

/// Per vertex: whether a triangle of `kept` has a corner on it.
pub fn vertices_on(num_vertices: usize, kept: &[[u32; 3]]) -> Vec<bool> {
    let mut on_kept = vec![false; num_vertices];
    for &v in kept.iter().flatten() {
        if let Some(flag) = on_kept.get_mut(v as usize) {
            *flag = true;
        }
    }
    on_kept
}

/// Whether [`edges_on`] keeps the edge `[a, b]`, given [`vertices_on`] of its triangles: an
/// out-of-range index stays, as the GPU would have been given it anyway.
fn on_both_ends(on_kept: &[bool], [a, b]: [u32; 2]) -> bool {
    let kept_end = |v: u32| on_kept.get(v as usize).copied().unwrap_or(true);
    kept_end(a) && kept_end(b)
}

/// [`edges_on`] with the vertices of the kept triangles found already.
pub fn edges_on_vertices(on_kept: &[bool], edges: &[[u32; 2]], parallel: bool) -> Vec<[u32; 2]> {
    let on = |e: &[u32; 2]| on_both_ends(on_kept, *e);
    if parallel {
        edges.par_iter().copied().filter(on).collect()
    } else {
        edges.iter().copied().filter(on).collect()
    }
}

/// The edges of `beside` (triangles drawn in draws of their own beside the kept ones: a
/// stroke's, see [`super::order::TriangleOrder::two_sided`]) that [`edges_on`] left out, each
/// once: with them every edge of a drawn triangle is drawn, and none twice (the wireframe
/// blends, so an edge drawn twice would look darker). `on_kept` is [`vertices_on`] of the
/// kept triangles.
pub fn edges_beside(on_kept: &[bool], beside: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut edges = super::mesh::unique_edges(beside);
    edges.retain(|&e| !on_both_ends(on_kept, e));
    edges
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Mat4, Vec4Swizzles};

    /// Twice the signed screen area of `t` after the projection, positive counter-clockwise:
    /// what the rasteriser's cull decides on.
    fn screen_area(clip_from_world: Mat4, positions: &[Vec3], t: [u32; 3]) -> f32 {
        let [a, b, c] = t.map(|v| {
            let clip = clip_from_world * positions[v as usize].extend(1.0);
            clip.xy() / clip.w
        });
        (b - a).perp_dot(c - a)
    }

    /// A deterministic scatter of small triangles in front of the camera, every orientation.
    fn scatter(n: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut state = 0x2545_f491_u32;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            state as f32 / u32::MAX as f32 * 2.0 - 1.0
        };
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for i in 0..n as u32 {
            let centre = Vec3::new(next(), next(), next()) * 2.0;
            for _ in 0..3 {
                positions.push(centre + Vec3::new(next(), next(), next()) * 0.1);
            }
            triangles.push([3 * i, 3 * i + 1, 3 * i + 2]);
        }
        (positions, triangles)
    }

    #[test]
    fn only_what_the_projection_shows_from_behind_is_dropped() {
        let (positions, triangles) = scatter(4000);
        // the viewport's own camera, looking at the scatter from outside it
        let camera = crate::ui::camera::OrbitCamera {
            target: Vec3::new(0.2, -0.1, 0.0),
            distance: 6.5,
            yaw: 0.1,
            pitch: 0.15,
            fov_y: 0.8,
        };
        let (eye, clip_from_world) = (camera.eye(), camera.clip_from_world(1.3));
        let mut dropped = 0;
        for &t in &triangles {
            let area = screen_area(clip_from_world, &positions, t);
            if is_back_facing(&positions, t, eye) {
                assert!(area < 0.0, "{t:?} dropped with screen area {area}");
                dropped += 1;
            } else if area < 0.0 {
                // kept although seen from behind: only when nearly edge-on (in f64)
                let [a, b, c] = t.map(|v| positions[v as usize].as_dvec3());
                let n = (b - a).cross(c - a).normalize();
                let sine = n.dot((a - eye.as_dvec3()).normalize());
                assert!(sine < 2.0 * f64::from(EDGE_ON), "{t:?} kept at sine {sine}");
            }
        }
        // about half face away
        assert!((1500..2500).contains(&dropped), "{dropped} dropped");
    }

    #[test]
    fn edge_on_triangles_stay() {
        let positions = [Vec3::ZERO, Vec3::X, Vec3::new(0.0, 1.0, 1e-5)];
        // the eye lies almost in the triangle's plane, a hair on its back side
        assert!(!is_back_facing(
            &positions,
            [0, 1, 2],
            Vec3::new(0.5, -5.0, 0.0)
        ));
        assert!(is_back_facing(
            &positions,
            [0, 1, 2],
            Vec3::new(0.5, 0.5, -5.0)
        ));
        assert!(!is_back_facing(
            &positions,
            [0, 1, 2],
            Vec3::new(0.5, 0.5, 5.0)
        ));
        // a degenerate or out-of-range triangle is never dropped
        assert!(!is_back_facing(
            &positions,
            [0, 1, 1],
            Vec3::new(0.5, 0.5, -5.0)
        ));
        assert!(!is_back_facing(
            &positions,
            [0, 1, 9],
            Vec3::new(0.5, 0.5, -5.0)
        ));
    }

    #[test]
    fn two_sided_draws_are_kept_whole_and_the_order_is_kept() {
        // several rayon chunks per draw
        let n = 2 * CHUNK + 100;
        let (positions, triangles) = scatter(3 * n);
        let eye = Vec3::new(0.0, 0.0, 6.0);
        let at = |k: usize| (3 * k * n) as u32;
        let draws = [
            Draw {
                surface: 0,
                indices: at(0)..at(1),
                culled: true,
            },
            Draw {
                surface: 0,
                indices: at(1)..at(2),
                culled: false,
            },
            Draw {
                surface: 2,
                indices: at(2)..at(3),
                culled: true,
            },
        ];
        let front = |r: std::ops::Range<usize>| -> Vec<[u32; 3]> {
            triangles[r]
                .iter()
                .copied()
                .filter(|&t| !is_back_facing(&positions, t, eye))
                .collect()
        };
        let (first, last) = (front(0..n), front(2 * n..3 * n));
        let expected = [first.clone(), triangles[n..2 * n].to_vec(), last.clone()].concat();
        let (n0, n2) = (first.len() as u32, last.len() as u32);
        assert!(
            n0 < n as u32 && n2 < n as u32,
            "some back faces in each culled draw"
        );
        // the culled draws come out two-sided: the CPU did their culling
        let expected_draws = [
            Draw {
                surface: 0,
                indices: 0..3 * n0,
                culled: false,
            },
            Draw {
                surface: 0,
                indices: 3 * n0..3 * n0 + at(1),
                culled: false,
            },
            Draw {
                surface: 2,
                indices: 3 * n0 + at(1)..3 * (n0 + n2) + at(1),
                culled: false,
            },
        ];
        for parallel in [false, true] {
            let (out, kept) = drop_back_faces(&positions, &triangles, &draws, eye, parallel);
            assert!(out == expected, "parallel: {parallel}");
            assert_eq!(kept, expected_draws, "parallel: {parallel}");
        }
    }

    #[test]
    fn a_draw_seen_wholly_from_behind_disappears() {
        // one quad facing +z, seen from −z
        let positions = [Vec3::ZERO, Vec3::X, Vec3::ONE.with_z(0.0), Vec3::Y];
        let triangles = [[0, 1, 2], [0, 2, 3]];
        let draws = [Draw {
            surface: 1,
            indices: 0..6,
            culled: true,
        }];
        let (out, kept) = drop_back_faces(&positions, &triangles, &draws, -5.0 * Vec3::Z, true);
        assert!(out.is_empty() && kept.is_empty());
        let (out, kept) = drop_back_faces(&positions, &triangles, &draws, 5.0 * Vec3::Z, false);
        let two_sided = Draw {
            culled: false,
            ..draws[0].clone()
        };
        assert_eq!((out, kept), (triangles.to_vec(), vec![two_sided]));
    }

    #[test]
    fn edges_go_with_the_triangles_at_both_ends() {
        // two triangles of a strip; only the first is kept
        let kept = [[0, 1, 2]];
        let edges = [[0, 1], [1, 2], [0, 2], [1, 3], [2, 3], [3, 4], [2, 9]];
        let on = edges_on(5, &kept, &edges, true);
        // [1, 3] and [2, 3] belong to the dropped triangle only; [3, 4] to neither; [2, 9] has
        // an index past the vertices and stays
        assert_eq!(on, [[0, 1], [1, 2], [0, 2], [2, 9]]);
        assert!(edges_on(5, &[], &edges[..6], false).is_empty());
    }

    #[test]
    fn edges_beside_the_kept_ones_are_the_rest_of_their_triangles_edges_once() {
        // a fan of four triangles around vertex 0; the first two are kept
        let fan = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]];
        let all = crate::render::mesh::unique_edges(&fan);
        let on_kept = vertices_on(6, &fan[..2]);
        let kept = edges_on_vertices(&on_kept, &all, false);
        assert_eq!(kept, edges_on(6, &fan[..2], &all, true));
        // the last three drawn beside them (one of them kept already)
        let beside = edges_beside(&on_kept, &fan[1..]);
        let mut drawn = [kept.clone(), beside.clone()].concat();
        drawn.sort_unstable();
        assert!(drawn.windows(2).all(|w| w[0] != w[1]), "{drawn:?}");
        assert_eq!(drawn, all, "every edge of the drawn triangles");
        assert_eq!(beside, [[0, 4], [0, 5], [3, 4], [4, 5]]);
    }

    #[test]
    fn a_closed_mesh_keeps_exactly_its_front_edges_seen_from_outside() {
        // an octahedron seen along +x from far away: the four faces at x > 0 face the eye
        let positions = [
            Vec3::X,
            Vec3::NEG_X,
            Vec3::Y,
            Vec3::NEG_Y,
            Vec3::Z,
            Vec3::NEG_Z,
        ];
        let triangles = [
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        let draws = [Draw {
            surface: 0,
            indices: 0..24,
            culled: true,
        }];
        let eye = Vec3::new(50.0, 0.0, 0.0);
        let (kept, _) = drop_back_faces(&positions, &triangles, &draws, eye, false);
        assert_eq!(kept, [[0, 2, 4], [3, 0, 4], [2, 0, 5], [0, 3, 5]]);
        let edges = crate::render::mesh::unique_edges(&triangles);
        assert_eq!(edges.len(), 12);
        // the four spokes from vertex 0 and the square around it; never the four at x < 0
        let on = edges_on(positions.len(), &kept, &edges, false);
        assert_eq!(on, edges_on(positions.len(), &kept, &edges, true));
        assert_eq!(
            on,
            [
                [0, 2],
                [0, 3],
                [0, 4],
                [0, 5],
                [2, 4],
                [2, 5],
                [3, 4],
                [3, 5]
            ]
        );
    }
}
