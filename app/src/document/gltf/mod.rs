//! glTF 2.0 (`.gltf` with external or `data:` buffers, and `.glb`), imported for sculpting and
//! exported losslessly.
//!
//! The JSON is kept as a `serde_json::Value`, so every node, material, animation, skin,
//! extension and unknown field survives untouched; export changes only the POSITION, NORMAL
//! and TANGENT data of edited vertex sets and those accessors' min/max. Plain float32
//! attributes are overwritten where they lie (same layout); quantized or sparse ones get a new
//! float32 buffer view at the end of buffer 0.

mod accessor;
mod container;
#[cfg(test)]
mod differential;
pub mod fresh;
pub mod morph;
mod nodes;
mod patched;
mod refined;
pub mod test_util;
mod textures;

use super::ExportOptions;
use super::companions::{Companions, Referrer};
use super::error::{LoadError, LoadErrorKind, SaveError, SaveErrorKind};
use super::geometry::{Geometry, Instance, Surface, VertexSet};
use super::paths;
use super::save::{Transaction, output_stem};
use crate::document::shared::{SharedArray, SharedBytes};
use glam::{Vec3, Vec4};
use patched::Buffers;
use serde_json::Value;
use std::borrow::Cow;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub use container::OutputKind;

/// A GLB file from a glTF JSON value and its BIN chunk.
pub fn glb_bytes(json: &Value, bin: &[u8]) -> Result<Vec<u8>, String> {
    container::write_glb(json, bin)
}

/// Extensions that change how geometry is stored, which we cannot decode.
const COMPRESSION: [(&str, &str); 3] = [
    ("KHR_draco_mesh_compression", "Draco"),
    ("EXT_meshopt_compression", "meshopt"),
    ("KHR_meshopt_compression", "meshopt"),
];

/// Where a buffer's bytes came from.
#[derive(Debug, Clone, PartialEq)]
enum BufferOrigin {
    /// The GLB BIN chunk.
    Binary,
    /// A `data:` URI inside the JSON.
    DataUri,
    /// A file, by its URI (relative to the source file's folder).
    External(String),
}

/// What export needs: the original JSON and buffers, and how the sets map onto accessors.
#[derive(Debug, Clone)]
pub struct GltfSource {
    json: Value,
    /// The JSON's bytes as loaded: what export writes while the JSON is unchanged.
    json_text: Vec<u8>,
    buffers: Vec<SharedBytes>,
    origins: Vec<BufferOrigin>,
    base_dir: PathBuf,
    /// The POSITION accessor of each vertex set.
    set_accessors: Vec<usize>,
    /// NORMAL accessors to rewrite from a set's normals.
    normal_links: Vec<(usize, usize)>,
    /// TANGENT accessors to re-orthogonalise against a set's normals.
    tangent_links: Vec<(usize, usize)>,
    /// The TEXCOORD_0 accessor of each instance's primitive, if it has one (for OBJ export).
    instance_texcoords: Vec<Option<usize>>,
    /// The (mesh, primitive) of each instance (for its material's texture coordinates).
    instance_primitives: Vec<(usize, usize)>,
    /// Whether the file was a GLB.
    pub was_binary: bool,
}

/// How [`GltfSource::export_as`] writes.
#[derive(Debug, Clone, Copy)]
struct Export {
    kind: OutputKind,
    overwrite: bool,
    copy_first: bool,
}

fn get_u64(v: &Value, key: &str) -> Option<u64> {
    v.get(key).and_then(Value::as_u64)
}

fn array<'a>(json: &'a Value, key: &str) -> &'a [Value] {
    json.get(key)
        .and_then(Value::as_array)
        .map_or(&[], Vec::as_slice)
}

fn string_list(json: &Value, key: &str) -> Vec<String> {
    array(json, key)
        .iter()
        .filter_map(Value::as_str)
        .map(str::to_owned)
        .collect()
}

/// Triangles of a primitive (strips and fans converted); `None` for points and lines.
fn primitive_triangles(mode: u64, indices: Vec<u32>) -> Option<Vec<[u32; 3]>> {
    match mode {
        // the index array itself when it holds whole triangles (no 240 MB copy at 10M)
        4 => Some(
            bytemuck::try_cast_vec(indices).unwrap_or_else(|(_, indices)| {
                indices
                    .chunks_exact(3)
                    .map(|c| [c[0], c[1], c[2]])
                    .collect()
            }),
        ),
        5 => Some(
            (2..indices.len())
                .map(|i| {
                    let (a, b, c) = (indices[i - 2], indices[i - 1], indices[i]);
                    if i % 2 == 0 { [a, b, c] } else { [b, a, c] }
                })
                .collect(),
        ),
        6 => Some(
            (2..indices.len())
                .map(|i| [indices[0], indices[i - 1], indices[i]])
                .collect(),
        ),
        _ => None,
    }
}

