/*
 * A hand-written AVX2 + FMA plain Kelvinlet grab in C, the independent reference for what
 * the AVX2 pass of `kelvin-sculpt bench` (row `kelvinlet`) can reach on a processor: the same
 * operations per point (r = p - c, |r|^2 and r.d as fused multiply-adds, one division, one
 * square root, alpha and beta, p + alpha d + (beta r.d) r), on one thread, in these layouts:
 *
 *   soa  the coordinates in three separate arrays: no transposes, the arithmetic alone;
 *   aos  interleaved x y z points, as the app's positions are: 8 points a group, split into
 *        x, y, z lanes and joined back by shuffles, as `kernels/src/layout.rs` does;
 *   aos_piped  the same operations and bits, software-pipelined across groups (see
 *        `pass_aos_piped`; checked against aos before the timing), with the transposes of
 *        the app's pipelined pass (`split8_blend`, `join8_overlapped`);
 *   soa_in_piped  coordinate arrays in, interleaved points out, pipelined the same way.
 *
 * Measured on a Zen 3 EPYC (one thread, 20K points, 4 runs, the brush read through a volatile
 * so that it is not folded into the code): aos_piped 0.90-0.94 ns a point, aos 1.18-1.25,
 * soa_in_piped 0.75-0.85, soa 0.63-0.86; `hot_pass` (the mean over a second, not the
 * minimum) 1.01-1.11 for the Rust pass. (Before the brush was read through a volatile, the
 * compiler dropped the subtractions of its zero centre, and the pipelined form measured
 * 0.75-0.80 with these transposes, 0.91-0.98 with a lane permute and extracts.) Interleaved
 * points top out at about 0.9 ns here, coordinate arrays at about 0.65.
 *
 * Build and run (not part of the Rust build; needs gcc or clang):
 *   cc -O3 -mavx2 -mfma kernels/benches/c_reference/kelvinlet_avx2.c -o /tmp/kelvinlet_c
 *   /tmp/kelvinlet_c 20000      # 20K points: in L2, the arithmetic only
 *   /tmp/kelvinlet_c 1000000    # the bench's cloud
 * It prints the minimum over 20 repetitions, in ns per point, for each layout; compare it with
 * `cargo run --release -p kelvinlets --example hot_pass -- kelvinlet 1 20000` (one thread too).
 */
#include <immintrin.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

typedef struct { __m256 x, y, z; } lanes3;

/* The brush: centre c, drag d, 1/eps^2, the R^2 clamp, and the plain Kelvinlet's
 * coefficients (alpha = q (a0 + a1 q^2), beta = b1 q^3, in the app's Horner form). */
typedef struct { __m256 cx, cy, cz, dx, dy, dz, inv_eps2, limit, one, a0, a1, b1; } brush;

/* The three stages of one group of 8 points: the key (1 + x) from the points, the factors
 * from the key (the division and the square root), the moved points from both. */
typedef struct { __m256 alpha, beta; } factors;

static inline __attribute__((always_inline)) __m256 key(const brush *b, lanes3 p) {
    __m256 rx = _mm256_sub_ps(p.x, b->cx), ry = _mm256_sub_ps(p.y, b->cy),
           rz = _mm256_sub_ps(p.z, b->cz);
    __m256 r2 = _mm256_fmadd_ps(rx, rx, _mm256_fmadd_ps(ry, ry, _mm256_mul_ps(rz, rz)));
    __m256 x = _mm256_min_ps(b->limit, _mm256_mul_ps(r2, b->inv_eps2));
    return _mm256_add_ps(b->one, x);
}

static inline __attribute__((always_inline)) factors factors_of(const brush *b, __m256 sum) {
    __m256 q2 = _mm256_div_ps(b->one, sum);
    __m256 q = _mm256_mul_ps(_mm256_sqrt_ps(sum), q2);
    factors f = {_mm256_mul_ps(q, _mm256_fmadd_ps(q2, b->a1, b->a0)),
                 _mm256_mul_ps(b->b1, _mm256_mul_ps(q, q2))};
    return f;
}

static inline __attribute__((always_inline)) lanes3 finish(const brush *b, lanes3 p, factors f) {
    __m256 rx = _mm256_sub_ps(p.x, b->cx), ry = _mm256_sub_ps(p.y, b->cy),
           rz = _mm256_sub_ps(p.z, b->cz);
    __m256 rd = _mm256_fmadd_ps(rx, b->dx, _mm256_fmadd_ps(ry, b->dy, _mm256_mul_ps(rz, b->dz)));
    __m256 k = _mm256_mul_ps(f.beta, rd);
    lanes3 o = {
        _mm256_fmadd_ps(k, rx, _mm256_fmadd_ps(f.alpha, b->dx, p.x)),
        _mm256_fmadd_ps(k, ry, _mm256_fmadd_ps(f.alpha, b->dy, p.y)),
        _mm256_fmadd_ps(k, rz, _mm256_fmadd_ps(f.alpha, b->dz, p.z)),
    };
    return o;
}

