//! The mesh on the GPU: one buffer per attribute (positions, normals, loaded positions for the
//! heat map), triangles in draws per material (culled or two-sided, see [`super::order`]),
//! edges for the wireframe, and the pipelines that draw them into the offscreen target.

use super::order::Draw;
use super::{DEPTH_FORMAT, MeshData, Uniforms, VertexRun};
use crate::document::morton;
use egui_wgpu::wgpu;
use glam::Vec3;
use std::ops::Range;

/// Materials with a colour of their own; further ones reuse colours modulo this.
pub const MAX_SURFACES: usize = 256;

/// Pipelines and uniforms, built once.
pub struct MeshPipelines {
    /// `[heat map][culled]`: the heat map needs the loaded positions and one more value per
    /// vertex, which the plain shading does not pay for.
    fill: [[wgpu::RenderPipeline; 2]; 2],
    wire: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    uniforms: wgpu::Buffer,
    /// One colour per surface, each at its own dynamic offset.
    surfaces: wgpu::Buffer,
    surface_stride: u32,
}

/// One uploaded mesh.
pub struct GpuMesh {
    positions: wgpu::Buffer,
    normals: wgpu::Buffer,
    rest: wgpu::Buffer,
    triangles: wgpu::Buffer,
    num_triangles: usize,
    draws: Vec<Draw>,
    edges: wgpu::Buffer,
    /// Edges the buffer holds room for: all of the mesh's.
    edge_capacity: usize,
    num_edge_indices: u32,
    num_vertices: usize,
}

fn vec3_layout(attributes: &'static [wgpu::VertexAttribute]) -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: 12,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes,
    }
}

