//! Moving points between the interleaved `x y z x y z …` arrays the passes read and write and
//! the coordinate blocks (`[x…], [y…], [z…]`) their vector loops compute on.
//!
//! The compiler's own de-interleaving of a `Vec3` loop is the cost that dominates the AVX2
//! grab passes: measured on a Zen 3 EPYC (one thread, 1M points), the plain Kelvinlet took
//! 2.1 ns a point as one loop over `Vec3`s, against 0.9 ns for the same arithmetic over three
//! separate coordinate arrays. An explicit 8-point transpose (six 128-bit loads, five
//! shuffles; the inverse the same) costs about a memcpy of the points. Transposes only move
//! bits, so a pass that goes through blocks gives exactly the bits of one that does not.

use crate::eval::BLOCK;
#[cfg(target_arch = "x86_64")]
use crate::lanes::F32x8;
use crate::lanes::{Lanes, V3};
use glam::Vec3;

/// A block of points as coordinate arrays.
pub(crate) type Coords = [[f32; BLOCK]; 3];

/// A per-point map `p ↦ f(p)`, for [`Layout::map`]. `point` must be `#[inline(always)]`, so
/// that it is compiled into the tier's build that calls it.
pub(crate) trait PointMap {
    /// Whether the AVX2 passes evaluate a group of 16 points as two interleaved 8-lane
    /// chains (points k and k + 8 in one loop body) rather than one after the other.
    /// Measured on Zen 3 (1M points, 2 threads, minimum of 8 × 40 passes): twist and scale
    /// 13% and 11% faster, pinch unchanged; the grab passes paired measured the same as
    /// unpaired (plain Kelvinlet 0.664 ms both), so they stay unpaired. (The dense twist,
    /// scale and pinch are pipelined now; the general affine form and the sparse affine
    /// passes are paired.)
    const PAIRED: bool = false;

    /// The image of one point.
    fn point(&self, p: Vec3) -> Vec3;

    /// Whether the map is also given in three stages over [`Lanes`] ([`PointMap::key`],
    /// [`PointMap::factors`], [`PointMap::finish`]), which the AVX2 dense passes run one
    /// after the other over a group of points, each as its own vector loop: `point(p)` must
    /// be `finish(p, factors(key(p)))` of one lane, operation for operation, so that every
    /// tier gives the same bits. Measured on Zen 3 (1M points, 2 threads, minimum of 5 × 200
    /// passes): in one loop, a point's whole evaluation is one chain from load to store, and
    /// the work after the division and square roots waits on them; staged, the grab passes
    /// took 7–22% less (the smooth Laplacians most).
    const STAGED: bool = false;

    /// Whether the AVX2 dense pass of a staged map runs its stages software-pipelined over
    /// [`F32x8`] lanes ([`map_pipelined`]) rather than as loops over a group of points.
    /// Which is faster depends on the map (see the grab's choice, `Factors::PIPELINED`).
    const PIPELINED: bool = false;

    /// The scalar the long-latency stage depends on (a squared distance), in each lane.
    fn key<L: Lanes<Scalar = f32>>(&self, _p: V3<L>) -> L {
        unreachable!("only a staged map has a key")
    }

    /// The middle stage: two factors from the key (the divisions and square roots).
    fn factors<L: Lanes<Scalar = f32>>(&self, _key: L) -> (L, L) {
        unreachable!("only a staged map has factors")
    }

    /// The last stage: the images of the points `p` from their keys and factors.
    fn finish<L: Lanes<Scalar = f32>>(&self, _p: V3<L>, _key: L, _f: (L, L)) -> V3<L> {
        unreachable!("only a staged map finishes")
    }
}

/// A staged map's stages composed, in each lane of `p`.
#[inline(always)]
pub(crate) fn staged<M: PointMap, L: Lanes<Scalar = f32>>(m: &M, p: V3<L>) -> V3<L> {
    let key = m.key(p);
    m.finish(p, key, m.factors(key))
}

/// How a tier's passes move points in and out of [`Coords`].
pub(crate) trait Layout {
    /// Whether the dense passes compute through coordinate blocks (split, evaluate, join)
    /// rather than in one loop over the interleaved points.
    const BLOCKS: bool;

    /// `rest` (at most [`BLOCK`] points) into the first `rest.len()` lanes of `p`.
    fn split(rest: &[Vec3], p: &mut Coords);