static inline __attribute__((always_inline)) lanes3 moved(const brush *b, lanes3 p) {
    return finish(b, p, factors_of(b, key(b, p)));
}

static void pass_soa(const brush *b, const float *px, const float *py, const float *pz,
                     float *ox, float *oy, float *oz, long n) {
    for (long i = 0; i < n; i += 8) {
        lanes3 p = {_mm256_loadu_ps(px + i), _mm256_loadu_ps(py + i), _mm256_loadu_ps(pz + i)};
        lanes3 o = moved(b, p);
        _mm256_storeu_ps(ox + i, o.x);
        _mm256_storeu_ps(oy + i, o.y);
        _mm256_storeu_ps(oz + i, o.z);
    }
}

#define SHUF(a, b, i) _mm256_shuffle_ps(a, b, i)

/* (q0|q3), (q1|q4), (q2|q5) into x, y, z, and back: the in-lane shuffles both splits and both
 * joins share */
static inline __attribute__((always_inline)) lanes3 deinterleave(__m256 m03, __m256 m14,
                                                                __m256 m25) {
    __m256 xy = SHUF(m14, m25, 0x9e), yz = SHUF(m03, m14, 0x49);
    lanes3 p = {SHUF(m03, xy, 0x8c), SHUF(yz, xy, 0xd8), SHUF(yz, m25, 0xcd)};
    return p;
}

static inline __attribute__((always_inline)) lanes3 interleave(lanes3 o) {
    __m256 oxy = SHUF(o.x, o.y, 0x88), oyz = SHUF(o.y, o.z, 0xdd), ozx = SHUF(o.z, o.x, 0xd8);
    lanes3 m = {SHUF(oxy, ozx, 0x88), SHUF(oyz, oxy, 0xd8), SHUF(ozx, oyz, 0xdd)};
    return m; /* (q0|q3), (q1|q4), (q2|q5) in x, y, z */
}

static inline __attribute__((always_inline)) lanes3 split8(const float *m) {
    /* (q0|q1), (q2|q3), (q4|q5) into (q0|q3), (q1|q4), (q2|q5) */
    __m256 l0 = _mm256_loadu_ps(m), l1 = _mm256_loadu_ps(m + 8), l2 = _mm256_loadu_ps(m + 16);
    return deinterleave(_mm256_blend_ps(l0, l1, 0xF0), _mm256_permute2f128_ps(l0, l2, 0x21),
                        _mm256_blend_ps(l1, l2, 0xF0));
}

static inline __attribute__((always_inline)) void join8(lanes3 o, float *d) {
    lanes3 m = interleave(o);
    _mm256_storeu_ps(d, _mm256_permute2f128_ps(m.x, m.y, 0x20));
    _mm256_storeu_ps(d + 8, _mm256_blend_ps(m.z, m.x, 0xF0));
    _mm256_storeu_ps(d + 16, _mm256_permute2f128_ps(m.y, m.z, 0x31));
}

/* The pipelined pass's transposes, as `kernels/src/layout.rs`'s: (q1|q4) from two overlapping
 * loads and a blend instead of a lane permute, and the join's three registers stored whole,
 * each high half in place and each low half where a later 128-bit store overwrites it,
 * instead of lane-crossing permutes or extracts (on Zen 3 those take a port the
 * multiply-adds need). */
static inline __attribute__((always_inline)) lanes3 split8_blend(const float *m) {
    __m256 l0 = _mm256_loadu_ps(m), l1 = _mm256_loadu_ps(m + 8), l2 = _mm256_loadu_ps(m + 16);
    return deinterleave(_mm256_blend_ps(l0, l1, 0xF0),
                        _mm256_blend_ps(_mm256_loadu_ps(m + 4), _mm256_loadu_ps(m + 12), 0xF0),
                        _mm256_blend_ps(l1, l2, 0xF0));
}

static inline __attribute__((always_inline)) void join8_overlapped(lanes3 o, float *d) {
    lanes3 m = interleave(o);
    _mm256_storeu_ps(d + 16, m.z);
    _mm256_storeu_ps(d + 12, m.y);
    _mm256_storeu_ps(d + 8, m.x);
    _mm_storeu_ps(d, _mm256_castps256_ps128(m.x));
    _mm_storeu_ps(d + 4, _mm256_castps256_ps128(m.y));
    _mm_storeu_ps(d + 8, _mm256_castps256_ps128(m.z));
}

static void pass_aos(const brush *b, const float *rest, float *out, long n) {
    for (long i = 0; i < n; i += 8) join8(moved(b, split8(rest + 3 * i)), out + 3 * i);
}

