//! Reading the files a document is made of, refusing anything but plain files.
//!
//! A path can name a named pipe or a device (`/dev/zero`, or a glTF buffer URI that points
//! there): reading one blocks forever or never ends. The loader runs off the UI thread, so the
//! window would not freeze, but the load would never finish or would fill the memory. Such
//! paths get an error instead.

use std::io;
use std::path::Path;

/// The bytes of the plain file at `path` (symbolic links followed).
pub fn read_file(path: &Path) -> io::Result<Vec<u8>> {
    check_plain_file(path)?;
    std::fs::read(path)
}

/// The text of the plain file at `path`.
pub fn read_text(path: &Path) -> io::Result<String> {
    check_plain_file(path)?;
    std::fs::read_to_string(path)
}

/// Whether `path` names a plain file (symbolic links followed); the error says what it is
/// instead.
pub fn check_plain_file(path: &Path) -> io::Result<()> {
    let file_type = std::fs::metadata(path)?.file_type();
    if file_type.is_file() {
        return Ok(());
    }
    Err(io::Error::new(
        io::ErrorKind::InvalidInput,
        format!("it is {}, not a file", describe(file_type)),
    ))
}

#[cfg(unix)]
fn describe(file_type: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if file_type.is_dir() {
        "a folder"
    } else if file_type.is_fifo() {
        "a named pipe"
    } else if file_type.is_socket() {
        "a socket"
    } else {
        "a device"
    }
}

#[cfg(not(unix))]
fn describe(file_type: std::fs::FileType) -> &'static str {
    if file_type.is_dir() {
        "a folder"
    } else {
        "something other than a plain file"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// A fresh folder under the system's temporary one, for one test, removed with what is
    /// in it when the test ends.
    struct Scratch(PathBuf);

    impl std::ops::Deref for Scratch {
        type Target = Path;
        fn deref(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn scratch(name: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("ks-read-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }

    #[test]
    fn reads_a_plain_file() {
        let dir = scratch("plain");
        let path = dir.join("a.obj");
        std::fs::write(&path, "v 0 0 0\n").unwrap();
        assert_eq!(read_file(&path).unwrap(), b"v 0 0 0\n");
        assert_eq!(read_text(&path).unwrap(), "v 0 0 0\n");
    }

    #[test]
    fn refuses_a_folder() {
        let dir = scratch("folder");
        let err = read_file(&dir).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
        assert!(err.to_string().contains("a folder"), "{err}");
    }

    /// A read of a device never ends (`/dev/zero`) or blocks (a pipe with no writer).
    #[cfg(unix)]
    #[test]
    fn refuses_a_device_without_reading_it() {
        let err = read_file(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
        assert!(err.to_string().contains("a device"), "{err}");
    }

    #[test]
    fn a_missing_file_is_not_found() {
        let dir = scratch("missing");
        let err = read_file(&dir.join("missing.glb")).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::NotFound);
    }
}