impl MeshPipelines {
    /// Pipelines drawing into `target` colour and [`DEPTH_FORMAT`] depth.
    pub fn new(device: &wgpu::Device, target: wgpu::TextureFormat) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("kelvin mesh shader"),
            source: wgpu::ShaderSource::Wgsl(super::SHADER.into()),
        });
        let uniform_entry = |binding, has_dynamic_offset| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset,
                min_binding_size: None,
            },
            count: None,
        };
        let bind_group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("kelvin mesh bindings"),
            entries: &[uniform_entry(0, false), uniform_entry(1, true)],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("kelvin mesh layout"),
            bind_group_layouts: &[Some(&bind_group_layout)],
            immediate_size: 0,
        });
        const POSITION: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![0 => Float32x3];
        const NORMAL: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![1 => Float32x3];
        const REST: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![2 => Float32x3];
        // the shader encodes sRGB itself only where the target cannot
        let encode = [("ENCODE_SRGB", if target.is_srgb() { 0.0 } else { 1.0 })];
        let compilation = wgpu::PipelineCompilationOptions {
            constants: &encode,
            ..Default::default()
        };
        let depth = |write: bool| {
            Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(write),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: Default::default(),
                bias: Default::default(),
            })
        };
        let fill_pipeline = |heat: bool, culled: bool| {
            let (vs, fs) = if heat {
                ("vs_heat", "fs_heat")
            } else {
                ("vs_main", "fs_main")
            };
            let buffers = [
                Some(vec3_layout(&POSITION)),
                Some(vec3_layout(&NORMAL)),
                Some(vec3_layout(&REST)),
            ];
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("kelvin mesh fill"),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(vs),
                    compilation_options: compilation.clone(),
                    buffers: if heat { &buffers } else { &buffers[..2] },
                },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fs),
                    compilation_options: compilation.clone(),
                    targets: &[Some(target.into())],
                }),
                primitive: wgpu::PrimitiveState {
                    cull_mode: culled.then_some(wgpu::Face::Back),
                    ..Default::default()
                },
                depth_stencil: depth(true),
                multisample: Default::default(),
                multiview_mask: None,
                cache: None,
            })
        };
        let fill =
            [false, true].map(|heat| [false, true].map(|culled| fill_pipeline(heat, culled)));
        let wire = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("kelvin mesh wireframe"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_wire"),
                compilation_options: compilation.clone(),
                buffers: &[Some(vec3_layout(&POSITION))],
            },
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_wire"),
                compilation_options: compilation.clone(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: target,
                    blend: Some(wgpu::BlendState::ALPHA_BLENDING),
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::LineList,
                ..Default::default()
            },
            depth_stencil: depth(false),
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
        let surface_stride = device.limits().min_uniform_buffer_offset_alignment.max(16);
        let surfaces = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("kelvin surface colours"),
            size: MAX_SURFACES as u64 * u64::from(surface_stride),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("kelvin mesh bindings"),
            layout: &bind_group_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniforms.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &surfaces,
                        offset: 0,
                        size: wgpu::BufferSize::new(16),
                    }),
                },
            ],
        });
        Self {
            fill,
            wire,
            bind_group,
            uniforms,
            surfaces,
            surface_stride,
        }
    }

    /// Writes this frame's camera and settings.
    pub fn write_uniforms(&self, queue: &wgpu::Queue, uniforms: &Uniforms) {
        queue.write_buffer(&self.uniforms, 0, bytemuck::bytes_of(uniforms));
    }

    /// Uploads a whole mesh (and its material colours).
    pub fn upload(&self, device: &wgpu::Device, queue: &wgpu::Queue, data: &MeshData) -> GpuMesh {
        let buffer = |label: &str, bytes: &[u8], usage: wgpu::BufferUsages| {
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                // wgpu copies in multiples of 4 bytes; every slice here is
                size: (bytes.len() as u64).max(16),
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            queue.write_buffer(&buffer, 0, bytes);
            buffer
        };
        let vertex = wgpu::BufferUsages::VERTEX;
        let index = wgpu::BufferUsages::INDEX;
        let stride = self.surface_stride as usize / 4;
        let mut colors = vec![0.0f32; MAX_SURFACES * stride];
        for (slot, c) in colors.chunks_exact_mut(stride).zip(&data.surface_colors) {
            slot[..4].copy_from_slice(c);
        }
        queue.write_buffer(&self.surfaces, 0, bytemuck::cast_slice(&colors));
        GpuMesh {
            positions: buffer(
                "kelvin positions",
                bytemuck::cast_slice(&data.positions),
                vertex,
            ),
            normals: buffer(
                "kelvin normals",
                bytemuck::cast_slice(&data.normals),
                vertex,
            ),
            rest: buffer(
                "kelvin loaded positions",
                bytemuck::cast_slice(&data.rest),
                vertex,
            ),
            triangles: buffer(
                "kelvin triangles",
                bytemuck::cast_slice(&data.triangles),
                index,
            ),
            num_triangles: data.triangles.len(),
            draws: data.draws.clone(),
            edges: buffer("kelvin edges", bytemuck::cast_slice(&data.edges), index),
            edge_capacity: data.edges.len(),
            num_edge_indices: (data.edges.len() * 2) as u32,
            num_vertices: data.positions.len(),
        }
    }

    /// Draws `mesh` (coloured by displacement when `heat_map`), and its edges when `wireframe`.
    pub fn draw(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        mesh: &GpuMesh,
        heat_map: bool,
        wireframe: bool,
    ) {
        pass.set_vertex_buffer(0, mesh.positions.slice(..));
        pass.set_vertex_buffer(1, mesh.normals.slice(..));
        if heat_map {
            pass.set_vertex_buffer(2, mesh.rest.slice(..));
        }
        pass.set_index_buffer(mesh.triangles.slice(..), wgpu::IndexFormat::Uint32);
        for draw in &mesh.draws {
            let slot = draw.surface % MAX_SURFACES as u32;
            pass.set_bind_group(0, &self.bind_group, &[slot * self.surface_stride]);
            pass.set_pipeline(&self.fill[usize::from(heat_map)][usize::from(draw.culled)]);
            pass.draw_indexed(draw.indices.clone(), 0, 0..1);
        }
        if wireframe && mesh.num_edge_indices > 0 {
            pass.set_bind_group(0, &self.bind_group, &[0]);
            pass.set_pipeline(&self.wire);
            pass.set_index_buffer(mesh.edges.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..mesh.num_edge_indices, 0, 0..1);
        }
    }
}

impl GpuMesh {
    /// Rewrites the positions and normals of the vertices in `runs` (same topology).
    pub fn write_runs(&self, queue: &wgpu::Queue, runs: &[VertexRun]) {
        for run in runs {
            let end = run.first as usize + run.positions.len();
            if end > self.num_vertices {
                continue;
            }
            let offset = u64::from(run.first) * 12;
            queue.write_buffer(
                &self.positions,
                offset,
                bytemuck::cast_slice(&run.positions),
            );
            queue.write_buffer(&self.normals, offset, bytemuck::cast_slice(&run.normals));
        }
    }

