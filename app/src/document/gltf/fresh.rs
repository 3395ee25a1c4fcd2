//! A new glTF 2.0 file from geometry that did not come from one (an OBJ): one node and mesh
//! per instance, one primitive per material, float positions and normals, u32 indices, and a
//! PBR material per surface with its base colour. Written as GLB or as `.gltf` + `.bin`.

use super::container::{percent_encode, write_glb};
use super::{OutputKind, SaveError, SaveErrorKind};
use crate::document::geometry::Geometry;
use crate::document::save::{check_target, folder_of, output_stem, write_atomic};
use glam::Vec3;
use serde_json::{Value, json};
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

/// The JSON and binary buffer of `geometry` as a new glTF asset.
pub fn build(geometry: &Geometry) -> (Value, Vec<u8>) {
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
        let (lo, hi) = set.positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        let pv = push_view(
            &mut bin,
            &mut views,
            bytemuck::cast_slice(&set.positions),
            ARRAY_BUFFER,
        );
        accessors.push(json!({
            "bufferView": pv, "componentType": FLOAT, "count": set.positions.len(),
            "type": "VEC3", "min": lo.to_array(), "max": hi.to_array(),
        }));
        let position = accessors.len() - 1;
        let normals: Vec<Vec3> = set
            .normals
            .iter()
            .map(|n| n.normalize_or(Vec3::Z))
            .collect();
        let nv = push_view(
            &mut bin,
            &mut views,
            bytemuck::cast_slice(&normals),
            ARRAY_BUFFER,
        );
        accessors.push(json!({
            "bufferView": nv, "componentType": FLOAT, "count": normals.len(), "type": "VEC3",
        }));
        let normal = accessors.len() - 1;
        // the instance's triangles by surface, in order of first use
        let first_world = world_triangle;
        world_triangle += inst.triangles.len();
        let mut by_surface: Vec<(u32, Vec<u32>)> = Vec::new();
        for (k, tri) in set.triangles[inst.triangles.clone()].iter().enumerate() {
            let s = g
                .triangle_surface
                .get(first_world + k)
                .copied()
                .unwrap_or(0);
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
            primitives.push(json!({
                "attributes": { "POSITION": position, "NORMAL": normal },
                "indices": accessors.len() - 1,
                "material": surface,
                "mode": 4,
            }));
        }
        meshes.push(json!({ "name": inst.label, "primitives": primitives }));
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

/// Writes `geometry` as a new glTF to `out` (GLB, or `.gltf` with `NAME.bin` beside it).
pub fn export(
    geometry: &Geometry,
    out: &Path,
    kind: OutputKind,
    overwrite: bool,
) -> Result<(), SaveError> {
    let fail = |why: String| SaveError::new(out, SaveErrorKind::Unsupported(why));
    let (mut json, bin) = build(geometry);
    match kind {
        OutputKind::Binary => write_atomic(out, &write_glb(&json, &bin).map_err(fail)?, overwrite),
        OutputKind::Text => {
            let name = format!("{}.bin", output_stem(out));
            let bin_path = folder_of(out).join(&name);
            json["buffers"][0]["uri"] = percent_encode(&name).into();
            check_target(out, overwrite)?;
            check_target(&bin_path, overwrite)?;
            write_atomic(&bin_path, &bin, overwrite)?;
            let text = serde_json::to_vec_pretty(&json).map_err(|e| fail(e.to_string()))?;
            write_atomic(out, &text, overwrite)
        }
    }
}
