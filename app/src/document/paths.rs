//! The names files use for each other (glTF buffer and image URIs, OBJ `mtllib` and `.mtl`
//! map names), read as paths inside an export's folder: which are absolute, where a relative
//! one lands, and the relative name from one place in the folder to another. All of it is
//! lexical, so it works for folders that do not exist yet.

use std::path::{Component, Path, PathBuf};

/// Whether a reference names a file by an absolute path or a URI with a scheme (`file:`,
/// `http:`, …) rather than relative to the file that holds it. Drive letters (`C:\…`, `C:/…`)
/// and UNC paths count as absolute on every platform: they are absolute where they were
/// written.
pub fn is_absolute_reference(name: &str) -> bool {
    let bytes = name.as_bytes();
    let drive = bytes.len() >= 3
        && bytes[0].is_ascii_alphabetic()
        && bytes[1] == b':'
        && matches!(bytes[2], b'/' | b'\\');
    // RFC 3986: ALPHA *( ALPHA / DIGIT / "+" / "-" / "." ) ":", at least two characters so
    // that a drive letter is not a scheme
    let scheme = name.split_once(':').is_some_and(|(s, _)| {
        s.len() >= 2
            && s.as_bytes()[0].is_ascii_alphabetic()
            && s.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"+-.".contains(&b))
    });
    name.starts_with('/')
        || name.starts_with('\\')
        || drive
        || scheme
        || Path::new(name).is_absolute()
}

/// Where `name`, written in a file in the folder `folder` (relative to an export's folder),
/// lands: `folder/name` with `.` and `..` resolved, or `None` when it climbs out of the
/// export's folder or is absolute.
pub fn inside(folder: &Path, name: &str) -> Option<PathBuf> {
    if is_absolute_reference(name) {
        return None;
    }
    let mut parts: Vec<&std::ffi::OsStr> = Vec::new();
    for c in folder.components().chain(Path::new(name).components()) {
        match c {
            Component::Normal(s) => parts.push(s),
            Component::CurDir => {}
            Component::ParentDir => {
                parts.pop()?;
            }
            Component::RootDir | Component::Prefix(_) => return None,
        }
    }
    (!parts.is_empty()).then(|| parts.iter().collect())
}

/// The relative name of `to` seen from the folder `from` (both relative to the same export
/// folder and free of `..`), with `/` separators as glTF and OBJ write them.
pub fn relative_name(from: &Path, to: &Path) -> String {
    let fc: Vec<Component> = from.components().collect();
    let tc: Vec<Component> = to.components().collect();
    let common = fc.iter().zip(&tc).take_while(|(a, b)| a == b).count();
    let ups = std::iter::repeat_n("..".to_owned(), fc.len() - common);
    let downs = tc[common..]
        .iter()
        .map(|c| c.as_os_str().to_string_lossy().into_owned());
    ups.chain(downs).collect::<Vec<_>>().join("/")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absolute_references_are_told_apart_from_relative_ones() {
        for abs in [
            "/srv/tex.png",
            "\\\\server\\share\\t.png",
            "C:\\models\\t.png",
            "c:/models/t.png",
            "file:///srv/t.png",
            "https://example.com/t.png",
            "data:image/png;base64,AAAA",
        ] {
            assert!(is_absolute_reference(abs), "{abs}");
        }
        for rel in [
            "t.png",
            "sub/t.png",
            "../t.png",
            "./t.png",
            "a:b.png",
            "weird name.png",
        ] {
            assert!(!is_absolute_reference(rel), "{rel}");
        }
    }

    #[test]
    fn inside_resolves_dots_and_refuses_to_climb_out() {
        let root = Path::new("");
        assert_eq!(inside(root, "t.png"), Some(PathBuf::from("t.png")));
        assert_eq!(
            inside(root, "./a/../b/t.png"),
            Some(PathBuf::from("b/t.png"))
        );
        assert_eq!(inside(root, "../t.png"), None);
        assert_eq!(inside(root, "a/../../t.png"), None);
        assert_eq!(inside(root, "/t.png"), None);
        assert_eq!(inside(root, "."), None, "names no file");
        // from a library in a subfolder, one step up is still inside
        assert_eq!(
            inside(Path::new("mat"), "../tex/t.png"),
            Some(PathBuf::from("tex/t.png"))
        );
        assert_eq!(inside(Path::new("mat"), "../../t.png"), None);
    }

    #[test]
    fn relative_names_climb_and_descend() {
        assert_eq!(relative_name(Path::new(""), Path::new("t.png")), "t.png");
        assert_eq!(
            relative_name(Path::new("mat"), Path::new("tex/t.png")),
            "../tex/t.png"
        );
        assert_eq!(
            relative_name(Path::new("a/b"), Path::new("a/c/t.png")),
            "../c/t.png"
        );
    }
}
