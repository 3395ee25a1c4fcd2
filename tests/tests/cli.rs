//! The `profile` and `bench` subcommands, run as a user runs them.

use kelvin_e2e::{run, stderr, stdout};

fn rows(csv: &str) -> Vec<Vec<f64>> {
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().expect("a number")).collect())
        .collect()
}

#[test]
fn profile_prints_the_default_range_with_the_papers_normalisation() {
    let out = run(&[
        "profile",
        "--kernel",
        "kelvinlet",
        "--eps",
        "2",
        "--nu",
        "0.25",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    assert_eq!(text.lines().next(), Some("r,A,B,P"));
    let rows = rows(&text);
    assert_eq!(rows.len(), 1001);
    assert_eq!(rows[0][0], 0.0);
    assert_eq!(rows[1000][0], 20.0, "r runs to 10ε inclusive");
    // μ = 1: a = 1/(4π), b = a/(4(1−ν)); P(0) = (3a − 2b)/(2ε), eq. (6)
    let a = 1.0 / (4.0 * std::f64::consts::PI);
    let b = a / 3.0;
    assert!((rows[0][3] - (3.0 * a - 2.0 * b) / 4.0).abs() < 1e-15);
    // P(x) of eq. (5) at every sample
    for row in &rows {
        let (x, p) = (row[0], row[3]);
        let xe = (x * x + 4.0).sqrt();
        let expect = a / xe + a * 4.0 / (2.0 * xe.powi(3)) - b * 4.0 / xe.powi(3);
        assert!(
            (p - expect).abs() < 1e-15,
            "P({x}) = {p}, eq. (5) gives {expect}"
        );
    }
}

#[test]
fn profile_in_f32_agrees_with_f64_and_cusps_report_infinite_b_at_the_origin() {
    let args = |p: &'static str| {
        run(&[
            "profile",
            "--kernel",
            "cusp_bilaplacian",
            "--eps",
            "1",
            "--nu",
            "0.5",
            "--samples",
            "101",
            "--precision",
            p,
        ])
    };
    let (f64_out, f32_out) = (args("f64"), args("f32"));
    assert!(f64_out.status.success() && f32_out.status.success());
    let (a, b) = (rows(&stdout(&f64_out)), rows(&stdout(&f32_out)));
    assert_eq!(a[0][2], f64::INFINITY);
    assert_eq!(b[0][2], f64::INFINITY);
    let p0 = a[0][3];
    for (x, y) in a.iter().zip(&b) {
        assert!(
            (x[3] - y[3]).abs() <= 1e-6 * p0,
            "r={}: {} vs {}",
            x[0],
            x[3],
            y[3]
        );
    }
}

#[test]
fn profile_2d_kernels_and_custom_range() {
    let out = run(&[
        "profile",
        "--kernel",
        "cusp_laplacian",
        "--dim",
        "2",
        "--eps",
        "0.5",
        "--nu",
        "0",
        "--mu",
        "3",
        "--r-max",
        "4",
        "--samples",
        "9",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let rows = rows(&stdout(&out));
    assert_eq!(rows.len(), 9);
    assert_eq!(rows[8][0], 4.0);
    // A(0) = 24(a − b)/ε² for the 2D cusped Laplacian (sign-corrected eq. 25)
    let a = 1.0 / (12.0 * std::f64::consts::PI);
    let b = a / 4.0;
    assert!((rows[0][1] - 24.0 * (a - b) / 0.25).abs() < 1e-13);
}

#[test]
fn bad_profile_arguments_exit_with_status_2_and_say_why() {
    for (args, needle) in [
        (
            &["profile", "--kernel", "blob", "--eps", "1", "--nu", "0.3"][..],
            "unknown kernel 'blob'",
        ),
        (
            &["profile", "--kernel", "cusp", "--eps", "-1", "--nu", "0.3"],
            "brush scale ε",
        ),
        (
            &["profile", "--kernel", "cusp", "--eps", "1", "--nu", "0.6"],
            "Poisson ratio",
        ),
        (
            &[
                "profile", "--kernel", "cusp", "--eps", "1", "--nu", "0.3", "--mu", "0",
            ],
            "shear modulus",
        ),
        (
            &[
                "profile", "--kernel", "cusp", "--eps", "1", "--nu", "0.3", "--dim", "4",
            ],
            "--dim",
        ),
        (&["profile", "--kernel", "cusp", "--nu", "0.3"], "--eps"),
        (
            &[
                "profile",
                "--kernel",
                "cusp",
                "--eps",
                "1",
                "--nu",
                "0.3",
                "--precision",
                "f16",
            ],
            "f16",
        ),
        (
            &["profile", "--kernel", "cusp", "--eps", "nan", "--nu", "0.3"],
            "brush scale ε",
        ),
    ] {
        let out = run(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(needle), "{args:?}: {}", stderr(&out));
        assert!(stdout(&out).is_empty(), "{args:?} printed data");
    }
}

#[test]
fn bench_json_has_every_case() {
    let out = run(&["bench", "--vertices", "20000", "--threads", "2", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let lines: Vec<serde_json::Value> = stdout(&out)
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect();
    let names: Vec<&str> = lines
        .iter()
        .map(|v| v["name"].as_str().expect("a name"))
        .collect();
    assert_eq!(
        names,
        [
            "copy",
            "stream",
            "kelvinlet",
            "laplacian",
            "bilaplacian",
            "cusp",
            "cusp_laplacian",
            "cusp_bilaplacian",
            "blended",
            "triscale",
            "sparse",
            "blended_rk4_step",
            "twist",
            "scale",
            "pinch"
        ]
    );
    for v in &lines {
        assert_eq!(v["threads"], 2);
        assert!(
            ["baseline", "avx2", "avx512"].contains(&v["tier"].as_str().expect("a tier")),
            "{v}"
        );
        let ms = v["ms_median"].as_f64().expect("ms");
        let ns = v["ns_per_vertex"].as_f64().expect("ns");
        let n = v["vertices"].as_f64().expect("vertices");
        assert!(ms > 0.0 && (ns - ms * 1e6 / n).abs() < 1e-6 * ns);
        let ratio = v["x_copy"].as_f64().expect("a ratio to copy");
        assert!(ratio.is_finite() && ratio > 0.0, "{v}");
    }
    // each round's copy against itself
    assert_eq!(lines[0]["x_copy"], 1.0);
    assert_eq!(lines[0]["vertices"], 20000);
    let sparse = lines[10]["vertices"].as_u64().expect("count");
    assert!(
        (1800..2200).contains(&sparse),
        "about 10% of the points: {sparse}"
    );
}

#[test]
fn bench_table_and_bad_arguments() {
    let out = run(&["bench", "--vertices", "5000"]);
    assert!(out.status.success());
    assert!(stdout(&out).contains("x copy"));
    assert!(
        stdout(&out).contains("sparse per listed point: "),
        "{}",
        stdout(&out)
    );
    // every tier this processor runs can be chosen, and the JSON says which ran
    let out = run(&[
        "bench",
        "--vertices",
        "2000",
        "--tier",
        "baseline",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stdout(&out)
            .lines()
            .all(|l| l.contains(r#""tier":"baseline""#)),
        "{}",
        stdout(&out)
    );
    let out = run(&["bench", "--vertices", "1000", "--tier", "sse9"]);
    assert_eq!(out.status.code(), Some(2));
    let out = run(&["bench", "--vertices", "0"]);
    assert_eq!(out.status.code(), Some(2));
    let out = run(&["bench", "--threads", "0"]);
    assert_eq!(out.status.code(), Some(2));
    // more threads than cores would time the scheduler: refused, saying so
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let too_many = (cores + 1).to_string();
    for t in ["1000", too_many.as_str()] {
        let out = run(&["bench", "--vertices", "1000", "--threads", t]);
        assert_eq!(out.status.code(), Some(2), "--threads {t}");
        assert!(stderr(&out).contains("logical cores"), "{}", stderr(&out));
    }
}

/// The pipeline benchmark runs on a small generated sphere and reports every step, the
/// window's per-frame CPU work included.
#[test]
fn mesh_bench_reports_every_step() {
    let out = run(&["bench", "--mesh", "generated", "--vertices", "4000"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    for step in [
        "import",
        "bvh build",
        "pick (one ray)",
        "stroke update (deform+normals)",
        "upload runs (copy)",
        "stroke begin (region, tree)",
        "stroke begin (region, scan)",
        "stroke start (touched draws)",
        "full layout+faces (dense undo)",
        "frame CPU (update+upload)",
        "stroke end (refit+history)",
        "layout after, on its worker",
        "press mid-layout, UI waits",
        "undo (+refit)",
        "redo (+refit)",
        "export",
    ] {
        let line = text
            .lines()
            .find(|l| l.starts_with(step))
            .unwrap_or_else(|| panic!("no '{step}' row in:\n{text}"));
        let ms: f64 = line[step.len()..].trim().parse().expect("a number of ms");
        assert!(ms.is_finite() && ms >= 0.0, "{line}");
    }
}

/// The renderer benchmark draws the built-in mesh headless; dropping back faces on the CPU
/// draws fewer triangles than the mesh has, the GPU-only case all of them, and the wireframe
/// only the edges of what is kept.
#[test]
fn render_bench_reports_every_case() {
    let out = run(&["bench", "--render", "--frames", "1"]);
    if !out.status.success() && stderr(&out).contains("no wgpu adapter") {
        assert!(
            std::env::var("KELVIN_REQUIRE_TOOLS").as_deref() != Ok("1"),
            "a wgpu adapter is required (KELVIN_REQUIRE_TOOLS=1): {}",
            stderr(&out)
        );
        println!("skipped: no wgpu adapter (apt-get install mesa-vulkan-drivers)");
        return;
    }
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    let row = |case: &str| -> (usize, usize) {
        let line = text
            .lines()
            .find(|l| l.starts_with(case) && l[case.len()..].starts_with("  "))
            .unwrap_or_else(|| panic!("no '{case}' row in:\n{text}"));
        let fields: Vec<&str> = line[case.len()..].split_whitespace().collect();
        let triangles = fields[0].parse().expect("a triangle count");
        let edges = fields[1].parse().expect("an edge count");
        let ms: f64 = fields[2].parse().expect("a number of ms");
        assert!(ms.is_finite() && ms > 0.0, "{line}");
        (triangles, edges)
    };
    let all = row("mesh, back faces culled by the GPU only").0;
    let front = row("mesh").0;
    // Spot's 5,856 triangles, × 4 (Loop) × 3 × 3 (√3), and 4 more for each of the 2 × 288
    // UV-seam edges the second √3 step splits in three
    assert_eq!(
        all,
        5_856 * 36 + 4 * 2 * 288,
        "the built-in mesh's triangles"
    );
    assert!(
        front > all / 4 && front < all * 3 / 4,
        "{front} of {all} drawn"
    );
    assert_eq!(row("heat map"), (front, 0));
    // a closed mesh has 3/2 edges per triangle; the kept part, a little more (its rim)
    let (triangles, edges) = row("wireframe");
    assert_eq!(triangles, front);
    assert!(
        edges > front * 3 / 2 && edges < all * 3 / 2,
        "{edges} edges"
    );
}

/// `profile … | head`: when the reader closes the pipe early the command stops quietly, with
/// status 0, as filters do.
#[test]
fn profile_into_a_closed_pipe_ends_quietly() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let mut child = Command::new(kelvin_e2e::binary())
        .args(["profile", "--kernel", "cusp", "--eps", "1", "--nu", "0.4"])
        .args(["--samples", "200000"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    let mut first = String::new();
    let stdout = child.stdout.take().expect("piped");
    BufReader::new(stdout)
        .read_line(&mut first)
        .expect("a header line");
    assert_eq!(first.trim(), "r,A,B,P");
    // the reader is dropped here, mid-output: the next write fails with a broken pipe
    let out = child.wait_with_output().expect("it ends");
    assert!(
        out.status.success(),
        "status {:?}: {}",
        out.status,
        stderr(&out)
    );
    assert_eq!(stderr(&out), "", "no message for a closed pipe");
}

/// `bench --mesh … --json` prints one object per step with its median, the stroke variants
/// with the vertices they reached, and the peak resident memory; `--reach` sets how many
/// vertices the stroke reaches, and a fraction outside (0, 1] is refused.
#[test]
fn mesh_bench_json_reach_and_peak_memory() {
    let reached = |reach: &str| {
        let out = run(&[
            "bench",
            "--mesh",
            "generated",
            "--vertices",
            "4000",
            "--json",
            "--reach",
            reach,
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let lines: Vec<serde_json::Value> = stdout(&out)
            .lines()
            .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
            .collect();
        let steps: Vec<&str> = lines
            .iter()
            .map(|v| v["step"].as_str().expect("a step"))
            .collect();
        for step in [
            "import",
            "bvh build",
            "frame CPU (update+upload)",
            "undo (+refit)",
            "export",
        ] {
            assert!(steps.contains(&step), "{steps:?}");
        }
        for v in &lines[..lines.len() - 1] {
            assert!(v["ms_median"].as_f64().expect("ms") >= 0.0, "{v}");
        }
        let peak = lines.last().expect("lines");
        assert_eq!(peak["step"], "peak_rss");
        assert!(peak["bytes"].as_u64().expect("bytes") > 1 << 20);
        lines
            .iter()
            .find(|v| v["step"] == "update, plain")
            .and_then(|v| v["vertices_reached"].as_u64())
            .expect("the plain stroke's reach")
    };
    let (tenth, half) = (reached("0.1"), reached("0.5"));
    assert!((300..=500).contains(&tenth), "{tenth}");
    assert!((1800..=2200).contains(&half), "{half}");
    let out = run(&[
        "bench",
        "--mesh",
        "generated",
        "--vertices",
        "4000",
        "--reach",
        "1.5",
    ]);
    assert_eq!(out.status.code(), Some(2));
}

/// `figure` renders through wgpu; where no adapter exists the output says so (and with
/// `KELVIN_REQUIRE_TOOLS=1` that is a failure).
fn figure_ran(out: &std::process::Output) -> bool {
    if !out.status.success() && stderr(out).contains("no wgpu adapter") {
        assert!(
            std::env::var("KELVIN_REQUIRE_TOOLS").as_deref() != Ok("1"),
            "a wgpu adapter is required (KELVIN_REQUIRE_TOOLS=1): {}",
            stderr(out)
        );
        println!("skipped: no wgpu adapter (apt-get install mesa-vulkan-drivers)");
        return false;
    }
    true
}

/// Issue 17: `figure` writes a PNG of the asked size and the SVG of the same brushes, and
/// refuses to replace either without --force (exit 1, naming the file, leaving it as it was).
#[test]
fn figure_writes_png_and_svg_and_keeps_existing_files() {
    let dir = kelvin_e2e::scratch("figure");
    let png = dir.join("fig.png");
    let svg = dir.join("plot.svg");
    let (png_arg, svg_arg) = (png.to_str().unwrap(), svg.to_str().unwrap());
    let args = [
        "figure",
        "-o",
        png_arg,
        "--brushes",
        "kelvinlet,Cusped Bi-Laplacian,s=0.5,l=1.5",
        "--size",
        "480x200",
        "--colorbar",
        "--profile-svg",
        svg_arg,
    ];
    let out = run(&args);
    if !figure_ran(&out) {
        return;
    }
    assert!(out.status.success(), "{}", stderr(&out));
    let bytes = std::fs::read(&png).expect("the PNG");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR: width and height, big-endian, at bytes 16..24
    assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 480);
    assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 200);
    let text = std::fs::read_to_string(&svg).expect("the SVG");
    for label in [
        "Kelvinlet",
        "Cusped Bi-Laplacian",
        "s=0.5, l=1.5",
        "O(1/r⁹)",
    ] {
        assert!(text.contains(label), "{label} missing from the SVG");
    }
    // again: both exist, nothing is replaced
    std::fs::write(&png, b"mine").unwrap();
    let again = run(&args);
    assert_eq!(again.status.code(), Some(1), "{}", stderr(&again));
    assert!(
        stderr(&again).contains("fig.png") && stderr(&again).contains("--force"),
        "{}",
        stderr(&again)
    );
    assert_eq!(std::fs::read(&png).unwrap(), b"mine");
    let mut forced = args.to_vec();
    forced.push("--force");
    let out = run(&forced);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(
        std::fs::read(&png).unwrap(),
        bytes,
        "the same command, the same PNG"
    );
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

/// Bad arguments exit with 2 and write nothing; a mesh that cannot be read exits with 1 and
/// names it.
#[test]
fn figure_exit_codes() {
    let dir = kelvin_e2e::scratch("figure-codes");
    let png = dir.join("fig.png");
    let png_arg = png.to_str().unwrap();
    for (args, needle) in [
        (vec!["--nu", "0.7"], "Poisson"),
        (vec!["--eps", "0"], "--eps"),
        (vec!["--brushes", "gaussian"], "unknown brush"),
        (vec!["--brushes", "s=2,l=1"], "sharpness"),
        (vec!["--size", "10x10"], "pixels"),
        (vec!["--grab", "1,2:3"], "three comma-separated"),
    ] {
        let mut all = vec!["figure", "-o", png_arg];
        all.extend(&args);
        let out = run(&all);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(needle), "{args:?}: {}", stderr(&out));
        assert!(!png.exists(), "{args:?} wrote a file");
    }
    let txt = dir.join("fig.txt");
    let out = run(&["figure", "-o", txt.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let out = run(&["figure", "-o", png_arg, "--profile-svg", "p.png"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let missing = dir.join("no-such-mesh.obj");
    let out = run(&["figure", "-o", png_arg, "--mesh", missing.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("no-such-mesh.obj"),
        "{}",
        stderr(&out)
    );
    assert!(!png.exists());
}
