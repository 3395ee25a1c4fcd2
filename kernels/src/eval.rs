//! Passes over plain slices: sequential and rayon-parallel twins that compute every point with
//! the same instructions, so they agree bit for bit.

use crate::brush::{Factors, GrabBrush, with_factors};
use crate::material::ParamError;
use glam::Vec3;
use rayon::prelude::*;

/// Points per rayon task: large enough to amortise scheduling, small enough to balance.
pub const CHUNK: usize = 8192;

/// Points per block of the inner loops. The kernel factors are computed over a block of plain
/// `f32` squared distances, a loop with no stride-3 loads that the compiler vectorises; the
/// gather before and scatter after stay cheap.
const BLOCK: usize = 64;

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
    let mut r2 = [0.0f32; BLOCK];
    let mut alpha = [0.0f32; BLOCK];
    let mut beta = [0.0f32; BLOCK];
    for (rest, out) in rest.chunks(BLOCK).zip(out.chunks_mut(BLOCK)) {
        for (r2, &p) in r2.iter_mut().zip(rest) {
            *r2 = (p - center).length_squared();
        }
        factors_block(e, &r2, &mut alpha, &mut beta);
        for (((o, &p), &alpha), &beta) in out.iter_mut().zip(rest).zip(&alpha).zip(&beta) {
            let r = p - center;
            *o = p + alpha * d + (beta * r.dot(d)) * r;
        }
    }
}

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
            *r2 = (rest[i as usize] - center).length_squared();
        }
        factors_block(e, &r2, &mut alpha, &mut beta);
        for ((&i, &alpha), &beta) in block.iter().zip(&alpha).zip(&beta) {
            let p = rest[i as usize];
            let r = p - center;
            out[i as usize - offset] = p + alpha * d + (beta * r.dot(d)) * r;
        }
    }
}

/// Runs `$f(args…)` compiled for AVX2 where the processor has it, else for the baseline target.
/// Both builds use the same IEEE operations (no FMA contraction), so their results are
/// bit-identical; AVX2 only doubles the vector width (and speeds up the stride-3 shuffles).
macro_rules! simd_dispatch {
    ($f:ident::<$e:ty>($($arg:expr),* $(,)?)) => {{
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                #[target_feature(enable = "avx2")]
                fn wide<E: Factors<f32>>(
                    e: &E, center: Vec3, d: Vec3, rest: &[Vec3], a: Args<'_>,
                ) {
                    match a {
                        Args::All(out) => displace_all(e, center, d, rest, out),
                        Args::Indexed(indices, out, offset) => {
                            displace_indexed(e, center, d, rest, indices, out, offset)
                        }
                    }
                }
                // SAFETY: the processor supports AVX2 (checked just above), the only
                // requirement of calling a function compiled for it.
                #[allow(unsafe_code)]
                unsafe {
                    wide::<$e>($($arg),*)
                };
            } else {
                narrow::<$e>($($arg),*)
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        narrow::<$e>($($arg),*)
    }};
}

/// The output side of one pass: every point, or the listed ones.
enum Args<'a> {
    All(&'a mut [Vec3]),
    Indexed(&'a [u32], &'a mut [Vec3], usize),
}

fn narrow<E: Factors<f32>>(e: &E, center: Vec3, d: Vec3, rest: &[Vec3], a: Args<'_>) {
    match a {
        Args::All(out) => displace_all(e, center, d, rest, out),
        Args::Indexed(indices, out, offset) => {
            displace_indexed(e, center, d, rest, indices, out, offset)
        }
    }
}

/// One block of work, at the widest vector width the processor has.
fn run<E: Factors<f32>>(e: &E, center: Vec3, d: Vec3, rest: &[Vec3], a: Args<'_>) {
    simd_dispatch!(wide::<E>(e, center, d, rest, a))
}

fn split_sparse<E: Factors<f32>>(
    e: &E,
    center: Vec3,
    d: Vec3,
    rest: &[Vec3],
    indices: &[u32],
    out: &mut [Vec3],
    offset: usize,
) {
    if indices.len() <= CHUNK {
        run(e, center, d, rest, Args::Indexed(indices, out, offset));
        return;
    }
    // Indices are strictly increasing, so the two halves write disjoint ranges of `out`.
    let mid = indices.len() / 2;
    let split = indices[mid] as usize - offset;
    let (lo, hi) = out.split_at_mut(split);
    let (left, right) = indices.split_at(mid);
    rayon::join(
        || split_sparse(e, center, d, rest, left, lo, offset),
        || split_sparse(e, center, d, rest, right, hi, offset + split),
    );
}

