//! The grab integrated as a flow ([`GrabFlow`]): volume, the grabbed point, RK4 convergence,
//! the small-drag limit, the `f32` passes against the `f64` reference, and the passes' twins.

use glam::{DVec3, Vec3};
use kelvinlets::{BrushShape, Falloff, GrabBrush, GrabFlow, Material, substeps_for};
use proptest::prelude::*;

fn sharp(sharpness: f64, locality: f64) -> Falloff {
    Falloff::Sharp {
        sharpness,
        locality,
    }
}

/// A closed UV sphere of radius 1: `rings` latitude bands and `segments` longitudes, two poles,
/// triangles wound outwards.
fn uv_sphere(rings: usize, segments: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    use std::f64::consts::PI;
    let mut points = vec![Vec3::Z];
    for i in 1..rings {
        let theta = PI * i as f64 / rings as f64;
        for j in 0..segments {
            let phi = 2.0 * PI * j as f64 / segments as f64;
            let p = DVec3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            );
            points.push(p.as_vec3());
        }
    }
    points.push(-Vec3::Z);
    let south = points.len() as u32 - 1;
    let at = |i: usize, j: usize| (1 + (i - 1) * segments + j % segments) as u32;
    let mut triangles = Vec::new();
    for j in 0..segments {
        triangles.push([0, at(1, j), at(1, j + 1)]);
        triangles.push([south, at(rings - 1, j + 1), at(rings - 1, j)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    (points, triangles)
}

/// Enclosed volume by the divergence theorem, in `f64`: Σ a·(b × c)/6.
fn volume(points: &[Vec3], triangles: &[[u32; 3]]) -> f64 {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| points[i as usize].as_dvec3());
            a.dot(b.cross(c))
        })
        .sum::<f64>()
        / 6.0
}

fn max_distance(a: &[Vec3], b: &[Vec3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p.as_dvec3() - q.as_dvec3()).length())
        .fold(0.0, f64::max)
}

fn bits(v: &[Vec3]) -> Vec<[u32; 3]> {
    v.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
}

/// The sphere of the volume tests (192 × 192), the grabbed vertex (on the equator) and the
/// tangential drag d = 4ε·ŷ with ε = 0.3, ν = ½.
struct Drag {
    points: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    grabbed: usize,
    from: Vec3,
    d: Vec3,
}

const EPS: f64 = 0.3;

fn drag() -> Drag {
    let (points, triangles) = uv_sphere(192, 192);
    // ring 96 (the equator), longitude 0: the vertex nearest (1, 0, 0)
    let grabbed = 1 + 95 * 192;
    let from = points[grabbed];
    assert!((from - Vec3::X).length() < 1e-6);
    Drag {
        points,
        triangles,
        grabbed,
        from,
        d: Vec3::new(0.0, 4.0 * EPS as f32, 0.0),
    }
}

fn incompressible(falloff: Falloff) -> BrushShape {
    BrushShape::new(EPS, Material::with_poisson_ratio(0.5).unwrap(), falloff).unwrap()
}

