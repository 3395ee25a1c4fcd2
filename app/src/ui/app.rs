//! The `eframe::App`: side panel, status bar, and the 3D viewport with camera and brush input.

use super::brush_panel::{BrushSettings, brush_panel_ui};
use super::camera::OrbitCamera;
use crate::document::session::{Pick, Session};
use crate::document::{Document, Format, LoadError};
use crate::render::{MeshUpload, Uniforms, ViewportCallback, ViewportResources};
use egui::{Color32, PointerButton, Pos2, Sense, Stroke as LineStroke};
use glam::{Vec2, Vec3, Vec4};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{Receiver, channel};
use std::time::Instant;

/// The built-in mesh: Keenan Crane's Spot (public domain), embedded in the binary.
const DEFAULT_MESH: &[u8] = include_bytes!("../../../assets/fixtures/spot/spot_quadrangulated.obj");

/// Loads the built-in mesh.
pub fn default_document() -> Result<Document, LoadError> {
    Document::from_bytes(
        Path::new("spot.obj"),
        Format::Obj,
        DEFAULT_MESH.to_vec(),
        &mut |_| {},
    )
}

/// Opens the window on `file`, or on the built-in mesh.
pub fn run(file: Option<PathBuf>) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 800.0])
            .with_title("Kelvin Sculpt"),
        depth_buffer: 24,
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "Kelvin Sculpt",
        options,
        Box::new(move |cc| Ok(Box::new(SculptApp::new(cc, file)))),
    )
    .map_err(|e| anyhow::anyhow!("could not open the window: {e}"))
}

enum Gesture {
    None,
    Grab { anchor: Vec3, plane_normal: Vec3 },
    Orbit,
    Pan,
}

struct Loading {
    path: PathBuf,
    progress: Arc<AtomicU32>,
    result: Receiver<Result<Session, LoadError>>,
}

/// The application state.
pub struct SculptApp {
    session: Option<Session>,
    /// Brush settings (persisted).
    pub settings: BrushSettings,
    camera: OrbitCamera,
    gesture: Gesture,
    hover: Option<Pick>,
    loading: Option<Loading>,
    message: Option<String>,
    mesh_version: u64,
    topology_version: u64,
    uploaded: (u64, u64),
    deform_ms: f64,
    frame_ms: f64,
    last_frame: Option<Instant>,
    title: String,
    diagonal: f64,
}

impl SculptApp {
    /// Sets up GPU resources and starts loading `file` (or the built-in mesh).
    pub fn new(cc: &eframe::CreationContext<'_>, file: Option<PathBuf>) -> Self {
        if let Some(rs) = &cc.wgpu_render_state {
            let resources = ViewportResources::new(&rs.device, rs.target_format);
            rs.renderer.write().callback_resources.insert(resources);
        }
        let settings = cc
            .storage
            .and_then(|s| eframe::get_value(s, "brush"))
            .unwrap_or_default();
        let mut app = Self::headless(settings);
        match file {
            Some(path) => app.open(path),
            None => match default_document() {
                Ok(doc) => app.set_session(Session::new(doc)),
                Err(e) => app.message = Some(e.to_string()),
            },
        }
        app
    }

    /// The app without a window (tests drive it through egui directly).
    pub fn headless(settings: BrushSettings) -> Self {
        Self {
            session: None,
            settings,
            camera: OrbitCamera::default(),
            gesture: Gesture::None,
            hover: None,
            loading: None,
            message: None,
            mesh_version: 1,
            topology_version: 1,
            uploaded: (0, 0),
            deform_ms: 0.0,
            frame_ms: 0.0,
            last_frame: None,
            title: String::new(),
            diagonal: 1.0,
        }
    }

    /// The open session, if any.
    pub fn session(&self) -> Option<&Session> {
        self.session.as_ref()
    }

