//! Strokes and undo history on real meshes.

use crate::fixtures::fixture;
use glam::Vec3;
use kelvin_sculpt::document::history::History;
use kelvin_sculpt::document::stroke::{CULL_TOLERANCE, FOLD_TOLERANCE, Stroke};
use kelvin_sculpt::document::{Document, Geometry};
use kelvinlets::{BrushShape, Falloff, Material};
use proptest::prelude::*;

pub(crate) fn spot() -> Document {
    Document::open(&fixture("spot/spot_quadrangulated.obj"), &mut |_| {}).unwrap()
}

pub(crate) fn shape(eps: f64, sharpness: f64, locality: f64) -> BrushShape {
    BrushShape::new(
        eps,
        Material::default(),
        Falloff::Sharp {
            sharpness,
            locality,
        },
    )
    .unwrap()
}

/// A unit UV sphere of `n` rings of `n` vertices (no poles), two triangles per quad.
pub(crate) fn uv_sphere(n: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut positions = Vec::new();
    for i in 0..n {
        let theta = std::f32::consts::PI * (i as f32 + 0.5) / n as f32;
        for j in 0..n {
            let phi = std::f32::consts::TAU * j as f32 / n as f32;
            positions.push(Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            ));
        }
    }
    let mut triangles = Vec::new();
    for i in 0..n - 1 {
        for j in 0..n {
            let a = (i * n + j) as u32;
            let b = (i * n + (j + 1) % n) as u32;
            let (c, d) = (a + n as u32, b + n as u32);
            triangles.extend([[a, c, b], [b, c, d]]);
        }
    }
    (positions, triangles)
}

fn snapshot(g: &Geometry) -> (Vec<[u32; 3]>, Vec<[u32; 3]>) {
    let b = |v: &[Vec3]| v.iter().map(|p| p.to_array().map(f32::to_bits)).collect();
    (b(&g.world_positions), b(&g.world_normals))
}

#[test]
fn the_grabbed_vertex_follows_the_drag_and_far_vertices_stay() {
    let mut doc = spot();
    let g = &mut doc.geometry;
    let center = g.world_positions[100];
    let mut stroke = Stroke::begin(g, shape(0.05, 0.5, 1.5), center, Some(0)).unwrap();
    assert!(stroke.num_affected() > 0 && stroke.num_affected() < g.world_positions.len());
    let before = g.world_positions.to_vec();
    for d in [Vec3::new(0.0, 0.02, 0.0), Vec3::new(0.01, 0.05, -0.02)] {
        stroke.update(g, d).unwrap();
        let moved = g.world_positions[100] - center;
        assert!((moved - d).length() <= 1e-6, "u(c) = {moved}, d = {d}");
    }
    let last = Vec3::new(0.01, 0.05, -0.02);
    let (step, _) = stroke.finish(g);
    let changed: Vec<usize> = (0..before.len())
        .filter(|&i| before[i] != g.world_positions[i])
        .collect();
    assert_eq!(step.deltas[0].len(), changed.len());
    let listed: Vec<usize> = step.deltas[0]
        .indices()
        .iter()
        .map(|&v| v as usize)
        .collect();
    assert_eq!(listed, changed);
    // the exact end moves every vertex its field reaches in f32, but a local brush moves few
    // by more than the preview's tolerance
    let visible = (0..before.len())
        .filter(|&i| {
            before[i].distance(g.world_positions[i]) > CULL_TOLERANCE as f32 * last.length()
        })
        .count();
    assert!(
        visible < before.len() / 2,
        "a local brush moved {visible} of {}",
        before.len()
    );
    assert!((g.world_positions[100] - (center + last)).length() <= 1e-6);
}

/// Grabbing a vertex moves it by the whole drag; grabbing the middle of a face much larger than
/// ε moves no vertex by much (the stroke says how little, for the window's hint).
#[test]
fn the_largest_move_says_whether_the_surface_followed() {
    let mut doc = spot();
    let g = &mut doc.geometry;
    let center = g.world_positions[100];
    let mut stroke = Stroke::begin(g, shape(0.05, 0.0, 1.0), center, Some(0)).unwrap();
    assert_eq!(stroke.largest_move_fraction(), None, "not moved yet");
    let d = Vec3::new(0.0, 0.03, 0.0);
    stroke.update(g, d).unwrap();
    let f = stroke.largest_move_fraction().unwrap();
    assert!(
        (f - 1.0).abs() < 1e-3,
        "the grabbed vertex moved {f} of the drag"
    );

    // the middle of a face of the 1-unit box, with ε a tenth of its half-diagonal
    let mut doc = Document::open(&fixture("Box/glTF/Box.gltf"), &mut |_| {}).unwrap();
    let g = &mut doc.geometry;
    let t = g.world_triangles[0].map(|v| g.world_positions[v as usize]);
    let center = (t[0] + t[1] + t[2]) / 3.0;
    let eps = f64::from(t[0].distance(center)) * 0.1;
    let mut stroke = Stroke::begin(g, shape(eps, 0.0, 1.0), center, Some(0)).unwrap();
    stroke.update(g, Vec3::splat(0.1)).unwrap();
    let f = stroke.largest_move_fraction().unwrap();
    assert!(
        f < 0.01,
        "a small brush on a large face moved a vertex {f} of the drag"
    );
}

