//! What a stroke applies to points: the brush kinds and their loads, one brush or several
//! superposed, as one closed-form (linear) step or integrated as a flow with RK4.
//!
//! Everything here works on plain slices of world points; [`super::stroke`] decides which
//! points, and writes them back into the document.

use super::symmetry::Symmetry;
use glam::{Mat3, Vec3};
use kelvinlets::{
    AffineBrush, AffineKind, AffineShape, BrushShape, Falloff, GrabBrush, GrabFlow, Material,
    ParamError, substeps_for,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Which brush a stroke uses.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
pub enum BrushKind {
    /// Move the picked point by the drag.
    #[default]
    Grab,
    /// Turn about an axis through the picked point.
    Twist,
    /// Inflate or deflate about the picked point.
    Scale,
    /// Stretch along an axis and squeeze across it.
    Pinch,
}

impl BrushKind {
    /// Every kind, in the order the brush panel lists them.
    pub const ALL: [BrushKind; 4] = [
        BrushKind::Grab,
        BrushKind::Twist,
        BrushKind::Scale,
        BrushKind::Pinch,
    ];

    /// The affine kernel's kind, for the brushes that are not the grab.
    pub fn affine(self) -> Option<AffineKind> {
        match self {
            BrushKind::Grab => None,
            BrushKind::Twist => Some(AffineKind::Twist),
            BrushKind::Scale => Some(AffineKind::Scale),
            BrushKind::Pinch => Some(AffineKind::Pinch),
        }
    }

    /// Whether it is an affine brush (twist, scale, pinch), which exists for the smooth
    /// kernels only.
    pub fn is_affine(self) -> bool {
        self.affine().is_some()
    }

    /// What it does, for a tooltip.
    pub fn help(self) -> &'static str {
        match self {
            BrushKind::Grab => "G: the picked point follows the pointer in the view plane",
            BrushKind::Twist => {
                "T: turns the surface about the view axis through the picked point; the angle \
                 follows the pointer around it, like a knob"
            }
            BrushKind::Scale => {
                "S: inflates (drag up) or deflates (drag down) the surface around the picked point"
            }
            BrushKind::Pinch => {
                "P: stretches the surface along the drag's direction and squeezes it across, by \
                 the drag's length over ε"
            }
        }
    }

    /// The name the panel and the command line use.
    pub fn name(self) -> &'static str {
        match self {
            BrushKind::Grab => "Grab",
            BrushKind::Twist => "Twist",
            BrushKind::Scale => "Scale",
            BrushKind::Pinch => "Pinch",
        }
    }
}

/// How a stroke turns its load into motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Integrator {
    /// The paper's closed form: one evaluation of the field for the whole load, from the
    /// stroke-start pose.
    Linear,
    /// The load grows along the drag and every point follows the field as a flow, integrated
    /// with classical RK4 (sub-steps: the centre moves at most ε/4 per sub-step, unless
    /// `steps` says how many each segment gets).
    #[default]
    Rk4,
}

/// A brush's load since the start of its stroke, in world space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Load {
    /// The grabbed point moves by this displacement.
    Grab(Vec3),
    /// A rotation vector: axis × angle in radians (∇u(c) = [q]×).
    Twist(Vec3),
    /// The relative scale s at the centre (∇u(c) = s·I; s > −1).
    Scale(f32),
    /// Axis × strain: stretch s along â, −s/2 across it (∇u(c) = s·(3/2·ââᵀ − 1/2·I)).
    Pinch(Vec3),
}

impl Load {
    /// No load of `kind`.
    pub fn zero(kind: BrushKind) -> Load {
        match kind {
            BrushKind::Grab => Load::Grab(Vec3::ZERO),
            BrushKind::Twist => Load::Twist(Vec3::ZERO),
            BrushKind::Scale => Load::Scale(0.0),
            BrushKind::Pinch => Load::Pinch(Vec3::ZERO),
        }
    }

    /// An affine load's matrix ∇u(c) (`None` for the grab).
    pub fn matrix(&self) -> Option<Mat3> {
        match *self {
            Load::Grab(_) => None,
            Load::Twist(q) => Some(Mat3::from_cols(
                Vec3::new(0.0, q.z, -q.y),
                Vec3::new(-q.z, 0.0, q.x),
                Vec3::new(q.y, -q.x, 0.0),
            )),
            Load::Scale(s) => Some(Mat3::from_diagonal(Vec3::splat(s))),
            Load::Pinch(v) => {
                let s = v.length();
                if s == 0.0 {
                    return Some(Mat3::ZERO);
                }
                let a = v / s;
                let outer = Mat3::from_cols(a * a.x, a * a.y, a * a.z);
                Some((outer * 1.5 - Mat3::IDENTITY * 0.5) * s)
            }
        }
    }

