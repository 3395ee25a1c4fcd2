//! The errors at the document's boundary: one for loading, one for saving.
//!
//! Each names the file and the problem; the path goes last, as in the rest of the program.

use std::path::{Path, PathBuf};

/// A file could not be opened as a sculptable mesh.
#[derive(Debug, thiserror::Error)]
#[error("{kind} (in {})", path.display())]
pub struct LoadError {
    /// The file that failed.
    pub path: PathBuf,
    /// What was wrong with it.
    pub kind: LoadErrorKind,
}

/// What was wrong with a file.
#[derive(Debug, thiserror::Error)]
pub enum LoadErrorKind {
    /// The file (or a buffer or image it references) could not be read.
    #[error("cannot read {what}: {source}")]
    Io {
        /// What was being read.
        what: String,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// The extension names no format we read.
    #[error("{}", unknown_format(.0))]
    UnknownFormat(String),
    /// Malformed content, with where and why.
    #[error("{0}")]
    Malformed(String),
    /// Valid glTF that uses a compression we cannot decode.
    #[error("{0}")]
    Unsupported(String),
    /// A position is NaN or infinite.
    #[error("vertex {index} has a non-finite position")]
    NonFinitePosition {
        /// Index of the vertex in its array (OBJ: 0-based `v` line; glTF: accessor element).
        index: usize,
    },
    /// Nothing in the file can be sculpted.
    #[error("the file has no triangles to sculpt")]
    NoTriangles,
    /// The reader itself failed (a panic caught on the loader thread): a bug, not the file's
    /// fault, reported instead of taking the window down.
    #[error("Kelvin Sculpt failed while reading it (a bug, please report it): {0}")]
    Internal(String),
}

impl LoadError {
    /// Wraps `kind` with the path it came from.
    pub fn new(path: &Path, kind: LoadErrorKind) -> Self {
        Self {
            path: path.to_path_buf(),
            kind,
        }
    }

    /// A malformed-file error.
    pub fn malformed(path: &Path, why: impl Into<String>) -> Self {
        Self::new(path, LoadErrorKind::Malformed(why.into()))
    }
}

/// A document could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{kind} (writing {})", path.display())]
pub struct SaveError {
    /// The file that was being written.
    pub path: PathBuf,
    /// Why it failed.
    pub kind: SaveErrorKind,
}

/// Why a save failed.
#[derive(Debug, thiserror::Error)]
pub enum SaveErrorKind {
    /// The target exists and overwriting was not requested.
    #[error("the file already exists (pass --force to overwrite it)")]
    Exists,
    /// The extension names no format we write.
    #[error("{}", unknown_format(.0))]
    UnknownFormat(String),
    /// The document cannot be written in that format.
    #[error("{0}")]
    Unsupported(String),
    /// The operating system refused.
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

impl SaveError {
    /// Wraps `kind` with the path it concerns.
    pub fn new(path: &Path, kind: SaveErrorKind) -> Self {
        Self {
            path: path.to_path_buf(),
            kind,
        }
    }
}

/// What an extension that names no mesh format (`ext`, without the dot) gets told.
fn unknown_format(ext: &str) -> String {
    if ext.is_empty() {
        "no file extension (expected .obj, .gltf or .glb)".into()
    } else {
        format!("unknown file type '.{ext}' (expected .obj, .gltf or .glb)")
    }
}
