//! The GPU side of the retained side panel (see `ui::retained_panel`): egui's own renderer
//! draws the panel's primitives once into a texture, and later frames copy that texture into
//! egui's pass instead of drawing every glyph again. Under llvmpipe the panel's text, plot and
//! widgets cost about 5 ms of a 55–65 ms frame, and during a grab the panel does not change.
//!
//! The texture is the window's size and is drawn with the window's screen descriptor, so each
//! primitive is rasterised exactly as egui would rasterise it in its own pass (same vertex
//! transform, same pixels, same dithering); only the panel's rectangle of it is used.

use super::blit::{Blit, Source};
use egui_wgpu::wgpu;

/// The panel texture and the blit that copies it out, in the renderer's callback resources.
pub struct PanelCacheResources {
    format: wgpu::TextureFormat,
    blit: Blit,
    target: Option<Target>,
}

struct Target {
    size: [u32; 2],
    view: wgpu::TextureView,
    bindings: wgpu::BindGroup,
}

impl PanelCacheResources {
    /// Registers the resources with an egui-wgpu render state (once, at start-up).
    pub fn install(render_state: &egui_wgpu::RenderState) {
        let format = render_state.target_format;
        let resources = Self {
            format,
            blit: Blit::new(&render_state.device, format, Source::Target),
            target: None,
        };
        super::insert_resources(render_state, resources);
    }

    /// The texture view at `size` pixels (made anew only when the size changes).
    fn view(&mut self, device: &wgpu::Device, size: [u32; 2]) -> wgpu::TextureView {
        if let Some(t) = self.target.as_ref().filter(|t| t.size == size) {
            return t.view.clone();
        }
        let view = super::texture_2d(
            device,
            "kelvin retained panel",
            size,
            self.format,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            &[],
        )
        .create_view(&wgpu::TextureViewDescriptor::default());
        let bindings = self.blit.bind(device, &view);
        self.target = Some(Target {
            size,
            view: view.clone(),
            bindings,
        });
        view
    }
}

/// Draws `primitives` (egui's tessellation of the panel) into the panel texture, for a window
/// of `size` pixels, through egui's renderer, and submits it. False when the resources are not
/// installed or the size is empty.
///
/// The renderer's vertex and index buffers are shared with egui's own frame: this writes and
/// submits before egui writes them for the frame, and wgpu applies each write to the
/// submissions after it, so neither sees the other's data.
pub fn render(
    render_state: &egui_wgpu::RenderState,
    primitives: &[egui::ClippedPrimitive],
    size: [u32; 2],
    pixels_per_point: f32,
) -> bool {
    if size.contains(&0) {
        return false;
    }
    let (device, queue) = (&render_state.device, &render_state.queue);
    let mut renderer = render_state.renderer.write();
    let Some(res) = renderer.callback_resources.get_mut::<PanelCacheResources>() else {
        return false;
    };
    let view = res.view(device, size);
    let screen = egui_wgpu::ScreenDescriptor {
        size_in_pixels: size,
        pixels_per_point,
    };
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("kelvin retained panel"),
    });
    let mut commands = renderer.update_buffers(device, queue, &mut encoder, primitives, &screen);
    {
        let mut pass = super::colour_pass(
            &mut encoder,
            "kelvin retained panel",
            &view,
            wgpu::Color::TRANSPARENT,
        );
        renderer.render(&mut pass, primitives, &screen);
    }
    commands.push(encoder.finish());
    queue.submit(commands);
    true
}

/// Paints the panel texture over the callback's rectangle.
pub struct RetainedPanelCallback;

impl egui_wgpu::CallbackTrait for RetainedPanelCallback {
    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        if let Some(t) = resources
            .get::<PanelCacheResources>()
            .and_then(|r| r.target.as_ref().map(|t| (r, t)))
        {
            t.0.blit.draw(pass, &t.1.bindings);
        }
    }
}

/// The shape that paints the retained panel over `rect`.
pub fn shape(rect: egui::Rect) -> egui::Shape {
    egui::Shape::Callback(egui_wgpu::Callback::new_paint_callback(
        rect,
        RetainedPanelCallback,
    ))
}
