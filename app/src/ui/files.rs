//! Opening and exporting from the window: loads run on a worker thread; the open, export,
//! replace and quit dialogs are egui modals with a typed path (which works everywhere, also
//! where no native dialog can open, as under Xvfb) and a Browse button for the native one.

use crate::document::session::Session;
use crate::document::{Document, ExportOptions, Format, LoadError, LoadErrorKind};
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
        Self::start_with(path, |p, progress| {
            Document::open(p, progress).map(Session::new)
        })
    }

    /// Starts `load` on a worker thread. A panic in it comes back as an error naming the file
    /// (the window, its current mesh and its unsaved sculpt stay).
    fn start_with(
        path: PathBuf,
        load: impl FnOnce(&Path, &mut dyn FnMut(f32)) -> Result<Session, LoadError> + Send + 'static,
    ) -> Self {
        let progress = Arc::new(AtomicU32::new(0));
        let (tx, rx) = channel();
        let (p, prog) = (path.clone(), progress.clone());
        std::thread::spawn(move || {
            let result = guarded(&p, || {
                load(&p, &mut |f| prog.store(f.to_bits(), Ordering::Relaxed))
            });
            let _ = tx.send(result);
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
    pub fn poll(&self) -> Option<Result<Session, LoadFailure>> {
        match self.result.try_recv() {
            Ok(r) => Some(r.map_err(|e| LoadFailure::new(&e.path, &e.kind, &e))),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => {
                let full = format!("loading {} failed", self.path.display());
                Some(Err(LoadFailure::new(&self.path, &"loading failed", &full)))
            }
        }
    }
}

/// Runs `load`, turning a panic in it into a [`LoadErrorKind::Internal`] error for `path`.
fn guarded<T>(path: &Path, load: impl FnOnce() -> Result<T, LoadError>) -> Result<T, LoadError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(load)).unwrap_or_else(|payload| {
        let why = payload
            .downcast_ref::<&str>()
            .map(|s| (*s).to_owned())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic without a message".into());
        Err(LoadError::new(path, LoadErrorKind::Internal(why)))
    })
}

/// A failed load, said twice: for the status bar, the file's name first (a long path at the
/// end of the line would be cut off, and the name with it), and in full.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoadFailure {
    /// "NAME: what went wrong".
    pub short: String,
    /// The whole error, with the whole path.
    pub full: String,
}

impl LoadFailure {
    fn new(path: &Path, why: &dyn std::fmt::Display, full: &dyn std::fmt::Display) -> Self {
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into(),
        );
        Self {
            short: format!("{name}: {why}"),
            full: full.to_string(),
        }
    }
}

