//! The twelve radial kernels K = A·I + B·r rᵀ of the paper, in 3D and 2D, `f32` and `f64`.
//!
//! Every kernel is evaluated in the dimensionless radius R = r/ε through forms chosen for
//! floating point (see `kernels/three_d.rs` and `kernels/two_d.rs`):
//! A = (a·Aₐ(R) + b·A_b(R))/εᵖ and B = b·B_b(R)/εᵖ⁺², with p = 1 + 2m in 3D and p = 2m in 2D
//! for Laplacian order m.

mod series_2d;
pub(crate) mod three_d;
pub(crate) mod two_d;

use crate::material::{Material, ParamError};
use crate::real::Real;

/// Spatial dimension of a kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dimension {
    /// Volume sculpting: the brush.
    Three,
    /// The planar solutions of the paper's appendix A.
    Two,
}

/// One of the six kernel families (each exists in 3D and 2D).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Regularized Kelvinlet, eq. (3) / (20).
    Kelvinlet,
    /// Laplacian Kelvinlet −ΔK, eq. (15) / (21).
    Laplacian,
    /// Bi-Laplacian Kelvinlet Δ²K, eq. (16) / (22).
    BiLaplacian,
    /// Cusped Kelvinlet, eq. (10) / (23).
    Cusp,
    /// Cusped Laplacian Kelvinlet, eq. (17) / (25) (both corrected, see the crate docs).
    CuspLaplacian,
    /// Cusped bi-Laplacian Kelvinlet, eq. (18) / (26).
    CuspBiLaplacian,
}

impl Kernel {
    /// All six, smooth ones first, in Laplacian order.
    pub const ALL: [Kernel; 6] = [
        Kernel::Kelvinlet,
        Kernel::Laplacian,
        Kernel::BiLaplacian,
        Kernel::Cusp,
        Kernel::CuspLaplacian,
        Kernel::CuspBiLaplacian,
    ];

    /// The smooth kernel of Laplacian order `m` (0, 1 or 2).
    pub fn smooth(order: usize) -> Option<Kernel> {
        [Kernel::Kelvinlet, Kernel::Laplacian, Kernel::BiLaplacian]
            .get(order)
            .copied()
    }

    /// The cusped kernel of Laplacian order `m` (0, 1 or 2).
    pub fn cusped(order: usize) -> Option<Kernel> {
        [Kernel::Cusp, Kernel::CuspLaplacian, Kernel::CuspBiLaplacian]
            .get(order)
            .copied()
    }

    /// The command-line name: `kelvinlet`, `laplacian`, `bilaplacian`, `cusp`,
    /// `cusp_laplacian`, `cusp_bilaplacian`.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Kelvinlet => "kelvinlet",
            Kernel::Laplacian => "laplacian",
            Kernel::BiLaplacian => "bilaplacian",
            Kernel::Cusp => "cusp",
            Kernel::CuspLaplacian => "cusp_laplacian",
            Kernel::CuspBiLaplacian => "cusp_bilaplacian",
        }
    }

    /// Inverse of [`Kernel::name`].
    pub fn from_name(name: &str) -> Option<Kernel> {
        Kernel::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Number of Laplacians applied: 0, 1 or 2.
    pub fn order(self) -> usize {
        match self {
            Kernel::Kelvinlet | Kernel::Cusp => 0,
            Kernel::Laplacian | Kernel::CuspLaplacian => 1,
            Kernel::BiLaplacian | Kernel::CuspBiLaplacian => 2,
        }
    }

    /// Whether the profile has a cusp (nonzero slope) at the origin.
    pub fn is_cusped(self) -> bool {
        matches!(
            self,
            Kernel::Cusp | Kernel::CuspLaplacian | Kernel::CuspBiLaplacian
        )
    }

    /// Degree n of the monomial scale density η(ε; ε₀, n) of eq. (9) that makes the cusp.
    pub fn density_degree(self, dim: Dimension) -> Option<u32> {
        let n = match dim {
            Dimension::Three => [1, 3, 5],
            Dimension::Two => [0, 2, 4],
        };
        self.is_cusped().then(|| n[self.order()])
    }

    /// Far-field decay exponent k of the profile, |P(r)| = O(r⁻ᵏ); `None` for the 2D
    /// Kelvinlet and cusp, which grow like log r.
    pub fn far_field_decay(self, dim: Dimension) -> Option<u32> {
        match dim {
            Dimension::Three => Some([1, 3, 9][self.order()]),
            Dimension::Two => [None, Some(2), Some(8)][self.order()],
        }
    }

    /// Power p of ε in A = (…)/εᵖ.
    fn scale_power(self, dim: Dimension) -> i32 {
        let m = self.order() as i32;
        match dim {
            Dimension::Three => 1 + 2 * m,
            Dimension::Two => 2 * m,
        }
    }
}

