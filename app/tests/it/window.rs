//! The whole app through egui_kittest, rendered with wgpu (lavapipe on a machine without a
//! GPU): a grab on the default mesh, undo and redo by shortcut, a failed open, an export.

use egui::{Key, Modifiers, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use glam::Vec3;
use kelvin_sculpt::document::session::Session;
use kelvin_sculpt::ui::app::SculptApp;
use kelvin_sculpt::ui::brush_panel::BrushSettings;

/// Whether wgpu finds an adapter here; without one the test skips (or fails under
/// `KELVIN_REQUIRE_TOOLS=1`, as in CI, which installs lavapipe).
pub fn gpu_available() -> bool {
    let found = std::panic::catch_unwind(egui_kittest::wgpu::WgpuTestRenderer::new).is_ok();
    if !found {
        assert!(
            std::env::var("KELVIN_REQUIRE_TOOLS").as_deref() != Ok("1"),
            "a wgpu adapter is required (KELVIN_REQUIRE_TOOLS=1): apt-get install mesa-vulkan-drivers"
        );
        println!("skipped: no wgpu adapter (apt-get install mesa-vulkan-drivers)");
    }
    found
}

/// Runs frames until what the window left to a worker (an undo or redo, a stroke's end) has
/// settled: the window polls it each frame, as a user's window would while they look.
pub fn settle_pending(harness: &mut Harness<'_, SculptApp>) {
    let start = std::time::Instant::now();
    harness.run();
    while harness.state().session().is_some_and(Session::is_busy) {
        assert!(
            start.elapsed().as_secs() < 60,
            "the pending work never settled"
        );
        std::thread::sleep(std::time::Duration::from_millis(1));
        harness.step();
    }
    harness.run();
}

/// The app on its default mesh in a `width`×`height` window.
pub fn app_harness_sized(width: f32, height: f32) -> Harness<'static, SculptApp> {
    let mut harness = Harness::builder()
        .with_size(egui::vec2(width, height))
        .wgpu()
        .build_eframe(|cc| {
            let mut app = SculptApp::new(cc, None);
            app.settings = BrushSettings::default();
            app
        });
    harness.run_steps(2);
    harness
}

/// The app on its default mesh in a 1280×800 window.
pub fn app_harness() -> Harness<'static, SculptApp> {
    app_harness_sized(1280.0, 800.0)
}

fn positions(app: &SculptApp) -> Vec<[u32; 3]> {
    let g = &app.session().expect("a mesh is open").document.geometry;
    g.world_positions
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect()
}

/// Each triangle corner's world position, in triangle order: what a file that splits vertices
/// along UV seams (an OBJ written as glTF) keeps of the mesh.
fn corner_positions(g: &kelvin_sculpt::document::Geometry) -> Vec<[u32; 3]> {
    g.world_triangles
        .iter()
        .flat_map(|t| t.map(|v| g.world_positions[v as usize].to_array().map(f32::to_bits)))
        .collect()
}

/// The screen point over the middle of the mesh's front.
pub fn over_the_mesh(app: &SculptApp) -> Pos2 {
    let g = &app.session().expect("a mesh is open").document.geometry;
    let (lo, hi) = g.bounds().expect("bounds");
    app.viewport
        .screen_of((lo + hi) * 0.5)
        .expect("the mesh is in view")
}

pub fn drag(harness: &mut Harness<'_, SculptApp>, from: Pos2, to: Pos2) {
    harness.hover_at(from);
    harness.run();
    harness.drag_at(from);
    harness.step();
    // a grab repaints continuously, so step frame by frame until the release
    for k in 1..=8 {
        harness.hover_at(from + (to - from) * (k as f32 / 8.0));
        harness.step();
    }
    harness.drop_at(to);
    harness.run();
}