#[test]
fn linked_instances_follow_a_stroke_on_one_of_them() {
    let mut doc =
        Document::open(&fixture("SimpleMeshes/glTF/SimpleMeshes.gltf"), &mut |_| {}).unwrap();
    let g = &mut doc.geometry;
    let second = &g.instances[1];
    let off = second.world_offset as usize;
    let center = g.world_positions[off + 2];
    let mut stroke = Stroke::begin(g, shape(0.5, 0.0, 0.0), center, Some(1)).unwrap();
    stroke.update(g, Vec3::new(0.0, 0.0, 0.3)).unwrap();
    let _ = stroke.finish(g);
    assert!((g.world_positions[off + 2] - (center + Vec3::new(0.0, 0.0, 0.3))).length() < 1e-6);
    // the other instance shows the same local edit in its own frame
    for inst in &g.instances {
        for (v, &local) in g.sets[0].positions.iter().enumerate() {
            let w = g.world_positions[inst.world_offset as usize + v];
            assert!((w - inst.world_from_local.transform_point3(local)).length() < 1e-6);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]
    #[test]
    fn undo_all_restores_the_original_and_redo_all_the_end_bit_for_bit(
        strokes in prop::collection::vec(
            (0usize..2930, -0.05f32..0.05, -0.05f32..0.05, -0.05f32..0.05, 0.02f64..0.2, 0.0f64..=1.0, 0.0f64..=2.0),
            1..6,
        )
    ) {
        let mut doc = spot();
        let g = &mut doc.geometry;
        let original = snapshot(g);
        let mut history = History::default();
        for (v, dx, dy, dz, eps, s, l) in strokes {
            let center = g.world_positions[v];
            let mut stroke = Stroke::begin(g, shape(eps, s, l), center, None).unwrap();
            stroke.update(g, Vec3::new(dx, dy, dz) * 0.5).unwrap();
            stroke.update(g, Vec3::new(dx, dy, dz)).unwrap();
            history.push(stroke.finish(g).0);
        }
        let end = snapshot(g);
        while history.undo(&mut doc) {}
        prop_assert_eq!(snapshot(&doc.geometry), original);
        while history.redo(&mut doc) {}
        prop_assert_eq!(snapshot(&doc.geometry), end);
    }
}

#[test]
fn the_memory_budget_drops_the_oldest_steps() {
    let mut doc = spot();
    let g = &mut doc.geometry;
    let mut history = History::new(200_000);
    for k in 0..20 {
        let center = g.world_positions[k * 97];
        let mut stroke = Stroke::begin(g, shape(0.3, 0.0, 0.0), center, None).unwrap();
        stroke.update(g, Vec3::Y * 0.01).unwrap();
        history.push(stroke.finish(g).0);
    }
    assert!(history.ram_bytes() <= 200_000 || history.undo_len() == 1);
    assert!(history.undo_len() < 20);
    let kept = history.undo_len();
    let mut undone = 0;
    while history.undo(&mut doc) {
        undone += 1;
    }
    assert_eq!(undone, kept);
}

#[test]
fn a_session_tracks_unsaved_edits_through_undo_and_redo() {
    use kelvin_sculpt::document::session::Session;
    let mut s = Session::new(spot());
    assert!(!s.is_modified());
    let origin = Vec3::new(0.0, 0.2, 3.0);
    let pick = s
        .pick(origin, Vec3::new(0.0, 0.0, -1.0))
        .expect("the ray hits Spot");
    assert!(pick.hit.point.z > 0.0 && pick.hit.point.z < 1.1);
    // a brush much wider than a triangle, so the mesh's linear interpolation between vertices
    // carries the grabbed surface point (almost) exactly by d
    s.begin_stroke(pick, shape(0.3, 0.0, 1.0)).unwrap();
    s.drag(Vec3::new(0.0, 0.0, 0.1)).unwrap();
    s.end_stroke();
    assert!(s.is_modified());
    // the refit BVH sees the pulled surface
    let again = s.pick(origin, Vec3::new(0.0, 0.0, -1.0)).unwrap();
    assert!(
        (again.hit.point.z - (pick.hit.point.z + 0.1)).abs() < 5e-3,
        "{} vs {}",
        again.hit.point.z,
        pick.hit.point.z
    );
    s.mark_saved();
    assert!(!s.is_modified());
    assert!(s.undo());
    assert!(s.is_modified());
    assert!(s.redo());
    assert!(!s.is_modified());
    // undo, then a different stroke: same depth of history, different geometry
    assert!(s.undo());
    s.begin_stroke(pick, shape(0.1, 0.0, 0.0)).unwrap();
    s.drag(Vec3::new(0.05, 0.0, 0.0)).unwrap();
    s.end_stroke();
    assert!(s.is_modified());
}

/// The window uploads only `Stroke::world_runs` after each update: every world vertex whose
/// position or normal changed must lie inside them, on a plain mesh and on linked instances.
#[test]
fn world_runs_cover_every_vertex_an_update_changes() {
    let mut docs = vec![spot()];
    docs.push(
        Document::open(&fixture("SimpleMeshes/glTF/SimpleMeshes.gltf"), &mut |_| {}).unwrap(),
    );
    for mut doc in docs {
        let g = &mut doc.geometry;
        let center = g.world_positions[2];
        let mut stroke = Stroke::begin(g, shape(0.3, 0.5, 1.5), center, Some(0)).unwrap();
        let runs = stroke.world_runs().to_vec();
        let before = snapshot(g);
        stroke.update(g, Vec3::new(0.02, 0.05, -0.01)).unwrap();
        let after = snapshot(g);
        let inside = |i: usize| runs.iter().any(|r| r.contains(&(i as u32)));
        let mut changed = 0;
        for i in 0..before.0.len() {
            if before.0[i] != after.0[i] || before.1[i] != after.1[i] {
                changed += 1;
                assert!(inside(i), "vertex {i} changed outside the uploaded runs");
            }
        }
        assert!(changed > 0, "the stroke changed something");
        assert!(
            runs.windows(2).all(|w| w[0].end <= w[1].start),
            "sorted, disjoint"
        );
    }
}

/// The viewport draws `Stroke::fold_runs` two-sided and may cull the rest: every vertex that
/// an update moves by more than `FOLD_TOLERANCE` of the drag must lie inside them, and most of
/// a large mesh outside the brush's outer ring must not.
#[test]
fn fold_runs_hold_every_vertex_that_moves_much() {
    let mut doc = spot();
    let g = &mut doc.geometry;
    let center = g.world_positions[100];
    // a cusped bi-Laplacian: a local brush, whose outer ring holds a small part of the mesh
    let mut stroke = Stroke::begin(g, shape(0.05, 1.0, 2.0), center, Some(0)).unwrap();
    let runs = stroke.fold_runs().to_vec();
    let before = g.world_positions.to_vec();
    let d = Vec3::new(0.02, 0.05, -0.01);
    stroke.update(g, d).unwrap();
    let inside = |i: usize| runs.iter().any(|r| r.contains(&(i as u32)));
    let limit = FOLD_TOLERANCE as f32 * d.length();
    let mut far = 0;
    for (i, (p, q)) in before.iter().zip(g.world_positions.iter()).enumerate() {
        if p.distance(*q) > limit {
            assert!(
                inside(i),
                "vertex {i} moved {} outside the fold runs",
                p.distance(*q)
            );
        }
        far += usize::from(!inside(i));
    }
    assert!(inside(100), "the grabbed vertex folds");
    assert!(
        far > before.len() / 2,
        "only {far} vertices outside the fold runs"
    );
}

/// The viewport draws `Stroke::world_triangles` two-sided: they must hold every triangle
/// with a corner that an update moves or that may fold (`fold_runs`), in every linked
/// instance, and only triangles with a corner in `world_runs`, ascending and once each.
#[test]
fn world_triangles_hold_every_triangle_a_moving_vertex_touches() {
    let mut docs = vec![spot()];
    docs.push(
        Document::open(&fixture("SimpleMeshes/glTF/SimpleMeshes.gltf"), &mut |_| {}).unwrap(),
    );
    for (k, mut doc) in docs.into_iter().enumerate() {
        let g = &mut doc.geometry;
        let center = g.world_positions[2];
        let mut stroke = Stroke::begin(g, shape(0.05, 1.0, 2.0), center, Some(0)).unwrap();
        let tris = stroke.world_triangles(g);
        let (runs, folds) = (stroke.world_runs().to_vec(), stroke.fold_runs().to_vec());
        let before = g.world_positions.to_vec();
        stroke.update(g, Vec3::new(0.02, 0.05, -0.01)).unwrap();
        let in_runs = |runs: &[std::ops::Range<u32>], v: u32| runs.iter().any(|r| r.contains(&v));
        let moved = |v: u32| before[v as usize] != g.world_positions[v as usize];
        let mut wanted = 0;
        for (t, tri) in g.world_triangles.iter().enumerate() {
            let listed = tris.binary_search(&(t as u32)).is_ok();
            if tri.iter().any(|&v| moved(v) || in_runs(&folds, v)) {
                wanted += 1;
                assert!(
                    listed,
                    "mesh {k}: triangle {t} {tri:?} moves but is not listed"
                );
            }
            if listed {
                assert!(
                    tri.iter().any(|&v| in_runs(&runs, v)),
                    "mesh {k}: triangle {t}"
                );
            }
        }
        assert!(wanted > 0, "mesh {k}: the stroke moved something");
        assert!(
            tris.windows(2).all(|w| w[0] < w[1]),
            "mesh {k}: ascending, once"
        );
        // (the second mesh is two triangles in all)
        assert!(
            k > 0 || tris.len() < g.world_triangles.len() / 2,
            "mesh {k}: a local brush lists {} of {} triangles",
            tris.len(),
            g.world_triangles.len()
        );
    }
}

/// A grab at a vertex of any instance, with no pick to say which: the copy whose surface is
/// there moves (and with it every linked copy), on every fixture with linked instances.
#[test]
fn a_grab_at_a_world_point_moves_the_instance_whose_surface_is_there() {
    let mut checked = 0;
    for rel in crate::fixtures::MESHES {
        let doc = Document::open(&fixture(rel), &mut |_| {}).unwrap();
        let g0 = &doc.geometry;
        for (i, inst) in g0.instances.iter().enumerate() {
            let linked = g0.instances.iter().filter(|o| o.set == inst.set).count();
            if linked < 2 {
                continue;
            }
            let n = g0.sets[inst.set].positions.len();
            let off = inst.world_offset as usize;
            let world = &g0.world_positions[off..off + n];
            let (lo, hi) = world
                .iter()
                .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(l, h), &p| {
                    (l.min(p), h.max(p))
                });
            let size = (hi - lo).length().max(1e-6);
            // the vertex of this instance that is farthest from its box centre (a corner)
            let mid = (lo + hi) * 0.5;
            let v = (0..n)
                .max_by(|&a, &b| world[a].distance(mid).total_cmp(&world[b].distance(mid)))
                .unwrap();
            let center = world[v];
            let d = Vec3::new(0.3, 0.5, -0.2) * (0.05 * size);
            let mut g = doc.geometry.clone();
            let mut stroke =
                Stroke::begin(&g, shape(0.2 * size as f64, 0.0, 1.0), center, None).unwrap();
            stroke.update(&mut g, d).unwrap();
            let _ = stroke.finish(&mut g);
            let tol = 1e-4 * d.length() + 1e-6 * size;
            let followed = (0..g.world_positions.len()).any(|w| {
                g0.world_positions[w].distance(center) <= 1e-6 * size
                    && (g.world_positions[w] - (center + d)).length() <= tol
            });
            assert!(
                followed,
                "{rel}: a grab at vertex {v} of instance {i} ({}) left it behind",
                inst.label
            );
            checked += 1;
        }
    }
    assert!(checked >= 12, "only {checked} linked instances checked");
}

