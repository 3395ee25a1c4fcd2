//! Affine brushes: twist, scale and pinch, from the gradient construction of de Goes & James
//! (2017) applied to the smooth Kelvinlets of every Laplacian order (see the crate docs).
//!
//! An [`AffineShape`] holds everything that depends on ε, ν, μ and locality, precomputed once:
//! the three normalised radial factors φ_T, φ_S, φ_SS (below) as one polynomial each, in `f32`
//! and `f64`. An [`AffineBrush`] adds the centre and the matrix M = ∇u(c), split into its
//! skew part (axial vector ω), its isotropic part τ = tr M/3 and its symmetric traceless part
//! S, and runs the passes of [`crate::eval`] with the evaluator its parts need.
//!
//! With r = p − c, x = |r|²/ε² and q = 1/√(1 + x), the displacement is
//!
//! u(r) = φ_T(q)·(ω × r + τ·r) + φ_S(q)·S r + φ_SS(q)·(rᵀS r)·r,
//!
//! each factor a polynomial in odd powers of q (q³ … q¹³) whose coefficients fold in the blend
//! weights, the per-kernel normalisations and (for φ_SS) 1/ε².

use crate::Falloff;
use crate::eval::{self, Args, Pass, length2};
use crate::kernels::three_d::SmoothVars;
use crate::lanes::{Lanes, V3};
use crate::layout::{Layout, PointMap, staged};
use crate::material::{Material, ParamError};
use crate::real::Real;
use glam::{DVec3, Mat3, Vec3};

/// Which affine field: the three the app offers, for profiles and influence radii.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AffineKind {
    /// ∇u(c) = θ\[â\]×: a rotation about â by θ radians at the centre, fading out.
    Twist,
    /// ∇u(c) = s·I: inflation (s > 0) or deflation (−1 < s < 0) about the centre.
    Scale,
    /// ∇u(c) = s(3/2·ââᵀ − ½I): a volume-preserving stretch along â (s > 0) or squeeze.
    Pinch,
}

/// Number of q-power slots: index j holds the coefficient of q^(2j+1), q¹ … q¹³.
const SLOTS: usize = 7;

/// One smooth kernel's affine radial factors in q (ε = 1), index j: q^(2j+1). For the kernel
/// K = A·I + B·r rᵀ of Laplacian order m (world units over εᵖ⁺², p = 1 + 2m):
///
/// - A′/r − B = a·T (the b-parts cancel), so the twist factor does not depend on ν;
/// - A′/r + B = a·T + b·P1b;
/// - B′/r = b·P2b/ε²;
/// - A′/r + B′r + 4B = (a − 2b)·T, so the scale factor is proportional to 2b − a (zero at
///   ν = ½) and, normalised, is T(q)/T(1): the same factor as the twist's, for every ν.
///
/// `kernels/derive/derive.py` (`AFFINE`) derives these from the kernels' definitions.
struct AffineTerms {
    t: [f64; SLOTS],
    p1b: [f64; SLOTS],
    p2b: [f64; SLOTS],
}

const AFFINE_TERMS: [AffineTerms; 3] = [
    // Kelvinlet: T = −q³ − 3/2 q⁵, P1b = 2q³, P2b = −3q⁵.
    AffineTerms {
        t: [0.0, -1.0, -1.5, 0.0, 0.0, 0.0, 0.0],
        p1b: [0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        p2b: [0.0, 0.0, -3.0, 0.0, 0.0, 0.0, 0.0],
    },
    // Laplacian (−ΔK): T = −105/2 q⁹, P1b = 12q⁵ + 30q⁷, P2b = −30q⁷ − 105q⁹.
    AffineTerms {
        t: [0.0, 0.0, 0.0, 0.0, -52.5, 0.0, 0.0],
        p1b: [0.0, 0.0, 12.0, 30.0, 0.0, 0.0, 0.0],
        p2b: [0.0, 0.0, 0.0, -30.0, -105.0, 0.0, 0.0],
    },
    // Bi-Laplacian (Δ²K): T = 2835q¹¹ − 10395/2 q¹³, P1b = 1890q¹¹, P2b = −10395q¹³.
    AffineTerms {
        t: [0.0, 0.0, 0.0, 0.0, 0.0, 2835.0, -5197.5],
        p1b: [0.0, 0.0, 0.0, 0.0, 0.0, 1890.0, 0.0],
        p2b: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -10395.0],
    },
];

/// Bit j set where `c[j]` ≠ 0.
const fn nonzero(c: &[f64; SLOTS]) -> u8 {
    let mut m = 0;
    let mut j = 0;
    while j < SLOTS {
        if c[j] != 0.0 {
            m |= 1 << j;
        }
        j += 1;
    }
    m
}

/// Which q-powers each factor can have for a blend of the orders in `orders` (bit m = order
/// m): (φ_T, φ_S, φ_SS). Built from [`AFFINE_TERMS`], as the coefficients are.
const fn masks(orders: u8) -> (u8, u8, u8) {
    let (mut t, mut s, mut ss) = (0, 0, 0);
    let mut m = 0;
    while m < 3 {
        if orders >> m & 1 != 0 {
            let k = &AFFINE_TERMS[m];
            t |= nonzero(&k.t);
            s |= nonzero(&k.t) | nonzero(&k.p1b);
            ss |= nonzero(&k.p2b);
        }
        m += 1;
    }
    (t, s, ss)
}

/// The three normalised radial factors of a shape in one precision, q^(2j+1) at index j.
#[derive(Debug, Clone)]
pub(crate) struct AffinePlan<F> {
    inv_eps2: F,
    /// φ_T (twist and scale): Σₘ wₘ·Tₘ/Tₘ(1).
    t: [F; SLOTS],
    /// φ_S: Σₘ wₘ·(Tₘ + β·P1bₘ)/(Tₘ(1) + β·P1bₘ(1)), β = b/a.
    s: [F; SLOTS],
    /// φ_SS: Σₘ wₘ·β·P2bₘ/(Tₘ(1) + β·P1bₘ(1))/ε².
    ss: [F; SLOTS],
    /// Bit m: the smooth kernel of order m is in the blend.
    orders: u8,
}

