//! The brush panel through egui_kittest (AccessKit): presets and sliders change the brush.

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use kelvin_sculpt::ui::brush_panel::{BrushSettings, brush_panel_ui};
use kelvinlets::Falloff;

#[test]
fn presets_change_the_brush() {
    let mut harness = Harness::new_ui_state(
        |ui, settings: &mut BrushSettings| {
            brush_panel_ui(ui, settings, 2.0);
        },
        BrushSettings::default(),
    );
    harness.get_by_label("Cusped Bi-Laplacian").click();
    harness.run();
    assert_eq!(
        harness.state().falloff(),
        Falloff::Sharp {
            sharpness: 1.0,
            locality: 2.0
        }
    );
    harness.get_by_label("Tri-scale (2017)").click();
    harness.run();
    assert_eq!(harness.state().falloff(), Falloff::TriScale);
    harness.get_by_label("Kelvinlet").click();
    harness.run();
    assert_eq!(
        harness.state().falloff(),
        Falloff::Sharp {
            sharpness: 0.0,
            locality: 0.0
        }
    );
}
