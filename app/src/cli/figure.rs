//! `kelvin-sculpt figure -o fig.png`: the paper's Figure 11 from the command line. One panel
//! per brush, the same grab applied to each (one closed-form step, u = K̂(p − c)·d), coloured
//! by |u| on one shared scale with the viewport's heat map, labelled, rendered offscreen
//! through wgpu; `--profile-svg` writes the same brushes' profiles overlaid.

use super::BadArguments;
use super::apply::{Grab, parse_grab};
use crate::compare::brushes::{self, NamedBrush};
use crate::compare::curves::{Curve, PALETTE};
use crate::compare::quantities::{ProfileFacts, short};
use crate::compare::subject;
use crate::document::save::{check_target, write_atomic};
use crate::document::{Document, Geometry};
use crate::render::MeshData;
use crate::render::figure::{
    FigureSpec, Layout, Panel, headless_render_state, png_bytes, render_figure,
};
use crate::render::order::TriangleOrder;
use crate::ui::camera::OrbitCamera;
use anyhow::{Context, Result};
use clap::Args;
use glam::Vec3;
use image::RgbaImage;
use kelvinlets::Material;
use std::io::Write;
use std::path::PathBuf;

/// The brushes of `--brushes`.
#[derive(Debug, Clone, PartialEq)]
pub struct BrushList(pub Vec<NamedBrush>);

fn parse_brush_list(s: &str) -> Result<BrushList, String> {
    brushes::parse_list(s).map(BrushList)
}

fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X', '×'])
        .ok_or_else(|| format!("'{s}' should look like 1200x760"))?;
    let px = |t: &str| {
        t.trim()
            .parse::<u32>()
            .ok()
            .filter(|v| (64..=8192).contains(v))
            .ok_or_else(|| format!("'{t}' in '{s}' is not a whole number of pixels in 64..=8192"))
    };
    Ok([px(w)?, px(h)?])
}

/// Arguments of `figure`.
#[derive(Debug, Args)]
pub struct FigureArgs {
    /// The PNG to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// The mesh to deform in every panel (.obj, .gltf, .glb); without it, the built-in
    /// subject: a plane 8 units on a side (8ε at the default ε = 1) in 200 × 200 quads,
    /// pulled up at its centre.
    #[arg(long)]
    pub mesh: Option<PathBuf>,
    /// Comma-separated brushes, one panel each: kernels as `profile` names them (kelvinlet,
    /// laplacian, bilaplacian, cusp, cusp_laplacian, cusp_bilaplacian), the brush panel's
    /// presets ("Cusped Bi-Laplacian", triscale) or blends s=SHARPNESS,l=LOCALITY.
    /// Default: the six 3D kernels of the paper's Figure 11, smooth over cusped.
    #[arg(long, value_parser = parse_brush_list, value_name = "LIST")]
    pub brushes: Option<BrushList>,
    /// The grab `cx,cy,cz:dx,dy,dz` applied in every panel. Default: the plane's centre by
    /// (0, 1, 0), as Figure 11; with --mesh, its highest vertex by (0, ε, 0).
    #[arg(long, value_parser = parse_grab, allow_hyphen_values = true)]
    pub grab: Option<Grab>,
    /// Brush scale ε in world units (default: 1 on the plane, 10% of the mesh's bounding-box
    /// diagonal with --mesh).
    #[arg(long, allow_negative_numbers = true)]
    pub eps: Option<f64>,
    /// Poisson ratio ν in [0, 0.5] (Figure 11: ½).
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pub nu: f64,
    /// The image's size in pixels, WxH.
    #[arg(long, value_parser = parse_size, default_value = "1200x760", value_name = "WxH")]
    pub size: [u32; 2],
    /// Draw a colour bar of the shared scale, in world units.
    #[arg(long)]
    pub colorbar: bool,
    /// Also write the brushes' profiles overlaid, linear and log-log side by side, as SVG.
    #[arg(long, value_name = "FILE")]
    pub profile_svg: Option<PathBuf>,
    /// Replace the output files if they exist.
    #[arg(long)]
    pub force: bool,
}

