//! Atomic, non-clobbering file writes.
//!
//! Data goes to a temporary file in the target's folder, is flushed to disk, and is renamed
//! over the target: an interrupted save leaves the old file whole. An export of several files
//! (a `.gltf` and its buffers and images, an OBJ and its libraries) is one [`Transaction`]:
//! all of them land, or none does.

use super::error::{SaveError, SaveErrorKind};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Refuses when `path` exists and `overwrite` is false.
pub fn check_target(path: &Path, overwrite: bool) -> Result<(), SaveError> {
    if !overwrite && path.exists() {
        return Err(SaveError::new(path, SaveErrorKind::Exists));
    }
    Ok(())
}

/// The folder a file is written into: its parent, or `.` for a bare file name.
pub fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// The name companion files of `out` take (`NAME.bin` beside `NAME.gltf`).
pub fn output_stem(out: &Path) -> String {
    out.file_stem()
        .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned())
}

/// Writes `bytes` to `path` atomically (see the module docs).
pub fn write_atomic(path: &Path, bytes: &[u8], overwrite: bool) -> Result<(), SaveError> {
    check_target(path, overwrite)?;
    let io = |e: std::io::Error| SaveError::new(path, SaveErrorKind::Io(e));
    let dir = folder_of(path);
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        drop(file);
        if !overwrite && path.exists() {
            // Lost a race with another writer: keep their file.
            return Err(std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "the file appeared while saving",
            ));
        }
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io)
}

/// Writes a staged file's bytes as they are made (a large mesh's file need not be one array,
/// nor a copy of its source, first).
type Writer<'a> = Box<dyn Fn(&mut dyn Write) -> std::io::Result<()> + 'a>;

/// What a staged file holds.
enum Content<'a> {
    Bytes(Vec<u8>),
    /// What a writer writes.
    Written(Writer<'a>),
    /// A file copied byte for byte.
    CopyOf(PathBuf),
}

impl std::fmt::Debug for Content<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Content::Bytes(b) => write!(f, "Bytes({} bytes)", b.len()),
            Content::Written(_) => f.write_str("Written"),
            Content::CopyOf(p) => f.debug_tuple("CopyOf").field(p).finish(),
        }
    }
}

/// One step already taken, undone in reverse order when a later one fails.
#[derive(Debug)]
enum Step {
    /// A folder made for a target.
    Folder(PathBuf),
    /// A temporary file holding a target's new bytes.
    Temp(PathBuf),
    /// The old file at a target, kept under a second name until the commit succeeds.
    Kept { target: PathBuf, backup: PathBuf },
    /// A new file renamed into place.
    Placed(PathBuf),
}

/// Several files written all or none.
///
/// Every target is checked before anything is written; each file is staged as a temporary
/// in its target's folder and flushed; then all are renamed into place, in the order they
/// were added (so add the file that names the others last). A failure anywhere removes the
/// temporaries and the folders made, and undoes the renames already done, restoring any file
/// that was replaced: nothing new is left behind.
#[derive(Debug)]
pub struct Transaction<'a> {
    overwrite: bool,
    /// Missing folders below this one are made; it must exist itself.
    root: PathBuf,
    files: Vec<(PathBuf, Content<'a>)>,
    /// Fails just before the rename of file N (tests of the undo).
    #[cfg(test)]
    fail_before_rename: Option<usize>,
}

impl<'a> Transaction<'a> {
    /// A transaction writing into `root` (and folders below it, made as needed); existing
    /// files are replaced only when `overwrite`.
    pub fn new(root: &Path, overwrite: bool) -> Self {
        Self {
            overwrite,
            root: root.to_path_buf(),
            files: Vec::new(),
            #[cfg(test)]
            fail_before_rename: None,
        }
    }

    /// Adds a file with these bytes.
    pub fn write(&mut self, path: PathBuf, bytes: Vec<u8>) {
        self.files.push((path, Content::Bytes(bytes)));
    }

    /// Adds a file of the bytes `writer` writes.
    pub fn write_with(
        &mut self,
        path: PathBuf,
        writer: impl Fn(&mut dyn Write) -> std::io::Result<()> + 'a,
    ) {
        self.files.push((path, Content::Written(Box::new(writer))));
    }

    /// Adds a byte-for-byte copy of `from`.
    pub fn copy(&mut self, path: PathBuf, from: PathBuf) {
        self.files.push((path, Content::CopyOf(from)));
    }

