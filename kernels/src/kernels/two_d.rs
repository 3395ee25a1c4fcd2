//! The six 2D kernels of the paper's appendix A.
//!
//! Smooth kernels are short polynomials in q² = 1/(1+R²). The cusped ones contain
//! arctan(1/R) (evaluated as `atan2(1, R)`, exact to the last bit at every R) and, written
//! out, subtract terms of order one whose difference decays like R⁻². Below R = 2 that
//! costs nothing; from R = 2 on they are evaluated as Taylor series in s = 1/(R + R₁) ≤ 0.236
//! whose coefficients `derive.py` generates exactly from the verified forms, so every tail keeps
//! its relative precision.

use super::series_2d as series;
use super::three_d::clamp_radius;
use super::{Kernel, Parts};
use crate::real::Real;

/// Where the cusped kernels switch from closed form to series.
const SERIES_FROM_R: f64 = 2.0;

/// ln r_ε = ln √(r² + ε²) in world units, finite for every finite r and ε > 0.
pub(crate) fn ln_r_eps<F: Real>(r: F, eps: F) -> F {
    if r <= eps {
        eps.ln() + ln_r1(r / eps)
    } else {
        r.ln()
            + F::c(0.5) * {
                let t = eps / r;
                (t * t).ln_1p()
            }
    }
}

/// ln R₁ = ½ ln(1 + R²), without overflow for huge R.
fn ln_r1<F: Real>(r: F) -> F {
    if r <= F::ONE {
        F::c(0.5) * (r * r).ln_1p()
    } else {
        let inv = F::ONE / r;
        r.ln() + F::c(0.5) * (inv * inv).ln_1p()
    }
}

fn series_at<F: Real, const N: usize>(table: &(u32, [f64; N]), s: F) -> F {
    let s2 = s * s;
    let mut acc = F::ZERO;
    for &c in table.1.iter().rev() {
        acc = acc * s2 + F::c(c);
    }
    if table.0 == 1 { acc * s } else { acc }
}

/// The dimensionless parts of a 2D kernel at R ≥ 0. The 2D Kelvinlet and cusp contain
/// 2(b−a)·ln R₁: with `with_log` false that term is left out (for callers that add
/// 2(b−a)·ln r_ε in world units themselves, which cannot overflow).
pub(crate) fn parts<F: Real>(kernel: Kernel, radius: F, with_log: bool) -> Parts<F> {
    let r = clamp_radius(radius);
    let x = r * r;
    let q2 = F::ONE / (F::ONE + x);
    let q4 = q2 * q2;
    let two = F::c(2.0);
    let smooth = |aa: F, ab: F, bb: F| Parts {
        aa,
        ab,
        bb,
        br2: bb * x,
    };
    match kernel {
        // Eq. (20): A = 2(b−a) ln R₁ + a q², B = 2b q².
        Kernel::Kelvinlet => {
            let l = if with_log { ln_r1(radius) } else { F::ZERO };
            smooth(q2 - two * l, two * l, two * q2)
        }
        // Eq. (21) with R²q² = 1 − q²: Aₐ = 8q⁶, A_b = −4q²(1 + q²), B_b = 8q⁴(1 + 2q²).
        Kernel::Laplacian => smooth(
            F::c(8.0) * q4 * q2,
            F::c(-4.0) * q2 * (F::ONE + q2),
            F::c(8.0) * q4 * (F::ONE + two * q2),
        ),
        // Eq. (22): Aₐ = 96q⁸(4q² − 3), A_b = −96q⁸, B_b = 768q¹⁰.
        Kernel::BiLaplacian => {
            let q8 = q4 * q4;
            smooth(
                F::c(96.0) * q8 * (F::c(4.0) * q2 - F::c(3.0)),
                F::c(-96.0) * q8,
                F::c(768.0) * q8 * q2,
            )
        }
        _ => {
            let log_radius = with_log.then_some(radius);
            if r >= F::c(SERIES_FROM_R) {
                cusp_series(kernel, log_radius, r)
            } else {
                cusp_closed(kernel, log_radius, r)
            }
        }
    }
}

/// Closed forms of the cusped kernels, used for R < 2 (B = β/R, B·R² = β·R).
fn cusp_closed<F: Real>(kernel: Kernel, log_radius: Option<F>, r: F) -> Parts<F> {
    let x = r * r;
    let q2 = F::ONE / (F::ONE + x);
    let q4 = q2 * q2;
    let at = F::ONE.atan2(r); // arctan(ε/r), π/2 at r = 0
    let r_at = r * at;
    let c = F::c;
    let (aa, ab, beta) = match kernel {
        // Eq. (23).
        Kernel::Cusp => {
            let l = log_radius.map_or(F::ZERO, ln_r1);
            let h = r_at - F::ONE;
            (
                c(-2.0) * l - c(3.0) * h,
                c(2.0) * l + c(2.0) * h,
                c(2.0) * at,
            )
        }
        // Eq. (25) with its overall sign flipped to the −ΔK convention.
        Kernel::CuspLaplacian => (
            c(3.0) * ((c(7.0) * x + c(9.0)) * x * q4 - c(15.0) * r_at + c(8.0)),
            c(3.0) * (c(-2.0) * x * q2 + c(10.0) * r_at - c(8.0)),
            c(-6.0) * ((c(5.0) * x + c(7.0)) * r * q4 - c(5.0) * at),
        ),
        // Eq. (26).
        _ => {
            let q8 = q4 * q4;
            let pa = ((c(219.0) * x + c(771.0)) * x + c(957.0)) * x + c(453.0);
            let pb = ((c(114.0) * x + c(386.0)) * x + c(446.0)) * x + c(174.0);
            let pw = ((c(105.0) * x + c(385.0)) * x + c(511.0)) * x + c(279.0);
            (
                c(5.0) * x * pa * q8 - c(1575.0) * r_at + c(480.0),
                c(-5.0) * x * pb * q8 + c(1050.0) * r_at - c(480.0),
                c(-10.0) * (pw * r * q8 - c(105.0) * at),
            )
        }
    };
    Parts {
        aa,
        ab,
        bb: beta / r,
        br2: beta * r,
    }
}

/// Series forms of the cusped kernels for R ≥ 2.
fn cusp_series<F: Real>(kernel: Kernel, log_radius: Option<F>, r: F) -> Parts<F> {
    let s = F::ONE / (r + (F::ONE + r * r).sqrt());
    let (mut aa, mut ab, br2) = match kernel {
        Kernel::Cusp => (
            series_at(&series::CUSP_AA, s),
            series_at(&series::CUSP_AB, s),
            series_at(&series::CUSP_BR2, s),
        ),
        Kernel::CuspLaplacian => (
            series_at(&series::CUSP_LAPLACIAN_AA, s),
            series_at(&series::CUSP_LAPLACIAN_AB, s),
            series_at(&series::CUSP_LAPLACIAN_BR2, s),
        ),
        _ => (
            series_at(&series::CUSP_BILAPLACIAN_AA, s),
            series_at(&series::CUSP_BILAPLACIAN_AB, s),
            series_at(&series::CUSP_BILAPLACIAN_BR2, s),
        ),
    };
    if let (Kernel::Cusp, Some(radius)) = (kernel, log_radius) {
        let l = ln_r1(radius);
        aa = aa - F::c(2.0) * l;
        ab = ab + F::c(2.0) * l;
    }
    Parts {
        aa,
        ab,
        bb: br2 / (r * r),
        br2,
    }
}
