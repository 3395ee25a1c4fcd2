//! The exact end of a stroke (see [`Stroke::finish_all`]), in three stages, so that its
//! O(mesh) part can run on another thread while the window goes on drawing the preview:
//!
//! 1. [`Stroke::release`] moves the vertex sets the stroke may move out of the geometry (no
//!    array is copied; the loaded positions and the masks stay, as do the world copies that
//!    the window draws and picks on);
//! 2. [`Ending::run`] evaluates the field on every vertex with no cut, diffs, encodes the undo
//!    delta and recomputes the normals: the part that grows with the mesh (at 10M vertices
//!    a few hundred milliseconds of memory traffic, since a Kelvinlet's far field moves every
//!    vertex by a few ulps). [`Ending::leaving_far_normals`] leaves a far field's normals
//!    (nearly half of it) to a worker of their own, after the step is recorded: see
//!    [`crate::document::owed_normals`];
//! 3. [`Ended::settle`] puts the sets back and refreshes their world copies.
//!
//! The result is the same to the bit whichever thread runs stage 2.

use super::{RUN_GAP, Stroke};
use crate::document::bvh::{Motion, Refit};
use crate::document::geometry::{Geometry, Rewritten, VertexSet, bits};
use crate::document::history::{self, Delta, PIECE, Step};
use glam::{Mat4, Vec3};
use rayon::prelude::*;
use std::ops::Range;

/// What [`Stroke::finish_all`] did.
#[derive(Debug, Clone)]
pub struct Finished {
    /// The undo step: the vertices that moved, before and after.
    pub step: Step,
    /// The world vertices the end rewrote beyond the preview's, as sorted runs.
    pub runs: Vec<Range<u32>>,
    /// The carried points (the pins) where the stroke took them.
    pub carried: Vec<Vec3>,
    /// How the picking tree must follow: see [`Refit`].
    pub refit: Refit,
    /// The sets whose normals were left to be recomputed (see [`Ending::leaving_far_normals`]):
    /// their world copies have the new positions and the normals as they were.
    pub normals_left: Vec<usize>,
    /// The sets whose normals were all recomputed.
    pub normals_redone: Vec<usize>,
}

/// How a set is placed in the world by the instance a stroke moves it through.
#[derive(Debug, Clone, Copy)]
struct Placement {
    world_from_local: Mat4,
    local_from_world: Mat4,
    /// Whether the set has one world copy (instances sharing it included): only then does the
    /// end's measured motion bound every moved world vertex.
    one_copy: bool,
    /// Whether the placement is the identity (decided once, not per vertex).
    in_place: bool,
}

impl Placement {
    /// A local position placed in the world exactly as the world copy holds it (the same
    /// operations as [`Geometry::refresh_instance`]).
    fn world(&self, p: Vec3) -> Vec3 {
        if self.in_place {
            p
        } else {
            self.world_from_local.transform_point3(p)
        }
    }

    /// A world position in the set's frame.
    fn local(&self, p: Vec3) -> Vec3 {
        if self.in_place {
            p
        } else {
            self.local_from_world.transform_point3(p)
        }
    }
}

/// One piece of a set evaluated by [`Stroke::evaluate_piece`].
struct Piece {
    /// The piece's stroke-start pose in world space, where it is not the pose in the set's
    /// frame itself (`None`: the set is placed in the world as it is).
    world_pose: Option<Vec<Vec3>>,
    /// The preview's vertices in the piece: `listed[lo..hi]`.
    lo: usize,
    hi: usize,
    /// Whether the field could be evaluated (if not, `after` is `before`).
    evaluated: bool,
}

/// A set taken out of the geometry for the end.
#[derive(Debug, Clone)]
struct Taken {
    set: usize,
    placement: Placement,
    vertices: VertexSet,
}

/// Stage 2's input: the stroke and the sets it may move (see the module docs). `Send`, so it
/// can run on any thread; the geometry it came from must get [`Ended::settle`] before anything
/// else reads or writes those sets.
#[derive(Debug)]
pub struct Ending {
    stroke: Stroke,
    sets: Vec<Taken>,
    /// Whether a set that the field moves nearly all of keeps its normals as they were, to be
    /// recomputed after (see [`Self::leaving_far_normals`]).
    far_normals_later: bool,
}

/// A set after stage 2.
#[derive(Debug, Clone)]
struct Done {
    taken: Taken,
    delta: Option<Delta>,
    rewritten: Rewritten,
    refit: Refit,
}

