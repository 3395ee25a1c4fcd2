//! `kelvin-sculpt apply FILE -o OUT --grab c:d …`: headless sculpting in world space, each
//! brush on the result of the one before (or all at once with `--together`), integrated as a
//! flow (RK4) or as the paper's single closed-form step (`--integrator linear`).

use super::BadArguments;
use crate::document::field::{BrushKind, Integrator, Load, Tool};
use crate::document::history::History;
use crate::document::stroke::Stroke;
use crate::document::symmetry::{MirrorCenter, Symmetry};
use crate::document::{Document, ExportOptions};
use anyhow::{Context, Result};
use clap::{ArgMatches, Args, ValueEnum};
use glam::Vec3;
use kelvinlets::{BrushShape, Falloff, Material};
use std::io::Write;
use std::path::PathBuf;

/// One grab: centre and displacement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grab {
    /// The grabbed point (world space).
    pub center: Vec3,
    /// How far it moves.
    pub displacement: Vec3,
}

fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let parts: Vec<&str> = s.split(',').collect();
    let [x, y, z] = parts.as_slice() else {
        return Err(format!("'{s}' is not three comma-separated numbers"));
    };
    let num = |t: &str| {
        t.trim()
            .parse::<f32>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("'{t}' is not a finite number"))
    };
    Ok(Vec3::new(num(x)?, num(y)?, num(z)?))
}

/// Parses `cx,cy,cz:dx,dy,dz`.
pub fn parse_grab(s: &str) -> Result<Grab, String> {
    let (c, d) = s
        .split_once(':')
        .ok_or_else(|| format!("'{s}' should look like cx,cy,cz:dx,dy,dz"))?;
    Ok(Grab {
        center: parse_vec3(c)?,
        displacement: parse_vec3(d)?,
    })
}

/// `--integrator`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum IntegratorArg {
    /// The flow: RK4 sub-steps along the drag (the centre moves ≤ ε/4 per sub-step).
    Rk4,
    /// The paper's closed form, one step.
    Linear,
}

/// `--symmetry-center`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CenterArg {
    /// The local origin of the instance being sculpted.
    Origin,
    /// The centre of the bounding box, in that frame.
    Bbox,
}

/// One brush of the command line, in order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Op {
    /// Where it acts (world space).
    pub center: Vec3,
    /// What it applies.
    pub load: Load,
}

impl Op {
    fn describe(&self) -> String {
        match self.load {
            Load::Grab(d) => format!("grab at {} by {d}", self.center),
            Load::Twist(q) => format!("twist at {} by {q}", self.center),
            Load::Scale(s) => format!("scale at {} by {s}", self.center),
            Load::Pinch(a) => format!("pinch at {} by {a}", self.center),
        }
    }
}

/// Parses `cx,cy,cz:x,y,z` (a twist's rotation vector, a pinch's axis × strain).
pub fn parse_center_vector(s: &str) -> Result<(Vec3, Vec3), String> {
    let (c, v) = s
        .split_once(':')
        .ok_or_else(|| format!("'{s}' should look like cx,cy,cz:x,y,z"))?;
    Ok((parse_vec3(c)?, parse_vec3(v)?))
}

/// Parses `cx,cy,cz:s` (a scale's relative scale at the centre, which must exceed −1).
pub fn parse_scale(s: &str) -> Result<(Vec3, f32), String> {
    let (c, v) = s
        .split_once(':')
        .ok_or_else(|| format!("'{s}' should look like cx,cy,cz:s"))?;
    let scale = v
        .trim()
        .parse::<f32>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format!("'{v}' is not a finite number"))?;
    if scale <= -1.0 {
        return Err(format!(
            "s = {scale}: a scale must be greater than −1 (s = −1 collapses the centre, below \
             it turns the surface inside out)"
        ));
    }
    Ok((parse_vec3(c)?, scale))
}

