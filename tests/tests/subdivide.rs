//! `apply --subdivide N`: the mesh subdivided before the brushes, written as the new mesh. Each
//! glTF output is checked by the Khronos glTF-Validator (0 errors) and read back by the `gltf`
//! crate; everything in the file but the subdivided primitives' data is as it was.

use kelvin_e2e::{fixture, run, scratch, stderr, stdout, validate};
use serde_json::Value;
use std::path::Path;

fn json_of(path: &Path) -> Value {
    let bytes = std::fs::read(path).expect("the file exists");
    if bytes.starts_with(b"glTF") {
        let glb = gltf::binary::Glb::from_slice(&bytes).expect("a GLB");
        serde_json::from_slice(&glb.json).expect("JSON chunk")
    } else {
        serde_json::from_slice(&bytes).expect("JSON")
    }
}

/// Indices and vertices of every primitive, as the gltf crate reads them.
fn counts(path: &Path) -> Vec<(usize, usize)> {
    let bytes = std::fs::read(path).expect("the file exists");
    let gltf = gltf::Gltf::from_slice(&bytes)
        .unwrap_or_else(|e| panic!("{}: the gltf crate refuses it: {e}", path.display()));
    let buffers: Vec<Vec<u8>> = gltf
        .document
        .buffers()
        .map(|b| match b.source() {
            gltf::buffer::Source::Bin => gltf.blob.clone().expect("a BIN chunk"),
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                panic!("{}: a data URI buffer was not expected", path.display())
            }
            gltf::buffer::Source::Uri(uri) => {
                std::fs::read(path.with_file_name(uri)).expect("the buffer file")
            }
        })
        .collect();
    gltf.document
        .meshes()
        .flat_map(|m| m.primitives().collect::<Vec<_>>())
        .map(|p| {
            let r = p.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
            let n = r.read_positions().expect("positions").count();
            let i = r.read_indices().map_or(n, |i| i.into_u32().count());
            (i, n)
        })
        .collect()
}

fn without_mesh_data(json: &Value) -> Value {
    let mut j = json.clone();
    let top = j.as_object_mut().expect("an object");
    for key in ["accessors", "bufferViews", "buffers"] {
        top.remove(key);
    }
    for mesh in j["meshes"].as_array_mut().expect("meshes") {
        for prim in mesh["primitives"].as_array_mut().expect("primitives") {
            let p = prim.as_object_mut().expect("a primitive");
            for key in ["attributes", "indices", "mode"] {
                p.remove(key);
            }
        }
    }
    j
}

#[test]
fn a_subdivided_gltf_is_valid_and_keeps_everything_else() {
    let dir = scratch("subdivide-gltf");
    for rel in [
        "CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb",
        "Box/glTF/Box.gltf",
    ] {
        let input = fixture(rel);
        let before = counts(&input);
        for ext in ["glb", "gltf"] {
            let out = dir.join(format!("sub.{ext}"));
            let res = run(&[
                "apply",
                input.to_str().unwrap(),
                "-o",
                out.to_str().unwrap(),
                "--subdivide",
                "1",
                "--grab=0,0.5,0:0,0.05,0",
                "--force",
            ]);
            assert!(res.status.success(), "{rel} → {ext}: {}", stderr(&res));
            assert!(
                stdout(&res).contains("subdivided 1 times"),
                "{}",
                stdout(&res)
            );
            if let Some(report) = validate(&out) {
                assert_eq!(report["numErrors"], 0, "{rel} → {ext}: {report:#}");
                assert_eq!(report["numWarnings"], 0, "{rel} → {ext}: {report:#}");
            }
            let after = counts(&out);
            assert_eq!(after.len(), before.len(), "{rel}: the same primitives");
            for ((i0, _), (i1, n1)) in before.iter().zip(&after) {
                assert_eq!(*i1, 4 * i0, "{rel} → {ext}: four triangles for one");
                assert!(*n1 > 0);
            }
            assert_eq!(
                without_mesh_data(&json_of(&out)),
                without_mesh_data(&json_of(&input)),
                "{rel} → {ext}: nodes, materials, meshes' other fields unchanged"
            );
        }
    }
}

#[test]
fn an_obj_subdivided_to_gltf_is_valid() {
    let dir = scratch("subdivide-obj");
    let input = fixture("kenney-car-kit/sedan.obj");
    let out = dir.join("car.glb");
    let res = run(&[
        "apply",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--subdivide",
        "2",
    ]);
    assert!(res.status.success(), "{}", stderr(&res));
    if let Some(report) = validate(&out) {
        assert_eq!(report["numErrors"], 0, "{report:#}");
    }
    let triangles: usize = counts(&out).iter().map(|c| c.0 / 3).sum();
    assert_eq!(
        triangles,
        16 * 1788,
        "the sedan's 1,788 triangles, two rounds"
    );
}

#[test]
fn subdividing_refuses_a_morph_target_and_too_many_rounds() {
    let dir = scratch("subdivide-refusals");
    let input = fixture("Box/glTF/Box.gltf");
    let out = dir.join("box.glb");
    for extra in [
        &["--subdivide", "1", "--as-morph-target", "bulge"][..],
        &["--subdivide", "9"][..],
    ] {
        let mut args = vec![
            "apply",
            input.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let res = run(&args);
        assert_eq!(res.status.code(), Some(2), "{extra:?}: {}", stderr(&res));
        assert!(!out.exists(), "{extra:?}: nothing written");
    }
    let res = run(&[
        "apply",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--subdivide",
        "1",
        "--as-morph-target",
        "bulge",
    ]);
    assert!(
        stderr(&res).contains("subdivided") && stderr(&res).contains("morph target"),
        "{}",
        stderr(&res)
    );
    let skin = fixture("SimpleSkin/glTF/SimpleSkin.gltf");
    let res = run(&[
        "apply",
        skin.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--subdivide",
        "1",
    ]);
    assert!(!res.status.success());
    assert!(
        stderr(&res).contains("SimpleSkin.gltf") && stderr(&res).contains("skinned"),
        "{}",
        stderr(&res)
    );
    assert!(!out.exists());
}