#[test]
fn a_grab_moves_the_mesh_and_shortcuts_undo_and_redo_it_exactly() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness();
    let before = positions(harness.state());
    let at = over_the_mesh(harness.state());
    harness.hover_at(at);
    harness.run();
    assert!(
        harness.state().viewport.hover().is_some(),
        "the brush finds the surface"
    );
    drag(&mut harness, at, at + egui::vec2(0.0, -60.0));
    let after = positions(harness.state());
    let moved = before.iter().zip(&after).filter(|(a, b)| a != b).count();
    assert!(moved > 100, "the grab moved {moved} vertices");
    assert!(harness.state().session().expect("open").is_modified());
    assert!(
        harness.state().title().ends_with('•'),
        "{}",
        harness.state().title()
    );

    harness.key_press_modifiers(Modifiers::COMMAND, Key::Z);

    settle_pending(&mut harness);
    assert_eq!(
        positions(harness.state()),
        before,
        "Ctrl+Z restores every bit"
    );
    assert!(!harness.state().session().expect("open").is_modified());

    harness.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);

    settle_pending(&mut harness);
    assert_eq!(positions(harness.state()), after, "Ctrl+Shift+Z redoes it");
    harness.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    settle_pending(&mut harness);
    harness.key_press_modifiers(Modifiers::COMMAND, Key::Y);
    settle_pending(&mut harness);
    assert_eq!(positions(harness.state()), after, "Ctrl+Y redoes it too");
}

#[test]
fn a_failed_open_keeps_the_mesh_and_says_why() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness();
    let before = positions(harness.state());
    harness.state_mut().open("/nonexistent/missing.glb".into());
    for _ in 0..200 {
        harness.step();
        if !harness.state().is_loading() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    harness.run();
    let app = harness.state();
    assert_eq!(positions(app), before, "the open mesh stays");
    let message = app.message().expect("an error is shown");
    assert!(
        message.starts_with("missing.glb: cannot read the file"),
        "the name first: {message}"
    );
}

#[test]
fn export_from_the_window_writes_a_glb_that_reopens_with_the_edit() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness();
    let at = over_the_mesh(harness.state());
    drag(&mut harness, at, at + egui::vec2(30.0, -40.0));
    let edited = corner_positions(&harness.state().session().unwrap().document.geometry);
    let dir = std::env::temp_dir().join(format!("kelvin-window-export-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("spot-sculpted.glb");
    // Ctrl+Shift+S opens the dialog; type the path; Enter exports
    harness.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::S);
    harness.run();
    harness
        .get_by_role(egui::accesskit::Role::TextInput)
        .focus();
    harness.run();
    harness.key_press_modifiers(Modifiers::COMMAND, Key::A);
    harness.run();
    harness
        .get_by_role(egui::accesskit::Role::TextInput)
        .type_text(out.to_str().unwrap());
    harness.run();
    harness.key_press(Key::Enter);
    harness.run();
    assert!(out.exists(), "exported: {:?}", harness.state().message());
    assert!(
        !harness.state().session().unwrap().is_modified(),
        "saved state is marked"
    );
    assert!(!harness.state().title().ends_with('•'));
    let back = kelvin_sculpt::document::Document::open(&out, &mut |_| {}).unwrap();
    assert_eq!(
        corner_positions(&back.geometry),
        edited,
        "the GLB holds the edited mesh, bit for bit"
    );
    // Export again to the same file asks before replacing; Ctrl+S re-exports without asking
    harness.key_press_modifiers(Modifiers::COMMAND, Key::S);
    harness.run();
    assert!(harness.state().message().unwrap().contains("exported"));
}

