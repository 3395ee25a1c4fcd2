//! The mesh on the GPU: one buffer per attribute (positions, normals, loaded positions for the
//! heat map), triangles in draws per material (culled or two-sided, see [`super::order`]),
//! edges for the wireframe, and the pipelines that draw them into the offscreen target.

use super::order::Draw;
use super::{DEPTH_FORMAT, MaskRun, MeshData, Shading, TouchedDraws, Uniforms, VertexRun};
use crate::document::morton;
use crate::document::per_triangle::PerTriangle;
use crate::document::texture::{Filter, Sampler, WorldUvs, Wrap};
use egui_wgpu::wgpu;
use glam::Vec3;
use std::collections::HashMap;
use std::ops::Range;

/// Materials with a colour of their own; further ones reuse colours modulo this.
pub const MAX_SURFACES: usize = 256;

/// What a fill pipeline draws, beyond the plain shading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Kind {
    Plain,
    Heat,
    Textured,
    Matcap(u32),
}

/// A fill pipeline built on first use: the plain and heat-map ones unmasked are built up
/// front, the others (textured, matcap, masked) only when a frame draws them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Key {
    kind: Kind,
    masked: bool,
    culled: bool,
}

/// Pipelines and uniforms, built once.
pub struct MeshPipelines {
    /// `[heat map][culled]`: the heat map needs the loaded positions and one more value per
    /// vertex, which the plain shading does not pay for.
    fill: [[wgpu::RenderPipeline; 2]; 2],
    /// Every other fill pipeline, built by [`Self::prepare`].
    extra: HashMap<Key, wgpu::RenderPipeline>,
    shader: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    /// Group 0 and the draw's texture in group 1.
    textured_layout: wgpu::PipelineLayout,
    texture_layout: wgpu::BindGroupLayout,
    target: wgpu::TextureFormat,
    wire: wgpu::RenderPipeline,
    /// Group 0: the uniforms and the surface colours, one set per view.
    bind_group_layout: wgpu::BindGroupLayout,
    surface_stride: u32,
}

/// What one view draws with besides its mesh: its camera's uniforms and its mesh's surface
/// colours. One set per view (the window's viewport, each compare pane), because every view's
/// commands are encoded before any runs: views sharing one uniform buffer would all see the
/// last view's camera.
pub struct ViewBindings {
    bind_group: wgpu::BindGroup,
    uniforms: wgpu::Buffer,
    /// One colour per surface, each at its own dynamic offset.
    surfaces: wgpu::Buffer,
}

impl ViewBindings {
    /// Writes this frame's camera and settings.
    pub fn write_uniforms(&self, queue: &wgpu::Queue, uniforms: &Uniforms) {
        queue.write_buffer(&self.uniforms, 0, bytemuck::bytes_of(uniforms));
    }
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
    /// World vertices (the GPU arrays hold them, then their copies at texture seams).
    num_vertices: usize,
    /// World vertex of each copy, ascending (see [`crate::document::texture::WorldUvs`]).
    copies: Vec<u32>,
    /// Texture coordinates per GPU vertex, and per surface its texture's bind group.
    uvs: Option<wgpu::Buffer>,
    surface_textures: Vec<Option<wgpu::BindGroup>>,
    /// Where laid-out triangles take their corners from the copies.
    seams: SeamRemap,
    /// Where there are seams: the triangles as last laid out (world vertices), and whether
    /// the index buffer holds them on the copies (only while a texture is drawn, so every
    /// other shading indexes exactly the vertices it did before textures).
    laid_out: Vec<[u32; 3]>,
    on_copies: bool,
    /// Mask per GPU vertex, once something is masked.
    mask: Option<wgpu::Buffer>,
    /// The two-sided draws after the others, while strokes' triangles have them.
    touched: Option<TouchedBuffers>,
}