/// Parses a glTF or GLB file's bytes; `progress` gets fractions in [0, 1].
pub fn load(
    path: &Path,
    bytes: Vec<u8>,
    progress: &mut dyn FnMut(f32),
) -> Result<(Geometry, GltfSource), LoadError> {
    let bad = |why: String| LoadError::malformed(path, why);
    let container::Parsed {
        json,
        json_text,
        bin,
        was_binary,
    } = container::parse_owned(bytes).map_err(bad)?;
    progress(0.1);
    let required = string_list(&json, "extensionsRequired");
    for (ext, name) in COMPRESSION {
        if required.iter().any(|r| r == ext) {
            return Err(LoadError::new(
                path,
                LoadErrorKind::Unsupported(format!(
                    "the file uses {name} compression ({ext}), which Kelvin Sculpt cannot decode; \
                     decompress it first (for example with gltf-transform, or by exporting again \
                     without compression)"
                )),
            ));
        }
    }
    let base_dir = path
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    let mut buffers = Vec::new();
    let mut origins = Vec::new();
    let mut bin = bin;
    for (i, b) in array(&json, "buffers").iter().enumerate() {
        let len = get_u64(b, "byteLength")
            .ok_or_else(|| bad(format!("buffer {i} has no byteLength")))?
            as usize;
        let (data, origin) = match b.get("uri").and_then(Value::as_str) {
            None if i == 0 && was_binary => {
                let data = bin
                    .take()
                    .ok_or_else(|| bad("the GLB has no BIN chunk for buffer 0".into()))?;
                (data, BufferOrigin::Binary)
            }
            None => return Err(bad(format!("buffer {i} has no uri"))),
            Some(uri) if uri.starts_with("data:") => (
                container::decode_data_uri(uri).map_err(|e| bad(format!("buffer {i}: {e}")))?,
                BufferOrigin::DataUri,
            ),
            Some(uri) => {
                let file = base_dir.join(container::percent_decode(uri));
                let data = super::read::read_file(&file).map_err(|source| {
                    LoadError::new(
                        path,
                        LoadErrorKind::Io {
                            what: format!("buffer {i} ({})", file.display()),
                            source,
                        },
                    )
                })?;
                (data, BufferOrigin::External(uri.to_owned()))
            }
        };
        if data.len() < len {
            return Err(bad(format!(
                "buffer {i} is truncated: byteLength {len} but only {} bytes",
                data.len()
            )));
        }
        buffers.push(SharedBytes::new(data));
        origins.push(origin);
    }
    progress(0.4);
    let (geometry, links) = build_geometry(path, &json, &buffers)?;
    progress(1.0);
    Ok((
        geometry,
        GltfSource {
            json,
            json_text,
            buffers,
            origins,
            base_dir,
            set_accessors: links.set_accessors,
            normal_links: links.normal_links,
            tangent_links: links.tangent_links,
            instance_texcoords: links.instance_texcoords,
            instance_primitives: links.instance_primitives,
            was_binary,
        },
    ))
}

/// How the geometry maps back onto the file's accessors (see [`GltfSource`]'s fields).
struct Links {
    set_accessors: Vec<usize>,
    normal_links: Vec<(usize, usize)>,
    tangent_links: Vec<(usize, usize)>,
    instance_texcoords: Vec<Option<usize>>,
    instance_primitives: Vec<(usize, usize)>,
}

/// A vertex set being gathered: POSITION accessor, positions, triangles, loaded normals.
type PendingSet = (usize, Vec<[f32; 3]>, Vec<[u32; 3]>, Option<Vec<[f32; 3]>>);

