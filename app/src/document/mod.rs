//! The mesh document: a file's sculptable geometry plus everything needed to write it back.
//!
//! No GUI here. [`Document::open`] reads OBJ, glTF or GLB; [`Document::save`] writes any of
//! them (glTF/GLB losslessly from a glTF source; OBJ line for line from an OBJ source; the
//! other way round, new files: [`gltf::fresh`], [`obj_fresh`]).

pub mod around;
pub mod autosave;
mod bits;
pub mod builtin;
pub mod bvh;
pub mod companions;
pub mod error;
pub mod field;
pub mod geometry;
pub mod gltf;
pub mod history;
pub(crate) mod job;
pub mod mask;
pub mod morton;
pub mod mtl;
pub mod obj;
#[cfg(test)]
mod obj_differential;
pub mod obj_fresh;
pub mod obj_lines;
pub(crate) mod owed_normals;
pub mod paths;
pub mod per_triangle;
pub mod read;
pub mod recovery;
pub mod refine;
mod refine_export;
pub mod refine_local;
pub mod save;
pub mod scratch;
pub mod session;
pub mod shared;
pub mod stroke;
pub mod subdivide;
pub mod symmetry;
pub mod texture;

pub use error::{LoadError, LoadErrorKind, SaveError, SaveErrorKind};
pub use geometry::{Geometry, Instance, Surface, VertexSet};

use std::path::{Path, PathBuf};

/// File formats by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Wavefront `.obj`.
    Obj,
    /// `.gltf` (JSON).
    Gltf,
    /// `.glb` (binary glTF).
    Glb,
}

impl Format {
    /// The format an extension names (case-insensitive).
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "obj" => Some(Format::Obj),
            "gltf" => Some(Format::Gltf),
            "glb" => Some(Format::Glb),
            _ => None,
        }
    }

    /// Display name.
    pub fn name(self) -> &'static str {
        match self {
            Format::Obj => "OBJ",
            Format::Gltf => "glTF",
            Format::Glb => "GLB",
        }
    }
}

/// How to write a document, beyond the file name.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ExportOptions {
    /// Write the edits as a morph target (blend shape) of this name, leaving the base mesh as
    /// loaded, instead of baking them in (glTF and GLB output only: OBJ has no morph targets).
    pub morph_target: Option<String>,
}

impl ExportOptions {
    /// Why these options cannot write `format`, if they cannot.
    pub fn refusal(&self, format: Format) -> Option<String> {
        let name = self.morph_target.as_deref()?;
        if name.trim().is_empty() {
            return Some("the morph target needs a name".into());
        }
        (format == Format::Obj).then(|| {
            "OBJ has no morph targets: export as .glb or .gltf to keep the sculpt as a \
             morph target, or export without that option to bake it into the mesh"
                .into()
        })
    }

    /// Why these options cannot write a document whose mesh was subdivided, if they cannot:
    /// a morph target must have the base mesh's vertex count, and the base is gone.
    pub fn refusal_after_subdividing(&self, subdivided: bool) -> Option<String> {
        (subdivided && self.morph_target.is_some()).then(|| {
            "the mesh was subdivided, so the sculpt can no longer be a morph target of the \
             file's mesh (a target needs the same vertices): export without the morph-target \
             option to write the subdivided mesh, or undo the subdivision first"
                .into()
        })
    }
}

/// What the file was, for writing it back.
#[derive(Debug, Clone)]
pub enum Source {
    /// An OBJ's text and line map.
    Obj(Box<obj::ObjSource>),
    /// A glTF's JSON and buffers.
    Gltf(Box<gltf::GltfSource>),
}

