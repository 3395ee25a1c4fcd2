//! `info` and `apply` on the real fixtures, with every glTF export checked by the Khronos
//! glTF-Validator.

use kelvin_e2e::{
    VALIDATOR_MISSING, fixture, run, say_uncaptured, scratch, stderr, stdout, validate,
    validator_ready,
};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;

const GLTF: &[&str] = &[
    "Box/glTF/Box.gltf",
    "Box/glTF-Binary/Box.glb",
    "Box/glTF-Embedded/Box.gltf",
    "BoxInterleaved/glTF/BoxInterleaved.gltf",
    "BoxInterleaved/glTF-Binary/BoxInterleaved.glb",
    "SimpleMeshes/glTF/SimpleMeshes.gltf",
    "TriangleWithoutIndices/glTF/TriangleWithoutIndices.gltf",
    "SimpleMorph/glTF/SimpleMorph.gltf",
    "SimpleSkin/glTF/SimpleSkin.gltf",
    "TextureCoordinateTest/glTF-Binary/TextureCoordinateTest.glb",
    "TextureTransformTest/glTF/TextureTransformTest.gltf",
    "CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb",
];

/// The validator checks of this file ran (the validator is installed from its lock file where
/// npm is present), or the test output says, past the harness's capture, that they were
/// skipped and how to get them. Where it runs, it tells a valid file from a broken one.
#[test]
fn the_validator_checks_run_or_the_output_says_why_not() {
    if !validator_ready() {
        assert!(
            std::env::var("KELVIN_REQUIRE_TOOLS").as_deref() != Ok("1"),
            "gltf-validator is required (KELVIN_REQUIRE_TOOLS=1): {VALIDATOR_MISSING}"
        );
        say_uncaptured(&format!(
            "SKIPPED every glTF-Validator check of this run: {VALIDATOR_MISSING}"
        ));
        return;
    }
    let good = validate(&fixture("Box/glTF-Binary/Box.glb")).expect("validator ready");
    assert_eq!(good["numErrors"], 0, "{good:#}");
    let dir = scratch("validator-probe");
    let broken = dir.join("broken.gltf");
    // an accessor past the end of its buffer view
    std::fs::write(
        &broken,
        r#"{"asset":{"version":"2.0"},"buffers":[{"byteLength":4,"uri":"data:application/octet-stream;base64,AAAAAA=="}],
"bufferViews":[{"buffer":0,"byteLength":4}],
"accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[0,0,0]}],
"meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],"nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}],"scene":0}"#,
    )
    .expect("scratch is writable");
    let bad = validate(&broken).expect("validator ready");
    assert!(
        bad["numErrors"].as_u64().is_some_and(|n| n > 0),
        "the validator passed a broken file: {bad:#}"
    );
}

fn info(path: &Path) -> Value {
    let out = run(&["info", "--json", path.to_str().expect("utf-8 path")]);
    assert!(out.status.success(), "{}", stderr(&out));
    serde_json::from_str(&stdout(&out)).expect("info --json prints JSON")
}

fn warning_codes(report: &Value) -> BTreeSet<String> {
    report["messages"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|m| m["severity"].as_u64() == Some(1))
        .filter_map(|m| m["code"].as_str().map(str::to_owned))
        .collect()
}

#[test]
fn info_reports_what_the_files_state() {
    let obj = info(&fixture("kenney-car-kit/sedan.obj"));
    let text = std::fs::read_to_string(fixture("kenney-car-kit/sedan.obj")).expect("fixture");
    assert_eq!(
        obj["world_vertices"],
        text.lines().filter(|l| l.starts_with("v ")).count()
    );
    assert_eq!(obj["attributes"], serde_json::json!(["v", "vt", "vn"]));
    let truck = info(&fixture("CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb"));
    assert_eq!(truck["format"], "GLB");
    assert_eq!(truck["meshes"], 2);
    assert_eq!(truck["primitives"], 4);
    assert_eq!(truck["nodes"], 6);
    let ttt = info(&fixture(
        "TextureTransformTest/glTF/TextureTransformTest.gltf",
    ));
    assert_eq!(
        ttt["vertex_sets"], 1,
        "nine meshes share one POSITION accessor"
    );
    assert!(
        ttt["extensions_used"]
            .as_array()
            .expect("list")
            .iter()
            .any(|e| e == "KHR_texture_transform")
    );
}

