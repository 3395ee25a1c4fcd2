//! See `kelvin_sculpt::fuzzing::edit_round_trip`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = kelvin_sculpt::fuzzing::edit_round_trip(data);
});
