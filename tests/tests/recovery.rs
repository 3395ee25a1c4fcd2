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

#[test]
fn a_sculpt_killed_after_an_autosave_is_recovered_to_the_bit() {
    let dir = scratch("recovery-kill");
    let data = dir.join("data");
    let before = dir.join("before.bin");
    let after = dir.join("after.bin");
    let recovery_file = data.join("kelvin-sculpt/recovery/builtin-spot.ksrecovery");
    let mut child = Command::new(PROBE)
        .arg("sculpt")
        .arg(&before)
        .env("XDG_DATA_HOME", &data)
        .env("KELVIN_AUTOSAVE_S", "1")
        .stderr(Stdio::piped())
        .spawn()
        .expect("the probe starts");
    wait_for("the sculpt", Duration::from_secs(120), || before.exists());
    let sculpted = Instant::now();
    // past the interval, and until the autosave has landed
    wait_for("the autosave", Duration::from_secs(30), || {
        sculpted.elapsed() > Duration::from_millis(1500) && recovery_file.exists()
    });
    child.kill().expect("SIGKILL");
    let status = child.wait().expect("reaped");
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(status.signal(), Some(9), "killed, not exited: {status:?}");
    }
    let mut log = String::new();
    if let Some(mut err) = child.stderr.take() {
        use std::io::Read;
        let _ = err.read_to_string(&mut log);
    }
    println!("{log}");
    assert!(
        log.contains("autosaved "),
        "the probe says it autosaved: {log}"
    );

    let out = Command::new(PROBE)
        .arg("recover")
        .arg(&after)
        .env("XDG_DATA_HOME", &data)
        .output()
        .expect("the probe starts again");
    assert!(out.status.success(), "recovery: {}", stderr(&out));
    let (was, is) = (read(&before), read(&after));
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

    // and the sculpt is really in it: the built-in Spot as generated differs
    let fresh = kelvin_sculpt::document::builtin::spot().expect("the built-in mesh");
    let fresh: Vec<u8> = fresh.geometry.sets[0]
        .positions
        .iter()
        .flat_map(|p| p.to_array())
        .flat_map(|c| c.to_bits().to_le_bytes())
        .collect();
    assert_eq!(fresh.len(), was.len());
    let moved = fresh
        .chunks(12)
        .zip(was.chunks(12))
        .filter(|(a, b)| a != b)
        .count();
    assert!(moved > 100, "the strokes moved {moved} vertices");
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
