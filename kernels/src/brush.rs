//! The grab brush: a normalised blend of the sharp Kelvinlets, or a multi-scale preset.
//!
//! See the crate docs for the definition. A [`BrushShape`] holds everything that depends on
//! ε, ν, μ, sharpness and locality, precomputed once; a [`GrabBrush`] adds the centre and the
//! tip displacement and runs the passes in [`crate::eval`].

use crate::kernels::three_d::SmoothVars;
use crate::kernels::{Dimension, Kernel, Parts};
use crate::lanes::Lanes;
use crate::material::{Material, ParamError};
use crate::real::Real;
use glam::{DVec3, Vec3};

/// Scale ratio between consecutive Kelvinlets of the multi-scale presets.
pub const MULTISCALE_RATIO: f64 = 1.5;

/// How the brush falls off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Falloff {
    /// The Sharp Kelvinlet blend: sharpness s ∈ [0, 1] (smooth → cusped), locality ℓ ∈ [0, 2]
    /// (Kelvinlet → Laplacian → bi-Laplacian).
    Sharp {
        /// s ∈ [0, 1].
        sharpness: f64,
        /// ℓ ∈ [0, 2].
        locality: f64,
    },
    /// de Goes & James 2017: K_ε − K_{1.5ε}, O(1/r³) far field.
    BiScale,
    /// de Goes & James 2017: three scales ε, 1.5ε, 2.25ε weighted to cancel the 1/r and 1/r³
    /// far-field terms, O(1/r⁵) (the "prior tri-scale brush" of the paper's Fig. 1).
    TriScale,
}

impl Default for Falloff {
    fn default() -> Self {
        Falloff::Sharp {
            sharpness: 0.0,
            locality: 1.0,
        }
    }
}

/// A kernel's weight in the brush, premultiplied by the material constants and the
/// normalisation 1/A(0): Â = Σ (ka·Aₐ + kb·A_b).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Weight<F> {
    pub ka: F,
    pub kb: F,
}

/// Precomputed coefficients of the per-point evaluation in one precision.
#[derive(Debug, Clone)]
pub(crate) enum Plan<F> {
    Sharp {
        /// The blend's kernels as one pair of polynomials with pre-combined coefficients.
        poly: Box<Poly<F>>,
        smooth_mask: u8,
        cusp_mask: u8,
        inv_eps2: F,
    },
    Multi {
        /// 1/εᵢ².
        inv_eps2: [F; 3],
        /// Weights of q and q³ in A (ka − kb and ka/2, 1/εᵢ folded in) and of q³ in B
        /// (kb, 1/εᵢ³ folded in).
        a1: [F; 3],
        a3: [F; 3],
        k_b: [F; 3],
        count: usize,
    },
}

/// The weighted sum of a sharp blend's kernels, in the variables of
/// [`crate::kernels::three_d`] (q = 1/R₁, s = 1/(R + R₁)) plus t = s/R and u = t/s²:
///
/// - α = q·Σⱼ q²ʲ·Σᵢ `a[j][i]`·s²ⁱ + `a_s`·s,
/// - β = q·Σⱼ q²ʲ·(`b[j]` + t·Σᵢ `bt[j][i]`·s²ⁱ) + q⁵·u·Σᵢ `bu[i]`·s²ⁱ (1/ε² folded in),
///
/// so a blend of four kernels costs one evaluation of each polynomial (Horner's rule, with
/// fused multiply-adds), with the material constants, the normalisations and the blend weights
/// pre-multiplied.
#[derive(Debug, Clone, Default)]
pub(crate) struct Poly<F> {
    a: [[F; 6]; 6],
    a_s: F,
    b: [F; 6],
    bt: [[F; 6]; 6],
    bu: [F; 6],
}

/// Which coefficients of a [`Poly`] a term feeds.
#[derive(Clone, Copy)]
enum Slot {
    /// `a[j][i]`.
    A,
    /// `a_s` (the odd term of the cusp).
    As,
    /// `b[j]`.
    B,
    /// `bt[j][i]`.
    Bt,
    /// `bu[i]`.
    Bu,
}

/// One term of a kernel: `coef`·(kb if `b` else ka) at q-power 2j + 1 and s-power 2i.
#[derive(Clone, Copy)]
struct Term {
    slot: Slot,
    j: usize,
    i: usize,
    coef: f64,
    b: bool,
}

const fn term(slot: Slot, j: usize, i: usize, coef: f64, b: bool) -> Term {
    Term {
        slot,
        j,
        i,
        coef,
        b,
    }
}

/// `a` followed by `b` (`N` = `A` + `B`), so that [`TERMS`] and [`COMPACT_TERMS`] can share
/// the cusped bi-Laplacian's β.
const fn joined<const A: usize, const B: usize, const N: usize>(
    a: [Term; A],
    b: [Term; B],
) -> [Term; N] {
    assert!(A + B == N);
    let mut out = [term(Slot::A, 0, 0, 0.0, false); N];
    let mut i = 0;
    while i < N {
        out[i] = if i < A { a[i] } else { b[i - A] };
        i += 1;
    }
    out
}

/// The cusped bi-Laplacian's β/R = 9q⁹(126 + 84s² + 36s⁴ + 9s⁶ + s⁸)·t, the same in the
/// stable and the compact forms.
const CUSP_BILAPLACIAN_BETA: [Term; 5] = [
    term(Slot::Bt, 4, 0, 1134.0, true),
    term(Slot::Bt, 4, 1, 756.0, true),
    term(Slot::Bt, 4, 2, 324.0, true),
    term(Slot::Bt, 4, 3, 81.0, true),
    term(Slot::Bt, 4, 4, 9.0, true),
];

