//! Autosave: while a session has unexported edits, its sculpt goes to a recovery file every
//! so many seconds, written on a thread of its own.
//!
//! [`Autosave::tick`] is called on the thread that owns the session (the UI's, every frame):
//! when a save is due it takes a [`Snapshot`] (one pass over the positions, a fraction of a
//! millisecond for 100k vertices) and hands the encoding and the atomic write to a worker, so
//! a stroke never waits for the disk. It never snapshots mid-stroke (the preview's positions
//! are not the stroke's exact result): the save waits for the release. No GUI here, so tests
//! and headless processes run the same code as the window.

use super::recovery::{self, Snapshot, SourceRef};
use super::session::Session;
use std::path::PathBuf;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime};

/// The environment variable that sets the interval in seconds (0 turns autosave off).
pub const ENV_INTERVAL: &str = "KELVIN_AUTOSAVE_S";
/// The interval without it.
pub const DEFAULT_INTERVAL: Duration = Duration::from_secs(60);

/// What autosave says while the mesh is subdivided.
pub const SUBDIVIDED: &str = "autosave is paused: a subdivided mesh cannot be stored as edits \
     of its file (export it to keep it; undoing the subdivision resumes autosave)";

/// Where and how often to autosave.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// The recovery folder; `None`: no autosave and nothing to recover.
    pub dir: Option<PathBuf>,
    /// Seconds between saves; `None`: off (recovery files already there are still offered).
    pub interval: Option<Duration>,
}

impl Config {
    /// No autosave, no recovery (tests of everything else).
    pub fn off() -> Self {
        Self {
            dir: None,
            interval: None,
        }
    }

    /// From the environment: [`recovery::default_dir`] and [`ENV_INTERVAL`]. The second value
    /// is a warning to show, for a value that could not be used.
    pub fn from_env() -> (Self, Option<String>) {
        let value = std::env::var(ENV_INTERVAL).ok();
        let (interval, mut warning) = parse_interval(value.as_deref());
        let dir = recovery::default_dir();
        if dir.is_none() && interval.is_some() {
            warning = Some("autosave is off: no data folder (HOME is not set)".into());
        }
        (Self { dir, interval }, warning)
    }
}

/// The interval a [`ENV_INTERVAL`] value gives, with a warning when it is not a number of
/// seconds (then the default holds).
pub fn parse_interval(value: Option<&str>) -> (Option<Duration>, Option<String>) {
    let Some(text) = value else {
        return (Some(DEFAULT_INTERVAL), None);
    };
    match text.trim().parse::<f64>() {
        Ok(0.0) => (None, None),
        Ok(s) if s.is_finite() && s > 0.0 && s < 1e9 => (Some(Duration::from_secs_f64(s)), None),
        _ => (
            Some(DEFAULT_INTERVAL),
            Some(format!(
                "{ENV_INTERVAL}={text:?} is not a number of seconds (0 turns autosave off); \
                 autosaving every {} s",
                DEFAULT_INTERVAL.as_secs()
            )),
        ),
    }
}

/// What a tick did, for the status bar.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A snapshot was taken and handed to the writer.
    Started,
    /// A recovery file was written.
    Written {
        /// The file.
        path: PathBuf,
        /// The snapshot on the session's thread.
        snapshot: Duration,
        /// Encoding and writing, on the worker.
        write: Duration,
    },
    /// A write failed (the previous recovery file, if any, is intact).
    Failed(String),
}

struct Job {
    state: u64,
    snapshot: Duration,
    thread: JoinHandle<Result<Duration, String>>,
}

/// The autosave of one window's (or process's) open session; see the module docs.
pub struct Autosave {
    config: Config,
    /// The recovery file of the watched document.
    target: Option<PathBuf>,
    /// The history state the recovery file holds (or the state as opened: nothing to save).
    saved_state: Option<u64>,
    /// Whether this process wrote the target (so it may remove it when the edits are undone).
    on_disk: bool,
    last: Instant,
    job: Option<Job>,
}

