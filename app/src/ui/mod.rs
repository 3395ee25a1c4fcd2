//! The window: egui only, no mesh edits of its own. Widgets and input turn into calls on the
//! document [`Session`](crate::document::session::Session); the renderer only reads the mesh.

pub mod app;
pub mod brush_panel;
pub mod camera;
pub mod canvas_panel;
pub mod compare_view;
pub mod files;
pub mod layout_worker;
pub mod plot_export;
pub mod profile_plot;
pub mod recovery_prompt;
pub mod retained_panel;
pub mod viewport;
