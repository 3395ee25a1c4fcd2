//! An undo or a redo in three stages, as a stroke's end (`stroke::end`), so that its O(mesh)
//! part can run on another thread while the window goes on drawing the state before it:
//!
//! 1. [`History::release`] takes the step off its stack and moves the vertex sets it moves
//!    out of the geometry (no array is copied; the loaded positions, the masks and the world
//!    copies, which the window draws and picks on, stay);
//! 2. [`Turning::run`] reads the step back from the scratch file if it was spilled, applies
//!    its deltas, recomputes the normals and copies the masks it sets: at 10M vertices a few
//!    hundred milliseconds, since a stroke's far field moved every vertex
//!    ([`Turning::leaving_far_normals`] leaves the normals of a set it moved most of to a
//!    worker of their own, as a stroke's end does: see [`crate::document::owed_normals`]);
//! 3. [`Turned::settle`] puts the sets back, refreshes their world copies and puts the step
//!    on the other stack.
//!
//! Stage 2 runs the same code on any thread, so the result is the same to the bit.

use super::{Entry, History};
use crate::document::Document;
use crate::document::bvh::Refit;
use crate::document::geometry::{Geometry, Rewritten, VertexSet};
use crate::document::stroke::RUN_GAP;
use std::ops::Range;

/// Which way a step goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Turn {
    /// Revert the newest applied step.
    Undo,
    /// Re-apply the newest undone step.
    Redo,
}

/// A set taken out of the geometry for a turn.
#[derive(Debug, Clone)]
struct Taken {
    set: usize,
    /// Whether the set's one world copy is the set itself (one instance, identity): only
    /// then does the deltas' measured motion bound the moved world vertices.
    in_place: bool,
    vertices: VertexSet,
}

/// Stage 2's input (see the module docs). `Send`, so it can run on any thread; the document
/// and history it came from must get [`Turned::settle`] before anything else reads or writes
/// those sets or that history.
#[derive(Debug)]
pub struct Turning {
    turn: Turn,
    entry: Entry,
    sets: Vec<Taken>,
    /// See [`Self::leaving_far_normals`].
    far_normals_later: bool,
}

/// How stage 2 went.
#[derive(Debug, Clone)]
enum Outcome {
    /// Applied: the step's masks on the other side, the normals each delta rewrote (in the
    /// deltas' order), how the picking tree must follow, the vertices each delta moved far
    /// (see [`Settled::far`]), and the bytes read back from disk.
    Applied {
        masks: Vec<(usize, Vec<f32>)>,
        rewritten: Vec<(usize, Rewritten)>,
        refit: Refit,
        far: Vec<(usize, Vec<u32>)>,
        loaded: usize,
    },
    /// The step's data could not be read back: nothing moved.
    Unreadable(String),
    /// A bug: the sets come back as far as they had moved, their normals recomputed.
    Panicked,
}

/// Stage 2's result, to [`Turned::settle`] into the document and history it came from.
#[derive(Debug, Clone)]
pub struct Turned {
    turn: Turn,
    entry: Entry,
    sets: Vec<Taken>,
    outcome: Outcome,
}

/// What [`Turned::settle`] did.
#[derive(Debug, Clone)]
pub struct Settled {
    /// Whether the step was undone or redone (false: it could not be read back, and the
    /// document is as it was).
    pub done: bool,
    /// The world vertices rewritten, as sorted runs.
    pub runs: Vec<Range<u32>>,
    /// How the picking tree must follow.
    pub refit: Refit,
    /// The world vertices it moved by more than 2⁻¹⁶ of their largest coordinate (the others
    /// moved by a far field's units in the last place), as sorted runs: where it may turn
    /// triangles, which the viewport draws two-sided until it lays them out again, as around
    /// a stroke's preview. `None` where they are not known or are a quarter of a set or more
    /// (the viewport then lays out anew at once).
    pub far: Option<Vec<Range<u32>>>,
    /// The sets whose normals were left to be recomputed (see
    /// [`Turning::leaving_far_normals`]): their world copies have the new positions and the
    /// normals as they were.
    pub normals_left: Vec<usize>,
    /// The sets whose normals were all recomputed.
    pub normals_redone: Vec<usize>,
}