    /// The first `out.len()` (at most [`BLOCK`]) lanes of `o` into `out`.
    fn join(o: &Coords, out: &mut [Vec3]);

    /// `out[i] = m.point(rest[i])` for every point (one length), the way this layout moves
    /// points: one loop over `Vec3`s, or eight points at a time transposed into registers.
    fn map<M: PointMap>(m: &M, rest: &[Vec3], out: &mut [Vec3]);

    /// `out[i - offset] = m.point(rest[i])` for the listed points `i` (strictly increasing),
    /// the way this layout gathers and scatters them.
    fn map_indexed<M: PointMap>(
        m: &M,
        rest: &[Vec3],
        indices: &[u32],
        out: &mut [Vec3],
        offset: usize,
    );
}

/// Point by point: the baseline and AVX-512 builds, whose single loops over `Vec3`s the
/// compiler vectorises well (AVX-512 has two-source shuffles for the stride-3 loads).
pub(crate) struct Interleaved;

impl Layout for Interleaved {
    const BLOCKS: bool = false;

    #[inline(always)]
    fn split(rest: &[Vec3], p: &mut Coords) {
        for (k, q) in rest.iter().enumerate().take(BLOCK) {
            (p[0][k], p[1][k], p[2][k]) = (q.x, q.y, q.z);
        }
    }

    #[inline(always)]
    fn join(o: &Coords, out: &mut [Vec3]) {
        for (k, v) in out.iter_mut().enumerate().take(BLOCK) {
            *v = Vec3::new(o[0][k], o[1][k], o[2][k]);
        }
    }

    #[inline(always)]
    fn map<M: PointMap>(m: &M, rest: &[Vec3], out: &mut [Vec3]) {
        for (o, &p) in out.iter_mut().zip(rest) {
            *o = m.point(p);
        }
    }

    /// The listed points are gathered into coordinate arrays, so that the whole evaluation
    /// runs as one vector loop with no stride-3 shuffles; the scatter afterwards is three
    /// stores a point. The loop runs over the full block (its tail lanes hold earlier points,
    /// whose results are not stored), so it has no remainder.
    #[inline(always)]
    fn map_indexed<M: PointMap>(
        m: &M,
        rest: &[Vec3],
        indices: &[u32],
        out: &mut [Vec3],
        offset: usize,
    ) {
        let mut p = [[0.0f32; BLOCK]; 3];
        let mut o = [[0.0f32; BLOCK]; 3];
        for block in indices.chunks(BLOCK) {
            for (k, &i) in block.iter().enumerate() {
                let q = rest[i as usize];
                (p[0][k], p[1][k], p[2][k]) = (q.x, q.y, q.z);
            }
            for k in 0..BLOCK {
                let v = m.point(Vec3::new(p[0][k], p[1][k], p[2][k]));
                (o[0][k], o[1][k], o[2][k]) = (v.x, v.y, v.z);
            }
            for (k, &i) in block.iter().enumerate() {
                out[i as usize - offset] = Vec3::new(o[0][k], o[1][k], o[2][k]);
            }
        }
    }
}

/// Eight points at a time with AVX shuffles: the AVX2 build. Only instantiated inside
/// `eval::run_on`'s AVX2 entry point, which runs after checking that the processor has AVX2.
#[cfg(target_arch = "x86_64")]
pub(crate) struct Avx2Blocks;

#[cfg(target_arch = "x86_64")]
impl Layout for Avx2Blocks {
    const BLOCKS: bool = true;

    #[inline(always)]
    fn split(rest: &[Vec3], p: &mut Coords) {
        let groups = rest.len().min(BLOCK) / 8;
        for g in 0..groups {
            let points = &rest[8 * g..8 * g + 8];
            // SAFETY: this layout is used only by code compiled for AVX2 and run after the
            // processor was found to have it (see the type's doc); `points` holds 8 points.
            #[allow(unsafe_code)]
            let [x, y, z] = unsafe { avx2::split8(points) };
            p[0][8 * g..8 * g + 8].copy_from_slice(&x);
            p[1][8 * g..8 * g + 8].copy_from_slice(&y);
            p[2][8 * g..8 * g + 8].copy_from_slice(&z);
        }
        Interleaved::split_from(rest, p, 8 * groups);
    }