    /// The brush this load belongs to.
    pub fn kind(&self) -> BrushKind {
        match self {
            Load::Grab(_) => BrushKind::Grab,
            Load::Twist(_) => BrushKind::Twist,
            Load::Scale(_) => BrushKind::Scale,
            Load::Pinch(_) => BrushKind::Pinch,
        }
    }

    /// Whether this load moves nothing.
    pub fn is_zero(&self) -> bool {
        match *self {
            Load::Grab(d) | Load::Twist(d) | Load::Pinch(d) => d == Vec3::ZERO,
            Load::Scale(s) => s == 0.0,
        }
    }

    /// The load of the brush's mirror image under the orthogonal map `m` (a reflection or a
    /// product of them): a displacement or an axis turns with `m`, a rotation vector is an
    /// axial vector and also flips with det `m`, a scale is unchanged. For an affine load this
    /// is the matrix `m F mᵀ`.
    pub fn mirrored(&self, m: Mat3) -> Load {
        if m == Mat3::IDENTITY {
            return *self;
        }
        match *self {
            Load::Grab(d) => Load::Grab(m * d),
            Load::Twist(q) => Load::Twist(m * q * m.determinant().signum()),
            Load::Scale(s) => Load::Scale(s),
            Load::Pinch(v) => Load::Pinch(m * v),
        }
    }

    /// The load scaled by `k` (a brush's strength): the displacement, the rotation angle, the
    /// relative scale or the strain.
    pub fn scaled(&self, k: f32) -> Load {
        match *self {
            Load::Grab(d) => Load::Grab(d * k),
            Load::Twist(q) => Load::Twist(q * k),
            Load::Scale(s) => Load::Scale(s * k),
            Load::Pinch(v) => Load::Pinch(v * k),
        }
    }

    /// Whether every number is finite.
    pub fn is_finite(&self) -> bool {
        match *self {
            Load::Grab(d) | Load::Twist(d) | Load::Pinch(d) => d.is_finite(),
            Load::Scale(s) => s.is_finite(),
        }
    }
}

/// The brush settings a stroke needs, validated once: the kind, the kernel shape and the
/// integrator.
#[derive(Debug, Clone)]
pub struct Tool {
    /// The grab's shape (also what the hover rings of a grab show).
    pub grab: BrushShape,
    /// The affine brushes' shape, where the settings have one (smooth kernels only).
    pub affine: Result<AffineShape, ParamError>,
    /// Which brush.
    pub kind: BrushKind,
    /// Linear step or RK4 flow.
    pub integrator: Integrator,
    /// RK4 sub-steps per segment, instead of the automatic ε/4 rule.
    pub steps: Option<usize>,
    /// Mirror the stroke (see [`super::symmetry`]).
    pub symmetry: Symmetry,
    /// Move only the connected parts under the brushes' centres.
    pub connected_only: bool,
}

impl Tool {
    /// A grab brush of `shape`, integrated as a flow (the affine brushes get the same ε, ν and
    /// locality where `shape` is smooth).
    pub fn grab(shape: BrushShape) -> Tool {
        let affine = AffineShape::new(shape.eps(), shape.material(), shape.falloff());
        Tool {
            affine,
            grab: shape,
            kind: BrushKind::Grab,
            integrator: Integrator::Rk4,
            steps: None,
            symmetry: Symmetry::default(),
            connected_only: false,
        }
    }

    /// Overrides the automatic RK4 sub-step count per segment (`None` or 0: automatic).
    pub fn with_steps(mut self, steps: Option<usize>) -> Tool {
        self.steps = steps.filter(|&n| n > 0);
        self
    }

    /// Refuses loads this tool has no shape for (an affine load where the settings allow
    /// only the grab).
    pub fn check(&self, loads: &[Load]) -> Result<(), ParamError> {
        match &self.affine {
            Err(e) if loads.iter().any(|l| l.kind().is_affine()) => Err(e.clone()),
            _ => Ok(()),
        }
    }

    /// The same tool with its affine shape built on the smooth kernel of `locality` (the
    /// window greys sharpness out for the affine brushes rather than refusing them).
    pub fn with_smooth_affine(mut self, locality: f64) -> Tool {
        self.affine = AffineShape::new(
            self.eps(),
            self.material(),
            Falloff::Sharp {
                sharpness: 0.0,
                locality,
            },
        );
        self
    }

    /// ε in world units.
    pub fn eps(&self) -> f64 {
        self.grab.eps()
    }