/// The six kernels of [`crate::kernels::three_d`] written as [`Term`]s (smooth orders 0–2, then
/// cusped orders 0–2); A = ka·Aₐ + kb·A_b, B = kb·B_b (β/R for the cusped ones).
const TERMS: [&[Term]; 6] = {
    use Slot::{A, As, B, Bt, Bu};
    const KA: bool = false;
    const KB: bool = true;
    [
        // Kelvinlet: Aₐ = q + q³/2, A_b = −q, B_b = q³.
        &[
            term(A, 0, 0, 1.0, KA),
            term(A, 1, 0, 0.5, KA),
            term(A, 0, 0, -1.0, KB),
            term(B, 1, 0, 1.0, KB),
        ],
        // Laplacian: Aₐ = 15/2 q⁷, A_b = −2q³ − 3q⁵, B_b = 6q⁵ + 15q⁷.
        &[
            term(A, 3, 0, 7.5, KA),
            term(A, 1, 0, -2.0, KB),
            term(A, 2, 0, -3.0, KB),
            term(B, 2, 0, 6.0, KB),
            term(B, 3, 0, 15.0, KB),
        ],
        // Bi-Laplacian: Aₐ = 945/2 q¹¹ − 315 q⁹, A_b = −105 q⁹, B_b = 945 q¹¹.
        &[
            term(A, 5, 0, 472.5, KA),
            term(A, 4, 0, -315.0, KA),
            term(A, 4, 0, -105.0, KB),
            term(B, 5, 0, 945.0, KB),
        ],
        // Cusp: Aₐ = q(1 + 2s²), A_b = −2s, β/R = 2q·t.
        &[
            term(A, 0, 0, 1.0, KA),
            term(A, 0, 1, 2.0, KA),
            term(As, 0, 0, -2.0, KB),
            term(Bt, 0, 0, 2.0, KB),
        ],
        // Cusped Laplacian: Aₐ = q⁵(15s² + 12s⁴ + 3s⁶), A_b = −2q³(1 + 6s² + 3s⁴),
        // β/R = 3q⁵(1 + 9s² + 5s⁴ + s⁶)·u.
        &[
            term(A, 2, 1, 15.0, KA),
            term(A, 2, 2, 12.0, KA),
            term(A, 2, 3, 3.0, KA),
            term(A, 1, 0, -2.0, KB),
            term(A, 1, 1, -12.0, KB),
            term(A, 1, 2, -6.0, KB),
            term(Bu, 2, 0, 3.0, KB),
            term(Bu, 2, 1, 27.0, KB),
            term(Bu, 2, 2, 15.0, KB),
            term(Bu, 2, 3, 3.0, KB),
        ],
        // Cusped bi-Laplacian: Aₐ = 9q⁹(−21 + 42s² + 48s⁴ + 27s⁶ + 8s⁸ + s¹⁰),
        // A_b = −18q⁷(14s² + 14s⁴ + 6s⁶ + s⁸), β/R = 9q⁹(126 + 84s² + 36s⁴ + 9s⁶ + s⁸)·t.
        &joined::<10, 5, 15>(
            [
                term(A, 4, 0, -189.0, KA),
                term(A, 4, 1, 378.0, KA),
                term(A, 4, 2, 432.0, KA),
                term(A, 4, 3, 243.0, KA),
                term(A, 4, 4, 72.0, KA),
                term(A, 4, 5, 9.0, KA),
                term(A, 3, 1, -252.0, KB),
                term(A, 3, 2, -252.0, KB),
                term(A, 3, 3, -108.0, KB),
                term(A, 3, 4, -18.0, KB),
            ],
            CUSP_BILAPLACIAN_BETA,
        ),
    ]
};

/// The cusped Laplacian and bi-Laplacian kernels (`TERMS[4]`, `TERMS[5]`) as the `f32` plans
/// write them, in a compact basis:
///
/// - cusped Laplacian: Aₐ = q(−6q⁴ − 12q² + 48s²), A_b = q(4q² − 24s²),
///   β/R = q(48t − 24q² − 12q⁴) (with t = s/R as in [`Poly`]);
/// - cusped bi-Laplacian: Aₐ = q(−315q⁸ − 180q⁶ − 288q⁴ − 576q² + 2304s²),
///   A_b = q(90q⁶ + 144q⁴ + 288q² − 1152s²), and its stable β.
///
/// Since q(1 + s²) = 2s and t(1 − s²) = 2s², every q²ʲ⁺¹s²ⁱ with j ≥ 1 and i ≥ 2 reduces to
/// lower powers of s, and the stable forms' polynomials in s² collapse: the blended brush's α
/// costs 7 operations instead of 19 and its β 11 instead of 14 (the brush loop is bound by
/// vector FP throughput, so that is a fifth of its time). `kernels/derive/derive.py` checks
/// these forms against the kernels' definitions. Their terms cancel in the far field (q² ≈ 4s²
/// ≈ 2t there), so they keep the *absolute* precision of the stable forms, relative to A(0)
/// (measured: about the same), but not their relative precision deep in the tail, where the
/// displacement is below 1e-7·|d| anyway. The `f64` plans, which draw the profile plot on a
/// log scale and find the influence radius, keep the stable forms.
const COMPACT_TERMS: [&[Term]; 2] = {
    use Slot::{A, B, Bt};
    const KA: bool = false;
    const KB: bool = true;
    [
        &[
            term(A, 2, 0, -6.0, KA),
            term(A, 1, 0, -12.0, KA),
            term(A, 0, 1, 48.0, KA),
            term(A, 1, 0, 4.0, KB),
            term(A, 0, 1, -24.0, KB),
            term(Bt, 0, 0, 48.0, KB),
            term(B, 1, 0, -24.0, KB),
            term(B, 2, 0, -12.0, KB),
        ],
        &joined::<9, 5, 14>(
            [
                term(A, 4, 0, -315.0, KA),
                term(A, 3, 0, -180.0, KA),
                term(A, 2, 0, -288.0, KA),
                term(A, 1, 0, -576.0, KA),
                term(A, 0, 1, 2304.0, KA),
                term(A, 3, 0, 90.0, KB),
                term(A, 2, 0, 144.0, KB),
                term(A, 1, 0, 288.0, KB),
                term(A, 0, 1, -1152.0, KB),
            ],
            CUSP_BILAPLACIAN_BETA,
        ),
    ]
};

