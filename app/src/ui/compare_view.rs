//! Compare mode's view: the panes of [`crate::compare::panes`] side by side, each a
//! [`Viewport`] of its own copy of the mesh with its own brush, under one camera. A stroke in
//! any pane is repeated in every other pane as the same world-space drag (the same picked
//! point, the same pointer motion in the view plane), each pane's brush reading it with its
//! own type, ε, ν, sharpness, locality and strength. The heat map uses one scale for all
//! panes, shown by a colour bar in world units.

use super::brush_panel::{
    BrushSettings, PRESETS, brush_controls_ui, compare_plot_ui, four_significant_digits,
};
use super::camera::OrbitCamera;
use super::profile_plot;
use super::viewport::{StrokeInput, ViewOptions, Viewport, timed_drag};
use crate::compare::curves::{Curve, PALETTE};
use crate::compare::panes::{self, MAX_PANES, MIN_PANES, Panes};
use crate::document::field::Load;
use crate::document::session::{Pick, Session};
use crate::render::figure::paint_colorbar;
use egui::{Color32, Rect, RichText};
use rayon::prelude::*;
use std::time::Instant;

/// The presets that panes start with, pane by pane: the paper's locality comparison
/// (Kelvinlet, Laplacian, bi-Laplacian), then the cusped bi-Laplacian.
pub const PANE_PRESETS: [usize; MAX_PANES] = [0, 2, 3, 4];

/// Pixels between panes.
const GAP: f32 = 4.0;

/// Pane `i`'s letter: A, B, C, D.
pub fn pane_letter(i: usize) -> char {
    char::from(b'A' + (i % 26) as u8)
}

/// Pane `i`'s colour (sRGB): its frame, its label and its curve on the profile plot.
pub fn pane_color(i: usize) -> [u8; 3] {
    PALETTE[i % PALETTE.len()]
}

fn color32([r, g, b]: [u8; 3]) -> Color32 {
    Color32::from_rgb(r, g, b)
}

/// The brush a new pane `i` starts with: `base` (the document's brush: its type, ε, ν,
/// strength) with the `i`-th of [`PANE_PRESETS`]' blends.
pub fn default_brush(base: &BrushSettings, i: usize) -> BrushSettings {
    let mut brush = *base;
    brush.apply_preset(PANE_PRESETS[i % MAX_PANES]);
    brush.triscale = false;
    brush
}

/// What the kernel blend of `brush` is called: its preset's name, or its sharpness and
/// locality. Twist, scale and pinch use the smooth kernels of their locality.
pub fn blend_name(brush: &BrushSettings) -> String {
    if brush.kind.is_affine() {
        let names = [
            (0.0, "Kelvinlet"),
            (1.0, "Laplacian"),
            (2.0, "Bi-Laplacian"),
        ];
        return match names.iter().find(|(l, _)| *l == brush.locality) {
            Some((_, name)) => (*name).into(),
            None => format!("locality {:.2}", brush.locality),
        };
    }
    match brush.preset().and_then(|i| PRESETS.get(i)) {
        Some(&(name, ..)) => name.into(),
        None => format!(
            "sharpness {:.2}, locality {:.2}",
            brush.sharpness, brush.locality
        ),
    }
}

/// Pane `i`'s label: its letter, its blend and type, and its key parameters (ε in world
/// units on a mesh of diagonal `diagonal`, ν, the strength where it is not full).
pub fn pane_label(i: usize, brush: &BrushSettings, diagonal: f64) -> String {
    let mut label = format!(
        "{} · {} {} · ε {} · ν {:.2}",
        pane_letter(i),
        blend_name(brush),
        brush.kind.name().to_lowercase(),
        four_significant_digits(brush.eps(diagonal)),
        brush.nu
    );
    if brush.strength < 1.0 {
        label += &format!(" · strength {:.2}", brush.strength);
    }
    label
}

