//! Strokes integrated as a flow, several brushes at once, and pins, on real meshes.

use crate::fixtures::fixture;
use glam::{DVec3, Vec3};
use kelvin_sculpt::document::Document;
use kelvin_sculpt::document::field::{self, Integrator, Load, Placed, Segment, Tool};
use kelvin_sculpt::document::session::Session;
use kelvin_sculpt::document::stroke::{CULL_TOLERANCE, Stroke};
use kelvinlets::{BrushShape, Falloff, GrabBrush, Material};

fn spot() -> Document {
    Document::open(&fixture("spot/spot_quadrangulated.obj"), &mut |_| {}).unwrap()
}

fn tool(eps: f64, integrator: Integrator) -> Tool {
    tool_of(eps, 1.0, integrator)
}

fn tool_of(eps: f64, locality: f64, integrator: Integrator) -> Tool {
    let shape = BrushShape::new(
        eps,
        Material::new(1.0, 0.45).unwrap(),
        Falloff::Sharp {
            sharpness: 0.0,
            locality,
        },
    )
    .unwrap();
    let mut tool = Tool::grab(shape);
    tool.integrator = integrator;
    tool
}

fn bits(v: &[Vec3]) -> Vec<[u32; 3]> {
    v.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
}

/// A drag along a curved path, in `frames` updates, of total length about `eps`·`reach`.
fn curved_path(eps: f32, reach: f32, frames: usize) -> Vec<Vec3> {
    (1..=frames)
        .map(|k| {
            let t = k as f32 / frames as f32;
            Vec3::new(t, 0.6 * (t * 3.0).sin(), 0.2 * t) * (eps * reach)
        })
        .collect()
}

/// The grabbed point rides on the path (K̂(0) = I), the preview is exactly what the end keeps
/// for the vertices it had from the start, and a drag of several ε reaches vertices beyond the
/// start's radius (the preview grows along the path).
#[test]
fn a_flow_follows_the_path_and_its_preview_is_what_the_end_keeps() {
    let mut doc = spot();
    let g = &mut doc.geometry;
    // a bi-Laplacian: local enough that its preview's ball is a small part of the mesh
    let eps = 0.05;
    let v = 100;
    let center = g.world_positions[v];
    let t = tool_of(eps, 2.0, Integrator::Rk4);
    let radius = t.influence_radius(CULL_TOLERANCE).unwrap() as f32;
    let mut stroke = Stroke::start(g, t, vec![center], Some(0), Vec::new()).unwrap();
    let at_start = stroke.num_affected();
    let before = g.world_positions.to_vec();
    let path = curved_path(eps as f32, 4.0, 12);
    for &d in &path {
        stroke.update(g, d).unwrap();
        let moved = g.world_positions[v] - center;
        assert!(
            (moved - d).length() <= 1e-4 * d.length(),
            "the grabbed vertex is {moved}, the path {d}"
        );
    }
    assert!(stroke.generation() > 0, "a drag of 4ε grows the preview");
    assert!(stroke.num_affected() > at_start);
    let end = *path.last().unwrap();
    // vertices the start's ball did not hold, moved by the preview near the path's end
    let beyond = (0..before.len())
        .filter(|&i| before[i].distance(center) > radius && before[i] != g.world_positions[i])
        .count();
    assert!(
        beyond > 0,
        "the preview moved nothing beyond its starting radius"
    );
    let preview = g.world_positions.to_vec();
    let (step, _) = stroke.finish(g);
    assert!(!step.deltas.is_empty());
    let d = g.world_positions[v] - center;
    assert!((d - end).length() <= 1e-4 * end.length(), "{d} vs {end}");
    let r0 = radius * 0.999;
    let kept = (0..before.len())
        .filter(|&i| before[i].distance(center) <= r0)
        .filter(|&i| bits(&[preview[i]]) != bits(&[g.world_positions[i]]))
        .count();
    assert_eq!(kept, 0, "the end replays the preview's flow bit for bit");
}

