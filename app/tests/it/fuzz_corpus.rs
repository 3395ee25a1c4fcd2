//! Replays the fuzz corpus on stable: every file under `fuzz/corpus/TARGET` (the minimised
//! corpus of each cargo-fuzz target) and `fuzz/regressions/TARGET` (the inputs that once
//! crashed, hung or ran out of memory, by what they were) goes through the harness function
//! its target calls, and through the import → edit → export → re-import trip. Each must load
//! or be refused with an error; a panic (a crash, or a broken round-trip invariant, which the
//! harness asserts) fails the test with the file's name.

use kelvin_sculpt::fuzzing::{self, Outcome, corpus_files};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

type Harness = fn(&[u8]) -> Outcome;

/// Replays every file of `target`'s corpus and regressions through `harnesses`; returns how
/// many files loaded and how many were refused.
fn replay(target: &str, harnesses: &[(&str, Harness)]) -> (usize, usize) {
    let mut files = corpus_files(&fuzz_dir().join("corpus").join(target));
    files.extend(corpus_files(&fuzz_dir().join("regressions").join(target)));
    assert!(
        files.len() >= 10,
        "the {target} corpus is missing or nearly empty ({} files)",
        files.len()
    );
    let (mut loaded, mut refused, mut failures) = (0, 0, Vec::new());
    for file in &files {
        let bytes = std::fs::read(file).unwrap();
        for (name, harness) in harnesses {
            match catch_unwind(AssertUnwindSafe(|| harness(&bytes))) {
                Ok(Outcome::Loaded) => loaded += 1,
                Ok(Outcome::Refused(_)) => refused += 1,
                Err(_) => failures.push(format!("{name}: {}", file.display())),
            }
        }
    }
    assert!(failures.is_empty(), "panicked on:\n{}", failures.join("\n"));
    (loaded, refused)
}

#[test]
fn the_obj_corpus_loads_or_is_refused_and_round_trips() {
    let (loaded, refused) = replay(
        "import_obj",
        &[
            ("import_obj", fuzzing::import_obj),
            ("edit_round_trip", fuzzing::edit_round_trip),
        ],
    );
    // the seeds include real meshes, so some load; mutants of them mostly do not
    assert!(
        loaded > 0 && refused > 0,
        "{loaded} loaded, {refused} refused"
    );
}

#[test]
fn the_gltf_corpus_loads_or_is_refused_and_round_trips() {
    let (loaded, refused) = replay(
        "import_gltf",
        &[
            ("import_gltf", fuzzing::import_gltf),
            ("edit_round_trip", fuzzing::edit_round_trip),
        ],
    );
    assert!(
        loaded > 0 && refused > 0,
        "{loaded} loaded, {refused} refused"
    );
}

#[test]
fn the_round_trip_corpus_round_trips() {
    let (loaded, refused) = replay(
        "edit_round_trip",
        &[
            ("edit_round_trip", fuzzing::edit_round_trip),
            ("import_gltf", fuzzing::import_gltf),
            ("import_obj", fuzzing::import_obj),
        ],
    );
    assert!(
        loaded > 0 && refused > 0,
        "{loaded} loaded, {refused} refused"
    );
}
