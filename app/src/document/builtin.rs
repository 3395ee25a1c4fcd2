//! The built-in default mesh: Keenan Crane's Spot (public domain), embedded in the binary and
//! subdivided to about 100k vertices, dense enough that a small cusped brush shows its point.

use super::morton;
use super::subdivide::{CornerUvs, Seams, loop_step_uv, sqrt3_step_uv};
use super::texture::{self, Appearance, Sampler, SurfaceTexture, UvTransform};
use super::{Document, Format, LoadError, Source};
use std::collections::HashMap;
use std::fmt::Write;
use std::path::Path;

/// Spot's quad tessellation as shipped (2,930 vertices).
const SPOT: &[u8] = include_bytes!("../../../assets/fixtures/spot/spot_quadrangulated.obj");

/// Spot's texture as shipped (public domain, as the mesh).
const SPOT_TEXTURE: &[u8] = include_bytes!("../../../assets/fixtures/spot/spot_texture.png");

/// The name the default document carries (its title, and the default export name).
pub const NAME: &str = "spot.obj";

/// Spot after one Loop and two √3 steps (her texture coordinates carried along, seams kept):
/// about 105k vertices and 211k triangles, as an OBJ document (so it exports like any opened
/// OBJ, with its UVs).
pub fn spot() -> Result<Document, LoadError> {
    let path = Path::new(NAME);
    let base = Document::from_bytes(path, Format::Obj, SPOT.to_vec(), &mut |_| {})?;
    let set = &base.geometry.sets[0];
    let uvs = corner_uvs(&base, set.triangles.len());
    let (p, t, uv) = loop_step_uv(&set.positions, &set.triangles, &uvs);
    let (p, t, uv) = sqrt3_step_uv(&p, &t, &uv, Seams::Keep);
    let (p, t, uv) = sqrt3_step_uv(&p, &t, &uv, Seams::Trisect);
    // subdivision appends new vertices at the end; laid out along a Morton curve, a brush's
    // neighbourhood is contiguous in memory (faster strokes, fewer upload runs)
    let (p, t, uv) = morton::reorder_with(&p, &t, &uv);
    // one vt line per distinct coordinate, in order of first use
    let mut vt_index: HashMap<[u32; 2], usize> = HashMap::new();
    let mut vts: Vec<[f32; 2]> = Vec::new();
    let corners: Vec<[usize; 3]> = uv
        .iter()
        .map(|c| {
            c.map(|x| {
                *vt_index.entry(x.map(f32::to_bits)).or_insert_with(|| {
                    vts.push(x);
                    vts.len() - 1
                })
            })
        })
        .collect();
    let mut text = String::with_capacity(p.len() * 40 + vts.len() * 24 + t.len() * 40);
    text.push_str(
        "# Spot by Keenan Crane (public domain), subdivided by Kelvin Sculpt:\n\
         # one Loop and two sqrt(3) steps of spot_quadrangulated.obj (UV seams kept),\n\
         # turned to face +z, vertices in Morton order\n",
    );
    // Spot looks down −z; turned half a turn about y she faces +z, glTF's "front", which is
    // where the camera starts
    for v in &p {
        let _ = writeln!(text, "v {} {} {}", -v.x, v.y, -v.z);
    }
    for [u, v] in &vts {
        let _ = writeln!(text, "vt {u} {v}");
    }
    for ([a, b, c], [ta, tb, tc]) in t.iter().zip(&corners) {
        let _ = writeln!(
            text,
            "f {}/{} {}/{} {}/{}",
            a + 1,
            ta + 1,
            b + 1,
            tb + 1,
            c + 1,
            tc + 1
        );
    }
    let mut doc = Document::from_bytes(path, Format::Obj, text.into_bytes(), &mut |_| {})?;
    // its digest is of the generated text: a build that subdivides differently makes a
    // different Spot, and a recovery file of the old one is refused rather than misapplied
    doc.origin.builtin = true;
    doc.appearance = std::sync::Arc::new(spot_appearance(&doc));
    Ok(doc)
}

/// Spot's texture on her one surface, with her `vt` corners.
fn spot_appearance(doc: &Document) -> Appearance {
    let mut out = Appearance::default();
    match texture::decode("spot_texture.png", SPOT_TEXTURE) {
        Ok(image) => out.images.push(std::sync::Arc::new(image)),
        Err(why) => out.warnings.push(why),
    }
    out.surfaces = (0..doc.geometry.surfaces.len())
        .map(|_| {
            (!out.images.is_empty()).then_some(SurfaceTexture {
                image: 0,
                texcoord: 0,
                transform: UvTransform::default(),
                sampler: Sampler::default(),
            })
        })
        .collect();
    if let Source::Obj(src) = &doc.source {
        src.fill_corners(&doc.geometry, &mut out);
    }
    out
}

/// Each triangle's corner texture coordinates (0, 0 where a corner has none).
fn corner_uvs(doc: &Document, num_triangles: usize) -> CornerUvs {
    let Source::Obj(src) = &doc.source else {
        return vec![[[0.0; 2]; 3]; num_triangles];
    };
    let Some(tc) = src.corner_texcoords() else {
        return vec![[[0.0; 2]; 3]; num_triangles];
    };
    tc.corners
        .iter()
        .map(|c| {
            c.map(|i| {
                i.and_then(|i| tc.texcoords.get(i as usize).copied())
                    .unwrap_or([0.0; 2])
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    /// Spot's texture is drawn; her UV seams give some vertices a copy each.
    #[test]
    fn spot_has_her_texture_and_seam_copies() {
        let doc = super::spot().expect("the built-in mesh builds");
        let a = &doc.appearance;
        assert!(a.warnings.is_empty(), "{:?}", a.warnings);
        assert!(a.is_textured());
        assert_eq!(a.images[0].size, [1024, 1024]);
        let g = &doc.geometry;
        assert!(a.corners.iter().all(Option::is_some));
        let uvs = crate::document::texture::world_uvs(
            g.world_positions.len(),
            &g.world_triangles,
            &a.corners,
        );
        // the seams are a small part of the mesh
        assert!(!uvs.copies.is_empty());
        assert!(
            uvs.copies.len() < g.world_positions.len() / 20,
            "{}",
            uvs.copies.len()
        );
        // every corner's GPU vertex carries the corner's coordinate
        let seams: std::collections::HashMap<[u32; 3], [(u32, u32); 3]> =
            uvs.remapped.iter().map(|c| (c.map(|x| x.0), *c)).collect();
        for (t, corners) in g.world_triangles.iter().zip(&a.corners) {
            let corners = corners.expect("textured");
            for k in 0..3 {
                let gpu = seams.get(t).map_or(t[k], |c| c[k].1);
                assert_eq!(uvs.uvs[gpu as usize], corners[k]);
            }
        }
    }
}