/// Arguments of `apply`.
#[derive(Debug, Args)]
pub struct ApplyArgs {
    /// The mesh to edit (.obj, .gltf, .glb).
    pub file: PathBuf,
    /// Where to write the result; its extension picks the format.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Brush scale ε in world units (default: 5% of the bounding-box diagonal).
    #[arg(long, allow_negative_numbers = true)]
    pub eps: Option<f64>,
    /// Poisson ratio ν in [0, 0.5].
    #[arg(long, default_value_t = 0.4, allow_negative_numbers = true)]
    pub nu: f64,
    /// 0 smooth … 1 cusped.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub sharpness: f64,
    /// 0 Kelvinlet … 1 Laplacian … 2 bi-Laplacian.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub locality: f64,
    /// A grab `cx,cy,cz:dx,dy,dz` (repeatable; applied in order). Negative numbers work:
    /// `--grab=-1,0.5,2:0,0.1,0`.
    #[arg(long, value_parser = parse_grab, allow_hyphen_values = true)]
    pub grab: Vec<Grab>,
    /// A twist `cx,cy,cz:qx,qy,qz`: the rotation vector q is the axis times the angle in
    /// radians at the centre (repeatable; a zero vector is a no-op).
    #[arg(long, value_parser = parse_center_vector, allow_hyphen_values = true)]
    pub twist: Vec<(Vec3, Vec3)>,
    /// A scale `cx,cy,cz:s`: s is the relative scale at the centre (> 0 inflates, < 0
    /// deflates, > −1).
    #[arg(long, value_parser = parse_scale, allow_hyphen_values = true)]
    pub scale: Vec<(Vec3, f32)>,
    /// A pinch `cx,cy,cz:ax,ay,az`: axis times strain (stretch s along the axis, −s/2
    /// across it; a zero vector is a no-op).
    #[arg(long, value_parser = parse_center_vector, allow_hyphen_values = true)]
    pub pinch: Vec<(Vec3, Vec3)>,
    /// `rk4` carries the mesh along the drag as a flow (large drags keep their shape and,
    /// at ν = 0.5, their volume); `linear` is the paper's single closed-form step.
    #[arg(long, value_enum, default_value_t = IntegratorArg::Rk4)]
    pub integrator: IntegratorArg,
    /// RK4 sub-steps per brush, instead of the automatic count (the centre moves at most ε/4
    /// per sub-step).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Apply every brush as one superposed field, in one pass (the paper's Figure 1), instead
    /// of one after another.
    #[arg(long)]
    pub together: bool,
    /// Mirror every brush across these local axes of the mesh (`x`, `x,z`, `xyz`): each brush
    /// and its mirror images act as one field, and an exactly symmetric mesh stays exactly
    /// symmetric.
    #[arg(long, value_parser = Symmetry::parse_axes, value_name = "AXES")]
    pub symmetry: Option<[bool; 3]>,
    /// Where the mirror planes pass: the local origin, or the centre of the bounding box.
    #[arg(long, value_enum, default_value_t = CenterArg::Origin)]
    pub symmetry_center: CenterArg,
    /// Move only the connected parts of the mesh under each brush's centre (a wheel beside
    /// the body, or the far side of a thin part, stays where it is).
    #[arg(long)]
    pub connected_only: bool,
    /// Protect vertices by a glTF vertex attribute (e.g. `_MASK`, or `COLOR_0`, whose first
    /// component is read): the field is multiplied by 1 − value, clamped to [0, 1].
    #[arg(long, value_name = "NAME")]
    pub mask_from_attribute: Option<String>,
    /// Scale every brush's load (displacement, angle, scale, strain) by this factor in
    /// [0, 1]; for a grab, the grabbed point moves by that fraction of the displacement.
    #[arg(long, default_value_t = 1.0)]
    pub strength: f32,
    /// Subdivide the whole mesh N times (Loop; texture coordinates carried, normals
    /// recomputed) before the brushes: the output is the new, denser mesh (so it cannot be
    /// combined with --as-morph-target). Each round quadruples the triangles.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub subdivide: u32,
    /// Replace OUT if it exists.
    #[arg(long)]
    pub force: bool,
    /// Write the grabs as a morph target (blend shape) named NAME, leaving the base mesh as
    /// loaded (glTF/GLB output only).
    #[arg(long, value_name = "NAME")]
    pub as_morph_target: Option<String>,
    /// Where each brush flag stood on the command line, `(position, kind, i)` (set by
    /// [`ApplyArgs::note_order`]; without it the brushes run grabs first).
    #[arg(skip)]
    pub order: Vec<(usize, BrushKind, usize)>,
}

