//! Crash recovery files: the unexported sculpt of a document, as a delta from its source.
//!
//! The autosave ([`super::autosave`]) writes one file per document into [`default_dir`]; at
//! start-up the window offers the newest for recovery. A file holds only the vertices whose
//! positions differ from the source as loaded (see [`VertexSet::is_edited`]), so taking a
//! snapshot is one pass over the positions and writing it is small. It is applied only to the
//! very bytes it was sculpted from (length and hash), and only whole: a file that is corrupt,
//! or whose source has changed, is refused and renamed aside (`*.rejected`), never applied
//! in part.
//!
//! # Format, version 1
//!
//! Little-endian throughout; `f32` positions as their bits, so a recovered mesh is the
//! autosaved one to the bit.
//!
//! | field | bytes | what |
//! | --- | --- | --- |
//! | magic | 8 | `KSRECOV\n` |
//! | version | u32 | 1 |
//! | source kind | u8 | 0: a file; 1: the built-in Spot |
//! | path length | u32 | then the source's absolute path (Unix: its bytes; elsewhere UTF-8) |
//! | source length | u64 | bytes of the source as loaded |
//! | source hash | u64 | FNV-1a 64 of those bytes |
//! | saved at | i64 | milliseconds since 1970-01-01 UTC |
//! | sets | u32 | the document's vertex sets; for each, in order: |
//! | · vertices | u32 | the set's vertex count (checked against the source) |
//! | · edited | u32 | k |
//! | · indices | k × u32 | strictly increasing, below the vertex count |
//! | · positions | k × 3 × u32 | x, y, z of each edited vertex (local frame) |
//! | checksum | u64 | FNV-1a 64 of every byte before it |

use super::geometry::VertexSet;
use super::session::Session;
use super::{Document, LoadError, builtin};
use glam::Vec3;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// The file's first bytes (the newline catches a text-mode transfer, as PNG's does).
pub const MAGIC: [u8; 8] = *b"KSRECOV\n";
/// The format version this build writes and reads.
pub const VERSION: u32 = 1;
/// The extension of recovery files.
pub const EXTENSION: &str = "ksrecovery";
/// Appended to a refused file's name when it is set aside.
pub const REJECTED: &str = "rejected";

/// FNV-1a, 64 bits: fixed by its specification (not by a crate's version), so files written
/// by one build are checked the same way by the next. It detects changes, not attacks.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        hash ^= u64::from(b);
        hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
    hash
}

/// The identity of a document's source bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Digest {
    /// How many bytes.
    pub len: u64,
    /// Their [`fnv1a64`].
    pub hash: u64,
}

impl Digest {
    /// The digest of `bytes`.
    pub fn of(bytes: &[u8]) -> Self {
        Self {
            len: bytes.len() as u64,
            hash: fnv1a64(bytes),
        }
    }
}

/// What a recovery file's sculpt was made on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SourceRef {
    /// A file, by absolute path.
    File(PathBuf),
    /// The built-in Spot.
    Builtin,
}

impl SourceRef {
    /// The source of `doc` (its path made absolute against the current folder).
    pub fn of(doc: &Document) -> Self {
        if doc.origin.builtin {
            return Self::Builtin;
        }
        let path = std::path::absolute(&doc.path).unwrap_or_else(|_| doc.path.clone());
        Self::File(path)
    }

    /// Its name for people: the file name, or the built-in mesh's.
    pub fn name(&self) -> String {
        match self {
            Self::Builtin => builtin::NAME.into(),
            Self::File(p) => p.file_name().map_or_else(
                || p.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            ),
        }
    }

    /// The recovery file's name for this source: one per document, so each autosave replaces
    /// the last; the path's hash keeps two `model.obj` in different folders apart.
    pub fn file_name(&self) -> String {
        match self {
            Self::Builtin => format!("builtin-spot.{EXTENSION}"),
            Self::File(p) => {
                let stem: String = p
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default()
                    .chars()
                    .map(|c| {
                        if c.is_alphanumeric() || c == '-' || c == '_' {
                            c
                        } else {
                            '_'
                        }
                    })
                    .take(48)
                    .collect();
                format!("{stem}-{:016x}.{EXTENSION}", fnv1a64(&path_bytes(p)))
            }
        }
    }
}

