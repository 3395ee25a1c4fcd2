//! Wavefront OBJ, read and written back line for line.
//!
//! The brush edits one position per `v` line, so UV seams (`vt` indices) never tear. Export
//! rewrites only the `v` lines of edited vertices and the `vn` lines whose faces moved (and
//! an `mtllib` name whose library had to be renamed in the output folder, see
//! [`ObjSource::export_files`]); every other byte (comments, groups, `usemtl`, `vt`, faces,
//! line endings) is copied. A
//! hand-written parser, not tobj: tobj re-indexes vertices per model and drops unused ones,
//! which makes line-exact write-back impossible. The file is kept and read as bytes
//! ([`super::obj_lines`]), so names and comments in Latin-1 come back unchanged.
//!
//! Faces that name a `vt` or `vn` that does not exist (some exporters write `f 1/1/1` with no
//! `vn` lines) load with a warning: those corners have no texture coordinate, and normals are
//! recomputed anyway. A face that names a missing `v` is refused: there is no position to
//! sculpt.

use super::companions::{Companions, Referrer};
use super::error::SaveError;
use super::error::{LoadError, LoadErrorKind};
use super::geometry::{Geometry, Instance, Surface, VertexSet};
use super::mtl;
use super::obj_lines::{self, fields, joined, number, shown};
use super::save::{Transaction, folder_of};
use super::texture::{Appearance, ImageCache, Sampler, SurfaceTexture, UvTransform, decode_file};
use glam::{Mat4, Vec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// What export needs to rewrite the file.
#[derive(Debug, Clone)]
pub struct ObjSource {
    bytes: Vec<u8>,
    /// Line number (0-based) of each `v`, in order.
    v_lines: Vec<usize>,
    /// Line number of each `vn`, in order.
    vn_lines: Vec<usize>,
    /// The `vn` index of each triangle corner, if the face gave one that exists.
    corner_normals: Vec<[Option<u32>; 3]>,
    /// `mtllib` names, for `info` (decoded for display; see [`Self::material_library_paths`]).
    pub material_libraries: Vec<String>,
    /// `mtllib` names as the file has them.
    library_names: Vec<Vec<u8>>,
    /// Line number of each `mtllib` statement, rewritten when the export goes to another
    /// folder.
    mtllib_lines: Vec<usize>,
    /// `usemtl` names as the file has them, in order of first use: surface i is name i.
    material_names: Vec<Vec<u8>>,
    /// Number of `o`/`g` statements, for `info`.
    pub num_groups: usize,
    /// Number of faces (polygons) before triangulation.
    pub num_faces: usize,
    /// Number of `vt` lines.
    pub num_texcoords: usize,
    /// The `vt` coordinates (u, v), in order.
    texcoords: Vec<[f32; 2]>,
    /// The `vt` index of each triangle corner, if the face gave one that exists.
    corner_texcoords: Vec<[Option<u32>; 3]>,
    /// What was imperfect but readable (with line numbers), for `info` and the window.
    pub warnings: Vec<String>,
}

/// Texture coordinates by triangle corner: what a format with one UV per vertex (glTF) needs
/// to split vertices along UV seams.
#[derive(Debug, Clone, Copy)]
pub struct CornerTexcoords<'a> {
    /// (u, v) with v up, as OBJ has it.
    pub texcoords: &'a [[f32; 2]],
    /// Per triangle of the set, each corner's index into `texcoords`.
    pub corners: &'a [[Option<u32>; 3]],
}

fn parse_floats<'a, const N: usize>(
    fields: &mut impl Iterator<Item = &'a [u8]>,
) -> Result<[f32; N], String> {
    let mut out = [0.0; N];
    for (i, slot) in out.iter_mut().enumerate() {
        let field = fields
            .next()
            .ok_or_else(|| format!("expected {N} numbers, found {i}"))?;
        *slot = number(field)?;
    }
    Ok(out)
}

/// A 1-based (or negative, relative) OBJ index against `count` elements so far: the 0-based
/// index, or `None` where no such element exists.
fn resolve(index: i64, count: usize) -> Option<u32> {
    let resolved = if index > 0 {
        index - 1
    } else {
        count as i64 + index
    };
    (index != 0 && (0..count as i64).contains(&resolved)).then_some(resolved as u32)
}

/// The lines on which a face named a missing `vt` or `vn`, and the first index it named.
#[derive(Default)]
struct Missing {
    lines: Vec<usize>,
    first_index: i64,
}