/// A figure rendered, with what went into it.
pub struct Figure {
    /// The picture.
    pub image: RgbaImage,
    /// Where the panels are in it.
    pub layout: Layout,
    /// The brushes, in panel order.
    pub brushes: Vec<NamedBrush>,
    /// Each panel's |u| at every vertex.
    pub magnitudes: Vec<Vec<f32>>,
    /// The rest positions (world) the magnitudes belong to.
    pub rest: Vec<Vec3>,
    /// |u| shown as full heat.
    pub heat_scale: f32,
    /// The grab applied.
    pub grab: Grab,
    /// ε.
    pub eps: f64,
}

/// The brushes, material, ε and grab the arguments ask for, checked before any file is read.
fn brushes_of(args: &FigureArgs) -> Result<(Vec<NamedBrush>, Material)> {
    let material = Material::new(1.0, args.nu).map_err(|e| BadArguments(e.to_string()))?;
    if let Some(eps) = args.eps
        && !(eps.is_finite() && eps > 0.0)
    {
        return Err(BadArguments(format!("--eps must be finite and > 0, got {eps}")).into());
    }
    let brushes = args
        .brushes
        .clone()
        .map_or_else(brushes::figure_11, |b| b.0);
    for b in &brushes {
        b.shape(args.eps.unwrap_or(1.0), material)
            .map_err(|e| BadArguments(format!("--brushes {}: {e}", b.label)))?;
    }
    Ok((brushes, material))
}

/// Loads the subject, deforms it once per brush and renders the figure.
pub fn build(args: &FigureArgs) -> Result<Figure> {
    let (brushes, material) = brushes_of(args)?;
    let geometry: Geometry = match &args.mesh {
        Some(path) => Document::open(path, &mut |_| {})?.geometry,
        None => subject::plane(subject::HALF_SIZE, subject::CELLS),
    };
    let (lo, hi) = geometry.bounds().context("the mesh has no vertices")?;
    let eps = match (args.eps, &args.mesh) {
        (Some(e), _) => e,
        (None, None) => 1.0,
        (None, Some(_)) => {
            let diagonal = f64::from((hi - lo).length());
            if diagonal > 0.0 { 0.1 * diagonal } else { 1.0 }
        }
    };
    let grab = match (args.grab, &args.mesh) {
        (Some(g), _) => g,
        (None, None) => Grab {
            center: Vec3::ZERO,
            displacement: Vec3::Y,
        },
        (None, Some(_)) => Grab {
            center: highest_vertex(&geometry),
            displacement: Vec3::new(0.0, eps as f32, 0.0),
        },
    };
    let order = TriangleOrder::new(
        &geometry.world_positions,
        &geometry.world_triangles,
        &geometry.triangle_surface,
    );
    let mut panels = Vec::new();
    let mut magnitudes = Vec::new();
    let (mut lo, mut hi) = (lo, hi);
    for brush in &brushes {
        let shape = brush
            .shape(eps, material)
            .map_err(|e| BadArguments(format!("--brushes {}: {e}", brush.label)))?;
        let facts = ProfileFacts::of(&shape);
        let moved = subject::grabbed(&geometry, shape, grab.center, grab.displacement)
            .map_err(|e| BadArguments(format!("--grab: {e}")))?;
        if let Some((l, h)) = moved.bounds() {
            (lo, hi) = (lo.min(l), hi.max(h));
        }
        magnitudes.push(subject::magnitudes(&moved));
        panels.push(Panel {
            label: brush.label.clone(),
            detail: format!(
                "far field {} · {} tip",
                facts.decay_label(),
                if facts.cusped { "cusped" } else { "smooth" }
            ),
            mesh: MeshData::new(&moved, &order),
        });
    }
    let largest = magnitudes.iter().flatten().copied().fold(0.0f32, f32::max);
    let heat_scale = if largest > 0.0 { largest } else { 1.0 };
    let mut camera = OrbitCamera {
        pitch: 0.42,
        ..OrbitCamera::default()
    };
    camera.frame(lo, hi);
    if args.mesh.is_none() {
        // closer than the whole plane's sphere: the corners may leave the panel, the bump
        // fills more of it
        camera.distance *= 0.62;
    }
    let [c, d] = [grab.center, grab.displacement].map(|v| {
        let [x, y, z] = v
            .to_array()
            .map(|t| short(f64::from(t)).trim_end_matches(".00").to_string());
        format!("({x}, {y}, {z})")
    });
    let caption = format!(
        "grab at {c} by {d} · ε = {} · ν = {} · one closed-form step · colour: |u| on one \
         scale for every panel, red = {}",
        short(eps),
        args.nu,
        short(f64::from(heat_scale))
    );
    let spec = FigureSpec {
        size: args.size,
        panels,
        heat_scale,
        camera,
        colorbar: args.colorbar,
        caption,
    };
    let rs = headless_render_state()?;
    let image = render_figure(&rs, &spec)?;
    Ok(Figure {
        image,
        layout: Layout::new(brushes.len(), args.size, args.colorbar),
        rest: geometry.world_positions.to_vec(),
        brushes,
        magnitudes,
        heat_scale,
        grab,
        eps,
    })
}