fn check_lengths(rest: &[Vec3], out: &[Vec3]) -> Result<(), ParamError> {
    if rest.len() != out.len() {
        return Err(ParamError::LengthMismatch {
            rest: rest.len(),
            out: out.len(),
        });
    }
    Ok(())
}

fn check_indices(indices: &[u32], len: usize) -> Result<(), ParamError> {
    if let Some(w) = indices.windows(2).find(|w| w[0] >= w[1]) {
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

impl GrabBrush {
    /// `out[i] = rest[i] + u(rest[i])` for every point, on this thread.
    pub fn deform(&self, rest: &[Vec3], out: &mut [Vec3]) -> Result<(), ParamError> {
        check_lengths(rest, out)?;
        let (c, d) = (self.center(), self.displacement());
        with_factors!(&self.shape().plan32, e => rest.chunks(CHUNK).zip(out.chunks_mut(CHUNK)).for_each(|(rest, out)| run(&e, c, d, rest, Args::All(out))));
        Ok(())
    }

    /// [`GrabBrush::deform`] on all rayon threads; identical results.
    pub fn deform_par(&self, rest: &[Vec3], out: &mut [Vec3]) -> Result<(), ParamError> {
        check_lengths(rest, out)?;
        let (c, d) = (self.center(), self.displacement());
        with_factors!(&self.shape().plan32, e => {
            rest.par_chunks(CHUNK)
                .zip(out.par_chunks_mut(CHUNK))
                .for_each(|(rest, out)| run(&e, c, d, rest, Args::All(out)))
        });
        Ok(())
    }

    /// `out[i] = rest[i] + u(rest[i])` for the listed points only (strictly increasing
    /// indices); the rest of `out` is left as it was.
    pub fn deform_sparse(
        &self,
        rest: &[Vec3],
        indices: &[u32],
        out: &mut [Vec3],
    ) -> Result<(), ParamError> {
        check_lengths(rest, out)?;
        check_indices(indices, rest.len())?;
        let (c, d) = (self.center(), self.displacement());
        with_factors!(&self.shape().plan32, e => indices.chunks(CHUNK).for_each(|block| run(&e, c, d, rest, Args::Indexed(block, out, 0))));
        Ok(())
    }

    /// [`GrabBrush::deform_sparse`] on all rayon threads; identical results.
    pub fn deform_sparse_par(
        &self,
        rest: &[Vec3],
        indices: &[u32],
        out: &mut [Vec3],
    ) -> Result<(), ParamError> {
        check_lengths(rest, out)?;
        check_indices(indices, rest.len())?;
        let (c, d) = (self.center(), self.displacement());
        with_factors!(&self.shape().plan32, e => split_sparse(&e, c, d, rest, indices, out, 0));
        Ok(())
    }
}

/// The memory-bound reference pass `out[i] = rest[i] + offset` (the benchmarks' floor).
pub fn translate(rest: &[Vec3], offset: Vec3, out: &mut [Vec3]) {
    for (o, &p) in out.iter_mut().zip(rest) {
        *o = p + offset;
    }
}

/// [`translate`] on all rayon threads.
pub fn translate_par(rest: &[Vec3], offset: Vec3, out: &mut [Vec3]) {
    rest.par_chunks(CHUNK)
        .zip(out.par_chunks_mut(CHUNK))
        .for_each(|(rest, out)| translate(rest, offset, out));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brush::with_factors;
    use crate::workload::{point_cloud, standard_brushes};

    /// The AVX2 build and the baseline build of a pass give the same bits.
    #[test]
    fn wide_and_narrow_builds_agree_bit_for_bit() {
        let rest = point_cloud(5_000);
        for case in standard_brushes() {
            let brush = &case.brush;
            let (c, d) = (brush.center(), brush.displacement());
            let mut wide = vec![Vec3::ZERO; rest.len()];
            let mut base = vec![Vec3::ONE; rest.len()];
            with_factors!(&brush.shape().plan32, e => {
                run(&e, c, d, &rest, Args::All(&mut wide));
                narrow(&e, c, d, &rest, Args::All(&mut base));
            });
            let bits = |v: &[Vec3]| {
                v.iter()
                    .flat_map(|p| p.to_array().map(f32::to_bits))
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&wide), bits(&base), "{}", case.name);
        }
    }
}