/// ν = ½ makes the field divergence-free, so the flow preserves volume exactly; the single
/// linear step x + K̂(x − c)·d does not (det(I + ∇u) = 1 + O(|∇u|²)). On a 192 × 192 UV sphere
/// of radius 1 with ε = 0.3 and a tangential drag of 4ε (17 sub-steps), measured:
///
/// | kernel                  | linear step | flow (RK4)  |
/// |-------------------------|-------------|-------------|
/// | Kelvinlet (s 0, ℓ 0)    | 2.383%      | 0.00086%    |
/// | Laplacian (s 0, ℓ 1)    | 0.606%      | 0.00080%    |
///
/// (an independent RK4 measured 2.4% and 0.6% for the linear step, under 0.002% integrated).
/// The flow must stay under 0.01%, the linear step over 0.5%.
#[test]
fn the_flow_preserves_volume_where_the_linear_step_does_not() {
    let drag = drag();
    let v0 = volume(&drag.points, &drag.triangles);
    // the inscribed polyhedron: 2.5e-4 under the ball's 4π/3
    assert!(
        (v0 / (4.0 / 3.0 * std::f64::consts::PI) - 1.0).abs() < 1e-3,
        "{v0}"
    );
    for (name, falloff) in [
        ("kelvinlet", sharp(0.0, 0.0)),
        ("laplacian", sharp(0.0, 1.0)),
    ] {
        let shape = incompressible(falloff);
        let mut out = vec![Vec3::ZERO; drag.points.len()];
        let linear = GrabBrush::new(shape.clone(), drag.from, drag.d).unwrap();
        linear.deform_par(&drag.points, &mut out).unwrap();
        let v_linear = volume(&out, &drag.triangles);
        let flow = GrabFlow::new(shape, drag.from, drag.from + drag.d).unwrap();
        flow.deform_par(&drag.points, &mut out).unwrap();
        let v_flow = volume(&out, &drag.triangles);
        let (dl, df) = ((v_linear / v0 - 1.0).abs(), (v_flow / v0 - 1.0).abs());
        eprintln!(
            "{name}: n = {}, volume change linear {:.4}%, flow {:.6}%",
            flow.substeps(),
            dl * 100.0,
            df * 100.0
        );
        assert!(df < 1e-4, "{name}: the flow changed the volume by {df}");
        assert!(
            dl > 5e-3,
            "{name}: the linear step changed the volume by only {dl}"
        );
    }
}

/// The grabbed vertex rides on the centre and ends at c₀ + d (within 1e-4·|d|), for every kind
/// of falloff.
#[test]
fn the_grabbed_vertex_ends_under_the_cursor() {
    let drag = drag();
    for falloff in [
        sharp(0.0, 0.0),
        sharp(0.0, 1.0),
        sharp(0.5, 1.5),
        sharp(1.0, 2.0),
        Falloff::TriScale,
    ] {
        let flow = GrabFlow::new(incompressible(falloff), drag.from, drag.from + drag.d).unwrap();
        let mut out = vec![Vec3::ZERO; drag.points.len()];
        flow.deform(&drag.points, &mut out).unwrap();
        let miss = (out[drag.grabbed] - (drag.from + drag.d)).length();
        eprintln!(
            "{falloff:?}: grabbed vertex off by {:.2e}·|d|",
            miss / drag.d.length()
        );
        assert!(miss <= 1e-4 * drag.d.length(), "{falloff:?}: {miss}");
        let miss64 = (flow.deform_f64(drag.from.as_dvec3()) - (drag.from + drag.d).as_dvec3())
            .length()
            / drag.d.length() as f64;
        assert!(miss64 < 1e-9, "{falloff:?}: f64 {miss64}");
    }
}

/// RK4 converges: with twice the sub-steps no vertex moves by more than 1e-4·|d| (`f32`
/// passes), and in `f64` the change falls by about 2⁴ = 16 per halving of the sub-step.
/// Measured on the sphere drag (n = 17): n → 2n moves no vertex by more than 6.0e-7·|d|
/// (Kelvinlet), 1.3e-5·|d| (Laplacian), 5.9e-5·|d| (blended s 0.5, ℓ 1.5); the f64 change
/// falls by 19, 24 and 27 from n/2 → n to n → 2n.
#[test]
fn halving_the_substep_changes_nothing_visible() {
    let drag = drag();
    for falloff in [sharp(0.0, 0.0), sharp(0.0, 1.0), sharp(0.5, 1.5)] {
        let flow = GrabFlow::new(incompressible(falloff), drag.from, drag.from + drag.d).unwrap();
        let n = flow.substeps();
        assert_eq!(n, substeps_for(EPS, drag.d.as_dvec3().length()));
        let mut coarse = vec![Vec3::ZERO; drag.points.len()];
        let mut fine = vec![Vec3::ZERO; drag.points.len()];
        flow.deform_par(&drag.points, &mut coarse).unwrap();
        let finer = flow.clone().with_substeps(2 * n).unwrap();
        finer.deform_par(&drag.points, &mut fine).unwrap();
        let change = max_distance(&coarse, &fine) / drag.d.length() as f64;
        // f64: the change between n, 2n and 4n near the grabbed point (where the field bends
        // the most), on every 7th vertex
        let near: Vec<DVec3> = drag
            .points
            .iter()
            .step_by(7)
            .map(|p| p.as_dvec3())
            .filter(|p| (*p - drag.from.as_dvec3()).length() < 6.0 * EPS)
            .collect();
        let at = |k: usize| {
            let f = flow.clone().with_substeps(k).unwrap();
            near.iter().map(|&p| f.deform_f64(p)).collect::<Vec<_>>()
        };
        let (a, b, c) = (at(n / 2), at(n), at(2 * n));
        let diff = |x: &[DVec3], y: &[DVec3]| {
            x.iter()
                .zip(y)
                .map(|(p, q)| (*p - *q).length())
                .fold(0.0, f64::max)
        };
        let (d1, d2) = (diff(&a, &b), diff(&b, &c));
        eprintln!(
            "{falloff:?}: n = {n}: f32 change n→2n {change:.2e}·|d|; f64 n/2→n {:.2e}·|d|, \
             n→2n {:.2e}·|d|, ratio {:.1}",
            d1 / drag.d.length() as f64,
            d2 / drag.d.length() as f64,
            d1 / d2
        );
        assert!(change <= 1e-4, "{falloff:?}: {change}");
        // 16 asymptotically; more where n/2 sub-steps are not yet in the asymptotic range
        assert!(d1 / d2 > 10.0, "{falloff:?}: order {}", d1 / d2);
    }
}

