//! The sculpt exported as a morph target (a blend shape) instead of baked into the base mesh,
//! for pipelines that animate the edit (corrective shapes, muscle bulges).
//!
//! The base attributes stay byte for byte. Every mesh with a primitive whose POSITION belongs
//! to an edited vertex set gains one target: POSITION deltas (sculpted − loaded, float32, with
//! the min/max the spec requires) and NORMAL deltas where the primitive has normals; the mesh's
//! other primitives get all-zero deltas, since every primitive of a mesh must have the same
//! number of targets. The name goes into `mesh.extras.targetNames` (what Blender and three.js
//! read); mesh, node and animated weights each grow by one 0, so the file stays valid and looks
//! as it did until the new weight is raised. New data goes into new buffer views at the end of
//! buffer 0; deltas that are mostly zero are stored sparse, all-zero ones with no data at all.

use super::accessor;
use crate::document::geometry::{Geometry, VertexSet};
use crate::document::shared::SharedBytes;
use glam::Vec3;
use serde_json::{Map, Value, json};
use std::collections::{BTreeSet, HashMap};

/// Buffer view target for vertex attributes.
const ARRAY_BUFFER: u64 = 34962;
/// Component types of sparse indices.
const UNSIGNED_SHORT: u64 = 5123;
const UNSIGNED_INT: u64 = 5125;

fn get_u64(v: &Value, key: &str) -> Option<u64> {
    v.get(key).and_then(Value::as_u64)
}

fn list<'a>(v: &'a Value, key: &str) -> &'a [Value] {
    v.get(key)
        .and_then(Value::as_array)
        .map_or(&[], Vec::as_slice)
}

/// A set's normals recomputed from its loaded positions and from its current ones by the same
/// computation, so the two agree to the bit wherever the edit did not reach (their difference
/// is the NORMAL delta, added to whatever normals the file has).
pub fn normals_before_after(set: &VertexSet) -> (Vec<Vec3>, Vec<Vec3>) {
    let mut before = set.clone();
    before.positions = set.original.to_vec();
    before.recompute_all_normals();
    let mut after = set.clone();
    after.recompute_all_normals();
    (before.normals, after.normals)
}

/// Sculpted − loaded position of every vertex of a set: exactly 0 where nothing moved.
pub fn position_deltas(set: &VertexSet) -> Vec<[f32; 3]> {
    set.positions
        .iter()
        .zip(&set.original)
        .map(|(p, o)| (*p - *o).to_array())
        .collect()
}

/// `after − before` per vertex, as stored in a target's NORMAL.
pub fn normal_deltas(before: &[Vec3], after: &[Vec3]) -> Vec<[f32; 3]> {
    after
        .iter()
        .zip(before)
        .map(|(a, b)| (*a - *b).to_array())
        .collect()
}

/// Componentwise bounds of `data` (zeros for an empty array, which no accessor here has).
pub fn bounds(data: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    if data.is_empty() {
        return ([0.0; 3], [0.0; 3]);
    }
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for el in data {
        for c in 0..3 {
            lo[c] = lo[c].min(el[c]);
            hi[c] = hi[c].max(el[c]);
        }
    }
    (lo, hi)
}

fn floats(xs: &[f32]) -> Value {
    xs.iter().map(|&x| Value::from(f64::from(x))).collect()
}

/// The output being built: the JSON and buffers, and which buffers changed.
struct Out<'a> {
    json: &'a mut Value,
    buffers: &'a mut Vec<SharedBytes>,
    changed: &'a mut Vec<bool>,
}

