//! `apply --as-morph-target`: the sculpt written as a blend shape. Every output is read back
//! with a second, independent reader (the `gltf` crate, which also validates the JSON) and
//! checked by the Khronos glTF-Validator; the sculpted positions it must reproduce come from
//! a plain (baked) `apply` with the same grab.

use gltf::Gltf;
use gltf::animation::util::ReadOutputs;
use kelvin_e2e::{fixture, run, scratch, stderr, stdout, validate};
use serde_json::{Value, json};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// A glTF file as the `gltf` crate reads it, with its buffers and its JSON.
struct Asset {
    gltf: Gltf,
    buffers: Vec<Vec<u8>>,
    json: Value,
}

fn load(path: &Path) -> Asset {
    let bytes = std::fs::read(path).expect("the file exists");
    let gltf = Gltf::from_slice(&bytes)
        .unwrap_or_else(|e| panic!("{}: the gltf crate refuses it: {e}", path.display()));
    let json = if bytes.starts_with(b"glTF") {
        let glb = gltf::binary::Glb::from_slice(&bytes).expect("a GLB");
        serde_json::from_slice(&glb.json).expect("JSON chunk")
    } else {
        serde_json::from_slice(&bytes).expect("JSON")
    };
    let buffers = gltf
        .document
        .buffers()
        .map(|b| match b.source() {
            gltf::buffer::Source::Bin => gltf.blob.clone().expect("a BIN chunk"),
            gltf::buffer::Source::Uri(uri) => {
                std::fs::read(path.with_file_name(uri)).expect("the buffer file")
            }
        })
        .collect();
    Asset {
        gltf,
        buffers,
        json,
    }
}

impl Asset {
    fn mesh(&self, m: usize) -> gltf::Mesh<'_> {
        self.gltf.document.meshes().nth(m).expect("the mesh")
    }
}

/// The element bytes of a plainly stored accessor, `None` when it is sparse or has no view.
fn raw(acc: &gltf::Accessor<'_>, buffers: &[Vec<u8>]) -> Option<Vec<u8>> {
    if acc.sparse().is_some() {
        return None;
    }
    let view = acc.view()?;
    let stride = view.stride().unwrap_or(acc.size());
    let data = &buffers[view.buffer().index()];
    let base = view.offset() + acc.offset();
    Some(
        (0..acc.count())
            .flat_map(|i| data[base + i * stride..][..acc.size()].iter().copied())
            .collect(),
    )
}

type Vec3s = Vec<[f32; 3]>;

/// Positions, normals and morph targets (position and normal deltas) of a primitive.
struct Read {
    positions: Vec3s,
    normals: Option<Vec3s>,
    targets: Vec<(Option<Vec3s>, Option<Vec3s>)>,
}

fn read(asset: &Asset, prim: &gltf::Primitive<'_>) -> Read {
    let r = prim.reader(|b| Some(&asset.buffers[b.index()][..]));
    Read {
        positions: r.read_positions().expect("POSITION").collect(),
        normals: r.read_normals().map(Iterator::collect),
        targets: r
            .read_morph_targets()
            .map(|(p, n, _)| (p.map(Iterator::collect), n.map(Iterator::collect)))
            .collect(),
    }
}

fn apply(input: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "apply",
        input.to_str().expect("path"),
        "-o",
        out.to_str().expect("path"),
    ];
    args.extend_from_slice(extra);
    run(&args)
}

/// A grab at the corner of the bounds of `input`, up by a tenth of its height.
fn corner_grab(input: &Path) -> String {
    let out = run(&["info", "--json", input.to_str().expect("path")]);
    assert!(out.status.success(), "{}", stderr(&out));
    let meta: Value = serde_json::from_str(&stdout(&out)).expect("JSON");
    let num = |v: &Value| v.as_f64().expect("a number");
    let (lo, hi) = (&meta["bounds"][0], &meta["bounds"][1]);
    format!(
        "--grab={},{},{}:0,{},0",
        num(&hi[0]),
        num(&hi[1]),
        num(&hi[2]),
        0.1 * (num(&hi[1]) - num(&lo[1])).max(0.1)
    )
}

/// The validator's warnings and infos (severity 1 and 2), as (code, pointer) pairs.
fn notes(report: &Value) -> BTreeSet<(String, String)> {
    report["messages"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|m| matches!(m["severity"].as_u64(), Some(1 | 2)))
        .map(|m| {
            let text = |k: &str| m[k].as_str().unwrap_or_default().to_owned();
            (text("code"), text("pointer"))
        })
        .collect()
}