fn build_geometry(
    path: &Path,
    json: &Value,
    buffers: &[SharedBytes],
) -> Result<(Geometry, Links), LoadError> {
    let bad = |why: String| LoadError::malformed(path, why);
    let nodes = array(json, "nodes");
    let meshes = array(json, "meshes");
    let placed = nodes::placed(json).map_err(bad)?;
    let mut sets: Vec<PendingSet> = Vec::new();
    let mut set_of_accessor: HashMap<usize, usize> = HashMap::new();
    let mut tri_lists: HashMap<(usize, Option<u64>, u64), std::ops::Range<usize>> = HashMap::new();
    let mut normal_links = Vec::new();
    let mut tangent_links = Vec::new();
    let mut instances = Vec::new();
    let mut instance_material: Vec<Option<u32>> = Vec::new();
    let mut instance_texcoords: Vec<Option<usize>> = Vec::new();
    let mut instance_primitives = Vec::new();
    for (n, world) in placed {
        let node = &nodes[n];
        let Some(m) = get_u64(node, "mesh") else {
            continue;
        };
        let mesh = meshes
            .get(m as usize)
            .ok_or_else(|| bad(format!("node {n} uses missing mesh {m}")))?;
        for (p, prim) in array(mesh, "primitives").iter().enumerate() {
            let mode = get_u64(prim, "mode").unwrap_or(4);
            let attrs = prim.get("attributes");
            let Some(pos) = attrs
                .and_then(|a| get_u64(a, "POSITION"))
                .map(|x| x as usize)
            else {
                continue;
            };
            if !matches!(mode, 4..=6) {
                continue; // points and lines are kept in the file but not sculpted
            }
            let acc_err = |e: String| bad(format!("mesh {m} primitive {p}: {e}"));
            let set = match set_of_accessor.get(&pos) {
                Some(&s) => s,
                None => {
                    let positions = accessor::read_f32::<3>(json, buffers, pos).map_err(acc_err)?;
                    if let Some(i) = positions
                        .iter()
                        .position(|p| !p.iter().all(|x| x.is_finite()))
                    {
                        return Err(LoadError::new(
                            path,
                            LoadErrorKind::NonFinitePosition { index: i },
                        ));
                    }
                    let normals = match attrs.and_then(|a| get_u64(a, "NORMAL")) {
                        Some(na) => {
                            let ns = accessor::read_f32::<3>(json, buffers, na as usize)
                                .map_err(acc_err)?;
                            (ns.len() == positions.len()).then_some(ns)
                        }
                        None => None,
                    };
                    sets.push((pos, positions, Vec::new(), normals));
                    set_of_accessor.insert(pos, sets.len() - 1);
                    sets.len() - 1
                }
            };
            let count = sets[set].1.len();
            if let Some(na) = attrs.and_then(|a| get_u64(a, "NORMAL"))
                && !normal_links.contains(&(set, na as usize))
            {
                normal_links.push((set, na as usize));
            }
            if let Some(ta) = attrs.and_then(|a| get_u64(a, "TANGENT"))
                && !tangent_links.contains(&(set, ta as usize))
            {
                tangent_links.push((set, ta as usize));
            }
            let idx_acc = get_u64(prim, "indices");
            let key = (set, idx_acc, mode);
            let range = match tri_lists.get(&key) {
                Some(r) => r.clone(),
                None => {
                    let indices = match idx_acc {
                        Some(i) => {
                            accessor::read_indices(json, buffers, i as usize).map_err(acc_err)?
                        }
                        None => (0..count as u32).collect(),
                    };
                    if let Some(&bad_index) = indices.iter().find(|&&i| i as usize >= count) {
                        return Err(acc_err(format!(
                            "index {bad_index} out of range ({count} vertices)"
                        )));
                    }
                    let tris = primitive_triangles(mode, indices).unwrap_or_default();
                    let list = &mut sets[set].2;
                    let start = list.len();
                    if list.is_empty() {
                        *list = tris;
                    } else {
                        list.extend(tris);
                    }
                    let r = start..list.len();
                    tri_lists.insert(key, r.clone());
                    r
                }
            };
            if range.is_empty() {
                continue;
            }
            let name = node
                .get("name")
                .and_then(Value::as_str)
                .map_or_else(|| format!("node {n}"), str::to_owned);
            instance_material.push(get_u64(prim, "material").map(|m| m as u32));
            instance_texcoords.push(
                attrs
                    .and_then(|a| get_u64(a, "TEXCOORD_0"))
                    .map(|a| a as usize),
            );
            instance_primitives.push((m as usize, p));
            instances.push(Instance {
                set,
                world_from_local: world,
                local_from_world: world.inverse(),
                triangles: range,
                world_offset: 0,
                label: format!("{name} / mesh {m} primitive {p}"),
            });
        }
    }
    if instances.is_empty() {
        return Err(LoadError::new(path, LoadErrorKind::NoTriangles));
    }
    let set_accessors: Vec<usize> = sets.iter().map(|s| s.0).collect();
    // a NORMAL or TANGENT accessor that is also some set's POSITION is not rewritten from
    // normals (export would overwrite those positions; found by the round-trip fuzzer)
    normal_links.retain(|l: &(usize, usize)| !set_accessors.contains(&l.1));
    tangent_links.retain(|l: &(usize, usize)| !set_accessors.contains(&l.1));
    let vertex_sets = sets
        .into_iter()
        .enumerate()
        .map(|(s, (pos, p, t, n))| {
            let normals: Option<Vec<Vec3>> =
                n.map(|n| n.into_iter().map(Vec3::from_array).collect());
            let positions: Vec<Vec3> = p.into_iter().map(Vec3::from_array).collect();
            // one list from one plain index accessor: the buffer may already hold it as is
            let mut lists = tri_lists.iter().filter(|(key, _)| key.0 == s);
            let index_accessor = match (lists.next(), lists.next()) {
                (Some((&(_, Some(i), 4), _)), None) => Some(i as usize),
                _ => None,
            };
            let original = view_of_buffer(json, buffers, Some(pos), &positions)
                .unwrap_or_else(|| positions.clone().into());
            let triangles =
                view_of_buffer(json, buffers, index_accessor, &t).unwrap_or_else(|| t.into());
            VertexSet::from_loaded(positions, original, triangles, normals.as_deref())
        })
        .collect();
    let mut geometry = Geometry::new(vertex_sets, instances);
    geometry.set_surfaces(surfaces(json), |i, _| instance_material[i]);
    Ok((
        geometry,
        Links {
            set_accessors,
            normal_links,
            tangent_links,
            instance_texcoords,
            instance_primitives,
        },
    ))
}