impl Missing {
    fn note(&mut self, line_no: usize, index: i64) {
        if self.lines.is_empty() {
            self.first_index = index;
        }
        if self.lines.last() != Some(&(line_no + 1)) {
            self.lines.push(line_no + 1);
        }
    }

    /// "line 7" or "lines 7, 8, 12 and 40 more".
    fn where_(&self) -> String {
        const SHOWN: usize = 3;
        let list: Vec<String> = self
            .lines
            .iter()
            .take(SHOWN)
            .map(usize::to_string)
            .collect();
        let more = self.lines.len().saturating_sub(SHOWN);
        match (self.lines.len(), more) {
            (1, _) => format!("line {}", list[0]),
            (_, 0) => format!("lines {}", list.join(", ")),
            _ => format!("lines {} and {more} more", list.join(", ")),
        }
    }
}

/// Parses an OBJ file's bytes into its sculptable geometry and the data export needs.
pub fn parse(path: &Path, bytes: Vec<u8>) -> Result<(Geometry, ObjSource), LoadError> {
    if bytes.starts_with(b"\xff\xfe") || bytes.starts_with(b"\xfe\xff") {
        return Err(LoadError::malformed(
            path,
            "the file is UTF-16 text; OBJ is read as ASCII (or UTF-8): save it as UTF-8",
        ));
    }
    let mut positions = Vec::new();
    let mut normals_loaded = 0usize;
    let mut v_lines = Vec::new();
    let mut vn_lines = Vec::new();
    let mut texcoords: Vec<[f32; 2]> = Vec::new();
    let mut triangles = Vec::new();
    let mut corner_normals = Vec::new();
    let mut corner_texcoords = Vec::new();
    let mut library_names = Vec::new();
    let mut mtllib_lines = Vec::new();
    let (mut num_groups, mut num_faces) = (0, 0);
    let (mut missing_vt, mut missing_vn) = (Missing::default(), Missing::default());
    // `usemtl` names in order of first use, and each triangle's index into them
    let mut material_names: Vec<Vec<u8>> = Vec::new();
    let mut current_material: Option<u32> = None;
    let mut triangle_material: Vec<Option<u32>> = Vec::new();
    for (line_no, line) in obj_lines::lines(&bytes).enumerate() {
        let at = |why: String| LoadError::malformed(path, format!("line {}: {why}", line_no + 1));
        let mut fields = fields(line.body);
        match fields.next() {
            Some(b"v") => {
                let p = parse_floats::<3>(&mut fields).map_err(at)?;
                let p = Vec3::from_array(p);
                if !p.is_finite() {
                    return Err(LoadError::new(
                        path,
                        LoadErrorKind::NonFinitePosition {
                            index: positions.len(),
                        },
                    ));
                }
                positions.push(p);
                v_lines.push(line_no);
            }
            Some(b"vn") => {
                parse_floats::<3>(&mut fields).map_err(at)?;
                normals_loaded += 1;
                vn_lines.push(line_no);
            }
            Some(b"vt") => {
                // u, and v and w where given (w, for 3D textures, is not kept)
                let mut uv = [0.0f32; 2];
                for (k, field) in fields.take(2).enumerate() {
                    uv[k] = number(field).map_err(at)?;
                }
                texcoords.push(uv);
            }
            Some(b"f") => {
                let mut corners = Vec::new();
                for field in fields {
                    let mut parts = field.split(|&b| b == b'/');
                    let index = |part: &[u8], what: &str| {
                        number::<i64>(part)
                            .map_err(|_| at(format!("bad {what} index '{}'", shown(part))))
                    };
                    let vi = index(parts.next().unwrap_or_default(), "vertex")?;
                    let v = resolve(vi, positions.len()).ok_or_else(|| {
                        at(format!(
                            "the face names vertex {vi}, which does not exist (the file has {} \
                             `v` lines before this one)",
                            positions.len()
                        ))
                    })?;
                    let vt = match parts.next().filter(|s| !s.is_empty()) {
                        Some(part) => {
                            let i = index(part, "texture")?;
                            let vt = resolve(i, texcoords.len());
                            if vt.is_none() {
                                missing_vt.note(line_no, i);
                            }
                            vt
                        }
                        None => None,
                    };
                    let vn = match parts.next().filter(|s| !s.is_empty()) {
                        Some(part) => {
                            let i = index(part, "normal")?;
                            let vn = resolve(i, normals_loaded);
                            if vn.is_none() {
                                missing_vn.note(line_no, i);
                            }
                            vn
                        }
                        None => None,
                    };
                    corners.push((v, vt, vn));
                }
                if corners.len() < 3 {
                    return Err(at(format!(
                        "a face needs 3 vertices, this one has {}",
                        corners.len()
                    )));
                }
                num_faces += 1;
                // fan triangulation keeps the face's winding
                for k in 1..corners.len() - 1 {
                    let tri = [corners[0], corners[k], corners[k + 1]];
                    triangles.push(tri.map(|c| c.0));
                    corner_texcoords.push(tri.map(|c| c.1));
                    corner_normals.push(tri.map(|c| c.2));
                    triangle_material.push(current_material);
                }
            }
            Some(b"mtllib") => {
                mtllib_lines.push(line_no);
                library_names.extend(fields.map(<[u8]>::to_vec));
            }
            Some(b"usemtl") => {
                let name = joined(fields);
                let index = match material_names.iter().position(|n| *n == name) {
                    Some(i) => i,
                    None => {
                        material_names.push(name);
                        material_names.len() - 1
                    }
                };
                current_material = Some(index as u32);
            }
            Some(b"o" | b"g") => num_groups += 1,
            _ => {}
        }
    }
    if triangles.is_empty() {
        return Err(LoadError::new(path, LoadErrorKind::NoTriangles));
    }
    let mut warnings = Vec::new();
    if !missing_vt.lines.is_empty() {
        warnings.push(format!(
            "{}: a face names texture coordinate {}, which does not exist ({} `vt` lines); \
             those corners have no texture coordinate, and the faces are written back unchanged",
            missing_vt.where_(),
            missing_vt.first_index,
            texcoords.len()
        ));
    }
    if !missing_vn.lines.is_empty() {
        warnings.push(format!(
            "{}: a face names normal {}, which does not exist ({} `vn` lines); normals are \
             recomputed from the surface, and the faces are written back unchanged",
            missing_vn.where_(),
            missing_vn.first_index,
            normals_loaded
        ));
    }
    let set = VertexSet::new(positions, triangles, None);
    let num_triangles = set.triangles.len();
    let instance = Instance {
        set: 0,
        world_from_local: Mat4::IDENTITY,
        local_from_world: Mat4::IDENTITY,
        triangles: 0..num_triangles,
        world_offset: 0,
        label: path
            .file_stem()
            .map_or_else(String::new, |s| s.to_string_lossy().into_owned()),
    };
    let surfaces = material_names
        .iter()
        .map(|n| Surface::clay(shown(n)))
        .collect();
    let source = ObjSource {
        bytes,
        v_lines,
        vn_lines,
        corner_normals,
        material_libraries: library_names
            .iter()
            .map(|n| shown(n).into_owned())
            .collect(),
        library_names,
        mtllib_lines,
        material_names,
        num_groups,
        num_faces,
        num_texcoords: texcoords.len(),
        texcoords,
        corner_texcoords,
        warnings,
    };
    let mut geometry = Geometry::new(vec![set], vec![instance]);
    geometry.set_surfaces(surfaces, |_, t| triangle_material[t]);
    Ok((geometry, source))
}