impl AffinePlan<f64> {
    fn new(eps: f64, material: &Material, locality: f64) -> Self {
        let k = (locality.floor() as usize).min(2);
        let t = locality - k as f64;
        // β = b/a = 1/(4(1 − ν)): the material enters only through it, and μ not at all.
        let beta = material.b() / material.a();
        let inv_eps2 = 1.0 / (eps * eps);
        let mut plan = AffinePlan {
            inv_eps2,
            t: [0.0; SLOTS],
            s: [0.0; SLOTS],
            ss: [0.0; SLOTS],
            orders: 0,
        };
        for (order, w) in [(k, 1.0 - t), (k + 1, t)] {
            if w == 0.0 || order > 2 {
                continue;
            }
            plan.orders |= 1 << order;
            let terms = &AFFINE_TERMS[order];
            let t1: f64 = terms.t.iter().sum();
            let p1 = t1 + beta * terms.p1b.iter().sum::<f64>();
            for j in 0..SLOTS {
                plan.t[j] += w * terms.t[j] / t1;
                plan.s[j] += w * (terms.t[j] + beta * terms.p1b[j]) / p1;
                plan.ss[j] += w * beta * terms.p2b[j] / p1 * inv_eps2;
            }
        }
        plan
    }

    fn to_f32(&self) -> AffinePlan<f32> {
        AffinePlan {
            inv_eps2: self.inv_eps2 as f32,
            t: self.t.map(|c| c as f32),
            s: self.s.map(|c| c as f32),
            ss: self.ss.map(|c| c as f32),
            orders: self.orders,
        }
    }

    /// (φ_T, φ_S, φ_SS) at squared distance `r2` (not for hot loops).
    fn factors(&self, r2: f64) -> (f64, f64, f64) {
        let (t, s, ss) = masks(self.orders);
        let (q, q2) = vars(self.inv_eps2, r2);
        (
            factor(&self.t, t, q, q2),
            factor(&self.s, s, q, q2),
            factor(&self.ss, ss, q, q2),
        )
    }

    /// u at offset `r` from the centre, in `f64` throughout.
    fn displacement(&self, p: &Parts<f64>, r: DVec3) -> DVec3 {
        let (t, s, ss) = self.factors(r.length_squared());
        let w = sym_mul(&p.s, r);
        t * (DVec3::from_array(p.omega).cross(r) + p.tau * r) + s * w + (ss * r.dot(w)) * r
    }
}

/// q and q² at squared distance `r2`, x = r2/ε² clamped as the grab brush clamps it.
#[inline(always)]
fn vars<L: Lanes>(inv_eps2: L, r2: L) -> (L, L) {
    let huge = L::Scalar::HUGE_RADIUS;
    let x = (r2 * inv_eps2).at_most(L::splat(huge * huge));
    let v = SmoothVars::new(x);
    (v.q, v.q2)
}

/// Σⱼ `c[j]`·q^(2j+1) over the set bits of `mask` (a compile-time constant in the passes):
/// Horner's rule in q² from the highest power down to the lowest, then one product with
/// q^(2·low+1).
#[inline(always)]
fn factor<L: Lanes>(c: &[L::Scalar; SLOTS], mask: u8, q: L, q2: L) -> L {
    if mask == 0 {
        return L::ZERO;
    }
    let low = mask.trailing_zeros();
    let mut acc = L::ZERO;
    let mut started = false;
    let mut j = SLOTS;
    while j > 0 {
        j -= 1;
        let on = mask >> j & 1 != 0;
        if started && j >= low as usize {
            acc = if on {
                acc.mul_add(q2, L::splat(c[j]))
            } else {
                acc * q2
            };
        } else if on {
            acc = L::splat(c[j]);
            started = true;
        }
    }
    odd_power(q, q2, low) * acc
}

/// q^(2k+1) (k ≤ 6), the even part by squaring.
#[inline(always)]
fn odd_power<F: Lanes>(q: F, q2: F, k: u32) -> F {
    let q4 = q2 * q2;
    let q8 = q4 * q4;
    let even = match k {
        0 => return q,
        1 => q2,
        2 => q4,
        3 => q4 * q2,
        4 => q8,
        5 => q8 * q2,
        _ => q8 * q4,
    };
    q * even
}

/// A symmetric 3×3 matrix: xx, yy, zz, xy, xz, yz.
type Sym<F> = [F; 6];

#[inline(always)]
fn sym_mul(s: &Sym<f64>, r: DVec3) -> DVec3 {
    DVec3::new(
        s[0] * r.x + s[3] * r.y + s[4] * r.z,
        s[3] * r.x + s[1] * r.y + s[5] * r.z,
        s[4] * r.x + s[5] * r.y + s[2] * r.z,
    )
}

/// M = ∇u(c) split into skew (axial vector ω: W r = ω × r), isotropic (τ = tr M/3) and
/// symmetric traceless (S) parts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Parts<F> {
    omega: [F; 3],
    tau: F,
    s: Sym<F>,
    /// Where S = σ(3/2·ââᵀ − ½I) is known to be axial (a brush made by
    /// [`AffineBrush::pinch`]): √3·â and σ/2, for [`Form::Axial`].
    axial: Option<[F; 4]>,
}

impl Parts<f64> {
    fn from_matrix(m: Mat3) -> Self {
        // m[i][j] = M_ij (glam is column-major). Halves and differences of f32 values are
        // exact in f64.
        let e = |i: usize, j: usize| m.col(j)[i] as f64;
        let tau = (e(0, 0) + e(1, 1) + e(2, 2)) / 3.0;
        Parts {
            omega: [
                0.5 * (e(2, 1) - e(1, 2)),
                0.5 * (e(0, 2) - e(2, 0)),
                0.5 * (e(1, 0) - e(0, 1)),
            ],
            tau,
            s: [
                e(0, 0) - tau,
                e(1, 1) - tau,
                e(2, 2) - tau,
                0.5 * (e(0, 1) + e(1, 0)),
                0.5 * (e(0, 2) + e(2, 0)),
                0.5 * (e(1, 2) + e(2, 1)),
            ],
            axial: None,
        }
    }