impl ApplyArgs {
    /// Records the command-line order of the brush flags from clap's matches.
    pub fn note_order(&mut self, matches: &ArgMatches) {
        let mut order = Vec::new();
        for (id, kind) in [
            ("grab", BrushKind::Grab),
            ("twist", BrushKind::Twist),
            ("scale", BrushKind::Scale),
            ("pinch", BrushKind::Pinch),
        ] {
            if let Some(positions) = matches.indices_of(id) {
                order.extend(positions.enumerate().map(|(i, at)| (at, kind, i)));
            }
        }
        order.sort_unstable();
        self.order = order;
    }

    /// The brushes in command-line order.
    pub fn ops(&self) -> Vec<Op> {
        let op = |kind: BrushKind, i: usize| match kind {
            BrushKind::Grab => self.grab.get(i).map(|g| Op {
                center: g.center,
                load: Load::Grab(g.displacement),
            }),
            BrushKind::Twist => self.twist.get(i).map(|&(center, q)| Op {
                center,
                load: Load::Twist(q),
            }),
            BrushKind::Scale => self.scale.get(i).map(|&(center, s)| Op {
                center,
                load: Load::Scale(s),
            }),
            BrushKind::Pinch => self.pinch.get(i).map(|&(center, a)| Op {
                center,
                load: Load::Pinch(a),
            }),
        };
        if self.order.is_empty() {
            let counts = [
                (BrushKind::Grab, self.grab.len()),
                (BrushKind::Twist, self.twist.len()),
                (BrushKind::Scale, self.scale.len()),
                (BrushKind::Pinch, self.pinch.len()),
            ];
            counts
                .into_iter()
                .flat_map(|(k, n)| (0..n).map(move |i| (k, i)))
                .filter_map(|(k, i)| op(k, i))
                .collect()
        } else {
            self.order
                .iter()
                .filter_map(|&(_, k, i)| op(k, i))
                .collect()
        }
    }
}

