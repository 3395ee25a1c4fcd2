//! Accuracy against `tests/data/reference.csv`, written by `kernels/derive/derive.py` with
//! mpmath at 80 digits from the forms derived from the definitions.

use kelvinlets::{Dimension, Kernel, Material, RadialKernel};

struct Row {
    dim: Dimension,
    kernel: Kernel,
    radius: f64,
    aa: f64,
    ab: f64,
    br2: f64,
}

fn table() -> Vec<Row> {
    include_str!("../data/reference.csv")
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("dim"))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().unwrap_or_else(|e| panic!("{l}: {e}"));
            Row {
                dim: if f[0] == "3" {
                    Dimension::Three
                } else {
                    Dimension::Two
                },
                kernel: Kernel::from_name(f[1]).expect("kernel name"),
                radius: num(2),
                aa: num(3),
                ab: num(4),
                br2: num(5),
            }
        })
        .collect()
}

fn materials() -> Vec<Material> {
    [0.0, 0.25, 0.4, 0.5]
        .into_iter()
        .map(|nu| Material::with_poisson_ratio(nu).unwrap())
        .collect()
}

/// Largest error of A and of B·r² over the table, relative to |A(0)| (and to |A(r)| where that is
/// larger, which only happens for the log-growing 2D Kelvinlet and cusp).
fn worst_error(dim: Dimension, kernel: Kernel, f32_path: bool) -> f64 {
    let rows: Vec<Row> = table()
        .into_iter()
        .filter(|r| r.dim == dim && r.kernel == kernel && r.radius <= 1000.0)
        .collect();
    assert!(rows.len() > 50, "{kernel:?} {dim:?}: table too short");
    let mut worst: f64 = 0.0;
    for m in materials() {
        let k = RadialKernel::new(dim, kernel, m, 1.0).unwrap();
        let origin = &rows[0];
        assert_eq!(origin.radius, 0.0);
        let a0 = m.a() * origin.aa + m.b() * origin.ab;
        for row in &rows {
            let exact_a = m.a() * row.aa + m.b() * row.ab;
            let exact_br2 = m.b() * row.br2;
            let (a, br2) = if f32_path {
                let v = k.eval(row.radius as f32);
                (v.a as f64, v.b_r2 as f64)
            } else {
                let v = k.eval(row.radius);
                (v.a, v.b_r2)
            };
            let scale = a0.abs().max(exact_a.abs());
            let err = (a - exact_a).abs().max((br2 - exact_br2).abs()) / scale;
            assert!(
                err.is_finite(),
                "{kernel:?} {dim:?} at R={}: {a} {br2}",
                row.radius
            );
            worst = worst.max(err);
        }
    }
    worst
}

#[test]
fn every_kernel_matches_the_reference_in_f64_and_f32() {
    let mut failures = vec![];
    println!("kernel                 dim   max err f64   max err f32   (relative to |A(0)|)");
    for dim in [Dimension::Three, Dimension::Two] {
        for kernel in Kernel::ALL {
            let e64 = worst_error(dim, kernel, false);
            let e32 = worst_error(dim, kernel, true);
            let d = if dim == Dimension::Three { 3 } else { 2 };
            println!("{:22} {d}D    {e64:10.2e}    {e32:10.2e}", kernel.name());
            if e64 > 1e-12 || e32 > 1e-6 {
                failures.push(format!("{kernel:?} {d}D: f64 {e64:e}, f32 {e32:e}"));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn scaling_in_eps_follows_the_dimension_count() {
    // A_ε(r) = ε^-p A_1(r/ε), p = 1 + 2m in 3D and 2m in 2D (plus 2(b−a) ln ε for the 2D logs).
    let m = Material::with_poisson_ratio(0.3).unwrap();
    for dim in [Dimension::Three, Dimension::Two] {
        for kernel in Kernel::ALL {
            let unit = RadialKernel::new(dim, kernel, m, 1.0).unwrap();
            let eps = 0.37;
            let scaled = RadialKernel::new(dim, kernel, m, eps).unwrap();
            let p = match dim {
                Dimension::Three => 1 + 2 * kernel.order() as i32,
                Dimension::Two => 2 * kernel.order() as i32,
            };
            for radius in [0.0f64, 0.1, 0.7, 3.0, 40.0] {
                let mut expect = unit.eval(radius).a / eps.powi(p);
                if dim == Dimension::Two && kernel.order() == 0 {
                    expect += 2.0 * (m.b() - m.a()) * eps.ln();
                }
                let got = scaled.eval(radius * eps).a;
                let tol = 1e-13 * unit.eval(0.0f64).a.abs().max(1.0) / eps.powi(p);
                assert!((got - expect).abs() <= tol, "{kernel:?} {dim:?} R={radius}");
            }
        }
    }
}

#[test]
fn origin_values_and_limits() {
    let m = Material::with_poisson_ratio(0.4).unwrap();
    for dim in [Dimension::Three, Dimension::Two] {
        for kernel in Kernel::ALL {
            let k = RadialKernel::new(dim, kernel, m, 1.0).unwrap();
            let v = k.eval(0.0f64);
            assert!(v.a > 0.0, "{kernel:?} {dim:?}: A(0) = {}", v.a);
            assert_eq!(v.b_r2, 0.0);
            if kernel.is_cusped() {
                assert_eq!(v.b, f64::INFINITY, "{kernel:?} {dim:?}");
            } else {
                assert!(v.b.is_finite() && v.b > 0.0, "{kernel:?} {dim:?}");
            }
        }
    }
}

#[test]
fn nothing_is_nan_or_infinite_at_any_finite_radius() {
    let m = Material::with_poisson_ratio(0.5).unwrap();
    let radii64 = [
        0.0,
        1e-300,
        1e-30,
        1e-8,
        0.5,
        2.0,
        1e3,
        1e8,
        1e30,
        1e200,
        f64::MAX,
    ];
    let radii32 = [0.0, 1e-40, 1e-30, 1e-8, 0.5, 2.0, 1e3, 1e8, 1e30, f32::MAX];
    for dim in [Dimension::Three, Dimension::Two] {
        for kernel in Kernel::ALL {
            for eps in [1e-3, 1.0, 1e3] {
                let k = RadialKernel::new(dim, kernel, m, eps).unwrap();
                for r in radii64 {
                    let v = k.eval(r);
                    assert!(
                        v.a.is_finite() && v.b_r2.is_finite(),
                        "{kernel:?} {dim:?} {r}"
                    );
                    assert!(!v.b.is_nan());
                }
                for r in radii32 {
                    let v = k.eval(r);
                    assert!(
                        v.a.is_finite() && v.b_r2.is_finite(),
                        "{kernel:?} {dim:?} {r}"
                    );
                    assert!(!v.b.is_nan());
                }
            }
        }
    }
}
