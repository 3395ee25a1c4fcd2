//! The design card's glTF reader as an independent check of ours: for every glTF/GLB fixture
//! (and the synthetic scene of [`super::test_util`]), the `gltf` crate's importer and our
//! accessor decoding ([`accessor::read_f32`], [`accessor::read_indices`]) give the same
//! positions, normals, texture coordinates, morph-target displacements and indices, bit for
//! bit.
//!
//! The gltf crate reads POSITION and NORMAL only as float32 (it has no
//! `KHR_mesh_quantization`, and refuses files that require it), so quantized attributes are
//! compared only where it can read them: texture coordinates, which it dequantises itself.

use super::accessor;
use super::test_util;
use crate::document::shared::SharedBytes;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Every `.gltf` and `.glb` under `assets/fixtures`, sorted.
pub(super) fn fixtures() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/fixtures");
    let mut out = Vec::new();
    let mut dirs = vec![root];
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                dirs.push(path);
            } else if matches!(
                path.extension().and_then(|e| e.to_str()),
                Some("gltf" | "glb")
            ) {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

fn bits<const N: usize>(v: &[[f32; N]]) -> Vec<[u32; N]> {
    v.iter().map(|a| a.map(f32::to_bits)).collect()
}

fn is_float(json: &Value, accessor: usize) -> bool {
    json["accessors"][accessor]["componentType"].as_u64() == Some(accessor::FLOAT)
}

/// What one file's comparison covered.
#[derive(Debug, Default, PartialEq, Eq)]
struct Compared {
    positions: usize,
    normals: usize,
    texcoords: usize,
    /// Morph target POSITION and NORMAL displacements.
    targets: usize,
    indices: usize,
}

/// Compares every primitive's accessors as we decode them from our loader's JSON and buffers
/// with the gltf crate's reading of the same file (`doc`, with the buffers it loaded itself);
/// returns how many accessors of each kind were compared.
fn compare(
    name: &str,
    json: &Value,
    buffers: &[SharedBytes],
    doc: &::gltf::Document,
    data: &[::gltf::buffer::Data],
) -> Compared {
    assert_eq!(data.len(), buffers.len(), "{name}: buffer count");
    for (i, (t, o)) in data.iter().zip(buffers).enumerate() {
        // either side may hold more than byteLength (padding, a longer file); those agree
        let declared = json["buffers"][i]["byteLength"].as_u64().unwrap() as usize;
        assert!(
            t.len() >= declared && o.len() >= declared && t[..declared] == o[..declared],
            "{name}: buffer {i} differs"
        );
    }
    let mut done = Compared::default();
    for mesh in doc.meshes() {
        for prim in mesh.primitives() {
            let at = format!("{name}: mesh {} primitive {}", mesh.index(), prim.index());
            let reader = prim.reader(|b| data.get(b.index()).map(|d| &d.0[..]));
            let attr = |semantic: ::gltf::Semantic| prim.get(&semantic).map(|a| a.index());
            if let Some(a) = attr(::gltf::Semantic::Positions).filter(|&a| is_float(json, a)) {
                let ours = accessor::read_f32::<3>(json, buffers, a).unwrap();
                let them: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
                assert_eq!(bits(&ours), bits(&them), "{at}: POSITION");
                done.positions += 1;
            }
            if let Some(a) = attr(::gltf::Semantic::Normals).filter(|&a| is_float(json, a)) {
                let ours = accessor::read_f32::<3>(json, buffers, a).unwrap();
                let them: Vec<[f32; 3]> = reader.read_normals().unwrap().collect();
                assert_eq!(bits(&ours), bits(&them), "{at}: NORMAL");
                done.normals += 1;
            }
            for set in 0.. {
                let Some(a) = attr(::gltf::Semantic::TexCoords(set)) else {
                    break;
                };
                let ours = accessor::read_f32::<2>(json, buffers, a).unwrap();
                let them: Vec<[f32; 2]> = reader.read_tex_coords(set).unwrap().into_f32().collect();
                assert_eq!(bits(&ours), bits(&them), "{at}: TEXCOORD_{set}");
                done.texcoords += 1;
            }
            for (k, (positions, normals, _)) in reader.read_morph_targets().enumerate() {
                let target =
                    &json["meshes"][mesh.index()]["primitives"][prim.index()]["targets"][k];
                for (key, theirs) in [("POSITION", positions), ("NORMAL", normals)] {
                    let Some(theirs) = theirs else { continue };
                    let a = target[key].as_u64().unwrap() as usize;
                    assert!(is_float(json, a), "{at}: target {k} {key} is not float");
                    let ours = accessor::read_f32::<3>(json, buffers, a).unwrap();
                    let theirs: Vec<[f32; 3]> = theirs.collect();
                    assert_eq!(bits(&ours), bits(&theirs), "{at}: target {k} {key}");
                    done.targets += 1;
                }
            }
            if let Some(a) = prim.indices() {
                let ours = accessor::read_indices(json, buffers, a.index()).unwrap();
                let them: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
                assert_eq!(ours, them, "{at}: indices");
                done.indices += 1;
            }
        }
    }
    done
}

/// Extensions the gltf crate refuses when required, and our loader refuses too.
const REFUSED_BY_BOTH: &[&str] = &["KHR_draco_mesh_compression"];

#[test]
fn every_fixture_decodes_as_the_gltf_crate_reads_it() {
    let files = fixtures();
    assert!(files.len() >= 10, "fixtures not found: {files:?}");
    let mut compared = 0;
    for path in &files {
        let name = path.display().to_string();
        let bytes = std::fs::read(path).unwrap();
        let theirs = ::gltf::import(path);
        let ours = super::load(path, bytes.clone(), &mut |_| {});
        let required: Vec<String> = match &theirs {
            Ok((doc, _, _)) => doc.extensions_required().map(str::to_owned).collect(),
            Err(_) => {
                // which extension: read the JSON ourselves, only to say so
                let json = super::container::parse(&bytes).unwrap().json;
                super::string_list(&json, "extensionsRequired")
            }
        };
        if required
            .iter()
            .any(|r| REFUSED_BY_BOTH.contains(&r.as_str()))
        {
            assert!(
                theirs.is_err(),
                "{name}: the gltf crate read a compressed file"
            );
            assert!(ours.is_err(), "{name}: we read a compressed file");
            continue;
        }
        let (doc, data, _) = theirs.unwrap_or_else(|e| panic!("{name}: gltf crate: {e}"));
        let (geometry, source) = ours.unwrap_or_else(|e| panic!("{name}: ours: {e}"));
        let done = compare(&name, &source.json, &source.buffers, &doc, &data);
        assert!(done.positions > 0, "{name}: no POSITION compared: {done:?}");
        // the positions we sculpt are the ones compared above
        for (set, &acc) in geometry.sets.iter().zip(source.position_accessors()) {
            let them = accessor::read_f32::<3>(&source.json, &source.buffers, acc).unwrap();
            let ours: Vec<[f32; 3]> = set.positions.iter().map(|p| p.to_array()).collect();
            assert_eq!(bits(&ours), bits(&them), "{name}: set of accessor {acc}");
        }
        compared += 1;
    }
    assert!(compared >= 10, "only {compared} files compared");
}

#[test]
fn the_synthetic_scene_decodes_as_the_gltf_crate_reads_it() {
    let synthetic = test_util::synthetic();
    let parsed = super::container::parse(&synthetic.glb).unwrap();
    let (json, bin) = (parsed.json, parsed.bin);
    let mut json = json;
    // the gltf crate refuses a file that requires KHR_mesh_quantization; without the
    // requirement it reads the float, sparse and quantized-texcoord accessors (the quantized
    // positions and normals are not compared: it reads those as float32 only)
    super::drop_extension(&mut json, "KHR_mesh_quantization");
    let glb = super::glb_bytes(&json, bin.as_deref().unwrap_or_default()).unwrap();
    let (doc, data, _) = ::gltf::import_slice(&glb).unwrap();
    let (_, source) = super::load(Path::new("synthetic.glb"), glb.clone(), &mut |_| {}).unwrap();
    let done = compare("synthetic", &source.json, &source.buffers, &doc, &data);
    assert!(
        done.positions >= 2 && done.indices >= 2,
        "the sparse and fan primitives were compared: {done:?}"
    );
}
