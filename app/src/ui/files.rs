//! Opening and exporting from the window: loads run on a worker thread; the open, export,
//! replace and quit dialogs are egui modals with a typed path (which works everywhere, also
//! where no native dialog can open, as under Xvfb) and a Browse button for the native one.

use crate::document::session::Session;
use crate::document::{Document, Format, LoadError};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError, channel};

/// A load in progress.
pub struct Loading {
    /// The file.
    pub path: PathBuf,
    progress: Arc<AtomicU32>,
    result: Receiver<Result<Session, LoadError>>,
}

impl Loading {
    /// Starts reading `path` on a worker thread.
    pub fn start(path: PathBuf) -> Self {
        let progress = Arc::new(AtomicU32::new(0));
        let (tx, rx) = channel();
        let (p, prog) = (path.clone(), progress.clone());
        std::thread::spawn(move || {
            let doc = Document::open(&p, &mut |f| prog.store(f.to_bits(), Ordering::Relaxed));
            let _ = tx.send(doc.map(Session::new));
        });
        Self {
            path,
            progress,
            result: rx,
        }
    }

    /// Fraction done.
    pub fn progress(&self) -> f32 {
        f32::from_bits(self.progress.load(Ordering::Relaxed))
    }

    /// The result, once there is one.
    pub fn poll(&self) -> Option<Result<Session, String>> {
        match self.result.try_recv() {
            Ok(r) => Some(r.map_err(|e| e.to_string())),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => {
                Some(Err(format!("loading {} failed", self.path.display())))
            }
        }
    }
}

/// A modal dialog.
pub enum Dialog {
    /// Ctrl+O: a path to open.
    Open {
        /// The typed path.
        path: String,
    },
    /// Ctrl+Shift+S: where to export.
    Export {
        /// The typed path.
        path: String,
        /// The last attempt's error.
        error: Option<String>,
        /// The file exists: the next Export replaces it.
        confirm_replace: bool,
        /// Quit once the export succeeds.
        then_quit: bool,
    },
    /// A load finished but the open mesh has unexported edits.
    Replace(Box<Session>),
    /// The window is closing with unexported edits.
    Quit,
}

/// What a dialog asks the app to do.
pub enum Request {
    /// Open this file.
    Open(PathBuf),
    /// Export to this file (replacing it only if `overwrite`).
    Export {
        /// Target file.
        path: PathBuf,
        /// Replace an existing file.
        overwrite: bool,
        /// Quit after a successful export.
        then_quit: bool,
    },
    /// Replace the open session with this one.
    Replace(Box<Session>),
    /// Close the window, dropping unexported edits.
    Quit,
    /// Show the export dialog, then quit.
    ExportThenQuit,
}

/// A native dialog running on its own thread (so the window keeps drawing).
pub struct Browse {
    result: Receiver<Option<PathBuf>>,
    for_export: bool,
}

impl Browse {
    /// The native open dialog.
    pub fn open(start: &Path) -> Self {
        let dialog = rfd::FileDialog::new()
            .add_filter("Meshes", &["obj", "gltf", "glb"])
            .set_directory(start);
        Self::spawn(move || dialog.pick_file(), false)
    }

    /// The native save dialog.
    pub fn export(suggested: &Path) -> Self {
        let mut dialog = rfd::FileDialog::new().add_filter("Meshes", &["glb", "gltf", "obj"]);
        if let Some(dir) = suggested.parent().filter(|d| !d.as_os_str().is_empty()) {
            dialog = dialog.set_directory(dir);
        }
        if let Some(name) = suggested.file_name() {
            dialog = dialog.set_file_name(name.to_string_lossy());
        }
        Self::spawn(move || dialog.save_file(), true)
    }

    fn spawn(f: impl FnOnce() -> Option<PathBuf> + Send + 'static, for_export: bool) -> Self {
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let _ = tx.send(f());
        });
        Self {
            result: rx,
            for_export,
        }
    }

    /// The chosen path once the dialog closed (`Some(None)`: cancelled or unavailable).
    pub fn poll(&self) -> Option<Option<PathBuf>> {
        match self.result.try_recv() {
            Ok(p) => Some(p),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => Some(None),
        }
    }

    /// Whether this chooses an export target.
    pub fn for_export(&self) -> bool {
        self.for_export
    }
}

/// Where an export of `doc` goes unless the user says otherwise: beside the source, named
/// `NAME-sculpted`, as GLB (lossless for glTF sources, and what pipelines take).
pub fn suggested_export(doc: &Document) -> PathBuf {
    let stem = doc
        .path
        .file_stem()
        .map_or_else(|| "mesh".into(), |s| s.to_string_lossy().into_owned());
    let ext = match doc.format {
        Format::Gltf => "gltf",
        Format::Glb | Format::Obj => "glb",
    };
    let name = format!("{stem}-sculpted.{ext}");
    match doc.path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => dir.join(name),
        None => PathBuf::from(name),
    }
}

