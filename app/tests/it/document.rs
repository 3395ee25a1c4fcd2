//! Import, export and round trips of every fixture, checked against numbers read from the
//! files themselves (JSON accessor counts and bounds, OBJ lines), not from our importer.

use crate::fixtures::{MESHES, fixture, scratch};
use glam::Vec3;
use kelvin_sculpt::document::{Document, LoadErrorKind};
use serde_json::Value;
use std::path::Path;

fn open(rel: &str) -> Document {
    Document::open(&fixture(rel), &mut |_| {}).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn glb_json(bytes: &[u8]) -> Value {
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    serde_json::from_slice(&bytes[20..20 + len]).unwrap()
}

fn file_json(path: &Path) -> Value {
    let bytes = std::fs::read(path).unwrap();
    if bytes.starts_with(b"glTF") {
        glb_json(&bytes)
    } else {
        serde_json::from_slice(&bytes).unwrap()
    }
}

fn bits(v: &[Vec3]) -> Vec<[u32; 3]> {
    v.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
}

#[test]
fn every_fixture_imports_with_the_counts_and_bounds_the_file_states() {
    for rel in MESHES {
        let doc = open(rel);
        let path = fixture(rel);
        if rel.ends_with(".obj") {
            let text = std::fs::read_to_string(&path).unwrap();
            let v_lines = text.lines().filter(|l| l.starts_with("v ")).count();
            assert_eq!(doc.geometry.sets[0].positions.len(), v_lines, "{rel}");
            let corners: usize = text
                .lines()
                .filter(|l| l.starts_with("f "))
                .map(|l| l.split_whitespace().count() - 1 - 2)
                .sum();
            assert_eq!(
                doc.geometry.world_triangles.len(),
                corners,
                "{rel}: fan triangles"
            );
            continue;
        }
        let json = file_json(&path);
        let kelvin_sculpt::document::Source::Gltf(src) = &doc.source else {
            panic!("{rel}")
        };
        for (set, &acc) in doc.geometry.sets.iter().zip(src.position_accessors()) {
            let a = &json["accessors"][acc];
            assert_eq!(
                set.positions.len() as u64,
                a["count"].as_u64().unwrap(),
                "{rel}"
            );
            let (lo, hi) = set
                .positions
                .iter()
                .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(l, h), &p| {
                    (l.min(p), h.max(p))
                });
            for c in 0..3 {
                let (mn, mx) = (
                    a["min"][c].as_f64().unwrap() as f32,
                    a["max"][c].as_f64().unwrap() as f32,
                );
                assert!(
                    (lo[c] - mn).abs() <= 1e-6 * mn.abs().max(1.0),
                    "{rel}: min {lo} vs {mn}"
                );
                assert!(
                    (hi[c] - mx).abs() <= 1e-6 * mx.abs().max(1.0),
                    "{rel}: max {hi} vs {mx}"
                );
            }
        }
    }
}

#[test]
fn linked_duplicates_share_one_set() {
    // SimpleMeshes: one mesh used by two nodes, one of them translated.
    let doc = open("SimpleMeshes/glTF/SimpleMeshes.gltf");
    assert_eq!(doc.geometry.sets.len(), 1);
    assert_eq!(doc.geometry.instances.len(), 2);
    // TextureTransformTest: nine meshes share one 4-vertex POSITION accessor.
    let doc = open("TextureTransformTest/glTF/TextureTransformTest.gltf");
    assert_eq!(doc.geometry.sets.len(), 1);
    assert_eq!(doc.geometry.sets[0].positions.len(), 4);
    assert!(doc.geometry.instances.len() >= 9);
    // the milk truck's wheels: one mesh, two nodes
    let doc = open("CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb");
    assert!(doc.geometry.instances.len() > doc.geometry.sets.len());
}

#[test]
fn draco_is_refused_with_a_clear_message() {
    let err = Document::open(&fixture("Box/glTF-Draco/Box.gltf"), &mut |_| {}).unwrap_err();
    assert!(matches!(err.kind, LoadErrorKind::Unsupported(_)));
    let msg = err.to_string();
    assert!(
        msg.contains("Draco") && msg.contains("Box.gltf") && msg.contains("decompress"),
        "{msg}"
    );
}

