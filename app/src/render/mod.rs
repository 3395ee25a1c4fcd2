//! The wgpu side of the viewport. No widgets here. GPU objects are built once and kept in
//! egui-wgpu's callback resources; each frame hands over a small [`ViewportCallback`] (as
//! egui's `custom3d_wgpu` demo does). The mesh is drawn into an offscreen target in `prepare`
//! and copied into egui's pass in `paint` (see [`offscreen`]).
//!
//! Positions and normals live in their own vertex buffers, so a stroke re-uploads only the runs
//! of vertices it rewrote ([`MeshUpload::Runs`]).

pub mod backdrop;
pub mod blit;
pub mod facing;
pub mod figure;
pub mod heat;
pub mod mesh;
pub mod offscreen;
pub mod order;
pub mod panel_cache;
pub mod touched;

use crate::document::Geometry;
use crate::document::shared::SharedArray;
use crate::document::texture::{Appearance, WorldUvs, world_uvs};
use egui_wgpu::wgpu;
use glam::{Mat4, Vec3};
use mesh::{GpuMesh, MeshPipelines, ViewBindings};
use offscreen::Offscreen;
use order::{Draw, TriangleOrder};
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::sync::{Arc, Mutex};

/// WGSL source of the mesh shader.
pub const SHADER: &str = include_str!("shader.wgsl");
/// WGSL source of the blit shader.
pub const BLIT_SHADER: &str = include_str!("blit.wgsl");
/// WGSL source of the panel backdrop shader.
pub const FILL_SHADER: &str = include_str!("fill.wgsl");

/// Depth format of the offscreen target.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The viewport's background (linear RGB).
pub const BACKGROUND: [f64; 3] = [0.012, 0.013, 0.016];

/// How far towards the eye the wireframe is drawn, as a fraction of the distance: about a
/// pixel's footprint at the default zoom. A fixed offset in clip space instead (as before)
/// pulled the lines a fifth of the camera distance forwards with this camera's near plane,
/// through thin parts of the mesh, so hidden edges showed.
pub const WIRE_PULL: f32 = 1e-3;

/// The shader's uniform block.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Uniforms {
    /// World → clip.
    pub clip_from_world: [[f32; 4]; 4],
    /// World → view (for view-space shading).
    pub view_from_world: [[f32; 4]; 4],
    /// Maps a framebuffer pixel (x, y) to its view-space ray (x·[0] + [1], y·[2] + [3], −1),
    /// so the fragment stage needs no interpolated position.
    pub view_ray: [f32; 4],
    /// World distance shown as full heat; 0 turns the heat map off.
    pub heat_scale: f32,
    /// Opacity of the wireframe lines (set in `prepare`, for the target's blending).
    pub wire_alpha: f32,
    /// Added to a wireframe vertex's clip z: the depth of the point [`WIRE_PULL`] of the way
    /// towards the eye, so the lines win against their own triangles and no farther.
    pub wire_depth_offset: f32,
    /// Padding to 16 bytes.
    pub pad: f32,
}

const _: () = assert!(size_of::<Uniforms>() == 160);

impl Uniforms {
    /// From the camera's symmetric perspective projection and view, the target's size in
    /// pixels, and the heat-map scale (0 = off).
    pub fn new(
        clip_from_view: Mat4,
        view_from_world: Mat4,
        size_px: [u32; 2],
        heat_scale: f32,
    ) -> Self {
        let (fx, fy) = (clip_from_view.x_axis.x, clip_from_view.y_axis.y);
        let [w, h] = size_px.map(|s| s.max(1) as f32);
        Self {
            clip_from_world: (clip_from_view * view_from_world).to_cols_array_2d(),
            view_from_world: view_from_world.to_cols_array_2d(),
            // ndc = (2x/w − 1, 1 − 2y/h); a view ray at z = −1 is (ndc.x/fx, ndc.y/fy)
            view_ray: [2.0 / (w * fx), -1.0 / fx, -2.0 / (h * fy), 1.0 / fy],
            heat_scale,
            wire_alpha: 0.0,
            // clip z = a·z + b with b the matrix's (3, 2) entry; at z·(1 − p) it is
            // a·z + b/(1 − p) after the division by w, so the offset is b·p/(1 − p)
            wire_depth_offset: clip_from_view.w_axis.z * WIRE_PULL / (1.0 - WIRE_PULL),
            pad: 0.0,
        }
    }
}

