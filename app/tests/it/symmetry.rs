//! Mirror symmetry on the document: exact under any number of strokes of every brush, with
//! masks, undo and redo in between; mirrored displacements on a nearly symmetric mesh; the
//! field is the superposition of the brush and its images.

use glam::Vec3;
use kelvin_sculpt::document::field::{self, BrushKind, Integrator, Load, Placed, Tool};
use kelvin_sculpt::document::session::{Began, Mirroring, Session};
use kelvin_sculpt::document::symmetry::{self, MirrorCenter, Pairing, Symmetry};
use kelvin_sculpt::document::{Document, Format};
use kelvinlets::{BrushShape, Falloff, Material};
use std::collections::HashMap;
use std::fmt::Write;
use std::path::Path;

/// A small xorshift generator: the tests' randomness, reproducible.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }

    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next()
    }

    fn below(&mut self, n: usize) -> usize {
        ((self.next() * n as f32) as usize).min(n - 1)
    }

    fn vec(&mut self, r: f32) -> Vec3 {
        Vec3::new(self.range(-r, r), self.range(-r, r), self.range(-r, r))
    }
}

/// A bumpy cube-sphere, exactly symmetric across x = 0, y = 0 and z = 0: its grid coordinates
/// are ±k·h and the bumps depend on |x|, |y|, |z| only, so every mirror image of a vertex is,
/// bit for bit, a vertex (the cube's edges give coincident vertices, as UV seams do).
fn symmetric_obj(n: usize, noise: Option<(u64, f32)>) -> String {
    let mut text = String::new();
    let mut count = 0usize;
    let h = 2.0 / n as f32;
    let coord = |k: usize| {
        let c = k as f32 * h - 1.0;
        // exactly antisymmetric: k and n − k give c and −c
        if 2 * k > n {
            -((n - k) as f32 * h - 1.0)
        } else {
            c
        }
    };
    for axis in 0..3 {
        for sign in [1.0f32, -1.0] {
            let base = count;
            for i in 0..=n {
                for j in 0..=n {
                    let (u, v) = (coord(i), coord(j));
                    let mut p = [0.0f32; 3];
                    p[axis] = sign;
                    p[(axis + 1) % 3] = u;
                    p[(axis + 2) % 3] = v;
                    let p = Vec3::from(p);
                    let a = p.abs();
                    let r = 1.0 + 0.1 * (3.0 * a.x).sin() * (2.0 * a.y).cos() + 0.05 * a.z;
                    let mut q = p.normalize() * r;
                    if let Some((seed, amount)) = noise
                        && q.x > 0.0
                    {
                        // the same noise for coincident vertices (a seam stays closed)
                        let h = key(q).iter().fold(seed, |h, &c| {
                            (h ^ c as u64).wrapping_mul(0x100_0000_01b3) | 1
                        });
                        q += Rng(h).vec(amount);
                    }
                    writeln!(text, "v {} {} {}", q.x, q.y, q.z).unwrap();
                    count += 1;
                }
            }
            for i in 0..n {
                for j in 0..n {
                    let at = |i: usize, j: usize| base + i * (n + 1) + j + 1;
                    let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                    if sign > 0.0 {
                        writeln!(text, "f {a} {b} {c}\nf {a} {c} {d}").unwrap();
                    } else {
                        writeln!(text, "f {a} {c} {b}\nf {a} {d} {c}").unwrap();
                    }
                }
            }
        }
    }
    text
}

fn load(text: String) -> Document {
    Document::from_bytes(
        Path::new("symmetric.obj"),
        Format::Obj,
        text.into_bytes(),
        &mut |_| {},
    )
    .unwrap()
}

fn key(p: Vec3) -> [u32; 3] {
    // −0 and +0 are the same point
    p.to_array().map(|c| (c + 0.0).to_bits())
}

fn flip(p: Vec3, axes: [bool; 3]) -> Vec3 {
    Vec3::new(
        if axes[0] { -p.x } else { p.x },
        if axes[1] { -p.y } else { p.y },
        if axes[2] { -p.z } else { p.z },
    )
}

/// For each vertex, the vertices at its mirror image under `axes` in the loaded mesh.
fn mirror_map(original: &[Vec3], axes: [bool; 3]) -> Vec<Vec<usize>> {
    let mut at: HashMap<[u32; 3], Vec<usize>> = HashMap::new();
    for (i, p) in original.iter().enumerate() {
        at.entry(key(*p)).or_default().push(i);
    }
    original
        .iter()
        .map(|p| at.get(&key(flip(*p, axes))).cloned().unwrap_or_default())
        .collect()
}