/// The panes and their views.
pub struct CompareView {
    /// The panes: their sessions and brushes, the active one, undo.
    pub panes: Panes<BrushSettings>,
    viewports: Vec<Viewport>,
    /// The camera every pane shows.
    pub camera: OrbitCamera,
    /// Where each pane was drawn last frame.
    rects: Vec<Rect>,
    /// Where the brush was over the mesh in the hovered pane last frame.
    ghost: Option<Pick>,
    /// The heat map's scale last frame (world units), when it is shown.
    heat_scale: Option<f32>,
    /// Milliseconds of the last frame's drag updates, every pane's together.
    pub deform_ms: f64,
    base_color: [f32; 3],
    /// Whether the camera was framed for the panes' shape yet (on their first frame).
    framed: bool,
    /// Something a pane has to tell the user in the status bar (a hint after a stroke).
    pub notice: Option<String>,
}

impl CompareView {
    /// `count` panes (2 to 4) on copies of `session`, their brushes from `base` (see
    /// [`default_brush`]), seen by `camera`.
    pub fn new(session: Session, base: &BrushSettings, count: usize, camera: OrbitCamera) -> Self {
        let count = count.clamp(MIN_PANES, MAX_PANES);
        let base_color = session
            .document
            .geometry
            .surfaces
            .first()
            .map_or([0.5; 3], |s| {
                [s.base_color[0], s.base_color[1], s.base_color[2]]
            });
        let others = (1..count).map(|i| default_brush(base, i)).collect();
        let panes = Panes::new(session, default_brush(base, 0), others);
        let mut view = Self {
            panes,
            viewports: Vec::new(),
            camera,
            rects: Vec::new(),
            ghost: None,
            heat_scale: None,
            deform_ms: 0.0,
            base_color,
            framed: false,
            notice: None,
        };
        for i in 0..view.panes.len() {
            view.add_viewport(i);
        }
        view
    }

    /// A viewport for pane `i`, in the smallest renderer view no other pane uses.
    fn add_viewport(&mut self, i: usize) {
        let Some(pane) = self.panes.panes().get(i) else {
            return;
        };
        let used: Vec<usize> = self.viewports.iter().map(|v| v.slot).collect();
        let slot = (1..).find(|s| !used.contains(s)).unwrap_or(1);
        let mut viewport = Viewport::default();
        viewport.slot = slot;
        viewport.record_strokes = true;
        viewport.new_mesh(&pane.session);
        viewport.camera = self.camera;
        self.viewports.push(viewport);
    }

    /// Sets the number of panes (2 to 4): new ones copy the active pane's mesh and take the
    /// next of [`PANE_PRESETS`] on `base`; removed ones (the last) are dropped.
    pub fn set_count(&mut self, count: usize, base: &BrushSettings) {
        let count = count.clamp(MIN_PANES, MAX_PANES);
        while self.panes.len() < count {
            let i = self.panes.len();
            if !self.panes.add(default_brush(base, i)) {
                break;
            }
            self.add_viewport(i);
        }
        while self.panes.len() > count {
            let last = self.panes.len() - 1;
            if !self.panes.remove(last) {
                break;
            }
            self.viewports.truncate(last);
        }
    }

    /// The view of pane `i` (tests: where a point is on screen, the brush under the pointer).
    pub fn viewport(&self, i: usize) -> Option<&Viewport> {
        self.viewports.get(i)
    }

    /// Where pane `i` was drawn last frame.
    pub fn pane_rect(&self, i: usize) -> Option<Rect> {
        self.rects.get(i).copied()
    }

    /// The heat map's shared scale in world units, when it was shown last frame.
    pub fn heat_scale(&self) -> Option<f32> {
        self.heat_scale
    }

    /// Pane `i`'s label (see [`pane_label`]).
    pub fn label(&self, i: usize, diagonal: f64) -> Option<String> {
        let pane = self.panes.panes().get(i)?;
        Some(pane_label(i, &pane.brush, diagonal))
    }