/// `values` as a view of the bytes of `accessor`, when they hold exactly those values (plain
/// little-endian float32 positions, u32 triangle indices, tightly packed): the source keeps
/// its buffers for export anyway, so the view saves a copy.
fn view_of_buffer<T: bytemuck::Pod>(
    json: &Value,
    buffers: &[SharedBytes],
    accessor: Option<usize>,
    values: &[T],
) -> Option<SharedArray<T>> {
    let (b, range) = accessor::packed_range(json, buffers, accessor?)?;
    let range = range.start..range.start.checked_add(size_of_val(values))?;
    SharedArray::view_if_equal(buffers.get(b)?, range, values)
}

/// The file's materials with their `pbrMetallicRoughness.baseColorFactor` (white when absent,
/// as the spec says).
fn surfaces(json: &Value) -> Vec<Surface> {
    array(json, "materials")
        .iter()
        .map(|m| {
            let factor = m
                .get("pbrMetallicRoughness")
                .and_then(|p| p.get("baseColorFactor"))
                .and_then(Value::as_array);
            let mut base_color = [1.0f32; 4];
            if let Some(f) = factor.filter(|f| f.len() == 4) {
                for (c, v) in base_color.iter_mut().zip(f) {
                    *c = v.as_f64().unwrap_or(1.0).clamp(0.0, 1.0) as f32;
                }
            }
            Surface {
                name: m
                    .get("name")
                    .and_then(Value::as_str)
                    .unwrap_or("")
                    .to_owned(),
                base_color,
            }
        })
        .collect()
}

/// Whether `KHR_mesh_quantization` is still needed: some attribute the core spec requires to be
/// float (POSITION, NORMAL, TANGENT, in primitives or morph targets) is not.
fn quantization_still_needed(json: &Value) -> bool {
    let non_float = |acc: u64| {
        accessor::accessor(json, acc as usize)
            .is_ok_and(|a| get_u64(a, "componentType") != Some(accessor::FLOAT))
    };
    let check = |attrs: &Value| {
        ["POSITION", "NORMAL", "TANGENT"]
            .iter()
            .any(|k| get_u64(attrs, k).is_some_and(non_float))
            || attrs.as_object().is_some_and(|o| {
                o.iter().any(|(k, v)| {
                    k.starts_with("TEXCOORD_")
                        && v.as_u64().is_some_and(|a| {
                            accessor::accessor(json, a as usize).is_ok_and(|acc| {
                                let ct = get_u64(acc, "componentType");
                                let norm = acc
                                    .get("normalized")
                                    .and_then(Value::as_bool)
                                    .unwrap_or(false);
                                !(ct == Some(accessor::FLOAT)
                                    || (norm && matches!(ct, Some(5121 | 5123))))
                            })
                        })
                })
            })
    };
    array(json, "meshes")
        .iter()
        .flat_map(|m| array(m, "primitives"))
        .any(|p| p.get("attributes").is_some_and(check) || array(p, "targets").iter().any(check))
}

fn drop_extension(json: &mut Value, name: &str) {
    for key in ["extensionsUsed", "extensionsRequired"] {
        if let Some(list) = json.get_mut(key).and_then(Value::as_array_mut) {
            list.retain(|e| e.as_str() != Some(name));
            if list.is_empty()
                && let Some(o) = json.as_object_mut()
            {
                o.remove(key);
            }
        }
    }
}

impl GltfSource {
    /// The bytes to write for `json`: the source's own text while nothing in the JSON changed
    /// (whitespace, key order and number spelling included), else `json` serialised, pretty
    /// for a `.gltf` whose source was laid out on several lines. Either way every number the
    /// edit did not touch keeps its source text (serde_json's `arbitrary_precision`).
    fn json_bytes(&self, json: &Value, text_file: bool) -> Result<Vec<u8>, String> {
        // (a GLB's JSON chunk keeps its padding; a .gltf from a GLB source always changes)
        if *json == self.json {
            return Ok(self.json_text.clone());
        }
        let pretty = text_file && (self.was_binary || self.json_text.contains(&b'\n'));
        if pretty {
            serde_json::to_vec_pretty(json)
        } else {
            serde_json::to_vec(json)
        }
        .map_err(|e| e.to_string())
    }

    /// Accessor index of each set's POSITION.
    pub fn position_accessors(&self) -> &[usize] {
        &self.set_accessors
    }

