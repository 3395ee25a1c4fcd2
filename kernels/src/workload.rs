//! Deterministic workloads shared by the criterion benchmarks, the app's `bench` command and
//! the tests: a point cloud and the standard set of brushes.

use crate::{AffineBrush, AffineShape, BrushShape, Falloff, GrabBrush, Material};
use glam::Vec3;

/// `n` points filling the cube [−1, 1]³ evenly (an additive-recurrence low-discrepancy
/// sequence), the same on every machine.
pub fn point_cloud(n: usize) -> Vec<Vec3> {
    // Generalised golden ratios for three dimensions (Roberts' R₃ sequence).
    const ALPHA: [f64; 3] = [
        0.819_172_513_396_164_4,
        0.671_043_606_703_789_2,
        0.549_700_477_901_970_3,
    ];
    (0..n)
        .map(|i| {
            let t = i as f64 + 0.5;
            let c = ALPHA.map(|a| ((t * a).fract() * 2.0 - 1.0) as f32);
            Vec3::from_array(c)
        })
        .collect()
}

/// One benchmark case: a name (as printed by `kelvin-sculpt bench`) and its brush.
#[derive(Debug, Clone)]
pub struct Case {
    /// `kelvinlet`, …, `cusp_bilaplacian`, `blended`, `triscale`.
    pub name: &'static str,
    /// Grabs the origin of the cloud and pulls it by (0.1, 0.2, 0.05), ε = 0.1.
    pub brush: GrabBrush,
}

/// The six single-kernel grabs, the blended grab (s = 0.5, ℓ = 1.5) and the tri-scale grab.
pub fn standard_brushes() -> Vec<Case> {
    let sharp = |sharpness: f64, locality: f64| Falloff::Sharp {
        sharpness,
        locality,
    };
    let cases = [
        ("kelvinlet", sharp(0.0, 0.0)),
        ("laplacian", sharp(0.0, 1.0)),
        ("bilaplacian", sharp(0.0, 2.0)),
        ("cusp", sharp(1.0, 0.0)),
        ("cusp_laplacian", sharp(1.0, 1.0)),
        ("cusp_bilaplacian", sharp(1.0, 2.0)),
        ("blended", sharp(0.5, 1.5)),
        ("triscale", Falloff::TriScale),
    ];
    cases
        .into_iter()
        .map(|(name, falloff)| {
            let shape = BrushShape::new(0.1, Material::default(), falloff)
                .expect("the standard brushes are valid");
            let brush = GrabBrush::new(shape, Vec3::ZERO, Vec3::new(0.1, 0.2, 0.05))
                .expect("the standard brushes are valid");
            Case { name, brush }
        })
        .collect()
}

/// One affine benchmark case.
#[derive(Debug, Clone)]
pub struct AffineCase {
    /// `twist`, `scale`, `pinch`.
    pub name: &'static str,
    /// About the origin of the cloud, ε = 0.1, ℓ = 1.5, default material.
    pub brush: AffineBrush,
}

/// The twist (rotation vector (0.3, 0.5, 0.2)), scale (s = 0.25) and pinch (axis × strain
/// (0.1, 0.2, 0.05)) brushes at ℓ = 1.5.
pub fn standard_affine_brushes() -> Vec<AffineCase> {
    let falloff = Falloff::Sharp {
        sharpness: 0.0,
        locality: 1.5,
    };
    let shape =
        AffineShape::new(0.1, Material::default(), falloff).expect("the standard shape is valid");
    let c = Vec3::ZERO;
    let cases = [
        (
            "twist",
            AffineBrush::twist(shape.clone(), c, Vec3::new(0.3, 0.5, 0.2)),
        ),
        ("scale", AffineBrush::scale(shape.clone(), c, 0.25)),
        (
            "pinch",
            AffineBrush::pinch(shape, c, Vec3::new(0.1, 0.2, 0.05)),
        ),
    ];
    cases
        .into_iter()
        .map(|(name, brush)| AffineCase {
            name,
            brush: brush.expect("the standard affine brushes are valid"),
        })
        .collect()
}

/// Indices (increasing) of the points within the ball around `center` that holds about
/// `fraction` of a cloud filling [−1, 1]³.
pub fn ball_indices(points: &[Vec3], center: Vec3, fraction: f64) -> Vec<u32> {
    let radius = (fraction * 8.0 * 3.0 / (4.0 * std::f64::consts::PI)).cbrt() as f32;
    let r2 = radius * radius;
    (0..points.len() as u32)
        .filter(|&i| (points[i as usize] - center).length_squared() <= r2)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cloud_fills_the_cube_evenly() {
        let pts = point_cloud(100_000);
        assert!(pts.iter().all(|p| p.abs().max_element() <= 1.0));
        let inside = ball_indices(&pts, Vec3::ZERO, 0.1).len();
        assert!((9_500..10_500).contains(&inside), "{inside}");
        let mean = pts.iter().copied().sum::<Vec3>() / pts.len() as f32;
        assert!(mean.length() < 1e-3);
    }
}
