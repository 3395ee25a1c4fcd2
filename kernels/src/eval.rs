//! Passes over plain slices: sequential and rayon-parallel twins that compute every point with
//! the same instructions, so they agree bit for bit.

use crate::brush::{Factors, GrabBrush, with_factors};
use crate::lanes::{Lanes, V3};
#[cfg(target_arch = "x86_64")]
use crate::layout::Avx2Blocks;
use crate::layout::{Interleaved, Layout, PointMap, staged};
use crate::material::ParamError;
use glam::Vec3;
use rayon::prelude::*;

/// Points per rayon task: large enough to amortise scheduling, small enough to balance.
pub const CHUNK: usize = 8192;

/// Points per block of the blocked evaluators (see [`Factors::FUSED`]), whose factors are
/// computed over a block of plain `f32` squared distances (a loop with no stride-3 loads that
/// the compiler vectorises and unrolls), and of the indexed pass, which gathers a block of
/// listed points before evaluating them.
pub(crate) const BLOCK: usize = 64;

/// |r|², with fused multiply-adds.
#[inline(always)]
pub(crate) fn length2(r: Vec3) -> f32 {
    V3::from(r).length2()
}

/// p + α·d + (β·(r·d))·r, with fused multiply-adds, in each lane.
#[inline(always)]
fn moved_lanes<L: Lanes>(p: V3<L>, r: V3<L>, d: V3<L>, alpha: L, beta: L) -> V3<L> {
    let k = beta * r.dot(d);
    V3::new(
        k.mul_add(r.x, alpha.mul_add(d.x, p.x)),
        k.mul_add(r.y, alpha.mul_add(d.y, p.y)),
        k.mul_add(r.z, alpha.mul_add(d.z, p.z)),
    )
}

/// [`moved_lanes`] of one point.
#[inline(always)]
fn moved(p: Vec3, r: Vec3, d: Vec3, alpha: f32, beta: f32) -> Vec3 {
    moved_lanes(p.into(), r.into(), d.into(), alpha, beta).into()
}

#[inline(always)]
fn factors_block<E: Factors<f32>>(
    e: &E,
    r2: &[f32; BLOCK],
    alpha: &mut [f32; BLOCK],
    beta: &mut [f32; BLOCK],
) {
    for i in 0..BLOCK {
        let (a, b) = e.factors(r2[i]);
        alpha[i] = a;
        beta[i] = b;
    }
}

#[inline(always)]
fn displace_all<E: Factors<f32>>(e: &E, center: Vec3, d: Vec3, rest: &[Vec3], out: &mut [Vec3]) {
    if E::FUSED {
        // One loop: the de-interleaved coordinates stay in registers from load to store.
        for (o, &p) in out.iter_mut().zip(rest) {
            let r = p - center;
            let (alpha, beta) = e.factors(length2(r));
            *o = moved(p, r, d, alpha, beta);
        }
        return;
    }
    let mut r2 = [0.0f32; BLOCK];
    let mut alpha = [0.0f32; BLOCK];
    let mut beta = [0.0f32; BLOCK];
    for (rest, out) in rest.chunks(BLOCK).zip(out.chunks_mut(BLOCK)) {
        for (r2, &p) in r2.iter_mut().zip(rest) {
            *r2 = length2(p - center);
        }
        factors_block(e, &r2, &mut alpha, &mut beta);
        for (((o, &p), &alpha), &beta) in out.iter_mut().zip(rest).zip(&alpha).zip(&beta) {
            *o = moved(p, p - center, d, alpha, beta);
        }
    }
}

/// One grab evaluation as a [`PointMap`], for the layouts' own loops.
struct Grab<'a, E> {
    e: &'a E,
    center: Vec3,
    d: Vec3,
}

impl<E: Factors<f32>> PointMap for Grab<'_, E> {
    /// The stages composed, so that the staged passes give its bits by construction.
    #[inline(always)]
    fn point(&self, p: Vec3) -> Vec3 {
        staged(self, V3::from(p)).into()
    }

    const STAGED: bool = true;
    const PIPELINED: bool = E::PIPELINED;

    #[inline(always)]
    fn key<L: Lanes<Scalar = f32>>(&self, p: V3<L>) -> L {
        (p - V3::splat(self.center)).length2()
    }

    #[inline(always)]
    fn factors<L: Lanes<Scalar = f32>>(&self, r2: L) -> (L, L) {
        self.e.factors(r2)
    }

    #[inline(always)]
    fn finish<L: Lanes<Scalar = f32>>(&self, p: V3<L>, _r2: L, (alpha, beta): (L, L)) -> V3<L> {
        moved_lanes(
            p,
            p - V3::splat(self.center),
            V3::splat(self.d),
            alpha,
            beta,
        )
    }
}