/// `apply` and the stroke's end are exact: every vertex of a sphere matches a direct `f64`
/// evaluation of the brush within `f32` rounding, including those past the preview's radius.
#[test]
fn a_finished_stroke_matches_the_f64_field_on_every_vertex() {
    let n = 96;
    let (positions, triangles) = uv_sphere(n);
    let count = triangles.len();
    let set = kelvin_sculpt::document::VertexSet::new(positions.clone(), triangles, None);
    let instance = kelvin_sculpt::document::Instance {
        set: 0,
        world_from_local: glam::Mat4::IDENTITY,
        local_from_world: glam::Mat4::IDENTITY,
        triangles: 0..count,
        world_offset: 0,
        label: "sphere".into(),
    };
    for (sharpness, locality) in [(0.0, 2.0), (0.5, 1.5), (1.0, 2.0)] {
        let mut g = Geometry::new(vec![set.clone()], vec![instance.clone()]);
        let center = positions[n * n / 2 + 7];
        let d = Vec3::new(0.1, 0.05, -0.08);
        let brush_shape = shape(0.1, sharpness, locality);
        let preview_radius = brush_shape.influence_radius(CULL_TOLERANCE).unwrap() as f32;
        let mut stroke = Stroke::begin(&g, brush_shape.clone(), center, None).unwrap();
        stroke.update(&mut g, d).unwrap();
        let _ = stroke.finish(&mut g);
        let brush = kelvinlets::GrabBrush::new(brush_shape, center, d).unwrap();
        let mut beyond = 0;
        for (p, got) in positions.iter().zip(&g.sets[0].positions) {
            let want = p.as_dvec3() + brush.displacement_at_f64(p.as_dvec3());
            // the f32 passes hold 1.5e-6·|d| of the f64 brush, plus rounding of the sum
            let tol = 2e-6 * d.length() as f64 + 2.0 * f32::EPSILON as f64;
            let err = (got.as_dvec3() - want).length();
            assert!(err <= tol, "s={sharpness} l={locality}: {p} off by {err:e}");
            if p.distance(center) > preview_radius && got != p {
                beyond += 1;
            }
        }
        // the preview's cut would have left these where they were
        assert!(
            beyond > 0,
            "s={sharpness} l={locality}: nothing past the preview moved"
        );
    }
}