#[test]
fn apply_writes_valid_gltf_with_no_new_warnings() {
    let dir = scratch("apply");
    for (k, rel) in GLTF.iter().enumerate() {
        let input = fixture(rel);
        let meta = info(&input);
        let lo: Vec<f64> = meta["bounds"][0]
            .as_array()
            .expect("min")
            .iter()
            .map(|v| v.as_f64().expect("num"))
            .collect();
        let hi: Vec<f64> = meta["bounds"][1]
            .as_array()
            .expect("max")
            .iter()
            .map(|v| v.as_f64().expect("num"))
            .collect();
        let grab = format!(
            "--grab={},{},{}:0,{},0",
            hi[0],
            hi[1],
            hi[2],
            0.1 * (hi[1] - lo[1]).max(0.1)
        );
        let baseline = validate(&input);
        for ext in ["glb", "gltf"] {
            let out = dir.join(format!("{k}.{ext}"));
            let res = run(&[
                "apply",
                input.to_str().expect("path"),
                "-o",
                out.to_str().expect("path"),
                &grab,
            ]);
            assert!(res.status.success(), "{rel} → {ext}: {}", stderr(&res));
            assert!(out.exists());
            let (Some(before), Some(report)) = (&baseline, validate(&out)) else {
                continue;
            };
            assert_eq!(report["numErrors"], 0, "{rel} → {ext}: {report:#}");
            let new: Vec<String> = warning_codes(&report)
                .difference(&warning_codes(before))
                .cloned()
                .collect();
            assert!(new.is_empty(), "{rel} → {ext}: new warnings {new:?}");
            // and the output reads back with the same counts
            let again = info(&out);
            assert_eq!(
                again["world_vertices"], meta["world_vertices"],
                "{rel} → {ext}"
            );
            assert_eq!(
                again["world_triangles"], meta["world_triangles"],
                "{rel} → {ext}"
            );
        }
    }
}

/// Without grabs, `apply` writes the OBJ back byte for byte, into another folder too, with a
/// byte-for-byte copy of each material library it names beside it.
#[test]
fn apply_round_trip_without_grabs_keeps_obj_bytes() {
    for rel in ["spot/spot_quadrangulated.obj", "kenney-car-kit/sedan.obj"] {
        let dir = scratch("obj-roundtrip");
        let out = dir.join("out.obj");
        let res = run(&[
            "apply",
            fixture(rel).to_str().expect("path"),
            "-o",
            out.to_str().expect("path"),
        ]);
        assert!(res.status.success(), "{}", stderr(&res));
        assert!(stderr(&res).is_empty(), "no warnings: {}", stderr(&res));
        let source = std::fs::read_to_string(fixture(rel)).expect("fixture");
        assert_eq!(
            std::fs::read_to_string(&out).expect("written"),
            source,
            "{rel}"
        );
        for line in source.lines().filter(|l| l.starts_with("mtllib ")) {
            let lib = line.trim_end().strip_prefix("mtllib ").expect("mtllib");
            assert_eq!(
                std::fs::read(dir.join(lib)).expect("the library is copied"),
                std::fs::read(fixture(rel).with_file_name(lib)).expect("fixture"),
                "{rel}: {lib}"
            );
        }
    }
}

#[test]
fn bad_input_exits_1_with_the_file_named_and_writes_nothing() {
    let dir = scratch("refuse");
    let truncated = dir.join("truncated.glb");
    let bytes = std::fs::read(fixture("Box/glTF-Binary/Box.glb")).expect("fixture");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).expect("write");
    let missing_bin = dir.join("nobin.gltf");
    std::fs::copy(fixture("Box/glTF/Box.gltf"), &missing_bin).expect("copy");
    for (input, needle) in [
        (fixture("Box/glTF-Draco/Box.gltf"), "Draco"),
        (truncated.clone(), "truncated.glb"),
        (missing_bin.clone(), "Box0.bin"),
        (dir.join("absent.obj"), "absent.obj"),
        (fixture("spot/README.txt"), "unknown file type"),
    ] {
        let out = dir.join("out.glb");
        let res = run(&[
            "apply",
            input.to_str().expect("path"),
            "-o",
            out.to_str().expect("path"),
        ]);
        assert_eq!(
            res.status.code(),
            Some(1),
            "{}: {}",
            input.display(),
            stderr(&res)
        );
        assert!(
            stderr(&res).contains(needle),
            "{}: {}",
            input.display(),
            stderr(&res)
        );
        assert!(!out.exists(), "no output on failure");
    }
}

