//! The few floating-point operations the kernels need, for `f32` and `f64` alike.
//!
//! A tiny local trait keeps the crate's dependencies to glam and rayon (no num-traits).

use crate::lanes::Lanes;

/// A floating-point scalar the kernels can be evaluated in: its arithmetic is that of
/// [`Lanes`] of one lane.
pub trait Real: Lanes<Scalar = Self> + PartialOrd + Send + Sync + std::fmt::Debug {
    /// A dimensionless radius R = r/ε past which every kernel is below this type's resolution
    /// of its value at the origin; radii are clamped to it so R² never overflows.
    const HUGE_RADIUS: Self;
    /// Whether brushes evaluated in this type use the compact forms of the cusped Laplacian
    /// kernels' A (`brush::COMPACT_TERMS`): `f32`, the per-vertex passes, does; `f64`, the
    /// reference that draws profiles and finds influence radii, keeps the tail-exact forms.
    const COMPACT_BRUSH: bool;
    /// Widening to `f64` (exact for both types).
    fn to_f64(self) -> f64;
    /// `ln(1 + self)`, accurate for small `self`.
    fn ln_1p(self) -> Self;
    /// Natural logarithm.
    fn ln(self) -> Self;
    /// Four-quadrant arctangent of `self / x`.
    fn atan2(self, x: Self) -> Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// Neither infinite nor NaN.
    fn is_finite(self) -> bool;
}

macro_rules! impl_real {
    ($t:ty, $huge:expr, $compact:expr) => {
        impl Real for $t {
            const COMPACT_BRUSH: bool = $compact;
            const HUGE_RADIUS: Self = $huge;
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn ln_1p(self) -> Self {
                <$t>::ln_1p(self)
            }
            #[inline(always)]
            fn ln(self) -> Self {
                <$t>::ln(self)
            }
            #[inline(always)]
            fn atan2(self, x: Self) -> Self {
                <$t>::atan2(self, x)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
        }
    };
}

impl_real!(f32, 1e15, true);
impl_real!(f64, 1e100, false);