/// A built-in matcap: a light and material baked as a function of the view-space normal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Matcap {
    /// Warm matte clay.
    #[default]
    Clay,
    /// Red wax: light wrapped round, a wet highlight.
    RedWax,
    /// Chrome: a sky and ground reflected.
    Chrome,
    /// Soft white, low contrast.
    SoftWhite,
}

impl Matcap {
    /// Every matcap, in the menu's order.
    pub const ALL: [Matcap; 4] = [
        Matcap::Clay,
        Matcap::RedWax,
        Matcap::Chrome,
        Matcap::SoftWhite,
    ];

    /// The name shown.
    pub fn name(self) -> &'static str {
        match self {
            Matcap::Clay => "clay",
            Matcap::RedWax => "red wax",
            Matcap::Chrome => "chrome",
            Matcap::SoftWhite => "soft white",
        }
    }

    /// The shader's `MATCAP` constant.
    pub fn code(self) -> u32 {
        self as u32
    }
}

/// What colours the surfaces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Shading {
    /// The base-colour texture where a surface has one (times its colour factor), else the
    /// material colour.
    #[default]
    Texture,
    /// The material's colour factor only.
    Material,
    /// One matcap on every surface.
    Matcap(Matcap),
}

/// The textures of a mesh and its texture coordinates, for the GPU.
#[derive(Debug, Clone)]
pub struct MeshTextures {
    /// Per GPU vertex coordinates, and the world vertices copied at seams.
    pub uvs: WorldUvs,
    /// The images and which surface draws which.
    pub appearance: Arc<Appearance>,
}

/// Everything drawn of a mesh, laid out for the GPU.
#[derive(Debug, Clone)]
pub struct MeshData {
    /// World positions.
    pub positions: Vec<Vec3>,
    /// World normals.
    pub normals: Vec<Vec3>,
    /// World positions as loaded (the heat map's reference).
    pub rest: SharedArray<Vec3>,
    /// Triangles in draw order.
    pub triangles: Vec<[u32; 3]>,
    /// The draws covering `triangles`.
    pub draws: Vec<Draw>,
    /// Unique edges, for the wireframe.
    pub edges: Vec<[u32; 2]>,
    /// Linear RGBA per surface.
    pub surface_colors: Vec<[f32; 4]>,
    /// Textures, where some surface draws one (see [`MeshData::textured`]).
    pub textures: Option<Arc<MeshTextures>>,
    /// Per world vertex mask in [0, 1] (0 = unmasked), drawn darker; `None` when nothing is
    /// masked, which costs the draw nothing.
    pub mask: Option<Vec<f32>>,
}

impl MeshData {
    /// The world mesh of `g`, its triangles laid out by `order` with nothing touched yet.
    pub fn new(g: &Geometry, order: &TriangleOrder) -> Self {
        let (triangles, draws) = order.layout(&vec![false; g.world_positions.len()]);
        Self {
            positions: g.world_positions.to_vec(),
            normals: g.world_normals.clone(),
            rest: g.world_original(),
            edges: mesh::unique_edges(&g.world_triangles),
            triangles,
            draws,
            surface_colors: g.surfaces.iter().map(|s| s.base_color).collect(),
            textures: None,
            mask: None,
        }
    }