/// Colours the surfaces from the `Kd` lines of the file's `mtllib` libraries, read from
/// `folder`. A missing or unreadable library is not an error (the surfaces stay clay): an OBJ
/// is sculptable without its materials. Returns the libraries that could not be read.
pub fn apply_material_libraries(
    geometry: &mut Geometry,
    source: &ObjSource,
    folder: &Path,
) -> Vec<String> {
    let mut missing = Vec::new();
    for (lib, shown_name) in source
        .material_library_paths()
        .zip(&source.material_libraries)
    {
        let Ok(bytes) = super::read::read_file(&folder.join(lib)) else {
            missing.push(shown_name.clone());
            continue;
        };
        let mut current: Option<usize> = None;
        for line in obj_lines::lines(&bytes) {
            let mut fields = fields(line.body);
            match fields.next() {
                Some(b"newmtl") => {
                    let name = joined(fields);
                    // surface i is the i-th `usemtl` name, compared as bytes
                    current = source.material_names.iter().position(|n| *n == name);
                }
                Some(b"Kd") => {
                    if let (Some(i), Ok(kd)) = (current, parse_floats::<3>(&mut fields))
                        && kd.iter().all(|c| c.is_finite())
                    {
                        let [r, g, b] = kd.map(|c| c.clamp(0.0, 1.0));
                        geometry.surfaces[i].base_color = [r, g, b, 1.0];
                    }
                }
                _ => {}
            }
        }
    }
    missing
}

