//! The arithmetic of a per-point evaluation, on one value or on a vector of them.
//!
//! The brush evaluators are written once, generic over [`Lanes`]: the scalar types run them a
//! point at a time (the baseline and AVX-512 builds, and the AVX2 passes' vector loops, which
//! the compiler vectorises), and the AVX2 build runs the very same source on [`F32x8`], eight
//! points per operation, where it software-pipelines a grab's stages across groups of points
//! (`layout::map_pipelined`). Every operation is the IEEE one of each lane (one rounding;
//! `mul_add` fused), so a lane computes exactly what the scalar code computes, bit for bit,
//! whatever the vector width.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// One value, or several evaluated in lock step, of the scalar type [`Lanes::Scalar`].
pub trait Lanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// The type of one lane.
    type Scalar: crate::Real;
    /// Additive identity.
    const ZERO: Self;
    /// Multiplicative identity.
    const ONE: Self;
    /// `x` in every lane.
    fn splat(x: Self::Scalar) -> Self;
    /// The nearest value to `x` in every lane (constants are written once, in `f64`).
    fn c(x: f64) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// `self * a + b` with a single rounding (IEEE 754 fusedMultiplyAdd): the same bits on every
    /// processor, with or without a hardware FMA unit.
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// Larger of two values (ignores a NaN).
    fn max(self, other: Self) -> Self;
    /// `limit` where `self > limit`, else `self` (so a NaN stays a NaN).
    fn at_most(self, limit: Self) -> Self;
}

