//! Undo history: one stroke is one step, stored as sparse deltas of the vertices it moved.
//!
//! Undo and redo write stored positions back, so they are bit-exact; normals are recomputed
//! from those positions by the same code that made them, so they come back bit-exact too. A
//! memory budget drops the oldest steps.

use super::geometry::Geometry;
use glam::Vec3;
use std::collections::VecDeque;

/// The vertices of one set that a step moved, before and after.
#[derive(Debug, Clone, PartialEq)]
pub struct Delta {
    /// Which vertex set.
    pub set: usize,
    /// Local vertex indices, increasing.
    pub indices: Vec<u32>,
    /// Their positions before the step.
    pub before: Vec<Vec3>,
    /// Their positions after it.
    pub after: Vec<Vec3>,
}

impl Delta {
    fn bytes(&self) -> usize {
        self.indices.len() * (4 + 2 * 12) + size_of::<Self>()
    }
}

/// The mask values of one set that a step changed, before and after.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskDelta {
    /// Which vertex set.
    pub set: usize,
    /// The whole mask before the step (empty: none).
    pub before: Vec<f32>,
    /// The whole mask after it.
    pub after: Vec<f32>,
}

impl MaskDelta {
    /// The change from `before` to `after` (`None` when they are the same, bit for bit).
    pub fn between(set: usize, before: &[f32], after: &[f32]) -> Option<MaskDelta> {
        let same = before.len() == after.len()
            && before
                .iter()
                .zip(after)
                .all(|(a, b)| a.to_bits() == b.to_bits());
        (!same).then(|| MaskDelta {
            set,
            before: before.to_vec(),
            after: after.to_vec(),
        })
    }

    fn bytes(&self) -> usize {
        (self.before.len() + self.after.len()) * 4 + size_of::<Self>()
    }
}

/// One undoable action (a whole stroke: press, drags, release).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Step {
    /// Per-set changes.
    pub deltas: Vec<Delta>,
    /// Per-set mask changes (a mask stroke, clear, invert or smooth).
    pub masks: Vec<MaskDelta>,
}

impl Step {
    /// Memory the step holds.
    pub fn bytes(&self) -> usize {
        self.deltas.iter().map(Delta::bytes).sum::<usize>()
            + self.masks.iter().map(MaskDelta::bytes).sum::<usize>()
            + size_of::<Self>()
    }

    /// Whether it changes nothing.
    pub fn is_empty(&self) -> bool {
        self.deltas.iter().all(|d| d.indices.is_empty()) && self.masks.is_empty()
    }
}

/// Default memory budget: 1 GiB.
pub const DEFAULT_BUDGET_BYTES: usize = 1 << 30;

/// Undo and redo stacks under a memory budget.
#[derive(Debug, Clone)]
pub struct History {
    undo: VecDeque<(u64, Step)>,
    redo: Vec<(u64, Step)>,
    next_id: u64,
    budget_bytes: usize,
    used_bytes: usize,
}

impl Default for History {
    fn default() -> Self {
        Self::new(DEFAULT_BUDGET_BYTES)
    }
}

fn apply(geometry: &mut Geometry, step: &Step, forward: bool) {
    for d in &step.deltas {
        let values = if forward { &d.after } else { &d.before };
        let set = &mut geometry.sets[d.set];
        for (&i, &p) in d.indices.iter().zip(values) {
            set.positions[i as usize] = p;
        }
        let rewritten = set.update_normals(&d.indices);
        geometry.refresh_set(d.set, &rewritten);
    }
    for m in &step.masks {
        if let Some(set) = geometry.sets.get_mut(m.set) {
            set.mask
                .clone_from(if forward { &m.after } else { &m.before });
        }
    }
}

impl History {
    /// An empty history that keeps at most `budget_bytes` of steps.
    pub fn new(budget_bytes: usize) -> Self {
        Self {
            undo: VecDeque::new(),
            redo: Vec::new(),
            next_id: 1,
            budget_bytes,
            used_bytes: 0,
        }
    }

    /// Records a step that has already been applied; clears the redo stack.
    pub fn push(&mut self, step: Step) {
        if step.is_empty() {
            return;
        }
        self.redo.clear();
        self.used_bytes += step.bytes();
        self.undo.push_back((self.next_id, step));
        self.next_id += 1;
        while self.used_bytes > self.budget_bytes && self.undo.len() > 1 {
            if let Some((_, old)) = self.undo.pop_front() {
                self.used_bytes -= old.bytes();
            }
        }
    }

    /// Reverts the newest step; false when there is none.
    pub fn undo(&mut self, geometry: &mut Geometry) -> bool {
        let Some((id, step)) = self.undo.pop_back() else {
            return false;
        };
        apply(geometry, &step, false);
        self.used_bytes -= step.bytes();
        self.redo.push((id, step));
        true
    }

    /// Re-applies the newest undone step; false when there is none.
    pub fn redo(&mut self, geometry: &mut Geometry) -> bool {
        let Some((id, step)) = self.redo.pop() else {
            return false;
        };
        apply(geometry, &step, true);
        self.used_bytes += step.bytes();
        self.undo.push_back((id, step));
        true
    }

    /// Steps that can be undone.
    pub fn undo_len(&self) -> usize {
        self.undo.len()
    }

    /// Steps that can be redone.
    pub fn redo_len(&self) -> usize {
        self.redo.len()
    }

    /// Identifies the current state: the id of the newest applied step (0 before any). Equal
    /// ids mean equal geometry, whatever was undone and redone in between.
    pub fn state_id(&self) -> u64 {
        self.undo.back().map_or(0, |(id, _)| *id)
    }

    /// Memory held by the undo stack.
    pub fn used_bytes(&self) -> usize {
        self.used_bytes
    }
}
