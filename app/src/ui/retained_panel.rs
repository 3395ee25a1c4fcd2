//! The side panel, retained between frames (the GPU side is [`crate::render::panel_cache`]).
//!
//! egui lays the panel out every frame as usual, so it reacts to the pointer and keys; then
//! its shapes are compared with the last frame's. Once they have been the same two frames
//! running, they are drawn into a texture once, and from then on the panel's shapes are
//! swapped for one copy of that texture until they change again. A panel that keeps changing
//! (a slider being dragged, a hover fading) is painted by egui directly, as before.

use crate::render::panel_cache;
use egui::epaint::ClippedShape;
use egui::layers::ShapeIdx;
use egui::{LayerId, Pos2, Rect};
use std::ops::Range;

/// What a frame does with its panel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// egui paints it (it changed since the last frame).
    Paint,
    /// Draw it into the texture, then copy that (unchanged since the last frame).
    Retain,
    /// Copy the texture, which holds these very shapes.
    Reuse,
}

/// The step for a frame whose panel the texture already holds (`in_texture`), or whose
/// panel is the same as the last frame's (`repeated`).
pub fn step(in_texture: bool, repeated: bool) -> Step {
    if in_texture {
        Step::Reuse
    } else if repeated {
        Step::Retain
    } else {
        Step::Paint
    }
}

/// A panel's shapes and the scale they were laid out for.
type Frame = (Vec<ClippedShape>, f32);

/// What the last frames painted in the panel.
pub struct RetainedPanel {
    /// Retain at all (off: egui paints the panel every frame).
    pub enabled: bool,
    last: Option<Frame>,
    in_texture: Option<Frame>,
    last_step: Step,
}

impl Default for RetainedPanel {
    fn default() -> Self {
        Self {
            enabled: true,
            last: None,
            in_texture: None,
            last_step: Step::Paint,
        }
    }
}

/// The window's size in pixels, as egui-wgpu's screen descriptor has it, for a window
/// reaching to `max` (points).
fn size_px(max: Pos2, pixels_per_point: f32) -> [u32; 2] {
    [max.x, max.y].map(|v| (v * pixels_per_point).round().max(0.0) as u32)
}

impl RetainedPanel {
    /// After the panel was laid out: the shapes `range` of `layer` draw it, over `rect`, and
    /// the first of them is an opaque backdrop filling `rect` (so the copy needs no blending).
    /// Without a wgpu render state egui paints it as usual.
    pub fn finish(
        &mut self,
        ctx: &egui::Context,
        render_state: Option<&egui_wgpu::RenderState>,
        layer: LayerId,
        range: Range<usize>,
        rect: Rect,
    ) -> Step {
        let Some(render_state) = render_state.filter(|_| self.enabled) else {
            (self.last, self.in_texture, self.last_step) = (None, None, Step::Paint);
            return Step::Paint;
        };
        let ppp = ctx.pixels_per_point();
        let shapes: Vec<ClippedShape> = ctx.graphics(|g| {
            g.get(layer).map_or_else(Vec::new, |list| {
                list.all_entries()
                    .skip(range.start)
                    .take(range.len())
                    .cloned()
                    .collect()
            })
        });
        let frame = (shapes, ppp);
        let mut step = step(
            self.in_texture.as_ref() == Some(&frame),
            self.last.as_ref() == Some(&frame),
        );
        if step == Step::Retain {
            let primitives = ctx.tessellate(frame.0.clone(), ppp);
            let window = size_px(ctx.viewport_rect().max, ppp);
            if panel_cache::render(render_state, &primitives, window, ppp) {
                self.in_texture = Some(frame.clone());
            } else {
                step = Step::Paint;
            }
        }
        if step != Step::Paint {
            ctx.graphics_mut(|g| {
                let list = g.entry(layer);
                list.set(ShapeIdx(range.start), rect, panel_cache::shape(rect));
                for i in range.start + 1..range.end {
                    list.reset_shape(ShapeIdx(i));
                }
            });
        }
        self.last = Some(frame);
        self.last_step = step;
        step
    }

    /// What the last frame did with the panel.
    pub fn last_step(&self) -> Step {
        self.last_step
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panel_is_drawn_into_the_texture_once_it_holds_still() {
        assert_eq!(step(false, false), Step::Paint, "changed: egui paints it");
        assert_eq!(
            step(false, true),
            Step::Retain,
            "same twice: into the texture"
        );
        assert_eq!(step(true, true), Step::Reuse, "in the texture: copied");
        assert_eq!(step(true, false), Step::Reuse);
    }

    #[test]
    fn the_texture_covers_the_panel_in_pixels() {
        assert_eq!(size_px(Pos2::new(300.0, 800.0), 1.0), [300, 800]);
        assert_eq!(size_px(Pos2::new(300.0, 800.0), 1.5), [450, 1200]);
        assert_eq!(size_px(Pos2::new(300.3, 799.6), 1.0), [300, 800]);
    }
}
