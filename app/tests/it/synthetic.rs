//! Quantized, sparse, strip, fan and line primitives (a generated file; see
//! `document::gltf::test_util`).

use crate::fixtures::scratch;
use glam::Vec3;
use kelvin_sculpt::document::gltf::test_util::synthetic;
use kelvin_sculpt::document::{Document, Format};
use std::path::Path;

fn load(bytes: Vec<u8>) -> Document {
    Document::from_bytes(Path::new("synthetic.glb"), Format::Glb, bytes, &mut |_| {}).unwrap()
}

#[test]
fn quantized_sparse_strip_and_fan_primitives_decode_to_the_expected_positions() {
    let s = synthetic();
    let doc = load(s.glb.clone());
    let g = &doc.geometry;
    assert_eq!(
        g.sets.len(),
        3,
        "quantized, sparse, fan (the line primitive is not sculpted)"
    );
    assert_eq!(g.sets[0].positions, s.quantized);
    assert_eq!(g.sets[1].positions, s.sparse);
    assert_eq!(g.sets[2].positions, s.fan);
    // the i8 normals dequantise to +Z
    // strip of 4 vertices: 2 triangles, alternating winding; fan of 5: 3 triangles
    assert_eq!(g.sets[1].triangles, vec![[0, 1, 2], [2, 1, 3]]);
    assert_eq!(g.sets[2].triangles, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
    // the quantized node's scale brings positions to world units
    let w = g.world_positions[g.instances[0].world_offset as usize + 2];
    assert!((w - Vec3::new(1.0, 1.0, 0.0)).length() < 1e-6);
}

#[test]
fn edited_quantized_and_sparse_positions_are_written_as_float32() {
    let dir = scratch("synthetic");
    let mut doc = load(synthetic().glb);
    for set in &mut doc.geometry.sets {
        for p in &mut set.positions {
            *p += Vec3::new(0.125, -0.5, 0.25);
        }
        set.recompute_all_normals();
    }
    let expected: Vec<Vec<Vec3>> = doc
        .geometry
        .sets
        .iter()
        .map(|s| s.positions.clone())
        .collect();
    for ext in ["glb", "gltf"] {
        let out = dir.join(format!("edited.{ext}"));
        doc.save(&out, false).unwrap();
        let again = Document::open(&out, &mut |_| {}).unwrap();
        let got: Vec<Vec<Vec3>> = again
            .geometry
            .sets
            .iter()
            .map(|s| s.positions.clone())
            .collect();
        assert_eq!(got, expected, "{ext}");
        let kelvin_sculpt::document::Source::Gltf(src) = &again.source else {
            panic!()
        };
        let json = src.json();
        for acc in src.position_accessors() {
            assert_eq!(json["accessors"][acc]["componentType"], 5126);
            assert!(json["accessors"][acc].get("sparse").is_none());
        }
        // nothing needs KHR_mesh_quantization any more
        assert!(json.get("extensionsRequired").is_none(), "{ext}: {json}");
    }
}

/// The synthetic file with its JSON changed by `edit` (BIN chunk kept).
fn variant(edit: impl FnOnce(&mut serde_json::Value, &mut Vec<u8>)) -> Vec<u8> {
    let glb = synthetic().glb;
    let json_len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    let mut json: serde_json::Value = serde_json::from_slice(&glb[20..20 + json_len]).unwrap();
    let mut bin = glb[20 + json_len + 8..].to_vec();
    edit(&mut json, &mut bin);
    kelvin_sculpt::document::gltf::glb_bytes(&json, &bin).unwrap()
}

fn load_err(bytes: Vec<u8>) -> String {
    Document::from_bytes(Path::new("variant.glb"), Format::Glb, bytes, &mut |_| {})
        .map(|_| ())
        .unwrap_err()
        .to_string()
}

#[test]
fn refusals_name_the_problem() {
    let meshopt = variant(|j, _| {
        j["extensionsUsed"] = serde_json::json!(["EXT_meshopt_compression"]);
        j["extensionsRequired"] = serde_json::json!(["EXT_meshopt_compression"]);
    });
    assert!(load_err(meshopt).contains("meshopt compression"));
    let out_of_range = variant(|_, bin| {
        // the u8 index buffer of primitive 0 sits after 32 + 16 bytes of positions and normals
        bin[48] = 200;
    });
    let e = load_err(out_of_range);
    assert!(
        e.contains("index 200 out of range") && e.contains("variant.glb"),
        "{e}"
    );
    let nan = variant(|_, bin| {
        // first float of the sparse primitive's base positions: after 32 + 16 + 8 (6 padded)
        bin[56..60].copy_from_slice(&f32::NAN.to_le_bytes());
    });
    assert!(load_err(nan).contains("non-finite"));
    let short = variant(|j, _| j["buffers"][0]["byteLength"] = 100_000.into());
    assert!(load_err(short).contains("truncated"));
    let no_triangles = variant(|j, _| {
        for m in j["meshes"].as_array_mut().unwrap() {
            for p in m["primitives"].as_array_mut().unwrap() {
                p["mode"] = 0.into();
            }
        }
    });
    assert!(load_err(no_triangles).contains("no triangles"));
}