/// How many vertices are not, bit for bit, the mirror image of their loaded partners.
fn asymmetric(positions: &[Vec3], map: &[Vec<usize>], axes: [bool; 3]) -> usize {
    map.iter()
        .enumerate()
        .filter(|(i, js)| {
            js.iter()
                .any(|&j| key(positions[j]) != key(flip(positions[*i], axes)))
        })
        .count()
}

fn tool(kind: BrushKind, integrator: Integrator, eps: f64, symmetry: Symmetry) -> Tool {
    let shape = BrushShape::new(
        eps,
        Material::new(1.0, 0.3).unwrap(),
        Falloff::Sharp {
            sharpness: 0.0,
            locality: 1.0,
        },
    )
    .unwrap();
    let mut tool = Tool::grab(shape);
    tool.kind = kind;
    tool.integrator = integrator;
    tool.symmetry = symmetry;
    tool
}

fn random_load(rng: &mut Rng, kind: BrushKind, eps: f32) -> Load {
    match kind {
        BrushKind::Grab => Load::Grab(rng.vec(eps)),
        BrushKind::Twist => Load::Twist(rng.vec(0.8)),
        BrushKind::Scale => Load::Scale(rng.range(-0.3, 0.4)),
        BrushKind::Pinch => Load::Pinch(rng.vec(0.3)),
    }
}

/// 200 random strokes of each brush, each mirrored across X and a random choice of the other
/// axes, linear or as a flow, some through a symmetric painted mask, with undo and redo in
/// between: the mesh stays exactly symmetric across X (0 vertices off by any bit), and the
/// strokes really moved it.
#[test]
fn two_hundred_strokes_of_every_brush_keep_an_exactly_symmetric_mesh_exact() {
    let doc = load(symmetric_obj(10, None));
    let original = doc.geometry.sets[0].positions.clone();
    let x = [true, false, false];
    let map = mirror_map(&original, x);
    assert!(map.iter().all(|m| !m.is_empty()), "the mesh is symmetric");
    assert_eq!(asymmetric(&original, &map, x), 0);
    let mut session = Session::new(doc);
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let eps = 0.35f32;
    for kind in BrushKind::ALL {
        for stroke in 0..200 {
            let axes = [true, rng.next() < 0.5, rng.next() < 0.5];
            let symmetry = Symmetry {
                axes,
                center: MirrorCenter::Origin,
            };
            let integrator = if stroke % 2 == 0 {
                Integrator::Rk4
            } else {
                Integrator::Linear
            };
            let g = &session.document.geometry;
            let at = g.world_positions[rng.below(g.world_positions.len())];
            if stroke % 7 == 3 {
                // a mask dab with its mirror images: a symmetric mask
                let mut centers = vec![at];
                centers.extend(session.mirror_images(&symmetry, 0, at));
                session.mask_dab(&centers, Some(0), eps, rng.next() < 0.3);
                session.end_mask_stroke();
            }
            let t = tool(kind, integrator, eps as f64, symmetry);
            session.begin_tool_stroke(at, Some(0), t, &[]).unwrap();
            let load = random_load(&mut rng, kind, eps);
            for k in 1..=3 {
                let part = match load {
                    Load::Grab(d) => Load::Grab(d * (k as f32 / 3.0)),
                    Load::Twist(q) => Load::Twist(q * (k as f32 / 3.0)),
                    Load::Scale(s) => Load::Scale(s * (k as f32 / 3.0)),
                    Load::Pinch(v) => Load::Pinch(v * (k as f32 / 3.0)),
                };
                session.drag_load(part).unwrap();
            }
            let end = session.end_stroke().unwrap();
            assert_eq!(end.unpaired, Some(0));
            let positions = &session.document.geometry.sets[0].positions;
            assert_eq!(
                asymmetric(positions, &map, x),
                0,
                "{kind:?} stroke {stroke} ({integrator:?}, axes {axes:?})"
            );
            if rng.next() < 0.25 {
                session.undo();
                assert_eq!(
                    asymmetric(&session.document.geometry.sets[0].positions, &map, x),
                    0
                );
                if rng.next() < 0.5 {
                    session.redo();
                    let p = &session.document.geometry.sets[0].positions;
                    assert_eq!(asymmetric(p, &map, x), 0);
                }
            }
        }
    }
    let p = &session.document.geometry.sets[0].positions;
    let moved = p
        .iter()
        .zip(&original)
        .filter(|(a, b)| a.distance(**b) > 0.05)
        .count();
    assert!(
        moved > original.len() / 4,
        "the strokes moved {moved} vertices"
    );
    // the points on the plane x = 0 are still on it
    let on_plane = original.iter().filter(|p| p.x == 0.0).count();
    assert!(on_plane > 0);
    assert!(
        p.iter()
            .zip(&original)
            .all(|(q, o)| o.x != 0.0 || q.x == 0.0)
    );
}

