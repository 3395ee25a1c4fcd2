//! A document being sculpted: the document, its picking BVH, its undo history and the stroke in
//! progress. This is the whole surface the GUI drives; it has no GUI dependency itself.

use super::Document;
use super::bvh::{Bvh, Hit};
use super::field::{Load, Tool};
use super::history::{History, MaskDelta, SpillAhead, SpilledAhead, Step, Turn, Turned, Turning};
use super::job::Job;
use super::mask;
use super::owed_normals::{self, OwedNormals, Renormalled, Renormalling};
use super::refine::Reach;
use super::stroke::{Ended, Ending, Finished, Stroke};
use super::symmetry::{self, Pairing, PairingCache, Symmetry, Wanted, WorldMirror};
use glam::Vec3;
use kelvinlets::{BrushShape, ParamError};
use std::collections::VecDeque;
use std::ops::Range;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// A hit on the world mesh, with the instance it belongs to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pick {
    /// The triangle hit, its point and normal.
    pub hit: Hit,
    /// Which instance the triangle belongs to.
    pub instance: usize,
}

/// What a finished stroke did, for feedback.
#[derive(Debug, Clone, PartialEq)]
pub struct StrokeEnd {
    /// See [`Stroke::largest_move_fraction`].
    pub largest_move_fraction: Option<f32>,
    /// World vertices the exact end rewrote beyond the preview's runs (see
    /// [`Stroke::finish`]), as sorted runs: what the viewport must upload again. Empty from
    /// [`Session::release_stroke`], whose runs come from [`Session::take_settled_runs`].
    pub changed_runs: Vec<Range<u32>>,
    /// The points the stroke carried (the pins), where it took them.
    pub carried: Vec<Vec3>,
    /// With symmetry: how many vertices found no mirror partner.
    pub unpaired: Option<usize>,
}

/// See the module docs.
///
/// Clone: compare mode sculpts copies of one session side by side, each with the history it
/// had (see `compare::panes`).
#[derive(Debug, Clone)]
pub struct Session {
    /// The open file.
    pub document: Document,
    /// Picking structure over the world triangles (refit after each change).
    pub bvh: Bvh,
    /// Undo and redo.
    pub history: History,
    stroke: Option<Stroke>,
    saved_state: u64,
    /// Mirror partners found so far (on the loaded positions, so they serve every stroke).
    pairings: PairingCache,
    /// The masks as they were when the mask stroke in progress began.
    mask_stroke: Option<Vec<Vec<f32>>>,
    /// The work on the vertex sets running on a worker: at most one at a time.
    pending: Option<Pending>,
    /// Undos and redos asked for while work was pending, in order: each starts once the one
    /// before it has settled.
    queued: VecDeque<Turn>,
    /// The older steps that a stroke's end pushed to disk, being written on a worker (see
    /// [`History::spill_ahead`]): settled before anything but the history's lengths and
    /// state ids is read, and before the next push.
    spilling: Option<Job<SpilledAhead>>,
    /// The normals that released ends left to a worker, not yet recomputed (see
    /// [`super::owed_normals`]).
    owed: OwedNormals,
    /// World vertices that a settled end rewrote while its normals are owed: the viewport
    /// gets them with the normals, in one upload.
    held_runs: Vec<Range<u32>>,
    /// World vertices that settled work rewrote, not yet taken by the viewport.
    settled_runs: Vec<Range<u32>>,
    /// What settled undos and redos changed, not yet taken by the window.
    settled_turns: TurnsSettled,
}

/// Work on the vertex sets that runs on a worker while the window draws the state before it.
/// Copies of a session made meanwhile (compare mode clones sessions) share it, and each
/// settles it into its own document.
#[derive(Debug, Clone)]
enum Pending {
    /// A released stroke's exact end (see [`Session::release_stroke`]).
    End(Job<Ended>),
    /// An undo or redo (see [`Session::release_undo`]).
    Turn(Turn, Job<Turned>),
    /// The normals released ends left (see [`super::owed_normals`]), and what stops them.
    Normals(Arc<AtomicBool>, Job<Renormalled>),
}

impl Pending {
    fn is_finished(&self) -> bool {
        match self {
            Pending::End(job) => job.is_finished(),
            Pending::Turn(_, job) => job.is_finished(),
            Pending::Normals(_, job) => job.is_finished(),
        }
    }
}

/// Where a stroke's end writes the older steps that its step pushes to disk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SpillAt {
    /// On the calling thread, at once (an end on the calling thread).
    Here,
    /// On a worker, while the window goes on (a released end, settled).
    OnAWorker,
}

/// Where the mirror partners of a part stand (see [`Session::find_partners`]).
#[derive(Debug, Clone)]
pub enum Mirroring {
    /// No axis mirrors (or there is no such part).
    Off,
    /// A worker is searching for them.
    Finding,
    /// Found: the pairing of each vertex set placed in the part's frame.
    Found(Vec<Arc<Pairing>>),
}

impl Mirroring {
    /// How many vertices found no mirror partner, once found.
    pub fn unpaired(&self) -> Option<usize> {
        match self {
            Mirroring::Found(found) => Some(found.iter().map(|p| p.unpaired()).sum()),
            Mirroring::Off | Mirroring::Finding => None,
        }
    }
}

/// What a press began (see [`Session::begin_paired_tool_stroke`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Began {
    /// The stroke.
    Stroke,
    /// Nothing: its mirror partners are still being found.
    FindingPartners,
}