/// The terms of kernel `k` (index into [`TERMS`]), the [`COMPACT_TERMS`] if `compact`.
const fn kernel_terms(k: usize, compact: bool) -> &'static [Term] {
    if compact && k >= 4 {
        COMPACT_TERMS[k - 4]
    } else {
        TERMS[k]
    }
}

/// Which coefficients of a [`Poly`] can be non-zero for a blend of the kernels in
/// `smooth` and `cusp` (bit m = Laplacian order m): the evaluation skips the others at compile
/// time. Built from [`kernel_terms`], as the coefficients are, so the two always agree.
#[derive(Clone, Copy)]
struct Masks {
    a: [u8; 6],
    a_s: bool,
    b: u8,
    bt: [u8; 6],
    bu: u8,
}

const fn masks(smooth: u8, cusp: u8, compact: bool) -> Masks {
    let mut m = Masks {
        a: [0; 6],
        a_s: false,
        b: 0,
        bt: [0; 6],
        bu: 0,
    };
    let mut k = 0;
    while k < 6 {
        let on = if k < 3 {
            smooth >> k & 1 != 0
        } else {
            cusp >> (k - 3) & 1 != 0
        };
        let terms = kernel_terms(k, compact);
        let mut n = 0;
        while on && n < terms.len() {
            let t = terms[n];
            match t.slot {
                Slot::A => m.a[t.j] |= 1 << t.i,
                Slot::As => m.a_s = true,
                Slot::B => m.b |= 1 << t.j,
                Slot::Bt => m.bt[t.j] |= 1 << t.i,
                Slot::Bu => m.bu |= 1 << t.i,
            }
            n += 1;
        }
        k += 1;
    }
    m
}

impl Poly<f64> {
    /// Adds kernel `k` (index into [`TERMS`]) with weight (ka, kb), in the [`COMPACT_TERMS`]
    /// forms if `compact`.
    fn add(&mut self, k: usize, compact: bool, w: Weight<f64>, inv_eps2: f64) {
        for t in kernel_terms(k, compact) {
            let c = t.coef * if t.b { w.kb } else { w.ka };
            match t.slot {
                Slot::A => self.a[t.j][t.i] += c,
                Slot::As => self.a_s += c,
                Slot::B => self.b[t.j] += c * inv_eps2,
                Slot::Bt => self.bt[t.j][t.i] += c * inv_eps2,
                Slot::Bu => self.bu[t.i] += c * inv_eps2,
            }
        }
    }

    fn to_f32(&self) -> Poly<f32> {
        let row = |r: &[f64; 6]| r.map(|x| x as f32);
        Poly {
            a: self.a.map(|r| row(&r)),
            a_s: self.a_s as f32,
            b: row(&self.b),
            bt: self.bt.map(|r| row(&r)),
            bu: row(&self.bu),
        }
    }
}

/// Σᵢ `v[i]`·x^(i − low) over the set bits of `mask` (i < 6), where low is the lowest set
/// bit, by Horner's rule: one fused multiply-add per term after the first. `mask` is a
/// compile-time constant in every caller (from the plan's [`Masks`]), so the absent terms cost
/// nothing.
///
/// Estrin's scheme would shorten the dependency chain, but its extra powers (x², x⁴) are
/// operations too, and the brush loop is bound by the throughput of the vector floating-point
/// unit, not by latency: on the Xeon this was tuned on, 16-lane FMAs issue one per cycle, and
/// interleaving two loop iterations (LLVM's `-force-vector-interleave=2`) measured no faster,
/// while Horner's rule took 9% off the blended brush.
///
/// The coefficients come through `v` (`v(i)` for each term present), so that those of a plan
/// are broadcast where they are used: an array of broadcast copies made first kept the
/// compiler from vectorising the scalar builds' loops as well (measured on Zen 3: the staged
/// Laplacian and blended passes 4–5% and the blended RK4 flow 11% slower).
#[inline(always)]
fn horner<F: Lanes>(v: impl Fn(usize) -> F, mask: u8, x: F) -> F {
    // Fixed trip counts, so the loops unroll even where `mask` only becomes a constant after
    // the caller's own loop has unrolled.
    let mut acc = F::ZERO;
    let mut started = false;
    let mut i = 6;
    while i > 0 {
        i -= 1;
        let on = mask >> i & 1 != 0;
        let at_or_above_low = mask & ((2u8 << i) - 1) != 0;
        if started && at_or_above_low {
            acc = if on { acc.mul_add(x, v(i)) } else { acc * x };
        } else if on {
            acc = v(i);
            started = true;
        }
    }
    acc
}

