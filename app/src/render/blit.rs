//! Copies a texture texel for texel into the viewport of a render pass: the offscreen 3D view
//! into egui's pass (a source the viewport's size), and the retained side panel into its
//! rectangle (a source the whole target's size, read at each fragment's own position; see
//! [`super::panel_cache`]). The source is read through a view of the target's format, so the
//! bytes arrive as they are.

use egui_wgpu::wgpu;

/// Which texel of the source a fragment copies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The source fills the viewport.
    Viewport,
    /// The source is as large as the target: the texel at the fragment's position.
    Target,
}

/// The blit pipeline for one target format.
pub struct Blit {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    /// Nearest, clamped: the blit reads texel for texel.
    nearest: wgpu::Sampler,
}

impl Blit {
    /// The pipeline writing `format` from a `source` of that size.
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat, source: Source) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("kelvin blit shader"),
            source: wgpu::ShaderSource::Wgsl(super::BLIT_SHADER.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("kelvin blit bindings"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::NonFiltering),
                    count: None,
                },
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("kelvin blit layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("kelvin blit"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_blit"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some(match source {
                    Source::Viewport => "fs_blit",
                    Source::Target => "fs_at_position",
                }),
                compilation_options: Default::default(),
                targets: &[Some(format.into())],
            }),
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: Default::default(),
            multiview_mask: None,
            cache: None,
        });
        Self {
            pipeline,
            layout,
            nearest: device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("kelvin blit sampler"),
                ..Default::default()
            }),
        }
    }

    /// The bindings that read `source`.
    pub fn bind(&self, device: &wgpu::Device, source: &wgpu::TextureView) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("kelvin blit source"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(source),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Sampler(&self.nearest),
                },
            ],
        })
    }

    /// Copies the source of `bindings` over the pass's viewport.
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>, bindings: &wgpu::BindGroup) {
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, bindings, &[]);
        pass.draw(0..6, 0..1);
    }
}
