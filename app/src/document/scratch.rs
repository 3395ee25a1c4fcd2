//! A private scratch file for what need not stay in memory (the undo history's older steps):
//! records are written once, read back whole, and their space is reused once the last holder
//! drops them.
//!
//! The file is made in a given folder (the OS temp dir by default) under a unique name that
//! says whose it is (`kelvin-sculpt-undo-PID-N.tmp`), readable and writable by the user only.
//! On Unix the name is removed as soon as the file is open: the disk space is the open
//! file's, so it goes back when the last handle closes, even if the process is killed.
//! Elsewhere the name is removed when the file is dropped (on panic unwinding too), so a crash
//! leaves that one file. One file is shared by everything that spills into the same folder.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError, Weak};

/// The open file and which of its bytes are free.
#[derive(Debug)]
struct Space {
    /// `None` only while it is being dropped.
    file: Option<File>,
    /// Where the file's last used byte ends.
    end: u64,
    /// Free extents below `end`: offset → length, none adjacent to another.
    free: BTreeMap<u64, u64>,
}

/// The scratch file (see the module docs).
#[derive(Debug)]
pub struct Scratch {
    path: PathBuf,
    space: Mutex<Space>,
    /// Makes every later write fail, as a full disk would (tests).
    #[cfg(test)]
    pub fail_writes: std::sync::atomic::AtomicBool,
}

/// Bytes written to a [`Scratch`] as consecutive parts, freed when dropped.
#[derive(Debug)]
pub struct Record {
    scratch: Arc<Scratch>,
    offset: u64,
    lens: Vec<usize>,
    checksum: u64,
}

/// The live scratch file of each folder, so that all the histories of a process (compare
/// mode's panes) share one.
static OPEN: Mutex<Vec<(PathBuf, Weak<Scratch>)>> = Mutex::new(Vec::new());

impl Scratch {
    /// The scratch file in `dir`, made if there is none open there.
    pub fn shared(dir: &Path) -> std::io::Result<Arc<Scratch>> {
        let mut open = OPEN.lock().unwrap_or_else(PoisonError::into_inner);
        open.retain(|(_, w)| w.strong_count() > 0);
        if let Some(s) = open
            .iter()
            .find(|(d, _)| d == dir)
            .and_then(|(_, w)| w.upgrade())
        {
            return Ok(s);
        }
        let s = Arc::new(Self::create(dir)?);
        open.push((dir.to_path_buf(), Arc::downgrade(&s)));
        Ok(s)
    }

    /// A new scratch file in `dir`.
    fn create(dir: &Path) -> std::io::Result<Scratch> {
        static COUNT: AtomicU64 = AtomicU64::new(0);
        let n = COUNT.fetch_add(1, Ordering::Relaxed);
        let path = dir.join(format!("kelvin-sculpt-undo-{}-{n}.tmp", std::process::id()));
        let mut options = std::fs::OpenOptions::new();
        // create_new: never an existing file, nor through a link planted at the name
        options.read(true).write(true).create_new(true);
        #[cfg(unix)]
        std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
        let file = options.open(&path)?;
        #[cfg(unix)]
        let _ = std::fs::remove_file(&path);
        Ok(Scratch {
            path,
            space: Mutex::new(Space {
                file: Some(file),
                end: 0,
                free: BTreeMap::new(),
            }),
            #[cfg(test)]
            fail_writes: false.into(),
        })
    }

    /// The file's name (on Unix already removed from its folder).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes `parts` one after the other into free space; the record reads them back.
    pub fn write(self: &Arc<Self>, parts: &[&[u8]]) -> std::io::Result<Record> {
        let len: usize = parts.iter().map(|p| p.len()).sum();
        let mut space = self.space.lock().unwrap_or_else(PoisonError::into_inner);
        let offset = space.allocate(len as u64);
        let written = (|| {
            #[cfg(test)]
            if self.fail_writes.load(Ordering::Relaxed) {
                return Err(std::io::Error::other("no space left on device (injected)"));
            }
            let file = space.file.as_mut().ok_or_else(closed)?;
            file.seek(SeekFrom::Start(offset))?;
            for p in parts {
                file.write_all(p)?;
            }
            Ok(())
        })();
        if let Err(e) = written {
            space.release(offset, len as u64);
            return Err(e);
        }
        Ok(Record {
            scratch: Arc::clone(self),
            offset,
            lens: parts.iter().map(|p| p.len()).collect(),
            checksum: parts.iter().fold(SEED, |h, p| checksum(h, p)),
        })
    }

    /// Bytes of the file in use or held free inside it.
    #[cfg(test)]
    pub fn file_len(&self) -> u64 {
        self.space
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .end
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let space = self.space.get_mut().unwrap_or_else(PoisonError::into_inner);
        drop(space.file.take());
        // (on Unix the name went when the file was made)
        #[cfg(not(unix))]
        let _ = std::fs::remove_file(&self.path);
    }
}

fn closed() -> std::io::Error {
    std::io::Error::other("the scratch file is closed")
}

impl Space {
    /// The first free extent of `len` bytes, or the end of the file.
    fn allocate(&mut self, len: u64) -> u64 {
        let fit = self.free.iter().find(|(_, l)| **l >= len);
        if let Some((&at, &l)) = fit {
            self.free.remove(&at);
            if l > len {
                self.free.insert(at + len, l - len);
            }
            return at;
        }
        let at = self.end;
        self.end += len;
        at
    }