/// What the undos and redos settled since the window last asked changed (see
/// [`Session::take_settled_turns`]).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TurnsSettled {
    /// How many steps were undone or redone.
    pub steps: usize,
    /// Whether one of them changed the topology (the mesh must be uploaded whole).
    pub topology: bool,
    /// The world vertices they moved far, as sorted runs (see
    /// [`Settled::far`](super::history::Settled::far)); `None` where
    /// that is not known (a turn done on this thread, or one that moved most of the mesh).
    pub far: Option<Vec<Range<u32>>>,
}

impl TurnsSettled {
    /// One more step settled, which moved `far` (see [`Self::far`]).
    fn add(&mut self, far: Option<Vec<Range<u32>>>) {
        self.far = match (self.steps, self.far.take(), far) {
            (0, _, far) => far,
            (_, Some(mut had), Some(more)) => {
                had.extend(more);
                had.sort_unstable_by_key(|r| r.start);
                Some(had)
            }
            _ => None,
        };
        self.steps += 1;
    }
}

impl Session {
    /// Builds the BVH for `document`.
    pub fn new(document: Document) -> Self {
        let g = &document.geometry;
        let bvh = Bvh::build(&g.world_positions, &g.world_triangles);
        Self {
            document,
            bvh,
            history: History::default(),
            stroke: None,
            saved_state: 0,
            pairings: PairingCache::default(),
            mask_stroke: None,
            pending: None,
            queued: VecDeque::new(),
            spilling: None,
            owed: OwedNormals::default(),
            held_runs: Vec::new(),
            settled_runs: Vec::new(),
            settled_turns: TurnsSettled::default(),
        }
    }

    /// Nearest surface point along the ray `origin + t·direction`, t ≥ 0.
    pub fn pick(&self, origin: Vec3, direction: Vec3) -> Option<Pick> {
        let g = &self.document.geometry;
        let hit = self.bvh.raycast(
            &g.world_positions,
            &g.world_triangles,
            origin,
            direction,
            f32::INFINITY,
        )?;
        let instance = g.triangle_instance.get(hit.triangle as usize)? as usize;
        Some(Pick { hit, instance })
    }

    /// Starts a linear grab at a picked point (ends any stroke in progress first).
    pub fn begin_stroke(&mut self, at: Pick, shape: BrushShape) -> Result<(), ParamError> {
        self.end_stroke_for_press();
        self.stroke = Some(Stroke::begin_near(
            &self.document.geometry,
            Some(&self.bvh),
            shape,
            at.hit.point,
            Some(at.instance),
        )?);
        Ok(())
    }

    /// Starts a stroke of `tool` at `at` (world space, on `instance` if known) and at `pins`
    /// (world points that take the same load, superposed); the pins are carried along (see
    /// [`StrokeEnd::carried`]).
    pub fn begin_tool_stroke(
        &mut self,
        at: Vec3,
        instance: Option<usize>,
        tool: Tool,
        pins: &[Vec3],
    ) -> Result<(), ParamError> {
        self.end_stroke_for_press();
        self.end_mask_stroke();
        let mut centers = vec![at];
        centers.extend(pins.iter().filter(|&&p| p != at));
        self.stroke = Some(Stroke::start_with(
            &self.document.geometry,
            Some(&self.bvh),
            tool,
            centers,
            instance,
            pins.to_vec(),
            &mut self.pairings,
        )?);
        Ok(())
    }

    /// Starts a stroke as [`Self::begin_tool_stroke`] does, unless its mirror partners are
    /// still to be found: then it begins nothing and leaves their search to a worker (started
    /// if need be), so that a press never waits seconds for it, nor sculpts unmirrored. What
    /// the window calls; without a known `instance` the partners are found here, as
    /// [`Self::begin_tool_stroke`] finds them.
    pub fn begin_paired_tool_stroke(
        &mut self,
        at: Vec3,
        instance: Option<usize>,
        tool: Tool,
        pins: &[Vec3],
    ) -> Result<Began, ParamError> {
        // what the stroke would settle first: a queued undo of a subdivision there would
        // forget the partners found, and the stroke search for them on this thread
        self.settle_for_press();
        if let Some(i) = instance
            && matches!(self.find_partners(&tool.symmetry, i), Mirroring::Finding)
        {
            return Ok(Began::FindingPartners);
        }
        self.begin_tool_stroke(at, instance, tool, pins)?;
        Ok(Began::Stroke)
    }

    /// The mirror partners a stroke on `instance` under `symmetry` pairs by: those of every
    /// set placed in its frame, as found, or `Finding` while a worker searches for them (this
    /// starts the search where none runs for them; it never waits for one). What the window
    /// asks when the mirrors change, and each frame until they are found.
    pub fn find_partners(&mut self, symmetry: &Symmetry, instance: usize) -> Mirroring {
        match self.wanted_partners(symmetry, instance) {
            None => Mirroring::Off,
            Some(wanted) => match self.pairings.request(wanted) {
                Some(found) => Mirroring::Found(found),
                None => Mirroring::Finding,
            },
        }
    }

    /// Lands the partners a worker found, if it has finished (see [`Self::find_partners`]);
    /// true when some landed.
    pub fn poll_partners(&mut self) -> bool {
        self.pairings.poll()
    }