    #[inline(always)]
    fn join(o: &Coords, out: &mut [Vec3]) {
        let groups = out.len().min(BLOCK) / 8;
        for g in 0..groups {
            // SAFETY: as in `split`; `out[8g..8g + 8]` holds 8 points.
            #[allow(unsafe_code)]
            unsafe {
                avx2::join8(lanes8(o, g), &mut out[8 * g..8 * g + 8])
            };
        }
        Interleaved::join_from(o, out, 8 * groups);
    }

    /// Eight points at a time from transpose to transpose: split into x, y, z lanes,
    /// evaluated as vector loops over a group of points ([`G`], [`STAGED_GROUP`]) or
    /// software-pipelined in registers ([`PointMap::PIPELINED`]), joined and stored. The
    /// coordinate blocks of `split`/`join` cost three stores and three loads of 8 lanes each
    /// way per 8 points, a fifth of the plain Kelvinlet's time when measured, so the lanes
    /// stay in registers. A tail shorter than a group is padded with copies of its first
    /// point, whose results are not stored.
    #[inline(always)]
    fn map<M: PointMap>(m: &M, rest: &[Vec3], out: &mut [Vec3]) {
        if M::STAGED && M::PIPELINED {
            map_pipelined(m, rest, out)
        } else if M::STAGED {
            map_groups::<M, STAGED_GROUP>(m, rest, out)
        } else {
            map_groups::<M, G>(m, rest, out)
        }
    }

    /// Sixteen listed points at a time, gathered straight into x, y, z lanes (one 128-bit
    /// load a point and a 4×4 transpose per half register), evaluated as the dense group is,
    /// and scattered from the lanes (an 8-byte and a 4-byte store a point): no coordinate
    /// arrays in memory in between. A tail of fewer than 16 is padded with its first index,
    /// whose results are stored once. Measured (as above): the blended sparse pass 13%
    /// faster than through coordinate arrays. The points [`PREFETCH_AHEAD`] indices ahead are
    /// prefetched. Nor is a staged map staged here: in groups of 16 or 64, the sparse pass
    /// measured 10–40% slower.
    #[inline(always)]
    fn map_indexed<M: PointMap>(
        m: &M,
        rest: &[Vec3],
        indices: &[u32],
        out: &mut [Vec3],
        offset: usize,
    ) {
        #[inline(always)]
        fn group<M: PointMap>(
            m: &M,
            rest: &[Vec3],
            idx: &[u32; G],
            out: &mut [Vec3],
            offset: usize,
            stored: usize,
        ) {
            let mut p = [[0.0f32; G]; 3];
            for h in 0..G / 8 {
                let half: &[u32; 8] = idx[8 * h..8 * h + 8].try_into().expect("8 indices");
                // SAFETY: this layout is used only by code compiled for AVX2 and run after
                // the processor was found to have it (see the type's doc); `gather8` checks
                // every index against `rest`.
                #[allow(unsafe_code)]
                let c = unsafe { avx2::gather8(rest, half) };
                for (p, c) in p.iter_mut().zip(c) {
                    p[8 * h..8 * h + 8].copy_from_slice(&c);
                }
            }
            let o = eval_group::<M, G, false>(m, &p);
            for h in 0..G / 8 {
                let half: &[u32; 8] = idx[8 * h..8 * h + 8].try_into().expect("8 indices");
                let count = stored.saturating_sub(8 * h).min(8);
                // SAFETY: as above; `scatter8` checks every index it stores against `out`.
                #[allow(unsafe_code)]
                unsafe {
                    avx2::scatter8(lanes8(&o, h), out, half, offset, count)
                };
            }
        }
        let mut chunks = indices.chunks_exact(G);
        for (g, c) in chunks.by_ref().enumerate() {
            let ahead = indices.get(G * g + PREFETCH_AHEAD..).unwrap_or_default();
            for &i in ahead.iter().take(G) {
                avx2::prefetch(rest, i);
            }
            let idx: &[u32; G] = c.try_into().expect("chunks of G");
            group(m, rest, idx, out, offset, G);
        }
        let r = chunks.remainder();
        if let Some(&first) = r.first() {
            let mut idx = [first; G];
            idx[..r.len()].copy_from_slice(r);
            group(m, rest, &idx, out, offset, r.len());
        }
    }
}

