//! The canvas' exports: the warped grid as a flat OBJ mesh, and the warped image as a PNG.
//!
//! Both are written with [`write_atomic`]: a file is replaced whole or not at all, and never
//! overwritten unless the caller says so.

use super::{CANVAS_SIZE, Grid};
use crate::document::save::write_atomic;
use crate::document::{SaveError, SaveErrorKind};
use glam::DVec2;
use image::{Rgba, RgbaImage};
use std::fmt::Write as _;
use std::path::Path;

/// The warped grid as OBJ text: one `v x y 0` per vertex (y flipped to point up, so the
/// mesh reads upright in a y-up viewer and faces +z), one `vt` per vertex ((0, 0) at the
/// image's bottom left, as OBJ has it), and two triangles a cell.
pub fn obj_text(grid: &Grid) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Kelvin Sculpt 2D canvas: {} x {} vertices, canvas units ([-1, 1] square at rest)",
        grid.num_x(),
        grid.num_y()
    );
    for p in &grid.positions {
        let _ = writeln!(out, "v {} {} 0", p.x, -p.y);
    }
    for uv in grid.uvs() {
        let _ = writeln!(out, "vt {} {}", uv.x, 1.0 - uv.y);
    }
    for [a, b, c] in grid.triangles() {
        // flipping y reverses the winding: a, c, b is counter-clockwise seen from +z
        let (a, b, c) = (a + 1, b + 1, c + 1);
        let _ = writeln!(out, "f {a}/{a} {c}/{c} {b}/{b}");
    }
    out
}

/// Writes [`obj_text`] to `path`.
pub fn save_obj(grid: &Grid, path: &Path, overwrite: bool) -> Result<(), SaveError> {
    write_atomic(path, obj_text(grid).as_bytes(), overwrite)
}

/// A white image of `side_px` square with dark lines along the grid's rest cell boundaries:
/// the texture a canvas without an image shows and exports.
pub fn grid_texture(grid: &Grid, side_px: u32) -> RgbaImage {
    let side_px = side_px.max(2);
    let line = |x: u32, cells: usize| {
        let t = f64::from(x) / f64::from(side_px - 1) * cells as f64;
        let px_per_cell = f64::from(side_px) / cells as f64;
        (t - t.round()).abs() * px_per_cell < 1.0
    };
    RgbaImage::from_fn(side_px, side_px, |x, y| {
        if line(x, grid.num_x() - 1) || line(y, grid.num_y() - 1) {
            Rgba([40, 40, 60, 255])
        } else {
            Rgba([250, 250, 250, 255])
        }
    })
}

/// Bilinear sample of `image` at texture coordinates `uv` ((0, 0) top left), clamped.
fn sample(image: &RgbaImage, uv: DVec2) -> Rgba<u8> {
    let (w, h) = (image.width().max(1), image.height().max(1));
    let x = (uv.x * f64::from(w) - 0.5).clamp(0.0, f64::from(w - 1));
    let y = (uv.y * f64::from(h) - 0.5).clamp(0.0, f64::from(h - 1));
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - f64::from(x0), y - f64::from(y0));
    let texel = |x, y| {
        image
            .get_pixel_checked(x, y)
            .copied()
            .unwrap_or(Rgba([0; 4]))
    };
    let (a, b, c, d) = (texel(x0, y0), texel(x1, y0), texel(x0, y1), texel(x1, y1));
    Rgba(std::array::from_fn(|k| {
        let top = f64::from(a.0[k]) * (1.0 - fx) + f64::from(b.0[k]) * fx;
        let bottom = f64::from(c.0[k]) * (1.0 - fx) + f64::from(d.0[k]) * fx;
        (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8
    }))
}

/// Rasterises the warped grid's triangles into a `side_px` square image of the canvas,
/// each pixel sampling `source` (or, with none, [`grid_texture`]) at its interpolated
/// texture coordinates. Pixels the warped grid does not cover are transparent.
pub fn render_image(grid: &Grid, source: Option<&RgbaImage>, side_px: u32) -> RgbaImage {
    let side_px = side_px.max(1);
    let fallback;
    let source = match source {
        Some(s) => s,
        None => {
            fallback = grid_texture(grid, side_px);
            &fallback
        }
    };
    let mut out = RgbaImage::new(side_px, side_px);
    let px_per_unit = f64::from(side_px) / CANVAS_SIZE;
    let to_px = |p: DVec2| (p + DVec2::splat(CANVAS_SIZE / 2.0)) * px_per_unit;
    let uvs = grid.uvs();
    for tri in grid.triangles() {
        let [a, b, c] = tri.map(|i| to_px(grid.positions[i as usize]));
        let [ta, tb, tc] = tri.map(|i| uvs[i as usize]);
        let area = (b - a).perp_dot(c - a);
        if area.abs() < 1e-12 {
            continue;
        }
        let lo = a.min(b).min(c).floor().max(DVec2::ZERO);
        let hi = a.max(b).max(c).ceil().min(DVec2::splat(f64::from(side_px)));
        for y in lo.y as u32..hi.y as u32 {
            for x in lo.x as u32..hi.x as u32 {
                let p = DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
                let wa = (b - p).perp_dot(c - p) / area;
                let wb = (c - p).perp_dot(a - p) / area;
                let wc = 1.0 - wa - wb;
                if wa < -1e-9 || wb < -1e-9 || wc < -1e-9 {
                    continue;
                }
                out.put_pixel(x, y, sample(source, ta * wa + tb * wb + tc * wc));
            }
        }
    }
    out
}

