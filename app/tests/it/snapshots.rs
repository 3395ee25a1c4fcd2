//! Image snapshots rendered through wgpu (lavapipe in CI): the default mesh (also with the
//! shader's own sRGB encoding), the mesh during
//! and after a grab (the heat map on after), the brush panel's profile plot, a multi-material
//! OBJ with the wireframe, and compare mode's panes under one heat scale. Compared to the PNGs in
//! `app/tests/snapshots` with a tolerance for rasteriser differences; after a deliberate
//! change, `UPDATE_SNAPSHOTS=1 cargo test -p kelvin-sculpt --test it snapshot` rewrites them.

use crate::window::{app_harness_sized, drag, gpu_available, over_the_mesh};
use egui_kittest::{Harness, SnapshotOptions};
use kelvin_sculpt::render::ViewportResources;
use kelvin_sculpt::render::backdrop::BackdropResources;
use kelvin_sculpt::ui::app::SculptApp;
use kelvin_sculpt::ui::brush_panel::{BrushSettings, brush_panel_ui};

/// The brush panel alone, in a window of its own.
struct PanelOnly(BrushSettings);

impl eframe::App for PanelOnly {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        egui::CentralPanel::default().show(ui, |ui| {
            brush_panel_ui(ui, &mut self.0, 2.0);
        });
    }
}

/// The profile plot alone (with its pins, table and export row).
struct PlotOnly(BrushSettings);

impl eframe::App for PlotOnly {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        egui::CentralPanel::default().show(ui, |ui| {
            kelvin_sculpt::ui::brush_panel::profile_plot_ui(ui, &mut self.0, 2.0);
        });
    }
}

/// Up to 1% of a `width`×`height` image's pixels may differ beyond the colour threshold.
fn options(width: usize, height: usize) -> SnapshotOptions {
    SnapshotOptions::new()
        .output_path(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/snapshots"))
        .max_failed_pixels(width * height / 100)
}

#[test]
fn snapshot_default_mesh_and_after_a_grab_with_heat_map() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness_sized(800.0, 500.0);
    harness.snapshot_options("default_mesh", &options(800, 500));
    let at = over_the_mesh(harness.state());
    harness.state_mut().settings.apply_preset(1); // cusped Kelvinlet: a sharp point
    harness.state_mut().viewport.options.heat_map = true;
    drag(&mut harness, at, at + egui::vec2(70.0, -30.0));
    harness.hover_at(egui::pos2(790.0, 10.0));
    harness.run();
    harness.snapshot_options("after_grab_heat_map", &options(800, 500));
}

/// A backend without view formats (GL) draws the mesh in the target's own format and the
/// shader encodes sRGB; the picture must be the one the rasteriser's encoding gives.
#[test]
fn snapshot_default_mesh_encoded_by_the_shader() {
    if !gpu_available() {
        return;
    }
    let mut harness = Harness::builder()
        .with_size(egui::vec2(800.0, 500.0))
        .wgpu()
        .build_eframe(|cc| {
            let mut app = SculptApp::new(cc, None);
            if let Some(rs) = &cc.wgpu_render_state {
                ViewportResources::install_with(rs, false);
            }
            app.settings = BrushSettings::default();
            app
        });
    harness.run_steps(2);
    harness.run();
    harness.snapshot_options("default_mesh", &options(800, 500));
}

#[test]
fn snapshot_profile_plot() {
    if !gpu_available() {
        return;
    }
    let mut settings = BrushSettings::default();
    settings.apply_preset(1); // cusped Kelvinlet: the cusp at 0 shows in the plot
    let mut harness = Harness::builder()
        .with_size(egui::vec2(300.0, 480.0))
        .wgpu()
        .build_eframe(|cc| {
            // the plot's background is a backdrop, drawn by the app's own pipeline
            if let Some(rs) = &cc.wgpu_render_state {
                BackdropResources::install(rs);
            }
            PanelOnly(settings)
        });
    harness.run();
    harness.snapshot_options("brush_panel_cusped", &options(300, 480));
}

