//! glTF side of "Subdivide for sculpting" (see [`crate::document::refine`]): the corner
//! attributes a set's primitives carry into the subdivision, and the export that replaces
//! those primitives' data with the subdivided mesh's, leaving every other part of the file
//! (nodes, materials, other meshes, extras, extensions) as it was.
//!
//! Carried: every `TEXCOORD_n` and `COLOR_n`, interpolated per corner. Not carried: `TANGENT`
//! (dropped; glTF readers compute MikkTSpace tangents when a primitive has none), and the
//! subdivision is refused for skinned (`JOINTS_n`/`WEIGHTS_n`) and morphed primitives, whose
//! data cannot be interpolated meaningfully (and whose targets the file's weights and
//! animations count). The old accessors stay in the file, unused (the validator notes that as
//! information, not an error).

use super::morph::push;
use super::{GltfSource, accessor, array, get_u64};
use crate::document::geometry::Geometry;
use crate::document::refine::{CornerChannel, Topology};
use crate::document::shared::SharedBytes;
use serde_json::{Map, Value, json};
use std::collections::HashSet;

const ARRAY_BUFFER: u64 = 34962;
const ELEMENT_ARRAY_BUFFER: u64 = 34963;
const UNSIGNED_INT: u64 = 5125;

fn carried(name: &str) -> bool {
    name.starts_with("TEXCOORD_") || name.starts_with("COLOR_")
}

fn attributes(prim: &Value) -> Option<&Map<String, Value>> {
    prim.get("attributes").and_then(Value::as_object)
}

impl GltfSource {
    fn primitive(&self, mesh: usize, prim: usize) -> Option<&Value> {
        array(&self.json, "meshes")
            .get(mesh)
            .map(|m| array(m, "primitives"))
            .and_then(|p| p.get(prim))
    }

    /// Set `s`'s corner attributes: per triangle, the values its primitive's accessors give its
    /// corners (0 where a primitive lacks an attribute another primitive of the set has). The
    /// error names a primitive whose data cannot be subdivided, and why.
    pub fn corner_channels(
        &self,
        geometry: &Geometry,
        s: usize,
    ) -> Result<Vec<CornerChannel>, String> {
        let set = &geometry.sets[s];
        let mut names: Vec<(String, usize)> = Vec::new();
        let mut users = Vec::new();
        for (i, inst) in geometry.instances.iter().enumerate() {
            if inst.set != s {
                continue;
            }
            let Some(&(m, p)) = self.instance_primitives.get(i) else {
                continue;
            };
            let Some(prim) = self.primitive(m, p) else {
                continue;
            };
            let at = format!("mesh {m} primitive {p}");
            if !array(prim, "targets").is_empty() {
                return Err(format!(
                    "{at} has morph targets, which cannot be subdivided with it"
                ));
            }
            for (name, acc) in attributes(prim).into_iter().flatten() {
                if name.starts_with("JOINTS_") || name.starts_with("WEIGHTS_") {
                    return Err(format!(
                        "{at} is skinned ({name}); its joint weights cannot be subdivided"
                    ));
                }
                if !carried(name) || names.iter().any(|(n, _)| n == name) {
                    continue;
                }
                let dims = match acc
                    .as_u64()
                    .and_then(|a| accessor::accessor(&self.json, a as usize).ok())
                    .and_then(|a| a.get("type"))
                    .and_then(Value::as_str)
                {
                    Some("VEC2") => 2,
                    Some("VEC3") => 3,
                    Some("VEC4") => 4,
                    other => return Err(format!("{at}: {name} has type {other:?}")),
                };
                names.push((name.clone(), dims));
            }
            users.push((inst.triangles.clone(), prim));
        }
        let mut out = Vec::with_capacity(names.len());
        for (name, dims) in names {
            let mut corners = vec![[[0.0f32; 4]; 3]; set.triangles.len()];
            let mut filled = vec![false; set.triangles.len()];
            for (range, prim) in &users {
                let Some(acc) = attributes(prim)
                    .and_then(|a| a.get(&name))
                    .and_then(Value::as_u64)
                else {
                    continue;
                };
                let acc = acc as usize;
                let values = read4(&self.json, &self.buffers, acc, dims)
                    .map_err(|e| format!("{name} (accessor {acc}): {e}"))?;
                if values.len() != set.positions.len() {
                    return Err(format!(
                        "{name} (accessor {acc}) has {} values for {} vertices",
                        values.len(),
                        set.positions.len()
                    ));
                }
                for t in range.clone() {
                    if !std::mem::replace(&mut filled[t], true) {
                        corners[t] = set.triangles[t].map(|v| values[v as usize]);
                    }
                }
            }
            out.push(CornerChannel {
                name,
                dims,
                corners,
            });
        }
        Ok(out)
    }
}

fn read4(
    json: &Value,
    buffers: &[SharedBytes],
    acc: usize,
    dims: usize,
) -> Result<Vec<[f32; 4]>, String> {
    let pad = |x: &[f32]| std::array::from_fn(|i| x.get(i).copied().unwrap_or(0.0));
    Ok(match dims {
        2 => accessor::read_f32::<2>(json, buffers, acc)?
            .iter()
            .map(|x| pad(x))
            .collect(),
        3 => accessor::read_f32::<3>(json, buffers, acc)?
            .iter()
            .map(|x| pad(x))
            .collect(),
        _ => accessor::read_f32::<4>(json, buffers, acc)?
            .iter()
            .map(|x| pad(x))
            .collect(),
    })
}

