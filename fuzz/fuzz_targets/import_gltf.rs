//! See `kelvin_sculpt::fuzzing::import_gltf`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = kelvin_sculpt::fuzzing::import_gltf(data);
});
