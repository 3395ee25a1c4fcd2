//! Exports are self-contained: written to a fresh folder that is then moved elsewhere, they
//! still load, every relative reference resolving inside the folder, the files copied along
//! byte for byte the source's. And an export is all files or none: refused or failed, it
//! leaves nothing new behind.

use kelvin_e2e::{fixture, run, scratch, stderr, validate};
use kelvin_sculpt::document::Document;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Every file and folder under `dir`, relative to it, sorted.
fn listing(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("listable") {
            let p = e.expect("entry").path();
            if p.is_dir() {
                stack.push(p.clone());
            }
            out.push(p.strip_prefix(dir).expect("below").to_path_buf());
        }
    }
    out.sort();
    out
}

/// Copies the folder `from` to `to` (which must not exist).
fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("made");
    for rel in listing(from) {
        let (a, b) = (from.join(&rel), to.join(&rel));
        if a.is_dir() {
            std::fs::create_dir_all(&b).expect("made");
        } else {
            std::fs::copy(&a, &b).expect("copied");
        }
    }
}

/// The glTF JSON of a `.gltf` or `.glb` file.
fn gltf_json(path: &Path) -> Value {
    let bytes = std::fs::read(path).expect("readable");
    let json = if bytes.starts_with(b"glTF") {
        let len = u32::from_le_bytes(bytes[12..16].try_into().expect("4 bytes")) as usize;
        bytes[20..20 + len].to_vec()
    } else {
        bytes
    };
    serde_json::from_slice(&json).expect("glTF JSON")
}

