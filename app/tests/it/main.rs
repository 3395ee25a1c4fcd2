//! Integration tests of the document layer on real files (the fixtures in `assets/fixtures`).

// Helpers outside #[test] functions unwrap too: a panic is a failing test with its message.
#![allow(clippy::unwrap_used)]

mod document;
mod fixtures;
mod panel;
mod strokes;
mod synthetic;
