//! See `kelvin_sculpt::fuzzing::import_obj`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = kelvin_sculpt::fuzzing::import_obj(data);
});