/// [`Avx2Blocks::map`] in groups of `N` points (a multiple of 8).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn map_groups<M: PointMap, const N: usize>(m: &M, rest: &[Vec3], out: &mut [Vec3]) {
    #[inline(always)]
    fn group<M: PointMap, const N: usize>(m: &M, rest: &[Vec3], out: &mut [Vec3]) {
        let mut p = [[0.0f32; N]; 3];
        for h in 0..N / 8 {
            // SAFETY: this layout is used only by code compiled for AVX2 and run after the
            // processor was found to have it (see the type's doc); `rest` holds N points.
            #[allow(unsafe_code)]
            let c = unsafe { avx2::split8(&rest[8 * h..8 * h + 8]) };
            for (p, c) in p.iter_mut().zip(c) {
                p[8 * h..8 * h + 8].copy_from_slice(&c);
            }
        }
        let o = eval_group::<M, N, true>(m, &p);
        for h in 0..N / 8 {
            // SAFETY: as above; `out` holds N points.
            #[allow(unsafe_code)]
            unsafe {
                avx2::join8(lanes8(&o, h), &mut out[8 * h..8 * h + 8])
            };
        }
    }
    let n = rest.len().min(out.len());
    let (rest, out) = (&rest[..n], &mut out[..n]);
    let mut rc = rest.chunks_exact(N);
    let mut oc = out.chunks_exact_mut(N);
    for (r, o) in rc.by_ref().zip(oc.by_ref()) {
        group::<M, N>(m, r, o);
    }
    let (r, o) = (rc.remainder(), oc.into_remainder());
    if let Some(&first) = r.first() {
        let mut pad = [first; N];
        pad[..r.len()].copy_from_slice(r);
        let mut res = [Vec3::ZERO; N];
        group::<M, N>(m, &pad, &mut res);
        o.copy_from_slice(&res[..r.len()]);
    }
}

/// Groups of 8 points in flight between a staged map's stages in [`map_pipelined`]: the
/// factors of group `j - FACTOR_LAG` and the finish of group `j - FINISH_LAG` are computed
/// beside the key of group `j`.
#[cfg(target_arch = "x86_64")]
const FACTOR_LAG: usize = 2;
#[cfg(target_arch = "x86_64")]
const FINISH_LAG: usize = 5;
/// Ring slots: a group's lanes are kept from its key to its finish.
#[cfg(target_arch = "x86_64")]
const RING: usize = 8;

/// [`Avx2Blocks::map`] of a staged map, software-pipelined: each iteration splits and keys
/// one group of 8 points, takes the factors (the division and square roots) of the group
/// keyed [`FACTOR_LAG`] iterations before, and finishes and joins the group keyed
/// [`FINISH_LAG`] before. In program order every operation's inputs were computed an
/// iteration or more earlier, so they are ready when it is dispatched; one group's stages one
/// after the other fill the processor's floating-point scheduler with operations waiting on
/// the division and square roots. A tail of fewer than 8 points is padded with its first.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn map_pipelined<M: PointMap>(m: &M, rest: &[Vec3], out: &mut [Vec3]) {
    let n = rest.len().min(out.len());
    let groups = n / 8;
    let lanes = |points: &[Vec3]| -> V3<F32x8> {
        // SAFETY: this layout is used only by code compiled for AVX2 and run after the
        // processor was found to have it (see the type's doc); `points` holds 8 points.
        #[allow(unsafe_code)]
        let [x, y, z] = unsafe { avx2::split8(points) }.map(F32x8::from_array);
        V3::new(x, y, z)
    };
    let store = |v: V3<F32x8>, out: &mut [Vec3]| {
        // SAFETY: as above; `out` holds 8 points.
        #[allow(unsafe_code)]
        unsafe {
            avx2::join8_overlapped([v.x, v.y, v.z].map(F32x8::to_array), out)
        }
    };
    let mut points = [V3::new(F32x8::ZERO, F32x8::ZERO, F32x8::ZERO); RING];
    let mut keys = [F32x8::ZERO; RING];
    let mut factors = [(F32x8::ZERO, F32x8::ZERO); RING];
    for j in 0..groups + FINISH_LAG {
        if j < groups {
            let p = lanes(&rest[8 * j..8 * j + 8]);
            points[j % RING] = p;
            keys[j % RING] = m.key(p);
        }
        if let Some(f) = j.checked_sub(FACTOR_LAG).filter(|&f| f < groups) {
            factors[f % RING] = m.factors(keys[f % RING]);
        }
        if let Some(f) = j.checked_sub(FINISH_LAG) {
            let s = f % RING;
            store(
                m.finish(points[s], keys[s], factors[s]),
                &mut out[8 * f..8 * f + 8],
            );
        }
    }
    let (r, o) = (&rest[8 * groups..n], &mut out[8 * groups..n]);
    if let Some(&first) = r.first() {
        let mut pad = [first; 8];
        pad[..r.len()].copy_from_slice(r);
        let mut res = [Vec3::ZERO; 8];
        store(staged(m, lanes(&pad)), &mut res);
        o.copy_from_slice(&res[..r.len()]);
    }
}

