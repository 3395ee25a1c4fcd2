//! A new glTF 2.0 file from geometry that did not come from one (an OBJ): one node and mesh
//! per instance, one primitive per material, float positions and normals, the OBJ's texture
//! coordinates (vertices split where a UV seam needs it), u32 indices, and a PBR material per
//! surface with its base colour. Written as GLB or as `.gltf` + `.bin`. As a morph target,
//! an edited set's mesh holds the positions as loaded and one target with the edit's deltas.

use super::container::{percent_encode, write_glb};
use super::morph;
use super::{OutputKind, SaveError, SaveErrorKind};
use crate::document::geometry::Geometry;
use crate::document::obj::CornerTexcoords;
use crate::document::save::{Transaction, folder_of, output_stem, write_atomic};
use glam::Vec3;
use serde_json::{Value, json};
use std::collections::HashMap;
use std::path::Path;

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;

/// Appends `bytes` as a buffer view (4-byte aligned) and returns its index.
fn push_view(bin: &mut Vec<u8>, views: &mut Vec<Value>, bytes: &[u8], target: u32) -> usize {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    views.push(json!({
        "buffer": 0,
        "byteOffset": bin.len(),
        "byteLength": bytes.len(),
        "target": target,
    }));
    bin.extend_from_slice(bytes);
    views.len() - 1
}

/// A set's vertices as glTF needs them.
struct Split {
    /// Each glTF vertex's vertex in the set.
    source: Vec<u32>,
    /// Each glTF vertex's UV (glTF's v points down, OBJ's up), when the file had any.
    uv: Option<Vec<[f32; 2]>>,
    /// The set's triangles, renumbered.
    triangles: Vec<[u32; 3]>,
}

/// glTF vertices for a set's triangles: the set's own, or with corner texture coordinates one
/// per distinct (vertex, `vt`) pair.
fn split_by_uv(
    num_vertices: usize,
    triangles: &[[u32; 3]],
    uvs: Option<CornerTexcoords<'_>>,
) -> Split {
    let Some(uvs) = uvs.filter(|u| u.corners.len() == triangles.len()) else {
        return Split {
            source: (0..num_vertices as u32).collect(),
            uv: None,
            triangles: triangles.to_vec(),
        };
    };
    let mut index: HashMap<(u32, Option<u32>), u32> = HashMap::new();
    let (mut source, mut uv) = (Vec::new(), Vec::new());
    let renumbered = triangles
        .iter()
        .zip(uvs.corners)
        .map(|(tri, corners)| {
            std::array::from_fn(|c| {
                let key = (tri[c], corners[c]);
                *index.entry(key).or_insert_with(|| {
                    source.push(tri[c]);
                    let [u, v] = key
                        .1
                        .and_then(|t| uvs.texcoords.get(t as usize))
                        .copied()
                        .unwrap_or([0.0, 0.0]);
                    uv.push([u, 1.0 - v]);
                    (source.len() - 1) as u32
                })
            })
        })
        .collect();
    Split {
        source,
        uv: Some(uv),
        triangles: renumbered,
    }
}

/// Float VEC3 data as a new accessor (with min/max when `with_bounds`); returns its index.
fn push_vec3(
    bin: &mut Vec<u8>,
    views: &mut Vec<Value>,
    accessors: &mut Vec<Value>,
    data: &[Vec3],
    with_bounds: bool,
) -> usize {
    let view = push_view(bin, views, bytemuck::cast_slice(data), ARRAY_BUFFER);
    let mut acc = json!({
        "bufferView": view, "componentType": FLOAT, "count": data.len(), "type": "VEC3",
    });
    if with_bounds {
        let (lo, hi) = data.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        acc["min"] = lo.to_array().to_vec().into();
        acc["max"] = hi.to_array().to_vec().into();
    }
    accessors.push(acc);
    accessors.len() - 1
}

