//! What a stroke applies to points: the brush kinds and their loads, one brush or several
//! superposed, as one closed-form (linear) step or integrated as a flow with RK4.
//!
//! Everything here works on plain slices of world points; [`super::stroke`] decides which
//! points, and writes them back into the document.

use glam::Vec3;
use kelvinlets::{BrushShape, GrabBrush, Material, ParamError};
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
}

impl BrushKind {
    /// Every kind, in the order the brush panel lists them.
    pub const ALL: [BrushKind; 1] = [BrushKind::Grab];

    /// What it does, for a tooltip.
    pub fn help(self) -> &'static str {
        match self {
            BrushKind::Grab => "G: the picked point follows the pointer in the view plane",
        }
    }

    /// The name the panel and the command line use.
    pub fn name(self) -> &'static str {
        match self {
            BrushKind::Grab => "Grab",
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
}

impl Load {
    /// No load of `kind`.
    pub fn zero(kind: BrushKind) -> Load {
        match kind {
            BrushKind::Grab => Load::Grab(Vec3::ZERO),
        }
    }

    /// The brush this load belongs to.
    pub fn kind(&self) -> BrushKind {
        match self {
            Load::Grab(_) => BrushKind::Grab,
        }
    }

    /// Whether this load moves nothing.
    pub fn is_zero(&self) -> bool {
        match *self {
            Load::Grab(d) => d == Vec3::ZERO,
        }
    }

    /// Whether every number is finite.
    pub fn is_finite(&self) -> bool {
        match *self {
            Load::Grab(d) => d.is_finite(),
        }
    }

    /// The load's size for the preview's hint and for sub-stepping: the grab's distance.
    pub fn magnitude(&self) -> f32 {
        match *self {
            Load::Grab(d) => d.length(),
        }
    }
}

/// The brush settings a stroke needs, validated once: the kind, the kernel shape and the
/// integrator.
#[derive(Debug, Clone)]
pub struct Tool {
    /// The grab's shape (also what the hover rings of a grab show).
    pub grab: BrushShape,
    /// Which brush.
    pub kind: BrushKind,
    /// Linear step or RK4 flow.
    pub integrator: Integrator,
    /// RK4 sub-steps per segment, instead of the automatic ε/4 rule.
    pub steps: Option<usize>,
}

impl Tool {
    /// A grab brush of `shape`, integrated as a flow.
    pub fn grab(shape: BrushShape) -> Tool {
        Tool {
            grab: shape,
            kind: BrushKind::Grab,
            integrator: Integrator::Rk4,
            steps: None,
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
        let _ = loads;
        Ok(())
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
        match self.kind {
            BrushKind::Grab => self.grab.influence_radius(tolerance),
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

fn one_linear(
    tool: &Tool,
    center: Vec3,
    load: Load,
    rest: &[Vec3],
    out: &mut [Vec3],
) -> Result<(), ParamError> {
    match load {
        Load::Grab(d) => GrabBrush::new(tool.grab.clone(), center, d)?.deform_par(rest, out),
    }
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
        _ => superposed_flow(tool, &segments, n, points),
    }
}

/// The load of segment `s` at parameter `t` ∈ [0, 1] and the load increment of one sub-step of
/// `n`, as a brush placed at its centre of that moment.
fn stage_brush(s: &Segment, t: f32, n: usize) -> Placed {
    match (s.from, s.to) {
        (Load::Grab(a), Load::Grab(b)) => Placed {
            center: s.center + a + (b - a) * t,
            load: Load::Grab((b - a) / n as f32),
        },
    }
}

/// Classical RK4 on the sum of the brushes' velocities: each stage evaluates every brush's
/// closed form for one sub-step's load at the stage's points.
fn superposed_flow(
    tool: &Tool,
    segments: &[Segment],
    n: usize,
    points: &mut [Vec3],
) -> Result<(), ParamError> {
    let len = points.len();
    let mut stage = vec![Vec3::ZERO; len];
    let mut moved = vec![Vec3::ZERO; len];
    let mut k = vec![Vec3::ZERO; len];
    let mut sum = vec![Vec3::ZERO; len];
    // k(x, t) = Σ_b u_b(x; t), written into `k`
    let velocity =
        |x: &[Vec3], t: f32, k: &mut [Vec3], moved: &mut [Vec3]| -> Result<(), ParamError> {
            k.fill(Vec3::ZERO);
            for s in segments {
                let b = stage_brush(s, t, n);
                one_linear(tool, b.center, b.load, x, moved)?;
                k.par_iter_mut()
                    .zip(moved.par_iter().zip(x))
                    .for_each(|(k, (m, x))| *k += *m - *x);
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

/// Sub-steps for a centre travel of `distance`: at most ε/4 each.
fn substeps_for(eps: f64, distance: f64) -> usize {
    ((distance / (0.25 * eps)).ceil() as usize).max(1)
}