    /// Frees an extent, joining it to its free neighbours; free space at the end of the file
    /// is cut off (the disk gets it back).
    fn release(&mut self, mut at: u64, mut len: u64) {
        if len == 0 {
            return;
        }
        if let Some((&before, &l)) = self.free.range(..at).next_back()
            && before + l == at
        {
            self.free.remove(&before);
            at = before;
            len += l;
        }
        if let Some(l) = self.free.remove(&(at + len)) {
            len += l;
        }
        if at + len == self.end {
            self.end = at;
            if let Some(f) = &self.file {
                let _ = f.set_len(at);
            }
        } else {
            self.free.insert(at, len);
        }
    }
}

impl Record {
    /// The lengths of its parts, in order.
    pub fn lens(&self) -> &[usize] {
        &self.lens
    }

    /// Its bytes on disk.
    pub fn len(&self) -> usize {
        self.lens.iter().sum()
    }

    /// Whether it holds no bytes.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Reads the parts back into `parts` (of the lengths [`Self::lens`] gives); an error if
    /// they are not the bytes written, as a checksum tells.
    pub fn read(&self, parts: &mut [&mut [u8]]) -> std::io::Result<()> {
        if parts.len() != self.lens.len()
            || parts.iter().zip(&self.lens).any(|(p, &l)| p.len() != l)
        {
            return Err(std::io::Error::other("the record has other parts"));
        }
        {
            let mut space = self
                .scratch
                .space
                .lock()
                .unwrap_or_else(PoisonError::into_inner);
            let file = space.file.as_mut().ok_or_else(closed)?;
            file.seek(SeekFrom::Start(self.offset))?;
            for p in parts.iter_mut() {
                file.read_exact(p)?;
            }
        }
        let sum = parts.iter().fold(SEED, |h, p| checksum(h, p));
        if sum != self.checksum {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "a record in {} came back changed",
                    self.scratch.path.display()
                ),
            ));
        }
        Ok(())
    }
}

impl Drop for Record {
    fn drop(&mut self) {
        let mut space = self
            .scratch
            .space
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        space.release(self.offset, self.len() as u64);
    }
}

const SEED: u64 = 0x243f_6a88_85a3_08d3;

/// A fast 64-bit checksum (multiply–rotate over 8-byte words): it guards against reading back
/// the wrong bytes, not against an adversary.
fn checksum(mut h: u64, bytes: &[u8]) -> u64 {
    const K: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut words = bytes.chunks_exact(8);
    for w in &mut words {
        let word = u64::from_le_bytes(w.try_into().unwrap_or_default());
        h = (h ^ word).wrapping_mul(K).rotate_left(29);
    }
    for &b in words.remainder() {
        h = (h ^ u64::from(b)).wrapping_mul(K).rotate_left(29);
    }
    (h ^ bytes.len() as u64).wrapping_mul(K)
}

#[cfg(test)]
pub mod test_dir {
    //! Folders of their own for scratch-file tests, so that the shared file of one test is not
    //! another's.

    use std::path::PathBuf;

    /// A fresh empty folder under the temp dir, removed when dropped.
    pub struct TestDir(pub PathBuf);

    impl TestDir {
        /// Makes it.
        pub fn new(name: &str) -> Self {
            let dir =
                std::env::temp_dir().join(format!("ks-scratch-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            Self(dir)
        }
    }

    impl Drop for TestDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::test_dir::TestDir;
    use super::*;

    #[test]
    fn records_read_back_and_their_space_is_reused() {
        let dir = TestDir::new("reuse");
        let s = Scratch::shared(&dir.0).unwrap();
        assert!(Arc::ptr_eq(&s, &Scratch::shared(&dir.0).unwrap()));
        let a = s.write(&[b"hello", b" world"]).unwrap();
        let b = s.write(&[&[7u8; 100]]).unwrap();
        let mut x = vec![0u8; 5];
        let mut y = vec![0u8; 6];
        a.read(&mut [&mut x, &mut y]).unwrap();
        assert_eq!((&x[..], &y[..]), (&b"hello"[..], &b" world"[..]));
        assert!(a.read(&mut [&mut x]).is_err(), "other parts");
        assert_eq!(s.file_len(), 111);
        drop(a);
        // the freed 11 bytes hold a record of 10, and the end of the file is cut off
        let c = s.write(&[&[1u8; 10]]).unwrap();
        assert_eq!((c.offset, s.file_len()), (0, 111));
        drop(b);
        assert_eq!(s.file_len(), 10);
        drop(c);
        assert_eq!(s.file_len(), 0);
    }

    #[test]
    fn a_changed_byte_is_caught() {
        let dir = TestDir::new("changed");
        let s = Scratch::shared(&dir.0).unwrap();
        let r = s.write(&[&[3u8; 64]]).unwrap();
        {
            let mut space = s.space.lock().unwrap();
            let f = space.file.as_mut().unwrap();
            f.seek(SeekFrom::Start(17)).unwrap();
            f.write_all(&[4]).unwrap();
        }
        let mut back = vec![0u8; 64];
        let err = r.read(&mut [&mut back]).unwrap_err();
        assert_eq!(err.kind(), std::io::ErrorKind::InvalidData);
    }

    #[test]
    fn a_folder_that_does_not_exist_is_an_error_not_a_panic() {
        let dir = TestDir::new("missing");
        assert!(Scratch::shared(&dir.0.join("no/such/folder")).is_err());
    }
}
