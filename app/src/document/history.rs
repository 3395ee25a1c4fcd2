//! Undo history: one stroke is one step, stored as sparse deltas of the vertices it moved.
//!
//! Undo and redo write stored positions back, so they are bit-exact; normals are recomputed
//! from those positions by the same code that made them, so they come back bit-exact too. A
//! memory budget drops the oldest steps. A topology change (subdivision) cannot be a delta:
//! its step holds the whole other state ([`Snapshot`]) and undo and redo swap it in.

use super::Document;
use super::geometry::bits;
use super::refine::Snapshot;
use glam::Vec3;
use std::collections::VecDeque;

/// The vertices of one set that a step moved, as the bitwise difference of their positions
/// before and after it: applying it to either side gives the other, bit for bit, so one array
/// serves undo and redo (16 bytes a moved vertex, not 28 for both sides; a stroke's far field
/// moves every vertex of a large mesh, so this halves what the budget holds per step).
#[derive(Debug, Clone, PartialEq)]
pub struct Delta {
    /// Which vertex set.
    pub set: usize,
    /// Local vertex indices, increasing.
    pub indices: Vec<u32>,
    /// Per listed vertex, the bits of its position before the step XOR those after it.
    pub flips: Vec<[u32; 3]>,
}

impl Delta {
    /// The vertices of set `set` whose positions differ, bit for bit, between `before` and
    /// `after` (of one length).
    pub fn between(set: usize, before: &[Vec3], after: &[Vec3]) -> Delta {
        let mut delta = Delta {
            set,
            indices: Vec::new(),
            flips: Vec::new(),
        };
        for (v, (&b, &a)) in before.iter().zip(after).enumerate() {
            let (b, a) = (bits(b), bits(a));
            if a != b {
                delta.indices.push(v as u32);
                delta.flips.push([b[0] ^ a[0], b[1] ^ a[1], b[2] ^ a[2]]);
            }
        }
        delta
    }

    /// Moves the listed vertices of `positions` to the other side of the step.
    fn toggle(&self, positions: &mut [Vec3]) {
        for (&i, f) in self.indices.iter().zip(&self.flips) {
            if let Some(p) = positions.get_mut(i as usize) {
                let b = bits(*p);
                *p = Vec3::from_array([b[0] ^ f[0], b[1] ^ f[1], b[2] ^ f[2]].map(f32::from_bits));
            }
        }
    }

    fn bytes(&self) -> usize {
        self.indices.len() * (4 + 12) + size_of::<Self>()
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
    /// A topology change: the document's state on the other side of the step (before it while
    /// it is applied, after it while it is undone). Undo and redo swap it with the document's.
    pub topology: Option<Box<Snapshot>>,
}

impl Step {
    /// Memory the step holds.
    pub fn bytes(&self) -> usize {
        self.deltas.iter().map(Delta::bytes).sum::<usize>()
            + self.masks.iter().map(MaskDelta::bytes).sum::<usize>()
            + self.topology.as_ref().map_or(0, |t| t.bytes())
            + size_of::<Self>()
    }

    /// Whether it changes nothing.
    pub fn is_empty(&self) -> bool {
        self.deltas.iter().all(|d| d.indices.is_empty())
            && self.masks.is_empty()
            && self.topology.is_none()
    }
}

/// Default memory budget: 1 GiB.
pub const DEFAULT_BUDGET_BYTES: usize = 1 << 30;

/// Undo and redo stacks under a memory budget.
#[derive(Debug, Clone)]
pub struct History {
    /// Each step with its id and the bytes it was counted at (a topology step's size changes
    /// as undo and redo swap its state, so it is counted once, at its larger side).
    undo: VecDeque<(u64, Step, usize)>,
    redo: Vec<(u64, Step, usize)>,
    next_id: u64,
    budget_bytes: usize,
    used_bytes: usize,
}

impl Default for History {
    fn default() -> Self {
        Self::new(DEFAULT_BUDGET_BYTES)
    }
}

/// Applies (`forward`) or reverts `step`; a topology step swaps its state with the document's.
fn apply(doc: &mut Document, step: &mut Step, forward: bool) {
    if let Some(other) = &mut step.topology {
        doc.swap_state(other);
    }
    let geometry = &mut doc.geometry;
    for d in &step.deltas {
        // the step is on the other side of `forward`: toggling gives this side
        d.toggle(&mut geometry.sets[d.set].positions);
        geometry.update_set_normals(d.set, &d.indices, 0);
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
        let bytes = step.bytes();
        self.push_sized(step, bytes);
    }

    /// [`Self::push`], counting the step as `bytes` (at least its own size): a topology step
    /// holds the state before it, and once undone the state after it, so its caller counts
    /// the larger of the two.
    pub fn push_sized(&mut self, step: Step, bytes: usize) {
        if step.is_empty() {
            return;
        }
        let bytes = bytes.max(step.bytes());
        self.redo.clear();
        self.used_bytes += bytes;
        self.undo.push_back((self.next_id, step, bytes));
        self.next_id += 1;
        while self.used_bytes > self.budget_bytes && self.undo.len() > 1 {
            if let Some((_, _, old)) = self.undo.pop_front() {
                self.used_bytes -= old;
            }
        }
    }

    /// Reverts the newest step; false when there is none.
    pub fn undo(&mut self, doc: &mut Document) -> bool {
        let Some((id, mut step, bytes)) = self.undo.pop_back() else {
            return false;
        };
        apply(doc, &mut step, false);
        self.used_bytes -= bytes;
        self.redo.push((id, step, bytes));
        true
    }

    /// Re-applies the newest undone step; false when there is none.
    pub fn redo(&mut self, doc: &mut Document) -> bool {
        let Some((id, mut step, bytes)) = self.redo.pop() else {
            return false;
        };
        apply(doc, &mut step, true);
        self.used_bytes += bytes;
        self.undo.push_back((id, step, bytes));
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
        self.undo.back().map_or(0, |(id, _, _)| *id)
    }

    /// Memory held by the undo stack.
    pub fn used_bytes(&self) -> usize {
        self.used_bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A delta lists exactly the vertices whose bits differ (signed zeros and NaN payloads
    /// included) and toggles either side into the other, bit for bit.
    #[test]
    fn a_delta_toggles_between_the_two_sides_bit_for_bit() {
        let nan = f32::from_bits(0x7fc0_1234);
        let before = vec![
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(0.0, -1.5, 7.0),
            Vec3::new(nan, 0.25, -0.0),
            Vec3::new(1e-40, 5.0, 6.0),
        ];
        let mut after = before.clone();
        after[1].x = -0.0;
        after[2].x = f32::from_bits(0x7fc0_0001);
        after[3] = Vec3::new(-1e-40, 5.0, f32::MAX);
        let delta = Delta::between(4, &before, &after);
        assert_eq!(
            (delta.set, delta.indices.as_slice()),
            (4, &[1u32, 2, 3][..])
        );
        let as_bits = |v: &[Vec3]| v.iter().map(|&p| bits(p)).collect::<Vec<_>>();
        let mut state = before.clone();
        delta.toggle(&mut state);
        assert_eq!(as_bits(&state), as_bits(&after));
        delta.toggle(&mut state);
        assert_eq!(as_bits(&state), as_bits(&before));
        assert_eq!(delta.bytes() - size_of::<Delta>(), 3 * 16);
    }
}
