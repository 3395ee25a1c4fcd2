//! The mesh on the GPU: one buffer per attribute (positions, normals, loaded positions for the
//! heat map), triangles grouped by material, edges for the wireframe, and the two pipelines
//! that draw them into the offscreen target.

use super::{DEPTH_FORMAT, MeshData, Uniforms, VertexRun};
use egui_wgpu::wgpu;
use glam::Vec3;
use std::ops::Range;

/// Materials the shader's colour table holds; further ones reuse colours modulo this.
pub const MAX_SURFACES: usize = 256;

/// Pipelines and uniforms, built once.
pub struct MeshPipelines {
    fill: wgpu::RenderPipeline,
    wire: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    uniforms: wgpu::Buffer,
    surfaces: wgpu::Buffer,
}

/// One uploaded mesh.
pub struct GpuMesh {
    positions: wgpu::Buffer,
    normals: wgpu::Buffer,
    rest: wgpu::Buffer,
    triangles: wgpu::Buffer,
    /// (surface, index range) per draw.
    draws: Vec<SurfaceDraw>,
    edges: wgpu::Buffer,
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
        let uniform_entry = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let bind_group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("kelvin mesh bindings"),
            entries: &[uniform_entry(0), uniform_entry(1)],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("kelvin mesh layout"),
            bind_group_layouts: &[Some(&bind_group_layout)],
            immediate_size: 0,
        });
        const POSITION: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![0 => Float32x3];
        const NORMAL: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![1 => Float32x3];
        const REST: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![2 => Float32x3];
        let depth = |write: bool| {
            Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(write),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: Default::default(),
                bias: Default::default(),
            })
        };
        let fill = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("kelvin mesh fill"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[
                    Some(vec3_layout(&POSITION)),
                    Some(vec3_layout(&NORMAL)),
                    Some(vec3_layout(&REST)),
                ],
            },
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(target.into())],
            }),
            // two-sided: open meshes show their inside, and so do the folds a grab pulls
            // into a closed one (culling back faces made those look like holes)
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: depth(true),
            multisample: Default::default(),
            multiview_mask: None,
            cache: None,
        });
        let wire = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("kelvin mesh wireframe"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_wire"),
                compilation_options: Default::default(),
                buffers: &[Some(vec3_layout(&POSITION))],
            },
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_wire"),
                compilation_options: Default::default(),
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
        let surfaces = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("kelvin surface colours"),
            size: (MAX_SURFACES * 16) as u64,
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
                    resource: surfaces.as_entire_binding(),
                },
            ],
        });
        Self {
            fill,
            wire,
            bind_group,
            uniforms,
            surfaces,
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
        let mut colors = [[0.0f32; 4]; MAX_SURFACES];
        for (slot, c) in colors.iter_mut().zip(&data.surface_colors) {
            *slot = *c;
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
            draws: data.draws.clone(),
            edges: buffer("kelvin edges", bytemuck::cast_slice(&data.edges), index),
            num_edge_indices: (data.edges.len() * 2) as u32,
            num_vertices: data.positions.len(),
        }
    }

    /// Draws `mesh`, and its edges when `wireframe`.
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>, mesh: &GpuMesh, wireframe: bool) {
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_pipeline(&self.fill);
        pass.set_vertex_buffer(0, mesh.positions.slice(..));
        pass.set_vertex_buffer(1, mesh.normals.slice(..));
        pass.set_vertex_buffer(2, mesh.rest.slice(..));
        pass.set_index_buffer(mesh.triangles.slice(..), wgpu::IndexFormat::Uint32);
        for (surface, range) in &mesh.draws {
            pass.draw_indexed(range.clone(), 0, *surface..*surface + 1);
        }
        if wireframe && mesh.num_edge_indices > 0 {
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
}

/// One draw call: a surface and the range of the index buffer that holds its triangles.
pub type SurfaceDraw = (u32, Range<u32>);

/// Spreads the low 10 bits of `v` to every third bit (for a 30-bit Morton code).
fn spread_bits(v: u32) -> u32 {
    let mut x = v & 0x3ff;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    (x | (x << 2)) & 0x0924_9249
}

/// The world mesh's triangles grouped by surface, and the draws that cover each group. Within
/// a surface the triangles follow a Morton curve through their centres, so consecutive
/// triangles share vertices: software rasterisers (llvmpipe) then find them in their vertex
/// cache instead of shading each vertex about six times.
pub fn group_by_surface(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    triangle_surface: &[u32],
) -> (Vec<[u32; 3]>, Vec<SurfaceDraw>) {
    let (lo, hi) = positions.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    let scale = 1023.0 / (hi - lo).max(Vec3::splat(1e-30));
    let morton = |t: &[u32; 3]| {
        let c = t
            .iter()
            .map(|&v| positions.get(v as usize).copied().unwrap_or(lo))
            .sum::<Vec3>()
            / 3.0;
        let q = ((c - lo) * scale).clamp(Vec3::ZERO, Vec3::splat(1023.0));
        spread_bits(q.x as u32) | (spread_bits(q.y as u32) << 1) | (spread_bits(q.z as u32) << 2)
    };
    let surface_of = |t: usize| triangle_surface.get(t).copied().unwrap_or(0);
    let mut order: Vec<(u32, u32, u32)> = triangles
        .iter()
        .enumerate()
        .map(|(t, tri)| (surface_of(t), morton(tri), t as u32))
        .collect();
    order.sort_unstable();
    let sorted: Vec<[u32; 3]> = order
        .iter()
        .map(|&(_, _, t)| triangles[t as usize])
        .collect();
    let mut draws: Vec<SurfaceDraw> = Vec::new();
    for (k, &(s, _, _)) in order.iter().enumerate() {
        let at = (k * 3) as u32;
        match draws.last_mut() {
            Some((last, range)) if *last == s => range.end = at + 3,
            _ => draws.push((s, at..at + 3)),
        }
    }
    (sorted, draws)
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
        let (sorted, draws) = group_by_surface(&positions, &tris, &[1, 0, 1, 7]);
        assert_eq!(sorted, [[1, 2, 3], [0, 1, 2], [2, 3, 4], [3, 4, 5]]);
        assert_eq!(draws, [(0, 0..3), (1, 3..9), (7, 9..12)]);
    }

    #[test]
    fn morton_bits_interleave() {
        assert_eq!(spread_bits(0b11), 0b1001);
        assert_eq!(spread_bits(0x3ff).count_ones(), 10);
        assert_eq!(spread_bits(1 << 9), 1 << 27);
    }

    #[test]
    fn edges_are_listed_once() {
        let edges = unique_edges(&[[0, 1, 2], [2, 1, 3]]);
        assert_eq!(edges, [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]);
    }
}