/// For |d| ≪ ε the flow and the linear step agree to second order: their difference is
/// ½(∇u)·u + O(|d|³) ≤ C·|d|²/ε, so it falls by 4 when d is halved. Measured in `f64` over a
/// cloud around the centre, |d| = 0.01ε: C = 0.060 (Kelvinlet) to 0.274 (cusped Laplacian),
/// ratios 3.99 to 4.01; asserted C < 0.5 and a ratio in [3.8, 4.2].
#[test]
fn small_drags_agree_with_the_linear_step_to_second_order() {
    let eps = 0.7;
    let material = Material::default();
    let center = Vec3::new(0.2, -0.1, 0.3);
    let dir = Vec3::new(0.3, 0.8, -0.5).normalize();
    let cloud: Vec<DVec3> = kelvinlets::workload::point_cloud(2_000)
        .into_iter()
        .map(|p| (center + p * (3.0 * eps as f32)).as_dvec3())
        .collect();
    for falloff in [
        sharp(0.0, 0.0),
        sharp(0.0, 1.0),
        sharp(0.5, 1.5),
        sharp(1.0, 1.0),
        Falloff::BiScale,
    ] {
        let shape = BrushShape::new(eps, material, falloff).unwrap();
        let worst = |size: f64| {
            let d = dir * size as f32;
            let flow = GrabFlow::new(shape.clone(), center, center + d).unwrap();
            assert_eq!(flow.substeps(), 1);
            let linear = GrabBrush::new(shape.clone(), center, d).unwrap();
            cloud
                .iter()
                .map(|&p| (flow.deform_f64(p) - (p + linear.displacement_at_f64(p))).length())
                .fold(0.0, f64::max)
        };
        let (big, small) = (1e-2 * eps, 0.5e-2 * eps);
        let (e_big, e_small) = (worst(big), worst(small));
        let ratio = e_big / e_small;
        let c = e_big * eps / (big * big);
        eprintln!(
            "{falloff:?}: |flow − linear| ≤ {c:.3}·|d|²/ε, halving d divides it by {ratio:.3}"
        );
        assert!((3.8..4.2).contains(&ratio), "{falloff:?}: ratio {ratio}");
        assert!(c < 0.5, "{falloff:?}: C = {c}");
        assert!(c > 1e-2, "{falloff:?}: suspiciously linear (C = {c})");
    }
}

