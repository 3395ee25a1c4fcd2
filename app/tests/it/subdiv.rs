//! "Subdivide for sculpting" on real files: Loop's counts, bit-exact undo and redo, texture
//! corners and masks carried, denser strokes, and the exports of the new mesh (read back by
//! our reader and by the `gltf` crate).

use crate::fixtures::{fixture, scratch};
use glam::Vec3;
use kelvin_sculpt::document::field::Tool;
use kelvin_sculpt::document::session::Session;
use kelvin_sculpt::document::stroke::FOLD_TOLERANCE;
use kelvin_sculpt::document::{Document, ExportOptions, Geometry, VertexSet};
use kelvinlets::{BrushShape, Falloff, Material};
use serde_json::Value;
use std::collections::HashSet;
use std::path::Path;

fn open(rel: &str) -> Document {
    Document::open(&fixture(rel), &mut |_| {}).unwrap()
}

fn bits(v: &[Vec3]) -> Vec<[u32; 3]> {
    v.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
}

/// Everything undo must restore, bit for bit.
fn state(g: &Geometry) -> impl PartialEq + std::fmt::Debug + use<> {
    let sets: Vec<_> = g
        .sets
        .iter()
        .map(|s| {
            (
                bits(&s.positions),
                bits(&s.original),
                bits(&s.normals),
                s.triangles.clone(),
                s.mask.iter().map(|m| m.to_bits()).collect::<Vec<_>>(),
            )
        })
        .collect();
    (
        sets,
        bits(&g.world_positions),
        bits(&g.world_normals),
        g.world_triangles.clone(),
        g.triangle_surface.clone(),
        g.triangle_instance.clone(),
        g.instances
            .iter()
            .map(|i| (i.set, i.triangles.clone(), i.world_offset))
            .collect::<Vec<_>>(),
    )
}

/// What one Loop round must give a set, counted independently of the subdivision code: with
/// vertices at one position counted once, V + E vertices and 4F triangles.
fn loop_counts(set: &VertexSet) -> (usize, usize) {
    let key = |v: u32| set.positions[v as usize].to_array().map(f32::to_bits);
    let mut vertices = HashSet::new();
    let mut edges = HashSet::new();
    for t in &set.triangles {
        for k in 0..3 {
            let (a, b) = (key(t[k]), key(t[(k + 1) % 3]));
            vertices.insert(a);
            edges.insert(if a < b { (a, b) } else { (b, a) });
        }
    }
    (vertices.len() + edges.len(), 4 * set.triangles.len())
}

fn distinct_positions(set: &VertexSet) -> usize {
    set.positions
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect::<HashSet<_>>()
        .len()
}

#[test]
fn subdividing_the_sedan_gives_loops_counts_and_undo_and_redo_are_bit_exact() {
    let mut s = Session::new(open("kenney-car-kit/sedan.obj"));
    let before = state(&s.document.geometry);
    let triangles_before = s.document.geometry.world_triangles.len();
    let expected: Vec<(usize, usize)> = s.document.geometry.sets.iter().map(loop_counts).collect();
    let (vertices, triangles) = s.subdivide(1).unwrap();
    assert!(s.is_subdivided());
    let g = &s.document.geometry;
    assert_eq!(triangles, 4 * triangles_before);
    for (set, &(v, f)) in g.sets.iter().zip(&expected) {
        assert_eq!(distinct_positions(set), v, "V + E distinct positions");
        assert_eq!(set.triangles.len(), f, "4F triangles");
        assert!(set.positions.len() >= v, "seam copies come on top");
    }
    assert_eq!(vertices, g.world_positions.len());
    corners_cover(&s.document.appearance, g);
    let after = state(g);
    assert_eq!(s.history.undo_len(), 1, "one undo step");
    assert!(s.undo());
    assert!(!s.is_subdivided());
    assert_eq!(state(&s.document.geometry), before, "undo is bit-exact");
    assert!(s.redo());
    assert!(s.is_subdivided());
    assert_eq!(state(&s.document.geometry), after, "redo is bit-exact");
    // a second request subdivides the subdivided mesh
    s.subdivide(1).unwrap();
    assert_eq!(
        s.document.geometry.world_triangles.len(),
        16 * triangles_before
    );
    assert!(s.undo() && s.undo());
    assert_eq!(state(&s.document.geometry), before);
}

