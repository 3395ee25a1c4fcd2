//! The built-in default mesh: Spot subdivided to about 100k vertices, closed, and pickable.

use glam::Vec3;
use kelvin_sculpt::document::builtin;
use kelvin_sculpt::document::session::Session;
use std::collections::HashMap;

#[test]
fn default_mesh_is_dense_closed_and_pickable() {
    let doc = builtin::spot().expect("the built-in mesh loads");
    let g = &doc.geometry;
    // 2,930 quads' vertices → one Loop step (V + E, F × 4) → two √3 steps (V + F, F × 3),
    // the second splitting each UV seam edge in three (2 vertices and 4 triangles more each)
    let (v0, e0, f0, seams) = spot_counts();
    let (v1, f1, s1) = (v0 + e0, 4 * f0, 2 * seams);
    let (v2, f2) = (v1 + f1, 3 * f1);
    assert_eq!(g.num_world_vertices(), v2 + f2 + 2 * s1);
    assert_eq!(g.world_triangles.len(), 3 * f2 + 4 * s1);
    let mut directed = HashMap::new();
    for t in &g.world_triangles {
        for k in 0..3 {
            *directed.entry((t[k], t[(k + 1) % 3])).or_insert(0u32) += 1;
        }
    }
    assert!(
        directed
            .iter()
            .all(|(&(a, b), &n)| n == 1 && directed.get(&(b, a)) == Some(&1)),
        "closed and consistently wound"
    );
    let (lo, hi) = g.bounds().expect("bounds");
    let centre = (lo + hi) * 0.5;
    let session = Session::new(doc);
    for dir in [Vec3::X, -Vec3::X, Vec3::Z, -Vec3::Z, -Vec3::Y] {
        let origin = centre - dir * 10.0;
        let pick = session.pick(origin, dir);
        assert!(pick.is_some(), "a ray along {dir} hits Spot");
    }
}

/// Spot as shipped, read from its OBJ text: vertices, edges and triangles of its quads split
/// in two, and the edges whose two faces give an end different `vt` indices (UV seams).
fn spot_counts() -> (usize, usize, usize, usize) {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../assets/fixtures/spot/spot_quadrangulated.obj"),
    )
    .unwrap();
    let mut vertices = 0;
    let mut triangles = 0;
    let mut diagonals = 0;
    // undirected edge → the (v, vt) corners at its ends, per face
    let mut edges: HashMap<(u32, u32), Vec<[u32; 2]>> = HashMap::new();
    for line in text.lines() {
        let mut f = line.split_whitespace();
        match f.next() {
            Some("v") => vertices += 1,
            Some("f") => {
                let corners: Vec<(u32, u32)> = f
                    .map(|c| {
                        let mut i = c.split('/').map(|x| x.parse::<u32>().unwrap());
                        (i.next().unwrap(), i.next().unwrap())
                    })
                    .collect();
                triangles += corners.len() - 2;
                diagonals += corners.len() - 3;
                for k in 0..corners.len() {
                    let (a, b) = (corners[k], corners[(k + 1) % corners.len()]);
                    let (key, ends) = if a.0 < b.0 {
                        ((a.0, b.0), [a.1, b.1])
                    } else {
                        ((b.0, a.0), [b.1, a.1])
                    };
                    edges.entry(key).or_default().push(ends);
                }
            }
            _ => {}
        }
    }
    // the triangulation adds n − 3 diagonals per n-gon (one per quad), never seams
    let seams = edges
        .values()
        .filter(|e| e.iter().any(|x| *x != e[0]))
        .count();
    (vertices, edges.len() + diagonals, triangles, seams)
}

/// The built-in mesh exports with its texture coordinates, all inside Spot's texture.
#[test]
fn the_default_mesh_exports_with_its_texture_coordinates() {
    let doc = builtin::spot().expect("the built-in mesh loads");
    let dir = std::env::temp_dir().join(format!("kelvin-it-{}-builtin-uv", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("spot.glb");
    doc.save(&out, false).unwrap();
    let again = kelvin_sculpt::document::Document::open(&out, &mut |_| {}).unwrap();
    let kelvin_sculpt::document::Source::Gltf(src) = &again.source else {
        panic!("a GLB opens as glTF");
    };
    let (arrays, per_instance) = src.instance_texcoords(&again.geometry);
    assert!(
        per_instance.iter().all(Option::is_some),
        "every primitive has TEXCOORD_0"
    );
    let uv: Vec<[f32; 2]> = arrays.into_iter().flatten().collect();
    assert!(
        uv.len() >= doc.geometry.num_world_vertices(),
        "{} coordinates for {} vertices",
        uv.len(),
        doc.geometry.num_world_vertices()
    );
    // subdivision interpolates inside triangles: every coordinate lies in the box of the
    // source's own (glTF flips v: v' = 1 − v)
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../assets/fixtures/spot/spot_quadrangulated.obj"),
    )
    .unwrap();
    let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
    for line in text.lines().filter(|l| l.starts_with("vt ")) {
        let xy: Vec<f32> = line[3..]
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        let flipped = [xy[0], 1.0 - xy[1]];
        for k in 0..2 {
            lo[k] = lo[k].min(flipped[k]);
            hi[k] = hi[k].max(flipped[k]);
        }
    }
    let slack = 1e-6;
    assert!(
        uv.iter()
            .all(|c| (0..2).all(|k| c[k] >= lo[k] - slack && c[k] <= hi[k] + slack)),
        "a coordinate outside the source's range {lo:?}..{hi:?}"
    );
    // and they vary: not one corner's value everywhere
    assert!(uv.iter().any(|c| c != &uv[0]));
    std::fs::remove_dir_all(&dir).unwrap();
}
