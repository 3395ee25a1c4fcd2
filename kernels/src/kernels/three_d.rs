//! The six 3D kernels in floating-point-friendly variables.
//!
//! With R = r/ε and R₁ = √(1+R²), everything is written in
//! q = 1/R₁ (smooth kernels) and s = 1/(R + R₁) = R₁ − R ∈ (0, 1] (cusped kernels).
//! The printed closed forms subtract terms that grow like Rᵏ (eq. 18 loses every `f32` digit
//! past R ≈ 3); here each coefficient is a short polynomial in q² or s², mostly with
//! coefficients of one sign, times a power of q, so the far tails keep full *relative*
//! precision and no cut-off is needed. `kernels/derive/derive.py` derives every form from the
//! kernel's definition and prints these rewritings.
//!
//! Smooth kernels return B directly. Cusped kernels have B ~ 1/R at the origin, so they return
//! β with B = β/R (and B·R² = β·R).

use super::{Kernel, Parts};
use crate::lanes::Lanes;
use crate::real::Real;

/// Shared per-point variables of the smooth kernels.
#[derive(Clone, Copy)]
pub(crate) struct SmoothVars<F> {
    /// q = 1/R₁.
    pub q: F,
    /// q².
    pub q2: F,
}

impl<F: Lanes> SmoothVars<F> {
    /// From x = R². q² = 1/(1+x) is formed with the rounding errors of 1 + x and of the
    /// division compensated, since q⁹ amplifies every relative error of q² four and a half
    /// times; this keeps the `f32` kernels within 1e-6 of A(0).
    #[inline(always)]
    pub fn new(x: F) -> Self {
        let (_, q2) = Self::sum_and_q2(x);
        Self { q: q2.sqrt(), q2 }
    }

    /// The rounded 1 + x and the compensated q² of [`SmoothVars::new`].
    ///
    /// One Newton step on the reciprocal of the *exact* 1 + x: with inv = fl(1/fl(1 + x)), the
    /// residual e = 1 − (1 + x)·inv is formed as one fused multiply-add on 1 − inv, which is
    /// exact for x ≤ 1 (Sterbenz), where 1 + x drops the low bits of x; beyond, its rounding is
    /// below half an ulp of q². Then q² = inv·(1 + e). Three operations, where compensating the
    /// sum alone (TwoSum) took seven, and the division's own rounding is corrected too (the `f32`
    /// bi-Laplacian's worst error fell from 7.2e-7 to 5.4e-7 of A(0)).
    #[inline(always)]
    pub fn sum_and_q2(x: F) -> (F, F) {
        let sum = F::ONE + x;
        let inv = F::ONE / sum;
        let residual = (-x).mul_add(inv, F::ONE - inv);
        (sum, inv.mul_add(residual, inv))
    }

    /// R₁ = √(1+R²) = (1 + x)·q.
    #[inline(always)]
    pub fn r1(&self, x: F) -> F {
        (F::ONE + x) * self.q
    }
}

/// Extra per-point variables of the cusped kernels.
#[derive(Clone, Copy)]
pub(crate) struct CuspVars<F> {
    /// s = 1/(R + R₁).
    pub s: F,
    /// s².
    pub s2: F,
    /// 1/s = R + R₁.
    pub s_inv: F,
}

impl<F: Real> CuspVars<F> {
    /// From R and R₁.
    #[inline(always)]
    pub fn new(r: F, r1: F) -> Self {
        let s_inv = r + r1;
        let s = F::ONE / s_inv;
        Self {
            s,
            s2: s * s,
            s_inv,
        }
    }
}

/// (Aₐ, A_b, B_b) of a smooth kernel, or (Aₐ, A_b, β) of a cusped one.
pub(crate) type Triple<F> = (F, F, F);

/// Eq. (3): A = (a−b)/R₁ + a/(2R₁³), B = b/R₁³.
#[inline(always)]
pub(crate) fn kelvinlet<F: Real>(v: SmoothVars<F>) -> Triple<F> {
    let q = v.q;
    (q * (F::ONE + F::c(0.5) * v.q2), -q, q * v.q2)
}

/// Eq. (15), with R²q² = 1 − q²: Aₐ = 15/2 q⁷, A_b = −q³(2 + 3q²), B_b = 3q⁵(2 + 5q²).
#[inline(always)]
pub(crate) fn laplacian<F: Real>(v: SmoothVars<F>) -> Triple<F> {
    let q3 = v.q * v.q2;
    let q5 = q3 * v.q2;
    (
        F::c(7.5) * q5 * v.q2,
        -q3 * (F::c(2.0) + F::c(3.0) * v.q2),
        q5 * (F::c(6.0) + F::c(15.0) * v.q2),
    )
}