/// An open mesh file.
#[derive(Debug, Clone)]
pub struct Document {
    /// Where it was read from.
    pub path: PathBuf,
    /// Its format (by content for glTF: a `.gltf` holding GLB bytes reads as GLB).
    pub format: Format,
    /// The sculptable geometry.
    pub geometry: Geometry,
    /// The file's own data.
    pub source: Source,
    /// What it was read from, to recognise it again (a crash recovery file applies only to
    /// the same bytes it was sculpted from).
    pub origin: Origin,
    /// The base-colour textures the viewport draws, and what could not be loaded of them.
    pub appearance: std::sync::Arc<texture::Appearance>,
    /// Set once the mesh was subdivided ([`refine`]): its topology is no longer the file's,
    /// so export writes the new mesh and a recovery file cannot describe it as edits.
    pub topology: Option<std::sync::Arc<refine::Topology>>,
}

/// Where a document's bytes came from and a digest of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Origin {
    /// The built-in Spot (generated, no file), rather than the file at the document's path.
    pub builtin: bool,
    /// The bytes the document was parsed from.
    pub digest: recovery::Digest,
}

impl Document {
    /// The mask a per-vertex attribute `name` holds, one value in [0, 1] per vertex of each
    /// set (0 where a set lacks it): see [`gltf::GltfSource::vertex_attribute`]. OBJ files have
    /// no named vertex attributes.
    pub fn mask_from_attribute(&self, name: &str) -> Result<Vec<Vec<f32>>, String> {
        let Source::Gltf(source) = &self.source else {
            return Err(format!(
                "{}: an OBJ file has no named vertex attributes to read a mask from",
                self.path.display()
            ));
        };
        let found = source
            .vertex_attribute(&self.geometry, name)
            .map_err(|e| format!("{}: {e}", self.path.display()))?;
        if found.iter().all(Option::is_none) {
            return Err(format!(
                "{}: no primitive has a vertex attribute named {name}",
                self.path.display()
            ));
        }
        Ok(found
            .into_iter()
            .zip(&self.geometry.sets)
            .map(|(values, set)| {
                values.map_or_else(
                    || vec![0.0; set.positions.len()],
                    |v| {
                        v.into_iter()
                            .map(|x| {
                                if x.is_finite() {
                                    x.clamp(0.0, 1.0)
                                } else {
                                    0.0
                                }
                            })
                            .collect()
                    },
                )
            })
            .collect())
    }

    /// Reads `path`; `progress` receives fractions in [0, 1] as loading proceeds.
    pub fn open(path: &Path, progress: &mut dyn FnMut(f32)) -> Result<Document, LoadError> {
        let io_error = |source| {
            LoadError::new(
                path,
                LoadErrorKind::Io {
                    what: "the file".into(),
                    source,
                },
            )
        };
        if path.exists() {
            // a folder (or a pipe) is one whatever its name: say so, not "unknown file type"
            read::check_plain_file(path).map_err(io_error)?;
        }
        let ext = path
            .extension()
            .map_or_else(String::new, |e| e.to_string_lossy().into_owned());
        let format = Format::from_path(path)
            .ok_or_else(|| LoadError::new(path, LoadErrorKind::UnknownFormat(ext)))?;
        let bytes = read::read_file(path).map_err(io_error)?;
        progress(0.05);
        let mut doc = Self::from_bytes(path, format, bytes, progress)?;
        if let Source::Obj(src) = &doc.source {
            let folder = path.parent().unwrap_or(Path::new("."));
            obj::apply_material_libraries(&mut doc.geometry, src, folder);
            let appearance = src.appearance(&doc.geometry, folder, &doc.file_name());
            doc.appearance = std::sync::Arc::new(appearance);
        }
        crate::memory::release_free_pages();
        Ok(doc)
    }