/// [`TouchedDraws`] on the GPU: buffers of their own, sized to what a stroke reaches.
struct TouchedBuffers {
    triangles: wgpu::Buffer,
    draws: Vec<Draw>,
    /// Where there are seams: the triangles in world vertices (as `GpuMesh::laid_out`).
    laid_out: Vec<[u32; 3]>,
    edges: wgpu::Buffer,
    num_edge_indices: u32,
}

const MASK: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![4 => Float32];
const UV: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![3 => Float32x2];
const POSITION: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![0 => Float32x3];
const NORMAL: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![1 => Float32x3];
const REST: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![2 => Float32x3];

fn address_mode(w: Wrap) -> wgpu::AddressMode {
    match w {
        Wrap::Repeat => wgpu::AddressMode::Repeat,
        Wrap::Clamp => wgpu::AddressMode::ClampToEdge,
        Wrap::Mirror => wgpu::AddressMode::MirrorRepeat,
    }
}

fn filter_mode(f: Filter) -> wgpu::FilterMode {
    match f {
        Filter::Nearest => wgpu::FilterMode::Nearest,
        Filter::Linear => wgpu::FilterMode::Linear,
    }
}

/// The wgpu sampler of a glTF sampler description.
pub fn sampler_descriptor(s: &Sampler) -> wgpu::SamplerDescriptor<'static> {
    wgpu::SamplerDescriptor {
        label: Some("kelvin base colour sampler"),
        address_mode_u: address_mode(s.wrap_u),
        address_mode_v: address_mode(s.wrap_v),
        mag_filter: filter_mode(s.mag),
        min_filter: filter_mode(s.min),
        mipmap_filter: match s.mipmap {
            Some(Filter::Linear) => wgpu::MipmapFilterMode::Linear,
            Some(Filter::Nearest) | None => wgpu::MipmapFilterMode::Nearest,
        },
        // no mipmapping: the full-size level only
        lod_max_clamp: if s.mipmap.is_some() { 32.0 } else { 0.0 },
        ..Default::default()
    }
}

