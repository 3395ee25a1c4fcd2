//! The grab brush: a normalised blend of the sharp Kelvinlets, or a multi-scale preset.
//!
//! See the crate docs for the definition. A [`BrushShape`] holds everything that depends on
//! ε, ν, μ, sharpness and locality, precomputed once; a [`GrabBrush`] adds the centre and the
//! tip displacement and runs the passes in [`crate::eval`].

use crate::kernels::three_d::{
    CuspVars, SmoothVars, bilaplacian, cusp, cusp_bilaplacian, cusp_laplacian, kelvinlet, laplacian,
};
use crate::kernels::{Dimension, Kernel, Parts};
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
        smooth: [Weight<F>; 3],
        cusp: [Weight<F>; 3],
        smooth_mask: u8,
        cusp_mask: u8,
        inv_eps2: F,
    },
    Multi {
        /// 1/εᵢ².
        inv_eps2: [F; 3],
        /// Aₐ, A_b weights (1/εᵢ folded in) and B_b weight (1/εᵢ³ folded in).
        ka: [F; 3],
        kb: [F; 3],
        k_b: [F; 3],
        count: usize,
    },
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
        let (plan64, decay) = match falloff {
            Falloff::Sharp {
                sharpness,
                locality,
            } => {
                if !(sharpness.is_finite() && (0.0..=1.0).contains(&sharpness)) {
                    return Err(ParamError::Sharpness(sharpness));
                }
                if !(locality.is_finite() && (0.0..=2.0).contains(&locality)) {
                    return Err(ParamError::Locality(locality));
                }
                let k = (locality.floor() as usize).min(2);
                let t = locality - k as f64;
                let mut smooth = [Weight::default(); 3];
                let mut cusp = [Weight::default(); 3];
                let (mut smooth_mask, mut cusp_mask) = (0u8, 0u8);
                let mut slowest = 2;
                for (order, w_order) in [(k, 1.0 - t), (k + 1, t)] {
                    for (cusped, w_sharp) in [(false, 1.0 - sharpness), (true, sharpness)] {
                        let w = w_order * w_sharp;
                        if w == 0.0 || order > 2 {
                            continue;
                        }
                        let kernel = if cusped {
                            Kernel::cusped(order)
                        } else {
                            Kernel::smooth(order)
                        };
                        let Some(kernel) = kernel else { continue };
                        let c = w / a_at_origin(kernel, &material);
                        let weight = Weight {
                            ka: c * a,
                            kb: c * b,
                        };
                        slowest = slowest.min(order);
                        if cusped {
                            cusp[order] = weight;
                            cusp_mask |= 1 << order;
                        } else {
                            smooth[order] = weight;
                            smooth_mask |= 1 << order;
                        }
                    }
                }
                let plan = Plan::Sharp {
                    smooth,
                    cusp,
                    smooth_mask,
                    cusp_mask,
                    inv_eps2: 1.0 / (eps * eps),
                };
                (plan, [1, 3, 9][slowest])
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
                    ka: [0.0; 3],
                    kb: [0.0; 3],
                    k_b: [0.0; 3],
                    count,
                };
                if let Plan::Multi {
                    inv_eps2,
                    ka,
                    kb,
                    k_b,
                    ..
                } = &mut plan
                {
                    for i in 0..count {
                        let c = weights[i] / norm;
                        inv_eps2[i] = 1.0 / e2[i];
                        ka[i] = c * a / scales[i];
                        kb[i] = c * b / scales[i];
                        k_b[i] = c * b / (scales[i] * e2[i]);
                    }
                }
                (plan, if count == 2 { 3 } else { 5 })
            }
        };
        Ok(Self {
            eps,
            material,
            falloff,
            plan32: plan64.to_f32(),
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
        let w = |w: &[Weight<f64>; 3]| {
            w.map(|w| Weight {
                ka: w.ka as f32,
                kb: w.kb as f32,
            })
        };
        match self {
            Plan::Sharp {
                smooth,
                cusp,
                smooth_mask,
                cusp_mask,
                inv_eps2,
            } => Plan::Sharp {
                smooth: w(smooth),
                cusp: w(cusp),
                smooth_mask: *smooth_mask,
                cusp_mask: *cusp_mask,
                inv_eps2: *inv_eps2 as f32,
            },
            Plan::Multi {
                inv_eps2,
                ka,
                kb,
                k_b,
                count,
            } => Plan::Multi {
                inv_eps2: inv_eps2.map(|x| x as f32),
                ka: ka.map(|x| x as f32),
                kb: kb.map(|x| x as f32),
                k_b: k_b.map(|x| x as f32),
                count: *count,
            },
        }
    }
}

/// R² clamped to [`Real::HUGE_RADIUS`]².
#[inline(always)]
fn clamp_x<F: Real>(x: F) -> F {
    let limit = F::HUGE_RADIUS * F::HUGE_RADIUS;
    if x > limit { limit } else { x }
}

/// The per-point factors of a brush: u = α·d + β·(r·d)·r.
pub(crate) trait Factors<F: Real>: Sync {
    fn factors(&self, r2: F) -> (F, F);
}

/// A sharp plan specialised at compile time on which kernels it blends, so a single-kernel
/// brush evaluates exactly one kernel and no cusp variables unless it needs them.
pub(crate) struct Sharp<'a, F, const SMOOTH: u8, const CUSP: u8>(pub &'a Plan<F>);