#[test]
fn round_trip_without_edits_is_bit_identical() {
    let dir = scratch("roundtrip");
    for (k, rel) in MESHES.iter().enumerate() {
        let doc = open(rel);
        let outs: &[&str] = if rel.ends_with(".obj") {
            &["obj"]
        } else {
            &["glb", "gltf", "obj"]
        };
        for ext in outs {
            let out = dir.join(format!("{k}.{ext}"));
            doc.save(&out, false)
                .unwrap_or_else(|e| panic!("{rel} → {ext}: {e}"));
            let again =
                Document::open(&out, &mut |_| {}).unwrap_or_else(|e| panic!("{rel} → {ext}: {e}"));
            if *ext == "obj" && !rel.ends_with(".obj") {
                assert_eq!(
                    bits(&again.geometry.world_positions),
                    bits(&doc.geometry.world_positions),
                    "{rel} → obj"
                );
                continue;
            }
            assert_eq!(
                again.geometry.sets.len(),
                doc.geometry.sets.len(),
                "{rel} → {ext}"
            );
            for (a, b) in again.geometry.sets.iter().zip(&doc.geometry.sets) {
                assert_eq!(bits(&a.positions), bits(&b.positions), "{rel} → {ext}");
                assert_eq!(a.triangles, b.triangles, "{rel} → {ext}");
            }
            if rel.ends_with(".obj") {
                // byte for byte (its libraries are copied beside it under the same names)
                let source = std::fs::read(fixture(rel)).unwrap();
                assert!(std::fs::read(&out).unwrap() == source, "{rel}");
            }
        }
    }
}

#[test]
fn edits_survive_export_and_nothing_else_changes() {
    let dir = scratch("edits");
    for (k, rel) in MESHES.iter().enumerate() {
        let mut doc = open(rel);
        // move every vertex of set 0 a little, deterministically
        let set = &mut doc.geometry.sets[0];
        for (i, p) in set.positions.iter_mut().enumerate() {
            *p += Vec3::new(0.01, -0.02, 0.005) * (i % 7) as f32;
        }
        set.recompute_all_normals();
        let edited = bits(&doc.geometry.sets[0].positions);
        let outs: &[&str] = if rel.ends_with(".obj") {
            &["obj"]
        } else {
            &["glb", "gltf"]
        };
        for ext in outs {
            let out = dir.join(format!("{k}.{ext}"));
            doc.save(&out, false)
                .unwrap_or_else(|e| panic!("{rel} → {ext}: {e}"));
            let again = Document::open(&out, &mut |_| {}).unwrap();
            assert_eq!(
                bits(&again.geometry.sets[0].positions),
                edited,
                "{rel} → {ext}"
            );
            for s in 1..doc.geometry.sets.len() {
                assert_eq!(
                    bits(&again.geometry.sets[s].positions),
                    bits(&doc.geometry.sets[s].positions)
                );
            }
            if rel.ends_with(".obj") {
                // only v and vn lines differ
                let (a, b) = (
                    std::fs::read_to_string(fixture(rel)).unwrap(),
                    std::fs::read_to_string(&out).unwrap(),
                );
                let (a, b): (Vec<_>, Vec<_>) = (a.lines().collect(), b.lines().collect());
                assert_eq!(a.len(), b.len());
                for (x, y) in a.iter().zip(&b) {
                    if x != y {
                        assert!(
                            x.starts_with("v ") || x.starts_with("vn "),
                            "{rel}: {x} → {y}"
                        );
                    }
                }
                continue;
            }
            // everything but accessors, buffer views and buffers is the same JSON
            let (a, b) = (file_json(&fixture(rel)), file_json(&out));
            for key in a.as_object().unwrap().keys() {
                if matches!(
                    key.as_str(),
                    "accessors" | "bufferViews" | "buffers" | "images"
                ) {
                    continue;
                }
                assert_eq!(a[key], b[key], "{rel} → {ext}: '{key}' changed");
            }
            // accessors differ at most in min/max of the edited ones
            for (i, (x, y)) in a["accessors"]
                .as_array()
                .unwrap()
                .iter()
                .zip(b["accessors"].as_array().unwrap())
                .enumerate()
            {
                let strip = |v: &Value| {
                    let mut v = v.clone();
                    let o = v.as_object_mut().unwrap();
                    o.remove("min");
                    o.remove("max");
                    if *ext == "glb" {
                        o.remove("byteOffset");
                    }
                    v
                };
                assert_eq!(strip(x), strip(y), "{rel} → {ext}: accessor {i}");
            }
        }
    }
}

