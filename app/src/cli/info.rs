//! `kelvin-sculpt info FILE [--json]`: what a file holds and what sculpting will touch.

use crate::document::{Document, Source};
use anyhow::Result;
use clap::Args;
use serde::Serialize;
use serde_json::Value;
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// An .obj, .gltf or .glb file.
    pub file: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The facts `info` reports.
#[derive(Debug, Serialize)]
pub struct Info {
    /// OBJ, glTF or GLB.
    pub format: String,
    /// Meshes in the file (OBJ: 1).
    pub meshes: usize,
    /// Primitives over all meshes (OBJ: 1).
    pub primitives: usize,
    /// Nodes (OBJ: 0).
    pub nodes: usize,
    /// Sculptable placements (node × triangle primitive).
    pub instances: usize,
    /// Distinct position arrays the brush edits.
    pub vertex_sets: usize,
    /// Vertices in world space, over all instances.
    pub world_vertices: usize,
    /// Triangles in world space, over all instances.
    pub world_triangles: usize,
    /// World-space bounds: min and max.
    pub bounds: [[f32; 3]; 2],
    /// Vertex attributes present (glTF semantics; OBJ: v, vt, vn).
    pub attributes: Vec<String>,
    /// `extensionsUsed`.
    pub extensions_used: Vec<String>,
    /// `extensionsRequired`.
    pub extensions_required: Vec<String>,
    /// Things worth knowing before sculpting.
    pub warnings: Vec<String>,
}

fn strings(v: &Value, key: &str) -> Vec<String> {
    v.get(key)
        .and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(Value::as_str)
                .map(str::to_owned)
                .collect()
        })
        .unwrap_or_default()
}

/// Gathers [`Info`] for an open document.
pub fn describe(doc: &Document) -> Info {
    let g = &doc.geometry;
    let (lo, hi) = g.bounds().unwrap_or_default();
    let mut info = Info {
        format: doc.format.name().to_owned(),
        meshes: 1,
        primitives: 1,
        nodes: 0,
        instances: g.instances.len(),
        vertex_sets: g.sets.len(),
        world_vertices: g.num_world_vertices(),
        world_triangles: g.world_triangles.len(),
        bounds: [lo.to_array(), hi.to_array()],
        attributes: Vec::new(),
        extensions_used: Vec::new(),
        extensions_required: Vec::new(),
        warnings: Vec::new(),
    };
    match &doc.source {
        Source::Obj(src) => {
            info.attributes.push("v".into());
            if src.num_texcoords > 0 {
                info.attributes.push("vt".into());
            }
            if src.num_normals() > 0 {
                info.attributes.push("vn".into());
            }
            let unused = {
                let mut used = vec![false; g.sets[0].positions.len()];
                for t in &g.sets[0].triangles {
                    for &v in t {
                        used[v as usize] = true;
                    }
                }
                used.iter().filter(|u| !**u).count()
            };
            if unused > 0 {
                info.warnings.push(format!(
                    "{unused} vertices are used by no face (kept, not drawn)"
                ));
            }
            info.warnings.extend(src.warnings.iter().cloned());
        }
        Source::Gltf(src) => {
            let json = src.json();
            let meshes = json
                .get("meshes")
                .and_then(Value::as_array)
                .cloned()
                .unwrap_or_default();
            info.meshes = meshes.len();
            info.nodes = json
                .get("nodes")
                .and_then(Value::as_array)
                .map_or(0, Vec::len);
            let mut attrs = std::collections::BTreeSet::new();
            let (mut non_triangle, mut morphs) = (0, 0);
            for m in &meshes {
                for p in m
                    .get("primitives")
                    .and_then(Value::as_array)
                    .into_iter()
                    .flatten()
                {
                    info.primitives += 1;
                    if let Some(a) = p.get("attributes").and_then(Value::as_object) {
                        attrs.extend(a.keys().cloned());
                    }
                    if !matches!(p.get("mode").and_then(Value::as_u64).unwrap_or(4), 4..=6) {
                        non_triangle += 1;
                    }
                    if p.get("targets").is_some() {
                        morphs += 1;
                    }
                }
            }
            info.primitives -= 1; // the OBJ default
            info.attributes = attrs.into_iter().collect();
            info.extensions_used = strings(json, "extensionsUsed");
            info.extensions_required = strings(json, "extensionsRequired");
            if non_triangle > 0 {
                info.warnings.push(format!(
                    "{non_triangle} point or line primitives are kept but not sculpted"
                ));
            }
            if morphs > 0 {
                info.warnings.push(format!("{morphs} primitives have morph targets: the base shape is sculpted, targets are kept"));
            }
            if json.get("skins").is_some() {
                info.warnings.push(
                    "the file has skins: the bind pose is sculpted, skinning data is kept".into(),
                );
            }
            if info
                .extensions_used
                .iter()
                .any(|e| e == "KHR_mesh_quantization")
            {
                info.warnings
                    .push("quantized attributes are written back as float32".into());
            }
            if g.instances.len() > g.sets.len() {
                info.warnings.push(
                    "some meshes are placed more than once: editing one instance moves the others"
                        .into(),
                );
            }
        }
    }
    info
}

/// Prints the description of `args.file`.
pub fn run(args: &InfoArgs, out: &mut impl Write) -> Result<()> {
    let doc = Document::open(&args.file, &mut |_| {})?;
    let info = describe(&doc);
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&info)?)?;
        return Ok(());
    }
    writeln!(out, "{}: {}", args.file.display(), info.format)?;
    writeln!(
        out,
        "  meshes {}, primitives {}, nodes {}",
        info.meshes, info.primitives, info.nodes
    )?;
    writeln!(
        out,
        "  instances {} over {} vertex sets",
        info.instances, info.vertex_sets
    )?;
    writeln!(
        out,
        "  world vertices {}, triangles {}",
        info.world_vertices, info.world_triangles
    )?;
    let [lo, hi] = info.bounds;
    writeln!(
        out,
        "  bounds [{}, {}, {}] .. [{}, {}, {}]",
        lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
    )?;
    writeln!(out, "  attributes {}", info.attributes.join(", "))?;
    if !info.extensions_used.is_empty() {
        writeln!(out, "  extensions used {}", info.extensions_used.join(", "))?;
    }
    if !info.extensions_required.is_empty() {
        writeln!(
            out,
            "  extensions required {}",
            info.extensions_required.join(", ")
        )?;
    }
    for w in &info.warnings {
        writeln!(out, "  warning: {w}")?;
    }
    Ok(())
}