/// Σᵢ `v[i]`·xⁱ over the set bits of `mask`.
#[inline(always)]
fn full_horner<L: Lanes>(v: &[L::Scalar; 6], mask: u8, x: L) -> L {
    times_power(
        horner(|i| L::splat(v[i]), mask, x),
        x,
        mask.trailing_zeros(),
    )
}

/// `h`·xᵏ.
#[inline(always)]
fn times_power<F: Lanes>(h: F, x: F, k: u32) -> F {
    let mut p = h;
    let mut i = 0;
    while i < 6 {
        if i < k {
            p = p * x;
        }
        i += 1;
    }
    p
}

/// q·(q²)ᵏ = q^(2k + 1), with (q²)ᵏ by squaring (k < 6), so that the high powers of the
/// bi-Laplacian wait on two multiplications instead of four.
#[inline(always)]
fn odd_power<F: Lanes>(q: F, q2: F, k: u32) -> F {
    let q4 = q2 * q2;
    let even = match k {
        0 => return q,
        1 => q2,
        2 => q4,
        3 => q4 * q2,
        4 => q4 * q4,
        _ => q4 * q4 * q2,
    };
    q * even
}

/// Everything about a brush except where it is and how far it pulls.
#[derive(Debug, Clone)]
pub struct BrushShape {
    eps: f64,
    material: Material,
    falloff: Falloff,
    pub(crate) plan32: Plan<f32>,
    pub(crate) plan64: Plan<f64>,
    decay: u32,
}

fn a_at_origin(kernel: Kernel, material: &Material) -> f64 {
    let p: Parts<f64> = Parts::at(Dimension::Three, kernel, 0.0);
    material.a() * p.aa + material.b() * p.ab
}

impl BrushShape {
    /// Validates ε > 0 and the falloff's ranges.
    pub fn new(eps: f64, material: Material, falloff: Falloff) -> Result<Self, ParamError> {
        if !(eps.is_finite() && eps > 0.0) {
            return Err(ParamError::Scale(eps));
        }
        let (a, b) = (material.a(), material.b());
        let (plan64, plan32, decay) = match falloff {
            Falloff::Sharp {
                sharpness,
                locality,
            } => {
                let inv_eps2 = 1.0 / (eps * eps);
                let (mut poly, mut compact) = (Poly::default(), Poly::default());
                let (mut smooth_mask, mut cusp_mask) = (0u8, 0u8);
                let mut slowest = 2;
                for (kernel, w) in sharp_blend(sharpness, locality)? {
                    let (order, cusped) = (kernel.order(), kernel.is_cusped());
                    let c = w / a_at_origin(kernel, &material);
                    let weight = Weight {
                        ka: c * a,
                        kb: c * b,
                    };
                    slowest = slowest.min(order);
                    let index = order + if cusped { 3 } else { 0 };
                    poly.add(index, f64::COMPACT_BRUSH, weight, inv_eps2);
                    compact.add(index, f32::COMPACT_BRUSH, weight, inv_eps2);
                    if cusped {
                        cusp_mask |= 1 << order;
                    } else {
                        smooth_mask |= 1 << order;
                    }
                }
                let plan64 = Plan::Sharp {
                    poly: Box::new(poly),
                    smooth_mask,
                    cusp_mask,
                    inv_eps2,
                };
                let plan32 = Plan::Sharp {
                    poly: Box::new(compact.to_f32()),
                    smooth_mask,
                    cusp_mask,
                    inv_eps2: inv_eps2 as f32,
                };
                (plan64, plan32, [1, 3, 9][slowest])
            }
            Falloff::BiScale | Falloff::TriScale => {
                let count = if falloff == Falloff::BiScale { 2 } else { 3 };
                let scales: [f64; 3] =
                    std::array::from_fn(|i| eps * MULTISCALE_RATIO.powi(i as i32));
                let e2 = scales.map(|e| e * e);
                let weights = if count == 2 {
                    [1.0, -1.0, 0.0]
                } else {
                    // Σwᵢ = 0 and Σwᵢεᵢ² = 0 cancel the 1/r and 1/r³ far-field terms.
                    [
                        1.0,
                        -(e2[2] - e2[0]) / (e2[2] - e2[1]),
                        (e2[1] - e2[0]) / (e2[2] - e2[1]),
                    ]
                };
                let a0 = a_at_origin(Kernel::Kelvinlet, &material);
                let norm: f64 = (0..count).map(|i| weights[i] * a0 / scales[i]).sum();
                let mut plan = Plan::Multi {
                    inv_eps2: [0.0; 3],
                    a1: [0.0; 3],
                    a3: [0.0; 3],
                    k_b: [0.0; 3],
                    count,
                };
                if let Plan::Multi {
                    inv_eps2,
                    a1,
                    a3,
                    k_b,
                    ..
                } = &mut plan
                {
                    for i in 0..count {
                        let c = weights[i] / norm;
                        inv_eps2[i] = 1.0 / e2[i];
                        a1[i] = c * (a - b) / scales[i];
                        a3[i] = 0.5 * c * a / scales[i];
                        k_b[i] = c * b / (scales[i] * e2[i]);
                    }
                }
                let plan32 = plan.to_f32();
                (plan, plan32, if count == 2 { 3 } else { 5 })
            }
        };
        Ok(Self {
            eps,
            material,
            falloff,
            plan32,
            plan64,
            decay,
        })
    }