    /// Every pane's profile, in its colour, for the brush panel's plot.
    pub fn curves(&self, diagonal: f64) -> Vec<Curve> {
        self.panes
            .panes()
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let name = format!("{} {}", pane_letter(i), blend_name(&p.brush));
                profile_plot::pane_curve(&name, pane_color(i), &p.brush, diagonal)
            })
            .collect()
    }

    /// Whether a stroke is in progress in some pane.
    pub fn is_grabbing(&self) -> bool {
        self.viewports.iter().any(Viewport::is_grabbing)
    }

    /// Whether some pane's F-key resize is in progress.
    pub fn is_resizing(&self) -> bool {
        self.viewports.iter().any(Viewport::is_resizing)
    }

    /// Frames the mesh (Home) in every pane: all of it in view, in a pane of the shape they
    /// were last drawn in.
    pub fn frame(&mut self) {
        let aspect = self
            .rects
            .first()
            .map_or(1.0, |r| r.width() / r.height().max(1.0));
        if let Some((lo, hi)) = self.panes.active_pane().session.document.geometry.bounds() {
            self.camera.frame(lo, hi);
            // a pane narrower than tall sees less across than up
            let half = (self.camera.fov_y * 0.5).tan();
            let across = (aspect * half).atan();
            if across < self.camera.fov_y * 0.5 {
                self.camera.distance *= (self.camera.fov_y * 0.5).sin() / across.sin().max(1e-3);
            }
        }
        self.framed = true;
    }

    /// While a stroke is in progress, draws every pane's mesh at the start of the frame (see
    /// [`Viewport::render_early`]): llvmpipe rasterises them while egui lays out the frame.
    pub fn render_early(&mut self, render_state: &egui_wgpu::RenderState) {
        if !self.is_grabbing() {
            return;
        }
        for (pane, view) in self.panes.panes().iter().zip(&mut self.viewports) {
            view.render_ahead(render_state, &pane.session);
        }
    }

    /// Undoes the last step in every pane that took it; false when nothing changed.
    pub fn undo(&mut self) -> bool {
        let triangles = self.triangle_counts();
        self.let_go_of_positions();
        let done = self.panes.undo();
        self.history_stepped(&done, &triangles);
        !done.is_empty()
    }

    /// Redoes the last undone step in every pane it was undone in; false when nothing changed.
    pub fn redo(&mut self) -> bool {
        let triangles = self.triangle_counts();
        self.let_go_of_positions();
        let done = self.panes.redo();
        self.history_stepped(&done, &triangles);
        !done.is_empty()
    }

    /// Every view's layout worker lets go of its pane's positions (the step writes them).
    fn let_go_of_positions(&mut self) {
        self.viewports
            .iter_mut()
            .for_each(Viewport::let_go_of_positions);
    }

    fn triangle_counts(&self) -> Vec<usize> {
        self.panes
            .panes()
            .iter()
            .map(|p| p.session.document.geometry.world_triangles.len())
            .collect()
    }

    /// Tells the views of the panes in `done` that their vertices (or, where the number of
    /// triangles changed from `before`, a step from before compare mode undid or redid a
    /// subdivision: their meshes) changed.
    fn history_stepped(&mut self, done: &[usize], before: &[usize]) {
        for &i in done {
            let (Some(pane), Some(view)) = (self.panes.panes().get(i), self.viewports.get_mut(i))
            else {
                continue;
            };
            let now = pane.session.document.geometry.world_triangles.len();
            if before.get(i) == Some(&now) {
                view.vertices_changed();
            } else {
                view.topology_changed();
            }
            view.mask_changed = true;
        }
    }

    /// The side panel in compare mode: the number of panes, which is active, undo and redo,
    /// leaving (true when asked), then the active pane's brush and the profiles of every
    /// pane's. New panes start from `base` (the document's brush).
    pub fn panel_ui(&mut self, ui: &mut egui::Ui, base: &BrushSettings, diagonal: f64) -> bool {
        ui.horizontal(|ui| {
            ui.label("Panes");
            for n in MIN_PANES..=MAX_PANES {
                if ui
                    .add(egui::Button::selectable(
                        self.panes.len() == n,
                        n.to_string(),
                    ))
                    .on_hover_text(
                        "a new pane starts as a copy of the active pane's mesh, with the next \
                         preset (Kelvinlet, Laplacian, Bi-Laplacian, Cusped Bi-Laplacian)",
                    )
                    .clicked()
                {
                    self.set_count(n, base);
                }
            }
            ui.separator();
            ui.label("active");
            for i in 0..self.panes.len() {
                let text = RichText::new(pane_letter(i).to_string())
                    .color(color32(pane_color(i)))
                    .strong();
                if ui
                    .add(egui::Button::selectable(self.panes.active() == i, text))
                    .on_hover_text(
                        "or click the pane: the brush panel edits the active pane's brush",
                    )
                    .clicked()
                {
                    self.panes.set_active(i);
                }
            }
        });
        let mut leave = false;
        let letter = pane_letter(self.panes.active());
        ui.horizontal(|ui| {
            if ui
                .add_enabled(self.panes.can_undo(), egui::Button::new("Undo"))
                .on_hover_text("Ctrl+Z: in every pane")
                .clicked()
            {
                self.undo();
            }
            if ui
                .add_enabled(self.panes.can_redo(), egui::Button::new("Redo"))
                .on_hover_text("Ctrl+Shift+Z, Ctrl+Y: in every pane")
                .clicked()
            {
                self.redo();
            }
            leave = ui
                .button(format!("Keep pane {letter} and leave"))
                .on_hover_text("back to the 3D view with this pane's mesh as the document")
                .clicked();
        });
        ui.label(
            RichText::new(format!(
                "A drag in any pane is repeated in every pane, each with its own brush. \
                 Leaving compare mode keeps the active pane's mesh (now {letter}) as the \
                 document, with its undo history; the other panes are discarded."
            ))
            .small()
            .weak(),
        );
        ui.separator();
        let curves = self.curves(diagonal);
        ui.label(
            RichText::new(format!("Pane {letter}'s brush"))
                .color(color32(pane_color(self.panes.active())))
                .strong(),
        );
        let brush = &mut self.panes.active_pane_mut().brush;
        brush_controls_ui(ui, brush, diagonal);
        ui.separator();
        compare_plot_ui(ui, brush, &curves);
        leave
    }

    /// Leaves compare mode: the active pane's session, its brush, and the camera.
    pub fn finish(self) -> (Session, BrushSettings, OrbitCamera) {
        let (session, brush) = self.panes.into_active();
        (session, brush, self.camera)
    }

    /// The panes: input (a press makes its pane active; strokes repeat in every pane), then
    /// each pane's mesh, label and frame, and the colour bar when the heat map is on.
    /// `options` are the window's view options, `diagonal` the mesh's size as loaded.
    pub fn ui(&mut self, ui: &mut egui::Ui, options: &ViewOptions, diagonal: f64) {
        let area = ui.available_rect_before_wrap();
        ui.allocate_rect(area, egui::Sense::hover());
        let n = self.panes.len();
        self.rects = panes::pane_rects(
            n,
            [area.left(), area.top(), area.width(), area.height()],
            GAP,
        )
        .into_iter()
        .map(|[x, y, w, h]| Rect::from_min_size(egui::pos2(x, y), egui::vec2(w, h)))
        .collect();
        let (pressed, pointer) = ui.input(|i| {
            let pressed = i.pointer.any_pressed().then(|| i.pointer.press_origin());
            (pressed.flatten(), i.pointer.hover_pos())
        });
        if !self.framed {
            self.frame();
        }
        let pane_at = |p: egui::Pos2| self.rects.iter().position(|r| r.contains(p));
        if let Some(k) = pressed.and_then(pane_at) {
            self.panes.set_active(k);
        }
        let hovered = pointer.and_then(pane_at);
        self.heat_scale = options.heat_map.then(|| {
            panes::shared_scale(self.viewports.iter().map(Viewport::max_displacement))
                .unwrap_or(0.0)
        });
        let mut camera = self.camera;
        let mut inputs: Vec<(usize, Vec<StrokeInput>)> = Vec::new();
        let mut loads: Vec<Option<Load>> = vec![None; n];
        let rects = self.rects.clone();
        for (i, ((pane, view), rect)) in self
            .panes
            .panes_mut()
            .iter_mut()
            .zip(&mut self.viewports)
            .zip(rects)
            .enumerate()
        {
            view.camera = camera;
            view.options = *options;
            view.shared_heat_scale = self.heat_scale;
            view.ghost_hover = if hovered == Some(i) { None } else { self.ghost };
            let mut child = ui.new_child(
                egui::UiBuilder::new()
                    .max_rect(rect)
                    .id_salt(("compare pane", i)),
            );
            view.ui(
                &mut child,
                Some(&mut pane.session),
                &mut pane.brush,
                diagonal,
            );
            if view.camera != camera {
                camera = view.camera;
                // the panes drawn before this one follow next frame
                ui.ctx().request_repaint();
            }
            let recorded = view.take_stroke_inputs();
            if !recorded.is_empty() {
                inputs.push((i, recorded));
            }
            if let Some(slot) = loads.get_mut(i) {
                *slot = view.take_deferred_drag();
            }
            if let Some(notice) = view.notice.take() {
                self.notice = Some(format!("pane {}: {notice}", pane_letter(i)));
            }
        }
        self.camera = camera;
        self.ghost = hovered
            .and_then(|i| self.viewports.get(i))
            .and_then(Viewport::hover);
        self.repeat_strokes(inputs, &mut loads, diagonal);
        self.apply_loads(loads);
        self.panes.record();
        self.overlay_ui(ui, diagonal);
    }

    /// Repeats each pane's recorded stroke input in every other pane, with that pane's brush:
    /// begins and ends its stroke, and leaves its load for this frame in `loads`.
    fn repeat_strokes(
        &mut self,
        inputs: Vec<(usize, Vec<StrokeInput>)>,
        loads: &mut [Option<Load>],
        diagonal: f64,
    ) {
        for (from, list) in inputs {
            for input in &list {
                for (j, (pane, view)) in self
                    .panes
                    .panes_mut()
                    .iter_mut()
                    .zip(&mut self.viewports)
                    .enumerate()
                {
                    if j == from {
                        continue;
                    }
                    match input {
                        StrokeInput::Begin { at, instance, pins } => {
                            let tool = pane.brush.tool(diagonal);
                            if pane
                                .session
                                .begin_tool_stroke(*at, *instance, tool, pins)
                                .is_ok()
                            {
                                view.stroke_begun(&pane.session);
                            }
                        }
                        StrokeInput::Move(motion) => {
                            if let Some(slot) = loads.get_mut(j) {
                                *slot = motion.load(&pane.brush, diagonal);
                            }
                        }
                        StrokeInput::End => {
                            // the release frame's own motion first, as in the pane dragged
                            if let Some(load) = loads.get_mut(j).and_then(Option::take) {
                                view.apply_drag(&mut pane.session, load);
                            }
                            if let Some(end) = pane.session.end_stroke() {
                                view.stroke_ended(&end);
                            }
                        }
                    }
                }
            }
        }
    }

    /// Applies this frame's loads, every pane's at once (each pane's mesh is its own).
    fn apply_loads(&mut self, loads: Vec<Option<Load>>) {
        if loads.iter().all(Option::is_none) {
            return;
        }
        let start = Instant::now();
        let results: Vec<Option<(bool, f64)>> = self
            .panes
            .panes_mut()
            .par_iter_mut()
            .zip(loads)
            .map(|(pane, load)| load.map(|l| timed_drag(&mut pane.session, l)))
            .collect();
        // a flow's update to the load it already had (the pointer held still) does nothing,
        // and its time says nothing of the brushes' cost: keep the last real one, as the
        // single view does (see `timed_drag`)
        if results
            .iter()
            .flatten()
            .any(|(_, seconds)| !seconds.is_nan())
        {
            self.deform_ms = start.elapsed().as_secs_f64() * 1e3;
        }
        for ((view, pane), result) in self
            .viewports
            .iter_mut()
            .zip(self.panes.panes())
            .zip(results)
        {
            if let Some((ok, seconds)) = result {
                view.drag_applied(&pane.session, ok, seconds, None);
            }
        }
    }

    /// Each pane's frame (the active one's thick, in its colour) and label, and the colour bar.
    fn overlay_ui(&self, ui: &mut egui::Ui, diagonal: f64) {
        let active = self.panes.active();
        for (i, (pane, rect)) in self.panes.panes().iter().zip(&self.rects).enumerate() {
            let color = color32(pane_color(i));
            let painter = ui.painter();
            let frame = if i == active {
                egui::Stroke::new(3.0, color)
            } else {
                egui::Stroke::new(1.0, Color32::from_gray(70))
            };
            painter.rect_stroke(*rect, 0, frame, egui::StrokeKind::Inside);
            let mut text = pane_label(i, &pane.brush, diagonal);
            if i == active {
                text += " · active";
            }
            let under = painter.add(egui::Shape::Noop);
            let at = rect.shrink(8.0);
            let label = ui.put(
                Rect::from_min_size(at.min, egui::vec2(at.width(), 20.0)),
                egui::Label::new(RichText::new(text).color(color).strong())
                    .selectable(false)
                    .truncate(),
            );
            ui.painter().set(
                under,
                egui::Shape::rect_filled(label.rect.expand(4.0), 3, Color32::from_black_alpha(170)),
            );
        }
        if let Some(scale) = self.heat_scale
            && let (Some(first), Some(last)) = (self.rects.first(), self.rects.last())
        {
            let area = first.union(*last);
            let bar = Rect::from_center_size(
                egui::pos2(area.center().x + 60.0, area.bottom() - 40.0),
                egui::vec2((area.width() * 0.4).clamp(120.0, 420.0).round(), 12.0),
            );
            ui.painter().rect_filled(
                Rect::from_min_max(
                    egui::pos2(bar.left() - 130.0, bar.top() - 8.0),
                    egui::pos2(bar.right() + 16.0, bar.bottom() + 24.0),
                ),
                3,
                Color32::from_black_alpha(190),
            );
            paint_colorbar(
                ui.painter(),
                bar,
                scale.max(1e-6 * diagonal as f32),
                self.base_color,
                Color32::from_gray(230),
                Color32::from_gray(150),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::field::BrushKind;

    #[test]
    fn panes_start_with_the_locality_presets_on_the_documents_brush() {
        let base = BrushSettings {
            eps_fraction: 0.1,
            nu: 0.3,
            kind: BrushKind::Grab,
            ..BrushSettings::default()
        };
        let names: Vec<String> = (0..4)
            .map(|i| blend_name(&default_brush(&base, i)))
            .collect();
        assert_eq!(
            names,
            [
                "Kelvinlet",
                "Laplacian",
                "Bi-Laplacian",
                "Cusped Bi-Laplacian"
            ]
        );
        let b = default_brush(&base, 1);
        assert_eq!((b.eps_fraction, b.nu, b.kind), (0.1, 0.3, BrushKind::Grab));
        // a tri-scale document brush does not make every pane tri-scale
        let tri = BrushSettings {
            triscale: true,
            ..base
        };
        assert_eq!(blend_name(&default_brush(&tri, 2)), "Bi-Laplacian");
    }

    #[test]
    fn a_label_names_the_brush_and_its_key_parameters() {
        let mut b = default_brush(&BrushSettings::default(), 1);
        b.nu = 0.45;
        assert_eq!(
            pane_label(1, &b, 2.0),
            "B · Laplacian grab · ε 0.1000 · ν 0.45"
        );
        b.sharpness = 0.5;
        b.locality = 1.5;
        b.strength = 0.5;
        assert_eq!(
            pane_label(2, &b, 2.0),
            "C · sharpness 0.50, locality 1.50 grab · ε 0.1000 · ν 0.45 · strength 0.50"
        );
        b.kind = BrushKind::Twist;
        b.locality = 2.0;
        assert_eq!(
            pane_label(0, &b, 2.0),
            "A · Bi-Laplacian twist · ε 0.1000 · ν 0.45 · strength 0.50"
        );
        assert_eq!(pane_letter(3), 'D');
        assert_ne!(pane_color(0), pane_color(1));
    }
}