/// The milk truck's texture corners ride along: each parent's four children take its corners
/// and edge midpoints (in [`Loop`](kelvin_sculpt::document::subdivide::loop_step)'s order), so
/// the texture lands where it did, and UV seams stay seams.
#[test]
fn the_milk_trucks_texture_corners_and_seams_are_carried() {
    let doc = open("CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb");
    let old = doc.appearance.corners.clone();
    assert!(doc.appearance.is_textured());
    let mut s = Session::new(doc);
    s.subdivide(1).unwrap();
    let g = &s.document.geometry;
    let new = &s.document.appearance.corners;
    assert_eq!(new.len(), g.world_triangles.len());
    assert_eq!(new.len(), 4 * old.len());
    let mid = |a: [f32; 2], b: [f32; 2]| [(a[0] + b[0]) * 0.5, (a[1] + b[1]) * 0.5];
    let mut textured = 0;
    for (t, parent) in old.iter().enumerate() {
        let children = &new[4 * t..4 * t + 4];
        let Some([a, b, c]) = *parent else {
            assert!(children.iter().all(Option::is_none));
            continue;
        };
        textured += 1;
        let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
        let want = [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]];
        for (got, want) in children.iter().zip(want) {
            assert_eq!(got.unwrap(), want, "triangle {t}");
        }
    }
    assert!(textured > 1000, "{textured}");
    // welded for Loop, split again along the seams: copies at one position remain
    for set in &g.sets {
        assert!(distinct_positions(set) <= set.positions.len());
    }
    let copies: usize = g
        .sets
        .iter()
        .map(|set| set.positions.len() - distinct_positions(set))
        .sum();
    assert!(copies > 0, "the truck's seams keep their copies");
}

fn grab_tool(eps: f64) -> Tool {
    let shape = BrushShape::new(
        eps,
        Material::default(),
        Falloff::Sharp {
            sharpness: 0.0,
            locality: 1.0,
        },
    )
    .unwrap();
    Tool::grab(shape)
}

/// Vertices a grab at `at` moves by more than the fold tolerance of the drag.
fn moved_by_grab(s: &mut Session, at: Vec3, eps: f64) -> usize {
    let before = s.document.geometry.world_positions.to_vec();
    let d = Vec3::new(0.0, eps as f32 * 0.5, 0.0);
    s.begin_tool_stroke(at, Some(0), grab_tool(eps), &[])
        .unwrap();
    s.drag(d).unwrap();
    s.end_stroke().unwrap();
    let g = &s.document.geometry;
    let n = before
        .iter()
        .zip(g.world_positions.iter())
        .filter(|(a, b)| a.distance(**b) > FOLD_TOLERANCE as f32 * d.length())
        .count();
    assert!(s.undo());
    n
}

#[test]
fn a_grab_after_subdividing_moves_many_more_vertices() {
    let mut s = Session::new(open("kenney-car-kit/sedan.obj"));
    let (lo, hi) = s.document.geometry.bounds().unwrap();
    let eps = f64::from((hi - lo).length()) * 0.08;
    // the middle of the roof, picked from above
    let top = Vec3::new((lo.x + hi.x) * 0.5, hi.y + 1.0, (lo.z + hi.z) * 0.5);
    let at = s.pick(top, Vec3::NEG_Y).expect("the roof").hit.point;
    let coarse = moved_by_grab(&mut s, at, eps);
    s.subdivide(2).unwrap();
    let at = s.pick(top, Vec3::NEG_Y).expect("the roof").hit.point;
    let fine = moved_by_grab(&mut s, at, eps);
    assert!(
        coarse > 0,
        "the brush reaches some vertices of the coarse roof"
    );
    assert!(
        fine >= 8 * coarse,
        "{fine} vertices after two rounds, {coarse} before"
    );
}