    /// The brush scale ε (world units).
    pub fn eps(&self) -> f64 {
        self.eps
    }

    /// The material.
    pub fn material(&self) -> Material {
        self.material
    }

    /// The falloff.
    pub fn falloff(&self) -> Falloff {
        self.falloff
    }

    /// Far-field decay exponent of the slowest kernel in the blend: |u| = O(r⁻ᵏ).
    pub fn far_field_decay(&self) -> u32 {
        self.decay
    }

    /// The normalised profile u_x(x, 0, 0)/d_x for a pull along x: 1 at the centre.
    pub fn profile(&self, x: f64) -> f64 {
        let (alpha, beta) = self.plan64.factors(x * x);
        alpha + beta * x * x
    }

    /// Distance from the centre beyond which |u| ≤ `tolerance`·|d| (world units).
    ///
    /// Found from a bound |u| ≤ (|Â| + |B̂|r²)|d| sampled on a fine logarithmic grid up to
    /// 10⁴ε and extended past it by the kernel's far-field decay rate.
    pub fn influence_radius(&self, tolerance: f64) -> Result<f64, ParamError> {
        if !(tolerance > 0.0 && tolerance < 1.0) {
            return Err(ParamError::Tolerance(tolerance));
        }
        const SAMPLES_PER_DECADE: usize = 400;
        const MIN_DECADE: i32 = -3;
        const MAX_DECADE: i32 = 4;
        let bound = |radius: f64| {
            let r2 = radius * radius;
            let (alpha, beta) = self.plan64.factors(r2);
            alpha.abs() + beta.abs() * r2
        };
        let n = SAMPLES_PER_DECADE * (MAX_DECADE - MIN_DECADE) as usize;
        let at = |i: usize| {
            self.eps * 10f64.powf(MIN_DECADE as f64 + i as f64 / SAMPLES_PER_DECADE as f64)
        };
        let last = at(n);
        let tail = bound(last);
        if tail > tolerance {
            // |u| ~ C r^-k beyond the grid: solve C r^-k = tolerance.
            return Ok(last * (tail / tolerance).powf(1.0 / self.decay as f64) * 1.01);
        }
        let outermost = (0..n).rev().find(|&i| bound(at(i)) > tolerance);
        // The next sample is the first one under the tolerance; 1% covers the grid spacing.
        Ok(outermost.map_or(at(0), |i| at(i + 1)) * 1.01)
    }
}

impl Plan<f64> {
    fn to_f32(&self) -> Plan<f32> {
        match self {
            Plan::Sharp {
                poly,
                smooth_mask,
                cusp_mask,
                inv_eps2,
            } => Plan::Sharp {
                poly: Box::new(poly.to_f32()),
                smooth_mask: *smooth_mask,
                cusp_mask: *cusp_mask,
                inv_eps2: *inv_eps2 as f32,
            },
            Plan::Multi {
                inv_eps2,
                a1,
                a3,
                k_b,
                count,
            } => Plan::Multi {
                inv_eps2: inv_eps2.map(|x| x as f32),
                a1: a1.map(|x| x as f32),
                a3: a3.map(|x| x as f32),
                k_b: k_b.map(|x| x as f32),
                count: *count,
            },
        }
    }
}

/// The kernels a sharp falloff blends and their weights (before each is normalised by its
/// A(0)): with k = ⌊ℓ⌋ and t = ℓ − k, (1−s)(1−t) and (1−s)t on the smooth kernels of order k
/// and k+1, s(1−t) and st on the cusped ones; zero weights and orders past the bi-Laplacian
/// left out. Refuses a sharpness outside [0, 1] or a locality outside [0, 2]. The same blend
/// serves the 3D brush and any other dimension's (the app's 2D canvas).
pub fn sharp_blend(sharpness: f64, locality: f64) -> Result<Vec<(Kernel, f64)>, ParamError> {
    if !(sharpness.is_finite() && (0.0..=1.0).contains(&sharpness)) {
        return Err(ParamError::Sharpness(sharpness));
    }
    if !(locality.is_finite() && (0.0..=2.0).contains(&locality)) {
        return Err(ParamError::Locality(locality));
    }
    let k = (locality.floor() as usize).min(2);
    let t = locality - k as f64;
    let mut terms = Vec::with_capacity(4);
    for (order, w_order) in [(k, 1.0 - t), (k + 1, t)] {
        for (cusped, w_sharp) in [(false, 1.0 - sharpness), (true, sharpness)] {
            let w = w_order * w_sharp;
            let kernel = if cusped {
                Kernel::cusped(order)
            } else {
                Kernel::smooth(order)
            };
            if let Some(kernel) = kernel.filter(|_| w != 0.0) {
                terms.push((kernel, w));
            }
        }
    }
    Ok(terms)
}

/// R² clamped to [`Real::HUGE_RADIUS`]².
#[inline(always)]
fn clamp_x<L: Lanes>(x: L) -> L {
    let huge = L::Scalar::HUGE_RADIUS;
    x.at_most(L::splat(huge * huge))
}

