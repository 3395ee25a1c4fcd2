//! tobj, the design card's OBJ reader, as an independent check of ours: for every OBJ fixture
//! and a few synthetic files, every triangle has the same corner positions (bit for bit), the
//! same connectivity and the same material as tobj reads them.
//!
//! tobj re-indexes vertices per model (a model ends at each `o`, `g` and material change) and
//! drops unused ones, so the comparison goes through positions; with `single_index: false`
//! its position indices are deduplicated `v` indices, so within one model our vertex and its
//! index must also correspond one to one. Its models in order hold the file's faces in order.
//!
//! Documented differences, avoided or accounted for here:
//! - tobj divides x, y and z by a fourth `v` number (w); we keep the three as written (w
//!   weighs rational curves, not polygon vertices, and write-back keeps the line). The files
//!   compared have no w other than 1.
//! - tobj refuses a face that names a `vt` or `vn` that does not exist; we load it with a
//!   warning (see [`super::obj`]), so such files are not compared.
//! - tobj reads UTF-8 text only; a file with Latin-1 names is given to it decoded lossily
//!   (positions and indices are ASCII), and material names are compared decoded.
//! - tobj takes a `usemtl` name as the rest of the line; we join its fields with one space.
//!   The names compared have single spaces.
//! - A `usemtl` that no library defines has no material in tobj; we keep it as a clay
//!   surface of that name. Here every library defines every name used.

use super::obj::parse;
use std::collections::HashMap;
use std::path::Path;

/// What tobj's material loader does for one file.
type Libraries<'a> = &'a dyn Fn(&Path) -> tobj::MTLLoadResult;

/// Checks our reading of `bytes` against tobj's, with `libraries` loading its `mtllib`s;
/// returns the number of triangles compared.
fn agree(name: &str, bytes: &[u8], libraries: Libraries<'_>) -> usize {
    let (g, src) = parse(Path::new(name), bytes.to_vec()).unwrap();
    assert!(src.warnings.is_empty(), "{name}: {:?}", src.warnings);
    let set = &g.sets[0];
    // our material of a triangle: the surface of a `usemtl` name (the one after them is the
    // fallback of faces with none)
    let ours_material = |t: usize| {
        let s = g.triangle_surface.get(t).unwrap_or(0) as usize;
        (s < src.num_materials()).then(|| g.surfaces[s].name.clone())
    };
    let text = String::from_utf8_lossy(bytes);
    for single_index in [false, true] {
        // the rest of the options are behind tobj's features (merging, reordering)
        #[allow(clippy::needless_update)]
        let options = tobj::LoadOptions {
            single_index,
            triangulate: true,
            ignore_points: true,
            ignore_lines: true,
            ..tobj::LoadOptions::default()
        };
        let (models, materials) =
            tobj::load_obj_buf(&mut text.as_bytes(), &options, |p| libraries(p))
                .unwrap_or_else(|e| panic!("{name}: tobj: {e}"));
        let materials = materials.unwrap_or_else(|e| panic!("{name}: tobj's materials: {e}"));
        let mut t = 0;
        for model in &models {
            let mesh = &model.mesh;
            let at = |t: usize| format!("{name} (single_index {single_index}): triangle {t}");
            let mut ours_of: HashMap<u32, u32> = HashMap::new();
            let mut theirs_of: HashMap<u32, u32> = HashMap::new();
            for corners in mesh.indices.chunks(3) {
                let ours = *set
                    .triangles
                    .get(t)
                    .unwrap_or_else(|| panic!("{}: tobj has more triangles than we do", at(t)));
                for (&theirs, &v) in corners.iter().zip(&ours) {
                    let i = theirs as usize * 3;
                    let p = &mesh.positions[i..i + 3];
                    let q = set.positions[v as usize].to_array();
                    assert_eq!(
                        p.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                        q.map(f32::to_bits),
                        "{}: corner position",
                        at(t)
                    );
                    if !single_index {
                        assert_eq!(*ours_of.entry(theirs).or_insert(v), v, "{}", at(t));
                        assert_eq!(*theirs_of.entry(v).or_insert(theirs), theirs, "{}", at(t));
                    }
                }
                let theirs = mesh.material_id.map(|m| materials[m].name.clone());
                assert_eq!(ours_material(t), theirs, "{}: material", at(t));
                t += 1;
            }
        }
        assert_eq!(t, set.triangles.len(), "{name}: triangle count");
    }
    set.triangles.len()
}

/// tobj's materials from an MTL file on disk, relative to `folder`.
fn from_folder(folder: &Path) -> impl Fn(&Path) -> tobj::MTLLoadResult + '_ {
    move |p| tobj::load_mtl(folder.join(p))
}

/// tobj's materials from MTL text, whatever the `mtllib` says.
fn from_text(mtl: &[u8]) -> impl Fn(&Path) -> tobj::MTLLoadResult + '_ {
    move |_| tobj::load_mtl_buf(&mut String::from_utf8_lossy(mtl).as_bytes())
}

#[test]
fn every_obj_fixture_agrees_with_tobj() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/fixtures");
    let mut files = Vec::new();
    let mut dirs = vec![root];
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                dirs.push(path);
            } else if path.extension().is_some_and(|e| e == "obj") {
                files.push(path);
            }
        }
    }
    files.sort();
    assert!(files.len() >= 2, "OBJ fixtures not found: {files:?}");
    for path in &files {
        let bytes = std::fs::read(path).unwrap();
        let folder = path.parent().unwrap();
        let n = agree(&path.display().to_string(), &bytes, &from_folder(folder));
        assert!(n > 100, "{}: {n} triangles", path.display());
    }
}

/// Every face form, n-gons, negative indices, an unused vertex, faces before the first
/// `usemtl`, materials that come back, objects and groups, CRLF.
const VARIED: &str = "# varied\r\nmtllib v.mtl\r\nv 0 0 0\r\nv 1 0 0\r\nv 1 1 0 1.0\r\nv 0 1 0\r\nv 9 9 9\r\nv 0.5 2 0.1\r\nv -1e-3 1.5 3.25\r\nvt 0 0\r\nvt 1 0\r\nvt 1 1\r\nvn 0 0 1\r\nvn 0 1 0\r\no first\r\nf 1 2 3\r\nusemtl red\r\nf 1/1 2/2 3/3 4/1\r\nf 1//1 3//2 4//1\r\ng second\r\nusemtl blue paint\r\nf 1/1/1 2/2/1 3/3/2 6/1/2 7/2/1\r\nusemtl red\r\nf -4 -5 -3\r\no third\r\nf 2 6 7\r\n";
const VARIED_MTL: &str = "newmtl red\nKd 1 0 0\nnewmtl blue paint\nKd 0 0 1\n";

#[test]
fn a_varied_synthetic_file_agrees_with_tobj() {
    let n = agree(
        "varied.obj",
        VARIED.as_bytes(),
        &from_text(VARIED_MTL.as_bytes()),
    );
    assert_eq!(n, 1 + 2 + 1 + 3 + 1 + 1);
}

#[test]
fn a_latin1_synthetic_file_agrees_with_tobj() {
    let obj = b"# Mod\xe8le\nmtllib mat\xe9riaux.mtl\no Stra\xdfe\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\ng gr\xfcn\nusemtl caf\xe9\nf 1 2 3\nusemtl m\xfcll\nf 2 4 3\nusemtl caf\xe9\nf 1 3 4\n";
    let mtl = b"newmtl caf\xe9\nKd 1 1 1\nnewmtl m\xfcll\nKd 0 0 0\n";
    assert_eq!(agree("latin1.obj", obj, &from_text(mtl)), 3);
}