#[test]
fn refuses_to_overwrite_unless_asked() {
    let dir = scratch("overwrite");
    let doc = open("Box/glTF/Box.gltf");
    let out = dir.join("b.glb");
    doc.save(&out, false).unwrap();
    let before = std::fs::read(&out).unwrap();
    assert!(doc.save(&out, false).is_err());
    assert_eq!(std::fs::read(&out).unwrap(), before);
    doc.save(&out, true).unwrap();
}

#[test]
fn corrupt_files_end_in_ok_or_an_error_never_a_panic() {
    for rel in MESHES {
        let bytes = std::fs::read(fixture(rel)).unwrap();
        let path = fixture(rel);
        let format = kelvin_sculpt::document::Format::from_path(&path).unwrap();
        let step = (bytes.len() / 97).max(1);
        for cut in (0..bytes.len()).step_by(step) {
            let _ = Document::from_bytes(&path, format, bytes[..cut].to_vec(), &mut |_| {});
            let mut flipped = bytes.clone();
            flipped[cut] ^= 0x5a;
            let _ = Document::from_bytes(&path, format, flipped, &mut |_| {});
        }
    }
}

/// Every triangle of the Kenney sedan gets the material its face's `usemtl` names, coloured by
/// the `Kd` line of `sedan.mtl`; both counted here straight from the two files.
#[test]
fn obj_materials_come_from_usemtl_and_the_mtl_library() {
    let doc = open("kenney-car-kit/sedan.obj");
    let g = &doc.geometry;
    let obj = std::fs::read_to_string(fixture("kenney-car-kit/sedan.obj")).unwrap();
    let mtl = std::fs::read_to_string(fixture("kenney-car-kit/sedan.mtl")).unwrap();
    let mut kd = std::collections::HashMap::new();
    let mut name = String::new();
    for line in mtl.lines() {
        if let Some(n) = line.strip_prefix("newmtl ") {
            name = n.trim().to_owned();
        } else if let Some(v) = line.strip_prefix("Kd ") {
            let c: Vec<f32> = v.split_whitespace().map(|x| x.parse().unwrap()).collect();
            kd.insert(name.clone(), [c[0], c[1], c[2], 1.0]);
        }
    }
    let mut expected = Vec::new();
    let mut current = String::new();
    for line in obj.lines() {
        if let Some(n) = line.strip_prefix("usemtl ") {
            current = n.trim().to_owned();
        } else if let Some(f) = line.strip_prefix("f ") {
            let corners = f.split_whitespace().count();
            expected.extend(std::iter::repeat_n(current.clone(), corners - 2));
        }
    }
    assert_eq!(g.triangle_surface.len(), expected.len());
    for (t, want) in expected.iter().enumerate() {
        let surface = &g.surfaces[g.triangle_surface.get(t).unwrap() as usize];
        assert_eq!(&surface.name, want, "triangle {t}");
        assert_eq!(surface.base_color, kd[want], "colour of {want}");
    }
    assert!(
        g.surfaces.iter().any(|s| s.base_color[1] < 0.3),
        "paintRed is red"
    );
}

