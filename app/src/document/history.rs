//! Undo history: one stroke is one step, stored as sparse deltas of the vertices it moved.
//!
//! Undo and redo write stored positions back, so they are bit-exact; normals are recomputed
//! from those positions by the same code that made them, so they come back bit-exact too. A
//! memory budget drops the oldest steps. A topology change (subdivision) cannot be a delta:
//! its step holds the whole other state ([`Snapshot`]) and undo and redo swap it in.

use super::Document;
use super::bvh::{Motion, Refit};
use super::geometry::bits;
use super::refine::Snapshot;
use glam::Vec3;
use rayon::prelude::*;
use std::collections::VecDeque;

/// Vertices per piece of a [`Delta`]: pieces are encoded and applied on their own, in
/// parallel, and a piece's scratch stays in cache.
pub const PIECE: usize = 1 << 16;

/// The vertices of one set that a step moved, as the difference of their positions' bits
/// (after − before, wrapping, per coordinate): adding it gives the side after the step,
/// subtracting it the side before, bit for bit (NaN payloads and signed zeros included).
///
/// A stroke's far field moves every vertex of a large mesh by a few units in the last place,
/// so the differences are stored as zig-zag varints (one byte for a move of under 64 ulps)
/// after a varint of the gap to the previous moved vertex: a far-field vertex takes 4 to 7
/// bytes instead of the 28 of both positions, a vertex the brush carried far up to 16.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Delta {
    /// Which vertex set.
    pub set: usize,
    /// Per [`PIECE`] of the set's vertices that has a moved one: (piece number, its moved
    /// vertices, their encoding).
    pieces: Vec<(u32, u32, Vec<u8>)>,
}

/// Appends `x` as a LEB128 varint.
fn put_varint(out: &mut Vec<u8>, mut x: u32) {
    while x >= 0x80 {
        out.push(x as u8 | 0x80);
        x >>= 7;
    }
    out.push(x as u8);
}

/// Reads a varint written by [`put_varint`] at `*at`, advancing it (`None`: truncated).
fn get_varint(bytes: &[u8], at: &mut usize) -> Option<u32> {
    let mut x = 0u32;
    for shift in (0..35).step_by(7) {
        let b = *bytes.get(*at)?;
        *at += 1;
        x |= u32::from(b & 0x7f).checked_shl(shift).unwrap_or(0);
        if b < 0x80 {
            return Some(x);
        }
    }
    None
}

fn zigzag(d: i32) -> u32 {
    ((d << 1) ^ (d >> 31)) as u32
}

fn unzigzag(z: u32) -> i32 {
    ((z >> 1) as i32) ^ -((z & 1) as i32)
}

/// One piece's part of a delta ([`Delta::from_pieces`]): `before` and `after` are its
/// vertices (at most [`PIECE`]); returns how many moved and their encoding.
pub fn encode_piece(before: &[Vec3], after: &[Vec3]) -> (u32, Vec<u8>) {
    let mut out = Vec::new();
    let (mut count, mut next) = (0u32, 0u32);
    for (v, (&b, &a)) in before.iter().zip(after).enumerate() {
        let (b, a) = (bits(b), bits(a));
        if a != b {
            put_varint(&mut out, v as u32 - next);
            for k in 0..3 {
                put_varint(&mut out, zigzag(a[k].wrapping_sub(b[k]) as i32));
            }
            next = v as u32 + 1;
            count += 1;
        }
    }
    // held for as long as the step is: no growth slack
    out.shrink_to_fit();
    (count, out)
}

/// Visits a piece's moved vertices: (offset in the piece, difference per coordinate).
fn decode_piece(bytes: &[u8], mut visit: impl FnMut(usize, [u32; 3])) {
    let (mut at, mut next) = (0usize, 0usize);
    while at < bytes.len() {
        let mut read = || get_varint(bytes, &mut at);
        let (Some(gap), Some(x), Some(y), Some(z)) = (read(), read(), read(), read()) else {
            return;
        };
        let v = next + gap as usize;
        visit(v, [x, y, z].map(|z| unzigzag(z) as u32));
        next = v + 1;
    }
}

impl Delta {
    /// The vertices of set `set` whose positions differ, bit for bit, between `before` and
    /// `after` (of one length).
    pub fn between(set: usize, before: &[Vec3], after: &[Vec3]) -> Delta {
        let pieces = before
            .par_chunks(PIECE)
            .zip(after.par_chunks(PIECE))
            .enumerate()
            .filter_map(|(k, (b, a))| {
                let (count, bytes) = encode_piece(b, a);
                (count > 0).then_some((k as u32, count, bytes))
            })
            .collect();
        Delta { set, pieces }
    }