/// The `f32` passes stay within 1e-6·(|d| + 1) of the `f64` reference on the sphere drag (|x| =
/// 1, 17 sub-steps), for each kind of falloff; measured at most 3.1e-7.
#[test]
fn f32_passes_agree_with_the_f64_reference() {
    let drag = drag();
    for falloff in [
        sharp(0.0, 0.0),
        sharp(0.0, 1.0),
        sharp(0.5, 1.5),
        sharp(1.0, 2.0),
        sharp(0.3, 0.7),
        Falloff::TriScale,
    ] {
        let flow = GrabFlow::new(incompressible(falloff), drag.from, drag.from + drag.d).unwrap();
        let mut out = vec![Vec3::ZERO; drag.points.len()];
        flow.deform(&drag.points, &mut out).unwrap();
        let mut worst: f64 = 0.0;
        for (i, &p) in drag.points.iter().enumerate().step_by(5) {
            let e = (out[i].as_dvec3() - flow.deform_f64(p.as_dvec3())).length();
            worst = worst.max(e / (drag.d.length() as f64 + 1.0));
        }
        eprintln!("{falloff:?}: f32 vs f64 {worst:.2e}·(|d| + 1)");
        assert!(worst < 1e-6, "{falloff:?}: {worst}");
    }
}

fn cloud(n: usize) -> Vec<Vec3> {
    (0..n)
        .map(|i| {
            let t = i as f32;
            Vec3::new(
                (t * 0.618_034).fract(),
                (t * 0.414_213_5).fract(),
                (t * 0.732_050_8).fract(),
            ) * 4.0
                - 2.0
        })
        .collect()
}

/// Sequential and parallel, dense and sparse: the same bits on every listed point, the others
/// untouched; with one sub-step and with many.
#[test]
fn sequential_parallel_and_sparse_passes_agree_bit_for_bit() {
    let rest = cloud(40_000);
    let indices: Vec<u32> = (0..rest.len() as u32).filter(|i| i % 3 != 1).collect();
    for falloff in [
        sharp(0.0, 0.0),
        sharp(0.5, 1.5),
        sharp(1.0, 2.0),
        Falloff::TriScale,
    ] {
        let shape = BrushShape::new(0.4, Material::default(), falloff).unwrap();
        let (from, to) = (Vec3::new(0.1, 0.2, -0.3), Vec3::new(0.6, -0.2, 0.5));
        let auto = GrabFlow::new(shape, from, to).unwrap();
        assert!(auto.substeps() > 1);
        for flow in [auto.clone(), auto.clone().with_substeps(1).unwrap()] {
            let mut seq = vec![Vec3::ZERO; rest.len()];
            let mut par = vec![Vec3::ONE; rest.len()];
            flow.deform(&rest, &mut seq).unwrap();
            flow.deform_par(&rest, &mut par).unwrap();
            assert_eq!(bits(&seq), bits(&par), "{falloff:?}");
            assert!(seq != rest);
            let mut sparse_seq = rest.clone();
            let mut sparse_par = rest.clone();
            flow.deform_sparse(&rest, &indices, &mut sparse_seq)
                .unwrap();
            flow.deform_sparse_par(&rest, &indices, &mut sparse_par)
                .unwrap();
            let expect: Vec<Vec3> = (0..rest.len())
                .map(|i| if i % 3 != 1 { seq[i] } else { rest[i] })
                .collect();
            assert_eq!(bits(&sparse_seq), bits(&expect), "{falloff:?}");
            assert_eq!(bits(&sparse_par), bits(&expect), "{falloff:?}");
        }
    }
}

/// from == to moves nothing, bit for bit (negative zeros and all), on every pass.
#[test]
fn a_still_flow_is_an_exact_no_op() {
    let mut rest = cloud(1_000);
    rest[3] = Vec3::new(-0.0, 0.0, -0.0);
    rest[4] = Vec3::new(0.1, -0.0, 1e-40);
    let shape = BrushShape::new(0.4, Material::default(), sharp(0.5, 1.5)).unwrap();
    let c = Vec3::new(0.1, -0.0, 0.2);
    for flow in [
        GrabFlow::new(shape.clone(), c, c).unwrap(),
        GrabFlow::new(shape, c, c)
            .unwrap()
            .with_substeps(5)
            .unwrap(),
    ] {
        let mut out = vec![Vec3::NAN; rest.len()];
        flow.deform(&rest, &mut out).unwrap();
        assert_eq!(bits(&out), bits(&rest));
        let mut out = vec![Vec3::NAN; rest.len()];
        flow.deform_par(&rest, &mut out).unwrap();
        assert_eq!(bits(&out), bits(&rest));
        let all: Vec<u32> = (0..rest.len() as u32).collect();
        let mut out = vec![Vec3::NAN; rest.len()];
        flow.deform_sparse(&rest, &all, &mut out).unwrap();
        assert_eq!(bits(&out), bits(&rest));
        let mut out = vec![Vec3::NAN; rest.len()];
        flow.deform_sparse_par(&rest, &all, &mut out).unwrap();
        assert_eq!(bits(&out), bits(&rest));
        let p = DVec3::new(-0.0, 1.0, 2.0);
        assert_eq!(
            flow.deform_f64(p).to_array().map(f64::to_bits),
            p.to_array().map(f64::to_bits)
        );
    }
}

