//! Files built to break the reader (the shapes the fuzzers and mutated fixtures found): numbers
//! that promise more than the file holds, node hierarchies that are deep or not trees, and the
//! valid-but-rare sparse index accessor.

use glam::Vec3;
use kelvin_sculpt::document::gltf::test_util::{f32_bytes, glb, u16_bytes};
use kelvin_sculpt::document::{Document, Format, LoadError};
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;

fn load(bytes: Vec<u8>) -> Result<Document, LoadError> {
    Document::from_bytes(Path::new("hostile.glb"), Format::Glb, bytes, &mut |_| {})
}

fn refusal(bytes: Vec<u8>) -> String {
    let err = load(bytes)
        .map(|_| ())
        .expect_err("the file must be refused");
    assert!(err.to_string().ends_with("(in hostile.glb)"), "{err}");
    err.to_string()
}

/// The 24 vertices of a cube's faces (4 per face, as the Box sample stores them).
fn box_vertices() -> Vec<f32> {
    let mut v = Vec::new();
    for axis in 0..3 {
        for side in [-0.5f32, 0.5] {
            for (a, b) in [(-0.5f32, -0.5f32), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)] {
                let mut p = [0.0; 3];
                p[axis] = side;
                p[(axis + 1) % 3] = a;
                p[(axis + 2) % 3] = b;
                v.extend(p);
            }
        }
    }
    v
}

/// A one-mesh scene over 24 float positions (288 bytes), with `position` as accessor 0 and
/// `more` appended to the accessors.
fn box_file(position: Value, more: &[Value]) -> Vec<u8> {
    let mut accessors = vec![position];
    accessors.extend_from_slice(more);
    glb(
        json!({
            "asset": { "version": "2.0" },
            "scenes": [{ "nodes": [0] }],
            "nodes": [{ "mesh": 0 }],
            "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 } }] }],
            "bufferViews": [{ "buffer": 0, "byteLength": 288 }],
            "accessors": accessors,
        }),
        &f32_bytes(&box_vertices()),
    )
}

#[test]
fn an_accessor_count_of_two_to_the_31_over_24_vertices_is_refused_before_allocating() {
    // the mutated fixture that aborted the process: 2³¹ × 12 bytes is the 24 GiB it asked for
    let err = refusal(box_file(
        json!({ "bufferView": 0, "componentType": 5126, "count": 2147483648u64, "type": "VEC3" }),
        &[],
    ));
    assert!(
        err.contains("mesh 0 primitive 0")
            && err.contains("2147483648 elements of 12 bytes")
            && err.contains("the 288 bytes of bufferView 0"),
        "{err}"
    );
    // the honest count loads (24 vertices, drawn as 8 triangles without indices)
    let doc = load(box_file(
        json!({ "bufferView": 0, "componentType": 5126, "count": 24, "type": "VEC3" }),
        &[],
    ))
    .unwrap();
    assert_eq!(doc.geometry.sets[0].positions.len(), 24);
}

