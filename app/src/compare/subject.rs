//! What `figure` deforms without `--mesh`: a finely tessellated square plane, y = 0 and
//! normal +y, with the grab at its centre pulling up. The paper's Figure 11 compares the
//! brushes on a plane pulled by (0, 1, 0); a plane shows each profile undistorted by the
//! shape of a model, and the Kelvinlet's long reach against the bi-Laplacian's short one.
//!
//! Each brush is applied through the document's own [`Stroke`], as one closed-form step (the
//! paper's u = K̂(p − c)·d, not the RK4 flow), so a panel's colour is exactly |u|.

use crate::document::field::Load;
use crate::document::stroke::Stroke;
use crate::document::{Geometry, Instance, VertexSet};
use glam::{Mat4, Vec3};
use kelvinlets::{BrushShape, ParamError};

/// Half the plane's side, in units of the default ε = 1.
pub const HALF_SIZE: f32 = 4.0;
/// Quads along a side: 0.04ε apart, fine enough for a cusp's point.
pub const CELLS: u32 = 200;

/// The plane [−h, h]² in x and z at y = 0, `cells`² quads split into two triangles each.
pub fn plane(half_size: f32, cells: u32) -> Geometry {
    let cells = cells.max(1);
    let n = cells + 1;
    let step = 2.0 * half_size / cells as f32;
    let positions: Vec<Vec3> = (0..n)
        .flat_map(|i| {
            (0..n).map(move |j| {
                Vec3::new(
                    -half_size + i as f32 * step,
                    0.0,
                    -half_size + j as f32 * step,
                )
            })
        })
        .collect();
    let index = |i: u32, j: u32| i * n + j;
    // a → +z → +x winds counter-clockwise seen from +y
    let triangles: Vec<[u32; 3]> = (0..cells)
        .flat_map(|i| {
            (0..cells).flat_map(move |j| {
                let (a, b, c, d) = (
                    index(i, j),
                    index(i, j + 1),
                    index(i + 1, j),
                    index(i + 1, j + 1),
                );
                [[a, b, c], [c, b, d]]
            })
        })
        .collect();
    let num_triangles = triangles.len();
    let set = VertexSet::new(positions, triangles, Some(&vec![Vec3::Y; (n * n) as usize]));
    let instance = Instance {
        set: 0,
        world_from_local: Mat4::IDENTITY,
        local_from_world: Mat4::IDENTITY,
        triangles: 0..num_triangles,
        world_offset: 0,
        label: "plane".into(),
    };
    Geometry::new(vec![set], vec![instance])
}

/// `geometry` after a grab of `shape` at `center` by `displacement`, in one closed-form step
/// on every vertex (no cut-off), normals recomputed.
pub fn grabbed(
    geometry: &Geometry,
    shape: BrushShape,
    center: Vec3,
    displacement: Vec3,
) -> Result<Geometry, ParamError> {
    let mut g = geometry.clone();
    let mut stroke = Stroke::begin(&g, shape, center, None)?;
    stroke.update_load(&mut g, Load::Grab(displacement))?;
    let _ = stroke.finish(&mut g);
    Ok(g)
}

/// |p − p₀| of every world vertex: how far it moved from the mesh as loaded.
pub fn magnitudes(geometry: &Geometry) -> Vec<f32> {
    geometry
        .world_positions
        .iter()
        .zip(geometry.world_original_positions())
        .map(|(p, rest)| (*p - rest).length())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use kelvinlets::{Falloff, Material};

    #[test]
    fn the_plane_is_flat_fine_and_faces_up() {
        let g = plane(4.0, 10);
        assert_eq!(g.world_positions.len(), 121);
        assert_eq!(g.world_triangles.len(), 200);
        let (lo, hi) = g.bounds().unwrap();
        assert_eq!(
            (lo, hi),
            (Vec3::new(-4.0, 0.0, -4.0), Vec3::new(4.0, 0.0, 4.0))
        );
        for t in &g.world_triangles {
            let [a, b, c] = t.map(|v| g.world_positions[v as usize]);
            assert!((b - a).cross(c - a).y > 0.0, "faces +y");
        }
        assert!(
            g.world_normals
                .iter()
                .all(|n| (*n - Vec3::Y).length() < 1e-6)
        );
    }

    #[test]
    fn a_grab_moves_the_centre_by_d_and_the_rest_by_the_profile() {
        let g = plane(4.0, 40);
        let material = Material::new(1.0, 0.5).unwrap();
        let shape = BrushShape::new(1.0, material, Falloff::default()).unwrap();
        let d = Vec3::new(0.0, 1.0, 0.0);
        let moved = grabbed(&g, shape.clone(), Vec3::ZERO, d).unwrap();
        let m = magnitudes(&moved);
        let centre = (20 * 41 + 20) as usize;
        assert_eq!(g.world_positions[centre], Vec3::ZERO);
        assert!((m[centre] - 1.0).abs() < 1e-6, "u(c) = d: {}", m[centre]);
        // across the pull (a point on the plane, d ⟂ r): u = A(r)·d, |u| = |A|/A(0); K̂ d has
        // B·(r·d)·r = 0 there, so the plane's points move straight up by the kernel's A
        let kernel = kelvinlets::RadialKernel::new(
            kelvinlets::Dimension::Three,
            kelvinlets::Kernel::Laplacian,
            material,
            1.0,
        )
        .unwrap();
        for (v, p) in g.world_positions.iter().enumerate() {
            let r = p.length();
            let expect = (kernel.eval(f64::from(r)).a / kernel.eval(0.0f64).a).abs();
            assert!(
                (f64::from(m[v]) - expect).abs() < 2e-6,
                "at r = {r}: {} vs {expect}",
                m[v]
            );
            let q = moved.world_positions[v];
            assert!(
                (q.x - p.x).abs() < 1e-6 && (q.z - p.z).abs() < 1e-6,
                "straight up"
            );
        }
    }
}