    fn to_f32(self) -> Parts<f32> {
        Parts {
            omega: self.omega.map(|c| c as f32),
            tau: self.tau as f32,
            s: self.s.map(|c| c as f32),
            axial: self.axial.map(|a| a.map(|c| c as f32)),
        }
    }
}

impl<F: Real> Parts<F> {
    /// The evaluator these parts need: the cheapest one that computes them exactly.
    fn form(&self) -> Form {
        let zero = |v: &[F]| v.iter().all(|&c| c == F::ZERO);
        let (skew, iso, dev) = (zero(&self.omega), self.tau == F::ZERO, zero(&self.s));
        if skew && dev {
            Form::Scale
        } else if iso && dev {
            Form::Twist
        } else if skew && iso && self.axial.is_some() {
            Form::Axial
        } else if skew && iso {
            Form::Pinch
        } else {
            Form::General
        }
    }
}

/// Which terms of u an evaluator computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Form {
    /// φ_T·(ω × r): one factor.
    Twist,
    /// φ_T·τ·r: one factor.
    Scale,
    /// φ_S·S r + φ_SS·(rᵀS r)·r: two factors.
    Pinch,
    /// The same for an axial S = σ(3/2·ââᵀ − ½I), through â·r: six operations fewer.
    Axial,
    /// All three factors.
    General,
}

/// The per-point evaluator of an affine field: u at offset `r = p − c` from the centre, in
/// `f32`, with the operations every pass uses (so `p + displacement(p − c)` is what the passes
/// store, bit for bit, at every [`eval::Tier`]).
///
/// Implementations are specialised at compile time on the blend's kernel orders and on which
/// parts of M they need ([`with_affine_field!`] picks one), and `displacement` is
/// `#[inline(always)]`, so another module can call it inside its own tiered loop (an
/// [`eval::Pass`] run through [`eval::run_on`]) and get the same vector code: the RK4 flow of
/// an affine brush evaluates it four times per step.
pub(crate) trait AffineField: Sync {
    /// u(c + r), `f32`.
    fn displacement(&self, r: Vec3) -> Vec3;

    /// Whether the field is also given in two stages over [`Lanes`] (for
    /// [`PointMap::STAGED`], and pipelined in the AVX2 dense pass): `displacement(r)` is
    /// `finish(r, |r|², factors(|r|²))`.
    const STAGED: bool = false;

    /// The radial factors at squared distance `r2`, in each lane.
    fn factors<L: Lanes<Scalar = f32>>(&self, _r2: L) -> (L, L) {
        unreachable!("only a staged field has factors")
    }

    /// u(c + r) from |r|² and the factors there, in each lane.
    fn finish<L: Lanes<Scalar = f32>>(&self, _r: V3<L>, _r2: L, _f: (L, L)) -> V3<L> {
        unreachable!("only a staged field finishes")
    }
}

/// The [`AffineField`] of one [`Form`] for the blend of kernel orders `O` (bit m = order m).
pub(crate) struct Field<'a, const FORM: u8, const O: u8> {
    plan: &'a AffinePlan<f32>,
    omega: Vec3,
    tau: f32,
    s: Sym<f32>,
    /// √3·â of an axial S (zero otherwise).
    axis: Vec3,
    /// The plan's φ_S and φ_SS coefficients times σ/2, for an axial S: products formed once
    /// here (formed in the loop, they were not hoisted out of the pipelined pass).
    half_strain_s: [f32; SLOTS],
    half_strain_ss: [f32; SLOTS],
}

/// `Form` as a const-generic parameter.
pub(crate) const TWIST: u8 = 0;
pub(crate) const SCALE: u8 = 1;
pub(crate) const PINCH: u8 = 2;
pub(crate) const GENERAL: u8 = 3;
pub(crate) const AXIAL: u8 = 4;

impl<'a, const FORM: u8, const O: u8> Field<'a, FORM, O> {
    const MASKS: (u8, u8, u8) = masks(O);

    /// The evaluator of `plan` with the parts `p`.
    #[inline(always)]
    pub(crate) fn new(plan: &'a AffinePlan<f32>, p: &Parts<f32>) -> Self {
        let half_strain = p.axial.map_or(0.0, |a| a[3]);
        Self {
            plan,
            omega: Vec3::from_array(p.omega),
            tau: p.tau,
            s: p.s,
            axis: p.axial.map_or(Vec3::ZERO, |a| Vec3::new(a[0], a[1], a[2])),
            half_strain_s: plan.s.map(|c| c * half_strain),
            half_strain_ss: plan.ss.map(|c| c * half_strain),
        }
    }
}