/// Per surface, the file its material's `map_Kd` names (resolved against its library's
/// folder, itself relative to `folder`), from the file's `mtllib` libraries; the last
/// `map_Kd` of a material wins. Libraries that cannot be read name none.
fn diffuse_maps(source: &ObjSource, folder: &Path, num_surfaces: usize) -> Vec<Option<PathBuf>> {
    let mut maps = vec![None; num_surfaces];
    for lib in source.material_library_paths() {
        let lib = folder.join(lib);
        let Ok(bytes) = super::read::read_file(&lib) else {
            continue;
        };
        let lib_dir = folder_of(&lib).to_path_buf();
        let mut current: Option<usize> = None;
        for line in obj_lines::lines(&bytes) {
            let mut fields = fields(line.body);
            match fields.next() {
                Some(b"newmtl") => {
                    let name = joined(fields);
                    current = source.material_names.iter().position(|n| *n == name);
                }
                Some(k) if k.eq_ignore_ascii_case(b"map_Kd") => {
                    let text = String::from_utf8_lossy(line.body);
                    let args = text.trim_start();
                    let args = &args[args.len().min(6)..];
                    if let (Some(i), Some(name)) = (current, mtl::file_name(args))
                        && let Some(slot) = maps.get_mut(i)
                    {
                        *slot = Some(lib_dir.join(name));
                    }
                }
                _ => {}
            }
        }
    }
    maps
}

impl ObjSource {
    /// The surfaces' `map_Kd` textures (read from `folder`'s libraries; `file` names the OBJ
    /// in warnings) and each triangle's `vt` corners, v flipped to glTF's orientation. A
    /// triangle with a corner without `vt` is drawn in its colour.
    pub fn appearance(&self, geometry: &Geometry, folder: &Path, file: &str) -> Appearance {
        let maps = diffuse_maps(self, folder, geometry.surfaces.len());
        let mut out = Appearance::default();
        let mut cache: ImageCache<PathBuf> = ImageCache::default();
        out.surfaces = maps
            .iter()
            .map(|map| {
                let path = map.as_ref()?;
                let name = format!("{} (map_Kd of {file})", path.display());
                let image = cache.get(&mut out, path.clone(), || decode_file(&name, path))?;
                Some(SurfaceTexture {
                    image,
                    texcoord: 0,
                    transform: UvTransform::default(),
                    sampler: Sampler::default(),
                })
            })
            .collect();
        self.fill_corners(geometry, &mut out);
        out
    }

    /// [`Appearance::corners`] of the triangles whose surface has a texture in `out`.
    pub fn fill_corners(&self, geometry: &Geometry, out: &mut Appearance) {
        let textured = |t: usize| {
            geometry
                .triangle_surface
                .get(t)
                .is_some_and(|s| out.texture_of(s as usize).is_some())
        };
        if out.surfaces.iter().all(Option::is_none) {
            out.corners = Vec::new();
            return;
        }
        out.corners = (0..geometry.world_triangles.len())
            .map(|t| {
                if !textured(t) {
                    return None;
                }
                let c = self.corner_texcoords.get(t)?;
                let mut uv = [[0.0; 2]; 3];
                for (slot, vt) in uv.iter_mut().zip(c) {
                    let [u, v] = *self.texcoords.get((*vt)? as usize)?;
                    *slot = [u, 1.0 - v];
                }
                Some(uv)
            })
            .collect();
    }
}

/// An `mtllib` line with the library names in `renamed` replaced, the rest of the line
/// (spacing included) as it was; `None` when it names none of them. Names are compared as
/// the file's own bytes, whatever their encoding.
fn renamed_mtllib(line: &[u8], renamed: &HashMap<Vec<u8>, Vec<u8>>) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(line.len());
    let mut rest = line;
    let mut changed = false;
    let mut first = true;
    while let Some(start) = rest.iter().position(|c| !c.is_ascii_whitespace()) {
        let end = rest[start..]
            .iter()
            .position(u8::is_ascii_whitespace)
            .map_or(rest.len(), |e| start + e);
        let word = &rest[start..end];
        out.extend_from_slice(&rest[..start]);
        match renamed.get(word).filter(|_| !first) {
            Some(new) => {
                out.extend_from_slice(new);
                changed = true;
            }
            None => out.extend_from_slice(word),
        }
        first = false;
        rest = &rest[end..];
    }
    out.extend_from_slice(rest);
    changed.then_some(out)
}

