//! Export of a subdivided document ([`super::refine`]): its sets are no longer the file's, so
//! every output is written from the new mesh. From a glTF source into glTF/GLB, the subdivided
//! primitives replace the old ones and the rest of the file is kept
//! ([`super::gltf::GltfSource::export`]); OBJ output is a fresh OBJ ([`super::obj_fresh`]);
//! an OBJ source into glTF is a fresh glTF ([`super::gltf::fresh`]).

use super::obj::CornerTexcoords;
use super::refine::{OBJ_VT, Topology};
use super::{Document, ExportOptions, Format, SaveError, Source, gltf, obj_fresh, save};
use std::path::Path;

impl Document {
    /// See the module docs; `options` has passed its refusals already.
    pub(super) fn export_subdivided(
        &self,
        topology: &Topology,
        out: &Path,
        format: Format,
        overwrite: bool,
        options: &ExportOptions,
    ) -> Result<Vec<String>, SaveError> {
        let g = &self.geometry;
        let kind = if format == Format::Glb {
            gltf::OutputKind::Binary
        } else {
            gltf::OutputKind::Text
        };
        match (&self.source, format) {
            (Source::Gltf(src), Format::Gltf | Format::Glb) => {
                src.export(g, out, kind, overwrite, options, Some(topology))
            }
            (_, Format::Obj) => {
                // per set, its texture coordinates in glTF's convention (v down), which the
                // fresh OBJ turns back
                let mut arrays = Vec::new();
                let mut of_set = Vec::with_capacity(g.sets.len());
                for s in 0..g.sets.len() {
                    let uv = match topology.channel(s, "TEXCOORD_0") {
                        Some(c) => Some(c.values.iter().map(|x| [x[0], x[1]]).collect()),
                        None => topology
                            .channel(s, OBJ_VT)
                            .map(|c| c.values.iter().map(|x| [x[0], 1.0 - x[1]]).collect()),
                    };
                    of_set.push(uv.map(|uv: Vec<[f32; 2]>| {
                        arrays.push(uv);
                        arrays.len() - 1
                    }));
                }
                let by_instance: Vec<Option<usize>> =
                    g.instances.iter().map(|i| of_set[i.set]).collect();
                let uvs = obj_fresh::InstanceTexcoords {
                    arrays: &arrays,
                    by_instance: &by_instance,
                };
                let text = obj_fresh::export(g, &uvs);
                save::write_atomic(out, text.as_bytes(), overwrite)?;
                let mut warnings = Vec::new();
                if matches!(self.source, Source::Obj(_)) {
                    warnings.push(format!(
                        "the subdivided mesh was written as a new OBJ: {} keeps its material \
                         names but names no material library",
                        out.display()
                    ));
                }
                Ok(warnings)
            }
            (Source::Obj(_), Format::Gltf | Format::Glb) => {
                let vt = topology.channel(0, OBJ_VT);
                let texcoords: Vec<[f32; 2]> = vt
                    .map(|c| c.values.iter().map(|x| [x[0], x[1]]).collect())
                    .unwrap_or_default();
                let corners: Vec<[Option<u32>; 3]> = g
                    .sets
                    .first()
                    .map(|set| set.triangles.iter().map(|t| t.map(Some)).collect())
                    .unwrap_or_default();
                let uvs = vt.map(|_| CornerTexcoords {
                    texcoords: &texcoords,
                    corners: &corners,
                });
                gltf::fresh::export(g, uvs, None, out, kind, overwrite)?;
                Ok(Vec::new())
            }
        }
    }
}