fn scalar_layout(
    attributes: &'static [wgpu::VertexAttribute],
    stride: u64,
) -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: stride,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes,
    }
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
        let surface_stride = device.limits().min_uniform_buffer_offset_alignment.max(16);
        let texture_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("kelvin base colour texture"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let textured_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("kelvin textured mesh layout"),
            bind_group_layouts: &[Some(&bind_group_layout), Some(&texture_layout)],
            immediate_size: 0,
        });
        Self {
            fill,
            extra: HashMap::new(),
            shader,
            layout,
            textured_layout,
            texture_layout,
            target,
            wire,
            bind_group_layout,
            surface_stride,
        }
    }

    /// A view's uniforms and surface colours (see [`ViewBindings`]).
    pub fn bindings(&self, device: &wgpu::Device) -> ViewBindings {
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("kelvin uniforms"),
            size: size_of::<Uniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let surfaces = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("kelvin surface colours"),
            size: MAX_SURFACES as u64 * u64::from(self.surface_stride),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("kelvin mesh bindings"),
            layout: &self.bind_group_layout,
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
        ViewBindings {
            bind_group,
            uniforms,
            surfaces,
        }
    }

    /// Uploads a whole mesh (and its material colours, into the view's `bindings`, and
    /// textures).
    pub fn upload(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        bindings: &ViewBindings,
        data: &MeshData,
    ) -> GpuMesh {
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
        queue.write_buffer(&bindings.surfaces, 0, bytemuck::cast_slice(&colors));
        let uvs = data
            .textures
            .as_deref()
            .map(|t| &t.uvs)
            .filter(|u| u.num_world() == data.positions.len());
        let copies = uvs.map_or_else(Vec::new, |u| u.copies.clone());
        // the GPU's vertices: the world's, then the copies of some at texture seams
        let extended = |world: &[Vec3]| -> Vec<Vec3> {
            let mut out = world.to_vec();
            out.extend(copies.iter().map(|&v| world[v as usize]));
            out
        };
        let seams = match uvs {
            Some(uvs) if !copies.is_empty() => SeamRemap::new(uvs),
            _ => SeamRemap::default(),
        };
        let surface_textures = self.upload_textures(device, queue, data);
        let mut mesh = GpuMesh {
            positions: buffer(
                "kelvin positions",
                bytemuck::cast_slice(&extended(&data.positions)),
                vertex,
            ),
            normals: buffer(
                "kelvin normals",
                bytemuck::cast_slice(&extended(&data.normals)),
                vertex,
            ),
            rest: buffer(
                "kelvin loaded positions",
                bytemuck::cast_slice(&extended(&data.rest)),
                vertex,
            ),
            triangles: buffer("kelvin triangles", &[], index),
            num_triangles: data.triangles.len(),
            draws: data.draws.clone(),
            edges: buffer("kelvin edges", bytemuck::cast_slice(&data.edges), index),
            edge_capacity: data.edges.len(),
            num_edge_indices: (data.edges.len() * 2) as u32,
            num_vertices: data.positions.len(),
            uvs: uvs
                .filter(|_| surface_textures.iter().any(Option::is_some))
                .map(|u| {
                    buffer(
                        "kelvin texture coordinates",
                        bytemuck::cast_slice(&u.uvs),
                        vertex,
                    )
                }),
            copies,
            surface_textures,
            seams,
            laid_out: Vec::new(),
            on_copies: false,
            mask: None,
            touched: None,
        };
        mesh.triangles = buffer(
            "kelvin triangles",
            bytemuck::cast_slice(&data.triangles),
            index,
        );
        if !mesh.seams.is_empty() {
            mesh.laid_out = data.triangles.clone();
        }
        if let Some(mask) = &data.mask {
            mesh.write_mask(
                device,
                queue,
                &[MaskRun {
                    first: 0,
                    values: mask.clone(),
                }],
            );
        }
        mesh
    }

    /// Per surface, the bind group of its texture (each image uploaded once).
    fn upload_textures(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        data: &MeshData,
    ) -> Vec<Option<wgpu::BindGroup>> {
        let Some(textures) = &data.textures else {
            return Vec::new();
        };
        let appearance = &textures.appearance;
        let max = device.limits().max_texture_dimension_2d;
        let views: Vec<Option<wgpu::TextureView>> = appearance
            .images
            .iter()
            .map(|image| {
                let [w, h] = image.size;
                if w == 0
                    || h == 0
                    || w > max
                    || h > max
                    || image.rgba.len() != (w * h * 4) as usize
                {
                    return None;
                }
                let levels = 1 + image.mips.len() as u32;
                let texture = device.create_texture(&wgpu::TextureDescriptor {
                    label: Some("kelvin base colour"),
                    size: wgpu::Extent3d {
                        width: w,
                        height: h,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: levels,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: wgpu::TextureFormat::Rgba8UnormSrgb,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                    view_formats: &[],
                });
                let all = std::iter::once(&image.rgba).chain(&image.mips);
                for (level, texels) in all.enumerate() {
                    let [lw, lh] = image.level_size(level);
                    if texels.len() != (lw * lh * 4) as usize {
                        break;
                    }
                    queue.write_texture(
                        wgpu::TexelCopyTextureInfo {
                            texture: &texture,
                            mip_level: level as u32,
                            origin: wgpu::Origin3d::ZERO,
                            aspect: wgpu::TextureAspect::All,
                        },
                        texels,
                        wgpu::TexelCopyBufferLayout {
                            offset: 0,
                            bytes_per_row: Some(lw * 4),
                            rows_per_image: Some(lh),
                        },
                        wgpu::Extent3d {
                            width: lw,
                            height: lh,
                            depth_or_array_layers: 1,
                        },
                    );
                }
                Some(texture.create_view(&wgpu::TextureViewDescriptor::default()))
            })
            .collect();
        appearance
            .surfaces
            .iter()
            .map(|t| {
                let t = t.as_ref()?;
                let view = views.get(t.image)?.as_ref()?;
                let sampler = device.create_sampler(&sampler_descriptor(&t.sampler));
                Some(device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("kelvin base colour texture"),
                    layout: &self.texture_layout,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: wgpu::BindingResource::TextureView(view),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: wgpu::BindingResource::Sampler(&sampler),
                        },
                    ],
                }))
            })
            .collect()
    }

    /// The pipeline that draws `draw` of `mesh`.
    fn key(mesh: &GpuMesh, draw: &Draw, heat_map: bool, shading: Shading) -> Key {
        let kind = if heat_map {
            Kind::Heat
        } else {
            match shading {
                Shading::Texture if mesh.texture_of(draw.surface).is_some() => Kind::Textured,
                Shading::Texture | Shading::Material => Kind::Plain,
                Shading::Matcap(m) => Kind::Matcap(m.code()),
            }
        };
        Key {
            kind,
            masked: mesh.mask.is_some(),
            culled: draw.culled,
        }
    }

    fn pipeline(&self, key: Key) -> Option<&wgpu::RenderPipeline> {
        match key {
            Key {
                kind: Kind::Plain,
                masked: false,
                culled,
            } => Some(&self.fill[0][usize::from(culled)]),
            Key {
                kind: Kind::Heat,
                masked: false,
                culled,
            } => Some(&self.fill[1][usize::from(culled)]),
            _ => self.extra.get(&key),
        }
    }

    /// Binds the vertex streams `key`'s pipeline reads, in consecutive slots in the order its
    /// layout lists them: position, normal, then rest, texture coordinates and mask where read.
    fn bind_streams(pass: &mut wgpu::RenderPass<'_>, mesh: &GpuMesh, key: Key) {
        let streams = [
            Some(&mesh.positions),
            Some(&mesh.normals),
            (key.kind == Kind::Heat).then_some(&mesh.rest),
            if key.kind == Kind::Textured {
                mesh.uvs.as_ref()
            } else {
                None
            },
            if key.masked { mesh.mask.as_ref() } else { None },
        ];
        for (slot, buffer) in streams.into_iter().flatten().enumerate() {
            pass.set_vertex_buffer(slot as u32, buffer.slice(..));
        }
    }

    /// Builds the pipelines that drawing `mesh` this way needs and are not built yet.
    pub fn prepare(
        &mut self,
        device: &wgpu::Device,
        mesh: &GpuMesh,
        heat_map: bool,
        shading: Shading,
    ) {
        for draw in mesh.all_draws() {
            let key = Self::key(mesh, draw, heat_map, shading);
            if self.pipeline(key).is_none() {
                let pipeline = self.build(device, key);
                self.extra.insert(key, pipeline);
            }
        }
    }

    fn build(&self, device: &wgpu::Device, key: Key) -> wgpu::RenderPipeline {
        let (vs, fs) = match (key.kind, key.masked) {
            (Kind::Plain, false) => ("vs_main", "fs_main"),
            (Kind::Plain, true) => ("vs_mask", "fs_mask"),
            (Kind::Heat, false) => ("vs_heat", "fs_heat"),
            (Kind::Heat, true) => ("vs_heat_mask", "fs_heat_mask"),
            (Kind::Textured, false) => ("vs_tex", "fs_tex"),
            (Kind::Textured, true) => ("vs_tex_mask", "fs_tex_mask"),
            (Kind::Matcap(_), false) => ("vs_main", "fs_matcap"),
            (Kind::Matcap(_), true) => ("vs_mask", "fs_matcap_mask"),
        };
        let encode = if self.target.is_srgb() { 0.0 } else { 1.0 };
        let matcap = match key.kind {
            Kind::Matcap(m) => f64::from(m),
            _ => 0.0,
        };
        let constants = [("ENCODE_SRGB", encode), ("MATCAP", matcap)];
        let compilation = wgpu::PipelineCompilationOptions {
            constants: &constants,
            ..Default::default()
        };
        // the streams this pipeline reads, in consecutive slots (see `bind_streams`): a gap
        // in the slots (the mask in slot 4 with 2 and 3 unused) read the mask with the wrong
        // vertex numbering on lavapipe
        let buffers: Vec<Option<wgpu::VertexBufferLayout<'static>>> = [
            Some(vec3_layout(&POSITION)),
            Some(vec3_layout(&NORMAL)),
            (key.kind == Kind::Heat).then(|| vec3_layout(&REST)),
            (key.kind == Kind::Textured).then(|| scalar_layout(&UV, 8)),
            key.masked.then(|| scalar_layout(&MASK, 4)),
        ]
        .into_iter()
        .flatten()
        .map(Some)
        .collect();
        let layout = if key.kind == Kind::Textured {
            &self.textured_layout
        } else {
            &self.layout
        };
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("kelvin mesh fill (textured, matcap or masked)"),
            layout: Some(layout),
            vertex: wgpu::VertexState {
                module: &self.shader,
                entry_point: Some(vs),
                compilation_options: compilation.clone(),
                buffers: &buffers,
            },
            fragment: Some(wgpu::FragmentState {
                module: &self.shader,
                entry_point: Some(fs),
                compilation_options: compilation.clone(),
                targets: &[Some(self.target.into())],
            }),
            primitive: wgpu::PrimitiveState {
                cull_mode: key.culled.then_some(wgpu::Face::Back),
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            multiview_mask: None,
            cache: None,
        })
    }

    /// Draws `mesh` (coloured by displacement when `heat_map`, else as `shading` says), and
    /// its edges when `wireframe`. A draw whose pipeline [`Self::prepare`] did not build is
    /// drawn plain.
    pub fn draw(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        bindings: &ViewBindings,
        mesh: &GpuMesh,
        heat_map: bool,
        shading: Shading,
        wireframe: bool,
    ) {
        pass.set_index_buffer(mesh.triangles.slice(..), wgpu::IndexFormat::Uint32);
        self.draw_fills(pass, bindings, mesh, &mesh.draws, heat_map, shading);
        if let Some(touched) = &mesh.touched {
            pass.set_index_buffer(touched.triangles.slice(..), wgpu::IndexFormat::Uint32);
            self.draw_fills(pass, bindings, mesh, &touched.draws, heat_map, shading);
        }
        if wireframe {
            let edges = std::iter::once((&mesh.edges, mesh.num_edge_indices)).chain(
                mesh.touched
                    .as_ref()
                    .map(|t| (&t.edges, t.num_edge_indices)),
            );
            for (buffer, num_indices) in edges.filter(|&(_, n)| n > 0) {
                pass.set_bind_group(0, &bindings.bind_group, &[0]);
                pass.set_pipeline(&self.wire);
                pass.set_vertex_buffer(0, mesh.positions.slice(..));
                pass.set_index_buffer(buffer.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..num_indices, 0, 0..1);
            }
        }
    }

    /// The fill `draws` of `mesh` from the index buffer bound.
    fn draw_fills(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        bindings: &ViewBindings,
        mesh: &GpuMesh,
        draws: &[Draw],
        heat_map: bool,
        shading: Shading,
    ) {
        for draw in draws {
            let slot = draw.surface % MAX_SURFACES as u32;
            pass.set_bind_group(0, &bindings.bind_group, &[slot * self.surface_stride]);
            let key = Self::key(mesh, draw, heat_map, shading);
            let pipeline = match self.pipeline(key) {
                Some(p) => p,
                None if key.masked => continue,
                None => &self.fill[0][usize::from(draw.culled)],
            };
            if key.kind == Kind::Textured {
                let Some(texture) = mesh.texture_of(draw.surface) else {
                    continue;
                };
                pass.set_bind_group(1, texture, &[]);
            }
            pass.set_pipeline(pipeline);
            Self::bind_streams(pass, mesh, key);
            pass.draw_indexed(draw.indices.clone(), 0, 0..1);
        }
    }
}