/// Loads, applies the grabs, and saves.
pub fn run(args: &ApplyArgs, out: &mut impl Write) -> Result<()> {
    let material = Material::new(1.0, args.nu).map_err(|e| BadArguments(e.to_string()))?;
    let falloff = Falloff::Sharp {
        sharpness: args.sharpness,
        locality: args.locality,
    };
    // Validate the brushes before reading anything.
    BrushShape::new(args.eps.unwrap_or(1.0), material, falloff)
        .map_err(|e| BadArguments(e.to_string()))?;
    if args.steps == Some(0) {
        return Err(BadArguments("--steps must be at least 1".into()).into());
    }
    if !(0.0..=1.0).contains(&args.strength) {
        return Err(BadArguments(format!(
            "--strength {}: the strength is a fraction in [0, 1]",
            args.strength
        ))
        .into());
    }
    let ops = args.ops();
    if let Some(affine) = ops.iter().find(|o| o.load.kind().is_affine()) {
        kelvinlets::AffineShape::new(args.eps.unwrap_or(1.0), material, falloff).map_err(|e| {
            BadArguments(format!(
                "--{}: {e}",
                affine.load.kind().name().to_lowercase()
            ))
        })?;
    }
    let Some(format) = crate::document::Format::from_path(&args.output) else {
        return Err(BadArguments(format!(
            "{}: the output must end in .obj, .gltf or .glb",
            args.output.display()
        ))
        .into());
    };
    let options = ExportOptions {
        morph_target: args.as_morph_target.clone(),
    };
    if let Some(why) = options.refusal(format) {
        return Err(BadArguments(format!("--as-morph-target: {why}")).into());
    }
    if let Some(why) = options.refusal_after_subdividing(args.subdivide > 0) {
        return Err(BadArguments(format!("--as-morph-target with --subdivide: {why}")).into());
    }
    if args.subdivide > crate::document::refine::MAX_ROUNDS {
        return Err(BadArguments(format!(
            "--subdivide {}: at most {} rounds (each quadruples the triangles)",
            args.subdivide,
            crate::document::refine::MAX_ROUNDS
        ))
        .into());
    }
    let mut doc = Document::open(&args.file, &mut |_| {})?;
    if args.subdivide > 0 {
        let mut after = doc.subdivided(args.subdivide).map_err(anyhow::Error::msg)?;
        doc.swap_state(&mut after);
        let g = &doc.geometry;
        writeln!(
            out,
            "subdivided {} times: {} vertices, {} triangles",
            args.subdivide,
            g.num_world_vertices(),
            g.world_triangles.len()
        )?;
    }
    if let Some(name) = &args.mask_from_attribute {
        let masks = doc.mask_from_attribute(name).map_err(anyhow::Error::msg)?;
        for (set, mask) in doc.geometry.sets.iter_mut().zip(masks) {
            set.mask = mask;
        }
    }
    let eps = match args.eps {
        Some(e) => e,
        None => {
            let (lo, hi) = doc.geometry.bounds().context("the mesh has no extent")?;
            let diag = (hi - lo).length() as f64;
            if diag > 0.0 { 0.05 * diag } else { 1.0 }
        }
    };
    let shape = BrushShape::new(eps, material, falloff).map_err(|e| BadArguments(e.to_string()))?;
    let mut tool = Tool::grab(shape).with_steps(args.steps);
    tool.integrator = match args.integrator {
        IntegratorArg::Rk4 => Integrator::Rk4,
        IntegratorArg::Linear => Integrator::Linear,
    };
    tool.connected_only = args.connected_only;
    if let Some(axes) = args.symmetry {
        tool.symmetry = Symmetry {
            axes,
            center: match args.symmetry_center {
                CenterArg::Origin => MirrorCenter::Origin,
                CenterArg::Bbox => MirrorCenter::BoundingBox,
            },
        };
    }
    let mut history = History::default();
    let mut told_unpaired = false;
    // a file is not an interactive frame: each stroke ends with the field on every vertex,
    // with no cut
    let mut stroke_of = |ops: &[Op], doc: &mut Document| -> Result<usize> {
        let Some(first) = ops.first() else {
            return Ok(0);
        };
        let mut tool = tool.clone();
        tool.kind = first.load.kind();
        let centers = ops.iter().map(|o| o.center).collect();
        let mut stroke = Stroke::start(&doc.geometry, tool, centers, None, Vec::new())?;
        if let (Some(n), false) = (stroke.unpaired(), told_unpaired) {
            told_unpaired = true;
            if n > 0 {
                eprintln!(
                    "note: symmetry: {n} vertices found no mirror partner within {} of the \
                     bounding-box diagonal; they take the field without the exactness guarantee",
                    crate::document::symmetry::PAIRING_TOLERANCE
                );
            }
        }
        let loads: Vec<Load> = ops.iter().map(|o| o.load.scaled(args.strength)).collect();
        stroke.update_loads(&mut doc.geometry, &loads)?;
        let (step, _) = stroke.finish(&mut doc.geometry);
        let moved = step.deltas.iter().map(|d| d.len()).sum();
        history.push(step);
        Ok(moved)
    };
    if args.together && ops.len() > 1 {
        let moved = stroke_of(&ops, &mut doc)?;
        writeln!(
            out,
            "{} brushes together: {moved} vertices moved",
            ops.len()
        )?;
    } else {
        for op in &ops {
            let moved = stroke_of(std::slice::from_ref(op), &mut doc)?;
            writeln!(out, "{}: {moved} vertices moved", op.describe())?;
        }
    }
    if options.morph_target.is_some() && !doc.geometry.any_edited() {
        writeln!(out, "no vertex moved, so no morph target was added")?;
    }
    let warnings = doc.export(&args.output, args.force, &options)?;
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    writeln!(out, "wrote {}", args.output.display())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grabs_parse_with_negative_numbers_and_refuse_junk() {
        let g = parse_grab("-1,0.5,2:0,-0.1,0").unwrap();
        assert_eq!(g.center, Vec3::new(-1.0, 0.5, 2.0));
        assert_eq!(g.displacement, Vec3::new(0.0, -0.1, 0.0));
        assert!(parse_grab("1,2:3,4,5").is_err());
        assert!(parse_grab("1,2,3").is_err());
        assert!(parse_grab("1,2,nan:0,0,0").is_err());
    }
}
