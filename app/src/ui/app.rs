//! The `eframe::App`: side panel, status bar, viewport, shortcuts and the file dialogs, over a
//! [`Session`] that does the work.

use super::brush_panel::{BrushSettings, brush_panel_2d_ui, brush_panel_ui};
use super::canvas_panel::{CANVAS_DIAGONAL, CanvasPanel};
use super::compare_view::{CompareView, pane_label, pane_letter};
use super::files::{Browse, Dialog, Loading, Request, dialog_ui, suggested_export};
use super::recovery_prompt::{Outcome, Recovery};
use super::retained_panel::RetainedPanel;
use super::viewport::{FrontFaces, ViewOptions, Viewport, timed_drag};
use crate::document::session::Session;
use crate::document::stroke::FOLD_TOLERANCE;
use crate::document::{ExportOptions, builtin};
use crate::render::ViewportResources;
use crate::render::backdrop::{Backdrop, BackdropResources};
use crate::render::panel_cache::PanelCacheResources;
use egui::{Color32, Key, Modifiers};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Opens the window on `file`, or on the built-in mesh, with autosave and crash recovery as
/// `recovery` says.
pub fn run(file: Option<PathBuf>, recovery: Recovery) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1280.0, 800.0])
            .with_title("Kelvin Sculpt")
            .with_drag_and_drop(true),
        // the viewport draws into its own depth buffer (render::offscreen)
        depth_buffer: 0,
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "Kelvin Sculpt",
        options,
        Box::new(move |cc| Ok(Box::new(SculptApp::with_recovery(cc, file, recovery)))),
    )
    .map_err(|e| anyhow::anyhow!("could not open the window: {e}"))
}

/// The most world triangles the subdivide button makes (a round past it is refused): the
/// viewport and the brushes slow down well before the index limits.
const SUBDIVIDE_LIMIT: usize = 16 << 20;

/// A line in the status bar.
struct Message {
    text: String,
    error: bool,
    /// Shown on hover, where it says more than `text`.
    detail: Option<String>,
}

/// The status line after an export: what the export left pointing outside its folder (the
/// first warning, all of them on hover).
fn exported_message(
    path: &std::path::Path,
    morph_target: Option<&str>,
    warnings: &[String],
) -> Message {
    let mut text = format!("exported {}", path.display());
    if let Some(name) = morph_target {
        text += &format!(" (the sculpt as morph target '{name}')");
    }
    if let Some(first) = warnings.first() {
        text += &format!("; warning: {first}");
        if warnings.len() > 1 {
            text += &format!(" (and {} more)", warnings.len() - 1);
        }
    }
    Message {
        text,
        error: false,
        detail: (!warnings.is_empty()).then(|| warnings.join("\n")),
    }
}

/// The status line after a load: what of the file could not be shown (textures drawn in
/// their colour instead), the first warning in the line and all of them on hover.
fn opened_message(name: &str, warnings: &[String]) -> Message {
    let mut text = format!("opened {name}");
    if let Some(first) = warnings.first() {
        text += &format!("; warning: {first}");
        if warnings.len() > 1 {
            text += &format!(" (and {} more)", warnings.len() - 1);
        }
    }
    Message {
        text,
        error: false,
        detail: (!warnings.is_empty()).then(|| warnings.join("\n")),
    }
}

/// What an export says in compare mode.
const COMPARE_EXPORT: &str = "leave compare mode to export (the 3D tab, or \"Keep pane … and \
     leave\"): it keeps the active pane's mesh as the document";

/// The document's session: in compare mode the active pane's (what leaving keeps).
fn current_session<'a>(
    compare: &'a Option<CompareView>,
    session: &'a Option<Session>,
) -> Option<&'a Session> {
    match compare {
        Some(c) => Some(&c.panes.active_pane().session),
        None => session.as_ref(),
    }
}

/// The application state.
pub struct SculptApp {
    session: Option<Session>,
    /// Brush settings (persisted).
    pub settings: BrushSettings,
    /// The 3D view.
    pub viewport: Viewport,
    loading: Option<Loading>,
    dialog: Option<Dialog>,
    browse: Option<Browse>,
    /// The path last typed or chosen in the Open dialog.
    last_open: String,
    /// Where Ctrl+S exports (the last Export's target).
    last_export: Option<PathBuf>,
    /// How the last Export wrote (Ctrl+S writes the same way; the dialog starts from it).
    export_options: ExportOptions,
    message: Option<Message>,
    allow_close: bool,
    /// Recent frame intervals while the window repaints continuously (a grab), for a median
    /// that idle gaps between frames do not distort.
    frame_times: std::collections::VecDeque<f64>,
    last_frame: Option<Instant>,
    continuous: bool,
    title: String,
    diagonal: f64,
    /// A grab update running on another thread while the frame is drawn; it holds the
    /// session until [`Self::settle_drag`] takes it back, at the start of the next frame.
    drag_job: Option<DragJob>,
    /// The side panel's pixels, kept while it does not change.
    pub retained_panel: RetainedPanel,
    /// Autosave, and the start-up question about unsaved work.
    pub recovery: Recovery,
    /// The 3D view or the 2D canvas.
    pub mode: Mode,
    /// The 2D canvas (kept while the 3D view is shown).
    pub canvas: CanvasPanel,
    /// Compare mode's panes, while it is on ([`Mode::Compare`]); the document's session is
    /// then the active pane's (see [`Self::session`]).
    pub compare: Option<CompareView>,
    /// How many panes compare mode opens with.
    pub compare_count: usize,
}