/// The edited vertices of one vertex set.
#[derive(Debug, Clone, PartialEq)]
pub struct SetDelta {
    /// The set's vertex count.
    pub vertices: u32,
    /// Edited vertices, increasing.
    pub indices: Vec<u32>,
    /// Their positions (local frame).
    pub positions: Vec<Vec3>,
}

/// The contents of a recovery file.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// What was sculpted.
    pub source: SourceRef,
    /// The source's bytes when it was loaded.
    pub digest: Digest,
    /// When the snapshot was taken (to the millisecond).
    pub saved_at: SystemTime,
    /// One delta per vertex set of the document, in order.
    pub sets: Vec<SetDelta>,
}

impl Snapshot {
    /// The edits of `doc` (every vertex that differs from its loaded position, bitwise): one
    /// pass over the positions, cheap enough for the UI thread between strokes.
    pub fn of(doc: &Document, saved_at: SystemTime) -> Self {
        let sets = doc.geometry.sets.iter().map(delta_of).collect();
        let ms = saved_at
            .duration_since(SystemTime::UNIX_EPOCH)
            .map_or(0, |d| d.as_millis() as u64);
        Self {
            source: SourceRef::of(doc),
            digest: doc.origin.digest,
            saved_at: SystemTime::UNIX_EPOCH + Duration::from_millis(ms),
            sets,
        }
    }

    /// How many vertices it moves, over all sets.
    pub fn num_edited(&self) -> usize {
        self.sets.iter().map(|s| s.indices.len()).sum()
    }

    /// The bytes of the file (see the module docs).
    pub fn encode(&self) -> Vec<u8> {
        let path = match &self.source {
            SourceRef::File(p) => path_bytes(p),
            SourceRef::Builtin => Vec::new(),
        };
        let mut out = Vec::with_capacity(64 + path.len() + self.num_edited() * 16);
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.push(u8::from(self.source == SourceRef::Builtin));
        out.extend_from_slice(&(path.len() as u32).to_le_bytes());
        out.extend_from_slice(&path);
        out.extend_from_slice(&self.digest.len.to_le_bytes());
        out.extend_from_slice(&self.digest.hash.to_le_bytes());
        out.extend_from_slice(&unix_ms(self.saved_at).to_le_bytes());
        out.extend_from_slice(&(self.sets.len() as u32).to_le_bytes());
        for set in &self.sets {
            out.extend_from_slice(&set.vertices.to_le_bytes());
            out.extend_from_slice(&(set.indices.len() as u32).to_le_bytes());
            for i in &set.indices {
                out.extend_from_slice(&i.to_le_bytes());
            }
            for p in &set.positions {
                for c in p.to_array() {
                    out.extend_from_slice(&c.to_bits().to_le_bytes());
                }
            }
        }
        let sum = fnv1a64(&out);
        out.extend_from_slice(&sum.to_le_bytes());
        out
    }

