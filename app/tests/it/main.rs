//! Integration tests of the document layer on real files (the fixtures in `assets/fixtures`).

// Helpers outside #[test] functions unwrap too: a panic is a failing test with its message.
#![allow(clippy::unwrap_used)]

mod builtin;
mod canvas2d;
mod compare;
mod document;
mod export_dialog;
mod figure;
mod fixtures;
mod flows;
mod fuzz_corpus;
mod hostile;
mod json_exact;
mod masks;
mod panel;
mod recovery;
mod snapshots;
mod strokes;
mod subdiv;
mod subdiv_window;
mod symmetry;
mod synthetic;
mod turns;
mod window;