impl GpuMesh {
    /// The draws of the index buffer, then the touched ones.
    fn all_draws(&self) -> impl Iterator<Item = &Draw> {
        let touched = self.touched.iter().flat_map(|t| &t.draws);
        self.draws.iter().chain(touched)
    }

    /// The bind group of `surface`'s texture, if it draws one.
    fn texture_of(&self, surface: u32) -> Option<&wgpu::BindGroup> {
        self.uvs.as_ref()?;
        self.surface_textures.get(surface as usize)?.as_ref()
    }

    /// The copies (as a range of `copies`) of world vertices `first..end`.
    fn copies_of(&self, first: u32, end: u32) -> Range<usize> {
        self.copies.partition_point(|&v| v < first)..self.copies.partition_point(|&v| v < end)
    }

    /// Writes `values` (of world vertices from `first`) into `buffer`, `size` bytes each, and
    /// the same values into the copies of those vertices.
    fn write_vertex_values<T: bytemuck::Pod>(
        &self,
        queue: &wgpu::Queue,
        buffer: &wgpu::Buffer,
        first: u32,
        values: &[T],
    ) {
        let size = size_of::<T>() as u64;
        queue.write_buffer(
            buffer,
            u64::from(first) * size,
            bytemuck::cast_slice(values),
        );
        let end = first + values.len() as u32;
        let copies = self.copies_of(first, end);
        if !copies.is_empty() {
            let gathered: Vec<T> = self.copies[copies.clone()]
                .iter()
                .map(|&v| values[(v - first) as usize])
                .collect();
            let at = (self.num_vertices + copies.start) as u64 * size;
            queue.write_buffer(buffer, at, bytemuck::cast_slice(&gathered));
        }
    }

