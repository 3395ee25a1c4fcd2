//! `kelvin-sculpt bench --mesh FILE` (or a generated 1M-vertex sphere): the document pipeline's
//! medians: import, BVH build, pick, the stroke's begin (the vertices it may move, through the
//! picking tree as the window finds them, and by a scan), its start (the window's touched
//! draws, once a stroke, and the full layout and back faces that an undo of most of the mesh
//! still waits for), one stroke update at the `--reach` fraction, the copy of the vertex runs the window
//! uploads after it, stroke end, the layout after it (on its worker, reading the geometry's
//! positions; and what a press while it runs waits for it to let go of them), export.

use crate::document::bvh::Bvh;
use crate::document::field::{Integrator, Tool};
use crate::document::history::{History, SpillAhead, Turn, Turning};
use crate::document::job::Job;
use crate::document::owed_normals::{self, OwedNormals, Renormalling};
use crate::document::stroke::{CULL_TOLERANCE, Ending, FOLD_TOLERANCE, Stroke};
use crate::document::symmetry::{MirrorCenter, PairingCache, Symmetry, Wanted};
use crate::document::{Document, Geometry};
use crate::render::MeshUpload;
use crate::render::facing::drop_back_faces;
use crate::render::order::TriangleOrder;
use crate::render::touched::TouchedSince;
use crate::ui::layout_worker::{LayoutInput, LayoutWorker, moved_from_rest, relay};
use anyhow::{Context, Result};
use glam::Vec3;
use kelvinlets::{BrushShape, Falloff, Material};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// How long the bench waits for a layout worker that did not let go of the positions within
/// the window's own wait, before it gives up.
const LATE_LET_GO: std::time::Duration = std::time::Duration::from_secs(30);

/// One direction's times: the whole turn, what the UI thread waits for, what its worker does.
#[derive(Default)]
struct Turns {
    whole: Vec<f64>,
    waits: Vec<f64>,
    workers: Vec<f64>,
}

/// The largest distance a world vertex moved from where it was loaded.
fn max_displacement(g: &Geometry) -> f32 {
    g.world_positions
        .iter()
        .zip(g.world_original().iter())
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f32::max)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time_ms(f: impl FnOnce()) -> f64 {
    let t = Instant::now();
    f();
    t.elapsed().as_secs_f64() * 1e3
}

