//! A small synthetic glTF that exercises what the sample files do not: quantized positions
//! and normals (`KHR_mesh_quantization`), a sparse accessor, triangle strips and fans, u8
//! indices, and a line primitive that must be kept but not sculpted. Used by the tests of this
//! crate and of the end-to-end crate.

use glam::Vec3;
use serde_json::json;

/// The synthetic scene as GLB bytes, with the positions each sculptable primitive should read
/// as (in its node's local frame, after dequantisation and sparse substitution).
pub struct Synthetic {
    /// The file.
    pub glb: Vec<u8>,
    /// Expected local positions of primitive 0 (quantized i16 positions, i8 normals).
    pub quantized: Vec<Vec3>,
    /// Expected positions of primitive 1 (float with two sparse substitutions, strip).
    pub sparse: Vec<Vec3>,
    /// Expected positions of primitive 2 (float, fan with u16 indices).
    pub fan: Vec<Vec3>,
}

fn pad(bin: &mut Vec<u8>) {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
}

/// Builds [`Synthetic`].
pub fn synthetic() -> Synthetic {
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut view = |bin: &mut Vec<u8>, bytes: &[u8], stride: Option<usize>| {
        pad(bin);
        let offset = bin.len();
        bin.extend_from_slice(bytes);
        let mut v = json!({ "buffer": 0, "byteOffset": offset, "byteLength": bytes.len() });
        if let Some(s) = stride {
            v["byteStride"] = s.into();
        }
        views.push(v);
        views.len() - 1
    };
    // primitive 0: i16 positions (stride 8, padded), i8 normalized normals (stride 4), u8 indices
    let q: [[i16; 3]; 4] = [[0, 0, 0], [1000, 0, 0], [1000, 1000, 0], [0, 1000, 200]];
    let mut pos_bytes = Vec::new();
    for p in q {
        for c in p {
            pos_bytes.extend_from_slice(&c.to_le_bytes());
        }
        pos_bytes.extend_from_slice(&[0, 0]);
    }
    let v_qpos = view(&mut bin, &pos_bytes, Some(8));
    let normals: Vec<u8> = [[0i8, 0, 127, 0]; 4]
        .iter()
        .flatten()
        .map(|&c| c as u8)
        .collect();
    let v_qnrm = view(&mut bin, &normals, Some(4));
    let v_qidx = view(&mut bin, &[0u8, 1, 2, 0, 2, 3], None);
    // primitive 1: float positions, sparse override of vertices 1 and 3; strip without indices
    let base = [
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(1.0, 0.0, 1.0),
        Vec3::new(0.0, 1.0, 1.0),
        Vec3::new(1.0, 1.0, 1.0),
    ];
    let floats = |vs: &[Vec3]| -> Vec<u8> {
        vs.iter()
            .flat_map(|v| v.to_array())
            .flat_map(f32::to_le_bytes)
            .collect()
    };
    let v_base = view(&mut bin, &floats(&base), None);
    let v_sidx = view(
        &mut bin,
        &[1u16, 3]
            .iter()
            .flat_map(|i| i.to_le_bytes())
            .collect::<Vec<_>>(),
        None,
    );
    let overrides = [Vec3::new(1.5, 0.0, 1.25), Vec3::new(1.5, 1.5, 0.75)];
    let v_sval = view(&mut bin, &floats(&overrides), None);
    // primitive 2: fan with u16 indices
    let fan = [
        Vec3::new(0.0, 0.0, 2.0),
        Vec3::new(1.0, 0.0, 2.0),
        Vec3::new(1.0, 1.0, 2.0),
        Vec3::new(0.0, 1.0, 2.5),
        Vec3::new(-1.0, 0.5, 2.0),
    ];
    let v_fan = view(&mut bin, &floats(&fan), None);
    let v_fidx = view(
        &mut bin,
        &[0u16, 1, 2, 3, 4]
            .iter()
            .flat_map(|i| i.to_le_bytes())
            .collect::<Vec<_>>(),
        None,
    );
    pad(&mut bin);
    let json = json!({
        "asset": { "version": "2.0", "generator": "kelvin-sculpt test_util" },
        "extensionsUsed": ["KHR_mesh_quantization"],
        "extensionsRequired": ["KHR_mesh_quantization"],
        "scene": 0,
        "scenes": [{ "nodes": [0, 1] }],
        "nodes": [
            { "mesh": 0, "scale": [0.001, 0.001, 0.001], "name": "quantized" },
            { "mesh": 1, "translation": [0.0, 0.0, 0.5], "name": "float" }
        ],
        "meshes": [
            { "primitives": [
                { "attributes": { "POSITION": 0, "NORMAL": 1 }, "indices": 2 }
            ]},
            { "primitives": [
                { "attributes": { "POSITION": 3 }, "mode": 5 },
                { "attributes": { "POSITION": 4 }, "indices": 5, "mode": 6 },
                { "attributes": { "POSITION": 4 }, "indices": 5, "mode": 1 }
            ]}
        ],
        "buffers": [{ "byteLength": bin.len() }],
        "bufferViews": views,
        "accessors": [
            { "bufferView": v_qpos, "componentType": 5122, "count": 4, "type": "VEC3",
              "min": [0, 0, 0], "max": [1000, 1000, 200] },
            { "bufferView": v_qnrm, "componentType": 5120, "normalized": true, "count": 4, "type": "VEC3" },
            { "bufferView": v_qidx, "componentType": 5121, "count": 6, "type": "SCALAR" },
            { "bufferView": v_base, "componentType": 5126, "count": 4, "type": "VEC3",
              "min": [0.0, 0.0, 0.75], "max": [1.5, 1.5, 1.25],
              "sparse": { "count": 2,
                "indices": { "bufferView": v_sidx, "componentType": 5123 },
                "values": { "bufferView": v_sval } } },
            { "bufferView": v_fan, "componentType": 5126, "count": 5, "type": "VEC3",
              "min": [-1.0, 0.0, 2.0], "max": [1.0, 1.0, 2.5] },
            { "bufferView": v_fidx, "componentType": 5123, "count": 5, "type": "SCALAR" }
        ]
    });
    let quantized = q
        .iter()
        .map(|p| Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32))
        .collect();
    let mut sparse = base.to_vec();
    sparse[1] = overrides[0];
    sparse[3] = overrides[1];
    Synthetic {
        glb: super::container::write_glb(&json, &bin).unwrap_or_default(),
        quantized,
        sparse,
        fan: fan.to_vec(),
    }
}

/// A GLB of `json` with `bin` as its BIN chunk (buffer 0's `byteLength` is set here), for
/// tests that build a file by hand.
pub fn glb(mut json: serde_json::Value, bin: &[u8]) -> Vec<u8> {
    let mut bin = bin.to_vec();
    pad(&mut bin);
    json["buffers"] = json!([{ "byteLength": bin.len() }]);
    super::container::write_glb(&json, &bin).unwrap_or_default()
}

/// Little-endian bytes of `xs`.
pub fn f32_bytes(xs: &[f32]) -> Vec<u8> {
    xs.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Little-endian bytes of `xs`.
pub fn u16_bytes(xs: &[u16]) -> Vec<u8> {
    xs.iter().flat_map(|x| x.to_le_bytes()).collect()
}