    /// Writes every file, or none (see the type's docs). A copy whose target already holds
    /// exactly the source's bytes is left alone: nothing is overwritten, so it needs no
    /// `overwrite` (two exports of one model into one folder share its textures).
    pub fn commit(mut self) -> Result<(), SaveError> {
        self.check()?;
        self.files
            .retain(|(path, content)| !holds(path, content).unwrap_or(false));
        self.check_existing()?;
        let mut steps = Vec::new();
        match self.run(&mut steps) {
            Ok(()) => {
                for step in &steps {
                    if let Step::Kept { backup, .. } = step {
                        let _ = std::fs::remove_file(backup);
                    }
                }
                Ok(())
            }
            Err(e) => {
                undo(steps);
                Err(e)
            }
        }
    }

    /// Refuses before writing anything: an existing target without `overwrite` (see
    /// [`Self::check_existing`]), a folder in a file's place, or one file named twice.
    fn check(&self) -> Result<(), SaveError> {
        if !self.root.is_dir() {
            return Err(SaveError::new(
                &self.root,
                SaveErrorKind::Io(std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "the folder does not exist",
                )),
            ));
        }
        let mut seen = std::collections::HashSet::new();
        for (path, _) in &self.files {
            if path.is_dir() {
                return Err(SaveError::new(
                    path,
                    SaveErrorKind::Io(std::io::Error::other("a folder of that name is in the way")),
                ));
            }
            if !seen.insert(path) {
                return Err(SaveError::new(
                    path,
                    SaveErrorKind::Unsupported("the export names this file twice".into()),
                ));
            }
        }
        Ok(())
    }

    /// Refuses an existing target without `overwrite`.
    fn check_existing(&self) -> Result<(), SaveError> {
        for (path, _) in &self.files {
            check_target(path, self.overwrite)?;
        }
        Ok(())
    }

    fn run(&self, steps: &mut Vec<Step>) -> Result<(), SaveError> {
        let pid = std::process::id();
        let mut temps = Vec::with_capacity(self.files.len());
        for (i, (path, content)) in self.files.iter().enumerate() {
            let io = |e: std::io::Error| SaveError::new(path, SaveErrorKind::Io(e));
            let dir = folder_of(path);
            self.make_folders(dir, steps).map_err(io)?;
            let tmp = dir.join(format!(".{}.{pid}.{i}.tmp", file_name(path)));
            let mut file = std::fs::File::create_new(&tmp).map_err(io)?;
            steps.push(Step::Temp(tmp.clone()));
            match content {
                Content::Bytes(bytes) => file.write_all(bytes).map_err(io)?,
                Content::Written(writer) => {
                    // whole megabytes to the file, however small the writer's pieces
                    let mut out = std::io::BufWriter::with_capacity(1 << 20, &mut file);
                    writer(&mut out).map_err(io)?;
                    out.flush().map_err(io)?;
                }
                Content::CopyOf(from) => {
                    let mut src = std::fs::File::open(from).map_err(|e| io(read_error(from, e)))?;
                    std::io::copy(&mut src, &mut file).map_err(|e| io(read_error(from, e)))?;
                }
            }
            file.sync_all().map_err(io)?;
            temps.push(tmp);
        }
        for (i, ((path, _), tmp)) in self.files.iter().zip(&temps).enumerate() {
            let io = |e: std::io::Error| SaveError::new(path, SaveErrorKind::Io(e));
            #[cfg(test)]
            if self.fail_before_rename == Some(i) {
                return Err(io(std::io::Error::other("injected failure")));
            }
            if path.exists() {
                if !self.overwrite {
                    // lost a race with another writer: keep their file
                    return Err(SaveError::new(path, SaveErrorKind::Exists));
                }
                // a second name for the old file, so an undo can put it back
                let backup = folder_of(path).join(format!(".{}.{pid}.{i}.old", file_name(path)));
                match std::fs::hard_link(path, &backup) {
                    Err(e) if e.kind() != std::io::ErrorKind::AlreadyExists => {
                        // a file system without hard links: a copy does the same job
                        std::fs::copy(path, &backup).map(drop)
                    }
                    r => r,
                }
                .map_err(io)?;
                steps.push(Step::Kept {
                    target: path.clone(),
                    backup,
                });
            }
            std::fs::rename(tmp, path).map_err(io)?;
            steps.push(Step::Placed(path.clone()));
        }
        // make the renames themselves durable (not every platform can open a folder)
        for (path, _) in &self.files {
            if let Ok(dir) = std::fs::File::open(folder_of(path)) {
                let _ = dir.sync_all();
            }
        }
        Ok(())
    }

    /// Makes `dir` and its missing parents, down from the root (which is never made).
    fn make_folders(&self, dir: &Path, steps: &mut Vec<Step>) -> std::io::Result<()> {
        let mut missing = Vec::new();
        let mut d = dir;
        while !d.is_dir() && d != self.root && d.starts_with(&self.root) {
            missing.push(d.to_path_buf());
            match d.parent() {
                Some(p) => d = p,
                None => break,
            }
        }
        for m in missing.into_iter().rev() {
            std::fs::create_dir(&m)?;
            steps.push(Step::Folder(m));
        }
        Ok(())
    }
}