    /// The material.
    pub fn material(&self) -> Material {
        self.grab.material()
    }

    /// Distance from a brush centre beyond which this tool moves points by less than
    /// `tolerance` of its largest motion.
    pub fn influence_radius(&self, tolerance: f64) -> Result<f64, ParamError> {
        match self.kind.affine() {
            None => self.grab.influence_radius(tolerance),
            Some(kind) => self.affine.clone()?.influence_radius(kind, tolerance),
        }
    }
}

/// One brush of a stroke: where it acts at the stroke's start, and its load.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placed {
    /// The picked point (world space).
    pub center: Vec3,
    /// Its load.
    pub load: Load,
}

/// `out[i] = rest[i] + Σ u_b(rest[i])`: the closed form of every brush at once, evaluated at
/// the same points (a single brush is its pass, bit for bit).
pub fn displace_linear(
    tool: &Tool,
    brushes: &[Placed],
    rest: &[Vec3],
    out: &mut [Vec3],
) -> Result<(), ParamError> {
    match brushes {
        [] => {
            out.copy_from_slice(rest);
            Ok(())
        }
        [one] => one_linear(tool, one.center, one.load, rest, out),
        _ => {
            let mut total = vec![Vec3::ZERO; rest.len()];
            let mut moved = vec![Vec3::ZERO; rest.len()];
            for b in brushes {
                one_linear(tool, b.center, b.load, rest, &mut moved)?;
                total
                    .par_iter_mut()
                    .zip(moved.par_iter().zip(rest))
                    .for_each(|(t, (m, r))| *t += *m - *r);
            }
            out.par_iter_mut()
                .zip(rest.par_iter().zip(&total))
                .for_each(|(o, (r, t))| *o = *r + *t);
            Ok(())
        }
    }
}

/// [`displace_linear`] for an interactive preview: each brush is evaluated only at the points
/// within `radius` of its centre, beyond which it moves a point by less than the preview's
/// tolerance (so brushes far apart, such as mirror images, cost one brush each, not all of
/// them at every point). A single brush is [`displace_linear`] itself.
pub fn displace_linear_near(
    tool: &Tool,
    brushes: &[Placed],
    rest: &[Vec3],
    out: &mut [Vec3],
    radius: f32,
) -> Result<(), ParamError> {
    if brushes.len() < 2 {
        return displace_linear(tool, brushes, rest, out);
    }
    let near = near_each(rest, brushes, radius);
    displace_linear_on(tool, brushes, rest, out, &near)
}

/// For each brush, the points within `radius` of its centre (what [`displace_linear_on`]
/// evaluates it at).
pub fn near_each(points: &[Vec3], brushes: &[Placed], radius: f32) -> Vec<Vec<u32>> {
    brushes
        .iter()
        .map(|b| near(points, &[b.center], radius))
        .collect()
}

/// [`displace_linear_near`] with each brush's points given (`near[b]`, indices into `rest`).
pub fn displace_linear_on(
    tool: &Tool,
    brushes: &[Placed],
    rest: &[Vec3],
    out: &mut [Vec3],
    near: &[Vec<u32>],
) -> Result<(), ParamError> {
    let mut total = vec![Vec3::ZERO; rest.len()];
    for (b, idx) in brushes.iter().zip(near) {
        let points: Vec<Vec3> = idx.par_iter().map(|&i| rest[i as usize]).collect();
        let mut moved = vec![Vec3::ZERO; points.len()];
        one_linear(tool, b.center, b.load, &points, &mut moved)?;
        for ((&i, m), p) in idx.iter().zip(&moved).zip(&points) {
            total[i as usize] += *m - *p;
        }
    }
    out.par_iter_mut()
        .zip(rest.par_iter().zip(&total))
        .for_each(|(o, (r, t))| *o = *r + *t);
    Ok(())
}

/// The points within `radius` of any of `centers`, in order (a preview's vertex set, or one
/// brush's part of it).
pub fn near(points: &[Vec3], centers: &[Vec3], radius: f32) -> Vec<u32> {
    let r2 = radius * radius;
    (0..points.len() as u32)
        .into_par_iter()
        .filter(|&i| {
            let p = points[i as usize];
            centers.iter().any(|c| (p - *c).length_squared() <= r2)
        })
        .collect()
}

/// The points of `among` (ascending indices into `points`) within `radius` of any of
/// `centers`: [`near`] where its answer is known to lie among them (the same test, so the
/// same points).
pub fn near_among(points: &[Vec3], among: &[u32], centers: &[Vec3], radius: f32) -> Vec<u32> {
    let r2 = radius * radius;
    among
        .par_iter()
        .copied()
        .filter(|&i| {
            let p = points[i as usize];
            centers.iter().any(|c| (p - *c).length_squared() <= r2)
        })
        .collect()
}

