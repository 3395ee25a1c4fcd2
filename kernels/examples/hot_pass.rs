//! Runs one standard pass over and over on this thread, for a profiler to look at:
//! `cargo run --release -p kelvinlets --example hot_pass -- kelvinlet [seconds]`, then
//! `perf record`/`perf annotate` on the binary. Names as in `kelvin-sculpt bench`. A third
//! argument sets the number of points (default 1M; e.g. 20000, whose 480 kB stay in L2, times
//! the arithmetic without the memory).

use glam::Vec3;
use kelvinlets::workload::{ball_indices, point_cloud, standard_affine_brushes, standard_brushes};
use std::time::{Duration, Instant};

/// One pass over the point cloud into the given output.
type PassFn = Box<dyn FnMut(&mut [Vec3])>;

fn main() {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "kelvinlet".to_owned());
    let seconds: f64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(3.0);
    let points: usize = args
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let rest = point_cloud(points);
    let mut out = vec![Vec3::ZERO; rest.len()];
    // `sparse`: the blended brush over the points of a ball, as `bench`'s sparse row
    if name == "sparse" {
        let blended = standard_brushes().into_iter().find(|c| c.name == "blended");
        let brush = blended.expect("the standard set has a blended brush").brush;
        let indices = ball_indices(&rest, brush.center(), 0.1);
        let start = Instant::now();
        let mut runs = 0u32;
        while start.elapsed() < Duration::from_secs_f64(seconds) {
            brush
                .deform_sparse(&rest, &indices, &mut out)
                .expect("sorted indices");
            runs += 1;
        }
        let ns = start.elapsed().as_secs_f64() * 1e9 / f64::from(runs) / indices.len() as f64;
        println!(
            "sparse: {runs} passes over {} points, {ns:.3} ns a point",
            indices.len()
        );
        return;
    }
    let grab = standard_brushes().into_iter().find(|c| c.name == name);
    let affine = standard_affine_brushes()
        .into_iter()
        .find(|c| c.name == name);
    let mut pass: PassFn = match (grab, affine) {
        (Some(c), _) => Box::new(move |out| c.brush.deform(&rest, out).expect("same lengths")),
        (_, Some(c)) => Box::new(move |out| c.brush.deform(&rest, out).expect("same lengths")),
        _ => {
            eprintln!("no standard brush named {name}");
            std::process::exit(2);
        }
    };
    let start = Instant::now();
    let mut runs = 0u32;
    while start.elapsed() < Duration::from_secs_f64(seconds) {
        pass(&mut out);
        runs += 1;
    }
    let ns = start.elapsed().as_secs_f64() * 1e9 / f64::from(runs) / points as f64;
    println!("{name}: {runs} passes over {points} points, {ns:.3} ns a point on one thread");
}