    /// Whether a worker is searching for mirror partners.
    pub fn is_finding_partners(&self) -> bool {
        self.pairings.is_finding()
    }

    /// How many times the topology changed, forgetting the partners found (a window that
    /// watches it asks for them again).
    pub fn partners_epoch(&self) -> u64 {
        self.pairings.epoch()
    }

    /// Waits for the partners being searched for on a worker, and lands them.
    pub fn wait_for_partners(&mut self) {
        self.pairings.wait();
    }

    /// What a stroke on `instance` pairs under `symmetry` (`None` with symmetry off).
    fn wanted_partners(&self, symmetry: &Symmetry, instance: usize) -> Option<Vec<Wanted>> {
        let g = &self.document.geometry;
        let frame = g.instances.get(instance)?.world_from_local;
        if !symmetry.is_on() {
            return None;
        }
        let flips = symmetry::frame_flips(g, symmetry, frame);
        Some(
            symmetry::sets_in_frame(g, frame)
                .into_iter()
                .map(|set| Wanted {
                    set,
                    original: g.sets[set].original.clone(),
                    flips: flips.clone(),
                })
                .collect(),
        )
    }

    /// How many vertices of the sets placed like `instance` have no mirror partner under
    /// `symmetry` (found once and kept, on this thread or by waiting for the worker searching;
    /// `None` with symmetry off).
    pub fn unpaired(&mut self, symmetry: &Symmetry, instance: usize) -> Option<usize> {
        if let Mirroring::Finding = self.find_partners(symmetry, instance) {
            self.wait_for_partners();
        }
        self.find_partners(symmetry, instance).unpaired()
    }

    /// The world-space mirrors of `symmetry` in the frame of `instance`: where the mirrored
    /// cursor rings and mask dabs go.
    pub fn mirrors(&self, symmetry: &Symmetry, instance: usize) -> Vec<WorldMirror> {
        let g = &self.document.geometry;
        let Some(inst) = g.instances.get(instance) else {
            return Vec::new();
        };
        let frame = inst.world_from_local;
        symmetry::frame_flips(g, symmetry, frame)
            .iter()
            .map(|f| WorldMirror::new(f, frame))
            .collect()
    }

    /// The world-space mirror images of `point` (see [`Self::mirrors`]).
    pub fn mirror_images(&self, symmetry: &Symmetry, instance: usize, point: Vec3) -> Vec<Vec3> {
        self.mirrors(symmetry, instance)
            .iter()
            .map(|m| m.apply(point))
            .collect()
    }

    /// How many connected parts the document has (an instance's parts count once per
    /// instance): where there are several, "connected parts only" is the better default.
    pub fn num_parts(&self) -> usize {
        let g = &self.document.geometry;
        g.sets
            .iter()
            .enumerate()
            .map(|(s, set)| {
                // primitives sharing a set and a placement share their world vertices
                let mut offsets: Vec<u32> = g
                    .instances
                    .iter()
                    .filter(|i| i.set == s)
                    .map(|i| i.world_offset)
                    .collect();
                offsets.sort_unstable();
                offsets.dedup();
                let placed = offsets.len();
                mask::count(&mask::components(set)) * placed.max(1)
            })
            .sum()
    }

    /// Starts painting the mask (one undo step until [`Self::end_mask_stroke`]).
    pub fn begin_mask_stroke(&mut self) {
        self.end_stroke();
        self.end_mask_stroke();
        self.mask_stroke = Some(
            self.document
                .geometry
                .sets
                .iter()
                .map(|s| s.mask.clone())
                .collect(),
        );
    }

    /// Paints (or erases) the mask within `radius` of `centers` (world space; the caller adds
    /// the mirror images), through `instance` where it is one of a set's; true when a value
    /// changed.
    pub fn mask_dab(
        &mut self,
        centers: &[Vec3],
        instance: Option<usize>,
        radius: f32,
        erase: bool,
    ) -> bool {
        if self.mask_stroke.is_none() {
            self.begin_mask_stroke();
        }
        let g = &mut self.document.geometry;
        let mut changed = false;
        for s in 0..g.sets.len() {
            let through = instance
                .filter(|&i| g.instances.get(i).is_some_and(|i| i.set == s))
                .or_else(|| g.instances.iter().position(|i| i.set == s));
            let Some(i) = through else { continue };
            let off = g.instances[i].world_offset as usize;
            let n = g.sets[s].positions.len();
            let world = &g.world_positions[off..off + n];
            changed |= mask::paint(&mut g.sets[s].mask, world, centers, radius, erase);
        }
        changed
    }

    /// Ends the mask stroke in progress, recording its undo step; true when it changed a mask.
    pub fn end_mask_stroke(&mut self) -> bool {
        let Some(before) = self.mask_stroke.take() else {
            return false;
        };
        self.push_mask_step(&before)
    }

    fn push_mask_step(&mut self, before: &[Vec<f32>]) -> bool {
        let masks: Vec<MaskDelta> = self
            .document
            .geometry
            .sets
            .iter()
            .zip(before)
            .enumerate()
            .filter_map(|(s, (set, b))| MaskDelta::between(s, b, &set.mask))
            .collect();
        let changed = !masks.is_empty();
        self.settle_spill();
        self.history.push(Step {
            deltas: Vec::new(),
            masks,
            topology: None,
        });
        changed
    }