/// A modal dialog.
pub enum Dialog {
    /// Ctrl+O: a path to open.
    Open {
        /// The typed path.
        path: String,
        /// The folder it names, listed (read again when the folder changes).
        listing: Option<Listing>,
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
        /// Write the sculpt as a morph target rather than baking it in.
        as_morph: bool,
        /// The morph target's name.
        morph_name: String,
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
        /// How to write it.
        options: ExportOptions,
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

/// What the open dialog shows of a folder: where no native dialog can open (as under Xvfb,
/// or a desktop without a portal), the files still need to be found.
#[derive(Debug)]
pub struct Listing {
    /// The folder.
    pub folder: PathBuf,
    /// Its subfolders and mesh files, or why it could not be read.
    pub entries: Result<Vec<Entry>, String>,
    /// A click on a row of the previous listing opened this one: the second click of a
    /// double click on that row lands here on whatever row is now under the pointer, and is
    /// ignored.
    entered_by_click: bool,
}

/// One row of a [`Listing`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    /// The file or folder name.
    pub name: String,
    /// A folder (to go into) rather than a mesh file (to open).
    pub is_dir: bool,
}

/// Extensions the open dialog lists (as [`Format::from_path`] reads them).
fn is_mesh_file(name: &str) -> bool {
    Format::from_path(Path::new(name)).is_some()
}

/// The path a typed string names: trimmed, with a leading `~` (alone or before a separator)
/// standing for the home folder, as in a shell (`~user` stays as typed).
pub fn typed_to_path(typed: &str) -> PathBuf {
    let home = std::env::var_os("HOME").or_else(|| std::env::var_os("USERPROFILE"));
    expand_home(typed.trim(), home.as_deref().map(Path::new))
}

fn expand_home(typed: &str, home: Option<&Path>) -> PathBuf {
    match (typed.strip_prefix('~'), home) {
        (Some(""), Some(home)) => home.to_path_buf(),
        // the rest is appended as typed, so a trailing separator ("list this folder") stays
        (Some(rest), Some(home)) if rest.starts_with(['/', std::path::MAIN_SEPARATOR]) => {
            let mut joined = home.as_os_str().to_owned();
            joined.push(rest);
            PathBuf::from(joined)
        }
        _ => PathBuf::from(typed),
    }
}

/// The folder a typed path points into: the path itself when it is a folder (or ends in a
/// separator), else its parent; the working folder when empty.
pub fn folder_of_typed(typed: &str) -> PathBuf {
    let typed = typed.trim();
    let expanded = typed_to_path(typed);
    let path = expanded.as_path();
    if typed.is_empty() {
        PathBuf::from(".")
    } else if typed.ends_with(std::path::MAIN_SEPARATOR) || typed.ends_with('/') || path.is_dir() {
        path.to_path_buf()
    } else {
        match path.parent().filter(|p| !p.as_os_str().is_empty()) {
            Some(parent) => parent.to_path_buf(),
            None => PathBuf::from("."),
        }
    }
}

impl Listing {
    /// Reads `folder`: its subfolders, then its OBJ, glTF and GLB files, each by name (hidden
    /// ones left out).
    pub fn read(folder: &Path) -> Self {
        let entries = std::fs::read_dir(folder)
            .map_err(|e| format!("cannot list {}: {e}", folder.display()))
            .map(|dir| {
                let mut entries: Vec<Entry> = dir
                    .filter_map(Result::ok)
                    .filter_map(|e| {
                        let name = e.file_name().to_string_lossy().into_owned();
                        let is_dir = e.path().is_dir();
                        (!name.starts_with('.') && (is_dir || is_mesh_file(&name)))
                            .then_some(Entry { name, is_dir })
                    })
                    .collect();
                entries.sort_by(|a, b| {
                    b.is_dir
                        .cmp(&a.is_dir)
                        .then_with(|| a.name.to_lowercase().cmp(&b.name.to_lowercase()))
                        .then_with(|| a.name.cmp(&b.name))
                });
                entries
            });
        Self {
            folder: folder.to_path_buf(),
            entries,
            entered_by_click: false,
        }
    }

    /// `listing`, read again if the typed path now points into another folder.
    fn refresh<'a>(listing: &'a mut Option<Listing>, typed: &str) -> &'a mut Listing {
        let folder = folder_of_typed(typed);
        if listing.as_ref().is_none_or(|l| l.folder != folder) {
            *listing = None;
        }
        listing.get_or_insert_with(|| Listing::read(&folder))
    }
}

/// The typed form of the folder above `folder`: its parent as typed where it has one (so a
/// relative path stays relative, and a folder that does not exist can still be left), else
/// the resolved parent of where it points.
fn parent_typed(folder: &Path) -> Option<String> {
    use std::path::Component;
    let mut typed = match folder.components().next_back() {
        Some(Component::Normal(_)) => {
            let parent = folder.parent()?;
            if parent.as_os_str().is_empty() {
                ".".into()
            } else {
                parent.display().to_string()
            }
        }
        _ => std::fs::canonicalize(folder)
            .ok()?
            .parent()?
            .display()
            .to_string(),
    };
    if !typed.ends_with(std::path::MAIN_SEPARATOR) {
        typed.push(std::path::MAIN_SEPARATOR);
    }
    Some(typed)
}