impl<F: Real, const SMOOTH: u8, const CUSP: u8> Factors<F> for Sharp<'_, F, SMOOTH, CUSP> {
    #[inline(always)]
    fn factors(&self, r2: F) -> (F, F) {
        let Plan::Sharp {
            smooth,
            cusp: cusp_w,
            inv_eps2,
            ..
        } = self.0
        else {
            return (F::ZERO, F::ZERO);
        };
        let x = clamp_x(r2 * *inv_eps2);
        let v = SmoothVars::new(x);
        let mut alpha = F::ZERO;
        let mut beta = F::ZERO;
        let mut add = |w: Weight<F>, (aa, ab, bb): (F, F, F), beta_acc: &mut F| {
            alpha = alpha + w.ka * aa + w.kb * ab;
            *beta_acc = *beta_acc + w.kb * bb;
        };
        if SMOOTH & 1 != 0 {
            add(smooth[0], kelvinlet(v), &mut beta);
        }
        if SMOOTH & 2 != 0 {
            add(smooth[1], laplacian(v), &mut beta);
        }
        if SMOOTH & 4 != 0 {
            add(smooth[2], bilaplacian(v), &mut beta);
        }
        if CUSP != 0 {
            // B = β/R for the cusped kernels. One division gives both s = 1/(R + R₁) and 1/R:
            // t = 1/(R(R + R₁)), s = R·t, 1/R = (R + R₁)·t. The floor on R keeps them finite at
            // the centre, where (r·d)·r = 0 anyway.
            let r = x.sqrt().max(F::c(1e-18));
            let s_inv = r + v.r1(x);
            let t = F::ONE / (r * s_inv);
            let s = r * t;
            let c = CuspVars {
                s,
                s2: s * s,
                s_inv,
            };
            let mut beta_cusp = F::ZERO;
            if CUSP & 1 != 0 {
                add(cusp_w[0], cusp(v, c), &mut beta_cusp);
            }
            if CUSP & 2 != 0 {
                add(cusp_w[1], cusp_laplacian(v, c), &mut beta_cusp);
            }
            if CUSP & 4 != 0 {
                add(cusp_w[2], cusp_bilaplacian(v, c), &mut beta_cusp);
            }
            beta = beta + beta_cusp * (s_inv * t);
        }
        (alpha, beta * *inv_eps2)
    }
}

/// The multi-scale presets: a weighted sum of `N` Kelvinlets (N = 2 or 3, fixed at compile time
/// so the per-point loop has no inner loop of unknown length).
pub(crate) struct Multi<'a, F, const N: usize>(pub &'a Plan<F>);

impl<F: Real, const N: usize> Factors<F> for Multi<'_, F, N> {
    #[inline(always)]
    fn factors(&self, r2: F) -> (F, F) {
        let Plan::Multi {
            inv_eps2,
            ka,
            kb,
            k_b,
            ..
        } = self.0
        else {
            return (F::ZERO, F::ZERO);
        };
        let mut alpha = F::ZERO;
        let mut beta = F::ZERO;
        for i in 0..N {
            let x = clamp_x(r2 * inv_eps2[i]);
            let (aa, ab, bb) = kelvinlet(SmoothVars::new(x));
            alpha = alpha + ka[i] * aa + kb[i] * ab;
            beta = beta + k_b[i] * bb;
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
                smooth_mask,
                cusp_mask,
                ..
            } => match (*smooth_mask, *cusp_mask) {
                (1, 0) => {
                    let $e = Sharp::<_, 1, 0>(plan);
                    $body
                }
                (2, 0) => {
                    let $e = Sharp::<_, 2, 0>(plan);
                    $body
                }
                (4, 0) => {
                    let $e = Sharp::<_, 4, 0>(plan);
                    $body
                }
                (3, 0) => {
                    let $e = Sharp::<_, 3, 0>(plan);
                    $body
                }
                (6, 0) => {
                    let $e = Sharp::<_, 6, 0>(plan);
                    $body
                }
                (0, 1) => {
                    let $e = Sharp::<_, 0, 1>(plan);
                    $body
                }
                (0, 2) => {
                    let $e = Sharp::<_, 0, 2>(plan);
                    $body
                }
                (0, 4) => {
                    let $e = Sharp::<_, 0, 4>(plan);
                    $body
                }
                (0, 3) => {
                    let $e = Sharp::<_, 0, 3>(plan);
                    $body
                }
                (0, 6) => {
                    let $e = Sharp::<_, 0, 6>(plan);
                    $body
                }
                (1, 1) => {
                    let $e = Sharp::<_, 1, 1>(plan);
                    $body
                }
                (2, 2) => {
                    let $e = Sharp::<_, 2, 2>(plan);
                    $body
                }
                (4, 4) => {
                    let $e = Sharp::<_, 4, 4>(plan);
                    $body
                }
                (3, 3) => {
                    let $e = Sharp::<_, 3, 3>(plan);
                    $body
                }
                (6, 6) => {
                    let $e = Sharp::<_, 6, 6>(plan);
                    $body
                }
                _ => {
                    let $e = Sharp::<_, 7, 7>(plan);
                    $body
                }
            },
            Plan::Multi { count: 2, .. } => {
                let $e = Multi::<_, 2>(plan);
                $body
            }
            Plan::Multi { .. } => {
                let $e = Multi::<_, 3>(plan);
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