impl Out<'_> {
    /// Appends `bytes` as a new buffer view at the end of buffer 0 (created if the file has no
    /// buffer), 4-byte aligned; returns the view's index.
    fn push_view(&mut self, bytes: &[u8], target: Option<u64>) -> usize {
        let mut view = self.append(bytes);
        if let Some(t) = target {
            view["target"] = t.into();
        }
        push(self.json, "bufferViews", view)
    }

    /// Appends `bytes` to buffer 0 (4-byte aligned); returns a buffer view of them.
    fn append(&mut self, bytes: &[u8]) -> Value {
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
        json!({ "buffer": 0, "byteOffset": offset, "byteLength": bytes.len() })
    }

    /// A new accessor holding the VEC3 float `data`: sparse when few elements are non-zero,
    /// dense otherwise; with min/max when `with_bounds`. All zeros are stored as one sparse
    /// zero rather than as an accessor without a buffer view, which is as valid but which
    /// some readers (the `gltf` crate among them) do not read as zeros.
    fn vec3_accessor(&mut self, data: &[[f32; 3]], with_bounds: bool) -> usize {
        let mut nonzero: Vec<usize> = (0..data.len())
            .filter(|&i| data[i].iter().any(|&x| x != 0.0))
            .collect();
        if nonzero.is_empty() && !data.is_empty() {
            nonzero.push(0);
        }
        let mut acc =
            json!({ "componentType": accessor::FLOAT, "count": data.len(), "type": "VEC3" });
        let wide = data.len() > 1 << 16;
        let index_size = if wide { 4 } else { 2 };
        if data.is_empty() {
            // nothing to store (a count-0 accessor is invalid anyway; the source's was)
        } else if nonzero.len() * (index_size + 12) < data.len() * 12 {
            let mut indices = Vec::with_capacity(nonzero.len() * index_size);
            let mut values = Vec::with_capacity(nonzero.len() * 12);
            for &i in &nonzero {
                if wide {
                    indices.extend_from_slice(&(i as u32).to_le_bytes());
                } else {
                    indices.extend_from_slice(&(i as u16).to_le_bytes());
                }
                values.extend(data[i].iter().flat_map(|x| x.to_le_bytes()));
            }
            // the spec forbids a target on the views of sparse storage
            let iv = self.push_view(&indices, None);
            let vv = self.push_view(&values, None);
            acc["sparse"] = json!({
                "count": nonzero.len(),
                "indices": {
                    "bufferView": iv,
                    "componentType": if wide { UNSIGNED_INT } else { UNSIGNED_SHORT },
                },
                "values": { "bufferView": vv },
            });
        } else {
            let bytes: Vec<u8> = data
                .iter()
                .flatten()
                .flat_map(|x| x.to_le_bytes())
                .collect();
            acc["bufferView"] = self.push_view(&bytes, Some(ARRAY_BUFFER)).into();
        }
        if with_bounds {
            let (lo, hi) = bounds(data);
            acc["min"] = floats(&lo);
            acc["max"] = floats(&hi);
        }
        push(self.json, "accessors", acc)
    }
}

/// Appends `item` to the top-level array `key` (created if missing); returns its index.
pub(super) fn push(json: &mut Value, key: &str, item: Value) -> usize {
    let Some(top) = json.as_object_mut() else {
        return 0;
    };
    let entry = top.entry(key).or_insert_with(|| Value::Array(Vec::new()));
    if !entry.is_array() {
        *entry = Value::Array(Vec::new());
    }
    let Some(items) = entry.as_array_mut() else {
        return 0;
    };
    items.push(item);
    items.len() - 1
}

/// One edited vertex set's target data, by its POSITION accessor.
struct SetTarget {
    positions: usize,
    /// Made on first use by a primitive with NORMAL.
    normals: Option<usize>,
}

/// Adds the sculpt as morph target `name` to `json`/`buffers` (a copy of the source, not yet
/// changed); `set_accessors` is each vertex set's POSITION accessor. Marks the buffers it
/// appends to in `changed`. Returns how many meshes gained the target (0: nothing was edited).
pub fn add_target(
    json: &mut Value,
    buffers: &mut Vec<SharedBytes>,
    changed: &mut Vec<bool>,
    geometry: &Geometry,
    set_accessors: &[usize],
    name: &str,
) -> Result<usize, String> {
    let edited: Vec<(usize, &VertexSet)> = geometry
        .sets
        .iter()
        .enumerate()
        .filter(|(_, s)| s.any_edited())
        .map(|(i, s)| (set_accessors[i], s))
        .collect();
    if edited.is_empty() {
        return Ok(0);
    }
    let by_accessor: HashMap<usize, &VertexSet> = edited.iter().copied().collect();
    let position_of = |prim: &Value| {
        prim.get("attributes")
            .and_then(|a| get_u64(a, "POSITION"))
            .map(|a| a as usize)
    };
    // the meshes to change, with the number of targets they have now
    let mut meshes: Vec<(usize, usize)> = Vec::new();
    for (m, mesh) in list(json, "meshes").iter().enumerate() {
        let prims = list(mesh, "primitives");
        if !prims
            .iter()
            .any(|p| position_of(p).is_some_and(|a| by_accessor.contains_key(&a)))
        {
            continue;
        }
        let counts: BTreeSet<usize> = prims.iter().map(|p| list(p, "targets").len()).collect();
        if counts.len() > 1 {
            return Err(format!(
                "mesh {m}: its primitives have different numbers of morph targets ({counts:?}), \
                 which glTF does not allow, so a new target cannot be added consistently"
            ));
        }
        let old = counts.first().copied().unwrap_or(0);
        check_name_free(mesh, m, old, name)?;
        meshes.push((m, old));
    }
    let mut out = Out {
        json,
        buffers,
        changed,
    };
    let mut targets: HashMap<usize, SetTarget> = HashMap::new();
    let mut zeros: HashMap<usize, usize> = HashMap::new();
    for &(m, old) in &meshes {
        let num_prims = list(&out.json["meshes"][m], "primitives").len();
        for p in 0..num_prims {
            let prim = &out.json["meshes"][m]["primitives"][p];
            let pos = position_of(prim);
            let has_normal = prim
                .get("attributes")
                .and_then(|a| get_u64(a, "NORMAL"))
                .is_some();
            let mut target = Map::new();
            match pos {
                Some(a) if by_accessor.contains_key(&a) => {
                    let set = by_accessor[&a];
                    let t = targets.entry(a).or_insert_with(|| SetTarget {
                        positions: out.vec3_accessor(&position_deltas(set), true),
                        normals: None,
                    });
                    target.insert("POSITION".into(), t.positions.into());
                    if has_normal {
                        if t.normals.is_none() {
                            let (before, after) = normals_before_after(set);
                            let data = normal_deltas(&before, &after);
                            t.normals = Some(out.vec3_accessor(&data, false));
                        }
                        target.insert("NORMAL".into(), t.normals.into());
                    }
                }
                Some(a) => {
                    // an unedited primitive of an edited mesh: all-zero deltas, no data
                    let count = accessor::accessor(out.json, a)
                        .ok()
                        .and_then(|acc| get_u64(acc, "count"))
                        .ok_or_else(|| {
                            format!("mesh {m} primitive {p}: POSITION accessor {a} has no count")
                        })? as usize;
                    let z = *zeros
                        .entry(count)
                        .or_insert_with(|| out.vec3_accessor(&vec![[0.0; 3]; count], true));
                    target.insert("POSITION".into(), z.into());
                    if has_normal {
                        target.insert("NORMAL".into(), z.into());
                    }
                }
                None => {}
            }
            let prim = &mut out.json["meshes"][m]["primitives"][p];
            match prim.get_mut("targets").and_then(Value::as_array_mut) {
                Some(list) => list.push(Value::Object(target)),
                None => prim["targets"] = json!([target]),
            }
        }
        name_target(&mut out.json["meshes"][m], m, old, name)?;
        extend_weights(&mut out.json["meshes"][m], old);
    }
    let changed_meshes: HashMap<usize, usize> = meshes.iter().copied().collect();
    let num_nodes = list(out.json, "nodes").len();
    for n in 0..num_nodes {
        let node = &mut out.json["nodes"][n];
        if get_u64(node, "mesh").is_some_and(|m| changed_meshes.contains_key(&(m as usize)))
            && let Some(w) = node.get_mut("weights").and_then(Value::as_array_mut)
        {
            w.push(0.0.into());
        }
    }
    extend_animations(&mut out, &changed_meshes)?;
    Ok(meshes.len())
}

