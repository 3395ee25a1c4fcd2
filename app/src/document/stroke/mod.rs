//! The stroke API the GUI drives: begin at a picked point (and any pinned ones), update with the
//! load since the start (the drag vector, or an affine brush's rotation, scale or strain), end.
//!
//! With the linear integrator every update deforms from the stroke-start pose (so the grabbed
//! point stays exactly under the cursor: u(c) = d). With RK4 every update carries the current
//! pose along the flow from the last update's load to this one, so the result follows the path
//! (see [`super::field`]). An update is the interactive preview: it touches only the vertices
//! inside the radius where the brush still moves [`CULL_TOLERANCE`] of its largest motion (for a
//! flow, of every centre the path has passed). [`Stroke::finish`], what goes into history and
//! into a file, evaluates the field on every vertex with no cut (a flow replays its path).
//! A set used by several instances is deformed through one of them (the picked one, else the
//! one whose surface is nearest the brush) and the others follow as linked duplicates.

mod end;

pub use end::{Ended, Ending, Finished};

use super::bvh::Bvh;
use super::field::{self, Integrator, Load, Placed, Segment, Tool};
use super::geometry::{Geometry, NormalRegion};
use super::mask;
use super::symmetry::{self, Pairing, PairingCache, WorldMirror};
use glam::{Mat3, Mat4, Vec3};
use kelvinlets::ParamError;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::Arc;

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
    /// How much of the field each vertex takes (1 − mask, 0 outside the connected parts);
    /// `None`: all of it.
    weights: Option<Vec<f32>>,
    /// With several brushes, each brush's vertices (indices into `start_world`) within the
    /// preview's radius of its centre: the linear preview evaluates it there only.
    near_brush: Vec<Vec<u32>>,
    normals: NormalRegion,
}

/// A stroke in progress.
#[derive(Debug, Clone)]
pub struct Stroke {
    tool: Tool,
    /// Every brush of the stroke: the picked point, then any pinned ones (all taking the same
    /// load), then the mirror images of all of those.
    centers: Vec<Vec3>,
    /// Each brush's map of the load: the identity, or a mirror's orthogonal part.
    maps: Vec<Mat3>,
    /// Which of the caller's loads each brush takes (see [`Stroke::update_loads`]).
    sources: Vec<usize>,
    /// How many centres the caller gave.
    users: usize,
    /// The sets that are kept exactly symmetric, with their pairings.
    pairings: Vec<(usize, Arc<Pairing>)>,
    /// Per set: how much of the field each vertex takes (`None`: all of it).
    weights: Vec<Option<Arc<Vec<f32>>>>,
    /// Each set the document has and the instance the brush is placed through.
    placements: Vec<(usize, usize)>,
    /// The sets the preview moves (those with vertices inside its radius).
    sets: Vec<SetStroke>,
    world_runs: Vec<Range<u32>>,
    fold_runs: Vec<Range<u32>>,
    /// The preview's radius and the fold radius (world units).
    radius: f32,
    fold_radius: f32,
    /// Where the preview's balls are centred (a flow's grab adds the centres it passes).
    covered: Vec<Vec3>,
    /// Every brush's load at every update so far, from zero: a flow's path, which the end
    /// replays.
    path: Vec<Vec<Load>>,
    /// Points carried along with the surface (the pins), as they were at the start.
    carried: Vec<Vec3>,
    /// How many times the preview's vertex set has grown (the viewport lays out again).
    generation: u32,
}

/// World vertices closer than this are uploaded as one run (fewer, larger GPU writes).
pub(crate) const RUN_GAP: u32 = 64;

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

