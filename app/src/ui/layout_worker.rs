//! The full layout of the mesh's triangles ([`TriangleOrder::layout`]) and the drop of their
//! back faces, on a worker once strokes have settled: at 10M vertices the two take hundreds
//! of milliseconds that the window must not wait for. Until the result lands, the strokes'
//! touched draws ([`crate::render::TouchedDraws`]) keep the picture right; the viewport drops
//! a result that something since has made stale (see `Viewport::push_uploads`).
//!
//! The worker reads the geometry's own world positions (shared, not copied: 120 MB at 10M
//! vertices); whatever is about to move a vertex first tells it to let go
//! ([`LayoutWorker::let_go`]), which it does within a slice of its work, and its result is
//! then dropped (the next settled moment lays out again).

use super::viewport::{FacingRequest, FrontFaces};
use crate::document::shared::SharedArray;
use crate::render::facing;
use crate::render::order::{Draw, TriangleOrder};
use glam::Vec3;
use rayon::prelude::*;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Triangles and their draws, as [`TriangleOrder::layout`] lays them out.
pub type Layout = (Vec<[u32; 3]>, Vec<Draw>);

/// Vertices (or triangles) the worker handles between two looks at whether to let go: well
/// under a millisecond of its work.
const SLICE: usize = 1 << 16;

/// The longest [`LayoutWorker::let_go`] waits for the worker to finish its slice; past it,
/// the first write copies the positions instead (correct, only slower).
const LET_GO_WAIT: Duration = Duration::from_millis(100);

/// What the worker lays out from: the geometry's arrays, shared, so that the window may draw
/// meanwhile.
pub struct LayoutInput {
    /// The mesh's triangle order.
    pub order: Arc<TriangleOrder>,
    /// The world positions (the geometry's own: nothing writes them until the worker let go).
    pub positions: Arc<Vec<Vec3>>,
    /// The world positions as loaded.
    pub rest: SharedArray<Vec3>,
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

/// [`moved_from_rest`] into `out` on this thread, a [`SLICE`] at a time while `go_on` says so
/// (false once it says no).
fn moved_from_rest_while(
    positions: &[Vec3],
    rest: &[Vec3],
    max_displacement: f32,
    fold_tolerance: f32,
    go_on: &dyn Fn() -> bool,
    out: &mut Vec<bool>,
) -> bool {
    let moved = (fold_tolerance * max_displacement).powi(2);
    out.clear();
    out.reserve(positions.len());
    for (k, slice) in positions.chunks(SLICE).enumerate() {
        if !go_on() {
            return false;
        }
        let first = k * SLICE;
        out.extend(slice.iter().enumerate().map(|(i, p)| {
            rest.get(first + i)
                .is_none_or(|r| r.distance_squared(*p) > moved)
        }));
    }
    true
}

/// Lays out and drops back faces on this thread (the worker's work; `parallel` as for
/// [`FacingRequest::run`]); `None` once `go_on` says to stop, checked every [`SLICE`].
/// `let_go` is called as soon as the positions are dropped, before anything it made is freed
/// (unmapping a stopped layout of 10M vertices takes ~10 ms that a press need not wait for).
pub fn relay(
    input: LayoutInput,
    parallel: bool,
    go_on: &dyn Fn() -> bool,
    let_go: &dyn Fn(),
) -> Option<Relaid> {
    let LayoutInput {
        order,
        positions,
        rest,
        max_displacement,
        eye,
        edges,
    } = input;
    let tolerance = crate::document::stroke::FOLD_TOLERANCE as f32;
    let (mut touched, mut laid, mut front) = (Vec::new(), Layout::default(), Layout::default());
    let mut work = || {
        if !moved_from_rest_while(
            &positions,
            &rest,
            max_displacement,
            tolerance,
            go_on,
            &mut touched,
        ) || !order.layout_while(&touched, go_on, &mut laid)
        {
            return false;
        }
        touched = Vec::new();
        facing::drop_back_faces_while(
            &positions, &laid.0, &laid.1, eye, parallel, go_on, &mut front,
        )
    };
    let done = work();
    let n = positions.len();
    drop(positions);
    let_go();
    if !done {
        return None;
    }
    let layout = Arc::new(laid);
    let (triangles, draws) = front;
    let front = FacingRequest::new(Arc::clone(&layout), eye, edges)
        .with_front(n, triangles, draws, parallel);
    Some(Relaid { layout, front })
}

/// A layout running on its worker.
pub struct LayoutWorker {
    worker: Option<JoinHandle<Option<Relaid>>>,
    /// Set to make the worker stop and let go of the positions.
    stop: Arc<AtomicBool>,
    /// Set by the worker once it holds the positions no more.
    released: Arc<AtomicBool>,
    /// The strokes it takes in: every one the viewport had counted when it started.
    pub strokes: u64,
    /// The viewport's layout epoch when it started: a result from an older one is stale.
    pub epoch: u64,
}

impl LayoutWorker {
    /// Starts laying out `input` on a worker; `None` where no thread could be started (the
    /// touched draws then stay until a layout on the UI thread).
    pub fn spawn(input: LayoutInput, strokes: u64, epoch: u64) -> Option<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let released = Arc::new(AtomicBool::new(false));
        let (stop_here, released_here) = (Arc::clone(&stop), Arc::clone(&released));
        let worker = std::thread::Builder::new()
            .name("kelvin-layout".into())
            // one thread: the rasteriser and the next stroke's updates want the other cores.
            // Its freed temporaries stay resident in its allocator arena (~20 MB at 1M
            // vertices; at 10M they are mapped and given back); a trim after each layout was
            // measured and dropped: the next press faulted those pages back in (1M: stroke
            // begin 3.5 -> 10 ms), and a trim while a stroke begins locks its allocations
            .spawn(move || {
                relay(
                    input,
                    false,
                    &|| !stop_here.load(Ordering::Relaxed),
                    &|| released_here.store(true, Ordering::Release),
                )
            })
            .ok()?;
        Some(Self {
            worker: Some(worker),
            stop,
            released,
            strokes,
            epoch,
        })
    }