    /// A per-vertex attribute `name` of each vertex set, as one number per vertex (the first
    /// component of a vector attribute, dequantised where it is normalised): what
    /// `--mask-from-attribute` reads. A set none of whose primitives has the attribute gets
    /// `None`; an attribute that cannot be read, or whose count is not the set's, is an error.
    pub fn vertex_attribute(
        &self,
        geometry: &Geometry,
        name: &str,
    ) -> Result<Vec<Option<Vec<f32>>>, String> {
        let mut found = vec![None; self.set_accessors.len()];
        for mesh in array(&self.json, "meshes") {
            for prim in array(mesh, "primitives") {
                let attrs = prim.get("attributes");
                let (Some(pos), Some(acc)) = (
                    attrs.and_then(|a| get_u64(a, "POSITION")),
                    attrs.and_then(|a| get_u64(a, name)),
                ) else {
                    continue;
                };
                let Some(s) = self.set_accessors.iter().position(|&a| a as u64 == pos) else {
                    continue;
                };
                if found[s].is_some() {
                    continue;
                }
                let acc = acc as usize;
                let values: Vec<f32> = accessor::read_f32::<1>(&self.json, &self.buffers, acc)
                    .map(|v| v.into_iter().map(|[x]| x).collect())
                    .or_else(|_| {
                        accessor::read_f32::<2>(&self.json, &self.buffers, acc)
                            .map(|v| v.into_iter().map(|x| x[0]).collect())
                    })
                    .or_else(|_| {
                        accessor::read_f32::<3>(&self.json, &self.buffers, acc)
                            .map(|v| v.into_iter().map(|x| x[0]).collect())
                    })
                    .or_else(|_| {
                        accessor::read_f32::<4>(&self.json, &self.buffers, acc)
                            .map(|v| v.into_iter().map(|x| x[0]).collect())
                    })
                    .map_err(|e| format!("attribute {name} (accessor {acc}): {e}"))?;
                let count = geometry.sets.get(s).map_or(0, |set| set.positions.len());
                if values.len() != count {
                    return Err(format!(
                        "attribute {name} (accessor {acc}) has {} values for {count} vertices",
                        values.len()
                    ));
                }
                found[s] = Some(values);
            }
        }
        Ok(found)
    }

    /// The JSON as loaded (for `info`).
    pub fn json(&self) -> &Value {
        &self.json
    }

    /// Each instance's TEXCOORD_0, for formats that store texture coordinates per corner
    /// (OBJ): the distinct coordinate arrays, and per instance the index of its array, one
    /// (u, v) per vertex of its set. An instance whose primitive has no TEXCOORD_0, or one that
    /// cannot be read or does not match the vertex count, has none: the glTF export keeps the
    /// accessor as it is, and the OBJ writes that instance's corners without coordinates.
    pub fn instance_texcoords(
        &self,
        geometry: &Geometry,
    ) -> (Vec<Vec<[f32; 2]>>, Vec<Option<usize>>) {
        let mut arrays = Vec::new();
        let mut read: HashMap<(usize, usize), Option<usize>> = HashMap::new();
        let per_instance = geometry
            .instances
            .iter()
            .zip(&self.instance_texcoords)
            .map(|(inst, &acc)| {
                let acc = acc?;
                let count = geometry.sets[inst.set].positions.len();
                *read.entry((acc, count)).or_insert_with(|| {
                    let uv = accessor::read_f32::<2>(&self.json, &self.buffers, acc).ok()?;
                    (uv.len() == count && uv.iter().flatten().all(|x| x.is_finite())).then(|| {
                        arrays.push(uv);
                        arrays.len() - 1
                    })
                })
            })
            .collect();
        (arrays, per_instance)
    }

    /// Writes the document to `out` as `kind`, changing only what the edits changed (or, with
    /// `options.morph_target`, adding them as a morph target: see [`morph`]), with the files
    /// it names placed in `out`'s folder (all files or none); returns the warnings (absolute
    /// or missing references, kept as they are).
    pub fn export(
        &self,
        geometry: &Geometry,
        out: &Path,
        kind: OutputKind,
        overwrite: bool,
        options: &ExportOptions,
        topology: Option<&crate::document::refine::Topology>,
    ) -> Result<Vec<String>, SaveError> {
        let how = Export {
            kind,
            overwrite,
            copy_first: false,
        };
        self.export_as(geometry, out, how, options, topology)
    }