/// A stroke's end leaves every normal as a fresh computation from the final positions would,
/// both where its far field moved most of the mesh (all normals recomputed at once) and where
/// a compact brush moved a few vertices (the region around them).
#[test]
fn the_end_leaves_the_normals_of_the_final_positions_far_field_or_local() {
    for (eps, locality, most) in [(0.2, 0.0, true), (0.02, 2.0, false)] {
        let mut doc = spot();
        let g = &mut doc.geometry;
        let center = g.world_positions[100];
        let before = g.world_positions.to_vec();
        let mut stroke = Stroke::begin(g, shape(eps, 0.0, locality), center, Some(0)).unwrap();
        stroke.update(g, Vec3::new(0.01, 0.04, -0.02)).unwrap();
        let previewed = g.world_positions.to_vec();
        let (_, runs) = stroke.finish(g);
        let moved = (0..before.len())
            .filter(|&i| before[i] != g.world_positions[i])
            .count();
        assert_eq!(moved * 4 >= before.len(), most, "ε {eps}: {moved} moved");
        let mut fresh = g.sets[0].clone();
        fresh.recompute_all_normals();
        let bits = |v: &[Vec3]| -> Vec<[u32; 3]> {
            v.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
        };
        assert_eq!(bits(&g.sets[0].normals), bits(&fresh.normals), "ε {eps}");
        // the world copy (identity instance) follows, and the runs cover what the end changed
        // beyond the preview
        assert_eq!(bits(&g.world_normals), bits(&fresh.normals), "ε {eps}");
        for (i, (a, b)) in previewed.iter().zip(g.world_positions.iter()).enumerate() {
            if a != b {
                assert!(runs.iter().any(|r| r.contains(&(i as u32))), "vertex {i}");
            }
        }
    }
}

/// The end evaluates the mesh in pieces of 65,536 vertices: on a sphere of 160,000 placed by a
/// scale and a translation, with the preview straddling a piece boundary, every vertex equals,
/// bit for bit, one pass of the kernels over the whole stroke-start pose mapped back to the
/// set's frame; undo and redo of the stored step give both sides back exactly.
#[test]
fn the_end_in_pieces_equals_one_pass_over_the_whole_mesh() {
    let mut doc = placed_sphere(400);
    let world_from_local = doc.geometry.instances[0].world_from_local;
    let g = &mut doc.geometry;
    let start_local = g.sets[0].positions.clone();
    let start_world = g.world_positions.to_vec();
    // the vertex at the first piece boundary, and a brush whose preview reaches both sides
    let center = start_world[65_536];
    let brush_shape = shape(0.05, 0.5, 1.0);
    let d = Vec3::new(0.02, 0.1, -0.03);
    let mut stroke = Stroke::begin(g, brush_shape.clone(), center, Some(0)).unwrap();
    stroke.update(g, d * 0.5).unwrap();
    stroke.update(g, d).unwrap();
    let (step, _) = stroke.finish(g);
    let mut moved = vec![Vec3::ZERO; start_world.len()];
    kelvinlets::GrabBrush::new(brush_shape, center, d)
        .unwrap()
        .deform_par(&start_world, &mut moved)
        .unwrap();
    let local_from_world = world_from_local.inverse();
    let bits = |p: Vec3| p.to_array().map(f32::to_bits);
    let mut beyond_first_piece = 0;
    for (v, got) in g.sets[0].positions.iter().enumerate() {
        let want = if bits(moved[v]) == bits(start_world[v]) {
            start_local[v]
        } else {
            local_from_world.transform_point3(moved[v])
        };
        assert_eq!(bits(*got), bits(want), "vertex {v}");
        beyond_first_piece += usize::from(v >= 65_536 && got != &start_local[v]);
    }
    assert!(beyond_first_piece > 1000, "{beyond_first_piece}");
    let after: Vec<[u32; 3]> = g.sets[0].positions.iter().map(|&p| bits(p)).collect();
    let mut history = History::default();
    history.push(step);
    assert!(history.undo(&mut doc));
    let now = |doc: &Document| -> Vec<[u32; 3]> {
        doc.geometry.sets[0]
            .positions
            .iter()
            .map(|&p| bits(p))
            .collect()
    };
    assert_eq!(
        now(&doc),
        start_local.iter().map(|&p| bits(p)).collect::<Vec<_>>()
    );
    assert!(history.redo(&mut doc));
    assert_eq!(now(&doc), after);
}

