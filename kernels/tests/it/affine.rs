//! The affine brushes (twist, scale, pinch) against their definition, u_i = Σⱼₖ ∂ₖKᵢⱼ·Fⱼₖ,
//! computed from the crate's own kernels by finite differences; against the 2017 closed forms;
//! their invariants (proptest); `f32` against `f64`; and their passes.

use glam::{DMat3, DQuat, DVec3, Mat3, Vec3};
use kelvinlets::{
    AffineBrush, AffineKind, AffineShape, Dimension, Falloff, Kernel, Material, ParamError,
    RadialKernel,
};
use proptest::prelude::*;

fn smooth(locality: f64) -> Falloff {
    Falloff::Sharp {
        sharpness: 0.0,
        locality,
    }
}

fn shape(eps: f64, nu: f64, locality: f64) -> AffineShape {
    AffineShape::new(
        eps,
        Material::with_poisson_ratio(nu).unwrap(),
        smooth(locality),
    )
    .unwrap()
}

/// M as f64 rows: m[i][j] = M_ij.
fn rows(m: Mat3) -> [[f64; 3]; 3] {
    let m = m.as_dmat3();
    std::array::from_fn(|i| std::array::from_fn(|j| m.col(j)[i]))
}

/// K(p)_ij = A δ_ij + B p_i p_j.
fn entry(k: &RadialKernel, p: [f64; 3], i: usize, j: usize) -> f64 {
    let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    let v = k.eval(r);
    (if i == j { v.a } else { 0.0 }) + v.b * p[i] * p[j]
}

/// lim A′/r at the origin (A is even: D(h) = 2(A(h) − A(0))/h² = α₀ + c₁h² + c₂h⁴ + …),
/// Richardson-extrapolated twice from h = 10⁻²ε: truncation and rounding both O(1e-12).
fn alpha0(k: &RadialKernel) -> f64 {
    let a0 = k.eval(0.0f64).a;
    let d = |h: f64| 2.0 * (k.eval(h).a - a0) / (h * h);
    let r1 = |h: f64| (4.0 * d(h / 2.0) - d(h)) / 3.0;
    let h = 1e-2 * k.eps();
    (16.0 * r1(h / 2.0) - r1(h)) / 15.0
}

/// The definition: for the smooth kernel of order m (weight w), the load
/// F = W/(α₀−β₀) + S/(α₀+β₀) + τI/(α₀+4β₀) (β₀ = B(0)), and u_i = Σⱼₖ ∂ₖKᵢⱼ·Fⱼₖ with
/// fourth-order central differences of K; the blend of the orders present at locality ℓ. At ν = ½ the isotropic part's normaliser
/// α₀ + 4β₀ is 0 and its normalised field is the limit ν → ½, taken here at ν = 0.45: the
/// normalised scale does not depend on ν (derive.py shows it is (a − 2b)·T/((a − 2b)·T(1)),
/// and a proptest below checks the brush); closer to ½ the differences lose the digits that
/// the cancellation in a − 2b takes.
fn reference(material: Material, eps: f64, locality: f64, m: [[f64; 3]; 3], r: DVec3) -> DVec3 {
    let iso_material = if material.poisson_ratio() > 0.45 {
        Material::new(material.shear_modulus(), 0.45).unwrap()
    } else {
        material
    };
    let (tau, iso) = ((m[0][0] + m[1][1] + m[2][2]) / 3.0, [[0.0; 3]; 3]);
    let mut rest = m;
    let mut trace = iso;
    for i in 0..3 {
        rest[i][i] -= tau;
        trace[i][i] = tau;
    }
    part(material, eps, locality, rest, r) + part(iso_material, eps, locality, trace, r)
}