    /// Reads [`Self::encode`]'s bytes; any inconsistency is an error, nothing is guessed.
    pub fn decode(bytes: &[u8]) -> Result<Self, Problem> {
        if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
            return Err(Problem::NotRecovery);
        }
        let mut r = Reader { bytes, at: 8 };
        let version = r.u32("the version")?;
        if version != VERSION {
            return Err(Problem::Version(version));
        }
        let kind = r.take(1, "the source kind")?[0];
        let path_len = r.u32("the source path's length")? as usize;
        let path = r.take(path_len, "the source path")?;
        let source = match kind {
            0 => SourceRef::File(path_from_bytes(path).ok_or_else(|| {
                Problem::Damaged("its source path is not valid on this system".into())
            })?),
            1 if path.is_empty() => SourceRef::Builtin,
            _ => return Err(Problem::Damaged(format!("unknown source kind {kind}"))),
        };
        let digest = Digest {
            len: r.u64("the source length")?,
            hash: r.u64("the source hash")?,
        };
        let ms = r.u64("the time")?;
        let saved_at = SystemTime::UNIX_EPOCH + Duration::from_millis(ms);
        let num_sets = r.u32("the number of vertex sets")?;
        let mut sets = Vec::new();
        for s in 0..num_sets {
            let vertices = r.u32("a vertex count")?;
            let k = r.u32("an edit count")? as usize;
            // bounded by what is left, so a damaged count cannot ask for gigabytes
            let raw = r.take(k.saturating_mul(16), "the edited vertices")?;
            let (idx, pos) = raw.split_at(k * 4);
            let indices: Vec<u32> = idx.chunks_exact(4).map(le_u32).collect();
            let ok = indices.windows(2).all(|w| w[0] < w[1])
                && indices.last().is_none_or(|&i| i < vertices);
            if !ok {
                return Err(Problem::Damaged(format!(
                    "the edited vertices of set {s} are out of order or out of range"
                )));
            }
            let positions = pos
                .chunks_exact(12)
                .map(|c| {
                    let f = |o: usize| f32::from_bits(le_u32(&c[o..o + 4]));
                    Vec3::new(f(0), f(4), f(8))
                })
                .collect();
            sets.push(SetDelta {
                vertices,
                indices,
                positions,
            });
        }
        // the structure first, so that a file cut short says so; then the checksum, so that a
        // flipped bit anywhere is caught
        let body_end = r.at;
        let stored = r.u64("the checksum")?;
        if r.at != bytes.len() {
            return Err(Problem::Damaged(format!(
                "{} unexpected bytes after its end",
                bytes.len() - r.at
            )));
        }
        if fnv1a64(&bytes[..body_end]) != stored {
            return Err(Problem::Damaged(
                "its checksum does not match its contents".into(),
            ));
        }
        Ok(Self {
            source,
            digest,
            saved_at,
            sets,
        })
    }

    /// Writes the edits into `doc`, which must be the source (same digest, same vertex sets),
    /// all or nothing; then its normals and world mesh follow.
    pub fn apply(&self, doc: &mut Document) -> Result<(), Problem> {
        if doc.origin.digest != self.digest {
            return Err(Problem::SourceChanged(self.source.name()));
        }
        let sets = &doc.geometry.sets;
        if sets.len() != self.sets.len()
            || sets
                .iter()
                .zip(&self.sets)
                .any(|(s, d)| s.positions.len() != d.vertices as usize)
        {
            return Err(Problem::Mismatch(format!(
                "{} has other vertex sets than the autosaved sculpt (its buffers changed?)",
                self.source.name()
            )));
        }
        let g = &mut doc.geometry;
        for (set, delta) in g.sets.iter_mut().zip(&self.sets) {
            for (&i, &p) in delta.indices.iter().zip(&delta.positions) {
                set.positions[i as usize] = p;
            }
            if !delta.indices.is_empty() {
                set.recompute_all_normals();
            }
        }
        for i in 0..g.instances.len() {
            g.refresh_instance(i, None);
        }
        Ok(())
    }
}

fn delta_of(set: &VertexSet) -> SetDelta {
    let (indices, positions) = set
        .positions
        .iter()
        .zip(&set.original)
        .enumerate()
        .filter(|(_, (p, o))| p.to_array().map(f32::to_bits) != o.to_array().map(f32::to_bits))
        .map(|(i, (&p, _))| (i as u32, p))
        .unzip();
    SetDelta {
        vertices: set.positions.len() as u32,
        indices,
        positions,
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], Problem> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(self.truncated(what));
        };
        let out = &self.bytes[self.at..end];
        self.at = end;
        Ok(out)
    }

    fn truncated(&self, what: &'static str) -> Problem {
        Problem::Truncated {
            at: self.bytes.len(),
            reading: what,
        }
    }

    fn u32(&mut self, what: &'static str) -> Result<u32, Problem> {
        self.take(4, what).map(le_u32)
    }

    fn u64(&mut self, what: &'static str) -> Result<u64, Problem> {
        let b = self.take(8, what)?;
        Ok(u64::from_le_bytes(b.try_into().unwrap_or_default()))
    }
}

fn le_u32(b: &[u8]) -> u32 {
    u32::from_le_bytes(b.try_into().unwrap_or_default())
}