#[test]
fn bad_apply_arguments_exit_2() {
    let input = fixture("Box/glTF/Box.gltf");
    for args in [
        vec![
            "apply",
            input.to_str().expect("path"),
            "-o",
            "/tmp/x.glb",
            "--grab",
            "1,2:3",
        ],
        vec![
            "apply",
            input.to_str().expect("path"),
            "-o",
            "/tmp/x.glb",
            "--sharpness",
            "2",
        ],
        vec!["apply", input.to_str().expect("path"), "-o", "/tmp/x.stl"],
        vec!["apply", input.to_str().expect("path")],
    ] {
        let res = run(&args);
        assert_eq!(res.status.code(), Some(2), "{args:?}: {}", stderr(&res));
    }
}

#[test]
fn quantized_and_sparse_files_export_valid_float32() {
    let dir = scratch("synthetic");
    let input = dir.join("synthetic.glb");
    std::fs::write(
        &input,
        kelvin_sculpt::document::gltf::test_util::synthetic().glb,
    )
    .expect("write");
    let baseline = validate(&input);
    for ext in ["glb", "gltf"] {
        let out = dir.join(format!("out.{ext}"));
        let res = run(&[
            "apply",
            input.to_str().expect("path"),
            "-o",
            out.to_str().expect("path"),
            "--eps",
            "0.5",
            "--grab=1,1,0:0,0,0.2",
            "--grab=1,1,1.5:0.1,0,0",
        ]);
        assert!(res.status.success(), "{ext}: {}", stderr(&res));
        let (Some(before), Some(report)) = (&baseline, validate(&out)) else {
            continue;
        };
        assert_eq!(
            before["numErrors"], 0,
            "the synthetic input itself is valid: {before:#}"
        );
        assert_eq!(report["numErrors"], 0, "{ext}: {report:#}");
        let new: Vec<String> = warning_codes(&report)
            .difference(&warning_codes(before))
            .cloned()
            .collect();
        assert!(new.is_empty(), "{ext}: new warnings {new:?}");
    }
}

/// Distinct (`v`, `vt`) pairs among an OBJ's face corners: the vertices a format with one UV
/// per vertex needs.
fn distinct_corners(obj: &str) -> usize {
    let (mut vs, mut vts) = (0i64, 0i64);
    let mut corners = std::collections::HashSet::new();
    let resolve = |i: i64, count: i64| if i < 0 { count + i } else { i - 1 };
    for line in obj.lines() {
        let mut fields = line.split_whitespace();
        match fields.next() {
            Some("v") => vs += 1,
            Some("vt") => vts += 1,
            Some("f") => {
                for token in fields {
                    let mut parts = token.split('/');
                    let v: i64 = parts.next().expect("v").parse().expect("an index");
                    let vt = parts
                        .next()
                        .filter(|s| !s.is_empty())
                        .map(|s| resolve(s.parse().expect("an index"), vts));
                    corners.insert((resolve(v, vs), vt));
                }
            }
            _ => {}
        }
    }
    corners.len()
}

/// OBJ sources export as new glTF assets: valid (0 errors, 0 warnings), and reading them back
/// gives the same triangles, one vertex per distinct (`v`, `vt`) corner (so the texture
/// coordinates survive), with the edit and the materials' colours.
#[test]
fn obj_exports_as_valid_gltf_and_reads_back() {
    let dir = scratch("obj-to-gltf");
    for rel in ["kenney-car-kit/sedan.obj", "spot/spot_quadrangulated.obj"] {
        let input = fixture(rel);
        let meta = info(&input);
        let hi = meta["bounds"][1].as_array().expect("max").clone();
        let grab = format!(
            "--grab={},{},{}:0,0.05,0",
            hi[0].as_f64().expect("x"),
            hi[1].as_f64().expect("y"),
            hi[2].as_f64().expect("z")
        );
        for ext in ["glb", "gltf"] {
            let out = dir.join(format!(
                "{}.{ext}",
                input.file_stem().expect("stem").to_string_lossy()
            ));
            let res = run(&[
                "apply",
                input.to_str().expect("path"),
                "-o",
                out.to_str().expect("path"),
                &grab,
            ]);
            assert!(res.status.success(), "{rel} → {ext}: {}", stderr(&res));
            if let Some(report) = validate(&out) {
                assert_eq!(report["numErrors"], 0, "{rel} → {ext}: {report:#}");
                assert_eq!(report["numWarnings"], 0, "{rel} → {ext}: {report:#}");
            }
            let again = info(&out);
            let text = std::fs::read_to_string(&input).expect("the fixture");
            assert_eq!(again["world_vertices"], distinct_corners(&text), "{rel}");
            assert_eq!(again["world_triangles"], meta["world_triangles"], "{rel}");
        }
    }
}