    /// [`Self::export`]; with `how.copy_first` (tests), the way it was before the source's
    /// buffers were written straight to the file: copied first, each attribute written into
    /// the copy, a GLB's BIN chunk assembled as one array.
    fn export_as(
        &self,
        geometry: &Geometry,
        out: &Path,
        how: Export,
        options: &ExportOptions,
        topology: Option<&crate::document::refine::Topology>,
    ) -> Result<Vec<String>, SaveError> {
        let Export {
            kind,
            overwrite,
            copy_first,
        } = how;
        let fail = |why: String| SaveError::new(out, SaveErrorKind::Unsupported(why));
        let mut json = self.json.clone();
        let mut buffers = Buffers::new(&self.buffers);
        if copy_first {
            buffers.owned();
        }
        let mut changed = vec![false; buffers.len()];
        let mut rewrote_quantized = false;
        /// Writes `data` over accessor `acc` where it lies if it can (while the buffers are the
        /// source's, on the way to the file, borrowing `data`), else into a new view at the
        /// end of buffer 0.
        fn put<'a, const N: usize>(
            json: &mut Value,
            buffers: &mut Buffers<'a>,
            changed: &mut Vec<bool>,
            rewrote_quantized: &mut bool,
            acc: usize,
            data: Cow<'a, [[f32; N]]>,
        ) -> Result<(), String> {
            if accessor::writable_in_place::<N>(json, acc) && buffers.is_owned() {
                let b = accessor::write_in_place(json, buffers.owned(), acc, &data)?;
                changed[b] = true;
            } else if accessor::writable_in_place::<N>(json, acc) {
                let (b, start, stride) =
                    accessor::in_place_target::<N>(json, buffers.current(), acc, data.len())?;
                let values = match data {
                    Cow::Borrowed(d) => Cow::Borrowed(d.as_flattened()),
                    Cow::Owned(d) => Cow::Owned(d.into_flattened()),
                };
                buffers.write_f32(b, start, stride, N, values);
                changed[b] = true;
            } else {
                let owned = buffers.owned();
                accessor::write_new_view(json, owned, acc, &data);
                changed.resize(owned.len(), false);
                changed[0] = true;
                *rewrote_quantized = true;
            }
            Ok(())
        }
        // As a morph target (morph.rs), the edits become a new blend shape and the base
        // attributes are not touched: the baking loop below skips every set.
        if let Some(name) = &options.morph_target {
            morph::add_target(
                &mut json,
                buffers.owned(),
                &mut changed,
                geometry,
                &self.set_accessors,
                name,
            )
            .map_err(fail)?;
        }
        // A subdivided set's primitives get new data altogether (refined.rs); the baking loop
        // below skips those sets.
        if let Some(topology) = topology {
            refined::replace_primitives(
                self,
                &mut json,
                buffers.owned(),
                &mut changed,
                geometry,
                topology,
            )
            .map_err(fail)?;
        }
        let refined = |s: usize| topology.is_some_and(|t| t.is_refined(s));
        for (s, set) in geometry.sets.iter().enumerate() {
            if !set.any_edited() || options.morph_target.is_some() || refined(s) {
                continue;
            }
            let acc = self.set_accessors[s];
            // the positions as they are (Vec3 is three f32s): no copy of a large mesh's
            let data: &[[f32; 3]] = bytemuck::cast_slice(&set.positions);
            put(
                &mut json,
                &mut buffers,
                &mut changed,
                &mut rewrote_quantized,
                acc,
                Cow::Borrowed(data),
            )
            .map_err(fail)?;
            accessor::set_bounds(&mut json, acc, data);
            for &(ns, na) in self.normal_links.iter().filter(|l| l.0 == s) {
                let count = accessor::accessor(&json, na)
                    .ok()
                    .and_then(|a| get_u64(a, "count"));
                if count != Some(set.normals.len() as u64) {
                    continue;
                }
                let data: &[[f32; 3]] = bytemuck::cast_slice(&geometry.sets[ns].normals);
                let had_bounds = json["accessors"][na].get("min").is_some();
                put(
                    &mut json,
                    &mut buffers,
                    &mut changed,
                    &mut rewrote_quantized,
                    na,
                    Cow::Borrowed(data),
                )
                .map_err(fail)?;
                if had_bounds {
                    accessor::set_bounds(&mut json, na, data);
                }
            }
            for &(_, ta) in self.tangent_links.iter().filter(|l| l.0 == s) {
                let Ok(tangents) = accessor::read_f32::<4>(&self.json, &self.buffers, ta) else {
                    continue;
                };
                if tangents.len() != set.normals.len() {
                    continue;
                }
                // Gram–Schmidt against the new normal keeps each tangent unit and orthogonal.
                let data: Vec<[f32; 4]> = tangents
                    .iter()
                    .zip(&set.normals)
                    .map(|(t, n)| {
                        let t4 = Vec4::from_array(*t);
                        let t3 = t4.truncate();
                        let ortho = (t3 - *n * n.dot(t3)).try_normalize().unwrap_or(t3);
                        [
                            ortho.x,
                            ortho.y,
                            ortho.z,
                            if t4.w < 0.0 { -1.0 } else { 1.0 },
                        ]
                    })
                    .collect();
                let had_bounds = json["accessors"][ta].get("min").is_some();
                if had_bounds {
                    accessor::set_bounds(&mut json, ta, &data);
                }
                put(
                    &mut json,
                    &mut buffers,
                    &mut changed,
                    &mut rewrote_quantized,
                    ta,
                    Cow::Owned(data),
                )
                .map_err(fail)?;
            }
        }
        if rewrote_quantized && !quantization_still_needed(&json) {
            drop_extension(&mut json, "KHR_mesh_quantization");
        }
        // the output's files: its images (and buffers) placed in its folder, then itself
        let mut plan = Companions::new(out);
        let mut tx = Transaction::new(plan.out_dir(), overwrite);
        let here = Referrer {
            source_dir: &self.base_dir,
            target_dir: Path::new(""),
        };
        container::place_images(&mut json, &mut plan, &mut tx, here);
        match kind {
            OutputKind::Binary => {
                let lens: Vec<usize> = (0..buffers.len()).map(|i| buffers.byte_len(i)).collect();
                let (json, bases, bin_len) = container::merge_layout(json, &lens);
                let json_bytes = self.json_bytes(&json, false).map_err(fail)?;
                let (head, tail) =
                    container::glb_frame(json_bytes, &json, bin_len).map_err(fail)?;
                #[cfg(test)]
                if copy_first {
                    let bin = container::merged_bytes(buffers.current(), &bases);
                    tx.write(out.to_path_buf(), [head, bin, tail].concat());
                    tx.commit()?;
                    return Ok(plan.into_warnings());
                }
                let buffers = &buffers;
                tx.write_with(out.to_path_buf(), move |w| {
                    w.write_all(&head)?;
                    buffers.write_merged(&bases, w)?;
                    w.write_all(&tail)
                });
            }
            OutputKind::Text => {
                // unedited external buffers first, so the new files' names avoid theirs
                for (i, origin) in self.origins.iter().enumerate() {
                    if matches!(origin, BufferOrigin::External(_)) && !changed[i] {
                        let what = format!("buffer {i}");
                        container::place_uri(
                            &mut json["buffers"][i],
                            &mut plan,
                            &mut tx,
                            here,
                            &what,
                        );
                    }
                }
                let stem = output_stem(out);
                for (i, origin) in self.origins.iter().enumerate() {
                    let needs_file = match origin {
                        BufferOrigin::Binary => true,
                        BufferOrigin::External(_) => changed[i],
                        BufferOrigin::DataUri => false,
                    };
                    if *origin == BufferOrigin::DataUri && changed[i] {
                        json["buffers"][i]["uri"] =
                            container::encode_data_uri(&buffers.to_vec(i)).into();
                    }
                    json["buffers"][i]["byteLength"] = buffers.byte_len(i).into();
                    if needs_file {
                        let name = if i == 0 {
                            format!("{stem}.bin")
                        } else {
                            format!("{stem}_{i}.bin")
                        };
                        let file = plan.generated(Path::new(""), &name);
                        let uri = paths::relative_name(Path::new(""), &file);
                        json["buffers"][i]["uri"] = container::percent_encode(&uri).into();
                        let buffers = &buffers;
                        tx.write_with(plan.path(&file), move |w| buffers.write_buffer(i, w));
                    }
                }
                // buffers added by export (no source buffer existed) go to the main companion
                if self.origins.is_empty() && !buffers.is_empty() {
                    let file = plan.generated(Path::new(""), &format!("{stem}.bin"));
                    let uri = paths::relative_name(Path::new(""), &file);
                    json["buffers"][0]["uri"] = container::percent_encode(&uri).into();
                    let buffers = &buffers;
                    tx.write_with(plan.path(&file), move |w| buffers.write_buffer(0, w));
                }
                tx.write(
                    out.to_path_buf(),
                    self.json_bytes(&json, true).map_err(fail)?,
                );
            }
        }
        tx.commit()?;
        Ok(plan.into_warnings())
    }
}

