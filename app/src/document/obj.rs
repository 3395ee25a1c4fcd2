//! Wavefront OBJ, read and written back line for line.
//!
//! The brush edits one position per `v` line, so UV seams (`vt` indices) never tear. Export
//! rewrites only the `v` lines of edited vertices and the `vn` lines whose faces moved (and
//! an `mtllib` name whose library had to be renamed in the output folder, see
//! [`ObjSource::export_files`]); every other byte (comments, groups, `usemtl`, `vt`, faces,
//! line endings) is copied. A
//! hand-written parser, not tobj: tobj re-indexes vertices per model and drops unused ones,
//! which makes line-exact write-back impossible.

use super::companions::{Companions, Referrer};
use super::error::SaveError;
use super::error::{LoadError, LoadErrorKind};
use super::geometry::{Geometry, Instance, Surface, VertexSet};
use super::mtl;
use super::save::{Transaction, folder_of};
use glam::{Mat4, Vec3};
use std::collections::HashMap;
use std::path::Path;

/// What export needs to rewrite the file.
#[derive(Debug, Clone)]
pub struct ObjSource {
    text: String,
    /// Line number (0-based) of each `v`, in order.
    v_lines: Vec<usize>,
    /// Line number of each `vn`, in order.
    vn_lines: Vec<usize>,
    /// The `vn` index of each triangle corner, if the face gave one.
    corner_normals: Vec<[Option<u32>; 3]>,
    /// `mtllib` names, for `info`.
    pub material_libraries: Vec<String>,
    /// Line number of each `mtllib` statement, rewritten when the export goes to another
    /// folder.
    mtllib_lines: Vec<usize>,
    /// Number of `o`/`g` statements, for `info`.
    pub num_groups: usize,
    /// Number of faces (polygons) before triangulation.
    pub num_faces: usize,
    /// Number of `vt` lines.
    pub num_texcoords: usize,
    /// The `vt` coordinates (u, v), in order.
    texcoords: Vec<[f32; 2]>,
    /// The `vt` index of each triangle corner, if the face gave one.
    corner_texcoords: Vec<[Option<u32>; 3]>,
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

fn parse_floats<const N: usize>(
    fields: &mut std::str::SplitWhitespace<'_>,
) -> Result<[f32; N], String> {
    let mut out = [0.0; N];
    for (i, slot) in out.iter_mut().enumerate() {
        let token = fields
            .next()
            .ok_or_else(|| format!("expected {N} numbers, found {i}"))?;
        *slot = token
            .parse()
            .map_err(|_| format!("'{token}' is not a number"))?;
    }
    Ok(out)
}

/// Resolves a 1-based (or negative, relative) OBJ index against `count` elements so far.
fn resolve(token: &str, count: usize, what: &str) -> Result<u32, String> {
    let i: i64 = token
        .parse()
        .map_err(|_| format!("bad {what} index '{token}'"))?;
    let resolved = if i > 0 { i - 1 } else { count as i64 + i };
    if i == 0 || resolved < 0 || resolved >= count as i64 {
        return Err(format!(
            "{what} index {i} out of range (there are {count} so far)"
        ));
    }
    Ok(resolved as u32)
}

/// Parses OBJ text into its sculptable geometry and the data export needs.
pub fn parse(path: &Path, text: String) -> Result<(Geometry, ObjSource), LoadError> {
    let mut positions = Vec::new();
    let mut normals_loaded = Vec::new();
    let mut v_lines = Vec::new();
    let mut vn_lines = Vec::new();
    let mut texcoords: Vec<[f32; 2]> = Vec::new();
    let mut triangles = Vec::new();
    let mut corner_normals = Vec::new();
    let mut corner_texcoords = Vec::new();
    let mut material_libraries = Vec::new();
    let mut mtllib_lines = Vec::new();
    let (mut num_groups, mut num_faces) = (0, 0);
    // `usemtl` names in order of first use, and each triangle's index into them
    let mut material_names: Vec<String> = Vec::new();
    let mut current_material: Option<u32> = None;
    let mut triangle_material: Vec<Option<u32>> = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let at = |why: String| LoadError::malformed(path, format!("line {}: {why}", line_no + 1));
        let mut fields = line.split_whitespace();
        match fields.next() {
            Some("v") => {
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
            Some("vn") => {
                let n = parse_floats::<3>(&mut fields).map_err(at)?;
                normals_loaded.push(Vec3::from_array(n));
                vn_lines.push(line_no);
            }
            Some("vt") => {
                // u, and v and w where given (w, for 3D textures, is not kept)
                let mut uv = [0.0f32; 2];
                for (k, token) in fields.take(2).enumerate() {
                    uv[k] = token
                        .parse()
                        .map_err(|_| at(format!("'{token}' is not a number")))?;
                }
                texcoords.push(uv);
            }
            Some("f") => {
                let mut corners = Vec::new();
                for token in fields {
                    let mut parts = token.split('/');
                    let v = resolve(parts.next().unwrap_or(""), positions.len(), "vertex")
                        .map_err(at)?;
                    let vt = match parts.next().filter(|s| !s.is_empty()) {
                        Some(vt) => Some(resolve(vt, texcoords.len(), "texture").map_err(at)?),
                        None => None,
                    };
                    let vn = match parts.next().filter(|s| !s.is_empty()) {
                        Some(vn) => Some(resolve(vn, normals_loaded.len(), "normal").map_err(at)?),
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
            Some("mtllib") => {
                mtllib_lines.push(line_no);
                material_libraries.extend(fields.map(str::to_owned));
            }
            Some("usemtl") => {
                let name = fields.collect::<Vec<_>>().join(" ");
                let index = match material_names.iter().position(|n| *n == name) {
                    Some(i) => i,
                    None => {
                        material_names.push(name);
                        material_names.len() - 1
                    }
                };
                current_material = Some(index as u32);
            }
            Some("o" | "g") => num_groups += 1,
            _ => {}
        }
    }
    if triangles.is_empty() {
        return Err(LoadError::new(path, LoadErrorKind::NoTriangles));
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
    let source = ObjSource {
        text,
        v_lines,
        vn_lines,
        corner_normals,
        material_libraries,
        mtllib_lines,
        num_groups,
        num_faces,
        num_texcoords: texcoords.len(),
        texcoords,
        corner_texcoords,
    };
    let mut geometry = Geometry::new(vec![set], vec![instance]);
    geometry.set_surfaces(
        material_names.into_iter().map(Surface::clay).collect(),
        |_, t| triangle_material[t],
    );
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
    for lib in &source.material_libraries {
        let Ok(text) = super::read::read_text(&folder.join(lib)) else {
            missing.push(lib.clone());
            continue;
        };
        let mut current: Option<usize> = None;
        for line in text.lines() {
            let mut fields = line.split_whitespace();
            match fields.next() {
                Some("newmtl") => {
                    let name = fields.collect::<Vec<_>>().join(" ");
                    current = geometry.surfaces.iter().position(|s| s.name == name);
                }
                Some("Kd") => {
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

/// An `mtllib` line with the library names in `renamed` replaced, the rest of the line
/// (spacing included) as it was; `None` when it names none of them.
fn renamed_mtllib(line: &str, renamed: &HashMap<String, String>) -> Option<String> {
    let mut out = String::with_capacity(line.len());
    let mut rest = line;
    let mut changed = false;
    let mut first = true;
    while let Some(start) = rest.find(|c: char| !c.is_whitespace()) {
        let end = rest[start..]
            .find(char::is_whitespace)
            .map_or(rest.len(), |e| start + e);
        let word = &rest[start..end];
        out.push_str(&rest[..start]);
        match renamed.get(word).filter(|_| !first) {
            Some(new) => {
                out.push_str(new);
                changed = true;
            }
            None => out.push_str(word),
        }
        first = false;
        rest = &rest[end..];
    }
    out.push_str(rest);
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
        for lib in &self.material_libraries {
            if let Some(new) = mtl::place_library(&mut plan, &mut tx, here, lib, &obj) {
                renamed.insert(lib.clone(), new);
            }
        }
        let text = self.export(set, &renamed);
        tx.write(out.to_path_buf(), text.into_bytes());
        tx.commit()?;
        Ok(plan.into_warnings())
    }

    /// The file with edited `v` lines and the `vn` lines of moved faces rewritten, and the
    /// `mtllib` names in `renamed` replaced by their new names.
    pub fn export(&self, set: &VertexSet, renamed: &HashMap<String, String>) -> String {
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
        let lines: Vec<&str> = self.text.lines().collect();
        let mut new_lines: Vec<Option<String>> = vec![None; lines.len()];
        for (v, &line) in self.v_lines.iter().enumerate() {
            if edited[v] {
                let p = set.positions[v];
                // keep anything after x y z (w, or vertex colours)
                let rest: Vec<&str> = lines[line].split_whitespace().skip(4).collect();
                let mut s = format!("v {} {} {}", p.x, p.y, p.z);
                for r in rest {
                    s.push(' ');
                    s.push_str(r);
                }
                new_lines[line] = Some(s);
            }
        }
        for &line in &self.mtllib_lines {
            if let Some(l) = renamed_mtllib(lines[line], renamed) {
                new_lines[line] = Some(l);
            }
        }
        for (vn, &line) in self.vn_lines.iter().enumerate() {
            if redo[vn]
                && let Some(n) = sums[vn].try_normalize()
            {
                new_lines[line] = Some(format!("vn {} {} {}", n.x, n.y, n.z));
            }
        }
        let mut out = String::with_capacity(self.text.len() + 64);
        for (i, raw) in self.text.split_inclusive('\n').enumerate() {
            match new_lines.get(i).and_then(Option::as_ref) {
                Some(line) => {
                    out.push_str(line);
                    let ending = raw.len() - raw.trim_end_matches(['\r', '\n']).len();
                    out.push_str(&raw[raw.len() - ending..]);
                }
                None => out.push_str(raw),
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CUBE_FACE: &str = "# a quad and a triangle\nmtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0 1.0\nv 0 1 0\nv 9 9 9\nvt 0 0\nvn 0 0 1\ng quad\nusemtl red\nf 1/1/1 2/1/1 3/1/1 4/1/1\r\nf -5 -4 -2\n";

    #[test]
    fn parses_ngons_negative_indices_and_unused_vertices() {
        let (g, src) = parse(Path::new("t.obj"), CUBE_FACE.into()).unwrap();
        let set = &g.sets[0];
        assert_eq!(set.positions.len(), 5, "the unused v line is kept");
        assert_eq!(set.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 3]]);
        assert_eq!(src.material_libraries, ["m.mtl"]);
        assert_eq!(
            (src.num_faces, src.num_groups, src.num_texcoords),
            (2, 1, 1)
        );
    }

    #[test]
    fn mtllib_lines_change_only_the_renamed_names() {
        let renamed: HashMap<String, String> =
            [("../lib/b.mtl".to_owned(), "b.mtl".to_owned())].into();
        assert_eq!(
            renamed_mtllib("mtllib  a.mtl\t../lib/b.mtl ", &renamed).as_deref(),
            Some("mtllib  a.mtl\tb.mtl ")
        );
        assert_eq!(renamed_mtllib("mtllib a.mtl", &renamed), None);
        let odd: HashMap<String, String> = [("mtllib".to_owned(), "x".to_owned())].into();
        assert_eq!(
            renamed_mtllib("mtllib mtllib", &odd).as_deref(),
            Some("mtllib x")
        );
    }

    #[test]
    fn export_without_edits_is_byte_identical() {
        let (g, src) = parse(Path::new("t.obj"), CUBE_FACE.into()).unwrap();
        assert_eq!(src.export(&g.sets[0], &HashMap::new()), CUBE_FACE);
    }

    #[test]
    fn export_rewrites_only_edited_v_and_their_vn_lines() {
        let (mut g, src) = parse(Path::new("t.obj"), CUBE_FACE.into()).unwrap();
        g.sets[0].positions[2] = Vec3::new(1.0, 1.0, 0.25);
        let out = src.export(&g.sets[0], &HashMap::new());
        let (a, b): (Vec<_>, Vec<_>) = (CUBE_FACE.lines().collect(), out.lines().collect());
        assert_eq!(a.len(), b.len());
        let changed: Vec<usize> = (0..a.len()).filter(|&i| a[i] != b[i]).collect();
        assert_eq!(changed, vec![4, 8], "{out}");
        assert_eq!(b[4], "v 1 1 0.25 1.0");
        assert!(out.contains("\r\n"), "line endings are kept");
        let (g2, _) = parse(Path::new("t.obj"), out).unwrap();
        assert_eq!(g2.sets[0].positions, g.sets[0].positions);
    }

    #[test]
    fn refuses_bad_files_with_the_line_number() {
        for (text, needle) in [
            ("v 0 0 0\nf 1 2 3\n", "line 2: vertex index 2 out of range"),
            ("v 0 0\n", "line 1: expected 3 numbers"),
            ("v 0 0 x\n", "'x' is not a number"),
            ("v 0 0 0\nv 1 0 0\nf 1 2\n", "needs 3 vertices"),
            ("v 0 0 0\nf 0 1 1\n", "vertex index 0"),
            ("v 1 2 3\n", "no triangles"),
            ("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite"),
        ] {
            let err = parse(Path::new("bad.obj"), text.into())
                .unwrap_err()
                .to_string();
            assert!(
                err.contains(needle) && err.contains("bad.obj"),
                "{text:?}: {err}"
            );
        }
    }
}