/// One RK4 run of the superposed flow (the generic path: the closed forms summed at every
/// stage) on a single brush agrees with its linear step for a drag much smaller than ε, to
/// O(|d|²/ε), and converges as the sub-steps halve.
#[test]
fn the_superposed_flow_is_rk4_of_the_summed_field() {
    let doc = spot();
    let rest = doc.geometry.world_positions.to_vec();
    let eps = 0.1f32;
    let c = rest[200];
    let t = tool(eps as f64, Integrator::Rk4);
    let far = c + Vec3::new(10.0, 0.0, 0.0); // a second brush far away: it adds O(1/r) only
    for (scale, bound) in [(0.01f32, 1.0f32), (0.02, 1.0)] {
        let d = Vec3::new(0.0, eps, 0.0) * scale;
        let segs = [
            Segment {
                center: c,
                from: Load::Grab(Vec3::ZERO),
                to: Load::Grab(d),
            },
            Segment {
                center: far,
                from: Load::Grab(Vec3::ZERO),
                to: Load::Grab(Vec3::ZERO),
            },
        ];
        let mut flowed = rest.clone();
        field::flow(&t, &segs, &mut flowed).unwrap();
        let mut linear = vec![Vec3::ZERO; rest.len()];
        field::displace_linear(
            &t,
            &[Placed {
                center: c,
                load: Load::Grab(d),
            }],
            &rest,
            &mut linear,
        )
        .unwrap();
        let worst = flowed
            .iter()
            .zip(&linear)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f32::max);
        // the flow's first-order term is the linear step; what is left is |d|²/ε times the
        // field's gradient, of order one (plus f32 rounding of the coordinates)
        assert!(
            worst <= bound * d.length_squared() / eps + 4e-7,
            "|flow − linear| = {worst} for |d| = {}",
            d.length()
        );
    }
    // two brushes acting at once: halving the sub-steps changes nothing visible
    let d = Vec3::new(0.0, 2.0 * eps, 0.0);
    let segs = [
        Segment {
            center: c,
            from: Load::Grab(Vec3::ZERO),
            to: Load::Grab(d),
        },
        Segment {
            center: c + Vec3::new(eps, 0.0, 0.0),
            from: Load::Grab(Vec3::ZERO),
            to: Load::Grab(-d),
        },
    ];
    let run = |steps: usize| {
        let mut p = rest.clone();
        field::flow(&t.clone().with_steps(Some(steps)), &segs, &mut p).unwrap();
        p
    };
    let (coarse, fine) = (run(8), run(16));
    let worst = coarse
        .iter()
        .zip(fine.iter())
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max);
    assert!(worst <= 1e-4 * d.length(), "RK4 changed by {worst}");
}

/// Two brushes at once are one field: the sum of their closed forms (checked in f64), not one
/// after the other.
#[test]
fn brushes_together_superpose_their_fields() {
    let doc = spot();
    let rest = doc.geometry.world_positions.to_vec();
    let t = tool(0.1, Integrator::Linear);
    let brushes = [
        Placed {
            center: rest[10],
            load: Load::Grab(Vec3::new(0.0, 0.05, 0.0)),
        },
        // close enough that each brush sees the other's motion
        Placed {
            center: rest[10] + Vec3::new(0.05, 0.0, 0.0),
            load: Load::Grab(Vec3::new(0.03, 0.0, -0.02)),
        },
    ];
    let mut out = vec![Vec3::ZERO; rest.len()];
    field::displace_linear(&t, &brushes, &rest, &mut out).unwrap();
    let grabs: Vec<GrabBrush> = brushes
        .iter()
        .map(|b| {
            let Load::Grab(d) = b.load else {
                unreachable!()
            };
            GrabBrush::new(t.grab.clone(), b.center, d).unwrap()
        })
        .collect();
    let mut worst = 0.0f64;
    for (p, o) in rest.iter().zip(&out) {
        let expected: DVec3 = p.as_dvec3()
            + grabs
                .iter()
                .map(|g| g.displacement_at_f64(p.as_dvec3()))
                .sum::<DVec3>();
        worst = worst.max((o.as_dvec3() - expected).length());
    }
    assert!(worst < 1e-6, "superposition off by {worst}");
    // one after the other is a different thing: the second brush sees the first's result
    let mut seq = vec![Vec3::ZERO; rest.len()];
    let mut tmp = vec![Vec3::ZERO; rest.len()];
    field::displace_linear(&t, &brushes[..1], &rest, &mut tmp).unwrap();
    field::displace_linear(&t, &brushes[1..], &tmp, &mut seq).unwrap();
    assert!(seq.iter().zip(&out).any(|(a, b)| a.distance(*b) > 1e-5));
}