/// 0 errors, and no warning or info that `baseline` (the source's report) did not have.
fn assert_valid(out: &Path, baseline: Option<&Value>) {
    let Some(report) = validate(out) else { return };
    assert_eq!(report["numErrors"], 0, "{}: {report:#}", out.display());
    let before = baseline.map(notes).unwrap_or_default();
    let new: Vec<_> = notes(&report).difference(&before).cloned().collect();
    assert!(new.is_empty(), "{}: new messages {new:?}", out.display());
}

/// Whether `a + d` is `b` within f32 rounding (a few ulps of the larger magnitude).
fn reproduces(a: [f32; 3], d: [f32; 3], b: [f32; 3]) -> bool {
    (0..3).all(|c| {
        let scale = a[c].abs().max(b[c].abs()).max(f32::MIN_POSITIVE);
        ((a[c] + d[c]) - b[c]).abs() <= 2.0 * f32::EPSILON * scale
    })
}

/// A channel's weight outputs as floats and its number of keyframes.
type WeightTrack = Option<(Vec<f32>, usize)>;

/// The weights animation outputs of every channel of every animation (`None` for other paths).
fn weight_outputs(asset: &Asset) -> Vec<Vec<WeightTrack>> {
    asset
        .gltf
        .document
        .animations()
        .map(|anim| {
            anim.channels()
                .map(|ch| {
                    let r = ch.reader(|b| Some(&asset.buffers[b.index()][..]));
                    match r.read_outputs() {
                        Some(ReadOutputs::MorphTargetWeights(w)) => {
                            let keys = r.read_inputs().expect("inputs").count();
                            Some((w.into_f32().collect(), keys))
                        }
                        _ => None,
                    }
                })
                .collect()
        })
        .collect()
}

/// What one morph-target export of a glTF source showed.
#[derive(Debug, Default)]
struct Seen {
    meshes_with_target: usize,
    moved_vertices: usize,
    still_vertices: usize,
    animated_channels: usize,
}