/// Writes a UV sphere of about `vertices` vertices as a GLB (float32 positions, u32 indices).
pub fn write_sphere_glb(path: &Path, vertices: usize) -> Result<()> {
    let n = ((vertices as f64).sqrt() as usize).max(3);
    let (rings, segments) = (n, n);
    let mut positions = Vec::with_capacity(rings * segments);
    for i in 0..rings {
        let theta = std::f32::consts::PI * (i as f32 + 0.5) / rings as f32;
        for j in 0..segments {
            let phi = std::f32::consts::TAU * j as f32 / segments as f32;
            positions.push(Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            ));
        }
    }
    let mut indices: Vec<u32> = Vec::with_capacity(rings * segments * 6);
    for i in 0..rings - 1 {
        for j in 0..segments {
            let a = (i * segments + j) as u32;
            let b = (i * segments + (j + 1) % segments) as u32;
            let (c, d) = (a + segments as u32, b + segments as u32);
            indices.extend_from_slice(&[a, c, b, b, c, d]);
        }
    }
    let mut bin: Vec<u8> = Vec::with_capacity(positions.len() * 12 + indices.len() * 4);
    for p in &positions {
        for x in p.to_array() {
            bin.extend_from_slice(&x.to_le_bytes());
        }
    }
    let index_offset = bin.len();
    for i in &indices {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    let json = serde_json::json!({
        "asset": { "version": "2.0", "generator": "kelvin-sculpt bench" },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": [{ "mesh": 0 }],
        "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 }, "indices": 1 }] }],
        "buffers": [{ "byteLength": bin.len() }],
        "bufferViews": [
            { "buffer": 0, "byteOffset": 0, "byteLength": index_offset, "target": 34962 },
            { "buffer": 0, "byteOffset": index_offset, "byteLength": bin.len() - index_offset, "target": 34963 }
        ],
        "accessors": [
            { "bufferView": 0, "componentType": 5126, "count": positions.len(), "type": "VEC3",
              "min": [-1.0, -1.0, -1.0], "max": [1.0, 1.0, 1.0] },
            { "bufferView": 1, "componentType": 5125, "count": indices.len(), "type": "SCALAR" }
        ]
    });
    let bytes = crate::document::gltf::glb_bytes(&json, &bin).map_err(anyhow::Error::msg)?;
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// A temporary folder, removed with what is in it when dropped: on every way out of the
/// benchmark, a failed load included.
struct ScratchDir(PathBuf);

impl ScratchDir {
    fn new() -> Result<Self> {
        let dir = std::env::temp_dir().join(format!("kelvin-bench-{}", std::process::id()));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Self(dir))
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The process's peak resident memory so far, in bytes (Linux `VmHWM`; `None` elsewhere).
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// The process's resident memory now, in bytes (Linux `VmRSS`; `None` elsewhere).
fn rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// `--memory-phases`: each phase's own peak, the peak (`VmHWM`) reset before it by writing 5
/// to `/proc/self/clear_refs`; the run's peak is then the largest of them.
struct PhasePeaks {
    on: bool,
    largest: u64,
}

impl PhasePeaks {
    fn begin(&self) {
        if self.on {
            let _ = std::fs::write("/proc/self/clear_refs", "5");
        }
    }

    fn end(&mut self, phase: &str) {
        if !self.on {
            return;
        }
        let (peak, now) = (peak_rss_bytes().unwrap_or(0), rss_bytes().unwrap_or(0));
        self.largest = self.largest.max(peak);
        let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
        eprintln!(
            "memory: {phase:<28} peak {:>9.1} MiB, resident after {:>9.1} MiB",
            mib(peak),
            mib(now)
        );
    }

    /// The run's peak: the largest phase peak when the peak was reset between them.
    fn peak(&self) -> Option<u64> {
        let hwm = peak_rss_bytes();
        if self.on {
            hwm.map(|h| h.max(self.largest))
        } else {
            hwm
        }
    }
}

/// Runs the pipeline benchmark with a stroke that reaches the fraction `reach` of the
/// vertices, and prints a table (or with `json`, one object per step).
pub fn run(
    mesh: Option<&Path>,
    vertices: usize,
    reach: f64,
    json: bool,
    memory_phases: bool,
    out: &mut impl Write,
) -> Result<()> {
    let mut phases = PhasePeaks {
        on: memory_phases,
        largest: 0,
    };
    let scratch_dir = ScratchDir::new()?;
    let scratch = &scratch_dir.0;
    let path: PathBuf = match mesh {
        Some(p) if p.as_os_str() == "builtin" => {
            let p = scratch.join("spot.obj");
            crate::document::builtin::spot()?.save(&p, true)?;
            p
        }
        Some(p) => p.to_path_buf(),
        None => {
            let p = scratch.join("sphere.glb");
            write_sphere_glb(&p, vertices)?;
            p
        }
    };
    let mut import = Vec::new();
    let mut doc = None;
    for _ in 0..3 {
        // the last load let go first: the window holds one document, not two
        drop(doc.take());
        let mut loaded = None;
        phases.begin();
        import.push(time_ms(|| {
            loaded = Some(Document::open(&path, &mut |_| {}))
        }));
        doc = Some(loaded.context("loaded")??);
        phases.end("import");
    }
    let mut doc = doc.context("loaded")?;
    let g = &mut doc.geometry;
    let mut build = Vec::new();
    let mut bvh = None;
    for _ in 0..5 {
        phases.begin();
        build.push(time_ms(|| {
            bvh = Some(Bvh::build(&g.world_positions, &g.world_triangles))
        }));
        phases.end("bvh build");
    }
    let mut bvh = bvh.context("built")?;
    let (lo, hi) = g.bounds().context("the mesh has no extent")?;
    let center = (lo + hi) * 0.5;
    let size = (hi - lo).length();
    // rays from outside towards the middle, fanned a little
    let mut picks = Vec::new();
    let mut hit = None;
    for k in 0..200 {
        let a = k as f32 * 0.031;
        let origin = center + Vec3::new(a.cos(), 0.3 * a.sin(), a.sin()) * size * 2.0;
        let dir = center - origin + Vec3::new(0.0, size * 0.01 * (k % 7) as f32, 0.0);
        picks.push(time_ms(|| {
            hit = bvh.raycast(
                &g.world_positions,
                &g.world_triangles,
                origin,
                dir,
                f32::INFINITY,
            )
        }));
    }
    let grab = hit.map(|h| h.point).unwrap_or(hi);
    // ε so that the influence radius holds about 10% of the vertices
    let unit = BrushShape::new(1.0, Material::default(), Falloff::default())?;
    let reach_per_eps = unit.influence_radius(CULL_TOLERANCE)?;
    let mut dists: Vec<f32> = g
        .world_positions
        .iter()
        .map(|p| (*p - grab).length())
        .collect();
    let tenth = ((dists.len() as f64 * reach) as usize).min(dists.len() - 1);
    dists.select_nth_unstable_by(tenth, f32::total_cmp);
    // a little beyond that vertex, so that it and any at the same distance (a box's corners
    // around a picked face centre) are inside, even on a mesh of a few dozen vertices
    let eps = dists[tenth] as f64 * 1.01 / reach_per_eps;
    let shape = BrushShape::new(eps, Material::default(), Falloff::default())?;
    let (mut updates, mut uploads, mut starts, mut frames, mut ends) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut end_waits, mut end_workers) = (Vec::new(), Vec::new());
    let (mut begins, mut scan_begins, mut full_layouts) = (Vec::new(), Vec::new(), Vec::new());
    let (mut let_gos, mut layout_workers) = (Vec::new(), Vec::new());
    let mut spill_workers = Vec::new();
    let (mut normals_workers, mut normals_settles) = (Vec::new(), Vec::new());
    let mut normals_presses = Vec::new();
    // the viewport's triangle order, seen from where the picks came from
    phases.begin();
    let mut order = None;
    let order_ms = time_ms(|| {
        order = Some(TriangleOrder::new(
            &g.world_positions,
            &g.world_triangles,
            &g.triangle_surface,
        ))
    });
    let order = Arc::new(order.context("ordered")?);
    phases.end("viewport triangle order");
    // as the viewport holds it: the vertex set's own loaded positions, not a copy
    let rest = g.world_original();
    let eye = center + Vec3::new(1.0, 0.3, 0.0) * size * 2.0;
    let mut history = History::default();
    let mut affected = 0;
    for s in 0..5 {
        phases.begin();
        // as the window begins one: the vertices it may move found through the picking tree
        let mut begun = None;
        begins.push(time_ms(|| {
            begun = Some(Stroke::begin_near(g, Some(&bvh), shape.clone(), grab, None))
        }));
        let mut stroke = begun.context("begun")??;
        // and by a scan of every vertex, as before: the same vertices
        let mut scanned = None;
        scan_begins.push(time_ms(|| {
            scanned = Some(Stroke::begin(g, shape.clone(), grab, None))
        }));
        let scanned = scanned.context("begun")??;
        anyhow::ensure!(
            scanned.world_runs() == stroke.world_runs()
                && scanned.fold_runs() == stroke.fold_runs()
                && scanned.num_affected() == stroke.num_affected(),
            "the tree's preview set differs from the scan's"
        );
        drop(scanned);
        affected = stroke.num_affected();
        // as the window does at a stroke's start: the triangles around every vertex the
        // stroke's updates rewrite (or that may fold) drawn two-sided beside the index data,
        // which stays as it is, its back faces dropped; they then stay right for the whole
        // drag (no pass per frame)
        let mut kept = 0;
        starts.push(time_ms(|| {
            let mut since = TouchedSince::default();
            since.set(1, stroke.world_triangles(g));
            kept = since.draws(&order, g, None).triangles.len();
        }));
        std::hint::black_box(kept);
        // what the press did before, and an undo or redo that moved most of the mesh still
        // does on the UI thread: the whole mesh laid out with those triangles two-sided, the
        // others' back faces dropped
        full_layouts.push(time_ms(|| {
            let mut touched = vec![false; g.world_positions.len()];
            for run in stroke.world_runs() {
                touched[run.start as usize..run.end as usize].fill(true);
            }
            let (triangles, draws) = order.layout(&touched);
            kept = drop_back_faces(&g.world_positions, &triangles, &draws, eye, true)
                .0
                .len();
        }));
        std::hint::black_box(kept);
        for k in 1..=6 {
            let d = Vec3::new(0.0, 0.01 * k as f32, 0.005 * s as f32) * size;
            let mut r = Ok(());
            let update = time_ms(|| r = stroke.update(g, d));
            r?;
            // what the window hands the GPU after each update: the rewritten vertex runs
            let mut bytes = 0;
            let upload = time_ms(|| bytes = MeshUpload::runs(g, stroke.world_runs()).num_bytes());
            std::hint::black_box(bytes);
            updates.push(update);
            uploads.push(upload);
            frames.push(update + upload);
        }
        // the window's end: the sets handed to a worker, the exact field there, then the
        // sets settled back on the UI thread with the refit and the history step; the older
        // steps that the new one pushes to disk are written after it, on a worker of their
        // own, and so are the far field's normals
        let mut ending = None;
        let release = time_ms(|| ending = Some(stroke.release(g).leaving_far_normals()));
        let mut ended = None;
        let worker = time_ms(|| ended = ending.map(Ending::run));
        let mut ahead = None;
        let mut owed = OwedNormals::default();
        let settle = time_ms(|| {
            if let Some(ended) = ended {
                let end = ended.settle(g);
                bvh.follow(&g.world_positions, &g.world_triangles, end.refit);
                ahead = history.spill_ahead();
                history.push(end.step);
                for s in end.normals_left {
                    owed.owe_all(g, s);
                }
            }
        });
        let mut spilled = None;
        spill_workers.push(time_ms(|| spilled = ahead.map(SpillAhead::run)));
        if let Some(spilled) = spilled {
            history.spill_back(spilled);
        }
        ends.push(release + worker + settle);
        end_waits.push(release + settle);
        end_workers.push(worker);
        // the normals left, on their worker, then settled (the world copies' normals), and
        // the same again stopped halfway by a press (what it waits for), the rest paid after
        if !owed.is_empty() {
            let work = owed.take_out(g, Arc::default());
            let mut paid = None;
            normals_workers.push(time_ms(|| paid = Some(work.run())));
            let paid = paid.context("paid")?;
            normals_settles.push(time_ms(|| drop(owed.settle(paid, g))));
            anyhow::ensure!(owed.is_empty(), "normals left owed unstopped");
            let half = normals_workers[normals_workers.len() - 1] / 2e3;
            for s in 0..g.sets.len() {
                owed.owe_all(g, s);
            }
            let stop = Arc::new(AtomicBool::new(false));
            let work = owed.take_out(g, Arc::clone(&stop));
            let job = Job::spawn("kelvin-normals", work, Renormalling::run)
                .map_err(|_| anyhow::anyhow!("no thread for the normals"))?;
            std::thread::sleep(std::time::Duration::from_secs_f64(half));
            normals_presses.push(time_ms(|| {
                owed_normals::stop(&stop);
                drop(owed.settle(job.wait(), g));
            }));
            drop(owed.pay_here(g));
        } else {
            // (an end that moved less than a quarter of the mesh left none: nothing to do)
            normals_workers.push(0.0);
            normals_settles.push(0.0);
            normals_presses.push(0.0);
        }
        // once the stroke settled, the window lays the whole mesh out again on a worker, which
        // reads the geometry's positions themselves (no copy)
        let max_displacement = max_displacement(g);
        let input = || LayoutInput {
            order: Arc::clone(&order),
            positions: Arc::clone(&g.world_positions),
            rest: rest.clone(),
            max_displacement,
            eye,
            edges: None,
        };
        let mut relaid = None;
        let relay_ms = time_ms(|| relaid = relay(input(), false, &|| true, &|| {}));
        layout_workers.push(relay_ms);
        anyhow::ensure!(relaid.is_some(), "the layout stopped unasked");
        drop(relaid);
        // and the next press, halfway through that layout: the UI thread waits for the
        // worker to let go of the positions, so that the stroke's first update need not copy
        // them
        let worker = LayoutWorker::spawn(input(), 0, 0).context("a layout worker")?;
        std::thread::sleep(std::time::Duration::from_secs_f64(relay_ms / 2e3));
        let_gos.push(time_ms(|| worker.let_go()));
        // where the host did not run the worker within the window's wait (seen on a busy
        // VM), the window's next write would have copied the positions: say so, and wait for
        // the worker here, so that the rows after this one measure no copy
        let late = Instant::now();
        while Arc::strong_count(&g.world_positions) > 1 && late.elapsed() < LATE_LET_GO {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        if late.elapsed().as_secs_f64() > 1e-3 {
            eprintln!(
                "note: the layout worker let go of the positions {:.0} ms after the window's \
                 wait ended (its next write would have copied them)",
                late.elapsed().as_secs_f64() * 1e3
            );
        }
        anyhow::ensure!(
            Arc::strong_count(&g.world_positions) == 1,
            "the layout worker still holds the positions {} s after letting go",
            LATE_LET_GO.as_secs()
        );
        phases.end("stroke");
    }
    // the same strokes mirrored across X, Y and Z, and through a mask over half the mesh
    let mut variants: Vec<(&str, f64, f64, usize)> = Vec::new();
    let mut pairing_ms = 0.0;
    let mut toggle_wait_ms = 0.0;
    for variant in ["plain", "mirrored X Y Z", "masked (half)"] {
        let mut tool = Tool::grab(shape.clone());
        tool.integrator = Integrator::Linear;
        let mut cache = PairingCache::default();
        if variant == "mirrored X Y Z" {
            tool.symmetry = Symmetry {
                axes: [true; 3],
                center: MirrorCenter::Origin,
            };
            // the pairing is found once per mesh, not per stroke: a row of its own
            let flips =
                crate::document::symmetry::flips_for(&tool.symmetry, &[&g.sets[0].original]);
            // as the window finds it when a mirror is toggled: asked for, then searched on a
            // worker while each frame looks whether it landed (the UI thread's longest call
            // is what the window froze for)
            phases.begin();
            let start = Instant::now();
            toggle_wait_ms = time_ms(|| {
                let wanted = (0..g.sets.len())
                    .map(|set| Wanted {
                        set,
                        original: g.sets[set].original.clone(),
                        flips: flips.clone(),
                    })
                    .collect();
                cache.request(wanted);
            });
            while cache.is_finding() {
                std::thread::sleep(std::time::Duration::from_millis(2));
                toggle_wait_ms = toggle_wait_ms.max(time_ms(|| {
                    cache.poll();
                }));
            }
            pairing_ms = start.elapsed().as_secs_f64() * 1e3;
            phases.end("pairing X Y Z");
        }
        for set in &mut g.sets {
            set.mask = if variant == "masked (half)" {
                set.positions
                    .iter()
                    .map(|p| f32::from(p.x < center.x) * 0.75)
                    .collect()
            } else {
                Vec::new()
            };
        }
        phases.begin();
        let (mut up, mut end) = (Vec::new(), Vec::new());
        let mut reached = 0;
        for s in 0..3 {
            let mut stroke = Stroke::start_with(
                g,
                Some(&bvh),
                tool.clone(),
                vec![grab],
                None,
                Vec::new(),
                &mut cache,
            )?;
            reached = stroke.num_affected();
            for k in 1..=6 {
                let d = Vec3::new(0.0, 0.01 * k as f32, 0.005 * s as f32) * size;
                let mut r = Ok(());
                up.push(time_ms(|| r = stroke.update(g, d)));
                r?;
            }
            end.push(time_ms(|| {
                let finished = stroke.finish_all(g);
                history.push(finished.step);
                bvh.follow(&g.world_positions, &g.world_triangles, finished.refit);
            }));
        }
        variants.push((variant, median(up), median(end), reached));
        phases.end(&format!("strokes, {variant}"));
    }
    for set in &mut g.sets {
        set.mask.clear();
    }
    // undo and redo of the last strokes, with the refit the session does after them, as the
    // window does them: the sets handed to a worker, the step applied there, then settled
    // back on the UI thread (the older steps come back from the scratch file), and the
    // viewport's two-sided draws of the triangles around what the step moved far (or, where
    // that is most of the mesh, the full layout and back faces, which it then waits for)
    phases.begin();
    let mut turns = [Turns::default(), Turns::default()];
    for (turn, times) in [Turn::Undo, Turn::Redo].into_iter().zip(&mut turns) {
        for _ in 0..3 {
            let mut turning = None;
            let release = time_ms(|| {
                turning = history
                    .release(&mut doc, turn)
                    .map(Turning::leaving_far_normals)
            });
            let mut turned = None;
            let worker = time_ms(|| turned = turning.map(Turning::run));
            let mut far = None;
            let mut owed = OwedNormals::default();
            let settle = time_ms(|| {
                if let Some(t) = turned {
                    let settled = t.settle(&mut history, &mut doc);
                    let g = &doc.geometry;
                    bvh.follow(&g.world_positions, &g.world_triangles, settled.refit);
                    far = Some(settled.far);
                    for s in settled.normals_left {
                        owed.owe_all(&doc.geometry, s);
                    }
                }
            });
            // the normals left, on their worker (untimed here: the stroke end's rows measure
            // that worker), before the viewport's layout, which reads no normals
            drop(owed.pay_here(&mut doc.geometry));
            let g = &doc.geometry;
            let mut kept = 0;
            let view = time_ms(|| match far.flatten() {
                Some(far) => {
                    let mut since = TouchedSince::default();
                    since.set(1, g.triangles_around(&far));
                    kept = since.draws(&order, g, None).triangles.len();
                }
                None => {
                    let touched = moved_from_rest(
                        &g.world_positions,
                        &rest,
                        max_displacement(g),
                        FOLD_TOLERANCE as f32,
                    );
                    let (triangles, draws) = order.layout(&touched);
                    kept = drop_back_faces(&g.world_positions, &triangles, &draws, eye, true)
                        .0
                        .len();
                }
            });
            std::hint::black_box(kept);
            times.whole.push(release + worker + settle + view);
            times.waits.push(release + settle + view);
            times.workers.push(worker);
        }
    }
    let [undos, redos] = turns;
    phases.end("undo and redo");
    let ext = path
        .extension()
        .map_or_else(|| "glb".into(), |e| e.to_string_lossy().into_owned());
    let mut export = Vec::new();
    for k in 0..3 {
        let target = scratch.join(format!("out{k}.{ext}"));
        let mut r = Ok(());
        phases.begin();
        export.push(time_ms(|| r = doc.save(&target, true).map(drop)));
        r?;
        phases.end("export");
    }
    let g = &doc.geometry;
    let steps = [
        ("import", median(import)),
        ("bvh build", median(build)),
        ("pick (one ray)", median(picks)),
        ("triangle order (once a mesh)", order_ms),
        ("stroke update (deform+normals)", median(updates)),
        ("upload runs (copy)", median(uploads)),
        ("stroke begin (region, tree)", median(begins)),
        ("stroke begin (region, scan)", median(scan_begins)),
        ("stroke start (touched draws)", median(starts)),
        ("full layout+faces (dense undo)", median(full_layouts)),
        ("frame CPU (update+upload)", median(frames)),
        ("stroke end (refit+history)", median(ends)),
        ("stroke end, UI thread waits", median(end_waits)),
        ("stroke end, on its worker", median(end_workers)),
        ("older steps to disk, on a worker", median(spill_workers)),
        ("normals after, on their worker", median(normals_workers)),
        ("normals after, UI thread waits", median(normals_settles)),
        ("press mid-normals, UI waits", median(normals_presses)),
        ("layout after, on its worker", median(layout_workers)),
        ("press mid-layout, UI waits", median(let_gos)),
        ("undo (+refit)", median(undos.whole)),
        ("undo, UI thread waits", median(undos.waits)),
        ("undo, on its worker", median(undos.workers)),
        ("redo (+refit)", median(redos.whole)),
        ("redo, UI thread waits", median(redos.waits)),
        ("redo, on its worker", median(redos.workers)),
        ("export", median(export)),
        ("pairing X Y Z (once a mesh)", pairing_ms),
        ("mirror toggled, UI thread waits", toggle_wait_ms),
    ];
    let peak = phases.peak();
    if json {
        for (name, v) in steps {
            writeln!(
                out,
                "{}",
                serde_json::json!({ "step": name, "ms_median": v })
            )?;
        }
        for &(name, update, end, reached) in &variants {
            let update = serde_json::json!({
                "step": format!("update, {name}"),
                "ms_median": update,
                "vertices_reached": reached,
            });
            writeln!(out, "{update}")?;
            let end = serde_json::json!({ "step": format!("end, {name}"), "ms_median": end });
            writeln!(out, "{end}")?;
        }
        if let Some(bytes) = peak {
            writeln!(
                out,
                "{}",
                serde_json::json!({ "step": "peak_rss", "bytes": bytes })
            )?;
        }
        return Ok(());
    }
    writeln!(
        out,
        "{}: {} world vertices, {} triangles; stroke touches {affected} vertices ({:.1}%)",
        path.display(),
        g.num_world_vertices(),
        g.world_triangles.len(),
        100.0 * affected as f64 / g.num_world_vertices().max(1) as f64
    )?;
    writeln!(out, "{:<32} {:>10}", "step", "median ms")?;
    for (name, v) in steps {
        writeln!(out, "{name:<32} {v:>10.3}")?;
    }
    let (_, plain_update, plain_end, plain_reached) = variants[0];
    for &(name, update, end, reached) in &variants[1..] {
        writeln!(
            out,
            "{:<32} {update:>10.3}   ({:.2}x the plain stroke's {plain_update:.3}; {reached} \
             vertices reached, {plain_reached} plain)",
            format!("update, {name}"),
            update / plain_update
        )?;
        writeln!(
            out,
            "{:<32} {end:>10.3}   ({:.2}x the plain stroke's {plain_end:.3})",
            format!("end, {name}"),
            end / plain_end
        )?;
    }
    if let Some(bytes) = peak {
        let per_vertex = bytes as f64 / g.num_world_vertices().max(1) as f64;
        writeln!(
            out,
            "{:<32} {:>10.1}   ({per_vertex:.0} bytes per world vertex)",
            "peak resident memory (MiB)",
            bytes as f64 / (1u64 << 20) as f64
        )?;
    }
    Ok(())
}
