//! Kelvin Sculpt: physically based sculpting with Sharp Kelvinlets.
//!
//! The program is a library plus a thin `main.rs`. This crate now holds the headless command
//! line ([`cli`]); the mesh document and the window build on the same library.

pub mod cli;
pub mod document;
