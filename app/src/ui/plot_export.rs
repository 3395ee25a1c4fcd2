//! Exporting the profile plot: SVG (the same writer as `figure --profile-svg`) or PNG (the
//! same plots drawn offscreen by egui through wgpu), to a typed path, written atomically and
//! never over an existing file without asking.

use super::profile_plot::{facts_ui, plot_ui};
use crate::compare::curves::Curve;
use crate::compare::svg::profiles_svg;
use crate::document::save::write_atomic;
use crate::render::figure::{headless_render_state, paint, png_bytes};
use std::path::{Path, PathBuf};

/// The two formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlotFormat {
    /// Vector, hand-written.
    Svg,
    /// Pixels, rendered offscreen.
    Png,
}

impl PlotFormat {
    /// The file extension.
    pub fn extension(self) -> &'static str {
        match self {
            PlotFormat::Svg => "svg",
            PlotFormat::Png => "png",
        }
    }
}

/// The size of the exported PNG, pixels.
pub const PNG_SIZE: [u32; 2] = [1000, 460];

/// The typed path with the format's extension (an `.svg` or `.png` typed is replaced).
pub fn target(typed: &str, format: PlotFormat) -> PathBuf {
    let path = super::files::typed_to_path(typed);
    let known = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg") || e.eq_ignore_ascii_case("png"));
    if known {
        path.with_extension(format.extension())
    } else {
        let mut name = path.into_os_string();
        name.push(".");
        name.push(format.extension());
        PathBuf::from(name)
    }
}

/// The plots of `curves` side by side, linear and log-log, with their numbers, as pixels.
pub fn render_png(curves: &[Curve]) -> anyhow::Result<image::RgbaImage> {
    let rs = headless_render_state()?;
    let ctx = egui::Context::default();
    ctx.set_visuals(egui::Visuals::light());
    let affine = curves.iter().all(|c| c.facts.is_none());
    paint(&rs, &ctx, PNG_SIZE, |ui| {
        ui.painter()
            .rect_filled(ui.max_rect(), 0, egui::Color32::WHITE);
        egui::Frame::new().inner_margin(10).show(ui, |ui| {
            ui.columns(2, |columns| {
                plot_ui(&mut columns[0], "linear", curves, false, affine, 300.0);
                plot_ui(&mut columns[1], "log-log", curves, true, affine, 300.0);
            });
            facts_ui(ui, curves);
        });
    })
}

/// Writes `curves` to `path` as `format`; an existing file is replaced only with `overwrite`.
pub fn export(
    path: &Path,
    format: PlotFormat,
    curves: &[Curve],
    overwrite: bool,
) -> anyhow::Result<()> {
    let bytes = match format {
        PlotFormat::Svg => profiles_svg(curves).into_bytes(),
        PlotFormat::Png => png_bytes(&render_png(curves)?)?,
    };
    write_atomic(path, &bytes, overwrite)?;
    Ok(())
}

/// What the export row remembers between frames.
#[derive(Debug, Clone, Default)]
struct ExportState {
    /// The path row is shown (only then: a text field in the panel would take the keyboard
    /// and the window's other dialogs' place as the one text field).
    open: bool,
    typed: String,
    /// A target that exists, waiting for Replace or Cancel.
    asking: Option<(PathBuf, PlotFormat)>,
    /// The last outcome.
    status: Option<Result<String, String>>,
}

/// The export row: *Export plot…* opens a path, SVG and PNG buttons; then the replace
/// question and the outcome.
pub fn export_ui(ui: &mut egui::Ui, curves: &[Curve]) {
    let id = ui.scope_id().with("plot export");
    let mut state: ExportState = ui
        .data_mut(|d| d.get_temp(id))
        .unwrap_or_else(|| ExportState {
            typed: "brush-profile".into(),
            ..ExportState::default()
        });
    // a written file closes the row; a failure keeps it open to fix the path
    let write = |state: &mut ExportState, path: PathBuf, format, overwrite| {
        state.asking = None;
        let outcome = export(&path, format, curves, overwrite);
        state.open = outcome.is_err();
        state.status = Some(match outcome {
            Ok(()) => Ok(format!("wrote {}", path.display())),
            Err(e) => Err(format!("{e:#}")),
        });
    };
    if !state.open {
        if ui
            .button("Export plot…")
            .on_hover_text("Write this plot (linear and log-log, with the table) as SVG or PNG")
            .clicked()
        {
            state.open = true;
            state.status = None;
        }
    } else {
        ui.horizontal(|ui| {
            ui.label("Export plot to");
            ui.add(
                egui::TextEdit::singleline(&mut state.typed)
                    .desired_width(ui.available_width())
                    .hint_text("file name"),
            )
            .on_hover_text(
                "where to write: a path (~ is the home folder); the extension follows the button",
            );
        });
        ui.horizontal(|ui| {
            for format in [PlotFormat::Svg, PlotFormat::Png] {
                let label = format!("Export {}", format.extension().to_uppercase());
                if ui.button(label).clicked() {
                    let path = target(&state.typed, format);
                    if path.exists() {
                        state.asking = Some((path, format));
                        state.status = None;
                    } else {
                        write(&mut state, path, format, false);
                    }
                }
            }
            if ui.button("Close").clicked() {
                state.open = false;
                state.asking = None;
            }
        });
    }
    if let Some((path, format)) = state.asking.clone() {
        ui.horizontal(|ui| {
            let name = path.file_name().map_or_else(
                || path.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            );
            ui.label(format!("{name} exists. Replace it?"));
            if ui.button("Replace").clicked() {
                write(&mut state, path, format, true);
            }
            if ui.button("Cancel").clicked() {
                state.asking = None;
            }
        });
    }
    match &state.status {
        Some(Ok(text)) => {
            ui.label(egui::RichText::new(text).small());
        }
        Some(Err(text)) => {
            ui.colored_label(ui.visuals().error_fg_color, text);
        }
        None => {}
    }
    ui.data_mut(|d| d.insert_temp(id, state));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_extension_follows_the_format() {
        assert_eq!(
            target("a/plot", PlotFormat::Svg),
            PathBuf::from("a/plot.svg")
        );
        assert_eq!(
            target("a/plot.svg", PlotFormat::Png),
            PathBuf::from("a/plot.png")
        );
        assert_eq!(
            target("plot.v2", PlotFormat::Png),
            PathBuf::from("plot.v2.png")
        );
    }
}