/// The flow of a cusped kernel holds only the point exactly at its tip. On the drag's axis,
/// behind the centre at distance s, the field is P(s)·ċ (P the normalised profile), so
/// ds/dD = 1 − P(s) ≈ λ·s/ε with λ = −ε·P′(0⁺) > 0 at a cusp: an offset grows like e^(λ·D/ε)
/// while it is small, and the point is eventually left behind (a smooth kernel has P′(0) = 0:
/// no such growth). Checked in `f64` against that expectation, with λ from the profile.
#[test]
fn a_cusp_leaves_behind_what_is_not_exactly_at_its_tip() {
    let eps = 0.5;
    for (falloff, smooth) in [
        (sharp(1.0, 0.0), false),
        (sharp(1.0, 1.0), false),
        (sharp(1.0, 2.0), false),
        (sharp(0.5, 1.5), false),
        (sharp(0.0, 1.0), true),
    ] {
        let shape = BrushShape::new(eps, Material::default(), falloff).unwrap();
        let h = 1e-7 * eps;
        let lambda = -eps * (shape.profile(h) - 1.0) / h;
        let (from, travel) = (DVec3::new(0.1, 0.2, 0.3), 3.0 * eps);
        let flow = GrabFlow::new(shape, from.as_vec3(), (from + DVec3::X * travel).as_vec3())
            .unwrap()
            .with_substeps(400)
            .unwrap();
        let s0 = 1e-9 * eps;
        let end = flow.deform_f64(from.as_vec3().as_dvec3() - DVec3::X * s0);
        let behind = flow.to().as_dvec3().x - end.x;
        let growth = behind / s0;
        eprintln!(
            "{falloff:?}: λ = {lambda:.3}; an offset of 1e-9·ε grows ×{growth:.4e} over 3ε \
             (e^(3λ) = {:.4e})",
            (3.0 * lambda).exp()
        );
        if smooth {
            assert!(
                lambda.abs() < 1e-5 && (growth - 1.0).abs() < 1e-3,
                "{falloff:?}"
            );
        } else {
            assert!(lambda > 0.5, "{falloff:?}: λ = {lambda}");
            let expect = (3.0 * lambda).exp();
            assert!(
                (growth / expect - 1.0).abs() < 1e-2,
                "{falloff:?}: {growth} vs {expect}"
            );
        }
    }
}

#[test]
fn flows_refuse_bad_parameters_and_slices() {
    let shape = BrushShape::new(0.4, Material::default(), Falloff::default()).unwrap();
    assert!(GrabFlow::new(shape.clone(), Vec3::NAN, Vec3::ZERO).is_err());
    assert!(GrabFlow::new(shape.clone(), Vec3::ZERO, Vec3::INFINITY).is_err());
    let huge = Vec3::splat(3e38);
    assert!(GrabFlow::new(shape.clone(), -huge, huge).is_err());
    let flow = GrabFlow::new(shape.clone(), Vec3::ZERO, Vec3::X).unwrap();
    assert_eq!(flow.substeps(), 10);
    assert_eq!(flow.from(), Vec3::ZERO);
    assert_eq!(flow.to(), Vec3::X);
    assert_eq!(flow.shape().eps(), 0.4);
    assert!(flow.clone().with_substeps(0).is_err());
    assert_eq!(flow.clone().with_substeps(3).unwrap().substeps(), 3);
    let rest = cloud(10);
    let mut short = vec![Vec3::ZERO; 9];
    assert!(flow.deform(&rest, &mut short).is_err());
    assert!(flow.deform_par(&rest, &mut short).is_err());
    let mut out = rest.clone();
    assert!(flow.deform_sparse(&rest, &[1, 1], &mut out).is_err());
    assert!(flow.deform_sparse_par(&rest, &[2, 10], &mut out).is_err());
    let still = GrabFlow::new(shape, Vec3::X, Vec3::X).unwrap();
    assert!(still.deform(&rest, &mut short).is_err());
    assert!(still.deform_sparse(&rest, &[3, 2], &mut out).is_err());
    assert_eq!(out, rest);
}

