//! Compare mode through egui_kittest on the built-in Spot: the Compare tab splits the view into
//! panes, a drag in one pane is repeated in every pane with each pane's brush, undo and redo
//! act on all panes, the camera is shared, the heat map has one scale, and leaving keeps the
//! active pane's mesh with its history.

use crate::window::{app_harness, drag, gpu_available, settle_pending};
use egui::{Key, Modifiers, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use glam::Vec3;
use kelvin_sculpt::document::session::Session;
use kelvin_sculpt::ui::app::{Mode, SculptApp};
use kelvin_sculpt::ui::compare_view::pane_label;

fn bits(s: &Session) -> Vec<[u32; 3]> {
    s.document
        .geometry
        .world_positions
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect()
}

fn pane_bits(app: &SculptApp) -> Vec<Vec<[u32; 3]>> {
    let c = app.compare.as_ref().expect("compare mode");
    c.panes.panes().iter().map(|p| bits(&p.session)).collect()
}

/// Where the middle of the mesh is drawn in pane `i`.
fn over_the_mesh_in(app: &SculptApp, i: usize) -> Pos2 {
    let c = app.compare.as_ref().expect("compare mode");
    let g = &c.panes.panes()[i].session.document.geometry;
    let (lo, hi) = g.bounds().expect("bounds");
    c.viewport(i)
        .and_then(|v| v.screen_of((lo + hi) * 0.5))
        .expect("the mesh is in view")
}

/// The app in compare mode with three panes, entered through the Compare tab.
fn compare_harness() -> Harness<'static, SculptApp> {
    let mut harness = app_harness();
    harness.get_by_label("Compare").click();
    harness.run();
    harness.run();
    harness
}

/// Vertices of `after` that moved more than `tol` from `before`.
fn moved(before: &[Vec3], after: &[Vec3], tol: f32) -> usize {
    before
        .iter()
        .zip(after)
        .filter(|(a, b)| a.distance(**b) > tol)
        .count()
}

#[test]
fn a_drag_in_one_pane_is_repeated_in_every_pane_with_its_own_brush() {
    if !gpu_available() {
        return;
    }
    let mut harness = compare_harness();
    let app = harness.state();
    assert_eq!(app.mode, Mode::Compare);
    let c = app.compare.as_ref().expect("compare mode");
    assert_eq!(c.panes.len(), 3);
    // each pane labelled with its brush; the first active
    harness.get_by_label_contains("A · Kelvinlet grab · ε ");
    harness.get_by_label_contains("B · Laplacian grab · ε ");
    harness.get_by_label_contains("C · Bi-Laplacian grab · ε ");
    // the active pane's label says so (ε in world units: the mesh's diagonal as loaded)
    let g = &c.panes.panes()[0].session.document.geometry;
    let (lo, hi) = g.bounds().expect("bounds");
    let diagonal = f64::from((hi - lo).length());
    let active_label = |h: &Harness<'_, SculptApp>, i: usize| {
        let c = h.state().compare.as_ref().unwrap();
        let brush = &c.panes.panes()[i].brush;
        format!("{} · active", pane_label(i, brush, diagonal))
    };
    harness.get_by_label(&active_label(&harness, 0));
    assert!(active_label(&harness, 0).starts_with("A · Kelvinlet grab · ε 0.1288 · ν 0.40"));
    let before = pane_bits(harness.state());
    assert!(before.windows(2).all(|w| w[0] == w[1]), "the same mesh");
    let rest: Vec<Vec3> = harness.state().compare.as_ref().unwrap().panes.panes()[0]
        .session
        .document
        .geometry
        .world_positions
        .to_vec();

    // a drag in pane B
    let at = over_the_mesh_in(harness.state(), 1);
    drag(&mut harness, at, at + egui::vec2(0.0, -50.0));
    let c = harness.state().compare.as_ref().unwrap();
    assert_eq!(c.panes.active(), 1, "pressing in a pane makes it active");
    harness.get_by_label(&active_label(&harness, 1));
    assert!(harness.query_by_label(&active_label(&harness, 0)).is_none());
    let after = pane_bits(harness.state());
    for (i, a) in after.iter().enumerate() {
        assert_ne!(*a, before[i], "pane {i} moved");
    }
    assert_ne!(after[0], after[1]);
    assert_ne!(after[1], after[2]);
    let positions: Vec<Vec<Vec3>> = c
        .panes
        .panes()
        .iter()
        .map(|p| p.session.document.geometry.world_positions.to_vec())
        .collect();
    // the same world-space drag: every brush takes the grabbed point along by the drag
    // (u(c) = d), so the vertex that moved most moved about as far in every pane
    let largest: Vec<f32> = positions
        .iter()
        .map(|p| {
            rest.iter()
                .zip(p)
                .map(|(a, b)| a.distance(*b))
                .fold(0.0, f32::max)
        })
        .collect();
    for l in &largest {
        assert!(
            (l - largest[1]).abs() < 0.1 * largest[1],
            "largest moves {largest:?}"
        );
    }
    // each with its own brush: the further the locality, the more local the falloff, so
    // fewer vertices move by a thousandth of the drag (Kelvinlet > Laplacian > bi-Laplacian)
    let far: Vec<usize> = positions
        .iter()
        .map(|p| moved(&rest, p, 1e-3 * largest[1]))
        .collect();
    assert!(far[0] > far[1] && far[1] > far[2], "moved counts {far:?}");

    // undo and redo act on all panes together, bit for bit
    harness.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    settle_pending(&mut harness);
    assert_eq!(
        pane_bits(harness.state()),
        before,
        "Ctrl+Z undoes every pane"
    );
    harness.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    settle_pending(&mut harness);
    assert_eq!(
        pane_bits(harness.state()),
        after,
        "Ctrl+Shift+Z redoes every pane"
    );

    // leaving keeps the active pane's mesh, its history and its unexported state
    harness.get_by_label("Keep pane B and leave").click();
    harness.run();
    let app = harness.state();
    assert_eq!(app.mode, Mode::Sculpt);
    assert!(app.compare.is_none());
    let session = app.session().expect("the document");
    assert_eq!(bits(session), after[1], "pane B's mesh is the document");
    assert!(session.is_modified());
    assert!(app.title().ends_with('•'), "{}", app.title());
    assert!(
        app.message().unwrap_or_default().contains("pane B's mesh"),
        "{:?}",
        app.message()
    );
    assert_eq!(
        app.settings.preset(),
        Some(2),
        "and pane B's brush (Laplacian)"
    );
    harness.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    settle_pending(&mut harness);
    let session = harness.state().session().expect("the document");
    assert_eq!(bits(session), before[0], "its stroke undoes in the 3D view");
    assert!(!session.is_modified());
}