fn unix_ms(t: SystemTime) -> u64 {
    t.duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

#[cfg(unix)]
fn path_bytes(p: &Path) -> Vec<u8> {
    use std::os::unix::ffi::OsStrExt;
    p.as_os_str().as_bytes().to_vec()
}

#[cfg(not(unix))]
fn path_bytes(p: &Path) -> Vec<u8> {
    p.to_string_lossy().into_owned().into_bytes()
}

#[cfg(unix)]
fn path_from_bytes(b: &[u8]) -> Option<PathBuf> {
    use std::os::unix::ffi::OsStrExt;
    Some(PathBuf::from(std::ffi::OsStr::from_bytes(b)))
}

#[cfg(not(unix))]
fn path_from_bytes(b: &[u8]) -> Option<PathBuf> {
    std::str::from_utf8(b).ok().map(PathBuf::from)
}

/// Why a recovery file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum Problem {
    /// Reading, writing or renaming failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The magic is missing.
    #[error("it is not a Kelvin Sculpt recovery file")]
    NotRecovery,
    /// Another version of the format.
    #[error("it has format version {0}; this Kelvin Sculpt reads version {VERSION}")]
    Version(u32),
    /// It ends early.
    #[error("it is cut short: it ends at byte {at}, in {reading}")]
    Truncated {
        /// Its length.
        at: usize,
        /// The field that runs past the end.
        reading: &'static str,
    },
    /// It is inconsistent.
    #[error("it is damaged: {0}")]
    Damaged(String),
    /// The source's bytes differ from those the sculpt was made on.
    #[error("{0} has changed since the autosave, so the sculpt no longer fits it")]
    SourceChanged(String),
    /// The source's vertex sets differ.
    #[error("{0}")]
    Mismatch(String),
    /// The source cannot be opened.
    #[error("its source cannot be opened: {0}")]
    Source(#[from] LoadError),
}

impl Problem {
    /// Whether the file itself is at fault (so it is set aside rather than kept for another
    /// try): not when only its source is missing or unreadable for now.
    pub fn rejects_file(&self) -> bool {
        !matches!(self, Self::Io(_) | Self::Source(_))
    }
}

/// A problem with a named recovery file.
#[derive(Debug, thiserror::Error)]
#[error("recovery file {}: {problem}{}", path.display(), kept_note(.set_aside.as_deref()))]
pub struct RecoveryError {
    /// The recovery file.
    pub path: PathBuf,
    /// What is wrong.
    pub problem: Problem,
    /// Where it was set aside, if it was.
    pub set_aside: Option<PathBuf>,
}

fn kept_note(aside: Option<&Path>) -> String {
    aside.map_or_else(String::new, |p| {
        format!("; it was not applied and is kept as {}", p.display())
    })
}

impl RecoveryError {
    /// The error for `path`; a file at fault is renamed aside first.
    fn new(path: &Path, problem: Problem) -> Self {
        let set_aside = if problem.rejects_file() {
            set_aside(path).ok()
        } else {
            None
        };
        Self {
            path: path.to_path_buf(),
            problem,
            set_aside,
        }
    }
}

/// `$XDG_DATA_HOME/kelvin-sculpt/recovery` (else `~/.local/share/…`; the platform's data
/// folder on macOS and Windows), or `None` when there is no home to put it in.
pub fn default_dir() -> Option<PathBuf> {
    // the `dirs` crate follows the XDG spec (a relative XDG_DATA_HOME is ignored) and asks
    // macOS and Windows for their own folders, which hand code would get wrong
    dirs::data_dir().map(|d| d.join("kelvin-sculpt").join("recovery"))
}

/// Writes `bytes` to `path` so that a crash at any moment leaves either the old file or the
/// new one: a temporary file in the same folder, flushed to disk, renamed over it, and the
/// folder flushed so the rename itself survives a power cut.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, bytes, &mut |f, b| f.write_all(b))
}

