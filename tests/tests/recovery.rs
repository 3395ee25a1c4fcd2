//! Crash recovery end to end: a process sculpts with the real autosave worker and is killed
//! with SIGKILL; a second process recovers the sculpt, which must be the killed one's to the
//! bit. The sculpting process is `autosave-probe` (src/bin), the library's session and
//! autosave without a window, so this runs where there is no display; the window's question
//! is covered by the kittest tests (app/tests/it/recovery.rs). The `--recover` flag of the
//! real binary is checked here where it needs no window.

use kelvin_e2e::{run, scratch, stderr};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const PROBE: &str = env!("CARGO_BIN_EXE_autosave-probe");

fn wait_for(what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Runs `autosave-probe sculpt` on `mesh` (the built-in Spot without one) with a 1 s autosave
/// in `data`, waits past the interval until `recovery_file` lands, and kills it with SIGKILL.
/// Returns the positions it had sculpted.
fn sculpt_and_kill(dir: &Path, mesh: Option<&Path>, recovery_file: &Path) -> Vec<u8> {
    let before = dir.join("before.bin");
    let mut probe = Command::new(PROBE);
    probe
        .arg("sculpt")
        .arg(&before)
        .env("XDG_DATA_HOME", dir.join("data"))
        .env("KELVIN_AUTOSAVE_S", "1")
        .stderr(Stdio::piped());
    if let Some(mesh) = mesh {
        probe.arg(mesh);
    }
    let mut child = probe.spawn().expect("the probe starts");
    wait_for("the sculpt", Duration::from_secs(120), || {
        before.exists() || child.try_wait().ok().flatten().is_some()
    });
    let sculpted = Instant::now();
    // past the interval, and until the autosave has landed
    wait_for("the autosave", Duration::from_secs(30), || {
        (sculpted.elapsed() > Duration::from_millis(1500) && recovery_file.exists())
            || child.try_wait().ok().flatten().is_some()
    });
    let _ = child.kill();
    let status = child.wait().expect("reaped");
    let mut log = String::new();
    if let Some(mut err) = child.stderr.take() {
        use std::io::Read;
        let _ = err.read_to_string(&mut log);
    }
    println!("{log}");
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(
            status.signal(),
            Some(9),
            "killed, not exited: {status:?} {log}"
        );
    }
    assert!(
        log.contains("autosaved "),
        "the probe says it autosaved: {log}"
    );
    read(&before)
}

/// `autosave-probe recover` with the recovery folder in `dir`: its positions, or its stderr.
fn recover(dir: &Path) -> Result<Vec<u8>, String> {
    let after = dir.join("after.bin");
    let out = Command::new(PROBE)
        .arg("recover")
        .arg(&after)
        .env("XDG_DATA_HOME", dir.join("data"))
        .output()
        .expect("the probe starts again");
    if out.status.success() {
        Ok(read(&after))
    } else {
        Err(stderr(&out))
    }
}

fn bits_of(positions: &[glam::Vec3]) -> Vec<u8> {
    positions
        .iter()
        .flat_map(|p| p.to_array())
        .flat_map(|c| c.to_bits().to_le_bytes())
        .collect()
}

fn assert_same_and_sculpted(was: &[u8], is: &[u8], fresh: &[u8]) {
    assert_eq!(was.len(), is.len());
    let differing = was
        .chunks(4)
        .zip(is.chunks(4))
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(
        differing, 0,
        "the recovered mesh is the killed one's, to the bit"
    );
    // and the sculpt is really in it: the mesh as loaded differs
    assert_eq!(fresh.len(), was.len());
    let moved = fresh
        .chunks(12)
        .zip(was.chunks(12))
        .filter(|(a, b)| a != b)
        .count();
    assert!(moved > 100, "the strokes moved {moved} vertices");
}

#[test]
fn a_sculpt_of_the_builtin_mesh_killed_after_an_autosave_is_recovered_to_the_bit() {
    let dir = scratch("recovery-kill");
    let file = dir.join("data/kelvin-sculpt/recovery/builtin-spot.ksrecovery");
    let was = sculpt_and_kill(&dir, None, &file);
    let is = recover(&dir).unwrap_or_else(|e| panic!("recovery: {e}"));
    let fresh = kelvin_sculpt::document::builtin::spot().expect("the built-in mesh");
    assert_same_and_sculpted(&was, &is, &bits_of(&fresh.geometry.sets[0].positions));
}

#[test]
fn a_sculpt_of_a_file_is_recovered_and_refused_once_the_file_changes() {
    let dir = scratch("recovery-file");
    let mesh = dir.join("cow.obj");
    std::fs::copy(kelvin_e2e::fixture("spot/spot_quadrangulated.obj"), &mesh).expect("copied");
    let recovery_dir = dir.join("data/kelvin-sculpt/recovery");
    let name = kelvin_sculpt::document::recovery::SourceRef::File(mesh.clone()).file_name();
    let file = recovery_dir.join(&name);
    let was = sculpt_and_kill(&dir, Some(&mesh), &file);
    let is = recover(&dir).unwrap_or_else(|e| panic!("recovery: {e}"));
    let fresh = kelvin_sculpt::document::Document::open(&mesh, &mut |_| {}).expect("opens");
    assert_same_and_sculpted(&was, &is, &bits_of(&fresh.geometry.sets[0].positions));

    // the source changes (one more comment line, the same vertices): the sculpt is refused
    let bytes = std::fs::read(&file).expect("the recovery file is still there");
    let mut text = std::fs::read(&mesh).expect("read");
    text.extend_from_slice(b"# edited elsewhere\n");
    std::fs::write(&mesh, text).expect("changed");
    let err = recover(&dir).expect_err("a changed source is refused");
    assert!(
        err.contains(&format!("recovery file {}", file.display()))
            && err.contains("cow.obj has changed since the autosave")
            && err.contains(".rejected"),
        "{err}"
    );
    assert!(!file.exists(), "not offered again");
    let aside = recovery_dir.join(format!("{name}.rejected"));
    assert_eq!(
        std::fs::read(aside).expect("kept aside"),
        bytes,
        "kept whole"
    );
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn recover_with_nothing_to_recover_says_where_it_looked() {
    let dir = scratch("recovery-none");
    let out = Command::new(kelvin_e2e::binary())
        .arg("--recover")
        .env("XDG_DATA_HOME", &dir)
        .output()
        .expect("kelvin-sculpt starts");
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert_eq!(
        stderr(&out).trim(),
        format!(
            "error: nothing to recover: no recovery file in {}",
            dir.join("kelvin-sculpt/recovery").display()
        )
    );
}

#[test]
fn recover_with_a_file_or_a_command_is_refused() {
    let with_file = run(&["--recover", "model.obj"]);
    assert_eq!(with_file.status.code(), Some(2), "{}", stderr(&with_file));
    assert!(
        stderr(&with_file).contains("cannot be used with"),
        "{}",
        stderr(&with_file)
    );
    let with_command = run(&["--recover", "info", "model.obj"]);
    assert_eq!(with_command.status.code(), Some(2));
    assert!(
        stderr(&with_command).contains("--recover opens the window"),
        "{}",
        stderr(&with_command)
    );
}