    /// With the textures of `appearance` (the document's, for this geometry): nothing
    /// changes where no surface draws a texture or the corners do not match the triangles.
    pub fn textured(mut self, g: &Geometry, appearance: &Arc<Appearance>) -> Self {
        if appearance.is_textured() && appearance.corners.len() == g.world_triangles.len() {
            let uvs = world_uvs(
                g.world_positions.len(),
                &g.world_triangles,
                &appearance.corners,
            );
            self.textures = Some(Arc::new(MeshTextures {
                uvs,
                appearance: Arc::clone(appearance),
            }));
        }
        self
    }
}

/// New mask values for consecutive world vertices from `first`.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskRun {
    /// First world vertex.
    pub first: u32,
    /// Its mask values in [0, 1].
    pub values: Vec<f32>,
}

/// New positions and normals for consecutive vertices from `first`.
#[derive(Debug, Clone)]
pub struct VertexRun {
    /// First world vertex.
    pub first: u32,
    /// Its positions.
    pub positions: Vec<Vec3>,
    /// Its normals.
    pub normals: Vec<Vec3>,
}

/// The triangles around what strokes may move since the mesh's triangles were laid out and
/// their back faces dropped, drawn two-sided after them from buffers of their own, so that a
/// stroke's press uploads what it reaches, not the mesh (see [`order::TriangleOrder::around`]).
/// A triangle in both is drawn twice, with the same vertices and pipeline, so the same depth
/// and colour: the second passes the `LessEqual` depth test, and paints what the first did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TouchedDraws {
    /// The triangles, in draws per surface.
    pub triangles: Vec<[u32; 3]>,
    /// Their draws, all two-sided.
    pub draws: Vec<Draw>,
    /// Their edges that the wireframe's own list lacks (see [`facing::edges_beside`]).
    pub edges: Vec<[u32; 2]>,
}

/// Mesh data to upload: all of it (a new mesh) or some vertices' positions and normals.
#[derive(Debug, Clone)]
pub enum MeshUpload {
    /// A new mesh.
    Full(MeshData),
    /// Same mesh, these vertices moved.
    Runs(Vec<VertexRun>),
    /// Triangles in a new order and draws (which are culled changed, or back faces were
    /// dropped: at most as many as the mesh has).
    Triangles(Vec<[u32; 3]>, Vec<Draw>),
    /// The wireframe's edges, some of the mesh's (see [`facing::edges_on`]).
    Edges(Vec<[u32; 2]>),
    /// Triangles drawn two-sided after the others, and their edges not drawn already: those
    /// a stroke may move since the triangles were laid out (empty: none).
    Touched(TouchedDraws),
    /// Mask values of some vertices (the first makes the mesh masked, the others zero).
    Mask(Vec<MaskRun>),
    /// No mask any more: the draws go back to the unmasked pipelines.
    ClearMask,
}

impl MeshUpload {
    /// The vertices of `g` in `runs`.
    pub fn runs(g: &Geometry, runs: &[Range<u32>]) -> Self {
        MeshUpload::Runs(
            runs.iter()
                .filter_map(|r| mesh::run_of(&g.world_positions, &g.world_normals, r.clone()))
                .collect(),
        )
    }

    /// Bytes this upload sends.
    pub fn num_bytes(&self) -> usize {
        match self {
            MeshUpload::Full(d) => (d.positions.len() * 3 + d.triangles.len() + d.edges.len()) * 12,
            MeshUpload::Runs(runs) => runs.iter().map(|r| r.positions.len() * 24).sum(),
            MeshUpload::Triangles(t, _) => t.len() * 12,
            MeshUpload::Edges(e) => e.len() * 8,
            MeshUpload::Touched(t) => t.triangles.len() * 12 + t.edges.len() * 8,
            MeshUpload::Mask(runs) => runs.iter().map(|r| r.values.len() * 4).sum(),
            MeshUpload::ClearMask => 0,
        }
    }
}

/// Long-lived GPU state, stored in the renderer's callback resources: the pipelines, and per
/// view (the window's viewport is view 0, compare panes take the next ones) its mesh, its
/// offscreen targets and its uniforms.
pub struct ViewportResources {
    pipelines: MeshPipelines,
    views: Vec<View>,
    target: wgpu::TextureFormat,
    srgb_view: bool,
    encode_srgb: bool,
}