    /// Rewrites the positions and normals of the vertices in `runs` (same topology), and of
    /// their copies.
    pub fn write_runs(&self, queue: &wgpu::Queue, runs: &[VertexRun]) {
        for run in runs {
            let end = run.first as usize + run.positions.len();
            if end > self.num_vertices || run.normals.len() != run.positions.len() {
                continue;
            }
            self.write_vertex_values(queue, &self.positions, run.first, &run.positions);
            self.write_vertex_values(queue, &self.normals, run.first, &run.normals);
        }
    }

    /// Writes mask values of world vertex runs; the first makes the mesh masked (every other
    /// vertex 0), which the draws then pay for until [`Self::clear_mask`].
    pub fn write_mask(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, runs: &[MaskRun]) {
        let buffer = self.mask.take().unwrap_or_else(|| {
            // wgpu zero-initialises a new buffer
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("kelvin mask"),
                size: ((self.num_vertices + self.copies.len()) as u64 * 4).max(16),
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        });
        for run in runs {
            if run.first as usize + run.values.len() <= self.num_vertices {
                self.write_vertex_values(queue, &buffer, run.first, &run.values);
            }
        }
        self.mask = Some(buffer);
    }

    /// Drops the mask: the draws are unmasked again, at no extra cost.
    pub fn clear_mask(&mut self) {
        self.mask = None;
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
        if self.seams.is_empty() {
            queue.write_buffer(&self.triangles, 0, bytemuck::cast_slice(triangles));
        } else {
            self.laid_out = triangles.to_vec();
            let written = if self.on_copies {
                self.seams.apply(triangles)
            } else {
                std::borrow::Cow::Borrowed(triangles)
            };
            queue.write_buffer(&self.triangles, 0, bytemuck::cast_slice(&written));
        }
        self.draws = draws.to_vec();
    }