/// Checks `morph` (written with target `name`) against the `source` it came from and the
/// `baked` export of the same edit; `same_layout`: the source is a glTF whose JSON the export
/// keeps (not a conversion, where new accessors shift the indices of later ones).
fn check_against(
    source: &Asset,
    baked: &Asset,
    morph: &Asset,
    name: &str,
    same_layout: bool,
) -> Seen {
    let mut seen = Seen::default();
    let sd = &source.gltf.document;
    assert_eq!(sd.meshes().count(), morph.gltf.document.meshes().count());
    let mut edited_meshes = BTreeSet::new();
    for m in 0..sd.meshes().count() {
        let (ms, mb, mm) = (source.mesh(m), baked.mesh(m), morph.mesh(m));
        let old = ms
            .primitives()
            .next()
            .map_or(0, |p| p.morph_targets().count());
        let prims: Vec<_> = ms
            .primitives()
            .zip(mb.primitives())
            .zip(mm.primitives())
            .map(|((s, b), m)| (s, b, m))
            .collect();
        let edited = prims
            .iter()
            .any(|(s, b, _)| read(source, s).positions != read(baked, b).positions);
        for (s, b, mp) in &prims {
            let (rs, rb, rm) = (read(source, s), read(baked, b), read(morph, mp));
            // the base attributes, byte for byte
            for sem in [
                gltf::Semantic::Positions,
                gltf::Semantic::Normals,
                gltf::Semantic::Tangents,
            ] {
                let (Some(a), Some(c)) = (s.get(&sem), mp.get(&sem)) else {
                    assert_eq!(s.get(&sem).is_some(), mp.get(&sem).is_some(), "{sem:?}");
                    continue;
                };
                match raw(&a, &source.buffers) {
                    Some(bytes) => assert_eq!(raw(&c, &morph.buffers), Some(bytes), "{sem:?}"),
                    None => assert_eq!(a.index(), c.index()),
                }
            }
            assert_eq!(rm.positions, rs.positions);
            assert_eq!(rm.normals, rs.normals);
            // the file's own targets are kept, and every primitive of an edited mesh has one more
            assert_eq!(&rm.targets[..old], &rs.targets[..], "mesh {m}");
            assert_eq!(rm.targets.len(), old + usize::from(edited), "mesh {m}");
            if !edited {
                continue;
            }
            let (Some(delta), normals) = &rm.targets[old] else {
                panic!("mesh {m}: the new target has no POSITION");
            };
            assert_eq!(
                normals.is_some(),
                rs.normals.is_some(),
                "NORMAL deltas where NORMAL"
            );
            for (v, d) in delta.iter().enumerate() {
                let (a, b) = (rs.positions[v], rb.positions[v]);
                if a.map(f32::to_bits) == b.map(f32::to_bits) {
                    assert_eq!(
                        d.map(f32::to_bits),
                        [0; 3],
                        "mesh {m} vertex {v} did not move"
                    );
                    seen.still_vertices += 1;
                } else {
                    assert!(
                        reproduces(a, *d, b),
                        "mesh {m} vertex {v}: {a:?} + {d:?} ≠ {b:?}"
                    );
                    seen.moved_vertices += 1;
                }
            }
        }
        let (js, jm) = (&source.json["meshes"][m], &morph.json["meshes"][m]);
        if !edited {
            if same_layout {
                assert_eq!(jm, js, "an unedited mesh is left alone");
            }
            continue;
        }
        edited_meshes.insert(m);
        seen.meshes_with_target += 1;
        let names = jm["extras"]["targetNames"].as_array().expect("targetNames");
        assert_eq!(names.len(), old + 1);
        assert_eq!(names[old], name);
        for (i, n) in names[..old].iter().enumerate() {
            let kept = js["extras"]["targetNames"].get(i).cloned();
            assert_eq!(n, &kept.unwrap_or_else(|| json!(format!("target {i}"))));
        }
        match (ms.weights(), mm.weights()) {
            (Some(ws), Some(wm)) => assert_eq!(wm, [ws, &[0.0]].concat()),
            (None, Some(wm)) => assert_eq!(wm, vec![0.0; old + 1], "weights written out"),
            (None, None) => assert_eq!(old, 0),
            (Some(_), None) => panic!("mesh {m}: weights dropped"),
        }
        // skins and attributes untouched
        let prims = js["primitives"].as_array().expect("primitives");
        for (p, prim) in prims.iter().enumerate().filter(|_| same_layout) {
            assert_eq!(jm["primitives"][p]["attributes"], prim["attributes"]);
        }
    }
    assert_eq!(morph.json["skins"], source.json["skins"]);
    let uses_edited =
        |n: &gltf::Node<'_>| n.mesh().is_some_and(|m| edited_meshes.contains(&m.index()));
    for (ns, nm) in sd.nodes().zip(morph.gltf.document.nodes()) {
        match (ns.weights(), nm.weights()) {
            (Some(ws), Some(wm)) if uses_edited(&ns) => assert_eq!(wm, [ws, &[0.0]].concat()),
            (ws, wm) => assert_eq!(ws, wm),
        }
    }
    // every animated weight list gets a 0 after each group of the old targets' values
    let (before, after) = (weight_outputs(source), weight_outputs(morph));
    for (anim, (cs, cm)) in sd.animations().zip(before.iter().zip(&after)) {
        for ((ch, s), m) in anim.channels().zip(cs).zip(cm) {
            let node = ch.target().node();
            match (s, m) {
                (Some((s, keys)), Some((m, _))) if uses_edited(&node) => {
                    let old = node
                        .mesh()
                        .expect("a mesh")
                        .primitives()
                        .next()
                        .expect("a primitive")
                        .morph_targets()
                        .count();
                    assert_eq!(s.len() % old, 0);
                    let groups = s.len() / old;
                    assert!(
                        groups == *keys || groups == 3 * keys,
                        "{groups} groups, {keys} keys"
                    );
                    assert_eq!(m.len(), groups * (old + 1));
                    for (gs, gm) in s.chunks(old).zip(m.chunks(old + 1)) {
                        assert_eq!(&gm[..old], gs);
                        assert_eq!(gm[old], 0.0);
                    }
                    seen.animated_channels += 1;
                }
                (s, m) => assert_eq!(s, m),
            }
        }
    }
    seen
}

/// A grab exported as a morph target from each glTF sample (GLB and glTF output), checked in
/// the `gltf` crate and the validator.
fn morph_export_of(rel: &str, expect_animated: usize) -> Seen {
    let input = fixture(rel);
    let stem = input
        .file_stem()
        .expect("stem")
        .to_string_lossy()
        .into_owned();
    let dir = scratch(&format!("morph-{stem}"));
    let grab = corner_grab(&input);
    let baked = dir.join("baked.glb");
    let res = apply(&input, &baked, &[&grab]);
    assert!(res.status.success(), "{rel}: {}", stderr(&res));
    let baseline = validate(&input);
    let mut seen = Seen::default();
    for ext in ["glb", "gltf"] {
        let out = dir.join(format!("morph.{ext}"));
        let res = apply(&input, &out, &[&grab, "--as-morph-target", "sculpt"]);
        assert!(res.status.success(), "{rel} → {ext}: {}", stderr(&res));
        assert_valid(&out, baseline.as_ref());
        seen = check_against(&load(&input), &load(&baked), &load(&out), "sculpt", true);
        assert!(
            seen.meshes_with_target > 0 && seen.moved_vertices > 0,
            "{rel}: {seen:?}"
        );
        assert_eq!(seen.animated_channels, expect_animated, "{rel}");
    }
    println!("{rel}: {seen:?}");
    seen
}

