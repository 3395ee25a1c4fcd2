//! The viewport's own colour and depth targets, and the blit that copies the colour into
//! egui's render pass. Drawing offscreen gives the 3D view its depth buffer whatever egui's
//! pass has (eframe's window, or egui_kittest's snapshot renderer, which has none), and egui's
//! pass then needs no depth buffer of its own.
//!
//! The colour is rendered through an sRGB view where the target format has one and the device
//! can view a texture in another format (the rasteriser encodes, which is cheaper than `pow` in
//! the shader) and read back through a view of the target's own format, so the bytes reach
//! egui's target as they are.

use super::DEPTH_FORMAT;
use super::blit::{self, Blit};
use egui_wgpu::wgpu;

/// Offscreen targets of one size, and the blit that copies them out.
pub struct Offscreen {
    /// egui's target format, which the blit writes and reads its source as.
    format: wgpu::TextureFormat,
    /// The format the mesh is drawn in: `format` with an sRGB encoding where it has one.
    render_format: wgpu::TextureFormat,
    blit: Blit,
    targets: Option<Targets>,
}

struct Targets {
    size: [u32; 2],
    /// Rendered into, in `render_format`.
    color: wgpu::TextureView,
    depth: wgpu::TextureView,
    bind_group: wgpu::BindGroup,
}

impl Offscreen {
    /// For a `format` target; textures come with the first [`Self::ensure`].
    /// `srgb_view`: the device can view a texture in another format (a downlevel backend such
    /// as GL may not: there the mesh is drawn in `format` and the shader encodes).
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat, srgb_view: bool) -> Self {
        Self {
            format,
            render_format: if srgb_view {
                format.add_srgb_suffix()
            } else {
                format
            },
            blit: Blit::new(device, format, blit::Source::Viewport),
            targets: None,
        }
    }

    /// The colour format the mesh pipelines must draw in.
    pub fn render_format(&self) -> wgpu::TextureFormat {
        self.render_format
    }

    /// Whether the targets exist at `size` pixels.
    pub fn has_size(&self, size: [u32; 2]) -> bool {
        self.targets
            .as_ref()
            .is_some_and(|t| t.size == size.map(|s| s.max(1)))
    }

    /// Makes the targets `size` pixels (recreated only when the size changes).
    pub fn ensure(&mut self, device: &wgpu::Device, size: [u32; 2]) {
        let size = size.map(|s| s.max(1));
        if self.targets.as_ref().is_some_and(|t| t.size == size) {
            return;
        }
        let texture = |label, format, usage, view_formats: &[wgpu::TextureFormat]| {
            super::texture_2d(device, label, size, format, usage, view_formats)
        };
        let color_texture = texture(
            "kelvin viewport colour",
            self.render_format,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            if self.render_format == self.format {
                &[]
            } else {
                std::slice::from_ref(&self.format)
            },
        );
        let color = color_texture.create_view(&wgpu::TextureViewDescriptor::default());
        let source = color_texture.create_view(&wgpu::TextureViewDescriptor {
            format: Some(self.format),
            ..Default::default()
        });
        let depth = texture(
            "kelvin viewport depth",
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
            &[],
        )
        .create_view(&wgpu::TextureViewDescriptor::default());
        let bind_group = self.blit.bind(device, &source);
        self.targets = Some(Targets {
            size,
            color,
            depth,
            bind_group,
        });
    }

    /// A render pass into the targets, cleared to `background` (encoded as the target wants).
    pub fn begin<'e>(
        &self,
        encoder: &'e mut wgpu::CommandEncoder,
        background: wgpu::Color,
    ) -> Option<wgpu::RenderPass<'e>> {
        let t = self.targets.as_ref()?;
        Some(encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("kelvin viewport"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &t.color,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(background),
                    store: wgpu::StoreOp::Store,
                },
                depth_slice: None,
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &t.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        }))
    }

    /// Copies the colour target into `pass` (egui's, with the callback's viewport set).
    pub fn blit(&self, pass: &mut wgpu::RenderPass<'static>) {
        if let Some(t) = &self.targets {
            self.blit.draw(pass, &t.bind_group);
        }
    }
}