    /// Applies `edit` to every set's mask as one undo step; true when a mask changed.
    fn edit_masks(&mut self, edit: impl Fn(&mut Vec<f32>, &super::geometry::VertexSet)) -> bool {
        self.end_stroke();
        self.end_mask_stroke();
        let sets = &mut self.document.geometry.sets;
        let before: Vec<Vec<f32>> = sets.iter().map(|s| s.mask.clone()).collect();
        for set in sets.iter_mut() {
            let mut m = std::mem::take(&mut set.mask);
            edit(&mut m, set);
            set.mask = m;
        }
        self.push_mask_step(&before)
    }

    /// Clears every mask (Alt+M).
    pub fn clear_mask(&mut self) -> bool {
        self.edit_masks(|m, _| m.clear())
    }

    /// Inverts every mask (Ctrl+I).
    pub fn invert_mask(&mut self) -> bool {
        self.edit_masks(|m, set| mask::invert(m, set.positions.len()))
    }

    /// Smooths every mask by one pass of neighbour averaging.
    pub fn smooth_mask(&mut self) -> bool {
        self.edit_masks(|m, set| mask::smooth(m, set))
    }

    /// Sets the masks (one per set; a wrong length clears that set's), as one undo step.
    pub fn set_masks(&mut self, masks: Vec<Vec<f32>>) -> bool {
        let masks = std::cell::RefCell::new(masks.into_iter());
        self.edit_masks(|m, set| {
            let new = masks.borrow_mut().next().unwrap_or_default();
            *m = if new.len() == set.positions.len() {
                new.into_iter().map(|v| v.clamp(0.0, 1.0)).collect()
            } else {
                Vec::new()
            };
        })
    }

    /// Whether any vertex is masked.
    pub fn has_mask(&self) -> bool {
        self.document
            .geometry
            .sets
            .iter()
            .any(|s| s.mask.iter().any(|&m| m > 0.0))
    }

    /// Moves the grabbed point to start + `displacement` (world space).
    pub fn drag(&mut self, displacement: Vec3) -> Result<(), ParamError> {
        self.drag_load(Load::Grab(displacement))
    }

    /// Sets the stroke's load since its start (see [`Stroke::update_load`]).
    pub fn drag_load(&mut self, load: Load) -> Result<(), ParamError> {
        match &mut self.stroke {
            Some(stroke) => stroke.update_load(&mut self.document.geometry, load),
            None => Ok(()),
        }
    }

    /// The stroke in progress.
    pub fn stroke(&self) -> Option<&Stroke> {
        self.stroke.as_ref()
    }

    /// The world vertices the stroke in progress rewrites (see [`Stroke::world_runs`]).
    pub fn stroke_runs(&self) -> Option<&[Range<u32>]> {
        self.stroke.as_ref().map(Stroke::world_runs)
    }

    /// The world vertices the stroke in progress can fold (see [`Stroke::fold_runs`]).
    pub fn stroke_fold_runs(&self) -> Option<&[Range<u32>]> {
        self.stroke.as_ref().map(Stroke::fold_runs)
    }

    /// Whether a stroke is in progress, or work on the mesh is still to be settled (a
    /// released stroke's exact end, an undo or redo on a worker or queued behind it).
    pub fn is_stroking(&self) -> bool {
        self.stroke.is_some() || self.is_busy()
    }

    /// Whether a released stroke's exact end is still to be settled.
    pub fn is_ending(&self) -> bool {
        matches!(self.pending, Some(Pending::End(_)))
    }

    /// Whether work on the mesh is still to be settled or started (see [`Self::poll_pending`]).
    pub fn is_busy(&self) -> bool {
        self.pending.is_some()
            || !self.queued.is_empty()
            || (!self.owed.is_empty() && self.stroke.is_none())
    }

    /// Ends the stroke in progress: evaluates it exactly on every vertex, refits the BVH and
    /// records one undo step, on this thread; settles the pending work first (the normals
    /// owed included: what an export or a save calls). `None` when no stroke was in progress.
    pub fn end_stroke(&mut self) -> Option<StrokeEnd> {
        self.settle_pending();
        self.end_in_place()
    }

    /// What a press calls before its stroke begins: [`Self::end_stroke`], but the normals
    /// owed are left owed (their worker stopped within a piece) rather than waited for.
    fn end_stroke_for_press(&mut self) {
        self.settle_for_press();
        self.end_in_place();
        // (an end in place leaves no normals of its own; only those owed before remain)
    }

    /// The stroke in progress ended on this thread (the pending work settled).
    fn end_in_place(&mut self) -> Option<StrokeEnd> {
        let stroke = self.stroke.take()?;
        let mut end = Self::end_of(&stroke);
        let ended = stroke.release(&mut self.document.geometry).run();
        self.apply_end(ended, SpillAt::Here);
        end.changed_runs = self.take_settled_runs();
        Some(end)
    }