#[test]
fn every_number_that_sizes_an_allocation_is_checked_against_the_bytes() {
    let position = |extra: Value| {
        let mut acc =
            json!({ "bufferView": 0, "componentType": 5126, "count": 24, "type": "VEC3" });
        for (k, v) in extra.as_object().unwrap() {
            acc[k] = v.clone();
        }
        acc
    };
    let cases = [
        // counts that overflow a usize once multiplied
        (
            position(json!({ "count": u64::MAX })),
            "elements of 12 bytes",
        ),
        (
            position(json!({ "count": 1u64 << 62 })),
            "elements of 12 bytes",
        ),
        // offsets past the end, and one that overflows when added
        (position(json!({ "byteOffset": 4 })), "offset 4"),
        (
            position(json!({ "byteOffset": u64::MAX })),
            "needs more than the 288 bytes",
        ),
        // zeros that no byte backs: no bufferView at all
        (
            json!({ "componentType": 5126, "count": 2147483648u64, "type": "VEC3" }),
            "has no bufferView and 2147483648 elements",
        ),
        // a sparse count larger than the accessor, and one that overflows
        (
            position(json!({ "sparse": { "count": 25,
                "indices": { "bufferView": 0, "componentType": 5125 },
                "values": { "bufferView": 0 } } })),
            "sparse count 25 is larger than the accessor's count 24",
        ),
        (
            position(json!({ "count": 3, "sparse": { "count": 3,
                "indices": { "bufferView": 0, "componentType": 5125, "byteOffset": u64::MAX },
                "values": { "bufferView": 0 } } })),
            "needs more than the 288 bytes",
        ),
    ];
    for (acc, needle) in cases {
        let err = refusal(box_file(acc.clone(), &[]));
        assert!(err.contains(needle), "{acc}: {err}");
    }
    // a bufferView that claims more of the buffer than there is, or a stride that overflows
    let mut file: Value = json!({
        "asset": { "version": "2.0" },
        "nodes": [{ "mesh": 0 }],
        "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 } }] }],
        "accessors": [{ "bufferView": 0, "componentType": 5126, "count": 24, "type": "VEC3" }],
    });
    for (view, needle) in [
        (
            json!({ "buffer": 0, "byteLength": u64::MAX }),
            "runs past the end of buffer 0",
        ),
        (
            json!({ "buffer": 0, "byteLength": 288, "byteOffset": u64::MAX }),
            "runs past the end of buffer 0",
        ),
        (
            json!({ "buffer": 0, "byteLength": 288, "byteStride": u64::MAX }),
            "stride 18446744073709551615",
        ),
    ] {
        file["bufferViews"] = json!([view]);
        let err = refusal(glb(file.clone(), &f32_bytes(&box_vertices())));
        assert!(err.contains(needle), "{view}: {err}");
    }
    // a buffer whose byteLength promises more than the BIN chunk holds
    let mut bytes = box_file(
        json!({ "bufferView": 0, "componentType": 5126, "count": 24, "type": "VEC3" }),
        &[],
    );
    let text = String::from_utf8_lossy(&bytes).into_owned();
    let at = text.rfind("\"byteLength\":288}]").unwrap();
    bytes[at..at + 16].copy_from_slice(b"\"byteLength\":999");
    assert!(refusal(bytes).contains("buffer 0 is truncated: byteLength 999"));
}

#[test]
fn an_index_count_past_the_bytes_is_refused() {
    let err = refusal({
        let mut bin = f32_bytes(&box_vertices());
        bin.extend(u16_bytes(&[0, 1, 2]));
        glb(
            json!({
                "asset": { "version": "2.0" },
                "nodes": [{ "mesh": 0 }],
                "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 }, "indices": 1 }] }],
                "bufferViews": [
                    { "buffer": 0, "byteLength": 288 },
                    { "buffer": 0, "byteOffset": 288, "byteLength": 6 }
                ],
                "accessors": [
                    { "bufferView": 0, "componentType": 5126, "count": 24, "type": "VEC3" },
                    { "bufferView": 1, "componentType": 5123, "count": 2147483648u64, "type": "SCALAR" }
                ],
            }),
            &bin,
        )
    });
    assert!(err.contains("2147483648 elements of 2 bytes"), "{err}");
}

/// A quad (4 positions) drawn through index accessor 1, which is `indices`.
fn quad_with_indices(indices: Value, index_bytes: &[u8]) -> Document {
    let quad = [
        0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0,
    ];
    let mut bin = f32_bytes(&quad);
    bin.extend_from_slice(index_bytes);
    let doc = load(glb(
        json!({
            "asset": { "version": "2.0" },
            "nodes": [{ "mesh": 0 }],
            "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 }, "indices": 1 }] }],
            "bufferViews": [
                { "buffer": 0, "byteLength": 48 },
                { "buffer": 0, "byteOffset": 48, "byteLength": index_bytes.len() }
            ],
            "accessors": [
                { "bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3" },
                indices
            ],
        }),
        &bin,
    ));
    doc.unwrap()
}