fn part(material: Material, eps: f64, locality: f64, m: [[f64; 3]; 3], r: DVec3) -> DVec3 {
    let k = (locality.floor() as usize).min(2);
    let t = locality - k as f64;
    let tau = (m[0][0] + m[1][1] + m[2][2]) / 3.0;
    if m.iter().flatten().all(|&c| c == 0.0) {
        return DVec3::ZERO;
    }
    let mut u = DVec3::ZERO;
    for (order, w) in [(k, 1.0 - t), (k + 1, t)] {
        if w == 0.0 || order > 2 {
            continue;
        }
        let kernel = RadialKernel::new(
            Dimension::Three,
            Kernel::smooth(order).unwrap(),
            material,
            eps,
        )
        .unwrap();
        let (a0, b0) = (alpha0(&kernel), kernel.eval(0.0f64).b);
        let mut f = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                let skew = 0.5 * (m[i][j] - m[j][i]);
                let iso = if i == j { tau } else { 0.0 };
                let dev = 0.5 * (m[i][j] + m[j][i]) - iso;
                f[i][j] = skew / (a0 - b0) + dev / (a0 + b0);
                if iso != 0.0 {
                    f[i][j] += iso / (a0 + 4.0 * b0);
                }
            }
        }
        // fourth-order central differences: truncation O(h⁴) = O(1e-12) relative
        let p = r.to_array();
        let h = 1e-3 * (r.length_squared() + eps * eps).sqrt();
        for kk in 0..3 {
            let at = |step: f64| {
                let mut q = p;
                q[kk] += step * h;
                q
            };
            let pts = [at(-2.0), at(-1.0), at(1.0), at(2.0)];
            for i in 0..3 {
                for j in 0..3 {
                    let v = pts.map(|q| entry(&kernel, q, i, j));
                    let dk = (v[0] - 8.0 * v[1] + 8.0 * v[2] - v[3]) / (12.0 * h);
                    u[i] += w * dk * f[j][kk];
                }
            }
        }
    }
    u
}

/// Directions and radii (0 … 1000ε) the accuracy tests sample.
fn samples(eps: f64) -> Vec<DVec3> {
    let dirs = [
        DVec3::X,
        DVec3::new(0.3, -0.5, 0.8).normalize(),
        DVec3::new(-0.6, 0.7, 0.2).normalize(),
        DVec3::new(0.1, 0.2, -0.97).normalize(),
    ];
    let mut radii = vec![
        0.0, 1e-3, 0.01, 0.1, 0.2, 0.35, 0.5, 0.7, 0.9, 1.0, 1.2, 1.5,
    ];
    radii.extend([
        2.0, 2.5, 3.0, 4.0, 5.0, 7.0, 10.0, 20.0, 50.0, 100.0, 300.0, 1000.0,
    ]);
    dirs.iter()
        .flat_map(|&d| radii.iter().map(move |&x| d * x * eps))
        .collect()
}

const LOCALITIES: [f64; 7] = [0.0, 0.3, 0.5, 1.0, 1.5, 1.8, 2.0];

/// A generic M (all three parts non-zero).
fn generic() -> Mat3 {
    Mat3::from_cols_array(&[0.3, -0.1, 0.2, 0.4, -0.2, 0.1, 0.05, 0.3, 0.15])
}

/// displacement_at_f64 against the finite-difference definition, over r ∈ [0, 1000ε], every
/// locality, three ν, three ε and the four forms (twist, scale, pinch, generic M). Measured
/// worst: 3.4e-10 of max|u| (ν = ½'s scale, through the ν = 0.45 reference); held to 2e-9.
#[test]
fn f64_field_is_the_gradient_construction_of_the_crates_kernels() {
    let mut worst = (0.0f64, String::new());
    for nu in [0.0, 0.3, 0.5] {
        let material = Material::with_poisson_ratio(nu).unwrap();
        for eps in [0.05, 1.0, 20.0] {
            for locality in LOCALITIES {
                let shape = AffineShape::new(eps, material, smooth(locality)).unwrap();
                let c = Vec3::new(0.5, -1.0, 2.0);
                let pinch = Vec3::new(0.1, 0.4, -0.2);
                let brushes = [
                    AffineBrush::twist(shape.clone(), c, Vec3::new(0.3, -0.5, 0.2)).unwrap(),
                    AffineBrush::pinch(shape.clone(), c, pinch).unwrap(),
                    AffineBrush::scale(shape.clone(), c, 0.4).unwrap(),
                    AffineBrush::new(shape.clone(), c, generic()).unwrap(),
                ];
                for (n, brush) in brushes.iter().enumerate() {
                    // the pinch's M is s(3/2·ââᵀ − ½I) in f64 (its matrix() is that rounded)
                    let m = if n == 1 {
                        let v = pinch.as_dvec3();
                        let s = v.length();
                        let v = v.to_array();
                        std::array::from_fn(|i| {
                            std::array::from_fn(|j| {
                                1.5 * v[i] * v[j] / s - if i == j { 0.5 * s } else { 0.0 }
                            })
                        })
                    } else {
                        rows(brush.matrix())
                    };
                    let pts = samples(eps);
                    let refs: Vec<DVec3> = pts
                        .iter()
                        .map(|&r| reference(material, eps, locality, m, r))
                        .collect();
                    let scale = refs.iter().map(|u| u.length()).fold(0.0, f64::max);
                    for (&r, &expect) in pts.iter().zip(&refs) {
                        let got = brush.displacement_at_f64(c.as_dvec3() + r);
                        let err = (got - expect).length() / scale;
                        if err > worst.0 {
                            worst = (
                                err,
                                format!(
                                    "ν {nu} ε {eps} ℓ {locality} M {m:?} r {r}: {got} vs {expect}"
                                ),
                            );
                        }
                    }
                }
            }
        }
    }
    assert!(worst.0 < 2e-9, "{worst:?}");
}