    /// Ends the stroke in progress and leaves its exact end (the field on every vertex, the
    /// normals, the undo step: at 10M vertices about a hundred milliseconds, and where the far
    /// field moved most of the mesh as long again for its normals, on a worker of their own,
    /// see [`super::owed_normals`]) to a worker thread,
    /// so that the window does not wait for it; the mesh meanwhile shows the stroke's last
    /// preview, which differs only by the far field the preview cut. The worker's result is
    /// settled by [`Self::poll_pending`], or by whatever needs the mesh next (a stroke, undo,
    /// a save: every method that reads or writes the vertex sets settles it first); until
    /// then the vertex sets hold only their loaded positions and masks, and the world copies
    /// (drawn, picked) the preview. `None` when no stroke was in progress.
    pub fn release_stroke(&mut self) -> Option<StrokeEnd> {
        let stroke = self.stroke.take()?;
        // (nothing should be pending while a stroke is: beginning one settled it all)
        self.settle_for_press();
        let end = Self::end_of(&stroke);
        let ending = stroke
            .release(&mut self.document.geometry)
            .leaving_far_normals();
        match Job::spawn("kelvin-stroke-end", ending, Ending::run) {
            Ok(job) => self.pending = Some(Pending::End(job)),
            // no thread (and the sets not lost with it): the end runs here
            Err(ending) => self.apply_end(ending.run(), SpillAt::Here),
        }
        Some(end)
    }

    /// What a stroke's end reports before its exact evaluation.
    fn end_of(stroke: &Stroke) -> StrokeEnd {
        StrokeEnd {
            largest_move_fraction: stroke.largest_move_fraction(),
            changed_runs: Vec::new(),
            carried: stroke.carried_at_end(),
            unpaired: stroke.unpaired(),
        }
    }

    /// Settles the pending work if its worker has finished, and starts the next queued undo
    /// or redo; true when something settled. The window calls this every frame while
    /// [`Self::is_busy`]: one settle a frame, so a run of queued undos never blocks it.
    pub fn poll_pending(&mut self) -> bool {
        let finished = self.pending.as_ref().is_some_and(Pending::is_finished);
        if finished {
            self.settle_one();
        }
        if self.spilling.as_ref().is_some_and(Job::is_finished) {
            self.settle_spill();
        }
        self.start_queued();
        self.start_owed_normals();
        finished
    }

    /// World vertices rewritten by the work settled since the last call (sorted runs): what
    /// the viewport must upload again.
    pub fn take_settled_runs(&mut self) -> Vec<Range<u32>> {
        // (an end's positions and its normals paid after cover the same vertices: once)
        super::geometry::union_of_runs(std::mem::take(&mut self.settled_runs))
    }

    /// What the undos and redos settled since the last call changed ([`Self::release_undo`],
    /// [`Self::release_redo`]; not [`Self::undo`], whose caller sees it at once).
    pub fn take_settled_turns(&mut self) -> TurnsSettled {
        std::mem::take(&mut self.settled_turns)
    }

    /// Waits for the pending work and settles it, does the queued undos and redos on this
    /// thread, and pays the normals owed: what every method that reads or writes the vertex
    /// sets calls first.
    fn settle_pending(&mut self) {
        self.settle_work(false);
        let runs = self.owed.pay_here(&mut self.document.geometry);
        self.release_held_runs(runs);
    }

    /// What a press (or a release) calls first: [`Self::settle_pending`], but a worker paying
    /// owed normals is stopped within a piece, and what it did not get to stays owed (the
    /// stroke that follows ends owing all of a far field's again, and a local one's end starts
    /// the worker again).
    fn settle_for_press(&mut self) {
        self.settle_work(true);
    }

    /// Settles the pending work, then does the queued turns here; with `stop`, a normals
    /// worker is stopped, not waited for (the normals an end or a turn settled here leaves
    /// stay owed either way: [`Self::poll_pending`] starts their worker).
    fn settle_work(&mut self, stop: bool) {
        loop {
            if stop && let Some(Pending::Normals(flag, _)) = &self.pending {
                owed_normals::stop(flag);
            }
            if self.pending.is_some() {
                self.settle_one();
            } else if let Some(turn) = self.queued.pop_front() {
                self.turn_noted(turn);
            } else {
                return;
            }
        }
    }

    /// Waits for the pending work, if any, and settles it.
    fn settle_one(&mut self) {
        match self.pending.take() {
            Some(Pending::End(job)) => self.apply_end(job.wait(), SpillAt::OnAWorker),
            Some(Pending::Turn(_, job)) => self.apply_turned(job.wait()),
            Some(Pending::Normals(_, job)) => {
                let runs = self.owed.settle(job.wait(), &mut self.document.geometry);
                self.release_held_runs(runs);
            }
            None => {}
        }
    }

    /// Starts a worker on the normals owed, where nothing else is pending and no stroke is
    /// in progress (a press would only stop it); pays them here where no thread can start.
    /// Only [`Self::poll_pending`] calls it: what settles the work first and then reads the
    /// sets must not find them taken out again.
    fn start_owed_normals(&mut self) {
        if self.owed.is_empty()
            || self.pending.is_some()
            || self.stroke.is_some()
            || self.mask_stroke.is_some()
        {
            return;
        }
        let flag = Arc::new(AtomicBool::new(false));
        let work = self
            .owed
            .take_out(&mut self.document.geometry, Arc::clone(&flag));
        match Job::spawn("kelvin-normals", work, Renormalling::run) {
            Ok(job) => self.pending = Some(Pending::Normals(flag, job)),
            Err(work) => {
                let runs = self.owed.settle(work.run(), &mut self.document.geometry);
                self.release_held_runs(runs);
            }
        }
    }