impl Autosave {
    /// Autosave with `config`, watching nothing yet.
    pub fn new(config: Config) -> Self {
        Self {
            config,
            target: None,
            saved_state: None,
            on_disk: false,
            last: Instant::now(),
            job: None,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Watches a newly opened `session` (its state as opened needs no save: it is its file's,
    /// or a recovered file's). The previous document's recovery file stays: the caller
    /// removes it with [`Self::discard`] when its edits were exported or given up.
    pub fn watch(&mut self, session: &Session) {
        self.wait();
        self.target = self
            .config
            .dir
            .as_ref()
            .map(|d| d.join(SourceRef::of(&session.document).file_name()));
        self.saved_state = Some(session.history.state_id());
        // a file already there is another's (a recovery not yet answered): never removed here
        self.on_disk = false;
        self.last = Instant::now();
    }

    /// The recovery file of the watched document, where there is one.
    pub fn target(&self) -> Option<&PathBuf> {
        self.target.as_ref()
    }

    /// Waits for a write in flight, if any.
    pub fn wait(&mut self) -> Option<Event> {
        let job = self.job.take()?;
        Some(self.finish(job))
    }

    fn finish(&mut self, job: Job) -> Event {
        let result = job
            .thread
            .join()
            .unwrap_or_else(|_| Err("the autosave writer failed (a bug)".into()));
        match result {
            Ok(write) => {
                self.on_disk = true;
                Event::Written {
                    path: self.target.clone().unwrap_or_default(),
                    snapshot: job.snapshot,
                    write,
                }
            }
            Err(e) => {
                // try again at the next tick: this state is not on disk
                if self.saved_state == Some(job.state) {
                    self.saved_state = None;
                }
                Event::Failed(e)
            }
        }
    }

    /// When the next save may be due, for a window that sleeps between events: `None` when
    /// nothing is waiting to be saved.
    pub fn next_due(&self, session: &Session, now: Instant) -> Option<Duration> {
        let interval = self.config.interval?;
        if self.job.is_some() {
            return Some(Duration::from_millis(50));
        }
        self.target.as_ref()?;
        let pending = session.is_modified() && self.saved_state != Some(session.history.state_id());
        pending.then(|| interval.saturating_sub(now.duration_since(self.last)))
    }

    /// Collects a finished write, and starts a save when one is due: the session has edits
    /// that the recovery file does not hold, no stroke is in progress, no write is in flight,
    /// and the interval has passed since the last save (or the open).
    pub fn tick(&mut self, session: &Session, now: Instant) -> Option<Event> {
        if self.job.as_ref().is_some_and(|j| j.thread.is_finished()) {
            return self.wait();
        }
        let interval = self.config.interval?;
        let target = self.target.clone()?;
        let state = session.history.state_id();
        if self.on_disk && self.job.is_none() && !session.is_modified() {
            // every edit undone: nothing is left to recover
            self.on_disk = false;
            self.saved_state = Some(state);
            return self.discard(session).map(Event::Failed);
        }
        let due = self.job.is_none()
            && session.is_modified()
            && !session.is_stroking()
            && self.saved_state != Some(state)
            && now.duration_since(self.last) >= interval;
        if !due {
            return None;
        }
        if session.is_subdivided() {
            // a recovery file stores edits of the source's vertices, and a subdivided mesh
            // has other vertices: nothing is written (the last recovery file, of the sculpt
            // before the subdivision, stays), and the user is told once per state
            self.last = now;
            self.saved_state = Some(state);
            return Some(Event::Failed(SUBDIVIDED.into()));
        }
        let started = Instant::now();
        let snapshot = Snapshot::of(&session.document, SystemTime::now());
        let snapshot_time = started.elapsed();
        self.last = now;
        self.saved_state = Some(state);
        let spawned = std::thread::Builder::new()
            .name("kelvin-autosave".into())
            .spawn(move || {
                let t = Instant::now();
                let bytes = snapshot.encode();
                recovery::write_atomic(&target, &bytes)
                    .map(|()| t.elapsed())
                    .map_err(|e| format!("autosave to {} failed: {e}", target.display()))
            });
        match spawned {
            Ok(thread) => {
                self.job = Some(Job {
                    state,
                    snapshot: snapshot_time,
                    thread,
                });
                Some(Event::Started)
            }
            Err(e) => {
                self.saved_state = None;
                Some(Event::Failed(format!(
                    "autosave could not start a thread: {e}"
                )))
            }
        }
    }

    /// The watched document's edits were exported or given up: its recovery file goes (after
    /// any write in flight lands, so that none comes back after it).
    pub fn discard(&mut self, session: &Session) -> Option<String> {
        self.wait();
        self.saved_state = Some(session.history.state_id());
        self.on_disk = false;
        let target = self.target.as_ref()?;
        match std::fs::remove_file(target) {
            Ok(()) => None,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => Some(format!(
                "could not remove the recovery file {}: {e}",
                target.display()
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::Document;
    use crate::document::recovery::tests::{grid_obj, temp_dir};
    use glam::Vec3;
    use kelvinlets::{BrushShape, Falloff, Material};

    fn grid_session(dir: &std::path::Path) -> Session {
        let path = dir.join("grid.obj");
        std::fs::write(&path, grid_obj("a grid")).expect("written");
        Session::new(Document::open(&path, &mut |_| {}).expect("opens"))
    }

    fn begin(s: &mut Session, dz: f32) {
        let pick = s
            .pick(Vec3::new(2.5, 2.4, 5.0), Vec3::NEG_Z)
            .expect("the ray hits the grid");
        let falloff = Falloff::Sharp {
            sharpness: 0.0,
            locality: 1.0,
        };
        let shape = BrushShape::new(1.0, Material::default(), falloff).expect("a brush");
        s.begin_stroke(pick, shape).expect("starts");
        s.drag(Vec3::new(0.0, 0.0, dz)).expect("drags");
    }

    fn stroke(s: &mut Session, dz: f32) {
        begin(s, dz);
        s.end_stroke();
    }

    fn bits(s: &Session) -> Vec<[u32; 3]> {
        s.document.geometry.sets[0]
            .positions
            .iter()
            .map(|p| p.to_array().map(f32::to_bits))
            .collect()
    }

    fn config(dir: &std::path::Path, seconds: u64) -> Config {
        Config {
            dir: Some(dir.join("recovery")),
            interval: Some(Duration::from_secs(seconds)),
        }
    }

    #[test]
    fn edits_are_saved_once_the_interval_passes_and_never_mid_stroke() {
        let dir = temp_dir("autosave");
        let mut s = grid_session(&dir);
        let mut a = Autosave::new(config(&dir, 10));
        a.watch(&s);
        let t0 = Instant::now();
        let target = a.target().cloned().expect("a recovery file name");
        assert_eq!(
            a.tick(&s, t0 + Duration::from_secs(30)),
            None,
            "nothing to save"
        );
        assert_eq!(a.next_due(&s, t0), None);
        stroke(&mut s, 0.3);
        assert_eq!(a.tick(&s, t0 + Duration::from_secs(1)), None, "not yet");
        let due = a
            .next_due(&s, t0 + Duration::from_secs(1))
            .expect("pending");
        assert!(due <= Duration::from_secs(9), "{due:?}");
        begin(&mut s, 0.5);
        assert_eq!(
            a.tick(&s, t0 + Duration::from_secs(20)),
            None,
            "a stroke in progress is not saved"
        );
        s.end_stroke();
        let at = t0 + Duration::from_secs(20);
        assert_eq!(a.tick(&s, at), Some(Event::Started));
        let Some(Event::Written { path, .. }) = a.wait() else {
            panic!("the write lands");
        };
        assert_eq!(path, target);
        let found = recovery::Found {
            path: path.clone(),
            snapshot: recovery::read(&path).expect("a valid file"),
        };
        let back = recovery::open(&found, &mut |_| {}).expect("recovers");
        assert_eq!(
            bits(&back),
            bits(&s),
            "the file holds the session to the bit"
        );
        assert_ne!(found.snapshot.num_edited(), 0);
        assert_eq!(
            a.tick(&s, at + Duration::from_secs(60)),
            None,
            "saved already"
        );
        stroke(&mut s, -0.2);
        assert_eq!(
            a.tick(&s, at + Duration::from_secs(5)),
            None,
            "interval since the last"
        );
        assert_eq!(
            a.tick(&s, at + Duration::from_secs(10)),
            Some(Event::Started)
        );
        assert_eq!(a.discard(&s), None);
        assert!(
            !target.exists(),
            "an export removes the file, after the write lands"
        );
    }

    #[test]
    fn undoing_every_edit_removes_the_file() {
        let dir = temp_dir("autosave-undo");
        let mut s = grid_session(&dir);
        let mut a = Autosave::new(config(&dir, 0));
        a.watch(&s);
        stroke(&mut s, 0.3);
        let now = Instant::now();
        assert_eq!(a.tick(&s, now), Some(Event::Started));
        assert!(matches!(a.wait(), Some(Event::Written { .. })));
        let target = a.target().cloned().expect("named");
        assert!(target.exists());
        assert!(s.undo());
        assert_eq!(a.tick(&s, now), None);
        assert!(!target.exists(), "nothing left to recover");
    }

    /// A recovery file holds edits of the source's vertices, which a subdivided mesh no
    /// longer has: autosave writes nothing then (the file of the sculpt before the
    /// subdivision stays as it was), says why once, and resumes when the subdivision is undone.
    #[test]
    fn a_subdivided_mesh_is_not_autosaved_and_the_last_recovery_stays() {
        let dir = temp_dir("autosave-subdivided");
        let mut s = grid_session(&dir);
        let mut a = Autosave::new(config(&dir, 0));
        a.watch(&s);
        stroke(&mut s, 0.3);
        let now = Instant::now();
        assert_eq!(a.tick(&s, now), Some(Event::Started));
        assert!(matches!(a.wait(), Some(Event::Written { .. })));
        let target = a.target().cloned().expect("named");
        let before = std::fs::read(&target).expect("written");
        s.subdivide(1).expect("a grid subdivides");
        assert_eq!(a.tick(&s, now), Some(Event::Failed(SUBDIVIDED.into())));
        assert_eq!(a.tick(&s, now), None, "said once");
        stroke(&mut s, 0.1);
        assert_eq!(
            a.tick(&s, now),
            Some(Event::Failed(SUBDIVIDED.into())),
            "a new state is still not written"
        );
        assert_eq!(std::fs::read(&target).expect("kept"), before, "untouched");
        assert!(s.undo() && s.undo(), "the stroke, then the subdivision");
        assert!(!s.is_subdivided());
        assert_eq!(a.tick(&s, now), Some(Event::Started), "resumed");
        assert!(matches!(a.wait(), Some(Event::Written { .. })));
    }

    #[test]
    fn a_file_already_there_is_not_removed_by_a_fresh_open() {
        // a recovery not yet answered, for the document that opens meanwhile
        let dir = temp_dir("autosave-other");
        let s = grid_session(&dir);
        let mut a = Autosave::new(config(&dir, 0));
        a.watch(&s);
        let target = a.target().cloned().expect("named");
        std::fs::create_dir_all(target.parent().expect("a folder")).expect("made");
        std::fs::write(&target, b"another's").expect("written");
        assert_eq!(a.tick(&s, Instant::now()), None);
        assert_eq!(std::fs::read(&target).expect("kept"), b"another's");
    }

    #[test]
    fn a_failed_write_is_reported_and_tried_again() {
        let dir = temp_dir("autosave-fail");
        let mut s = grid_session(&dir);
        // the recovery "folder" is a file: nothing can be written into it
        std::fs::write(dir.join("recovery"), b"in the way").expect("written");
        let mut a = Autosave::new(config(&dir, 0));
        a.watch(&s);
        stroke(&mut s, 0.3);
        assert_eq!(a.tick(&s, Instant::now()), Some(Event::Started));
        let Some(Event::Failed(e)) = a.wait() else {
            panic!("the write fails");
        };
        assert!(e.starts_with("autosave to ") && e.contains("grid-"), "{e}");
        std::fs::remove_file(dir.join("recovery")).expect("cleared");
        assert_eq!(a.tick(&s, Instant::now()), Some(Event::Started), "again");
        assert!(matches!(a.wait(), Some(Event::Written { .. })));
    }

    #[test]
    fn the_interval_comes_from_the_environment_value() {
        assert_eq!(parse_interval(None), (Some(DEFAULT_INTERVAL), None));
        assert_eq!(parse_interval(Some("0")), (None, None));
        assert_eq!(
            parse_interval(Some(" 1.5 ")),
            (Some(Duration::from_millis(1500)), None)
        );
        for bad in ["", "soon", "-3", "inf", "NaN"] {
            let (interval, warning) = parse_interval(Some(bad));
            assert_eq!(interval, Some(DEFAULT_INTERVAL), "{bad:?}");
            let warning = warning.expect("a warning");
            assert!(
                warning.contains(ENV_INTERVAL) && warning.contains("0 turns"),
                "{warning}"
            );
        }
    }
}
