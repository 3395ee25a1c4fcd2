//! Times the brush passes of `kelvin-sculpt bench` as the minimum and the median of many
//! single passes (1M points, 2 threads), at one tier: on a noisy host the minimum of a
//! CPU-bound pass is the steadier number for comparing two builds.
//!
//! `cargo run --release -p kelvinlets --example passes -- [avx2|baseline|...] [passes] [row]`

use glam::Vec3;
use kelvinlets::workload::{ball_indices, point_cloud, standard_affine_brushes, standard_brushes};
use kelvinlets::{CHUNK, Tier, translate_par};
use rayon::prelude::*;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let tier = match args.get(1).map(String::as_str) {
        Some("baseline") => Some(Tier::Baseline),
        Some("avx2") => Some(Tier::Avx2),
        Some("avx512") => Some(Tier::Avx512),
        _ => None,
    };
    Tier::force(tier).expect("a tier this processor has");
    let passes: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(200);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("two threads");
    let n = 1_000_000;
    let rest = point_cloud(n);
    let mut out = vec![Vec3::ZERO; n];
    // An optional third argument times only the rows of that name (for a profiler).
    let only = args.get(3).cloned();
    let time = |name: &str, points: usize, f: &mut dyn FnMut()| {
        if only.as_deref().is_some_and(|o| o != name) {
            return;
        }
        f();
        let mut t: Vec<f64> = (0..passes)
            .map(|_| {
                let s = Instant::now();
                f();
                s.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        t.sort_by(f64::total_cmp);
        println!(
            "{name:18} {points:8} min {:.3} med {:.3}",
            t[0],
            t[t.len() / 2]
        );
    };
    pool.install(|| {
        time("copy", n, &mut || {
            out.par_chunks_mut(CHUNK)
                .zip(rest.par_chunks(CHUNK))
                .for_each(|(o, r)| o.copy_from_slice(r))
        });
        time("stream", n, &mut || {
            translate_par(&rest, Vec3::new(0.1, 0.2, 0.05), &mut out)
        });
        let cases = standard_brushes();
        for c in &cases {
            time(c.name, n, &mut || {
                c.brush
                    .deform_par(&rest, &mut out)
                    .expect("the standard cases are valid")
            });
        }
        let blended = &cases
            .iter()
            .find(|c| c.name == "blended")
            .expect("the standard cases are valid")
            .brush;
        let idx = ball_indices(&rest, blended.center(), 0.1);
        time("sparse", idx.len(), &mut || {
            blended
                .deform_sparse_par(&rest, &idx, &mut out)
                .expect("the standard cases are valid")
        });
        for c in standard_affine_brushes() {
            time(c.name, n, &mut || {
                c.brush
                    .deform_par(&rest, &mut out)
                    .expect("the standard cases are valid")
            });
        }
    });
}