/// With all three mirrors, every one of the seven images stays exact.
#[test]
fn three_mirrors_keep_all_seven_images_exact() {
    let doc = load(symmetric_obj(8, None));
    let original = doc.geometry.sets[0].positions.clone();
    let flips: Vec<[bool; 3]> = (1u8..8)
        .map(|m| [m & 1 != 0, m & 2 != 0, m & 4 != 0])
        .collect();
    let maps: Vec<_> = flips.iter().map(|&f| mirror_map(&original, f)).collect();
    let mut session = Session::new(doc);
    let mut rng = Rng(77);
    let symmetry = Symmetry {
        axes: [true; 3],
        center: MirrorCenter::Origin,
    };
    for (n, kind) in BrushKind::ALL.iter().cycle().take(40).enumerate() {
        let g = &session.document.geometry;
        let at = g.world_positions[rng.below(g.world_positions.len())];
        let integrator = if n % 2 == 0 {
            Integrator::Rk4
        } else {
            Integrator::Linear
        };
        let t = tool(*kind, integrator, 0.4, symmetry);
        session.begin_tool_stroke(at, Some(0), t, &[]).unwrap();
        session
            .drag_load(random_load(&mut rng, *kind, 0.4))
            .unwrap();
        session.end_stroke();
        let p = &session.document.geometry.sets[0].positions;
        for (map, f) in maps.iter().zip(&flips) {
            assert_eq!(
                asymmetric(p, map, *f),
                0,
                "stroke {n} ({kind:?}), flip {f:?}"
            );
        }
    }
}

