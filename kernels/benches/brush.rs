//! criterion benchmarks of one full pass over 1M points: the memory-stream floor, every
//! single-kernel grab, the blended and tri-scale grabs, a sparse pass at 10% coverage, and the
//! twist, scale and pinch brushes (ℓ = 1.5).
//! `cargo bench -p kelvinlets`; the app's `kelvin-sculpt bench` measures the same cases.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use kelvinlets::workload::{ball_indices, point_cloud, standard_affine_brushes, standard_brushes};
use kelvinlets::{translate, translate_par};
use std::hint::black_box;

const N: usize = 1_000_000;

fn passes(c: &mut Criterion) {
    let rest = point_cloud(N);
    let mut out = vec![Vec3::ZERO; N];
    let mut group = c.benchmark_group("pass");
    group.throughput(Throughput::Elements(N as u64));
    group.sample_size(30);
    let offset = Vec3::new(0.1, 0.2, 0.05);
    group.bench_function(format!("stream/seq/{N}"), |b| {
        b.iter(|| translate(black_box(&rest), offset, &mut out))
    });
    group.bench_function(format!("stream/par/{N}"), |b| {
        b.iter(|| translate_par(black_box(&rest), offset, &mut out))
    });
    for case in standard_brushes() {
        let brush = &case.brush;
        group.bench_function(format!("{}/seq/{N}", case.name), |b| {
            b.iter(|| {
                brush
                    .deform(black_box(&rest), &mut out)
                    .expect("lengths match")
            })
        });
        group.bench_function(format!("{}/par/{N}", case.name), |b| {
            b.iter(|| {
                brush
                    .deform_par(black_box(&rest), &mut out)
                    .expect("lengths match")
            })
        });
    }
    for case in standard_affine_brushes() {
        let brush = &case.brush;
        group.bench_function(format!("{}/seq/{N}", case.name), |b| {
            b.iter(|| {
                brush
                    .deform(black_box(&rest), &mut out)
                    .expect("lengths match")
            })
        });
        group.bench_function(format!("{}/par/{N}", case.name), |b| {
            b.iter(|| {
                brush
                    .deform_par(black_box(&rest), &mut out)
                    .expect("lengths match")
            })
        });
    }
    let blended = &standard_brushes()[6].brush;
    let indices = ball_indices(&rest, blended.center(), 0.1);
    group.throughput(Throughput::Elements(indices.len() as u64));
    group.bench_function(format!("sparse/par/{N}"), |b| {
        b.iter(|| {
            blended
                .deform_sparse_par(black_box(&rest), &indices, &mut out)
                .expect("indices are sorted")
        })
    });
    group.finish();
}

criterion_group!(benches, passes);
criterion_main!(benches);
