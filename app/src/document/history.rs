//! Undo history: one stroke is one step, stored as sparse deltas of the vertices it moved.
//!
//! Undo and redo write stored positions back, so they are bit-exact; normals are recomputed
//! from those positions by the same code that made them, so they come back bit-exact too. A
//! topology change (subdivision) cannot be a delta: its step holds the whole other state
//! ([`Snapshot`]) and undo and redo swap it in.
//!
//! On a large mesh every stroke's far field is a step of several bytes a vertex (40–70 MB at
//! 10M vertices), so only the steps next to the current state stay in memory: older steps'
//! deltas and masks go to a private scratch file ([`Spill`], [`super::scratch`]) and are read
//! back, checked, when undo or redo reaches them. Topology steps stay in memory (a
//! subdivision is rare, and its snapshot is a whole document state). Budgets drop the oldest
//! steps: one for memory (what cannot spill), one for disk. Where the file cannot be made or
//! written, the history carries on in memory alone, as it did before spilling existed.
//!
//! Undo and redo come in three stages ([`turn`]: take the sets out, apply on any thread, put
//! them back), as a stroke's end does, so that the window need not wait for the O(mesh) part.

mod turn;

pub use turn::{Settled, Turn, Turned, Turning};

use super::Document;
use super::bvh::{Motion, Refit};
use super::geometry::bits;
use super::refine::Snapshot;
use super::scratch::{Record, Scratch};
use glam::Vec3;
use rayon::prelude::*;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;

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

/// Writes `x` as a LEB128 varint at `out[*at..]`, advancing `*at`.
fn put_varint(out: &mut [u8], at: &mut usize, mut x: u32) {
    while x >= 0x80 {
        out[*at] = x as u8 | 0x80;
        *at += 1;
        x >>= 7;
    }
    out[*at] = x as u8;
    *at += 1;
}

/// The most bytes [`encode_piece`] writes for `vertices` vertices: four varints of at most
/// five bytes each.
fn max_encoded(vertices: usize) -> usize {
    vertices * 20
}

thread_local! {
    /// Each thread's scratch for [`encode_piece`], kept: a fresh megabyte a piece cost its
    /// page faults, and a growing vector its copies.
    static ENCODING: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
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
    ENCODING.with_borrow_mut(|out| {
        let need = max_encoded(before.len().min(after.len()));
        if out.len() < need {
            out.resize(need, 0);
        }
        let mut at = 0;
        let (mut count, mut next) = (0u32, 0u32);
        for (v, (&b, &a)) in before.iter().zip(after).enumerate() {
            let (b, a) = (bits(b), bits(a));
            if a != b {
                let gap = v as u32 - next;
                let z = [0, 1, 2].map(|k| zigzag(a[k].wrapping_sub(b[k]) as i32));
                if (gap | z[0] | z[1] | z[2]) < 0x80 {
                    // the far field's common case: four one-byte varints, one store
                    let word = gap | z[0] << 8 | z[1] << 16 | z[2] << 24;
                    out[at..at + 4].copy_from_slice(&word.to_le_bytes());
                    at += 4;
                } else {
                    for x in [gap, z[0], z[1], z[2]] {
                        put_varint(out, &mut at, x);
                    }
                }
                next = v as u32 + 1;
                count += 1;
            }
        }
        // held for as long as the step is: exactly its bytes
        (count, out[..at].to_vec())
    })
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
    /// far field's units in the last place); and those far-moved vertices, ascending (what
    /// can turn a triangle: the viewport draws theirs two-sided until it lays the triangles
    /// out again, as it does those around a stroke's preview).
    fn apply(&self, positions: &mut [Vec3], forward: bool) -> (Refit, Vec<u32>) {
        let mut chunks: Vec<(usize, &mut [Vec3])> =
            positions.chunks_mut(PIECE).enumerate().collect();
        let jobs: Vec<_> = self
            .pieces
            .iter()
            .filter_map(|(k, _, bytes)| {
                let slot = chunks.get_mut(*k as usize)?;
                Some((*k as usize * PIECE, std::mem::take(&mut slot.1), bytes))
            })
            .collect();
        let pieces: Vec<(Motion, Vec<u32>)> = jobs
            .into_par_iter()
            .map(|(first, chunk, bytes)| {
                let (mut motion, mut far) = (Motion::default(), Vec::new());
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
                        if classify(&mut motion, old, *p) {
                            far.push((first + v) as u32);
                        }
                    }
                });
                (motion, far)
            })
            .collect();
        // the pieces are in increasing order, each piece's vertices too
        let far = pieces.iter().flat_map(|(_, far)| far).copied().collect();
        let motion = pieces
            .into_iter()
            .map(|(m, _)| m)
            .fold(Motion::default(), Motion::merge);
        (motion.refit(), far)
    }

    fn bytes(&self) -> usize {
        self.pieces
            .iter()
            .map(|p| p.2.capacity() + 16)
            .sum::<usize>()
            + size_of::<Self>()
    }
}