/// An OBJ exported into another folder takes a byte-for-byte copy of its material library
/// along (the `mtllib` line unchanged), so it reopens with every triangle's colour; exported
/// beside the source, the file is byte for byte the source and nothing else is written.
#[test]
fn obj_exported_elsewhere_keeps_its_materials() {
    let dir = scratch("obj-elsewhere");
    let source = dir.join("cars").join("sedan.obj");
    std::fs::create_dir_all(source.parent().unwrap()).unwrap();
    for name in ["sedan.obj", "sedan.mtl"] {
        let from = fixture(&format!("kenney-car-kit/{name}"));
        std::fs::copy(from, source.with_file_name(name)).unwrap();
    }
    let doc = Document::open(&source, &mut |_| {}).unwrap();
    let out = dir.join("out").join("today").join("sedan-out.obj");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    assert_eq!(doc.save(&out, false).unwrap(), Vec::<String>::new());
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(&source).unwrap()
    );
    assert_eq!(
        std::fs::read(out.with_file_name("sedan.mtl")).unwrap(),
        std::fs::read(source.with_file_name("sedan.mtl")).unwrap()
    );
    let back = Document::open(&out, &mut |_| {}).unwrap();
    let colours = |d: &Document| -> Vec<[f32; 4]> {
        let g = &d.geometry;
        g.triangle_surface
            .iter()
            .map(|s| g.surfaces[s as usize].base_color)
            .collect()
    };
    assert_eq!(colours(&back), colours(&doc));
    assert!(colours(&back).iter().any(|c| c[1] < 0.3), "paintRed is red");

    let beside = source.with_file_name("sedan-beside.obj");
    let listed = |d: &Path| {
        let mut v: Vec<_> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        v.sort();
        v
    };
    let before = listed(source.parent().unwrap());
    doc.save(&beside, false).unwrap();
    let mut expected = before;
    expected.push("sedan-beside.obj".into());
    expected.sort();
    assert_eq!(
        listed(source.parent().unwrap()),
        expected,
        "only the OBJ is written"
    );
    assert!(
        std::fs::read(&beside).unwrap() == std::fs::read(&source).unwrap(),
        "exported beside the source, nothing changes"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Box.gltf's one material, "Red", with its baseColorFactor.
#[test]
fn gltf_materials_carry_their_base_colour() {
    let doc = open("Box/glTF/Box.gltf");
    let g = &doc.geometry;
    let json = file_json(&fixture("Box/glTF/Box.gltf"));
    let factor: Vec<f32> = json["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect();
    assert!(g.triangle_surface.iter().all(|s| s == 0));
    assert_eq!(g.surfaces[0].name, "Red");
    assert_eq!(g.surfaces[0].base_color.to_vec(), factor);
}

/// An OBJ exported as GLB reads back with the same triangles: the same corner positions (bit
/// for bit, the edit included) and every triangle's colour. Vertices are split where the
/// OBJ's texture coordinates have seams, so compare corners by position, not by index.
#[test]
fn obj_as_glb_keeps_positions_triangles_and_colours() {
    let mut doc = open("kenney-car-kit/sedan.obj");
    doc.geometry.sets[0].positions[0].y += 0.25;
    doc.geometry.refresh_instance(0, None);
    let edited = doc.geometry.world_positions[0];
    let out = scratch("obj-as-glb").join("sedan.glb");
    doc.save(&out, false).unwrap();
    let back = Document::open(&out, &mut |_| {}).unwrap();
    let (a, b) = (&doc.geometry, &back.geometry);
    // triangles are regrouped by material: compare them as sets of (corners, colour)
    let keyed = |g: &kelvin_sculpt::document::Geometry| {
        let mut v: Vec<([[u32; 3]; 3], [u32; 4])> = g
            .world_triangles
            .iter()
            .zip(g.triangle_surface.iter())
            .map(|(t, s)| {
                let corners = t.map(|c| g.world_positions[c as usize].to_array().map(f32::to_bits));
                (corners, g.surfaces[s as usize].base_color.map(f32::to_bits))
            })
            .collect();
        v.sort_unstable();
        v
    };
    assert_eq!(keyed(a), keyed(b));
    assert!(b.world_positions.contains(&edited), "the edit is exported");
    assert!(b.world_positions.len() >= a.world_positions.len());
}

/// A named pipe with no writer would block the read forever, and a buffer URI naming a device
/// (`/dev/zero`) would never finish reading: both are refused with an error that names them.
/// A folder, or an export name without an extension, is told so too.
#[cfg(unix)]
#[test]
fn pipes_and_devices_are_refused_not_read() {
    let dir = scratch("not-a-file");
    let fifo = dir.join("pipe.obj");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .expect("mkfifo (coreutils) runs");
    assert!(made.success());
    let err = Document::open(&fifo, &mut |_| {}).unwrap_err();
    assert!(matches!(err.kind, LoadErrorKind::Io { .. }), "{err}");
    let text = err.to_string();
    assert!(
        text.contains("pipe.obj") && text.contains("a named pipe, not a file"),
        "{text}"
    );

    let err = Document::open(&dir, &mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("a folder, not a file"), "{err}");
    let doc = open("Box/glTF/Box.gltf");
    let err = doc.save(&dir.join("no-extension"), false).unwrap_err();
    assert!(err.to_string().contains("no file extension"), "{err}");

    let gltf = dir.join("zero.gltf");
    std::fs::write(
        &gltf,
        r#"{"asset":{"version":"2.0"},"buffers":[{"uri":"/dev/zero","byteLength":36}]}"#,
    )
    .unwrap();
    let err = Document::open(&gltf, &mut |_| {}).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("buffer 0 (/dev/zero)") && text.contains("a device, not a file"),
        "{text}"
    );
}