#[test]
fn the_mask_is_carried_like_the_positions() {
    let mut s = Session::new(open("Box/glTF/Box.gltf"));
    let n = s.document.geometry.sets[0].positions.len();
    // the box's top face (y = +0.5) fully masked, the rest free
    let mask: Vec<f32> = s.document.geometry.sets[0]
        .positions
        .iter()
        .map(|p| if p.y > 0.0 { 1.0 } else { 0.0 })
        .collect();
    assert_eq!(mask.len(), n);
    s.set_masks(vec![mask]);
    s.subdivide(1).unwrap();
    let set = &s.document.geometry.sets[0];
    assert_eq!(set.mask.len(), set.positions.len());
    assert!(set.mask.iter().all(|m| (0.0..=1.0).contains(m)));
    // Loop's weights are convex: strictly inside the free half, no mask at all
    let low = set
        .positions
        .iter()
        .zip(&set.mask)
        .filter(|(p, _)| p.y < -0.49);
    assert!(low.clone().count() > 0);
    for (p, m) in low {
        assert!(*m < 0.2, "{m} at {p}");
    }
    assert!(set.mask.iter().any(|&m| m > 0.4), "the top stays masked");
    assert!(s.undo());
    assert_eq!(
        s.document.geometry.sets[0].mask.len(),
        n,
        "undo gives it back"
    );
}

fn glb_json(path: &Path) -> Value {
    let bytes = std::fs::read(path).unwrap();
    let glb = gltf::binary::Glb::from_slice(&bytes).unwrap();
    serde_json::from_slice(&glb.json).unwrap()
}

/// The JSON without what the subdivision rewrites: accessors, views, buffers, and each
/// primitive's attributes, indices and mode.
fn without_mesh_data(json: &Value) -> Value {
    let mut j = json.clone();
    for key in ["accessors", "bufferViews", "buffers"] {
        j.as_object_mut().unwrap().remove(key);
    }
    for mesh in j["meshes"].as_array_mut().unwrap() {
        for prim in mesh["primitives"].as_array_mut().unwrap() {
            let p = prim.as_object_mut().unwrap();
            for key in ["attributes", "indices", "mode"] {
                p.remove(key);
            }
        }
    }
    j
}

#[test]
fn a_subdivided_gltf_exports_the_new_primitives_and_keeps_the_rest_of_the_file() {
    let src = fixture("CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb");
    let mut s = Session::new(Document::open(&src, &mut |_| {}).unwrap());
    s.subdivide(1).unwrap();
    let dir = scratch("subdiv-gltf");
    let out = dir.join("truck.glb");
    s.document.save(&out, false).unwrap();
    // our reader
    let back = Document::open(&out, &mut |_| {}).unwrap();
    let (g, b) = (&s.document.geometry, &back.geometry);
    assert_eq!(b.world_triangles.len(), g.world_triangles.len());
    assert_eq!(b.world_positions.len(), g.world_positions.len());
    assert_eq!(bits(&b.world_positions), bits(&g.world_positions));
    assert!(back.appearance.is_textured());
    for (x, y) in back
        .appearance
        .corners
        .iter()
        .zip(&s.document.appearance.corners)
    {
        let (Some(x), Some(y)) = (x, y) else {
            assert_eq!(x.is_some(), y.is_some());
            continue;
        };
        for (p, q) in x.iter().zip(y) {
            assert!((p[0] - q[0]).abs() < 1e-6 && (p[1] - q[1]).abs() < 1e-6);
        }
    }
    // the gltf crate, independently: every primitive's counts are the subdivided set's
    let bytes = std::fs::read(&out).unwrap();
    let (doc, buffers, _) = gltf::import_slice(&bytes).unwrap();
    let mut triangles = 0;
    for mesh in doc.meshes() {
        for prim in mesh.primitives() {
            let r = prim.reader(|buf| buffers.get(buf.index()).map(|d| &d.0[..]));
            let n = r.read_positions().unwrap().count();
            assert_eq!(r.read_normals().unwrap().count(), n);
            assert_eq!(r.read_tex_coords(0).unwrap().into_f32().count(), n);
            let idx: Vec<u32> = r.read_indices().unwrap().into_u32().collect();
            assert!(idx.iter().all(|&i| (i as usize) < n));
            triangles += idx.len() / 3;
        }
    }
    let old = Document::open(&src, &mut |_| {}).unwrap();
    let old_triangles: usize = old.geometry.sets.iter().map(|s| s.triangles.len()).sum();
    assert_eq!(triangles, 4 * old_triangles);
    // everything but the mesh data is as it was
    let (before, after) = (glb_json(&src), glb_json(&out));
    assert_eq!(without_mesh_data(&after), without_mesh_data(&before));
    for (m, mesh) in before["meshes"].as_array().unwrap().iter().enumerate() {
        for (p, prim) in mesh["primitives"].as_array().unwrap().iter().enumerate() {
            let keys = |v: &Value| -> Vec<String> {
                let mut k: Vec<String> = v["attributes"]
                    .as_object()
                    .unwrap()
                    .keys()
                    .filter(|k| *k != "TANGENT")
                    .cloned()
                    .collect();
                k.sort();
                k
            };
            let new = &after["meshes"][m]["primitives"][p];
            let mut want = keys(prim);
            if !want.contains(&"NORMAL".to_string()) {
                want.push("NORMAL".into());
                want.sort();
            }
            assert_eq!(keys(new), want, "mesh {m} primitive {p}");
        }
    }
}

