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
        println!("skipped: {tool} not found (install it, or set KELVIN_REQUIRE_TOOLS=1 to fail)");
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

/// The glTF-Validator's report (`issues` object) for `file`, or `None` when the validator is
/// not installed (`npm ci --prefix tests/validator`), which [`tool_available`] reports.
pub fn validate(file: &std::path::Path) -> Option<serde_json::Value> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("validator");
    let installed = dir.join("node_modules/gltf-validator").exists();
    if !installed || !tool_available("node", &["--version"]) {
        if installed {
            return None;
        }
        assert!(
            std::env::var("KELVIN_REQUIRE_TOOLS").as_deref() != Ok("1"),
            "gltf-validator is required (KELVIN_REQUIRE_TOOLS=1): run npm ci --prefix tests/validator"
        );
        println!("skipped: gltf-validator not installed (npm ci --prefix tests/validator)");
        return None;
    }
    let out = Command::new("node")
        .arg(dir.join("validate.mjs"))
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