    /// Hands the viewport `runs` and the runs held for the normals owed; while normals are
    /// still owed (a press stopped their worker) the held ones go too, with the positions
    /// and the normals as they are (the rest follow when paid).
    fn release_held_runs(&mut self, runs: Vec<Range<u32>>) {
        self.settled_runs.extend(runs);
        self.settled_runs.append(&mut self.held_runs);
    }

    /// Puts an end's sets back, refits the BVH and records the undo step; the older steps'
    /// data that the step pushes to disk is written `spill`.
    fn apply_end(&mut self, ended: Ended, spill: SpillAt) {
        let Finished {
            step,
            runs,
            refit,
            normals_left,
            normals_redone,
            ..
        } = ended.settle(&mut self.document.geometry);
        let g = &self.document.geometry;
        self.bvh
            .follow(&g.world_positions, &g.world_triangles, refit);
        self.settle_spill();
        // (an empty step pushes nothing, so it moves nothing to disk)
        let ahead = (!step.is_empty())
            .then(|| self.history.spill_ahead())
            .flatten();
        self.history.push(step);
        if let Some(ahead) = ahead {
            let job = match spill {
                SpillAt::OnAWorker => Job::spawn("kelvin-spill", ahead, SpillAhead::run),
                SpillAt::Here => Err(ahead),
            };
            match job {
                Ok(job) => self.spilling = Some(job),
                Err(ahead) => self.history.spill_back(ahead.run()),
            }
        }
        self.owe_normals(&normals_left, &normals_redone, runs);
    }

    /// Notes what a settled end or turn did to the normals (those of `left` sets are owed,
    /// those of `redone` ones paid) and hands the viewport its `runs`, or holds them until
    /// the normals owed are paid, so that both come in one upload (a press shows them at
    /// once, see [`Self::release_held_runs`]).
    fn owe_normals(&mut self, left: &[usize], redone: &[usize], runs: Vec<Range<u32>>) {
        for &s in redone {
            self.owed.forgive(s);
        }
        for &s in left {
            self.owed.owe_all(&self.document.geometry, s);
        }
        if self.owed.is_empty() {
            // (with any held before, where this recomputed the normals owed)
            self.release_held_runs(runs);
        } else {
            self.held_runs.extend(runs);
        }
    }

    /// Whether older steps are being written to disk on a worker (see
    /// [`Self::poll_pending`], which puts them back once written; nothing waits for it but
    /// what reads or writes the history).
    pub fn is_writing_history(&self) -> bool {
        self.spilling.is_some()
    }

    /// Waits for the older steps being written to disk, if any, and puts them back in the
    /// history: before it is read (but for its lengths and state ids) or pushed to.
    fn settle_spill(&mut self) {
        if let Some(job) = self.spilling.take() {
            self.history.spill_back(job.wait());
        }
    }

    /// Whether there is a step to undo (counting the pending work and the queued turns: a
    /// released stroke's end will be one).
    pub fn can_undo(&self) -> bool {
        self.expected_lens().0 > 0
    }

    /// Whether there is a step to redo (a released stroke's end will clear them).
    pub fn can_redo(&self) -> bool {
        self.expected_lens().1 > 0
    }

    /// The undo and redo stacks' lengths once the pending work and the queued turns have
    /// settled (a step that cannot be read back aside).
    fn expected_lens(&self) -> (usize, usize) {
        let (mut undo, mut redo) = (self.history.undo_len(), self.history.redo_len());
        match &self.pending {
            Some(Pending::End(_)) => (undo, redo) = (undo + 1, 0),
            // the step is off its stack while it runs
            Some(Pending::Turn(Turn::Undo, _)) => redo += 1,
            Some(Pending::Turn(Turn::Redo, _)) => undo += 1,
            Some(Pending::Normals(..)) | None => {}
        }
        for turn in &self.queued {
            match turn {
                Turn::Undo if undo > 0 => (undo, redo) = (undo - 1, redo + 1),
                Turn::Redo if redo > 0 => (undo, redo) = (undo + 1, redo - 1),
                _ => {}
            }
        }
        (undo, redo)
    }

    /// Undoes the last stroke on this thread (settling the pending work first); false when
    /// there is nothing to undo.
    pub fn undo(&mut self) -> bool {
        self.end_stroke();
        self.end_mask_stroke();
        self.turn_here(Turn::Undo)
    }

    /// Redoes the last undone stroke on this thread; false when there is nothing to redo.
    pub fn redo(&mut self) -> bool {
        self.end_stroke();
        self.end_mask_stroke();
        self.turn_here(Turn::Redo)
    }

    /// Undoes the last step as a stroke's end is finished (see [`Self::release_stroke`]):
    /// the deltas, the normals and a spilled step's read-back run on a worker while the window
    /// draws the state before it; [`Self::poll_pending`] settles it (or whatever needs the
    /// mesh next: every method that reads or writes the vertex sets settles it first). Asked
    /// for while other work is pending, it is queued and starts once that has settled, so a
    /// run of Undo clicks never waits. A subdivision's step swaps the whole mesh at once, on
    /// this thread, when its turn comes. False when there will be nothing to undo.
    pub fn release_undo(&mut self) -> bool {
        self.release_turn(Turn::Undo)
    }

    /// Redoes the last undone step as [`Self::release_undo`] undoes; false when there will be
    /// nothing to redo.
    pub fn release_redo(&mut self) -> bool {
        self.release_turn(Turn::Redo)
    }