/// Dimensionless parts of a kernel at R = r/ε (ε = 1, a and b split out):
/// A = a·`aa` + b·`ab`, B = b·`bb`, B·R² = b·`br2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Parts<F> {
    /// Coefficient of a in A.
    pub aa: F,
    /// Coefficient of b in A.
    pub ab: F,
    /// Coefficient of b in B (±∞ at R = 0 for the cusped kernels).
    pub bb: F,
    /// Coefficient of b in B·R² (always finite; 0 at R = 0).
    pub br2: F,
}

impl<F: Real> Parts<F> {
    /// The dimensionless parts of `kernel` at `radius_over_eps` ≥ 0.
    pub fn at(dim: Dimension, kernel: Kernel, radius_over_eps: F) -> Parts<F> {
        match dim {
            Dimension::Three => three_d::parts(kernel, radius_over_eps),
            Dimension::Two => two_d::parts(kernel, radius_over_eps, true),
        }
    }
}

/// The coefficients of K = A·I + B·r rᵀ at one radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Radial<F> {
    /// A(r).
    pub a: F,
    /// B(r) (its limit, ±∞, at r = 0 for the cusped kernels).
    pub b: F,
    /// B(r)·r², its share of a displacement (finite everywhere, 0 at r = 0).
    pub b_r2: F,
}

impl<F: Real> Radial<F> {
    /// The profile P = A + B·r² of eq. (4): the x-displacement under a unit x-load.
    pub fn profile(&self) -> F {
        self.a + self.b_r2
    }
}

/// A kernel with its material and scale, validated once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadialKernel {
    dim: Dimension,
    kernel: Kernel,
    a: f64,
    b: f64,
    eps: f64,
}

impl RadialKernel {
    /// Validates ε (finite, > 0); the material is valid by construction.
    pub fn new(
        dim: Dimension,
        kernel: Kernel,
        material: Material,
        eps: f64,
    ) -> Result<Self, ParamError> {
        if !(eps.is_finite() && eps > 0.0) {
            return Err(ParamError::Scale(eps));
        }
        Ok(Self {
            dim,
            kernel,
            a: material.a(),
            b: material.b(),
            eps,
        })
    }

    /// Which kernel this is.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// Its dimension.
    pub fn dimension(&self) -> Dimension {
        self.dim
    }

    /// The scale ε.
    pub fn eps(&self) -> f64 {
        self.eps
    }

    /// A, B and B·r² at distance `r` ≥ 0, evaluated in `F` throughout.
    pub fn eval<F: Real>(&self, r: F) -> Radial<F> {
        let eps = F::c(self.eps);
        let (a, b) = (F::c(self.a), F::c(self.b));
        let r = r.abs();
        let radius = r / eps;
        let parts = match self.dim {
            Dimension::Three => three_d::parts(self.kernel, radius),
            Dimension::Two => two_d::parts(self.kernel, radius, false),
        };
        let p = self.kernel.scale_power(self.dim);
        let inv_eps = F::ONE / eps;
        let scale = powi(inv_eps, p);
        let mut big_a = (a * parts.aa + b * parts.ab) * scale;
        if self.dim == Dimension::Two && self.kernel.order() == 0 {
            // 2(b−a)·ln r_ε in world units: the 2D log kernels are not scale-free.
            big_a = big_a + F::c(2.0) * (b - a) * two_d::ln_r_eps(r, eps);
        }
        Radial {
            a: big_a,
            b: b * parts.bb * scale * inv_eps * inv_eps,
            b_r2: b * parts.br2 * scale,
        }
    }

    /// P(r) = A + B·r², eq. (4).
    pub fn profile<F: Real>(&self, r: F) -> F {
        self.eval(r).profile()
    }
}

#[inline(always)]
pub(crate) fn powi<F: Real>(x: F, n: i32) -> F {
    let mut out = F::ONE;
    for _ in 0..n {
        out = out * x;
    }
    out
}