#[test]
fn a_subdivided_obj_exports_a_fresh_obj_and_a_fresh_gltf() {
    let mut s = Session::new(open("kenney-car-kit/sedan.obj"));
    s.subdivide(1).unwrap();
    let g = &s.document.geometry;
    let dir = scratch("subdiv-obj");
    let obj = dir.join("car.obj");
    let warnings = s.document.save(&obj, false).unwrap();
    assert!(
        warnings.iter().any(|w| w.contains("material library")),
        "{warnings:?}"
    );
    let back = Document::open(&obj, &mut |_| {}).unwrap();
    assert_eq!(back.geometry.world_triangles.len(), g.world_triangles.len());
    assert_eq!(back.geometry.world_positions.len(), g.world_positions.len());
    let glb = dir.join("car.glb");
    s.document.save(&glb, false).unwrap();
    let back = Document::open(&glb, &mut |_| {}).unwrap();
    assert_eq!(back.geometry.world_triangles.len(), g.world_triangles.len());
    let bytes = std::fs::read(&glb).unwrap();
    let (doc, _, _) = gltf::import_slice(&bytes).unwrap();
    let indices: usize = doc
        .meshes()
        .flat_map(|m| m.primitives())
        .map(|p| p.indices().unwrap().count())
        .sum();
    assert_eq!(indices, 3 * g.world_triangles.len());
}

#[test]
fn the_morph_target_export_is_refused_after_subdividing() {
    let mut s = Session::new(open("Box/glTF/Box.gltf"));
    let dir = scratch("subdiv-morph");
    let options = ExportOptions {
        morph_target: Some("bulge".into()),
    };
    s.subdivide(1).unwrap();
    let err = s
        .document
        .export(&dir.join("box.glb"), false, &options)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("subdivided") && err.contains("morph target"),
        "{err}"
    );
    assert!(!dir.join("box.glb").exists(), "nothing written");
    // once undone, the morph target is possible again
    assert!(s.undo());
    s.document
        .export(&dir.join("box.glb"), false, &options)
        .unwrap();
}

#[test]
fn skinned_and_morphed_meshes_are_refused_and_left_as_they_were() {
    for (rel, what) in [
        ("SimpleSkin/glTF/SimpleSkin.gltf", "skinned"),
        ("SimpleMorph/glTF/SimpleMorph.gltf", "morph targets"),
    ] {
        let mut s = Session::new(open(rel));
        let before = state(&s.document.geometry);
        let err = s.subdivide(1).unwrap_err();
        assert!(err.contains(what) && err.contains(".gltf"), "{err}");
        assert!(!s.is_subdivided());
        assert_eq!(s.history.undo_len(), 0);
        assert_eq!(state(&s.document.geometry), before);
    }
    let mut s = Session::new(open("Box/glTF/Box.gltf"));
    assert!(s.subdivide(0).is_err());
    assert!(s.subdivide(9).is_err());
}

/// Positions as bit patterns, the key that welds copies at one place.
type Key = [u32; 3];

fn key(p: Vec3) -> Key {
    p.to_array().map(f32::to_bits)
}

