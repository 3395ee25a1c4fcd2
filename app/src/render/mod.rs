//! The wgpu side of the viewport: one pipeline that draws the world mesh with smooth shading.
//! No widgets here. GPU objects are built once and kept in egui-wgpu's callback resources; each
//! frame hands over a small [`ViewportCallback`] (as egui's `custom3d_wgpu` demo does).
//! Positions and normals live in separate vertex buffers, so an edit re-uploads only those.

use egui_wgpu::wgpu;
use glam::{Mat4, Vec3, Vec4};
use std::sync::Arc;

/// WGSL source of the mesh shader.
pub const SHADER: &str = include_str!("shader.wgsl");

/// Depth format: egui-wgpu attaches this when `NativeOptions::depth_buffer` is 24.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth24Plus;

/// The shader's uniform block.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Uniforms {
    /// World → clip.
    pub clip_from_world: [[f32; 4]; 4],
    /// World → view (for view-space shading).
    pub view_from_world: [[f32; 4]; 4],
    /// Surface colour (linear RGB, alpha unused).
    pub base_color: [f32; 4],
}

const _: () = assert!(size_of::<Uniforms>() == 144);

impl Uniforms {
    /// From the camera matrices and a colour.
    pub fn new(clip_from_world: Mat4, view_from_world: Mat4, base_color: Vec4) -> Self {
        Self {
            clip_from_world: clip_from_world.to_cols_array_2d(),
            view_from_world: view_from_world.to_cols_array_2d(),
            base_color: base_color.to_array(),
        }
    }
}

/// Mesh data to upload: all of it (new topology) or new positions and normals only.
#[derive(Debug, Clone)]
pub enum MeshUpload {
    /// A new mesh.
    Full {
        /// World positions.
        positions: Vec<Vec3>,
        /// World normals.
        normals: Vec<Vec3>,
        /// Triangles (indices into the two arrays).
        triangles: Vec<[u32; 3]>,
    },
    /// Same topology, moved vertices.
    Vertices {
        /// World positions.
        positions: Vec<Vec3>,
        /// World normals.
        normals: Vec<Vec3>,
    },
}

struct GpuMesh {
    positions: wgpu::Buffer,
    normals: wgpu::Buffer,
    indices: wgpu::Buffer,
    num_indices: u32,
    num_vertices: usize,
}

/// Long-lived GPU state, stored in the renderer's callback resources.
pub struct ViewportResources {
    pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    uniforms: wgpu::Buffer,
    mesh: Option<GpuMesh>,
}

impl ViewportResources {
    /// Builds the pipeline for a `target` colour format.
    pub fn new(device: &wgpu::Device, target: wgpu::TextureFormat) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("kelvin mesh shader"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let bind_group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("kelvin uniforms layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("kelvin mesh layout"),
            bind_group_layouts: &[Some(&bind_group_layout)],
            immediate_size: 0,
        });
        const POSITION: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![0 => Float32x3];
        const NORMAL: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![1 => Float32x3];
        let vec3_buffer = |attributes: &'static [wgpu::VertexAttribute]| wgpu::VertexBufferLayout {
            array_stride: 12,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes,
        };
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("kelvin mesh pipeline"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(vec3_buffer(&POSITION)), Some(vec3_buffer(&NORMAL))],
            },
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(target.into())],
            }),
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            multiview_mask: None,
            cache: None,
        });
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("kelvin uniforms"),
            size: size_of::<Uniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("kelvin uniforms"),
            layout: &bind_group_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniforms.as_entire_binding(),
            }],
        });
        Self {
            pipeline,
            bind_group,
            uniforms,
            mesh: None,
        }
    }

    fn upload(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, upload: &MeshUpload) {
        let vertex_buffer = |label: &str, data: &[Vec3]| {
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (data.len().max(1) * 12) as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            queue.write_buffer(&buffer, 0, bytemuck::cast_slice(data));
            buffer
        };
        match upload {
            MeshUpload::Full {
                positions,
                normals,
                triangles,
            } => {
                let indices = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("kelvin indices"),
                    size: (triangles.len().max(1) * 12) as u64,
                    usage: wgpu::BufferUsages::INDEX | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                queue.write_buffer(&indices, 0, bytemuck::cast_slice(triangles));
                self.mesh = Some(GpuMesh {
                    positions: vertex_buffer("kelvin positions", positions),
                    normals: vertex_buffer("kelvin normals", normals),
                    indices,
                    num_indices: (triangles.len() * 3) as u32,
                    num_vertices: positions.len(),
                });
            }
            MeshUpload::Vertices { positions, normals } => {
                if let Some(mesh) = &self.mesh
                    && mesh.num_vertices == positions.len()
                {
                    queue.write_buffer(&mesh.positions, 0, bytemuck::cast_slice(positions));
                    queue.write_buffer(&mesh.normals, 0, bytemuck::cast_slice(normals));
                }
            }
        }
    }
}

/// One frame's draw: the camera and, when the mesh changed, its new data.
pub struct ViewportCallback {
    /// Camera and colour.
    pub uniforms: Uniforms,
    /// New mesh data, if any.
    pub upload: Option<Arc<MeshUpload>>,
}

impl egui_wgpu::CallbackTrait for ViewportCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(res) = resources.get_mut::<ViewportResources>() {
            if let Some(upload) = &self.upload {
                res.upload(device, queue, upload);
            }
            queue.write_buffer(&res.uniforms, 0, bytemuck::bytes_of(&self.uniforms));
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        let Some(res) = resources.get::<ViewportResources>() else {
            return;
        };
        let Some(mesh) = &res.mesh else { return };
        pass.set_pipeline(&res.pipeline);
        pass.set_bind_group(0, &res.bind_group, &[]);
        pass.set_vertex_buffer(0, mesh.positions.slice(..));
        pass.set_vertex_buffer(1, mesh.normals.slice(..));
        pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..mesh.num_indices, 0, 0..1);
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_shader_is_valid_wgsl() {
        let module = naga::front::wgsl::parse_str(super::SHADER).expect("WGSL parses");
        let mut validator = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        );
        validator.validate(&module).expect("WGSL validates");
    }
}
