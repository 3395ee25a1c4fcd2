//! The files an export refers to (glTF buffers and images, OBJ material libraries and their
//! textures), placed inside the output's folder so that the export is self-contained: moved
//! elsewhere as a folder, it still finds everything.
//!
//! A referenced file goes under the same relative name where that stays inside the output
//! folder, else beside the file that refers to it under a name no other file of the export
//! takes, and the reference is rewritten. Where the target is the source file itself (an
//! export beside its source) nothing is copied. Absolute references are left as they are, and
//! so are references to missing files; both get a warning.

use super::paths::{inside, is_absolute_reference, relative_name};
use super::save::{Transaction, folder_of};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The file that holds a reference: where it was read from and where it goes.
#[derive(Debug, Clone, Copy)]
pub struct Referrer<'a> {
    /// The folder of the source file, against which its relative names resolve.
    pub source_dir: &'a Path,
    /// The folder it is written into, relative to the output folder (`""` for the output's).
    pub target_dir: &'a Path,
}

/// Where a referenced file goes.
#[derive(Debug, Clone, PartialEq)]
pub struct Located {
    /// The file as found.
    pub source: PathBuf,
    /// Where it goes, relative to the output folder.
    pub target: PathBuf,
    /// The reference to write instead of the old one, when it changes.
    pub reference: Option<String>,
    /// The target is the source file itself: nothing to write.
    pub in_place: bool,
    /// The first time this file is placed (a later reference to it reuses the place).
    pub first: bool,
}

/// The plan of one export's files (see the module docs).
#[derive(Debug)]
pub struct Companions {
    out_dir: PathBuf,
    /// Names taken (relative to the output folder, lower-cased so that a case-insensitive
    /// file system cannot merge two of them).
    taken: HashMap<String, PathBuf>,
    /// Where each source file (canonical path) was placed.
    placed: HashMap<PathBuf, PathBuf>,
    warnings: Vec<String>,
}

fn key(rel: &Path) -> String {
    rel.to_string_lossy().replace('\\', "/").to_lowercase()
}

impl Companions {
    /// A plan for an export to `out`, whose own name is taken.
    pub fn new(out: &Path) -> Self {
        let mut plan = Self {
            out_dir: folder_of(out).to_path_buf(),
            taken: HashMap::new(),
            placed: HashMap::new(),
            warnings: Vec::new(),
        };
        if let Some(name) = out.file_name() {
            plan.taken.insert(key(Path::new(name)), PathBuf::new());
        }
        plan
    }

    /// The output folder.
    pub fn out_dir(&self) -> &Path {
        &self.out_dir
    }

    /// A file the export writes itself (an edited buffer, a rewritten library), named
    /// `name` in `folder` (relative to the output folder) unless that is taken, else
    /// `STEM_1.EXT`, `STEM_2.EXT`, …; returns its path relative to the output folder.
    pub fn generated(&mut self, folder: &Path, name: &str) -> PathBuf {
        let (stem, ext) = match name.rsplit_once('.') {
            Some((s, e)) if !s.is_empty() => (s, format!(".{e}")),
            _ => (name, String::new()),
        };
        let mut candidate = folder.join(name);
        let mut n = 1;
        while self.taken.contains_key(&key(&candidate)) {
            candidate = folder.join(format!("{stem}_{n}{ext}"));
            n += 1;
        }
        self.taken.insert(key(&candidate), PathBuf::new());
        candidate
    }

    /// Places the file `name` refers to from `referrer`; `None` when the reference stays as
    /// it is because it is absolute or the file is missing (a warning says so, naming it as
    /// `what`, e.g. "image 2 of Box.gltf").
    pub fn locate(&mut self, referrer: Referrer<'_>, name: &str, what: &str) -> Option<Located> {
        if is_absolute_reference(name) {
            self.warn(format!(
                "{what} is named by an absolute path or URI ({name}): left as it is, so the \
                 export is not self-contained"
            ));
            return None;
        }
        let source = referrer.source_dir.join(name);
        let canonical = match std::fs::canonicalize(&source) {
            Ok(c) if c.is_file() => c,
            _ => {
                self.warn(format!(
                    "{what} ({name}) was not found at {}: the reference is kept as it is",
                    source.display()
                ));
                return None;
            }
        };
        let natural = inside(referrer.target_dir, name);
        if let Some(target) = self.placed.get(&canonical).cloned() {
            let reference = (natural.as_ref() != Some(&target))
                .then(|| relative_name(referrer.target_dir, &target));
            let in_place = self.is_in_place(&target, &canonical);
            return Some(Located {
                source,
                target,
                reference,
                in_place,
                first: false,
            });
        }
        let (target, reference) = match natural {
            Some(t) if !self.taken.contains_key(&key(&t)) => {
                self.taken.insert(key(&t), canonical.clone());
                (t, None)
            }
            _ => {
                let base = Path::new(name)
                    .file_name()
                    .map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
                let t = self.generated(referrer.target_dir, &base);
                let reference = relative_name(referrer.target_dir, &t);
                (t, Some(reference))
            }
        };
        self.placed.insert(canonical.clone(), target.clone());
        let in_place = self.is_in_place(&target, &canonical);
        Some(Located {
            source,
            target,
            reference,
            in_place,
            first: true,
        })
    }

