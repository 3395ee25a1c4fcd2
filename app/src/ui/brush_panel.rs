//! The brush panel: sliders for ε, ν, sharpness and locality, the presets, and a live plot of
//! the brush's profile.

use super::{plot_export, profile_plot};
use crate::compare::curves::Curve;
use crate::document::field::{BrushKind, Integrator, Tool};
use crate::document::symmetry::{MirrorCenter, Symmetry};
use crate::render::backdrop::Backdrop;
use kelvinlets::{BrushShape, Falloff, Material};
use serde::{Deserialize, Serialize};

/// The brush as the user set it; persisted between runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BrushSettings {
    /// ε as a fraction of the mesh's bounding-box diagonal (so it suits any mesh size).
    pub eps_fraction: f64,
    /// Poisson ratio ν.
    pub nu: f64,
    /// 0 smooth … 1 cusped.
    pub sharpness: f64,
    /// 0 Kelvinlet … 1 Laplacian … 2 bi-Laplacian.
    pub locality: f64,
    /// A 2017 multi-scale preset instead of the sharp blend.
    pub triscale: bool,
    /// Show the log-log plot of |P| instead of the linear profile.
    pub log_plot: bool,
    /// Which brush.
    pub kind: BrushKind,
    /// Integrate the drag as a flow (RK4) rather than one closed-form step.
    pub integrated: bool,
    /// Mirror strokes (and mask dabs) across these axes.
    pub symmetry: Symmetry,
    /// Scales the brush's load: for the grab, the fraction of the pointer's motion that the
    /// grabbed point follows.
    pub strength: f32,
    /// Pen pressure (where the platform reports it) scales the strength.
    pub pressure: bool,
    /// Whether the brush's size is kept in world units or in screen pixels.
    pub radius_unit: RadiusUnit,
    /// ε in screen pixels, for [`RadiusUnit::Screen`].
    pub radius_px: f32,
    /// Move only the connected parts under the brush (set on loading a file: on where the file
    /// has several parts).
    pub connected_only: bool,
    /// The presets pinned to the profile plot: bit i for preset i of [`PRESETS`].
    pub pinned: u8,
}

/// What the brush's size follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum RadiusUnit {
    /// ε is a length on the mesh: zooming in makes the ring larger on screen.
    #[default]
    World,
    /// ε is a number of pixels: the ring keeps its size on screen and ε follows the zoom.
    Screen,
}

impl Default for BrushSettings {
    fn default() -> Self {
        Self {
            eps_fraction: 0.05,
            nu: 0.4,
            sharpness: 0.0,
            locality: 1.0,
            triscale: false,
            log_plot: false,
            kind: BrushKind::Grab,
            integrated: true,
            symmetry: Symmetry::default(),
            strength: 1.0,
            pressure: true,
            radius_unit: RadiusUnit::World,
            radius_px: 60.0,
            connected_only: false,
            pinned: 0,
        }
    }
}

pub use crate::compare::brushes::PRESETS;

impl BrushSettings {
    /// The range of ε as a fraction of the mesh's diagonal (slider and F-key resize).
    pub const EPS_FRACTION_RANGE: (f64, f64) = (1e-3, 0.5);

    /// ε in world units for a mesh of bounding-box diagonal `diagonal`.
    pub fn eps(&self, diagonal: f64) -> f64 {
        self.eps_fraction * diagonal.max(1e-9)
    }

    /// The kernel blend.
    pub fn falloff(&self) -> Falloff {
        if self.triscale {
            Falloff::TriScale
        } else {
            Falloff::Sharp {
                sharpness: self.sharpness.clamp(0.0, 1.0),
                locality: self.locality.clamp(0.0, 2.0),
            }
        }
    }

    /// What a stroke with these settings applies.
    pub fn tool(&self, diagonal: f64) -> Tool {
        let mut tool =
            Tool::grab(self.shape(diagonal)).with_smooth_affine(self.locality.clamp(0.0, 2.0));
        tool.kind = self.kind;
        tool.symmetry = self.symmetry;
        tool.connected_only = self.connected_only;
        tool.integrator = if self.integrated {
            Integrator::Rk4
        } else {
            Integrator::Linear
        };
        tool
    }

    /// The validated brush (sliders keep every value in range).
    pub fn shape(&self, diagonal: f64) -> BrushShape {
        let material = Material::new(1.0, self.nu.clamp(0.0, 0.5)).unwrap_or_default();
        BrushShape::new(self.eps(diagonal), material, self.falloff())
            .or_else(|_| BrushShape::new(1.0, material, Falloff::default()))
            .expect("the default brush is valid")
    }