/// Undoes `steps` in reverse: new files removed, replaced ones restored, temporaries and
/// made folders removed.
fn undo(steps: Vec<Step>) {
    for step in steps.into_iter().rev() {
        let _ = match step {
            Step::Placed(target) => std::fs::remove_file(target),
            Step::Kept { target, backup } => std::fs::rename(backup, target),
            Step::Temp(tmp) => match std::fs::remove_file(tmp) {
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()), // renamed
                r => r,
            },
            Step::Folder(dir) => std::fs::remove_dir(dir),
        };
    }
}

/// Whether `content` is a copy and `path` a file that already holds its bytes.
fn holds(path: &Path, content: &Content) -> std::io::Result<bool> {
    let Content::CopyOf(from) = content else {
        return Ok(false);
    };
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() && m.len() == std::fs::metadata(from)?.len() => {
            Ok(std::fs::read(path)? == std::fs::read(from)?)
        }
        _ => Ok(false),
    }
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned())
}

/// A read error that says which file could not be read.
fn read_error(from: &Path, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("cannot read {}: {e}", from.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_to_overwrite_unless_asked_and_leaves_no_temporaries() {
        let dir = std::env::temp_dir().join(format!("ks-save-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.txt");
        let _ = std::fs::remove_file(&path);
        write_atomic(&path, b"one", false).unwrap();
        let err = write_atomic(&path, b"two", false).unwrap_err();
        assert!(matches!(err.kind, SaveErrorKind::Exists));
        assert_eq!(std::fs::read(&path).unwrap(), b"one");
        write_atomic(&path, b"two", true).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The names in `dir` and below, sorted.
    fn listing(dir: &Path) -> Vec<PathBuf> {
        let mut out = Vec::new();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p.clone());
                }
                out.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
        out.sort();
        out
    }

    fn fresh(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ks-tx-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_transaction_writes_copies_and_makes_folders() {
        let dir = fresh("ok");
        std::fs::write(dir.join("src.bin"), b"\x00\x01source").unwrap();
        let mut tx = Transaction::new(&dir, false);
        tx.copy(dir.join("sub/deeper/copy.bin"), dir.join("src.bin"));
        tx.write(dir.join("main.txt"), b"main".to_vec());
        tx.commit().unwrap();
        assert_eq!(
            std::fs::read(dir.join("sub/deeper/copy.bin")).unwrap(),
            b"\x00\x01source"
        );
        assert_eq!(std::fs::read(dir.join("main.txt")).unwrap(), b"main");
        let names: Vec<PathBuf> = [
            "main.txt",
            "src.bin",
            "sub",
            "sub/deeper",
            "sub/deeper/copy.bin",
        ]
        .iter()
        .map(PathBuf::from)
        .collect();
        assert_eq!(listing(&dir), names, "no temporaries left");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn one_existing_target_refuses_the_whole_transaction() {
        let dir = fresh("exists");
        std::fs::write(dir.join("b.txt"), b"theirs").unwrap();
        let before = listing(&dir);
        let mut tx = Transaction::new(&dir, false);
        tx.write(dir.join("new/a.txt"), b"a".to_vec());
        tx.write(dir.join("b.txt"), b"b".to_vec());
        let err = tx.commit().unwrap_err();
        assert!(matches!(err.kind, SaveErrorKind::Exists), "{err}");
        assert!(err.path.ends_with("b.txt"));
        assert_eq!(listing(&dir), before, "nothing new");
        assert_eq!(std::fs::read(dir.join("b.txt")).unwrap(), b"theirs");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failure_while_staging_leaves_nothing_behind() {
        let dir = fresh("stage");
        let before = listing(&dir);
        let mut tx = Transaction::new(&dir, false);
        tx.write(dir.join("sub/a.txt"), b"a".to_vec());
        tx.copy(dir.join("b.txt"), dir.join("no-such-source"));
        tx.write(dir.join("c.txt"), b"c".to_vec());
        let err = tx.commit().unwrap_err().to_string();
        assert!(
            err.contains("no-such-source") && err.contains("b.txt"),
            "{err}"
        );
        assert_eq!(
            listing(&dir),
            before,
            "temporaries and made folders removed"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failure_after_some_renames_undoes_them_and_restores_replaced_files() {
        let dir = fresh("undo");
        std::fs::write(dir.join("b.txt"), b"old b").unwrap();
        let before = listing(&dir);
        for fail_at in 1..3 {
            let mut tx = Transaction::new(&dir, true);
            tx.write(dir.join("sub/a.txt"), b"a".to_vec());
            tx.write(dir.join("b.txt"), b"new b".to_vec());
            tx.write(dir.join("c.txt"), b"c".to_vec());
            tx.fail_before_rename = Some(fail_at);
            let err = tx.commit().unwrap_err().to_string();
            assert!(err.contains("injected failure"), "{err}");
            assert_eq!(listing(&dir), before, "failing before rename {fail_at}");
            assert_eq!(std::fs::read(dir.join("b.txt")).unwrap(), b"old b");
        }
        // and without the failure it replaces b and removes the old copy it kept
        let mut tx = Transaction::new(&dir, true);
        tx.write(dir.join("b.txt"), b"new b".to_vec());
        tx.commit().unwrap();
        assert_eq!(std::fs::read(dir.join("b.txt")).unwrap(), b"new b");
        assert_eq!(listing(&dir), before);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_target_that_already_holds_the_bytes_is_not_an_overwrite() {
        let dir = fresh("same");
        std::fs::write(dir.join("src.png"), b"png").unwrap();
        std::fs::write(dir.join("copy.png"), b"png").unwrap();
        let mut tx = Transaction::new(&dir, false);
        tx.copy(dir.join("copy.png"), dir.join("src.png"));
        tx.write(dir.join("new.txt"), b"n".to_vec());
        tx.commit().unwrap();
        assert_eq!(std::fs::read(dir.join("new.txt")).unwrap(), b"n");
        // different bytes are still refused, and so is a written file even with the same bytes
        std::fs::write(dir.join("other.png"), b"other").unwrap();
        let mut tx = Transaction::new(&dir, false);
        tx.copy(dir.join("copy.png"), dir.join("other.png"));
        assert!(matches!(
            tx.commit().unwrap_err().kind,
            SaveErrorKind::Exists
        ));
        let mut tx = Transaction::new(&dir, false);
        tx.write(dir.join("new.txt"), b"n".to_vec());
        assert!(matches!(
            tx.commit().unwrap_err().kind,
            SaveErrorKind::Exists
        ));
        assert_eq!(std::fs::read(dir.join("copy.png")).unwrap(), b"png");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_folder_in_the_way_or_a_file_named_twice_is_refused_up_front() {
        let dir = fresh("check");
        std::fs::create_dir(dir.join("taken")).unwrap();
        let before = listing(&dir);
        let mut tx = Transaction::new(&dir, true);
        tx.write(dir.join("a.txt"), b"a".to_vec());
        tx.write(dir.join("taken"), b"x".to_vec());
        assert!(tx.commit().unwrap_err().to_string().contains("folder"));
        let mut tx = Transaction::new(&dir, true);
        tx.write(dir.join("a.txt"), b"a".to_vec());
        tx.write(dir.join("a.txt"), b"b".to_vec());
        assert!(tx.commit().unwrap_err().to_string().contains("twice"));
        // the folder written into is not made: a mistyped one is named
        let mut tx = Transaction::new(&dir.join("typo"), false);
        tx.write(dir.join("typo/sub/a.txt"), b"a".to_vec());
        let err = tx.commit().unwrap_err();
        assert!(
            err.to_string().contains("the folder does not exist"),
            "{err}"
        );
        assert!(err.path.ends_with("typo"));
        assert_eq!(listing(&dir), before);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