/// A drag on pins moves every pinned point by the superposed field, and the pins ride along.
#[test]
fn pins_move_together_and_are_carried() {
    let doc = spot();
    let rest = doc.geometry.world_positions.to_vec();
    let mut session = Session::new(doc);
    let pins = [rest[500], rest[1500], rest[2500]];
    let t = tool(0.1, Integrator::Linear);
    session
        .begin_tool_stroke(pins[1], Some(0), t.clone(), &pins)
        .unwrap();
    let d = Vec3::new(0.0, 0.04, 0.01);
    session.drag(d).unwrap();
    let end = session.end_stroke().unwrap();
    assert_eq!(end.carried.len(), 3);
    let grabs: Vec<GrabBrush> = pins
        .iter()
        .map(|&c| GrabBrush::new(t.grab.clone(), c, d).unwrap())
        .collect();
    for (k, (&pin, &carried)) in pins.iter().zip(&end.carried).enumerate() {
        let expected = pin.as_dvec3()
            + grabs
                .iter()
                .map(|g| g.displacement_at_f64(pin.as_dvec3()))
                .sum::<DVec3>();
        assert!(
            (carried.as_dvec3() - expected).length() < 1e-6,
            "pin {k}: {carried} vs {expected}"
        );
        // the pinned vertex of the mesh went there too
        let v = [500, 1500, 2500][k];
        let moved = session.document.geometry.world_positions[v];
        assert!(moved.distance(carried) < 1e-6, "pin {k}: vertex {moved}");
        assert!(
            moved.distance(pin + d) < d.length(),
            "moved by about the drag"
        );
    }
}

/// The preview's per-brush cut: two grabs (and a flow of them) evaluated only near each
/// brush differ from the uncut field by less than the preview's tolerance per brush left
/// out, and the points near one brush only get exactly that brush's closed form.
#[test]
fn the_preview_cuts_each_brush_at_its_own_radius() {
    let doc = spot();
    let rest = doc.geometry.world_positions.to_vec();
    let eps = 0.03;
    let t = tool_of(eps, 2.0, Integrator::Linear);
    let radius = t.influence_radius(CULL_TOLERANCE).unwrap() as f32;
    let d = Vec3::new(0.005, 0.01, -0.008);
    let by_x = |a: &&Vec3, b: &&Vec3| a.x.total_cmp(&b.x);
    let brushes = [
        Placed {
            center: *rest.iter().min_by(by_x).unwrap(),
            load: Load::Grab(d),
        },
        Placed {
            center: *rest.iter().max_by(by_x).unwrap(),
            load: Load::Grab(-d),
        },
    ];
    let apart = brushes[0].center.distance(brushes[1].center);
    assert!(apart > 2.0 * radius, "{apart} vs 2 × {radius}");
    let mut full = vec![Vec3::ZERO; rest.len()];
    let mut cut = vec![Vec3::ZERO; rest.len()];
    field::displace_linear(&t, &brushes, &rest, &mut full).unwrap();
    field::displace_linear_near(&t, &brushes, &rest, &mut cut, radius).unwrap();
    let worst = full
        .iter()
        .zip(cut.iter())
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max);
    assert!(worst <= 2e-4 * d.length(), "{worst} vs {}", d.length());
    assert!(worst > 0.0, "the cut leaves the far field out");
    let segments: Vec<Segment> = brushes
        .iter()
        .map(|b| Segment {
            center: b.center,
            from: Load::Grab(Vec3::ZERO),
            to: b.load,
        })
        .collect();
    let mut full = rest.clone();
    let mut cut = rest.clone();
    let t = tool_of(eps, 2.0, Integrator::Rk4);
    field::flow(&t, &segments, &mut full).unwrap();
    field::flow_near(&t, &segments, &mut cut, radius).unwrap();
    let worst = full
        .iter()
        .zip(cut.iter())
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max);
    assert!(worst <= 2e-4 * d.length(), "flow: {worst}");
}
