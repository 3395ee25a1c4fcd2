//! Undo and redo on a worker ([`Session::release_undo`]): they settle to the bits of the same
//! steps done in place, queue behind each other and behind a stroke's end, and whatever needs
//! the mesh settles them first.

use crate::strokes::{PLACED, shape, sphere_document};
use glam::{Mat4, Vec3};
use kelvin_sculpt::document::bvh::Bvh;
use kelvin_sculpt::document::field::{Integrator, Tool};
use kelvin_sculpt::document::history::{DEFAULT_BUDGET_BYTES, History, Spill};
use kelvin_sculpt::document::session::{Session, TurnsSettled};

/// A sphere of `n` × `n` vertices placed by `world_from_local` (scale 2.5 about
/// (0.5, −1, 3), or in place), in a session whose history spills every step but the two next
/// to the current state to a scratch folder of its own: a worker reads the older ones back.
fn session(n: usize, placed: bool, scratch: &std::path::Path) -> Session {
    let world_from_local = if placed { PLACED } else { Mat4::IDENTITY };
    let mut s = Session::new(sphere_document(n, world_from_local));
    s.history = History::spilling(
        DEFAULT_BUDGET_BYTES,
        Spill {
            dir: scratch.to_path_buf(),
            ram_bytes: 0,
            disk_bytes: 1 << 30,
        },
    );
    s
}

/// A folder of its own under the temp dir, removed when dropped.
struct Scratch(std::path::PathBuf);

