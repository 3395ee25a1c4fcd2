//! Masks on the document: painted masks scale the field by 1 − mask, "connected only" keeps
//! the other parts still, mask edits are undo steps, and a glTF attribute can be the mask.

use glam::Vec3;
use kelvin_sculpt::document::field::{Integrator, Tool};
use kelvin_sculpt::document::session::Session;
use kelvin_sculpt::document::{Document, Format};
use kelvinlets::{BrushShape, Falloff, Material};
use std::fmt::Write;
use std::path::Path;

/// `parts` square grids of `n`×`n` quads side by side along x, `gap` apart, as an OBJ.
fn grids_obj(n: usize, parts: usize, gap: f32) -> String {
    let mut text = String::new();
    let mut base = 0;
    for part in 0..parts {
        let x0 = part as f32 * (1.0 + gap);
        for i in 0..=n {
            for j in 0..=n {
                let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
                writeln!(text, "v {} {} 0", x0 + u, v).unwrap();
            }
        }
        for i in 0..n {
            for j in 0..n {
                let at = |i: usize, j: usize| base + i * (n + 1) + j + 1;
                let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                writeln!(text, "f {a} {b} {c}\nf {a} {c} {d}").unwrap();
            }
        }
        base += (n + 1) * (n + 1);
    }
    text
}

fn session(text: String) -> Session {
    let doc = Document::from_bytes(
        Path::new("grids.obj"),
        Format::Obj,
        text.into_bytes(),
        &mut |_| {},
    )
    .unwrap();
    Session::new(doc)
}

fn tool(integrator: Integrator, eps: f64) -> Tool {
    let shape = BrushShape::new(eps, Material::new(1.0, 0.4).unwrap(), Falloff::default()).unwrap();
    let mut tool = Tool::grab(shape);
    tool.integrator = integrator;
    tool
}

fn bits(p: Vec3) -> [u32; 3] {
    p.to_array().map(f32::to_bits)
}

fn grab(s: &mut Session, tool: Tool, at: Vec3, d: Vec3) {
    s.begin_tool_stroke(at, Some(0), tool, &[]).unwrap();
    for k in 1..=4 {
        s.drag(d * (k as f32 / 4.0)).unwrap();
    }
    s.end_stroke();
}

/// A vertex under mask 1 keeps its bits; one under mask ½ moves by half the unmasked
/// displacement (the linear step, exactly the field times 1 − mask).
#[test]
fn the_field_is_multiplied_by_one_minus_the_mask() {
    let text = grids_obj(16, 1, 0.0);
    let mut plain = session(text.clone());
    let mut masked = session(text);
    let n = masked.document.geometry.sets[0].positions.len();
    let original = masked.document.geometry.sets[0].positions.clone();
    let mask: Vec<f32> = original
        .iter()
        .map(|p| {
            if p.x < 0.3 {
                1.0
            } else if p.x < 0.6 {
                0.5
            } else {
                0.0
            }
        })
        .collect();
    assert!(masked.set_masks(vec![mask.clone()]));
    assert!(masked.has_mask());
    let (at, d) = (Vec3::new(0.5, 0.5, 0.0), Vec3::new(0.05, 0.1, 0.3));
    grab(&mut plain, tool(Integrator::Linear, 0.3), at, d);
    grab(&mut masked, tool(Integrator::Linear, 0.3), at, d);
    let p = &plain.document.geometry.sets[0].positions;
    let m = &masked.document.geometry.sets[0].positions;
    for v in 0..n {
        let (o, full, got) = (original[v], p[v] - original[v], m[v] - original[v]);
        match mask[v] {
            1.0 => assert_eq!(bits(m[v]), bits(o), "vertex {v} is masked"),
            0.5 => assert!((got - full * 0.5).length() < 1e-6, "{v}: {got} vs {full}"),
            _ => assert!((got - full).length() < 1e-6, "{v}: {got} vs {full}"),
        }
    }
    assert!(
        p.iter()
            .zip(&original)
            .filter(|(a, b)| a.distance(**b) > 0.01)
            .count()
            > n / 4
    );
}

/// With the flow, a fully masked vertex keeps its bits too, and the rest moves.
#[test]
fn a_masked_flow_leaves_masked_vertices_exactly_where_they_were() {
    let mut s = session(grids_obj(16, 1, 0.0));
    let original = s.document.geometry.sets[0].positions.clone();
    let mask: Vec<f32> = original.iter().map(|p| f32::from(p.y > 0.5)).collect();
    s.set_masks(vec![mask.clone()]);
    grab(
        &mut s,
        tool(Integrator::Rk4, 0.25),
        Vec3::new(0.5, 0.5, 0.0),
        Vec3::new(0.4, 0.0, 0.2),
    );
    let p = &s.document.geometry.sets[0].positions;
    for v in 0..p.len() {
        if mask[v] == 1.0 {
            assert_eq!(bits(p[v]), bits(original[v]), "vertex {v}");
        }
    }
    assert!(
        p.iter()
            .zip(&original)
            .zip(&mask)
            .any(|((a, b), &m)| m == 0.0 && a.distance(*b) > 0.05)
    );
}