/// `%XX` decoded (an independent, minimal decoder for the test).
fn decode(uri: &str) -> String {
    let mut out = Vec::new();
    let b = uri.as_bytes();
    let mut i = 0;
    while i < b.len() {
        let hex = b
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok());
        if b[i] == b'%'
            && let Some(v) = hex.and_then(|h| u8::from_str_radix(h, 16).ok())
        {
            out.push(v);
            i += 3;
            continue;
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8(out).expect("utf-8")
}

/// The relative file references of an export: (file that refers, name as written, the file
/// the same reference named in the source). glTF: buffer and image URIs; OBJ: `mtllib`
/// names and, in each library, the last word of every map statement.
fn references(out: &Path, source: &Path) -> Vec<(PathBuf, String, PathBuf)> {
    let mut refs = Vec::new();
    let dir = out.parent().expect("folder");
    let src_dir = source.parent().expect("folder");
    if out.extension().is_some_and(|e| e == "obj") {
        let mtllib = |p: &Path| -> Vec<String> {
            std::fs::read_to_string(p)
                .expect("text")
                .lines()
                .filter_map(|l| l.strip_prefix("mtllib "))
                .flat_map(|l| l.split_whitespace().map(str::to_owned).collect::<Vec<_>>())
                .collect()
        };
        for (name, was) in mtllib(out).into_iter().zip(mtllib(source)) {
            let (lib, src_lib) = (dir.join(&name), src_dir.join(&was));
            let maps = |p: &Path| -> Vec<String> {
                String::from_utf8_lossy(&std::fs::read(p).expect("library"))
                    .lines()
                    .filter(|l| {
                        let k = l.split_whitespace().next().unwrap_or("").to_lowercase();
                        k.starts_with("map_") || ["bump", "disp", "decal", "refl"].contains(&&*k)
                    })
                    .filter_map(|l| l.split_whitespace().last().map(str::to_owned))
                    .collect()
            };
            for (m, was_m) in maps(&lib).into_iter().zip(maps(&src_lib)) {
                let from = src_lib.parent().expect("folder").join(was_m);
                refs.push((lib.clone(), m, from));
            }
            refs.push((out.to_path_buf(), name, src_lib));
        }
        return refs;
    }
    let (json, was) = (gltf_json(out), gltf_json(source));
    for key in ["buffers", "images"] {
        let list = json[key].as_array().cloned().unwrap_or_default();
        for (i, item) in list.iter().enumerate() {
            let Some(uri) = item["uri"].as_str() else {
                continue;
            };
            if uri.starts_with("data:") {
                continue;
            }
            let from = was[key][i]["uri"].as_str().map(|u| src_dir.join(decode(u)));
            refs.push((out.to_path_buf(), decode(uri), from.unwrap_or_default()));
        }
    }
    refs
}

/// Exports `rel` to a fresh folder, moves the folder, and checks the export there: every
/// reference resolves inside it; files whose content did not change are the source's bytes;
/// positions read back as the export wrote them; the glTF-Validator finds no error.
fn export_move_and_check(rel_source: &Path, name: &str, out_name: &str, grab: Option<&str>) {
    let dir = scratch(&format!("moved-{name}"));
    let first = dir.join("first");
    let out = first.join(out_name);
    std::fs::create_dir_all(&first).expect("made");
    let mut args = vec![
        "apply",
        rel_source.to_str().expect("path"),
        "-o",
        out.to_str().expect("path"),
    ];
    args.extend(grab);
    let res = run(&args);
    assert!(res.status.success(), "{name}: {}", stderr(&res));
    assert!(
        stderr(&res).is_empty(),
        "{name}: no warnings: {}",
        stderr(&res)
    );
    let written = Document::open(&out, &mut |_| {}).expect("the export opens");
    // move the folder; the source stays where it is, so only a reference that climbed back to
    // it could still be satisfied, and the checks below refuse those
    let moved = dir.join("elsewhere").join("moved");
    std::fs::create_dir_all(moved.parent().expect("parent")).expect("made");
    std::fs::rename(&first, &moved).expect("moved");
    let out = moved.join(out_name);
    let root = std::fs::canonicalize(&moved).expect("canonical");
    let refs = references(&out, rel_source);
    for (referrer, reference, source_file) in &refs {
        assert!(
            !reference.contains(':') && !reference.starts_with('/'),
            "{name}: {reference} is relative"
        );
        let target = referrer.parent().expect("folder").join(reference);
        let found = std::fs::canonicalize(&target)
            .unwrap_or_else(|e| panic!("{name}: {reference} in {referrer:?} is missing: {e}"));
        assert!(
            found.starts_with(&root),
            "{name}: {reference} resolves outside: {found:?}"
        );
        // a file the export did not write itself is a byte-for-byte copy of the source's
        let generated =
            out_name.ends_with(".gltf") && reference.ends_with(".bin") && grab.is_some()
                || reference.ends_with(".mtl") && refs.iter().any(|(r, _, _)| r == &target);
        if !generated && !source_file.as_os_str().is_empty() {
            assert_eq!(
                std::fs::read(&found).expect("copy"),
                std::fs::read(source_file).expect("source"),
                "{name}: {reference} is the source's {source_file:?}"
            );
        }
    }
    let again = Document::open(&out, &mut |_| {}).expect("the moved export opens");
    assert_eq!(
        again.geometry.world_positions, written.geometry.world_positions,
        "{name}: the same positions from the new place"
    );
    if grab.is_none() {
        let source = Document::open(rel_source, &mut |_| {}).expect("the source opens");
        assert_eq!(
            again.geometry.world_positions, source.geometry.world_positions,
            "{name}: without edits, the source's positions"
        );
    }
    if (out_name.ends_with(".gltf") || out_name.ends_with(".glb"))
        && let Some(report) = validate(&out)
    {
        assert_eq!(report["numErrors"], 0, "{name}: {report:#}");
    }
}

#[test]
fn gltf_exports_still_load_after_their_folder_moves() {
    let ttt = fixture("TextureTransformTest/glTF/TextureTransformTest.gltf");
    let boxy = fixture("Box/glTF/Box.gltf");
    let cases: &[(&Path, &str, &str, Option<&str>)] = &[
        (&boxy, "box", "Box.gltf", None),
        (
            &boxy,
            "box-edited",
            "Box.gltf",
            Some("--grab=0.5,0.5,0.5:0,0.1,0"),
        ),
        (&ttt, "ttt", "ttt.gltf", None),
        (&ttt, "ttt-glb", "ttt.glb", Some("--grab=0,0,0:0,0.05,0")),
    ];
    for &(src, name, out, grab) in cases {
        export_move_and_check(src, name, out, grab);
    }
    let skin = fixture("SimpleSkin/glTF/SimpleSkin.gltf");
    export_move_and_check(&skin, "skin", "skin.gltf", None);
}

/// A textured OBJ whose library and textures lie outside its folder (`../lib/cars.mtl`, and
/// in it `../textures/…` with options): the export copies them beside itself under new names
/// and rewrites those names, and only those.
#[test]
fn a_textured_obj_takes_its_library_and_textures_along() {
    let dir = scratch("textured-obj-source");
    let models = dir.join("models");
    std::fs::create_dir_all(&models).expect("made");
    std::fs::create_dir_all(dir.join("lib")).expect("made");
    std::fs::create_dir_all(dir.join("textures")).expect("made");
    let obj = std::fs::read_to_string(fixture("kenney-car-kit/sedan.obj")).expect("fixture");
    let obj = obj.replacen("mtllib sedan.mtl", "mtllib ../lib/cars.mtl", 1);
    std::fs::write(models.join("sedan.obj"), &obj).expect("written");
    let mut mtl = std::fs::read(fixture("kenney-car-kit/sedan.mtl")).expect("fixture");
    mtl.extend_from_slice(
        b"map_Kd -s 1 1 1 -clamp on ../textures/spot.png\r\nbump -bm 0.5 near.png\n",
    );
    std::fs::write(dir.join("lib/cars.mtl"), &mtl).expect("written");
    std::fs::copy(
        fixture("spot/spot_texture.png"),
        dir.join("textures/spot.png"),
    )
    .expect("copy");
    std::fs::copy(
        fixture("TextureTransformTest/glTF/UV.png"),
        dir.join("lib/near.png"),
    )
    .expect("copy");
    let source = models.join("sedan.obj");
    export_move_and_check(&source, "textured-obj", "car.obj", None);
    // and what it wrote, exactly: the library's map line renamed, nothing else
    let out = scratch("textured-obj-out").join("car.obj");
    let res = run(&[
        "apply",
        source.to_str().expect("path"),
        "-o",
        out.to_str().expect("path"),
    ]);
    assert!(res.status.success(), "{}", stderr(&res));
    let dir_out = out.parent().expect("folder");
    assert_eq!(
        listing(dir_out),
        ["car.obj", "cars.mtl", "near.png", "spot.png"].map(PathBuf::from)
    );
    let text = std::fs::read_to_string(&out).expect("written");
    assert_eq!(
        text,
        obj.replacen("mtllib ../lib/cars.mtl", "mtllib cars.mtl", 1)
    );
    let mut want = std::fs::read(fixture("kenney-car-kit/sedan.mtl")).expect("fixture");
    want.extend_from_slice(b"map_Kd -s 1 1 1 -clamp on spot.png\r\nbump -bm 0.5 near.png\n");
    assert_eq!(
        std::fs::read(dir_out.join("cars.mtl")).expect("library"),
        want
    );
}

#[test]
fn kenney_obj_export_still_loads_after_its_folder_moves() {
    export_move_and_check(
        &fixture("kenney-car-kit/sedan.obj"),
        "sedan",
        "sedan.obj",
        None,
    );
}

/// Exported beside its source, an unedited `.gltf` keeps pointing at the source's own files
/// and nothing but the new `.gltf` is written.
#[test]
fn exporting_beside_the_source_copies_nothing() {
    let dir = scratch("beside");
    copy_tree(&fixture("TextureTransformTest/glTF"), &dir);
    let before = listing(&dir);
    let out = dir.join("again.gltf");
    let res = run(&[
        "apply",
        dir.join("TextureTransformTest.gltf")
            .to_str()
            .expect("path"),
        "-o",
        out.to_str().expect("path"),
    ]);
    assert!(res.status.success(), "{}", stderr(&res));
    let mut expected = before;
    expected.push("again.gltf".into());
    expected.sort();
    assert_eq!(listing(&dir), expected);
    let (a, b) = (
        gltf_json(&out),
        gltf_json(&dir.join("TextureTransformTest.gltf")),
    );
    assert_eq!(a["images"], b["images"]);
    assert_eq!(a["buffers"], b["buffers"]);
}

/// One file in the way refuses the whole export: the folder is exactly as it was.
#[test]
fn refusing_to_overwrite_one_file_writes_none() {
    let dir = scratch("refuse-one");
    std::fs::write(dir.join("Arrow.png"), b"someone else's").expect("written");
    let before = listing(&dir);
    let out = dir.join("ttt.gltf");
    let res = run(&[
        "apply",
        fixture("TextureTransformTest/glTF/TextureTransformTest.gltf")
            .to_str()
            .expect("path"),
        "-o",
        out.to_str().expect("path"),
    ]);
    assert_eq!(res.status.code(), Some(1), "{}", stderr(&res));
    assert!(
        stderr(&res).contains("Arrow.png") && stderr(&res).contains("--force"),
        "{}",
        stderr(&res)
    );
    assert_eq!(listing(&dir), before, "nothing new");
    assert_eq!(
        std::fs::read(dir.join("Arrow.png")).expect("kept"),
        b"someone else's"
    );
    // with --force it replaces that file and writes the rest
    let res = run(&[
        "apply",
        fixture("TextureTransformTest/glTF/TextureTransformTest.gltf")
            .to_str()
            .expect("path"),
        "-o",
        out.to_str().expect("path"),
        "--force",
    ]);
    assert!(res.status.success(), "{}", stderr(&res));
    assert_eq!(
        std::fs::read(dir.join("Arrow.png")).expect("replaced"),
        std::fs::read(fixture("TextureTransformTest/glTF/Arrow.png")).expect("fixture")
    );
}

/// A failure partway through (a plain file where the export needs a folder, met after other
/// files were staged) leaves nothing behind: no temporaries, no folders, no files.
#[test]
fn a_failure_mid_export_leaves_nothing_behind() {
    let src = scratch("midway-source");
    copy_tree(&fixture("TextureTransformTest/glTF"), &src);
    std::fs::create_dir(src.join("tex")).expect("made");
    std::fs::rename(src.join("Error.png"), src.join("tex/Error.png")).expect("moved");
    let gltf = src.join("TextureTransformTest.gltf");
    let mut json = gltf_json(&gltf);
    let last = json["images"].as_array().expect("images").len() - 1;
    assert_eq!(json["images"][last]["uri"], "Error.png");
    json["images"][last]["uri"] = "tex/Error.png".into();
    std::fs::write(&gltf, serde_json::to_vec(&json).expect("json")).expect("written");
    let dir = scratch("midway");
    std::fs::write(dir.join("tex"), b"not a folder").expect("written");
    let before = listing(&dir);
    let res = run(&[
        "apply",
        gltf.to_str().expect("path"),
        "-o",
        dir.join("out.gltf").to_str().expect("path"),
        "--force",
    ]);
    assert_eq!(res.status.code(), Some(1), "{}", stderr(&res));
    assert!(stderr(&res).contains("Error.png"), "{}", stderr(&res));
    assert_eq!(listing(&dir), before, "nothing left behind");
}

/// References the export cannot take along (absolute URIs, missing files) are kept as they
/// are, each with a warning on stderr; the export still succeeds.
#[test]
fn absolute_and_missing_references_are_kept_with_warnings() {
    let src = scratch("warn-source");
    copy_tree(&fixture("TextureTransformTest/glTF"), &src);
    let gltf = src.join("TextureTransformTest.gltf");
    let mut json = gltf_json(&gltf);
    json["images"][0]["uri"] = "https://example.com/UV.png".into();
    json["images"][1]["uri"] = "gone.png".into();
    std::fs::write(&gltf, serde_json::to_vec(&json).expect("json")).expect("written");
    let out = scratch("warn").join("out.gltf");
    let res = run(&[
        "apply",
        gltf.to_str().expect("path"),
        "-o",
        out.to_str().expect("path"),
    ]);
    assert!(res.status.success(), "{}", stderr(&res));
    let err = stderr(&res);
    let warnings: Vec<&str> = err.lines().filter(|l| l.starts_with("warning: ")).collect();
    assert_eq!(warnings.len(), 2, "{err}");
    assert!(warnings[0].contains("https://example.com/UV.png"), "{err}");
    assert!(
        warnings[1].contains("gone.png") && warnings[1].contains("not found"),
        "{err}"
    );
    let written = gltf_json(&out);
    assert_eq!(written["images"][0]["uri"], "https://example.com/UV.png");
    assert_eq!(written["images"][1]["uri"], "gone.png");
    assert!(
        out.with_file_name("Correct.png").exists(),
        "the others are copied"
    );
}
