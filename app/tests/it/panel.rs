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

/// The view options' surface menu picks texture, material colour or a matcap.
#[test]
fn the_surface_menu_switches_between_texture_material_and_matcaps() {
    use kelvin_sculpt::render::{Matcap, Shading};
    use kelvin_sculpt::ui::viewport::shading_ui;
    let mut harness = Harness::new_ui_state(
        |ui, shading: &mut Shading| shading_ui(ui, shading),
        Shading::default(),
    );
    assert_eq!(*harness.state(), Shading::Texture, "textures by default");
    for (label, want) in [
        ("Matcap: chrome", Shading::Matcap(Matcap::Chrome)),
        ("Material colour", Shading::Material),
        ("Matcap: red wax", Shading::Matcap(Matcap::RedWax)),
        ("Texture", Shading::Texture),
    ] {
        harness.get_by_role(egui::accesskit::Role::ComboBox).click();
        harness.run();
        harness.get_by_label(label).click();
        harness.run();
        assert_eq!(*harness.state(), want, "{label}");
    }
}