/// Lanes `8h..8h + 8` of each coordinate of a group.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn lanes8<const N: usize>(o: &[[f32; N]; 3], h: usize) -> [[f32; 8]; 3] {
    o.map(|c| {
        let mut v = [0.0; 8];
        v.copy_from_slice(&c[8 * h..8 * h + 8]);
        v
    })
}

/// How far ahead of the group it evaluates the AVX2 sparse pass prefetches the listed points
/// (three groups). Measured on Zen 3 (the bench's ball, one thread, 1M points, 7 alternated
/// rounds, per listed point): none 10.5–10.9 ns minimum (11.8–11.9 median), 16 ahead 8.7,
/// 32 ahead 7.3–7.7, 48 ahead 7.0 (8.4 median), 64 and 128 ahead 8.1–8.5; prefetching the
/// output points as well made no clear difference. The ball's points are about every tenth
/// of the cloud's, 120 bytes apart on average: nearly each is a cache line of its own.
#[cfg(target_arch = "x86_64")]
const PREFETCH_AHEAD: usize = 48;

/// Points per group of the AVX2 passes of an unstaged map: two transposes. With 8, the
/// evaluation loop is too short for the loop vectoriser, and the straight-line code left to
/// the SLP vectoriser mixed scalar and 128-bit lanes (measured: the plain Kelvinlet 2.5x
/// slower).
#[cfg(target_arch = "x86_64")]
const G: usize = 16;

/// Points per group of a staged map's dense pass: each stage a vector loop of eight 8-lane
/// iterations (measured: 32 and 128 slower).
#[cfg(target_arch = "x86_64")]
const STAGED_GROUP: usize = 64;

/// `m` at the `N` points whose coordinates are the lanes of `p`: as three vector loops, one a
/// stage ([`PointMap::STAGED`], when `STAGE`), or as one (see [`PointMap::PAIRED`] for its
/// two forms).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::needless_range_loop)] // k indexes three coordinate arrays in step
fn eval_group<M: PointMap, const N: usize, const STAGE: bool>(
    m: &M,
    p: &[[f32; N]; 3],
) -> [[f32; N]; 3] {
    let mut o = [[0.0f32; N]; 3];
    let at = |k: usize| Vec3::new(p[0][k], p[1][k], p[2][k]);
    if STAGE && M::STAGED {
        let mut key = [0.0f32; N];
        for (k, key) in key.iter_mut().enumerate() {
            *key = m.key(V3::from(at(k)));
        }
        let (mut fa, mut fb) = ([0.0f32; N], [0.0f32; N]);
        for k in 0..N {
            (fa[k], fb[k]) = m.factors(key[k]);
        }
        for k in 0..N {
            let v = m.finish(V3::from(at(k)), key[k], (fa[k], fb[k]));
            (o[0][k], o[1][k], o[2][k]) = (v.x, v.y, v.z);
        }
    } else if M::PAIRED {
        // Points k and k + N/2 in one iteration: vectorised 8 wide, the loop body holds two
        // independent chains that the scheduler interleaves.
        for k in 0..N / 2 {
            let (j, l) = (k, k + N / 2);
            let (v, w) = (m.point(at(j)), m.point(at(l)));
            (o[0][j], o[1][j], o[2][j]) = (v.x, v.y, v.z);
            (o[0][l], o[1][l], o[2][l]) = (w.x, w.y, w.z);
        }
    } else {
        for k in 0..N {
            let v = m.point(at(k));
            (o[0][k], o[1][k], o[2][k]) = (v.x, v.y, v.z);
        }
    }
    o
}

impl Interleaved {
    /// [`Layout::split`] of the points from `start` on.
    #[inline(always)]
    fn split_from(rest: &[Vec3], p: &mut Coords, start: usize) {
        for k in start..rest.len().min(BLOCK) {
            let q = rest[k];
            (p[0][k], p[1][k], p[2][k]) = (q.x, q.y, q.z);
        }
    }