/// What the central area shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// The mesh, sculpted with the 3D kernels.
    #[default]
    Sculpt,
    /// A planar grid deformed with the 2D kernels of the paper's appendix A.
    Canvas2d,
    /// The mesh in 2 to 4 panes side by side, each sculpted with its own brush (see
    /// [`CompareView`]); leaving keeps the active pane's mesh.
    Compare,
}

/// A drag update on its thread: the session it holds, and the brush's verdict with the seconds
/// it took. The session lives in a shared slot so that nothing can lose it: not a failed spawn,
/// not a panic.
struct DragJob {
    session: Arc<Mutex<Option<Session>>>,
    thread: std::thread::JoinHandle<(bool, f64, Option<FrontFaces>)>,
}

impl SculptApp {
    /// Sets up GPU resources and starts loading `file` (or the built-in mesh), without
    /// autosave or recovery (tests; the user's window is [`Self::with_recovery`]'s).
    pub fn new(cc: &eframe::CreationContext<'_>, file: Option<PathBuf>) -> Self {
        Self::with_recovery(cc, file, Recovery::off())
    }

    /// [`Self::new`] with autosave and recovery; while a recovery loads, the built-in mesh is
    /// not made.
    pub fn with_recovery(
        cc: &eframe::CreationContext<'_>,
        file: Option<PathBuf>,
        recovery: Recovery,
    ) -> Self {
        if let Some(rs) = &cc.wgpu_render_state {
            ViewportResources::install(rs);
            BackdropResources::install(rs);
            PanelCacheResources::install(rs);
        }
        let settings = cc
            .storage
            .and_then(|s| eframe::get_value(s, "brush"))
            .unwrap_or_default();
        let mut app = Self::headless(settings);
        app.recovery = recovery;
        app.viewport.options = cc
            .storage
            .and_then(|s| eframe::get_value::<ViewOptions>(s, "view"))
            .unwrap_or_default();
        match file {
            Some(path) => app.open(path),
            None if app.recovery.is_loading() => {}
            None => match builtin::spot() {
                Ok(doc) => app.set_session(Session::new(doc)),
                Err(e) => app.error(e.to_string()),
            },
        }
        app
    }

    /// The app with no mesh and no GPU (tests add what they need).
    pub fn headless(settings: BrushSettings) -> Self {
        Self {
            session: None,
            settings,
            viewport: Viewport::with_ends_on_a_worker(),
            loading: None,
            dialog: None,
            browse: None,
            last_open: String::new(),
            last_export: None,
            export_options: ExportOptions::default(),
            message: None,
            allow_close: false,
            frame_times: std::collections::VecDeque::new(),
            last_frame: None,
            continuous: false,
            title: String::new(),
            diagonal: 1.0,
            drag_job: None,
            retained_panel: RetainedPanel::default(),
            recovery: Recovery::off(),
            mode: Mode::Sculpt,
            canvas: CanvasPanel::default(),
            compare: None,
            compare_count: 3,
        }
    }

    /// The open session, to change it (tests; the window's own edits go through its input).
    /// In compare mode, the active pane's.
    pub fn session_mut(&mut self) -> Option<&mut Session> {
        match &mut self.compare {
            Some(c) => Some(&mut c.panes.active_pane_mut().session),
            None => self.session.as_mut(),
        }
    }

    /// The open session, if any: in compare mode the active pane's, which leaving compare
    /// mode keeps. Between frames of a grab the session is away on its drag update (see
    /// [`Viewport::take_deferred_drag`]); every frame takes it back first.
    pub fn session(&self) -> Option<&Session> {
        current_session(&self.compare, &self.session)
    }

    /// Enters compare mode with `count` panes (2 to 4), each on a copy of the open session
    /// with its own brush; false (and a message) without a mesh.
    pub fn enter_compare(&mut self, count: usize) -> bool {
        if self.compare.is_some() {
            self.mode = Mode::Compare;
            return true;
        }
        let Some(mut session) = self.session.take() else {
            self.error("open a mesh to compare brushes on it".into());
            return false;
        };
        session.end_stroke();
        session.end_mask_stroke();
        self.compare_count = count;
        self.compare = Some(CompareView::new(
            session,
            &self.settings,
            count,
            self.viewport.camera,
        ));
        self.mode = Mode::Compare;
        self.frame_times.clear();
        true
    }