/// The vertex with the largest y (the first of equals).
fn highest_vertex(g: &Geometry) -> Vec3 {
    g.world_positions
        .iter()
        .copied()
        .fold(None, |best: Option<Vec3>, p| match best {
            Some(b) if b.y >= p.y => Some(b),
            _ => Some(p),
        })
        .unwrap_or(Vec3::ZERO)
}

/// The profiles of `brushes` as the SVG of `--profile-svg`.
pub fn profile_svg(brushes: &[NamedBrush], eps: f64, material: Material) -> Result<String> {
    let curves = brushes
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let shape = b
                .shape(eps, material)
                .map_err(|e| BadArguments(format!("--brushes {}: {e}", b.label)))?;
            Ok(Curve::of_shape(
                &b.label,
                PALETTE[i % PALETTE.len()],
                &shape,
                (320, 240),
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(crate::compare::svg::profiles_svg(&curves))
}

/// Renders and writes the figure (and the SVG).
pub fn run(args: &FigureArgs, out: &mut impl Write) -> Result<()> {
    let is = |p: &PathBuf, ext: &str| {
        p.extension()
            .is_some_and(|e| e.to_string_lossy().eq_ignore_ascii_case(ext))
    };
    if !is(&args.output, "png") {
        return Err(BadArguments(format!(
            "{}: the figure is a PNG, so the output must end in .png",
            args.output.display()
        ))
        .into());
    }
    if let Some(svg) = &args.profile_svg
        && !is(svg, "svg")
    {
        return Err(BadArguments(format!(
            "{}: --profile-svg writes SVG, so it must end in .svg",
            svg.display()
        ))
        .into());
    }
    let (_, material) = brushes_of(args)?;
    // refuse before the work, and again (atomically) at the write
    check_target(&args.output, args.force)?;
    if let Some(svg) = &args.profile_svg {
        check_target(svg, args.force)?;
    }
    let figure = build(args)?;
    write_atomic(&args.output, &png_bytes(&figure.image)?, args.force)?;
    writeln!(
        out,
        "wrote {} ({} panels, {}×{} px, |u| up to {} in world units)",
        args.output.display(),
        figure.brushes.len(),
        figure.image.width(),
        figure.image.height(),
        short(f64::from(figure.heat_scale))
    )?;
    if let Some(path) = &args.profile_svg {
        let svg = profile_svg(&figure.brushes, figure.eps, material)?;
        write_atomic(path, svg.as_bytes(), args.force)?;
        writeln!(out, "wrote {}", path.display())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_refuse_junk() {
        assert_eq!(parse_size("1200x760"), Ok([1200, 760]));
        assert_eq!(parse_size("640×480"), Ok([640, 480]));
        assert!(parse_size("10x10").is_err());
        assert!(parse_size("1200").is_err());
        assert!(parse_size("axb").is_err());
    }
}
