//! Issue 17, part 4: the 2D canvas through egui_kittest. A drag on the canvas moves grid
//! vertices, Ctrl+Z puts them back bit for bit and Ctrl+Shift+Z brings the stroke back; the
//! "2D" tab of the whole app does the same; a small snapshot shows the warped grid.

use crate::window::{app_harness_sized, gpu_available};
use egui::{Key, Modifiers, Pos2};
use egui_kittest::kittest::Queryable;
use egui_kittest::{Harness, SnapshotOptions};
use glam::DVec2;
use kelvin_sculpt::canvas2d::CanvasView;
use kelvin_sculpt::ui::app::{Mode, SculptApp};
use kelvin_sculpt::ui::brush_panel::BrushSettings;
use kelvin_sculpt::ui::canvas_panel::CanvasPanel;

/// The canvas alone, with the brush settings it reads.
struct CanvasOnly {
    panel: CanvasPanel,
    settings: BrushSettings,
}

impl eframe::App for CanvasOnly {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.panel.shortcuts(ui.ctx());
        egui::CentralPanel::default().show(ui, |ui| {
            self.panel.canvas_ui(ui, &self.settings);
        });
    }
}

fn bits(positions: &[DVec2]) -> Vec<[u64; 2]> {
    positions
        .iter()
        .map(|p| [p.x.to_bits(), p.y.to_bits()])
        .collect()
}

fn screen(view: CanvasView, p: DVec2) -> Pos2 {
    let [x, y] = view.screen_from_canvas(p);
    Pos2::new(x, y)
}

/// A press at `from`, eight moves, a release at `to`.
fn drag<S>(harness: &mut Harness<'_, S>, from: Pos2, to: Pos2) {
    harness.hover_at(from);
    harness.run();
    harness.drag_at(from);
    harness.step();
    for k in 1..=8 {
        harness.hover_at(from + (to - from) * (k as f32 / 8.0));
        harness.step();
    }
    harness.drop_at(to);
    harness.run();
}

fn canvas_harness(settings: BrushSettings) -> Harness<'static, CanvasOnly> {
    let mut harness = Harness::builder()
        .with_size(egui::vec2(400.0, 400.0))
        .build_eframe(|_| CanvasOnly {
            panel: CanvasPanel::default(),
            settings,
        });
    harness.run();
    harness
}

#[test]
fn a_drag_on_the_canvas_moves_the_grid_and_undo_restores_it_bit_for_bit() {
    let mut harness = canvas_harness(BrushSettings::default());
    let rest = bits(&harness.state().panel.canvas.grid.positions);
    let view = harness.state().panel.view().expect("the canvas was drawn");
    let grid = &harness.state().panel.canvas.grid;
    let centre = grid.index(grid.num_x() / 2, grid.num_y() / 2);
    let from = screen(view, grid.positions[centre]);
    drag(&mut harness, from, from + egui::vec2(40.0, -20.0));

    let state = harness.state();
    assert!(
        !state.panel.canvas.is_stroking(),
        "the release ended the stroke"
    );
    assert_eq!(state.panel.canvas.undo_len(), 1);
    let after = &state.panel.canvas.grid.positions;
    let moved = bits(after)
        .iter()
        .zip(&rest)
        .filter(|(a, b)| a != b)
        .count();
    assert!(moved > 100, "only {moved} vertices moved");
    // the grabbed vertex followed the pointer: 40 px right, 20 px up, in canvas units
    let want = DVec2::new(40.0, -20.0) * view.units_per_px();
    assert!(
        (after[centre] - want).length() < 1e-3,
        "{} vs {want}",
        after[centre]
    );
    let dragged = bits(after);

    harness.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    harness.run();
    assert_eq!(bits(&harness.state().panel.canvas.grid.positions), rest);
    harness.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    harness.run();
    assert_eq!(bits(&harness.state().panel.canvas.grid.positions), dragged);
}

#[test]
fn the_2d_tab_of_the_window_drags_and_undoes_the_canvas() {
    if !gpu_available() {
        return;
    }
    let mut harness = app_harness_sized(900.0, 600.0);
    harness.get_by_label("2D").click();
    harness.run();
    assert_eq!(harness.state().mode, Mode::Canvas2d);
    let app: &SculptApp = harness.state();
    let view = app.canvas.view().expect("the canvas is shown");
    let rest = bits(&app.canvas.canvas.grid.positions);
    let from = screen(view, DVec2::new(0.1, 0.0));
    drag(&mut harness, from, from + egui::vec2(0.0, 50.0));
    let after = bits(&harness.state().canvas.canvas.grid.positions);
    assert_ne!(after, rest, "the drag moved the grid");
    harness.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    harness.run();
    assert_eq!(bits(&harness.state().canvas.canvas.grid.positions), rest);
    harness.get_by_label("3D").click();
    harness.run();
    assert_eq!(harness.state().mode, Mode::Sculpt);
}

#[test]
fn snapshot_canvas_after_a_compressible_grab() {
    if !gpu_available() {
        return;
    }
    let settings = BrushSettings {
        nu: 0.0,
        eps_fraction: 0.08,
        ..BrushSettings::default()
    };
    let mut harness = Harness::builder()
        .with_size(egui::vec2(320.0, 320.0))
        .wgpu()
        .build_eframe(|_| CanvasOnly {
            panel: CanvasPanel::default(),
            settings,
        });
    harness.run();
    let view = harness.state().panel.view().expect("drawn");
    let from = screen(view, DVec2::ZERO);
    drag(&mut harness, from, from + egui::vec2(30.0, 0.0));
    harness.hover_at(egui::pos2(318.0, 318.0));
    harness.run();
    let options = SnapshotOptions::new()
        .output_path(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/snapshots"))
        .max_failed_pixels(320 * 320 / 100);
    harness.snapshot_options("canvas2d_compressible_grab", &options);
}