/// Writes `image` to `path` as a PNG.
pub fn save_png(image: &RgbaImage, path: &Path, overwrite: bool) -> Result<(), SaveError> {
    let mut bytes = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut bytes, image::ImageFormat::Png)
        .map_err(|e| SaveError::new(path, SaveErrorKind::Unsupported(e.to_string())))?;
    write_atomic(path, bytes.get_ref(), overwrite)
}

#[cfg(test)]
mod tests {
    use super::super::{Brush2d, Canvas2d};
    use super::*;
    use kelvinlets::Material;

    fn warped() -> Canvas2d {
        let mut c = Canvas2d::new(11, 11);
        let brush = Brush2d::new(0.3, Material::new(1.0, 0.4).unwrap(), 0.0, 1.0).unwrap();
        c.begin_stroke(DVec2::ZERO, brush);
        c.drag_by(DVec2::new(0.3, 0.0));
        c.end_stroke();
        c
    }

    #[test]
    fn the_obj_is_the_warped_grid_and_reads_back_with_tobj() {
        let c = warped();
        let dir = std::env::temp_dir().join(format!("canvas2d-obj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("grid.obj");
        let _ = std::fs::remove_file(&path);
        save_obj(&c.grid, &path, false).unwrap();
        let (models, _) = tobj::load_obj(&path, &tobj::GPU_LOAD_OPTIONS).unwrap();
        let mesh = &models[0].mesh;
        assert_eq!(mesh.positions.len(), 3 * 121);
        assert_eq!(mesh.indices.len(), 3 * 200);
        // the centre vertex went to (0.3, 0), z = 0 everywhere, texture coordinates kept
        let centre = c.grid.index(5, 5);
        let found = (0..121).any(|k| {
            (mesh.positions[3 * k] - 0.3).abs() < 1e-6
                && mesh.positions[3 * k + 1].abs() < 1e-6
                && (mesh.texcoords[2 * k] - 0.5).abs() < 1e-6
        });
        assert!(
            found,
            "no vertex at the grabbed point {}",
            c.grid.positions[centre]
        );
        assert!((0..121).all(|k| mesh.positions[3 * k + 2] == 0.0));
        // every triangle faces +z
        for t in mesh.indices.chunks(3) {
            let p = |i: u32| {
                DVec2::new(
                    f64::from(mesh.positions[3 * i as usize]),
                    f64::from(mesh.positions[3 * i as usize + 1]),
                )
            };
            assert!((p(t[1]) - p(t[0])).perp_dot(p(t[2]) - p(t[0])) > 0.0);
        }
        // and it opens as a sculpting document, like any other OBJ
        let doc = crate::document::Document::open(&path, &mut |_| {}).unwrap();
        assert_eq!(doc.geometry.num_world_vertices(), 121);
        assert_eq!(doc.geometry.world_triangles.len(), 200);
        // never overwrites without being asked
        let err = save_obj(&c.grid, &path, false).unwrap_err();
        assert!(matches!(err.kind, SaveErrorKind::Exists));
        save_obj(&c.grid, &path, true).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_image_of_a_rest_grid_is_the_texture_and_a_grab_moves_its_lines() {
        let rest = Canvas2d::new(11, 11);
        let plain = render_image(&rest.grid, None, 200);
        let texture = grid_texture(&rest.grid, 200);
        let differing = plain
            .pixels()
            .zip(texture.pixels())
            .filter(|(a, b)| a.0.iter().zip(b.0).any(|(x, y)| x.abs_diff(y) > 8))
            .count();
        assert!(differing < 200, "{differing} pixels differ");
        let grabbed = render_image(&warped().grid, None, 200);
        let changed = plain
            .pixels()
            .zip(grabbed.pixels())
            .filter(|(a, b)| a != b)
            .count();
        assert!(changed > 500, "{changed}");
        // the corners are far from the brush and stay as they were
        assert_eq!(plain.get_pixel(3, 3), grabbed.get_pixel(3, 3));
    }

    #[test]
    fn the_png_round_trips_and_is_never_overwritten_unasked() {
        let img = render_image(&warped().grid, None, 64);
        let dir = std::env::temp_dir().join(format!("canvas2d-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("warp.png");
        let _ = std::fs::remove_file(&path);
        save_png(&img, &path, false).unwrap();
        let back = image::open(&path).unwrap().to_rgba8();
        assert_eq!(back, img);
        assert!(save_png(&img, &path, false).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
