//! The built-in default mesh: Spot subdivided to about 100k vertices, closed, and pickable.

use glam::Vec3;
use kelvin_sculpt::document::builtin;
use kelvin_sculpt::document::session::Session;
use std::collections::HashMap;

#[test]
fn default_mesh_is_dense_closed_and_pickable() {
    let doc = builtin::spot().expect("the built-in mesh loads");
    let g = &doc.geometry;
    // 2,930 quads' vertices → one Loop step (V + E) → two √3 steps (V + F each)
    assert_eq!(g.num_world_vertices(), 105_410);
    assert_eq!(g.world_triangles.len(), 210_816);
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