impl History {
    /// Stage 1 (see the module docs): `None` when there is no step to take. A topology step
    /// swaps the document's state here, so that its [`Turning`] must be run and settled at
    /// once on this thread (see [`Self::next_is_topology`]).
    pub fn release(&mut self, doc: &mut Document, turn: Turn) -> Option<Turning> {
        let mut entry = match turn {
            Turn::Undo => self.undo.pop_back()?,
            Turn::Redo => self.redo.pop()?,
        };
        if let Some(other) = &mut entry.step.topology {
            doc.swap_state(other);
        }
        let geometry = &mut doc.geometry;
        let mut sets: Vec<Taken> = Vec::new();
        for d in &entry.step.deltas {
            if d.set >= geometry.sets.len() || sets.iter().any(|t| t.set == d.set) {
                continue;
            }
            let mut copies = geometry.instances.iter().filter(|i| i.set == d.set);
            let in_place = matches!(
                (copies.next(), copies.next()),
                (Some(i), None) if i.world_from_local == glam::Mat4::IDENTITY
            );
            sets.push(Taken {
                set: d.set,
                in_place,
                vertices: geometry.sets[d.set].take_out(),
            });
        }
        Some(Turning {
            turn,
            entry,
            sets,
            far_normals_later: false,
        })
    }

    /// Whether the next step `turn` takes changes the topology (a subdivision): it swaps the
    /// whole document's state, so it cannot run on a worker while the window draws.
    pub fn next_is_topology(&self, turn: Turn) -> bool {
        let next = match turn {
            Turn::Undo => self.undo.back(),
            Turn::Redo => self.redo.last(),
        };
        next.is_some_and(|e| e.step.topology.is_some())
    }
}

impl Turning {
    /// Which way it goes.
    pub fn turn(&self) -> Turn {
        self.turn
    }

    /// Leaves the normals of a set the step moves most of (past the quarter at which they are
    /// all recomputed at once) as they were, for a worker of their own to recompute after the
    /// turn settles ([`Settled::normals_left`] names the sets), as
    /// [`crate::document::stroke::Ending::leaving_far_normals`] does for a stroke's end.
    pub fn leaving_far_normals(mut self) -> Self {
        self.far_normals_later = true;
        self
    }

    /// Stage 2 (see the module docs).
    pub fn run(self) -> Turned {
        let Turning {
            turn,
            mut entry,
            mut sets,
            far_normals_later,
        } = self;
        let loaded = match entry.load() {
            Ok(loaded) => loaded,
            Err(err) => {
                return Turned {
                    turn,
                    entry,
                    sets,
                    outcome: Outcome::Unreadable(err.to_string()),
                };
            }
        };
        let forward = turn == Turn::Redo;
        let step = &entry.step;
        let applied = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let mut refit = if step.topology.is_some() {
                Refit::All
            } else {
                Refit::NOTHING
            };
            let (mut rewritten, mut far) = (Vec::new(), Vec::new());
            for d in &step.deltas {
                let Some(taken) = sets.iter_mut().find(|t| t.set == d.set) else {
                    continue;
                };
                let (moved, moved_far) = d.apply(&mut taken.vertices.positions, forward);
                refit = refit.merge(if taken.in_place { moved } else { Refit::All });
                far.push((d.set, moved_far));
                let vertices = &mut taken.vertices;
                let normals = if far_normals_later && vertices.is_dense(d.len()) {
                    Rewritten::PositionsOnly
                } else {
                    vertices.update_normals_after_listing(d.len(), || d.indices().into())
                };
                rewritten.push((d.set, normals));
            }
            let masks = step
                .masks
                .iter()
                .map(|m| (m.set, if forward { &m.after } else { &m.before }.clone()))
                .collect();
            (masks, rewritten, refit, far)
        }));
        let outcome = match applied {
            Ok((masks, rewritten, refit, far)) => Outcome::Applied {
                masks,
                rewritten,
                refit,
                far,
                loaded,
            },
            Err(_) => {
                for taken in &mut sets {
                    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        taken.vertices.recompute_all_normals()
                    }));
                }
                Outcome::Panicked
            }
        };
        Turned {
            turn,
            entry,
            sets,
            outcome,
        }
    }
}

