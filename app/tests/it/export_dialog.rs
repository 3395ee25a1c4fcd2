//! The Export dialog through egui_kittest (AccessKit, no renderer): the morph-target option
//! reaches the export request, and its name field shows only while the option is on.

use egui::accesskit::Role;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use kelvin_sculpt::ui::files::{Browse, Dialog, Request, dialog_ui};
use std::path::PathBuf;

/// The dialog and what it asked for: (path, morph target) of each export request.
struct State {
    dialog: Dialog,
    browse: Option<Browse>,
    requests: Vec<(PathBuf, Option<String>)>,
}

fn harness(path: &str) -> Harness<'static, State> {
    Harness::new_ui_state(
        |ui, s: &mut State| {
            let ctx = ui.ctx().clone();
            let (request, _keep) = dialog_ui(&ctx, &mut s.dialog, &mut s.browse);
            if let Some(Request::Export { path, options, .. }) = request {
                s.requests.push((path, options.morph_target));
            }
        },
        State {
            dialog: Dialog::Export {
                path: path.into(),
                error: None,
                confirm_replace: false,
                then_quit: false,
                as_morph: false,
                morph_name: "sculpt".into(),
            },
            browse: None,
            requests: Vec::new(),
        },
    )
}

#[test]
fn the_morph_target_option_reaches_the_export() {
    let dir = std::env::temp_dir().join(format!("kelvin-dialog-{}", std::process::id()));
    let out = dir.join("out.glb");
    let mut harness = harness(out.to_str().unwrap());
    harness.run();
    // off: one text field (the path), and the export bakes
    assert_eq!(harness.get_all_by_role(Role::TextInput).count(), 1);
    harness
        .get_by_role_and_label(Role::Button, "Export")
        .click();
    harness.run();
    assert_eq!(harness.state().requests, [(out.clone(), None)]);
    // on: the name field appears with the default name, which can be changed
    harness
        .get_by_role_and_label(Role::CheckBox, "as a morph target named")
        .click();
    harness.run();
    let fields: Vec<_> = harness.get_all_by_role(Role::TextInput).collect();
    assert_eq!(fields.len(), 2);
    fields[1].focus();
    harness.run();
    harness.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    harness.run();
    harness
        .get_all_by_role(Role::TextInput)
        .nth(1)
        .unwrap()
        .type_text("bulge");
    harness.run();
    harness
        .get_by_role_and_label(Role::Button, "Export")
        .click();
    harness.run();
    assert_eq!(
        harness.state().requests[1..],
        [(out.clone(), Some("bulge".into()))]
    );
    // the dialog keeps the typed name
    let Dialog::Export { morph_name, .. } = &harness.state().dialog else {
        panic!("the export dialog");
    };
    assert_eq!(morph_name, "bulge");
}