/// On a mesh whose +x half is off by up to 1e-5 (within the pairing tolerance), partners are
/// found and take mirrored displacements: the small asymmetry is kept, not snapped away.
#[test]
fn a_nearly_symmetric_mesh_gets_mirrored_displacements() {
    let doc = load(symmetric_obj(8, Some((5, 1e-5))));
    let original = doc.geometry.sets[0].positions.clone();
    let mut session = Session::new(doc);
    let symmetry = Symmetry {
        axes: [true, false, false],
        center: MirrorCenter::Origin,
    };
    assert_eq!(session.unpaired(&symmetry, 0), Some(0));
    let at = original[3];
    let t = tool(BrushKind::Grab, Integrator::Linear, 0.5, symmetry);
    session.begin_tool_stroke(at, Some(0), t, &[]).unwrap();
    session.drag(Vec3::new(0.1, 0.2, -0.05)).unwrap();
    session.end_stroke();
    let p = &session.document.geometry.sets[0].positions;
    // pair each vertex with the one nearest its mirror image
    let mut checked = 0;
    let mut kept_apart = 0;
    for (i, o) in original.iter().enumerate() {
        let image = flip(*o, [true, false, false]);
        let (j, d) = original
            .iter()
            .enumerate()
            .map(|(j, q)| (j, q.distance(image)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        assert!(d < 1e-4);
        let di = p[i] - original[i];
        let dj = p[j] - original[j];
        assert!(
            (flip(di, [true, false, false]) - dj).length() < 1e-6,
            "{i} ↔ {j}: {di} vs {dj}"
        );
        // the pair's own small asymmetry is still there: nothing was snapped
        if d > 5e-6 {
            let now = flip(p[i], [true, false, false]).distance(p[j]);
            assert!((now - d).abs() < 1e-6, "{i} ↔ {j}: {d} became {now}");
            kept_apart += 1;
        }
        checked += 1;
    }
    assert_eq!(checked, original.len());
    assert!(kept_apart > original.len() / 4, "{kept_apart}");
}

/// A vertex with no mirror partner is counted.
#[test]
fn vertices_without_a_partner_are_counted() {
    let mut text = symmetric_obj(4, None);
    text.push_str("v 0.9 0.1 0.05\n");
    let mut session = Session::new(load(text));
    let x = Symmetry {
        axes: [true, false, false],
        center: MirrorCenter::Origin,
    };
    assert_eq!(session.unpaired(&x, 0), Some(1));
    assert_eq!(session.unpaired(&Symmetry::default(), 0), None);
}

/// A symmetric grab is the superposition of the grab and its mirror image, as the closed form
/// of both brushes at once gives it (to rounding).
#[test]
fn a_mirrored_grab_is_the_sum_of_the_grab_and_its_image() {
    let doc = load(symmetric_obj(8, None));
    let original = doc.geometry.sets[0].positions.clone();
    let mut session = Session::new(doc);
    let symmetry = Symmetry {
        axes: [true, false, false],
        center: MirrorCenter::Origin,
    };
    let t = tool(BrushKind::Grab, Integrator::Linear, 0.4, symmetry);
    let at = original[17];
    let d = Vec3::new(0.05, 0.1, 0.02);
    session
        .begin_tool_stroke(at, Some(0), t.clone(), &[])
        .unwrap();
    session.drag(d).unwrap();
    session.end_stroke();
    let brushes = [
        Placed {
            center: at,
            load: Load::Grab(d),
        },
        Placed {
            center: flip(at, [true, false, false]),
            load: Load::Grab(flip(d, [true, false, false])),
        },
    ];
    let mut expected = vec![Vec3::ZERO; original.len()];
    field::displace_linear(&t, &brushes, &original, &mut expected).unwrap();
    let p = &session.document.geometry.sets[0].positions;
    let worst = p
        .iter()
        .zip(&expected)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max);
    assert!(worst < 1e-6, "{worst}");
}

/// The end of a mirrored stroke on a mesh of several of the end's pieces (over 65,536
/// vertices; the field is evaluated piece by piece, the mirror partners enforced across
/// pieces), its preview cut within the mesh: every vertex takes the superposed field of the
/// grab and its image (to rounding), the mesh stays exactly symmetric, and undo gives back the
/// loaded bits. Released to a worker, it settles to the same bits as ended in place.
#[test]
fn a_mirrored_end_over_several_pieces_is_the_superposed_field_and_stays_exact() {
    let axes = [true, false, false];
    let symmetry = Symmetry {
        axes,
        center: MirrorCenter::Origin,
    };
    let doc = load(symmetric_obj(120, None));
    let original = doc.geometry.sets[0].positions.clone();
    assert!(original.len() > 80_000, "{}", original.len());
    let map = mirror_map(&original, axes);
    let mut session = Session::new(doc);
    let t = tool(BrushKind::Grab, Integrator::Linear, 0.03, symmetry);
    // a vertex off the mirror plane, in the middle of the set
    let at = *original
        .iter()
        .skip(original.len() / 2)
        .find(|p| p.x > 0.3)
        .unwrap();
    let d = Vec3::new(-0.02, 0.03, 0.01);
    session
        .begin_tool_stroke(at, Some(0), t.clone(), &[])
        .unwrap();
    session.drag(d).unwrap();
    let reached = session.stroke().unwrap().num_affected();
    assert!(
        reached < original.len() / 2,
        "the preview is cut: {reached}"
    );
    let mut released = session.clone();
    session.end_stroke();
    released.release_stroke();
    released.end_stroke();
    let p = &session.document.geometry.sets[0].positions;
    assert_eq!(p, &released.document.geometry.sets[0].positions);
    let brushes = [
        Placed {
            center: at,
            load: Load::Grab(d),
        },
        Placed {
            center: flip(at, axes),
            load: Load::Grab(flip(d, axes)),
        },
    ];
    let mut expected = vec![Vec3::ZERO; original.len()];
    field::displace_linear(&t, &brushes, &original, &mut expected).unwrap();
    let worst = p
        .iter()
        .zip(&expected)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max);
    assert!(worst < 1e-6, "{worst}");
    let moved_far = p
        .iter()
        .zip(&original)
        .skip(65_536)
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        moved_far > 1000,
        "the pieces after the first moved: {moved_far}"
    );
    assert_eq!(asymmetric(p, &map, axes), 0);
    assert!(session.undo());
    assert_eq!(session.document.geometry.sets[0].positions, original);
}

/// Every partner of `pairing` under `flips` flips, for `n` vertices.
fn partners_of(pairing: &Pairing, flips: usize, n: usize) -> Vec<Option<u32>> {
    (0..flips)
        .flat_map(|g| (0..n as u32).map(move |v| pairing.partner(g, v)))
        .collect()
}

