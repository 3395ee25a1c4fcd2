//! The stroke API the GUI drives: begin at a picked point, update with the drag vector, end.
//!
//! Every update deforms from the stroke-start pose (so the grabbed point stays exactly under the
//! cursor: u(c) = d) and touches only the vertices inside the brush's influence radius. A set
//! used by several instances is deformed through one of them (the picked one, else the one
//! nearest the brush) and the others follow as linked duplicates.

use super::geometry::{Geometry, NormalRegion};
use super::history::{Delta, Step};
use glam::{Mat4, Vec3};
use kelvinlets::{BrushShape, GrabBrush, ParamError};
use std::ops::Range;

/// Beyond the influence radius a vertex would move by less than this fraction of the drag.
pub const CULL_TOLERANCE: f64 = 1e-4;

/// Where a grab moves points by less than this fraction of the drag (outside the brush's outer
/// ring) the motion is a gentle, nearly rigid drift that cannot fold the surface over itself;
/// inside, it can, and the viewport draws those triangles two-sided.
pub const FOLD_TOLERANCE: f64 = 1e-2;

#[derive(Debug, Clone)]
struct SetStroke {
    set: usize,
    local_from_world: Mat4,
    indices: Vec<u32>,
    start_world: Vec<Vec3>,
    start_local: Vec<Vec3>,
    moved_world: Vec<Vec3>,
    normals: NormalRegion,
}

/// A stroke in progress.
#[derive(Debug, Clone)]
pub struct Stroke {
    shape: BrushShape,
    center: Vec3,
    sets: Vec<SetStroke>,
    world_runs: Vec<Range<u32>>,
    fold_runs: Vec<Range<u32>>,
    /// The last update's displacement.
    drag: Vec3,
}

/// World vertices closer than this are uploaded as one run (fewer, larger GPU writes).
const RUN_GAP: u32 = 64;

fn distance_to_box(p: Vec3, lo: Vec3, hi: Vec3) -> f32 {
    (lo - p).max(p - hi).max(Vec3::ZERO).length()
}