/// Eq. (16): Aₐ = 315/2 q⁹(3q² − 2), A_b = −105 q⁹, B_b = 945 q¹¹.
#[inline(always)]
pub(crate) fn bilaplacian<F: Real>(v: SmoothVars<F>) -> Triple<F> {
    let q4 = v.q2 * v.q2;
    let q9 = q4 * q4 * v.q;
    (
        F::c(157.5) * q9 * (F::c(3.0) * v.q2 - F::c(2.0)),
        F::c(-105.0) * q9,
        F::c(945.0) * q9 * v.q2,
    )
}

/// Eq. (10): Aₐ = q(1 + 2s²), A_b = −2s, β = 2sq.
#[inline(always)]
pub(crate) fn cusp<F: Real>(v: SmoothVars<F>, c: CuspVars<F>) -> Triple<F> {
    (
        v.q * (F::ONE + F::c(2.0) * c.s2),
        F::c(-2.0) * c.s,
        F::c(2.0) * c.s * v.q,
    )
}

/// Cusped Laplacian (eq. 17 corrected): Aₐ = 3s²q⁵(5 + 4s² + s⁴),
/// A_b = −2q³(1 + 6s² + 3s⁴), β = 3q⁵(1 + 9s² + 5s⁴ + s⁶)/s.
#[inline(always)]
pub(crate) fn cusp_laplacian<F: Real>(v: SmoothVars<F>, c: CuspVars<F>) -> Triple<F> {
    let s2 = c.s2;
    let q3 = v.q * v.q2;
    let q5 = q3 * v.q2;
    (
        F::c(3.0) * s2 * q5 * (F::c(5.0) + s2 * (F::c(4.0) + s2)),
        F::c(-2.0) * q3 * (F::ONE + s2 * (F::c(6.0) + F::c(3.0) * s2)),
        F::c(3.0) * q5 * c.s_inv * (F::ONE + s2 * (F::c(9.0) + s2 * (F::c(5.0) + s2))),
    )
}

/// Cusped bi-Laplacian (eq. 18, re-expressed): Aₐ = 9q⁹(−21 + 42s² + 48s⁴ + 27s⁶ + 8s⁸ + s¹⁰),
/// A_b = −18s²q⁷(14 + 14s² + 6s⁴ + s⁶), β = 9sq⁹(126 + 84s² + 36s⁴ + 9s⁶ + s⁸).
#[inline(always)]
pub(crate) fn cusp_bilaplacian<F: Real>(v: SmoothVars<F>, c: CuspVars<F>) -> Triple<F> {
    let s2 = c.s2;
    let q4 = v.q2 * v.q2;
    let q7 = q4 * v.q2 * v.q;
    let q9 = q7 * v.q2;
    let pa = F::c(-21.0)
        + s2 * (F::c(42.0) + s2 * (F::c(48.0) + s2 * (F::c(27.0) + s2 * (F::c(8.0) + s2))));
    let pb = F::c(14.0) + s2 * (F::c(14.0) + s2 * (F::c(6.0) + s2));
    let pw = F::c(126.0) + s2 * (F::c(84.0) + s2 * (F::c(36.0) + s2 * (F::c(9.0) + s2)));
    (
        F::c(9.0) * q9 * pa,
        F::c(-18.0) * s2 * q7 * pb,
        F::c(9.0) * c.s * q9 * pw,
    )
}

/// Clamps R to [`Real::HUGE_RADIUS`] so that R² stays finite: no NaN for any finite input.
#[inline(always)]
pub(crate) fn clamp_radius<F: Real>(r: F) -> F {
    if r > F::HUGE_RADIUS {
        F::HUGE_RADIUS
    } else {
        r
    }
}

/// The dimensionless parts of a 3D kernel at R ≥ 0.
pub(crate) fn parts<F: Real>(kernel: Kernel, radius: F) -> Parts<F> {
    let r = clamp_radius(radius);
    let x = r * r;
    let v = SmoothVars::new(x);
    let r1 = v.r1(x);
    let smooth = |(aa, ab, bb): Triple<F>| Parts {
        aa,
        ab,
        bb,
        br2: bb * x,
    };
    let cusped = |(aa, ab, beta): Triple<F>| Parts {
        aa,
        ab,
        bb: beta / r,
        br2: beta * r,
    };
    match kernel {
        Kernel::Kelvinlet => smooth(kelvinlet(v)),
        Kernel::Laplacian => smooth(laplacian(v)),
        Kernel::BiLaplacian => smooth(bilaplacian(v)),
        Kernel::Cusp => cusped(cusp(v, CuspVars::new(r, r1))),
        Kernel::CuspLaplacian => cusped(cusp_laplacian(v, CuspVars::new(r, r1))),
        Kernel::CuspBiLaplacian => cusped(cusp_bilaplacian(v, CuspVars::new(r, r1))),
    }
}