/// The edges (by position) that only one triangle uses: the mesh's outline, and wherever a
/// T-junction leaves one side with an edge the other side has split.
fn open_edges(g: &Geometry) -> Vec<(Vec3, Vec3)> {
    let p = &g.world_positions;
    let mut uses: std::collections::HashMap<(Key, Key), u32> = std::collections::HashMap::new();
    for t in &g.world_triangles {
        for k in 0..3 {
            let (a, b) = (key(p[t[k] as usize]), key(p[t[(k + 1) % 3] as usize]));
            *uses.entry(if a < b { (a, b) } else { (b, a) }).or_default() += 1;
        }
    }
    let at = |k: Key| Vec3::from_array(k.map(f32::from_bits));
    uses.into_iter()
        .filter(|&(_, n)| n == 1)
        .map(|((a, b), _)| (at(a), at(b)))
        .collect()
}

/// Whether `x` lies on the segment p–q (within `tol`).
fn on_segment(x: Vec3, p: Vec3, q: Vec3, tol: f32) -> bool {
    let d = q - p;
    let t = ((x - p).dot(d) / d.length_squared()).clamp(0.0, 1.0);
    (p + d * t).distance(x) <= tol
}

#[test]
fn subdividing_near_the_brush_refines_only_there_conformingly_and_undoes_exactly() {
    let mut s = Session::new(open("kenney-car-kit/sedan.obj"));
    let (lo, hi) = s.document.geometry.bounds().unwrap();
    let eps = f64::from((hi - lo).length()) * 0.08;
    let top = Vec3::new((lo.x + hi.x) * 0.5, hi.y + 1.0, (lo.z + hi.z) * 0.5);
    let at = s.pick(top, Vec3::NEG_Y).expect("the roof").hit.point;
    // a smaller brush for the subdivision than for the grab that measures it
    let radius = grab_tool(eps * 0.4)
        .influence_radius(FOLD_TOLERANCE)
        .unwrap() as f32;
    let before = state(&s.document.geometry);
    let old = s.document.geometry.clone();
    let old_open = open_edges(&old);
    let coarse = moved_by_grab(&mut s, at, eps);
    let (_, triangles) = s.subdivide_near(&[at], radius, 2).unwrap();
    let g = &s.document.geometry;
    assert!(
        triangles > old.world_triangles.len() && triangles < 2 * old.world_triangles.len(),
        "{triangles} triangles from {}: only near the brush",
        old.world_triangles.len()
    );
    // conforming: every edge only one triangle uses lies on one of the old outline's (a
    // T-junction would leave an unsplit edge inside the surface open)
    let tol = (hi - lo).length() * 1e-6;
    for (a, b) in open_edges(g) {
        assert!(
            old_open
                .iter()
                .any(|&(p, q)| on_segment(a, p, q, tol) && on_segment(b, p, q, tol)),
            "a T-junction at {a}–{b}"
        );
    }
    assert!(open_edges(g).len() >= old_open.len());
    // the surface is where it was: every old vertex is still there, none has moved, and the
    // bounds are the same
    let now: HashSet<Key> = g.world_positions.iter().map(|&p| key(p)).collect();
    assert!(old.world_positions.iter().all(|&p| now.contains(&key(p))));
    assert_eq!(g.bounds(), old.bounds());
    // the old triangles that were split: near the brush (or beside one that is), and few
    let tri_keys = |g: &Geometry| -> HashSet<[Key; 3]> {
        g.world_triangles
            .iter()
            .map(|t| {
                let mut k = t.map(|v| key(g.world_positions[v as usize]));
                let r = (0..3).min_by_key(|&i| k[i]).unwrap();
                k.rotate_left(r);
                k
            })
            .collect()
    };
    let kept = tri_keys(g);
    let split: Vec<[Key; 3]> = tri_keys(&old)
        .into_iter()
        .filter(|t| !kept.contains(t))
        .collect();
    assert!(
        !split.is_empty() && split.len() < old.world_triangles.len() / 4,
        "{}",
        split.len()
    );
    let at_key = |k: Key| Vec3::from_array(k.map(f32::from_bits));
    let near = |t: &[Key; 3]| {
        let [a, b, c] = t.map(at_key);
        (0..=20).any(|i| {
            (0..=20 - i).any(|j| {
                let (u, v) = (i as f32 / 20.0, j as f32 / 20.0);
                (a + (b - a) * u + (c - a) * v).distance(at) <= radius
            })
        })
    };
    let shares_edge = |t: &[Key; 3], u: &[Key; 3]| t.iter().filter(|k| u.contains(k)).count() >= 2;
    for t in &split {
        assert!(
            near(t) || split.iter().any(|u| u != t && shares_edge(t, u)),
            "a triangle split far from the brush: {t:?}"
        );
    }
    corners_cover(&s.document.appearance, g);
    let fine = moved_by_grab(&mut s, at, eps);
    assert!(
        fine >= 4 * coarse && coarse > 0,
        "{fine} vertices after, {coarse} before"
    );
    assert!(s.undo());
    assert_eq!(state(&s.document.geometry), before, "undo is bit-exact");
    // nothing within reach: refused, no step
    let away = hi + (hi - lo);
    assert!(s.subdivide_near(&[away], radius * 0.01, 1).is_err());
    assert_eq!(s.history.undo_len(), 0);
}

