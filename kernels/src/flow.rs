//! Large drags as a flow: the brush's field integrated in time with classical RK4.
//!
//! See the crate docs ("Flow") for the ODE and the sub-step rule. The integrator is generic over
//! a [`Velocity`] field, so any brush whose displacement is linear in its load can be driven
//! along a drag: [`GrabFlow`] is the grab (the centre travels, the field moves with it); the
//! affine brushes (fixed centre, matrix growing linearly along the drag) plug in the same way.
//!
//! Every point is independent of the others, so the whole integration is fused per point:
//! loaded once, carried through all sub-steps × 4 stages (in a block of coordinate arrays that
//! stays in L1), stored once. The passes are compiled
//! for the same instruction-set tiers as [`crate::eval`] and, like them, compute each point with
//! the same IEEE operations in the same order (explicit `mul_add`s), so every tier, the
//! sequential and parallel twins and the sparse passes agree bit for bit.

use crate::brush::{BrushShape, Factors, with_factors};
use crate::eval::{self, Args, CHUNK, Pass, check_indices, check_lengths};
use crate::layout::Layout;
use crate::material::ParamError;
use glam::{DVec3, Vec3};

/// Points per block of the passes: gathered into coordinate arrays, carried through every
/// sub-step there (in L1), scattered. Measured: the loop over interleaved `Vec3`s that the
/// linear passes use is not vectorised by the compiler once it holds four field evaluations
/// (it ran scalar, 33× the linear pass); over coordinate arrays it is.
const BLOCK: usize = 64;

/// The velocity field of a flow, which the RK4 integrator of this module carries points along.
///
/// `velocity(x, t)` is h·dx/dt for the point at `x` when the segment parameter is `t` ∈ [0, 1]
/// (t = k/n at the start of sub-step k of n): the field already scaled to one sub-step of length
/// h = 1/n, so that the integrator never multiplies by h. It must depend on nothing but `x`, `t`
/// and `self` (every point is integrated on its own), and be `#[inline(always)]` so the fused
/// loop keeps it in registers. Every implementation must use explicit `mul_add`s where it fuses
/// (Rust never contracts on its own), which is what keeps the tiers bit-identical.
///
/// - Grab ([`GrabVelocity`]): α(r)·Δ + β(r)·(r·Δ)·r with r = x − (c₀ + t·(c₁ − c₀)) and
///   Δ = (c₁ − c₀)/n.
/// - An affine brush with fixed centre c whose matrix grows linearly from 0 to M along the drag:
///   u_{M/n}(x − c), independent of `t`.
pub(crate) trait Velocity: Sync {
    /// h·dx/dt at `x`, segment parameter `t` ∈ [0, 1].
    fn velocity(&self, x: Vec3, t: f32) -> Vec3;
}

/// |r|², with fused multiply-adds (as [`crate::eval`] computes it).
#[inline(always)]
fn length2(r: Vec3) -> f32 {
    r.x.mul_add(r.x, r.y.mul_add(r.y, r.z * r.z))
}

/// a·s + b per component, each with one rounding.
#[inline(always)]
fn fma(a: Vec3, s: f32, b: Vec3) -> Vec3 {
    Vec3::new(
        a.x.mul_add(s, b.x),
        a.y.mul_add(s, b.y),
        a.z.mul_add(s, b.z),
    )
}

/// The grab's field: the brush centred at c(t) = c₀ + t·(c₁ − c₀), pulled by one sub-step's
/// travel Δ = (c₁ − c₀)/n.
pub(crate) struct GrabVelocity<'a, E> {
    e: &'a E,
    from: Vec3,
    travel: Vec3,
    step: Vec3,
}

impl<'a, E: Factors<f32>> GrabVelocity<'a, E> {
    /// The field of a grab whose centre goes `from` → `to` in `n` sub-steps.
    #[inline(always)]
    pub(crate) fn new(e: &'a E, from: Vec3, to: Vec3, n: usize) -> Self {
        let travel = to - from;
        Self {
            e,
            from,
            travel,
            step: travel / n as f32,
        }
    }
}