    /// Parses file contents as if read from `path`.
    pub fn from_bytes(
        path: &Path,
        format: Format,
        bytes: Vec<u8>,
        progress: &mut dyn FnMut(f32),
    ) -> Result<Document, LoadError> {
        // hashed before the parsers take the bytes (a few ms per 10 MB)
        let bytes_digest = recovery::Digest::of(&bytes);
        let (geometry, source, format) = match format {
            Format::Obj => {
                let (g, s) = obj::parse(path, bytes)?;
                (g, Source::Obj(Box::new(s)), Format::Obj)
            }
            Format::Gltf | Format::Glb => {
                let (g, s) = gltf::load(path, bytes, progress)?;
                let format = if s.was_binary {
                    Format::Glb
                } else {
                    Format::Gltf
                };
                (g, Source::Gltf(Box::new(s)), format)
            }
        };
        let file = Self::name_of(path);
        let appearance = match &source {
            Source::Gltf(src) => src.appearance(&geometry, &file),
            // an OBJ's libraries are files beside it: read in `open`
            Source::Obj(_) => texture::Appearance::default(),
        };
        progress(1.0);
        Ok(Document {
            origin: Origin {
                builtin: false,
                digest: bytes_digest,
            },
            path: path.to_path_buf(),
            format,
            geometry,
            source,
            appearance: std::sync::Arc::new(appearance),
            topology: None,
        })
    }

    fn name_of(path: &Path) -> String {
        path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    }

    /// The file's name (without its folder), for messages.
    pub fn file_name(&self) -> String {
        Self::name_of(&self.path)
    }

    /// Writes the document to `out` in the format its extension names, with copies of the
    /// files it names (buffers, images, material libraries, textures) in `out`'s folder, all
    /// or none; refuses to replace any existing file unless `overwrite`. Returns the warnings
    /// (references left as they are: absolute, or to missing files).
    pub fn save(&self, out: &Path, overwrite: bool) -> Result<Vec<String>, SaveError> {
        self.export(out, overwrite, &ExportOptions::default())
    }

    /// [`Self::save`] with `options` (such as the sculpt as a morph target).
    pub fn export(
        &self,
        out: &Path,
        overwrite: bool,
        options: &ExportOptions,
    ) -> Result<Vec<String>, SaveError> {
        let ext = out
            .extension()
            .map_or_else(String::new, |e| e.to_string_lossy().into_owned());
        let format = Format::from_path(out)
            .ok_or_else(|| SaveError::new(out, SaveErrorKind::UnknownFormat(ext)))?;
        if let Some(why) = options.refusal(format) {
            return Err(SaveError::new(out, SaveErrorKind::Unsupported(why)));
        }
        if let Some(why) = options.refusal_after_subdividing(self.topology.is_some()) {
            return Err(SaveError::new(out, SaveErrorKind::Unsupported(why)));
        }
        let morph_target = options.morph_target.as_deref();
        if let Some(topology) = &self.topology {
            return self.export_subdivided(topology, out, format, overwrite, options);
        }
        match (&self.source, format) {
            (Source::Obj(src), Format::Obj) => {
                src.export_files(&self.geometry.sets[0], &self.path, out, overwrite)
            }
            (Source::Gltf(src), Format::Gltf | Format::Glb) => {
                let kind = if format == Format::Glb {
                    gltf::OutputKind::Binary
                } else {
                    gltf::OutputKind::Text
                };
                src.export(&self.geometry, out, kind, overwrite, options, None)
            }
            (Source::Gltf(src), Format::Obj) => {
                let (arrays, by_instance) = src.instance_texcoords(&self.geometry);
                let uvs = obj_fresh::InstanceTexcoords {
                    arrays: &arrays,
                    by_instance: &by_instance,
                };
                let text = obj_fresh::export(&self.geometry, &uvs);
                save::write_atomic(out, text.as_bytes(), overwrite)?;
                Ok(Vec::new())
            }
            (Source::Obj(src), Format::Gltf | Format::Glb) => {
                let kind = if format == Format::Glb {
                    gltf::OutputKind::Binary
                } else {
                    gltf::OutputKind::Text
                };
                let uvs = src.corner_texcoords();
                gltf::fresh::export(&self.geometry, uvs, morph_target, out, kind, overwrite)?;
                Ok(Vec::new())
            }
        }
    }
}