/// Stage 2's result, to [`Ended::settle`] into the geometry the sets came from.
#[derive(Debug, Clone, Default)]
pub struct Ended {
    sets: Vec<Done>,
    carried: Vec<Vec3>,
}

impl Stroke {
    /// Finishes the stroke: see [`Self::finish_all`]; returns the undo step and the runs.
    pub fn finish(self, geometry: &mut Geometry) -> (Step, Vec<Range<u32>>) {
        let f = self.finish_all(geometry);
        (f.step, f.runs)
    }

    /// Finishes the stroke: evaluates the field on every vertex of every set, with no cut
    /// (the preview's [`super::CULL_TOLERANCE`] is for interactive frames, not for the state
    /// that history and export keep), and returns the undo step (the vertices that moved,
    /// before and after), the world vertices this rewrote beyond the preview's, as sorted
    /// runs, for the viewport to upload, and the carried points moved. The three stages of
    /// the module docs, on this thread.
    pub fn finish_all(self, geometry: &mut Geometry) -> Finished {
        self.release(geometry).run().settle(geometry)
    }

    /// The carried points (the pins) where the stroke takes them; where they were if the
    /// field cannot be evaluated.
    pub fn carried_at_end(&self) -> Vec<Vec3> {
        let mut carried = self.carried.clone();
        if self.carry(&mut carried, None).is_err() {
            carried.clone_from(&self.carried);
        }
        carried
    }

    /// Stage 1: moves the sets the stroke may move out of `geometry` (see the module docs).
    pub fn release(self, geometry: &mut Geometry) -> Ending {
        let sets = self
            .placements
            .iter()
            .map(|&(s, instance)| {
                let inst = &geometry.instances[instance];
                let placement = Placement {
                    world_from_local: inst.world_from_local,
                    local_from_world: inst.local_from_world,
                    one_copy: geometry.world_runs_all(s).len() == 1,
                    in_place: inst.local_from_world == Mat4::IDENTITY,
                };
                Taken {
                    set: s,
                    placement,
                    vertices: geometry.sets[s].take_out(),
                }
            })
            .collect();
        Ending {
            stroke: self,
            sets,
            far_normals_later: false,
        }
    }

    /// The preview's vertices of set `s`: their indices and their stroke-start positions in
    /// the world and in the set's frame.
    fn preview_of(&self, s: usize) -> (&[u32], &[Vec3], &[Vec3]) {
        self.sets
            .iter()
            .find(|p| p.set == s)
            .map_or((&[], &[], &[]), |p| {
                (&p.indices[..], &p.start_world[..], &p.start_local[..])
            })
    }

    /// The field on the piece of set `s` that starts at vertex `first`: `before` holds where
    /// its vertices are (the preview's moved) and gets their stroke-start pose in the set's
    /// frame (the preview's vertices put back); `after` (of its length) gets the result, in
    /// the set's frame (a vertex the field leaves where it was keeps its exact local
    /// position: local → world → local need not round-trip).
    fn evaluate_piece(
        &self,
        s: usize,
        placement: &Placement,
        first: usize,
        before: &mut [Vec3],
        after: &mut [Vec3],
    ) -> Piece {
        let (listed, start_world, start_local) = self.preview_of(s);
        let end = first + before.len();
        let lo = listed.partition_point(|&v| (v as usize) < first);
        let hi = listed.partition_point(|&v| (v as usize) < end);
        for j in lo..hi {
            before[listed[j] as usize - first] = start_local[j];
        }
        // the stroke-start pose in the world: the preview's vertices as the world copy had
        // them, the others placed as it has them
        let same = |a: &[Vec3], b: &[Vec3]| a.iter().zip(b).all(|(a, b)| bits(*a) == bits(*b));
        let start = (!placement.in_place || !same(&start_world[lo..hi], &start_local[lo..hi]))
            .then(|| {
                let mut start: Vec<Vec3> = before.iter().map(|&p| placement.world(p)).collect();
                for j in lo..hi {
                    start[listed[j] as usize - first] = start_world[j];
                }
                start
            });
        let weights = self.weights[s].as_deref().map(Vec::as_slice);
        let share = weights.map(|w| &w[first.min(w.len())..end.min(w.len())]);
        let rest = start.as_deref().unwrap_or(before);
        let evaluated = self.carry_from(rest, after, share).is_ok();
        if !evaluated {
            after.copy_from_slice(before);
        } else if let Some(start) = &start {
            // (placed as it is, the moved point is the local one, and an unmoved one its own)
            for ((a, w), b) in after.iter_mut().zip(start).zip(&*before) {
                *a = if bits(*a) != bits(*w) {
                    placement.local(*a)
                } else {
                    *b
                };
            }
        }
        Piece {
            world_pose: start,
            lo,
            hi,
            evaluated,
        }
    }