/// Refuses a name that one of the mesh's first `old` targets already has.
fn check_name_free(mesh: &Value, m: usize, old: usize, name: &str) -> Result<(), String> {
    let names = mesh.get("extras").and_then(|e| e.get("targetNames"));
    let taken = names
        .and_then(Value::as_array)
        .is_some_and(|l| l.iter().take(old).any(|n| n.as_str() == Some(name)));
    if taken {
        return Err(format!(
            "mesh {m} already has a morph target named '{name}'; choose another name"
        ));
    }
    Ok(())
}

/// Puts `name` at index `old` of `mesh.extras.targetNames`, naming earlier unnamed targets
/// "target i" (names past the last target are stale and dropped).
fn name_target(mesh: &mut Value, m: usize, old: usize, name: &str) -> Result<(), String> {
    let Some(mesh) = mesh.as_object_mut() else {
        return Err(format!("mesh {m} is not an object"));
    };
    let extras = mesh.entry("extras").or_insert_with(|| json!({}));
    let Some(extras) = extras.as_object_mut() else {
        return Err(format!(
            "mesh {m}: extras is not an object, so extras.targetNames cannot name the target"
        ));
    };
    let names = extras
        .entry("targetNames")
        .or_insert_with(|| Value::Array(Vec::new()));
    let Some(names) = names.as_array_mut() else {
        return Err(format!(
            "mesh {m}: extras.targetNames is not a list, so it cannot name the target"
        ));
    };
    names.truncate(old);
    while names.len() < old {
        names.push(format!("target {}", names.len()).into());
    }
    names.push(name.into());
    Ok(())
}

/// `mesh.weights` gains a 0; a mesh that had targets but no weights gets all zeros (the
/// default), written out so the list matches the targets.
fn extend_weights(mesh: &mut Value, old: usize) {
    match mesh.get_mut("weights").and_then(Value::as_array_mut) {
        Some(w) => w.push(0.0.into()),
        None if old > 0 => mesh["weights"] = vec![0.0; old + 1].into(),
        None => {}
    }
}

/// One animation sampler that drives the weights of a changed mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
struct WeightSampler {
    animation: usize,
    sampler: usize,
    /// The mesh's number of targets before the new one.
    old: usize,
}