/// The JSON and binary buffer of `geometry` as a new glTF asset; `uvs`, the texture
/// coordinates of set 0's triangle corners (an OBJ's); `morph_target`, the name of the target
/// that holds the edits (the base then keeps the positions as loaded).
pub fn build(
    geometry: &Geometry,
    uvs: Option<CornerTexcoords<'_>>,
    morph_target: Option<&str>,
) -> (Value, Vec<u8>) {
    let mut bin = Vec::new();
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut meshes = Vec::new();
    let mut nodes = Vec::new();
    let g = geometry;
    // world triangles are laid out instance after instance
    let mut world_triangle = 0;
    for inst in &g.instances {
        let set = &g.sets[inst.set];
        let set_uvs = if inst.set == 0 { uvs } else { None };
        let Split {
            source,
            uv,
            triangles,
        } = split_by_uv(set.positions.len(), &set.triangles, set_uvs);
        // as a morph target the base is the set as loaded and the target its edit
        let morph_target = morph_target.filter(|_| set.any_edited());
        let (base_positions, base_normals, sculpted_normals) = match morph_target {
            Some(_) => {
                let (before, after) = morph::normals_before_after(set);
                (&set.original[..], before, Some(after))
            }
            None => (&set.positions[..], set.normals.clone(), None),
        };
        let gather =
            |of: &[Vec3]| -> Vec<Vec3> { source.iter().map(|&v| of[v as usize]).collect() };
        let unit = |ns: &[Vec3]| -> Vec<Vec3> {
            source
                .iter()
                .map(|&v| ns[v as usize].normalize_or(Vec3::Z))
                .collect()
        };
        let positions = gather(base_positions);
        let position = push_vec3(&mut bin, &mut views, &mut accessors, &positions, true);
        let normals = unit(&base_normals);
        let normal = push_vec3(&mut bin, &mut views, &mut accessors, &normals, false);
        let target = sculpted_normals.map(|after| {
            let moved: Vec<Vec3> = gather(&set.positions)
                .iter()
                .zip(&positions)
                .map(|(p, o)| *p - *o)
                .collect();
            let turned: Vec<Vec3> = unit(&after)
                .iter()
                .zip(&normals)
                .map(|(a, b)| *a - *b)
                .collect();
            json!({
                "POSITION": push_vec3(&mut bin, &mut views, &mut accessors, &moved, true),
                "NORMAL": push_vec3(&mut bin, &mut views, &mut accessors, &turned, false),
            })
        });
        let texcoord = uv.map(|uv| {
            let tv = push_view(
                &mut bin,
                &mut views,
                bytemuck::cast_slice(&uv),
                ARRAY_BUFFER,
            );
            accessors.push(json!({
                "bufferView": tv, "componentType": FLOAT, "count": uv.len(), "type": "VEC2",
            }));
            accessors.len() - 1
        });
        // the instance's triangles by surface, in order of first use
        let first_world = world_triangle;
        world_triangle += inst.triangles.len();
        let mut by_surface: Vec<(u32, Vec<u32>)> = Vec::new();
        for (k, tri) in triangles[inst.triangles.clone()].iter().enumerate() {
            let s = g.triangle_surface.get(first_world + k).unwrap_or(0);
            match by_surface.iter_mut().find(|(t, _)| *t == s) {
                Some((_, list)) => list.extend(tri),
                None => by_surface.push((s, tri.to_vec())),
            }
        }
        let mut primitives = Vec::new();
        for (surface, indices) in by_surface {
            let iv = push_view(
                &mut bin,
                &mut views,
                bytemuck::cast_slice(&indices),
                ELEMENT_ARRAY_BUFFER,
            );
            accessors.push(json!({
                "bufferView": iv, "componentType": UNSIGNED_INT, "count": indices.len(),
                "type": "SCALAR",
            }));
            let mut attributes = json!({ "POSITION": position, "NORMAL": normal });
            if let Some(t) = texcoord {
                attributes["TEXCOORD_0"] = t.into();
            }
            let mut primitive = json!({
                "attributes": attributes,
                "indices": accessors.len() - 1,
                "material": surface,
                "mode": 4,
            });
            if let Some(t) = &target {
                primitive["targets"] = json!([t]);
            }
            primitives.push(primitive);
        }
        let mut mesh = json!({ "name": inst.label, "primitives": primitives });
        if let (Some(name), Some(_)) = (morph_target, &target) {
            mesh["weights"] = json!([0.0]);
            mesh["extras"] = json!({ "targetNames": [name] });
        }
        meshes.push(mesh);
        let mut node = json!({ "name": inst.label, "mesh": meshes.len() - 1 });
        if inst.world_from_local != glam::Mat4::IDENTITY {
            node["matrix"] = inst.world_from_local.to_cols_array().to_vec().into();
        }
        nodes.push(node);
    }
    let materials: Vec<Value> = g
        .surfaces
        .iter()
        .map(|s| {
            let mut m = json!({
                "pbrMetallicRoughness": {
                    "baseColorFactor": s.base_color,
                    "metallicFactor": 0.0,
                    "roughnessFactor": 0.6,
                },
            });
            if !s.name.is_empty() {
                m["name"] = s.name.clone().into();
            }
            m
        })
        .collect();
    let scene_nodes: Vec<usize> = (0..nodes.len()).collect();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let json = json!({
        "asset": { "version": "2.0", "generator": "Kelvin Sculpt" },
        "scene": 0,
        "scenes": [{ "nodes": scene_nodes }],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{ "byteLength": bin.len() }],
    });
    (json, bin)
}