/// [`write_atomic`] with the write itself passed in (tests make it fail halfway).
pub fn write_atomic_with(
    path: &Path,
    bytes: &[u8],
    write: &mut dyn FnMut(&mut std::fs::File, &[u8]) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let dir = super::save::folder_of(path);
    std::fs::create_dir_all(dir)?;
    let name = path
        .file_name()
        .map_or_else(|| "recovery".into(), |n| n.to_string_lossy());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        write(&mut file, bytes)?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&tmp, path)?;
        sync_folder(dir);
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(unix)]
fn sync_folder(dir: &Path) {
    // best effort: some file systems cannot flush a folder, and the data is already safe
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

#[cfg(not(unix))]
fn sync_folder(_dir: &Path) {}

/// Renames a refused file to `NAME.rejected` (or `NAME.rejected.2`, … : never over another
/// file), so it is neither offered again nor lost.
pub fn set_aside(path: &Path) -> std::io::Result<PathBuf> {
    let base = path.as_os_str().to_owned();
    for n in 1..1000 {
        let mut target = base.clone();
        target.push(format!(".{REJECTED}"));
        if n > 1 {
            target.push(format!(".{n}"));
        }
        let target = PathBuf::from(target);
        if !target.exists() {
            std::fs::rename(path, &target)?;
            return Ok(target);
        }
    }
    Err(std::io::Error::new(
        std::io::ErrorKind::AlreadyExists,
        "too many rejected copies already",
    ))
}

/// Reads and checks the recovery file at `path`; a damaged one is set aside.
pub fn read(path: &Path) -> Result<Snapshot, RecoveryError> {
    let bytes = std::fs::read(path).map_err(|e| RecoveryError::new(path, e.into()))?;
    Snapshot::decode(&bytes).map_err(|p| RecoveryError::new(path, p))
}

/// A readable recovery file.
#[derive(Debug, Clone)]
pub struct Found {
    /// Where it is.
    pub path: PathBuf,
    /// What it holds.
    pub snapshot: Snapshot,
}

/// Every recovery file in `dir`, newest first, and the errors of those that could not be read
/// (the damaged ones set aside). A missing folder holds none.
pub fn scan(dir: &Path) -> (Vec<Found>, Vec<RecoveryError>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return (Vec::new(), Vec::new());
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == EXTENSION) && p.is_file())
        .collect();
    paths.sort();
    let (mut found, mut errors) = (Vec::new(), Vec::new());
    for path in paths {
        match read(&path) {
            Ok(snapshot) => found.push(Found { path, snapshot }),
            Err(e) => errors.push(e),
        }
    }
    found.sort_by_key(|f| std::cmp::Reverse(f.snapshot.saved_at));
    (found, errors)
}

/// Opens the sculpt of `found`: its source read again, checked against the digest, the edits
/// applied; history starts there (nothing to undo) and the session counts as unsaved. A file
/// that does not fit its source is set aside.
pub fn open(found: &Found, progress: &mut dyn FnMut(f32)) -> Result<Session, RecoveryError> {
    let fail = |p: Problem| RecoveryError::new(&found.path, p);
    let mut doc = match &found.snapshot.source {
        SourceRef::Builtin => builtin::spot(),
        SourceRef::File(p) => Document::open(p, progress),
    }
    .map_err(|e| fail(e.into()))?;
    found.snapshot.apply(&mut doc).map_err(fail)?;
    let mut session = Session::new(doc);
    session.mark_unsaved();
    Ok(session)
}

/// "13:05 UTC on 2026-12-23 (4 minutes ago)": when a snapshot was taken, for the prompt.
pub fn describe_time(at: SystemTime, now: SystemTime) -> String {
    let secs = unix_ms(at) / 1000;
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    let clock = format!(
        "{:02}:{:02} UTC on {y:04}-{m:02}-{d:02}",
        rem / 3600,
        rem / 60 % 60
    );
    let ago = match now.duration_since(at) {
        Ok(d) if d.as_secs() < 60 => "less than a minute ago".to_string(),
        Ok(d) if d.as_secs() < 7200 => plural(d.as_secs() / 60, "minute"),
        Ok(d) if d.as_secs() < 2 * 86_400 => plural(d.as_secs() / 3600, "hour"),
        Ok(d) => plural(d.as_secs() / 86_400, "day"),
        Err(_) => "in the future: the clock was changed".to_string(),
    };
    format!("{clock} ({ago})")
}

fn plural(n: u64, unit: &str) -> String {
    if n == 1 {
        format!("1 {unit} ago")
    } else {
        format!("{n} {unit}s ago")
    }
}