    /// A delta of pieces encoded elsewhere ([`encode_piece`]), in increasing order.
    pub fn from_pieces(set: usize, pieces: Vec<(u32, u32, Vec<u8>)>) -> Delta {
        let pieces = pieces.into_iter().filter(|p| p.1 > 0).collect();
        Delta { set, pieces }
    }

    /// How many vertices it moves.
    pub fn len(&self) -> usize {
        self.pieces.iter().map(|p| p.1 as usize).sum()
    }

    /// Whether it moves none.
    pub fn is_empty(&self) -> bool {
        self.pieces.is_empty()
    }

    /// The moved vertices' local indices, increasing.
    pub fn indices(&self) -> Vec<u32> {
        let mut out = Vec::with_capacity(self.len());
        for (k, _, bytes) in &self.pieces {
            let first = *k as usize * PIECE;
            decode_piece(bytes, |v, _| out.push((first + v) as u32));
        }
        out
    }

    /// Moves the listed vertices of `positions` to the side after the step (`forward`) or
    /// before it.
    /// Returns what moved, for the picking tree: the box (before) of the vertices that moved
    /// by more than 2⁻¹⁶ of their largest coordinate, and the largest motion of the others (a
    /// far field's units in the last place).
    fn apply(&self, positions: &mut [Vec3], forward: bool) -> Refit {
        let mut chunks: Vec<(usize, &mut [Vec3])> =
            positions.chunks_mut(PIECE).enumerate().collect();
        let jobs: Vec<_> = self
            .pieces
            .iter()
            .filter_map(|(k, _, bytes)| {
                let slot = chunks.get_mut(*k as usize)?;
                Some((std::mem::take(&mut slot.1), bytes))
            })
            .collect();
        jobs.into_par_iter()
            .map(|(chunk, bytes)| {
                let mut motion = Motion::default();
                decode_piece(bytes, |v, d| {
                    if let Some(p) = chunk.get_mut(v) {
                        let b = bits(*p);
                        let moved: [u32; 3] = std::array::from_fn(|k| {
                            if forward {
                                b[k].wrapping_add(d[k])
                            } else {
                                b[k].wrapping_sub(d[k])
                            }
                        });
                        let old = *p;
                        *p = Vec3::from_array(moved.map(f32::from_bits));
                        classify(&mut motion, old, *p);
                    }
                });
                motion
            })
            .reduce(Motion::default, Motion::merge)
            .refit()
    }

    fn bytes(&self) -> usize {
        self.pieces
            .iter()
            .map(|p| p.2.capacity() + 16)
            .sum::<usize>()
            + size_of::<Self>()
    }
}

