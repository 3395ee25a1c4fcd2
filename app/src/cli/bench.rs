//! `kelvin-sculpt bench`: median time of one full pass of each brush over a deterministic point
//! cloud, against the floor of a memcpy of the same arrays (`copy`) and the stream
//! `out = rest + constant`, for one instruction-set tier (`--tier`).

use super::BadArguments;
use anyhow::{Context, Result};
use clap::Args;
use glam::Vec3;
use kelvinlets::workload::{ball_indices, point_cloud, standard_affine_brushes, standard_brushes};
use kelvinlets::{CHUNK, GrabBrush, GrabFlow, Tier, translate_par};
use rayon::prelude::*;
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Arguments of `bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Points in the cloud.
    #[arg(long, default_value_t = 1_000_000)]
    pub vertices: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// One JSON object per line instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Benchmark the document pipeline (import, BVH, pick, stroke, export) on this mesh;
    /// with `--mesh generated`, on a generated sphere of `--vertices` vertices; with
    /// `--mesh builtin`, on the window's default mesh.
    #[arg(long, conflicts_with = "render")]
    pub mesh: Option<PathBuf>,
    /// Benchmark the viewport's renderer instead: the mesh pass and its copy on the built-in
    /// mesh at 980×775 pixels, headless through wgpu (lavapipe where there is no GPU).
    #[arg(long)]
    pub render: bool,
    /// Frames timed per case of `--render` (after two untimed ones).
    #[arg(long, default_value_t = 25, requires = "render")]
    pub frames: usize,
    /// With `--mesh`: the fraction of the vertices the benchmarked stroke reaches (its
    /// preview's radius is set so), in (0, 1].
    #[arg(long, default_value_t = 0.1)]
    pub reach: f64,
    /// With `--mesh`: print each phase's own peak resident memory to stderr as it ends (the
    /// peak is reset before each phase; Linux only), to find where the run's peak is.
    #[arg(long, requires = "mesh")]
    pub memory_phases: bool,
    /// The instruction set the passes run: `best` is the widest this processor has; a
    /// narrower one measures, say, the AVX2 passes on an AVX-512 machine (the tiers give the
    /// same bits).
    #[arg(long, value_enum, default_value_t = TierArg::Best)]
    pub tier: TierArg,
}

/// `--tier`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TierArg {
    /// The build target's own instructions (x86-64: SSE2).
    Baseline,
    /// AVX2 with FMA.
    Avx2,
    /// AVX-512F.
    Avx512,
    /// The widest this processor runs.
    Best,
}

impl TierArg {
    fn tier(self) -> Tier {
        match self {
            TierArg::Baseline => Tier::Baseline,
            TierArg::Avx2 => Tier::Avx2,
            TierArg::Avx512 => Tier::Avx512,
            TierArg::Best => Tier::best(),
        }
    }
}

/// One measured case, as printed with `--json`.
#[derive(Debug, Clone, Serialize)]
pub struct Measurement {
    /// `stream`, a kernel name, `blended`, `triscale`, `sparse`, `blended_rk4_step`, or an
    /// affine brush (ℓ = 1.5): `twist`, `scale`, `pinch`.
    pub name: String,
    /// Worker threads.
    pub threads: usize,
    /// Points the pass evaluates (for `sparse`, the ~10% inside the brush ball).
    pub vertices: usize,
    /// Median wall time of one pass, milliseconds: the median over the rounds of each round's
    /// median.
    pub ms_median: f64,
    /// `ms_median` per evaluated point, nanoseconds.
    pub ns_per_vertex: f64,
    /// Time per point against `copy`'s in the same round, the median over the rounds.
    pub x_copy: f64,
    /// The instruction-set tier the passes ran (`baseline`, `avx2`, `avx512`; `copy` and
    /// `stream` are plain loops, the same whatever the tier).
    pub tier: &'static str,
}

/// Rounds of the table: every case runs once a round, in turn, so that a ratio compares
/// passes timed a few hundred milliseconds apart, not seconds apart on a host whose load
/// changes (measured on a shared 2-core VM: `copy` alone ranged 0.23–0.57 ms between runs).
const ROUNDS: usize = 9;

/// Each case's share of a round: at least 3 timed passes and about 40 ms.
const ROUND_SHARE: Duration = Duration::from_millis(40);

/// One pass of a case, writing its argument.
type PassFn<'a> = Box<dyn Fn(&mut [Vec3]) + Sync + 'a>;

/// One case of the table: its name, the points it evaluates, and one pass writing `out`.
struct Case<'a> {
    name: String,
    points: usize,
    pass: PassFn<'a>,
}

/// A [`Case`] of `pass`.
fn case<'a>(name: &str, points: usize, pass: impl Fn(&mut [Vec3]) + Sync + 'a) -> Case<'a> {
    Case {
        name: name.to_owned(),
        points,
        pass: Box::new(pass),
    }
}

/// The median of `v` (not empty).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// This round's median time of `pass`, milliseconds: one untimed pass (the caches and the
/// branch predictors were the previous case's), then at least 3 and about [`ROUND_SHARE`].
fn round_ms(pass: &dyn Fn(&mut [Vec3]), out: &mut [Vec3]) -> f64 {
    pass(out);
    let mut times = Vec::new();
    let start = Instant::now();
    while times.len() < 3 || (start.elapsed() < ROUND_SHARE && times.len() < 100) {
        let t = Instant::now();
        pass(out);
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    median(times)
}

/// Runs every case on a pool of `threads` workers, the cases in turn in each of [`ROUNDS`]
/// rounds.
pub fn measure(vertices: usize, threads: usize) -> Result<Vec<Measurement>> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("starting the worker threads")?;
    let rest = point_cloud(vertices);
    let mut out = vec![Vec3::ZERO; vertices];
    let tier = Tier::active().name();
    let brushes = standard_brushes();
    let blended = brushes
        .iter()
        .find(|c| c.name == "blended")
        .expect("the standard set has a blended brush")
        .brush
        .clone();
    let indices = ball_indices(&rest, blended.center(), 0.1);
    // The blended brush integrated as a flow (its drag in one RK4 sub-step per pass): four
    // field evaluations per point, against `blended`'s one.
    let flow = GrabFlow::new(
        blended.shape().clone(),
        blended.center(),
        blended.center() + blended.displacement(),
    )
    .and_then(|f| f.with_substeps(1))
    .expect("the standard brushes are valid flows");
    let rest = &rest;
    let mut cases = vec![
        // the floor: a memcpy of the same arrays, in the same chunks on the same threads
        case("copy", vertices, |out| {
            out.par_chunks_mut(CHUNK)
                .zip(rest.par_chunks(CHUNK))
                .for_each(|(o, r)| o.copy_from_slice(r))
        }),
        case("stream", vertices, |out| {
            translate_par(rest, Vec3::new(0.1, 0.2, 0.05), out)
        }),
    ];
    for c in brushes {
        let brush: GrabBrush = c.brush;
        cases.push(case(c.name, vertices, move |out| {
            brush
                .deform_par(rest, out)
                .expect("rest and out have one length")
        }));
    }
    let indices = &indices;
    cases.push(case("sparse", indices.len(), move |out| {
        blended
            .deform_sparse_par(rest, indices, out)
            .expect("ball indices are sorted and in range")
    }));
    cases.push(case("blended_rk4_step", vertices, move |out| {
        flow.deform_par(rest, out)
            .expect("rest and out have one length")
    }));
    // after `sparse` and `blended_rk4_step`, so that the earlier rows keep their positions
    for c in standard_affine_brushes() {
        let brush = c.brush;
        cases.push(case(c.name, vertices, move |out| {
            brush
                .deform_par(rest, out)
                .expect("rest and out have one length")
        }));
    }
    let rounds: Vec<Vec<f64>> = pool.install(|| {
        (0..ROUNDS)
            .map(|_| cases.iter().map(|c| round_ms(&*c.pass, &mut out)).collect())
            .collect()
    });
    let per_point = |round: &[f64], k: usize| round[k] / cases[k].points.max(1) as f64;
    Ok(cases
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let ms = median(rounds.iter().map(|r| r[k]).collect());
            Measurement {
                name: c.name.clone(),
                threads,
                vertices: c.points,
                ms_median: ms,
                ns_per_vertex: ms * 1e6 / c.points.max(1) as f64,
                x_copy: median(
                    rounds
                        .iter()
                        .map(|r| per_point(r, k) / per_point(r, 0))
                        .collect(),
                ),
                tier,
            }
        })
        .collect())
}

/// Prints the table (or JSON lines) to `out`.
pub fn run(args: &BenchArgs, out: &mut impl Write) -> Result<()> {
    if args.vertices == 0 {
        return Err(BadArguments("--vertices must be at least 1".into()).into());
    }
    if args.render {
        if args.frames == 0 {
            return Err(BadArguments("--frames must be at least 1".into()).into());
        }
        return super::render_bench::run(args.frames, out);
    }
    if let Some(mesh) = &args.mesh {
        let mesh = (mesh.as_os_str() != "generated").then_some(mesh.as_path());
        if !(args.reach > 0.0 && args.reach <= 1.0) {
            return Err(BadArguments(format!(
                "--reach {}: the fraction of the vertices a stroke reaches is in (0, 1]",
                args.reach
            ))
            .into());
        }
        Tier::force(Some(args.tier.tier()))
            .map_err(|e| BadArguments(format!("--tier {}: {e}", args.tier.tier().name())))?;
        return super::mesh_bench::run(
            mesh,
            args.vertices,
            args.reach,
            args.json,
            args.memory_phases,
            out,
        );
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = match args.threads {
        Some(0) => return Err(BadArguments("--threads must be at least 1".into()).into()),
        // more workers than logical cores take turns on them: the table would time the
        // scheduler's time slices, not the passes
        Some(t) if t > cores => {
            return Err(BadArguments(format!(
                "--threads {t}: this machine has {cores} logical cores, and more threads than \
                 cores measure the scheduler's time-slicing, not the passes (use 1 to {cores})"
            ))
            .into());
        }
        Some(t) => t,
        None => cores,
    };
    Tier::force(Some(args.tier.tier()))
        .map_err(|e| BadArguments(format!("--tier {}: {e}", args.tier.tier().name())))?;
    let results = measure(args.vertices, threads)?;
    if args.json {
        for m in &results {
            writeln!(out, "{}", serde_json::to_string(m)?)?;
        }
        return Ok(());
    }
    writeln!(
        out,
        "{} points, {threads} threads, {} passes; medians of {ROUNDS} rounds, each running every \
         pass in turn",
        args.vertices,
        Tier::active().name()
    )?;
    writeln!(
        out,
        "{:<18} {:>10} {:>10} {:>12} {:>10}",
        "pass", "points", "ms", "ns/point", "x copy"
    )?;
    for m in &results {
        writeln!(
            out,
            "{:<18} {:>10} {:>10.3} {:>12.3} {:>10.2}",
            m.name, m.vertices, m.ms_median, m.ns_per_vertex, m.x_copy
        )?;
    }
    let row = |name: &str| results.iter().find(|m| m.name == name);
    if let (Some(sparse), Some(blended)) = (row("sparse"), row("blended")) {
        writeln!(
            out,
            "sparse per listed point: {:.2}x the dense blended per point",
            sparse.x_copy / blended.x_copy
        )?;
    }
    Ok(())
}