/* aos software-pipelined: each iteration keys group j, takes the factors of group j - 2 and
 * finishes group j - 5 (the groups kept in a ring), so that in program order every
 * operation's inputs are an iteration or more old, not waiting on the division and root. */
enum { FACTOR_LAG = 2, FINISH_LAG = 5, RING = 8 };

static void pass_aos_piped(const brush *b, const float *rest, float *out, long n) {
    lanes3 pts[RING];
    __m256 keys[RING];
    factors fs[RING];
    long groups = n / 8;
    for (long j = 0; j < groups + FINISH_LAG; j++) {
        if (j < groups) {
            pts[j % RING] = split8_blend(rest + 24 * j);
            keys[j % RING] = key(b, pts[j % RING]);
        }
        long f = j - FACTOR_LAG;
        if (f >= 0 && f < groups) fs[f % RING] = factors_of(b, keys[f % RING]);
        long g = j - FINISH_LAG;
        if (g >= 0) join8_overlapped(finish(b, pts[g % RING], fs[g % RING]), out + 24 * g);
    }
}

/* Coordinate arrays in, interleaved points out (a rest pose kept as arrays, the moved points as
 * the renderer takes them), pipelined as aos_piped: what keeping only the stroke's rest pose
 * as arrays would leave of the transposes' cost. */
static void pass_soa_in_piped(const brush *b, const float *px, const float *py, const float *pz,
                              float *out, long n) {
    lanes3 pts[RING];
    __m256 keys[RING];
    factors fs[RING];
    long groups = n / 8;
    for (long j = 0; j < groups + FINISH_LAG; j++) {
        if (j < groups) {
            lanes3 p = {_mm256_loadu_ps(px + 8 * j), _mm256_loadu_ps(py + 8 * j),
                        _mm256_loadu_ps(pz + 8 * j)};
            pts[j % RING] = p;
            keys[j % RING] = key(b, p);
        }
        long f = j - FACTOR_LAG;
        if (f >= 0 && f < groups) fs[f % RING] = factors_of(b, keys[f % RING]);
        long g = j - FINISH_LAG;
        if (g >= 0) join8_overlapped(finish(b, pts[g % RING], fs[g % RING]), out + 24 * g);
    }
}

int main(int argc, char **argv) {
    long n = argc > 1 ? atol(argv[1]) : 20000;
    n = (n + 7) / 8 * 8;
    float *buf = aligned_alloc(64, sizeof(float) * (size_t)n * 6);
    if (!buf) return 1;
    for (long i = 0; i < n * 6; i++) buf[i] = (float)(i % 997) * 0.002f - 1.0f;
    /* read through a volatile, so that the compiler cannot fold the brush into the passes
     * (with a centre known to be 0 it dropped the subtractions), as the app's cannot */
    static volatile float params[12] = {0.0f, 0.0f, 0.0f, 0.1f, 0.2f, 0.05f,
                                        100.0f, 1e30f, 1.0f, 0.6f, 0.2f, 0.3f};
#define P(i) _mm256_set1_ps(params[i])
    brush b = {P(0), P(1), P(2), P(3), P(4), P(5), P(6), P(7), P(8), P(9), P(10), P(11)};
#undef P
    /* the pipelined pass computes what the plain one does, bit for bit */
    float *check = aligned_alloc(64, sizeof(float) * (size_t)n * 6);
    if (!check) return 1;
    pass_aos(&b, buf, check, n);
    pass_aos_piped(&b, buf, check + 3 * n, n);
    if (memcmp(check, check + 3 * n, sizeof(float) * (size_t)n * 3) != 0) {
        fprintf(stderr, "aos_piped differs from aos\n");
        return 1;
    }
    free(check);
    const char *names[4] = {"soa", "aos", "aos_piped", "soa_in_piped"};
    for (int layout = 0; layout < 4; layout++) {
        double best = 1e30;
        long reps = 20000000 / n + 1;
        for (int r = 0; r < 20; r++) {
            double t = now();
            for (long k = 0; k < reps; k++) {
                if (layout == 0)
                    pass_soa(&b, buf, buf + n, buf + 2 * n, buf + 3 * n, buf + 4 * n, buf + 5 * n, n);
                else if (layout == 1)
                    pass_aos(&b, buf, buf + 3 * n, n);
                else if (layout == 2)
                    pass_aos_piped(&b, buf, buf + 3 * n, n);
                else
                    pass_soa_in_piped(&b, buf, buf + n, buf + 2 * n, buf + 3 * n, n);
            }
            double e = (now() - t) / reps / n * 1e9;
            if (e < best) best = e;
        }
        printf("%s: %.3f ns a point (minimum of 20, one thread, %ld points)\n", names[layout], best, n);
    }
    free(buf);
    return 0;
}
