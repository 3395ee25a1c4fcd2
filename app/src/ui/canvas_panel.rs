//! The 2D canvas in the window: the grid drawn with egui's painter (and an image as its
//! texture, if one is loaded), dragged with the brush panel's ε, ν, sharpness and locality.
//! Only input and drawing here; the grid and its history are [`Canvas2d`]'s.

use crate::canvas2d::export::{render_image, save_obj, save_png};
use crate::canvas2d::{Brush2d, CANVAS_SIZE, Canvas2d, CanvasView};
use crate::document::{SaveError, SaveErrorKind, texture};
use crate::ui::brush_panel::BrushSettings;
use egui::{Color32, Key, Modifiers, Pos2, Sense, Stroke};
use glam::DVec2;
use image::RgbaImage;
use kelvinlets::Material;
use std::path::PathBuf;

/// Pixels a side of an exported PNG.
pub const EXPORT_SIDE_PX: u32 = 1024;

/// The canvas' diagonal in canvas units: the brush panel's ε is a fraction of it, as it is of
/// a mesh's bounding-box diagonal in 3D.
pub const CANVAS_DIAGONAL: f64 = CANVAS_SIZE * std::f64::consts::SQRT_2;

/// Which export a "Replace?" question is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ExportKind {
    Png,
    Obj,
}

/// The 2D mode's state: the canvas, its image, and the export fields.
pub struct CanvasPanel {
    /// The grid and its history.
    pub canvas: Canvas2d,
    image: Option<(RgbaImage, egui::TextureHandle)>,
    /// The path typed for "Load image".
    pub image_path: String,
    /// The path typed for the exports (the extension is replaced by .png or .obj).
    pub export_path: String,
    /// An export whose target exists, waiting for "Replace".
    replace: Option<(ExportKind, PathBuf)>,
    /// The last action's outcome, for the panel.
    pub message: Option<String>,
    view: Option<CanvasView>,
}

impl Default for CanvasPanel {
    fn default() -> Self {
        Self {
            canvas: Canvas2d::default(),
            image: None,
            image_path: String::new(),
            export_path: "canvas.png".into(),
            replace: None,
            message: None,
            view: None,
        }
    }
}

impl CanvasPanel {
    /// How the canvas was last shown (None before the first frame).
    pub fn view(&self) -> Option<CanvasView> {
        self.view
    }

    /// The 2D brush for `settings`: the sharp blend of its sharpness and locality (the
    /// tri-scale preset has no 2D form), ε always as a fraction of the canvas' diagonal, so a
    /// stroke's result does not depend on the window size.
    pub fn brush(settings: &BrushSettings) -> Brush2d {
        let material = Material::new(1.0, settings.nu.clamp(0.0, 0.5)).unwrap_or_default();
        let eps = settings.eps(CANVAS_DIAGONAL).clamp(1e-4, Brush2d::MAX_EPS);
        Brush2d::new(
            eps,
            material,
            settings.sharpness.clamp(0.0, 1.0),
            settings.locality.clamp(0.0, 2.0),
        )
        .expect("ε, sharpness and locality are clamped into range")
    }

    /// Ctrl+Z, Ctrl+Shift+Z and Ctrl+Y act on the canvas.
    pub fn shortcuts(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let (undo, redo) = ctx.input_mut(|i| {
            let redo = i.consume_key(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z)
                || i.consume_key(Modifiers::COMMAND, Key::Y);
            (i.consume_key(Modifiers::COMMAND, Key::Z), redo)
        });
        if undo {
            self.canvas.undo();
        }
        if redo {
            self.canvas.redo();
        }
    }