#[test]
fn sparse_index_accessors_are_decoded() {
    // dense [0 1 2  0 2 2], with elements 4 and 5 replaced by 3 and 1 (bytes: the 6 dense u16
    // indices, then the sparse u8 indices 4 5, two padding bytes, then the u16 values 3 1)
    let mut bytes = u16_bytes(&[0, 1, 2, 0, 2, 2]);
    bytes.extend([4u8, 5, 0, 0]);
    bytes.extend(u16_bytes(&[3, 1]));
    let doc = quad_with_indices(
        json!({ "bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR",
            "sparse": { "count": 2,
                "indices": { "bufferView": 1, "byteOffset": 12, "componentType": 5121 },
                "values": { "bufferView": 1, "byteOffset": 16 } } }),
        &bytes,
    );
    assert_eq!(doc.geometry.sets[0].triangles, vec![[0, 1, 2], [0, 3, 1]]);
    // no bufferView: zeros, with the sparse values written over them
    let mut bytes = u16_bytes(&[1, 2]);
    bytes.extend(u16_bytes(&[3, 2]));
    let doc = quad_with_indices(
        json!({ "componentType": 5123, "count": 3, "type": "SCALAR",
            "sparse": { "count": 2,
                "indices": { "bufferView": 1, "componentType": 5123 },
                "values": { "bufferView": 1, "byteOffset": 4 } } }),
        &bytes,
    );
    assert_eq!(doc.geometry.sets[0].triangles, vec![[0, 3, 2]]);
    // a sparse index out of range is an error, not a panic
    let mut bytes = u16_bytes(&[0, 1, 2]);
    bytes.extend(u16_bytes(&[3, 0]));
    let err = Document::from_bytes(
        Path::new("hostile.glb"),
        Format::Glb,
        {
            let quad = [0.0f32; 12];
            let mut bin = f32_bytes(&quad);
            bin.extend_from_slice(&bytes);
            glb(
                json!({
                    "asset": { "version": "2.0" },
                    "nodes": [{ "mesh": 0 }],
                    "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 }, "indices": 1 }] }],
                    "bufferViews": [
                        { "buffer": 0, "byteLength": 48 },
                        { "buffer": 0, "byteOffset": 48, "byteLength": 10 }
                    ],
                    "accessors": [
                        { "bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3" },
                        { "bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR",
                          "sparse": { "count": 1,
                            "indices": { "bufferView": 1, "byteOffset": 6, "componentType": 5123 },
                            "values": { "bufferView": 1, "byteOffset": 8 } } }
                    ],
                }),
                &bin,
            )
        },
        &mut |_| {},
    )
    .map(|_| ())
    .expect_err("sparse index 3 of 3");
    assert!(
        err.to_string()
            .contains("sparse index 3 out of range (count 3)"),
        "{err}"
    );
}

/// A scene of `nodes` over one triangle mesh, with `roots` listed in the scene.
fn node_file(nodes: Vec<Value>, roots: &[usize]) -> Vec<u8> {
    glb(
        json!({
            "asset": { "version": "2.0" },
            "scene": 0,
            "scenes": [{ "nodes": roots }],
            "nodes": nodes,
            "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 } }] }],
            "bufferViews": [{ "buffer": 0, "byteLength": 36 }],
            "accessors": [{ "bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3" }],
        }),
        &f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
    )
}

#[test]
fn a_chain_of_100_000_nested_nodes_loads_quickly_with_every_translation_applied() {
    const DEPTH: usize = 100_000;
    let nodes: Vec<Value> = (0..DEPTH)
        .map(|i| {
            if i + 1 < DEPTH {
                json!({ "translation": [1.0, 0.0, 0.0], "children": [i + 1] })
            } else {
                json!({ "translation": [1.0, 0.0, 0.0], "mesh": 0 })
            }
        })
        .collect();
    let bytes = node_file(nodes, &[0]);
    let start = Instant::now();
    let doc = load(bytes).unwrap();
    let seconds = start.elapsed().as_secs_f64();
    assert!(seconds < 1.0, "100,000 nested nodes took {seconds:.2} s");
    let g = &doc.geometry;
    assert_eq!(g.instances.len(), 1);
    // integers below 2²⁴ add exactly in f32: the deepest node sits at x = 100,000
    let w = g.world_positions[g.instances[0].world_offset as usize];
    assert_eq!(w, Vec3::new(DEPTH as f32, 0.0, 0.0));
}

