//! Figures drawn without a window: brushes side by side, each panel the viewport's mesh pass
//! (the heat map of how far each point moved, on one scale for all), then labels and a colour
//! bar painted by egui and rendered through egui-wgpu into the same device, read back as an
//! RGBA image. Text comes from the fonts egui ships; nothing depends on the system's fonts.

use super::heat::{heat_albedo, srgb_byte};
use super::{
    MeshData, MeshUpload, Shading, Uniforms, UploadQueue, ViewportCallback, ViewportResources,
    render_into, texture_2d,
};
use crate::ui::camera::OrbitCamera;
use anyhow::{Context as _, Result, bail};
use egui_wgpu::wgpu;
use image::RgbaImage;

/// Height of the label band above each panel's view, pixels.
pub const LABEL_BAND: f32 = 40.0;
/// Height of the colour bar band at the bottom, pixels.
pub const COLORBAR_BAND: f32 = 70.0;
/// Height of the caption band at the bottom when there is no colour bar.
pub const CAPTION_BAND: f32 = 26.0;
/// Space between panels.
const GAP: f32 = 6.0;

/// One brush's panel.
#[derive(Debug, Clone)]
pub struct Panel {
    /// The brush's name, large.
    pub label: String,
    /// A line under it (its slope and tip), small.
    pub detail: String,
    /// The deformed mesh, its rest positions as loaded.
    pub mesh: MeshData,
}

/// What a figure shows.
#[derive(Debug, Clone)]
pub struct FigureSpec {
    /// The whole image, pixels.
    pub size: [u32; 2],
    /// The panels, in reading order.
    pub panels: Vec<Panel>,
    /// The displacement shown as full heat (world units): one scale for every panel.
    pub heat_scale: f32,
    /// One camera for every panel.
    pub camera: OrbitCamera,
    /// Draw a colour bar of the scale in world units.
    pub colorbar: bool,
    /// The line under the panels (the grab, ν, ε).
    pub caption: String,
}

/// Where everything goes, in pixels: `[x, y, width, height]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Each panel's cell: its label band on top, its view below.
    pub cells: Vec<[f32; 4]>,
    /// The band at the bottom: colour bar (or caption only) and caption.
    pub footer: [f32; 4],
}

impl Layout {
    /// Up to three panels in a row, four as 2×2, more in rows of ⌈n/2⌉ (six: 3×2, as the
    /// paper's Figure 11); cells of whole pixels.
    pub fn new(num_panels: usize, size: [u32; 2], colorbar: bool) -> Self {
        let n = num_panels.max(1);
        let cols = match n {
            1..=3 => n,
            4 => 2,
            _ => n.div_ceil(2).min(4).max(n.div_ceil(4)),
        };
        let rows = n.div_ceil(cols);
        let [w, h] = size.map(|s| s as f32);
        let footer_h = if colorbar {
            COLORBAR_BAND
        } else {
            CAPTION_BAND
        };
        let grid_h = (h - footer_h).max(1.0);
        let cell_w = ((w - GAP * (cols as f32 + 1.0)) / cols as f32)
            .floor()
            .max(1.0);
        let cell_h = ((grid_h - GAP * (rows as f32 + 1.0)) / rows as f32)
            .floor()
            .max(1.0);
        let cells = (0..num_panels)
            .map(|i| {
                let (r, c) = ((i / cols) as f32, (i % cols) as f32);
                [
                    GAP + c * (cell_w + GAP),
                    GAP + r * (cell_h + GAP),
                    cell_w,
                    cell_h,
                ]
            })
            .collect();
        Self {
            cells,
            footer: [0.0, grid_h, w, footer_h],
        }
    }

    /// The 3D view of cell `i`: the cell below its label band, in whole pixels.
    pub fn view(&self, i: usize) -> Option<[u32; 4]> {
        let [x, y, w, h] = *self.cells.get(i)?;
        Some([
            x as u32,
            (y + LABEL_BAND) as u32,
            w as u32,
            (h - LABEL_BAND).max(1.0) as u32,
        ])
    }
}

