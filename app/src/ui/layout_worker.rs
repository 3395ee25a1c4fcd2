//! The full layout of the mesh's triangles ([`TriangleOrder::layout`]) and the drop of their
//! back faces, on a worker once strokes have settled: at 10M vertices the two take hundreds
//! of milliseconds that the window must not wait for. Until the result lands, the strokes'
//! touched draws ([`crate::render::TouchedDraws`]) keep the picture right; the viewport drops
//! a result that something since has made stale (see `Viewport::push_uploads`).

use super::viewport::{FacingRequest, FrontFaces};
use crate::render::order::{Draw, TriangleOrder};
use glam::Vec3;
use rayon::prelude::*;
use std::sync::Arc;
use std::thread::JoinHandle;

/// Triangles and their draws, as [`TriangleOrder::layout`] lays them out.
pub type Layout = (Vec<[u32; 3]>, Vec<Draw>);

/// What the worker lays out from: copies, so that the window may go on sculpting meanwhile.
pub struct LayoutInput {
    /// The mesh's triangle order.
    pub order: Arc<TriangleOrder>,
    /// The world positions when the worker started.
    pub positions: Arc<Vec<Vec3>>,
    /// The world positions as loaded.
    pub rest: Arc<Vec<Vec3>>,
    /// The largest distance a vertex has moved from `rest` (see [`moved_from_rest`]).
    pub max_displacement: f32,
    /// The eye the back faces are dropped for.
    pub eye: Vec3,
    /// Every edge of the mesh, when the wireframe is shown.
    pub edges: Option<Arc<Vec<[u32; 2]>>>,
}

/// The worker's result: the new layout and its front faces for the eye it was given.
pub struct Relaid {
    /// The layout.
    pub layout: Arc<Layout>,
    /// Its triangles with the back faces dropped.
    pub front: FrontFaces,
}

/// Per world vertex: whether it moved from where it was loaded by more than the fraction
/// `fold_tolerance` of `max_displacement`, the largest move so far. Such a vertex may sit in a
/// fold an earlier stroke made, so its triangles stay two-sided.
pub fn moved_from_rest(
    positions: &[Vec3],
    rest: &[Vec3],
    max_displacement: f32,
    fold_tolerance: f32,
) -> Vec<bool> {
    let moved = (fold_tolerance * max_displacement).powi(2);
    positions
        .par_iter()
        .enumerate()
        .map(|(v, p)| rest.get(v).is_none_or(|r| r.distance_squared(*p) > moved))
        .collect()
}

/// Lays out and drops back faces on this thread (the worker's work; `parallel` as for
/// [`FacingRequest::run`]).
pub fn relay(input: LayoutInput, parallel: bool) -> Relaid {
    let tolerance = crate::document::stroke::FOLD_TOLERANCE as f32;
    let touched = moved_from_rest(
        &input.positions,
        &input.rest,
        input.max_displacement,
        tolerance,
    );
    let layout = Arc::new(input.order.layout(&touched));
    drop(touched);
    let front = FacingRequest::new(Arc::clone(&layout), input.eye, input.edges)
        .run(&input.positions, parallel);
    Relaid { layout, front }
}

/// A layout running on its worker.
pub struct LayoutWorker {
    worker: JoinHandle<Relaid>,
    /// The strokes it takes in: every one the viewport had counted when it started.
    pub strokes: u64,
    /// The viewport's layout epoch when it started: a result from an older one is stale.
    pub epoch: u64,
}

impl LayoutWorker {
    /// Starts laying out `input` on a worker; `None` where no thread could be started (the
    /// touched draws then stay until a layout on the UI thread).
    pub fn spawn(input: LayoutInput, strokes: u64, epoch: u64) -> Option<Self> {
        let worker = std::thread::Builder::new()
            .name("kelvin-layout".into())
            // one thread: the rasteriser and the next stroke's updates want the other cores
            .spawn(move || relay(input, false))
            .ok()?;
        Some(Self {
            worker,
            strokes,
            epoch,
        })
    }

    /// Whether the result is ready (taking it would not block).
    pub fn is_finished(&self) -> bool {
        self.worker.is_finished()
    }

    /// Waits for the result; `None` if the worker panicked (the viewport lays out anew).
    pub fn wait(self) -> Option<Relaid> {
        self.worker.join().ok()
    }
}
