//! `kelvin-sculpt profile`: a kernel's A(r), B(r) and P(r) as CSV, through the same
//! [`kelvinlets::RadialKernel`] the brush is built from.

use super::BadArguments;
use anyhow::Result;
use clap::{Args, ValueEnum};
use kelvinlets::{Dimension, Kernel, Material, RadialKernel, Real};
use std::io::Write;

/// Arguments of `profile`.
#[derive(Debug, Args)]
pub struct ProfileArgs {
    /// kelvinlet, laplacian, bilaplacian, cusp, cusp_laplacian or cusp_bilaplacian.
    #[arg(long, value_parser = parse_kernel)]
    pub kernel: Kernel,
    /// Spatial dimension: 3 or 2.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(2..=3))]
    pub dim: u8,
    /// Brush scale ε (> 0).
    #[arg(long, allow_negative_numbers = true)]
    pub eps: f64,
    /// Poisson ratio ν in [0, 0.5].
    #[arg(long, allow_negative_numbers = true)]
    pub nu: f64,
    /// Shear modulus μ (> 0).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub mu: f64,
    /// Largest radius; default 10ε.
    #[arg(long, allow_negative_numbers = true)]
    pub r_max: Option<f64>,
    /// Number of radii from 0 to r-max inclusive (≥ 2).
    #[arg(long, default_value_t = 1001)]
    pub samples: usize,
    /// Arithmetic to evaluate in.
    #[arg(long, value_enum, default_value_t = Precision::F64)]
    pub precision: Precision,
}

/// Floating-point precision of the evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Precision {
    /// Double precision.
    F64,
    /// Single precision (what the brush runs in).
    F32,
}

fn parse_kernel(name: &str) -> Result<Kernel, String> {
    Kernel::from_name(name).ok_or_else(|| {
        let names: Vec<_> = Kernel::ALL.iter().map(|k| k.name()).collect();
        format!(
            "unknown kernel '{name}' (expected one of: {})",
            names.join(", ")
        )
    })
}

/// Writes the CSV `r,A,B,P` to `out`.
pub fn run(args: &ProfileArgs, out: &mut impl Write) -> Result<()> {
    let bad = |e: kelvinlets::ParamError| BadArguments(e.to_string());
    let material = Material::new(args.mu, args.nu).map_err(bad)?;
    let dim = if args.dim == 2 {
        Dimension::Two
    } else {
        Dimension::Three
    };
    let kernel = RadialKernel::new(dim, args.kernel, material, args.eps).map_err(bad)?;
    let r_max = args.r_max.unwrap_or(10.0 * args.eps);
    if !(r_max.is_finite() && r_max > 0.0) {
        return Err(BadArguments(format!("--r-max must be finite and > 0, got {r_max}")).into());
    }
    if args.samples < 2 {
        return Err(BadArguments(format!(
            "--samples must be at least 2, got {}",
            args.samples
        ))
        .into());
    }
    // A(0) and, just off the origin, B (which grows like 1/ε² faster) must be numbers: an ε
    // far from 1 overflows them, or underflows everything to 0
    let near = r_max / (args.samples - 1) as f64;
    let (a0, b_near, range) = match args.precision {
        Precision::F64 => (kernel.eval(0.0f64).a, kernel.eval(near).b, "f64"),
        Precision::F32 => (
            f64::from(kernel.eval(0.0f32).a),
            f64::from(kernel.eval(near as f32).b),
            "f32",
        ),
    };
    if !a0.is_finite() || !b_near.is_finite() || a0 == 0.0 {
        let (what, way) = if a0 == 0.0 {
            ("large", "underflow to 0")
        } else {
            ("small", "overflow")
        };
        return Err(BadArguments(format!(
            "--eps {} is too {what}: the kernel's values {way} in {range}",
            args.eps
        ))
        .into());
    }
    let mut out = std::io::BufWriter::new(out);
    writeln!(out, "r,A,B,P")?;
    for i in 0..args.samples {
        // The last radius is r-max exactly.
        let r = if i + 1 == args.samples {
            r_max
        } else {
            r_max * i as f64 / (args.samples - 1) as f64
        };
        match args.precision {
            Precision::F64 => write_row(&mut out, &kernel, r)?,
            Precision::F32 => write_row(&mut out, &kernel, r as f32)?,
        }
    }
    out.flush()?;
    Ok(())
}

