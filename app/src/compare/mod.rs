//! Comparing brushes side by side, GUI-free: naming and parsing the brushes to compare, the
//! quantities that explain how their profiles differ (far-field slope, where |P| falls to 1%
//! and 0.01%, a cusped or smooth tip), their sampled profiles, the SVG plot of them overlaid
//! (shared by `figure --profile-svg` and the brush panel's export), the built-in plane the
//! `figure` command deforms, and the window's compare panes ([`panes`]).

pub mod brushes;
pub mod curves;
pub mod panes;
pub mod quantities;
pub mod subject;
pub mod svg;