    /// Leaves compare mode for the 3D view, keeping the active pane's mesh (with its undo
    /// history and unexported-edits state) as the document and its brush as the brush; the
    /// other panes are discarded.
    pub fn leave_compare(&mut self) {
        let Some(compare) = self.compare.take() else {
            return;
        };
        let active = compare.panes.active();
        let label = pane_label(active, &compare.panes.active_pane().brush, self.diagonal);
        let (session, brush, camera) = compare.finish();
        self.settings = brush;
        self.viewport.camera = camera;
        // a step from before compare mode may have been undone there (a subdivision): the
        // mesh goes up whole
        self.viewport.topology_changed();
        self.session = Some(session);
        if self.mode == Mode::Compare {
            self.mode = Mode::Sculpt;
        }
        self.frame_times.clear();
        self.info(format!(
            "left compare mode: pane {}'s mesh ({label}) is the document, with its undo              history; the other panes were discarded",
            pane_letter(active)
        ));
    }

    /// The status bar's message, if any.
    pub fn message(&self) -> Option<&str> {
        self.message.as_ref().map(|m| m.text.as_str())
    }

    /// Whether a load is running.
    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }

    fn error(&mut self, text: String) {
        self.message = Some(Message {
            text,
            error: true,
            detail: None,
        });
    }

    fn info(&mut self, text: String) {
        self.message = Some(Message {
            text,
            error: false,
            detail: None,
        });
    }

    /// Replaces the open document and frames it.
    pub fn set_session(&mut self, session: Session) {
        if let Some((lo, hi)) = session.document.geometry.bounds() {
            // ε is relative to the mesh as loaded, measured once (the brush does not resize as
            // the mesh is pulled)
            self.diagonal = f64::from((hi - lo).length()).max(1e-9);
        }
        // another file replaces compare mode's panes too (after asking, where they had edits)
        if self.compare.take().is_some() && self.mode == Mode::Compare {
            self.mode = Mode::Sculpt;
        }
        self.viewport.new_mesh(&session);
        // a file of several parts (a car and its wheels) is sculpted a part at a time
        self.settings.connected_only = session.num_parts() > 1;
        self.recovery.autosave.watch(&session);
        self.session = Some(session);
        self.last_export = None;
        self.frame_times.clear();
    }

    /// Starts loading `path` on a worker thread; the current mesh stays until it succeeds.
    pub fn open(&mut self, path: PathBuf) {
        self.last_open = path.display().to_string();
        self.loading = Some(Loading::start(path));
    }

    fn poll_loading(&mut self) {
        let Some(result) = self.loading.as_ref().and_then(Loading::poll) else {
            return;
        };
        self.loading = None;
        match result {
            Ok(session) => {
                let name = session.document.path.display().to_string();
                if self.session().is_some_and(Session::is_modified) {
                    self.dialog = Some(Dialog::Replace(Box::new(session)));
                } else {
                    let warnings = session.document.appearance.warnings.clone();
                    self.set_session(session);
                    self.message = Some(opened_message(&name, &warnings));
                }
            }
            Err(failure) => {
                self.message = Some(Message {
                    text: failure.short,
                    error: true,
                    detail: Some(failure.full),
                });
            }
        }
    }

    /// Exports the open document to `path` with `options`; on success Ctrl+S exports there
    /// again, the same way.
    pub fn export_to(
        &mut self,
        path: PathBuf,
        overwrite: bool,
        options: ExportOptions,
    ) -> Result<(), String> {
        if self.compare.is_some() {
            return Err(COMPARE_EXPORT.into());
        }
        let Some(session) = &mut self.session else {
            return Err("nothing to export".into());
        };
        session.end_stroke();
        let warnings = session
            .document
            .export(&path, overwrite, &options)
            .map_err(|e| e.to_string())?;
        session.mark_saved();
        let kept = self.recovery.autosave.discard(session);
        self.message = Some(exported_message(
            &path,
            options.morph_target.as_deref(),
            &warnings,
        ));
        if let Some(e) = kept {
            self.error(e);
        }
        self.last_export = Some(path);
        self.export_options = options;
        Ok(())
    }

    /// Ctrl+S: export to the last target again, or ask where.
    pub fn export(&mut self) {
        match self.last_export.clone() {
            Some(path) => {
                if let Err(e) = self.export_to(path, true, self.export_options.clone()) {
                    self.error(e);
                }
            }
            None => self.export_as(false),
        }
    }

    /// Ctrl+Shift+S: ask where to export.
    pub fn export_as(&mut self, then_quit: bool) {
        if self.compare.is_some() {
            self.error(COMPARE_EXPORT.into());
            return;
        }
        let Some(session) = &self.session else { return };
        let path = self
            .last_export
            .clone()
            .unwrap_or_else(|| suggested_export(&session.document));
        self.dialog = Some(Dialog::Export {
            path: path.display().to_string(),
            error: None,
            confirm_replace: false,
            then_quit,
            as_morph: self.export_options.morph_target.is_some(),
            morph_name: self
                .export_options
                .morph_target
                .clone()
                .unwrap_or_else(|| "sculpt".into()),
        });
    }

    /// Undo (Ctrl+Z); in compare mode, in every pane that took the step.
    pub fn undo(&mut self) {
        match &mut self.compare {
            Some(c) => {
                c.undo();
            }
            None => self.history_step(Session::release_undo),
        }
    }

    /// Redo (Ctrl+Shift+Z, Ctrl+Y); in compare mode, in every pane the step was undone in.
    pub fn redo(&mut self) {
        match &mut self.compare {
            Some(c) => {
                c.redo();
            }
            None => self.history_step(Session::release_redo),
        }
    }

    /// Undoes or redoes on a worker (see [`Session::release_undo`]); the viewport hears of
    /// it once it has settled ([`Self::settle_pending`]). A release settles at once where
    /// nothing else is pending and the step is a subdivision's: the viewport hears of it this
    /// frame, too.
    fn history_step(&mut self, step: fn(&mut Session) -> bool) {
        // the step writes the positions a layout worker may still read
        self.viewport.let_go_of_positions();
        if let Some(s) = &mut self.session {
            step(s);
        }
        self.show_settled_turns();
    }

    /// Tells the viewport what settled undos and redos changed: the vertices, or (a
    /// subdivision undone or redone) the whole mesh.
    fn show_settled_turns(&mut self) {
        let Some(s) = &mut self.session else {
            return;
        };
        let turns = s.take_settled_turns();
        if turns.topology {
            self.viewport.topology_changed();
        } else if turns.steps > 0 {
            match &turns.far {
                Some(far) => self.viewport.steps_moved(s, far),
                None => self.viewport.vertices_changed(),
            }
        }
        if turns.steps > 0 {
            self.viewport.mask_changed = true;
        }
    }

    /// The "Subdivide for sculpting" button: one Loop round of the whole mesh, undoable.
    fn subdivide_ui(&mut self, ui: &mut egui::Ui) {
        let Some(session) = &mut self.session else {
            return;
        };
        let triangles = session.document.geometry.world_triangles.len();
        let fits = triangles.saturating_mul(4) <= SUBDIVIDE_LIMIT;
        let tip = format!(
            "One round of Loop subdivision of the whole mesh ({triangles} triangles become {}), \
             so that a small brush has vertices to move; texture coordinates are carried, \
             normals recomputed, the mask carried.\n\nThis changes the topology: export then \
             writes the new mesh (a glTF's subdivided primitives replace the old ones), the \
             export as a morph target is no longer possible, and autosave pauses. Ctrl+Z \
             undoes it.",
            triangles.saturating_mul(4)
        );
        let button = ui
            .add_enabled(fits, egui::Button::new("Subdivide for sculpting"))
            .on_hover_text(tip)
            .on_disabled_hover_text(format!(
                "the mesh has {triangles} triangles: another round would pass {SUBDIVIDE_LIMIT}"
            ));
        let last = self.viewport.last_hover();
        let reach = self
            .settings
            .tool(self.diagonal)
            .influence_radius(FOLD_TOLERANCE)
            .ok()
            .map(|r| r as f32);
        let near = ui
            .add_enabled(
                last.is_some() && reach.is_some(),
                egui::Button::new("Subdivide near the brush"),
            )
            .on_hover_text(
                "Splits the triangles within the brush's outer ring, where the brush last was \
                 on the mesh, in four at their edge midpoints (their neighbours in two, so that \
                 no crack can open); the surface stays where it is. Changes the topology, as \
                 the whole-mesh subdivision does. Ctrl+Z undoes it.",
            )
            .on_disabled_hover_text("move the brush over the mesh first");
        let done = if button.clicked() {
            session.subdivide(1)
        } else if let (true, Some(at), Some(radius)) = (near.clicked(), last, reach) {
            // with symmetry, the mirror images too: the new vertices come in mirror pairs
            let mut centers = vec![at.hit.point];
            centers.extend(session.mirror_images(
                &self.settings.symmetry,
                at.instance,
                at.hit.point,
            ));
            session.subdivide_near(&centers, radius, 1)
        } else {
            return;
        };
        match done {
            Ok((vertices, triangles)) => {
                self.viewport.topology_changed();
                self.info(format!(
                    "subdivided: {vertices} vertices, {triangles} triangles (the topology \
                     changed: export writes the new mesh; Ctrl+Z undoes it)"
                ));
            }
            Err(e) => self.error(format!("cannot subdivide: {e}")),
        }
    }

    fn shortcuts(&mut self, ctx: &egui::Context) {
        // a dialog, or a text field being edited (a slider's number), keeps its own keys
        if self.dialog.is_some() || ctx.egui_wants_keyboard_input() {
            return;
        }
        if self.mode == Mode::Canvas2d {
            self.canvas.shortcuts(ctx);
            return;
        }
        let command_shift = Modifiers::COMMAND | Modifiers::SHIFT;
        let (undo, redo, home, open, save, save_as) = ctx.input_mut(|i| {
            let redo =
                i.consume_key(command_shift, Key::Z) || i.consume_key(Modifiers::COMMAND, Key::Y);
            let undo = i.consume_key(Modifiers::COMMAND, Key::Z);
            let home = i.consume_key(Modifiers::NONE, Key::Home);
            let open = i.consume_key(Modifiers::COMMAND, Key::O);
            let save_as = i.consume_key(command_shift, Key::S);
            let save = i.consume_key(Modifiers::COMMAND, Key::S);
            (undo, redo, home, open, save, save_as)
        });
        if undo {
            self.undo();
        }
        if redo {
            self.redo();
        }
        if home {
            match (&mut self.compare, &self.session) {
                (Some(c), _) => c.frame(),
                (None, Some(s)) => self.viewport.frame(s),
                (None, None) => {}
            }
        }
        if open {
            self.dialog = Some(Dialog::Open {
                path: self.last_open.clone(),
                listing: None,
            });
        }
        if save_as {
            self.export_as(false);
        } else if save {
            self.export();
        }
    }

    fn dropped_files(&mut self, ctx: &egui::Context) {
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

    fn handle_close(&mut self, ctx: &egui::Context) {
        let closing = ctx.input(|i| i.viewport().close_requested());
        if closing && !self.allow_close && self.session().is_some_and(Session::is_modified) {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.dialog = Some(Dialog::Quit);
        }
    }

    fn dialogs(&mut self, ctx: &egui::Context) {
        if let Some(browse) = &self.browse
            && let Some(chosen) = browse.poll()
        {
            let for_export = browse.for_export();
            self.browse = None;
            match (chosen, &mut self.dialog) {
                (
                    Some(p),
                    Some(Dialog::Export {
                        path,
                        confirm_replace,
                        ..
                    }),
                ) if for_export => {
                    *path = p.display().to_string();
                    // the native dialog already asked about replacing
                    *confirm_replace = p.exists();
                }
                (Some(p), Some(Dialog::Open { .. })) => {
                    self.dialog = None;
                    self.open(p);
                }
                (Some(_), _) => {}
                (None, _) => self
                    .info("no file chosen (if no dialog appeared, type the path instead)".into()),
            }
        }
        let Some(dialog) = &mut self.dialog else {
            return;
        };
        let (request, keep) = dialog_ui(ctx, dialog, &mut self.browse);
        if !keep {
            self.dialog = None;
        }
        match request {
            None => {}
            Some(Request::Open(path)) => self.open(path),
            Some(Request::Export {
                path,
                overwrite,
                then_quit,
                options,
            }) => match self.export_to(path, overwrite, options) {
                Ok(()) => {
                    self.dialog = None;
                    if then_quit {
                        self.allow_close = true;
                        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                    }
                }
                Err(e) => {
                    if let Some(Dialog::Export { error, .. }) = &mut self.dialog {
                        *error = Some(e);
                    }
                }
            },
            Some(Request::Replace(session)) => {
                // the open mesh's edits are given up: nothing of them to recover
                self.discard_recovery();
                let name = session.document.path.display().to_string();
                let warnings = session.document.appearance.warnings.clone();
                self.set_session(*session);
                self.message = Some(opened_message(&name, &warnings));
            }
            Some(Request::Quit) => {
                self.discard_recovery();
                self.allow_close = true;
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
            Some(Request::ExportThenQuit) => self.export_as(true),
        }
    }

    /// The open mesh's edits were given up: its recovery file goes.
    fn discard_recovery(&mut self) {
        if let Some(s) = current_session(&self.compare, &self.session)
            && let Some(e) = self.recovery.autosave.discard(s)
        {
            self.error(e);
        }
    }

    /// The start-up question, a recovery's load and the autosave (see [`Recovery::frame`]).
    fn recovery_frame(&mut self, ctx: &egui::Context) {
        match self
            .recovery
            .frame(ctx, current_session(&self.compare, &self.session))
        {
            Some(Outcome::Recovered(session, text)) => {
                self.set_session(*session);
                self.info(text);
            }
            Some(Outcome::Message(text, true)) => self.error(text),
            Some(Outcome::Message(text, false)) => self.info(text),
            None => {}
        }
    }

    fn update_title(&mut self, ctx: &egui::Context) {
        let title = match self.session() {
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

    /// Takes the session back from a drag update started last frame.
    fn settle_drag(&mut self) {
        let Some(job) = self.drag_job.take() else {
            return;
        };
        let (ok, seconds, front) = job.thread.join().unwrap_or((false, 0.0, None));
        let session = job
            .session
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        if let Some(session) = session {
            self.viewport.drag_applied(&session, ok, seconds, front);
            self.session = Some(session);
        }
    }

    /// Settles a released stroke's exact end or an undo or redo once its worker is done
    /// (see [`Session::release_stroke`], [`Session::release_undo`]) and queues what it
    /// rewrote for upload; until then the window keeps drawing, and looks again shortly.
    fn settle_pending(&mut self, ctx: &egui::Context) {
        let Some(session) = &mut self.session else {
            return;
        };
        session.poll_pending();
        self.viewport.runs_changed(session.take_settled_runs());
        let busy = session.is_busy();
        self.show_settled_turns();
        if busy {
            ctx.request_repaint_after(std::time::Duration::from_millis(15));
        }
    }

    /// Applies this frame's grab on another thread, overlapping the frame's drawing.
    fn start_drag(&mut self) {
        let Some(displacement) = self.viewport.take_deferred_drag() else {
            return;
        };
        let Some(session) = self.session.take() else {
            return;
        };
        let facing = self.viewport.drag_facing_request(&session);
        let slot = Arc::new(Mutex::new(Some(session)));
        let held = Arc::clone(&slot);
        let spawned = std::thread::Builder::new()
            .name("kelvin-drag".into())
            .spawn(move || {
                let mut guard = held
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
                guard.as_mut().map_or((false, 0.0, None), |session| {
                    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        let (ok, seconds) = timed_drag(session, displacement);
                        // the next frame's triangles too, while this one is still drawn (on
                        // this thread alone: llvmpipe's rasterisers want the other cores)
                        let positions = &session.document.geometry.world_positions;
                        let front = facing.filter(|_| ok).map(|f| f.run(positions, false));
                        (ok, seconds, front)
                    }))
                    .unwrap_or((false, 0.0, None))
                })
            });
        match spawned {
            Ok(thread) => {
                self.drag_job = Some(DragJob {
                    session: slot,
                    thread,
                })
            }
            Err(_) => {
                // no thread: apply it here
                let mut session = slot
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                    .take();
                if let Some(session) = session.as_mut() {
                    self.viewport.apply_drag(session, displacement);
                }
                self.session = session;
            }
        }
    }

    /// Median of the recent frame intervals while dragging, in ms (0 before any drag).
    pub fn frame_ms(&self) -> f64 {
        let mut v: Vec<f64> = self.frame_times.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    }

    /// The window title as last sent.
    pub fn title(&self) -> &str {
        &self.title
    }

    fn status_ui(&self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            if let Some(l) = &self.loading {
                ui.add(
                    egui::ProgressBar::new(l.progress())
                        .desired_width(160.0)
                        .text(format!("loading {}", l.path.display())),
                );
            }
            // the message first: it matters more than the counts and timings, and a long one
            // (an error naming its file) is cut off at the end of the row
            if let Some(m) = &self.message {
                let color = if m.error {
                    Color32::from_rgb(255, 120, 100)
                } else {
                    ui.visuals().weak_text_color()
                };
                ui.add(egui::Label::new(egui::RichText::new(&m.text).color(color)).truncate())
                    .on_hover_text(m.detail.as_ref().unwrap_or(&m.text));
            }
            if self.mode == Mode::Canvas2d {
                let c = &self.canvas.canvas;
                ui.label(format!(
                    "2D canvas: {} × {} vertices, {} undo steps",
                    c.grid.num_x(),
                    c.grid.num_y(),
                    c.undo_len()
                ));
                return;
            }
            if let Some(c) = &self.compare {
                let g = &c.panes.active_pane().session.document.geometry;
                ui.label(format!(
                    "compare: {} panes × {} vertices",
                    c.panes.len(),
                    g.num_world_vertices()
                ));
                if c.deform_ms > 0.0 {
                    ui.label(format!(
                        "last drag: deform {:.2} ms (all panes) · frame {:.1} ms (median)",
                        c.deform_ms,
                        self.frame_ms()
                    ));
                }
                return;
            }
            if let Some(s) = &self.session {
                let g = &s.document.geometry;
                ui.label(format!(
                    "{} vertices, {} triangles",
                    g.num_world_vertices(),
                    g.world_triangles.len()
                ));
            }
            // timings of a drag on this mesh; before the first one there is nothing to show
            if self.viewport.deform_ms > 0.0 {
                ui.label(format!(
                    "last drag: deform {:.2} ms · upload {:.2} ms · frame {:.1} ms (median)",
                    self.viewport.deform_ms,
                    self.viewport.upload_ms,
                    self.frame_ms()
                ));
            }
        });
    }

    /// The side panel in compare mode (see [`CompareView::panel_ui`]), then the view options.
    fn compare_side_ui(&mut self, ui: &mut egui::Ui) {
        let Some(compare) = &mut self.compare else {
            return;
        };
        ui.heading("Compare");
        let leave = compare.panel_ui(ui, &self.settings, self.diagonal);
        self.compare_count = compare.panes.len();
        ui.separator();
        self.view_options_ui(ui);
        if leave {
            self.leave_compare();
        }
    }

    /// Wireframe, heat map and the surface menu.
    fn view_options_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.checkbox(&mut self.viewport.options.wireframe, "Wireframe");
            ui.checkbox(&mut self.viewport.options.heat_map, "Heat map")
                .on_hover_text(if self.compare.is_some() {
                    "colour by distance moved from the loaded mesh, on one scale for every pane"
                } else {
                    "colour by distance moved from the loaded mesh"
                });
        });
        super::viewport::shading_ui(ui, &mut self.viewport.options.shading);
    }

    /// The mask's buttons; painting is in the viewport (Ctrl+drag).
    fn mask_ui(&mut self, ui: &mut egui::Ui) {
        let Some(session) = &mut self.session else {
            return;
        };
        ui.horizontal(|ui| {
            ui.label("Mask")
                .on_hover_text("Ctrl+drag paints the mask, Ctrl+Shift+drag erases it; masked vertices are darker and the brushes move them by 1 − mask");
            let masked = session.has_mask();
            let mut changed = false;
            if ui
                .add_enabled(masked, egui::Button::new("Clear"))
                .on_hover_text("Alt+M")
                .clicked()
            {
                changed |= session.clear_mask();
            }
            if ui.button("Invert").on_hover_text("Ctrl+I").clicked() {
                changed |= session.invert_mask();
            }
            if ui
                .add_enabled(masked, egui::Button::new("Smooth"))
                .on_hover_text("average each vertex's mask with its neighbours'")
                .clicked()
            {
                changed |= session.smooth_mask();
            }
            if changed {
                self.viewport.mask_changed = true;
            }
        });
    }

    fn side_panel_ui(&mut self, ui: &mut egui::Ui) {
        let before = self.mode;
        ui.horizontal(|ui| {
            ui.selectable_value(&mut self.mode, Mode::Sculpt, "3D")
                .on_hover_text("sculpt the mesh");
            ui.selectable_value(&mut self.mode, Mode::Canvas2d, "2D")
                .on_hover_text("a planar grid deformed by the 2D kernels");
            ui.selectable_value(&mut self.mode, Mode::Compare, "Compare")
                .on_hover_text(
                    "the mesh in 2 to 4 panes, each with its own brush: a drag in one is \
                     repeated in all. Leaving keeps the active pane's mesh as the document",
                );
        });
        if self.mode != before {
            let to = self.mode;
            self.mode = before;
            if to == Mode::Compare {
                self.enter_compare(self.compare_count);
            } else {
                self.leave_compare();
                self.mode = to;
            }
        }
        if self.mode == Mode::Compare {
            self.compare_side_ui(ui);
            return;
        }
        if self.mode == Mode::Canvas2d {
            self.canvas.controls_ui(ui);
            ui.separator();
            brush_panel_2d_ui(ui, &mut self.settings, CANVAS_DIAGONAL);
            ui.separator();
            CanvasPanel::profile_ui(ui, &self.settings);
            return;
        }
        ui.horizontal(|ui| {
            if ui.button("Open…").on_hover_text("Ctrl+O").clicked() {
                self.dialog = Some(Dialog::Open {
                    path: self.last_open.clone(),
                    listing: None,
                });
            }
            let has_mesh = self.session.is_some();
            if ui
                .add_enabled(has_mesh, egui::Button::new("Export…"))
                .on_hover_text("Ctrl+Shift+S (Ctrl+S exports again)")
                .clicked()
            {
                self.export_as(false);
            }
            let (can_undo, can_redo) = self
                .session
                .as_ref()
                .map_or((false, false), |s| (s.can_undo(), s.can_redo()));
            if ui
                .add_enabled(can_undo, egui::Button::new("Undo"))
                .on_hover_text("Ctrl+Z")
                .clicked()
            {
                self.undo();
            }
            if ui
                .add_enabled(can_redo, egui::Button::new("Redo"))
                .on_hover_text("Ctrl+Shift+Z, Ctrl+Y")
                .clicked()
            {
                self.redo();
            }
        });
        ui.separator();
        brush_panel_ui(ui, &mut self.settings, self.diagonal);
        self.mask_ui(ui);
        self.subdivide_ui(ui);
        ui.separator();
        self.view_options_ui(ui);
        ui.horizontal(|ui| {
            let pins = self.viewport.pins.len();
            ui.label(match pins {
                0 => "Pins: Shift+click the mesh to pin a point".to_string(),
                1 => "1 pin".to_string(),
                n => format!("{n} pins: a drag on one moves them all"),
            });
            if pins > 0 && ui.button("Clear pins").on_hover_text("Esc").clicked() {
                self.viewport.pins.clear();
            }
        });
        ui.separator();
        ui.label(
            "Left drag: brush · G T S P: grab, twist, scale, pinch · F: resize brush · \
             Shift+F: strength · Shift+X/Y/Z: mirror · Ctrl+drag: mask (Shift: erase) · \
             Alt+M: clear mask · Ctrl+I: invert mask · Shift+click: pin · Middle / Alt+left: \
             orbit · Shift+middle: pan · Wheel: zoom · Home: frame",
        );
    }
}