/// The window's press: on a session that has not found the mirror partners, it begins nothing
/// and leaves their search to a worker; once they have landed, the stroke it begins pairs by
/// the partners found on the caller's thread, and ends bit for bit as a stroke that found
/// them there (what the headless paths still do).
#[test]
fn mirror_partners_found_on_a_worker_serve_a_stroke_as_those_found_here() {
    // nearly symmetric: some pairs exact, some only close, and the far side unpaired
    let text = symmetric_obj(8, Some((7, 2e-4)));
    let symmetry = Symmetry {
        axes: [true, true, false],
        center: MirrorCenter::Origin,
    };
    let t = tool(BrushKind::Grab, Integrator::Linear, 0.4, symmetry);
    let mut background = Session::new(load(text.clone()));
    let mut here = Session::new(load(text));
    let at = background.document.geometry.world_positions[17];
    assert_eq!(
        background.begin_paired_tool_stroke(at, Some(0), t.clone(), &[]),
        Ok(Began::FindingPartners)
    );
    assert!(background.stroke().is_none(), "the press began nothing");
    assert!(background.is_finding_partners());
    background.wait_for_partners();
    assert!(!background.is_finding_partners());
    let g = &background.document.geometry;
    let original = g.sets[0].original.to_vec();
    let flips = symmetry::frame_flips(g, &symmetry, g.instances[0].world_from_local);
    let expected = Pairing::build(&original, &flips);
    let Mirroring::Found(found) = background.find_partners(&symmetry, 0) else {
        panic!("the partners landed");
    };
    assert_eq!(found.len(), 1);
    assert_eq!(
        partners_of(&found[0], 3, original.len()),
        partners_of(&expected, 3, original.len())
    );
    assert!(expected.unpaired() > 0, "the noise leaves some unpaired");
    assert_eq!(found[0].unpaired(), expected.unpaired());
    assert_eq!(
        background.begin_paired_tool_stroke(at, Some(0), t.clone(), &[]),
        Ok(Began::Stroke)
    );
    here.begin_tool_stroke(at, Some(0), t, &[]).unwrap();
    for session in [&mut background, &mut here] {
        for k in 1..=3 {
            let d = Vec3::new(0.05, 0.1, -0.02) * k as f32;
            session.drag_load(Load::Grab(d)).unwrap();
        }
    }
    let (a, b) = (background.end_stroke().unwrap(), here.end_stroke().unwrap());
    assert_eq!(a.unpaired, Some(expected.unpaired()));
    assert_eq!(a.unpaired, b.unpaired);
    let bits = |s: &Session| -> Vec<[u32; 3]> {
        s.document.geometry.sets[0]
            .positions
            .iter()
            .map(|p| p.to_array().map(f32::to_bits))
            .collect()
    };
    assert_eq!(bits(&background), bits(&here));
    assert_ne!(
        bits(&background),
        original
            .iter()
            .map(|p| p.to_array().map(f32::to_bits))
            .collect::<Vec<_>>(),
        "the stroke moved the mesh"
    );
}

/// A topology change while the partners are searched for lets the search go: what lands is
/// the pairing of the new vertices, searched for again.
#[test]
fn a_topology_change_drops_the_partners_being_found() {
    let mut session = Session::new(load(symmetric_obj(4, None)));
    let symmetry = Symmetry {
        axes: [true, false, false],
        center: MirrorCenter::Origin,
    };
    let before = session.document.geometry.sets[0].original.len();
    let epoch = session.partners_epoch();
    assert!(matches!(
        session.find_partners(&symmetry, 0),
        Mirroring::Finding
    ));
    session.subdivide(1).unwrap();
    assert!(!session.is_finding_partners(), "the search was let go");
    assert!(session.partners_epoch() > epoch);
    assert!(matches!(
        session.find_partners(&symmetry, 0),
        Mirroring::Finding
    ));
    session.wait_for_partners();
    let Mirroring::Found(found) = session.find_partners(&symmetry, 0) else {
        panic!("the partners landed");
    };
    let g = &session.document.geometry;
    let original = g.sets[0].original.to_vec();
    assert!(original.len() > before);
    let flips = symmetry::frame_flips(g, &symmetry, g.instances[0].world_from_local);
    let expected = Pairing::build(&original, &flips);
    assert_eq!(
        partners_of(&found[0], 1, original.len()),
        partners_of(&expected, 1, original.len())
    );
    // the new vertices have partners: not a pairing of the old ones
    assert!((before..original.len()).any(|v| found[0].partner(0, v as u32).is_some()));
}