impl<const FORM: u8, const O: u8> AffineField for Field<'_, FORM, O> {
    #[inline(always)]
    fn displacement(&self, r: Vec3) -> Vec3 {
        match FORM {
            TWIST | SCALE | PINCH | AXIAL => {
                let r = V3::from(r);
                let r2 = r.length2();
                self.finish(r, r2, self.factors(r2)).into()
            }
            _ => {
                let (mt, ms, mss) = Self::MASKS;
                let c = self.plan;
                let (q, q2) = vars(c.inv_eps2, length2(r));
                let t = factor(&c.t, mt, q, q2);
                let a = Vec3::from(rotation(V3::from(self.omega), V3::from(r)));
                let a = Vec3::new(
                    self.tau.mul_add(r.x, a.x),
                    self.tau.mul_add(r.y, a.y),
                    self.tau.mul_add(r.z, a.z),
                );
                let (phi_s, phi_ss) = (factor(&c.s, ms, q, q2), factor(&c.ss, mss, q, q2));
                let d = Vec3::from(deviatoric(&self.s, phi_s, phi_ss, V3::from(r)));
                Vec3::new(
                    t.mul_add(a.x, d.x),
                    t.mul_add(a.y, d.y),
                    t.mul_add(a.z, d.z),
                )
            }
        }
    }

    /// The general form (three factors) keeps its one-loop evaluation.
    const STAGED: bool = FORM != GENERAL;

    /// (φ_T, 0) for a twist or a scale, (φ_S, φ_SS) for a pinch.
    #[inline(always)]
    fn factors<L: Lanes<Scalar = f32>>(&self, r2: L) -> (L, L) {
        let (mt, ms, mss) = Self::MASKS;
        let c = self.plan;
        let (q, q2) = vars(L::splat(c.inv_eps2), r2);
        match FORM {
            PINCH => (factor(&c.s, ms, q, q2), factor(&c.ss, mss, q, q2)),
            AXIAL => (
                factor(&self.half_strain_s, ms, q, q2),
                factor(&self.half_strain_ss, mss, q, q2),
            ),
            _ => (factor(&c.t, mt, q, q2), L::ZERO),
        }
    }

    #[inline(always)]
    fn finish<L: Lanes<Scalar = f32>>(&self, r: V3<L>, r2: L, (f, g): (L, L)) -> V3<L> {
        match FORM {
            TWIST => {
                let a = rotation(V3::splat(self.omega), r);
                V3::new(f * a.x, f * a.y, f * a.z)
            }
            SCALE => {
                let k = f * L::splat(self.tau);
                V3::new(k * r.x, k * r.y, k * r.z)
            }
            AXIAL => axial(self.axis, f, g, r, r2),
            _ => deviatoric(&self.s, f, g, r),
        }
    }
}

// The helpers of `Field::displacement` are functions, not closures, so that they are
// `#[inline(always)]` too: a closure left out of line would be compiled for the baseline
// tier, whose `mul_add` is a library call (measured: the pinch pass 6× slower).

/// ω × r, with fused multiply-adds (the negations are loop-invariant).
#[inline(always)]
fn rotation<L: Lanes>(o: V3<L>, r: V3<L>) -> V3<L> {
    V3::new(
        (-o.z).mul_add(r.y, o.y * r.z),
        (-o.x).mul_add(r.z, o.z * r.x),
        (-o.y).mul_add(r.x, o.x * r.y),
    )
}

/// φ_S·S r + φ_SS·(rᵀS r)·r. The product φ_SS·r comes first, so that no intermediate
/// overflows where |r|² would (φ_SS is then exactly 0).
#[inline(always)]
fn deviatoric<L: Lanes<Scalar = f32>>(s: &Sym<f32>, phi_s: L, phi_ss: L, r: V3<L>) -> V3<L> {
    // broadcast where used, as `brush::horner`'s coefficients (an array of copies made first
    // can keep the scalar builds' loops from vectorising)
    let s = |i: usize| L::splat(s[i]);
    let w = V3::new(
        s(0).mul_add(r.x, s(3).mul_add(r.y, s(4) * r.z)),
        s(3).mul_add(r.x, s(1).mul_add(r.y, s(5) * r.z)),
        s(4).mul_add(r.x, s(5).mul_add(r.y, s(2) * r.z)),
    );
    let h = V3::new(phi_ss * r.x, phi_ss * r.y, phi_ss * r.z);
    let k = h.x.mul_add(w.x, h.y.mul_add(w.y, h.z * w.z));
    V3::new(
        k.mul_add(r.x, phi_s * w.x),
        k.mul_add(r.y, phi_s * w.y),
        k.mul_add(r.z, phi_s * w.z),
    )
}

/// φ_S·S r + φ_SS·(rᵀS r)·r for S = σ(3/2·ââᵀ − ½I), from b = √3·â, F = σφ_S/2 and
/// G = σφ_SS/2: with e = b·r, S r = σ(e·b − r)/2 and rᵀS r = σ(e² − |r|²)/2, so
/// u = (F e)·b + (G e² − (F + G|r|²))·r. Fourteen operations where `deviatoric` takes twenty;
/// G multiplies e before e does, and |r|² is held below infinity, so that nothing overflows
/// where |r|² would (G is then exactly 0).
#[inline(always)]
fn axial<L: Lanes<Scalar = f32>>(b: Vec3, f: L, g: L, r: V3<L>, r2: L) -> V3<L> {
    let b: V3<L> = V3::splat(b);
    let e = b.x.mul_add(r.x, b.y.mul_add(r.y, b.z * r.z));
    let h = g.mul_add(r2.at_most(L::splat(f32::MAX)), f);
    let c = (g * e).mul_add(e, -h);
    let fe = f * e;
    V3::new(
        fe.mul_add(b.x, c * r.x),
        fe.mul_add(b.y, c * r.y),
        fe.mul_add(b.z, c * r.z),
    )
}

/// The pass of an [`AffineField`]: `out = p + u(p − c)`. It holds the field by value, as
/// `eval::GrabPass` does and for the same reason (a field behind a second reference is
/// reloaded inside the loop, which then does not vectorise).
pub(crate) struct FieldPass<E> {
    pub field: E,
    pub center: Vec3,
}

impl<E: AffineField> PointMap for FieldPass<E> {
    const PAIRED: bool = true;
    const STAGED: bool = E::STAGED;

    /// Every staged field. Measured on Zen 3 (1M points, 2 threads, 4 alternated runs of 150
    /// passes, min/median), against the paired one-loop passes: twist 0.641/0.679 →
    /// 0.612/0.641 ms, scale 0.636/0.659 → 0.567/0.590, pinch 0.999/1.020 → 0.864/0.919
    /// pipelined; staged in loops over a group, twist and scale gained as much, pinch 2%.
    const PIPELINED: bool = E::STAGED;

    #[inline(always)]
    fn point(&self, p: Vec3) -> Vec3 {
        if E::STAGED {
            staged(self, V3::from(p)).into()
        } else {
            p + self.field.displacement(p - self.center)
        }
    }

    #[inline(always)]
    fn key<L: Lanes<Scalar = f32>>(&self, p: V3<L>) -> L {
        (p - V3::splat(self.center)).length2()
    }