#[test]
fn the_camera_is_shared_and_the_heat_map_has_one_scale() {
    if !gpu_available() {
        return;
    }
    let mut harness = compare_harness();
    harness.state_mut().viewport.options.heat_map = true;
    let start = harness.state().compare.as_ref().unwrap().camera;
    // a drag off the mesh orbits, in pane A
    let rect = harness
        .state()
        .compare
        .as_ref()
        .unwrap()
        .pane_rect(0)
        .expect("drawn");
    let corner = rect.left_bottom() + egui::vec2(30.0, -60.0);
    drag(&mut harness, corner, corner + egui::vec2(60.0, 0.0));
    harness.run();
    let c = harness.state().compare.as_ref().unwrap();
    assert_ne!(c.camera, start, "the orbit moved the camera");
    for i in 0..3 {
        assert_eq!(c.viewport(i).map(|v| v.camera), Some(c.camera), "pane {i}");
    }

    // a grab in pane C: the scale is the largest displacement of any pane
    let at = over_the_mesh_in(harness.state(), 2);
    drag(&mut harness, at, at + egui::vec2(20.0, -40.0));
    harness.run();
    harness.run();
    let c = harness.state().compare.as_ref().unwrap();
    let largest = c
        .panes
        .panes()
        .iter()
        .map(|p| {
            let g = &p.session.document.geometry;
            g.world_original_positions()
                .iter()
                .zip(g.world_positions.iter())
                .map(|(a, b)| a.distance(*b))
                .fold(0.0, f32::max)
        })
        .fold(0.0, f32::max);
    let scale = c.heat_scale().expect("the heat map is on");
    assert!(
        (scale - largest).abs() <= 1e-6 * largest,
        "{scale} vs {largest}"
    );
    for i in 0..3 {
        let own = c.viewport(i).unwrap().max_displacement();
        assert!(own <= scale, "pane {i}: {own} > {scale}");
    }
}

#[test]
fn the_brush_panel_edits_the_active_panes_brush_and_plots_every_pane() {
    if !gpu_available() {
        return;
    }
    let mut harness = compare_harness();
    harness.get_by_label("4").click();
    harness.run();
    let c = harness.state().compare.as_ref().unwrap();
    assert_eq!(c.panes.len(), 4);
    harness.get_by_label_contains("D · Cusped Bi-Laplacian grab");
    harness.get_by_label("C").click();
    harness.run();
    assert_eq!(harness.state().compare.as_ref().unwrap().panes.active(), 2);
    harness.get_by_label("Cusped").click();
    harness.run();
    let c = harness.state().compare.as_ref().unwrap();
    let presets: Vec<Option<usize>> = c.panes.panes().iter().map(|p| p.brush.preset()).collect();
    assert_eq!(presets, [Some(0), Some(2), Some(1), Some(4)]);
    harness.get_by_label_contains("C · Cusped grab");
    // the plot overlays one curve per pane, in its colour
    let curves = c.curves(1.0);
    let labels: Vec<&str> = curves.iter().map(|c| c.label.as_str()).collect();
    assert_eq!(
        labels,
        [
            "A Kelvinlet",
            "B Laplacian",
            "C Cusped",
            "D Cusped Bi-Laplacian"
        ]
    );
    let colors: Vec<[u8; 3]> = curves.iter().map(|c| c.color).collect();
    let expected: Vec<[u8; 3]> = (0..4)
        .map(kelvin_sculpt::ui::compare_view::pane_color)
        .collect();
    assert_eq!(colors, expected);
    // the legend's entry and the table's row under the plot
    assert_eq!(harness.get_all_by_label("C Cusped").count(), 2);
    // back to two panes: the last two go
    harness.get_by_label("2").click();
    harness.run();
    let c = harness.state().compare.as_ref().unwrap();
    assert_eq!(c.panes.len(), 2);
    assert!(harness.query_by_label_contains("C · ").is_none());
}

#[test]
fn leaving_through_the_3d_tab_keeps_the_active_pane_and_export_waits_for_it() {
    if !gpu_available() {
        return;
    }
    let mut harness = compare_harness();
    let at = over_the_mesh_in(harness.state(), 2);
    drag(&mut harness, at, at + egui::vec2(-30.0, -30.0));
    let kept = pane_bits(harness.state())[2].clone();
    harness.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::S);
    harness.run();
    assert!(
        harness
            .state()
            .message()
            .unwrap_or_default()
            .contains("leave compare mode to export"),
        "{:?}",
        harness.state().message()
    );
    harness.get_by_label("3D").click();
    harness.run();
    let app = harness.state();
    assert_eq!(app.mode, Mode::Sculpt);
    assert_eq!(bits(app.session().unwrap()), kept);
    assert_eq!(app.session().unwrap().history.undo_len(), 1);
}
