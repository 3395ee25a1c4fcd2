//! A headless sculpting process for the end-to-end crash test (`tests/recovery.rs`): the
//! library's `Session` and its real autosave worker, as the window drives them but without a
//! window, so that the test can SIGKILL a process that sculpts and autosaves on a machine with
//! no display. A test fixture, not a user tool (this package is not published).
//!
//! - `autosave-probe sculpt OUT [MESH]`: opens MESH (without one, the built-in Spot), sculpts
//!   three strokes, writes the positions to OUT, then ticks the autosave every 10 ms (as the window does every frame)
//!   until it is killed (or a minute passes: then it fails, so no orphan lingers).
//! - `autosave-probe recover OUT`: recovers the newest recovery file, as
//!   `kelvin-sculpt --recover` does, and writes its positions to OUT.
//!
//! Both take the recovery folder and interval from `XDG_DATA_HOME` and `KELVIN_AUTOSAVE_S`,
//! as the app does. Positions are written as little-endian f32 bits, set after set.

use glam::Vec3;
use kelvin_sculpt::document::autosave::{Autosave, Config, Event};
use kelvin_sculpt::document::session::Session;
use kelvin_sculpt::document::{Document, builtin, recovery};
use kelvinlets::{BrushShape, Falloff, Material};
use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let result = match (args.get(1).map(String::as_str), args.get(2)) {
        (Some("sculpt"), Some(out)) => sculpt(Path::new(out), args.get(3).map(Path::new)),
        (Some("recover"), Some(out)) => recover(Path::new(out)),
        _ => Err("usage: autosave-probe sculpt OUT [MESH] | recover OUT".into()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("autosave-probe: {e}");
            ExitCode::FAILURE
        }
    }
}

fn sculpt(out: &Path, mesh: Option<&Path>) -> Result<(), String> {
    let (config, warning) = Config::from_env();
    if let Some(w) = warning {
        return Err(w);
    }
    let doc = match mesh {
        Some(path) => Document::open(path, &mut |_| {}),
        None => builtin::spot(),
    };
    let mut session = Session::new(doc.map_err(|e| e.to_string())?);
    let mut autosave = Autosave::new(config);
    autosave.watch(&session);
    let falloff = Falloff::Sharp {
        sharpness: 0.5,
        locality: 1.0,
    };
    let shape = BrushShape::new(0.15, Material::default(), falloff).map_err(|e| e.to_string())?;
    for (k, (x, y)) in [(0.0, 0.2), (0.15, 0.35), (-0.1, 0.0)]
        .into_iter()
        .enumerate()
    {
        let pick = session
            .pick(Vec3::new(x, y, 3.0), Vec3::NEG_Z)
            .ok_or("the ray misses Spot")?;
        session
            .begin_stroke(pick, shape.clone())
            .map_err(|e| e.to_string())?;
        for step in 1..=4 {
            let d = Vec3::new(0.01, 0.02, 0.03) * (step as f32) * (k as f32 + 1.0);
            session.drag(d).map_err(|e| e.to_string())?;
            // the window ticks every frame, mid-stroke too: the autosave must wait for the end
            autosave.tick(&session, Instant::now());
        }
        session.end_stroke();
    }
    dump(&session.document, out)?;
    let t = Instant::now();
    let moved = recovery::Snapshot::of(&session.document, std::time::SystemTime::now());
    eprintln!(
        "sculpted: {} of {} vertices moved (a snapshot of them: {:.3} ms)",
        moved.num_edited(),
        session.document.geometry.sets[0].positions.len(),
        t.elapsed().as_secs_f64() * 1e3
    );
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(60) {
        match autosave.tick(&session, Instant::now()) {
            Some(Event::Written {
                path,
                snapshot,
                write,
            }) => eprintln!(
                "autosaved {} (snapshot {:.3} ms on this thread, encode and write {:.3} ms)",
                path.display(),
                snapshot.as_secs_f64() * 1e3,
                write.as_secs_f64() * 1e3
            ),
            Some(Event::Failed(e)) => return Err(e),
            Some(Event::Started) | None => {}
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Err("not killed within a minute".into())
}

fn recover(out: &Path) -> Result<(), String> {
    let (config, _) = Config::from_env();
    let dir = config.dir.ok_or("no data folder")?;
    let (found, errors) = recovery::scan(&dir);
    if let Some(e) = errors.first() {
        return Err(e.to_string());
    }
    let newest = found.first().ok_or("nothing to recover")?;
    let session = recovery::open(newest, &mut |_| {}).map_err(|e| e.to_string())?;
    if session.history.undo_len() != 0 || !session.is_modified() {
        return Err("a recovered session starts its history unsaved".into());
    }
    dump(&session.document, out)
}

/// The positions of every set, written whole or not at all.
fn dump(doc: &Document, out: &Path) -> Result<(), String> {
    let bytes: Vec<u8> = doc
        .geometry
        .sets
        .iter()
        .flat_map(|s| &s.positions)
        .flat_map(|p| p.to_array())
        .flat_map(|c| c.to_bits().to_le_bytes())
        .collect();
    recovery::write_atomic(out, &bytes).map_err(|e| format!("{}: {e}", out.display()))
}