    fn release_turn(&mut self, turn: Turn) -> bool {
        // a stroke in progress is the newest step: its end goes ahead of the turn, on its
        // worker (nothing else is pending while a stroke is: beginning one settled it all)
        if self.stroke.is_some() {
            self.release_stroke();
        }
        if self.mask_stroke.is_some() {
            self.settle_pending();
            self.end_mask_stroke();
        }
        let (undo, redo) = self.expected_lens();
        let possible = match turn {
            Turn::Undo => undo > 0,
            Turn::Redo => redo > 0,
        };
        if possible {
            self.queued.push_back(turn);
            self.start_queued();
        }
        possible
    }

    /// Starts the queued turns while nothing is pending: on a worker, or here for a topology
    /// step (or where no thread can be started).
    fn start_queued(&mut self) {
        // a worker paying normals is stopped for a turn (as for a press): what it did not get
        // to stays owed, and is paid after the turns (their pieces are of the vertices as
        // they are; a set of another size after a subdivision's turn is owed them all)
        if let Some(Pending::Normals(flag, _)) = &self.pending
            && !self.queued.is_empty()
        {
            owed_normals::stop(flag);
        }
        while self.pending.is_none() {
            let Some(turn) = self.queued.pop_front() else {
                return;
            };
            self.settle_spill();
            if self.history.next_is_topology(turn) {
                self.turn_noted(turn);
                continue;
            }
            let Some(turning) = self.history.release(&mut self.document, turn) else {
                continue;
            };
            match Job::spawn("kelvin-undo", turning.leaving_far_normals(), Turning::run) {
                Ok(job) => self.pending = Some(Pending::Turn(turn, job)),
                Err(turning) => {
                    let turned = turning.run();
                    self.apply_turned(turned);
                }
            }
        }
    }

    /// A queued turn, done on this thread and noted for the window.
    fn turn_noted(&mut self, turn: Turn) {
        let triangles = self.document.geometry.world_triangles.len();
        if self.turn_here(turn) {
            self.settled_turns.add(None);
            self.settled_turns.topology |=
                self.document.geometry.world_triangles.len() != triangles;
        }
    }

    /// Undoes or redoes on this thread, the BVH following; false when there was nothing to do.
    fn turn_here(&mut self, turn: Turn) -> bool {
        self.settle_spill();
        if self.history.next_is_topology(turn) {
            // a subdivision's step swaps the whole state, normals and all, onto the other
            // stack: what is owed is paid first, or the state kept there would be stale
            let runs = self.owed.pay_here(&mut self.document.geometry);
            self.release_held_runs(runs);
        }
        let triangles = self.document.geometry.world_triangles.len();
        let done = match turn {
            Turn::Undo => self.history.undo(&mut self.document),
            Turn::Redo => self.history.redo(&mut self.document),
        };
        if done {
            self.after_history_step(triangles);
        }
        done
    }

    /// Settles a turn from a worker: its sets back, the BVH refit, the step on its new stack.
    fn apply_turned(&mut self, turned: Turned) {
        self.settle_spill();
        let settled = turned.settle(&mut self.history, &mut self.document);
        if settled.done {
            let g = &self.document.geometry;
            self.bvh
                .follow(&g.world_positions, &g.world_triangles, settled.refit);
            self.settled_turns.add(settled.far);
        }
        self.owe_normals(&settled.normals_left, &settled.normals_redone, settled.runs);
    }

    /// After an undo or redo: a topology change (the triangle count changed; subdivision
    /// always changes it) needs a new BVH and new mirror pairings, a stroke only a refit.
    fn after_history_step(&mut self, triangles_before: usize) {
        if self.document.geometry.world_triangles.len() == triangles_before {
            let g = &self.document.geometry;
            let refit = self.history.refit();
            self.bvh
                .follow(&g.world_positions, &g.world_triangles, refit);
        } else {
            self.topology_changed();
        }
    }

    fn topology_changed(&mut self) {
        // (the viewport uploads the whole new mesh; runs of the old one mean nothing there)
        self.held_runs.clear();
        let g = &self.document.geometry;
        self.bvh = Bvh::build(&g.world_positions, &g.world_triangles);
        self.pairings.clear();
    }

    /// Subdivides every vertex set `rounds` times (Loop; see [`super::refine`]) as one undo
    /// step; returns how many world vertices and triangles the mesh has now. The error says
    /// why it cannot (nothing changes then).
    pub fn subdivide(&mut self, rounds: u32) -> Result<(usize, usize), String> {
        self.subdivide_within(rounds, Reach::Whole)
    }

    /// Subdivides the triangles within `radius` of any of the world points `centers` (the
    /// brush and, with symmetry, its mirror images; red-green at the edge midpoints,
    /// conforming; see [`super::refine_local`]) `rounds` times, as one undo step; as
    /// [`Self::subdivide`] otherwise.
    pub fn subdivide_near(
        &mut self,
        centers: &[Vec3],
        radius: f32,
        rounds: u32,
    ) -> Result<(usize, usize), String> {
        if !(radius.is_finite() && radius > 0.0)
            || centers.is_empty()
            || !centers.iter().all(|c| c.is_finite())
        {
            return Err(format!(
                "the brush's reach ({radius} about {centers:?}) is not a ball to subdivide in"
            ));
        }
        let centers = centers.to_vec();
        self.subdivide_within(rounds, Reach::Near { centers, radius })
    }