#[cfg(test)]
mod tests {
    use super::test_util::{self, f32_bytes, glb};
    use super::*;
    use crate::document::{Document, Format, Source};
    use serde_json::json;

    const QUAD: [[f32; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.25],
    ];

    fn u32_bytes(xs: &[u32]) -> Vec<u8> {
        xs.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    fn open(bytes: Vec<u8>) -> Document {
        Document::from_bytes(Path::new("mem.glb"), Format::Glb, bytes, &mut |_| {}).unwrap()
    }

    fn source(doc: &Document) -> &GltfSource {
        match &doc.source {
            Source::Gltf(s) => s,
            Source::Obj(_) => unreachable!("a glb"),
        }
    }

    /// A quad whose float positions and u32 indices are packed in the BIN chunk.
    fn packed_quad(index_lists: &[&[u32]]) -> Vec<u8> {
        let mut bin = f32_bytes(QUAD.as_flattened());
        let mut views = vec![json!({ "buffer": 0, "byteOffset": 0, "byteLength": 48 })];
        let mut accessors =
            vec![json!({ "bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3" })];
        let mut primitives = Vec::new();
        for list in index_lists {
            let offset = bin.len();
            bin.extend(u32_bytes(list));
            views.push(json!({ "buffer": 0, "byteOffset": offset, "byteLength": 4 * list.len() }));
            accessors.push(
                json!({ "bufferView": views.len() - 1, "componentType": 5125,
                                   "count": list.len(), "type": "SCALAR" }),
            );
            primitives
                .push(json!({ "attributes": { "POSITION": 0 }, "indices": accessors.len() - 1 }));
        }
        glb(
            json!({ "asset": { "version": "2.0" }, "scene": 0, "scenes": [{ "nodes": [0] }],
                    "nodes": [{ "mesh": 0 }], "meshes": [{ "primitives": primitives }],
                    "bufferViews": views, "accessors": accessors }),
            &bin,
        )
    }

    /// The loaded positions and triangles of a plain file are its buffer's bytes, the world
    /// triangles are the set's, and an edit and its export leave all three as loaded.
    #[test]
    fn a_plain_files_positions_and_triangles_are_its_buffers_bytes() {
        let mut doc = open(packed_quad(&[&[0, 1, 2, 0, 2, 3]]));
        let want: Vec<Vec3> = QUAD.map(Vec3::from_array).to_vec();
        let g = &doc.geometry;
        let set = &g.sets[0];
        assert!(set.original.is_view() && set.triangles.is_view());
        assert_eq!(set.original, want);
        assert_eq!(set.positions, want);
        assert_eq!(set.triangles, [[0, 1, 2], [0, 2, 3]]);
        assert!(g.world_triangles.shares_with(&set.triangles));
        assert!(doc.appearance.corners.is_empty(), "no texture: no corners");
        let bin = &source(&doc).buffers[0];
        assert!(std::ptr::eq(
            set.original.as_ptr().cast::<u8>(),
            bin.as_ptr()
        ));

        doc.geometry.sets[0].positions[3].z = 2.0;
        doc.geometry.refresh_set(0, &[3]);
        let dir = crate::document::recovery::tests::temp_dir("shared-views");
        let out = dir.join("edited.glb");
        doc.save(&out, false).unwrap();
        let edited = Document::open(&out, &mut |_| {}).unwrap();
        assert_eq!(
            edited.geometry.sets[0].positions[3],
            Vec3::new(0.0, 1.0, 2.0)
        );
        assert_eq!(edited.geometry.sets[0].positions[..3], want[..3]);
        // the export wrote a copy: what the document loaded is as it was
        let set = &doc.geometry.sets[0];
        assert_eq!(set.original, want);
        let src = source(&doc);
        assert_eq!(
            accessor::read_f32::<3>(&src.json, &src.buffers, 0).unwrap(),
            QUAD.to_vec()
        );
        std::fs::remove_dir_all(dir).ok();
    }

    /// Where the bytes are not the arrays (two index lists, u16 indices, interleaved or
    /// sparse positions), the arrays are their own and read as the file says.
    #[test]
    fn arrays_the_buffer_does_not_hold_as_they_are_are_copies() {
        // two primitives over one POSITION accessor: one set, its list the two concatenated;
        // the world still shares the set's list (one copy at offset 0, in order)
        let doc = open(packed_quad(&[&[0, 1, 2], &[0, 2, 3]]));
        let g = &doc.geometry;
        assert!(g.sets[0].original.is_view() && !g.sets[0].triangles.is_view());
        assert_eq!(g.sets[0].triangles, [[0, 1, 2], [0, 2, 3]]);
        assert!(g.world_triangles.shares_with(&g.sets[0].triangles));
        assert_eq!(g.instances.len(), 2);

        // positions interleaved with normals (stride 24), u16 indices
        let mut bin = Vec::new();
        for p in QUAD {
            bin.extend(f32_bytes(&p));
            bin.extend(f32_bytes(&[0.0, 0.0, 1.0]));
        }
        bin.extend([0u16, 1, 2, 0, 2, 3].iter().flat_map(|i| i.to_le_bytes()));
        let doc = open(glb(
            json!({ "asset": { "version": "2.0" }, "scene": 0, "scenes": [{ "nodes": [0] }],
                    "nodes": [{ "mesh": 0 }],
                    "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0, "NORMAL": 1 },
                                                  "indices": 2 }] }],
                    "bufferViews": [
                        { "buffer": 0, "byteOffset": 0, "byteLength": 96, "byteStride": 24 },
                        { "buffer": 0, "byteOffset": 96, "byteLength": 12 }],
                    "accessors": [
                        { "bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3" },
                        { "bufferView": 0, "byteOffset": 12, "componentType": 5126, "count": 4,
                          "type": "VEC3" },
                        { "bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR" }] }),
            &bin,
        ));
        let set = &doc.geometry.sets[0];
        assert!(!set.original.is_view() && !set.triangles.is_view());
        assert_eq!(set.original, QUAD.map(Vec3::from_array).to_vec());
        assert_eq!(set.triangles, [[0, 1, 2], [0, 2, 3]]);

        // the synthetic file: quantized and sparse positions, strips, fans, u8 indices
        let synthetic = test_util::synthetic();
        let doc = open(synthetic.glb);
        let g = &doc.geometry;
        for (set, want) in g.sets.iter().zip([synthetic.quantized, synthetic.sparse]) {
            assert!(!set.original.is_view(), "decoded, not the buffer's bytes");
            assert_eq!(set.original, want);
        }
    }
}