    /// Replaces the touched draws (see [`TouchedDraws`]; none when it holds no triangle).
    /// Their buffers are made anew, the size of what they hold.
    pub fn write_touched(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        touched: TouchedDraws,
    ) {
        let fits = |d: &Draw| d.indices.end as usize <= touched.triangles.len() * 3;
        if touched.triangles.is_empty() || !touched.draws.iter().all(fits) {
            self.touched = None;
            return;
        }
        let buffer = |label: &str, bytes: &[u8]| {
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (bytes.len() as u64).max(16),
                usage: wgpu::BufferUsages::INDEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            if !bytes.is_empty() {
                queue.write_buffer(&buffer, 0, bytes);
            }
            buffer
        };
        let written = if self.on_copies {
            self.seams.apply(&touched.triangles)
        } else {
            std::borrow::Cow::Borrowed(touched.triangles.as_slice())
        };
        let triangles = buffer("kelvin touched triangles", bytemuck::cast_slice(&written));
        drop(written);
        let edges = buffer("kelvin touched edges", bytemuck::cast_slice(&touched.edges));
        self.touched = Some(TouchedBuffers {
            triangles,
            draws: touched.draws,
            laid_out: if self.seams.is_empty() {
                Vec::new()
            } else {
                touched.triangles
            },
            edges,
            num_edge_indices: (touched.edges.len() * 2) as u32,
        });
    }