/// One view's GPU state.
struct View {
    offscreen: Offscreen,
    mesh: Option<GpuMesh>,
    bindings: ViewBindings,
}

/// The most views drawn at once: the viewport and four compare panes, with room to spare.
pub const MAX_VIEWS: usize = 8;

impl ViewportResources {
    /// Builds the pipelines for a `target` colour format (see [`Offscreen::new`] for
    /// `srgb_view`).
    pub fn new(device: &wgpu::Device, target: wgpu::TextureFormat, srgb_view: bool) -> Self {
        let offscreen = Offscreen::new(device, target, srgb_view);
        let format = offscreen.render_format();
        let pipelines = MeshPipelines::new(device, format);
        let bindings = pipelines.bindings(device);
        Self {
            pipelines,
            views: vec![View {
                offscreen,
                mesh: None,
                bindings,
            }],
            target,
            srgb_view,
            encode_srgb: !format.is_srgb(),
        }
    }

    /// View `slot` (made on first use; `None` past [`MAX_VIEWS`]), with the pipelines.
    fn view_mut(
        &mut self,
        device: &wgpu::Device,
        slot: usize,
    ) -> Option<(&mut MeshPipelines, &mut View)> {
        if slot >= MAX_VIEWS {
            return None;
        }
        while self.views.len() <= slot {
            let offscreen = Offscreen::new(device, self.target, self.srgb_view);
            let bindings = self.pipelines.bindings(device);
            self.views.push(View {
                offscreen,
                mesh: None,
                bindings,
            });
        }
        let view = self.views.get_mut(slot)?;
        Some((&mut self.pipelines, view))
    }

    /// Registers the resources with an egui-wgpu render state (once, at start-up), with an
    /// sRGB view of the offscreen target where the adapter supports view formats.
    pub fn install(render_state: &egui_wgpu::RenderState) {
        let srgb_view = render_state
            .adapter
            .get_downlevel_capabilities()
            .flags
            .contains(wgpu::DownlevelFlags::VIEW_FORMATS);
        Self::install_with(render_state, srgb_view);
    }

    /// [`Self::install`] with the choice of `srgb_view` made by the caller (a test can take
    /// the path of a backend without view formats on any adapter).
    pub fn install_with(render_state: &egui_wgpu::RenderState, srgb_view: bool) {
        let resources = Self::new(&render_state.device, render_state.target_format, srgb_view);
        insert_resources(render_state, resources);
    }
}

/// A 2D texture of `size` pixels, one mip level, one sample.
pub fn texture_2d(
    device: &wgpu::Device,
    label: &str,
    size: [u32; 2],
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
    view_formats: &[wgpu::TextureFormat],
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats,
    })
}

/// A render pass into `view` alone (no depth), cleared to `clear` and stored.
pub fn colour_pass(
    encoder: &mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
    clear: wgpu::Color,
) -> wgpu::RenderPass<'static> {
    encoder
        .begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some(label),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(clear),
                    store: wgpu::StoreOp::Store,
                },
                depth_slice: None,
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        })
        .forget_lifetime()
}

/// Puts `resources` where egui-wgpu hands them to paint callbacks.
fn insert_resources<T: Send + Sync + 'static>(render_state: &egui_wgpu::RenderState, resources: T) {
    render_state
        .renderer
        .write()
        .callback_resources
        .insert(resources);
}

/// Mesh changes waiting for the GPU, in order. A queue, not a per-frame field: a frame whose
/// output is never rendered (egui_kittest renders only when asked) must not lose its upload.
#[derive(Debug, Clone, Default)]
pub struct UploadQueue(Arc<Mutex<Vec<MeshUpload>>>);