#[test]
fn f_then_moving_the_mouse_resizes_the_brush_and_escape_cancels() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness();
    let at = over_the_mesh(harness.state());
    harness.hover_at(at);
    harness.run();
    let start = harness.state().settings.eps_fraction;
    harness.key_press(Key::F);
    harness.step();
    assert!(harness.state().viewport.is_resizing());
    // the ring's radius follows the pointer's distance from a point one radius to the left of
    // where F was pressed: moving right by one more radius doubles it
    let pick = harness.state().viewport.hover().expect("on the mesh");
    let eps = harness.state().settings.eps(harness_diagonal(&harness)) as f32;
    let centre = harness.state().viewport.screen_of(pick.hit.point).unwrap();
    let edge = harness
        .state()
        .viewport
        .screen_of(pick.hit.point + pick.hit.normal.any_orthonormal_vector() * eps)
        .unwrap();
    let radius_px = centre.distance(edge);
    harness.hover_at(at + egui::vec2(radius_px, 0.0));
    harness.step();
    let doubled = harness.state().settings.eps_fraction;
    assert!(
        (doubled / start - 2.0).abs() < 0.02,
        "ε grew {:.3}×",
        doubled / start
    );
    harness.key_press(Key::Escape);
    harness.step();
    assert!(!harness.state().viewport.is_resizing());
    assert_eq!(
        harness.state().settings.eps_fraction,
        start,
        "Esc restores ε"
    );
    // and Enter keeps a new size
    harness.hover_at(at);
    harness.run();
    harness.key_press(Key::F);
    harness.step();
    harness.hover_at(at - egui::vec2(radius_px * 0.5, 0.0));
    harness.step();
    harness.key_press(Key::Enter);
    harness.run();
    let halved = harness.state().settings.eps_fraction;
    assert!(
        (halved / start - 0.5).abs() < 0.02,
        "ε shrank to {:.3}×",
        halved / start
    );
    // off the mesh (the viewport's top right corner) F cannot place the rings: it says so
    harness.hover_at(egui::pos2(1270.0, 40.0));
    harness.run();
    assert!(harness.state().viewport.hover().is_none(), "off the mesh");
    harness.key_press(Key::F);
    harness.run();
    assert!(!harness.state().viewport.is_resizing());
    assert!(
        harness
            .query_by_label_contains("F resizes the brush where the pointer is on the mesh")
            .is_some()
    );
}

fn harness_diagonal(harness: &Harness<'_, SculptApp>) -> f64 {
    let g = &harness.state().session().unwrap().document.geometry;
    let (lo, hi) = g.bounds().unwrap();
    f64::from((hi - lo).length())
}

fn sent(harness: &Harness<'_, SculptApp>, command: &egui::ViewportCommand) -> bool {
    harness
        .output()
        .viewport_output
        .get(&egui::ViewportId::ROOT)
        .is_some_and(|v| v.commands.contains(command))
}

fn request_close(harness: &mut Harness<'_, SculptApp>, on: bool) {
    let events = &mut harness
        .input_mut()
        .viewports
        .entry(egui::ViewportId::ROOT)
        .or_default()
        .events;
    events.clear();
    if on {
        events.push(egui::ViewportEvent::Close);
    }
}

#[test]
fn closing_with_unexported_edits_asks_first() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness();
    // no edits: the window may close
    request_close(&mut harness, true);
    harness.step();
    assert!(!sent(&harness, &egui::ViewportCommand::CancelClose));
    request_close(&mut harness, false);
    harness.run();

    let at = over_the_mesh(harness.state());
    drag(&mut harness, at, at + egui::vec2(0.0, -40.0));
    request_close(&mut harness, true);
    harness.step();
    assert!(
        sent(&harness, &egui::ViewportCommand::CancelClose),
        "the close is held"
    );
    request_close(&mut harness, false);
    harness.run();
    harness.get_by_label("Cancel").click();
    harness.run();
    assert!(
        harness.state().session().unwrap().is_modified(),
        "Cancel keeps the edits"
    );

    request_close(&mut harness, true);
    harness.step();
    request_close(&mut harness, false);
    harness.run();
    harness.get_by_label("Quit without exporting").click();
    harness.step();
    assert!(
        sent(&harness, &egui::ViewportCommand::Close),
        "then it closes"
    );
}

/// While the side panel holds still (here: the pointer rests over the mesh) it is copied
/// from the texture it was drawn into, and the window looks exactly as when egui paints it.
#[test]
fn the_retained_side_panel_looks_exactly_like_the_painted_one() {
    use kelvin_sculpt::ui::retained_panel::Step;
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness_sized(900.0, 600.0);
    let at = over_the_mesh(harness.state());
    harness.hover_at(at);
    harness.run_steps(4);
    assert_eq!(harness.state().retained_panel.last_step(), Step::Reuse);
    let retained = harness.render().expect("renders");
    harness.state_mut().retained_panel.enabled = false;
    harness.run_steps(2);
    assert_eq!(harness.state().retained_panel.last_step(), Step::Paint);
    let painted = harness.render().expect("renders");
    assert_eq!(retained.dimensions(), painted.dimensions());
    let differing = retained
        .pixels()
        .zip(painted.pixels())
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(
        differing, 0,
        "pixels differ between the retained and the painted panel"
    );
    // and a changed panel is painted again: a preset changes the sliders and the plot
    harness.state_mut().retained_panel.enabled = true;
    harness.run_steps(3);
    assert_eq!(harness.state().retained_panel.last_step(), Step::Reuse);
    harness.state_mut().settings.apply_preset(1);
    harness.step();
    assert_eq!(harness.state().retained_panel.last_step(), Step::Paint);
}