    /// Whether the result is ready (taking it would not block).
    pub fn is_finished(&self) -> bool {
        self.worker.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// Waits for the result; `None` if the worker panicked or was told to let go.
    pub fn wait(mut self) -> Option<Relaid> {
        self.worker.take()?.join().ok().flatten()
    }

    /// Stops the worker and waits (a slice of its work, at most [`LET_GO_WAIT`]) until it no
    /// longer holds the positions, so that the write about to come need not copy them.
    pub fn let_go(self) {
        self.stop.store(true, Ordering::Relaxed);
        let asked = Instant::now();
        while !self.released.load(Ordering::Acquire)
            && !self.is_finished()
            && asked.elapsed() < LET_GO_WAIT
        {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

impl Drop for LayoutWorker {
    /// A worker dropped unfinished (its result stale) stops rather than hold the positions.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::facing::drop_back_faces;
    use std::sync::atomic::AtomicUsize;

    /// Spot, its order, and half its vertices moved a little off where they were loaded
    /// (so that some triangles are touched and some culled).
    fn spot_input() -> LayoutInput {
        let doc = crate::document::builtin::spot().expect("built in");
        let g = &doc.geometry;
        let order = Arc::new(TriangleOrder::new(
            &g.world_positions,
            &g.world_triangles,
            &g.triangle_surface,
        ));
        let rest = g.world_original();
        let positions: Vec<Vec3> = rest
            .iter()
            .enumerate()
            .map(|(v, &p)| if v % 2 == 0 { p + Vec3::X * 0.01 } else { p })
            .collect();
        LayoutInput {
            order,
            positions: Arc::new(positions),
            rest,
            max_displacement: 0.01,
            eye: Vec3::new(0.0, 0.5, 3.0),
            edges: None,
        }
    }

    #[test]
    fn the_worker_lays_out_as_the_ui_thread_does() {
        let input = spot_input();
        let (order, positions, eye) = (
            Arc::clone(&input.order),
            Arc::clone(&input.positions),
            input.eye,
        );
        let touched = moved_from_rest(
            &positions,
            &input.rest,
            input.max_displacement,
            crate::document::stroke::FOLD_TOLERANCE as f32,
        );
        assert!(touched.iter().any(|&t| t) && touched.iter().any(|&t| !t));
        let relaid = relay(input, false, &|| true, &|| {}).expect("not stopped");
        let layout = order.layout(&touched);
        assert!(*relaid.layout == layout);
        assert!(layout.1.iter().any(|d| d.culled) && layout.1.iter().any(|d| !d.culled));
        let (front, draws) = drop_back_faces(&positions, &layout.0, &layout.1, eye, true);
        assert!(front.len() < layout.0.len(), "some back faces dropped");
        assert!(relaid.front.triangles == front && relaid.front.draws == draws);
        assert_eq!(Arc::strong_count(&positions), 1, "the worker let go");
    }

    #[test]
    fn told_to_stop_at_any_look_the_worker_stops_and_lets_go() {
        let looks = AtomicUsize::new(0);
        relay(
            spot_input(),
            false,
            &|| {
                looks.fetch_add(1, Ordering::Relaxed);
                true
            },
            &|| {},
        )
        .expect("not stopped");
        let looks = looks.into_inner();
        assert!(
            looks > 3,
            "it looks between its phases and slices ({looks})"
        );
        for stop_at in 0..looks {
            let input = spot_input();
            let positions = Arc::clone(&input.positions);
            let seen = AtomicUsize::new(0);
            let let_go = AtomicUsize::new(0);
            let relaid = relay(
                input,
                false,
                &|| seen.fetch_add(1, Ordering::Relaxed) < stop_at,
                &|| {
                    // the positions are let go of before anything else
                    assert_eq!(Arc::strong_count(&positions), 1);
                    let_go.fetch_add(1, Ordering::Relaxed);
                },
            );
            assert!(relaid.is_none(), "stopped at look {stop_at}");
            assert_eq!(let_go.into_inner(), 1, "told once that it let go");
            assert_eq!(seen.into_inner(), stop_at + 1, "no look after the no");
            assert_eq!(Arc::strong_count(&positions), 1);
        }
    }

    #[test]
    fn a_worker_let_go_holds_no_positions() {
        let input = spot_input();
        let positions = Arc::clone(&input.positions);
        let worker = LayoutWorker::spawn(input, 1, 0).expect("a thread");
        worker.let_go();
        assert_eq!(Arc::strong_count(&positions), 1);
    }
}
