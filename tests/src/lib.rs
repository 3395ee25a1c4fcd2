//! Helpers for the end-to-end tests: run the real `kelvin-sculpt` binary.
//!
//! The binary belongs to another workspace member, so Cargo does not build it for this crate's
//! tests; [`binary`] builds it once (a no-op when it is up to date) in the same target
//! directory, profile and feature set as the running test.

use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::OnceLock;

/// Path of the `kelvin-sculpt` executable, built on first use.
pub fn binary() -> &'static PathBuf {
    static BINARY: OnceLock<PathBuf> = OnceLock::new();
    BINARY.get_or_init(|| {
        let exe = std::env::current_exe().expect("the test knows its own path");
        // target/<profile>/deps/<test> → target/<profile>
        let profile_dir = exe
            .parent()
            .and_then(|deps| deps.parent())
            .expect("tests run from target/<profile>/deps")
            .to_path_buf();
        let release = profile_dir.file_name().is_some_and(|n| n == "release");
        let target_dir = profile_dir
            .parent()
            .expect("target dir above the profile dir");
        let cargo = option_env!("CARGO").unwrap_or("cargo");
        // The same build `cargo test --workspace` makes, so under it this is a no-op. A plain
        // `cargo build -p kelvin-sculpt` would resolve features without the dev-dependencies
        // and in the dev profile, rebuilding the egui stack and overwriting the test build's
        // binary at the same path.
        let mut build = Command::new(cargo);
        build
            .args(["test", "--workspace", "--no-run", "--quiet"])
            .arg("--target-dir")
            .arg(target_dir)
            .current_dir(env!("CARGO_MANIFEST_DIR"));
        if release {
            build.arg("--release");
        }
        let status = build.status().expect("cargo runs");
        assert!(status.success(), "building kelvin-sculpt failed");
        profile_dir.join(format!("kelvin-sculpt{}", std::env::consts::EXE_SUFFIX))
    })
}

/// Runs the binary with `args` and collects its output.
pub fn run(args: &[&str]) -> Output {
    Command::new(binary())
        .args(args)
        .output()
        .expect("kelvin-sculpt starts")
}

/// stdout as text.
pub fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// stderr as text.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Whether an outside tool the test needs is present. When it is missing the test should
/// return early after this prints why — unless `KELVIN_REQUIRE_TOOLS=1` (as in CI), where a
/// missing tool is a failure.
pub fn tool_available(tool: &str, probe: &[&str]) -> bool {
    let found = Command::new(tool)
        .args(probe)
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        assert!(
            std::env::var("KELVIN_REQUIRE_TOOLS").as_deref() != Ok("1"),
            "{tool} is required (KELVIN_REQUIRE_TOOLS=1) but was not found"
        );
        say_uncaptured(&format!(
            "skipped: {tool} not found (install it, or set KELVIN_REQUIRE_TOOLS=1 to fail)"
        ));
    }
    found
}

/// `assets/fixtures/<rel>`.
pub fn fixture(rel: &str) -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../assets/fixtures")
        .join(rel)
}

/// A fresh, empty folder for one test's outputs.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("kelvin-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir is writable");
    dir
}

/// The glTF-Validator's report (`issues` object) for `file`, or `None` when it cannot be had
/// here (no Node.js, or no npm to install it with), which is said on the test output.
pub fn validate(file: &std::path::Path) -> Option<serde_json::Value> {
    if !validator_ready() {
        assert!(
            std::env::var("KELVIN_REQUIRE_TOOLS").as_deref() != Ok("1"),
            "gltf-validator is required (KELVIN_REQUIRE_TOOLS=1): install Node.js and npm, then \
             npm ci --prefix tests/validator"
        );
        say_uncaptured(&format!(
            "skipped the glTF-Validator check of {}: {VALIDATOR_MISSING}",
            file.display()
        ));
        return None;
    }
    let out = Command::new("node")
        .arg(validator_dir().join("validate.mjs"))
        .arg(file)
        .output()
        .expect("node runs");
    assert!(
        out.status.success(),
        "validator failed on {}: {}",
        file.display(),
        stderr(&out)
    );
    Some(serde_json::from_slice(&out.stdout).expect("the validator prints JSON"))
}

/// What a skipped validator check tells the person running the tests.
pub const VALIDATOR_MISSING: &str = "the Khronos glTF-Validator needs Node.js and npm \
    (e.g. apt-get install nodejs npm); the tests install it from tests/validator's lock file";

fn validator_dir() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("validator")
}

/// Whether the validator can run: installed, or installed now from the lock file
/// (`npm ci --prefix tests/validator`) where npm is present. One install per machine at a
/// time: test processes running side by side wait on a lock file.
pub fn validator_ready() -> bool {
    static READY: OnceLock<bool> = OnceLock::new();
    *READY.get_or_init(|| {
        let dir = validator_dir();
        let installed = || {
            dir.join("node_modules/gltf-validator/package.json")
                .exists()
        };
        let node = Command::new("node")
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success());
        if !node {
            return false;
        }
        if installed() {
            return true;
        }
        let npm = Command::new("npm")
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success());
        if !npm {
            return false;
        }
        let Ok(lock) = std::fs::File::create(dir.join(".install.lock")) else {
            return false;
        };
        if lock.lock().is_err() {
            return false;
        }
        if !installed() {
            say_uncaptured("installing the glTF-Validator: npm ci --prefix tests/validator");
            let out = Command::new("npm")
                .args(["ci", "--no-audit", "--no-fund", "--prefix"])
                .arg(&dir)
                .output();
            if let Ok(out) = &out
                && !out.status.success()
            {
                say_uncaptured(&format!("npm ci failed: {}", stderr(out)));
            }
        }
        let _ = lock.unlock();
        installed()
    })
}

/// Writes a line to stderr past the test harness's output capture (which takes only
/// `print!`/`eprint!`), so that a skipped check shows in a plain `cargo test`.
pub fn say_uncaptured(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "note: {line}");
}
