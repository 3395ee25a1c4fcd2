//! Kelvin Sculpt: physically based sculpting with Sharp Kelvinlets.
//!
//! The program is a library plus a thin `main.rs`: the GUI-free [`document`] (mesh, IO,
//! picking, strokes, history), the headless command line ([`cli`]), the wgpu [`render`]er and
//! the egui [`ui`], which only turns input into calls on the document.

pub mod canvas2d;
pub mod cli;
pub mod compare;
pub mod document;
pub mod fuzzing;
pub mod memory;
pub mod render;
pub mod ui;