/// Draws `dialog`; returns what it asks for and whether it stays open.
pub fn dialog_ui(
    ctx: &egui::Context,
    dialog: &mut Dialog,
    browse: &mut Option<Browse>,
) -> (Option<Request>, bool) {
    let mut request = None;
    let mut keep = true;
    let mut replace = None;
    let modal = egui::Modal::new(egui::Id::unique("kelvin file dialog")).show(ctx, |ui| {
        ui.set_width(460.0);
        match dialog {
            Dialog::Open { path } => {
                ui.heading("Open a mesh");
                let label = ui.label("OBJ, glTF or GLB file:");
                let edit = ui
                    .add(
                        egui::TextEdit::singleline(path)
                            .desired_width(f32::INFINITY)
                            .id_salt("open path"),
                    )
                    .labelled_by(label.id);
                if ui.memory(|m| m.focused().is_none()) {
                    edit.request_focus();
                }
                // a single-line field gives up focus on Enter; either way Enter submits
                let enter = ui.input(|i| i.key_pressed(egui::Key::Enter));
                ui.horizontal(|ui| {
                    if (ui.button("Open").clicked() || enter) && !path.trim().is_empty() {
                        request = Some(Request::Open(PathBuf::from(path.trim())));
                        keep = false;
                    }
                    if ui.button("Browse…").clicked() {
                        *browse = Some(Browse::open(Path::new(".")));
                    }
                    if ui.button("Cancel").clicked() {
                        keep = false;
                    }
                });
            }
            Dialog::Export {
                path,
                error,
                confirm_replace,
                then_quit,
            } => {
                ui.heading("Export");
                let label = ui.label("File (.glb, .gltf or .obj):");
                let edit = ui
                    .add(
                        egui::TextEdit::singleline(path)
                            .desired_width(f32::INFINITY)
                            .id_salt("export path"),
                    )
                    .labelled_by(label.id);
                if ui.memory(|m| m.focused().is_none()) {
                    edit.request_focus();
                }
                if edit.changed() {
                    *confirm_replace = false;
                    *error = None;
                }
                let enter = ui.input(|i| i.key_pressed(egui::Key::Enter));
                if let Some(e) = error {
                    ui.colored_label(egui::Color32::from_rgb(255, 120, 100), e.as_str());
                }
                if *confirm_replace {
                    ui.colored_label(
                        egui::Color32::from_rgb(255, 200, 120),
                        "That file exists. Export again to replace it.",
                    );
                }
                ui.horizontal(|ui| {
                    let label = if *confirm_replace {
                        "Replace"
                    } else {
                        "Export"
                    };
                    if (ui.button(label).clicked() || enter) && !path.trim().is_empty() {
                        let target = PathBuf::from(path.trim());
                        if target.exists() && !*confirm_replace {
                            *confirm_replace = true;
                        } else {
                            request = Some(Request::Export {
                                path: target,
                                overwrite: *confirm_replace,
                                then_quit: *then_quit,
                            });
                        }
                    }
                    if ui.button("Browse…").clicked() {
                        *browse = Some(Browse::export(Path::new(path.trim())));
                    }
                    if ui.button("Cancel").clicked() {
                        keep = false;
                    }
                });
            }
            Dialog::Replace(session) => {
                ui.heading("Unexported changes");
                ui.label(format!(
                    "{} is loaded, but the open mesh has changes that were not exported. \
                     Replace it and lose them?",
                    session.document.path.display()
                ));
                ui.horizontal(|ui| {
                    if ui.button("Replace").clicked() {
                        replace = Some(true);
                    }
                    if ui.button("Keep the open mesh").clicked() {
                        replace = Some(false);
                    }
                });
            }
            Dialog::Quit => {
                ui.heading("Quit with unexported changes?");
                ui.label("The mesh has changes that were not exported.");
                ui.horizontal(|ui| {
                    if ui.button("Export…").clicked() {
                        request = Some(Request::ExportThenQuit);
                        keep = false;
                    }
                    if ui.button("Quit without exporting").clicked() {
                        request = Some(Request::Quit);
                        keep = false;
                    }
                    if ui.button("Cancel").clicked() {
                        keep = false;
                    }
                });
            }
        }
    });
    match replace {
        Some(true) => {
            if let Dialog::Replace(session) = std::mem::replace(dialog, Dialog::Quit) {
                request = Some(Request::Replace(session));
            }
            keep = false;
        }
        Some(false) => keep = false,
        None => {}
    }
    if modal.should_close() && request.is_none() {
        keep = false;
    }
    (request, keep)
}
