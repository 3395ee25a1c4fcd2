//! Integration tests of the `kelvinlets` crate: every kernel against its definition and an
//! 80-digit reference, the brush's invariants, and the passes.

// Helpers outside #[test] functions unwrap too: a panic is a failing test with its message.
#![allow(clippy::unwrap_used)]
// Index loops read like the tensor algebra they check.
#![allow(clippy::needless_range_loop)]

mod affine;
mod brush;
mod definitions;
mod flow;
mod reference;