    /// Replaces the wireframe's edges by `edges`, some of the mesh's.
    pub fn write_edges(&mut self, queue: &wgpu::Queue, edges: &[[u32; 2]]) {
        if edges.len() > self.edge_capacity {
            return;
        }
        if !edges.is_empty() {
            queue.write_buffer(&self.edges, 0, bytemuck::cast_slice(edges));
        }
        self.num_edge_indices = (edges.len() * 2) as u32;
    }

    /// Replaces the triangle order and draws (the mesh's triangles laid out anew, or some of
    /// them: see [`super::facing`]).
    pub fn write_triangles(&mut self, queue: &wgpu::Queue, triangles: &[[u32; 3]], draws: &[Draw]) {
        let fits = |d: &Draw| d.indices.end as usize <= triangles.len() * 3;
        if triangles.len() > self.num_triangles || !draws.iter().all(fits) {
            return;
        }
        queue.write_buffer(&self.triangles, 0, bytemuck::cast_slice(triangles));
        self.draws = draws.to_vec();
    }
}

/// The world mesh's triangles (as indices into `triangles`) grouped by surface, and each
/// surface's range of that order. Within a surface the triangles follow a Morton curve through
/// their centres, so consecutive triangles share vertices: software rasterisers (llvmpipe) then
/// find them in their vertex cache instead of shading each vertex about six times.
pub fn group_by_surface(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    triangle_surface: &[u32],
) -> (Vec<u32>, Vec<(u32, Range<usize>)>) {
    let centre = |t: &[u32; 3]| {
        t.iter()
            .map(|&v| positions.get(v as usize).copied().unwrap_or(Vec3::NAN))
            .sum::<Vec3>()
            / 3.0
    };
    let morton = morton::codes(triangles.iter().map(centre));
    let surface_of = |t: usize| triangle_surface.get(t).copied().unwrap_or(0);
    let mut keyed: Vec<(u32, u32, u32)> = triangles
        .iter()
        .enumerate()
        .map(|(t, _)| (surface_of(t), morton[t], t as u32))
        .collect();
    keyed.sort_unstable();
    let mut surfaces: Vec<(u32, Range<usize>)> = Vec::new();
    for (k, &(s, _, _)) in keyed.iter().enumerate() {
        match surfaces.last_mut() {
            Some((last, range)) if *last == s => range.end = k + 1,
            _ => surfaces.push((s, k..k + 1)),
        }
    }
    (keyed.into_iter().map(|(_, _, t)| t).collect(), surfaces)
}

/// Every edge of `triangles` once.
pub fn unique_edges(triangles: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut keys: Vec<u64> = triangles
        .iter()
        .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
        .map(|(a, b)| (u64::from(a.min(b)) << 32) | u64::from(a.max(b)))
        .collect();
    keys.sort_unstable();
    keys.dedup();
    keys.into_iter()
        .map(|k| [(k >> 32) as u32, k as u32])
        .collect()
}

/// Positions of `run` for a [`VertexRun`].
pub fn run_of(positions: &[Vec3], normals: &[Vec3], run: Range<u32>) -> Option<VertexRun> {
    let r = run.start as usize..run.end as usize;
    Some(VertexRun {
        first: run.start,
        positions: positions.get(r.clone())?.to_vec(),
        normals: normals.get(r)?.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangles_group_by_surface_and_draws_cover_them() {
        // a strip along x: Morton order within a surface is left to right
        let positions: Vec<Vec3> = (0..6)
            .map(|i| Vec3::new(i as f32, (i % 2) as f32, 0.0))
            .collect();
        let tris = [[2, 3, 4], [1, 2, 3], [0, 1, 2], [3, 4, 5]];
        let (order, surfaces) = group_by_surface(&positions, &tris, &[1, 0, 1, 7]);
        assert_eq!(order, [1, 2, 0, 3]);
        assert_eq!(surfaces, [(0, 0..1), (1, 1..3), (7, 3..4)]);
    }

    #[test]
    fn edges_are_listed_once() {
        let edges = unique_edges(&[[0, 1, 2], [2, 1, 3]]);
        assert_eq!(edges, [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]);
    }
}