impl Stroke {
    /// Starts a stroke grabbing `center` (world space) with `shape`; `picked_instance` is the
    /// instance under the cursor, if known.
    pub fn begin(
        geometry: &Geometry,
        shape: BrushShape,
        center: Vec3,
        picked_instance: Option<usize>,
    ) -> Result<Stroke, ParamError> {
        let radius = shape.influence_radius(CULL_TOLERANCE)? as f32;
        let fold_radius = shape.influence_radius(FOLD_TOLERANCE)? as f32;
        let mut sets = Vec::new();
        let mut fold_runs = Vec::new();
        for s in 0..geometry.sets.len() {
            let candidates: Vec<usize> = (0..geometry.instances.len())
                .filter(|&i| geometry.instances[i].set == s)
                .collect();
            let n = geometry.sets[s].positions.len();
            let world_of = |i: usize| {
                let off = geometry.instances[i].world_offset as usize;
                &geometry.world_positions[off..off + n]
            };
            let chosen = match picked_instance.filter(|p| candidates.contains(p)) {
                Some(p) => p,
                None => {
                    let Some(best) = candidates.iter().copied().min_by(|&a, &b| {
                        let d = |i: usize| {
                            let w = world_of(i);
                            let (lo, hi) = w
                                .iter()
                                .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| {
                                    (lo.min(p), hi.max(p))
                                });
                            distance_to_box(center, lo, hi)
                        };
                        d(a).total_cmp(&d(b))
                    }) else {
                        continue;
                    };
                    best
                }
            };
            let world = world_of(chosen);
            let r2 = radius * radius;
            let indices: Vec<u32> = (0..n as u32)
                .filter(|&v| (world[v as usize] - center).length_squared() <= r2)
                .collect();
            if indices.is_empty() {
                continue;
            }
            let start_world: Vec<Vec3> = indices.iter().map(|&v| world[v as usize]).collect();
            let start_local = indices
                .iter()
                .map(|&v| geometry.sets[s].positions[v as usize])
                .collect();
            let near: Vec<u32> = indices
                .iter()
                .copied()
                .filter(|&v| (world[v as usize] - center).length() <= fold_radius)
                .collect();
            fold_runs.extend(geometry.world_runs(s, &near, 0));
            let normals = geometry.sets[s].normal_region(&indices);
            sets.push(SetStroke {
                normals,
                set: s,
                local_from_world: geometry.instances[chosen].local_from_world,
                moved_world: start_world.clone(),
                indices,
                start_world,
                start_local,
            });
        }
        let mut world_runs: Vec<Range<u32>> = sets
            .iter()
            .flat_map(|s| geometry.world_runs(s.set, &s.normals.vertices, RUN_GAP))
            .collect();
        world_runs.sort_unstable_by_key(|r| r.start);
        fold_runs.sort_unstable_by_key(|r| r.start);
        Ok(Stroke {
            shape,
            center,
            sets,
            world_runs,
            fold_runs,
            drag: Vec3::ZERO,
        })
    }

    /// The world vertices an update can rewrite (positions or normals), as sorted runs: what
    /// the viewport re-uploads after each update.
    pub fn world_runs(&self) -> &[Range<u32>] {
        &self.world_runs
    }

    /// The world vertices (in every instance of their set) that the stroke can move by more
    /// than [`FOLD_TOLERANCE`] of the drag, as sorted runs.
    pub fn fold_runs(&self) -> &[Range<u32>] {
        &self.fold_runs
    }

    /// Number of vertices the stroke can move.
    pub fn num_affected(&self) -> usize {
        self.sets.iter().map(|s| s.indices.len()).sum()
    }

    /// Deforms the stroke-start pose by a grab of `displacement` (world space) and writes the
    /// result, with updated normals, into `geometry`.
    pub fn update(
        &mut self,
        geometry: &mut Geometry,
        displacement: Vec3,
    ) -> Result<(), ParamError> {
        let brush = GrabBrush::new(self.shape.clone(), self.center, displacement)?;
        self.drag = displacement;
        for s in &mut self.sets {
            brush.deform_par(&s.start_world, &mut s.moved_world)?;
            let set = &mut geometry.sets[s.set];
            let identity = s.local_from_world == Mat4::IDENTITY;
            for (&v, &w) in s.indices.iter().zip(&s.moved_world) {
                set.positions[v as usize] = if identity {
                    w
                } else {
                    s.local_from_world.transform_point3(w)
                };
            }
            set.update_normals_in(&s.normals);
            geometry.refresh_set(s.set, &s.normals.vertices);
        }
        Ok(())
    }

    /// How far the vertex that moved most went, as a fraction of the drag (world space);
    /// `None` before the stroke has moved. The grabbed point itself moves by exactly the drag,
    /// but it is a point on a face: when the brush is small for the faces around it, every
    /// vertex moves much less, and the surface seems not to follow the cursor.
    pub fn largest_move_fraction(&self) -> Option<f32> {
        let drag = self.drag.length();
        (drag > 0.0).then(|| {
            let largest = self
                .sets
                .iter()
                .flat_map(|s| s.start_world.iter().zip(&s.moved_world))
                .map(|(a, b)| a.distance(*b))
                .fold(0.0, f32::max);
            largest / drag
        })
    }

    /// Finishes the stroke and returns its undo step (the vertices that moved, before and
    /// after).
    pub fn end(self, geometry: &Geometry) -> Step {
        let deltas = self
            .sets
            .into_iter()
            .filter_map(|s| {
                let set = &geometry.sets[s.set];
                let mut delta = Delta {
                    set: s.set,
                    indices: Vec::new(),
                    before: Vec::new(),
                    after: Vec::new(),
                };
                for (&v, &before) in s.indices.iter().zip(&s.start_local) {
                    let after = set.positions[v as usize];
                    if after.to_array().map(f32::to_bits) != before.to_array().map(f32::to_bits) {
                        delta.indices.push(v);
                        delta.before.push(before);
                        delta.after.push(after);
                    }
                }
                (!delta.indices.is_empty()).then_some(delta)
            })
            .collect();
        Step { deltas }
    }
}