/// glTF sources exported as OBJ keep their texture coordinates: every face of the textured
/// samples (whose primitives all have TEXCOORD_0) gets a `vt` at each corner, and the file
/// reads back with the same triangles.
#[test]
fn textured_gltf_exports_as_obj_with_texture_coordinates() {
    let dir = scratch("gltf-to-obj");
    for rel in [
        "CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb",
        "TextureTransformTest/glTF/TextureTransformTest.gltf",
    ] {
        let input = fixture(rel);
        let meta = info(&input);
        let out = dir.join("out.obj");
        let res = run(&[
            "apply",
            input.to_str().expect("path"),
            "-o",
            out.to_str().expect("path"),
            "--force",
        ]);
        assert!(res.status.success(), "{rel}: {}", stderr(&res));
        let text = std::fs::read_to_string(&out).expect("written");
        let faces: Vec<&str> = text.lines().filter(|l| l.starts_with("f ")).collect();
        assert_eq!(
            serde_json::json!(faces.len()),
            meta["world_triangles"],
            "{rel}"
        );
        for face in &faces {
            let corners: Vec<&str> = face.split_whitespace().skip(1).collect();
            assert_eq!(corners.len(), 3, "{rel}: {face}");
            assert!(
                corners
                    .iter()
                    .all(|c| c.split('/').nth(1).is_some_and(|vt| !vt.is_empty())),
                "{rel}: a corner without texture coordinates: {face}"
            );
        }
        let again = info(&out);
        assert_eq!(
            again["attributes"],
            serde_json::json!(["v", "vt", "vn"]),
            "{rel}"
        );
        assert_eq!(again["world_triangles"], meta["world_triangles"], "{rel}");
    }
}

/// An OBJ as old exporters write them: Latin-1 names and comments, and faces that name `vt`
/// and `vn` lines the file does not have.
const IMPERFECT_OBJ: &[u8] = b"# Mod\xe8le export\xe9\nmtllib mat\xe9riaux.mtl\no Stra\xdfe\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\ng gr\xfcn\nusemtl caf\xe9\nf 1/1/1 2/2/2 3/3/3\nf 2/1/1 4/2/2 3/3/3\n";

#[test]
fn an_imperfect_obj_loads_with_warnings_and_comes_back_byte_for_byte() {
    let dir = scratch("imperfect-obj");
    let input = dir.join("old.obj");
    std::fs::write(&input, IMPERFECT_OBJ).expect("write");
    let meta = info(&input);
    assert_eq!(meta["world_triangles"], 2);
    let warnings: Vec<&str> = meta["warnings"]
        .as_array()
        .expect("warnings")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for what in ["texture coordinate 1", "normal 1"] {
        assert!(
            warnings
                .iter()
                .any(|w| w.starts_with("lines 10, 11: a face names ") && w.contains(what)),
            "{what}: {warnings:?}"
        );
    }
    // beside the source, so the mtllib line is not rewritten
    let out = dir.join("again.obj");
    let res = run(&[
        "apply",
        input.to_str().expect("path"),
        "-o",
        out.to_str().expect("path"),
    ]);
    assert!(res.status.success(), "{}", stderr(&res));
    assert_eq!(std::fs::read(&out).expect("written"), IMPERFECT_OBJ);
}

#[test]
fn an_obj_face_naming_a_missing_vertex_is_refused_with_its_line() {
    let dir = scratch("missing-vertex");
    let input = dir.join("bad.obj");
    std::fs::write(&input, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n").expect("write");
    let res = run(&["info", input.to_str().expect("path")]);
    assert!(!res.status.success(), "a face with a missing vertex loaded");
    let err = stderr(&res);
    assert!(
        err.contains("line 5: the face names vertex 4, which does not exist")
            && err.contains("bad.obj"),
        "{err}"
    );
}
