/*
 * The sparse pass in two layouts, in C: the plain Kelvinlet grab (the operations of
 * `kelvinlet_avx2.c`, one point at a time) at the listed points of the bench's ball (the points
 * of `kelvinlets::workload::point_cloud` within the radius holding 10% of them), each listed
 * point prefetched 48 indices ahead, as `kernels/src/layout.rs` prefetches:
 *
 *   aos  interleaved x y z points (one 12-byte load and store a listed point);
 *   soa  three coordinate arrays (three 4-byte loads and stores, three prefetches).
 *
 * Whether storing positions as coordinate arrays would cost the sparse pass (three scattered
 * cache lines a point instead of one). Measured on a Zen 3 EPYC (one thread, 1M points,
 * 100,029 listed, 3 runs of 5 rounds of the minimum of 30): aos 7.9-9.4 ns, soa 7.1-8.0 ns a
 * listed point: not slower, if anything faster; the app's AVX2 sparse pass takes 8.7-15 on the
 * same host (`cargo run --release -p kelvinlets --example hot_pass -- sparse 1`), no faster
 * than this scalar code: the pass is bound by its scattered lines, not by its arithmetic.
 *
 * Build and run (not part of the Rust build; needs gcc or clang):
 *   cc -O3 -mavx2 -mfma kernels/benches/c_reference/sparse_layouts.c -o /tmp/sparse_c -lm
 *   /tmp/sparse_c
 */
#include <immintrin.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

/* Centre, drag, 1/eps^2, the R^2 clamp and the plain Kelvinlet's coefficients. */
typedef struct { float cx, cy, cz, dx, dy, dz, inv_eps2, limit, a0, a1, b1; } brush;

static inline void moved(const brush *b, float px, float py, float pz, float *o) {
    float rx = px - b->cx, ry = py - b->cy, rz = pz - b->cz;
    float r2 = fmaf(rx, rx, fmaf(ry, ry, rz * rz));
    float sum = 1.0f + fminf(r2 * b->inv_eps2, b->limit);
    float q2 = 1.0f / sum, q = sqrtf(sum) * q2;
    float alpha = q * fmaf(q2, b->a1, b->a0), beta = b->b1 * (q * q2);
    float k = beta * fmaf(rx, b->dx, fmaf(ry, b->dy, rz * b->dz));
    o[0] = fmaf(k, rx, fmaf(alpha, b->dx, px));
    o[1] = fmaf(k, ry, fmaf(alpha, b->dy, py));
    o[2] = fmaf(k, rz, fmaf(alpha, b->dz, pz));
}

enum { AHEAD = 48 };

static void sparse_aos(const brush *b, const float *rest, float *out, const unsigned *idx, long m) {
    for (long j = 0; j < m; j++) {
        if (j + AHEAD < m) _mm_prefetch((const char *)(rest + 3 * (long)idx[j + AHEAD]), _MM_HINT_T0);
        long i = idx[j];
        moved(b, rest[3 * i], rest[3 * i + 1], rest[3 * i + 2], out + 3 * i);
    }
}

static void sparse_soa(const brush *b, float *const c[3], float *const o[3], const unsigned *idx,
                       long m) {
    for (long j = 0; j < m; j++) {
        if (j + AHEAD < m) {
            long a = idx[j + AHEAD];
            for (int k = 0; k < 3; k++) _mm_prefetch((const char *)(c[k] + a), _MM_HINT_T0);
        }
        long i = idx[j];
        float v[3];
        moved(b, c[0][i], c[1][i], c[2][i], v);
        for (int k = 0; k < 3; k++) o[k][i] = v[k];
    }
}

int main(void) {
    const long n = 1000000;
    /* Roberts' R3 sequence, as `point_cloud` */
    const double alpha[3] = {0.8191725133961644, 0.6710436067037892, 0.5497004779019703};
    float *rest = malloc(sizeof(float) * 3 * n), *out = calloc(3 * n, sizeof(float));
    float *c[3], *o[3];
    for (int k = 0; k < 3; k++) {
        c[k] = malloc(sizeof(float) * n);
        o[k] = calloc(n, sizeof(float));
    }
    unsigned *idx = malloc(sizeof(unsigned) * n);
    if (!rest || !out || !idx) return 1;
    double radius = cbrt(0.1 * 8.0 * 3.0 / (4.0 * M_PI));
    long m = 0;
    for (long i = 0; i < n; i++) {
        double r2 = 0.0;
        for (int k = 0; k < 3; k++) {
            float v = (float)(fmod((i + 0.5) * alpha[k], 1.0) * 2.0 - 1.0);
            rest[3 * i + k] = c[k][i] = v;
            r2 += (double)v * v;
        }
        if (r2 <= radius * radius) idx[m++] = (unsigned)i;
    }
    brush b = {0.0f, 0.0f, 0.0f, 0.1f, 0.2f, 0.05f, 100.0f, 1e30f, 0.6f, 0.2f, 0.3f};
    for (int round = 0; round < 5; round++) {
        double best_aos = 1e30, best_soa = 1e30;
        for (int r = 0; r < 30; r++) {
            double t = now();
            sparse_aos(&b, rest, out, idx, m);
            double e = now() - t;
            if (e < best_aos) best_aos = e;
            t = now();
            sparse_soa(&b, c, o, idx, m);
            e = now() - t;
            if (e < best_soa) best_soa = e;
        }
        printf("%ld listed: aos %.2f ns, soa %.2f ns a listed point (minimum of 30, one thread)\n",
               m, best_aos / m * 1e9, best_soa / m * 1e9);
    }
    /* both layouts computed the same points */
    for (long j = 0; j < m; j++)
        for (int k = 0; k < 3; k++)
            if (out[3 * (long)idx[j] + k] != o[k][idx[j]]) {
                fprintf(stderr, "the layouts differ at point %u\n", idx[j]);
                return 1;
            }
    return 0;
}