impl eframe::App for SculptApp {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        let now = Instant::now();
        if let Some(last) = self.last_frame
            && self.continuous
        {
            self.frame_times
                .push_back(now.duration_since(last).as_secs_f64() * 1e3);
            if self.frame_times.len() > 60 {
                self.frame_times.pop_front();
            }
        }
        self.last_frame = Some(now);
        let ctx = ui.ctx().clone();
        let render_state = frame.wgpu_render_state().cloned();
        self.settle_drag();
        self.settle_pending(&ctx);
        if let (Some(rs), Some(s)) = (frame.wgpu_render_state(), &self.session) {
            self.viewport.render_early(rs, s);
        }
        if let (Some(rs), Some(c)) = (frame.wgpu_render_state(), &mut self.compare) {
            c.render_early(rs);
        }
        self.poll_loading();
        self.handle_close(&ctx);
        self.dropped_files(&ctx);
        self.shortcuts(&ctx);
        self.dialogs(&ctx);
        self.recovery_frame(&ctx);
        self.update_title(&ctx);
        // the panels' backgrounds are opaque backdrops, painted under them (see
        // render::backdrop); egui's frames only keep their margins and outline
        let fill = ui.visuals().panel_fill;
        let frame = egui::Frame::side_top_panel(ui.style()).fill(Color32::TRANSPARENT);
        let under_side = ui.painter().add(egui::Shape::Noop);
        let side = egui::Panel::left("brush")
            .exact_size(300.0)
            .frame(frame)
            .show(ui, |ui| {
                // a short window scrolls the panel rather than cutting its last rows off
                egui::ScrollArea::vertical()
                    .auto_shrink([false, false])
                    .show(ui, |ui| self.side_panel_ui(ui));
            });
        ui.painter()
            .set(under_side, Backdrop::shape(side.response.rect, fill));
        let side_end = ui.painter().add(egui::Shape::Noop);
        self.retained_panel.finish(
            &ctx,
            render_state.as_ref(),
            ui.layer_id(),
            under_side.0..side_end.0,
            side.response.rect,
        );
        let under_status = ui.painter().add(egui::Shape::Noop);
        let status = egui::Panel::bottom("status")
            .frame(frame)
            .show(ui, |ui| self.status_ui(ui));
        ui.painter()
            .set(under_status, Backdrop::shape(status.response.rect, fill));
        let was_grabbing = self.viewport.is_grabbing();
        egui::CentralPanel::no_frame().show(ui, |ui| {
            if self.mode == Mode::Canvas2d {
                self.canvas.canvas_ui(ui, &self.settings);
                return;
            }
            if let Some(compare) = &mut self.compare {
                compare.ui(ui, &self.viewport.options, self.diagonal);
                return;
            }
            let rect = ui.available_rect_before_wrap();
            self.viewport
                .ui(ui, self.session.as_mut(), &mut self.settings, self.diagonal);
            if self.session.is_none() && self.loading.is_none() {
                ui.painter().text(
                    rect.center(),
                    egui::Align2::CENTER_CENTER,
                    "drop a mesh here, or Ctrl+O",
                    egui::FontId::proportional(20.0),
                    Color32::GRAY,
                );
            }
        });
        if was_grabbing && !self.viewport.is_grabbing() {
            // a finished stroke: last action's message (an old error, "exported") is stale
            self.message = None;
        }
        if let Some(notice) = self.viewport.notice.take() {
            self.info(notice);
        }
        if let Some(notice) = self.compare.as_mut().and_then(|c| c.notice.take()) {
            self.info(notice);
        }
        let comparing = self
            .compare
            .as_ref()
            .is_some_and(|c| c.is_grabbing() || c.is_resizing());
        self.continuous = self.viewport.is_grabbing()
            || self.compare.as_ref().is_some_and(CompareView::is_grabbing);
        self.start_drag();
        if self.loading.is_some()
            || self.browse.is_some()
            || self.viewport.is_grabbing()
            || self.viewport.is_resizing()
            || comparing
        {
            ctx.request_repaint();
        }
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, "brush", &self.settings);
        eframe::set_value(storage, "view", &self.viewport.options);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn export_warnings_reach_the_status_line() {
        let path = std::path::Path::new("out/car.obj");
        let plain = exported_message(path, None, &[]);
        assert_eq!(plain.text, "exported out/car.obj");
        assert!(plain.detail.is_none() && !plain.error);
        let warnings = [
            "image 0 is absolute".to_owned(),
            "gone.png was not found".to_owned(),
        ];
        let m = exported_message(path, None, &warnings);
        assert_eq!(
            m.text,
            "exported out/car.obj; warning: image 0 is absolute (and 1 more)"
        );
        assert_eq!(
            m.detail.as_deref(),
            Some("image 0 is absolute\ngone.png was not found")
        );
        let morph = exported_message(std::path::Path::new("a.glb"), Some("bulge"), &[]);
        assert_eq!(
            morph.text,
            "exported a.glb (the sculpt as morph target 'bulge')"
        );
    }
}