    #[inline(always)]
    fn factors<L: Lanes<Scalar = f32>>(&self, r2: L) -> (L, L) {
        self.field.factors(r2)
    }

    #[inline(always)]
    fn finish<L: Lanes<Scalar = f32>>(&self, p: V3<L>, r2: L, f: (L, L)) -> V3<L> {
        p + self.field.finish(p - V3::splat(self.center), r2, f)
    }
}

impl<E: AffineField> Pass for FieldPass<E> {
    #[inline(always)]
    fn apply<L: Layout>(&self, rest: &[Vec3], a: Args<'_>) {
        let (e, c) = (&self.field, self.center);
        match a {
            // Through transposes into registers, as `eval`'s grab passes (see `layout`).
            Args::All(out) if L::BLOCKS => L::map(self, rest, out),
            Args::All(out) => {
                for (o, &p) in out.iter_mut().zip(rest) {
                    *o = p + e.displacement(p - c);
                }
            }
            // Gathered, evaluated as one vector loop and scattered (see `Layout::map_indexed`).
            Args::Indexed(indices, out, offset) => L::map_indexed(self, rest, indices, out, offset),
        }
    }
}

/// Runs `$body` with `$e` bound to the compile-time-specialised [`AffineField`] of the
/// [`AffineBrush`] `$brush` (its form and its blend's kernel orders).
macro_rules! with_affine_field {
    ($brush:expr, $e:ident => $body:expr) => {{
        use $crate::affine::{AXIAL, Field, Form, GENERAL, PINCH, SCALE, TWIST};
        let brush: &$crate::affine::AffineBrush = $brush;
        let (plan, parts) = (&brush.shape().plan32, &brush.parts32);
        macro_rules! orders {
            ($form:ident) => {
                match plan.orders() {
                    1 => {
                        let $e = Field::<$form, 1>::new(plan, parts);
                        $body
                    }
                    2 => {
                        let $e = Field::<$form, 2>::new(plan, parts);
                        $body
                    }
                    4 => {
                        let $e = Field::<$form, 4>::new(plan, parts);
                        $body
                    }
                    3 => {
                        let $e = Field::<$form, 3>::new(plan, parts);
                        $body
                    }
                    _ => {
                        let $e = Field::<$form, 6>::new(plan, parts);
                        $body
                    }
                }
            };
        }
        match brush.form {
            Form::Twist => orders!(TWIST),
            Form::Scale => orders!(SCALE),
            Form::Pinch => orders!(PINCH),
            Form::Axial => orders!(AXIAL),
            Form::General => orders!(GENERAL),
        }
    }};
}
// For the other modules that run an affine field in their own loops (the tier test, the flow).
#[allow(unused_imports)]
pub(crate) use with_affine_field;

impl<F> AffinePlan<F> {
    /// Bit m: order m is blended (1, 2, 4, 3 or 6).
    pub(crate) fn orders(&self) -> u8 {
        self.orders
    }
}

/// Everything about an affine brush except where it is and what it does: ε, the material and
/// the locality, with the radial factors precomputed.
#[derive(Debug, Clone)]
pub struct AffineShape {
    eps: f64,
    material: Material,
    locality: f64,
    pub(crate) plan32: AffinePlan<f32>,
    plan64: AffinePlan<f64>,
    /// max over x of [`AffineShape::along_ray`] for twist/scale and pinch, and of
    /// [`AffineShape::worst_direction`] for pinch.
    peaks: [f64; 3],
}

impl AffineShape {
    /// Validates ε > 0 and the falloff: only `Falloff::Sharp { sharpness: 0.0, locality }`
    /// with ℓ ∈ [0, 2]. Cusped blends (sharpness > 0) are refused, since their gradients are
    /// discontinuous at the centre, and so are the multi-scale presets.
    pub fn new(eps: f64, material: Material, falloff: Falloff) -> Result<Self, ParamError> {
        if !(eps.is_finite() && eps > 0.0) {
            return Err(ParamError::Scale(eps));
        }
        let locality = match falloff {
            Falloff::Sharp {
                sharpness,
                locality,
            } => {
                if sharpness != 0.0 {
                    return Err(ParamError::AffineSharpness(sharpness));
                }
                if !(locality.is_finite() && (0.0..=2.0).contains(&locality)) {
                    return Err(ParamError::Locality(locality));
                }
                locality
            }
            Falloff::BiScale | Falloff::TriScale => return Err(ParamError::AffineMultiScale),
        };
        let plan64 = AffinePlan::new(eps, &material, locality);
        let mut shape = Self {
            eps,
            material,
            locality,
            plan32: plan64.to_f32(),
            plan64,
            peaks: [1.0; 3],
        };
        shape.peaks = [
            shape.peak(|x| shape.along_ray(AffineKind::Twist, x)),
            shape.peak(|x| shape.along_ray(AffineKind::Pinch, x)),
            shape.peak(|x| shape.worst_direction(AffineKind::Pinch, x)),
        ];
        Ok(shape)
    }

    /// The brush scale ε (world units).
    pub fn eps(&self) -> f64 {
        self.eps
    }

    /// The material.
    pub fn material(&self) -> Material {
        self.material
    }

    /// The locality ℓ ∈ [0, 2] (Kelvinlet → Laplacian → bi-Laplacian).
    pub fn locality(&self) -> f64 {
        self.locality
    }

    /// Radial profile of `kind`: |u| at distance |x| (world units) along a ray, divided by its
    /// maximum over all distances, so in [0, 1] and 0 at the centre. Twist and scale have the
    /// same profile (their factor φ_T is the same, and ν-independent; the twist's ray is
    /// perpendicular to the axis, and any other ray only scales it). The pinch's ray is
    /// *along its axis*, where |u| = |s|·|x|·|φ_S + φ_SS·x²|; it depends on ν.
    pub fn profile(&self, kind: AffineKind, x: f64) -> f64 {
        let peak = self.peaks[if kind == AffineKind::Pinch { 1 } else { 0 }];
        (self.along_ray(kind, x.abs()) / peak).min(1.0)
    }