impl Scratch {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("kelvin-it-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Rays from outside the mesh's bounds towards its middle, fanned.
fn rays(s: &Session) -> Vec<(Vec3, Vec3)> {
    let (lo, hi) = s.document.geometry.bounds().unwrap();
    let (middle, size) = ((lo + hi) * 0.5, (hi - lo).length());
    (0..60)
        .map(|k| {
            let a = k as f32 * 0.37;
            let origin = middle + Vec3::new(a.cos(), 0.4 * a.sin(), a.sin()) * size * 2.0;
            (
                origin,
                middle - origin + Vec3::Y * size * 0.02 * (k % 5) as f32,
            )
        })
        .collect()
}

/// Everything an undo or redo leaves behind, as bits: the set's positions, normals and mask,
/// the world copies, the picks (through the session's refit tree), the stacks' lengths and
/// the modified flag.
#[derive(Debug, PartialEq)]
struct State {
    bits: Vec<[u32; 3]>,
    mask: Vec<u32>,
    picks: Vec<Option<(u32, [u32; 3])>>,
    stacks: (usize, usize),
    modified: bool,
}

fn state(s: &Session) -> State {
    let g = &s.document.geometry;
    let set = &g.sets[0];
    let bits = set
        .positions
        .iter()
        .chain(&set.normals)
        .chain(g.world_positions.iter())
        .chain(&g.world_normals)
        .map(|p| p.to_array().map(f32::to_bits))
        .collect();
    let picks = rays(s)
        .into_iter()
        .map(|(o, d)| {
            s.pick(o, d)
                .map(|p| (p.hit.triangle, p.hit.point.to_array().map(f32::to_bits)))
        })
        .collect();
    State {
        bits,
        mask: set.mask.iter().map(|m| m.to_bits()).collect(),
        picks,
        stacks: (s.history.undo_len(), s.history.redo_len()),
        modified: s.is_modified(),
    }
}

/// The picks a tree built afresh on the current world copies gives: what a refit tree must
/// give too.
fn fresh_picks(s: &Session) -> Vec<Option<(u32, [u32; 3])>> {
    let g = &s.document.geometry;
    let bvh = Bvh::build(&g.world_positions, &g.world_triangles);
    rays(s)
        .into_iter()
        .map(|(o, d)| {
            bvh.raycast(&g.world_positions, &g.world_triangles, o, d, f32::INFINITY)
                .map(|h| (h.triangle, h.point.to_array().map(f32::to_bits)))
        })
        .collect()
}

/// Polls until nothing is pending or queued (a worker that never finishes fails the test
/// after a minute instead of hanging it).
fn settle(s: &mut Session) {
    let start = std::time::Instant::now();
    while s.is_busy() {
        s.poll_pending();
        assert!(start.elapsed().as_secs() < 60, "the work never settled");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
}

/// A stroke of a linear grab at world vertex `at`, ended in place: with `eps` large, its far
/// field moves every vertex (the dense normals path); under a mask, only the unmasked ones.
fn stroke(s: &mut Session, at: usize, eps: f64, d: Vec3) {
    let mut tool = Tool::grab(shape(eps, 0.0, 1.0));
    tool.integrator = Integrator::Linear;
    let center = s.document.geometry.world_positions[at];
    s.begin_tool_stroke(center, Some(0), tool, &[]).unwrap();
    s.drag(d).unwrap();
    s.end_stroke().unwrap();
}

/// Three steps on a sphere of several pieces of the deltas: a far-field stroke (every vertex
/// moves: every normal recomputed), a mask over all but a band, a stroke under it (a few
/// vertices move: a region's normals). Returns the states before and after each step.
fn three_steps(s: &mut Session) -> Vec<State> {
    let n = s.document.geometry.sets[0].positions.len();
    let mut states = vec![state(s)];
    stroke(s, n / 3, 0.4, Vec3::new(0.05, 0.2, -0.1));
    states.push(state(s));
    assert_eq!(s.history.undo_len(), 1, "the far-field stroke is a step");
    let band: Vec<f32> = (0..n)
        .map(|v| if (v / 400) % 10 == 3 { 0.0 } else { 1.0 })
        .collect();
    assert!(s.set_masks(vec![band]));
    states.push(state(s));
    stroke(s, n / 2, 0.4, Vec3::new(0.1, -0.1, 0.2));
    states.push(state(s));
    states
}

/// The set's vertices that moved by more than 2⁻¹⁶ of their largest coordinate from `a` to
/// `b` (what a turn lists as moved far), found from the states' bits.
fn far_moved(a: &State, b: &State) -> (Vec<u32>, usize) {
    let n = a.bits.len() / 4;
    let at = |s: &State, v: usize| Vec3::from_array(s.bits[v].map(f32::from_bits));
    let far = (0..n)
        .filter(|&v| {
            let (p, q) = (at(a, v), at(b, v));
            (q - p).abs().max_element() > p.abs().max_element() / 65536.0
        })
        .map(|v| v as u32)
        .collect();
    (far, n)
}

/// A settled turn's far runs against the vertices that moved far (`far_moved`; the one set is
/// the world at offset 0): none listed where they are a quarter of the set or more (the
/// viewport lays out anew), else runs that hold every one and begin and end on one.
fn check_far(runs: &Option<Vec<std::ops::Range<u32>>>, (far, n): &(Vec<u32>, usize)) {
    if far.len() >= n / 4 {
        assert_eq!(*runs, None, "{} of {n} moved far", far.len());
        return;
    }
    let runs = runs
        .as_ref()
        .expect("the far runs of a step that moved a few");
    let inside = |v: u32| runs.iter().any(|r| r.contains(&v));
    assert!(
        far.iter().all(|&v| inside(v)),
        "every far vertex is in a run"
    );
    for r in runs {
        assert!(far.binary_search(&r.start).is_ok() && far.binary_search(&(r.end - 1)).is_ok());
    }
}

/// A worker's undo and redo settle to the bits of the same steps in place and of the states
/// the steps were taken from, in place and placed (a refit of a region, and of the whole
/// tree), through steps read back from the scratch file: positions, normals, masks, world
/// copies, picks (the same as a fresh tree's), the stacks and the modified flag.
#[test]
fn a_worker_undo_and_redo_settle_to_the_bits_of_ones_in_place() {
    for placed in [false, true] {
        let dir = Scratch::new(if placed { "turns-placed" } else { "turns" });
        // 160,000 vertices: three pieces of the deltas
        let mut worker = session(400, placed, &dir.0);
        let states = three_steps(&mut worker);
        assert!(states[1].bits != states[0].bits && states[3].bits != states[2].bits);
        let moved = |a: &State, b: &State| {
            let n = a.bits.len() / 4;
            (0..n).filter(|&v| a.bits[v] != b.bits[v]).count()
        };
        let n = states[0].bits.len() / 4;
        assert!(
            moved(&states[0], &states[1]) > n / 2,
            "the far field moves most"
        );
        let sparse = moved(&states[2], &states[3]);
        assert!(
            0 < sparse && sparse < n / 4,
            "{sparse} of {n} move under the mask"
        );
        assert!(worker.history.disk_bytes() > 0, "older steps are on disk");
        let mut in_place = worker.clone();
        let mut expected_stacks = (3, 0);
        for back in (0..3).rev() {
            assert!(worker.release_undo());
            assert!(worker.is_busy() && worker.is_stroking() && worker.is_modified());
            settle(&mut worker);
            let turns: TurnsSettled = worker.take_settled_turns();
            assert_eq!((turns.steps, turns.topology), (1, false));
            check_far(&turns.far, &far_moved(&states[back + 1], &states[back]));
            assert!(in_place.undo());
            expected_stacks = (expected_stacks.0 - 1, expected_stacks.1 + 1);
            let got = state(&worker);
            assert_eq!(got, state(&in_place), "undone to {back}, placed {placed}");
            assert_eq!(got.bits, states[back].bits, "undone to {back}");
            assert_eq!(got.mask, states[back].mask);
            assert_eq!(got.picks, fresh_picks(&worker));
            assert_eq!(got.stacks, expected_stacks);
            assert_eq!(got.modified, back != 0);
        }
        assert!(!worker.release_undo() && !worker.can_undo());
        for (ahead, expected) in states.iter().enumerate().skip(1) {
            assert!(worker.release_redo());
            settle(&mut worker);
            let turns = worker.take_settled_turns();
            assert_eq!((turns.steps, turns.topology), (1, false));
            check_far(&turns.far, &far_moved(&states[ahead - 1], expected));
            assert!(in_place.redo());
            let got = state(&worker);
            assert_eq!(got, state(&in_place), "redone to {ahead}, placed {placed}");
            assert_eq!(got.bits, expected.bits, "redone to {ahead}");
            assert_eq!(got.mask, expected.mask);
            assert_eq!(got.picks, fresh_picks(&worker));
            assert!(got.modified);
        }
        assert!(!worker.can_redo());
    }
}

/// Undo clicks faster than the worker queue behind each other (the window never waits): the
/// buttons count what is queued, and they settle in order to the state the same clicks give
/// in place; a redo and an undo after them too.
#[test]
fn rapid_undos_and_redos_queue_and_settle_in_order() {
    let dir = Scratch::new("turns-rapid");
    let mut s = session(300, true, &dir.0);
    let states = three_steps(&mut s);
    let mut in_place = s.clone();
    assert!(s.release_undo() && s.release_undo());
    assert!(s.can_undo() && s.can_redo());
    assert!(s.release_undo());
    assert_eq!(
        s.history.redo_len(),
        0,
        "none settled yet: the second and third wait in the queue, not on this thread"
    );
    assert!(!s.can_undo() && s.can_redo(), "all three are on their way");
    assert!(!s.release_undo(), "nothing left to queue");
    assert!(s.release_redo() && s.release_redo() && s.release_undo());
    settle(&mut s);
    assert_eq!(s.take_settled_turns().steps, 6);
    for _ in 0..3 {
        in_place.undo();
    }
    in_place.redo();
    in_place.redo();
    in_place.undo();
    assert_eq!(state(&s), state(&in_place));
    assert_eq!(state(&s).bits, states[1].bits);
    assert_eq!(state(&s).stacks, (1, 2));
}

/// Whatever needs the mesh settles a pending undo first: a stroke begun at once, what an
/// export calls first (`end_stroke`, then `mark_saved`), a synchronous undo, and a copy of the
/// session (compare mode), which settles it into its own document to the same bits. An undo
/// asked for while a stroke's end is still on its worker undoes that stroke.
#[test]
fn whatever_needs_the_mesh_settles_a_pending_undo_first() {
    let dir = Scratch::new("turns-needs");
    let mut reference = session(300, false, &dir.0);
    let states = three_steps(&mut reference);

    // a stroke begun at once: the undo is settled, and the stroke is a new step after it
    let mut s = reference.clone();
    assert!(s.release_undo());
    let center = s.document.geometry.world_positions[1_000];
    s.begin_tool_stroke(center, Some(0), Tool::grab(shape(0.1, 0.5, 0.0)), &[])
        .unwrap();
    assert!(!s.is_busy(), "the undo settled before the stroke began");
    assert_eq!(state(&s).bits, states[2].bits);
    assert_eq!(s.history.redo_len(), 1);

    // an export's end_stroke and mark_saved
    let mut s = reference.clone();
    assert!(s.release_undo());
    assert!(s.end_stroke().is_none());
    assert!(!s.is_busy());
    assert_eq!(state(&s).bits, states[2].bits);
    s.mark_saved();
    assert!(!s.is_modified());

    // a synchronous undo after a pending one: both, in order
    let mut s = reference.clone();
    assert!(s.release_undo());
    assert!(s.undo());
    assert_eq!(state(&s).bits, states[1].bits);

    // a copy while the worker runs: both settle, each into its own document
    let mut s = reference.clone();
    assert!(s.release_undo());
    let mut copy = s.clone();
    assert!(copy.is_busy());
    copy.end_stroke();
    assert_eq!(state(&copy).bits, states[2].bits);
    assert!(copy.redo());
    assert_eq!(state(&copy).bits, states[3].bits);
    settle(&mut s);
    assert_eq!(
        state(&s).bits,
        states[2].bits,
        "the original's undo is its own"
    );
    assert_eq!(s.history.redo_len(), 1);

    // an undo while a stroke's end is still on its worker: it undoes that stroke
    let mut s = reference.clone();
    let mut tool = Tool::grab(shape(0.4, 0.0, 1.0));
    tool.integrator = Integrator::Linear;
    let center = s.document.geometry.world_positions[20_000];
    s.begin_tool_stroke(center, Some(0), tool, &[]).unwrap();
    s.drag(Vec3::new(0.0, 0.3, 0.1)).unwrap();
    let mut ended_in_place = s.clone();
    ended_in_place.end_stroke();
    s.release_stroke();
    assert!(s.is_ending() && s.can_undo() && !s.can_redo());
    assert!(s.release_undo());
    assert!(s.can_undo(), "the three steps before it");
    assert!(s.can_redo(), "the stroke will be on the redo stack");
    settle(&mut s);
    assert_eq!(state(&s).bits, states[3].bits, "the stroke undone");
    assert_eq!(state(&s).stacks, (3, 1));
    assert!(s.release_redo());
    settle(&mut s);
    assert_eq!(state(&s), state(&ended_in_place));
}