    /// [`Self::locate`], then a byte-for-byte copy of the file into `tx` unless it is already
    /// there; returns the new reference, if it changes.
    pub fn copy(
        &mut self,
        tx: &mut Transaction,
        referrer: Referrer<'_>,
        name: &str,
        what: &str,
    ) -> Option<String> {
        let found = self.locate(referrer, name, what)?;
        if found.first && !found.in_place {
            tx.copy(self.path(&found.target), found.source);
        }
        found.reference
    }

    /// `rel` (relative to the output folder) as a path to write.
    pub fn path(&self, rel: &Path) -> PathBuf {
        self.out_dir.join(rel)
    }

    /// Adds a warning.
    pub fn warn(&mut self, warning: String) {
        self.warnings.push(warning);
    }

    /// The warnings so far.
    pub fn into_warnings(self) -> Vec<String> {
        self.warnings
    }

    fn is_in_place(&self, target: &Path, canonical: &Path) -> bool {
        std::fs::canonicalize(self.path(target)).is_ok_and(|t| t == canonical)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tree(name: &str, files: &[&str]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ks-companions-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for f in files {
            let p = dir.join(f);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(&p, f.as_bytes()).unwrap();
        }
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn names_inside_stay_names_outside_come_beside_without_collisions() {
        let dir = tree(
            "place",
            &[
                "src/m/t.png",
                "src/m/tex/t.png",
                "src/shared/t.png",
                "src/m/a.bin",
            ],
        );
        let from = dir.join("src/m");
        let here = Referrer {
            source_dir: &from,
            target_dir: Path::new(""),
        };
        let mut plan = Companions::new(&dir.join("out/m.gltf"));
        let a = plan.locate(here, "tex/t.png", "a").unwrap();
        assert_eq!(
            (a.target.as_path(), &a.reference),
            (Path::new("tex/t.png"), &None)
        );
        assert!(a.first && !a.in_place);
        let b = plan.locate(here, "t.png", "b").unwrap();
        assert_eq!(b.target, Path::new("t.png"));
        let c = plan.locate(here, "../shared/t.png", "c").unwrap();
        assert_eq!(
            c.target,
            Path::new("t_1.png"),
            "t.png is taken by another file"
        );
        assert_eq!(c.reference.as_deref(), Some("t_1.png"));
        // the same file again reuses its place
        let again = plan.locate(here, "./tex/../tex/t.png", "d").unwrap();
        assert_eq!(again.target, Path::new("tex/t.png"));
        assert!(!again.first);
        // a name that would be the output itself is moved aside
        std::fs::write(from.join("m.gltf"), "x").unwrap();
        let clash = plan.locate(here, "m.gltf", "e").unwrap();
        assert_eq!(clash.reference.as_deref(), Some("m_1.gltf"));
        assert_eq!(plan.generated(Path::new(""), "m.bin"), Path::new("m.bin"));
        assert_eq!(plan.generated(Path::new(""), "m.bin"), Path::new("m_1.bin"));
        assert!(plan.into_warnings().is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn beside_the_source_nothing_is_copied_and_nothing_renamed() {
        let dir = tree("beside", &["m/a.bin", "m/tex/t.png"]);
        let from = dir.join("m");
        let here = Referrer {
            source_dir: &from,
            target_dir: Path::new(""),
        };
        let mut plan = Companions::new(&from.join("m-out.gltf"));
        let mut tx = Transaction::new(&from, false);
        assert_eq!(plan.copy(&mut tx, here, "a.bin", "buffer"), None);
        let t = plan.locate(here, "tex/t.png", "image").unwrap();
        assert!(t.in_place && t.reference.is_none());
        tx.commit().unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn absolute_and_missing_references_are_kept_with_a_warning() {
        let dir = tree("warn", &["m/a.bin"]);
        let from = dir.join("m");
        let here = Referrer {
            source_dir: &from,
            target_dir: Path::new(""),
        };
        let mut plan = Companions::new(&dir.join("out/x.gltf"));
        assert_eq!(
            plan.locate(here, "https://example.com/t.png", "image 0"),
            None
        );
        assert_eq!(plan.locate(here, "/srv/t.png", "image 1"), None);
        assert_eq!(plan.locate(here, "gone.png", "image 2"), None);
        let w = plan.into_warnings();
        assert_eq!(w.len(), 3, "{w:?}");
        assert!(
            w[0].starts_with("image 0") && w[0].contains("absolute"),
            "{w:?}"
        );
        assert!(
            w[2].contains("gone.png") && w[2].contains("not found"),
            "{w:?}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