    /// The end of a set whose vertices move independently (no mirror pairing): one pass over
    /// pieces of [`PIECE`] vertices, each evaluated, written and diffed while it is in cache
    /// (at 10M vertices the whole-array copies this replaces cost more than the field). Returns
    /// the step's delta and, per piece, the runs of vertices it rewrote beyond the preview's.
    fn finish_pointwise(&self, taken: &mut Taken) -> (Delta, Vec<Vec<Range<u32>>>, Refit) {
        let s = taken.set;
        let placement = taken.placement;
        let (listed, start_world, _) = self.preview_of(s);
        let pieces: Vec<_> = taken
            .vertices
            .positions
            .par_chunks_mut(PIECE)
            .enumerate()
            .map(|(k, current)| {
                let first = k * PIECE;
                let mut before = current.to_vec();
                let mut after = vec![Vec3::ZERO; current.len()];
                let piece = self.evaluate_piece(s, &placement, first, &mut before, &mut after);
                let (lo, hi) = (piece.lo, piece.hi);
                let start = piece.world_pose.as_deref().unwrap_or(&before);
                let mut beyond = Vec::new();
                for (v, (cur, new)) in current.iter_mut().zip(&after).enumerate() {
                    if bits(*cur) != bits(*new) {
                        *cur = *new;
                        push_run(&mut beyond, (first + v) as u32);
                    }
                }
                // the preview's start box, and how far the others moved in the world (as
                // the world copy will have them: the same transform as the refresh)
                let mut motion = Motion::default();
                for &p in &start_world[lo..hi] {
                    motion.far(p);
                }
                // the spans between the preview's vertices, each in one pass
                let ends = listed[lo..hi].iter().map(|&v| v as usize - first);
                let mut from = 0;
                for to in ends.chain([start.len()]) {
                    let (w, a) = (&start[from..to], &after[from..to]);
                    if placement.in_place {
                        motion.near_span(w, a, |p| p);
                    } else {
                        motion.near_span(w, a, |p| placement.world(p));
                    }
                    from = to + 1;
                }
                let (count, bytes) = history::encode_piece(&before, &after);
                ((k as u32, count, bytes), (beyond, motion))
            })
            .collect();
        let (pieces, rest): (Vec<_>, Vec<_>) = pieces.into_iter().unzip();
        let (beyond, motions): (Vec<_>, Vec<Motion>) = rest.into_iter().unzip();
        let motion = motions.into_iter().fold(Motion::default(), Motion::merge);
        // other world copies of the set move by their own transforms: refit them all
        let refit = if placement.one_copy {
            motion.refit()
        } else {
            Refit::All
        };
        (Delta::from_pieces(s, pieces), beyond, refit)
    }

    /// The end of a set kept exactly symmetric: its mirror partners are enforced across the
    /// whole set, so it keeps the stroke-start pose and the result whole (in the set's frame;
    /// the field is evaluated in pieces, each piece's world pose in a scratch of its own).
    fn finish_paired(&self, taken: &mut Taken) -> (Delta, Vec<Vec<Range<u32>>>, Refit) {
        let s = taken.set;
        let placement = taken.placement;
        let positions = &mut taken.vertices.positions;
        let (listed, _, _) = self.preview_of(s);
        // what the world copies show of the preview's vertices (its moved positions): the
        // vertices rewritten beyond the preview are told from these
        let shown: Vec<Vec3> = listed.iter().map(|&v| positions[v as usize]).collect();
        // the positions themselves become the stroke-start pose (no third whole array)
        let mut after = vec![Vec3::ZERO; positions.len()];
        let evaluated = positions
            .par_chunks_mut(PIECE)
            .zip(after.par_chunks_mut(PIECE))
            .enumerate()
            .map(|(k, (before, after))| {
                self.evaluate_piece(s, &placement, k * PIECE, before, after)
                    .evaluated
            })
            .collect::<Vec<bool>>();
        let before = &positions[..];
        let weights = self.weights[s].as_deref().map(Vec::as_slice);
        if evaluated.iter().all(|&ok| ok) {
            if let Some((_, pairing)) = self.pairings.iter().find(|(p, _)| *p == s) {
                pairing.enforce(before, &mut after, weights);
            }
        } else {
            // as if the field had not been evaluated at all
            after.copy_from_slice(before);
        }
        let mut beyond = Vec::new();
        let mut next = 0;
        for (v, (start, new)) in before.iter().zip(&after).enumerate() {
            let was = if listed.get(next) == Some(&(v as u32)) {
                next += 1;
                shown[next - 1]
            } else {
                *start
            };
            if bits(was) != bits(*new) {
                push_run(&mut beyond, v as u32);
            }
        }
        let delta = Delta::between(s, before, &after);
        *positions = after;
        (delta, vec![beyond], Refit::All)
    }
}

