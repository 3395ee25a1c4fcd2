//! `kelvin-sculpt bench --render`: the renderer's share of a frame, without a window. The
//! viewport's mesh pass on the built-in mesh and its copy into a target, as the window draws
//! them, timed from encoding to the GPU being idle. Under llvmpipe this is the rasteriser's
//! work alone, free of egui and of the X server's present, so changes to the drawing can be
//! compared to a millisecond.

use crate::document::builtin;
use crate::render::facing::{drop_back_faces, edges_on};
use crate::render::order::TriangleOrder;
use crate::render::{
    MaskRun, Matcap, MeshData, MeshUpload, Shading, Uniforms, UploadQueue, ViewportCallback,
    ViewportResources, render_into, texture_2d,
};
use crate::ui::camera::OrbitCamera;
use anyhow::{Context, Result, bail};
use egui_wgpu::wgpu;
use std::io::Write;
use std::time::Instant;

/// The viewport of a 1280×800 window (the side panel and status bar taken off).
const SIZE: [u32; 2] = [980, 775];

/// One way of drawing the mesh.
struct Case {
    name: &'static str,
    heat_map: bool,
    wireframe: bool,
    /// Drop the back faces on the CPU, as the window does.
    drop_back_faces: bool,
    /// Texture, material colour or matcap.
    shading: Shading,
    /// With a mask on every vertex (the masked pipelines).
    masked: bool,
}

const PLAIN: Case = Case {
    name: "mesh",
    heat_map: false,
    wireframe: false,
    drop_back_faces: true,
    shading: Shading::Material,
    masked: false,
};

const CASES: [Case; 8] = [
    PLAIN,
    Case {
        name: "mesh, back faces culled by the GPU only",
        drop_back_faces: false,
        ..PLAIN
    },
    Case {
        name: "heat map",
        heat_map: true,
        ..PLAIN
    },
    Case {
        name: "wireframe",
        wireframe: true,
        ..PLAIN
    },
    Case {
        name: "textured",
        shading: Shading::Texture,
        ..PLAIN
    },
    Case {
        name: "matcap (clay)",
        shading: Shading::Matcap(Matcap::Clay),
        ..PLAIN
    },
    Case {
        name: "masked",
        masked: true,
        ..PLAIN
    },
    Case {
        name: "textured, masked",
        shading: Shading::Texture,
        masked: true,
        ..PLAIN
    },
];

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs the renderer benchmark, timing `frames` frames per case (after two untimed ones), and
/// prints a table.
pub fn run(frames: usize, out: &mut impl Write) -> Result<()> {
    let config = egui_wgpu::WgpuConfiguration::default();
    let instance = pollster::block_on(config.wgpu_setup.new_instance());
    let mut render_state = pollster::block_on(egui_wgpu::RenderState::create(
        &config,
        &instance,
        None,
        egui_wgpu::RendererOptions::default(),
    ))
    .context("no wgpu adapter to render with (apt-get install mesa-vulkan-drivers)")?;
    // the format of the window's swapchain under lavapipe on X11 (llvmpipe has fast paths
    // for some formats only); headless, egui-wgpu would pick Rgba8Unorm
    render_state.target_format = wgpu::TextureFormat::Bgra8Unorm;
    ViewportResources::install(&render_state);
    let document = builtin::spot()?;
    let g = &document.geometry;
    let (lo, hi) = g.bounds().context("the built-in mesh has no extent")?;
    let mut camera = OrbitCamera::default();
    camera.frame(lo, hi);
    let order = TriangleOrder::new(&g.world_positions, &g.world_triangles, &g.triangle_surface);
    let data = MeshData::new(g, &order).textured(g, &document.appearance);
    let target = texture_2d(
        &render_state.device,
        "kelvin bench target",
        SIZE,
        render_state.target_format,
        wgpu::TextureUsages::RENDER_ATTACHMENT,
        &[],
    )
    .create_view(&wgpu::TextureViewDescriptor::default());
    let info = render_state.adapter.get_info();
    writeln!(
        out,
        "{} ({:?}); built-in mesh, {} triangles, {}x{} px; median of {frames} frames",
        info.name,
        info.backend,
        g.world_triangles.len(),
        SIZE[0],
        SIZE[1]
    )?;
    writeln!(
        out,
        "{:<44} {:>10} {:>10} {:>10}",
        "case", "triangles", "edges", "ms"
    )?;
    let uploads = UploadQueue::default();
    uploads.push(MeshUpload::Full(data.clone()));
    for case in &CASES {
        let (triangles, draws) = if case.drop_back_faces {
            drop_back_faces(
                &data.positions,
                &data.triangles,
                &data.draws,
                camera.eye(),
                true,
            )
        } else {
            (data.triangles.clone(), data.draws.clone())
        };
        let drawn = triangles.len();
        // the window draws the edges that the kept triangles hold
        let edges = if case.drop_back_faces {
            edges_on(data.positions.len(), &triangles, &data.edges, true)
        } else {
            data.edges.clone()
        };
        let edges_drawn = if case.wireframe { edges.len() } else { 0 };
        uploads.push(MeshUpload::Triangles(triangles, draws));
        uploads.push(MeshUpload::Edges(edges));
        uploads.push(if case.masked {
            // a soft gradient along the mesh, so every vertex carries a value
            let values = (0..data.positions.len())
                .map(|v| (v % 1024) as f32 / 1023.0)
                .collect();
            MeshUpload::Mask(vec![MaskRun { first: 0, values }])
        } else {
            MeshUpload::ClearMask
        });
        let aspect = SIZE[0] as f32 / SIZE[1] as f32;
        // the heat map's scale is arbitrary here: the mesh has not moved, the cost is the same
        let heat_scale = if case.heat_map { 0.1 } else { 0.0 };
        let callback = ViewportCallback {
            uniforms: Uniforms::new(
                camera.clip_from_view(aspect),
                camera.view_from_world(),
                SIZE,
                heat_scale,
            ),
            uploads: uploads.clone(),
            size_px: SIZE,
            wireframe: case.wireframe,
            shading: case.shading,
            pre_rendered: false,
            slot: 0,
        };
        let mut times = Vec::with_capacity(frames);
        for frame in 0..frames + 2 {
            let start = Instant::now();
            if !render_into(&render_state, &callback, &target) {
                bail!("the viewport's resources are missing");
            }
            render_state
                .device
                .poll(wgpu::PollType::wait_indefinitely())
                .context("waiting for the GPU")?;
            if frame >= 2 {
                times.push(start.elapsed().as_secs_f64() * 1e3);
            }
        }
        writeln!(
            out,
            "{:<44} {drawn:>10} {edges_drawn:>10} {:>10.2}",
            case.name,
            median(times)
        )?;
    }
    Ok(())
}