impl ObjSource {
    /// The file's texture coordinates by corner, when it has any `vt`.
    pub fn corner_texcoords(&self) -> Option<CornerTexcoords<'_>> {
        (!self.texcoords.is_empty()).then_some(CornerTexcoords {
            texcoords: &self.texcoords,
            corners: &self.corner_texcoords,
        })
    }

    /// Number of `vn` lines.
    pub fn num_normals(&self) -> usize {
        self.vn_lines.len()
    }

    /// Number of distinct `usemtl` names: surfaces `0..n` are theirs, in order of first use;
    /// a surface after them is the fallback of faces that have none.
    pub fn num_materials(&self) -> usize {
        self.material_names.len()
    }

    /// The `mtllib` names as paths relative to the file's folder (byte for byte on Unix,
    /// whatever their encoding).
    pub fn material_library_paths(&self) -> impl Iterator<Item = PathBuf> + '_ {
        self.library_names.iter().map(|n| obj_lines::path_of(n))
    }

    /// Writes the OBJ to `out` with its material libraries and their textures, so that the
    /// output folder holds everything it names (see [`super::companions`]), all files or
    /// none; `source` is the file it was read from. Returns the warnings (absolute or missing
    /// references, kept as they are).
    pub fn export_files(
        &self,
        set: &VertexSet,
        source: &Path,
        out: &Path,
        overwrite: bool,
    ) -> Result<Vec<String>, SaveError> {
        let source_dir = folder_of(source);
        let obj = source.display().to_string();
        let mut plan = Companions::new(out);
        let mut tx = Transaction::new(plan.out_dir(), overwrite);
        let here = Referrer {
            source_dir,
            target_dir: Path::new(""),
        };
        let mut renamed = HashMap::new();
        // (a library name that is not UTF-8 is looked for by its lossy spelling: not found,
        // it is kept as it is, with a warning)
        for (lib, raw) in self.material_libraries.iter().zip(&self.library_names) {
            if let Some(new) = mtl::place_library(&mut plan, &mut tx, here, lib, &obj) {
                renamed.insert(raw.clone(), new.into_bytes());
            }
        }
        let bytes = self.export(set, &renamed);
        tx.write(out.to_path_buf(), bytes);
        tx.commit()?;
        Ok(plan.into_warnings())
    }

    /// The file with edited `v` lines and the `vn` lines of moved faces rewritten, and the
    /// `mtllib` names in `renamed` replaced by their new names.
    pub fn export(&self, set: &VertexSet, renamed: &HashMap<Vec<u8>, Vec<u8>>) -> Vec<u8> {
        let edited: Vec<bool> = (0..set.positions.len()).map(|v| set.is_edited(v)).collect();
        // vn indices used by a triangle with an edited vertex are recomputed from every
        // triangle that uses them.
        let mut redo = vec![false; self.vn_lines.len()];
        for (tri, corners) in set.triangles.iter().zip(&self.corner_normals) {
            if tri.iter().any(|&v| edited[v as usize]) {
                for vn in corners.iter().flatten() {
                    redo[*vn as usize] = true;
                }
            }
        }
        let mut sums = vec![Vec3::ZERO; self.vn_lines.len()];
        for (tri, corners) in set.triangles.iter().zip(&self.corner_normals) {
            if corners.iter().flatten().any(|&vn| redo[vn as usize]) {
                let [a, b, c] = tri.map(|v| set.positions[v as usize]);
                let n = (b - a).cross(c - a);
                for vn in corners.iter().flatten() {
                    sums[*vn as usize] += n;
                }
            }
        }
        let lines: Vec<obj_lines::Line<'_>> = obj_lines::lines(&self.bytes).collect();
        let mut new_lines: Vec<Option<Vec<u8>>> = vec![None; lines.len()];
        for (v, &line) in self.v_lines.iter().enumerate() {
            if edited[v] {
                let p = set.positions[v];
                // keep anything after x y z (w, or vertex colours)
                let mut s = format!("v {} {} {}", p.x, p.y, p.z).into_bytes();
                for r in fields(lines[line].body).skip(4) {
                    s.push(b' ');
                    s.extend_from_slice(r);
                }
                new_lines[line] = Some(s);
            }
        }
        for &line in &self.mtllib_lines {
            if let Some(l) = renamed_mtllib(lines[line].body, renamed) {
                new_lines[line] = Some(l);
            }
        }
        for (vn, &line) in self.vn_lines.iter().enumerate() {
            if redo[vn]
                && let Some(n) = sums[vn].try_normalize()
            {
                new_lines[line] = Some(format!("vn {} {} {}", n.x, n.y, n.z).into_bytes());
            }
        }
        let mut out = Vec::with_capacity(self.bytes.len() + 64);
        for (line, new) in lines.iter().zip(&new_lines) {
            out.extend_from_slice(new.as_deref().unwrap_or(line.body));
            out.extend_from_slice(line.ending);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CUBE_FACE: &str = "# a quad and a triangle\nmtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0 1.0\nv 0 1 0\nv 9 9 9\nvt 0 0\nvn 0 0 1\ng quad\nusemtl red\nf 1/1/1 2/1/1 3/1/1 4/1/1\r\nf -5 -4 -2\n";

    /// A file as an old exporter writes it: Latin-1 (é = 0xE9, ü = 0xFC, ° = 0xB0) in a
    /// comment, an object, a group, a material and a library name; CRLF and lone-CR breaks;
    /// no line break at the end.
    const LATIN1: &[u8] = b"# Mod\xe8le export\xe9 \xb0\r\nmtllib mat\xe9riaux.mtl\r\no Stra\xdfe\r\nv 0 0 0\r\nv 1 0 0\r\nv 0 1 0\rv 1 1 0\ng gr\xfcn\nusemtl caf\xe9 cr\xe8me\nf 1 2 3\nusemtl m\xfcll\nf 2 4 3\nusemtl caf\xe9 cr\xe8me\nf 1 3 4";

    fn parse_ok(bytes: &[u8]) -> (Geometry, ObjSource) {
        parse(Path::new("t.obj"), bytes.to_vec()).unwrap()
    }

    #[test]
    fn parses_ngons_negative_indices_and_unused_vertices() {
        let (g, src) = parse_ok(CUBE_FACE.as_bytes());
        let set = &g.sets[0];
        assert_eq!(set.positions.len(), 5, "the unused v line is kept");
        assert_eq!(set.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 3]]);
        assert_eq!(src.material_libraries, ["m.mtl"]);
        assert_eq!(
            (src.num_faces, src.num_groups, src.num_texcoords),
            (2, 1, 1)
        );
        assert!(src.warnings.is_empty(), "{:?}", src.warnings);
    }

    #[test]
    fn latin1_names_and_comments_load_and_keep_their_bytes() {
        let (g, src) = parse_ok(LATIN1);
        let set = &g.sets[0];
        assert_eq!(set.positions.len(), 4, "the lone CR ends the third v line");
        assert_eq!(set.triangles, vec![[0, 1, 2], [1, 3, 2], [0, 2, 3]]);
        assert_eq!(src.num_groups, 2);
        assert_eq!(
            src.material_names,
            [b"caf\xe9 cr\xe8me".to_vec(), b"m\xfcll".to_vec()]
        );
        let names: Vec<&str> = g.surfaces.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["caf\u{fffd} cr\u{fffd}me", "m\u{fffd}ll"]);
        assert_eq!(g.triangle_surface, [0, 1, 0]);
        assert_eq!(src.material_libraries, ["mat\u{fffd}riaux.mtl"]);
        #[cfg(unix)]
        {
            let lib: Vec<PathBuf> = src.material_library_paths().collect();
            assert_eq!(
                obj_lines::bytes_of(&lib[0]),
                b"mat\xe9riaux.mtl",
                "the library is looked up by its own bytes"
            );
        }
    }

    #[test]
    fn latin1_file_round_trips_byte_for_byte() {
        let (g, src) = parse_ok(LATIN1);
        assert_eq!(src.export(&g.sets[0], &HashMap::new()), LATIN1);
    }

    #[test]
    fn latin1_file_with_an_edit_changes_only_the_v_line() {
        let (mut g, src) = parse_ok(LATIN1);
        g.sets[0].positions[3] = Vec3::new(1.0, 1.0, 0.5);
        let out = src.export(&g.sets[0], &HashMap::new());
        let old = b"\rv 1 1 0\n";
        let at = LATIN1.windows(old.len()).position(|w| w == old).unwrap() + 1;
        let expected = [&LATIN1[..at], b"v 1 1 0.5", &LATIN1[at + old.len() - 2..]].concat();
        assert_eq!(out, expected);
    }

    #[test]
    fn a_bom_does_not_hide_the_first_line() {
        let mut bytes = b"\xef\xbb\xbfv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec();
        let (g, src) = parse_ok(&bytes);
        assert_eq!(g.sets[0].positions.len(), 3);
        assert_eq!(src.export(&g.sets[0], &HashMap::new()), bytes);
        bytes.truncate(3);
        bytes.extend_from_slice(b"f 1 2 3\n");
        let err = parse(Path::new("t.obj"), bytes).unwrap_err().to_string();
        assert!(err.contains("line 1: the face names vertex 1"), "{err}");
    }

    #[test]
    fn a_missing_normal_or_texture_index_loads_with_a_warning() {
        let text = "# exporter wrote vt/vn indices but no vt or vn lines\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1/1/1 2/2/2 3/3/3\nf 2/1/1 4/2/2 3/3/3\n";
        let (g, src) = parse_ok(text.as_bytes());
        assert_eq!(g.sets[0].triangles, vec![[0, 1, 2], [1, 3, 2]]);
        assert!(src.corner_texcoords().is_none());
        assert!(src.corner_normals.iter().flatten().all(Option::is_none));
        assert_eq!(src.warnings.len(), 2, "{:?}", src.warnings);
        let [vt, vn] = [&src.warnings[0], &src.warnings[1]];
        assert!(
            vt.starts_with("lines 6, 7: a face names texture coordinate 1, which does not exist"),
            "{vt}"
        );
        assert!(
            vn.starts_with("lines 6, 7: a face names normal 1, which does not exist"),
            "{vn}"
        );
        assert!(vn.contains("recomputed"), "{vn}");
        let n = g.sets[0].normals[0];
        assert!((n - Vec3::Z).length() < 1e-6, "recomputed normal {n}");
        assert_eq!(src.export(&g.sets[0], &HashMap::new()), text.as_bytes());
    }

    #[test]
    fn only_the_missing_corner_loses_its_texture_coordinate() {
        let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.5 0.25\nf 1/1 2/1 3/7\n";
        let (g, src) = parse_ok(text.as_bytes());
        let uv = src.corner_texcoords().unwrap();
        assert_eq!(uv.corners, [[Some(0), Some(0), None]]);
        assert_eq!(src.warnings.len(), 1);
        assert!(
            src.warnings[0].starts_with("line 5: a face names texture coordinate 7"),
            "{:?}",
            src.warnings
        );
        assert_eq!(src.export(&g.sets[0], &HashMap::new()), text.as_bytes());
    }

    #[test]
    fn many_warned_lines_are_counted_not_listed() {
        let mut text = String::from("v 0 0 0\nv 1 0 0\nv 0 1 0\n");
        for _ in 0..10 {
            text.push_str("f 1//1 2//1 3//1\n");
        }
        let (_, src) = parse_ok(text.as_bytes());
        assert!(
            src.warnings[0].starts_with("lines 4, 5, 6 and 7 more: a face names normal 1"),
            "{:?}",
            src.warnings
        );
    }

    #[test]
    fn mtllib_lines_change_only_the_renamed_names() {
        let b = |x: &str| x.as_bytes().to_vec();
        let renamed: HashMap<Vec<u8>, Vec<u8>> = [(b("../lib/b.mtl"), b("b.mtl"))].into();
        assert_eq!(
            renamed_mtllib(b"mtllib  a.mtl\t../lib/b.mtl ", &renamed).as_deref(),
            Some(&b"mtllib  a.mtl\tb.mtl "[..])
        );
        assert_eq!(renamed_mtllib(b"mtllib a.mtl", &renamed), None);
        let odd: HashMap<Vec<u8>, Vec<u8>> = [(b("mtllib"), b("x"))].into();
        assert_eq!(
            renamed_mtllib(b"mtllib mtllib", &odd).as_deref(),
            Some(&b"mtllib x"[..])
        );
        // a Latin-1 name is matched and kept byte for byte around the rename
        let latin: HashMap<Vec<u8>, Vec<u8>> = [(b"mat\xe9.mtl".to_vec(), b("m_1.mtl"))].into();
        assert_eq!(
            renamed_mtllib(b"mtllib a\xe9.mtl mat\xe9.mtl", &latin).as_deref(),
            Some(&b"mtllib a\xe9.mtl m_1.mtl"[..])
        );
    }

    #[test]
    fn export_without_edits_is_byte_identical() {
        let (g, src) = parse_ok(CUBE_FACE.as_bytes());
        assert_eq!(
            src.export(&g.sets[0], &HashMap::new()),
            CUBE_FACE.as_bytes()
        );
    }

    #[test]
    fn export_rewrites_only_edited_v_and_their_vn_lines() {
        let (mut g, src) = parse_ok(CUBE_FACE.as_bytes());
        g.sets[0].positions[2] = Vec3::new(1.0, 1.0, 0.25);
        let out = String::from_utf8(src.export(&g.sets[0], &HashMap::new())).unwrap();
        let (a, b): (Vec<_>, Vec<_>) = (CUBE_FACE.lines().collect(), out.lines().collect());
        assert_eq!(a.len(), b.len());
        let changed: Vec<usize> = (0..a.len()).filter(|&i| a[i] != b[i]).collect();
        assert_eq!(changed, vec![4, 8], "{out}");
        assert_eq!(b[4], "v 1 1 0.25 1.0");
        assert!(out.contains("\r\n"), "line endings are kept");
        let (g2, _) = parse_ok(out.as_bytes());
        assert_eq!(g2.sets[0].positions, g.sets[0].positions);
    }

    #[test]
    fn refuses_bad_files_with_the_line_number() {
        let cases: &[(&[u8], &str)] = &[
            (
                b"v 0 0 0\nf 1 2 3\n",
                "line 2: the face names vertex 2, which does not exist (the file has 1 `v` lines",
            ),
            (b"v 0 0\n", "line 1: expected 3 numbers"),
            (b"v 0 0 x\n", "'x' is not a number"),
            (b"v 0 0 0\nv 1 0 0\nf 1 2\n", "needs 3 vertices"),
            (b"v 0 0 0\nf 0 1 1\n", "line 2: the face names vertex 0"),
            (b"v 0 0 0\nf 1 x 1\n", "line 2: bad vertex index 'x'"),
            (b"v 0 0 0\nf 1/\xe9 1 1\n", "bad texture index '\u{fffd}'"),
            (b"v 1 2 3\n", "no triangles"),
            (b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite"),
            (b"\xff\xfev\x000\x00", "UTF-16"),
            // classic Mac OS line breaks: every face line is read, so the missing vertex is
            // found (read as one line, this file had "no triangles to sculpt")
            (
                b"v 0 0 0\rv 1 0 0\rv 0 1 0\rf 1 2 3\rf 1 2 9\r",
                "line 5: the face names vertex 9, which does not exist (the file has 3",
            ),
            (
                b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf -4 1 2\n",
                "line 5: the face names vertex -4",
            ),
        ];
        for &(text, needle) in cases {
            let err = parse(Path::new("bad.obj"), text.to_vec())
                .unwrap_err()
                .to_string();
            assert!(
                err.contains(needle) && err.contains("bad.obj"),
                "{}: {err}",
                shown(text)
            );
        }
    }

    /// `map_Kd` with options, resolved against its library's folder; `vt` v flipped; a
    /// material whose texture is missing keeps its `Kd` and the warning names the file.
    #[test]
    fn map_kd_textures_load_beside_their_library_and_a_missing_one_warns() {
        let dir = std::env::temp_dir().join(format!("ks-obj-map-kd-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("lib/tex")).unwrap();
        let png = super::super::texture::tests::png(1, 1, &[10, 20, 30, 255]);
        std::fs::write(dir.join("lib/tex/wood.png"), png).unwrap();
        std::fs::write(
            dir.join("lib/m.mtl"),
            "newmtl wood\nKd 1 1 1\nmap_Kd -s 1 1 1 tex/wood.png\n\
             newmtl gone\nKd 0.5 0 0\nmap_Kd tex/gone.png\n",
        )
        .unwrap();
        let obj = "mtllib lib/m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n\
                   vt 0 0\nvt 1 0\nvt 0 1\nvt 1 0.25\n\
                   usemtl wood\nf 1/1 2/2 3/3\nusemtl gone\nf 2/2 4/4 3/3\n";
        std::fs::write(dir.join("two.obj"), obj).unwrap();
        let doc = super::super::Document::open(&dir.join("two.obj"), &mut |_| {}).unwrap();
        let a = &doc.appearance;
        assert_eq!(a.images.len(), 1);
        assert_eq!(a.images[0].rgba, [10, 20, 30, 255]);
        assert!(a.surfaces[0].is_some());
        assert_eq!(a.surfaces[1], None);
        assert_eq!(a.corners[0], Some([[0.0, 1.0], [1.0, 1.0], [0.0, 0.0]]));
        assert_eq!(a.corners[1], None, "its surface has no texture");
        assert_eq!(a.warnings.len(), 1, "{:?}", a.warnings);
        let w = &a.warnings[0];
        assert!(
            w.contains("gone.png (map_Kd of two.obj): cannot read"),
            "{w}"
        );
        assert_eq!(doc.geometry.surfaces[1].base_color, [0.5, 0.0, 0.0, 1.0]);
        // with neither texture readable, no triangle has corners to hold
        std::fs::remove_file(dir.join("lib/tex/wood.png")).unwrap();
        let doc = super::super::Document::open(&dir.join("two.obj"), &mut |_| {}).unwrap();
        assert_eq!(doc.appearance.surfaces, [None, None]);
        assert!(doc.appearance.corners.is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