#[test]
fn cycles_and_nodes_with_two_parents_are_told_apart() {
    let child = |cs: &[usize]| json!({ "children": cs, "mesh": 0 });
    let cases: [(Vec<Value>, &[usize], &str); 7] = [
        (
            vec![child(&[1]), child(&[2]), child(&[0])],
            &[0],
            "the node hierarchy has a cycle: node 0 → 1 → 2 → 0",
        ),
        (
            vec![child(&[1]), child(&[1])],
            &[0],
            "the node hierarchy has a cycle: node 1 → 1",
        ),
        // a cycle that no scene reaches is still a broken file
        (
            vec![child(&[]), child(&[2]), child(&[1])],
            &[0],
            "the node hierarchy has a cycle: node 1 → 2 → 1",
        ),
        (
            vec![child(&[2]), child(&[2]), child(&[])],
            &[0, 1],
            "node 2 has two parents, nodes 0 and 1",
        ),
        (
            vec![child(&[1, 1]), child(&[])],
            &[0],
            "node 0 lists node 1 as its child twice",
        ),
        (
            vec![child(&[1]), child(&[])],
            &[0, 1],
            "scene 0 lists node 1 as a root, but it is a child of node 0",
        ),
        (
            vec![child(&[7])],
            &[0],
            "node 0 has child 7, which does not exist",
        ),
    ];
    for (nodes, roots, needle) in cases {
        let err = refusal(node_file(nodes.clone(), roots));
        assert!(err.contains(needle), "{nodes:?}: {err}");
    }
    // a long cycle is named by its ends, not listed in full
    let ring: Vec<Value> = (0..50_000).map(|i| child(&[(i + 1) % 50_000])).collect();
    let err = refusal(node_file(ring, &[0]));
    assert!(
        err.contains("cycle: node 0 → 1 → 2 → 3 → … (50000 nodes in all) → 49998 → 49999 → 0"),
        "{err}"
    );
    // the same node in two scenes (both placed when no default scene is named) is placed once
    let doc = load(glb(
        json!({
            "asset": { "version": "2.0" },
            "scenes": [{ "nodes": [0] }, { "nodes": [0] }],
            "nodes": [{ "mesh": 0 }],
            "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 } }] }],
            "bufferViews": [{ "buffer": 0, "byteLength": 36 }],
            "accessors": [{ "bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3" }],
        }),
        &f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
    ))
    .unwrap();
    assert_eq!(doc.geometry.instances.len(), 1);
}

#[test]
fn a_position_accessor_over_the_bytes_of_the_indices_is_not_written_in_place() {
    // the index accessor reads the first 6 bytes of vertex 0 (its x and half of its y) as the
    // u16 indices 0 1 2; writing the edited positions where they lie would change the indices
    let x = f32::from_bits(0x0001_0000);
    let y = f32::from_bits(0x0000_0002);
    let positions = [x, y, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    let bytes = glb(
        json!({
            "asset": { "version": "2.0" },
            "nodes": [{ "mesh": 0 }],
            "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 }, "indices": 1 }] }],
            "bufferViews": [{ "buffer": 0, "byteLength": 36 }],
            "accessors": [
                { "bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3" },
                { "bufferView": 0, "componentType": 5123, "count": 3, "type": "SCALAR" }
            ],
        }),
        &f32_bytes(&positions),
    );
    assert_eq!(
        load(bytes.clone()).unwrap().geometry.sets[0].triangles,
        vec![[0, 1, 2]]
    );
    // the grab, export and re-import of the round-trip harness: indices and every position
    // come back (it panics on any difference)
    assert_eq!(
        kelvin_sculpt::fuzzing::edit_round_trip(&bytes),
        kelvin_sculpt::fuzzing::Outcome::Loaded
    );
}