    /// [`Layout::join`] of the points from `start` on.
    #[inline(always)]
    fn join_from(o: &Coords, out: &mut [Vec3], start: usize) {
        for k in start..out.len().min(BLOCK) {
            out[k] = Vec3::new(o[0][k], o[1][k], o[2][k]);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx2 {
    use glam::Vec3;
    use std::arch::x86_64::*;

    /// Eight interleaved points as x, y and z lanes. With the 24 floats in 128-bit quarters
    /// q0…q5, the 256-bit registers (q0|q3), (q1|q4), (q2|q5) hold in each half the same
    /// pattern x y z x | y z x y | z x y z of four points, which three in-lane shuffles sort.
    ///
    /// # Safety
    /// The processor must support AVX.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) unsafe fn split8(points: &[Vec3]) -> [[f32; 8]; 3] {
        assert_eq!(points.len(), 8);
        let m = points.as_ptr().cast::<f32>();
        // SAFETY: `points` is 8 `Vec3`s, 24 contiguous floats; every load lies inside them.
        unsafe {
            // (q0|q3), (q1|q4), (q2|q5) from five overlapping 256-bit loads and three blends:
            // no lane permute, which on Zen 3 takes a port the multiply-adds need (measured,
            // 1M points, 2 threads, 2 × 4 alternated runs: the pinch 4% faster, the other
            // passes 1–3% or unchanged; inserting 128-bit loads measured slower still)
            let l0 = _mm256_loadu_ps(m);
            let l1 = _mm256_loadu_ps(m.add(8));
            let l2 = _mm256_loadu_ps(m.add(16));
            let m03 = _mm256_blend_ps::<0b1111_0000>(l0, l1);
            let m14 = _mm256_blend_ps::<0b1111_0000>(
                _mm256_loadu_ps(m.add(4)),
                _mm256_loadu_ps(m.add(12)),
            );
            let m25 = _mm256_blend_ps::<0b1111_0000>(l1, l2);
            let xy = _mm256_shuffle_ps::<0b10_01_11_10>(m14, m25);
            let yz = _mm256_shuffle_ps::<0b01_00_10_01>(m03, m14);
            let x = _mm256_shuffle_ps::<0b10_00_11_00>(m03, xy);
            let y = _mm256_shuffle_ps::<0b11_01_10_00>(yz, xy);
            let z = _mm256_shuffle_ps::<0b11_00_11_01>(yz, m25);
            let lanes = |v: __m256| -> [f32; 8] { std::mem::transmute(v) };
            [lanes(x), lanes(y), lanes(z)]
        }
    }

    /// Points `rest[idx[k]]` as x, y and z lanes k. Each point is one 128-bit load (its
    /// fourth float, the next point's x, is unused; the last point of `rest` is read from a
    /// copy, so no load leaves the slice), and the four points of each 128-bit half are
    /// transposed in-lane.
    ///
    /// # Safety
    /// The processor must support AVX. Panics if an index is out of range.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) unsafe fn gather8(rest: &[Vec3], idx: &[u32; 8]) -> [[f32; 8]; 3] {
        let last = rest.len().checked_sub(1).expect("points to gather");
        let tail = rest[last].extend(0.0).to_array();
        let load = |k: usize| -> __m128 {
            let i = idx[k] as usize;
            assert!(i <= last, "index {i} out of range");
            let p = if i < last {
                rest[i..].as_ptr().cast::<f32>()
            } else {
                tail.as_ptr()
            };
            // SAFETY: for i < last, rest[i] and rest[i + 1] are 6 contiguous floats from `p`;
            // else `p` is `tail`'s 4 floats.
            unsafe { _mm_loadu_ps(p) }
        };
        let half = |a: usize| -> __m256 {
            _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(load(a)), load(a + 4))
        };
        let (a, b, c, d) = (half(0), half(1), half(2), half(3));
        // (x0 y0 z0 _ | x4 y4 z4 _), … : unpack pairs, then pick the halves of each pair.
        let ab_lo = _mm256_unpacklo_ps(a, b);
        let cd_lo = _mm256_unpacklo_ps(c, d);
        let ab_hi = _mm256_unpackhi_ps(a, b);
        let cd_hi = _mm256_unpackhi_ps(c, d);
        let x = _mm256_shuffle_ps::<0b01_00_01_00>(ab_lo, cd_lo);
        let y = _mm256_shuffle_ps::<0b11_10_11_10>(ab_lo, cd_lo);
        let z = _mm256_shuffle_ps::<0b01_00_01_00>(ab_hi, cd_hi);
        // SAFETY: `__m256` and `[f32; 8]` have the same size; every bit pattern is valid.
        let lanes = |v: __m256| -> [f32; 8] { unsafe { std::mem::transmute(v) } };
        [lanes(x), lanes(y), lanes(z)]
    }