fn falloff() -> impl Strategy<Value = Falloff> {
    prop_oneof![
        4 => (0.0..=1.0f64, 0.0..=2.0f64).prop_map(|(s, l)| sharp(s, l)),
        1 => Just(Falloff::BiScale),
        1 => Just(Falloff::TriScale),
    ]
}

fn vec3(range: f32) -> impl Strategy<Value = Vec3> {
    (-range..range, -range..range, -range..range).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn shape() -> impl Strategy<Value = BrushShape> {
    (0.1..2.0f64, 0.0..=0.5f64, falloff()).prop_map(|(eps, nu, falloff)| {
        BrushShape::new(eps, Material::with_poisson_ratio(nu).unwrap(), falloff).unwrap()
    })
}

fn smooth_shape() -> impl Strategy<Value = BrushShape> {
    let falloff = prop_oneof![
        4 => (0.0..=2.0f64).prop_map(|l| sharp(0.0, l)),
        1 => Just(Falloff::BiScale),
        1 => Just(Falloff::TriScale),
    ];
    (0.1..2.0f64, 0.0..=0.5f64, falloff).prop_map(|(eps, nu, falloff)| {
        BrushShape::new(eps, Material::with_poisson_ratio(nu).unwrap(), falloff).unwrap()
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Two flows from→mid→to, n sub-steps each, are the flow from→to in 2n sub-steps: the same
    /// RK4 stages at the same centres (f64, up to rounding and the f32 midpoint).
    #[test]
    fn a_segment_split_in_two_is_the_same_flow(shape in shape(), from in vec3(2.0), d in vec3(2.0), n in 1usize..6, p in vec3(3.0)) {
        let to = from + d;
        let mid = from + 0.5 * d;
        let first = GrabFlow::new(shape.clone(), from, mid).unwrap().with_substeps(n).unwrap();
        let second = GrabFlow::new(shape.clone(), mid, to).unwrap().with_substeps(n).unwrap();
        let whole = GrabFlow::new(shape, from, to).unwrap().with_substeps(2 * n).unwrap();
        let p = p.as_dvec3();
        let a = second.deform_f64(first.deform_f64(p));
        let b = whole.deform_f64(p);
        prop_assert!((a - b).length() <= 1e-5 * (1.0 + d.length() as f64), "{a} {b}");
    }

    /// The grabbed point ends at `to`, and the `f32` passes follow the `f64` reference, for the
    /// smooth falloffs (sharpness 0, the multi-scale presets) and drags up to 6ε. Not for the
    /// cusped ones: there any offset from the centre, rounding included, grows like e^(λ·|d|/ε)
    /// (see `a_cusp_leaves_behind_what_is_not_exactly_at_its_tip`).
    #[test]
    fn centre_rides_and_f32_follows_f64(shape in smooth_shape(), from in vec3(3.0), dir in vec3(1.0), len in 0.0..6.0f32, points in prop::collection::vec(vec3(4.0), 1..64)) {
        prop_assume!(dir.length() > 1e-3);
        let d = dir.normalize() * len * shape.eps() as f32;
        let to = from + d;
        let flow = GrabFlow::new(shape, from, to).unwrap();
        let mut rest = points;
        rest.push(from);
        let mut out = vec![Vec3::ZERO; rest.len()];
        flow.deform(&rest, &mut out).unwrap();
        let tol = 1e-6 * flow.substeps() as f64 * (1.0 + d.length() as f64 + 4.0);
        let miss = (out[rest.len() - 1] - to).length() as f64;
        prop_assert!(miss <= tol, "centre {miss} (n {})", flow.substeps());
        for (o, p) in out.iter().zip(&rest) {
            let e = (o.as_dvec3() - flow.deform_f64(p.as_dvec3())).length();
            prop_assert!(e <= tol, "{e} at {p} (n {})", flow.substeps());
        }
    }
}
