//! The 2D grab brush: the paper's appendix-A kernels (eqs. 20–26) blended by sharpness and
//! locality exactly as the 3D [`kelvinlets::BrushShape`] blends the 3D ones.

use glam::DVec2;
use kelvinlets::{Dimension, Material, ParamError, RadialKernel, sharp_blend};

/// A validated 2D grab brush: K = Σ wᵢ·Kᵢ/Aᵢ(0) over at most four kernels, so u(c) = d.
///
/// With sharpness s and locality ℓ (k = ⌊ℓ⌋, t = ℓ − k) the weights are those of the 3D
/// brush: (1−s)(1−t), (1−s)t on the smooth kernels of order k, k+1 and s(1−t), st on the
/// cusped ones. Each kernel is divided by its own A(0), so each alone moves the centre by
/// exactly the drag.
///
/// The 2D Kelvinlet (eq. 20) and 2D cusp (eq. 23) contain 2(b−a)·ln r_ε in world units, so ε
/// here is in canvas units (see [`super::CANVAS_SIZE`]); their A(0) = a + 2(b−a)·ln ε stays
/// positive for ε below [`Brush2d::MAX_EPS`] at every ν ∈ [0, ½].
#[derive(Debug, Clone, PartialEq)]
pub struct Brush2d {
    terms: Vec<(RadialKernel, f64)>,
    eps: f64,
}

impl Brush2d {
    /// The largest ε (canvas units) accepted: A(0) of the 2D Kelvinlet vanishes at
    /// ε = e^(a/(2(a−b))), which is e^(2/3) ≈ 1.95 at ν = 0 and e ≈ 2.72 at ν = ½.
    pub const MAX_EPS: f64 = 1.5;

    /// Validates ε ∈ (0, [`Self::MAX_EPS`]], sharpness ∈ [0, 1] and locality ∈ [0, 2].
    pub fn new(
        eps: f64,
        material: Material,
        sharpness: f64,
        locality: f64,
    ) -> Result<Self, ParamError> {
        if !(eps.is_finite() && eps > 0.0 && eps <= Self::MAX_EPS) {
            return Err(ParamError::Scale(eps));
        }
        let mut terms = Vec::with_capacity(4);
        for (kernel, w) in sharp_blend(sharpness, locality)? {
            let radial = RadialKernel::new(Dimension::Two, kernel, material, eps)?;
            let a0 = radial.eval(0.0f64).a;
            if !(a0.is_finite() && a0 > 0.0) {
                return Err(ParamError::Scale(eps));
            }
            terms.push((radial, w / a0));
        }
        Ok(Self { terms, eps })
    }

    /// ε in canvas units.
    pub fn eps(&self) -> f64 {
        self.eps
    }

    /// The displacement at `offset` = p − c from the centre under a drag `d`:
    /// u = Σ cᵢ·(Aᵢ·d + Bᵢr²·(r̂·d)·r̂).
    pub fn displacement(&self, offset: DVec2, d: DVec2) -> DVec2 {
        let r = offset.length();
        // B·r rᵀ d = B r²·(r̂·d)·r̂; at r = 0 that term is 0 (B·r² → 0 there).
        let along = if r > 0.0 {
            let dir = offset / r;
            dir * dir.dot(d)
        } else {
            DVec2::ZERO
        };
        let mut u = DVec2::ZERO;
        for (kernel, c) in &self.terms {
            let k = kernel.eval(r);
            u += *c * (k.a * d + k.b_r2 * along);
        }
        u
    }

    /// The normalised profile u_x(x, 0)/d_x of a pull along x (1 at the centre): the curve
    /// of the paper's Figure 12 for this blend.
    pub fn profile(&self, x: f64) -> f64 {
        self.displacement(DVec2::new(x, 0.0), DVec2::X).x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn material(nu: f64) -> Material {
        Material::new(1.0, nu).unwrap()
    }

    #[test]
    fn the_grabbed_point_moves_by_the_drag_for_every_blend() {
        let d = DVec2::new(0.03, -0.07);
        for nu in [0.0, 0.25, 0.5] {
            for s in [0.0, 0.3, 1.0] {
                for l in [0.0, 0.5, 1.0, 1.7, 2.0] {
                    for eps in [0.02, 0.3, 1.0, 1.5] {
                        let brush = Brush2d::new(eps, material(nu), s, l).unwrap();
                        let u = brush.displacement(DVec2::ZERO, d);
                        assert!(
                            (u - d).length() < 1e-12 * d.length(),
                            "{nu} {s} {l} {eps}: {u}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_pure_kernel_is_the_papers_formula_over_its_value_at_the_origin() {
        // Eq. (21), 2D Laplacian Kelvinlet, written out independently of the crate.
        let (eps, nu) = (0.4, 0.3);
        let m = material(nu);
        let (a, b) = (m.a(), m.b());
        let big_a = |r: f64| {
            let re2 = r * r + eps * eps;
            4.0 * (2.0 * a * eps.powi(4)
                - b * (2.0 * eps.powi(4) + 3.0 * eps * eps * r * r + r.powi(4)))
                / re2.powi(3)
        };
        let big_b = |r: f64| 8.0 * b * (3.0 * eps * eps + r * r) / (r * r + eps * eps).powi(3);
        let brush = Brush2d::new(eps, m, 0.0, 1.0).unwrap();
        for x in [0.05, 0.3, 0.9, 2.0] {
            let want = (big_a(x) + big_b(x) * x * x) / big_a(0.0);
            assert!((brush.profile(x) - want).abs() < 1e-12, "{x}");
        }
        // Eq. (20), 2D Kelvinlet, with ln r_ε in canvas units.
        let kelvin_a = |r: f64| {
            let re = (r * r + eps * eps).sqrt();
            2.0 * (b - a) * re.ln() + a * eps * eps / (re * re)
        };
        let kelvin_b = |r: f64| 2.0 * b / (r * r + eps * eps);
        let brush = Brush2d::new(eps, m, 0.0, 0.0).unwrap();
        for x in [0.05, 0.3, 0.9] {
            let want = (kelvin_a(x) + kelvin_b(x) * x * x) / kelvin_a(0.0);
            assert!((brush.profile(x) - want).abs() < 1e-12, "{x}");
        }
    }

    #[test]
    fn out_of_range_parameters_are_refused() {
        let m = material(0.4);
        assert!(Brush2d::new(0.0, m, 0.0, 1.0).is_err());
        assert!(Brush2d::new(2.0, m, 0.0, 1.0).is_err());
        assert!(Brush2d::new(f64::NAN, m, 0.0, 1.0).is_err());
        assert!(Brush2d::new(0.2, m, 1.1, 1.0).is_err());
        assert!(Brush2d::new(0.2, m, 0.0, -0.1).is_err());
    }

    #[test]
    fn no_nan_anywhere_on_the_canvas_for_cusped_blends() {
        let brush = Brush2d::new(0.2, material(0.5), 1.0, 0.5).unwrap();
        for i in 0..200 {
            let x = i as f64 * 0.01;
            let u = brush.displacement(DVec2::new(x, 0.5 * x), DVec2::new(0.1, 0.2));
            assert!(u.is_finite(), "{x}");
        }
    }
}
