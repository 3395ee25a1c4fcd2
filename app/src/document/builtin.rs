//! The built-in default mesh: Keenan Crane's Spot (public domain), embedded in the binary and
//! subdivided to about 100k vertices, dense enough that a small cusped brush shows its point.

use super::morton;
use super::subdivide::{loop_step, sqrt3_step};
use super::{Document, Format, LoadError};
use std::fmt::Write;
use std::path::Path;

/// Spot's quad tessellation as shipped (2,930 vertices).
const SPOT: &[u8] = include_bytes!("../../../assets/fixtures/spot/spot_quadrangulated.obj");

/// The name the default document carries (its title, and the default export name).
pub const NAME: &str = "spot.obj";

/// Spot after one Loop and two √3 steps: 105,410 vertices and 210,816 triangles, as an OBJ
/// document (so it exports like any opened OBJ).
pub fn spot() -> Result<Document, LoadError> {
    let path = Path::new(NAME);
    let base = Document::from_bytes(path, Format::Obj, SPOT.to_vec(), &mut |_| {})?;
    let set = &base.geometry.sets[0];
    let (p, t) = loop_step(&set.positions, &set.triangles);
    let (p, t) = sqrt3_step(&p, &t);
    let (p, t) = sqrt3_step(&p, &t);
    // subdivision appends new vertices at the end; laid out along a Morton curve, a brush's
    // neighbourhood is contiguous in memory (faster strokes, fewer upload runs)
    let (p, t) = morton::reorder(&p, &t);
    let mut text = String::with_capacity(p.len() * 40 + t.len() * 24);
    text.push_str(
        "# Spot by Keenan Crane (public domain), subdivided by Kelvin Sculpt:\n\
         # one Loop and two sqrt(3) steps of spot_quadrangulated.obj, turned to face +z,\n\
         # vertices in Morton order\n",
    );
    // Spot looks down −z; turned half a turn about y she faces +z, glTF's "front", which is
    // where the camera starts
    for v in &p {
        let _ = writeln!(text, "v {} {} {}", -v.x, v.y, -v.z);
    }
    for [a, b, c] in &t {
        let _ = writeln!(text, "f {} {} {}", a + 1, b + 1, c + 1);
    }
    Document::from_bytes(path, Format::Obj, text.into_bytes(), &mut |_| {})
}