impl Turned {
    /// Which way it went.
    pub fn turn(&self) -> Turn {
        self.turn
    }

    /// Stage 3: puts the sets back into the document [`History::release`] took them from,
    /// refreshes their world copies and puts the step on `history`'s other stack. A step that
    /// could not be read back is dropped with the steps beyond it (older ones for an undo,
    /// newer for a redo); after a panic the state is neither side's, so the whole history
    /// goes.
    pub fn settle(self, history: &mut History, doc: &mut Document) -> Settled {
        let Turned {
            turn,
            entry,
            sets,
            outcome,
        } = self;
        let geometry = &mut doc.geometry;
        let mut runs = Vec::new();
        let taken: Vec<usize> = sets.iter().map(|t| t.set).collect();
        for t in sets {
            geometry.sets[t.set].put_back(t.vertices);
        }
        let settled = match outcome {
            Outcome::Applied {
                masks,
                rewritten,
                refit,
                far,
                loaded,
            } => {
                let (mut normals_left, mut normals_redone) = (Vec::new(), Vec::new());
                for (set, normals) in &rewritten {
                    match normals {
                        Rewritten::PositionsOnly => normals_left.push(*set),
                        Rewritten::All => normals_redone.push(*set),
                        Rewritten::Nothing | Rewritten::Vertices(_) => {}
                    }
                    runs.extend(geometry.refresh_rewritten(*set, normals, RUN_GAP));
                }
                let far = far_runs(geometry, &far);
                for (set, mask) in masks {
                    if let Some(s) = geometry.sets.get_mut(set) {
                        s.mask = mask;
                    }
                }
                history.ram_bytes += loaded;
                history.refit = refit;
                match turn {
                    Turn::Undo => history.redo.push(entry),
                    Turn::Redo => history.undo.push_back(entry),
                }
                history.spill_old();
                runs.sort_unstable_by_key(|r| r.start);
                Settled {
                    done: true,
                    runs,
                    refit,
                    far,
                    normals_left,
                    normals_redone,
                }
            }
            Outcome::Unreadable(err) => {
                history.forget(&entry);
                match turn {
                    Turn::Undo => {
                        eprintln!(
                            "note: an undo step could not be read back ({err}); older steps dropped"
                        );
                        history.base_id = entry.id;
                        while let Some(old) = history.undo.pop_back() {
                            history.forget(&old);
                        }
                    }
                    Turn::Redo => {
                        eprintln!("note: a redo step could not be read back ({err}); redo dropped");
                        while let Some(newer) = history.redo.pop() {
                            history.forget(&newer);
                        }
                    }
                }
                Settled {
                    done: false,
                    runs,
                    refit: Refit::NOTHING,
                    far: Some(Vec::new()),
                    normals_left: Vec::new(),
                    normals_redone: Vec::new(),
                }
            }
            Outcome::Panicked => {
                eprintln!("note: an undo or redo failed midway; the history is cleared");
                history.forget(&entry);
                history.clear_to_new_state();
                for &set in &taken {
                    geometry.refresh_set_at(set, None);
                    runs.extend(geometry.world_runs_all(set));
                }
                runs.sort_unstable_by_key(|r| r.start);
                Settled {
                    done: true,
                    runs,
                    refit: Refit::All,
                    far: None,
                    normals_left: Vec::new(),
                    normals_redone: taken,
                }
            }
        };
        history.refit = settled.refit;
        settled
    }
}

/// The world runs of the vertices each delta moved far (set-local indices, ascending), or
/// `None` where a set's are enough to recompute its normals at once (most of it: the viewport
/// then lays everything out anew rather than draw most of it two-sided).
fn far_runs(geometry: &Geometry, far: &[(usize, Vec<u32>)]) -> Option<Vec<Range<u32>>> {
    let mut runs = Vec::new();
    for (set, vertices) in far {
        if *set >= geometry.sets.len() || geometry.is_dense(*set, vertices.len()) {
            return None;
        }
        runs.extend(geometry.world_runs(*set, vertices, RUN_GAP));
    }
    // (the sets' world copies never overlap)
    runs.sort_unstable_by_key(|r| r.start);
    Some(runs)
}