/// Sorts a vertex an undo or redo moved into `motion`: far when it moved by more than 2⁻¹⁶ of
/// its largest coordinate, near (a far field's units in the last place) otherwise.
fn classify(motion: &mut Motion, old: Vec3, new: Vec3) {
    let moved = (new - old).abs().max_element();
    // (a non-finite side goes to `near`, which calls for a full refit)
    if old.is_finite() && new.is_finite() && moved > old.abs().max_element() * (1.0 / 65536.0) {
        motion.far(old);
    } else {
        motion.near(old, new);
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
        self.deltas.iter().all(Delta::is_empty) && self.masks.is_empty() && self.topology.is_none()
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
    /// What the last undo or redo moved (see [`History::refit`]).
    refit: Refit,
}

impl Default for History {
    fn default() -> Self {
        Self::new(DEFAULT_BUDGET_BYTES)
    }
}

/// Applies (`forward`) or reverts `step`; a topology step swaps its state with the document's.
/// Returns how the picking tree must follow.
fn apply(doc: &mut Document, step: &mut Step, forward: bool) -> Refit {
    let mut refit = Refit::NOTHING;
    if let Some(other) = &mut step.topology {
        doc.swap_state(other);
        refit = Refit::All;
    }
    let geometry = &mut doc.geometry;
    for d in &step.deltas {
        // world = local only for a set drawn once, in place
        let mut copies = geometry.instances.iter().filter(|i| i.set == d.set);
        let in_place = matches!(
            (copies.next(), copies.next()),
            (Some(i), None) if i.world_from_local == glam::Mat4::IDENTITY
        );
        let moved = d.apply(&mut geometry.sets[d.set].positions, forward);
        refit = refit.merge(if in_place { moved } else { Refit::All });
        if geometry.is_dense(d.set, d.len()) {
            geometry.update_all_set_normals(d.set);
        } else {
            geometry.update_set_normals(d.set, &d.indices(), 0);
        }
    }
    for m in &step.masks {
        if let Some(set) = geometry.sets.get_mut(m.set) {
            set.mask
                .clone_from(if forward { &m.after } else { &m.before });
        }
    }
    refit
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
            refit: Refit::All,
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
        self.refit = apply(doc, &mut step, false);
        self.used_bytes -= bytes;
        self.redo.push((id, step, bytes));
        true
    }

    /// Re-applies the newest undone step; false when there is none.
    pub fn redo(&mut self, doc: &mut Document) -> bool {
        let Some((id, mut step, bytes)) = self.redo.pop() else {
            return false;
        };
        self.refit = apply(doc, &mut step, true);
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

    /// How the picking tree must follow the last undo or redo ([`super::bvh::Bvh::follow`]).
    pub fn refit(&self) -> Refit {
        self.refit
    }

    /// Memory held by the undo stack.
    pub fn used_bytes(&self) -> usize {
        self.used_bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn as_bits(v: &[Vec3]) -> Vec<[u32; 3]> {
        v.iter().map(|&p| bits(p)).collect()
    }

    /// A delta lists exactly the vertices whose bits differ (signed zeros, NaN payloads,
    /// subnormals and sign flips included) and moves either side into the other, bit for bit.
    #[test]
    fn a_delta_moves_between_the_two_sides_bit_for_bit() {
        let nan = f32::from_bits(0x7fc0_1234);
        let before = vec![
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(0.0, -1.5, 7.0),
            Vec3::new(nan, 0.25, -0.0),
            Vec3::new(1e-40, 5.0, 6.0),
            Vec3::new(4.0, 4.0, 4.0),
        ];
        let mut after = before.clone();
        after[1].x = -0.0;
        after[2].x = f32::from_bits(0x7fc0_0001);
        after[3] = Vec3::new(-1e-40, f32::from_bits(5.0f32.to_bits() + 1), f32::MAX);
        let delta = Delta::between(4, &before, &after);
        assert_eq!((delta.set, delta.indices()), (4, vec![1, 2, 3]));
        assert_eq!(delta.len(), 3);
        let mut state = before.clone();
        delta.apply(&mut state, true);
        assert_eq!(as_bits(&state), as_bits(&after));
        delta.apply(&mut state, false);
        assert_eq!(as_bits(&state), as_bits(&before));
        assert!(Delta::between(0, &before, &before).is_empty());
    }

    /// A move of a few units in the last place, a far field's, takes a few bytes, not the 28
    /// of both positions.
    #[test]
    fn a_far_field_delta_is_small() {
        let before: Vec<Vec3> = (0..10_000)
            .map(|i| Vec3::new(1.0 + i as f32 * 1e-4, -0.5, 0.75))
            .collect();
        let after: Vec<Vec3> = before
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let nudge = |x: f32, k: u32| f32::from_bits(x.to_bits().wrapping_add(k));
                Vec3::new(nudge(p.x, 3), nudge(p.y, (i % 50) as u32), nudge(p.z, 1))
            })
            .collect();
        let delta = Delta::between(0, &before, &after);
        assert_eq!(delta.len(), 10_000);
        let per_vertex = (delta.bytes() - size_of::<Delta>()) as f64 / 10_000.0;
        assert!(per_vertex <= 5.0, "{per_vertex} bytes a vertex");
    }

    proptest! {
        /// Any two arrays of the same length, in pieces of any alignment: the delta lists the
        /// vertices that differ and applies exactly in both directions.
        #[test]
        fn deltas_are_exact_for_any_bits(
            words in prop::collection::vec(any::<[u32; 3]>(), 0..300),
            changes in prop::collection::vec((any::<prop::sample::Index>(), any::<[u32; 3]>()), 0..60),
        ) {
            let before: Vec<Vec3> = words.iter().map(|w| Vec3::from_array(w.map(f32::from_bits))).collect();
            let mut after = before.clone();
            if !before.is_empty() {
                for (at, w) in &changes {
                    after[at.index(before.len())] = Vec3::from_array(w.map(f32::from_bits));
                }
            }
            let expected: Vec<u32> = (0..before.len() as u32)
                .filter(|&v| bits(before[v as usize]) != bits(after[v as usize]))
                .collect();
            // small pieces, so that the piece boundaries are exercised too
            let pieces: Vec<_> = before
                .chunks(7)
                .zip(after.chunks(7))
                .map(|(b, a)| encode_piece(b, a))
                .collect();
            let by_small: Vec<u32> = pieces
                .iter()
                .enumerate()
                .flat_map(|(k, (_, bytes))| {
                    let mut v = Vec::new();
                    decode_piece(bytes, |i, _| v.push((k * 7 + i) as u32));
                    v
                })
                .collect();
            prop_assert_eq!(&by_small, &expected);
            let delta = Delta::between(1, &before, &after);
            prop_assert_eq!(delta.indices(), expected);
            let mut state = before.clone();
            delta.apply(&mut state, true);
            prop_assert_eq!(as_bits(&state), as_bits(&after));
            delta.apply(&mut state, false);
            prop_assert_eq!(as_bits(&state), as_bits(&before));
        }
    }
}
