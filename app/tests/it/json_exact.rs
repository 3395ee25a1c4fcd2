//! Numbers in a glTF's JSON come back as they were written: compared as bytes and as source
//! text, never through the same parser on both sides.

use crate::fixtures::{fixture, scratch};
use glam::Vec3;
use kelvin_sculpt::document::{Document, Format};

/// Numbers that a parser which is not correctly rounded, or that re-spells floats, changes.
const TRICKY: [&str; 9] = [
    "-0.9960774183273315",
    "0.08848590403795242",
    "1.0",
    "1e-7",
    "-0.0",
    "12345678901234567890123",
    "9007199254740993",
    "0.30000000000000004",
    "2.5E+3",
];

/// One triangle in a `data:` buffer, with a node rotation, a material factor and extras that
/// hold the numbers above, written by hand on several lines.
fn tricky_gltf() -> String {
    let mut bin = Vec::new();
    for x in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
        bin.extend_from_slice(&x.to_le_bytes());
    }
    use base64::Engine;
    let data = base64::engine::general_purpose::STANDARD.encode(&bin);
    let [a, b, one, tiny, neg0, big, past53, sum, expo] = TRICKY;
    format!(
        r#"{{
  "asset": {{ "version": "2.0", "generator": "hand" }},
  "scene": 0,
  "scenes": [ {{ "nodes": [0] }} ],
  "nodes": [ {{ "mesh": 0, "rotation": [{a}, 0.0, {b}, {neg0}],
               "extras": {{ "big": {big}, "past53": {past53}, "sum": {sum}, "expo": {expo} }} }} ],
  "meshes": [ {{ "primitives": [ {{ "attributes": {{ "POSITION": 0 }}, "material": 0 }} ] }} ],
  "materials": [ {{ "pbrMetallicRoughness": {{ "baseColorFactor": [{one}, {tiny}, {sum}, 1] }} }} ],
  "accessors": [ {{ "bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                   "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0] }} ],
  "bufferViews": [ {{ "buffer": 0, "byteLength": 36 }} ],
  "buffers": [ {{ "byteLength": 36, "uri": "data:application/octet-stream;base64,{data}" }} ]
}}
"#
    )
}

fn glb_json_chunk(bytes: &[u8]) -> &[u8] {
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    &bytes[20..20 + len]
}

/// How an edited file spells each number of [`TRICKY`]: as the source did, except that
/// serde_json writes an exponent's `E` as `e` (the same value; the one respelling it makes).
fn written_as(n: &str) -> String {
    n.replace('E', "e")
}

/// Each number of [`TRICKY`] appears in `text` as a whole token, spelled as in the source.
fn assert_spelled_as_written(text: &str, what: &str) {
    for n in TRICKY {
        let n = written_as(n);
        let n = n.as_str();
        let found = text.match_indices(n).any(|(i, _)| {
            let before = text[..i].chars().next_back();
            let after = text[i + n.len()..].chars().next();
            let delimits =
                |c: Option<char>| c.is_none_or(|c| !(c.is_ascii_digit() || ".eE+-".contains(c)));
            delimits(before) && delimits(after)
        });
        assert!(found, "{what}: {n} is not written as in the source");
    }
}

#[test]
fn a_no_op_export_beside_the_source_is_byte_identical() {
    let dir = scratch("json-noop");
    let src = dir.join("tricky.gltf");
    std::fs::write(&src, tricky_gltf()).unwrap();
    let doc = Document::open(&src, &mut |_| {}).unwrap();
    let out = dir.join("again.gltf");
    doc.save(&out, false).unwrap();
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&src).unwrap());

    let truck = fixture("CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb");
    let doc = Document::open(&truck, &mut |_| {}).unwrap();
    let out = dir.join("truck.glb");
    doc.save(&out, false).unwrap();
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&truck).unwrap());
}

#[test]
fn an_edit_keeps_every_number_it_did_not_change_as_written() {
    let dir = scratch("json-edit");
    let src = dir.join("tricky.gltf");
    std::fs::write(&src, tricky_gltf()).unwrap();
    for ext in ["gltf", "glb"] {
        let mut doc = Document::open(&src, &mut |_| {}).unwrap();
        let set = &mut doc.geometry.sets[0];
        set.positions[1] += Vec3::new(0.25, 0.0, 0.5);
        set.recompute_all_normals();
        let out = dir.join(format!("edited.{ext}"));
        doc.save(&out, false).unwrap();
        let bytes = std::fs::read(&out).unwrap();
        let json = if ext == "glb" {
            glb_json_chunk(&bytes)
        } else {
            &bytes[..]
        };
        let text = std::str::from_utf8(json).unwrap();
        assert_spelled_as_written(text, ext);
        // and the edit itself is there: the new max x
        assert!(
            text.contains("1.25"),
            "{ext}: the edited bounds are missing"
        );
    }
}

#[test]
fn the_milk_trucks_seventeen_digit_rotation_survives_an_edit() {
    let dir = scratch("json-truck");
    let truck = fixture("CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb");
    let source = std::fs::read(&truck).unwrap();
    let source_text = std::str::from_utf8(glb_json_chunk(&source))
        .unwrap()
        .to_owned();
    let mut doc = Document::from_bytes(&truck, Format::Glb, source, &mut |_| {}).unwrap();
    doc.geometry.sets[0].positions[0] += Vec3::new(0.0, 0.01, 0.0);
    doc.geometry.sets[0].recompute_all_normals();
    let out = dir.join("truck.glb");
    doc.save(&out, false).unwrap();
    let bytes = std::fs::read(&out).unwrap();
    let text = std::str::from_utf8(glb_json_chunk(&bytes)).unwrap();
    assert!(text.contains("-0.9960774183273315"));
    // every number token of the source that is not an accessor bound comes back spelled alike
    let numbers = |t: &str| -> Vec<String> {
        let mut out = Vec::new();
        let mut cur = String::new();
        for c in t.chars() {
            if c.is_ascii_digit() || ".eE+-".contains(c) {
                cur.push(c);
            } else if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
        }
        out
    };
    let written: std::collections::HashSet<String> = numbers(text).into_iter().collect();
    let missing: Vec<String> = numbers(&source_text)
        .into_iter()
        .filter(|n| n.contains('.') && !written.contains(n))
        .collect();
    // only the edited accessor's min/max may change (at most 6 numbers)
    assert!(missing.len() <= 6, "respelled or lost: {missing:?}");
}
