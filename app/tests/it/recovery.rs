//! Crash recovery in the window (egui_kittest): the start-up question, Enter recovering the
//! autosaved sculpt to the bit, Discard dropping it, a damaged file reported and set aside,
//! and the autosave of a stroke removed again by an export. The crash itself, a SIGKILLed
//! process, is the end-to-end test in tests/tests/recovery.rs.

use crate::window::{drag, gpu_available, over_the_mesh};
use egui::Key;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use kelvin_sculpt::document::autosave::Config;
use kelvin_sculpt::document::recovery::{self, Snapshot};
use kelvin_sculpt::document::{ExportOptions, builtin};
use kelvin_sculpt::ui::app::SculptApp;
use kelvin_sculpt::ui::brush_panel::BrushSettings;
use kelvin_sculpt::ui::recovery_prompt::{Recovery, Start};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("kelvin-it-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn bits(app: &SculptApp) -> Vec<[u32; 3]> {
    let doc = &app.session().expect("a mesh is open").document;
    doc.geometry.sets[0]
        .positions
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect()
}

/// An autosave of the built-in Spot with 800 vertices moved, in `dir`; returns the file and
/// the sculpted positions.
fn spot_recovery(dir: &Path) -> (PathBuf, Vec<[u32; 3]>) {
    let mut doc = builtin::spot().unwrap();
    for (k, p) in doc.geometry.sets[0]
        .positions
        .iter_mut()
        .enumerate()
        .skip(1000)
        .take(800)
    {
        p.z += 0.001 * (k % 7) as f32 + 0.0001;
    }
    let expected = doc.geometry.sets[0]
        .positions
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect();
    let snap = Snapshot::of(&doc, SystemTime::now() - Duration::from_secs(300));
    assert_eq!(snap.num_edited(), 800);
    let path = dir.join(snap.source.file_name());
    recovery::write_atomic(&path, &snap.encode()).unwrap();
    (path, expected)
}

fn harness(dir: &Path, interval: Option<Duration>) -> Harness<'static, SculptApp> {
    let config = Config {
        dir: Some(dir.to_path_buf()),
        interval,
    };
    let mut harness = Harness::builder()
        .with_size(egui::vec2(1280.0, 800.0))
        .wgpu()
        .build_eframe(move |cc| {
            let mut app = SculptApp::with_recovery(cc, None, Recovery::start(config, Start::Ask));
            app.settings = BrushSettings::default();
            app
        });
    harness.run_steps(2);
    harness
}

/// Steps frames until `done`, for at most a minute (a recovery loads on a thread).
fn step_until(harness: &mut Harness<'_, SculptApp>, what: &str, done: impl Fn(&SculptApp) -> bool) {
    let start = Instant::now();
    while !done(harness.state()) {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(20));
        harness.step();
    }
}

#[test]
fn enter_recovers_the_autosaved_sculpt_to_the_bit_with_nothing_to_undo() {
    if !gpu_available() {
        return;
    }
    let dir = temp_dir("recover-enter");
    let (file, expected) = spot_recovery(&dir);
    let mut harness = harness(&dir, None);
    harness.get_by_label_contains("Recover the unsaved sculpt of spot.obj from ");
    // the time's wording is the unit tests' (recovery::describe_time); here, that it is there
    harness.get_by_label_contains(" UTC on ");
    harness.get_by_label_contains(" (5 minutes ago)?");
    assert!(harness.query_by_label("Discard").is_some());
    let fresh = bits(harness.state());
    assert_ne!(
        fresh, expected,
        "the window opened on the plain Spot meanwhile"
    );
    harness.key_press(Key::Enter);
    step_until(&mut harness, "the recovery", |app| {
        app.message().is_some_and(|m| m.starts_with("recovered"))
    });
    harness.run_steps(2);
    let app = harness.state();
    assert_eq!(bits(app), expected, "the autosaved state, every bit");
    let session = app.session().unwrap();
    assert_eq!(session.history.undo_len(), 0, "history starts from it");
    assert!(session.is_modified());
    assert!(app.title().ends_with(" •"), "{}", app.title());
    assert!(
        harness.query_by_label("Discard").is_none(),
        "the question is gone"
    );
    assert!(file.exists(), "kept until the sculpt is exported");
}