/// A device without a window (lavapipe where there is no GPU), with egui's renderer set up
/// for predictable output.
pub fn headless_render_state() -> Result<egui_wgpu::RenderState> {
    let config = egui_wgpu::WgpuConfiguration::default();
    let instance = pollster::block_on(config.wgpu_setup.new_instance());
    let render_state = pollster::block_on(egui_wgpu::RenderState::create(
        &config,
        &instance,
        None,
        egui_wgpu::RendererOptions::PREDICTABLE,
    ))
    .context("no wgpu adapter to render with (apt-get install mesa-vulkan-drivers)")?;
    Ok(render_state)
}

/// Copies `texture` (RGBA or BGRA, 8 bits) back into memory.
pub fn read_back(rs: &egui_wgpu::RenderState, texture: &wgpu::Texture) -> Result<RgbaImage> {
    let (w, h) = (texture.width(), texture.height());
    let unpadded = w as usize * 4;
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT as usize;
    let padded = unpadded.div_ceil(align) * align;
    let buffer = rs.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("kelvin figure read-back"),
        size: (padded * h as usize) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut encoder = rs
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("kelvin figure read-back"),
        });
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded as u32),
                rows_per_image: None,
            },
        },
        wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
    );
    rs.queue.submit([encoder.finish()]);
    let slice = buffer.slice(..);
    let (sender, receiver) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| drop(sender.send(r)));
    rs.device
        .poll(wgpu::PollType::wait_indefinitely())
        .context("waiting for the GPU")?;
    receiver
        .recv()
        .context("the read-back was dropped")?
        .context("mapping the read-back")?;
    let bgra = matches!(
        texture.format(),
        wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
    );
    let mut data = Vec::with_capacity(unpadded * h as usize);
    {
        let mapped = slice
            .get_mapped_range()
            .context("reading the mapped read-back")?;
        for row in mapped.chunks_exact(padded) {
            for px in row[..unpadded].chunks_exact(4) {
                if bgra {
                    data.extend_from_slice(&[px[2], px[1], px[0], px[3]]);
                } else {
                    data.extend_from_slice(px);
                }
            }
        }
    }
    buffer.unmap();
    RgbaImage::from_raw(w, h, data).context("read-back size")
}

/// One panel's view: the viewport's mesh pass with the heat map, copied into a texture and
/// read back.
fn render_view(
    rs: &egui_wgpu::RenderState,
    mesh: &MeshData,
    camera: &OrbitCamera,
    heat_scale: f32,
    size: [u32; 2],
) -> Result<RgbaImage> {
    let target = texture_2d(
        &rs.device,
        "kelvin figure panel",
        size,
        rs.target_format,
        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        &[],
    );
    let view = target.create_view(&wgpu::TextureViewDescriptor::default());
    let uploads = UploadQueue::default();
    uploads.push(MeshUpload::Full(mesh.clone()));
    let aspect = size[0] as f32 / size[1].max(1) as f32;
    let callback = ViewportCallback {
        uniforms: Uniforms::new(
            camera.clip_from_view(aspect),
            camera.view_from_world(),
            size,
            heat_scale,
        ),
        uploads,
        size_px: size,
        wireframe: false,
        shading: Shading::Material,
        pre_rendered: false,
        slot: 0,
    };
    if !render_into(rs, &callback, &view) {
        bail!("the viewport's resources are missing");
    }
    read_back(rs, &target)
}

/// Renders `spec` into an image of `spec.size` pixels.
pub fn render_figure(rs: &egui_wgpu::RenderState, spec: &FigureSpec) -> Result<RgbaImage> {
    let layout = Layout::new(spec.panels.len(), spec.size, spec.colorbar);
    ViewportResources::install(rs);
    let ctx = egui::Context::default();
    ctx.set_visuals(egui::Visuals::light());
    let mut textures = Vec::new();
    for (i, panel) in spec.panels.iter().enumerate() {
        let Some([_, _, w, h]) = layout.view(i) else {
            continue;
        };
        let image = render_view(rs, &panel.mesh, &spec.camera, spec.heat_scale, [w, h])?;
        let color =
            egui::ColorImage::from_rgba_unmultiplied([w as usize, h as usize], image.as_raw());
        textures.push(ctx.load_texture(format!("panel {i}"), color, egui::TextureOptions::NEAREST));
    }
    let base = spec
        .panels
        .first()
        .and_then(|p| p.mesh.surface_colors.first())
        .map_or([0.5; 3], |c| [c[0], c[1], c[2]]);
    paint(rs, &ctx, spec.size, |ui| {
        draw_overlay(ui.painter(), spec, &layout, &textures, base);
    })
}