/// The typed form of `folder` joined with `name` (a folder keeps a trailing separator, so the
/// dialog lists it).
fn typed_path(folder: &Path, name: &str, is_dir: bool) -> String {
    let joined = if folder == Path::new(".") || folder.as_os_str().is_empty() {
        PathBuf::from(name)
    } else {
        folder.join(name)
    };
    let mut typed = joined.display().to_string();
    if is_dir {
        typed.push(std::path::MAIN_SEPARATOR);
    }
    typed
}

/// The folder list under the open dialog's path field (`field`: its id); a click picks a file
/// or goes into a folder (or up, with ".."), a double click on a file opens it. A click moves
/// the field's cursor to the end of the new path and gives it the focus, so typing goes on
/// from there.
fn listing_ui(
    ui: &mut egui::Ui,
    field: egui::Id,
    path: &mut String,
    listing: &mut Option<Listing>,
) -> Option<PathBuf> {
    let current = Listing::refresh(listing, path);
    let folder = current.folder.clone();
    let entries = current.entries.clone();
    let mut entered_by_click = current.entered_by_click;
    let mut chosen = None;
    let mut new_path = None;
    let shown = std::fs::canonicalize(&folder).unwrap_or_else(|_| folder.clone());
    // one line whatever the path's length, so the dialog keeps its size and place
    ui.add(egui::Label::new(format!("In {}:", shown.display())).truncate());
    let mut clicked = |row: egui::Response, typed: String, is_dir: bool| {
        let second_half = entered_by_click && row.double_clicked();
        if row.clicked() {
            entered_by_click = false;
        }
        if second_half {
            return;
        }
        if row.double_clicked() && !is_dir {
            chosen = Some(typed_to_path(&typed));
        } else if row.clicked() {
            new_path = Some((typed, is_dir));
        }
    };
    egui::Frame::group(ui.style()).show(ui, |ui| {
        egui::ScrollArea::vertical()
            .max_height(180.0)
            .auto_shrink([false, false])
            .show(ui, |ui| {
                if let Some(up) = parent_typed(&folder) {
                    clicked(ui.selectable_label(false, "../"), up, true);
                }
                match &entries {
                    Err(e) => {
                        ui.colored_label(egui::Color32::from_rgb(255, 120, 100), e.as_str());
                    }
                    Ok(entries) if entries.is_empty() => {
                        ui.weak("no OBJ, glTF or GLB files here");
                    }
                    Ok(entries) => {
                        for e in entries {
                            let typed = typed_path(&folder, &e.name, e.is_dir);
                            let label = if e.is_dir {
                                format!("{}/", e.name)
                            } else {
                                e.name.clone()
                            };
                            let row = ui.selectable_label(path.trim() == typed, label);
                            clicked(row, typed, e.is_dir);
                        }
                    }
                }
            });
    });
    if let Some(l) = listing.as_mut() {
        l.entered_by_click = entered_by_click;
    }
    if let Some((typed, is_dir)) = new_path {
        if is_dir {
            let mut next = Listing::read(&folder_of_typed(&typed));
            next.entered_by_click = true;
            *listing = Some(next);
        }
        let end = typed.chars().count();
        *path = typed;
        let mut state = egui::TextEdit::load_state(ui.ctx(), field).unwrap_or_default();
        let cursor = egui::text::CCursor::new(end);
        state
            .cursor
            .set_char_range(Some(egui::text::CCursorRange::one(cursor)));
        state.store(ui.ctx(), field);
        ui.memory_mut(|m| m.request_focus(field));
    }
    chosen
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

/// Whether Enter submits the dialog whose path field is `field`: pressed in the field (a
/// single-line field gives up its focus on Enter) or with nothing focused, not on a button,
/// which Enter presses instead.
fn enter_submits(ui: &egui::Ui, field: &egui::Response) -> bool {
    ui.input(|i| i.key_pressed(egui::Key::Enter))
        && (field.lost_focus() || field.has_focus() || ui.memory(|m| m.focused().is_none()))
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
            Dialog::Open { path, listing } => {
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
                if let Some(file) = listing_ui(ui, edit.id, path, listing) {
                    request = Some(Request::Open(file));
                    keep = false;
                }
                // a single-line field gives up focus on Enter; either way Enter submits
                let enter = enter_submits(ui, &edit);
                let is_file = !path.trim().is_empty() && !typed_to_path(path).is_dir();
                ui.horizontal(|ui| {
                    if (ui.add_enabled(is_file, egui::Button::new("Open")).clicked() || enter)
                        && is_file
                        && request.is_none()
                    {
                        request = Some(Request::Open(typed_to_path(path)));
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
                as_morph,
                morph_name,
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
                let enter = enter_submits(ui, &edit);
                // glTF only: OBJ has no morph targets (the export says so if chosen anyway)
                // the name field shows only while the option is on
                ui.horizontal(|ui| {
                    let check = ui
                        .checkbox(as_morph, "as a morph target named")
                        .on_hover_text(
                            "Keep the mesh as loaded and add the sculpt as a blend shape \
                             (weight 0) for animation; .glb or .gltf only",
                        );
                    if check.changed() {
                        *error = None;
                    }
                    if *as_morph {
                        ui.add(
                            egui::TextEdit::singleline(morph_name)
                                .desired_width(160.0)
                                .id_salt("morph target name"),
                        )
                        .labelled_by(check.id);
                    }
                });
                let options = ExportOptions {
                    morph_target: as_morph.then(|| morph_name.trim().to_owned()),
                };
                if let Some(e) = error {
                    ui.colored_label(egui::Color32::from_rgb(255, 120, 100), e.as_str());
                }
                if *confirm_replace {
                    ui.colored_label(
                        egui::Color32::from_rgb(255, 200, 120),
                        "That file exists: Replace overwrites it.",
                    );
                }
                ui.horizontal(|ui| {
                    let label = if *confirm_replace {
                        "Replace"
                    } else {
                        "Export"
                    };
                    if (ui.button(label).clicked() || enter) && !path.trim().is_empty() {
                        let target = typed_to_path(path);
                        if target.exists() && !*confirm_replace {
                            *confirm_replace = true;
                        } else {
                            request = Some(Request::Export {
                                path: target,
                                overwrite: *confirm_replace,
                                then_quit: *then_quit,
                                options,
                            });
                        }
                    }
                    if ui.button("Browse…").clicked() {
                        *browse = Some(Browse::export(&typed_to_path(path)));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Waits (up to ten seconds) for a load started with [`Loading::start_with`] to finish.
    fn finish(loading: &Loading) -> Result<Session, LoadFailure> {
        for _ in 0..1000 {
            if let Some(r) = loading.poll() {
                return r;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        panic!("the load did not finish");
    }

    #[test]
    fn a_panic_on_the_loader_thread_comes_back_as_an_error_naming_the_file() {
        let path = PathBuf::from("/models/broken scan.glb");
        let loading = Loading::start_with(path, |_, progress| {
            progress(0.5);
            panic!("index 7 out of range for slice of length 3");
        });
        let failure = finish(&loading).map(|_| ()).expect_err("the load panicked");
        assert!(
            failure
                .short
                .starts_with("broken scan.glb: Kelvin Sculpt failed while reading it"),
            "{}",
            failure.short
        );
        assert!(
            failure
                .full
                .contains("index 7 out of range for slice of length 3")
                && failure.full.contains("/models/broken scan.glb"),
            "{}",
            failure.full
        );
    }

    #[test]
    fn a_load_that_does_not_panic_is_passed_through() {
        let dir = std::env::temp_dir().join(format!("ks-loader-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch folder");
        let path = dir.join("tri.obj");
        std::fs::write(&path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").expect("scratch file");
        let session = finish(&Loading::start(path.clone())).expect("a triangle loads");
        assert_eq!(session.document.geometry.world_triangles.len(), 1);
        let missing = finish(&Loading::start(dir.join("missing.obj")))
            .map(|_| ())
            .expect_err("a missing file");
        assert!(
            missing.short.starts_with("missing.obj: cannot read"),
            "{}",
            missing.short
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_open_dialog_lists_folders_then_mesh_files() {
        let dir = std::env::temp_dir().join(format!("ks-listing-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("scans")).expect("scratch folder");
        std::fs::create_dir_all(dir.join(".cache")).expect("scratch folder");
        for f in [
            "b.GLB",
            "a.obj",
            "notes.txt",
            ".hidden.obj",
            "Car.gltf",
            "car.bin",
        ] {
            std::fs::write(dir.join(f), b"").expect("scratch file");
        }
        let listing = Listing::read(&dir);
        let rows: Vec<(String, bool)> = listing
            .entries
            .expect("the folder reads")
            .into_iter()
            .map(|e| (e.name, e.is_dir))
            .collect();
        let expected = [
            ("scans", true),
            ("a.obj", false),
            ("b.GLB", false),
            ("Car.gltf", false),
        ];
        assert_eq!(
            rows,
            expected.map(|(n, d)| (n.to_owned(), d)).to_vec(),
            "folders first, then meshes by name whatever their case"
        );
        let missing = Listing::read(&dir.join("absent"));
        let err = missing
            .entries
            .expect_err("a missing folder cannot be listed");
        assert!(err.contains("absent"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_typed_path_lists_its_folder() {
        let here = std::env::temp_dir();
        let typed = here.display().to_string();
        assert_eq!(folder_of_typed(&typed), here, "a folder lists itself");
        assert_eq!(folder_of_typed(&format!("{typed}/mesh.obj")), here);
        assert_eq!(folder_of_typed("models/"), Path::new("models/"));
        assert_eq!(folder_of_typed("mesh.obj"), Path::new("."));
        assert_eq!(folder_of_typed("  "), Path::new("."));
        assert_eq!(typed_path(Path::new("."), "a.obj", false), "a.obj");
        let home = Some(Path::new("/home/ada"));
        assert_eq!(expand_home("~", home), Path::new("/home/ada"));
        assert_eq!(
            expand_home("~/m/a.obj", home),
            Path::new("/home/ada/m/a.obj")
        );
        assert_eq!(
            expand_home("~/m/", home).as_os_str(),
            "/home/ada/m/",
            "a trailing separator stays"
        );
        assert_eq!(expand_home("~bob/a.obj", home), Path::new("~bob/a.obj"));
        assert_eq!(expand_home("m/~/a.obj", home), Path::new("m/~/a.obj"));
        assert_eq!(expand_home("~/a.obj", None), Path::new("~/a.obj"));
        let sep = std::path::MAIN_SEPARATOR;
        let up = |p: &str| parent_typed(Path::new(p));
        assert_eq!(
            up("models/scans"),
            Some(format!("models{sep}")),
            "relative stays relative"
        );
        assert_eq!(up("models/"), Some(format!(".{sep}")));
        assert_eq!(
            up("/no/such/folder"),
            Some(format!("/no/such{sep}")),
            "a folder that does not exist can be left"
        );
        let cwd_parent = std::env::current_dir()
            .expect("a working folder")
            .parent()
            .map(|p| format!("{}{sep}", p.display()));
        assert_eq!(up("."), cwd_parent, "'.' goes to the resolved parent");
        assert_eq!(
            typed_path(Path::new("models"), "scans", true),
            format!("models{0}scans{0}", std::path::MAIN_SEPARATOR)
        );
    }
}