    /// The inverse of [`gather8`] for the first `stored` lanes: point k of the x, y, z lanes
    /// into `out[idx[k] - offset]`, as an 8-byte and a 4-byte store.
    ///
    /// # Safety
    /// The processor must support AVX. Panics if an index is out of range.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) unsafe fn scatter8(
        c: [[f32; 8]; 3],
        out: &mut [Vec3],
        idx: &[u32; 8],
        offset: usize,
        stored: usize,
    ) {
        // SAFETY: each array is 8 floats, which `_mm256_loadu_ps` reads.
        let [x, y, z] = c.map(|v| unsafe { _mm256_loadu_ps(v.as_ptr()) });
        let xy_lo = _mm256_unpacklo_ps(x, y);
        let xy_hi = _mm256_unpackhi_ps(x, y);
        let zz_lo = _mm256_unpacklo_ps(z, z);
        let zz_hi = _mm256_unpackhi_ps(z, z);
        // Register k holds (x y z z) of points k and k + 4 in its two halves.
        let p = [
            _mm256_shuffle_ps::<0b01_00_01_00>(xy_lo, zz_lo),
            _mm256_shuffle_ps::<0b11_10_11_10>(xy_lo, zz_lo),
            _mm256_shuffle_ps::<0b01_00_01_00>(xy_hi, zz_hi),
            _mm256_shuffle_ps::<0b11_10_11_10>(xy_hi, zz_hi),
        ];
        for k in 0..stored.min(8) {
            let v = if k < 4 {
                _mm256_castps256_ps128(p[k])
            } else {
                _mm256_extractf128_ps::<1>(p[k - 4])
            };
            let o: &mut Vec3 = &mut out[idx[k] as usize - offset];
            let d = (o as *mut Vec3).cast::<f32>();
            // SAFETY: `o` is one `Vec3`, 3 floats: the 8-byte store (which needs no
            // alignment) writes its x and y, the 4-byte one its z.
            unsafe {
                _mm_storel_epi64(d.cast::<__m128i>(), _mm_castps_si128(v));
                _mm_store_ss(d.add(2), _mm_movehl_ps(v, v));
            }
        }
    }

    /// Asks for the cache line of `rest[i]` ahead of its load (a hint: no load happens, and
    /// an index past the end is harmless).
    #[inline(always)]
    pub(super) fn prefetch(rest: &[Vec3], i: u32) {
        let p = rest.as_ptr().wrapping_add(i as usize).cast::<i8>();
        // SAFETY: a prefetch reads nothing and cannot fault, whatever the address; SSE, which
        // it needs, is in every x86-64 processor.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(p) }
    }

    /// The x, y and z lanes of 8 points shuffled, within each 128-bit half, into registers
    /// k = 0, 1, 2 holding the output's 16-byte pieces k (low half) and k + 3 (high half).
    ///
    /// # Safety
    /// The processor must support AVX.
    #[target_feature(enable = "avx")]
    #[inline]
    unsafe fn interleaved(c: [[f32; 8]; 3]) -> [__m256; 3] {
        // SAFETY: each array is 8 floats, which `_mm256_loadu_ps` reads.
        let [x, y, z] = c.map(|v| unsafe { _mm256_loadu_ps(v.as_ptr()) });
        let xy = _mm256_shuffle_ps::<0b10_00_10_00>(x, y);
        let yz = _mm256_shuffle_ps::<0b11_01_11_01>(y, z);
        let zx = _mm256_shuffle_ps::<0b11_01_10_00>(z, x);
        [
            _mm256_shuffle_ps::<0b10_00_10_00>(xy, zx),
            _mm256_shuffle_ps::<0b11_01_10_00>(yz, xy),
            _mm256_shuffle_ps::<0b11_01_11_01>(zx, yz),
        ]
    }

    /// The inverse of [`split8`]: x, y and z lanes into eight interleaved points.
    ///
    /// # Safety
    /// The processor must support AVX.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) unsafe fn join8(c: [[f32; 8]; 3], out: &mut [Vec3]) {
        assert_eq!(out.len(), 8);
        let d = out.as_mut_ptr().cast::<f32>();
        // SAFETY: `out` is 8 `Vec3`s, 24 contiguous floats; every store lies inside them.
        unsafe {
            for (k, v) in interleaved(c).into_iter().enumerate() {
                _mm_storeu_ps(d.add(4 * k), _mm256_castps256_ps128(v));
                _mm_storeu_ps(d.add(4 * k + 12), _mm256_extractf128_ps::<1>(v));
            }
        }
    }

    /// [`join8`] with overlapping stores instead of its lane-crossing extracts: the same bits.
    /// Measured on Zen 3 (1M points, 2 threads, 4 alternated runs): the pipelined passes
    /// 3–4% faster with it (the plain Kelvinlet, the pinch), the staged loops 4.6–5.4%
    /// slower, so only the pipelined passes use it.
    ///
    /// # Safety
    /// The processor must support AVX.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) unsafe fn join8_overlapped(c: [[f32; 8]; 3], out: &mut [Vec3]) {
        assert_eq!(out.len(), 8);
        let d = out.as_mut_ptr().cast::<f32>();
        // SAFETY: `out` is 8 `Vec3`s, 24 contiguous floats; every store lies inside them.
        unsafe {
            let [m03, m14, m25] = interleaved(c);
            // Each 256-bit store puts its high half in place and its low half where a later 128-bit
            // store overwrites it: no lane-crossing extract, whose port the multiply-adds need
            // (Zen 3: 8 of them beside 16 multiply-adds cost ~5 cycles, 8 in-lane shuffles ~1).
            _mm256_storeu_ps(d.add(16), m25);
            _mm256_storeu_ps(d.add(12), m14);
            _mm256_storeu_ps(d.add(8), m03);
            _mm_storeu_ps(d, _mm256_castps256_ps128(m03));
            _mm_storeu_ps(d.add(4), _mm256_castps256_ps128(m14));
            _mm_storeu_ps(d.add(8), _mm256_castps256_ps128(m25));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(n: usize) -> Vec<Vec3> {
        (0..n)
            .map(|i| Vec3::new(i as f32, 1000.0 + i as f32, -(i as f32) - 0.5))
            .collect()
    }

    /// Every layout puts point k's coordinates in lane k and back, for every block length.
    #[test]
    fn layouts_split_and_join_every_length() {
        for n in 0..=BLOCK {
            let rest = points(n);
            let mut p = [[f32::NAN; BLOCK]; 3];
            Interleaved::split(&rest, &mut p);
            for (k, q) in rest.iter().enumerate() {
                assert_eq!([p[0][k], p[1][k], p[2][k]], q.to_array(), "n {n} lane {k}");
            }
            let mut out = vec![Vec3::ZERO; n];
            Interleaved::join(&p, &mut out);
            assert_eq!(out, rest);
            #[cfg(target_arch = "x86_64")]
            if crate::Tier::Avx2.supported() {
                let mut wide = [[f32::NAN; BLOCK]; 3];
                Avx2Blocks::split(&rest, &mut wide);
                let lanes = |c: &Coords| c.map(|v| v.map(f32::to_bits)[..n].to_vec());
                assert_eq!(lanes(&wide), lanes(&p), "n {n}");
                let mut out = vec![Vec3::ONE; n];
                Avx2Blocks::join(&p, &mut out);
                assert_eq!(out, rest, "n {n}");
            }
        }
    }

    /// The two AVX2 joins write the same 24 floats, and nothing beside them.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn overlapped_join_is_the_join() {
        if !crate::Tier::Avx2.supported() {
            return; // no AVX2 code to test on this processor
        }
        let lanes: [[f32; 8]; 3] =
            std::array::from_fn(|c| std::array::from_fn(|k| (100 * c + k) as f32 + 0.25));
        let guard = Vec3::splat(-7.0);
        let (mut a, mut b) = ([guard; 10], [guard; 10]);
        // SAFETY: AVX2 (so AVX) was found above; each slice is 8 points.
        #[allow(unsafe_code)]
        unsafe {
            avx2::join8(lanes, &mut a[1..9]);
            avx2::join8_overlapped(lanes, &mut b[1..9]);
        }
        let bits = |v: &[Vec3]| {
            v.iter()
                .map(|p| p.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&a), bits(&b));
        assert_eq!((b[0], b[9]), (guard, guard));
        for k in 0..8 {
            assert_eq!(b[k + 1].to_array(), [0, 1, 2].map(|c| lanes[c][k]));
        }
    }
}
