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

fn panel_harness(settings: BrushSettings) -> Harness<'static, BrushSettings> {
    Harness::builder()
        .with_size(egui::vec2(420.0, 900.0))
        .build_ui_state(
            |ui, settings: &mut BrushSettings| {
                brush_panel_ui(ui, settings, 2.0);
            },
            settings,
        )
}

/// Issue 17, part 2: presets pinned to the plot through its menu are overlaid, and the table
/// under the plot gives each curve's far-field slope, its 1% and 0.01% radii and its tip.
#[test]
fn pinned_presets_are_overlaid_with_their_numbers() {
    use egui::accesskit::Role;
    let mut harness = panel_harness(BrushSettings::default());
    harness.run();
    // the brush alone: Laplacian, O(1/r³), smooth
    assert!(harness.query_by_label("O(1/r³)").is_some());
    assert!(harness.query_by_label("O(1/r⁹)").is_none());
    assert!(harness.query_by_label("cusped").is_none());
    for (title, preset) in [
        ("Pin presets", "Cusped Bi-Laplacian"),
        ("Pinned: 1", "Kelvinlet"),
    ] {
        // the menu may still be open from the last click
        if harness
            .query_by_role_and_label(Role::CheckBox, preset)
            .is_none()
        {
            harness.get_by_label(title).click();
            harness.run();
        }
        harness
            .get_by_role_and_label(Role::CheckBox, preset)
            .click();
        harness.run();
    }
    assert_eq!(harness.state().pinned_presets().collect::<Vec<_>>(), [0, 4]);
    assert!(harness.state().is_pinned(4), "Cusped Bi-Laplacian pinned");
    // pinning changes the plot, not the brush
    assert_eq!(
        harness.state().falloff(),
        BrushSettings::default().falloff()
    );
    // this brush and the Kelvinlet are smooth, the pinned bi-Laplacian cusped
    for (text, count) in [
        ("O(1/r⁹)", 1),
        ("O(1/r³)", 1),
        ("O(1/r)", 1),
        ("cusped", 1),
        ("smooth", 2),
    ] {
        assert_eq!(harness.query_all_by_label(text).count(), count, "{text}");
    }
    // the 1% radius of the Laplacian brush, in ε (an independent bisection of its profile)
    let shape = harness.state().shape(2.0);
    let (mut lo, mut hi) = (shape.eps(), 100.0 * shape.eps());
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if shape.profile(mid).abs() > 0.01 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let radius = format!(
        "{}ε",
        kelvin_sculpt::compare::quantities::short(lo / shape.eps())
    );
    assert!(
        harness.query_by_label(&radius).is_some(),
        "{radius} not in the table"
    );
    harness.state_mut().set_pinned(4, false);
    harness.run();
    assert!(harness.query_by_label("O(1/r⁹)").is_none(), "unpinned");
}

/// The export row writes the SVG where typed, asks before replacing it, and Cancel keeps the
/// old file.
#[test]
fn the_plot_exports_as_svg_and_asks_before_replacing() {
    use egui::accesskit::Role;
    let dir = std::env::temp_dir().join(format!("kelvin-plot-export-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let stem = dir.join("plot");
    let svg = dir.join("plot.svg");
    let mut settings = BrushSettings::default();
    settings.set_pinned(0, true);
    let mut harness = panel_harness(settings);
    harness.run();
    // no text field until asked for (the window's dialogs find theirs as the only one)
    assert_eq!(harness.query_all_by_role(Role::TextInput).count(), 0);
    harness.get_by_label("Export plot…").click();
    harness.run();
    let field = harness
        .get_all_by_role(Role::TextInput)
        .last()
        .expect("the export path");
    field.focus();
    harness.run();
    harness.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    harness.run();
    harness
        .get_all_by_role(Role::TextInput)
        .last()
        .unwrap()
        .type_text(stem.to_str().unwrap());
    harness.run();
    harness.get_by_label("Export SVG").click();
    harness.run();
    let text = std::fs::read_to_string(&svg).expect("the SVG was written");
    assert!(text.contains("this brush") && text.contains("Kelvinlet"));
    assert!(
        harness
            .query_by_label(&format!("wrote {}", svg.display()))
            .is_some()
    );
    // again: it asks; Cancel keeps the file as it was
    std::fs::write(&svg, "mine").unwrap();
    harness.get_by_label("Export plot…").click();
    harness.run();
    harness.get_by_label("Export SVG").click();
    harness.run();
    assert!(
        harness
            .query_by_label("plot.svg exists. Replace it?")
            .is_some()
    );
    harness.get_by_label("Cancel").click();
    harness.run();
    assert_eq!(std::fs::read_to_string(&svg).unwrap(), "mine");
    harness.get_by_label("Export SVG").click();
    harness.run();
    harness.get_by_label("Replace").click();
    harness.run();
    assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
    let _ = std::fs::remove_dir_all(&dir);
}