/// The blocked evaluators' indexed pass (the fused ones go through [`Layout::map_indexed`]).
#[inline(always)]
fn displace_indexed<E: Factors<f32>>(
    e: &E,
    center: Vec3,
    d: Vec3,
    rest: &[Vec3],
    indices: &[u32],
    out: &mut [Vec3],
    offset: usize,
) {
    let mut r2 = [0.0f32; BLOCK];
    let mut alpha = [0.0f32; BLOCK];
    let mut beta = [0.0f32; BLOCK];
    for block in indices.chunks(BLOCK) {
        for (r2, &i) in r2.iter_mut().zip(block) {
            *r2 = length2(rest[i as usize] - center);
        }
        factors_block(e, &r2, &mut alpha, &mut beta);
        for ((&i, &alpha), &beta) in block.iter().zip(&alpha).zip(&beta) {
            let p = rest[i as usize];
            out[i as usize - offset] = moved(p, p - center, d, alpha, beta);
        }
    }
}

/// An instruction-set level the passes are compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tier {
    /// The build target's own (x86-64: SSE2, no FMA unit: `mul_add` is a correctly rounded
    /// library call).
    Baseline,
    /// AVX2 with FMA: 8 lanes.
    Avx2,
    /// AVX-512F (which includes FMA): 16 lanes, and two-source shuffles for the stride-3 loads.
    Avx512,
}

impl Tier {
    /// Every tier, narrowest first.
    pub const ALL: [Tier; 3] = [Tier::Baseline, Tier::Avx2, Tier::Avx512];

