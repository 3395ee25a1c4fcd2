//! `apply` with every brush: twist, scale and pinch beside the grab, the integrator, brushes
//! together, the command line's order, and the refusals.

use kelvin_e2e::{fixture, run, scratch, stderr, stdout};
use std::path::Path;

/// The positions of an OBJ's `v` lines.
fn positions(path: &Path) -> Vec<[f32; 3]> {
    std::fs::read_to_string(path)
        .expect("written")
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            let v: Vec<f32> = l
                .split_whitespace()
                .take(3)
                .map(|t| t.parse().expect("a number"))
                .collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

fn apply(out: &Path, extra: &[&str]) -> std::process::Output {
    let input = fixture("spot/spot_quadrangulated.obj");
    let mut args = vec![
        "apply",
        input.to_str().expect("path"),
        "-o",
        out.to_str().expect("path"),
        "--force",
        "--eps",
        "0.15",
    ];
    args.extend(extra);
    run(&args)
}

fn largest_move(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .fold(0.0, f32::max)
}

/// Each affine brush moves the mesh; a zero twist or pinch is a no-op, not an error; the
/// brushes run in the order the command line gives, and `--together` is one field.
#[test]
fn affine_brushes_order_and_together() {
    let dir = scratch("brushes");
    let plain = dir.join("plain.obj");
    assert!(apply(&plain, &[]).status.success());
    let rest = positions(&plain);
    let centre = "--twist=0,0.4,0.3:0,0,0.8";
    for (name, flag) in [
        ("twist", centre),
        ("scale", "--scale=0,0.4,0.3:0.3"),
        ("pinch", "--pinch=0,0.4,0.3:0.4,0,0"),
    ] {
        let out = dir.join(format!("{name}.obj"));
        let res = apply(&out, &[flag]);
        assert!(res.status.success(), "{name}: {}", stderr(&res));
        assert!(stdout(&res).starts_with(name), "{name}: {}", stdout(&res));
        let moved = largest_move(&rest, &positions(&out));
        assert!(moved > 1e-3, "{name} moved at most {moved}");
    }
    for flag in ["--twist=0,0.4,0.3:0,0,0", "--pinch=0,0.4,0.3:0,0,0"] {
        let out = dir.join("zero.obj");
        let res = apply(&out, &[flag]);
        assert!(res.status.success(), "{flag}: {}", stderr(&res));
        assert_eq!(positions(&out), rest, "{flag} moved something");
    }
    let (a, b) = ("--grab=0,0.4,0.3:0,0.1,0", "--twist=0,0.45,0.3:0,0,1.2");
    let ab = dir.join("ab.obj");
    let ba = dir.join("ba.obj");
    let res = apply(&ab, &[a, b]);
    assert!(
        stdout(&res)
            .lines()
            .next()
            .unwrap_or("")
            .starts_with("grab"),
        "{}",
        stdout(&res)
    );
    let res = apply(&ba, &[b, a]);
    assert!(
        stdout(&res)
            .lines()
            .next()
            .unwrap_or("")
            .starts_with("twist"),
        "{}",
        stdout(&res)
    );
    assert_ne!(positions(&ab), positions(&ba), "the order matters");
    let together = dir.join("together.obj");
    let res = apply(&together, &[a, b, "--together"]);
    assert!(res.status.success(), "{}", stderr(&res));
    assert!(
        stdout(&res).contains("2 brushes together"),
        "{}",
        stdout(&res)
    );
    assert_ne!(positions(&together), positions(&ab));
}

/// The linear step is what `apply` did before the flow, and the flow differs from it for a
/// drag of several ε, keeping the grabbed vertex on its target.
#[test]
fn the_integrator_flag_chooses_the_flow_or_the_closed_form() {
    let dir = scratch("integrator");
    let plain = dir.join("plain.obj");
    assert!(apply(&plain, &[]).status.success());
    let rest = positions(&plain);
    let v = rest[100];
    let grab = format!("--grab={},{},{}:0.3,0.3,0", v[0], v[1], v[2]);
    let (flow, linear, fine) = (
        dir.join("flow.obj"),
        dir.join("linear.obj"),
        dir.join("fine.obj"),
    );
    assert!(apply(&flow, &[&grab]).status.success());
    assert!(
        apply(&linear, &[&grab, "--integrator", "linear"])
            .status
            .success()
    );
    assert!(apply(&fine, &[&grab, "--steps", "64"]).status.success());
    let (f, l, s) = (positions(&flow), positions(&linear), positions(&fine));
    for (name, p) in [("rk4", &f), ("linear", &l), ("rk4 --steps 64", &s)] {
        let d = [p[100][0] - v[0], p[100][1] - v[1], p[100][2] - v[2]];
        let off = ((d[0] - 0.3).powi(2) + (d[1] - 0.3).powi(2) + d[2].powi(2)).sqrt();
        assert!(
            off < 1e-4,
            "{name}: the grabbed vertex is {off} off its target"
        );
    }
    assert!(
        largest_move(&f, &l) > 1e-3,
        "a 4ε drag: the flow is not the linear step"
    );
    assert!(
        largest_move(&f, &s) < 1e-4,
        "RK4 converged: {}",
        largest_move(&f, &s)
    );
}

#[test]
fn bad_brush_arguments_exit_2_naming_the_argument() {
    let dir = scratch("bad-brushes");
    let out = dir.join("x.obj");
    for (args, names) in [
        (vec!["--scale=0,0,0:-1"], "-1"),
        (vec!["--scale=0,0,0:nan"], "nan"),
        (vec!["--twist=0,0,0:1,inf,0"], "inf"),
        (vec!["--pinch=0,0,0:1,0"], "1,0"),
        (vec!["--grab=0,0,0:0,0.1,0", "--steps", "0"], "--steps"),
        (vec!["--twist=0,0,0:0,0,1", "--sharpness", "0.5"], "--twist"),
        (vec!["--integrator", "euler"], "euler"),
    ] {
        let res = apply(&out, &args);
        assert_eq!(res.status.code(), Some(2), "{args:?}: {}", stderr(&res));
        assert!(stderr(&res).contains(names), "{args:?}: {}", stderr(&res));
        assert!(!out.exists(), "{args:?} wrote a file");
    }
}

/// A grid symmetric across x = 0 (coordinates ±k/8, exact), bent a little in z, with a second
/// part beside it when `two_parts`.
fn symmetric_grid(path: &Path, two_parts: bool) {
    symmetric_grid_at(path, two_parts, 0.0);
}

/// [`symmetric_grid`] moved `dx` along x (symmetric about x = `dx`).
fn symmetric_grid_at(path: &Path, two_parts: bool, dx: f32) {
    let mut text = String::new();
    let n = 8i32;
    let parts = if two_parts { 2 } else { 1 };
    for part in 0..parts {
        let dy = part as f32 * 2.1;
        for i in -n..=n {
            for j in 0..=n {
                let x = i as f32 / n as f32;
                let y = j as f32 / n as f32 + dy;
                let z = 0.1 * (x * x) + 0.05 * y;
                text += &format!("v {} {y} {z}\n", x + dx);
            }
        }
    }
    let row = n + 1;
    for part in 0..parts {
        let base = part * (2 * n + 1) * row;
        for i in 0..2 * n {
            for j in 0..n {
                let at = |i: i32, j: i32| base + i * row + j + 1;
                let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                text += &format!("f {a} {b} {c}\nf {a} {c} {d}\n");
            }
        }
    }
    std::fs::write(path, text).expect("written");
}

fn apply_to(input: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "apply",
        input.to_str().expect("path"),
        "-o",
        out.to_str().expect("path"),
        "--force",
        "--eps",
        "0.4",
    ];
    args.extend(extra);
    run(&args)
}