/// Every sampler that animates the weights of a node using a changed mesh gets one more 0 per
/// group of `old` outputs (per keyframe; for CUBICSPLINE in-tangent, value and out-tangent).
fn extend_animations(
    out: &mut Out<'_>,
    changed_meshes: &HashMap<usize, usize>,
) -> Result<(), String> {
    let mut samplers: BTreeSet<WeightSampler> = BTreeSet::new();
    for (a, anim) in list(out.json, "animations").iter().enumerate() {
        for (c, ch) in list(anim, "channels").iter().enumerate() {
            let target = ch.get("target");
            if target.and_then(|t| t.get("path")).and_then(Value::as_str) != Some("weights") {
                continue;
            }
            let Some(node) = target.and_then(|t| get_u64(t, "node")) else {
                continue;
            };
            let mesh = out
                .json
                .get("nodes")
                .and_then(|n| n.get(node as usize))
                .and_then(|n| get_u64(n, "mesh"));
            let Some(&old) = mesh.and_then(|m| changed_meshes.get(&(m as usize))) else {
                continue;
            };
            let sampler = get_u64(ch, "sampler")
                .ok_or_else(|| format!("animation {a} channel {c} has no sampler"))?;
            samplers.insert(WeightSampler {
                animation: a,
                sampler: sampler as usize,
                old,
            });
        }
    }
    // accessor → every sampler use of it (as input or output), to know whether it can change
    // in place
    let mut uses: HashMap<usize, Vec<(WeightSampler, bool)>> = HashMap::new();
    for (a, anim) in list(out.json, "animations").iter().enumerate() {
        for (s, smp) in list(anim, "samplers").iter().enumerate() {
            let key = |old| WeightSampler {
                animation: a,
                sampler: s,
                old,
            };
            if let Some(i) = get_u64(smp, "input") {
                uses.entry(i as usize)
                    .or_default()
                    .push((key(usize::MAX), false));
            }
            if let Some(o) = get_u64(smp, "output") {
                let old = samplers
                    .iter()
                    .find(|w| w.animation == a && w.sampler == s)
                    .map_or(usize::MAX, |w| w.old);
                uses.entry(o as usize).or_default().push((key(old), true));
            }
        }
    }
    let mut rewritten: HashMap<(usize, usize), usize> = HashMap::new();
    for w in &samplers {
        let where_ = format!("animation {} sampler {}", w.animation, w.sampler);
        let smp = out
            .json
            .get("animations")
            .and_then(|a| a.get(w.animation))
            .and_then(|a| a.get("samplers"))
            .and_then(|s| s.get(w.sampler))
            .ok_or_else(|| format!("{where_} does not exist"))?;
        let input = get_u64(smp, "input").ok_or_else(|| format!("{where_} has no input"))?;
        let output =
            get_u64(smp, "output").ok_or_else(|| format!("{where_} has no output"))? as usize;
        let cubic = smp.get("interpolation").and_then(Value::as_str) == Some("CUBICSPLINE");
        if let Some(&done) = rewritten.get(&(output, w.old)) {
            out.json["animations"][w.animation]["samplers"][w.sampler]["output"] = done.into();
            continue;
        }
        let keys = accessor::accessor(out.json, input as usize)
            .ok()
            .and_then(|acc| get_u64(acc, "count"))
            .ok_or_else(|| format!("{where_}: input accessor {input} has no count"))?
            as usize;
        let expected = keys * w.old * if cubic { 3 } else { 1 };
        let acc = accessor::accessor(out.json, output).map_err(|e| format!("{where_}: {e}"))?;
        let count = get_u64(acc, "count").unwrap_or(0) as usize;
        if w.old == 0 || count != expected {
            return Err(format!(
                "{where_}: animates the weights of a mesh with {} morph targets, but its \
                 output holds {count} values for {keys} keyframes (expected {expected}), so it \
                 cannot be extended for the new target",
                w.old
            ));
        }
        let extended = extended_output(out.json, out.buffers, output, w.old)
            .map_err(|e| format!("{where_}: output accessor {output}: {e}"))?;
        // in place when only samplers extended the same way read it; else a new accessor
        let alone = uses
            .get(&output)
            .is_some_and(|u| u.iter().all(|(k, is_output)| *is_output && k.old == w.old));
        let old_view = get_u64(&out.json["accessors"][output], "bufferView").map(|v| v as usize);
        let view = match old_view {
            // a view that only this accessor reads moves to the new bytes (so none is left
            // unused); the old bytes stay where they were, unreferenced
            Some(v) if alone && view_users(out.json, v) == 1 => {
                let moved = out.append(&extended.bytes);
                out.json["bufferViews"][v] = moved;
                v
            }
            _ => out.push_view(&extended.bytes, None),
        };
        let mut acc = out.json["accessors"][output].clone();
        if let Some(o) = acc.as_object_mut() {
            o.remove("sparse");
            o.remove("byteOffset");
            o.insert("bufferView".into(), view.into());
            o.insert("count".into(), (count / w.old * (w.old + 1)).into());
            o.insert("componentType".into(), extended.component_type.into());
            if extended.component_type == accessor::FLOAT {
                o.remove("normalized");
            }
            widen_bounds(o, extended.decoded.as_deref());
        }
        let index = if alone {
            out.json["accessors"][output] = acc;
            output
        } else {
            push(out.json, "accessors", acc)
        };
        out.json["animations"][w.animation]["samplers"][w.sampler]["output"] = index.into();
        rewritten.insert((output, w.old), index);
    }
    Ok(())
}