    /// The name `bench --tier` and its JSON use.
    pub fn name(self) -> &'static str {
        match self {
            Tier::Baseline => "baseline",
            Tier::Avx2 => "avx2",
            Tier::Avx512 => "avx512",
        }
    }

    /// Whether this processor can run code compiled for `self`.
    pub fn supported(self) -> bool {
        match self {
            Tier::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Tier::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Tier::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The widest supported tier.
    pub fn best() -> Tier {
        [Tier::Avx512, Tier::Avx2]
            .into_iter()
            .find(|t| t.supported())
            .unwrap_or(Tier::Baseline)
    }

    /// The tier the passes run: the widest supported, unless [`Tier::force`] chose another.
    pub fn active() -> Tier {
        match FORCED.load(std::sync::atomic::Ordering::Relaxed) {
            1 => Tier::Baseline,
            2 => Tier::Avx2,
            3 => Tier::Avx512,
            _ => Tier::best(),
        }
    }

    /// Makes every pass of this process run `tier` (`None`: the widest supported again), so
    /// that a narrower instruction set can be measured on a wider processor. The tiers give
    /// the same bits; only their speed differs. Refuses a tier this processor lacks.
    pub fn force(tier: Option<Tier>) -> Result<(), String> {
        let code = match tier {
            None => 0,
            Some(t) if !t.supported() => {
                return Err(format!("this processor cannot run the {} passes", t.name()));
            }
            Some(Tier::Baseline) => 1,
            Some(Tier::Avx2) => 2,
            Some(Tier::Avx512) => 3,
        };
        FORCED.store(code, std::sync::atomic::Ordering::Relaxed);
        Ok(())
    }
}

/// [`Tier::force`]'s choice: 0 none, else 1 + the tier's place in [`Tier::ALL`].
static FORCED: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// The body of a pass: what one block of work does to its points. The grab brush's
/// ([`GrabPass`]) and the affine brushes' (`affine::FieldPass`) are the two; any per-point
/// evaluator whose `apply` is `#[inline(always)]` gets every [`Tier`] and the sequential,
/// parallel and sparse drivers below for free.
pub(crate) trait Pass: Sync {
    /// Processes one block: `rest` into every point of `a`, or into its listed ones, moving
    /// points in and out of coordinate blocks the way the tier's [`Layout`] does. Must be
    /// `#[inline(always)]`, so that it is compiled into each tier's build.
    fn apply<L: Layout>(&self, rest: &[Vec3], a: Args<'_>);

    /// Points per rayon task: [`CHUNK`] for one evaluation per point; a pass that does more
    /// per point (a flow's sub-steps) asks for smaller tasks, so the threads stay balanced.
    fn task_points(&self) -> usize {
        CHUNK
    }
}

/// The grab brush's pass: `out = p + α·d + β·(r·d)·r`.
///
/// It holds its evaluator by value, not by reference: the tiers' entry points take the pass
/// by reference, and the optimiser treats only that first level as unaliased by the output,
/// so an evaluator behind a second reference was reloaded inside the loop, which then did not
/// vectorise (measured: the grab passes 3× slower, 3.9 ms against 1.3 ms for the plain
/// Kelvinlet over 1M points on AVX2).
pub(crate) struct GrabPass<E> {
    e: E,
    center: Vec3,
    d: Vec3,
}

impl<E: Factors<f32>> Pass for GrabPass<E> {
    #[inline(always)]
    fn apply<L: Layout>(&self, rest: &[Vec3], a: Args<'_>) {
        let (e, center, d) = (&self.e, self.center, self.d);
        match a {
            Args::All(out) if E::FUSED && L::BLOCKS => L::map(&Grab { e, center, d }, rest, out),
            Args::All(out) => displace_all(e, center, d, rest, out),
            Args::Indexed(indices, out, offset) if E::FUSED => {
                L::map_indexed(&Grab { e, center, d }, rest, indices, out, offset)
            }
            Args::Indexed(indices, out, offset) => {
                displace_indexed(e, center, d, rest, indices, out, offset)
            }
        }
    }
}

/// One block of work compiled for `tier` (the baseline build if the processor lacks it).
///
/// Every tier computes each point with the same IEEE operations in the same order; the
/// multiply-adds are explicit fused ones (`mul_add`) everywhere and the compiler contracts
/// nothing else, so all tiers agree bit for bit. The wider ones only process more points per
/// instruction.
pub(crate) fn run_on<P: Pass>(tier: Tier, p: &P, rest: &[Vec3], a: Args<'_>) {
    #[cfg(target_arch = "x86_64")]
    {
        if tier == Tier::Avx512 && tier.supported() {
            #[target_feature(enable = "avx512f")]
            fn wide512<P: Pass>(p: &P, rest: &[Vec3], a: Args<'_>) {
                p.apply::<Interleaved>(rest, a)
            }
            // SAFETY: the processor supports AVX-512F (checked just above), the only
            // requirement of calling a function compiled for it.
            #[allow(unsafe_code)]
            unsafe {
                wide512(p, rest, a)
            };
            return;
        }
        if tier == Tier::Avx2 && tier.supported() {
            #[target_feature(enable = "avx2,fma")]
            fn wide256<P: Pass>(p: &P, rest: &[Vec3], a: Args<'_>) {
                p.apply::<Avx2Blocks>(rest, a)
            }
            // SAFETY: the processor supports AVX2 and FMA (checked just above), the only
            // requirement of calling a function compiled for them.
            #[allow(unsafe_code)]
            unsafe {
                wide256(p, rest, a)
            };
            return;
        }
    }
    let _ = tier;
    p.apply::<Interleaved>(rest, a)
}

/// The output side of one pass: every point, or the listed ones (indices into `rest`, written
/// to `out[i - offset]`).
pub(crate) enum Args<'a> {
    All(&'a mut [Vec3]),
    Indexed(&'a [u32], &'a mut [Vec3], usize),
}

/// One block of work, at the widest vector width the processor has.
pub(crate) fn run<P: Pass>(p: &P, rest: &[Vec3], a: Args<'_>) {
    run_on(Tier::active(), p, rest, a)
}

fn split_sparse<P: Pass>(p: &P, rest: &[Vec3], indices: &[u32], out: &mut [Vec3], offset: usize) {
    if indices.len() <= p.task_points() {
        run(p, rest, Args::Indexed(indices, out, offset));
        return;
    }
    // Indices are strictly increasing, so the two halves write disjoint ranges of `out`.
    let mid = indices.len() / 2;
    let split = indices[mid] as usize - offset;
    let (lo, hi) = out.split_at_mut(split);
    let (left, right) = indices.split_at(mid);
    rayon::join(
        || split_sparse(p, rest, left, lo, offset),
        || split_sparse(p, rest, right, hi, offset + split),
    );
}

/// `p` over every point, on this thread.
pub(crate) fn dense<P: Pass>(p: &P, rest: &[Vec3], out: &mut [Vec3]) -> Result<(), ParamError> {
    check_lengths(rest, out)?;
    rest.chunks(CHUNK)
        .zip(out.chunks_mut(CHUNK))
        .for_each(|(rest, out)| run(p, rest, Args::All(out)));
    Ok(())
}

/// `p` over every point, on all rayon threads (the same blocks, so the same bits).
pub(crate) fn dense_par<P: Pass>(p: &P, rest: &[Vec3], out: &mut [Vec3]) -> Result<(), ParamError> {
    check_lengths(rest, out)?;
    let chunk = p.task_points();
    rest.par_chunks(chunk)
        .zip(out.par_chunks_mut(chunk))
        .for_each(|(rest, out)| run(p, rest, Args::All(out)));
    Ok(())
}

/// `p` over the listed points, on this thread.
pub(crate) fn sparse<P: Pass>(
    p: &P,
    rest: &[Vec3],
    indices: &[u32],
    out: &mut [Vec3],
) -> Result<(), ParamError> {
    check_lengths(rest, out)?;
    check_indices(indices, rest.len())?;
    indices
        .chunks(CHUNK)
        .for_each(|block| run(p, rest, Args::Indexed(block, out, 0)));
    Ok(())
}

/// `p` over the listed points, on all rayon threads.
pub(crate) fn sparse_par<P: Pass>(
    p: &P,
    rest: &[Vec3],
    indices: &[u32],
    out: &mut [Vec3],
) -> Result<(), ParamError> {
    check_lengths(rest, out)?;
    check_indices(indices, rest.len())?;
    split_sparse(p, rest, indices, out, 0);
    Ok(())
}

pub(crate) fn check_lengths(rest: &[Vec3], out: &[Vec3]) -> Result<(), ParamError> {
    if rest.len() != out.len() {
        return Err(ParamError::LengthMismatch {
            rest: rest.len(),
            out: out.len(),
        });
    }
    Ok(())
}

/// Whether every index of a sparse pass's list is below `len` and greater than the one before.
///
/// Every sparse pass runs it on one thread before any point is written (so that a bad list
/// changes nothing), so it must cost little next to the pass; see [`increasing`].
pub(crate) fn check_indices(indices: &[u32], len: usize) -> Result<(), ParamError> {
    if !increasing(indices) {
        let w = indices
            .windows(2)
            .find(|w| w[0] >= w[1])
            .expect("a list not increasing has a pair out of order");
        return Err(ParamError::BadIndices(format!(
            "not strictly increasing ({} then {})",
            w[0], w[1]
        )));
    }
    match indices.last() {
        Some(&last) if last as usize >= len => Err(ParamError::BadIndices(format!(
            "index {last} out of range for {len} points"
        ))),
        _ => Ok(()),
    }
}

/// Whether `indices` is strictly increasing, in the build of the active tier.
fn increasing(indices: &[u32]) -> bool {
    increasing_on(Tier::active(), indices)
}

/// Whether `indices` is strictly increasing: the comparisons folded without a branch, which
/// vectorises (a search that stops at the first pair out of order stays scalar), in the
/// AVX2 build for the wide tiers. Measured on Zen 3, the bench's 100,029 indices in cache:
/// the search 0.043–0.073 ms (10–20% of the 2-thread sparse pass it guarded), the fold
/// 0.019–0.020 ms in the baseline build and 0.009–0.011 ms in AVX2's.
fn increasing_on(tier: Tier, indices: &[u32]) -> bool {
    #[inline(always)]
    fn fold(indices: &[u32]) -> bool {
        let pairs = indices.iter().zip(indices.get(1..).unwrap_or_default());
        pairs.fold(true, |increasing, (a, b)| increasing & (a < b))
    }
    #[cfg(target_arch = "x86_64")]
    if tier != Tier::Baseline && Tier::Avx2.supported() {
        #[target_feature(enable = "avx2")]
        fn wide(indices: &[u32]) -> bool {
            fold(indices)
        }
        // SAFETY: the processor supports AVX2 (checked just above), the only requirement of
        // calling a function compiled for it.
        #[allow(unsafe_code)]
        return unsafe { wide(indices) };
    }
    let _ = tier;
    fold(indices)
}

/// Runs `$body` with `$p` bound to the compile-time-specialised [`GrabPass`] of `$brush`.
macro_rules! with_grab_pass {
    ($brush:expr, $p:ident => $body:expr) => {{
        let brush: &GrabBrush = $brush;
        let (center, d) = (brush.center(), brush.displacement());
        with_factors!(&brush.shape().plan32, e => {
            let $p = GrabPass { e, center, d };
            $body
        })
    }};
}

impl GrabBrush {
    /// `out[i] = rest[i] + u(rest[i])` for every point, on this thread.
    pub fn deform(&self, rest: &[Vec3], out: &mut [Vec3]) -> Result<(), ParamError> {
        with_grab_pass!(self, p => dense(&p, rest, out))
    }

    /// [`GrabBrush::deform`] on all rayon threads; identical results.
    pub fn deform_par(&self, rest: &[Vec3], out: &mut [Vec3]) -> Result<(), ParamError> {
        with_grab_pass!(self, p => dense_par(&p, rest, out))
    }

    /// `out[i] = rest[i] + u(rest[i])` for the listed points only (strictly increasing
    /// indices); the rest of `out` is left as it was.
    pub fn deform_sparse(
        &self,
        rest: &[Vec3],
        indices: &[u32],
        out: &mut [Vec3],
    ) -> Result<(), ParamError> {
        with_grab_pass!(self, p => sparse(&p, rest, indices, out))
    }

    /// [`GrabBrush::deform_sparse`] on all rayon threads; identical results.
    pub fn deform_sparse_par(
        &self,
        rest: &[Vec3],
        indices: &[u32],
        out: &mut [Vec3],
    ) -> Result<(), ParamError> {
        with_grab_pass!(self, p => sparse_par(&p, rest, indices, out))
    }
}

/// The memory-bound reference pass `out[i] = rest[i] + offset`: the benchmarks' floor, so it
/// must be as fast as a loop over these arrays can be.
///
/// It adds over the flat `f32` arrays, 24 floats (8 points) at a time against the offset
/// repeated 8 times: every lane adds the right coordinate with no stride-3 shuffles, which
/// the per-`Vec3` loop needed (measured on AVX2: 1.55× a memcpy of the same arrays).
struct TranslatePass {
    pattern: [f32; 24],
}

impl TranslatePass {
    fn new(offset: Vec3) -> Self {
        let mut pattern = [0.0; 24];
        for (k, v) in pattern.iter_mut().enumerate() {
            *v = offset[k % 3];
        }
        Self { pattern }
    }
}

impl Pass for TranslatePass {
    #[inline(always)]
    fn apply<L: Layout>(&self, rest: &[Vec3], a: Args<'_>) {
        let offset = Vec3::from_slice(&self.pattern);
        match a {
            Args::All(out) => {
                let rest: &[f32] = bytemuck::cast_slice(rest);
                let out: &mut [f32] = bytemuck::cast_slice_mut(out);
                let mut rest = rest.chunks_exact(24);
                let mut out = out.chunks_exact_mut(24);
                for (o, r) in out.by_ref().zip(rest.by_ref()) {
                    for k in 0..24 {
                        o[k] = r[k] + self.pattern[k];
                    }
                }
                let tail = out.into_remainder().iter_mut().zip(rest.remainder());
                for ((o, &r), &v) in tail.zip(&self.pattern) {
                    *o = r + v;
                }
            }
            Args::Indexed(indices, out, offset_index) => {
                for &i in indices {
                    out[i as usize - offset_index] = rest[i as usize] + offset;
                }
            }
        }
    }
}

/// `out[i] = rest[i] + offset` for every point, on this thread.
pub fn translate(rest: &[Vec3], offset: Vec3, out: &mut [Vec3]) {
    let n = rest.len().min(out.len());
    let _ = dense(&TranslatePass::new(offset), &rest[..n], &mut out[..n]);
}

/// [`translate`] on all rayon threads.
pub fn translate_par(rest: &[Vec3], offset: Vec3, out: &mut [Vec3]) {
    let n = rest.len().min(out.len());
    let _ = dense_par(&TranslatePass::new(offset), &rest[..n], &mut out[..n]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::workload::{point_cloud, standard_brushes};

    fn bits(v: &[Vec3]) -> Vec<u32> {
        v.iter()
            .flat_map(|p| p.to_array().map(f32::to_bits))
            .collect()
    }

    /// `p` compiled for `tier` gives the baseline build's bits, on the full and the indexed
    /// path.
    pub(crate) fn check_tier<P: Pass>(tier: Tier, p: &P, rest: &[Vec3], name: &str) {
        let indices: Vec<u32> = (0..rest.len() as u32).filter(|i| i % 7 != 3).collect();
        let mut wide = vec![Vec3::ZERO; rest.len()];
        let mut base = vec![Vec3::ONE; rest.len()];
        let mut wide_sparse = rest.to_vec();
        let mut base_sparse = rest.to_vec();
        run_on(tier, p, rest, Args::All(&mut wide));
        p.apply::<Interleaved>(rest, Args::All(&mut base));
        run_on(tier, p, rest, Args::Indexed(&indices, &mut wide_sparse, 0));
        p.apply::<Interleaved>(rest, Args::Indexed(&indices, &mut base_sparse, 0));
        assert_eq!(bits(&wide), bits(&base), "{tier:?} {name}");
        assert_eq!(bits(&wide_sparse), bits(&base_sparse), "{tier:?} {name}");
        assert!(wide != rest, "{name} moved nothing");
        // The indexed path writing into a window of `out` that starts at `offset`, as the
        // parallel driver's halves do; the listed points go where the full pass put them.
        let offset = rest.len() / 3;
        let later: Vec<u32> = indices
            .iter()
            .copied()
            .filter(|&i| i as usize >= offset)
            .collect();
        let mut window = vec![Vec3::NAN; rest.len() - offset];
        run_on(tier, p, rest, Args::Indexed(&later, &mut window, offset));
        let listed = |v: &[Vec3], shift: usize| -> Vec<u32> {
            bits(
                &later
                    .iter()
                    .map(|&i| v[i as usize - shift])
                    .collect::<Vec<_>>(),
            )
        };
        assert_eq!(
            listed(&window, offset),
            listed(&base, 0),
            "{tier:?} {name} offset"
        );
        let unlisted = (offset..rest.len()).filter(|i| !later.contains(&(*i as u32)));
        assert!(
            unlisted.into_iter().all(|i| window[i - offset].is_nan()),
            "{tier:?} {name}: an unlisted point was written"
        );
    }

    /// The wide tiers this processor can run.
    pub(crate) fn wide_tiers() -> impl Iterator<Item = Tier> {
        [Tier::Avx2, Tier::Avx512]
            .into_iter()
            .filter(|t| t.supported())
    }

    /// Every instruction-set build of a grab pass this processor can run gives the baseline
    /// build's bits, on the full and the indexed path.
    #[test]
    fn wide_and_narrow_builds_agree_bit_for_bit() {
        use crate::{BrushShape, Falloff, GrabBrush, Material};
        let rest = point_cloud(5_003);
        let mut brushes: Vec<(String, GrabBrush)> = standard_brushes()
            .into_iter()
            .map(|c| (c.name.to_string(), c.brush))
            .collect();
        for falloff in [
            Falloff::Sharp {
                sharpness: 0.3,
                locality: 0.7,
            },
            Falloff::Sharp {
                sharpness: 0.0,
                locality: 0.4,
            },
            Falloff::BiScale,
        ] {
            let shape = BrushShape::new(0.3, Material::default(), falloff).unwrap();
            let brush = GrabBrush::new(shape, Vec3::new(0.1, -0.2, 0.3), Vec3::ONE).unwrap();
            brushes.push((format!("{falloff:?}"), brush));
        }
        for tier in wide_tiers() {
            for (name, brush) in &brushes {
                with_grab_pass!(brush, p => check_tier(tier, &p, &rest, name));
            }
        }
    }

    /// The grab brushes of [`wide_and_narrow_builds_agree_bit_for_bit`] and the affine brushes
    /// of [`affine_wide_and_narrow_builds_agree_bit_for_bit`], each checked by `check`.
    fn every_pass(
        mut grab: impl FnMut(&str, &GrabBrush),
        mut affine: impl FnMut(&str, &crate::AffineBrush),
    ) {
        use crate::{AffineBrush, AffineShape, BrushShape, Falloff, Material};
        use glam::Mat3;
        for case in standard_brushes() {
            grab(case.name, &case.brush);
        }
        let shape = BrushShape::new(0.3, Material::default(), Falloff::BiScale).unwrap();
        let c = Vec3::new(0.1, -0.2, 0.3);
        grab(
            "biscale off-centre",
            &GrabBrush::new(shape, c, Vec3::ONE).unwrap(),
        );
        // blends of two and four kernels, which the AVX2 passes pipeline or stage by their
        // kernels (`Factors::PIPELINED`), beside the standard set's single kernels
        for (sharpness, locality) in [(0.5, 0.0), (0.5, 0.5), (0.5, 1.0), (1.0, 0.5), (0.0, 0.5)] {
            let falloff = Falloff::Sharp {
                sharpness,
                locality,
            };
            let shape = BrushShape::new(0.3, Material::default(), falloff).unwrap();
            let name = format!("s {sharpness} ℓ {locality}");
            grab(&name, &GrabBrush::new(shape, c, Vec3::ONE).unwrap());
        }
        for locality in [0.0, 1.5, 2.0] {
            let falloff = Falloff::Sharp {
                sharpness: 0.0,
                locality,
            };
            let shape = AffineShape::new(0.3, Material::default(), falloff).unwrap();
            let m = Mat3::from_cols_array(&[0.3, -0.1, 0.2, 0.4, -0.2, 0.1, 0.05, 0.3, 0.1]);
            for (form, b) in [
                ("twist", AffineBrush::twist(shape.clone(), Vec3::ZERO, c)),
                ("scale", AffineBrush::scale(shape.clone(), c, -0.3)),
                ("pinch", AffineBrush::pinch(shape.clone(), Vec3::ZERO, c)),
                ("general", AffineBrush::new(shape.clone(), c, m)),
            ] {
                affine(&format!("{form} ℓ {locality}"), &b.unwrap());
            }
        }
    }

    /// Points whose coordinates, and whose offsets from a centre at the origin, are zeros of
    /// both signs, subnormals, values whose squares underflow or overflow, the largest
    /// finite value, infinities and NaN, mixed with ordinary ones.
    fn special_points() -> Vec<Vec3> {
        let v = [
            0.0,
            -0.0,
            1e-40,
            -1e-45,
            f32::MIN_POSITIVE,
            -1e-20,
            0.05,
            -0.3,
            1.0,
            1e18,
            -3e38,
            f32::MAX,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        let n = v.len();
        let mut points = Vec::new();
        for i in 0..n {
            for j in 0..n {
                points.push(Vec3::new(v[i], v[j], v[(3 * i + 7 * j) % n]));
                points.push(Vec3::new(0.1, v[i], -0.2) + Vec3::new(0.0, 0.0, v[j]));
            }
        }
        points.push(Vec3::new(0.1, -0.2, 0.3)); // the off-centre brushes' centre itself
        points
    }

    /// The wide tiers' dense and indexed passes (the AVX2 build's register gather and
    /// scatter, its interleaved affine chains) give the baseline build's bits on the special
    /// values too: signed zeros, subnormals, overflowing radii, infinities and NaN.
    #[test]
    fn special_values_agree_bit_for_bit() {
        let rest = special_points();
        assert!(wide_tiers().next().is_some() || !cfg!(target_arch = "x86_64"));
        for tier in wide_tiers() {
            every_pass(
                |name, brush| with_grab_pass!(brush, p => check_tier(tier, &p, &rest, name)),
                |name, brush| {
                    use crate::affine::{FieldPass, with_affine_field};
                    with_affine_field!(brush, e => {
                        let p = FieldPass { field: e, center: brush.center() };
                        check_tier(tier, &p, &rest, name)
                    })
                },
            );
        }
    }

    /// Every length of a short run, dense and indexed (the AVX2 passes' padded tails of up
    /// to 15 points, or 63 in a staged pass, the gather of the last point of `rest`, whose
    /// 128-bit load is read from a copy), agrees bit for bit across tiers.
    #[test]
    fn every_tail_length_agrees_bit_for_bit() {
        // Past 40: one and two whole groups of a staged pass (64 points) and every tail.
        for n in (1..=40).chain(60..=140) {
            // inside the brushes' reach (ε = 0.1 or 0.3), so that every point moves
            let rest: Vec<Vec3> = point_cloud(n).into_iter().map(|p| 0.2 * p).collect();
            for tier in wide_tiers() {
                every_pass(
                    |name, brush| with_grab_pass!(brush, p => check_tier(tier, &p, &rest, &format!("{name} n {n}"))),
                    |name, brush| {
                        use crate::affine::{FieldPass, with_affine_field};
                        with_affine_field!(brush, e => {
                            let p = FieldPass { field: e, center: brush.center() };
                            check_tier(tier, &p, &rest, &format!("{name} n {n}"))
                        })
                    },
                );
            }
        }
    }

    /// The same for the affine brushes: every form (twist, scale, pinch, general) at every
    /// blend of kernel orders.
    #[test]
    fn affine_wide_and_narrow_builds_agree_bit_for_bit() {
        use crate::affine::{FieldPass, with_affine_field};
        use crate::{AffineBrush, AffineShape, Falloff, Material};
        use glam::Mat3;
        let rest = point_cloud(5_003);
        let mut brushes = Vec::new();
        for locality in [0.0, 0.4, 1.0, 1.5, 2.0] {
            let falloff = Falloff::Sharp {
                sharpness: 0.0,
                locality,
            };
            let shape = AffineShape::new(0.3, Material::default(), falloff).unwrap();
            let c = Vec3::new(0.1, -0.2, 0.3);
            let m = Mat3::from_cols_array(&[0.3, -0.1, 0.2, 0.4, -0.2, 0.1, 0.05, 0.3, 0.1]);
            for b in [
                AffineBrush::twist(shape.clone(), c, Vec3::new(0.3, 0.5, 0.2)),
                AffineBrush::scale(shape.clone(), c, -0.3),
                AffineBrush::pinch(shape.clone(), c, Vec3::new(0.1, 0.2, -0.4)),
                AffineBrush::new(shape.clone(), c, m),
            ] {
                brushes.push((
                    format!("{:?} ℓ {locality}", b.as_ref().unwrap().form),
                    b.unwrap(),
                ));
            }
        }
        for tier in wide_tiers() {
            for (name, brush) in &brushes {
                with_affine_field!(brush, e => {
                    let p = FieldPass { field: e, center: brush.center() };
                    check_tier(tier, &p, &rest, name)
                });
            }
        }
    }

    /// The stream pass adds the offset to every coordinate, at every tier and length (its
    /// flat 24-float loop has a tail), in parallel too.
    #[test]
    fn translate_adds_the_offset_at_every_tier() {
        let offset = Vec3::new(0.1, -2.5, 3.0e-3);
        for n in [0, 1, 7, 8, 9, 23, 4099] {
            let rest = point_cloud(n);
            let expected: Vec<Vec3> = rest.iter().map(|&p| p + offset).collect();
            for tier in Tier::ALL.into_iter().filter(|t| t.supported()) {
                let mut out = vec![Vec3::NAN; n];
                run_on(
                    tier,
                    &TranslatePass::new(offset),
                    &rest,
                    Args::All(&mut out),
                );
                assert_eq!(bits(&out), bits(&expected), "{tier:?} n {n}");
            }
            let mut out = vec![Vec3::NAN; n];
            translate_par(&rest, offset, &mut out);
            assert_eq!(bits(&out), bits(&expected), "par n {n}");
        }
    }

    /// `Tier::force` picks the passes every entry point runs, refuses a tier the processor
    /// lacks, and the forced passes give the same bits as the widest (other tests may run
    /// meanwhile: the tiers agree, so they cannot tell).
    /// Every build's check of a sparse list agrees with the pairwise definition, on lists
    /// of every length around the vector widths with one pair broken anywhere (equal or
    /// descending), and the error names the first pair out of order.
    #[test]
    fn index_lists_are_checked_pair_by_pair_in_every_build() {
        let pairwise = |v: &[u32]| v.windows(2).all(|w| w[0] < w[1]);
        for n in 0..80u32 {
            let sorted: Vec<u32> = (0..n).map(|i| 3 * i + (i % 2)).collect();
            let mut lists = vec![sorted.clone()];
            for k in 1..n as usize {
                for broken in [sorted[k - 1], sorted[k - 1].saturating_sub(1), 0] {
                    let mut v = sorted.clone();
                    v[k] = broken;
                    lists.push(v);
                }
            }
            for v in &lists {
                for tier in Tier::ALL.into_iter().filter(|t| t.supported()) {
                    assert_eq!(increasing_on(tier, v), pairwise(v), "{tier:?} {v:?}");
                }
                match check_indices(v, 3 * n as usize + 1) {
                    Ok(()) => assert!(pairwise(v), "{v:?}"),
                    Err(e) => {
                        let w = v.windows(2).find(|w| w[0] >= w[1]).expect("a bad pair");
                        let want = format!("not strictly increasing ({} then {})", w[0], w[1]);
                        assert!(e.to_string().contains(&want), "{e} for {v:?}");
                    }
                }
            }
        }
        assert!(check_indices(&[0, 5], 5).is_err());
        assert!(check_indices(&[0, 4], 5).is_ok());
    }

    #[test]
    fn a_forced_tier_runs_and_gives_the_same_bits() {
        let rest = point_cloud(4099);
        let brush = &standard_brushes()[0].brush;
        let mut best = vec![Vec3::ZERO; rest.len()];
        brush.deform_par(&rest, &mut best).unwrap();
        for tier in Tier::ALL {
            if !tier.supported() {
                assert!(Tier::force(Some(tier)).is_err(), "{tier:?}");
                continue;
            }
            Tier::force(Some(tier)).unwrap();
            assert_eq!(Tier::active(), tier);
            let mut forced = vec![Vec3::ONE; rest.len()];
            brush.deform_par(&rest, &mut forced).unwrap();
            assert_eq!(bits(&forced), bits(&best), "{tier:?}");
        }
        Tier::force(None).unwrap();
        assert_eq!(Tier::active(), Tier::best());
    }
}