#[test]
fn box_gains_its_first_target_and_a_second_one_on_top() {
    morph_export_of("Box/glTF/Box.gltf", 0);
    // the export again, as a second sculpt: the first target stays, a clashing name is refused
    let dir = scratch("morph-twice");
    let input = fixture("Box/glTF-Binary/Box.glb");
    let once = dir.join("once.glb");
    let grab = corner_grab(&input);
    let res = apply(&input, &once, &[&grab, "--as-morph-target", "sculpt"]);
    assert!(res.status.success(), "{}", stderr(&res));
    let twice = dir.join("twice.glb");
    let res = apply(&once, &twice, &[&grab, "--as-morph-target", "sculpt"]);
    assert_eq!(res.status.code(), Some(1), "{}", stderr(&res));
    assert!(
        stderr(&res).contains("already has a morph target named 'sculpt'"),
        "{}",
        stderr(&res)
    );
    assert!(!twice.exists());
    let res = apply(
        &once,
        &twice,
        &["--grab=-0.5,-0.5,-0.5:0.1,0,0", "--as-morph-target", "dent"],
    );
    assert!(res.status.success(), "{}", stderr(&res));
    assert_valid(&twice, validate(&once).as_ref());
    let baked = dir.join("baked.glb");
    let res = apply(&once, &baked, &["--grab=-0.5,-0.5,-0.5:0.1,0,0"]);
    assert!(res.status.success(), "{}", stderr(&res));
    let seen = check_against(&load(&once), &load(&baked), &load(&twice), "dent", true);
    assert_eq!(seen.meshes_with_target, 1);
    assert_eq!(
        load(&twice).json["meshes"][0]["extras"]["targetNames"],
        json!(["sculpt", "dent"])
    );
}

#[test]
fn simple_morph_keeps_its_targets_and_its_animation_grows() {
    let seen = morph_export_of("SimpleMorph/glTF/SimpleMorph.gltf", 1);
    assert_eq!(seen.meshes_with_target, 1);
}

#[test]
fn simple_skin_keeps_its_skin() {
    morph_export_of("SimpleSkin/glTF/SimpleSkin.gltf", 0);
}

#[test]
fn cesium_milk_truck_gains_a_target_where_the_grab_reached() {
    let seen = morph_export_of("CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb", 0);
    // a stroke ends exactly, on every vertex its field reaches in f32, so every vertex may
    // have moved; any that did not has a delta of exactly 0 (checked in check_against, and
    // with a mesh that keeps some in the morph module's tests)
    assert!(seen.moved_vertices > 0, "{seen:?}");
}

/// An OBJ exported as a GLB with the sculpt as a target: the base is what a plain conversion
/// writes, base + delta what the baked export writes.
#[test]
fn obj_source_as_glb_holds_the_unedited_mesh_and_the_target() {
    let dir = scratch("morph-obj");
    let input = fixture("kenney-car-kit/sedan.obj");
    let grab = corner_grab(&input);
    let plain = dir.join("plain.glb");
    let baked = dir.join("baked.glb");
    let morph = dir.join("morph.glb");
    for (out, args) in [
        (&plain, vec![]),
        (&baked, vec![grab.as_str()]),
        (&morph, vec![grab.as_str(), "--as-morph-target", "bump"]),
    ] {
        let res = apply(&input, out, &args);
        assert!(res.status.success(), "{}", stderr(&res));
    }
    assert_valid(&morph, validate(&plain).as_ref());
    // the plain conversion plays the source: no targets of its own
    let seen = check_against(&load(&plain), &load(&baked), &load(&morph), "bump", false);
    assert!(seen.moved_vertices > 0, "{seen:?}");
    let json = load(&morph).json;
    for mesh in json["meshes"].as_array().expect("meshes") {
        assert_eq!(mesh["weights"], json!([0.0]));
        assert_eq!(mesh["extras"]["targetNames"], json!(["bump"]));
    }
}