#[test]
fn discard_drops_the_file_and_keeps_the_plain_mesh() {
    if !gpu_available() {
        return;
    }
    let dir = temp_dir("recover-discard");
    let (file, expected) = spot_recovery(&dir);
    let mut harness = harness(&dir, None);
    let fresh = bits(harness.state());
    harness.get_by_label("Discard").click();
    harness.run_steps(3);
    let app = harness.state();
    assert!(!file.exists(), "discarded");
    assert_eq!(
        app.message(),
        Some("discarded the unsaved sculpt of spot.obj")
    );
    assert_eq!(bits(app), fresh);
    assert_ne!(bits(app), expected);
    assert!(!app.session().unwrap().is_modified());
    assert!(harness.query_by_label("Recover").is_none());
}

#[test]
fn a_damaged_recovery_file_is_reported_and_set_aside_without_a_question() {
    if !gpu_available() {
        return;
    }
    let dir = temp_dir("recover-damaged");
    let (file, _) = spot_recovery(&dir);
    let mut bytes = std::fs::read(&file).unwrap();
    let last = bytes.len() - 20;
    bytes[last] ^= 0x10;
    std::fs::write(&file, &bytes).unwrap();
    let mut harness = harness(&dir, None);
    harness.run_steps(2);
    let message = harness.state().message().unwrap_or_default().to_owned();
    assert!(
        message.starts_with(&format!("recovery file {}: it is damaged", file.display())),
        "{message}"
    );
    assert!(
        harness.query_by_label("Recover").is_none(),
        "nothing offered"
    );
    assert!(!file.exists());
    assert_eq!(
        std::fs::read(dir.join("builtin-spot.ksrecovery.rejected")).unwrap(),
        bytes,
        "kept aside whole"
    );
}

#[test]
fn a_stroke_is_autosaved_and_the_export_removes_the_file() {
    if !gpu_available() {
        return;
    }
    let dir = temp_dir("recover-autosave");
    let mut harness = harness(&dir, Some(Duration::from_millis(1)));
    let target = dir.join("builtin-spot.ksrecovery");
    let at = over_the_mesh(harness.state());
    drag(&mut harness, at, at + egui::vec2(0.0, -50.0));
    step_until(&mut harness, "the autosave", |_| target.exists());
    let sculpted = bits(harness.state());
    let found = recovery::Found {
        snapshot: recovery::read(&target).unwrap(),
        path: target.clone(),
    };
    let back = recovery::open(&found, &mut |_| {}).unwrap();
    let back: Vec<[u32; 3]> = back.document.geometry.sets[0]
        .positions
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect();
    assert_eq!(back, sculpted, "the autosave holds the stroke");
    let out = dir.join("out.obj");
    harness
        .state_mut()
        .export_to(out.clone(), false, ExportOptions::default())
        .unwrap();
    harness.run_steps(2);
    assert!(out.exists());
    assert!(!target.exists(), "exported: nothing left to recover");
}

#[test]
fn enter_on_discard_after_tab_discards() {
    if !gpu_available() {
        return;
    }
    let dir = temp_dir("recover-tab");
    let (file, _) = spot_recovery(&dir);
    let mut harness = harness(&dir, None);
    harness.key_press(Key::Tab);
    harness.run();
    harness.key_press(Key::Enter);
    harness.run_steps(3);
    assert!(!file.exists(), "Enter takes the button that has the focus");
    assert_eq!(
        harness.state().message(),
        Some("discarded the unsaved sculpt of spot.obj")
    );
}