    /// Applies preset `i` of [`PRESETS`]. Tri-scale has no sharpness or locality; it keeps
    /// the sliders' values, so they come back as they were when it is turned off.
    pub fn apply_preset(&mut self, i: usize) {
        if let Some(&(_, s, l, tri)) = PRESETS.get(i) {
            if !tri {
                self.sharpness = s;
                self.locality = l;
            }
            self.triscale = tri;
        }
    }

    /// Whether preset `i` is pinned to the plot.
    pub fn is_pinned(&self, i: usize) -> bool {
        i < PRESETS.len() && self.pinned & (1 << i) != 0
    }

    /// Pins preset `i` to the plot, or unpins it.
    pub fn set_pinned(&mut self, i: usize, on: bool) {
        if i < PRESETS.len() {
            if on {
                self.pinned |= 1 << i;
            } else {
                self.pinned &= !(1 << i);
            }
        }
    }

    /// The pinned presets, in the presets' order.
    pub fn pinned_presets(&self) -> impl Iterator<Item = usize> + use<> {
        let pinned = *self;
        (0..PRESETS.len()).filter(move |&i| pinned.is_pinned(i))
    }

    /// Which preset the settings match, if any.
    pub fn preset(&self) -> Option<usize> {
        PRESETS.iter().position(|&(_, s, l, tri)| {
            tri == self.triscale && (tri || (s == self.sharpness && l == self.locality))
        })
    }
}

/// `v` with four significant digits, in plain notation from 0.001 to 99 999 (ε is in world
/// units, so its magnitude is the mesh's). A logarithmic slider's own formatting changes the
/// number of decimals as it moves, so the field's width, and the label after it, jumped.
pub fn four_significant_digits(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let magnitude = v.abs().log10().floor();
    if (-3.0..5.0).contains(&magnitude) {
        format!("{v:.*}", (3.0 - magnitude).max(0.0) as usize)
    } else {
        format!("{v:.3e}")
    }
}

/// The panel; returns true when a setting changed.
pub fn brush_panel_ui(ui: &mut egui::Ui, settings: &mut BrushSettings, diagonal: f64) -> bool {
    let changed = brush_controls_ui(ui, settings, diagonal);
    ui.separator();
    profile_plot_ui(ui, settings, diagonal);
    changed
}

/// The panel without its plot (compare mode draws a plot of every pane instead); returns
/// true when a setting changed.
pub fn brush_controls_ui(ui: &mut egui::Ui, settings: &mut BrushSettings, diagonal: f64) -> bool {
    let before = *settings;
    ui.heading("Brush");
    ui.horizontal(|ui| {
        for kind in BrushKind::ALL {
            ui.selectable_value(&mut settings.kind, kind, kind.name())
                .on_hover_text(kind.help());
        }
    });
    ui.checkbox(&mut settings.integrated, "integrate the drag (RK4 flow)")
        .on_hover_text(
            "On: the surface flows along the drag, so long drags keep their shape (and, at \
             ν = 0.5, their volume). Off: the paper's single closed-form step from the \
             stroke's start.",
        );
    ui.horizontal(|ui| {
        ui.add(egui::Slider::new(&mut settings.strength, 0.0..=1.0).text("strength"))
            .on_hover_text(
                "Shift+F: set it with the pointer. Scales the brush: a grab's picked point \
                 follows this fraction of the pointer's motion; a twist turns, a scale \
                 inflates and a pinch strains by this fraction.",
            );
        ui.checkbox(&mut settings.pressure, "pen").on_hover_text(
            "Pen pressure scales the strength where the pen or touch screen reports a force; \
             with a mouse nothing changes.",
        );
    });
    ui.horizontal(|ui| {
        match settings.radius_unit {
            RadiusUnit::World => {
                let mut eps_world = settings.eps(diagonal);
                let (lo, hi) = BrushSettings::EPS_FRACTION_RANGE;
                let (lo, hi) = (diagonal * lo, diagonal * hi);
                ui.add(
                    egui::Slider::new(&mut eps_world, lo..=hi)
                        .logarithmic(true)
                        .custom_formatter(|v, _| four_significant_digits(v))
                        .text("scale ε"),
                );
                settings.eps_fraction = eps_world / diagonal.max(1e-9);
            }
            RadiusUnit::Screen => {
                ui.add(
                    egui::Slider::new(&mut settings.radius_px, 4.0..=400.0)
                        .logarithmic(true)
                        .integer()
                        .suffix(" px")
                        .text("scale ε"),
                )
                .on_hover_text(format!(
                    "ε is now {} in world units, where the pointer is",
                    four_significant_digits(settings.eps(diagonal))
                ));
            }
        }
        let mut screen = settings.radius_unit == RadiusUnit::Screen;
        if ui
            .toggle_value(&mut screen, "px")
            .on_hover_text(
                "Radius in screen pixels: the ring keeps its size on screen and ε follows the \
                 zoom. Off: ε is a length on the mesh, and zooming in makes the ring larger.",
            )
            .changed()
        {
            settings.radius_unit = if screen {
                RadiusUnit::Screen
            } else {
                RadiusUnit::World
            };
        }
    });
    ui.add(egui::Slider::new(&mut settings.nu, 0.0..=0.5).text("Poisson ν"));
    let affine = settings.kind.is_affine();
    ui.add_enabled_ui(!settings.triscale && !affine, |ui| {
        ui.add(egui::Slider::new(&mut settings.sharpness, 0.0..=1.0).text("sharpness"));
    });
    ui.add_enabled_ui(!settings.triscale || affine, |ui| {
        ui.add(egui::Slider::new(&mut settings.locality, 0.0..=2.0).text("locality"));
    });
    if affine {
        ui.label(format!(
            "{} uses the smooth kernels (a cusped one's gradient is discontinuous at the \
             tip): sharpness and tri-scale do not apply; locality: Kelvinlet, Laplacian, \
             bi-Laplacian",
            settings.kind.name()
        ));
    } else if settings.triscale {
        ui.label("Tri-scale (2017): three Kelvinlets at ε, 1.5ε, 2.25ε; sharpness and locality do not apply");
    } else {
        ui.label("sharpness: smooth to cusped; locality: Kelvinlet, Laplacian, bi-Laplacian");
    }
    symmetry_ui(ui, settings);
    ui.checkbox(&mut settings.connected_only, "connected parts only")
        .on_hover_text(
            "Move only the part of the mesh under the brush: a wheel beside the body, or the \
             far side of a thin part that is not joined to this one, stays where it is. On \
             by default for files with several parts.",
        );
    ui.separator();
    ui.label("Presets");
    ui.horizontal_wrapped(|ui| {
        let current = settings.preset();
        for (i, &(name, sharpness, _, tri)) in PRESETS.iter().enumerate() {
            // the affine brushes have no cusped or multi-scale forms
            let offered = !affine || (sharpness == 0.0 && !tri);
            let shown = current == Some(i) && offered;
            if ui
                .add_enabled(offered, egui::Button::selectable(shown, name))
                .clicked()
            {
                settings.apply_preset(i);
            }
        }
    });
    *settings != before
}