impl<E: Factors<f32>> Velocity for GrabVelocity<'_, E> {
    #[inline(always)]
    fn velocity(&self, x: Vec3, t: f32) -> Vec3 {
        // Uniform over the points: the compiler hoists the centre out of the loop.
        let c = fma(self.travel, t, self.from);
        let r = x - c;
        let (alpha, beta) = self.e.factors(length2(r));
        let d = self.step;
        let k = beta * r.x.mul_add(d.x, r.y.mul_add(d.y, r.z * d.z));
        Vec3::new(
            k.mul_add(r.x, alpha * d.x),
            k.mul_add(r.y, alpha * d.y),
            k.mul_add(r.z, alpha * d.z),
        )
    }
}

/// The segment parameters of sub-step `k` of `n`: its start, middle and end.
#[inline(always)]
fn stage_times(k: usize, n: usize) -> [f32; 3] {
    let n = n as f64;
    let k = k as f64;
    [k / n, (k + 0.5) / n, (k + 1.0) / n].map(|t| t as f32)
}

/// One classical RK4 sub-step of `x` at stage times `t` (start, middle, end).
#[inline(always)]
fn rk4_step<V: Velocity>(v: &V, x: Vec3, t: [f32; 3]) -> Vec3 {
    let k1 = v.velocity(x, t[0]);
    let k2 = v.velocity(fma(k1, 0.5, x), t[1]);
    let k3 = v.velocity(fma(k2, 0.5, x), t[1]);
    let k4 = v.velocity(x + k3, t[2]);
    // x + (k1 + 2k2 + 2k3 + k4)/6
    let sum = fma(k2 + k3, 2.0, k1 + k4);
    fma(sum, 1.0 / 6.0, x)
}

/// The block's points (coordinate arrays) carried through `n` sub-steps. The loop runs over the
/// full block, so it has no remainder; the passes fill unused tail lanes with earlier points
/// and store nothing from them.
#[inline(always)]
fn integrate<V: Velocity>(v: &V, n: usize, p: &mut [[f32; BLOCK]; 3]) {
    for k in 0..n {
        let t = stage_times(k, n);
        let [px, py, pz] = &mut *p;
        for ((x, y), z) in px.iter_mut().zip(py.iter_mut()).zip(pz.iter_mut()) {
            let m = rk4_step(v, Vec3::new(*x, *y, *z), t);
            (*x, *y, *z) = (m.x, m.y, m.z);
        }
    }
}

/// `out[i]` = `rest[i]` carried through `n` sub-steps.
#[inline(always)]
fn flow_all<V: Velocity, L: Layout>(v: &V, n: usize, rest: &[Vec3], out: &mut [Vec3]) {
    let mut p = [[0.0f32; BLOCK]; 3];
    for (rest, out) in rest.chunks(BLOCK).zip(out.chunks_mut(BLOCK)) {
        L::split(rest, &mut p);
        integrate(v, n, &mut p);
        L::join(&p, out);
    }
}

/// The listed points carried through `n` sub-steps, into `out[i - offset]`.
#[inline(always)]
fn flow_indexed<V: Velocity>(
    v: &V,
    n: usize,
    rest: &[Vec3],
    indices: &[u32],
    out: &mut [Vec3],
    offset: usize,
) {
    let mut p = [[0.0f32; BLOCK]; 3];
    for block in indices.chunks(BLOCK) {
        for (k, &i) in block.iter().enumerate() {
            let q = rest[i as usize];
            (p[0][k], p[1][k], p[2][k]) = (q.x, q.y, q.z);
        }
        integrate(v, n, &mut p);
        for (k, &i) in block.iter().enumerate() {
            out[i as usize - offset] = Vec3::new(p[0][k], p[1][k], p[2][k]);
        }
    }
}

