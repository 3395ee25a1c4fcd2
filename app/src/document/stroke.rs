//! The stroke API the GUI drives: begin at a picked point, update with the drag vector, end.
//!
//! Every update deforms from the stroke-start pose (so the grabbed point stays exactly under the
//! cursor: u(c) = d). An update is the interactive preview: it touches only the vertices inside
//! the radius where the brush still moves [`CULL_TOLERANCE`] of the drag. [`Stroke::finish`],
//! what goes into history and into a file, evaluates the field on every vertex with no cut.
//! A set used by several instances is deformed through one of them (the picked one, else the
//! one whose surface is nearest the brush) and the others follow as linked duplicates.

use super::geometry::{Geometry, NormalRegion};
use super::history::{Delta, Step};
use glam::{Mat4, Vec3};
use kelvinlets::{BrushShape, GrabBrush, ParamError};
use rayon::prelude::*;
use std::ops::Range;

/// Beyond the preview's radius a vertex would move by less than this fraction of the drag
/// (the stroke's end moves it anyway).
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
    /// Each set the document has and the instance the brush is placed through.
    placements: Vec<(usize, usize)>,
    /// The sets the preview moves (those with vertices inside its radius).
    sets: Vec<SetStroke>,
    world_runs: Vec<Range<u32>>,
    fold_runs: Vec<Range<u32>>,
    /// The last update's displacement.
    drag: Vec3,
}

/// World vertices closer than this are uploaded as one run (fewer, larger GPU writes).
const RUN_GAP: u32 = 64;

/// Squared distance from `p` to the triangle `abc` (Ericson, *Real-Time Collision Detection*,
/// 5.1.5: the closest point by Voronoi region).
fn distance2_to_triangle(p: Vec3, [a, b, c]: [Vec3; 3]) -> f32 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length_squared();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length_squared();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (ap - ab * v).length_squared();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length_squared();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (ap - ac * w).length_squared();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (bp - (c - b) * w).length_squared();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (ap - ab * v - ac * w).length_squared()
}

/// Squared distance from `p` to the surface of instance `i` (world space).
fn distance2_to_instance(geometry: &Geometry, i: usize, p: Vec3) -> f32 {
    let inst = &geometry.instances[i];
    let set = &geometry.sets[inst.set];
    let off = inst.world_offset as usize;
    let world = &geometry.world_positions[off..off + set.positions.len()];
    set.triangles[inst.triangles.clone()]
        .iter()
        .map(|t| distance2_to_triangle(p, t.map(|v| world[v as usize])))
        .fold(f32::INFINITY, f32::min)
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
        let mut placements = Vec::new();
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
                // the instance whose surface is there: a grab at a world point moves the copy
                // it touches (and so, through the set, every linked copy)
                None => match candidates.as_slice() {
                    [] => continue,
                    [only] => *only,
                    _ => candidates
                        .iter()
                        .copied()
                        .map(|i| (i, distance2_to_instance(geometry, i, center)))
                        .min_by(|a, b| a.1.total_cmp(&b.1))
                        .map_or(candidates[0], |(i, _)| i),
                },
            };
            placements.push((s, chosen));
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
            placements,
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

    /// Finishes the stroke: evaluates the last update's field on every vertex of every set,
    /// with no cut (the preview's [`CULL_TOLERANCE`] is for interactive frames, not for the
    /// state that history and export keep), and returns the undo step (the vertices that moved,
    /// before and after) and the world vertices this rewrote beyond the preview's, as sorted
    /// runs, for the viewport to upload.
    pub fn finish(self, geometry: &mut Geometry) -> (Step, Vec<Range<u32>>) {
        let brush = GrabBrush::new(self.shape.clone(), self.center, self.drag)
            .ok()
            .filter(|_| self.drag != Vec3::ZERO);
        let mut deltas = Vec::new();
        let mut runs = Vec::new();
        for &(s, instance) in &self.placements {
            let preview = self.sets.iter().find(|p| p.set == s);
            let n = geometry.sets[s].positions.len();
            let inst = &geometry.instances[instance];
            let off = inst.world_offset as usize;
            let local_from_world = inst.local_from_world;
            // the stroke-start pose, in world space and in the set's frame
            let mut start_world = geometry.world_positions[off..off + n].to_vec();
            let mut before = geometry.sets[s].positions.clone();
            if let Some(p) = preview {
                for (k, &v) in p.indices.iter().enumerate() {
                    start_world[v as usize] = p.start_world[k];
                    before[v as usize] = p.start_local[k];
                }
            }
            let mut after = before.clone();
            if let Some(brush) = &brush {
                let mut moved = vec![Vec3::ZERO; n];
                if brush.deform_par(&start_world, &mut moved).is_ok() {
                    let identity = local_from_world == Mat4::IDENTITY;
                    after
                        .par_iter_mut()
                        .zip(moved.par_iter().zip(&start_world))
                        .for_each(|(a, (m, w))| {
                            // a vertex the field leaves where it was keeps its exact local
                            // position (local → world → local need not round-trip)
                            if bits(*m) != bits(*w) {
                                *a = if identity {
                                    *m
                                } else {
                                    local_from_world.transform_point3(*m)
                                };
                            }
                        });
                }
            }
            let set = &mut geometry.sets[s];
            let mut beyond = Vec::new();
            for (v, (cur, new)) in set.positions.iter_mut().zip(&after).enumerate() {
                if bits(*cur) != bits(*new) {
                    *cur = *new;
                    beyond.push(v as u32);
                }
            }
            if !beyond.is_empty() {
                let region = set.normal_region(&beyond);
                set.update_normals_in(&region);
                geometry.refresh_set(s, &region.vertices);
                runs.extend(geometry.world_runs(s, &region.vertices, RUN_GAP));
            }
            let mut delta = Delta {
                set: s,
                indices: Vec::new(),
                before: Vec::new(),
                after: Vec::new(),
            };
            for (v, (b, a)) in before.iter().zip(&after).enumerate() {
                if bits(*a) != bits(*b) {
                    delta.indices.push(v as u32);
                    delta.before.push(*b);
                    delta.after.push(*a);
                }
            }
            if !delta.indices.is_empty() {
                deltas.push(delta);
            }
        }
        runs.sort_unstable_by_key(|r| r.start);
        (Step { deltas }, runs)
    }
}

/// A point's bits, for exact comparisons (−0 and 0 differ, as they do in a file).
fn bits(p: Vec3) -> [u32; 3] {
    p.to_array().map(f32::to_bits)
}