impl UploadQueue {
    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<MeshUpload>> {
        // a panic elsewhere cannot leave a half-written Vec push behind
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Queues `upload` (a whole new mesh supersedes everything queued before it).
    pub fn push(&self, upload: MeshUpload) {
        let mut queue = self.lock();
        if matches!(upload, MeshUpload::Full(_)) {
            queue.clear();
        }
        queue.push(upload);
    }

    /// Everything queued, oldest first.
    pub fn take(&self) -> Vec<MeshUpload> {
        std::mem::take(&mut *self.lock())
    }
}

/// One frame's draw: the camera, the viewport's size, and the queue of mesh changes.
pub struct ViewportCallback {
    /// Camera and settings.
    pub uniforms: Uniforms,
    /// Mesh changes to apply before drawing.
    pub uploads: UploadQueue,
    /// The viewport in physical pixels.
    pub size_px: [u32; 2],
    /// Draw the edges.
    pub wireframe: bool,
    /// What colours the surfaces.
    pub shading: Shading,
    /// [`render_now`] drew this frame already: `prepare` draws again only if something
    /// changed since (an upload, a new size).
    pub pre_rendered: bool,
    /// Which view's mesh and targets (0: the window's viewport; see [`ViewportResources`]).
    pub slot: usize,
}

impl ViewportCallback {
    /// Applies the queued uploads and draws the mesh into the offscreen target; false when
    /// there was nothing to draw into.
    fn render(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        res: &mut ViewportResources,
    ) -> bool {
        let encode_srgb = res.encode_srgb;
        let Some((pipelines, view)) = res.view_mut(device, self.slot) else {
            return false;
        };
        let uploads = self.uploads.take();
        if self.pre_rendered && uploads.is_empty() && view.offscreen.has_size(self.size_px) {
            return true;
        }
        for upload in uploads {
            match upload {
                MeshUpload::Full(data) => {
                    view.mesh = Some(pipelines.upload(device, queue, &view.bindings, &data));
                }
                MeshUpload::Runs(runs) => {
                    if let Some(mesh) = &view.mesh {
                        mesh.write_runs(queue, &runs);
                    }
                }
                MeshUpload::Triangles(triangles, draws) => {
                    if let Some(mesh) = &mut view.mesh {
                        mesh.write_triangles(queue, &triangles, &draws);
                    }
                }
                MeshUpload::Edges(edges) => {
                    if let Some(mesh) = &mut view.mesh {
                        mesh.write_edges(queue, &edges);
                    }
                }
                MeshUpload::Touched(touched) => {
                    if let Some(mesh) = &mut view.mesh {
                        mesh.write_touched(device, queue, touched);
                    }
                }
                MeshUpload::Mask(runs) => {
                    if let Some(mesh) = &mut view.mesh {
                        mesh.write_mask(device, queue, &runs);
                    }
                }
                MeshUpload::ClearMask => {
                    if let Some(mesh) = &mut view.mesh {
                        mesh.clear_mask();
                    }
                }
            }
        }
        let mut uniforms = self.uniforms;
        // an sRGB target blends in linear light, where the same lines need more opacity to
        // look as dark as gamma-space blending makes them
        uniforms.wire_alpha = if encode_srgb { 0.22 } else { 0.4 };
        view.bindings.write_uniforms(queue, &uniforms);
        view.offscreen.ensure(device, self.size_px);
        let heat_map = self.uniforms.heat_scale > 0.0;
        if let Some(mesh) = &mut view.mesh {
            mesh.use_seam_copies(queue, self.shading == Shading::Texture && !heat_map);
            pipelines.prepare(device, mesh, heat_map, self.shading);
        }
        let Some(mut pass) = view.offscreen.begin(encoder, background(encode_srgb)) else {
            return false;
        };
        if let Some(mesh) = &view.mesh {
            pipelines.draw(
                &mut pass,
                &view.bindings,
                mesh,
                heat_map,
                self.shading,
                self.wireframe,
            );
        }
        true
    }
}

/// Draws `callback`'s frame now and submits it on its own, ahead of egui's work for the frame
/// (see `Viewport::render_early`); false when the resources are not installed.
pub fn render_now(render_state: &egui_wgpu::RenderState, callback: &ViewportCallback) -> bool {
    submit(render_state, callback, None)
}

/// One frame of the viewport without egui: the mesh pass and its copy into `target` (a view
/// in the render state's target format, `size_px` of the callback), in one submission. The
/// renderer benchmark times this. False when the resources are not installed.
pub fn render_into(
    render_state: &egui_wgpu::RenderState,
    callback: &ViewportCallback,
    target: &wgpu::TextureView,
) -> bool {
    submit(render_state, callback, Some(target))
}

/// The mesh pass of `callback`, then its copy into `target` if one is given, in one
/// submission of its own.
fn submit(
    render_state: &egui_wgpu::RenderState,
    callback: &ViewportCallback,
    target: Option<&wgpu::TextureView>,
) -> bool {
    let mut renderer = render_state.renderer.write();
    let Some(res) = renderer.callback_resources.get_mut::<ViewportResources>() else {
        return false;
    };
    let (device, queue) = (&render_state.device, &render_state.queue);
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("kelvin viewport"),
    });
    let drawn = callback.render(device, queue, &mut encoder, res);
    if let (Some(target), Some(view)) = (target, res.views.get(callback.slot)) {
        let mut pass = colour_pass(&mut encoder, "kelvin frame", target, wgpu::Color::BLACK);
        view.offscreen.blit(&mut pass);
    }
    queue.submit([encoder.finish()]);
    drawn
}