/// Writes `text` anchored at `at`, `size` points tall or smaller so that it fits `max_width`.
fn fitted_text(
    painter: &egui::Painter,
    at: egui::Pos2,
    anchor: egui::Align2,
    text: &str,
    size: f32,
    max_width: f32,
    color: egui::Color32,
) {
    let font = egui::FontId::proportional(size);
    let width = painter
        .layout_no_wrap(text.to_string(), font.clone(), color)
        .size()
        .x;
    let font = if width > max_width && width > 0.0 {
        egui::FontId::proportional((size * max_width / width).floor().max(6.0))
    } else {
        font
    };
    painter.text(at, anchor, text, font, color);
}

/// The heat map's colour bar in `bar`: the ramp over a surface of colour `base` (linear),
/// from no motion to `heat_scale` world units, with five ticks labelled in world units under
/// it and its title on the left, in `ink` (outline and ticks in `grey`). The `figure` command
/// and the window's compare mode draw the same bar.
pub fn paint_colorbar(
    painter: &egui::Painter,
    bar: egui::Rect,
    heat_scale: f32,
    base: [f32; 3],
    ink: egui::Color32,
    grey: egui::Color32,
) {
    use egui::{Align2, Color32, FontId, Rect, pos2};
    let steps = bar.width().max(1.0) as usize;
    for k in 0..steps {
        let t = (k as f32 + 0.5) / steps as f32;
        let [r, g, b] = heat_albedo(t, base).map(srgb_byte);
        let x = bar.left() + k as f32;
        painter.rect_filled(
            Rect::from_min_max(pos2(x, bar.top()), pos2(x + 1.0, bar.bottom())),
            0,
            Color32::from_rgb(r, g, b),
        );
    }
    painter.rect_stroke(bar, 0, (1.0, grey), egui::StrokeKind::Outside);
    for k in 0..=4 {
        let t = k as f32 / 4.0;
        let x = bar.left() + t * bar.width();
        painter.line_segment(
            [pos2(x, bar.bottom()), pos2(x, bar.bottom() + 4.0)],
            (1.0, grey),
        );
        painter.text(
            pos2(x, bar.bottom() + 5.0),
            Align2::CENTER_TOP,
            crate::compare::quantities::short(f64::from(t * heat_scale)),
            FontId::proportional(12.0),
            ink,
        );
    }
    painter.text(
        pos2(bar.left() - 10.0, bar.center().y),
        Align2::RIGHT_CENTER,
        "|u|, world units",
        FontId::proportional(13.0),
        ink,
    );
}

/// Labels, panel images, colour bar and caption.
fn draw_overlay(
    painter: &egui::Painter,
    spec: &FigureSpec,
    layout: &Layout,
    textures: &[egui::TextureHandle],
    base: [f32; 3],
) {
    use egui::{Align2, Color32, Rect, pos2, vec2};
    let rect = |[x, y, w, h]: [f32; 4]| Rect::from_min_size(pos2(x, y), vec2(w, h));
    let [w, h] = spec.size.map(|s| s as f32);
    painter.rect_filled(
        Rect::from_min_size(pos2(0.0, 0.0), vec2(w, h)),
        0,
        Color32::WHITE,
    );
    let ink = Color32::from_gray(20);
    let grey = Color32::from_gray(90);
    for (i, (panel, cell)) in spec.panels.iter().zip(&layout.cells).enumerate() {
        let cell = rect(*cell);
        let room = cell.width() - 8.0;
        let top = pos2(cell.center().x, cell.top() + 3.0);
        fitted_text(
            painter,
            top,
            Align2::CENTER_TOP,
            &panel.label,
            18.0,
            room,
            ink,
        );
        let under = pos2(cell.center().x, cell.top() + 24.0);
        fitted_text(
            painter,
            under,
            Align2::CENTER_TOP,
            &panel.detail,
            12.0,
            room,
            grey,
        );
        if let (Some(tex), Some([x, y, vw, vh])) = (textures.get(i), layout.view(i)) {
            let view = Rect::from_min_size(pos2(x as f32, y as f32), vec2(vw as f32, vh as f32));
            painter.image(
                tex.id(),
                view,
                Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0)),
                Color32::WHITE,
            );
        }
    }
    let footer = rect(layout.footer);
    if spec.colorbar {
        let bar = Rect::from_center_size(
            pos2(footer.center().x, footer.top() + 16.0),
            vec2((footer.width() * 0.6).round(), 14.0),
        );
        paint_colorbar(painter, bar, spec.heat_scale, base, ink, grey);
    }
    fitted_text(
        painter,
        pos2(footer.center().x, footer.bottom() - 4.0),
        Align2::CENTER_BOTTOM,
        &spec.caption,
        13.0,
        footer.width() - 12.0,
        grey,
    );
}