/// The mirror toggles and where the planes pass.
fn symmetry_ui(ui: &mut egui::Ui, settings: &mut BrushSettings) {
    ui.horizontal(|ui| {
        ui.label("mirror");
        for (k, name) in ["X", "Y", "Z"].iter().enumerate() {
            let on = settings.symmetry.axes[k];
            if ui
                .add(egui::Button::selectable(on, *name))
                .on_hover_text(format!(
                    "Shift+{name}: mirror strokes and mask across the plane {} = 0 of the \
                     sculpted part's own frame; vertices on the plane stay on it exactly",
                    name.to_lowercase()
                ))
                .clicked()
            {
                settings.symmetry.axes[k] = !on;
            }
        }
        ui.separator();
        ui.add_enabled_ui(settings.symmetry.is_on(), |ui| {
            ui.selectable_value(
                &mut settings.symmetry.center,
                MirrorCenter::Origin,
                "origin",
            )
            .on_hover_text("the planes pass through the sculpted part's local origin (exact)");
            ui.selectable_value(
                &mut settings.symmetry.center,
                MirrorCenter::BoundingBox,
                "box centre",
            )
            .on_hover_text(
                "the planes pass through the centre of its loaded bounding box (symmetric to \
                 rounding: the mirror image of a moved coordinate is rounded; about the origin \
                 it is exact)",
            );
        });
    });
}

/// The brush panel of the 2D canvas: the same settings as [`brush_panel_ui`], less what has
/// no 2D form (the twist, scale and pinch, the flow, the px radius, symmetry, the tri-scale
/// preset). ε is a length on the canvas, a fraction of its `diagonal`. Returns whether a
/// setting changed.
pub fn brush_panel_2d_ui(ui: &mut egui::Ui, settings: &mut BrushSettings, diagonal: f64) -> bool {
    let before = *settings;
    ui.heading("Brush (2D grab)");
    ui.add(egui::Slider::new(&mut settings.strength, 0.0..=1.0).text("strength"))
        .on_hover_text("the grabbed point follows this fraction of the pointer's motion");
    let mut eps_canvas = settings.eps(diagonal);
    let (lo, hi) = BrushSettings::EPS_FRACTION_RANGE;
    ui.add(
        egui::Slider::new(&mut eps_canvas, diagonal * lo..=diagonal * hi)
            .logarithmic(true)
            .custom_formatter(|v, _| four_significant_digits(v))
            .text("scale ε"),
    )
    .on_hover_text("in canvas units: the canvas is 2 units wide");
    settings.eps_fraction = eps_canvas / diagonal.max(1e-9);
    ui.add(egui::Slider::new(&mut settings.nu, 0.0..=0.5).text("Poisson ν"));
    ui.add(egui::Slider::new(&mut settings.sharpness, 0.0..=1.0).text("sharpness"));
    ui.add(egui::Slider::new(&mut settings.locality, 0.0..=2.0).text("locality"));
    ui.label("sharpness: smooth to cusped; locality: Kelvinlet, Laplacian, bi-Laplacian");
    ui.label("Presets");
    ui.horizontal_wrapped(|ui| {
        let current = settings.preset();
        for (i, &(name, _, _, tri)) in PRESETS.iter().enumerate() {
            if tri {
                continue; // the 2017 multi-scale brushes are 3D only here
            }
            if ui
                .add(egui::Button::selectable(current == Some(i), name))
                .clicked()
            {
                settings.apply_preset(i);
            }
        }
    });
    *settings != before
}

