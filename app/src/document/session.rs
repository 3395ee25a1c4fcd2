//! A document being sculpted: the document, its picking BVH, its undo history and the stroke in
//! progress. This is the whole surface the GUI drives; it has no GUI dependency itself.

use super::Document;
use super::bvh::{Bvh, Hit};
use super::field::{Load, Tool};
use super::history::History;
use super::stroke::{Finished, Stroke};
use glam::Vec3;
use kelvinlets::{BrushShape, ParamError};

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
    /// [`Stroke::finish`]), as sorted runs: what the viewport must upload again.
    pub changed_runs: Vec<std::ops::Range<u32>>,
    /// The points the stroke carried (the pins), where it took them.
    pub carried: Vec<Vec3>,
}

/// See the module docs.
#[derive(Debug)]
pub struct Session {
    /// The open file.
    pub document: Document,
    /// Picking structure over the world triangles (refit after each change).
    pub bvh: Bvh,
    /// Undo and redo.
    pub history: History,
    stroke: Option<Stroke>,
    saved_state: u64,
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
        let instance = *g.triangle_instance.get(hit.triangle as usize)? as usize;
        Some(Pick { hit, instance })
    }

    /// Starts a linear grab at a picked point (ends any stroke in progress first).
    pub fn begin_stroke(&mut self, at: Pick, shape: BrushShape) -> Result<(), ParamError> {
        self.end_stroke();
        self.stroke = Some(Stroke::begin(
            &self.document.geometry,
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
        self.end_stroke();
        let mut centers = vec![at];
        centers.extend(pins.iter().filter(|&&p| p != at));
        self.stroke = Some(Stroke::start(
            &self.document.geometry,
            tool,
            centers,
            instance,
            pins.to_vec(),
        )?);
        Ok(())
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
    pub fn stroke_runs(&self) -> Option<&[std::ops::Range<u32>]> {
        self.stroke.as_ref().map(Stroke::world_runs)
    }

    /// The world vertices the stroke in progress can fold (see [`Stroke::fold_runs`]).
    pub fn stroke_fold_runs(&self) -> Option<&[std::ops::Range<u32>]> {
        self.stroke.as_ref().map(Stroke::fold_runs)
    }

    /// Whether a stroke is in progress.
    pub fn is_stroking(&self) -> bool {
        self.stroke.is_some()
    }

    /// Ends the stroke in progress: evaluates it exactly on every vertex, refits the BVH and
    /// records one undo step. `None` when no stroke was in progress.
    pub fn end_stroke(&mut self) -> Option<StrokeEnd> {
        let stroke = self.stroke.take()?;
        let largest_move_fraction = stroke.largest_move_fraction();
        let Finished {
            step,
            runs: changed_runs,
            carried,
        } = stroke.finish_all(&mut self.document.geometry);
        let g = &self.document.geometry;
        self.bvh.refit(&g.world_positions, &g.world_triangles);
        self.history.push(step);
        Some(StrokeEnd {
            largest_move_fraction,
            changed_runs,
            carried,
        })
    }

    /// Undoes the last stroke; false when there is nothing to undo.
    pub fn undo(&mut self) -> bool {
        self.end_stroke();
        let done = self.history.undo(&mut self.document.geometry);
        if done {
            self.refit();
        }
        done
    }

    /// Redoes the last undone stroke; false when there is nothing to redo.
    pub fn redo(&mut self) -> bool {
        self.end_stroke();
        let done = self.history.redo(&mut self.document.geometry);
        if done {
            self.refit();
        }
        done
    }

    fn refit(&mut self) {
        let g = &self.document.geometry;
        self.bvh.refit(&g.world_positions, &g.world_triangles);
    }

    /// Whether there are edits since the last save (or the load).
    pub fn is_modified(&self) -> bool {
        self.stroke.is_some() || self.history.state_id() != self.saved_state
    }

    /// Marks the current state as saved.
    pub fn mark_saved(&mut self) {
        self.saved_state = self.history.state_id();
    }

    /// Marks the current state as not saved anywhere, though history is empty: a document
    /// that opens with edits its file does not have (a recovered sculpt).
    pub fn mark_unsaved(&mut self) {
        // history ids count up from 1 and never reach this one
        self.saved_state = u64::MAX;
    }
}