/// The output being built (a copy of the source's JSON and buffers).
struct Out<'a> {
    json: &'a mut Value,
    buffers: &'a mut Vec<SharedBytes>,
    changed: &'a mut Vec<bool>,
}

impl Out<'_> {
    /// Appends `bytes` as a new buffer view at the end of buffer 0 (4-byte aligned).
    fn view(&mut self, bytes: &[u8], target: u64) -> usize {
        if self.buffers.is_empty() {
            self.buffers.push(SharedBytes::default());
            self.json["buffers"] = json!([{ "byteLength": 0 }]);
        }
        self.changed.resize(self.buffers.len(), false);
        self.changed[0] = true;
        let bin = std::sync::Arc::make_mut(&mut self.buffers[0]);
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let offset = bin.len();
        bin.extend_from_slice(bytes);
        self.json["buffers"][0]["byteLength"] = bin.len().into();
        push(
            self.json,
            "bufferViews",
            json!({ "buffer": 0, "byteOffset": offset, "byteLength": bytes.len(), "target": target }),
        )
    }

    /// A dense float accessor of `dims` components per element, with min/max if asked.
    fn floats(&mut self, data: &[[f32; 4]], dims: usize, bounds: bool) -> usize {
        let bytes: Vec<u8> = data
            .iter()
            .flat_map(|x| x[..dims].iter().flat_map(|c| c.to_le_bytes()))
            .collect();
        let view = self.view(&bytes, ARRAY_BUFFER);
        let kind = ["SCALAR", "VEC2", "VEC3", "VEC4"][dims.clamp(1, 4) - 1];
        let mut acc = json!({
            "bufferView": view, "componentType": accessor::FLOAT,
            "count": data.len(), "type": kind,
        });
        if bounds {
            let mut lo = [f32::INFINITY; 4];
            let mut hi = [f32::NEG_INFINITY; 4];
            for x in data {
                for c in 0..dims {
                    lo[c] = lo[c].min(x[c]);
                    hi[c] = hi[c].max(x[c]);
                }
            }
            acc["min"] = lo[..dims].iter().map(|&x| f64::from(x)).collect();
            acc["max"] = hi[..dims].iter().map(|&x| f64::from(x)).collect();
        }
        push(self.json, "accessors", acc)
    }
}

/// Replaces the data of every primitive drawn from a subdivided set with the set's new
/// vertices (POSITION, NORMAL, the carried attributes the primitive had) and its triangle
/// range (new indices, mode triangles); marks buffer 0 changed.
pub(super) fn replace_primitives(
    src: &GltfSource,
    json: &mut Value,
    buffers: &mut Vec<SharedBytes>,
    changed: &mut Vec<bool>,
    geometry: &Geometry,
    topology: &Topology,
) -> Result<(), String> {
    let mut out = Out {
        json,
        buffers,
        changed,
    };
    let mut done: HashSet<(usize, usize)> = HashSet::new();
    for (s, set) in geometry.sets.iter().enumerate() {
        let Some(Some(channels)) = topology.sets.get(s) else {
            continue;
        };
        let positions: Vec<[f32; 4]> = set.positions.iter().map(|p| p.extend(0.0).into()).collect();
        let normals: Vec<[f32; 4]> = set.normals.iter().map(|n| n.extend(0.0).into()).collect();
        let pos = out.floats(&positions, 3, true);
        let nrm = out.floats(&normals, 3, false);
        let attrs: Vec<(String, usize)> = channels
            .iter()
            .map(|c| (c.name.clone(), out.floats(&c.values, c.dims, false)))
            .collect();
        for (i, inst) in geometry.instances.iter().enumerate() {
            if inst.set != s {
                continue;
            }
            let Some(&(m, p)) = src.instance_primitives.get(i) else {
                continue;
            };
            if !done.insert((m, p)) {
                continue;
            }
            let tris = set
                .triangles
                .get(inst.triangles.clone())
                .ok_or_else(|| format!("mesh {m} primitive {p}: its triangles are out of range"))?;
            let bytes: Vec<u8> = tris
                .iter()
                .flatten()
                .flat_map(|v| v.to_le_bytes())
                .collect();
            let view = out.view(&bytes, ELEMENT_ARRAY_BUFFER);
            let indices = push(
                out.json,
                "accessors",
                json!({
                    "bufferView": view, "componentType": UNSIGNED_INT,
                    "count": tris.len() * 3, "type": "SCALAR",
                }),
            );
            let prim = &mut out.json["meshes"][m]["primitives"][p];
            let had: Vec<String> = prim
                .get("attributes")
                .and_then(Value::as_object)
                .map(|a| a.keys().cloned().collect())
                .unwrap_or_default();
            let mut new_attrs = Map::new();
            new_attrs.insert("POSITION".into(), pos.into());
            new_attrs.insert("NORMAL".into(), nrm.into());
            for (name, acc) in &attrs {
                if had.contains(name) {
                    new_attrs.insert(name.clone(), (*acc).into());
                }
            }
            prim["attributes"] = Value::Object(new_attrs);
            prim["indices"] = indices.into();
            if get_u64(prim, "mode").is_some() {
                prim["mode"] = 4.into();
            }
        }
    }
    Ok(())
}