/// Issue 17: two presets pinned to the log-log plot, each in its colour with the legend and
/// its far-field slope at the end of its curve, and the table of slopes, radii and tips.
#[test]
fn snapshot_pinned_presets_log_log() {
    if !gpu_available() {
        return;
    }
    let mut settings = BrushSettings::default();
    settings.apply_preset(1); // cusped Kelvinlet
    settings.log_plot = true;
    settings.set_pinned(3, true); // bi-Laplacian
    settings.set_pinned(4, true); // cusped bi-Laplacian
    let mut harness = Harness::builder()
        .with_size(egui::vec2(300.0, 360.0))
        .wgpu()
        .build_eframe(|cc| {
            if let Some(rs) = &cc.wgpu_render_state {
                BackdropResources::install(rs);
            }
            PlotOnly(settings)
        });
    harness.run();
    harness.snapshot_options("profile_plot_pinned_log_log", &options(300, 360));
}

/// An affine brush: sharpness, the cusped presets and tri-scale greyed out (the settings keep
/// a sharpness of 1, which the twist does not use), and the plot of its radial |u|/max |u|,
/// zero at the centre.
#[test]
fn snapshot_twist_panel() {
    if !gpu_available() {
        return;
    }
    let mut settings = BrushSettings::default();
    settings.apply_preset(1);
    settings.kind = kelvin_sculpt::document::field::BrushKind::Twist;
    settings.locality = 1.5;
    let mut harness = Harness::builder()
        .with_size(egui::vec2(300.0, 520.0))
        .wgpu()
        .build_eframe(|cc| {
            if let Some(rs) = &cc.wgpu_render_state {
                BackdropResources::install(rs);
            }
            PanelOnly(settings)
        });
    harness.run();
    harness.snapshot_options("brush_panel_twist", &options(300, 520));
}

#[test]
fn snapshot_obj_materials_and_wireframe() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness_sized(800.0, 500.0);
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../assets/fixtures/kenney-car-kit/sedan.obj");
    let doc = kelvin_sculpt::document::Document::open(&path, &mut |_| {}).unwrap();
    harness
        .state_mut()
        .set_session(kelvin_sculpt::document::session::Session::new(doc));
    harness.state_mut().viewport.options.wireframe = true;
    harness.run();
    harness.snapshot_options("sedan_materials_wireframe", &options(800, 500));
}

/// Mid-grab the mesh is drawn at the start of each frame, ahead of egui (see
/// `Viewport::render_early`); the paint callback only copies it. The image must show the grab.
#[test]
fn snapshot_during_a_grab() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness_sized(800.0, 500.0);
    let at = over_the_mesh(harness.state());
    harness.state_mut().settings.apply_preset(1); // cusped Kelvinlet: a sharp point
    harness.hover_at(at);
    harness.run();
    harness.drag_at(at);
    harness.step();
    for k in 1..=8 {
        harness.hover_at(at + egui::vec2(70.0, -30.0) * (k as f32 / 8.0));
        harness.step();
    }
    assert!(harness.state().viewport.is_grabbing());
    harness.snapshot_options("during_grab", &options(800, 500));
    harness.drop_at(at + egui::vec2(70.0, -30.0));
    harness.run();
}

/// Compare mode after one grab in the middle pane, with the heat map on one scale for all
/// three panes and its colour bar; the side panel with the panes' profiles overlaid.
#[test]
fn snapshot_compare_mode_heat_map() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness_sized(900.0, 560.0);
    assert!(harness.state_mut().enter_compare(3));
    harness.state_mut().viewport.options.heat_map = true;
    harness.run();
    harness.run();
    let at = {
        let c = harness.state().compare.as_ref().expect("compare mode");
        let g = &c.panes.panes()[1].session.document.geometry;
        let (lo, hi) = g.bounds().expect("bounds");
        c.viewport(1)
            .and_then(|v| v.screen_of((lo + hi) * 0.5))
            .expect("in view")
    };
    drag(&mut harness, at, at + egui::vec2(0.0, -40.0));
    harness.hover_at(egui::pos2(895.0, 5.0));
    harness.run();
    harness.snapshot_options("compare_heat_map", &options(900, 560));
}

