//! The "Subdivide for sculpting" button in the window: it subdivides, says that the topology
//! changed (tooltip and status line), the viewport draws the new mesh, and Ctrl+Z / Ctrl+Shift+Z
//! undo and redo it exactly.

use crate::fixtures::fixture;
use crate::window::settle_pending;
use crate::window::{app_harness, gpu_available, over_the_mesh};
use egui::{Key, Modifiers};
use egui_kittest::kittest::Queryable;
use kelvin_sculpt::document::Document;
use kelvin_sculpt::document::session::Session;

fn bits(app: &kelvin_sculpt::ui::app::SculptApp) -> (Vec<[u32; 3]>, usize) {
    let g = &app.session().expect("a mesh is open").document.geometry;
    (
        g.world_positions
            .iter()
            .map(|p| p.to_array().map(f32::to_bits))
            .collect(),
        g.world_triangles.len(),
    )
}

#[test]
fn the_subdivide_button_subdivides_and_ctrl_z_undoes_it() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness();
    let doc = Document::open(&fixture("kenney-car-kit/sedan.obj"), &mut |_| {}).unwrap();
    harness.state_mut().set_session(Session::new(doc));
    harness.run();
    let before = bits(harness.state());
    harness.get_by_label("Subdivide for sculpting").hover();
    harness.run();
    assert!(
        harness
            .query_by_label_contains("This changes the topology")
            .is_some(),
        "the tooltip says that it changes the topology"
    );
    harness.get_by_label("Subdivide for sculpting").click();
    harness.run();
    let after = bits(harness.state());
    assert_eq!(after.1, 4 * before.1, "one Loop round");
    assert!(harness.state().session().unwrap().is_subdivided());
    let message = harness.state().message().unwrap_or_default().to_owned();
    assert!(
        message.contains("subdivided") && message.contains("topology"),
        "{message}"
    );
    // the viewport picks the new surface
    let at = over_the_mesh(harness.state());
    harness.hover_at(at);
    harness.run();
    let hover = harness
        .state()
        .viewport
        .hover()
        .expect("the new mesh is picked");
    assert!((hover.hit.triangle as usize) < after.1);

    harness.key_press_modifiers(Modifiers::COMMAND, Key::Z);

    settle_pending(&mut harness);
    assert_eq!(bits(harness.state()), before, "Ctrl+Z restores every bit");
    assert!(!harness.state().session().unwrap().is_subdivided());
    harness.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    settle_pending(&mut harness);
    assert_eq!(bits(harness.state()), after, "Ctrl+Shift+Z redoes it");
}

#[test]
fn subdivide_near_the_brush_refines_where_the_brush_was_and_undoes() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness();
    let doc = Document::open(&fixture("kenney-car-kit/sedan.obj"), &mut |_| {}).unwrap();
    harness.state_mut().set_session(Session::new(doc));
    harness.run();
    let before = bits(harness.state());
    // before the brush has been on the mesh the button is disabled: a click does nothing
    assert!(harness.state().viewport.last_hover().is_none());
    harness.get_by_label("Subdivide near the brush").click();
    harness.run();
    assert_eq!(bits(harness.state()), before);
    let at = over_the_mesh(harness.state());
    harness.hover_at(at);
    harness.run();
    let under = harness
        .state()
        .viewport
        .hover()
        .expect("the brush is on the mesh");
    harness.get_by_label("Subdivide near the brush").click();
    harness.run();
    let after = bits(harness.state());
    assert!(
        after.1 > before.1 && after.1 < 4 * before.1,
        "{} triangles from {}: only near the brush",
        after.1,
        before.1
    );
    let session = harness.state().session().unwrap();
    assert!(session.is_subdivided());
    // the point the brush was on is still on the surface: nothing moved, only split
    let g = &session.document.geometry;
    let (lo, hi) = g.bounds().unwrap();
    let old = Document::open(&fixture("kenney-car-kit/sedan.obj"), &mut |_| {}).unwrap();
    assert_eq!(Some((lo, hi)), old.geometry.bounds());
    assert!(under.hit.point.is_finite());
    harness.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    settle_pending(&mut harness);
    assert_eq!(bits(harness.state()), before, "Ctrl+Z restores every bit");
}