/// How many references to buffer view `v` the file has (accessors, their sparse storage,
/// images, and any `bufferView` field inside extensions).
fn view_users(json: &Value, v: usize) -> usize {
    fn count(value: &Value, v: usize) -> usize {
        match value {
            Value::Object(o) => o
                .iter()
                .map(|(k, x)| {
                    let here = k == "bufferView" && x.as_u64() == Some(v as u64);
                    usize::from(here) + count(x, v)
                })
                .sum(),
            Value::Array(a) => a.iter().map(|x| count(x, v)).sum(),
            _ => 0,
        }
    }
    json.as_object().map_or(0, |o| {
        o.iter()
            .filter(|(k, _)| *k != "bufferViews")
            .map(|(_, x)| count(x, v))
            .sum()
    })
}

/// Sets min/max (where the accessor has them) to take the new zeros in: from the decoded
/// values when the data was re-encoded, else by including 0 (which is 0 normalised or not).
fn widen_bounds(acc: &mut Map<String, Value>, decoded: Option<&[f32]>) {
    for (key, pick) in [("min", f64::min as fn(f64, f64) -> f64), ("max", f64::max)] {
        let Some(Value::Array(b)) = acc.get_mut(key) else {
            continue;
        };
        let Some(first) = b.first_mut() else {
            continue;
        };
        let new = match decoded {
            Some(values) => values.iter().map(|&x| f64::from(x)).fold(0.0, pick),
            None => pick(first.as_f64().unwrap_or(0.0), 0.0),
        };
        if first.as_f64() != Some(new) {
            *first = new.into();
        }
    }
}

/// A weights output with a 0 after every group of `old` values.
struct Extended {
    bytes: Vec<u8>,
    component_type: u64,
    /// The values, when they had to be decoded (sparse storage) and are now float32.
    decoded: Option<Vec<f32>>,
}