/// The per-point factors of a brush: u = α·d + β·(r·d)·r.
pub(crate) trait Factors<F: Real>: Sync {
    /// Evaluated inside the gather/scatter loop, where the de-interleaved coordinates stay in
    /// registers; otherwise over blocks of squared distances (see `eval::BLOCK`). Measured:
    /// fused is faster for every evaluator here. (The multi-scale sums were once blocked: read
    /// through a reference to their plan, their loop over scales vectorised poorly inside the
    /// fused loop; they hold their coefficients by value now.)
    const FUSED: bool;

    /// Whether the AVX2 dense pass software-pipelines this evaluator (see
    /// `layout::PointMap::PIPELINED`).
    const PIPELINED: bool = false;

    /// (α, β) at squared distance `r2`, in each lane of `r2` (one point, or several at once:
    /// the same operations in the same order, so the same bits in every lane).
    fn factors<L: Lanes<Scalar = F>>(&self, r2: L) -> (L, L);
}

/// A sharp plan specialised at compile time on which kernels it blends, so a single-kernel
/// brush evaluates exactly one kernel and no cusp variables unless it needs them.
///
/// It holds the plan's coefficients by reference. A copy by value was tried with the
/// pipelined passes (Zen 3, 1M points, 2 threads): the smooth Laplacians' staged passes
/// 18–24% slower, the blended RK4 flow (whose velocity reads the evaluator through a
/// reference) 10–19% slower in alternated bench runs, the pipelined rows no faster.
pub(crate) struct Sharp<'a, F, const SMOOTH: u8, const CUSP: u8> {
    poly: &'a Poly<F>,
    inv_eps2: F,
}

impl<'a, F: Real, const SMOOTH: u8, const CUSP: u8> Sharp<'a, F, SMOOTH, CUSP> {
    const MASKS: Masks = masks(SMOOTH, CUSP, F::COMPACT_BRUSH);

    /// The evaluator of a [`Plan::Sharp`]'s fields.
    #[inline(always)]
    pub(crate) fn new(poly: &'a Poly<F>, inv_eps2: F) -> Self {
        Self { poly, inv_eps2 }
    }
}

impl<F: Real, const SMOOTH: u8, const CUSP: u8> Factors<F> for Sharp<'_, F, SMOOTH, CUSP> {
    const FUSED: bool = true;

    /// Measured on Zen 3 (every blend of `sharp_blend`, 1M points, 2 threads, 4 alternated
    /// runs of 60 passes, minimum and median): pipelined, the plain Kelvinlet took 7% less,
    /// the cusped blends without the cusped bi-Laplacian 7–21% less and the mixed ones
    /// 4–30% less; the smooth Laplacians alone took 5–13% more, and every blend with the
    /// cusped bi-Laplacian 6–16% more. Where the factors are mostly the division and square
    /// roots, the pipeline keeps other groups' work beside them; where they are a long
    /// polynomial (the smooth Laplacians' Newton step, the cusped bi-Laplacian's high
    /// powers), a stage's loop over a group already has enough independent work.
    const PIPELINED: bool = CUSP & 4 == 0 && (CUSP != 0 || SMOOTH == 1);

    #[inline(always)]
    fn factors<L: Lanes<Scalar = F>>(&self, r2: L) -> (L, L) {
        let m = Self::MASKS;
        let c = self.poly;
        let x = clamp_x(r2 * L::splat(self.inv_eps2));
        // t = s/R = 1/(R(R + R₁)) = 1/(R·R₁ + x) from one division gives s = R·t and
        // u = t/s² = 1 + R₁/R, which is 2 + t since R₁² − R² = 1 (no cancellation: t ≥ 0).
        // The floor on R keeps them finite at the centre, where (r·d)·r = 0 anyway. R₁ is a
        // square root of its own, not (1 + x)·q, so that this division does not wait for q; q
        // is then R₁·q² instead of a third square root (its one factor of q carries the
        // uncompensated rounding of 1 + x, at most half an ulp).
        let (q, q2, s, s2, t, u) = if CUSP != 0 {
            let (sum, q2) = SmoothVars::sum_and_q2(x);
            let r1 = sum.sqrt();
            let r = x.sqrt().max(L::c(1e-18));
            let t = L::ONE / r.mul_add(r1, x);
            let s = r * t;
            (r1 * q2, q2, s, s * s, t, t + L::c(2.0))
        } else if SMOOTH == 1 {
            // The plain Kelvinlet has only q and q³, which amplify q²'s relative error at
            // most twice, so it skips the Newton step of `SmoothVars::sum_and_q2` (three
            // operations, on the path from the division to the square root), and takes the
            // square root of 1 + x, in parallel with the division, not of q²: q = R₁·q².
            // Measured: 2.1e-7·|d| worst against the `f64` brush along the test's rays, 1.5e-7
            // with the Newton step.
            let sum = L::ONE + x;
            let q2 = L::ONE / sum;
            (sum.sqrt() * q2, q2, L::ZERO, L::ZERO, L::ZERO, L::ZERO)
        } else {
            let v = SmoothVars::new(x);
            (v.q, v.q2, L::ZERO, L::ZERO, L::ZERO, L::ZERO)
        };
        // Row j holds the coefficient of q²ʲ, a polynomial in s². Every mask is a compile-time
        // constant, so this loop unrolls to just the rows and terms the blend has.
        let (mut rows_a, mut rows_b) = ([L::ZERO; 6], [L::ZERO; 6]);
        let (mut mask_a, mut mask_b) = (0u8, 0u8);
        let mut j = 0;
        while j < 6 {
            if m.a[j] != 0 {
                rows_a[j] = full_horner(&c.a[j], m.a[j], s2);
                mask_a |= 1 << j;
            }
            let has_b = m.b >> j & 1 != 0;
            let has_bt = m.bt[j] != 0;
            let has_bu = j == 2 && m.bu != 0;
            let mut p = if has_b { L::splat(c.b[j]) } else { L::ZERO };
            if has_bt {
                let h = full_horner(&c.bt[j], m.bt[j], s2);
                p = if has_b { t.mul_add(h, p) } else { t * h };
            }
            if has_bu {
                let h = full_horner(&c.bu, m.bu, s2);
                p = if has_b || has_bt {
                    u.mul_add(h, p)
                } else {
                    u * h
                };
            }
            if has_b || has_bt || has_bu {
                rows_b[j] = p;
                mask_b |= 1 << j;
            }
            j += 1;
        }
        // α = q^(2a+1)·H_a(q²) (+ the cusp's odd term), β = q^(2b+1)·H_b(q²), with a and b the
        // lowest rows present.
        let alpha = horner(|i| rows_a[i], mask_a, q2);
        let (low_a, low_b) = (mask_a.trailing_zeros(), mask_b.trailing_zeros());
        let q_alpha = odd_power(q, q2, low_a);
        let alpha = if m.a_s {
            q_alpha.mul_add(alpha, L::splat(c.a_s) * s)
        } else {
            q_alpha * alpha
        };
        // β's lowest power of q is usually α's times q² (all but the cusp's).
        let q_beta = if low_b == low_a + 1 {
            q_alpha * q2
        } else {
            odd_power(q, q2, low_b)
        };
        let beta = horner(|i| rows_b[i], mask_b, q2) * q_beta;
        (alpha, beta)
    }
}