/// Sorts a vertex an undo or redo moved into `motion`: far (true) when it moved by more than
/// 2⁻¹⁶ of its largest coordinate, near (a far field's units in the last place) otherwise.
fn classify(motion: &mut Motion, old: Vec3, new: Vec3) -> bool {
    let moved = (new - old).abs().max_element();
    // (a non-finite side goes to `near`, which calls for a full refit)
    let far =
        old.is_finite() && new.is_finite() && moved > old.abs().max_element() * (1.0 / 65536.0);
    if far {
        motion.far(old);
    } else {
        motion.near(old, new);
    }
    far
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

/// Default budget of the steps held in memory: 1 GiB (with [`Spill`], what cannot go to disk
/// counts here: topology steps; without, every step).
pub const DEFAULT_BUDGET_BYTES: usize = 1 << 30;

/// 64 MiB of older steps in memory: on meshes up to a few hundred thousand vertices (steps of
/// a few hundred KB) over a hundred steps, so an ordinary session never makes the file; at 1M
/// vertices about ten 5–7 MB strokes; at 10M, where a stroke's far field alone is 40–70 MB,
/// the newest step and perhaps one more: about 7 bytes a vertex, not the 100 of 1 GiB.
pub const DEFAULT_SPILL_RAM_BYTES: usize = 64 << 20;

/// 4 GiB on disk: some 60 strokes at 10M vertices, hundreds at 1M.
pub const DEFAULT_SPILL_DISK_BYTES: usize = 4 << 30;

/// When and where older steps go to disk (a [`Scratch`] file).
#[derive(Debug, Clone, PartialEq)]
pub struct Spill {
    /// The scratch file's folder.
    pub dir: PathBuf,
    /// Step data kept in memory besides the two steps next to the current state (the next to
    /// undo and the next to redo, which stay); older data goes to disk, oldest first.
    pub ram_bytes: usize,
    /// Step data kept on disk; beyond it the oldest steps are dropped.
    pub disk_bytes: usize,
}

impl Default for Spill {
    fn default() -> Self {
        Self {
            dir: std::env::temp_dir(),
            ram_bytes: DEFAULT_SPILL_RAM_BYTES,
            disk_bytes: DEFAULT_SPILL_DISK_BYTES,
        }
    }
}

/// A step on either stack.
#[derive(Debug, Clone)]
struct Entry {
    id: u64,
    /// While spilled: its deltas' pieces without their bytes, its masks empty.
    step: Step,
    /// What it is counted at (a topology step's size changes as undo and redo swap its state,
    /// so it is counted once, at its larger side).
    bytes: usize,
    /// Of those, the deltas' and masks' bytes: what can go to disk.
    payload: usize,
    /// Those bytes on disk, once written; kept when they are read back, so that the step
    /// spills again for free. Shared by a history's clones.
    record: Option<Arc<Record>>,
    /// Whether the payload is in memory.
    resident: bool,
}

impl Entry {
    fn ram(&self) -> usize {
        if self.resident {
            self.bytes
        } else {
            self.bytes - self.payload
        }
    }

    fn disk(&self) -> usize {
        self.record.as_ref().map_or(0, |r| r.len())
    }

    /// Writes the payload to `scratch` unless it is there already, and lets it go from
    /// memory; returns the bytes written.
    fn spill(&mut self, scratch: &Arc<Scratch>) -> std::io::Result<usize> {
        let written = match &self.record {
            Some(_) => 0,
            None => {
                let record = scratch.write(&payload_parts(&self.step))?;
                let len = record.len();
                self.record = Some(Arc::new(record));
                len
            }
        };
        drop_payload(&mut self.step);
        self.resident = false;
        Ok(written)
    }

    /// Reads the payload back; returns the bytes it now holds in memory.
    fn load(&mut self) -> std::io::Result<usize> {
        if self.resident {
            return Ok(0);
        }
        let record = self
            .record
            .as_ref()
            .ok_or_else(|| std::io::Error::other("a spilled step has no record"))?;
        let mut lens = record.lens().iter().copied();
        let mut next = || {
            lens.next()
                .ok_or_else(|| std::io::Error::other("the record has fewer parts than the step"))
        };
        for d in &mut self.step.deltas {
            for p in &mut d.pieces {
                p.2 = vec![0; next()?];
            }
        }
        for m in &mut self.step.masks {
            m.before = vec![0.0; next()? / 4];
            m.after = vec![0.0; next()? / 4];
        }
        let pieces = self
            .step
            .deltas
            .iter_mut()
            .flat_map(|d| d.pieces.iter_mut().map(|p| &mut p.2[..]));
        let masks = self.step.masks.iter_mut().flat_map(|m| {
            [
                bytemuck::cast_slice_mut(&mut m.before[..]),
                bytemuck::cast_slice_mut(&mut m.after[..]),
            ]
        });
        let mut parts: Vec<&mut [u8]> = pieces.chain(masks).collect();
        record.read(&mut parts)?;
        self.resident = true;
        Ok(self.payload)
    }
}

/// Empties the deltas' bytes and the masks of `step` (its payload, once on disk).
fn drop_payload(step: &mut Step) {
    for d in &mut step.deltas {
        for p in &mut d.pieces {
            p.2 = Vec::new();
        }
    }
    for m in &mut step.masks {
        m.before = Vec::new();
        m.after = Vec::new();
    }
}

/// Steps' data on its way to the scratch file on a worker (see [`History::spill_ahead`]).
#[derive(Debug)]
pub struct SpillAhead {
    scratch: Arc<Scratch>,
    /// (entry id, its step).
    steps: Vec<(u64, Step)>,
}

/// What [`SpillAhead::run`] did with each step, for [`History::spill_back`].
#[derive(Debug, Clone)]
pub struct SpilledAhead {
    steps: Vec<(u64, Step, Spilled)>,
}

#[derive(Debug, Clone)]
enum Spilled {
    /// Written; the step's payload dropped.
    Written(Arc<Record>),
    /// The write failed (the message); the step as it was.
    Failed(String),
    /// Not tried, after a failure.
    Kept,
}

impl SpillAhead {
    /// Writes each step's payload to the scratch file and drops it from the step; after a
    /// failed write the rest stay as they are.
    pub fn run(self) -> SpilledAhead {
        let mut failed = false;
        let steps = self
            .steps
            .into_iter()
            .map(|(id, mut step)| {
                if failed {
                    return (id, step, Spilled::Kept);
                }
                match self.scratch.write(&payload_parts(&step)) {
                    Ok(record) => {
                        drop_payload(&mut step);
                        (id, step, Spilled::Written(Arc::new(record)))
                    }
                    Err(e) => {
                        failed = true;
                        (id, step, Spilled::Failed(e.to_string()))
                    }
                }
            })
            .collect();
        SpilledAhead { steps }
    }
}

/// The payload of a step as the parts of its record: every delta's pieces, then every mask's
/// two arrays (native byte order: the file never leaves the process).
fn payload_parts(step: &Step) -> Vec<&[u8]> {
    let pieces = step
        .deltas
        .iter()
        .flat_map(|d| d.pieces.iter().map(|p| &p.2[..]));
    let masks = step.masks.iter().flat_map(|m| {
        [
            bytemuck::cast_slice(&m.before[..]),
            bytemuck::cast_slice(&m.after[..]),
        ]
    });
    pieces.chain(masks).collect()
}

/// Undo and redo stacks under a memory budget, the older steps' data on disk (see [`Spill`]).
///
/// Clones share the records already on disk (read-only, freed with their last holder) and
/// are otherwise independent.
#[derive(Debug, Clone)]
pub struct History {
    undo: VecDeque<Entry>,
    redo: Vec<Entry>,
    next_id: u64,
    /// The state before the oldest step kept: 0 until a step is dropped.
    base_id: u64,
    budget_bytes: usize,
    /// Where older steps go; `None`: memory only (not asked for, or the file failed).
    spill: Option<Spill>,
    /// The scratch file, from the first spill on.
    scratch: Option<Arc<Scratch>>,
    /// Memory and disk held by both stacks.
    ram_bytes: usize,
    disk_bytes: usize,
    /// What the last undo or redo moved (see [`History::refit`]).
    refit: Refit,
}

impl Default for History {
    fn default() -> Self {
        Self::spilling(DEFAULT_BUDGET_BYTES, Spill::default())
    }
}

impl History {
    /// An empty history that keeps at most `budget_bytes` of steps, all in memory.
    pub fn new(budget_bytes: usize) -> Self {
        Self {
            undo: VecDeque::new(),
            redo: Vec::new(),
            next_id: 1,
            base_id: 0,
            budget_bytes,
            spill: None,
            scratch: None,
            ram_bytes: 0,
            disk_bytes: 0,
            refit: Refit::All,
        }
    }

    /// An empty history that keeps at most `budget_bytes` in memory and moves older steps'
    /// data to disk as `spill` says. If the scratch file cannot be made or written, it goes
    /// on as [`Self::new`] does.
    pub fn spilling(budget_bytes: usize, spill: Spill) -> Self {
        Self {
            spill: Some(spill),
            ..Self::new(budget_bytes)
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
        let payload = step.deltas.iter().map(Delta::bytes).sum::<usize>()
            + step.masks.iter().map(MaskDelta::bytes).sum::<usize>();
        while let Some(e) = self.redo.pop() {
            self.forget(&e);
        }
        let entry = Entry {
            id: self.next_id,
            step,
            bytes,
            payload,
            record: None,
            resident: true,
        };
        self.ram_bytes += entry.ram();
        self.undo.push_back(entry);
        self.next_id += 1;
        self.spill_old();
        self.drop_over_budget();
    }

    /// Drops the oldest steps (the next to undo aside) while the history is over a budget.
    fn drop_over_budget(&mut self) {
        let disk_budget = self.spill.as_ref().map_or(usize::MAX, |s| s.disk_bytes);
        while self.undo.len() > 1
            && (self.ram_bytes > self.budget_bytes || self.disk_bytes > disk_budget)
        {
            if let Some(old) = self.undo.pop_front() {
                self.base_id = old.id;
                self.forget(&old);
            }
        }
    }

    fn forget(&mut self, e: &Entry) {
        self.ram_bytes -= e.ram();
        self.disk_bytes -= e.disk();
    }

    /// Moves the data of the steps away from the current state to disk, oldest first, until
    /// no more than the spill's `ram_bytes` of it is in memory.
    fn spill_old(&mut self) {
        let Some(spill) = &self.spill else {
            return;
        };
        let limit = spill.ram_bytes;
        let near = |e: Option<&Entry>| e.filter(|e| e.resident).map_or(0, |e| e.payload);
        let resident: usize = self
            .undo
            .iter()
            .chain(&self.redo)
            .map(|e| near(Some(e)))
            .sum();
        let mut over = resident - near(self.undo.back()) - near(self.redo.last());
        if over <= limit {
            return;
        }
        let Some(scratch) = self.scratch_file() else {
            return;
        };
        let (undo_far, redo_far) = (
            self.undo.len().saturating_sub(1),
            self.redo.len().saturating_sub(1),
        );
        let far = self
            .undo
            .iter_mut()
            .take(undo_far)
            .chain(self.redo.iter_mut().take(redo_far));
        let mut failed = None;
        for e in far {
            if over <= limit {
                break;
            }
            if !e.resident || e.payload == 0 {
                continue;
            }
            match e.spill(&scratch) {
                Ok(written) => {
                    self.ram_bytes -= e.payload;
                    self.disk_bytes += written;
                    over -= e.payload;
                }
                Err(err) => {
                    failed = Some(err);
                    break;
                }
            }
        }
        if let Some(err) = failed {
            self.stop_spilling(&err);
        }
    }

    /// The steps that pushing one more step would move to disk ([`Self::push`]: all of the
    /// undo stack becomes older than the next to undo, and the redo stack goes), taken out
    /// for a worker to write while the window goes on: at 10M vertices a stroke's step is
    /// 40–70 MB, which took ~30 ms to write. The session takes them at a stroke's end, just
    /// before it pushes the new step, and writes them after it. They count as on disk from
    /// now on (the push and the budgets see the history as they would after the write), but
    /// until [`Self::spill_back`] those entries hold empty steps, so nothing may read the
    /// history but its lengths and state ids (the session settles the write first).
    pub fn spill_ahead(&mut self) -> Option<SpillAhead> {
        let limit = self.spill.as_ref()?.ram_bytes;
        let near = |e: &Entry| if e.resident { e.payload } else { 0 };
        let mut over: usize = self.undo.iter().map(near).sum();
        if over <= limit {
            return None;
        }
        let scratch = self.scratch_file()?;
        let mut steps = Vec::new();
        for e in self.undo.iter_mut() {
            if over <= limit {
                break;
            }
            if !e.resident || e.payload == 0 {
                continue;
            }
            over -= e.payload;
            if e.record.is_some() {
                // read back before: on disk already, so its spill writes nothing
                if e.spill(&scratch).is_ok() {
                    self.ram_bytes -= e.payload;
                }
            } else {
                steps.push((e.id, std::mem::take(&mut e.step)));
                e.resident = false;
                self.ram_bytes -= e.payload;
            }
        }
        (!steps.is_empty()).then_some(SpillAhead { scratch, steps })
    }

    /// Puts back the steps [`Self::spill_ahead`] took out, their data on disk where it was
    /// written (where a write failed, the history goes on in memory, as after a failed
    /// spill at a push), and drops the oldest steps past the budgets as a push would have.
    pub fn spill_back(&mut self, spilled: SpilledAhead) {
        for (id, step, outcome) in spilled.steps {
            let Some(e) = self.undo.iter_mut().find(|e| e.id == id) else {
                continue;
            };
            e.step = step;
            match outcome {
                Spilled::Written(record) => {
                    self.disk_bytes += record.len();
                    e.record = Some(record);
                }
                Spilled::Failed(message) => {
                    e.resident = true;
                    self.ram_bytes += e.payload;
                    self.stop_spilling(&message);
                }
                Spilled::Kept => {
                    e.resident = true;
                    self.ram_bytes += e.payload;
                }
            }
        }
        self.drop_over_budget();
    }

    /// The scratch file, made at the first spill; `None` (and spilling stopped) where it
    /// cannot be made, or where the history does not spill.
    fn scratch_file(&mut self) -> Option<Arc<Scratch>> {
        if let Some(s) = &self.scratch {
            return Some(Arc::clone(s));
        }
        match Scratch::shared(&self.spill.as_ref()?.dir) {
            Ok(s) => Some(self.scratch.insert(s).clone()),
            Err(e) => {
                self.stop_spilling(&e);
                None
            }
        }
    }

    /// Goes on in memory only, as [`Self::new`]: steps already on disk stay readable.
    fn stop_spilling(&mut self, err: &dyn std::fmt::Display) {
        if let Some(spill) = self.spill.take() {
            eprintln!(
                "note: the undo history stays in memory from now on (its scratch file in {} \
                 could not be used: {err})",
                spill.dir.display()
            );
        }
        self.scratch = None;
    }

    /// Reverts the newest step; false when there is none, or when its data could not be read
    /// back (then it and the older steps are dropped, and the document is as it was). The
    /// stages of [`turn`], on this thread.
    pub fn undo(&mut self, doc: &mut Document) -> bool {
        self.turn_here(doc, Turn::Undo)
    }

    /// Re-applies the newest undone step; false when there is none, or when its data could
    /// not be read back (then the redo stack is dropped, and the document is as it was).
    pub fn redo(&mut self, doc: &mut Document) -> bool {
        self.turn_here(doc, Turn::Redo)
    }

    fn turn_here(&mut self, doc: &mut Document, turn: Turn) -> bool {
        self.release(doc, turn)
            .is_some_and(|t| t.run().settle(self, doc).done)
    }

    /// Drops both stacks, the document's state being neither side of any step (a turn that
    /// failed midway): the state gets an id no step or save has.
    fn clear_to_new_state(&mut self) {
        for e in std::mem::take(&mut self.undo) {
            self.forget(&e);
        }
        for e in std::mem::take(&mut self.redo) {
            self.forget(&e);
        }
        self.base_id = self.next_id;
        self.next_id += 1;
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
        self.undo.back().map_or(self.base_id, |e| e.id)
    }

    /// How the picking tree must follow the last undo or redo ([`super::bvh::Bvh::follow`]).
    pub fn refit(&self) -> Refit {
        self.refit
    }

    /// Memory held by both stacks.
    pub fn ram_bytes(&self) -> usize {
        self.ram_bytes
    }

    /// Disk held by both stacks' steps in the scratch file.
    pub fn disk_bytes(&self) -> usize {
        self.disk_bytes
    }

    /// Whether older steps still go to disk.
    pub fn spills(&self) -> bool {
        self.spill.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::scratch::test_dir::TestDir;
    use crate::document::session::grid_document;
    use proptest::prelude::*;
    use std::sync::atomic::Ordering;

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

    /// Either way, a turn lists the vertices it moved by more than 2⁻¹⁶ of their largest
    /// coordinate (across pieces, ascending), not those a far field moved by ulps.
    #[test]
    fn a_turn_lists_the_vertices_it_moved_far() {
        let before: Vec<Vec3> = (0..200_000)
            .map(|i| Vec3::new((i % 1000) as f32 * 1e-3, 1.0, -2.0))
            .collect();
        let mut after = before.clone();
        for p in after.iter_mut().step_by(7) {
            p.y = f32::from_bits(p.y.to_bits() + 3);
        }
        let far = [5u32, 65_535, 65_536, 70_001, 199_999];
        for &v in &far {
            after[v as usize].y += 0.01;
        }
        // just under the line (2⁻¹⁶ of 2 ≈ 3.05e-5) and just over it
        after[9].z -= 3.0e-5;
        after[11].z -= 3.1e-5;
        let delta = Delta::between(0, &before, &after);
        let mut state = before.clone();
        let (_, forward) = delta.apply(&mut state, true);
        let mut expected = far.to_vec();
        expected.insert(1, 11);
        assert_eq!(forward, expected);
        let (_, back) = delta.apply(&mut state, false);
        assert_eq!(back, expected);
        assert_eq!(as_bits(&state), as_bits(&before));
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

    /// LEB128 written a byte at a time, as the format defines it.
    fn leb128(mut x: u32) -> Vec<u8> {
        let mut out = Vec::new();
        while x >= 0x80 {
            out.push(x as u8 | 0x80);
            x >>= 7;
        }
        out.push(x as u8);
        out
    }

    fn written(x: u32) -> Vec<u8> {
        let mut out = [0u8; 5];
        let mut at = 0;
        put_varint(&mut out, &mut at, x);
        out[..at].to_vec()
    }

    /// A piece's encoding as the format defines it, a byte at a time.
    fn reference_encoding(before: &[Vec3], after: &[Vec3]) -> (u32, Vec<u8>) {
        let (mut out, mut count, mut next) = (Vec::new(), 0, 0);
        for (v, (&b, &a)) in before.iter().zip(after).enumerate() {
            let (b, a) = (bits(b), bits(a));
            if a != b {
                out.extend(leb128(v as u32 - next));
                for k in 0..3 {
                    out.extend(leb128(zigzag(a[k].wrapping_sub(b[k]) as i32)));
                }
                (next, count) = (v as u32 + 1, count + 1);
            }
        }
        (count, out)
    }

    #[test]
    fn varints_are_leb128() {
        // the format's own examples, and every length's edges
        assert_eq!(written(0), [0x00]);
        assert_eq!(written(127), [0x7f]);
        assert_eq!(written(128), [0x80, 0x01]);
        assert_eq!(written(300), [0xac, 0x02]);
        assert_eq!(written(624_485), [0xe5, 0x8e, 0x26]);
        assert_eq!(written(u32::MAX), [0xff, 0xff, 0xff, 0xff, 0x0f]);
        for shift in 0..32 {
            for x in [1u32 << shift, (1u32 << shift) - 1, (1u32 << shift) + 1] {
                assert_eq!(written(x), leb128(x), "{x:#x}");
            }
        }
    }

    proptest! {
        /// Far-field moves of a few units in the last place (the one-store case), mixed with
        /// larger ones and gaps: the bytes are the format's, byte for byte.
        #[test]
        fn pieces_encode_as_the_format_defines(
            moves in prop::collection::vec((0u32..4, -200i32..200, -70i32..70, any::<i32>()), 0..400),
        ) {
            let before: Vec<Vec3> = (0..moves.len())
                .map(|v| Vec3::new(1.0 + v as f32, -0.5, 3.0e-3 * v as f32))
                .collect();
            let after: Vec<Vec3> = before
                .iter()
                .zip(&moves)
                .map(|(p, &(kind, dx, dy, dz))| {
                    let b = bits(*p);
                    let moved = match kind {
                        0 => b,
                        1 => [b[0].wrapping_add(dx as u32), b[1].wrapping_add(dy as u32), b[2]],
                        2 => [b[0], b[1], b[2].wrapping_add(dz as u32)],
                        _ => [b[0].wrapping_add(dy as u32), b[1], b[2].wrapping_add(dx as u32)],
                    };
                    Vec3::from_array(moved.map(f32::from_bits))
                })
                .collect();
            prop_assert_eq!(encode_piece(&before, &after), reference_encoding(&before, &after));
        }

        #[test]
        fn varints_match_leb128_for_any_value(x in any::<u32>()) {
            prop_assert_eq!(written(x), leb128(x));
        }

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

    fn state(doc: &Document) -> (Vec<[u32; 3]>, Vec<u32>) {
        let set = &doc.geometry.sets[0];
        (
            as_bits(&set.positions),
            set.mask.iter().map(|m| m.to_bits()).collect(),
        )
    }

    /// Applies step `k` of a made-up session to `doc` and returns it: mostly strokes that move
    /// every vertex by a few units in the last place and some by a lot, every fifth a mask
    /// change.
    fn act(doc: &mut Document, k: u32) -> Step {
        let set = &mut doc.geometry.sets[0];
        if k % 5 == 4 {
            let before = set.mask.clone();
            let n = set.positions.len();
            set.mask = (0..n)
                .map(|v| ((v as u32 * 7 + k) % 11) as f32 / 10.0)
                .collect();
            let masks = MaskDelta::between(0, &before, &set.mask)
                .into_iter()
                .collect();
            return Step {
                masks,
                ..Step::default()
            };
        }
        let before = set.positions.clone();
        for (v, p) in set.positions.iter_mut().enumerate() {
            let v = v as u32;
            let nudge = |x: f32, by: u32| f32::from_bits(x.to_bits().wrapping_add(by));
            *p = Vec3::new(nudge(p.x, (v ^ k) % 5), nudge(p.y, 1), p.z);
            if (v + k).is_multiple_of(97) {
                *p += Vec3::splat(0.5);
            }
        }
        Step {
            deltas: vec![Delta::between(0, &before, &set.positions)],
            ..Step::default()
        }
    }

    /// A spill that keeps about two of [`act`]'s strokes on a 30 × 30 grid in memory.
    fn small_spill(dir: &std::path::Path) -> Spill {
        Spill {
            dir: dir.to_path_buf(),
            ram_bytes: 8 << 10,
            disk_bytes: 1 << 30,
        }
    }

    /// The memory a history holds, counted from its steps as they are now.
    fn recount(h: &History) -> usize {
        h.undo.iter().chain(&h.redo).map(Entry::ram).sum()
    }

    #[test]
    fn undo_and_redo_through_spilled_steps_give_every_bit_back() {
        let dir = TestDir::new("history-exact");
        let mut doc = grid_document(30);
        let mut twin = doc.clone();
        let mut spilled = History::spilling(DEFAULT_BUDGET_BYTES, small_spill(&dir.0));
        let mut in_memory = History::new(DEFAULT_BUDGET_BYTES);
        let mut states = vec![state(&doc)];
        for k in 0..30 {
            let step = act(&mut doc, k);
            act(&mut twin, k);
            in_memory.push(step.clone());
            spilled.push(step);
            states.push(state(&doc));
        }
        assert!(spilled.spills());
        assert!(spilled.disk_bytes() > 0 && spilled.ram_bytes() < in_memory.ram_bytes() / 4);
        for back in (0..30).rev() {
            assert!(spilled.undo(&mut doc) && in_memory.undo(&mut twin));
            assert_eq!(state(&doc), states[back], "undone to {back}");
            assert_eq!(state(&doc), state(&twin));
            assert_eq!(doc.geometry.sets[0].normals, twin.geometry.sets[0].normals);
        }
        assert!(!spilled.undo(&mut doc));
        for (k, expected) in states.iter().enumerate().skip(1) {
            assert!(spilled.redo(&mut doc));
            assert_eq!(&state(&doc), expected, "redone to {k}");
        }
        // half way back, then a new step: the redo side goes, the rest still undoes exactly
        for _ in 0..15 {
            spilled.undo(&mut doc);
        }
        let step = act(&mut doc, 99);
        spilled.push(step);
        assert_eq!(spilled.redo_len(), 0);
        for back in (0..=15).rev() {
            assert!(spilled.undo(&mut doc));
            assert_eq!(state(&doc), states[back]);
        }
        assert_eq!(spilled.ram_bytes(), recount(&spilled));
    }

    #[test]
    fn clones_undo_independently_and_outlive_the_original() {
        let dir = TestDir::new("history-clones");
        let mut doc = grid_document(30);
        let mut history = History::spilling(DEFAULT_BUDGET_BYTES, small_spill(&dir.0));
        let mut states = vec![state(&doc)];
        for k in 0..12 {
            let step = act(&mut doc, k);
            history.push(step);
            states.push(state(&doc));
        }
        let (mut doc2, mut history2) = (doc.clone(), history.clone());
        for _ in 0..4 {
            history.undo(&mut doc);
        }
        assert_eq!(state(&doc), states[8]);
        // the clone branches off with steps of its own, spilling into the same file
        let mut branch = vec![state(&doc2)];
        for k in 50..56 {
            let step = act(&mut doc2, k);
            history2.push(step);
            branch.push(state(&doc2));
        }
        assert_eq!(history.redo_len(), 4, "the original's redo side is its own");
        for k in (0..6).rev() {
            history2.undo(&mut doc2);
            assert_eq!(state(&doc2), branch[k]);
        }
        for _ in 0..4 {
            history.redo(&mut doc);
        }
        assert_eq!(state(&doc), states[12]);
        drop(history);
        for k in (0..12).rev() {
            assert!(history2.undo(&mut doc2));
            assert_eq!(
                state(&doc2),
                states[k],
                "the clone's own steps after the original went"
            );
        }
    }

    /// Descriptors of this process open on `path` (Linux names deleted files "… (deleted)").
    #[cfg(target_os = "linux")]
    fn open_on(path: &std::path::Path) -> usize {
        std::fs::read_dir("/proc/self/fd")
            .unwrap()
            .filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
            .filter(|l| l.to_string_lossy().starts_with(&*path.to_string_lossy()))
            .count()
    }

    #[test]
    fn the_scratch_file_goes_with_the_last_history_that_uses_it() {
        let dir = TestDir::new("history-drop");
        let mut doc = grid_document(30);
        let mut history = History::spilling(DEFAULT_BUDGET_BYTES, small_spill(&dir.0));
        for k in 0..8 {
            let step = act(&mut doc, k);
            history.push(step);
        }
        let path = history
            .scratch
            .as_ref()
            .map(|s| s.path().to_path_buf())
            .unwrap();
        assert!(path.starts_with(&dir.0));
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with("kelvin-sculpt-undo-"), "{name}");
        #[cfg(target_os = "linux")]
        assert_eq!(open_on(&path), 1);
        #[cfg(unix)]
        assert!(
            !path.exists(),
            "the name goes at once: a crash leaves nothing"
        );
        let clone = history.clone();
        drop(history);
        #[cfg(target_os = "linux")]
        assert_eq!(open_on(&path), 1, "the clone still reads it");
        drop(clone);
        #[cfg(target_os = "linux")]
        assert_eq!(open_on(&path), 0);
        assert_eq!(std::fs::read_dir(&dir.0).unwrap().count(), 0);
    }

    #[test]
    fn a_scratch_folder_that_cannot_be_used_keeps_the_history_in_memory() {
        let dir = TestDir::new("history-unusable");
        let spill = Spill {
            dir: dir.0.join("no such folder"),
            ..small_spill(&dir.0)
        };
        let budget = 64 << 10;
        let mut doc = grid_document(30);
        let mut history = History::spilling(budget, spill);
        let mut reference = History::new(budget);
        let mut states = vec![state(&doc)];
        for k in 0..30 {
            let step = act(&mut doc, k);
            reference.push(step.clone());
            history.push(step);
            states.push(state(&doc));
        }
        assert!(!history.spills() && history.disk_bytes() == 0);
        // the old memory budget holds, as without spilling
        assert_eq!(history.undo_len(), reference.undo_len());
        assert!(history.undo_len() < 30 && history.ram_bytes() <= budget);
        let kept = history.undo_len();
        while history.undo(&mut doc) {}
        assert_eq!(state(&doc), states[30 - kept]);
        assert_ne!(
            history.state_id(),
            0,
            "not the file's state: steps were dropped"
        );
    }

    /// Which entries of the undo stack hold their data in memory.
    fn residency(h: &History) -> Vec<bool> {
        h.undo.iter().map(|e| e.resident).collect()
    }

    /// A push after its older steps were written ahead on another thread (as a stroke's end
    /// does) leaves the history as a push that spills them itself: the same entries on disk,
    /// the same bytes counted, every state back to the bit. With undos between the pushes
    /// (steps read back, then spilled again from their records), and a disk that fills up
    /// midway, where both go on in memory from the first failed write.
    #[test]
    fn steps_spilled_ahead_on_a_worker_equal_a_spill_at_the_push() {
        let (dir, ahead_dir) = (TestDir::new("history-at"), TestDir::new("history-ahead"));
        let mut doc = grid_document(30);
        let mut at_push = History::spilling(DEFAULT_BUDGET_BYTES, small_spill(&dir.0));
        let mut ahead = History::spilling(DEFAULT_BUDGET_BYTES, small_spill(&ahead_dir.0));
        let mut twin = doc.clone();
        let mut written_ahead = 0;
        for k in 0..40 {
            if k == 30 {
                for h in [&at_push, &ahead] {
                    let scratch = h.scratch.as_ref().unwrap();
                    scratch.fail_writes.store(true, Ordering::Relaxed);
                }
            }
            if k % 7 == 6 {
                // two back and one forward: steps read back from the disk
                for _ in 0..2 {
                    assert!(at_push.undo(&mut doc) && ahead.undo(&mut twin));
                }
                assert!(at_push.redo(&mut doc) && ahead.redo(&mut twin));
            }
            // as the session does at a stroke's end: the older steps taken out, the new step
            // pushed, then the older ones written on a worker and put back
            let step = act(&mut doc, k);
            assert_eq!(act(&mut twin, k), step);
            at_push.push(step.clone());
            let taken = ahead.spill_ahead();
            written_ahead += taken.as_ref().map_or(0, |t| t.steps.len());
            ahead.push(step);
            if let Some(taken) = taken {
                let spilled = std::thread::spawn(move || taken.run()).join().unwrap();
                ahead.spill_back(spilled);
            }
            assert_eq!(residency(&ahead), residency(&at_push), "after step {k}");
            assert_eq!(ahead.ram_bytes(), at_push.ram_bytes(), "after step {k}");
            assert_eq!(ahead.disk_bytes(), at_push.disk_bytes(), "after step {k}");
            assert_eq!(ahead.spills(), at_push.spills(), "after step {k}");
        }
        assert!(written_ahead > 10, "{written_ahead} steps written ahead");
        assert!(!ahead.spills(), "the full disk stopped the spilling");
        assert_eq!(ahead.ram_bytes(), recount(&ahead));
        while at_push.undo(&mut doc) {
            assert!(ahead.undo(&mut twin));
            assert_eq!(state(&twin), state(&doc));
        }
        assert!(!ahead.undo(&mut twin));
    }

    #[test]
    fn a_disk_that_fills_up_mid_session_keeps_the_rest_in_memory() {
        let dir = TestDir::new("history-full");
        let mut doc = grid_document(30);
        let mut history = History::spilling(DEFAULT_BUDGET_BYTES, small_spill(&dir.0));
        let mut states = vec![state(&doc)];
        for k in 0..20 {
            if k == 10 {
                let scratch = history.scratch.as_ref().unwrap();
                scratch.fail_writes.store(true, Ordering::Relaxed);
            }
            let step = act(&mut doc, k);
            history.push(step);
            states.push(state(&doc));
        }
        assert!(
            !history.spills(),
            "it stopped spilling at the first failed write"
        );
        let on_disk = history.undo.iter().filter(|e| !e.resident).count();
        assert!(
            (5..10).contains(&on_disk),
            "{on_disk} steps stay on disk, readable"
        );
        assert_eq!(history.undo_len(), 20);
        for back in (0..20).rev() {
            assert!(history.undo(&mut doc));
            assert_eq!(state(&doc), states[back], "undone to {back}");
        }
        assert_eq!(history.ram_bytes(), recount(&history));
    }

    #[test]
    fn memory_stays_under_the_ram_budget_and_disk_under_the_disk_budget() {
        let dir = TestDir::new("history-budgets");
        let spill = Spill {
            disk_bytes: 40 << 10,
            ..small_spill(&dir.0)
        };
        let mut doc = grid_document(30);
        let mut history = History::spilling(DEFAULT_BUDGET_BYTES, spill.clone());
        let near = |h: &History| {
            h.undo.back().map_or(0, |e| e.bytes) + h.redo.last().map_or(0, |e| e.bytes)
        };
        // what each entry keeps in memory once spilled: its step's frame and piece headers
        let frames = |h: &History| {
            h.undo
                .iter()
                .chain(&h.redo)
                .map(|e| e.bytes - e.payload)
                .sum::<usize>()
        };
        // a push drops the oldest steps down to the disk budget; undo and redo drop nothing,
        // so the steps they move away from the current state, written for the first time,
        // can add up to the memory budget's worth on top
        let check = |h: &History, slack: usize| {
            assert_eq!(h.ram_bytes(), recount(h));
            assert!(
                h.ram_bytes() <= spill.ram_bytes + near(h) + frames(h),
                "{} in memory",
                h.ram_bytes()
            );
            let over = spill.disk_bytes + slack;
            assert!(h.disk_bytes() <= over, "{} on disk", h.disk_bytes());
        };
        for k in 0..40 {
            let step = act(&mut doc, k);
            history.push(step);
            check(&history, 0);
        }
        assert!(
            history.undo_len() < 40,
            "the disk budget dropped the oldest"
        );
        for _ in 0..10 {
            history.undo(&mut doc);
            check(&history, spill.ram_bytes + near(&history));
        }
        for _ in 0..5 {
            history.redo(&mut doc);
            check(&history, spill.ram_bytes + near(&history));
        }
    }
}
