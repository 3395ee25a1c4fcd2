//! The brush panel's profile plot: the brush being edited and any presets pinned to the plot,
//! overlaid, each in its colour with a legend, linear or log-log (with each curve's far-field
//! slope at its end), and under it the numbers that explain the difference: the slope, where
//! |P| falls to 1% and 0.01%, and whether the tip is cusped.

use super::brush_panel::{BrushSettings, PRESETS};
use crate::compare::brushes::NamedBrush;
use crate::compare::curves::{Curve, LOG_FLOOR, PALETTE};
use crate::compare::quantities::short;
use egui_plot::{Legend, Line, Plot, PlotPoint, PlotPoints, Text};

/// The colour of pinned preset `i` (the brush being edited takes the first).
pub fn pinned_color(i: usize) -> [u8; 3] {
    PALETTE[(1 + i) % PALETTE.len()]
}

/// Samples per curve, linear and log-log: about two pixels a segment (each is a few thin
/// triangles, which software rasterisers pay for by the block).
const SAMPLES: (usize, usize) = (160, 120);

/// The curves the plot shows: the brush as set, then every pinned preset (in the presets'
/// order) with the same ε and ν. For twist, scale and pinch each is the field's radial
/// |u|/max |u|, and presets that brush has no form of (cusped, tri-scale) are left out.
pub fn profile_curves(settings: &BrushSettings, diagonal: f64) -> Vec<Curve> {
    let mut curves = vec![curve_of(
        "this brush",
        PALETTE[0],
        settings,
        diagonal,
        SAMPLES,
    )];
    for i in settings.pinned_presets() {
        let mut preset = *settings;
        preset.apply_preset(i);
        // as the preset buttons: the affine brushes have no cusped or multi-scale forms
        let offered = !settings.kind.is_affine()
            || PRESETS
                .get(i)
                .is_some_and(|&(_, sharpness, _, tri)| sharpness == 0.0 && !tri);
        if offered && let Some(brush) = NamedBrush::preset(i) {
            curves.push(curve_of(
                &brush.label,
                pinned_color(i),
                &preset,
                diagonal,
                SAMPLES,
            ));
        }
    }
    curves
}

/// The profile of a compare pane's brush, labelled and coloured as its pane.
pub fn pane_curve(label: &str, color: [u8; 3], settings: &BrushSettings, diagonal: f64) -> Curve {
    curve_of(label, color, settings, diagonal, SAMPLES)
}

fn curve_of(
    label: &str,
    color: [u8; 3],
    settings: &BrushSettings,
    diagonal: f64,
    samples: (usize, usize),
) -> Curve {
    let shape = settings.shape(diagonal);
    let tool = settings.tool(diagonal);
    match (settings.kind.affine(), &tool.affine) {
        (Some(kind), Ok(affine)) => Curve::sample(
            label,
            color,
            shape.eps(),
            |x| affine.profile(kind, x.abs()),
            samples,
        ),
        _ => Curve::of_shape(label, color, &shape, samples),
    }
}

fn color32([r, g, b]: [u8; 3]) -> egui::Color32 {
    egui::Color32::from_rgb(r, g, b)
}

/// The plot of `curves` (linear, or log-log with the slopes labelled), `height` points tall.
pub fn plot_ui(
    ui: &mut egui::Ui,
    id: &str,
    curves: &[Curve],
    log: bool,
    affine: bool,
    height: f32,
) -> egui::Response {
    let (x_label, y_label) = match (log, affine) {
        (true, false) => ("log₁₀ x/ε", "log₁₀ |P|"),
        (false, false) => ("x/ε", "P/P(0)"),
        (true, true) => ("log₁₀ x/ε", "log₁₀ |u|/max"),
        (false, true) => ("x/ε", "|u|/max"),
    };
    let mut plot = Plot::new(id)
        .height(height)
        .x_axis_label(x_label)
        .y_axis_label(y_label)
        .allow_scroll(false)
        .show_background(false);
    if curves.len() > 1 {
        // where the curves are not: above the flanks of the linear plot, below the start of
        // the log-log one
        let corner = if log {
            egui_plot::Corner::LeftBottom
        } else {
            egui_plot::Corner::RightTop
        };
        plot = plot.legend(Legend::default().position(corner));
    }
    plot.show(ui, |plot| {
        // one slope label where several curves end together with the same slope
        let mut placed: Vec<(String, f64, f64)> = Vec::new();
        for curve in curves {
            let points: Vec<[f64; 2]> = if log {
                curve
                    .log
                    .iter()
                    .copied()
                    .filter(|p| p[1] > LOG_FLOOR)
                    .collect()
            } else {
                curve.linear.clone()
            };
            // a steep curve is labelled where it passes 10⁻⁴ (above the legend), right of it;
            // a slow one at its end, left of it
            let end = points
                .iter()
                .copied()
                .find(|p| p[1] < -4.0)
                .or(points.last().copied());
            plot.line(
                Line::new(curve.label.clone(), PlotPoints::from(points))
                    .color(color32(curve.color)),
            );
            if let (true, Some(facts), Some([x, y])) = (log, curve.facts, end) {
                let label = facts.decay_label();
                let near = |(t, px, py): &(String, f64, f64)| {
                    *t == label && (px - x).abs() < 0.5 && (py - y).abs() < 1.5
                };
                if placed.iter().any(near) {
                    continue;
                }
                placed.push((label, x, y));
                plot.text(
                    // no name: the legend lists the curves only
                    Text::new(
                        "",
                        PlotPoint::new(x, y),
                        egui::RichText::new(facts.decay_label()).color(color32(curve.color)),
                    )
                    .anchor(if x >= crate::compare::curves::LOG_RANGE.1 {
                        egui::Align2::RIGHT_BOTTOM
                    } else {
                        egui::Align2::LEFT_CENTER
                    }),
                );
            }
        }
    })
    .response
}