/// The output accessor's elements with a 0 inserted after every `old`: raw bytes copied in its
/// own component type where it is plainly stored, else decoded and written as float32.
fn extended_output(
    json: &Value,
    buffers: &[SharedBytes],
    index: usize,
    old: usize,
) -> Result<Extended, String> {
    // reading checks every offset and the type
    let values: Vec<f32> = accessor::read_f32::<1>(json, buffers, index)?
        .into_iter()
        .map(|[x]| x)
        .collect();
    let acc = accessor::accessor(json, index)?;
    let ct = get_u64(acc, "componentType").unwrap_or(accessor::FLOAT);
    let plain = acc.get("sparse").is_none() && get_u64(acc, "bufferView").is_some();
    if !plain {
        let mut bytes = Vec::with_capacity(values.len() / old * (old + 1) * 4);
        let mut decoded = Vec::with_capacity(values.len() / old * (old + 1));
        for group in values.chunks(old) {
            decoded.extend_from_slice(group);
            decoded.push(0.0);
        }
        for x in &decoded {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
        return Ok(Extended {
            bytes,
            component_type: accessor::FLOAT,
            decoded: Some(decoded),
        });
    }
    let size = match ct {
        5120 | 5121 => 1,
        5122 | 5123 => 2,
        _ => 4,
    };
    let bv = get_u64(acc, "bufferView").unwrap_or(0) as usize;
    let view = &json["bufferViews"][bv];
    let buffer = get_u64(view, "buffer").unwrap_or(0) as usize;
    let start = get_u64(view, "byteOffset").unwrap_or(0) as usize
        + get_u64(acc, "byteOffset").unwrap_or(0) as usize;
    let stride = get_u64(view, "byteStride").map_or(size, |s| s as usize);
    let data = buffers.get(buffer).ok_or("its buffer is missing")?;
    let mut bytes = Vec::with_capacity(values.len() / old * (old + 1) * size);
    for i in 0..values.len() {
        let at = start + i * stride;
        let el = data
            .get(at..at + size)
            .ok_or("its data runs past its buffer")?;
        bytes.extend_from_slice(el);
        if (i + 1) % old == 0 {
            bytes.extend(std::iter::repeat_n(0u8, size));
        }
    }
    Ok(Extended {
        bytes,
        component_type: ct,
        decoded: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::gltf::{GltfSource, container, load};
    use std::path::Path;

    /// Accessors and views for a hand-made test file, all in one buffer.
    #[derive(Default)]
    struct Bin {
        bytes: Vec<u8>,
        views: Vec<Value>,
        accessors: Vec<Value>,
    }

    impl Bin {
        fn add(&mut self, bytes: &[u8], acc: Value) -> usize {
            while !self.bytes.len().is_multiple_of(4) {
                self.bytes.push(0);
            }
            self.views.push(json!({
                "buffer": 0, "byteOffset": self.bytes.len(), "byteLength": bytes.len()
            }));
            self.bytes.extend_from_slice(bytes);
            let mut acc = acc;
            acc["bufferView"] = (self.views.len() - 1).into();
            self.accessors.push(acc);
            self.accessors.len() - 1
        }

        fn vec3(&mut self, data: &[[f32; 3]]) -> usize {
            let bytes: Vec<u8> = data
                .iter()
                .flatten()
                .flat_map(|x| x.to_le_bytes())
                .collect();
            let (lo, hi) = bounds(data);
            self.add(
                &bytes,
                json!({ "componentType": 5126, "count": data.len(), "type": "VEC3",
                        "min": floats(&lo), "max": floats(&hi) }),
            )
        }

        fn scalars(&mut self, data: &[f32]) -> usize {
            let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_le_bytes()).collect();
            let lo = data.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = data.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            self.add(
                &bytes,
                json!({ "componentType": 5126, "count": data.len(), "type": "SCALAR",
                        "min": [lo], "max": [hi] }),
            )
        }
    }

    const TRI: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

    /// One mesh of two primitives (the first with normals), each with one unnamed target; mesh
    /// and node weights; a LINEAR float weight animation and a CUBICSPLINE one stored as
    /// normalised u8.
    fn morphed_file() -> (GltfSource, Geometry) {
        let mut b = Bin::default();
        let p0 = b.vec3(&TRI);
        let n0 = b.vec3(&[[0.0, 0.0, 1.0]; 3]);
        let p1 = b.vec3(&TRI.map(|[x, y, z]| [x + 2.0, y, z]));
        let t0 = b.vec3(&[[0.0, 0.0, 0.5]; 3]);
        let t1 = b.vec3(&[[0.0, 0.0, -0.5]; 3]);
        let times = b.scalars(&[0.0, 1.0]);
        let linear = b.scalars(&[0.1, 0.9]);
        let cubic = b.add(
            &[10, 20, 30, 40, 50, 60],
            json!({ "componentType": 5121, "normalized": true, "count": 6, "type": "SCALAR",
                    "min": [10], "max": [60] }),
        );
        let json = json!({
            "asset": { "version": "2.0" },
            "scene": 0,
            "scenes": [{ "nodes": [0] }],
            "nodes": [{ "mesh": 0, "weights": [0.5] }],
            "meshes": [{
                "primitives": [
                    { "attributes": { "POSITION": p0, "NORMAL": n0 }, "targets": [{ "POSITION": t0 }] },
                    { "attributes": { "POSITION": p1 }, "targets": [{ "POSITION": t1 }] }
                ],
                "weights": [0.25]
            }],
            "animations": [
                { "samplers": [{ "input": times, "output": linear }],
                  "channels": [{ "sampler": 0, "target": { "node": 0, "path": "weights" } }] },
                { "samplers": [{ "input": times, "output": cubic, "interpolation": "CUBICSPLINE" }],
                  "channels": [{ "sampler": 0, "target": { "node": 0, "path": "weights" } }] }
            ],
            "buffers": [{ "byteLength": b.bytes.len() }],
            "bufferViews": b.views,
            "accessors": b.accessors,
        });
        let glb = container::write_glb(&json, &b.bytes).expect("glb");
        let (g, src) = load(Path::new("morphed.glb"), glb.clone(), &mut |_| {}).expect("loads");
        (src, g)
    }

    /// `add_target` on a copy of `src`, as export does.
    fn with_target(
        src: &GltfSource,
        g: &Geometry,
        name: &str,
    ) -> Result<(Value, Vec<SharedBytes>, usize), String> {
        let mut json = src.json.clone();
        let mut buffers = src.buffers.clone();
        let mut changed = vec![false; buffers.len()];
        let n = add_target(
            &mut json,
            &mut buffers,
            &mut changed,
            g,
            &src.set_accessors,
            name,
        )?;
        assert_eq!(changed, vec![n > 0; buffers.len()]);
        Ok((json, buffers, n))
    }

    fn read3(json: &Value, buffers: &[SharedBytes], a: &Value) -> Vec<[f32; 3]> {
        accessor::read_f32::<3>(json, buffers, a.as_u64().expect("an index") as usize)
            .expect("reads")
    }

    fn read1(json: &Value, buffers: &[SharedBytes], a: &Value) -> Vec<f32> {
        accessor::read_f32::<1>(json, buffers, a.as_u64().expect("an index") as usize)
            .expect("reads")
            .into_iter()
            .map(|[x]| x)
            .collect()
    }

    #[test]
    fn the_target_holds_the_edit_and_every_weight_list_grows_by_a_zero() {
        let (src, mut g) = morphed_file();
        assert_eq!(g.sets.len(), 2);
        g.sets[0].positions[2].z += 0.25;
        let (json, buffers, n) = with_target(&src, &g, "bulge").expect("adds");
        assert_eq!(n, 1);
        // the source's bytes are all still there, the new data after them
        assert_eq!(buffers[0][..src.buffers[0].len()], src.buffers[0][..]);
        let mesh = &json["meshes"][0];
        let p0 = &mesh["primitives"][0];
        assert_eq!(
            p0["attributes"],
            src.json["meshes"][0]["primitives"][0]["attributes"]
        );
        assert_eq!(p0["targets"].as_array().expect("targets").len(), 2);
        let new = &p0["targets"][1];
        let deltas = read3(&json, &buffers, &new["POSITION"]);
        assert_eq!(deltas, [[0.0; 3], [0.0; 3], [0.0, 0.0, 0.25]]);
        let acc = &json["accessors"][new["POSITION"].as_u64().expect("index") as usize];
        assert_eq!(acc["min"], json!([0.0, 0.0, 0.0]));
        assert_eq!(acc["max"], json!([0.0, 0.0, 0.25]));
        // the normal turns (the triangle tilts out of z = 0) by after − before
        let dn = read3(&json, &buffers, &new["NORMAL"]);
        let tilted = Vec3::X.cross(Vec3::new(0.0, 1.0, 0.25)).normalize();
        assert!((Vec3::from_array(dn[0]) + Vec3::Z - tilted).length() < 1e-6);
        // the unedited primitive gets zeros (one sparse zero) of its own count
        let p1 = &mesh["primitives"][1];
        let zero = &p1["targets"][1]["POSITION"];
        let acc = &json["accessors"][zero.as_u64().expect("index") as usize];
        assert!(acc.get("bufferView").is_none());
        assert_eq!(acc["sparse"]["count"], 1);
        assert_eq!(read3(&json, &buffers, zero), [[0.0; 3]; 3]);
        assert!(
            p1["targets"][1].get("NORMAL").is_none(),
            "p1 has no normals"
        );
        assert_eq!(mesh["extras"]["targetNames"], json!(["target 0", "bulge"]));
        assert_eq!(mesh["weights"], json!([0.25, 0.0]));
        assert_eq!(json["nodes"][0]["weights"], json!([0.5, 0.0]));
        // LINEAR: one 0 per keyframe
        let linear = &json["animations"][0]["samplers"][0]["output"];
        assert_eq!(read1(&json, &buffers, linear), [0.1, 0.0, 0.9, 0.0]);
        let acc = &json["accessors"][linear.as_u64().expect("index") as usize];
        // bounds are written as f32 values (0.9f32 prints as 0.9)
        let bound = |k: &str| acc[k][0].as_f64().map(|x| x as f32);
        assert_eq!(
            (&acc["count"], bound("min"), bound("max")),
            (&json!(4), Some(0.0), Some(0.9f32))
        );
        // the same accessor and view (which only it used), now over the new bytes
        assert_eq!(linear, &src.json["animations"][0]["samplers"][0]["output"]);
        let view = &src.json["accessors"][linear.as_u64().expect("index") as usize]["bufferView"];
        assert_eq!(&acc["bufferView"], view);
        // CUBICSPLINE: after each in-tangent, value and out-tangent, in the file's own u8
        let cubic = &json["animations"][1]["samplers"][0]["output"];
        let acc = &json["accessors"][cubic.as_u64().expect("index") as usize];
        assert_eq!(
            (&acc["componentType"], &acc["count"], &acc["normalized"]),
            (&json!(5121), &json!(12), &json!(true))
        );
        assert_eq!((&acc["min"], &acc["max"]), (&json!([0.0]), &json!([60])));
        let view = &json["bufferViews"][acc["bufferView"].as_u64().expect("view") as usize];
        let start = view["byteOffset"].as_u64().expect("offset") as usize;
        assert_eq!(
            buffers[0][start..start + 12],
            [10, 0, 20, 0, 30, 0, 40, 0, 50, 0, 60, 0]
        );
    }

    #[test]
    fn sparse_weight_outputs_are_decoded_and_written_as_float() {
        let mut b = Bin::default();
        let indices = b.add(&2u16.to_le_bytes(), json!({}));
        let values = b.add(&0.7f32.to_le_bytes(), json!({}));
        let view = |i: usize| b.accessors[i]["bufferView"].clone();
        let json = json!({
            "bufferViews": b.views,
            "accessors": [{
                "componentType": 5126, "count": 4, "type": "SCALAR",
                "sparse": { "count": 1,
                    "indices": { "bufferView": view(indices), "componentType": 5123 },
                    "values": { "bufferView": view(values) } }
            }],
        });
        let ext = extended_output(&json, &[b.bytes.clone().into()], 0, 2).expect("reads");
        assert_eq!(ext.component_type, accessor::FLOAT);
        let expect = [0.0, 0.0, 0.0, 0.7, 0.0, 0.0];
        assert_eq!(ext.decoded.as_deref(), Some(&expect[..]));
        let bytes: Vec<u8> = expect.iter().flat_map(|x: &f32| x.to_le_bytes()).collect();
        assert_eq!(ext.bytes, bytes);
    }

    #[test]
    fn names_must_be_new_and_nothing_is_added_without_an_edit() {
        let (src, mut g) = morphed_file();
        let (json, buffers, n) = with_target(&src, &g, "x").expect("nothing to do");
        assert_eq!((n, &json, &buffers), (0, &src.json, &src.buffers));
        g.sets[1].positions[0].x -= 0.5;
        let (json, buffers, _) = with_target(&src, &g, "first").expect("adds");
        // the target named "first" exists now: adding another by that name is refused
        let again = GltfSource {
            json,
            buffers,
            ..src.clone()
        };
        let err = with_target(&again, &g, "first").expect_err("taken");
        assert!(
            err.contains("mesh 0 already has a morph target named 'first'"),
            "{err}"
        );
        let (json, _, _) = with_target(&again, &g, "second").expect("a new name");
        assert_eq!(
            json["meshes"][0]["extras"]["targetNames"],
            json!(["target 0", "first", "second"])
        );
        assert_eq!(json["meshes"][0]["weights"], json!([0.25, 0.0, 0.0]));
    }

    #[test]
    fn a_weight_animation_that_does_not_match_its_targets_is_refused() {
        let (mut src, mut g) = morphed_file();
        g.sets[0].positions[0].z = 1.0;
        // three outputs for two keyframes of one target
        let out = src.json["animations"][0]["samplers"][0]["output"]
            .as_u64()
            .expect("index");
        src.json["accessors"][out as usize]["count"] = 3.into();
        let err = with_target(&src, &g, "sculpt").expect_err("inconsistent");
        assert!(
            err.contains("animation 0 sampler 0") && err.contains("expected 2"),
            "{err}"
        );
    }

    /// A flat grid of `n`×`n` quads in z = 0, as positions and triangles.
    fn grid(n: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let w = n + 1;
        let positions = (0..w * w)
            .map(|i| Vec3::new((i % w) as f32, (i / w) as f32, 0.0))
            .collect();
        let triangles = (0..n * n)
            .flat_map(|q| {
                let (x, y) = (q % n, q / n);
                let a = y * w + x;
                [[a, a + 1, a + w + 1], [a, a + w + 1, a + w]]
            })
            .collect();
        (positions, triangles)
    }

    #[test]
    fn deltas_are_exactly_zero_where_the_edit_does_not_reach() {
        let (positions, triangles) = grid(8);
        let mut set = VertexSet::new(positions, triangles, None);
        let lifted = 4 * 9 + 4; // the middle vertex
        set.positions[lifted].z += 0.3;
        set.update_normals(&[lifted as u32]);
        let dp = position_deltas(&set);
        for (v, d) in dp.iter().enumerate() {
            let expect = if v == lifted {
                [0.0, 0.0, 0.3f32]
            } else {
                [0.0; 3]
            };
            assert_eq!(d.map(f32::to_bits), expect.map(f32::to_bits), "vertex {v}");
        }
        let (before, after) = normals_before_after(&set);
        assert_eq!(
            after, set.normals,
            "the same normals the baked export writes"
        );
        let dn = normal_deltas(&before, &after);
        let ring = set.normal_region(&[lifted as u32]).vertices;
        for (v, d) in dn.iter().enumerate() {
            if !ring.contains(&(v as u32)) {
                assert_eq!(
                    d.map(f32::to_bits),
                    [0; 3],
                    "vertex {v} is outside the edit"
                );
            }
        }
        assert!(ring.iter().any(|&v| dn[v as usize] != [0.0; 3]));
    }

    #[test]
    fn mostly_zero_deltas_are_stored_sparse_and_read_back_whole() {
        let mut json = json!({ "asset": { "version": "2.0" } });
        let mut buffers = Vec::new();
        let mut changed = Vec::new();
        let mut out = Out {
            json: &mut json,
            buffers: &mut buffers,
            changed: &mut changed,
        };
        let mut data = vec![[0.0f32; 3]; 100];
        data[7] = [1.0, -2.0, 0.5];
        data[90] = [0.0, 0.0, -1.0];
        let sparse = out.vec3_accessor(&data, true);
        let dense_data: Vec<[f32; 3]> = (1..5).map(|i| [i as f32; 3]).collect();
        let dense = out.vec3_accessor(&dense_data, true);
        assert_eq!(changed, [true], "a buffer was created for the data");
        assert!(json["accessors"][sparse].get("sparse").is_some());
        assert!(json["accessors"][dense].get("sparse").is_none());
        assert_eq!(json["accessors"][sparse]["min"], json!([0.0, -2.0, -1.0]));
        assert_eq!(
            accessor::read_f32::<3>(&json, &buffers, sparse).expect("reads"),
            data
        );
        assert_eq!(
            accessor::read_f32::<3>(&json, &buffers, dense).expect("reads"),
            dense_data
        );
        assert_eq!(json["buffers"][0]["byteLength"], buffers[0].len());
    }
}