/// A textured glTF (the milk truck: one JPEG in the GLB for the wheels and the body, the glass
/// and trim in their colours), drawn in its texture, the view's default.
#[test]
fn snapshot_textured_milk_truck() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness_sized(800.0, 500.0);
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../assets/fixtures/CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb");
    let doc = kelvin_sculpt::document::Document::open(&path, &mut |_| {}).unwrap();
    assert!(doc.appearance.is_textured());
    harness
        .state_mut()
        .set_session(kelvin_sculpt::document::session::Session::new(doc));
    harness.run();
    harness.snapshot_options("milk_truck_textured", &options(800, 500));
}

/// The built-in Spot in the red wax matcap, her left half (x > 0) fully masked and a band
/// across her half masked, which the shading darkens.
#[test]
fn snapshot_matcap_and_mask() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness_sized(800.0, 500.0);
    harness.state_mut().viewport.options.shading =
        kelvin_sculpt::render::Shading::Matcap(kelvin_sculpt::render::Matcap::RedWax);
    // through the session's mask, as painting leaves it, and the viewport's upload of it
    let session = harness.state_mut().session_mut().expect("Spot");
    let positions = &session.document.geometry.sets[0].positions;
    let values = positions
        .iter()
        .map(|p| {
            if p.x > 0.0 {
                1.0
            } else if p.y.abs() < 0.1 {
                0.5
            } else {
                0.0
            }
        })
        .collect();
    assert!(session.set_masks(vec![values]));
    harness.state_mut().viewport.mask_changed = true;
    harness.run();
    harness.snapshot_options("spot_matcap_red_wax_masked", &options(800, 500));
}

/// A painted mask shows where it was painted, in the default (textured) shading: masking the
/// upper half of the mesh darkens the upper rows of the view and leaves the lower ones, and
/// masking the lower half the other way round (a mask read with the wrong vertex numbering
/// darkens both alike, or nothing).
#[test]
fn a_mask_darkens_where_it_is_painted() {
    if !gpu_available() {
        return;
    }
    // mean brightness of the view's rows above and below the mesh's middle
    let halves = |upper: bool| {
        let mut harness = app_harness_sized(800.0, 500.0);
        let s = harness.state_mut().session_mut().expect("Spot");
        let p = &s.document.geometry.sets[0].positions;
        let (lo, hi) = s.document.geometry.bounds().expect("bounds");
        let mid = (lo.y + hi.y) * 0.5;
        let mask = p.iter().map(|q| f32::from((q.y > mid) == upper)).collect();
        assert!(s.set_masks(vec![mask]));
        harness.state_mut().viewport.mask_changed = true;
        harness.run();
        let middle = over_the_mesh(harness.state());
        let image = harness.render().expect("rendered");
        let mean = |rows: std::ops::Range<u32>| {
            let mut sum = 0.0;
            let mut n = 0.0;
            for y in rows {
                for x in 320..780 {
                    let px = image.get_pixel(x, y).0;
                    sum += f64::from(px[0]) + f64::from(px[1]) + f64::from(px[2]);
                    n += 1.0;
                }
            }
            sum / n
        };
        let split = middle.y as u32;
        (mean(60..split), mean(split..440))
    };
    let (top_masked, bottom_clear) = halves(true);
    let (top_clear, bottom_masked) = halves(false);
    assert!(
        top_masked < 0.85 * top_clear,
        "upper rows: {top_masked} masked vs {top_clear}"
    );
    assert!(
        bottom_masked < 0.85 * bottom_clear,
        "lower rows: {bottom_masked} masked vs {bottom_clear}"
    );
}