/// The session refits only what a stroke, an undo or a redo moved (the brush's neighbourhood,
/// with the far field's drift as slack): after each, picks from every side equal a brute-force
/// ray cast over the current mesh, where the surface moved and where it did not.
#[test]
fn picks_after_strokes_undo_and_redo_equal_the_brute_force() {
    use kelvin_sculpt::document::bvh::raycast_brute_force;
    use kelvin_sculpt::document::session::Session;
    let mut s = Session::new(spot());
    let check = |s: &Session, round: usize| {
        let g = &s.document.geometry;
        for k in 0..400 {
            let a = k as f32 * 0.37 + round as f32;
            let origin = Vec3::new(a.cos() * 2.5, 0.4 * (a * 1.3).sin(), a.sin() * 2.5);
            let aim = Vec3::new(0.1 * (a * 2.1).cos(), 0.3 * (a * 0.7).sin(), 0.0);
            let want = raycast_brute_force(
                &g.world_positions,
                &g.world_triangles,
                origin,
                aim - origin,
                f32::INFINITY,
            );
            let got = s.pick(origin, aim - origin).map(|p| p.hit);
            assert_eq!(got, want, "round {round}, ray {k}");
        }
    };
    let origin = Vec3::new(0.0, 0.2, 3.0);
    let mut round = 0;
    // a far-reaching Kelvinlet (its far field moves the whole mesh a little) and a compact
    // bi-Laplacian, each pulled far
    for (eps, locality) in [(0.3, 0.0), (0.08, 2.0), (0.2, 1.0)] {
        let pick = s.pick(origin, Vec3::new(0.0, 0.0, -1.0)).unwrap();
        s.begin_stroke(pick, shape(eps, 0.5, locality)).unwrap();
        s.drag(Vec3::new(0.05, 0.1, 0.2)).unwrap();
        s.end_stroke();
        check(&s, round);
        round += 1;
    }
    for _ in 0..3 {
        assert!(s.undo());
        check(&s, round);
        round += 1;
    }
    for _ in 0..2 {
        assert!(s.redo());
        check(&s, round);
        round += 1;
    }
}

/// A sphere of `n` × `n` vertices placed by a scale and a translation (so the end maps between
/// the set's frame and the world), as a document.
fn placed_sphere(n: usize) -> Document {
    sphere_document(n, PLACED)
}

/// Scale 2.5 about (0.5, −1, 3): a placement whose round trips between frames are inexact.
pub(crate) const PLACED: glam::Mat4 = glam::Mat4::from_cols_array(&[
    2.5, 0.0, 0.0, 0.0, 0.0, 2.5, 0.0, 0.0, 0.0, 0.0, 2.5, 0.0, 0.5, -1.0, 3.0, 1.0,
]);

/// A sphere of `n` × `n` vertices placed by `world_from_local`, as a document.
pub(crate) fn sphere_document(n: usize, world_from_local: glam::Mat4) -> Document {
    let (positions, triangles) = uv_sphere(n);
    let count = triangles.len();
    let set = kelvin_sculpt::document::VertexSet::new(positions, triangles, None);
    let instance = kelvin_sculpt::document::Instance {
        set: 0,
        world_from_local,
        local_from_world: world_from_local.inverse(),
        triangles: 0..count,
        world_offset: 0,
        label: "sphere".into(),
    };
    let mut doc = spot();
    doc.geometry = Geometry::new(vec![set], vec![instance]);
    doc
}

/// Everything a settled end leaves behind, as bits: the set's positions and normals, the world
/// copies, and how many steps there are to undo.
fn settled_state(s: &kelvin_sculpt::document::session::Session) -> (Vec<[u32; 3]>, usize) {
    let g = &s.document.geometry;
    let set = &g.sets[0];
    let bits = set
        .positions
        .iter()
        .chain(&set.normals)
        .chain(g.world_positions.iter())
        .chain(&g.world_normals)
        .map(|p| p.to_array().map(f32::to_bits))
        .collect();
    (bits, s.history.undo_len())
}