fn one_linear(
    tool: &Tool,
    center: Vec3,
    load: Load,
    rest: &[Vec3],
    out: &mut [Vec3],
) -> Result<(), ParamError> {
    // the kinds' own constructors, which evaluate only the factors their matrix needs
    let affine = || tool.affine.clone();
    match load {
        Load::Grab(d) => GrabBrush::new(tool.grab.clone(), center, d)?.deform_par(rest, out),
        Load::Twist(q) => AffineBrush::twist(affine()?, center, q)?.deform_par(rest, out),
        Load::Scale(s) => AffineBrush::scale(affine()?, center, s)?.deform_par(rest, out),
        Load::Pinch(v) => AffineBrush::pinch(affine()?, center, v)?.deform_par(rest, out),
    }
}

fn affine_linear(
    tool: &Tool,
    center: Vec3,
    m: Mat3,
    rest: &[Vec3],
    out: &mut [Vec3],
) -> Result<(), ParamError> {
    AffineBrush::new(tool.affine.clone()?, center, m)?.deform_par(rest, out)
}

/// A brush's part of one flow segment: its centre at the segment's start and its load at
/// both ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// The picked point (world space, at the stroke's start).
    pub center: Vec3,
    /// The load at the segment's start.
    pub from: Load,
    /// The load at its end.
    pub to: Load,
}

/// The sub-steps a segment needs: the ε/4 rule of the brush that moves most, or the tool's
/// override.
pub fn substeps(tool: &Tool, segments: &[Segment]) -> usize {
    if let Some(n) = tool.steps {
        return n.max(1);
    }
    segments
        .iter()
        .map(|s| match (s.from, s.to) {
            (Load::Grab(a), Load::Grab(b)) => substeps_for(tool.eps(), (b - a).length() as f64),
            // the matrix grows by at most 1/4 a sub-step (Frobenius norm, which bounds the
            // spectral one): a point at distance ε from the centre moves at most ε/4
            (from, to) => {
                let dm = matrix_of(to) - matrix_of(from);
                let norm = dm.to_cols_array().iter().map(|x| x * x).sum::<f32>().sqrt();
                ((norm as f64 * 4.0).ceil() as usize).max(1)
            }
        })
        .max()
        .unwrap_or(1)
}

/// Carries `points` along one segment of the flow of every brush at once: each grab's centre
/// moves from `center + from` to `center + to`, each affine brush's matrix grows from `from`
/// to `to`. One brush runs its fused pass; several superpose their velocities in one RK4.
pub fn flow(tool: &Tool, segments: &[Segment], points: &mut [Vec3]) -> Result<(), ParamError> {
    let segments: Vec<Segment> = segments
        .iter()
        .copied()
        .filter(|s| s.from != s.to)
        .collect();
    let n = substeps(tool, &segments);
    match segments.as_slice() {
        [] => Ok(()),
        // one grab: the kernels' fused pass (every sub-step of a point in registers)
        [
            Segment {
                center,
                from: Load::Grab(a),
                to: Load::Grab(b),
            },
        ] => {
            let rest = points.to_vec();
            GrabFlow::new(tool.grab.clone(), *center + *a, *center + *b)?
                .with_substeps(n)?
                .deform_par(&rest, points)
        }
        _ => superposed_flow_on(tool, &segments, n, points, None),
    }
}

/// [`flow`] for an interactive preview: in a flow of several brushes, each moves only the
/// points within `radius` of where its centre goes during the segment (see
/// [`displace_linear_near`]). A single brush is [`flow`] itself.
pub fn flow_near(
    tool: &Tool,
    segments: &[Segment],
    points: &mut [Vec3],
    radius: f32,
) -> Result<(), ParamError> {
    let segments: Vec<Segment> = segments
        .iter()
        .copied()
        .filter(|s| s.from != s.to)
        .collect();
    if segments.len() < 2 {
        return flow(tool, &segments, points);
    }
    let n = substeps(tool, &segments);
    // a grab's centre sweeps from c + a to c + b: points near any of a few stops along it
    let reach: Vec<Vec<u32>> = segments
        .iter()
        .map(|s| {
            let stops: Vec<Vec3> = match (s.from, s.to) {
                (Load::Grab(a), Load::Grab(b)) => {
                    let pieces = ((b - a).length() / (radius * 0.25)).ceil().clamp(1.0, 64.0);
                    (0..=pieces as usize)
                        .map(|k| s.center + a + (b - a) * (k as f32 / pieces))
                        .collect()
                }
                _ => vec![s.center],
            };
            near(points, &stops, radius)
        })
        .collect();
    superposed_flow_on(tool, &segments, n, points, Some(&reach))
}