/// `--symmetry x` keeps a symmetric grid exactly symmetric (every vertex's mirror image is a
/// vertex, bit for bit); `--strength 0.5` moves the grabbed point half as far; the flags'
/// mistakes exit 2 and an OBJ has no attribute to mask by (exit 1, naming the file).
#[test]
fn symmetry_strength_and_masks_from_the_command_line() {
    let dir = scratch("symmetry-cli");
    let input = dir.join("grid.obj");
    symmetric_grid(&input, false);
    let out = dir.join("mirrored.obj");
    let grabs = [
        "--grab=0.4,0.5,0.116:0.1,0.2,0.3",
        "--twist=0.3,0.2,0.019:0.2,0.5,0.1",
        "--grab=0.0,0.3,0.015:0.0,0.1,0.2",
        "--pinch=-0.5,0.6,0.055:0.2,0.1,0",
    ];
    let mut args = vec!["--symmetry", "x"];
    args.extend(grabs);
    let done = apply_to(&input, &out, &args);
    assert!(done.status.success(), "{}", stderr(&done));
    let p = positions(&out);
    let rest = positions(&input);
    assert!(largest_move(&p, &rest) > 0.1);
    let key = |v: [f32; 3]| v.map(|c| (c + 0.0).to_bits());
    let at: std::collections::HashSet<[u32; 3]> = p.iter().map(|&v| key(v)).collect();
    for v in &p {
        assert!(
            at.contains(&key([-v[0], v[1], v[2]])),
            "{v:?} has no mirror image"
        );
    }
    // without symmetry the same brushes leave it asymmetric
    let plain = dir.join("plain.obj");
    assert!(apply_to(&input, &plain, &grabs).status.success());
    let q = positions(&plain);
    let at: std::collections::HashSet<[u32; 3]> = q.iter().map(|&v| key(v)).collect();
    assert!(q.iter().any(|v| !at.contains(&key([-v[0], v[1], v[2]]))));

    // half strength: the grabbed vertex moves by half the displacement
    let half = dir.join("half.obj");
    let done = apply_to(
        &input,
        &half,
        &[
            "--integrator",
            "linear",
            "--strength",
            "0.5",
            "--grab=0.5,0.5,0.05:0,0,0.2",
        ],
    );
    assert!(done.status.success(), "{}", stderr(&done));
    let h = positions(&half);
    let v = rest
        .iter()
        .position(|r| *r == [0.5, 0.5, 0.05])
        .expect("the grid has the vertex");
    assert!((h[v][2] - (0.05 + 0.1)).abs() < 1e-6, "{:?}", h[v]);

    for (bad, says) in [
        (&["--symmetry", "w"][..], "axes"),
        (&["--strength", "2"][..], "strength"),
    ] {
        let refused = apply_to(&input, &dir.join("bad.obj"), bad);
        assert_eq!(refused.status.code(), Some(2), "{bad:?}");
        assert!(stderr(&refused).contains(says), "{}", stderr(&refused));
    }
    let refused = apply_to(
        &input,
        &dir.join("bad.obj"),
        &["--mask-from-attribute", "_MASK", "--grab=0,0,0:0,0,1"],
    );
    assert_eq!(refused.status.code(), Some(1));
    assert!(
        stderr(&refused).contains("grid.obj"),
        "{}",
        stderr(&refused)
    );
}