impl Ending {
    /// Leaves the normals of a set that the field moved nearly all of (past the quarter at
    /// which they are all recomputed at once, see [`VertexSet::is_dense`]) as they were, for
    /// a worker of their own to recompute after the step is recorded ([`Finished::normals_left`]
    /// names the sets): at 10M vertices they were nearly half of the end. A sparser end's
    /// normals are recomputed as before.
    ///
    /// [`VertexSet::is_dense`]: crate::document::geometry::VertexSet::is_dense
    pub fn leaving_far_normals(mut self) -> Self {
        self.far_normals_later = true;
        self
    }

    /// Stage 2 (see the module docs). Should it panic (a bug), the sets still come back, as
    /// far as it had moved them, with their normals recomputed and no undo step.
    pub fn run(self) -> Ended {
        let Ending {
            stroke,
            mut sets,
            far_normals_later,
        } = self;
        let carried = stroke.carried_at_end();
        let evaluated = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            sets.iter_mut()
                .map(|taken| {
                    let paired = stroke.pairings.iter().any(|(p, _)| *p == taken.set);
                    let (delta, beyond, refit) = if paired {
                        stroke.finish_paired(taken)
                    } else {
                        stroke.finish_pointwise(taken)
                    };
                    let count = beyond.iter().flatten().map(|r| r.len()).sum();
                    let vertices = &mut taken.vertices;
                    let rewritten = if far_normals_later && vertices.is_dense(count) {
                        Rewritten::PositionsOnly
                    } else {
                        vertices.update_normals_after_listing(count, || {
                            beyond.into_iter().flatten().flatten().collect()
                        })
                    };
                    (delta, rewritten, refit)
                })
                .collect::<Vec<_>>()
        }));
        let sets = match evaluated {
            Ok(done) => sets
                .into_iter()
                .zip(done)
                .map(|(taken, (delta, rewritten, refit))| Done {
                    taken,
                    delta: (!delta.is_empty()).then_some(delta),
                    rewritten,
                    refit,
                })
                .collect(),
            Err(_) => sets
                .into_iter()
                .map(|mut taken| {
                    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        taken.vertices.recompute_all_normals()
                    }));
                    Done {
                        taken,
                        delta: None,
                        rewritten: Rewritten::All,
                        refit: Refit::All,
                    }
                })
                .collect(),
        };
        Ended { sets, carried }
    }
}

impl Ended {
    /// Stage 3: puts the sets back into the geometry [`Stroke::release`] took them from and
    /// refreshes their world copies.
    pub fn settle(self, geometry: &mut Geometry) -> Finished {
        let mut deltas = Vec::new();
        let mut runs = Vec::new();
        let mut refit = Refit::NOTHING;
        let (mut normals_left, mut normals_redone) = (Vec::new(), Vec::new());
        for done in self.sets {
            let s = done.taken.set;
            match done.rewritten {
                Rewritten::PositionsOnly => normals_left.push(s),
                Rewritten::All => normals_redone.push(s),
                Rewritten::Nothing | Rewritten::Vertices(_) => {}
            }
            geometry.sets[s].put_back(done.taken.vertices);
            runs.extend(geometry.refresh_rewritten(s, &done.rewritten, RUN_GAP));
            deltas.extend(done.delta);
            refit = refit.merge(done.refit);
        }
        runs.sort_unstable_by_key(|r| r.start);
        Finished {
            step: Step {
                deltas,
                masks: Vec::new(),
                topology: None,
            },
            runs,
            carried: self.carried,
            refit,
            normals_left,
            normals_redone,
        }
    }
}

/// Adds vertex `v` (above every vertex in `runs`) to sorted runs of consecutive vertices.
fn push_run(runs: &mut Vec<Range<u32>>, v: u32) {
    match runs.last_mut() {
        Some(last) if last.end == v => last.end += 1,
        _ => runs.push(v..v + 1),
    }
}