/// The multi-scale presets: a weighted sum of `N` Kelvinlets (N = 2 or 3, fixed at compile time
/// so the per-point loop has no inner loop of unknown length). It holds the plan's
/// coefficients by value, as the passes hold their evaluators (see `eval::GrabPass`), so that
/// it can be evaluated inside the passes' fused loops like the sharp plans.
pub(crate) struct Multi<F, const N: usize> {
    /// The largest r² any scale evaluates: where the smallest scale's x reaches
    /// [`Real::HUGE_RADIUS`]², so one clamp of r² bounds every scale's x.
    r2_limit: F,
    inv_eps2: [F; N],
    a1: [F; N],
    a3: [F; N],
    k_b: [F; N],
}

impl<F: Real, const N: usize> Multi<F, N> {
    /// The evaluator of a [`Plan::Multi`] (the zero field for any other plan).
    #[inline(always)]
    pub(crate) fn new(plan: &Plan<F>) -> Self {
        let mut m = Self {
            r2_limit: F::ZERO,
            inv_eps2: [F::ZERO; N],
            a1: [F::ZERO; N],
            a3: [F::ZERO; N],
            k_b: [F::ZERO; N],
        };
        if let Plan::Multi {
            inv_eps2,
            a1,
            a3,
            k_b,
            ..
        } = plan
        {
            m.inv_eps2.copy_from_slice(&inv_eps2[..N]);
            m.a1.copy_from_slice(&a1[..N]);
            m.a3.copy_from_slice(&a3[..N]);
            m.k_b.copy_from_slice(&k_b[..N]);
            let largest = m.inv_eps2.iter().fold(F::ZERO, |a, &b| a.max(b));
            let huge = F::HUGE_RADIUS;
            m.r2_limit = huge * huge / largest;
        }
        m
    }
}

impl<F: Real, const N: usize> Factors<F> for Multi<F, N> {
    const FUSED: bool = true;

    /// Measured as for `Sharp`: BiScale 18–19% and TriScale 23% less time pipelined.
    const PIPELINED: bool = true;

    #[inline(always)]
    fn factors<L: Lanes<Scalar = F>>(&self, r2: L) -> (L, L) {
        // Each Kelvinlet is ka·q(1 + q²/2) − kb·q in A and k_b·q³ in B (eq. 3), so with the
        // pre-combined weights a₁ = ka − kb and a₃ = ka/2 it is q·a₁ + q³·a₃. With only q and
        // q³, q² needs no Newton step (`SmoothVars::sum_and_q2`), as for the plain Kelvinlet
        // in `Sharp`: q² = 1/(1 + x) and q = R₁·q², the square root in parallel with the
        // division. Measured against the `f64` brush along the test's rays: 1.2e-6·|d| worst
        // for TriScale (8.2e-7 with the Newton step), whose scales cancel each other's far
        // fields and so amplify each one's rounding; 7.4e-7 for BiScale (4.3e-7). Six
        // operations fewer a point; the pass is bound by the number of vector operations.
        let mut alpha = L::ZERO;
        let mut beta = L::ZERO;
        let r2 = r2.at_most(L::splat(self.r2_limit));
        for i in 0..N {
            let x = r2 * L::splat(self.inv_eps2[i]);
            let sum = L::ONE + x;
            let q2 = L::ONE / sum;
            let q = sum.sqrt() * q2;
            let q3 = q * q2;
            let (a1, a3, k_b) = (
                L::splat(self.a1[i]),
                L::splat(self.a3[i]),
                L::splat(self.k_b[i]),
            );
            alpha = a3.mul_add(q3, a1.mul_add(q, alpha));
            beta = k_b.mul_add(q3, beta);
        }
        (alpha, beta)
    }
}

