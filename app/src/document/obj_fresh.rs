//! A new OBJ from geometry that did not come from one (a glTF): the world mesh as `v`, `vn`
//! and, where the primitives have TEXCOORD_0, `vt` lines; one group per instance and a
//! `usemtl` per material, so an importer keeps the material assignment. No `.mtl` is written:
//! the export writes only the file it was asked for.

use super::geometry::Geometry;
use std::fmt::Write;

/// Texture coordinates by instance, as [`super::gltf::GltfSource::instance_texcoords`] gives
/// them: distinct (u, v) arrays in glTF's convention (v down), and each instance's array.
pub struct InstanceTexcoords<'a> {
    /// One (u, v) per vertex of the instance's set.
    pub arrays: &'a [Vec<[f32; 2]>],
    /// Per instance, an index into `arrays`.
    pub by_instance: &'a [Option<usize>],
}

/// A material name as one OBJ token: whitespace would end it, and an unnamed material still
/// needs a name that tells it apart.
fn material_token(name: &str, index: usize) -> String {
    let name = name.trim();
    if name.is_empty() {
        format!("material_{index}")
    } else {
        name.replace(char::is_whitespace, "_")
    }
}

/// The OBJ text of `g`'s world mesh.
pub fn export(g: &Geometry, uvs: &InstanceTexcoords<'_>) -> String {
    let mut out = String::from("# exported by Kelvin Sculpt\n");
    for (p, n) in g.world_positions.iter().zip(&g.world_normals) {
        let _ = writeln!(out, "v {} {} {}", p.x, p.y, p.z);
        let _ = writeln!(out, "vn {} {} {}", n.x, n.y, n.z);
    }
    // OBJ puts v = 0 at the bottom of the image, glTF at the top
    let mut first_vt = Vec::with_capacity(uvs.arrays.len());
    let mut count = 0usize;
    for array in uvs.arrays {
        first_vt.push(count);
        for [u, v] in array {
            let _ = writeln!(out, "vt {} {}", u, 1.0 - v);
        }
        count += array.len();
    }
    let (mut instance, mut surface) = (u32::MAX, u32::MAX);
    for (t, tri) in g.world_triangles.iter().enumerate() {
        if g.triangle_instance.get(t) != Some(instance) {
            instance = g.triangle_instance.get(t).unwrap_or(instance);
            let label = &g.instances[instance as usize].label;
            let _ = writeln!(out, "g {}", label.replace(char::is_whitespace, "_"));
            surface = u32::MAX;
        }
        if let Some(s) = g.triangle_surface.get(t)
            && s != surface
        {
            surface = s;
            let name = g.surfaces.get(s as usize).map_or("", |m| m.name.as_str());
            let _ = writeln!(out, "usemtl {}", material_token(name, s as usize));
        }
        let inst = &g.instances[instance as usize];
        let vt_base = uvs
            .by_instance
            .get(instance as usize)
            .copied()
            .flatten()
            .map(|a| first_vt[a] as i64 - i64::from(inst.world_offset));
        out.push('f');
        for v in tri {
            let v1 = v + 1;
            match vt_base {
                Some(base) => {
                    let _ = write!(out, " {v1}/{}/{v1}", base + i64::from(*v) + 1);
                }
                None => {
                    let _ = write!(out, " {v1}//{v1}");
                }
            }
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::{Document, Format};
    use serde_json::json;
    use std::path::Path;

    #[test]
    fn material_names_become_single_tokens() {
        assert_eq!(material_token("Red Paint", 3), "Red_Paint");
        assert_eq!(material_token("", 3), "material_3");
        assert_eq!(material_token("  ", 0), "material_0");
    }

    const QUAD: [[f32; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    const UV_A: [[f32; 2]; 4] = [[0.0, 0.0], [0.5, 0.0], [0.5, 0.25], [0.0, 0.25]];
    const UV_B: [[f32; 2]; 4] = [[0.75, 1.0], [1.0, 1.0], [1.0, 0.5], [0.75, 0.5]];

    /// A GLB whose one mesh has three primitives over the same four positions: the lower
    /// triangle with UV_A (material "Red Paint"), the upper with UV_B (an unnamed material), and
    /// the lower again without coordinates; two nodes place the mesh, the second 2 units up z.
    fn textured_glb() -> Vec<u8> {
        let mut bin = Vec::new();
        let floats = |bin: &mut Vec<u8>, xs: &[f32]| {
            let offset = bin.len();
            bin.extend(xs.iter().flat_map(|x| x.to_le_bytes()));
            json!({ "buffer": 0, "byteOffset": offset, "byteLength": xs.len() * 4 })
        };
        let views = vec![
            floats(&mut bin, QUAD.as_flattened()),
            floats(&mut bin, UV_A.as_flattened()),
            floats(&mut bin, UV_B.as_flattened()),
        ];
        let offset = bin.len();
        bin.extend([0u16, 1, 2, 0, 2, 3].iter().flat_map(|i| i.to_le_bytes()));
        let mut views = views;
        views.push(json!({ "buffer": 0, "byteOffset": offset, "byteLength": 12 }));
        let doc = json!({
            "asset": { "version": "2.0" },
            "scene": 0,
            "scenes": [{ "nodes": [0, 1] }],
            "nodes": [
                { "mesh": 0, "name": "first" },
                { "mesh": 0, "name": "second", "translation": [0.0, 0.0, 2.0] }
            ],
            "meshes": [{ "primitives": [
                { "attributes": { "POSITION": 0, "TEXCOORD_0": 1 }, "indices": 3, "material": 0 },
                { "attributes": { "POSITION": 0, "TEXCOORD_0": 2 }, "indices": 4, "material": 1 },
                { "attributes": { "POSITION": 0 }, "indices": 3, "material": 0 }
            ]}],
            "materials": [{ "name": "Red Paint" }, {}],
            "buffers": [{ "byteLength": bin.len() }],
            "bufferViews": views,
            "accessors": [
                { "bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                  "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0] },
                { "bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2" },
                { "bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2" },
                { "bufferView": 3, "byteOffset": 0, "componentType": 5123, "count": 3, "type": "SCALAR" },
                { "bufferView": 3, "byteOffset": 6, "componentType": 5123, "count": 3, "type": "SCALAR" }
            ]
        });
        crate::document::gltf::glb_bytes(&doc, &bin).expect("the GLB assembles")
    }

    /// A face corner: its position and its `vt`, if any.
    type Corner = ([f32; 3], Option<[f32; 2]>);

    /// Each face of an OBJ: its material and its corners.
    fn faces(obj: &str) -> Vec<(String, Vec<Corner>)> {
        let numbers = |rest: std::str::SplitWhitespace<'_>| -> Vec<f32> {
            rest.map(|x| x.parse().expect("a number")).collect()
        };
        let (mut v, mut vt, mut out) = (Vec::new(), Vec::new(), Vec::new());
        let mut material = String::new();
        for line in obj.lines() {
            let mut words = line.split_whitespace();
            match words.next() {
                Some("v") => v.push(numbers(words)),
                Some("vt") => vt.push(numbers(words)),
                Some("usemtl") => material = words.next().expect("a name").to_owned(),
                Some("f") => {
                    let corners = words
                        .map(|c| {
                            let mut refs = c.split('/');
                            let at = |r: Option<&str>| {
                                r.filter(|x| !x.is_empty())
                                    .map(|x| x.parse::<usize>().expect("an index") - 1)
                            };
                            let p = &v[at(refs.next()).expect("a position")];
                            let t = at(refs.next()).map(|t| [vt[t][0], vt[t][1]]);
                            ([p[0], p[1], p[2]], t)
                        })
                        .collect();
                    out.push((material.clone(), corners));
                }
                _ => {}
            }
        }
        out
    }

    #[test]
    fn gltf_texture_coordinates_and_materials_reach_the_obj() {
        let path = Path::new("textured.glb");
        let doc = Document::from_bytes(path, Format::Glb, textured_glb(), &mut |_| {})
            .expect("the GLB loads");
        let dir = std::env::temp_dir().join(format!("ks-obj-fresh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch folder");
        let out = dir.join("textured.obj");
        let _ = std::fs::remove_file(&out);
        doc.save(&out, false).expect("the OBJ is written");
        let text = std::fs::read_to_string(&out).expect("the OBJ reads back");
        let _ = std::fs::remove_dir_all(&dir);
        let faces = faces(&text);
        // per node: the UV_A triangle, the UV_B triangle, the UV-less one
        assert_eq!(faces.len(), 6, "{text}");
        let flip = |[u, v]: [f32; 2]| [u, 1.0 - v];
        for (node, z) in [(0, 0.0), (1, 2.0)] {
            let uv_a: Option<&[[f32; 2]]> = Some(&UV_A);
            let expected = [
                ("Red_Paint", [0, 1, 2], uv_a),
                ("material_1", [0, 2, 3], Some(&UV_B)),
                ("Red_Paint", [0, 1, 2], None),
            ];
            for (k, (material, corners, uv)) in expected.iter().enumerate() {
                let (got_material, got) = &faces[3 * node + k];
                assert_eq!(got_material, material, "node {node} face {k}");
                for (c, &i) in corners.iter().enumerate() {
                    let [x, y, _] = QUAD[i];
                    assert_eq!(got[c].0, [x, y, z], "node {node} face {k} corner {c}");
                    assert_eq!(
                        got[c].1,
                        uv.map(|uv| flip(uv[i])),
                        "node {node} face {k} corner {c}"
                    );
                }
            }
        }
        // and our own OBJ reader takes the file back with its coordinates
        let back = Document::from_bytes(&out, Format::Obj, text.into_bytes(), &mut |_| {})
            .expect("the OBJ re-opens");
        assert_eq!(back.geometry.world_triangles.len(), 6);
    }
}