/// The PNG file of `image`.
pub fn png_bytes(image: &RgbaImage) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut bytes),
        image.as_raw(),
        image.width(),
        image.height(),
        image::ExtendedColorType::Rgba8,
    )
    .context("encoding the PNG")?;
    Ok(bytes)
}

/// Runs one egui pass of `draw` on a `size` canvas (1 point = 1 pixel) and renders it: any
/// widgets, or shapes on `ui.painter()`.
pub fn paint(
    rs: &egui_wgpu::RenderState,
    ctx: &egui::Context,
    size: [u32; 2],
    mut draw: impl FnMut(&mut egui::Ui),
) -> Result<RgbaImage> {
    let [w, h] = size.map(|s| s.max(1));
    let input = egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(w as f32, h as f32),
        )),
        ..Default::default()
    };
    // two passes: widgets that size themselves from the previous pass (a plot's axes) settle
    let mut delta = egui::TexturesDelta::default();
    let mut shapes = Vec::new();
    for _ in 0..2 {
        let mut output = ctx.run_ui(input.clone(), |ui| draw(ui));
        delta.append(std::mem::take(&mut output.textures_delta));
        shapes = output.shapes;
    }
    let screen = egui_wgpu::ScreenDescriptor {
        size_in_pixels: [w, h],
        pixels_per_point: 1.0,
    };
    let primitives = ctx.tessellate(shapes, 1.0);
    let target = texture_2d(
        &rs.device,
        "kelvin figure",
        [w, h],
        rs.target_format,
        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        &[],
    );
    let view = target.create_view(&wgpu::TextureViewDescriptor::default());
    {
        let mut renderer = rs.renderer.write();
        // the order of a texture's updates matters; of different textures, it does not
        #[allow(clippy::iter_over_hash_type)]
        for (id, images) in delta.set.drain() {
            for image in images {
                renderer.update_texture(&rs.device, &rs.queue, id, &image);
            }
        }
        let mut encoder = rs
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("kelvin figure"),
            });
        let buffers =
            renderer.update_buffers(&rs.device, &rs.queue, &mut encoder, &primitives, &screen);
        {
            let mut pass =
                super::colour_pass(&mut encoder, "kelvin figure", &view, wgpu::Color::WHITE);
            renderer.render(&mut pass, &primitives, &screen);
        }
        rs.queue
            .submit(buffers.into_iter().chain([encoder.finish()]));
        for id in delta.free.drain() {
            renderer.free_texture(&id);
        }
    }
    read_back(rs, &target)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn six_panels_are_three_by_two_and_stay_inside() {
        let l = Layout::new(6, [1200, 760], true);
        assert_eq!(l.cells.len(), 6);
        let xs: std::collections::BTreeSet<u32> = l.cells.iter().map(|c| c[0] as u32).collect();
        let ys: std::collections::BTreeSet<u32> = l.cells.iter().map(|c| c[1] as u32).collect();
        assert_eq!((xs.len(), ys.len()), (3, 2));
        for (i, c) in l.cells.iter().enumerate() {
            assert!(
                c[0] + c[2] <= 1200.0 && c[1] + c[3] <= l.footer[1],
                "{i}: {c:?}"
            );
            let [x, y, w, h] = l.view(i).unwrap();
            assert!(w > 300 && h > 200, "{w}×{h}");
            assert!(x + w <= 1200 && (y + h) as f32 <= l.footer[1]);
        }
        assert_eq!(Layout::new(4, [800, 800], false).cells[2][0], GAP);
        assert_eq!(Layout::new(3, [900, 300], false).cells[2][1], GAP);
        assert_eq!(Layout::new(8, [1600, 800], false).cells[3][1], GAP, "4 × 2");
    }
}