/// Writes `geometry` (with `uvs` and `morph_target`, see [`build`]) as a new glTF to `out`
/// (GLB, or `.gltf` with `NAME.bin` beside it, both or neither).
pub fn export(
    geometry: &Geometry,
    uvs: Option<CornerTexcoords<'_>>,
    morph_target: Option<&str>,
    out: &Path,
    kind: OutputKind,
    overwrite: bool,
) -> Result<(), SaveError> {
    let fail = |why: String| SaveError::new(out, SaveErrorKind::Unsupported(why));
    let (mut json, bin) = build(geometry, uvs, morph_target);
    match kind {
        OutputKind::Binary => write_atomic(out, &write_glb(&json, &bin).map_err(fail)?, overwrite),
        OutputKind::Text => {
            let name = format!("{}.bin", output_stem(out));
            let dir = folder_of(out);
            json["buffers"][0]["uri"] = percent_encode(&name).into();
            let text = serde_json::to_vec_pretty(&json).map_err(|e| fail(e.to_string()))?;
            let mut tx = Transaction::new(dir, overwrite);
            tx.write(dir.join(&name), bin);
            tx.write(out.to_path_buf(), text);
            tx.commit()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::obj;

    /// The floats of accessor `a` (tightly packed, as `build` writes them).
    fn floats(json: &Value, bin: &[u8], a: usize, width: usize) -> Vec<Vec<f32>> {
        let acc = &json["accessors"][a];
        let view = &json["bufferViews"][acc["bufferView"].as_u64().unwrap() as usize];
        let start = view["byteOffset"].as_u64().unwrap() as usize;
        let count = acc["count"].as_u64().unwrap() as usize;
        let data: &[f32] = bytemuck::cast_slice(&bin[start..start + count * width * 4]);
        data.chunks(width).map(<[f32]>::to_vec).collect()
    }

    fn attribute(json: &Value, name: &str) -> Option<usize> {
        json["meshes"][0]["primitives"][0]["attributes"][name]
            .as_u64()
            .map(|a| a as usize)
    }

    /// A quad whose first corner has a different `vt` on each of its two triangles.
    const SEAMED_QUAD: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n\
        vt 0 0\nvt 1 0\nvt 1 1\nvt 0.5 0.25\n\
        f 1/1 2/2 3/3\nf 1/4 3/3 4/1\n";

    #[test]
    fn uv_seams_split_vertices_and_v_points_down() {
        let (g, src) = obj::parse(Path::new("quad.obj"), SEAMED_QUAD.into()).unwrap();
        let (json, bin) = build(&g, src.corner_texcoords(), None);
        // (v1, vt1) (v2, vt2) (v3, vt3) (v1, vt4) (v4, vt1)
        let positions = floats(&json, &bin, attribute(&json, "POSITION").unwrap(), 3);
        let uvs = floats(&json, &bin, attribute(&json, "TEXCOORD_0").unwrap(), 2);
        assert_eq!(
            positions,
            [
                [0., 0., 0.],
                [1., 0., 0.],
                [1., 1., 0.],
                [0., 0., 0.],
                [0., 1., 0.]
            ]
        );
        assert_eq!(uvs, [[0., 1.], [1., 1.], [1., 0.], [0.5, 0.75], [0., 1.]]);
        let indices = json["meshes"][0]["primitives"][0]["indices"]
            .as_u64()
            .unwrap() as usize;
        let view = &json["bufferViews"]
            [json["accessors"][indices]["bufferView"].as_u64().unwrap() as usize];
        let start = view["byteOffset"].as_u64().unwrap() as usize;
        let idx: &[u32] = bytemuck::cast_slice(&bin[start..start + 24]);
        assert_eq!(idx, [0, 1, 2, 3, 2, 4]);
    }

    #[test]
    fn as_a_morph_target_the_base_is_the_obj_as_loaded_and_the_target_its_edit() {
        let (mut g, src) = obj::parse(Path::new("quad.obj"), SEAMED_QUAD.into()).unwrap();
        let (plain, plain_bin) = build(&g, src.corner_texcoords(), Some("bump"));
        assert!(
            plain["meshes"][0].get("extras").is_none(),
            "no edit, no target"
        );
        g.sets[0].positions[2].z += 0.5;
        g.sets[0].recompute_all_normals();
        let (json, bin) = build(&g, src.corner_texcoords(), Some("bump"));
        let pos = attribute(&json, "POSITION").unwrap();
        let nrm = attribute(&json, "NORMAL").unwrap();
        assert_eq!(
            floats(&json, &bin, pos, 3),
            floats(&plain, &plain_bin, pos, 3)
        );
        assert_eq!(
            floats(&json, &bin, nrm, 3),
            floats(&plain, &plain_bin, nrm, 3)
        );
        let mesh = &json["meshes"][0];
        assert_eq!(mesh["weights"], json!([0.0]));
        assert_eq!(mesh["extras"]["targetNames"], json!(["bump"]));
        let target = &mesh["primitives"][0]["targets"][0];
        let dp = floats(
            &json,
            &bin,
            target["POSITION"].as_u64().unwrap() as usize,
            3,
        );
        // split vertices (v1, vt1) (v2, vt2) (v3, vt3) (v1, vt4) (v4, vt1): only v3 moved
        assert_eq!(
            dp,
            [
                [0., 0., 0.],
                [0., 0., 0.],
                [0., 0., 0.5],
                [0., 0., 0.],
                [0., 0., 0.]
            ]
        );
        let acc = &json["accessors"][target["POSITION"].as_u64().unwrap() as usize];
        assert_eq!(
            (&acc["min"], &acc["max"]),
            (&json!([0., 0., 0.]), &json!([0., 0., 0.5]))
        );
        let dn = floats(&json, &bin, target["NORMAL"].as_u64().unwrap() as usize, 3);
        let base = floats(&json, &bin, nrm, 3);
        for (v, (d, b)) in dn.iter().zip(&base).enumerate() {
            let now = g.sets[0].normals[[0, 1, 2, 0, 3][v]];
            for c in 0..3 {
                assert!((b[c] + d[c] - now[c]).abs() < 1e-6, "vertex {v}");
            }
        }
    }

    #[test]
    fn without_texcoords_the_vertices_stay_the_files() {
        let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 5 5 5\nf 1 2 3\n";
        let (g, src) = obj::parse(Path::new("tri.obj"), text.into()).unwrap();
        assert!(src.corner_texcoords().is_none());
        let (json, bin) = build(&g, src.corner_texcoords(), None);
        assert!(attribute(&json, "TEXCOORD_0").is_none());
        let positions = floats(&json, &bin, attribute(&json, "POSITION").unwrap(), 3);
        assert_eq!(positions.len(), 4, "unused vertices kept, as before");
    }
}