/// A row per curve: far-field slope, the radii where |P| falls to 1% and to 0.01% (in ε),
/// and the tip.
pub fn facts_ui(ui: &mut egui::Ui, curves: &[Curve]) {
    if curves.iter().all(|c| c.facts.is_none()) {
        return;
    }
    egui::Grid::new("profile facts")
        .striped(true)
        .spacing([8.0, 2.0])
        .show(ui, |ui| {
            for title in ["", "far field", "|P| < 1%", "< 0.01%", "tip"] {
                ui.label(egui::RichText::new(title).small().strong());
            }
            ui.end_row();
            for curve in curves {
                let Some(f) = curve.facts else { continue };
                ui.label(
                    egui::RichText::new(&curve.label)
                        .small()
                        .color(color32(curve.color)),
                );
                ui.label(egui::RichText::new(f.decay_label()).small());
                for r in [f.radius_1_percent, f.radius_1e4] {
                    ui.label(egui::RichText::new(format!("{}ε", short(r / curve.eps))).small())
                        .on_hover_text("beyond this distance from the centre, |P| stays below");
                }
                ui.label(egui::RichText::new(if f.cusped { "cusped" } else { "smooth" }).small());
                ui.end_row();
            }
        });
}

/// The menu that pins presets to the plot.
pub fn pin_menu_ui(ui: &mut egui::Ui, settings: &mut BrushSettings) {
    let count = settings.pinned_presets().count();
    let title = if count == 0 {
        "Pin presets".to_string()
    } else {
        format!("Pinned: {count}")
    };
    ui.menu_button(title, |ui| {
        ui.label("Overlay on the plot:");
        for (i, &(name, ..)) in PRESETS.iter().enumerate() {
            let mut on = settings.is_pinned(i);
            let text = egui::RichText::new(name).color(color32(pinned_color(i)));
            if ui.checkbox(&mut on, text).changed() {
                settings.set_pinned(i, on);
            }
        }
        if ui.button("Unpin all").clicked() {
            settings.pinned = 0;
        }
    })
    .response
    .on_hover_text("Overlay presets on the plot, each in its colour, to compare their falloffs");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::field::BrushKind;

    #[test]
    fn pinned_presets_follow_the_brush_and_keep_their_own_blend() {
        let mut s = BrushSettings::default();
        s.set_pinned(4, true); // Cusped Bi-Laplacian
        s.set_pinned(0, true); // Kelvinlet
        let curves = profile_curves(&s, 2.0);
        let labels: Vec<&str> = curves.iter().map(|c| c.label.as_str()).collect();
        assert_eq!(labels, ["this brush", "Kelvinlet", "Cusped Bi-Laplacian"]);
        let facts: Vec<_> = curves.iter().map(|c| c.facts.unwrap()).collect();
        assert_eq!(facts.iter().map(|f| f.decay).collect::<Vec<_>>(), [3, 1, 9]);
        assert_eq!(
            facts.iter().map(|f| f.cusped).collect::<Vec<_>>(),
            [false, false, true]
        );
        // the same ε: ε = 5% of the diagonal
        assert!(curves.iter().all(|c| (c.eps - 0.1).abs() < 1e-12));
        assert_ne!(curves[1].color, curves[2].color);
        assert_ne!(curves[0].color, curves[1].color);
    }

    #[test]
    fn an_affine_brush_overlays_only_the_presets_it_has() {
        let mut s = BrushSettings {
            kind: BrushKind::Twist,
            ..BrushSettings::default()
        };
        for i in 0..PRESETS.len() {
            s.set_pinned(i, true);
        }
        let curves = profile_curves(&s, 2.0);
        let labels: Vec<&str> = curves.iter().map(|c| c.label.as_str()).collect();
        assert_eq!(
            labels,
            ["this brush", "Kelvinlet", "Laplacian", "Bi-Laplacian"]
        );
        // a twist's radial |u| is 0 at the centre
        assert!(curves.iter().all(|c| c.linear[80][1].abs() < 1e-12));
        assert!(curves.iter().all(|c| c.facts.is_none()));
    }
}