/// `--connected-only` moves the part under the brush and leaves the other bit for bit.
#[test]
fn connected_only_from_the_command_line() {
    let dir = scratch("connected-cli");
    let input = dir.join("two.obj");
    symmetric_grid(&input, true);
    let rest = positions(&input);
    for (flag, other_moves) in [(None, true), (Some("--connected-only"), false)] {
        let out = dir.join("out.obj");
        let mut args = vec!["--grab=0,0.95,0.05:0,0.3,0.2"];
        args.extend(flag);
        let done = apply_to(&input, &out, &args);
        assert!(done.status.success(), "{}", stderr(&done));
        let p = positions(&out);
        let moved = |v: usize| p[v] != rest[v];
        let (near, far): (Vec<usize>, Vec<usize>) = (0..p.len()).partition(|&v| rest[v][1] < 1.5);
        assert!(near.iter().any(|&v| moved(v)));
        assert_eq!(far.iter().any(|&v| moved(v)), other_moves, "{flag:?}");
    }
}

/// A grid symmetric about x = 3, not about the origin: `--symmetry-center bbox` keeps it
/// symmetric about its box's centre to rounding (the image 6 − x of a moved coordinate is
/// rounded to a float; about the origin it is exact), and about the origin its vertices find
/// no partner, which `apply` says.
#[test]
fn symmetry_about_the_bounding_box_centre() {
    let dir = scratch("symmetry-bbox");
    let input = dir.join("shifted.obj");
    symmetric_grid_at(&input, false, 3.0);
    let out = dir.join("mirrored.obj");
    let grab = "--grab=3.4,0.5,0.116:0.1,0.2,0.3";
    let done = apply_to(
        &input,
        &out,
        &["--symmetry", "x", "--symmetry-center", "bbox", grab],
    );
    assert!(done.status.success(), "{}", stderr(&done));
    assert!(
        !stderr(&done).contains("no mirror partner"),
        "{}",
        stderr(&done)
    );
    let p = positions(&out);
    assert!(largest_move(&p, &positions(&input)) > 0.1);
    for v in &p {
        let image = [6.0 - v[0], v[1], v[2]];
        let nearest = p
            .iter()
            .map(|q| largest_move(&[image], &[*q]))
            .fold(f32::INFINITY, f32::min);
        assert!(
            nearest < 1e-6,
            "{v:?}: its mirror image is {nearest} from a vertex"
        );
    }
    let about_origin = apply_to(&input, &dir.join("origin.obj"), &["--symmetry", "x", grab]);
    assert!(about_origin.status.success());
    assert!(
        stderr(&about_origin).contains("found no mirror partner"),
        "{}",
        stderr(&about_origin)
    );
}