/// Howard Hinnant's days-to-civil: the proleptic Gregorian date of a day since 1970-01-01.
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = (if mp < 10 { mp + 3 } else { mp - 9 }) as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::document::Format;

    /// A fresh folder under the system's temporary one.
    pub(crate) fn temp_dir(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("kelvin-recovery-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("a temporary folder");
        dir
    }

    /// A 6×6 grid in the z = 0 plane, as OBJ text.
    pub(crate) fn grid_obj(comment: &str) -> String {
        let mut text = format!("# {comment}\n");
        for j in 0..6 {
            for i in 0..6 {
                text += &format!("v {i} {j} 0\n");
            }
        }
        for j in 0..5 {
            for i in 0..5 {
                let a = j * 6 + i + 1;
                text += &format!("f {a} {} {}\nf {a} {} {}\n", a + 1, a + 7, a + 7, a + 6);
            }
        }
        text
    }

    /// The grid written to `dir/grid.obj` and opened.
    fn grid_file(dir: &Path) -> Document {
        let path = dir.join("grid.obj");
        std::fs::write(&path, grid_obj("a grid")).expect("written");
        Document::open(&path, &mut |_| {}).expect("the grid opens")
    }

    fn bits(doc: &Document) -> Vec<[u32; 3]> {
        doc.geometry.sets[0]
            .positions
            .iter()
            .map(|p| p.to_array().map(f32::to_bits))
            .collect()
    }

    fn sample() -> Snapshot {
        Snapshot {
            source: SourceRef::File("/models/ünï cödé/car.glb".into()),
            digest: Digest {
                len: 123_456,
                hash: 0xdead_beef_0123_4567,
            },
            saved_at: SystemTime::UNIX_EPOCH + Duration::from_millis(1_798_030_000_123),
            sets: vec![
                SetDelta {
                    vertices: 10,
                    indices: vec![0, 3, 9],
                    positions: vec![
                        Vec3::new(-0.0, f32::MIN_POSITIVE / 8.0, f32::INFINITY),
                        Vec3::new(f32::from_bits(0x7fc0_1234), 1.0e-38, -3.5),
                        Vec3::new(f32::MAX, f32::NEG_INFINITY, 0.1),
                    ],
                },
                SetDelta {
                    vertices: 0,
                    indices: vec![],
                    positions: vec![],
                },
            ],
        }
    }

    fn position_bits(s: &Snapshot) -> Vec<Vec<[u32; 3]>> {
        s.sets
            .iter()
            .map(|d| {
                d.positions
                    .iter()
                    .map(|p| p.to_array().map(f32::to_bits))
                    .collect()
            })
            .collect()
    }

    #[test]
    fn fnv1a64_matches_the_published_test_vectors() {
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn a_snapshot_round_trips_to_the_bit() {
        let s = sample();
        let bytes = s.encode();
        assert_eq!(&bytes[..8], b"KSRECOV\n");
        assert_eq!(&bytes[8..12], &1u32.to_le_bytes());
        let back = Snapshot::decode(&bytes).expect("decodes");
        assert_eq!(back.source, s.source);
        assert_eq!(back.digest, s.digest);
        assert_eq!(back.saved_at, s.saved_at);
        assert_eq!(
            position_bits(&back),
            position_bits(&s),
            "NaN payloads, −0, subnormals"
        );
        assert_eq!(back.sets[0].indices, [0, 3, 9]);
        assert_eq!(back.encode(), bytes);
        let builtin = Snapshot {
            source: SourceRef::Builtin,
            ..sample()
        };
        let back = Snapshot::decode(&builtin.encode()).expect("decodes");
        assert_eq!(back.source, SourceRef::Builtin);
    }

    #[test]
    fn a_file_cut_short_anywhere_is_refused_saying_so() {
        let bytes = sample().encode();
        for cut in 0..bytes.len() {
            let err = Snapshot::decode(&bytes[..cut]).expect_err("a cut file is refused");
            let text = err.to_string();
            if cut < 8 {
                assert!(matches!(err, Problem::NotRecovery), "{cut}: {text}");
            } else {
                assert!(
                    matches!(err, Problem::Truncated { at, .. } if at == cut),
                    "{cut}: {text}"
                );
                assert!(
                    text.starts_with("it is cut short: it ends at byte"),
                    "{text}"
                );
            }
        }
    }

    #[test]
    fn any_changed_byte_is_refused() {
        let bytes = sample().encode();
        for at in 0..bytes.len() {
            for flip in [0x01u8, 0x80, 0xff] {
                let mut bad = bytes.clone();
                bad[at] ^= flip;
                assert!(
                    Snapshot::decode(&bad).is_err(),
                    "byte {at} ^ {flip:#x} went unnoticed"
                );
            }
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(Snapshot::decode(&longer).is_err());
        let mut v2 = bytes;
        v2[8] = 2;
        let err = Snapshot::decode(&v2).expect_err("another version");
        assert_eq!(
            err.to_string(),
            "it has format version 2; this Kelvin Sculpt reads version 1"
        );
        assert_eq!(
            Snapshot::decode(b"# an OBJ, not a recovery file\n")
                .expect_err("not ours")
                .to_string(),
            "it is not a Kelvin Sculpt recovery file"
        );
    }

    #[test]
    fn a_recovered_document_is_the_snapshot_to_the_bit_with_nothing_to_undo() {
        let dir = temp_dir("apply");
        let mut doc = grid_file(&dir);
        let loaded = bits(&doc);
        let set = &mut doc.geometry.sets[0];
        set.positions[7].z = 0.25;
        set.positions[20] = Vec3::new(2.0000002, -0.0, 1.0e-30);
        let expected = bits(&doc);
        let snap = Snapshot::of(&doc, SystemTime::now());
        assert_eq!(snap.sets.len(), 1);
        assert_eq!(snap.sets[0].indices, [7, 20], "only the moved vertices");
        assert_eq!(snap.sets[0].vertices, 36);
        assert_eq!(snap.source, SourceRef::File(dir.join("grid.obj")));
        let path = dir.join(snap.source.file_name());
        write_atomic(&path, &snap.encode()).expect("written");
        let found = Found {
            path: path.clone(),
            snapshot: read(&path).expect("reads back"),
        };
        let session = open(&found, &mut |_| {}).expect("recovers");
        assert_eq!(bits(&session.document), expected);
        assert_ne!(expected, loaded);
        let set = &session.document.geometry.sets[0];
        let original: Vec<_> = set
            .original
            .iter()
            .map(|p| p.to_array().map(f32::to_bits))
            .collect();
        assert_eq!(
            original, loaded,
            "the heat map still measures from the file"
        );
        let world = &session.document.geometry.world_positions;
        assert_eq!(world[20].to_array().map(f32::to_bits), expected[20]);
        assert_eq!(session.history.undo_len(), 0);
        assert!(
            session.is_modified(),
            "a recovered sculpt is not in any file"
        );
        assert!(path.exists(), "the file stays until the sculpt is exported");
    }

    #[test]
    fn a_changed_source_is_refused_and_the_file_set_aside() {
        let dir = temp_dir("changed");
        let mut doc = grid_file(&dir);
        doc.geometry.sets[0].positions[3].z = 1.0;
        let snap = Snapshot::of(&doc, SystemTime::now());
        let path = dir.join(snap.source.file_name());
        let bytes = snap.encode();
        write_atomic(&path, &bytes).expect("written");
        // same vertices, one comment letter changed: the bytes differ
        std::fs::write(dir.join("grid.obj"), grid_obj("a grip")).expect("changed");
        let found = Found {
            path: path.clone(),
            snapshot: snap,
        };
        let err = open(&found, &mut |_| {}).expect_err("refused");
        assert!(matches!(err.problem, Problem::SourceChanged(_)), "{err}");
        let aside = err.set_aside.clone().expect("set aside");
        assert_eq!(aside, dir.join(format!("{}.rejected", snap_name(&path))));
        assert!(!path.exists());
        assert_eq!(std::fs::read(&aside).expect("kept"), bytes, "kept whole");
        let text = err.to_string();
        assert!(
            text.contains(&path.display().to_string())
                && text.contains("grid.obj has changed since the autosave")
                && text.contains("kept as"),
            "{text}"
        );
    }

    fn snap_name(path: &Path) -> String {
        path.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    #[test]
    fn other_vertex_sets_are_refused_whole() {
        let dir = temp_dir("mismatch");
        let mut doc = grid_file(&dir);
        doc.geometry.sets[0].positions[3].z = 1.0;
        let mut snap = Snapshot::of(&doc, SystemTime::now());
        snap.sets[0].vertices = 37;
        let mut fresh = grid_file(&dir);
        let before = bits(&fresh);
        let err = snap.apply(&mut fresh).expect_err("refused");
        assert!(matches!(err, Problem::Mismatch(_)), "{err}");
        assert_eq!(bits(&fresh), before, "nothing applied");
    }

    #[test]
    fn a_damaged_file_is_reported_and_set_aside_not_offered() {
        let dir = temp_dir("scan");
        let old = Snapshot {
            saved_at: SystemTime::UNIX_EPOCH + Duration::from_secs(1000),
            ..sample()
        };
        let new = Snapshot {
            source: SourceRef::Builtin,
            saved_at: SystemTime::UNIX_EPOCH + Duration::from_secs(2000),
            ..sample()
        };
        write_atomic(&dir.join("a.ksrecovery"), &new.encode()).expect("written");
        write_atomic(&dir.join("b.ksrecovery"), &old.encode()).expect("written");
        let mut cut = old.encode();
        cut.truncate(40);
        std::fs::write(dir.join("c.ksrecovery"), &cut).expect("written");
        std::fs::write(dir.join("notes.txt"), "not ours").expect("written");
        let (found, errors) = scan(&dir);
        let names: Vec<_> = found.iter().map(|f| snap_name(&f.path)).collect();
        assert_eq!(names, ["a.ksrecovery", "b.ksrecovery"], "newest first");
        assert_eq!(errors.len(), 1);
        let text = errors[0].to_string();
        assert!(
            text.starts_with(&format!(
                "recovery file {}: it is cut short",
                dir.join("c.ksrecovery").display()
            )) && text.ends_with("c.ksrecovery.rejected"),
            "{text}"
        );
        assert_eq!(
            std::fs::read(dir.join("c.ksrecovery.rejected")).expect("kept"),
            cut
        );
        // a second rejection of the same name does not replace the first
        std::fs::write(dir.join("c.ksrecovery"), b"junk").expect("written");
        let (_, errors) = scan(&dir);
        assert_eq!(
            errors[0].set_aside.as_deref(),
            Some(dir.join("c.ksrecovery.rejected.2").as_path())
        );
        assert!(dir.join("notes.txt").exists());
        assert_eq!(scan(&dir.join("missing")).0.len(), 0);
    }

    #[test]
    fn a_write_that_fails_midway_leaves_the_previous_file_whole() {
        let dir = temp_dir("atomic");
        let path = dir.join("x.ksrecovery");
        let first = sample().encode();
        write_atomic(&path, &first).expect("written");
        let second = Snapshot {
            source: SourceRef::Builtin,
            ..sample()
        }
        .encode();
        let err = write_atomic_with(&path, &second, &mut |f, b| {
            f.write_all(&b[..b.len() / 2])?;
            Err(std::io::Error::other("disk full"))
        })
        .expect_err("the write fails");
        assert_eq!(err.to_string(), "disk full");
        assert_eq!(std::fs::read(&path).expect("still there"), first);
        let left: Vec<_> = std::fs::read_dir(&dir)
            .expect("listed")
            .filter_map(Result::ok)
            .map(|e| e.file_name())
            .collect();
        assert_eq!(
            left,
            [std::ffi::OsString::from("x.ksrecovery")],
            "no temporary left"
        );
        write_atomic(&path, &second).expect("written");
        assert_eq!(std::fs::read(&path).expect("replaced"), second);
    }

    #[test]
    fn names_keep_documents_apart() {
        let a = SourceRef::File("/a/car.obj".into());
        let b = SourceRef::File("/b/car.obj".into());
        assert_ne!(a.file_name(), b.file_name());
        assert!(a.file_name().starts_with("car-") && a.file_name().ends_with(".ksrecovery"));
        assert_eq!(SourceRef::Builtin.file_name(), "builtin-spot.ksrecovery");
        assert_eq!(a.name(), "car.obj");
        assert_eq!(SourceRef::Builtin.name(), "spot.obj");
        let odd = SourceRef::File("/x/my model (v2).final.obj".into());
        assert!(
            odd.file_name().starts_with("my_model__v2__final-"),
            "{}",
            odd.file_name()
        );
    }

    #[test]
    fn times_read_as_utc_dates() {
        let at = |s: u64| SystemTime::UNIX_EPOCH + Duration::from_secs(s);
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
        assert_eq!(civil_from_days(-1), (1969, 12, 31));
        // 2026-12-23 13:05:12 UTC
        let t = at(1_798_031_112);
        assert_eq!(
            describe_time(t, t + Duration::from_secs(5)),
            "13:05 UTC on 2026-12-23 (less than a minute ago)"
        );
        assert!(describe_time(t, t + Duration::from_secs(61)).ends_with("(1 minute ago)"));
        assert!(describe_time(t, t + Duration::from_secs(3 * 3600)).ends_with("(3 hours ago)"));
        assert!(describe_time(t, t - Duration::from_secs(60)).contains("the clock"));
    }

    #[test]
    fn a_document_remembers_its_bytes() {
        let text = grid_obj("x");
        let doc = Document::from_bytes(
            Path::new("g.obj"),
            Format::Obj,
            text.clone().into_bytes(),
            &mut |_| {},
        )
        .expect("parses");
        assert_eq!(doc.origin.digest, Digest::of(text.as_bytes()));
        assert!(!doc.origin.builtin);
    }
}