    /// Distance from the centre beyond which |u| ≤ `tolerance`·max|u| for `kind`, over all
    /// directions (world units, for hover rings and culling).
    ///
    /// Found, as the grab brush's, on a fine logarithmic grid out to 10⁴ε, extended past it by
    /// the field's far-field decay. For the pinch, the bound at each distance is the maximum of
    /// |u| over directions (in closed form: |u|² is a quadratic in cos² of the angle to the
    /// axis).
    pub fn influence_radius(&self, kind: AffineKind, tolerance: f64) -> Result<f64, ParamError> {
        if !(tolerance > 0.0 && tolerance < 1.0) {
            return Err(ParamError::Tolerance(tolerance));
        }
        let peak = self.peaks[if kind == AffineKind::Pinch { 2 } else { 0 }];
        let bound = |x: f64| self.worst_direction(kind, x) / peak;
        let (n, at) = self.grid();
        let last = at(n);
        let tail = bound(last);
        if tail > tolerance {
            // |u| ~ C x^-k beyond the grid: solve C x^-k = tolerance.
            return Ok(last * (tail / tolerance).powf(1.0 / self.far_field_decay(kind)) * 1.01);
        }
        let outermost = (0..n).rev().find(|&i| bound(at(i)) > tolerance);
        Ok(outermost.map_or(at(0), |i| at(i + 1)) * 1.01)
    }

    /// Far-field decay exponent k of |u| = O(r⁻ᵏ) for `kind`, from the lowest power of q that
    /// the blend's factors have (q ~ ε/r): twist and scale 2, 8 or 10 (Kelvinlet, Laplacian,
    /// bi-Laplacian present), pinch 2, 4 or 10.
    fn far_field_decay(&self, kind: AffineKind) -> f64 {
        let (t, s, ss) = masks(self.plan64.orders);
        let power = |mask: u8| 2 * mask.trailing_zeros() as i32 + 1;
        let k = match kind {
            AffineKind::Twist | AffineKind::Scale => power(t) - 1,
            AffineKind::Pinch => (power(s) - 1).min(power(ss) - 3),
        };
        k as f64
    }

    /// The logarithmic grid: n + 1 distances from 10⁻³ε to 10⁴ε, 400 a decade.
    fn grid(&self) -> (usize, impl Fn(usize) -> f64 + '_) {
        const PER_DECADE: usize = 400;
        const MIN_DECADE: i32 = -3;
        const MAX_DECADE: i32 = 4;
        let n = PER_DECADE * (MAX_DECADE - MIN_DECADE) as usize;
        (n, move |i: usize| {
            self.eps * 10f64.powf(MIN_DECADE as f64 + i as f64 / PER_DECADE as f64)
        })
    }

    /// The maximum of `f` over x > 0: the grid's best sample, refined by golden-section search
    /// between its neighbours.
    fn peak(&self, f: impl Fn(f64) -> f64) -> f64 {
        let (n, at) = self.grid();
        let best = (0..=n)
            .max_by(|&i, &j| f(at(i)).total_cmp(&f(at(j))))
            .unwrap_or(0);
        let (mut lo, mut hi) = (at(best.saturating_sub(1)), at((best + 1).min(n)));
        let g = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..80 {
            let (a, b) = (hi - g * (hi - lo), lo + g * (hi - lo));
            if f(a) < f(b) {
                lo = a;
            } else {
                hi = b;
            }
        }
        f(0.5 * (lo + hi)).max(f(at(best)))
    }

    /// |u| per unit strength at distance x ≥ 0 along the profile's ray (see
    /// [`AffineShape::profile`]).
    fn along_ray(&self, kind: AffineKind, x: f64) -> f64 {
        let (t, s, ss) = self.plan64.factors(x * x);
        match kind {
            AffineKind::Twist | AffineKind::Scale => t.abs() * x,
            AffineKind::Pinch => (s + ss * x * x).abs() * x,
        }
    }