/// At ℓ = 0 the twist and the scale are the plain Kelvinlet's (de Goes & James 2017):
/// −a(1/r_ε³ + 3ε²/(2r_ε⁵))·(q × r) and (2b − a)(1/r_ε³ + 3ε²/(2r_ε⁵))·r, normalised by their
/// value at r = 0 (−5a/(2ε³) and 5(2b − a)/(2ε³)): the same radial function
/// (ε³/r_ε³ + 3ε⁵/(2r_ε⁵))/(5/2) for both, and for every ν.
#[test]
fn kelvinlet_twist_and_scale_are_the_2017_closed_forms() {
    for nu in [0.0, 0.25, 0.5] {
        for eps in [0.01, 0.7, 30.0] {
            let shape = shape(eps, nu, 0.0);
            let c = Vec3::new(1.0, 2.0, -3.0);
            let w = Vec3::new(0.2, -0.7, 0.4);
            let twist = AffineBrush::twist(shape.clone(), c, w).unwrap();
            let scale = AffineBrush::scale(shape, c, 0.35).unwrap();
            for r in samples(eps) {
                let re = (r.length_squared() + eps * eps).sqrt();
                let f = (eps.powi(3) / re.powi(3) + 1.5 * eps.powi(5) / re.powi(5)) / 2.5;
                let expect = f * w.as_dvec3().cross(r);
                let got = twist.displacement_at_f64(c.as_dvec3() + r);
                assert!(
                    (got - expect).length() <= 1e-13 * (w.length() as f64 * eps),
                    "{got} {expect}"
                );
                let expect = f * 0.35f32 as f64 * r;
                let got = scale.displacement_at_f64(c.as_dvec3() + r);
                assert!(
                    (got - expect).length() <= 1e-13 * eps,
                    "ν {nu}: {got} {expect}"
                );
            }
        }
    }
}

/// The `f32` passes stay within 1e-6·max|u| of the `f64` field along rays out to 1000ε, for
/// every form, locality, three ε and three ν. Measured worst: 4.9e-7·max|u| (ν = 0, ε = 0.1,
/// ℓ = 1.8, where the bi-Laplacian's factors cancel near q = 1).
#[test]
fn f32_field_stays_within_1e_6_of_f64() {
    let c = Vec3::new(0.1, -0.2, 0.3);
    let dirs = [
        Vec3::X,
        Vec3::new(0.3, -0.5, 0.8).normalize(),
        Vec3::new(-0.6, 0.7, 0.2).normalize(),
    ];
    let mut worst = (0.0f64, String::new());
    for nu in [0.0, 0.25, 0.5] {
        for eps in [1e-3, 0.1, 10.0] {
            for locality in LOCALITIES {
                let shape = shape(eps, nu, locality);
                for brush in [
                    AffineBrush::twist(shape.clone(), c, Vec3::new(0.3, 0.5, 0.2)).unwrap(),
                    AffineBrush::scale(shape.clone(), c, 0.3).unwrap(),
                    AffineBrush::pinch(shape.clone(), c, Vec3::new(0.1, -0.2, 0.4)).unwrap(),
                    AffineBrush::new(shape.clone(), c, generic()).unwrap(),
                ] {
                    let mut pairs = Vec::new();
                    for dir in dirs {
                        for i in 0..=2000 {
                            let radius = if i <= 1000 {
                                i as f64 * 4e-3
                            } else {
                                4.0 * 250f64.powf((i - 1000) as f64 / 1000.0)
                            };
                            let p = c + dir * (radius * eps) as f32;
                            pairs.push((
                                brush.displacement_at(p).as_dvec3(),
                                brush.displacement_at_f64(p.as_dvec3()),
                            ));
                        }
                    }
                    let scale = pairs.iter().map(|(_, b)| b.length()).fold(0.0, f64::max);
                    for (a, b) in pairs {
                        let err = (a - b).length() / scale;
                        if err > worst.0 {
                            worst = (err, format!("{brush:?} ν {nu} ε {eps} ℓ {locality}"));
                        }
                    }
                }
            }
        }
    }
    assert!(worst.0 < 1e-6, "{worst:?}");
}

