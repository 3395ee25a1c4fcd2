//! Paths between a source file's folder and an export's, so that what a file references by a
//! relative path (glTF buffers and images, OBJ material libraries) is still found from wherever
//! the export is written.

use std::path::{Component, Path, PathBuf};

/// `p` made absolute: resolved where it exists, else joined to the working folder.
pub fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p)
        .unwrap_or_else(|_| std::env::current_dir().map_or_else(|_| p.to_path_buf(), |d| d.join(p)))
}

/// `to` relative to the folder `from` (both made absolute); absolute where they share no root.
pub fn relative(from: &Path, to: &Path) -> PathBuf {
    let (from, to) = (absolute(from), absolute(to));
    let fc: Vec<Component> = from.components().collect();
    let tc: Vec<Component> = to.components().collect();
    let common = fc.iter().zip(&tc).take_while(|(a, b)| a == b).count();
    if common == 0 {
        return to;
    }
    let mut out = PathBuf::new();
    for _ in common..fc.len() {
        out.push("..");
    }
    for c in &tc[common..] {
        out.push(c);
    }
    out
}

/// Whether two folders are the same one.
pub fn same_folder(a: &Path, b: &Path) -> bool {
    absolute(a) == absolute(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_climb_and_descend() {
        let r = relative(Path::new("/a/b/out"), Path::new("/a/src/tex.png"));
        assert_eq!(r, Path::new("../../src/tex.png"));
        assert_eq!(
            relative(Path::new("/a"), Path::new("/a/m.mtl")),
            Path::new("m.mtl")
        );
    }
}
