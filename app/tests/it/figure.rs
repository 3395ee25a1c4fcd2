//! Issue 17, part 3: the `figure` command's picture. A snapshot of the default figure (the six
//! kernels of the paper's Figure 11 on the built-in plane), the same picture from the same
//! command, and panels that differ where their kernels do: each cusped kernel's peak is
//! sharper than its smooth counterpart's, in the rendered pixels.

use crate::window::gpu_available;
use clap::Parser;
use egui_kittest::SnapshotOptions;
use kelvin_sculpt::cli::figure::{Figure, FigureArgs, build};
use kelvin_sculpt::cli::{Cli, Command};
use kelvinlets::{Dimension, Kernel, Material, RadialKernel};

fn args(extra: &[&str]) -> FigureArgs {
    let cli = Cli::try_parse_from(
        ["kelvin-sculpt", "figure", "-o", "unused.png"]
            .into_iter()
            .chain(extra.iter().copied()),
    )
    .unwrap();
    let Some(Command::Figure(args)) = cli.command else {
        unreachable!("parsed the figure subcommand")
    };
    args
}

fn figure(extra: &[&str]) -> Figure {
    build(&args(extra)).unwrap()
}

#[test]
fn snapshot_figure_11_with_colour_bar() {
    if !gpu_available() {
        return;
    }
    let f = figure(&["--size", "600x380", "--colorbar"]);
    assert_eq!(f.image.dimensions(), (600, 380));
    let options = SnapshotOptions::new()
        .output_path(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/snapshots"))
        .max_failed_pixels(600 * 380 / 100);
    egui_kittest::image_snapshot_options(&f.image, "figure_11", &options);
}

#[test]
fn the_same_command_gives_the_same_picture() {
    if !gpu_available() {
        return;
    }
    let a = figure(&["--size", "420x260", "--brushes", "cusp,laplacian"]);
    let b = figure(&["--size", "420x260", "--brushes", "cusp,laplacian"]);
    assert!(a.image == b.image, "two renders of one command differ");
}

/// Pixels of panel `i` in the heat map's warm end (t ≳ 0.75: yellow to red, where red leads
/// green and both lead blue). The lighting scales the channels together, so the ratios pick
/// the ramp's end whatever the shading.
fn hot_pixels(f: &Figure, i: usize) -> usize {
    let [x, y, w, h] = f.layout.view(i).unwrap();
    let mut n = 0;
    for py in y..y + h {
        for px in x..x + w {
            let [r, g, b, _] = f.image.get_pixel(px, py).0.map(f32::from);
            if r > 120.0 && r > g && r > 1.5 * b {
                n += 1;
            }
        }
    }
    n
}

/// Where A(r)/A(0) of a kernel (its |u| across the pull, which is what moves the plane) falls
/// to `t`: from the kernel's closed form, by bisection, independent of the brush's blend.
fn radius_at(kernel: Kernel, t: f64) -> f64 {
    let k = RadialKernel::new(
        Dimension::Three,
        kernel,
        Material::new(1.0, 0.5).unwrap(),
        1.0,
    )
    .unwrap();
    let a0 = k.eval(0.0f64).a;
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if k.eval(mid).a / a0 > t {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[test]
fn cusped_panels_have_sharper_peaks_than_smooth_ones() {
    if !gpu_available() {
        return;
    }
    let f = figure(&[]);
    let labels: Vec<&str> = f.brushes.iter().map(|b| b.label.as_str()).collect();
    assert_eq!(
        labels,
        [
            "Kelvinlet",
            "Laplacian",
            "Bi-Laplacian",
            "Cusped",
            "Cusped Laplacian",
            "Cusped Bi-Laplacian"
        ]
    );
    // the shared scale: every kernel moves the grabbed point by exactly d = (0, 1, 0)
    assert!((f.heat_scale - 1.0).abs() < 1e-5, "{}", f.heat_scale);
    for (smooth, cusped) in [
        (Kernel::Kelvinlet, Kernel::Cusp),
        (Kernel::Laplacian, Kernel::CuspLaplacian),
        (Kernel::BiLaplacian, Kernel::CuspBiLaplacian),
    ] {
        // the expectation, from the closed forms: the region within 10% of the peak is
        // narrower for the cusp
        let (rs, rc) = (radius_at(smooth, 0.9), radius_at(cusped, 0.9));
        assert!(rc < 0.8 * rs, "{cusped:?} {rc} vs {smooth:?} {rs}");
        let (i, j) = (smooth.order(), 3 + cusped.order());
        // the vertices: the same narrowing in the magnitudes the panels are coloured by
        let near = |panel: usize| {
            f.magnitudes[panel]
                .iter()
                .zip(&f.rest)
                .filter(|(m, _)| **m > 0.9)
                .map(|(_, p)| p.length())
                .fold(0.0f32, f32::max)
        };
        assert!(
            (f64::from(near(i)) - rs).abs() < 0.06 && (f64::from(near(j)) - rc).abs() < 0.06,
            "{smooth:?}: {} vs {rs}; {cusped:?}: {} vs {rc}",
            near(i),
            near(j)
        );
        // and the pixels: fewer of the cusped panel are at the top of the scale
        let (hs, hc) = (hot_pixels(&f, i), hot_pixels(&f, j));
        assert!(hs > 20, "{smooth:?}: only {hs} hot pixels");
        assert!(
            (hc as f64) < 0.7 * hs as f64,
            "{cusped:?}: {hc} hot pixels, {smooth:?}: {hs}"
        );
    }
}

/// The brush panel's *Export PNG*: the plots side by side with their table, rendered
/// offscreen; it refuses to replace a file unless told to.
#[test]
fn the_profile_plot_exports_as_png() {
    use kelvin_sculpt::ui::brush_panel::BrushSettings;
    use kelvin_sculpt::ui::plot_export::{PNG_SIZE, PlotFormat, export};
    use kelvin_sculpt::ui::profile_plot::profile_curves;
    if !gpu_available() {
        return;
    }
    let mut settings = BrushSettings::default();
    settings.set_pinned(1, true);
    settings.set_pinned(3, true);
    let curves = profile_curves(&settings, 2.0);
    let dir = std::env::temp_dir().join(format!("kelvin-plot-png-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("plot.png");
    let _ = std::fs::remove_file(&path);
    export(&path, PlotFormat::Png, &curves, false).unwrap();
    let image = image::open(&path).unwrap().to_rgba8();
    assert_eq!(image.dimensions(), (PNG_SIZE[0], PNG_SIZE[1]));
    // the curves' colours are in it: the brush's blue and the pinned presets' own
    for curve in &curves {
        let [r, g, b] = curve.color;
        let found = image.pixels().any(|p| {
            (i32::from(p.0[0]) - i32::from(r)).abs() < 12
                && (i32::from(p.0[1]) - i32::from(g)).abs() < 12
                && (i32::from(p.0[2]) - i32::from(b)).abs() < 12
        });
        assert!(found, "no pixel of {}'s colour", curve.label);
    }
    let err = export(&path, PlotFormat::Png, &curves, false).unwrap_err();
    assert!(format!("{err:#}").contains("already exists"), "{err:#}");
    let _ = std::fs::remove_dir_all(&dir);
}