    /// Puts the seam corners on their copies (`on`, to draw a texture) or back on the world
    /// vertices; nothing to do where there are no seams or nothing changes.
    pub fn use_seam_copies(&mut self, queue: &wgpu::Queue, on: bool) {
        if self.seams.is_empty() || self.on_copies == on {
            return;
        }
        for (buffer, laid_out) in std::iter::once((&self.triangles, &self.laid_out))
            .chain(self.touched.as_ref().map(|t| (&t.triangles, &t.laid_out)))
        {
            let written = if on {
                self.seams.apply(laid_out)
            } else {
                std::borrow::Cow::Borrowed(laid_out.as_slice())
            };
            queue.write_buffer(buffer, 0, bytemuck::cast_slice(&written));
        }
        self.on_copies = on;
    }
}

/// Triangles laid out in world vertices (by [`super::order`] and [`super::facing`], which know
/// nothing of texture seams), put onto the GPU vertices that carry each corner's texture
/// coordinate.
#[derive(Debug, Clone, Default)]
pub struct SeamRemap {
    /// Triangles with a corner on a copy, by their sorted world vertices: (world, GPU) vertex
    /// of each corner.
    map: HashMap<[u32; 3], [(u32, u32); 3]>,
    /// World vertices with copies.
    has_copies: Vec<bool>,
}

impl SeamRemap {
    /// Whether no triangle has a corner on a copy.
    pub fn is_empty(&self) -> bool {
        self.map.is_empty()
    }

    /// The remapping of `uvs`.
    pub fn new(uvs: &WorldUvs) -> Self {
        let mut map = HashMap::with_capacity(uvs.remapped.len());
        let mut has_copies = vec![false; uvs.num_world()];
        for corners in &uvs.remapped {
            let mut key = corners.map(|c| c.0);
            key.sort_unstable();
            map.entry(key).or_insert(*corners);
            for &(w, g) in corners {
                if w != g
                    && let Some(flag) = has_copies.get_mut(w as usize)
                {
                    *flag = true;
                }
            }
        }
        Self { map, has_copies }
    }

    /// `triangles` with each corner on its GPU vertex, in the same order and winding (a
    /// triangle flipped or reordered by the layout is found by its vertices). Borrowed as they
    /// are where there are no seams. One thread: on the built-in Spot (1,735 copies, 4,059
    /// seam triangles) all 213k triangles take about 0.9 ms, where rayon took 2 ms on a busy
    /// two-core machine; it runs with every new triangle order (each new eye) while a texture
    /// is drawn.
    pub fn apply<'a>(&self, triangles: &'a [[u32; 3]]) -> std::borrow::Cow<'a, [[u32; 3]]> {
        if self.map.is_empty() {
            return std::borrow::Cow::Borrowed(triangles);
        }
        let seam = |v: u32| self.has_copies.get(v as usize).copied().unwrap_or(false);
        let one = |t: [u32; 3]| {
            if !t.iter().any(|&v| seam(v)) {
                return t;
            }
            let mut key = t;
            key.sort_unstable();
            let Some(corners) = self.map.get(&key) else {
                return t;
            };
            t.map(|v| corners.iter().find(|c| c.0 == v).map_or(v, |c| c.1))
        };
        std::borrow::Cow::Owned(triangles.iter().map(|&t| one(t)).collect())
    }
}

