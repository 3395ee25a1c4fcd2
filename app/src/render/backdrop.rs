//! Opaque panel backgrounds, drawn without texturing or blending.
//!
//! egui fills a rectangle with its general shader: a texture lookup and alpha blending per
//! pixel. Under a software rasteriser that is dear: llvmpipe spent about 20 ms of CPU a frame
//! on the side panel's background alone. An opaque fill needs neither, so the app paints
//! panel backgrounds with [`Backdrop::shape`] and lets egui draw only what sits on them.

use egui::Color32;
use egui_wgpu::wgpu;
use std::sync::Mutex;

/// Distinct colours the backdrops of one frame may use.
const SLOTS: usize = 16;

/// The pipeline and a palette of colours, kept in the renderer's callback resources.
pub struct BackdropResources {
    pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    colors: wgpu::Buffer,
    stride: u32,
    /// Colours written to the palette, by slot.
    palette: Vec<Color32>,
    srgb_target: bool,
}

impl BackdropResources {
    /// The pipeline for a `target` colour format.
    pub fn new(device: &wgpu::Device, target: wgpu::TextureFormat) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("kelvin backdrop shader"),
            source: wgpu::ShaderSource::Wgsl(super::FILL_SHADER.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("kelvin backdrop bindings"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("kelvin backdrop layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("kelvin backdrop"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_fill"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_fill"),
                compilation_options: Default::default(),
                targets: &[Some(target.into())],
            }),
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: Default::default(),
            multiview_mask: None,
            cache: None,
        });
        let stride = device.limits().min_uniform_buffer_offset_alignment.max(16);
        let colors = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("kelvin backdrop colours"),
            size: SLOTS as u64 * u64::from(stride),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("kelvin backdrop bindings"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &colors,
                    offset: 0,
                    size: wgpu::BufferSize::new(16),
                }),
            }],
        });
        Self {
            pipeline,
            bind_group,
            colors,
            stride,
            palette: Vec::new(),
            srgb_target: target.is_srgb(),
        }
    }

    /// Registers the resources with an egui-wgpu render state (once, at start-up).
    pub fn install(render_state: &egui_wgpu::RenderState) {
        let resources = Self::new(&render_state.device, render_state.target_format);
        super::insert_resources(render_state, resources);
    }

    /// The palette slot of `color`, adding it if there is room (else the last slot is reused).
    fn slot(&mut self, queue: &wgpu::Queue, color: Color32) -> usize {
        if let Some(slot) = self.palette.iter().position(|&c| c == color) {
            return slot;
        }
        if self.palette.len() == SLOTS {
            self.palette.pop();
        }
        let slot = self.palette.len();
        self.palette.push(color);
        // egui's colours are sRGB-encoded: a non-sRGB target stores them as they are
        let rgba: [f32; 4] = if self.srgb_target {
            egui::Rgba::from(color).to_array()
        } else {
            color.to_normalized_gamma_f32()
        };
        let offset = slot as u64 * u64::from(self.stride);
        queue.write_buffer(&self.colors, offset, bytemuck::cast_slice(&rgba));
        slot
    }
}

/// One opaque rectangle of `color`.
pub struct Backdrop {
    color: Color32,
}

/// How many recent backdrops [`Backdrop::shape`] hands out again.
const RECENT: usize = 32;

impl Backdrop {
    /// A shape filling `rect` with `color` (alpha is ignored: backdrops are opaque). The same
    /// rectangle and colour give the same callback as last time, so a frame that draws the
    /// same things compares equal to the one before (egui compares paint callbacks by
    /// identity), which the retained side panel relies on.
    pub fn shape(rect: egui::Rect, color: Color32) -> egui::Shape {
        static MADE: Mutex<Vec<(egui::Rect, Color32, egui::Shape)>> = Mutex::new(Vec::new());
        let color = Color32::from_rgb(color.r(), color.g(), color.b());
        let make = || {
            egui::Shape::Callback(egui_wgpu::Callback::new_paint_callback(
                rect,
                Backdrop { color },
            ))
        };
        let Ok(mut made) = MADE.lock() else {
            return make();
        };
        if let Some((_, _, shape)) = made.iter().find(|(r, c, _)| *r == rect && *c == color) {
            return shape.clone();
        }
        let shape = make();
        if made.len() == RECENT {
            drop(made.remove(0));
        }
        made.push((rect, color, shape.clone()));
        shape
    }
}

impl egui_wgpu::CallbackTrait for Backdrop {
    fn prepare(
        &self,
        _device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(res) = resources.get_mut::<BackdropResources>() {
            res.slot(queue, self.color);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        let Some(res) = resources.get::<BackdropResources>() else {
            return;
        };
        let slot = res
            .palette
            .iter()
            .position(|&c| c == self.color)
            .unwrap_or(0);
        pass.set_pipeline(&res.pipeline);
        pass.set_bind_group(0, &res.bind_group, &[slot as u32 * res.stride]);
        pass.draw(0..3, 0..1);
    }
}