/// The instance among `candidates` whose surface is nearest `p`.
fn nearest_instance(geometry: &Geometry, candidates: &[usize], p: Vec3) -> Option<usize> {
    candidates
        .iter()
        .copied()
        .map(|i| (i, distance2_to_instance(geometry, i, p)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// Per set, how much of the field each vertex takes: 1 − its painted mask, times 0 outside
/// the connected parts under the brushes' centres where the tool asks for that. `None` where
/// every vertex takes all of it.
fn stroke_weights(
    geometry: &Geometry,
    tool: &Tool,
    placements: &[(usize, usize)],
    centers: &[Vec3],
) -> Vec<Option<Arc<Vec<f32>>>> {
    let mut weights: Vec<Option<Vec<f32>>> = geometry
        .sets
        .iter()
        .map(|set| {
            (set.mask.len() == set.positions.len() && set.mask.iter().any(|&m| m > 0.0)).then(
                || {
                    set.mask
                        .iter()
                        .map(|&m| (1.0 - m).clamp(0.0, 1.0))
                        .collect()
                },
            )
        })
        .collect();
    if tool.connected_only {
        // the part under each centre: that of the nearest triangle of any placed set
        let mut chosen: Vec<Vec<u32>> = vec![Vec::new(); geometry.sets.len()];
        for &c in centers {
            let nearest = placements
                .iter()
                .flat_map(|&(s, i)| {
                    let inst = &geometry.instances[i];
                    let off = inst.world_offset as usize;
                    let set = &geometry.sets[s];
                    let world = &geometry.world_positions[off..off + set.positions.len()];
                    set.triangles[inst.triangles.clone()]
                        .par_iter()
                        .map(|t| (distance2_to_triangle(c, t.map(|v| world[v as usize])), t[0]))
                        .min_by(|a, b| a.0.total_cmp(&b.0))
                        .map(|(d, v)| (d, s, v))
                })
                .min_by(|a, b| a.0.total_cmp(&b.0));
            if let Some((_, s, v)) = nearest {
                chosen[s].push(v);
            }
        }
        for (s, picks) in chosen.iter().enumerate() {
            let n = geometry.sets[s].positions.len();
            let inside: Vec<bool> = if picks.is_empty() {
                vec![false; n]
            } else {
                let parts = mask::components(&geometry.sets[s]);
                let mut keep = vec![false; mask::count(&parts)];
                for &v in picks {
                    keep[parts[v as usize] as usize] = true;
                }
                parts.iter().map(|&p| keep[p as usize]).collect()
            };
            let w = weights[s].get_or_insert_with(|| vec![1.0; n]);
            for (w, &inside) in w.iter_mut().zip(&inside) {
                if !inside {
                    *w = 0.0;
                }
            }
        }
    }
    weights.into_iter().map(|w| w.map(Arc::new)).collect()
}

/// `to[i] = from[i] + w[i]·(to[i] − from[i])`: a masked vertex takes its weight's share of
/// the motion, an unmasked one all of it, a fully masked one none (bit for bit).
fn take_share(from: &[Vec3], to: &mut [Vec3], weights: &[f32]) {
    to.par_iter_mut()
        .zip(from.par_iter().zip(weights))
        .for_each(|(t, (f, &w))| {
            if w <= 0.0 {
                *t = *f;
            } else if w < 1.0 {
                *t = *f + (*t - *f) * w;
            }
        });
}

impl Stroke {
    /// Starts a linear grab at `center` (world space) with `shape`, evaluated from the
    /// stroke-start pose at every update: the paper's closed form (see [`Stroke::start`]).
    pub fn begin(
        geometry: &Geometry,
        shape: kelvinlets::BrushShape,
        center: Vec3,
        picked_instance: Option<usize>,
    ) -> Result<Stroke, ParamError> {
        Stroke::begin_near(geometry, None, shape, center, picked_instance)
    }

    /// [`Stroke::begin`], finding the vertices it may move through `tree` (the picking tree
    /// of `geometry`, following its positions; see [`Bvh::vertices_near`]) instead of a scan
    /// of every vertex: the same vertices, in time that grows with the brush's reach.
    pub fn begin_near(
        geometry: &Geometry,
        tree: Option<&Bvh>,
        shape: kelvinlets::BrushShape,
        center: Vec3,
        picked_instance: Option<usize>,
    ) -> Result<Stroke, ParamError> {
        let mut tool = Tool::grab(shape);
        tool.integrator = Integrator::Linear;
        let mut cache = PairingCache::default();
        let center = vec![center];
        Stroke::start_with(
            geometry,
            tree,
            tool,
            center,
            picked_instance,
            Vec::new(),
            &mut cache,
        )
    }

    /// Starts a stroke of `tool` at `centers` (world space; the first is the picked point,
    /// the others pinned ones, each taking the same load); `picked_instance` is the instance
    /// under the cursor, if known. `carried` points (the pins' markers) move with the field.
    pub fn start(
        geometry: &Geometry,
        tool: Tool,
        centers: Vec<Vec3>,
        picked_instance: Option<usize>,
        carried: Vec<Vec3>,
    ) -> Result<Stroke, ParamError> {
        let mut cache = PairingCache::default();
        Stroke::start_with(
            geometry,
            None,
            tool,
            centers,
            picked_instance,
            carried,
            &mut cache,
        )
    }

    /// [`Stroke::start`], with the symmetry pairings found so far (the session keeps them
    /// between strokes).
    pub fn start_with(
        geometry: &Geometry,
        tree: Option<&Bvh>,
        tool: Tool,
        centers: Vec<Vec3>,
        picked_instance: Option<usize>,
        carried: Vec<Vec3>,
        cache: &mut PairingCache,
    ) -> Result<Stroke, ParamError> {
        if centers.iter().any(|c| !c.is_finite()) {
            return Err(ParamError::NonFiniteVector("centre"));
        }
        let radius = tool.influence_radius(CULL_TOLERANCE)? as f32;
        let fold_radius = tool.influence_radius(FOLD_TOLERANCE)? as f32;
        let anchor = centers.first().copied().unwrap_or(Vec3::ZERO);
        let mut placements = Vec::new();
        for s in 0..geometry.sets.len() {
            let candidates: Vec<usize> = (0..geometry.instances.len())
                .filter(|&i| geometry.instances[i].set == s)
                .collect();
            let chosen = match picked_instance.filter(|p| candidates.contains(p)) {
                Some(p) => p,
                // the instance whose surface is there: a grab at a world point moves the copy
                // it touches (and so, through the set, every linked copy)
                None => match candidates.as_slice() {
                    [] => continue,
                    [only] => *only,
                    _ => nearest_instance(geometry, &candidates, anchor).unwrap_or(candidates[0]),
                },
            };
            placements.push((s, chosen));
        }
        // the instance being sculpted, whose frame the mirrors are in: found only for them
        // (without a pick, the nearest surface is a pass over every triangle of every set:
        // most of the 620 ms a begin took at 10M vertices in the bench)
        let sculpted = || {
            picked_instance
                .filter(|&i| i < geometry.instances.len())
                .or_else(|| {
                    let all: Vec<usize> = placements.iter().map(|&(_, i)| i).collect();
                    nearest_instance(geometry, &all, anchor)
                })
        };
        let users = centers.len();
        let mut maps = vec![Mat3::IDENTITY; users];
        let mut sources: Vec<usize> = (0..users).collect();
        let mut all_centers = centers;
        let mut pairings = Vec::new();
        if let Some(sculpted) = tool.symmetry.is_on().then(sculpted).flatten() {
            let frame = geometry.instances[sculpted].world_from_local;
            // the sets placed in the same frame are mirrored in it exactly
            let same_frame: Vec<usize> = placements
                .iter()
                .filter(|&&(_, i)| geometry.instances[i].world_from_local == frame)
                .map(|&(s, _)| s)
                .collect();
            let flips = symmetry::frame_flips(geometry, &tool.symmetry, frame);
            for flip in &flips {
                let mirror = WorldMirror::new(flip, frame);
                for u in 0..users {
                    all_centers.push(mirror.apply(all_centers[u]));
                    maps.push(mirror.linear);
                    sources.push(u);
                }
            }
            for &s in &same_frame {
                pairings.push((s, cache.get(s, &geometry.sets[s].original, &flips)));
            }
        }
        let weights = stroke_weights(geometry, &tool, &placements, &all_centers);
        // a set the brush may not move at all is left out
        placements.retain(|&(s, _)| {
            weights[s]
                .as_ref()
                .is_none_or(|w| w.iter().any(|&x| x > 0.0))
        });
        let path = vec![vec![Load::zero(tool.kind); all_centers.len()]];
        let mut stroke = Stroke {
            tool,
            covered: all_centers.clone(),
            centers: all_centers,
            maps,
            sources,
            users,
            pairings,
            weights,
            placements,
            sets: Vec::new(),
            world_runs: Vec::new(),
            fold_runs: Vec::new(),
            radius,
            fold_radius,
            path,
            carried,
            generation: 0,
        };
        stroke.build_sets(geometry, tree);
        Ok(stroke)
    }

    /// How many vertices of the symmetric sets found no mirror partner (`None` without
    /// symmetry).
    pub fn unpaired(&self) -> Option<usize> {
        (!self.pairings.is_empty()).then(|| self.pairings.iter().map(|(_, p)| p.unpaired()).sum())
    }

    /// Every brush centre: the picked point, the pins, then their mirror images.
    pub fn centers(&self) -> &[Vec3] {
        &self.centers
    }

    /// (Re)builds the preview's vertex sets: every vertex within the preview's radius of a
    /// covered centre, keeping the start and the preview's pose of those it already had.
    fn build_sets(&mut self, geometry: &Geometry, tree: Option<&Bvh>) {
        let mut sets = Vec::new();
        let mut fold_runs = Vec::new();
        // the tree answers for the positions it follows: those of the whole world mesh
        let tree = tree.filter(|t| t.num_triangles() == geometry.world_triangles.len());
        for &(s, chosen) in &self.placements {
            let n = geometry.sets[s].positions.len();
            let off = geometry.instances[chosen].world_offset as usize;
            let world = &geometry.world_positions[off..off + n];
            let old = self.sets.iter().find(|p| p.set == s);
            let mut indices = match tree {
                Some(tree) => {
                    let range = off as u32..(off + n) as u32;
                    let (p, t) = (&geometry.world_positions, &geometry.world_triangles);
                    let mut found = tree.vertices_near(p, t, range, &self.covered, self.radius);
                    for v in &mut found {
                        *v -= off as u32;
                    }
                    found
                }
                None => field::near(world, &self.covered, self.radius),
            };
            if let Some(old) = old {
                indices.extend(&old.indices);
                indices.sort_unstable();
                indices.dedup();
            }
            if indices.is_empty() {
                continue;
            }
            // the fold's ball lies inside the preview's: its vertices are among those found
            let fold = if self.fold_radius <= self.radius {
                field::near_among(world, &indices, &self.covered, self.fold_radius)
            } else {
                field::near(world, &self.covered, self.fold_radius)
            };
            fold_runs.extend(geometry.world_runs(s, &fold, 0));
            drop(fold);
            // where a vertex was in the old preview (its indices are sorted)
            let old_of = |v: u32| old.and_then(|o| Some((o, o.indices.binary_search(&v).ok()?)));
            let pick = |v: u32, of: fn(&SetStroke) -> &[Vec3], now: Vec3| {
                old_of(v).map_or(now, |(o, k)| of(o)[k])
            };
            let positions = &geometry.sets[s].positions;
            let start_world: Vec<Vec3> = indices
                .iter()
                .map(|&v| pick(v, |o| &o.start_world, world[v as usize]))
                .collect();
            let start_local = indices
                .iter()
                .map(|&v| pick(v, |o| &o.start_local, positions[v as usize]))
                .collect();
            let moved_world = indices
                .iter()
                .map(|&v| pick(v, |o| &o.moved_world, world[v as usize]))
                .collect();
            let weights = self.weights[s]
                .as_ref()
                .map(|w| indices.iter().map(|&v| w[v as usize]).collect());
            let normals = geometry.sets[s].normal_region(&indices);
            let near_brush = if self.centers.len() > 1 {
                let placed: Vec<Placed> = self
                    .centers
                    .iter()
                    .map(|&center| Placed {
                        center,
                        load: Load::zero(self.tool.kind),
                    })
                    .collect();
                field::near_each(&start_world, &placed, self.radius)
            } else {
                Vec::new()
            };
            sets.push(SetStroke {
                near_brush,
                normals,
                set: s,
                local_from_world: geometry.instances[chosen].local_from_world,
                moved_world,
                weights,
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
        self.sets = sets;
        self.world_runs = world_runs;
        self.fold_runs = fold_runs;
    }

    /// The world vertices an update can rewrite (positions or normals), as sorted runs: what
    /// the viewport re-uploads after each update.
    pub fn world_runs(&self) -> &[Range<u32>] {
        &self.world_runs
    }

    /// The world triangles (ascending, each once) with a corner among the vertices an update
    /// rewrites ([`Self::world_runs`], less the holes bridged there): every triangle the
    /// stroke can turn, which the viewport draws two-sided. Read off the normals' regions,
    /// which list them anyway (at 10M vertices, finding them again through the runs took a
    /// 1% press 3-5 ms).
    pub fn world_triangles(&self, geometry: &Geometry) -> Vec<u32> {
        let mut out = Vec::new();
        let mut first = 0u32;
        for inst in &geometry.instances {
            let placed = &inst.triangles;
            if let Some(set) = self.sets.iter().find(|p| p.set == inst.set) {
                let region = set.normals.triangles();
                let lo = region.partition_point(|&t| (t as usize) < placed.start);
                let hi = region.partition_point(|&t| (t as usize) < placed.end);
                out.extend(
                    region[lo..hi]
                        .iter()
                        .map(|&t| first + (t - placed.start as u32)),
                );
            }
            first += placed.len() as u32;
        }
        out
    }

    /// The world vertices (in every instance of their set) that the stroke can move by more
    /// than [`FOLD_TOLERANCE`] of the drag, as sorted runs.
    pub fn fold_runs(&self) -> &[Range<u32>] {
        &self.fold_runs
    }

    /// Counts the times the preview's vertex set grew (a flow's grab reaching new vertices):
    /// when it changes, [`Self::world_runs`] and [`Self::fold_runs`] did.
    pub fn generation(&self) -> u32 {
        self.generation
    }

    /// Number of vertices the stroke can move.
    pub fn num_affected(&self) -> usize {
        self.sets.iter().map(|s| s.indices.len()).sum()
    }

    /// The tool.
    pub fn tool(&self) -> &Tool {
        &self.tool
    }

    /// How many updates moved the stroke so far.
    pub fn updates(&self) -> usize {
        self.path.len() - 1
    }

    /// Every brush's load at the last update.
    pub fn loads(&self) -> &[Load] {
        self.path
            .last()
            .expect("the path starts with the zero loads")
    }

    fn placed(&self, loads: &[Load]) -> Vec<Placed> {
        self.centers
            .iter()
            .zip(loads)
            .map(|(&center, &load)| Placed { center, load })
            .collect()
    }

    fn segments(&self, from: &[Load], to: &[Load]) -> Vec<Segment> {
        self.centers
            .iter()
            .zip(from.iter().zip(to))
            .map(|(&center, (&from, &to))| Segment { center, from, to })
            .collect()
    }

    /// Deforms by a grab of `displacement` (world space) since the stroke's start: see
    /// [`Self::update_load`].
    pub fn update(
        &mut self,
        geometry: &mut Geometry,
        displacement: Vec3,
    ) -> Result<(), ParamError> {
        self.update_load(geometry, Load::Grab(displacement))
    }

    /// Moves the preview to `load` (the whole load since the stroke's start): the linear
    /// integrator evaluates it from the start pose, RK4 carries the preview's pose along the
    /// flow from the last update's load. Writes the result, with updated normals, into
    /// `geometry`.
    pub fn update_load(&mut self, geometry: &mut Geometry, load: Load) -> Result<(), ParamError> {
        let loads = vec![load; self.users];
        self.update_loads(geometry, &loads)
    }

    /// [`Self::update_load`] with a load for each centre the stroke was started with (in
    /// their order); the mirror images take theirs mirrored.
    pub fn update_loads(
        &mut self,
        geometry: &mut Geometry,
        loads: &[Load],
    ) -> Result<(), ParamError> {
        if loads.len() != self.users {
            return Err(ParamError::LengthMismatch {
                rest: self.users,
                out: loads.len(),
            });
        }
        if loads.iter().any(|l| !l.is_finite()) {
            return Err(ParamError::NonFiniteVector("load"));
        }
        self.tool.check(loads)?;
        let loads: Vec<Load> = self
            .sources
            .iter()
            .zip(&self.maps)
            .map(|(&u, &m)| loads[u].mirrored(m))
            .collect();
        let loads = loads.as_slice();
        let last = self.loads().to_vec();
        match self.tool.integrator {
            Integrator::Linear => {
                let placed = self.placed(loads);
                for s in &mut self.sets {
                    if s.near_brush.len() == placed.len() {
                        field::displace_linear_on(
                            &self.tool,
                            &placed,
                            &s.start_world,
                            &mut s.moved_world,
                            &s.near_brush,
                        )?;
                    } else {
                        field::displace_linear(
                            &self.tool,
                            &placed,
                            &s.start_world,
                            &mut s.moved_world,
                        )?;
                    }
                    if let Some(w) = &s.weights {
                        take_share(&s.start_world, &mut s.moved_world, w);
                    }
                }
            }
            Integrator::Rk4 => {
                if loads == last.as_slice() {
                    return Ok(());
                }
                self.cover(geometry, &last, loads);
                let segments = self.segments(&last, loads);
                for s in &mut self.sets {
                    let from = s.weights.as_ref().map(|_| s.moved_world.clone());
                    field::flow_near(&self.tool, &segments, &mut s.moved_world, self.radius)?;
                    if let (Some(w), Some(from)) = (&s.weights, from) {
                        take_share(&from, &mut s.moved_world, w);
                    }
                }
            }
        }
        self.path.push(loads.to_vec());
        for s in &mut self.sets {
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

    /// Grows the preview around where a flow's grab centres go from `from` to `to`: centres
    /// a quarter of the radius apart along the way, so the balls cover the path.
    fn cover(&mut self, geometry: &Geometry, from: &[Load], to: &[Load]) {
        let spacing = self.radius * 0.25;
        let mut grew = false;
        for (i, c) in self.centers.clone().into_iter().enumerate() {
            let (Load::Grab(a), Load::Grab(b)) = (from[i], to[i]) else {
                continue;
            };
            let pieces = ((b - a).length() / spacing).ceil().max(1.0) as usize;
            for k in 1..=pieces {
                let p = c + a + (b - a) * (k as f32 / pieces as f32);
                if self.covered.iter().all(|q| q.distance(p) > spacing) {
                    self.covered.push(p);
                    grew = true;
                }
            }
        }
        if grew {
            self.build_sets(geometry, None);
            self.generation += 1;
        }
    }

    /// How far the vertex that moved most went, as a fraction of the drag (world space);
    /// `None` before the stroke has moved, and for the affine brushes. The grabbed point
    /// itself moves by exactly the drag, but it is a point on a face: when the brush is small
    /// for the faces around it, every vertex moves much less, and the surface seems not to
    /// follow the cursor.
    pub fn largest_move_fraction(&self) -> Option<f32> {
        let Some(&Load::Grab(d)) = self.loads().first() else {
            return None;
        };
        let drag = d.length();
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

    /// The stroke's field applied to `points` (world space, at the stroke's start), with no
    /// cut: the closed form of the last load, or the flow along the whole path; each point
    /// takes its `weights` share, if given.
    fn carry(&self, points: &mut [Vec3], weights: Option<&[f32]>) -> Result<(), ParamError> {
        let rest = points.to_vec();
        self.carry_from(&rest, points, weights)
    }

    /// [`Self::carry`] of the points `rest` into `out` (of its length), the same bits: a
    /// stroke's end evaluates each piece of a large mesh so, with no copy of it made first.
    fn carry_from(
        &self,
        rest: &[Vec3],
        out: &mut [Vec3],
        weights: Option<&[f32]>,
    ) -> Result<(), ParamError> {
        match self.tool.integrator {
            Integrator::Linear => {
                let placed: Vec<Placed> = self
                    .placed(self.loads())
                    .into_iter()
                    .filter(|p| !p.load.is_zero())
                    .collect();
                if placed.is_empty() {
                    out.copy_from_slice(rest);
                    return Ok(());
                }
                field::displace_linear(&self.tool, &placed, rest, out)?;
                if let Some(w) = weights {
                    take_share(rest, out, w);
                }
                Ok(())
            }
            Integrator::Rk4 => {
                out.copy_from_slice(rest);
                for w in self.path.windows(2) {
                    let from = weights.map(|_| out.to_vec());
                    field::flow(&self.tool, &self.segments(&w[0], &w[1]), out)?;
                    if let (Some(weights), Some(from)) = (weights, from) {
                        take_share(&from, out, weights);
                    }
                }
                Ok(())
            }
        }
    }
}