/// With symmetry, the local subdivision refines the mirror image too, so an exactly symmetric
/// mesh stays exactly symmetric (every vertex has its mirror image, bit for bit); with the
/// brush alone it would not.
#[test]
fn subdividing_near_the_brush_with_symmetry_keeps_the_mesh_symmetric() {
    use kelvin_sculpt::document::symmetry::{MirrorCenter, Symmetry};
    let mirrored = |g: &Geometry| {
        let all: HashSet<Key> = g.world_positions.iter().map(|&p| key(p)).collect();
        g.world_positions
            .iter()
            .all(|p| all.contains(&key(Vec3::new(-p.x + 0.0, p.y, p.z))))
    };
    // a bumpy 8×8 grid over x, y in [-4, 4], each square's diagonal mirrored across x = 0, so
    // that the triangles are mirror images too (the Box's are not)
    let mut obj = String::new();
    for j in -4..=4 {
        for i in -4..=4 {
            let z = 0.1 * ((i * i + 3 * j) % 5) as f32;
            obj += &format!("v {i} {j} {z}\n");
        }
    }
    let at_ij = |i: i32, j: i32| (j + 4) * 9 + (i + 4) + 1;
    for j in -4..4 {
        for i in -4..4 {
            let (a, b, c, d) = (
                at_ij(i, j),
                at_ij(i + 1, j),
                at_ij(i + 1, j + 1),
                at_ij(i, j + 1),
            );
            if i >= 0 {
                obj += &format!("f {a} {b} {c}\nf {a} {c} {d}\n");
            } else {
                obj += &format!("f {a} {b} {d}\nf {b} {c} {d}\n");
            }
        }
    }
    let doc = Document::from_bytes(
        Path::new("grid.obj"),
        kelvin_sculpt::document::Format::Obj,
        obj.into_bytes(),
        &mut |_| {},
    )
    .unwrap();
    let mut s = Session::new(doc);
    assert!(mirrored(&s.document.geometry), "the grid is symmetric in x");
    let at = Vec3::new(1.3, 0.4, 0.2);
    let symmetry = Symmetry {
        axes: [true, false, false],
        center: MirrorCenter::Origin,
    };
    let mut centers = vec![at];
    centers.extend(s.mirror_images(&symmetry, 0, at));
    assert_eq!(centers.len(), 2);
    s.subdivide_near(&centers, 0.8, 2).unwrap();
    assert!(
        mirrored(&s.document.geometry),
        "still symmetric, bit for bit"
    );
    assert!(s.undo());
    s.subdivide_near(&[at], 0.8, 2).unwrap();
    assert!(!mirrored(&s.document.geometry), "one side alone is not");
}

/// Texture corners for every world triangle when a surface draws a texture, none otherwise.
fn corners_cover(appearance: &kelvin_sculpt::document::texture::Appearance, g: &Geometry) {
    if appearance.surfaces.iter().any(Option::is_some) {
        assert_eq!(appearance.corners.len(), g.world_triangles.len());
    } else {
        assert!(appearance.corners.is_empty(), "no texture: no corners");
    }
}