fn background(encode_srgb: bool) -> wgpu::Color {
    let c = BACKGROUND.map(|c| {
        if encode_srgb {
            if c <= 0.003_130_8 {
                c * 12.92
            } else {
                1.055 * c.powf(1.0 / 2.4) - 0.055
            }
        } else {
            c
        }
    });
    wgpu::Color {
        r: c[0],
        g: c[1],
        b: c[2],
        a: 1.0,
    }
}

impl egui_wgpu::CallbackTrait for ViewportCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(res) = resources.get_mut::<ViewportResources>() {
            self.render(device, queue, encoder, res);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        if let Some(view) = resources
            .get::<ViewportResources>()
            .and_then(|res| res.views.get(self.slot))
        {
            view.offscreen.blit(pass);
        }
    }
}

#[cfg(test)]
mod tests {
    fn validate(source: &str) {
        let module = naga::front::wgsl::parse_str(source).expect("WGSL parses");
        let mut validator = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        );
        validator.validate(&module).expect("WGSL validates");
    }

    #[test]
    fn the_wireframe_is_drawn_at_the_depth_of_a_point_a_little_nearer() {
        let camera = crate::ui::camera::OrbitCamera::default();
        let (clip_from_view, view_from_world) =
            (camera.clip_from_view(1.5), camera.view_from_world());
        let u = super::Uniforms::new(clip_from_view, view_from_world, [800, 600], 0.0);
        for distance in [0.01, 0.5, 3.0, 40.0] {
            // a point straight ahead at this distance, and the one WIRE_PULL nearer
            let depth = |d: f32| {
                let clip = clip_from_view * glam::Vec4::new(0.0, 0.0, -d, 1.0);
                (clip.z, clip.w)
            };
            let (z, w) = depth(distance);
            let (z_near, w_near) = depth(distance * (1.0 - super::WIRE_PULL));
            let drawn = (z + u.wire_depth_offset) / w;
            let expected = z_near / w_near;
            assert!(
                (drawn - expected).abs() <= 1e-6 * expected.abs().max(1e-3),
                "at {distance}: {drawn} vs {expected}"
            );
            assert!(drawn < z / w, "nearer than the surface itself");
        }
    }

    #[test]
    fn the_shaders_are_valid_wgsl() {
        validate(super::SHADER);
        validate(super::BLIT_SHADER);
        validate(super::FILL_SHADER);
    }
}