    /// The canvas, filling the space left: drag to grab.
    pub fn canvas_ui(&mut self, ui: &mut egui::Ui, settings: &BrushSettings) {
        let rect = ui.available_rect_before_wrap();
        let view = CanvasView::fit([rect.min.x, rect.min.y], [rect.width(), rect.height()]);
        self.view = Some(view);
        let response = ui.allocate_rect(rect, Sense::drag());
        response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Canvas, true, "2D canvas"));
        let to_canvas = |p: Pos2| view.canvas_from_screen([p.x, p.y]);
        let to_screen = |p: DVec2| {
            let [x, y] = view.screen_from_canvas(p);
            Pos2::new(x, y)
        };
        if response.drag_started()
            && let Some(p) = response.interact_pointer_pos()
        {
            self.canvas
                .begin_stroke(to_canvas(p), Self::brush(settings));
        }
        if self.canvas.is_stroking()
            && let (Some(p), Some(center)) =
                (response.interact_pointer_pos(), self.canvas.stroke_center())
        {
            let strength = f64::from(settings.strength.clamp(0.0, 1.0));
            self.canvas.drag_by((to_canvas(p) - center) * strength);
        }
        if response.drag_stopped() {
            self.canvas.end_stroke();
        }
        if self.canvas.is_stroking() {
            ui.ctx().request_repaint();
        }

        let painter = ui.painter_at(rect);
        let side = view.side_px;
        let square = egui::Rect::from_min_size(
            Pos2::new(view.origin_px[0], view.origin_px[1]),
            egui::vec2(side, side),
        );
        painter.rect_filled(square, 0.0, Color32::from_gray(24));
        let grid = &self.canvas.grid;
        if let Some((_, texture)) = &self.image {
            let mut mesh = egui::Mesh::with_texture(texture.id());
            for (p, uv) in grid.positions.iter().zip(grid.uvs()) {
                mesh.vertices.push(egui::epaint::Vertex {
                    pos: to_screen(*p),
                    uv: Pos2::new(uv.x as f32, uv.y as f32),
                    color: Color32::WHITE,
                });
            }
            mesh.indices = grid.triangles().into_iter().flatten().collect();
            painter.add(mesh);
        }
        let line = Stroke::new(1.0, Color32::from_rgb(150, 190, 230));
        for j in 0..grid.num_y() {
            let row = (0..grid.num_x()).map(|i| to_screen(grid.positions[grid.index(i, j)]));
            painter.line(row.collect(), line);
        }
        for i in 0..grid.num_x() {
            let column = (0..grid.num_y()).map(|j| to_screen(grid.positions[grid.index(i, j)]));
            painter.line(column.collect(), line);
        }
        let ring_px = (settings.eps(CANVAS_DIAGONAL) / view.units_per_px()) as f32;
        let ring_at = self
            .canvas
            .stroke_center()
            .map(to_screen)
            .or_else(|| response.hover_pos());
        if let Some(p) = ring_at {
            painter.circle_stroke(
                p,
                ring_px,
                Stroke::new(1.5, Color32::from_rgb(255, 180, 60)),
            );
        }
    }

    /// The side panel's part for 2D: undo, redo, reset, the image, the exports.
    pub fn controls_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            if ui
                .add_enabled(self.canvas.undo_len() > 0, egui::Button::new("Undo"))
                .on_hover_text("Ctrl+Z")
                .clicked()
            {
                self.canvas.undo();
            }
            if ui
                .add_enabled(self.canvas.redo_len() > 0, egui::Button::new("Redo"))
                .on_hover_text("Ctrl+Shift+Z, Ctrl+Y")
                .clicked()
            {
                self.canvas.redo();
            }
            if ui
                .button("Reset grid")
                .on_hover_text("back to rest (undoable)")
                .clicked()
            {
                self.canvas.reset();
            }
        });
        ui.label("Drag on the canvas to grab; the canvas is 2 units wide at any window size.");
        ui.separator();
        ui.horizontal(|ui| {
            let label = ui.label("Image");
            ui.text_edit_singleline(&mut self.image_path)
                .labelled_by(label.id)
                .on_hover_text("a PNG or JPEG drawn on the grid");
        });
        ui.horizontal(|ui| {
            if ui.button("Load image").clicked() {
                let path = PathBuf::from(self.image_path.trim());
                self.load_image(ui.ctx(), &path);
            }
            if self.image.is_some() && ui.button("Grid only").clicked() {
                self.image = None;
            }
        });
        ui.separator();
        ui.horizontal(|ui| {
            let label = ui.label("Export to");
            ui.text_edit_singleline(&mut self.export_path)
                .labelled_by(label.id);
        });
        ui.horizontal(|ui| {
            if ui.button("Export PNG").clicked() {
                self.export(ExportKind::Png, false);
            }
            if ui.button("Export OBJ").clicked() {
                self.export(ExportKind::Obj, false);
            }
        });
        if let Some((kind, path)) = self.replace.clone() {
            ui.label(format!("{} exists.", path.display()));
            ui.horizontal(|ui| {
                if ui.button("Replace").clicked() {
                    self.export(kind, true);
                }
                if ui.button("Cancel").clicked() {
                    self.replace = None;
                }
            });
        }
        if let Some(m) = &self.message {
            ui.label(m);
        }
    }

    /// The paper's Figure 12 for the canvas: the profile P(x)/P(0) of the 2D Kelvinlet,
    /// Laplacian and bi-Laplacian at the panel's ε and ν, and of the brush's own blend.
    pub fn profile_ui(ui: &mut egui::Ui, settings: &BrushSettings) {
        use egui_plot::{Legend, Line, Plot, PlotPoints};
        const SAMPLES: usize = 200;
        const X_MAX: f64 = 5.0;
        let brush = Self::brush(settings);
        let eps = brush.eps();
        let curve = |b: &Brush2d| -> Vec<[f64; 2]> {
            (0..=SAMPLES)
                .map(|k| {
                    let x = X_MAX * k as f64 / SAMPLES as f64;
                    [x, b.profile(x * eps)]
                })
                .collect()
        };
        let material = Material::new(1.0, settings.nu.clamp(0.0, 0.5)).unwrap_or_default();
        let pure: Vec<(&str, Vec<[f64; 2]>)> = [
            ("Kelvinlet", 0.0),
            ("Laplacian", 1.0),
            ("bi-Laplacian", 2.0),
        ]
        .into_iter()
        .filter_map(|(name, locality)| {
            Brush2d::new(eps, material, 0.0, locality)
                .ok()
                .map(|b| (name, curve(&b)))
        })
        .collect();
        ui.label("2D profiles (Figure 12), x in units of ε");
        Plot::new("canvas2d profile")
            .height(180.0)
            .x_axis_label("x/ε")
            .y_axis_label("P/P(0)")
            .allow_scroll(false)
            .legend(Legend::default().position(egui_plot::Corner::RightTop))
            .show(ui, |plot| {
                for (name, points) in pure {
                    plot.line(Line::new(name, PlotPoints::from(points)).width(1.0));
                }
                plot.line(
                    Line::new("brush", PlotPoints::from(curve(&brush)))
                        .width(2.5)
                        .color(Color32::from_rgb(255, 180, 60)),
                );
            });
    }

    /// Decodes a PNG or JPEG and puts it on the grid.
    pub fn load_image(&mut self, ctx: &egui::Context, path: &std::path::Path) {
        let name = path.display().to_string();
        let decoded = std::fs::read(path)
            .map_err(|e| format!("cannot read {name}: {e}"))
            .and_then(|bytes| texture::decode(&name, &bytes));
        let image = decoded.and_then(|img| {
            RgbaImage::from_raw(img.size[0], img.size[1], img.rgba)
                .ok_or_else(|| format!("{name}: the decoded image has the wrong size"))
        });
        match image {
            Ok(image) => {
                let size = [image.width() as usize, image.height() as usize];
                let colour = egui::ColorImage::from_rgba_unmultiplied(size, image.as_raw());
                let handle = ctx.load_texture("canvas2d image", colour, Default::default());
                self.image = Some((image, handle));
                self.message = Some(format!("loaded {name}"));
            }
            Err(e) => self.message = Some(e),
        }
    }

    fn export(&mut self, kind: ExportKind, overwrite: bool) {
        let ext = match kind {
            ExportKind::Png => "png",
            ExportKind::Obj => "obj",
        };
        let path = PathBuf::from(self.export_path.trim()).with_extension(ext);
        let result: Result<(), SaveError> = match kind {
            ExportKind::Png => {
                let source = self.image.as_ref().map(|(img, _)| img);
                save_png(
                    &render_image(&self.canvas.grid, source, EXPORT_SIDE_PX),
                    &path,
                    overwrite,
                )
            }
            ExportKind::Obj => save_obj(&self.canvas.grid, &path, overwrite),
        };
        self.replace = None;
        match result {
            Ok(()) => self.message = Some(format!("exported {}", path.display())),
            Err(SaveError {
                kind: SaveErrorKind::Exists,
                ..
            }) => {
                self.message = None;
                self.replace = Some((kind, path));
            }
            Err(e) => self.message = Some(format!("cannot export: {e}")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_loaded_image_is_what_the_png_export_samples_and_a_second_export_asks_first() {
        let dir = std::env::temp_dir().join(format!("canvas-panel-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let source = dir.join("red.png");
        RgbaImage::from_pixel(8, 8, image::Rgba([200, 10, 10, 255]))
            .save(&source)
            .unwrap();
        let ctx = egui::Context::default();
        let mut panel = CanvasPanel::default();
        panel.load_image(&ctx, &source);
        assert!(panel.image.is_some(), "{:?}", panel.message);
        panel.export_path = dir.join("out.png").display().to_string();
        panel.export(ExportKind::Png, false);
        let out = image::open(dir.join("out.png")).unwrap().to_rgba8();
        assert_eq!(out.dimensions(), (EXPORT_SIDE_PX, EXPORT_SIDE_PX));
        assert_eq!(out.get_pixel(500, 500).0, [200, 10, 10, 255]);
        // the target exists now: nothing is written until "Replace"
        panel.image = None;
        panel.export(ExportKind::Png, false);
        assert!(panel.replace.is_some());
        let kept = image::open(dir.join("out.png")).unwrap().to_rgba8();
        assert_eq!(kept.get_pixel(500, 500).0, [200, 10, 10, 255]);
        panel.export(ExportKind::Png, true);
        assert!(panel.replace.is_none());
        let replaced = image::open(dir.join("out.png")).unwrap().to_rgba8();
        assert_ne!(replaced.get_pixel(500, 500).0, [200, 10, 10, 255]);
        // a file that is not an image is refused with a message naming it
        panel.load_image(&ctx, &dir.join("out.obj"));
        assert!(panel.message.as_deref().unwrap_or("").contains("out.obj"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
