//! The grab brush: its invariants (proptest) and its passes.

use glam::{DQuat, DVec3, Vec3};
use kelvinlets::{BrushShape, Dimension, Falloff, GrabBrush, Kernel, Material, RadialKernel};
use proptest::prelude::*;

fn falloff() -> impl Strategy<Value = Falloff> {
    prop_oneof![
        8 => (0.0..=1.0f64, 0.0..=2.0f64).prop_map(|(sharpness, locality)| Falloff::Sharp { sharpness, locality }),
        // the corners and the integer localities exactly
        2 => (prop::sample::select(vec![0.0, 1.0]), prop::sample::select(vec![0.0, 1.0, 2.0]))
            .prop_map(|(sharpness, locality)| Falloff::Sharp { sharpness, locality }),
        1 => Just(Falloff::BiScale),
        1 => Just(Falloff::TriScale),
    ]
}

fn vec3(range: f32) -> impl Strategy<Value = Vec3> {
    (-range..range, -range..range, -range..range).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn shape() -> impl Strategy<Value = BrushShape> {
    (0.05..5.0f64, 0.0..=0.5f64, 0.1..10.0f64, falloff()).prop_map(|(eps, nu, mu, falloff)| {
        BrushShape::new(eps, Material::new(mu, nu).unwrap(), falloff).unwrap()
    })
}

fn brush() -> impl Strategy<Value = GrabBrush> {
    (shape(), vec3(10.0), vec3(3.0)).prop_map(|(s, c, d)| GrabBrush::new(s, c, d).unwrap())
}

fn close(a: DVec3, b: DVec3, tol: f64) -> bool {
    (a - b).length() <= tol
}

proptest! {
    #[test]
    fn the_centre_moves_by_exactly_d(brush in brush()) {
        let d = brush.displacement();
        let c = brush.center();
        let u32 = brush.displacement_at(c);
        prop_assert!((u32 - d).length() <= 2e-6 * d.length().max(1e-30), "{u32} vs {d}");
        let u64 = brush.displacement_at_f64(c.as_dvec3());
        prop_assert!(close(u64, d.as_dvec3(), 1e-13 * d.length() as f64));
    }

    #[test]
    fn zero_displacement_moves_nothing(shape in shape(), c in vec3(10.0), points in prop::collection::vec(vec3(20.0), 1..200)) {
        let brush = GrabBrush::new(shape, c, Vec3::ZERO).unwrap();
        let mut out = vec![Vec3::NAN; points.len()];
        brush.deform(&points, &mut out).unwrap();
        prop_assert_eq!(out, points);
    }

    #[test]
    fn translation_invariance(brush in brush(), p in vec3(10.0), t in vec3(10.0)) {
        let moved = GrabBrush::new(brush.shape().clone(), brush.center() + t, brush.displacement()).unwrap();
        let a = brush.displacement_at_f64(p.as_dvec3());
        let b = moved.displacement_at_f64(p.as_dvec3() + t.as_dvec3());
        // (p + t) − (c + t) ≠ p − c in floating point: compare at the f32 rounding of r.
        prop_assert!(close(a, b, 1e-5 * brush.displacement().length() as f64 + 1e-12), "{a} {b}");
    }

    #[test]
    fn linearity_in_d(shape in shape(), c in vec3(5.0), d1 in vec3(2.0), d2 in vec3(2.0), p in vec3(8.0), k in -3.0..3.0f32) {
        let at = |d: Vec3| GrabBrush::new(shape.clone(), c, d).unwrap().displacement_at_f64(p.as_dvec3());
        let lhs = at(d1 * k + d2);
        let rhs = at(d1) * k as f64 + at(d2);
        prop_assert!(close(lhs, rhs, 1e-5 * (lhs.length() + rhs.length()) + 1e-12), "{lhs} {rhs}");
    }

    #[test]
    fn rotation_equivariance(shape in shape(), d in vec3(2.0), p in vec3(8.0), axis in vec3(1.0), angle in 0.0..6.3f64) {
        prop_assume!(axis.length() > 1e-3);
        let rot = DQuat::from_axis_angle(axis.as_dvec3().normalize(), angle);
        let plain = GrabBrush::new(shape.clone(), Vec3::ZERO, d).unwrap();
        let turned = GrabBrush::new(shape, Vec3::ZERO, (rot * d.as_dvec3()).as_vec3()).unwrap();
        let a = rot * plain.displacement_at_f64(p.as_dvec3());
        let b = turned.displacement_at_f64((rot * p.as_dvec3()).as_vec3().as_dvec3());
        prop_assert!(close(a, b, 1e-5 * d.length() as f64 + 1e-12), "{a} {b}");
    }

    #[test]
    fn f32_passes_agree_with_the_f64_evaluation(brush in brush(), p in vec3(15.0)) {
        let a = brush.displacement_at(p).as_dvec3();
        let b = brush.displacement_at_f64(p.as_dvec3());
        prop_assert!(close(a, b, 1e-5 * brush.displacement().length() as f64), "{a} {b}");
    }

    #[test]
    fn no_nan_at_the_centre_or_far_away(brush in brush(), dir in vec3(1.0)) {
        let c = brush.center();
        for scale in [0.0f32, 1e-30, 1e-10, 1e-3, 1.0, 1e3, 1e10, 1e19, 1e30] {
            let u = brush.displacement_at(c + dir * scale);
            prop_assert!(u.is_finite(), "{u} at {scale}");
            let u = brush.displacement_at_f64(c.as_dvec3() + dir.as_dvec3() * scale as f64);
            prop_assert!(u.is_finite(), "{u} at {scale}");
        }
    }
}

/// The `f32` brush (with the compact cusped forms of `brush::COMPACT_TERMS`) stays within
/// 1.5e-6·|d| of the `f64` one (the tail-exact forms, which the mpmath table checks) along rays
/// from the centre out to 1000ε, for the corners and blends of every kernel and the two
/// multi-scale presets, three ε and three ν. Measured worst: 1.16e-6·|d| (TriScale, whose
/// `f32` q² has no Newton step; the sharp blends 8.6e-7). A wrong coefficient in either form
/// is off by far more.
#[test]
fn f32_brush_stays_within_1_5e_6_of_f64_along_rays() {
    let center = Vec3::new(0.1, -0.2, 0.3);
    let d = Vec3::new(0.1, 0.2, 0.05);
    let dirs = [
        Vec3::X,
        Vec3::new(0.3, -0.5, 0.8).normalize(),
        Vec3::new(-0.6, 0.7, 0.2).normalize(),
    ];
    let settings = [
        (0.0, 0.0),
        (0.0, 1.0),
        (0.0, 2.0),
        (1.0, 0.0),
        (1.0, 1.0),
        (1.0, 2.0),
        (0.5, 1.5),
        (0.3, 0.7),
        (0.7, 1.2),
    ];
    let falloffs = settings
        .map(|(sharpness, locality)| Falloff::Sharp {
            sharpness,
            locality,
        })
        .into_iter()
        .chain([Falloff::BiScale, Falloff::TriScale]);
    let mut worst = (0.0f64, String::new());
    for nu in [0.0, 0.25, 0.5] {
        for eps in [1e-3, 0.1, 10.0] {
            for falloff in falloffs.clone() {
                let material = Material::with_poisson_ratio(nu).unwrap();
                let shape = BrushShape::new(eps, material, falloff).unwrap();
                let brush = GrabBrush::new(shape, center, d).unwrap();
                for dir in dirs {
                    for i in 0..=2000 {
                        let radius = if i <= 1000 {
                            i as f64 * 4e-3
                        } else {
                            4.0 * 250f64.powf((i - 1000) as f64 / 1000.0)
                        };
                        let p = center + dir * (radius * eps) as f32;
                        let u32 = brush.displacement_at(p).as_dvec3();
                        let u64 = brush.displacement_at_f64(p.as_dvec3());
                        let err = (u32 - u64).length() / d.length() as f64;
                        if err > worst.0 {
                            worst = (err, format!("{falloff:?} nu {nu} eps {eps} R {radius}"));
                        }
                    }
                }
            }
        }
    }
    assert!(worst.0 < 1.5e-6, "{worst:?}");
}

fn cloud(n: usize) -> Vec<Vec3> {
    // a deterministic, irregular cloud (golden-ratio sequence)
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

#[test]
fn sequential_and_parallel_passes_agree_bit_for_bit() {
    let rest = cloud(50_000);
    for falloff in [
        Falloff::Sharp {
            sharpness: 0.0,
            locality: 0.0,
        },
        Falloff::Sharp {
            sharpness: 0.5,
            locality: 1.5,
        },
        Falloff::Sharp {
            sharpness: 1.0,
            locality: 2.0,
        },
        Falloff::Sharp {
            sharpness: 0.3,
            locality: 0.7,
        },
        Falloff::TriScale,
    ] {
        let shape = BrushShape::new(0.4, Material::default(), falloff).unwrap();
        let brush =
            GrabBrush::new(shape, Vec3::new(0.1, 0.2, -0.3), Vec3::new(0.3, -0.2, 0.5)).unwrap();
        let mut seq = vec![Vec3::ZERO; rest.len()];
        let mut par = vec![Vec3::ONE; rest.len()];
        brush.deform(&rest, &mut seq).unwrap();
        brush.deform_par(&rest, &mut par).unwrap();
        assert!(
            seq.iter()
                .zip(&par)
                .all(|(a, b)| a.to_array().map(f32::to_bits) == b.to_array().map(f32::to_bits))
        );
        assert!(seq != rest, "the brush moved nothing");

        let indices: Vec<u32> = (0..rest.len() as u32).filter(|i| i % 3 != 1).collect();
        let mut sparse_seq = rest.clone();
        let mut sparse_par = rest.clone();
        brush
            .deform_sparse(&rest, &indices, &mut sparse_seq)
            .unwrap();
        brush
            .deform_sparse_par(&rest, &indices, &mut sparse_par)
            .unwrap();
        for i in 0..rest.len() {
            let expect = if i % 3 != 1 { seq[i] } else { rest[i] };
            assert_eq!(
                sparse_seq[i].to_array().map(f32::to_bits),
                expect.to_array().map(f32::to_bits)
            );
            assert_eq!(
                sparse_par[i].to_array().map(f32::to_bits),
                expect.to_array().map(f32::to_bits)
            );
        }
    }
}

#[test]
fn passes_refuse_bad_slices() {
    let brush = GrabBrush::new(
        BrushShape::new(1.0, Material::default(), Falloff::default()).unwrap(),
        Vec3::ZERO,
        Vec3::X,
    )
    .unwrap();
    let rest = cloud(10);
    let mut short = vec![Vec3::ZERO; 9];
    assert!(brush.deform(&rest, &mut short).is_err());
    let mut out = rest.clone();
    assert!(brush.deform_sparse(&rest, &[1, 1], &mut out).is_err());
    assert!(brush.deform_sparse(&rest, &[3, 2], &mut out).is_err());
    assert!(brush.deform_sparse_par(&rest, &[2, 10], &mut out).is_err());
    assert_eq!(out, rest);
}

#[test]
fn parameters_are_validated_once() {
    let m = Material::default();
    assert!(BrushShape::new(0.0, m, Falloff::default()).is_err());
    assert!(BrushShape::new(f64::NAN, m, Falloff::default()).is_err());
    assert!(
        BrushShape::new(
            1.0,
            m,
            Falloff::Sharp {
                sharpness: 1.1,
                locality: 0.0
            }
        )
        .is_err()
    );
    assert!(
        BrushShape::new(
            1.0,
            m,
            Falloff::Sharp {
                sharpness: 0.5,
                locality: 2.01
            }
        )
        .is_err()
    );
    let s = BrushShape::new(1.0, m, Falloff::default()).unwrap();
    assert!(GrabBrush::new(s.clone(), Vec3::NAN, Vec3::X).is_err());
    assert!(GrabBrush::new(s.clone(), Vec3::ZERO, Vec3::INFINITY).is_err());
    assert!(s.influence_radius(0.0).is_err());
}

#[test]
fn corner_settings_are_the_single_normalised_kernels() {
    let m = Material::with_poisson_ratio(0.35).unwrap();
    let eps = 0.7;
    for (s, l, kernel) in [
        (0.0, 0.0, Kernel::Kelvinlet),
        (0.0, 1.0, Kernel::Laplacian),
        (0.0, 2.0, Kernel::BiLaplacian),
        (1.0, 0.0, Kernel::Cusp),
        (1.0, 1.0, Kernel::CuspLaplacian),
        (1.0, 2.0, Kernel::CuspBiLaplacian),
    ] {
        let shape = BrushShape::new(
            eps,
            m,
            Falloff::Sharp {
                sharpness: s,
                locality: l,
            },
        )
        .unwrap();
        let k = RadialKernel::new(Dimension::Three, kernel, m, eps).unwrap();
        let p0 = k.profile(0.0f64);
        for x in [0.0, 0.1, 0.5, 1.0, 2.0, 5.0, 30.0] {
            let expect = k.profile(x) / p0;
            assert!(
                (shape.profile(x) - expect).abs() < 1e-14,
                "{kernel:?} at {x}"
            );
        }
    }
    // and a blend is the stated mixture
    let blend = BrushShape::new(
        eps,
        m,
        Falloff::Sharp {
            sharpness: 0.25,
            locality: 1.5,
        },
    )
    .unwrap();
    let norm = |k: Kernel, x: f64| {
        let k = RadialKernel::new(Dimension::Three, k, m, eps).unwrap();
        k.profile(x) / k.profile(0.0)
    };
    for x in [0.0, 0.3, 1.0, 4.0] {
        let expect = 0.75 * (0.5 * norm(Kernel::Laplacian, x) + 0.5 * norm(Kernel::BiLaplacian, x))
            + 0.25
                * (0.5 * norm(Kernel::CuspLaplacian, x) + 0.5 * norm(Kernel::CuspBiLaplacian, x));
        assert!((blend.profile(x) - expect).abs() < 1e-14);
    }
}

#[test]
fn multiscale_presets_decay_as_2017_states() {
    for (falloff, rate) in [(Falloff::BiScale, 3.0), (Falloff::TriScale, 5.0)] {
        let shape = BrushShape::new(1.0, Material::default(), falloff).unwrap();
        let x = 300.0;
        let slope = (shape.profile(2.0 * x) / shape.profile(x)).abs().ln() / 2f64.ln();
        assert!((slope + rate).abs() < 1e-2, "{falloff:?}: {slope}");
        assert!((shape.profile(0.0) - 1.0).abs() < 1e-14);
    }
}

#[test]
fn influence_radius_bounds_the_displacement() {
    let rest = cloud(20_000);
    for falloff in [
        Falloff::Sharp {
            sharpness: 0.0,
            locality: 0.0,
        },
        Falloff::Sharp {
            sharpness: 1.0,
            locality: 1.0,
        },
        Falloff::Sharp {
            sharpness: 0.5,
            locality: 2.0,
        },
        Falloff::BiScale,
        Falloff::TriScale,
    ] {
        for tol in [1e-2, 1e-4] {
            let shape = BrushShape::new(0.05, Material::default(), falloff).unwrap();
            let brush = GrabBrush::new(shape, Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0)).unwrap();
            let radius = brush.influence_radius(tol).unwrap();
            let mut beyond = 0;
            let mut max_inside: f64 = 0.0;
            for &p in &rest {
                let p = p * (radius as f32);
                let u = brush.displacement_at_f64(p.as_dvec3()).length();
                if p.length() as f64 > radius {
                    beyond += 1;
                    assert!(
                        u <= tol,
                        "{falloff:?} tol {tol}: |u| = {u} at {} > {radius}",
                        p.length()
                    );
                } else if p.length() as f64 > 0.8 * radius {
                    max_inside = max_inside.max(u);
                }
            }
            assert!(beyond > 1000);
            // not absurdly loose: just inside the radius the bound is within a factor 30 of tol
            assert!(
                max_inside > tol / 30.0,
                "{falloff:?} tol {tol}: radius {radius} too loose ({max_inside})"
            );
        }
    }
}