    /// max of |u| per unit strength over the directions at distance x ≥ 0.
    fn worst_direction(&self, kind: AffineKind, x: f64) -> f64 {
        if kind != AffineKind::Pinch {
            return self.along_ray(kind, x);
        }
        // For S = 3/2·ââᵀ − ½I and r = x·n̂ with w = (â·n̂)², u/x = 3/2·φ_S·√w·â + L·n̂ with
        // L = −½(φ_S + ψ) + 3/2·ψ·w and ψ = φ_SS·x², so |u/x|² = 9/4·φ_S²·w + 3φ_S·L·w + L²,
        // a quadratic in w ∈ [0, 1]: its maximum is at an end or at the vertex.
        let (_, a, ss) = self.plan64.factors(x * x);
        let psi = ss * x * x;
        let (l0, l1) = (-0.5 * (a + psi), 1.5 * psi);
        let (c1, c2) = (
            2.25 * a * a + 3.0 * a * l0 + 2.0 * l0 * l1,
            3.0 * a * l1 + l1 * l1,
        );
        let q = |w: f64| l0 * l0 + w * (c1 + w * c2);
        let vertex = if c2 != 0.0 {
            (-c1 / (2.0 * c2)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        q(0.0).max(q(1.0)).max(q(vertex)).max(0.0).sqrt() * x
    }
}

/// An affine brush placed in the scene: about the point `center`, with ∇u(c) = M.
#[derive(Debug, Clone)]
pub struct AffineBrush {
    shape: AffineShape,
    center: Vec3,
    matrix: Mat3,
    pub(crate) form: Form,
    parts64: Parts<f64>,
    pub(crate) parts32: Parts<f32>,
}

impl AffineBrush {
    /// Any finite M: u is normalised so that ∇u(c) = M exactly (in `f64`; `f32` within its
    /// rounding). M is split into its skew, symmetric traceless and isotropic parts, each
    /// normalised by its own constant. Nothing else is checked: an M with det(I + M) ≤ 0
    /// folds the centre's neighbourhood ([`AffineBrush::scale`] refuses s ≤ −1).
    pub fn new(shape: AffineShape, center: Vec3, matrix: Mat3) -> Result<Self, ParamError> {
        if !matrix.is_finite() {
            return Err(ParamError::NonFiniteVector("matrix"));
        }
        Self::from_parts(shape, center, matrix, Parts::from_matrix(matrix))
    }

    fn from_parts(
        shape: AffineShape,
        center: Vec3,
        matrix: Mat3,
        parts64: Parts<f64>,
    ) -> Result<Self, ParamError> {
        if !center.is_finite() {
            return Err(ParamError::NonFiniteVector("centre"));
        }
        let parts32 = parts64.to_f32();
        Ok(Self {
            shape,
            center,
            matrix,
            form: parts64.form(),
            parts64,
            parts32,
        })
    }

    /// A twist by the rotation vector θ·â: ∇u(c) = θ\[â\]×, a rotation by θ radians about â at
    /// the centre (to first order), fading with distance. Zero is a valid no-op brush.
    pub fn twist(shape: AffineShape, center: Vec3, rotation: Vec3) -> Result<Self, ParamError> {
        if !rotation.is_finite() {
            return Err(ParamError::NonFiniteVector("rotation"));
        }
        let w = rotation;
        let matrix = Mat3::from_cols(
            Vec3::new(0.0, w.z, -w.y),
            Vec3::new(-w.z, 0.0, w.x),
            Vec3::new(w.y, -w.x, 0.0),
        );
        Self::new(shape, center, matrix)
    }

    /// A scale by s: ∇u(c) = s·I (s > 0 inflates, s < 0 deflates). s ≤ −1 would collapse or
    /// invert the centre and is refused. The field does not depend on ν (nor μ).
    pub fn scale(shape: AffineShape, center: Vec3, s: f32) -> Result<Self, ParamError> {
        if !(s.is_finite() && s > -1.0) {
            return Err(ParamError::ScaleFactor(s as f64));
        }
        Self::new(shape, center, Mat3::from_diagonal(Vec3::splat(s)))
    }

    /// A pinch along â by s, given as the vector s·â: ∇u(c) = s(3/2·ââᵀ − ½I), traceless
    /// (volume-preserving at the centre): s > 0 stretches along â and squeezes across it.
    /// Zero is a valid no-op brush.
    pub fn pinch(shape: AffineShape, center: Vec3, axis_strain: Vec3) -> Result<Self, ParamError> {
        if !axis_strain.is_finite() {
            return Err(ParamError::NonFiniteVector("pinch vector"));
        }
        let v = axis_strain.as_dvec3();
        let s = v.length();
        // s(3/2·ââᵀ − ½I) = 3/(2s)·v vᵀ − s/2·I, traceless up to rounding; the trace's rounding
        // is removed so that the brush is exactly a pinch.
        let mut m = if s > 0.0 {
            [
                1.5 * v.x * v.x / s - 0.5 * s,
                1.5 * v.y * v.y / s - 0.5 * s,
                1.5 * v.z * v.z / s - 0.5 * s,
                1.5 * v.x * v.y / s,
                1.5 * v.x * v.z / s,
                1.5 * v.y * v.z / s,
            ]
        } else {
            [0.0; 6]
        };
        let trace = (m[0] + m[1] + m[2]) / 3.0;
        for d in &mut m[..3] {
            *d -= trace;
        }
        let axial = (s > 0.0).then(|| {
            let b = v * (3f64.sqrt() / s);
            [b.x, b.y, b.z, 0.5 * s]
        });
        let parts = Parts {
            omega: [0.0; 3],
            tau: 0.0,
            s: m,
            axial,
        };
        let f = |c: f64| c as f32;
        let matrix = Mat3::from_cols(
            Vec3::new(f(m[0]), f(m[3]), f(m[4])),
            Vec3::new(f(m[3]), f(m[1]), f(m[5])),
            Vec3::new(f(m[4]), f(m[5]), f(m[2])),
        );
        Self::from_parts(shape, center, matrix, parts)
    }

    /// The shape.
    pub fn shape(&self) -> &AffineShape {
        &self.shape
    }

    /// The centre c.
    pub fn center(&self) -> Vec3 {
        self.center
    }

    /// M = ∇u(c).
    pub fn matrix(&self) -> Mat3 {
        self.matrix
    }

    /// Same shape and centre, another matrix (a drag update).
    pub fn with_matrix(&self, m: Mat3) -> Result<Self, ParamError> {
        Self::new(self.shape.clone(), self.center, m)
    }

    /// Displacement u(p) in `f32`, exactly as the passes compute it: they store
    /// `p + displacement_at(p)`.
    pub fn displacement_at(&self, p: Vec3) -> Vec3 {
        with_affine_field!(self, e => e.displacement(p - self.center))
    }

    /// Displacement u(p) in `f64` throughout (for checking the `f32` path).
    pub fn displacement_at_f64(&self, p: DVec3) -> DVec3 {
        let r = p - self.center.as_dvec3();
        self.shape.plan64.displacement(&self.parts64, r)
    }

    /// `out[i] = rest[i] + u(rest[i])` for every point, on this thread.
    pub fn deform(&self, rest: &[Vec3], out: &mut [Vec3]) -> Result<(), ParamError> {
        let center = self.center;
        with_affine_field!(self, e => eval::dense(&FieldPass { field: e, center }, rest, out))
    }

    /// [`AffineBrush::deform`] on all rayon threads; identical results.
    pub fn deform_par(&self, rest: &[Vec3], out: &mut [Vec3]) -> Result<(), ParamError> {
        let center = self.center;
        with_affine_field!(self, e => eval::dense_par(&FieldPass { field: e, center }, rest, out))
    }

    /// `out[i] = rest[i] + u(rest[i])` for the listed points only (strictly increasing
    /// indices); the rest of `out` is left as it was.
    pub fn deform_sparse(
        &self,
        rest: &[Vec3],
        indices: &[u32],
        out: &mut [Vec3],
    ) -> Result<(), ParamError> {
        let center = self.center;
        with_affine_field!(self, e => eval::sparse(&FieldPass { field: e, center }, rest, indices, out))
    }

    /// [`AffineBrush::deform_sparse`] on all rayon threads; identical results.
    pub fn deform_sparse_par(
        &self,
        rest: &[Vec3],
        indices: &[u32],
        out: &mut [Vec3],
    ) -> Result<(), ParamError> {
        let center = self.center;
        with_affine_field!(self, e => eval::sparse_par(&FieldPass { field: e, center }, rest, indices, out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shapes() -> Vec<AffineShape> {
        let mut out = Vec::new();
        for nu in [0.0, 0.3, 0.5] {
            for locality in [0.0, 0.25, 1.0, 1.5, 1.75, 2.0] {
                let falloff = Falloff::Sharp {
                    sharpness: 0.0,
                    locality,
                };
                let m = Material::with_poisson_ratio(nu).unwrap();
                out.push(AffineShape::new(0.7, m, falloff).unwrap());
            }
        }
        out
    }

    /// φ_T(q = 1) = φ_S(q = 1) = 1 (the normalisation) and every coefficient lies inside the
    /// masks the passes evaluate.
    #[test]
    fn factors_are_normalised_and_masked() {
        for shape in shapes() {
            let p = &shape.plan64;
            assert!((p.t.iter().sum::<f64>() - 1.0).abs() < 1e-15, "{p:?}");
            assert!((p.s.iter().sum::<f64>() - 1.0).abs() < 1e-15, "{p:?}");
            let (t, s, ss) = masks(p.orders);
            for j in 0..SLOTS {
                assert!(p.t[j] == 0.0 || t >> j & 1 != 0);
                assert!(p.s[j] == 0.0 || s >> j & 1 != 0);
                assert!(p.ss[j] == 0.0 || ss >> j & 1 != 0);
            }
            assert!([1, 2, 4, 3, 6].contains(&p.orders));
        }
    }

    /// `b` with the same parts, but S not known to be axial (a matrix given to
    /// [`AffineBrush::new`] has the trace of its `f32` rounding, so it would be general).
    fn not_known_axial(b: &AffineBrush) -> AffineBrush {
        let mut b = b.clone();
        b.parts64.axial = None;
        b.parts32 = b.parts64.to_f32();
        b.form = b.parts64.form();
        b
    }

    #[test]
    fn forms_follow_the_parts_of_m() {
        let shape = shapes().remove(3);
        let c = Vec3::ZERO;
        let v = Vec3::new(0.1, -0.4, 0.3);
        let form = |b: Result<AffineBrush, ParamError>| b.unwrap().form;
        assert_eq!(form(AffineBrush::twist(shape.clone(), c, v)), Form::Twist);
        assert_eq!(form(AffineBrush::scale(shape.clone(), c, 0.2)), Form::Scale);
        let pinch = AffineBrush::pinch(shape.clone(), c, v).unwrap();
        assert_eq!(pinch.form, Form::Axial);
        assert_eq!(not_known_axial(&pinch).form, Form::Pinch);
        assert_eq!(
            form(AffineBrush::pinch(shape.clone(), c, Vec3::ZERO)),
            Form::Scale
        );
        assert_eq!(
            form(AffineBrush::twist(shape.clone(), c, Vec3::ZERO)),
            Form::Scale
        );
        let m = Mat3::from_cols_array(&[0.3, -0.1, 0.2, 0.4, -0.2, 0.1, 0.05, 0.3, 0.15]);
        assert_eq!(form(AffineBrush::new(shape.clone(), c, m)), Form::General);
        let sym = m + m.transpose();
        assert_eq!(form(AffineBrush::new(shape.clone(), c, sym)), Form::General);
        let twist_and_scale =
            Mat3::from_cols_array(&[0.1, 0.3, 0.0, -0.3, 0.1, 0.0, 0.0, 0.0, 0.1]);
        assert_eq!(
            form(AffineBrush::new(shape, c, twist_and_scale)),
            Form::General
        );
    }

    /// The axial pinch (through â·r) and the general symmetric one (through S r) are two
    /// evaluations of one field: they agree to `f32` rounding everywhere, against the `f64`
    /// field too, at every blend, from the centre to 1000ε; and the axial one stays finite at
    /// points up to 10³⁰ away.
    #[test]
    fn axial_pinch_is_the_general_pinch() {
        let c = Vec3::new(0.2, -0.1, 0.3);
        for shape in shapes() {
            for v in [
                Vec3::new(0.1, 0.2, 0.05),
                Vec3::new(-0.7, 0.0, 0.0),
                Vec3::Z * 3.0,
            ] {
                let axial = AffineBrush::pinch(shape.clone(), c, v).unwrap();
                let general = not_known_axial(&axial);
                assert_eq!((axial.form, general.form), (Form::Axial, Form::Pinch));
                // the largest |u| along a few rays, for the tolerance's scale
                let mut scale = 0.0f32;
                let mut points = Vec::new();
                for k in 0..400 {
                    let t = k as f32 * 0.37;
                    let dir = Vec3::new(t.sin() * (1.3 * t).cos(), t.cos(), (0.7 * t).sin());
                    let dist = shape.eps() as f32 * 10f32.powf(-2.0 + 5.0 * (k as f32 / 400.0));
                    points.push(c + dir.normalize() * dist);
                }
                for &p in &points {
                    scale = scale.max(general.displacement_at(p).length());
                }
                for &p in &points {
                    let (a, g) = (axial.displacement_at(p), general.displacement_at(p));
                    let exact = axial.displacement_at_f64(p.as_dvec3()).as_vec3();
                    assert!((a - g).length() <= 2e-6 * scale, "{p}: {a} vs {g}");
                    assert!((a - exact).length() <= 2e-6 * scale, "{p}: {a} vs {exact}");
                }
                for far in [1e19f32, 3e19, 1e30] {
                    let p = c + Vec3::new(0.6, -0.8, 0.0) * far;
                    let a = axial.displacement_at(p);
                    assert!(a.is_finite() && a.length() <= 2e-6 * scale, "{p}: {a}");
                }
            }
        }
    }
}