#[test]
fn obj_output_refuses_the_option_and_writes_nothing() {
    let dir = scratch("morph-refused");
    for (input, out, name) in [
        (
            fixture("kenney-car-kit/sedan.obj"),
            dir.join("out.obj"),
            "sculpt",
        ),
        (fixture("Box/glTF/Box.gltf"), dir.join("box.obj"), "sculpt"),
        (fixture("Box/glTF/Box.gltf"), dir.join("box.glb"), " "),
    ] {
        let res = apply(
            &input,
            &out,
            &["--grab=0,0,0:0,0.1,0", "--as-morph-target", name],
        );
        assert_eq!(res.status.code(), Some(2), "{}", stderr(&res));
        let why = if name.trim().is_empty() {
            "needs a name"
        } else {
            "OBJ has no morph targets"
        };
        assert!(stderr(&res).contains(why), "{}", stderr(&res));
        assert!(!out.exists(), "{}", out.display());
    }
}

/// Without a grab nothing moves: the option adds no target and says so.
#[test]
fn without_an_edit_no_target_is_added() {
    let dir = scratch("morph-noop");
    let out: PathBuf = dir.join("same.glb");
    let input = fixture("Box/glTF-Binary/Box.glb");
    let res = apply(&input, &out, &["--as-morph-target", "sculpt"]);
    assert!(res.status.success(), "{}", stderr(&res));
    assert!(
        stdout(&res).contains("no morph target was added"),
        "{}",
        stdout(&res)
    );
    assert_eq!(load(&out).json, load(&input).json);
}

/// The synthetic file: quantized positions and normals, a sparse POSITION, a strip, a fan and
/// a line primitive that shares the fan's positions (and so its target). The `gltf` crate
/// does not read `KHR_mesh_quantization`, so this one is checked by the validator and by
/// reading it back here.
#[test]
fn quantized_and_sparse_sources_keep_their_storage_and_gain_float_targets() {
    use kelvin_sculpt::document::Document;
    let dir = scratch("morph-synthetic");
    let input = dir.join("synthetic.glb");
    std::fs::write(
        &input,
        kelvin_sculpt::document::gltf::test_util::synthetic().glb,
    )
    .expect("write");
    let grabs = [
        "--eps",
        "0.5",
        "--grab=1,1,0:0,0,0.2",
        "--grab=1,1,1.5:0.1,0,0",
    ];
    let out = dir.join("morph.glb");
    let res = apply(
        &input,
        &out,
        &[&grabs[..], &["--as-morph-target", "sculpt"]].concat(),
    );
    assert!(res.status.success(), "{}", stderr(&res));
    assert_valid(&out, validate(&input).as_ref());
    let glb = |p: &Path| {
        let bytes = std::fs::read(p).expect("written");
        let glb = gltf::binary::Glb::from_slice(&bytes).expect("a GLB");
        let json: Value = serde_json::from_slice(&glb.json).expect("JSON");
        (json, glb.bin.expect("BIN").into_owned())
    };
    let ((js, bs), (jm, bm)) = (glb(&input), glb(&out));
    // the source's accessors, views and bytes come first, unchanged
    let n = js["accessors"].as_array().expect("accessors").len();
    assert_eq!(
        jm["accessors"].as_array().expect("accessors")[..n],
        js["accessors"].as_array().expect("accessors")[..]
    );
    let v = js["bufferViews"].as_array().expect("views").len();
    assert_eq!(
        jm["bufferViews"].as_array().expect("views")[..v],
        js["bufferViews"].as_array().expect("views")[..]
    );
    assert_eq!(bm[..bs.len()], bs[..]);
    assert_eq!(jm["extensionsRequired"], json!(["KHR_mesh_quantization"]));
    // both meshes were reached; the line primitive reads the fan's positions, so it carries
    // the fan's target
    for m in 0..2 {
        assert_eq!(
            jm["meshes"][m]["extras"]["targetNames"],
            json!(["sculpt"]),
            "mesh {m}"
        );
    }
    let prims = &jm["meshes"][1]["primitives"];
    assert_eq!(prims[2]["targets"][0], prims[1]["targets"][0]);
    // and the base reads back as the source's positions, bit for bit
    let bits = |p: &Path| -> Vec<[u32; 3]> {
        let doc = Document::open(p, &mut |_| {}).expect("reads");
        doc.geometry
            .world_positions
            .iter()
            .map(|p| p.to_array().map(f32::to_bits))
            .collect()
    };
    assert_eq!(bits(&out), bits(&input));
}