/// The world mesh's triangles (as indices into `triangles`) grouped by surface, and each
/// surface's range of that order. Within a surface the triangles follow a Morton curve through
/// their centres, so consecutive triangles share vertices: software rasterisers (llvmpipe) then
/// find them in their vertex cache instead of shading each vertex about six times.
pub fn group_by_surface(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    triangle_surface: &PerTriangle,
) -> (Vec<u32>, Vec<(u32, Range<usize>)>) {
    let centre = |t: &[u32; 3]| {
        t.iter()
            .map(|&v| positions.get(v as usize).copied().unwrap_or(Vec3::NAN))
            .sum::<Vec3>()
            / 3.0
    };
    let morton = morton::codes(triangles.iter().map(centre));
    let surfaces = triangle_surface.iter().chain(std::iter::repeat(0));
    let mut keyed: Vec<(u32, u32, u32)> = (0..triangles.len())
        .zip(surfaces)
        .map(|(t, s)| (s, morton[t], t as u32))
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
        let (order, surfaces) =
            group_by_surface(&positions, &tris, &[1, 0, 1, 7].into_iter().collect());
        assert_eq!(order, [1, 2, 0, 3]);
        assert_eq!(surfaces, [(0, 0..1), (1, 1..3), (7, 3..4)]);
    }

    #[test]
    fn laid_out_triangles_find_their_seam_copies_whatever_their_order_and_winding() {
        // vertex 2 has a copy (GPU vertex 5) in the second triangle
        let tris = [[0, 1, 2], [1, 3, 2], [2, 3, 4]];
        let a = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        let b = [[1.0, 0.0], [1.0, 1.0], [0.5, 1.0]];
        let uvs = crate::document::texture::world_uvs(5, &tris, &[Some(a), Some(b), None]);
        let seams = SeamRemap::new(&uvs);
        // reordered, the second flipped (as order.rs flips inward components)
        let laid_out = [[2, 3, 4], [1, 2, 3], [0, 1, 2]];
        assert_eq!(&*seams.apply(&laid_out), [[2, 3, 4], [1, 5, 3], [0, 1, 2]]);
        let none = SeamRemap::default();
        assert!(matches!(
            none.apply(&laid_out),
            std::borrow::Cow::Borrowed(_)
        ));
    }

    #[test]
    fn sampler_modes_map_to_wgpu() {
        let d = sampler_descriptor(&Sampler {
            wrap_u: Wrap::Mirror,
            wrap_v: Wrap::Clamp,
            mag: Filter::Nearest,
            min: Filter::Linear,
            mipmap: None,
        });
        assert_eq!(d.address_mode_u, wgpu::AddressMode::MirrorRepeat);
        assert_eq!(d.address_mode_v, wgpu::AddressMode::ClampToEdge);
        assert_eq!(d.mag_filter, wgpu::FilterMode::Nearest);
        assert_eq!(d.min_filter, wgpu::FilterMode::Linear);
        assert_eq!(d.lod_max_clamp, 0.0, "no mipmaps: level 0 only");
        let d = sampler_descriptor(&Sampler::default());
        assert_eq!(d.address_mode_u, wgpu::AddressMode::Repeat);
        assert_eq!(d.mipmap_filter, wgpu::MipmapFilterMode::Linear);
        assert!(d.lod_max_clamp > 10.0);
    }

    #[test]
    fn edges_are_listed_once() {
        let edges = unique_edges(&[[0, 1, 2], [2, 1, 3]]);
        assert_eq!(edges, [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]);
    }
}