    /// Replaces the open document and frames it.
    pub fn set_session(&mut self, session: Session) {
        if let Some((lo, hi)) = session.document.geometry.bounds() {
            self.camera.frame(lo, hi);
            self.diagonal = ((hi - lo).length() as f64).max(1e-9);
        }
        self.session = Some(session);
        self.mesh_version += 1;
        self.topology_version += 1;
        self.gesture = Gesture::None;
    }

    /// Starts loading `path` on a worker thread; the current mesh stays until it succeeds.
    pub fn open(&mut self, path: PathBuf) {
        let progress = Arc::new(AtomicU32::new(0));
        let (tx, rx) = channel();
        let (p, prog) = (path.clone(), progress.clone());
        std::thread::spawn(move || {
            let doc = Document::open(&p, &mut |f| prog.store(f.to_bits(), Ordering::Relaxed));
            let _ = tx.send(doc.map(Session::new));
        });
        self.loading = Some(Loading {
            path,
            progress,
            result: rx,
        });
    }

    fn poll_loading(&mut self) {
        let Some(loading) = &self.loading else { return };
        match loading.result.try_recv() {
            Ok(Ok(session)) => {
                self.loading = None;
                self.message = None;
                self.set_session(session);
            }
            Ok(Err(e)) => {
                self.loading = None;
                self.message = Some(e.to_string());
            }
            Err(std::sync::mpsc::TryRecvError::Empty) => {}
            Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                self.message = Some(format!("loading {} failed", loading.path.display()));
                self.loading = None;
            }
        }
    }

    /// The mesh's bounding-box diagonal as loaded: ε is set relative to it, so it is measured
    /// once per document (not per frame, and the brush does not resize as the mesh is pulled).
    fn diagonal(&self) -> f64 {
        self.diagonal
    }

    /// Undo (Ctrl+Z).
    pub fn undo(&mut self) {
        if let Some(s) = &mut self.session
            && s.undo()
        {
            self.mesh_version += 1;
        }
    }

    /// Redo (Ctrl+Shift+Z, Ctrl+Y).
    pub fn redo(&mut self) {
        if let Some(s) = &mut self.session
            && s.redo()
        {
            self.mesh_version += 1;
        }
    }

    fn shortcuts(&mut self, ctx: &egui::Context) {
        let (undo, redo, home) = ctx.input_mut(|i| {
            let redo = i.consume_key(
                egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
                egui::Key::Z,
            ) || i.consume_key(egui::Modifiers::COMMAND, egui::Key::Y);
            let undo = i.consume_key(egui::Modifiers::COMMAND, egui::Key::Z);
            let home = i.consume_key(egui::Modifiers::NONE, egui::Key::Home);
            (undo, redo, home)
        });
        if undo {
            self.undo();
        }
        if redo {
            self.redo();
        }
        if home
            && let Some((lo, hi)) = self
                .session
                .as_ref()
                .and_then(|s| s.document.geometry.bounds())
        {
            self.camera.frame(lo, hi);
        }
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .filter(|p| !p.as_os_str().is_empty())
                .collect()
        });
        if let Some(path) = dropped.into_iter().next() {
            self.open(path);
        }
    }

    fn update_title(&mut self, ctx: &egui::Context) {
        let title = match &self.session {
            Some(s) => {
                let name = s
                    .document
                    .path
                    .file_name()
                    .map_or_else(|| "untitled".into(), |n| n.to_string_lossy().into_owned());
                format!(
                    "Kelvin Sculpt — {name}{}",
                    if s.is_modified() { " •" } else { "" }
                )
            }
            None => "Kelvin Sculpt".into(),
        };
        if title != self.title {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.title = title;
        }
    }

    fn status_ui(&self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            if let Some(l) = &self.loading {
                let f = f32::from_bits(l.progress.load(Ordering::Relaxed));
                ui.add(
                    egui::ProgressBar::new(f)
                        .desired_width(160.0)
                        .text(format!("loading {}", l.path.display())),
                );
            }
            if let Some(m) = &self.message {
                ui.colored_label(Color32::from_rgb(255, 120, 100), m);
            }
            if let Some(s) = &self.session {
                let g = &s.document.geometry;
                ui.label(format!(
                    "{} vertices, {} triangles",
                    g.num_world_vertices(),
                    g.world_triangles.len()
                ));
            }
            ui.label(format!(
                "deform {:.2} ms · frame {:.1} ms",
                self.deform_ms, self.frame_ms
            ));
        });
    }

    fn viewport_ui(&mut self, ui: &mut egui::Ui) {
        let rect = ui.available_rect_before_wrap();
        let response = ui.allocate_rect(rect, Sense::click_and_drag());
        let aspect = rect.width() / rect.height().max(1.0);
        let ndc = |p: Pos2| {
            Vec2::new(
                (p.x - rect.left()) / rect.width() * 2.0 - 1.0,
                1.0 - (p.y - rect.top()) / rect.height() * 2.0,
            )
        };
        let (modifiers, scroll) = ui.input(|i| (i.modifiers, i.smooth_scroll_delta.y));
        let diagonal = self.diagonal();
        // gestures
        if response.drag_started() {
            let primary = response.dragged_by(PointerButton::Primary);
            let middle = response.dragged_by(PointerButton::Middle);
            self.gesture = if middle && modifiers.shift {
                Gesture::Pan
            } else if middle || (primary && modifiers.alt) {
                Gesture::Orbit
            } else if primary {
                let origin = response.interact_pointer_pos().map(ndc);
                match (origin, &mut self.session) {
                    (Some(at), Some(session)) => {
                        let ray = self.camera.ray(at, aspect);
                        match session.pick(ray.origin, ray.direction) {
                            Some(pick)
                                if session
                                    .begin_stroke(pick, self.settings.shape(diagonal))
                                    .is_ok() =>
                            {
                                Gesture::Grab {
                                    anchor: pick.hit.point,
                                    plane_normal: self.camera.backward(),
                                }
                            }
                            _ => Gesture::Orbit,
                        }
                    }
                    _ => Gesture::None,
                }
            } else {
                Gesture::None
            };
        }
        if response.dragged() {
            let delta = response.drag_delta();
            match self.gesture {
                Gesture::Orbit => self.camera.orbit(Vec2::new(delta.x, delta.y) * 0.008),
                Gesture::Pan => self.camera.pan(
                    Vec2::new(delta.x / rect.width() * 2.0, -delta.y / rect.height() * 2.0),
                    aspect,
                ),
                Gesture::Grab {
                    anchor,
                    plane_normal,
                } => {
                    if let (Some(p), Some(session)) =
                        (response.interact_pointer_pos(), &mut self.session)
                    {
                        let ray = self.camera.ray(ndc(p), aspect);
                        let denom = ray.direction.dot(plane_normal);
                        if denom.abs() > 1e-6 {
                            let t = (anchor - ray.origin).dot(plane_normal) / denom;
                            let target = ray.origin + ray.direction * t;
                            let start = Instant::now();
                            if session.drag(target - anchor).is_ok() {
                                self.deform_ms = start.elapsed().as_secs_f64() * 1e3;
                                self.mesh_version += 1;
                            }
                        }
                    }
                }
                Gesture::None => {}
            }
        }
        if response.drag_stopped() {
            if let (Gesture::Grab { .. }, Some(session)) = (&self.gesture, &mut self.session) {
                session.end_stroke();
            }
            self.gesture = Gesture::None;
        }
        if response.hovered()
            && scroll != 0.0
            && let Some(p) = response.hover_pos()
        {
            self.camera
                .zoom_towards((-scroll * 0.002).exp(), ndc(p), aspect);
        }
        // hover pick for the brush cursor
        self.hover = match (response.hover_pos(), &self.session, &self.gesture) {
            (Some(p), Some(s), Gesture::None | Gesture::Grab { .. }) => {
                let ray = self.camera.ray(ndc(p), aspect);
                s.pick(ray.origin, ray.direction)
            }
            _ => None,
        };
        // the 3D mesh
        let upload = self.session.as_ref().and_then(|s| {
            if self.uploaded == (self.mesh_version, self.topology_version) {
                return None;
            }
            let g = &s.document.geometry;
            let full = self.uploaded.1 != self.topology_version;
            self.uploaded = (self.mesh_version, self.topology_version);
            Some(Arc::new(if full {
                MeshUpload::Full {
                    positions: g.world_positions.clone(),
                    normals: g.world_normals.clone(),
                    triangles: g.world_triangles.clone(),
                }
            } else {
                MeshUpload::Vertices {
                    positions: g.world_positions.clone(),
                    normals: g.world_normals.clone(),
                }
            }))
        });
        let uniforms = Uniforms::new(
            self.camera.clip_from_world(aspect),
            self.camera.view_from_world(),
            Vec4::new(0.78, 0.74, 0.70, 1.0),
        );
        ui.painter().add(egui_wgpu::Callback::new_paint_callback(
            rect,
            ViewportCallback { uniforms, upload },
        ));
        // brush rings: radius ε, and fainter where the brush still moves 1% of the drag
        if let Some(pick) = self.hover {
            let shape = self.settings.shape(diagonal);
            let reach = shape.influence_radius(1e-2).unwrap_or(shape.eps()) as f32;
            let to_screen = |p: Vec3| {
                self.camera.project(p, aspect).map(|n| {
                    Pos2::new(
                        rect.left() + (n.x + 1.0) * 0.5 * rect.width(),
                        rect.top() + (1.0 - n.y) * 0.5 * rect.height(),
                    )
                })
            };
            let n = pick.hit.normal;
            let u = n.any_orthonormal_vector();
            let v = n.cross(u);
            for (radius, color) in [
                (shape.eps() as f32, Color32::from_rgb(255, 170, 60)),
                (reach, Color32::from_rgba_unmultiplied(255, 170, 60, 90)),
            ] {
                let points: Vec<Pos2> = (0..=64)
                    .filter_map(|k| {
                        let a = k as f32 / 64.0 * std::f32::consts::TAU;
                        to_screen(pick.hit.point + (u * a.cos() + v * a.sin()) * radius)
                    })
                    .collect();
                ui.painter()
                    .with_clip_rect(rect)
                    .add(egui::Shape::line(points, LineStroke::new(1.5, color)));
            }
        }
        if self.session.is_none() && self.loading.is_none() {
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "drop a mesh here",
                egui::FontId::proportional(20.0),
                Color32::GRAY,
            );
        }
    }
}