/// A [`Velocity`] field integrated over `n` ≥ 1 sub-steps, as a pass of [`crate::eval`]:
/// its tiers and its sequential, parallel and sparse drivers.
pub(crate) struct FlowPass<V> {
    pub v: V,
    pub n: usize,
}

impl<V: Velocity> Pass for FlowPass<V> {
    #[inline(always)]
    fn apply<L: Layout>(&self, rest: &[Vec3], a: Args<'_>) {
        match a {
            Args::All(out) => flow_all::<V, L>(&self.v, self.n, rest, out),
            Args::Indexed(indices, out, offset) => {
                flow_indexed(&self.v, self.n, rest, indices, out, offset)
            }
        }
    }

    /// A task's work grows with n: smaller tasks for many sub-steps (whole blocks).
    fn task_points(&self) -> usize {
        (CHUNK / self.n).max(BLOCK)
    }
}

/// Sub-steps for a centre travel of `distance` with brush scale `eps`: the smallest n ≥ 1 with
/// `distance`/n ≤ `eps`/4, i.e. max(1, ⌈4·distance/eps⌉) (computed in `f64`, saturating at
/// `usize::MAX`). A distance that is zero, negative or NaN, or an `eps` that is not finite and
/// positive (no [`BrushShape`] has one), gives 1.
pub fn substeps_for(eps: f64, distance: f64) -> usize {
    if !(eps.is_finite() && eps > 0.0) {
        return 1;
    }
    let steps = (distance / (0.25 * eps)).ceil();
    if steps >= 1.0 { steps as usize } else { 1 }
}

/// A grab dragged along a straight segment, integrated as a flow: every point follows
/// dx/dt = K̂(x − c(t))·ċ(t) while the centre c(t) goes from [`GrabFlow::from`] to
/// [`GrabFlow::to`], with classical RK4 over [`GrabFlow::substeps`] equal sub-steps.
///
/// The point at the centre rides on it and ends at `to`; with ν = ½ the flow is
/// volume-preserving (the single linear step of [`crate::GrabBrush`] is not, for large drags).
/// A cusped falloff holds only the point exactly at its tip: an offset behind it (rounding
/// included) grows like e^(λ·D/ε) over a travel D, λ ≈ 1.1 (cusp) to 3.9 (cusped
/// bi-Laplacian), so over long drags the points near the tip are left behind (crate docs, "Flow").
/// A mouse path of several segments is integrated by applying one flow per segment, each to the
/// previous one's result.
#[derive(Debug, Clone)]
pub struct GrabFlow {
    shape: BrushShape,
    from: Vec3,
    to: Vec3,
    substeps: usize,
}

impl GrabFlow {
    /// Validates that `from`, `to` and `to − from` are finite; the sub-steps follow
    /// [`substeps_for`] (centre travel ≤ ε/4 per sub-step).
    pub fn new(shape: BrushShape, from: Vec3, to: Vec3) -> Result<Self, ParamError> {
        if !from.is_finite() {
            return Err(ParamError::NonFiniteVector("flow start"));
        }
        if !to.is_finite() {
            return Err(ParamError::NonFiniteVector("flow end"));
        }
        if !(to - from).is_finite() {
            return Err(ParamError::NonFiniteVector("displacement"));
        }
        let distance = (to.as_dvec3() - from.as_dvec3()).length();
        let substeps = substeps_for(shape.eps(), distance);
        Ok(Self {
            shape,
            from,
            to,
            substeps,
        })
    }

    /// The same flow in `n` sub-steps instead (n = 0 is refused).
    pub fn with_substeps(self, n: usize) -> Result<Self, ParamError> {
        if n == 0 {
            return Err(ParamError::SubSteps(n));
        }
        Ok(Self {
            substeps: n,
            ..self
        })
    }

    /// The number of RK4 sub-steps.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// Where the centre starts (the grabbed point).
    pub fn from(&self) -> Vec3 {
        self.from
    }