/// The Open dialog's folder list: a double click on a folder goes in once (its second click
/// must not act on the row that moved under the pointer), typing goes on at the end of the
/// picked path, and Enter on Cancel cancels.
#[test]
fn the_open_dialog_lists_folders_and_keeps_the_keyboard_sane() {
    if !gpu_available() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("kelvin-open-list-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("a/b")).unwrap();
    std::fs::write(
        dir.join("a/mesh.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("a/b/inner.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    // frames 1/60 s apart, so that two clicks a frame or two apart make a double click
    let mut harness = Harness::builder()
        .with_size(egui::vec2(900.0, 600.0))
        .with_step_dt(1.0 / 60.0)
        .wgpu()
        .build_eframe(|cc| SculptApp::new(cc, None));
    harness.run_steps(2);
    harness.key_press_modifiers(Modifiers::COMMAND, Key::O);
    harness.run();
    let field = || egui::accesskit::Role::TextInput;
    harness.get_by_role(field()).focus();
    harness.run();
    harness.key_press_modifiers(Modifiers::COMMAND, Key::A);
    harness.run();
    let typed = format!("{}{}", dir.display(), std::path::MAIN_SEPARATOR);
    harness.get_by_role(field()).type_text(&typed);
    harness.run();
    // a real double click on "a/": two clicks at one spot, a frame apart
    let at = harness.get_by_label("a/").rect().center();
    harness.hover_at(at);
    harness.run();
    for _ in 0..2 {
        for pressed in [true, false] {
            harness.event(egui::Event::PointerButton {
                pos: at,
                button: egui::PointerButton::Primary,
                pressed,
                modifiers: Modifiers::NONE,
            });
        }
        harness.step();
    }
    harness.run();
    let sep = std::path::MAIN_SEPARATOR;
    let into_a = format!("{typed}a{sep}");
    assert_eq!(
        harness.get_by_role(field()).value().as_deref(),
        Some(into_a.as_str())
    );
    assert!(!harness.state().is_loading(), "nothing was opened");
    // the list now shows a/ and typing goes on at the end of the path
    harness.get_by_label("mesh.obj");
    harness.get_by_role(field()).type_text("mesh.obj");
    harness.run();
    let file = format!("{into_a}mesh.obj");
    assert_eq!(
        harness.get_by_role(field()).value().as_deref(),
        Some(file.as_str())
    );
    // Enter with the focus on Cancel cancels instead of opening
    harness.get_by_label("Cancel").focus();
    harness.run();
    harness.key_press(Key::Enter);
    harness.run();
    for _ in 0..200 {
        if !harness.state().is_loading() {
            break;
        }
        harness.step();
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let open = &harness.state().session().expect("a mesh").document.path;
    assert!(
        !open.ends_with("mesh.obj"),
        "Enter on Cancel opened {open:?}"
    );
    assert!(
        harness.query_by_label("Open a mesh").is_none(),
        "the dialog closed"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The status bar's timings belong to the mesh they were measured on: a new mesh starts
/// without the last one's deform and frame times, and shows none until it is dragged.
#[test]
fn a_new_mesh_clears_the_last_meshs_timings() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness_sized(800.0, 500.0);
    assert!(
        harness.query_by_label_contains("last drag").is_none(),
        "no timings before a drag"
    );
    let at = over_the_mesh(harness.state());
    drag(&mut harness, at, at + egui::vec2(30.0, -20.0));
    assert!(
        harness.state().frame_ms() > 0.0,
        "a grab measures its frames"
    );
    assert!(harness.state().viewport.deform_ms > 0.0);
    assert!(
        harness
            .query_by_label_contains("last drag: deform")
            .is_some()
    );
    let doc = kelvin_sculpt::document::builtin::spot().expect("the built-in mesh");
    harness.state_mut().set_session(Session::new(doc));
    harness.run();
    assert_eq!(harness.state().frame_ms(), 0.0);
    assert_eq!(harness.state().viewport.deform_ms, 0.0);
    assert_eq!(harness.state().viewport.upload_ms, 0.0);
    assert!(harness.query_by_label_contains("last drag").is_none());
}

/// G, T, S, P pick the brush over the view; a twist drag that circles the picked point turns
/// the surface (the grabbed point itself stays); Shift+click leaves pins, a drag on one moves
/// every pinned point, and Esc clears them.
#[test]
fn brush_keys_a_twist_knob_and_pins() {
    use kelvin_sculpt::document::field::BrushKind;
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness();
    let at = over_the_mesh(harness.state());
    harness.hover_at(at);
    harness.run();
    for (key, kind) in [
        (Key::T, BrushKind::Twist),
        (Key::S, BrushKind::Scale),
        (Key::P, BrushKind::Pinch),
        (Key::G, BrushKind::Grab),
        (Key::T, BrushKind::Twist),
    ] {
        harness.key_press(key);
        harness.run();
        assert_eq!(harness.state().settings.kind, kind, "{key:?}");
    }
    // press at the point, pull out to the right, then circle it counter-clockwise
    let before = positions(harness.state());
    harness.drag_at(at);
    harness.step();
    let path: Vec<Pos2> = (0..=12)
        .map(|k| {
            let a = k as f32 / 12.0 * 2.0;
            at + egui::vec2(40.0 * a.cos(), -40.0 * a.sin())
        })
        .collect();
    for &p in &path {
        harness.hover_at(p);
        harness.step();
    }
    harness.drop_at(*path.last().unwrap());
    harness.run();
    let after = positions(harness.state());
    let moved = before.iter().zip(&after).filter(|(a, b)| a != b).count();
    assert!(moved > 100, "the twist moved {moved} vertices");
    harness.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    settle_pending(&mut harness);
    assert_eq!(positions(harness.state()), before, "undone exactly");

    // keys act while the pointer is over the view
    harness.hover_at(at);
    harness.run();
    harness.key_press(Key::G);
    harness.run();
    assert_eq!(harness.state().settings.kind, BrushKind::Grab);
    let spots = [at + egui::vec2(-30.0, 0.0), at + egui::vec2(30.0, 0.0)];
    for &p in &spots {
        harness.hover_at(p);
        harness.run();
        harness.event_modifiers(
            egui::Event::PointerButton {
                pos: p,
                button: egui::PointerButton::Primary,
                pressed: true,
                modifiers: Modifiers::SHIFT,
            },
            Modifiers::SHIFT,
        );
        harness.event_modifiers(
            egui::Event::PointerButton {
                pos: p,
                button: egui::PointerButton::Primary,
                pressed: false,
                modifiers: Modifiers::SHIFT,
            },
            Modifiers::SHIFT,
        );
        harness.run();
    }
    let pins = harness.state().viewport.pins.clone();
    assert_eq!(pins.len(), 2, "two pins");
    let before = positions(harness.state());
    drag(&mut harness, spots[0], spots[0] + egui::vec2(0.0, -40.0));
    let after = positions(harness.state());
    let n = before.iter().zip(&after).filter(|(a, b)| a != b).count();
    assert!(n > 100, "the pinned drag moved {n} vertices");
    let moved = harness.state().viewport.pins.clone();
    for (a, b) in pins.iter().zip(&moved) {
        assert!(
            a.point.distance(b.point) > 1e-3,
            "every pin moved: {a:?} → {b:?}"
        );
    }
    harness.hover_at(at);
    harness.run();
    harness.key_press(Key::Escape);
    harness.run();
    assert!(
        harness.state().viewport.pins.is_empty(),
        "Esc clears the pins"
    );
}

/// Steps the window until the mirror partners' search on its worker has landed.
fn wait_for_partners(harness: &mut Harness<'_, SculptApp>) {
    let start = std::time::Instant::now();
    while harness
        .state()
        .session()
        .is_some_and(Session::is_finding_partners)
    {
        assert!(start.elapsed().as_secs() < 60, "the partners never landed");
        std::thread::sleep(std::time::Duration::from_millis(1));
        harness.step();
    }
}

/// Toggling a mirror never waits for the mirror partners: the frame it is toggled in, the
/// status bar says they are being found (on a worker); once they have landed, how many
/// vertices found none, as the session counts them.
#[test]
fn a_mirror_toggled_says_partners_are_being_found_then_found() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness();
    let centre = over_the_mesh(harness.state());
    harness.hover_at(centre);
    harness.run();
    harness.key_press_modifiers(Modifiers::SHIFT, Key::X);
    harness.step();
    assert_eq!(harness.state().settings.symmetry.axes, [true, false, false]);
    let said = harness.state().message().unwrap_or_default().to_string();
    assert!(
        said.starts_with("mirror: X; finding mirror partners"),
        "{said}"
    );
    wait_for_partners(&mut harness);
    harness.run();
    let symmetry = harness.state().settings.symmetry;
    let unpaired = harness
        .state_mut()
        .session_mut()
        .expect("a mesh")
        .unpaired(&symmetry, 0)
        .expect("mirrored");
    let said = harness.state().message().unwrap_or_default().to_string();
    let expected = if unpaired == 0 {
        "mirror: X (every vertex has its mirror partner)".to_string()
    } else {
        format!("mirror: X; {unpaired} vertices found no mirror partner")
    };
    assert!(said.starts_with(&expected), "{said}");
}

/// Shift+X mirrors the brush (the status bar says so, and a drag on one side moves both), a
/// Ctrl+drag paints a mask that moves nothing and undoes as a step, Ctrl+I inverts it, Alt+M
/// clears it, and Shift+F sets the strength with the pointer (Esc puts it back).
#[test]
fn mirror_keys_mask_painting_and_strength() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness();
    let centre = over_the_mesh(harness.state());
    harness.hover_at(centre);
    harness.run();
    harness.key_press_modifiers(Modifiers::SHIFT, Key::X);
    harness.run();
    assert_eq!(harness.state().settings.symmetry.axes, [true, false, false]);
    let said = harness.state().message().unwrap_or_default().to_string();
    assert!(said.starts_with("mirror: X"), "{said}");
    // as an artist does, once told they are found: a press before begins nothing
    wait_for_partners(&mut harness);

    // a grab off the middle moves the mesh on both sides of its plane x = 0
    let world = |h: &Harness<'_, SculptApp>| {
        h.state()
            .session()
            .expect("a mesh")
            .document
            .geometry
            .world_positions
            .clone()
    };
    let before = world(&harness);
    let at = centre + egui::vec2(-25.0, 0.0);
    drag(&mut harness, at, at + egui::vec2(0.0, -40.0));
    // the stroke's end (on a worker) settled, so that nothing lands during the mask below
    settle_pending(&mut harness);
    let after = world(&harness);
    let moved: Vec<Vec3> = before
        .iter()
        .zip(after.iter())
        .filter(|(a, b)| a.distance(**b) > 1e-3)
        .map(|(a, _)| *a)
        .collect();
    let (left, right) = (
        moved.iter().filter(|p| p.x < -0.05).count(),
        moved.iter().filter(|p| p.x > 0.05).count(),
    );
    assert!(
        left > 50 && right > 50,
        "moved {left} on one side, {right} on the other"
    );
    harness.hover_at(centre);
    harness.run();
    harness.key_press_modifiers(Modifiers::SHIFT, Key::X);
    harness.run();
    assert!(!harness.state().settings.symmetry.is_on());

    // Ctrl+drag paints the mask and moves nothing
    let has_mask = |h: &Harness<'_, SculptApp>| h.state().session().expect("a mesh").has_mask();
    let before = world(&harness);
    let from = centre + egui::vec2(20.0, 10.0);
    harness.hover_at(from);
    harness.run();
    // Ctrl held through the drag, as a keyboard holds it
    harness.event(egui::Event::ModifiersChanged(Modifiers::COMMAND));
    harness.event(egui::Event::PointerButton {
        pos: from,
        button: egui::PointerButton::Primary,
        pressed: true,
        modifiers: Modifiers::COMMAND,
    });
    for k in 1..=6 {
        let p = from + egui::vec2(6.0 * k as f32, 0.0);
        harness.event(egui::Event::PointerMoved(p));
        harness.step();
    }
    let to = from + egui::vec2(36.0, 0.0);
    harness.event(egui::Event::PointerButton {
        pos: to,
        button: egui::PointerButton::Primary,
        pressed: false,
        modifiers: Modifiers::COMMAND,
    });
    harness.event(egui::Event::ModifiersChanged(Modifiers::NONE));
    harness.run();
    assert!(has_mask(&harness), "the drag painted a mask");
    assert_eq!(world(&harness), before, "a mask stroke moves nothing");
    harness.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    settle_pending(&mut harness);
    assert!(!has_mask(&harness), "undone as one step");
    harness.key_press_modifiers(Modifiers::COMMAND, Key::Y);
    settle_pending(&mut harness);
    assert!(has_mask(&harness), "redone");
    harness.hover_at(centre);
    harness.run();
    harness.key_press_modifiers(Modifiers::COMMAND, Key::I);
    harness.run();
    let session = harness.state().session().expect("a mesh");
    let fully = session.document.geometry.sets[0]
        .mask
        .iter()
        .filter(|&&m| m == 1.0)
        .count();
    assert!(
        fully > session.document.geometry.sets[0].mask.len() / 2,
        "inverted"
    );
    harness.key_press_modifiers(Modifiers::ALT, Key::M);
    harness.run();
    assert!(!has_mask(&harness), "cleared");

    // Shift+F: the strength follows the pointer's distance; Esc restores it
    // (resizing repaints every frame, so step rather than run)
    harness.key_press_modifiers(Modifiers::SHIFT, Key::F);
    harness.run_steps(2);
    harness.hover_at(centre + egui::vec2(-100.0, 0.0));
    harness.run_steps(2);
    let s = harness.state().settings.strength;
    assert!((s - 0.5).abs() < 0.02, "strength {s}");
    harness.key_press(Key::Escape);
    harness.run_steps(2);
    assert_eq!(harness.state().settings.strength, 1.0);
}

/// The largest distance any vertex moved between two snapshots of the world positions.
fn largest_move(before: &[Vec3], after: &[Vec3]) -> f32 {
    before
        .iter()
        .zip(after)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max)
}

/// Half strength, or a pen pressing at half force, moves the grabbed point half as far as the
/// same drag at full strength; with the pressure switch off the force changes nothing.
#[test]
fn strength_and_pen_pressure_scale_the_grab() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness();
    let at = over_the_mesh(harness.state());
    let to = at + egui::vec2(0.0, -30.0);
    let world = |h: &Harness<'_, SculptApp>| {
        h.state()
            .session()
            .expect("a mesh")
            .document
            .geometry
            .world_positions
            .clone()
    };
    // a drag, with a pen's force on every move where given
    let stroke = |harness: &mut Harness<'_, SculptApp>, force: Option<f32>| {
        let before = world(harness);
        harness.hover_at(at);
        harness.run();
        harness.drag_at(at);
        harness.step();
        for k in 1..=6 {
            let p = at + (to - at) * (k as f32 / 6.0);
            harness.hover_at(p);
            if let Some(f) = force {
                harness.event(egui::Event::Touch {
                    device_id: egui::TouchDeviceId(1),
                    id: egui::TouchId(1),
                    phase: egui::TouchPhase::Move,
                    pos: p,
                    force: Some(f),
                });
            }
            harness.step();
        }
        harness.drop_at(to);
        harness.run();
        let moved = largest_move(&before, &world(harness));
        harness.key_press_modifiers(Modifiers::COMMAND, Key::Z);
        settle_pending(harness);
        moved
    };
    let full = stroke(&mut harness, None);
    assert!(full > 0.0);
    harness.state_mut().settings.strength = 0.5;
    let half = stroke(&mut harness, None);
    assert!(
        (half / full - 0.5).abs() < 0.05,
        "strength ½: {half} vs {full}"
    );
    harness.state_mut().settings.strength = 1.0;
    let pressed = stroke(&mut harness, Some(0.5));
    assert!(
        (pressed / full - 0.5).abs() < 0.05,
        "force ½: {pressed} vs {full}"
    );
    harness.state_mut().settings.pressure = false;
    let ignored = stroke(&mut harness, Some(0.5));
    assert!(
        (ignored / full - 1.0).abs() < 0.05,
        "switch off: {ignored} vs {full}"
    );
}