/// Runs `$body` with `$e` bound to the compile-time-specialised evaluator of `$plan`.
macro_rules! with_factors {
    ($plan:expr, $e:ident => $body:expr) => {{
        use $crate::brush::{Multi, Plan, Sharp};
        let plan = $plan;
        match plan {
            Plan::Sharp {
                poly,
                smooth_mask,
                cusp_mask,
                inv_eps2,
            } => match (*smooth_mask, *cusp_mask) {
                (1, 0) => {
                    let $e = Sharp::<_, 1, 0>::new(poly, *inv_eps2);
                    $body
                }
                (2, 0) => {
                    let $e = Sharp::<_, 2, 0>::new(poly, *inv_eps2);
                    $body
                }
                (4, 0) => {
                    let $e = Sharp::<_, 4, 0>::new(poly, *inv_eps2);
                    $body
                }
                (3, 0) => {
                    let $e = Sharp::<_, 3, 0>::new(poly, *inv_eps2);
                    $body
                }
                (6, 0) => {
                    let $e = Sharp::<_, 6, 0>::new(poly, *inv_eps2);
                    $body
                }
                (0, 1) => {
                    let $e = Sharp::<_, 0, 1>::new(poly, *inv_eps2);
                    $body
                }
                (0, 2) => {
                    let $e = Sharp::<_, 0, 2>::new(poly, *inv_eps2);
                    $body
                }
                (0, 4) => {
                    let $e = Sharp::<_, 0, 4>::new(poly, *inv_eps2);
                    $body
                }
                (0, 3) => {
                    let $e = Sharp::<_, 0, 3>::new(poly, *inv_eps2);
                    $body
                }
                (0, 6) => {
                    let $e = Sharp::<_, 0, 6>::new(poly, *inv_eps2);
                    $body
                }
                (1, 1) => {
                    let $e = Sharp::<_, 1, 1>::new(poly, *inv_eps2);
                    $body
                }
                (2, 2) => {
                    let $e = Sharp::<_, 2, 2>::new(poly, *inv_eps2);
                    $body
                }
                (4, 4) => {
                    let $e = Sharp::<_, 4, 4>::new(poly, *inv_eps2);
                    $body
                }
                (3, 3) => {
                    let $e = Sharp::<_, 3, 3>::new(poly, *inv_eps2);
                    $body
                }
                (6, 6) => {
                    let $e = Sharp::<_, 6, 6>::new(poly, *inv_eps2);
                    $body
                }
                _ => {
                    let $e = Sharp::<_, 7, 7>::new(poly, *inv_eps2);
                    $body
                }
            },
            Plan::Multi { count: 2, .. } => {
                let $e = Multi::<_, 2>::new(plan);
                $body
            }
            Plan::Multi { .. } => {
                let $e = Multi::<_, 3>::new(plan);
                $body
            }
        }
    }};
}
pub(crate) use with_factors;

impl<F: Real> Plan<F> {
    /// (α, β) at squared distance `r2`, dispatching on the plan (not for hot loops).
    pub(crate) fn factors(&self, r2: F) -> (F, F) {
        with_factors!(self, e => e.factors(r2))
    }
}

/// A brush placed in the scene: grab the point `center` and move it by `displacement`.
#[derive(Debug, Clone)]
pub struct GrabBrush {
    shape: BrushShape,
    center: Vec3,
    displacement: Vec3,
}

impl GrabBrush {
    /// Validates that `center` and `displacement` are finite.
    pub fn new(shape: BrushShape, center: Vec3, displacement: Vec3) -> Result<Self, ParamError> {
        if !center.is_finite() {
            return Err(ParamError::NonFiniteVector("centre"));
        }
        if !displacement.is_finite() {
            return Err(ParamError::NonFiniteVector("displacement"));
        }
        Ok(Self {
            shape,
            center,
            displacement,
        })
    }

    /// The shape.
    pub fn shape(&self) -> &BrushShape {
        &self.shape
    }

    /// The grabbed point.
    pub fn center(&self) -> Vec3 {
        self.center
    }

    /// The tip displacement d (u(centre) = d).
    pub fn displacement(&self) -> Vec3 {
        self.displacement
    }

    /// Same shape and centre, another displacement (a drag update).
    pub fn with_displacement(&self, displacement: Vec3) -> Result<Self, ParamError> {
        Self::new(self.shape.clone(), self.center, displacement)
    }

    /// Displacement u(p) in `f32`, as the passes compute it.
    pub fn displacement_at(&self, p: Vec3) -> Vec3 {
        let (alpha, beta) = self
            .shape
            .plan32
            .factors((p - self.center).length_squared());
        let r = p - self.center;
        alpha * self.displacement + (beta * r.dot(self.displacement)) * r
    }

    /// Displacement u(p) evaluated in `f64` throughout (for checking the `f32` path).
    pub fn displacement_at_f64(&self, p: DVec3) -> DVec3 {
        let r = p - self.center.as_dvec3();
        let d = self.displacement.as_dvec3();
        let (alpha, beta) = self.shape.plan64.factors(r.length_squared());
        alpha * d + (beta * r.dot(d)) * r
    }

    /// Distance from the centre beyond which |u| ≤ `tolerance`·|d|.
    pub fn influence_radius(&self, tolerance: f64) -> Result<f64, ParamError> {
        self.shape.influence_radius(tolerance)
    }
}