fn matrix_of(load: Load) -> Mat3 {
    load.matrix().unwrap_or(Mat3::ZERO)
}

/// One sub-step's brush at a stage of a flow segment.
#[derive(Debug, Clone, Copy)]
enum Stage {
    Grab { center: Vec3, d: Vec3 },
    Affine { center: Vec3, m: Mat3 },
}

/// Segment `s` at parameter `t` ∈ [0, 1], with the load increment of one sub-step of `n`: a
/// grab's centre has moved along the drag; an affine brush stays at its centre, its matrix
/// growing linearly from the segment's start to its end.
fn stage_brush(s: &Segment, t: f32, n: usize) -> Stage {
    match (s.from, s.to) {
        (Load::Grab(a), Load::Grab(b)) => Stage::Grab {
            center: s.center + a + (b - a) * t,
            d: (b - a) / n as f32,
        },
        (from, to) => Stage::Affine {
            center: s.center,
            m: (matrix_of(to) - matrix_of(from)) * (1.0 / n as f32),
        },
    }
}

/// Classical RK4 on the sum of the brushes' velocities: each stage evaluates every brush's
/// closed form for one sub-step's load at the stage's points (at `reach[b]`'s points only,
/// where given).
fn superposed_flow_on(
    tool: &Tool,
    segments: &[Segment],
    n: usize,
    points: &mut [Vec3],
    reach: Option<&[Vec<u32>]>,
) -> Result<(), ParamError> {
    let len = points.len();
    let mut stage = vec![Vec3::ZERO; len];
    let mut moved = vec![Vec3::ZERO; len];
    let mut k = vec![Vec3::ZERO; len];
    let mut sum = vec![Vec3::ZERO; len];
    let mut gathered: Vec<Vec3> = Vec::new();
    // k(x, t) = Σ_b u_b(x; t), written into `k`
    let mut velocity =
        |x: &[Vec3], t: f32, k: &mut [Vec3], moved: &mut [Vec3]| -> Result<(), ParamError> {
            k.fill(Vec3::ZERO);
            for (b, s) in segments.iter().enumerate() {
                let brush = |at: &[Vec3], out: &mut [Vec3]| match stage_brush(s, t, n) {
                    Stage::Grab { center, d } => one_linear(tool, center, Load::Grab(d), at, out),
                    Stage::Affine { center, m } => affine_linear(tool, center, m, at, out),
                };
                match reach.map(|r| r[b].as_slice()) {
                    None => {
                        brush(x, moved)?;
                        k.par_iter_mut()
                            .zip(moved.par_iter().zip(x))
                            .for_each(|(k, (m, x))| *k += *m - *x);
                    }
                    Some(idx) => {
                        gathered.clear();
                        gathered.extend(idx.iter().map(|&i| x[i as usize]));
                        let out = &mut moved[..idx.len()];
                        brush(&gathered, out)?;
                        for ((&i, m), p) in idx.iter().zip(out.iter()).zip(&gathered) {
                            k[i as usize] += *m - *p;
                        }
                    }
                }
            }
            Ok(())
        };
    for step in 0..n {
        let t0 = step as f32 / n as f32;
        let h = 1.0 / n as f32;
        // k1
        velocity(points, t0, &mut k, &mut moved)?;
        sum.copy_from_slice(&k);
        stage
            .par_iter_mut()
            .zip(points.par_iter().zip(&k))
            .for_each(|(s, (p, k))| *s = *p + *k * 0.5);
        // k2
        velocity(&stage, t0 + 0.5 * h, &mut k, &mut moved)?;
        sum.par_iter_mut().zip(&k).for_each(|(s, k)| *s += *k * 2.0);
        stage
            .par_iter_mut()
            .zip(points.par_iter().zip(&k))
            .for_each(|(s, (p, k))| *s = *p + *k * 0.5);
        // k3
        velocity(&stage, t0 + 0.5 * h, &mut k, &mut moved)?;
        sum.par_iter_mut().zip(&k).for_each(|(s, k)| *s += *k * 2.0);
        stage
            .par_iter_mut()
            .zip(points.par_iter().zip(&k))
            .for_each(|(s, (p, k))| *s = *p + *k);
        // k4
        velocity(&stage, t0 + h, &mut k, &mut moved)?;
        points
            .par_iter_mut()
            .zip(sum.par_iter().zip(&k))
            .for_each(|(p, (s, k))| *p += (*s + *k) / 6.0);
    }
    Ok(())
}