/// Polls a released end until it settles (a worker that never finishes fails the test after a
/// minute instead of hanging it).
fn settle(s: &mut kelvin_sculpt::document::session::Session) {
    let start = std::time::Instant::now();
    // the end, and the older steps that its step pushed to disk, written on a worker after it
    while s.is_busy() || s.is_writing_history() {
        s.poll_pending();
        assert!(start.elapsed().as_secs() < 60, "the end never settled");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
}

/// With a history that keeps little in memory, released ends write the older steps to disk
/// on a worker after them ([`History::spill_ahead`]): stroke by stroke the session settles to the
/// state and the history (the same steps on disk, the same bytes) of ends on the calling
/// thread, a copy made while an end runs settles it the same way, and every step undoes to
/// the same bits.
#[test]
fn released_ends_spill_older_steps_as_ends_in_place_do() {
    use kelvin_sculpt::document::history::{DEFAULT_BUDGET_BYTES, Spill};
    use kelvin_sculpt::document::session::Session;
    let dir = std::env::temp_dir().join(format!("kelvin-spill-ahead-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let small = || {
        let spill = Spill {
            dir: dir.clone(),
            ram_bytes: 16 << 10,
            disk_bytes: 1 << 30,
        };
        History::spilling(DEFAULT_BUDGET_BYTES, spill)
    };
    let mut in_place = Session::new(sphere_document(60, glam::Mat4::IDENTITY));
    in_place.history = small();
    let mut released = in_place.clone();
    released.history = small();
    let history_of = |s: &Session| (s.history.ram_bytes(), s.history.disk_bytes());
    let mut states = vec![settled_state(&in_place)];
    for k in 0..8 {
        let g = &in_place.document.geometry;
        let center = g.world_positions[(k * 431 + 100) % g.world_positions.len()];
        let drag = Vec3::new(0.05, 0.1 * (k % 3) as f32, -0.04);
        for s in [&mut in_place, &mut released] {
            let at = s.pick(center * 3.0, -center).unwrap();
            s.begin_stroke(at, shape(0.15, 0.5, 1.5)).unwrap();
            s.drag(drag).unwrap();
        }
        in_place.end_stroke().unwrap();
        released.release_stroke().unwrap();
        let mut copy = (k == 5).then(|| released.clone());
        if k == 3 {
            // an undo and a redo as soon as the end lands, while the older steps may still
            // be on their way to disk: they wait for the write, and give the same bits
            let start = std::time::Instant::now();
            while !released.poll_pending() {
                assert!(start.elapsed().as_secs() < 60, "the end never settled");
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            assert!(released.undo() && in_place.undo());
            assert_eq!(settled_state(&released), settled_state(&in_place), "undone");
            assert!(released.redo() && in_place.redo());
        }
        settle(&mut released);
        assert_eq!(
            settled_state(&released),
            settled_state(&in_place),
            "stroke {k}"
        );
        assert_eq!(history_of(&released), history_of(&in_place), "stroke {k}");
        if let Some(copy) = &mut copy {
            settle(copy);
            assert_eq!(settled_state(copy), settled_state(&in_place), "the copy");
            assert_eq!(history_of(copy), history_of(&in_place), "the copy");
        }
        states.push(settled_state(&in_place));
    }
    assert!(
        released.history.disk_bytes() > 0 && released.history.spills(),
        "the history spilled"
    );
    for back in (0..8).rev() {
        assert!(released.undo() && in_place.undo());
        assert_eq!(
            settled_state(&released).0,
            states[back].0,
            "undone to {back}"
        );
    }
    drop((released, in_place));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A released stroke's exact end runs on a worker while the session stays usable, and settles
/// to the bits of an end on the calling thread: positions, normals, world copies, the undo
/// step (undo gives the same state back in both), the pins and the picks. Meanwhile what the
/// window reads holds: the world copies show the last preview, the loaded positions and the
/// mask are there, the session counts as modified and as having a step to undo.
#[test]
fn a_released_stroke_settles_to_the_bits_of_an_end_in_place() {
    use kelvin_sculpt::document::session::Session;
    let mut doc = placed_sphere(160);
    doc.geometry.sets[0].mask = (0..doc.geometry.sets[0].positions.len())
        .map(|v| if v % 3 == 0 { 0.5 } else { 0.0 })
        .collect();
    let mut in_place = Session::new(doc);
    let loaded = settled_state(&in_place);
    let center = in_place.document.geometry.world_positions[9_000];
    let tool = {
        // a Laplacian: its preview is cut within the mesh, and its far field still moves
        // most vertices beyond the cut by a few ulps
        let mut t = kelvin_sculpt::document::field::Tool::grab(shape(0.08, 0.0, 1.0));
        t.integrator = kelvin_sculpt::document::field::Integrator::Linear;
        t
    };
    in_place
        .begin_tool_stroke(center, Some(0), tool, &[center + Vec3::X * 0.3])
        .unwrap();
    in_place.drag(Vec3::new(0.05, 0.2, -0.1)).unwrap();
    in_place.drag(Vec3::new(0.1, 0.3, -0.1)).unwrap();
    let mut released = in_place.clone();
    let preview: Vec<Vec3> = released.document.geometry.world_positions.to_vec();
    let original = released.document.geometry.sets[0].original.clone();
    let mask = released.document.geometry.sets[0].mask.clone();
    let end_in_place = in_place.end_stroke().unwrap();
    let end_released = released.release_stroke().unwrap();
    assert!(released.is_ending() && released.is_stroking() && released.is_modified());
    assert!(released.can_undo() && !released.can_redo());
    let g = &released.document.geometry;
    assert_eq!(*g.world_positions, preview, "the window draws the preview");
    assert_eq!(g.sets[0].original, original);
    assert_eq!(g.sets[0].mask, mask);
    assert!(
        released
            .pick(
                center * 3.0 - Vec3::new(1.0, -2.0, 6.0),
                Vec3::new(0.5, -1.0, 3.0) - center
            )
            .is_some()
    );
    assert_eq!(end_released.carried, end_in_place.carried);
    assert_eq!(
        end_released.largest_move_fraction,
        end_in_place.largest_move_fraction
    );
    assert!(end_released.changed_runs.is_empty());
    settle(&mut released);
    assert!(!released.is_ending() && !released.is_stroking());
    let (state, steps) = settled_state(&in_place);
    assert_eq!(settled_state(&released), (state.clone(), steps));
    assert_ne!(state, loaded.0, "the stroke moved the mesh");
    // the far field moved vertices beyond the preview's, and the runs say which
    let runs = released.take_settled_runs();
    assert_eq!(runs, end_in_place.changed_runs);
    let covered: u32 = runs.iter().map(|r| r.end - r.start).sum();
    assert!(covered > preview.len() as u32 / 2, "{covered}");
    assert!(released.take_settled_runs().is_empty(), "taken once");
    for k in 0..50 {
        let a = k as f32 * 0.41;
        let origin = Vec3::new(0.5, -1.0, 3.0) + Vec3::new(a.cos(), 0.3 * a.sin(), a.sin()) * 6.0;
        let aim = Vec3::new(0.5, -1.0, 3.0) - origin;
        assert_eq!(
            released.pick(origin, aim),
            in_place.pick(origin, aim),
            "ray {k}"
        );
    }
    assert!(released.undo() && in_place.undo());
    assert_eq!(settled_state(&released), settled_state(&in_place));
    assert_eq!(settled_state(&released), loaded);
}

/// Whatever needs the mesh settles a released end first, so nothing ever sees the sets while
/// the worker has them: an undo right after the release undoes that stroke; a copy made
/// meanwhile (compare mode) settles it too, to the same bits; `end_stroke` (what a save calls
/// first) settles it; a new stroke keeps it as its own step.
#[test]
fn whatever_needs_the_mesh_settles_a_released_end_first() {
    use kelvin_sculpt::document::session::Session;
    let stroke = |s: &mut Session, d: Vec3| {
        // a ray at vertex 4,000 from outside the sphere, towards its centre
        let middle = Vec3::new(0.5, -1.0, 3.0);
        let origin = middle + (s.document.geometry.world_positions[4_000] - middle) * 3.0;
        let pick = s.pick(origin, middle - origin).unwrap();
        s.begin_stroke(pick, shape(0.1, 0.5, 0.0)).unwrap();
        s.drag(d).unwrap();
    };
    let mut reference = Session::new(placed_sphere(100));
    let loaded = settled_state(&reference);
    stroke(&mut reference, Vec3::new(0.0, 0.2, 0.1));
    reference.end_stroke();
    let after_one = settled_state(&reference);

    // undo at once
    let mut s = Session::new(placed_sphere(100));
    stroke(&mut s, Vec3::new(0.0, 0.2, 0.1));
    s.release_stroke();
    assert!(s.undo());
    assert_eq!(settled_state(&s).0, loaded.0);
    assert!(s.redo());
    assert_eq!(settled_state(&s), after_one);

    // a copy while the worker runs: both settle, to the same bits
    let mut s = Session::new(placed_sphere(100));
    stroke(&mut s, Vec3::new(0.0, 0.2, 0.1));
    s.release_stroke();
    let mut copy = s.clone();
    assert!(copy.is_ending());
    assert!(copy.end_stroke().is_none(), "no stroke left, only its end");
    assert!(!copy.is_ending());
    assert_eq!(settled_state(&copy), after_one);
    settle(&mut s);
    assert_eq!(settled_state(&s), after_one);

    // a new stroke after the release: two steps, the first exactly as ended in place
    let mut s = Session::new(placed_sphere(100));
    stroke(&mut s, Vec3::new(0.0, 0.2, 0.1));
    s.release_stroke();
    stroke(&mut s, Vec3::new(0.1, 0.0, 0.0));
    assert!(!s.is_ending(), "the first end is settled");
    s.release_stroke();
    settle(&mut s);
    assert_eq!(s.history.undo_len(), 2);
    assert!(s.undo());
    assert_eq!(settled_state(&s), after_one);
}

/// A released end whose far field moves most of the mesh records its step with the normals
/// as they were (`Ending::leaving_far_normals`: the positions exact, the step the same);
/// a local stroke's end recomputes its own.
#[test]
fn a_far_fields_end_leaves_its_normals_and_a_local_ends_does_not() {
    use kelvin_sculpt::document::bvh::Bvh;
    // a Laplacian: its preview is cut within the mesh, and its far field still moves most
    // vertices beyond the cut by a few ulps
    for (far, brush) in [
        (true, shape(0.08, 0.0, 1.0)),
        (false, shape(0.02, 1.0, 2.0)),
    ] {
        let mut left = sphere_document(120, glam::Mat4::IDENTITY).geometry;
        let center = left.world_positions[5_000];
        let bvh = Bvh::build(&left.world_positions, &left.world_triangles);
        let mut stroke = Stroke::begin_near(&left, Some(&bvh), brush, center, Some(0)).unwrap();
        stroke
            .update(&mut left, Vec3::new(0.0, 0.05, 0.02))
            .unwrap();
        let mut exact = left.clone();
        let shown = left.sets[0].normals.clone();
        let end_exact = stroke.clone().finish_all(&mut exact);
        let end_left = stroke
            .release(&mut left)
            .leaving_far_normals()
            .run()
            .settle(&mut left);
        assert_eq!(left.sets[0].positions, exact.sets[0].positions);
        assert_eq!(*left.world_positions, *exact.world_positions);
        assert_eq!(
            format!("{:?}", end_left.step),
            format!("{:?}", end_exact.step)
        );
        assert!(end_exact.normals_left.is_empty());
        if far {
            assert_eq!(end_left.normals_left, vec![0]);
            assert!(end_left.normals_redone.is_empty());
            assert_eq!(end_exact.normals_redone, vec![0]);
            assert_eq!(left.sets[0].normals, shown, "as they were");
            assert_ne!(left.sets[0].normals, exact.sets[0].normals);
        } else {
            assert!(end_left.normals_left.is_empty() && end_left.normals_redone.is_empty());
            assert_eq!(left.sets[0].normals, exact.sets[0].normals);
            assert_eq!(left.world_normals, exact.world_normals);
        }
    }
}

/// The normals a released end (or an undo on a worker) leaves are paid by a worker, which the
/// next press or undo stops within a piece: strokes pressed at once after each end (far and
/// local ones, on a sphere of several pieces), undos while normals are owed, undos clicked
/// together, a stroke pressed right after an undo, and a copy made meanwhile all settle to
/// the bits of ends and undos in place, step by step and undone.
#[test]
fn a_press_stops_the_normals_worker_and_ends_settle_to_the_bits_in_place() {
    use kelvin_sculpt::document::session::Session;
    let mut in_place = Session::new(placed_sphere(500));
    assert!(in_place.document.geometry.sets[0].num_normal_pieces() > 3);
    let mut released = in_place.clone();
    let mut states = vec![settled_state(&in_place)];
    for k in 0..8 {
        let g = &in_place.document.geometry;
        let center = g.world_positions[(k * 10_007 + 3_000) % g.world_positions.len()];
        let middle = Vec3::new(0.5, -1.0, 3.0);
        // a Laplacian's far field moves most of the mesh beyond its preview; a sharp
        // bi-Laplacian's end stays local
        let far = k % 3 != 2;
        let brush = if far {
            shape(0.1, 0.0, 1.0)
        } else {
            shape(0.03, 1.0, 2.0)
        };
        for s in [&mut released, &mut in_place] {
            let at = s
                .pick(middle + (center - middle) * 3.0, middle - center)
                .unwrap();
            s.begin_stroke(at, brush.clone()).unwrap();
            s.drag(Vec3::new(0.05, 0.1 * (k % 3) as f32, -0.04))
                .unwrap();
        }
        in_place.end_stroke().unwrap();
        released.release_stroke().unwrap();
        // the end settles; its normals' worker starts in the same poll, and the next press
        // comes at once or a little later
        let start = std::time::Instant::now();
        while !released.poll_pending() {
            assert!(start.elapsed().as_secs() < 60, "the end never settled");
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        if far {
            assert!(
                released.is_busy(),
                "stroke {k}'s normals are left to a worker"
            );
        }
        std::thread::sleep(std::time::Duration::from_micros(300 * (k % 4) as u64));
        if k == 4 {
            let copy = released.clone();
            assert!(released.undo() && in_place.undo());
            assert_eq!(settled_state(&released), settled_state(&in_place), "undone");
            assert!(released.redo() && in_place.redo());
            let mut copy = copy;
            settle(&mut copy);
            assert_eq!(settled_state(&copy), settled_state(&in_place), "the copy");
        }
        states.push(settled_state(&in_place));
    }
    settle(&mut released);
    assert_eq!(settled_state(&released), settled_state(&in_place));
    assert!(released.take_settled_runs().iter().all(|r| r.start < r.end));
    // undos on workers, which leave their normals as the ends do: three clicked at once
    // (each stops the normals the one before left), then one with a press right after it
    for _ in 0..3 {
        assert!(released.release_undo() && in_place.undo());
    }
    settle(&mut released);
    assert_eq!(settled_state(&released), states[5], "three undone");
    assert!(released.release_undo() && in_place.undo());
    let start = std::time::Instant::now();
    while !released.poll_pending() {
        assert!(start.elapsed().as_secs() < 60, "the undo never settled");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    assert!(
        released.is_busy(),
        "the undo's normals are left to a worker"
    );
    let g = &in_place.document.geometry;
    let center = g.world_positions[7_777];
    let middle = Vec3::new(0.5, -1.0, 3.0);
    for s in [&mut released, &mut in_place] {
        let at = s
            .pick(middle + (center - middle) * 3.0, middle - center)
            .unwrap();
        s.begin_stroke(at, shape(0.1, 0.0, 1.0)).unwrap();
        s.drag(Vec3::new(0.0, 0.05, 0.05)).unwrap();
    }
    in_place.end_stroke().unwrap();
    released.release_stroke().unwrap();
    settle(&mut released);
    assert_eq!(
        settled_state(&released),
        settled_state(&in_place),
        "a stroke after"
    );
    assert!(released.undo() && in_place.undo());
    assert_eq!(settled_state(&released), states[4], "and undone");
    for back in (0..4).rev() {
        assert!(released.undo() && in_place.undo());
        assert_eq!(settled_state(&released), states[back], "undone to {back}");
    }
}

/// An undo of a subdivision right after an undo (on a worker) that left a far field's normals
/// owed: the subdivision's step keeps the state with those normals paid, so that undoing and
/// redoing both, on workers, gives the bits of undos and redos in place.
#[test]
fn a_subdivisions_turn_keeps_its_state_with_the_owed_normals_paid() {
    use kelvin_sculpt::document::session::Session;
    let mut in_place = Session::new(placed_sphere(60));
    in_place.subdivide(1).unwrap();
    let middle = Vec3::new(0.5, -1.0, 3.0);
    let center = in_place.document.geometry.world_positions[2_000];
    in_place.end_stroke();
    let mut released = in_place.clone();
    for s in [&mut released, &mut in_place] {
        let at = s
            .pick(middle + (center - middle) * 3.0, middle - center)
            .unwrap();
        s.begin_stroke(at, shape(0.1, 0.0, 1.0)).unwrap();
        s.drag(Vec3::new(0.1, 0.2, -0.1)).unwrap();
        s.end_stroke().unwrap();
    }
    let stroked = settled_state(&in_place);
    // the stroke's undo on a worker leaves its normals (as the window's does)
    let mut alone = released.clone();
    assert!(alone.release_undo());
    let start = std::time::Instant::now();
    while !alone.poll_pending() {
        assert!(start.elapsed().as_secs() < 60, "the undo never settled");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    assert!(alone.is_busy(), "the undo's normals are left to a worker");
    // and the subdivision's undo comes at once after it
    assert!(released.release_undo() && released.release_undo());
    assert!(in_place.undo() && in_place.undo());
    settle(&mut released);
    assert_eq!(
        settled_state(&released),
        settled_state(&in_place),
        "both undone"
    );
    // the subdivision's redo alone brings back the state its step kept
    assert!(released.release_redo() && in_place.redo());
    settle(&mut released);
    assert_eq!(
        settled_state(&released),
        settled_state(&in_place),
        "subdivision redone"
    );
    assert!(released.release_redo() && in_place.redo());
    settle(&mut released);
    assert_eq!(
        settled_state(&released),
        settled_state(&in_place),
        "both redone"
    );
    assert_eq!(settled_state(&released), stroked);
}

/// A stroke begun through the session's picking tree reaches the vertices a scan of every
/// vertex reaches, and its updates move them by the same bits: on every fixture (several sets,
/// linked and placed instances), at a vertex of each instance, before any edit and after
/// strokes, an undo and a redo have left the tree refitted in regions, with slack.
#[test]
fn a_stroke_begun_through_the_tree_moves_what_a_scan_finds_by_the_same_bits() {
    use kelvin_sculpt::document::session::Session;
    let mut checked = 0;
    for rel in crate::fixtures::MESHES {
        let mut s = Session::new(Document::open(&fixture(rel), &mut |_| {}).unwrap());
        for round in 0..3 {
            let g = &s.document.geometry;
            let (lo, hi) = s.bvh.bounds();
            let size = (hi - lo).length().max(1e-6);
            for (i, inst) in g.instances.iter().enumerate() {
                let n = g.sets[inst.set].positions.len();
                if n == 0 {
                    continue;
                }
                let center = g.world_positions[inst.world_offset as usize + (n * 2 / 5)];
                let brush = shape(0.15 * size as f64, 0.3, 1.0);
                let by_tree =
                    Stroke::begin_near(g, Some(&s.bvh), brush.clone(), center, Some(i)).unwrap();
                let by_scan = Stroke::begin(g, brush, center, Some(i)).unwrap();
                let when = format!("{rel}, round {round}, instance {i}");
                assert_eq!(by_tree.num_affected(), by_scan.num_affected(), "{when}");
                assert_eq!(by_tree.world_runs(), by_scan.world_runs(), "{when}");
                assert_eq!(by_tree.fold_runs(), by_scan.fold_runs(), "{when}");
                let d = Vec3::new(0.2, -0.1, 0.3) * (0.05 * size);
                let moved = |mut stroke: Stroke| {
                    let mut g = g.clone();
                    stroke.update(&mut g, d).unwrap();
                    snapshot(&g)
                };
                let (tree_moved, scan_moved) = (moved(by_tree), moved(by_scan));
                assert!(tree_moved == scan_moved, "{when}: the updates differ");
                checked += 1;
            }
            // edits that leave the tree refitted where they moved, with slack elsewhere
            let g = &s.document.geometry;
            let at = g.world_positions[g.world_positions.len() / 3];
            let origin = at + Vec3::new(0.0, 0.0, 4.0 * size);
            if let Some(pick) = s.pick(origin, at - origin) {
                s.begin_stroke(pick, shape(0.3 * size as f64, 0.0, 0.0))
                    .unwrap();
                s.drag(Vec3::new(0.1, 0.2, -0.1) * size).unwrap();
                s.end_stroke();
            }
            if round == 1 {
                assert!(s.undo());
                assert!(s.redo());
            }
        }
    }
    assert!(checked >= 60, "only {checked} strokes compared");
}