/// The profile plot with the presets pinned to it, the numbers under it, and its export.
pub fn profile_plot_ui(ui: &mut egui::Ui, settings: &mut BrushSettings, diagonal: f64) {
    let affine = settings.kind.is_affine();
    ui.horizontal(|ui| {
        ui.label(if affine {
            "Profile |u|/max |u|"
        } else {
            "Profile P(x)/P(0)"
        });
        ui.checkbox(
            &mut settings.log_plot,
            if affine { "log-log" } else { "log-log |P|" },
        );
        profile_plot::pin_menu_ui(ui, settings);
    });
    let curves = profile_plot::profile_curves(settings, diagonal);
    curves_plot_ui(ui, &curves, settings.log_plot, affine);
}

/// Compare mode's plot: every pane's profile in its colour (`curves`), linear or log-log as
/// the active pane's `settings` say, with the numbers and the export under it.
pub fn compare_plot_ui(ui: &mut egui::Ui, settings: &mut BrushSettings, curves: &[Curve]) {
    let affine = settings.kind.is_affine();
    ui.horizontal(|ui| {
        ui.label("Profiles of the panes");
        ui.checkbox(
            &mut settings.log_plot,
            if affine { "log-log" } else { "log-log |P|" },
        );
    });
    curves_plot_ui(ui, curves, settings.log_plot, affine);
}

/// The plot of `curves` on its backdrop, the numbers under it and its export.
fn curves_plot_ui(ui: &mut egui::Ui, curves: &[Curve], log: bool, affine: bool) {
    // the plot's background is an opaque backdrop (see render::backdrop), its outline egui's
    let under = ui.painter().add(egui::Shape::Noop);
    let response = profile_plot::plot_ui(ui, "profile", curves, log, affine, 180.0);
    let rect = response.rect;
    let visuals = ui.visuals();
    ui.painter().set(
        under,
        egui::Shape::Vec(vec![
            Backdrop::shape(rect, visuals.extreme_bg_color),
            egui::Shape::rect_stroke(
                rect,
                0,
                visuals.widgets.noninteractive.bg_stroke,
                egui::StrokeKind::Inside,
            ),
        ]),
    );
    profile_plot::facts_ui(ui, curves);
    plot_export::export_ui(ui, curves);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_set_the_blend_and_are_recognised() {
        let mut s = BrushSettings::default();
        for i in 0..PRESETS.len() {
            s.apply_preset(i);
            assert_eq!(s.preset(), Some(i));
        }
        // Tri-scale leaves the sliders as they were, and the blend comes back with them
        s.apply_preset(3);
        s.apply_preset(5);
        assert_eq!(s.falloff(), Falloff::TriScale);
        assert_eq!((s.sharpness, s.locality), (0.0, 2.0));
        s.triscale = false;
        assert_eq!(s.preset(), Some(3));
        s.apply_preset(4);
        assert_eq!(
            s.falloff(),
            Falloff::Sharp {
                sharpness: 1.0,
                locality: 2.0
            }
        );
    }

    #[test]
    fn eps_shows_four_significant_digits() {
        assert_eq!(four_significant_digits(0.128_78), "0.1288");
        assert_eq!(four_significant_digits(1.0), "1.000");
        assert_eq!(four_significant_digits(12.878), "12.88");
        assert_eq!(four_significant_digits(4321.7), "4322");
        assert_eq!(four_significant_digits(0.001_234_1), "0.001234");
        assert_eq!(four_significant_digits(54_321.2), "54321");
        assert_eq!(four_significant_digits(0.000_123_41), "1.234e-4");
        assert_eq!(four_significant_digits(123_456.0), "1.235e5");
    }

    #[test]
    fn eps_follows_the_mesh_size() {
        let s = BrushSettings::default();
        assert!((s.eps(10.0) - 0.5).abs() < 1e-12);
        assert!((s.shape(10.0).eps() - 0.5).abs() < 1e-12);
    }
}