    /// Where the centre ends.
    pub fn to(&self) -> Vec3 {
        self.to
    }

    /// The shape.
    pub fn shape(&self) -> &BrushShape {
        &self.shape
    }

    /// Whether the centre stays put (every pass then copies its input exactly).
    fn is_still(&self) -> bool {
        self.from == self.to
    }

    /// `out[i]` = `rest[i]` carried by the flow along the segment, on this thread.
    pub fn deform(&self, rest: &[Vec3], out: &mut [Vec3]) -> Result<(), ParamError> {
        if self.is_still() {
            check_lengths(rest, out)?;
            out.copy_from_slice(rest);
            return Ok(());
        }
        let (from, to, n) = (self.from, self.to, self.substeps);
        with_factors!(&self.shape.plan32, e => {
            eval::dense(&FlowPass { v: GrabVelocity::new(&e, from, to, n), n }, rest, out)
        })
    }

    /// [`GrabFlow::deform`] on all rayon threads; identical results.
    pub fn deform_par(&self, rest: &[Vec3], out: &mut [Vec3]) -> Result<(), ParamError> {
        if self.is_still() {
            check_lengths(rest, out)?;
            out.copy_from_slice(rest);
            return Ok(());
        }
        let (from, to, n) = (self.from, self.to, self.substeps);
        with_factors!(&self.shape.plan32, e => {
            eval::dense_par(&FlowPass { v: GrabVelocity::new(&e, from, to, n), n }, rest, out)
        })
    }

    /// [`GrabFlow::deform`] for the listed points only (strictly increasing indices); the rest
    /// of `out` is left as it was.
    pub fn deform_sparse(
        &self,
        rest: &[Vec3],
        indices: &[u32],
        out: &mut [Vec3],
    ) -> Result<(), ParamError> {
        if self.is_still() {
            return copy_listed(rest, indices, out);
        }
        let (from, to, n) = (self.from, self.to, self.substeps);
        with_factors!(&self.shape.plan32, e => {
            let p = FlowPass { v: GrabVelocity::new(&e, from, to, n), n };
            eval::sparse(&p, rest, indices, out)
        })
    }

    /// [`GrabFlow::deform_sparse`] on all rayon threads; identical results.
    pub fn deform_sparse_par(
        &self,
        rest: &[Vec3],
        indices: &[u32],
        out: &mut [Vec3],
    ) -> Result<(), ParamError> {
        if self.is_still() {
            return copy_listed(rest, indices, out);
        }
        let (from, to, n) = (self.from, self.to, self.substeps);
        with_factors!(&self.shape.plan32, e => {
            let p = FlowPass { v: GrabVelocity::new(&e, from, to, n), n };
            eval::sparse_par(&p, rest, indices, out)
        })
    }

    /// The same RK4 (same sub-steps, same stage times) in `f64` throughout, with the brush's
    /// tail-exact `f64` kernels, for one point: the reference for the `f32` passes.
    pub fn deform_f64(&self, p: DVec3) -> DVec3 {
        if self.is_still() {
            return p;
        }
        let plan = &self.shape.plan64;
        let from = self.from.as_dvec3();
        let travel = self.to.as_dvec3() - from;
        let n = self.substeps;
        let step = travel / n as f64;
        let velocity = |x: DVec3, t: f64| {
            let r = x - (from + t * travel);
            let (alpha, beta) = plan.factors(r.length_squared());
            alpha * step + (beta * r.dot(step)) * r
        };
        let mut x = p;
        for k in 0..n {
            let (t0, th, t1) = (
                k as f64 / n as f64,
                (k as f64 + 0.5) / n as f64,
                (k as f64 + 1.0) / n as f64,
            );
            let k1 = velocity(x, t0);
            let k2 = velocity(x + 0.5 * k1, th);
            let k3 = velocity(x + 0.5 * k2, th);
            let k4 = velocity(x + k3, t1);
            x += (k1 + 2.0 * (k2 + k3) + k4) / 6.0;
        }
        x
    }
}