fn vec3(range: f32) -> impl Strategy<Value = Vec3> {
    (-range..range, -range..range, -range..range).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn any_shape() -> impl Strategy<Value = AffineShape> {
    (
        0.05..5.0f64,
        0.0..=0.5f64,
        0.1..10.0f64,
        prop_oneof![4 => 0.0..=2.0f64, 1 => prop::sample::select(vec![0.0, 1.0, 2.0])],
    )
        .prop_map(|(eps, nu, mu, locality)| {
            AffineShape::new(eps, Material::new(mu, nu).unwrap(), smooth(locality)).unwrap()
        })
}

fn matrix(range: f32) -> impl Strategy<Value = Mat3> {
    (vec3(range), vec3(range), vec3(range)).prop_map(|(a, b, c)| Mat3::from_cols(a, b, c))
}

/// Central-difference Jacobian of the f64 field at p (columns: ∂u/∂x_k).
fn jacobian(brush: &AffineBrush, p: DVec3, h: f64) -> DMat3 {
    let col = |k: usize| {
        let e = DVec3::AXES[k] * h;
        (brush.displacement_at_f64(p + e) - brush.displacement_at_f64(p - e)) / (2.0 * h)
    };
    DMat3::from_cols(col(0), col(1), col(2))
}

proptest! {
    /// ∇u(c) = M: the central-difference Jacobian at the centre (step 10⁻⁴ε, whose truncation
    /// is O(10⁻⁸)·|M|) within 1e-6·|M| of M, for any M, shape and centre.
    #[test]
    fn gradient_at_the_centre_is_m(shape in any_shape(), c in vec3(10.0), m in matrix(2.0)) {
        let h = 1e-4 * shape.eps();
        let brush = AffineBrush::new(shape, c, m).unwrap();
        let j = jacobian(&brush, c.as_dvec3(), h);
        let err = (j - m.as_dmat3()).abs().to_cols_array().into_iter().fold(0.0, f64::max);
        let norm = m.as_dmat3().abs().to_cols_array().into_iter().fold(0.0, f64::max);
        prop_assert!(err <= 1e-6 * norm + 1e-12, "{j} vs {m}");
    }

    /// The constructors' matrices: a twist by θâ has ∇u(c) = θ[â]×, a scale s·I, a pinch
    /// s(3/2·ââᵀ − ½I).
    #[test]
    fn constructors_have_the_stated_gradients(shape in any_shape(), c in vec3(5.0), v in vec3(1.0), s in -0.99..3.0f32) {
        let h = 1e-4 * shape.eps();
        let w = v.as_dvec3();
        let cross = DMat3::from_cols(
            DVec3::new(0.0, w.z, -w.y),
            DVec3::new(-w.z, 0.0, w.x),
            DVec3::new(w.y, -w.x, 0.0),
        );
        let n = w.length();
        let pinch = if n > 0.0 {
            DMat3::from_cols(w * w.x, w * w.y, w * w.z) * (1.5 / n) - DMat3::IDENTITY * (0.5 * n)
        } else {
            DMat3::ZERO
        };
        for (brush, expect) in [
            (AffineBrush::twist(shape.clone(), c, v).unwrap(), cross),
            (AffineBrush::scale(shape.clone(), c, s).unwrap(), DMat3::IDENTITY * s as f64),
            (AffineBrush::pinch(shape.clone(), c, v).unwrap(), pinch),
        ] {
            let j = jacobian(&brush, c.as_dvec3(), h);
            let err = (j - expect).abs().to_cols_array().into_iter().fold(0.0, f64::max);
            prop_assert!(err <= 1e-6 * (n + s.abs() as f64) + 1e-12, "{j} vs {expect}");
        }
    }

    /// A twist is divergence-free everywhere (u = φ(r)·(ω × r)): the central-difference
    /// divergence is within 1e-7·|ω| (the differences' truncation) at any point.
    #[test]
    fn twist_is_divergence_free(shape in any_shape(), c in vec3(5.0), w in vec3(2.0), p in vec3(3.0)) {
        let h = 1e-4 * shape.eps();
        let brush = AffineBrush::twist(shape.clone(), c, w).unwrap();
        let at = c.as_dvec3() + p.as_dvec3() * shape.eps();
        let j = jacobian(&brush, at, h);
        let div = j.x_axis.x + j.y_axis.y + j.z_axis.z;
        prop_assert!(div.abs() <= 1e-7 * w.length() as f64 + 1e-15, "div {div}");
    }

    /// The normalised scale does not depend on the material: ν = 0, 0.3 and ½ (where the
    /// unnormalised field is 0·∞ and is evaluated as its limit) and any μ give the same field
    /// to 1e-12 relative, finite everywhere.
    #[test]
    fn scale_is_independent_of_the_material(eps in 0.05..5.0f64, locality in 0.0..=2.0f64, mu in 0.1..10.0f64, s in -0.99..3.0f32, p in vec3(5.0)) {
        let at = |nu: f64, mu: f64| {
            let shape = AffineShape::new(eps, Material::new(mu, nu).unwrap(), smooth(locality)).unwrap();
            AffineBrush::scale(shape, Vec3::ZERO, s).unwrap().displacement_at_f64(p.as_dvec3() * eps)
        };
        let base = at(0.3, 1.0);
        prop_assert!(base.is_finite());
        for (nu, mu) in [(0.0, mu), (0.5, mu), (0.5, 1.0), (0.3, mu)] {
            let u = at(nu, mu);
            prop_assert!(u.is_finite());
            prop_assert!((u - base).length() <= 1e-12 * base.length() + 1e-300, "ν {nu}: {u} vs {base}");
        }
    }

    /// u is linear in M.
    #[test]
    fn linear_in_m(shape in any_shape(), c in vec3(5.0), m1 in matrix(2.0), m2 in matrix(2.0), p in vec3(4.0), k in -3.0..3.0f32) {
        let at = |m: Mat3| AffineBrush::new(shape.clone(), c, m).unwrap().displacement_at_f64(c.as_dvec3() + p.as_dvec3() * shape.eps());
        let lhs = at(m1 * k + m2);
        let rhs = at(m1) * k as f64 + at(m2);
        prop_assert!((lhs - rhs).length() <= 1e-5 * (lhs.length() + rhs.length()) + 1e-12, "{lhs} {rhs}");
    }

    /// Rotating the scene rotates the brush: u_{R M Rᵀ}(R r) = R·u_M(r).
    #[test]
    fn rotation_equivariance(shape in any_shape(), m in matrix(2.0), p in vec3(4.0), axis in vec3(1.0), angle in 0.0..6.3f64) {
        prop_assume!(axis.length() > 1e-3);
        let rot = DQuat::from_axis_angle(axis.as_dvec3().normalize(), angle);
        let r = DMat3::from_quat(rot);
        let turned_m = (r * m.as_dmat3() * r.transpose()).as_mat3();
        let plain = AffineBrush::new(shape.clone(), Vec3::ZERO, m).unwrap();
        let turned = AffineBrush::new(shape.clone(), Vec3::ZERO, turned_m).unwrap();
        let x = p.as_dvec3() * shape.eps();
        let a = rot * plain.displacement_at_f64(x);
        let b = turned.displacement_at_f64(rot * x);
        let norm = m.as_dmat3().abs().to_cols_array().into_iter().fold(0.0, f64::max);
        prop_assert!((a - b).length() <= 1e-6 * norm * shape.eps() + 1e-12, "{a} {b}");
    }

    /// No NaN or infinity at the centre or far away, in either precision.
    #[test]
    fn no_nan_at_the_centre_or_far_away(shape in any_shape(), m in matrix(2.0), c in vec3(10.0), dir in vec3(1.0)) {
        let brush = AffineBrush::new(shape, c, m).unwrap();
        for scale in [0.0f32, 1e-30, 1e-10, 1e-3, 1.0, 1e3, 1e10, 1e19, 1e30] {
            let u = brush.displacement_at(c + dir * scale);
            prop_assert!(u.is_finite(), "{u} at {scale}");
            let u = brush.displacement_at_f64(c.as_dvec3() + dir.as_dvec3() * scale as f64);
            prop_assert!(u.is_finite(), "{u} at {scale}");
        }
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

fn bits(v: &[Vec3]) -> Vec<u32> {
    v.iter()
        .flat_map(|p| p.to_array().map(f32::to_bits))
        .collect()
}

/// Sequential and parallel passes agree bit for bit, the sparse ones equal the dense ones on
/// the listed points and leave the others, and every pass stores p + displacement_at(p).
#[test]
fn passes_agree_bit_for_bit_and_with_displacement_at() {
    let rest = cloud(50_000);
    for locality in [0.0, 0.7, 1.5, 2.0] {
        let shape = shape(0.4, 0.4, locality);
        let c = Vec3::new(0.1, 0.2, -0.3);
        for brush in [
            AffineBrush::twist(shape.clone(), c, Vec3::new(0.3, 0.5, 0.2)).unwrap(),
            AffineBrush::scale(shape.clone(), c, 0.25).unwrap(),
            AffineBrush::pinch(shape.clone(), c, Vec3::new(0.1, 0.2, 0.05)).unwrap(),
            AffineBrush::new(shape.clone(), c, generic()).unwrap(),
        ] {
            let mut seq = vec![Vec3::ZERO; rest.len()];
            let mut par = vec![Vec3::ONE; rest.len()];
            brush.deform(&rest, &mut seq).unwrap();
            brush.deform_par(&rest, &mut par).unwrap();
            assert_eq!(bits(&seq), bits(&par));
            assert!(seq != rest, "the brush moved nothing");
            for (p, o) in rest.iter().zip(&seq).step_by(7) {
                assert_eq!(bits(&[*p + brush.displacement_at(*p)]), bits(&[*o]));
            }
            let indices: Vec<u32> = (0..rest.len() as u32).filter(|i| i % 3 != 1).collect();
            let mut sparse_seq = rest.clone();
            let mut sparse_par = rest.clone();
            brush
                .deform_sparse(&rest, &indices, &mut sparse_seq)
                .unwrap();
            brush
                .deform_sparse_par(&rest, &indices, &mut sparse_par)
                .unwrap();
            let expect: Vec<Vec3> = (0..rest.len())
                .map(|i| if i % 3 != 1 { seq[i] } else { rest[i] })
                .collect();
            assert_eq!(bits(&sparse_seq), bits(&expect));
            assert_eq!(bits(&sparse_par), bits(&expect));
        }
    }
}

#[test]
fn zero_twist_and_pinch_are_no_ops() {
    let rest = cloud(1000);
    let shape = shape(0.3, 0.2, 1.2);
    for brush in [
        AffineBrush::twist(shape.clone(), Vec3::X, Vec3::ZERO).unwrap(),
        AffineBrush::pinch(shape.clone(), Vec3::X, Vec3::ZERO).unwrap(),
        AffineBrush::scale(shape.clone(), Vec3::X, 0.0).unwrap(),
        AffineBrush::new(shape.clone(), Vec3::X, Mat3::ZERO).unwrap(),
    ] {
        let mut out = vec![Vec3::NAN; rest.len()];
        brush.deform(&rest, &mut out).unwrap();
        assert_eq!(out, rest);
    }
}

#[test]
fn refusals() {
    let m = Material::default();
    let sharp = |sharpness| Falloff::Sharp {
        sharpness,
        locality: 1.0,
    };
    for s in [0.5, 1.0, 1e-9, f64::NAN] {
        let err = AffineShape::new(1.0, m, sharp(s)).unwrap_err();
        assert!(matches!(err, ParamError::AffineSharpness(_)), "{err:?}");
        assert!(
            err.to_string().contains("only for the smooth kernels"),
            "{err}"
        );
    }
    for f in [Falloff::BiScale, Falloff::TriScale] {
        assert_eq!(
            AffineShape::new(1.0, m, f).unwrap_err(),
            ParamError::AffineMultiScale
        );
    }
    assert!(AffineShape::new(0.0, m, smooth(1.0)).is_err());
    assert!(AffineShape::new(f64::INFINITY, m, smooth(1.0)).is_err());
    assert!(AffineShape::new(1.0, m, smooth(2.1)).is_err());
    assert!(AffineShape::new(1.0, m, smooth(f64::NAN)).is_err());
    let shape = AffineShape::new(1.0, m, smooth(1.0)).unwrap();
    for s in [-1.0, -1.5, f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let err = AffineBrush::scale(shape.clone(), Vec3::ZERO, s).unwrap_err();
        assert!(matches!(err, ParamError::ScaleFactor(_)), "{err:?}");
    }
    assert!(AffineBrush::scale(shape.clone(), Vec3::ZERO, -0.999).is_ok());
    assert!(AffineBrush::scale(shape.clone(), Vec3::NAN, 0.1).is_err());
    assert!(AffineBrush::twist(shape.clone(), Vec3::ZERO, Vec3::new(0.0, f32::NAN, 0.0)).is_err());
    assert!(AffineBrush::twist(shape.clone(), Vec3::INFINITY, Vec3::X).is_err());
    assert!(AffineBrush::pinch(shape.clone(), Vec3::ZERO, Vec3::INFINITY).is_err());
    let mut bad = Mat3::IDENTITY;
    bad.y_axis.z = f32::NAN;
    assert!(AffineBrush::new(shape.clone(), Vec3::ZERO, bad).is_err());
    let ok = AffineBrush::new(shape.clone(), Vec3::ZERO, Mat3::IDENTITY).unwrap();
    assert!(ok.with_matrix(bad).is_err());
    assert!(shape.influence_radius(AffineKind::Twist, 0.0).is_err());
    assert!(shape.influence_radius(AffineKind::Pinch, 1.0).is_err());
    let rest = cloud(10);
    let mut short = vec![Vec3::ZERO; 9];
    assert!(ok.deform(&rest, &mut short).is_err());
    let mut out = rest.clone();
    assert!(ok.deform_sparse(&rest, &[2, 2], &mut out).is_err());
    assert!(ok.deform_sparse_par(&rest, &[3, 10], &mut out).is_err());
    assert_eq!(out, rest);
}

#[test]
fn accessors_round_trip() {
    let shape = shape(0.3, 0.1, 1.25);
    assert_eq!(shape.eps(), 0.3);
    assert_eq!(shape.locality(), 1.25);
    assert_eq!(shape.material().poisson_ratio(), 0.1);
    let b = AffineBrush::new(shape.clone(), Vec3::X, generic()).unwrap();
    assert_eq!(b.center(), Vec3::X);
    assert_eq!(b.matrix(), generic());
    let twist = AffineBrush::twist(shape.clone(), Vec3::X, Vec3::new(0.0, 0.0, 0.5)).unwrap();
    assert_eq!(twist.matrix().col(0), Vec3::new(0.0, 0.5, 0.0));
    assert_eq!(twist.matrix().col(1), Vec3::new(-0.5, 0.0, 0.0));
    let moved = twist.with_matrix(Mat3::IDENTITY * 0.1).unwrap();
    assert_eq!(moved.matrix(), Mat3::IDENTITY * 0.1);
    assert_eq!(moved.center(), Vec3::X);
}

/// Profiles lie in [0, 1], are 0 at the centre, reach 1, and twist's equals scale's; the pinch
/// profile is along the axis.
#[test]
fn profiles_are_normalised() {
    for nu in [0.0, 0.5] {
        for locality in LOCALITIES {
            let eps = 0.4;
            let shape = shape(eps, nu, locality);
            for kind in [AffineKind::Twist, AffineKind::Scale, AffineKind::Pinch] {
                assert_eq!(shape.profile(kind, 0.0), 0.0);
                let mut top: f64 = 0.0;
                for i in 0..20_000 {
                    let x = i as f64 * 5e-4 * eps;
                    let p = shape.profile(kind, x);
                    assert!((0.0..=1.0).contains(&p), "{kind:?} ℓ {locality}: {p}");
                    assert_eq!(p, shape.profile(kind, -x));
                    top = top.max(p);
                }
                assert!(top > 1.0 - 1e-6, "{kind:?} ℓ {locality}: max {top}");
            }
            for x in [0.1, 0.5, 1.0, 3.0] {
                let t = shape.profile(AffineKind::Twist, x);
                assert_eq!(t, shape.profile(AffineKind::Scale, x));
            }
            // the pinch's profile is |u| along its axis, over its maximum there
            let brush =
                AffineBrush::pinch(shape.clone(), Vec3::ZERO, Vec3::new(0.0, 0.0, 0.3)).unwrap();
            let samples: Vec<f64> = (1..4000)
                .map(|i| {
                    brush
                        .displacement_at_f64(DVec3::new(0.0, 0.0, i as f64 * 2e-3 * eps))
                        .length()
                })
                .collect();
            let top = samples.iter().copied().fold(0.0, f64::max);
            for (i, u) in samples.iter().enumerate().step_by(37) {
                let x = (i + 1) as f64 * 2e-3 * eps;
                let p = shape.profile(AffineKind::Pinch, x);
                assert!(
                    (p - u / top).abs() < 1e-5,
                    "ℓ {locality} x {x}: {p} vs {}",
                    u / top
                );
            }
        }
    }
}

/// Beyond the influence radius |u| ≤ tolerance·max|u| in every direction, and the radius is
/// not loose.
#[test]
fn influence_radius_bounds_the_displacement() {
    let rest = cloud(30_000);
    for locality in [0.0, 0.6, 1.0, 1.5, 2.0] {
        for nu in [0.0, 0.45] {
            let shape = shape(0.05, nu, locality);
            for (kind, brush) in [
                (
                    AffineKind::Twist,
                    AffineBrush::twist(shape.clone(), Vec3::ZERO, Vec3::new(0.2, -0.3, 0.1))
                        .unwrap(),
                ),
                (
                    AffineKind::Scale,
                    AffineBrush::scale(shape.clone(), Vec3::ZERO, 0.5).unwrap(),
                ),
                (
                    AffineKind::Pinch,
                    AffineBrush::pinch(shape.clone(), Vec3::ZERO, Vec3::new(0.1, 0.3, -0.2))
                        .unwrap(),
                ),
            ] {
                // max|u| over rays (≤ the true one, so the check is stricter): the pinch's
                // axis, two directions across it and 300 spread over the sphere, 4000 radii
                // each out to 5ε
                let axis = DVec3::new(0.1, 0.3, -0.2).normalize();
                let mut dirs = vec![axis, axis.any_orthonormal_vector(), DVec3::X];
                dirs.extend((0..300).map(|i| {
                    let z = 1.0 - (i as f64 + 0.5) / 150.0;
                    let phi = i as f64 * 2.399_963;
                    let s = (1.0 - z * z).sqrt();
                    DVec3::new(s * phi.cos(), s * phi.sin(), z)
                }));
                let near: f64 = dirs
                    .iter()
                    .flat_map(|&d| (1..=4000).map(move |i| d * (i as f64 * 5.0 / 4000.0 * 0.05)))
                    .map(|p| brush.displacement_at_f64(p).length())
                    .fold(0.0, f64::max);
                for tol in [1e-2, 1e-4] {
                    let radius = shape.influence_radius(kind, tol).unwrap();
                    let (mut beyond, mut max_inside) = (0, 0.0f64);
                    for &p in &rest {
                        let p = p * radius as f32;
                        let u = brush.displacement_at_f64(p.as_dvec3()).length() / near;
                        if p.length() as f64 > radius {
                            beyond += 1;
                            assert!(
                                u <= tol,
                                "{kind:?} ℓ {locality} tol {tol}: {u} at {} > {radius}",
                                p.length()
                            );
                        } else if p.length() as f64 > 0.8 * radius {
                            max_inside = max_inside.max(u);
                        }
                    }
                    assert!(beyond > 1000);
                    assert!(
                        max_inside > tol / 30.0,
                        "{kind:?} ℓ {locality} tol {tol}: radius {radius} too loose ({max_inside})"
                    );
                }
            }
        }
    }
}

/// The far-field decay the crate docs state: twist/scale |u| = O(r⁻²), O(r⁻⁸), O(r⁻¹⁰) for
/// the Kelvinlet, Laplacian and bi-Laplacian (the Laplacian kills the rotlet and source terms
/// r⁻², which are harmonic), pinch O(r⁻²), O(r⁻⁴), O(r⁻¹⁰); and the bi-Laplacian twist turns
/// the other way beyond R² = 6/5 − 1... (see the docs): its factor changes sign once.
#[test]
fn far_field_decay_and_the_bilaplacian_counter_rotation() {
    for (locality, twist_rate, pinch_rate) in [(0.0, 2.0, 2.0), (1.0, 8.0, 4.0), (2.0, 10.0, 10.0)]
    {
        let shape = shape(1.0, 0.3, locality);
        for (kind, rate) in [
            (AffineKind::Twist, twist_rate),
            (AffineKind::Pinch, pinch_rate),
        ] {
            let x = 200.0;
            let slope = (shape.profile(kind, 2.0 * x) / shape.profile(kind, x)).ln() / 2f64.ln();
            assert!(
                (slope + rate).abs() < 2e-2,
                "ℓ {locality} {kind:?}: {slope}"
            );
        }
    }
    // bi-Laplacian: φ_T ∝ 2.2q¹³ − 1.2q¹¹ is 0 at q² = 6/11, R = √(5/6)
    let brush = AffineBrush::twist(shape(1.0, 0.3, 2.0), Vec3::ZERO, Vec3::Z).unwrap();
    let zero = (5.0f64 / 6.0).sqrt();
    let spin = |x: f64| brush.displacement_at_f64(DVec3::new(x, 0.0, 0.0)).y;
    assert!(spin(0.99 * zero) > 0.0 && spin(1.01 * zero) < 0.0);
    assert!(spin(0.5) > 0.0 && spin(3.0) < 0.0);
}