    fn subdivide_within(&mut self, rounds: u32, reach: Reach) -> Result<(usize, usize), String> {
        self.end_stroke();
        self.end_mask_stroke();
        let mut after = self.document.subdivided_within(rounds, reach)?;
        self.document.swap_state(&mut after);
        let before = after;
        let bytes = before.bytes().max(self.document.snapshot_bytes());
        self.settle_spill();
        self.history.push_sized(
            Step {
                deltas: Vec::new(),
                masks: Vec::new(),
                topology: Some(Box::new(before)),
            },
            bytes,
        );
        self.topology_changed();
        let g = &self.document.geometry;
        Ok((g.world_positions.len(), g.world_triangles.len()))
    }

    /// Whether the mesh was subdivided (its topology is no longer the file's).
    pub fn is_subdivided(&self) -> bool {
        self.document.topology.is_some()
    }

    /// Whether there are edits since the last save (or the load).
    pub fn is_modified(&self) -> bool {
        self.is_stroking() || self.history.state_id() != self.saved_state
    }

    /// Marks the current state as saved.
    pub fn mark_saved(&mut self) {
        self.settle_pending();
        self.saved_state = self.history.state_id();
    }

    /// Marks the current state as not saved anywhere, though history is empty: a document
    /// that opens with edits its file does not have (a recovered sculpt).
    pub fn mark_unsaved(&mut self) {
        // history ids count up from 1 and never reach this one
        self.saved_state = u64::MAX;
    }
}

/// A grid of `n` × `n` vertices at heights i·j/100, as an OBJ read from memory (for unit
/// tests of the document's steps on a mesh larger than a few triangles).
#[cfg(test)]
pub(crate) fn grid_document(n: usize) -> Document {
    let mut text = String::new();
    for j in 0..n {
        for i in 0..n {
            text += &format!("v {i} {j} {}\n", (i * j) as f32 * 0.01);
        }
    }
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let a = j * n + i + 1;
            text += &format!(
                "f {a} {} {}\nf {a} {} {}\n",
                a + 1,
                a + n + 1,
                a + n + 1,
                a + n
            );
        }
    }
    let path = std::path::Path::new("grid.obj");
    Document::from_bytes(path, super::Format::Obj, text.into_bytes(), &mut |_| {}).unwrap()
}

/// A session on an octahedron read from OBJ text: closed, every triangle cullable, six
/// vertices (for unit tests of what drives a session).
#[cfg(test)]
pub(crate) fn octahedron() -> Session {
    let obj = "v 1 0 0\nv -1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 0 0 -1\n\
               f 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\nf 3 1 6\nf 2 3 6\nf 4 2 6\nf 1 4 6\n";
    let path = std::path::Path::new("octahedron.obj");
    let doc = Document::from_bytes(path, super::Format::Obj, obj.into(), &mut |_| {});
    Session::new(doc.expect("the OBJ parses"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::geometry::bits;
    use kelvinlets::{Falloff, Material};

    /// Everything an end or a turn writes, as bits.
    fn state(s: &Session) -> Vec<[u32; 3]> {
        let g = &s.document.geometry;
        [
            &g.world_positions[..],
            &g.world_normals,
            &g.sets[0].positions,
            &g.sets[0].normals,
        ]
        .iter()
        .flat_map(|a| a.iter().map(|&v| bits(v)))
        .collect()
    }

    fn settled(s: &mut Session) {
        while s.is_busy() {
            s.poll_pending();
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }

    /// A 60 × 60 grid, one mesh in place.
    fn grid() -> Session {
        Session::new(grid_document(60))
    }

    /// A stroke's end, its undo and its redo on workers (the far field's normals left to a
    /// worker of their own and paid after) leave the bits of the same done on this thread,
    /// and a reader still holding the world positions from before keeps them as they were.
    #[test]
    fn ends_and_turns_on_workers_leave_the_bits_of_here() {
        let (mut workers, mut here) = (grid(), grid());
        // a brush whose preview is a small part of the grid: its far field moves the rest
        let shape = BrushShape::new(1.5, Material::default(), Falloff::default()).unwrap();
        for s in [&mut workers, &mut here] {
            let pick = s
                .pick(Vec3::new(30.2, 30.1, 100.0), Vec3::NEG_Z)
                .expect("a hit");
            s.begin_stroke(pick, shape.clone()).unwrap();
            s.drag(Vec3::new(0.5, -0.2, 1.0)).unwrap();
        }
        let reader = Arc::clone(&workers.document.geometry.world_positions);
        let drawn = reader.to_vec();
        workers.release_stroke().expect("a stroke");
        settled(&mut workers);
        here.end_stroke().expect("a stroke");
        assert_eq!(state(&workers), state(&here), "the end");
        let loaded = grid();
        let moved = |s: &Session| s.document.geometry.sets[0].positions.clone();
        // the far field reached the grid's far corner: the end rewrote most of the mesh
        // beyond its preview, and so left the normals to their own worker
        assert_ne!(
            moved(&workers)[0],
            moved(&loaded)[0],
            "the far corner moved"
        );
        assert_eq!(*reader, drawn, "the reader's world positions");
        for turn in [Turn::Undo, Turn::Redo] {
            assert!(workers.release_turn(turn));
            settled(&mut workers);
            assert!(here.turn_here(turn));
            assert_eq!(state(&workers), state(&here), "{turn:?}");
        }
    }
}