/// `out[i] = rest[i]` for the listed points (the still flow's sparse passes).
fn copy_listed(rest: &[Vec3], indices: &[u32], out: &mut [Vec3]) -> Result<(), ParamError> {
    check_lengths(rest, out)?;
    check_indices(indices, rest.len())?;
    for &i in indices {
        out[i as usize] = rest[i as usize];
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::Tier;
    use crate::workload::point_cloud;
    use crate::{Falloff, Material};

    fn bits(v: &[Vec3]) -> Vec<[u32; 3]> {
        v.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
    }

    /// Every instruction-set build of the flow's passes this processor can run gives the
    /// baseline build's bits, dense and indexed, with one and several sub-steps.
    #[test]
    fn wide_and_narrow_builds_agree_bit_for_bit() {
        let rest = point_cloud(3_001);
        let indices: Vec<u32> = (0..rest.len() as u32).filter(|i| i % 5 != 2).collect();
        let falloffs = [
            Falloff::Sharp {
                sharpness: 0.0,
                locality: 0.0,
            },
            Falloff::Sharp {
                sharpness: 0.0,
                locality: 1.0,
            },
            Falloff::Sharp {
                sharpness: 0.5,
                locality: 1.5,
            },
            Falloff::Sharp {
                sharpness: 1.0,
                locality: 2.0,
            },
            Falloff::Sharp {
                sharpness: 0.3,
                locality: 0.7,
            },
            Falloff::TriScale,
        ];
        let (from, to) = (Vec3::new(0.1, -0.2, 0.3), Vec3::new(0.5, 0.1, 0.2));
        let mut checked = 0;
        for tier in [Tier::Avx2, Tier::Avx512] {
            if !tier.supported() {
                continue;
            }
            for falloff in falloffs {
                let shape = BrushShape::new(0.3, Material::default(), falloff).unwrap();
                for n in [1, 3] {
                    let mut wide = vec![Vec3::ZERO; rest.len()];
                    let mut base = vec![Vec3::ONE; rest.len()];
                    let mut wide_sparse = rest.clone();
                    let mut base_sparse = rest.clone();
                    with_factors!(&shape.plan32, e => {
                        let p = FlowPass { v: GrabVelocity::new(&e, from, to, n), n };
                        eval::run_on(tier, &p, &rest, Args::All(&mut wide));
                        p.apply::<crate::layout::Interleaved>(&rest, Args::All(&mut base));
                        eval::run_on(tier, &p, &rest, Args::Indexed(&indices, &mut wide_sparse, 0));
                        p.apply::<crate::layout::Interleaved>(&rest, Args::Indexed(&indices, &mut base_sparse, 0));
                    });
                    assert_eq!(bits(&wide), bits(&base), "{tier:?} {falloff:?} n {n}");
                    assert_eq!(
                        bits(&wide_sparse),
                        bits(&base_sparse),
                        "{tier:?} {falloff:?}"
                    );
                    assert!(wide != rest, "{falloff:?} moved nothing");
                    checked += 1;
                }
            }
        }
        eprintln!("tier builds checked: {checked}");
    }

    #[test]
    fn substep_rule() {
        assert_eq!(substeps_for(1.0, 0.0), 1);
        assert_eq!(substeps_for(1.0, 0.25), 1);
        assert_eq!(substeps_for(1.0, 0.2500001), 2);
        assert_eq!(substeps_for(1.0, 1.0), 4);
        assert_eq!(substeps_for(0.5, 1.0), 8);
        assert_eq!(substeps_for(1.0, f64::NAN), 1);
        assert_eq!(substeps_for(1.0, -3.0), 1);
        assert_eq!(substeps_for(0.0, 1.0), 1);
        assert_eq!(substeps_for(1.0, f64::INFINITY), usize::MAX);
    }
}
