//! Entry points for the fuzz targets in `fuzz/` and for the test that replays their corpus on
//! stable. Each takes arbitrary bytes and must never panic on them: a file either loads or is
//! refused with an error. What loads is checked against the invariants every loaded document
//! keeps, and [`edit_round_trip`] also checks what an edit, an undo, an export and a re-import
//! must preserve. A broken invariant is a panic, which is what libFuzzer reports.

use crate::document::bvh::Hit;
use crate::document::session::{Pick, Session};
use crate::document::{Document, Format, Geometry};
use glam::Vec3;
use kelvinlets::{BrushShape, Falloff, Material};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// What became of one input.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// It loaded (and, for [`edit_round_trip`], went through the whole trip).
    Loaded,
    /// It was refused with this error.
    Refused(String),
}

/// A scratch folder of this process's own, for the files the round trip writes; buffer URIs
/// of fuzzed glTF files resolve against it, and it holds nothing else.
fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("kelvin-sculpt-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    dir
}

/// A name in [`scratch`] that no other call (thread) uses.
fn unique(ext: &str) -> PathBuf {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    scratch().join(format!("{}.{ext}", NEXT.fetch_add(1, Ordering::Relaxed)))
}

/// Whether `data` would be read as glTF (GLB magic or JSON), else OBJ.
fn looks_like_gltf(data: &[u8]) -> bool {
    data.starts_with(b"glTF") || data.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{')
}

fn load(data: &[u8], format: Format) -> Result<Document, String> {
    let name = match format {
        Format::Obj => "input.obj",
        Format::Gltf | Format::Glb => "input.gltf",
    };
    Document::from_bytes(&scratch().join(name), format, data.to_vec(), &mut |_| {})
        .map_err(|e| e.to_string())
}

/// What every loaded geometry keeps: indices in range, finite positions, one instance and
/// surface per world triangle, instances inside their sets.
pub fn check_geometry(g: &Geometry) {
    let n = g.world_positions.len();
    assert_eq!(
        g.world_normals.len(),
        n,
        "one world normal per world vertex"
    );
    assert!(
        !g.world_triangles.is_empty(),
        "a loaded document has triangles"
    );
    for t in &g.world_triangles {
        assert!(
            t.iter().all(|&v| (v as usize) < n),
            "world triangle {t:?} of {n} vertices"
        );
    }
    assert_eq!(g.triangle_instance.len(), g.world_triangles.len());
    assert_eq!(g.triangle_surface.len(), g.world_triangles.len());
    assert!(
        g.triangle_surface
            .iter()
            .all(|s| (s as usize) < g.surfaces.len()),
        "surface indices in range"
    );
    for inst in &g.instances {
        let set = &g.sets[inst.set];
        assert!(
            inst.triangles.end <= set.triangles.len(),
            "instance triangles in its set"
        );
        assert!(
            inst.world_offset as usize + set.positions.len() <= n,
            "instance in the world"
        );
    }
    for set in &g.sets {
        let m = set.positions.len();
        assert!(
            set.positions.iter().all(|p| p.is_finite()),
            "finite positions"
        );
        assert!(
            set.triangles.iter().flatten().all(|&v| (v as usize) < m),
            "set indices"
        );
        assert_eq!(set.normals.len(), m, "one normal per vertex");
    }
}

fn import(data: &[u8], format: Format) -> Outcome {
    match load(data, format) {
        Ok(doc) => {
            check_geometry(&doc.geometry);
            // the window builds its picking structure from every document it opens
            let session = Session::new(doc);
            let g = &session.document.geometry;
            if let Some((lo, hi)) = g.bounds() {
                let centre = (lo + hi) * 0.5;
                let from = centre + Vec3::new(0.0, 0.0, (hi - lo).length() + 1.0);
                let _ = session.pick(from, Vec3::NEG_Z);
            }
            Outcome::Loaded
        }
        Err(e) => Outcome::Refused(e),
    }
}

/// OBJ import of arbitrary bytes.
pub fn import_obj(data: &[u8]) -> Outcome {
    import(data, Format::Obj)
}

/// glTF or GLB import of arbitrary bytes.
pub fn import_gltf(data: &[u8]) -> Outcome {
    import(data, Format::Gltf)
}

/// The grab the round trip applies: at the centroid of the first world triangle, by a tenth
/// of the mesh's size, with a brush a twentieth of it (as `apply` sizes one by default).
fn grab(session: &mut Session) -> Result<(), String> {
    let g = &session.document.geometry;
    let (lo, hi) = g.bounds().ok_or("no extent")?;
    let diag = (hi - lo).length();
    let size = if diag > 0.0 && diag.is_finite() {
        diag
    } else {
        1.0
    };
    let [a, b, c] = g.world_triangles[0].map(|v| g.world_positions[v as usize]);
    let point = (a + b + c) / 3.0;
    let at = Pick {
        hit: Hit {
            triangle: 0,
            distance: 0.0,
            barycentric: [1.0 / 3.0; 3],
            point,
            normal: Vec3::Z,
        },
        instance: g.triangle_instance.get(0).unwrap_or(0) as usize,
    };
    let falloff = Falloff::default();
    let shape = BrushShape::new(0.05 * size as f64, Material::default(), falloff)
        .map_err(|e| e.to_string())?;
    session.begin_stroke(at, shape).map_err(|e| e.to_string())?;
    session
        .drag(Vec3::new(0.03, 0.05, 0.08) * size)
        .map_err(|e| e.to_string())?;
    session.end_stroke();
    Ok(())
}

/// Every set's positions, bit for bit (so a NaN compares equal to itself).
fn set_positions(g: &Geometry) -> Vec<Vec<[u32; 3]>> {
    g.sets.iter().map(|s| bits(&s.positions)).collect()
}

fn bits(ps: &[Vec3]) -> Vec<[u32; 3]> {
    ps.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
}

/// Import, a grab, undo and redo, export in the source's own format (GLB for glTF), and
/// re-import: undo restores every position bit for bit, redo brings the edit back, and the
/// re-imported file has the same sets, triangles and (bit for bit) positions as the edited
/// document. A grab the brush refuses (a degenerate mesh) still exports the unedited file.
pub fn edit_round_trip(data: &[u8]) -> Outcome {
    let gltf = looks_like_gltf(data);
    let doc = match load(data, if gltf { Format::Gltf } else { Format::Obj }) {
        Ok(doc) => doc,
        Err(e) => return Outcome::Refused(e),
    };
    check_geometry(&doc.geometry);
    let mut session = Session::new(doc);
    let before = set_positions(&session.document.geometry);
    if grab(&mut session).is_ok() && session.document.geometry.any_edited() {
        let edited = set_positions(&session.document.geometry);
        assert!(session.undo(), "a stroke can be undone");
        assert_eq!(
            set_positions(&session.document.geometry),
            before,
            "undo restores"
        );
        assert!(session.redo(), "and redone");
        assert_eq!(
            set_positions(&session.document.geometry),
            edited,
            "redo re-applies"
        );
    }
    let g = &session.document.geometry;
    if g.sets
        .iter()
        .flat_map(|s| &s.positions)
        .any(|p| !p.is_finite())
    {
        // the brush's field overflowed f32 on a mesh at the edge of the range (coordinates
        // near f32::MAX): the stroke's business, not the reader's; such a mesh is not written
        return Outcome::Refused("the edit left non-finite positions".into());
    }
    check_geometry(g);
    let out = unique(if gltf { "glb" } else { "obj" });
    let back = session
        .document
        .save(&out, false)
        .map(|_warnings| Document::open(&out, &mut |_| {}));
    let _ = std::fs::remove_file(&out);
    match back {
        Err(e) => panic!("a loaded document could not be exported: {e}"),
        Ok(Err(e)) => panic!("the exported file does not load: {e}"),
        Ok(Ok(back)) => {
            check_same(g, &back.geometry);
            Outcome::Loaded
        }
    }
}

/// The re-imported geometry against the one exported.
fn check_same(exported: &Geometry, back: &Geometry) {
    check_geometry(back);
    assert_eq!(back.sets.len(), exported.sets.len(), "vertex sets");
    for (s, (a, b)) in exported.sets.iter().zip(&back.sets).enumerate() {
        assert_eq!(a.triangles, b.triangles, "set {s}'s triangles");
        assert_eq!(
            bits(&a.positions),
            bits(&b.positions),
            "set {s}'s positions"
        );
    }
    assert_eq!(back.instances.len(), exported.instances.len(), "instances");
    assert_eq!(
        back.world_triangles, exported.world_triangles,
        "world triangles"
    );
}

/// Every file under `root` (a folder of `fuzz/corpus` or `fuzz/regressions`), sorted, for
/// the replay test.
pub fn corpus_files(root: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut dirs = vec![root.to_path_buf()];
    while let Some(dir) = dirs.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                dirs.push(p);
            } else {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}