fn write_row<F: Real + std::fmt::Display + std::fmt::LowerExp>(
    out: &mut impl Write,
    kernel: &RadialKernel,
    r: F,
) -> std::io::Result<()> {
    let v = kernel.eval(r);
    let [r, a, b, p] = [r, v.a, v.b, v.profile()].map(number);
    writeln!(out, "{r},{a},{b},{p}")
}

/// The shortest text that reads back as `x`: plain where that is short, else with an
/// exponent (plain 1e300 is 301 digits long, plain 1e-300 as many zeros).
fn number<F: Real + std::fmt::Display + std::fmt::LowerExp>(x: F) -> String {
    let magnitude = x.to_f64().abs();
    if magnitude == 0.0 || !magnitude.is_finite() || (1e-5..1e16).contains(&magnitude) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    fn run_args(args: &[&str]) -> Result<String> {
        let cli = crate::cli::Cli::try_parse_from(
            std::iter::once("kelvin-sculpt")
                .chain(std::iter::once("profile"))
                .chain(args.iter().copied()),
        )?;
        let Some(crate::cli::Command::Profile(p)) = cli.command else {
            unreachable!("parsed the profile subcommand")
        };
        let mut buf = Vec::new();
        run(&p, &mut buf)?;
        Ok(String::from_utf8(buf)?)
    }

    #[test]
    fn numbers_stay_short_and_read_back() {
        for x in [0.0, 0.25, 1.0e-5, 123.5, 1e300, 1e-300, -2.5e-9, 4.0e17] {
            let text = number(x);
            assert!(text.len() < 24, "{text}");
            assert_eq!(text.parse::<f64>().unwrap(), x);
        }
        assert_eq!(number(0.25), "0.25");
        assert_eq!(number(1e300), "1e300");
        assert_eq!(number(f64::INFINITY), "inf");
        assert_eq!(number(2.5e-9f32), "2.5e-9");
    }

    #[test]
    fn an_eps_whose_kernel_overflows_is_refused() {
        for (eps, precision, needle) in [
            ("1e-300", "f64", "too small"),
            ("1e-12", "f32", "too small"),
            ("1e300", "f64", "too large"),
            ("1e-70", "f64", "too small"),
        ] {
            let err = run_args(&[
                "--kernel",
                "bilaplacian",
                "--eps",
                eps,
                "--nu",
                "0.3",
                "--precision",
                precision,
            ])
            .unwrap_err();
            assert!(err.is::<BadArguments>(), "{err}");
            assert!(err.to_string().contains(needle), "{eps}: {err}");
        }
        assert!(run_args(&["--kernel", "cusp", "--eps", "1e-20", "--nu", "0.3"]).is_ok());
    }

    #[test]
    fn writes_header_and_inclusive_range() {
        let csv = run_args(&[
            "--kernel",
            "cusp",
            "--eps",
            "0.5",
            "--nu",
            "0.3",
            "--samples",
            "11",
        ])
        .unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], "r,A,B,P");
        assert_eq!(lines.len(), 12);
        assert!(lines[1].starts_with("0,"));
        assert!(
            lines[1].contains(",inf,"),
            "B at r = 0 of a cusp is +∞: {}",
            lines[1]
        );
        assert!(lines[11].starts_with("5,"));
    }

    #[test]
    fn profile_column_is_a_plus_b_r_squared() {
        let csv = run_args(&[
            "--kernel",
            "bilaplacian",
            "--eps",
            "1",
            "--nu",
            "0.5",
            "--samples",
            "5",
        ])
        .unwrap();
        for line in csv.lines().skip(1) {
            let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            assert!((v[1] + v[2] * v[0] * v[0] - v[3]).abs() <= 1e-15 * v[1].abs().max(1.0));
        }
    }

    #[test]
    fn bad_values_are_argument_errors() {
        for args in [
            &["--kernel", "kelvinlet", "--eps", "-1", "--nu", "0.3"][..],
            &["--kernel", "kelvinlet", "--eps", "1", "--nu", "0.7"],
            &[
                "--kernel",
                "kelvinlet",
                "--eps",
                "1",
                "--nu",
                "0.3",
                "--samples",
                "1",
            ],
            &[
                "--kernel",
                "kelvinlet",
                "--eps",
                "1",
                "--nu",
                "0.3",
                "--r-max",
                "0",
            ],
        ] {
            let err = run_args(args).unwrap_err();
            assert!(
                err.downcast_ref::<BadArguments>().is_some(),
                "{args:?}: {err}"
            );
        }
    }
}