impl eframe::App for SculptApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let now = Instant::now();
        if let Some(last) = self.last_frame {
            self.frame_ms = now.duration_since(last).as_secs_f64() * 1e3;
        }
        self.last_frame = Some(now);
        self.poll_loading();
        let ctx = ui.ctx().clone();
        self.shortcuts(&ctx);
        self.update_title(&ctx);
        let diagonal = self.diagonal();
        egui::Panel::left("brush").exact_size(290.0).show(ui, |ui| {
            brush_panel_ui(ui, &mut self.settings, diagonal);
            ui.separator();
            ui.horizontal(|ui| {
                let (can_undo, can_redo) = self
                    .session
                    .as_ref()
                    .map_or((false, false), |s| (s.history.undo_len() > 0, s.history.redo_len() > 0));
                if ui.add_enabled(can_undo, egui::Button::new("Undo")).clicked() {
                    self.undo();
                }
                if ui.add_enabled(can_redo, egui::Button::new("Redo")).clicked() {
                    self.redo();
                }
            });
            ui.label("Left drag: grab · Middle / Alt+left: orbit · Shift+middle: pan · Wheel: zoom · Home: frame");
        });
        egui::Panel::bottom("status").show(ui, |ui| self.status_ui(ui));
        egui::CentralPanel::no_frame().show(ui, |ui| self.viewport_ui(ui));
        if self.loading.is_some() || matches!(self.gesture, Gesture::Grab { .. }) {
            ctx.request_repaint();
        }
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, "brush", &self.settings);
    }
}