/// Two parts 0.05 apart, both well inside the brush: "connected only" moves the grabbed part
/// and leaves the other bit for bit; without it, both move.
#[test]
fn connected_only_leaves_the_other_part_where_it_was() {
    let text = grids_obj(8, 2, 0.05);
    for (connected_only, integrator) in [
        (true, Integrator::Linear),
        (true, Integrator::Rk4),
        (false, Integrator::Linear),
    ] {
        let mut s = session(text.clone());
        assert_eq!(s.num_parts(), 2);
        let original = s.document.geometry.sets[0].positions.clone();
        let mut t = tool(integrator, 0.4);
        t.connected_only = connected_only;
        grab(
            &mut s,
            t,
            Vec3::new(0.95, 0.5, 0.0),
            Vec3::new(0.0, 0.0, 0.3),
        );
        let p = &s.document.geometry.sets[0].positions;
        let (near, far): (Vec<usize>, Vec<usize>) =
            (0..p.len()).partition(|&v| original[v].x <= 1.0);
        assert!(near.iter().any(|&v| p[v].distance(original[v]) > 0.1));
        let other_moved = far.iter().any(|&v| bits(p[v]) != bits(original[v]));
        assert_eq!(other_moved, !connected_only, "{integrator:?}");
    }
}

/// Painting, clearing, inverting and smoothing the mask are each one undo step, and undo and
/// redo bring each mask back exactly.
#[test]
fn mask_edits_are_undo_steps() {
    let mut s = session(grids_obj(8, 1, 0.0));
    let n = s.document.geometry.sets[0].positions.len();
    let mask = |s: &Session| s.document.geometry.sets[0].mask.clone();
    s.begin_mask_stroke();
    assert!(s.mask_dab(&[Vec3::new(0.5, 0.5, 0.0)], Some(0), 0.3, false));
    assert!(s.mask_dab(&[Vec3::new(0.6, 0.5, 0.0)], Some(0), 0.3, false));
    assert!(s.end_mask_stroke());
    let painted = mask(&s);
    assert_eq!(painted.len(), n);
    assert_eq!(s.history.undo_len(), 1);
    assert!(painted.contains(&1.0) && painted.contains(&0.0));
    assert!(s.smooth_mask());
    let smoothed = mask(&s);
    assert_ne!(smoothed, painted);
    assert!(s.invert_mask());
    let inverted = mask(&s);
    assert!(inverted.iter().zip(&smoothed).all(|(a, b)| *a == 1.0 - *b));
    assert!(s.clear_mask());
    assert!(!s.has_mask());
    assert_eq!(s.history.undo_len(), 4);
    for expected in [&inverted, &smoothed, &painted] {
        assert!(s.undo());
        assert_eq!(&mask(&s), expected);
    }
    assert!(s.undo());
    assert!(mask(&s).is_empty());
    assert!(s.redo());
    assert_eq!(mask(&s), painted);
    // clearing an empty mask is no step
    let mut empty = session(grids_obj(4, 1, 0.0));
    assert!(!empty.clear_mask());
    assert_eq!(empty.history.undo_len(), 0);
}

/// A mask stroke moves nothing: only the mask changes, and the export is the same bytes as
/// before (masks are not written).
#[test]
fn a_mask_changes_no_position_and_is_not_exported() {
    let dir = crate::fixtures::scratch("mask-export");
    let mut s = session(grids_obj(4, 1, 0.0));
    let before = s.document.geometry.sets[0].positions.clone();
    s.mask_dab(&[Vec3::new(0.5, 0.5, 0.0)], Some(0), 0.5, false);
    s.end_mask_stroke();
    assert_eq!(s.document.geometry.sets[0].positions, before);
    let out = dir.join("masked.obj");
    s.document.save(&out, true).unwrap();
    let unmasked = session(grids_obj(4, 1, 0.0));
    let out2 = dir.join("plain.obj");
    unmasked.document.save(&out2, true).unwrap();
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&out2).unwrap());
}

/// A GLB of one quad whose `_MASK` attribute holds (0, 0.25, 1, 2): read as the mask, clamped
/// to [0, 1]; a missing attribute is refused by name; an OBJ has none.
#[test]
fn a_vertex_attribute_is_read_as_the_mask() {
    let positions: [[f32; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let mask: [f32; 4] = [0.0, 0.25, 1.0, 2.0];
    let indices: [u32; 6] = [0, 1, 2, 0, 2, 3];
    let mut bin = Vec::new();
    for p in positions {
        for x in p {
            bin.extend_from_slice(&x.to_le_bytes());
        }
    }
    for m in mask {
        bin.extend_from_slice(&m.to_le_bytes());
    }
    for i in indices {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    let json = serde_json::json!({
        "asset": { "version": "2.0" },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": [{ "mesh": 0 }],
        "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0, "_MASK": 1 }, "indices": 2 }] }],
        "buffers": [{ "byteLength": bin.len() }],
        "bufferViews": [
            { "buffer": 0, "byteOffset": 0, "byteLength": 48 },
            { "buffer": 0, "byteOffset": 48, "byteLength": 16 },
            { "buffer": 0, "byteOffset": 64, "byteLength": 24 }
        ],
        "accessors": [
            { "bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
              "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0] },
            { "bufferView": 1, "componentType": 5126, "count": 4, "type": "SCALAR" },
            { "bufferView": 2, "componentType": 5125, "count": 6, "type": "SCALAR" }
        ]
    });
    let glb = kelvin_sculpt::document::gltf::glb_bytes(&json, &bin).unwrap();
    let doc = Document::from_bytes(Path::new("masked.glb"), Format::Glb, glb, &mut |_| {}).unwrap();
    assert_eq!(
        doc.mask_from_attribute("_MASK").unwrap(),
        vec![vec![0.0, 0.25, 1.0, 1.0]]
    );
    let missing = doc.mask_from_attribute("_PROTECT").unwrap_err();
    assert!(
        missing.contains("masked.glb") && missing.contains("_PROTECT"),
        "{missing}"
    );
    let obj = session(grids_obj(2, 1, 0.0));
    let refused = obj.document.mask_from_attribute("_MASK").unwrap_err();
    assert!(refused.contains("OBJ"), "{refused}");
}