macro_rules! impl_scalar_lanes {
    ($t:ty) => {
        impl Lanes for $t {
            type Scalar = $t;
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            #[inline(always)]
            fn splat(x: $t) -> Self {
                x
            }
            #[inline(always)]
            fn c(x: f64) -> Self {
                x as $t
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn mul_add(self, a: Self, b: Self) -> Self {
                <$t>::mul_add(self, a, b)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                <$t>::max(self, other)
            }
            #[inline(always)]
            fn at_most(self, limit: Self) -> Self {
                if self > limit { limit } else { self }
            }
        }
    };
}

impl_scalar_lanes!(f32);
impl_scalar_lanes!(f64);

/// A point's three coordinates, each of them [`Lanes`]: one point, or the x, y and z lanes of
/// several.
#[derive(Clone, Copy)]
pub(crate) struct V3<L> {
    pub x: L,
    pub y: L,
    pub z: L,
}

impl<L: Lanes> V3<L> {
    #[inline(always)]
    pub(crate) fn new(x: L, y: L, z: L) -> Self {
        Self { x, y, z }
    }

    /// `v` in every lane.
    #[inline(always)]
    pub(crate) fn splat(v: glam::Vec3) -> Self
    where
        L: Lanes<Scalar = f32>,
    {
        Self::new(L::splat(v.x), L::splat(v.y), L::splat(v.z))
    }

    /// |v|², with fused multiply-adds.
    #[inline(always)]
    pub(crate) fn length2(self) -> L {
        self.x
            .mul_add(self.x, self.y.mul_add(self.y, self.z * self.z))
    }

    /// v·w, with fused multiply-adds.
    #[inline(always)]
    pub(crate) fn dot(self, w: Self) -> L {
        self.x.mul_add(w.x, self.y.mul_add(w.y, self.z * w.z))
    }
}

impl<L: Lanes> Add for V3<L> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl<L: Lanes> Sub for V3<L> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl From<glam::Vec3> for V3<f32> {
    #[inline(always)]
    fn from(v: glam::Vec3) -> Self {
        Self::new(v.x, v.y, v.z)
    }
}

impl From<V3<f32>> for glam::Vec3 {
    #[inline(always)]
    fn from(v: V3<f32>) -> Self {
        glam::Vec3::new(v.x, v.y, v.z)
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use avx2::F32x8;

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx2 {
    use super::Lanes;
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// Eight `f32` lanes in an AVX register.
    ///
    /// Its operations are AVX and FMA instructions, so a value of this type may exist only in
    /// code that runs after the processor was found to have AVX2 and FMA: the crate creates
    /// them only inside the AVX2 build of the passes (`eval::run_on`'s AVX2 entry point, and
    /// the tests, which check first). Every operation is `#[inline(always)]`, so that it is
    /// compiled into that build, whose target features the intrinsics need.
    #[derive(Clone, Copy)]
    pub(crate) struct F32x8(pub(crate) __m256);

    impl F32x8 {
        /// The eight lanes as an array.
        #[inline(always)]
        pub(crate) fn to_array(self) -> [f32; 8] {
            // SAFETY: `__m256` and `[f32; 8]` have the same size; every bit pattern is valid.
            unsafe { std::mem::transmute(self.0) }
        }

        /// Eight lanes from an array.
        #[inline(always)]
        pub(crate) fn from_array(a: [f32; 8]) -> Self {
            // SAFETY: as in `to_array`.
            Self(unsafe { std::mem::transmute::<[f32; 8], __m256>(a) })
        }
    }

    macro_rules! binary {
        ($trait:ident, $method:ident, $intrinsic:ident) => {
            impl $trait for F32x8 {
                type Output = Self;
                #[inline(always)]
                fn $method(self, o: Self) -> Self {
                    // SAFETY: a value of this type exists only where the processor has AVX2
                    // and FMA (see the type's doc).
                    Self(unsafe { $intrinsic(self.0, o.0) })
                }
            }
        };
    }

    binary!(Add, add, _mm256_add_ps);
    binary!(Sub, sub, _mm256_sub_ps);
    binary!(Mul, mul, _mm256_mul_ps);
    binary!(Div, div, _mm256_div_ps);

    impl Neg for F32x8 {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            // SAFETY: as in `binary!`. Flipping the sign bit is what scalar negation does.
            Self(unsafe { _mm256_xor_ps(self.0, _mm256_set1_ps(-0.0)) })
        }
    }

    impl Lanes for F32x8 {
        type Scalar = f32;
        const ZERO: Self = Self::splat_const(0.0);
        const ONE: Self = Self::splat_const(1.0);

        #[inline(always)]
        fn splat(x: f32) -> Self {
            // SAFETY: as in `binary!`.
            Self(unsafe { _mm256_set1_ps(x) })
        }

        #[inline(always)]
        fn c(x: f64) -> Self {
            Self::splat(x as f32)
        }

        #[inline(always)]
        fn sqrt(self) -> Self {
            // SAFETY: as in `binary!`. `vsqrtps` rounds correctly, as `f32::sqrt`.
            Self(unsafe { _mm256_sqrt_ps(self.0) })
        }

        #[inline(always)]
        fn mul_add(self, a: Self, b: Self) -> Self {
            // SAFETY: as in `binary!`.
            Self(unsafe { _mm256_fmadd_ps(self.0, a.0, b.0) })
        }

        #[inline(always)]
        fn max(self, other: Self) -> Self {
            // `f32::max` as x86 compiles it: `self` a NaN gives `other`, and otherwise
            // `vmaxps(other, self)`, which is `other > self ? other : self` (`self` when
            // `other` is a NaN, and when the two are equal, zeros of either sign included).
            // SAFETY: as in `binary!`.
            unsafe {
                let m = _mm256_max_ps(other.0, self.0);
                let self_nan = _mm256_cmp_ps::<_CMP_UNORD_Q>(self.0, self.0);
                Self(_mm256_blendv_ps(m, other.0, self_nan))
            }
        }

        #[inline(always)]
        fn at_most(self, limit: Self) -> Self {
            // `vminps(limit, x)` is `limit < x ? limit : x`: `x` for a NaN, as the scalar.
            // SAFETY: as in `binary!`.
            Self(unsafe { _mm256_min_ps(limit.0, self.0) })
        }
    }

    impl F32x8 {
        /// `x` in every lane, as a constant (no instruction).
        const fn splat_const(x: f32) -> Self {
            // SAFETY: `[f32; 8]` and `__m256` have the same size; every bit pattern is valid.
            Self(unsafe { std::mem::transmute::<[f32; 8], __m256>([x; 8]) })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every operation of the vector lanes gives, in each lane, the bits of the scalar one,
    /// on values that include zeros of both signs, NaNs, infinities and subnormals.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn vector_lanes_compute_what_the_scalars_do() {
        if !crate::Tier::Avx2.supported() {
            return;
        }
        let specials = [
            0.0f32,
            -0.0,
            1.0,
            -1.5,
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MIN_POSITIVE / 4.0,
            3.0e38,
            1e-18,
            0.1,
            7.25,
        ];
        let lanes = |v: &[f32]| {
            let mut a = [0.0f32; 8];
            a.copy_from_slice(v);
            F32x8::from_array(a)
        };
        // Any NaN for a NaN: which operand's payload an FMA passes on depends on the form the
        // compiler picks (and the scalar `mul_add` here is the library's, this test not being
        // compiled for FMA); the passes' own tests compare their NaNs bit for bit.
        let bits = |v: [f32; 8]| v.map(|x| if x.is_nan() { u32::MAX } else { x.to_bits() });
        let n = specials.len();
        for i in 0..n {
            // eight (a, b, c) triples per vector, shifted so every pair meets
            let a: Vec<f32> = (0..8).map(|k| specials[(i + k) % n]).collect();
            let b: Vec<f32> = (0..8).map(|k| specials[(2 * i + 3 * k) % n]).collect();
            let c: Vec<f32> = (0..8).map(|k| specials[(5 * i + k + 1) % n]).collect();
            let (va, vb, vc) = (lanes(&a), lanes(&b), lanes(&c));
            let scalar = |f: &dyn Fn(f32, f32, f32) -> f32| -> [f32; 8] {
                std::array::from_fn(|k| f(a[k], b[k], c[k]))
            };
            let cases: [(&str, F32x8, [f32; 8]); 9] = [
                ("add", va + vb, scalar(&|a, b, _| a + b)),
                ("sub", va - vb, scalar(&|a, b, _| a - b)),
                ("mul", va * vb, scalar(&|a, b, _| a * b)),
                ("div", va / vb, scalar(&|a, b, _| a / b)),
                ("neg", -va, scalar(&|a, _, _| -a)),
                ("sqrt", va.sqrt(), scalar(&|a, _, _| a.sqrt())),
                (
                    "mul_add",
                    va.mul_add(vb, vc),
                    scalar(&|a, b, c| a.mul_add(b, c)),
                ),
                ("max", Lanes::max(va, vb), scalar(&|a, b, _| a.max(b))),
                ("at_most", va.at_most(vb), scalar(&|a, b, _| a.at_most(b))),
            ];
            for (name, v, s) in cases {
                assert_eq!(bits(v.to_array()), bits(s), "{name} of {a:?}, {b:?}, {c:?}");
            }
            let splat = F32x8::splat(a[0]).to_array();
            assert_eq!(splat.map(f32::to_bits), [a[0].to_bits(); 8]);
        }
        assert_eq!(bits(F32x8::ZERO.to_array()), [0; 8]);
        assert_eq!(bits(F32x8::ONE.to_array()), [1f32.to_bits(); 8]);
    }
}
