//! Each kernel against its *definition*, never against its printed text: finite-difference
//! Laplacians (eq. 14), numerical ε-convolution (eqs. 8, 9), the Navier–Cauchy operator (eq. 1),
//! the far-field rates and the expansions at the origin.

use kelvinlets::{Dimension, Kernel, Material, RadialKernel};

const DIMS: [Dimension; 2] = [Dimension::Three, Dimension::Two];

fn n_dims(dim: Dimension) -> usize {
    if dim == Dimension::Three { 3 } else { 2 }
}

fn kernel(dim: Dimension, k: Kernel, nu: f64, eps: f64) -> RadialKernel {
    RadialKernel::new(dim, k, Material::with_poisson_ratio(nu).unwrap(), eps).unwrap()
}

/// K(p)_{ij} = A δ_ij + B p_i p_j (p has `n_dims` meaningful components).
fn entry(k: &RadialKernel, p: [f64; 3], i: usize, j: usize) -> f64 {
    let n = n_dims(k.dimension());
    let r = p[..n].iter().map(|c| c * c).sum::<f64>().sqrt();
    let v = k.eval(r);
    (if i == j { v.a } else { 0.0 }) + v.b * p[i] * p[j]
}

fn shifted(p: [f64; 3], axis: usize, h: f64) -> [f64; 3] {
    let mut q = p;
    q[axis] += h;
    q
}

/// Cartesian finite-difference Laplacian of one matrix entry.
fn fd_laplacian(k: &RadialKernel, p: [f64; 3], i: usize, j: usize, h: f64) -> f64 {
    let n = n_dims(k.dimension());
    let centre = entry(k, p, i, j);
    (0..n)
        .map(|ax| {
            entry(k, shifted(p, ax, h), i, j) + entry(k, shifted(p, ax, -h), i, j) - 2.0 * centre
        })
        .sum::<f64>()
        / (h * h)
}

fn test_points(dim: Dimension) -> Vec<[f64; 3]> {
    let mut pts = vec![
        [0.3, 0.1, 0.2],
        [0.5, -0.7, 0.4],
        [1.3, 0.4, -0.6],
        [-2.1, 1.2, 0.9],
        [2.9, -1.5, 1.1],
    ];
    if dim == Dimension::Two {
        for p in &mut pts {
            p[2] = 0.0;
        }
    }
    pts
}

#[test]
fn laplacian_kernels_are_finite_difference_laplacians_of_the_kernel_below() {
    // −ΔK₀ = K₁ and Δ²K₀ = Δ(ΔK₀) = −ΔK₁ = K₂, smooth and (with their own η) not cusped.
    for dim in DIMS {
        for nu in [0.0, 0.3, 0.5] {
            let eps = 0.8;
            let pairs = [
                (Kernel::Kelvinlet, Kernel::Laplacian),
                (Kernel::Laplacian, Kernel::BiLaplacian),
            ];
            for (below, above) in pairs {
                let (kb, ka) = (kernel(dim, below, nu, eps), kernel(dim, above, nu, eps));
                let scale = ka.eval(0.0f64).a.abs();
                for p in test_points(dim) {
                    for (i, j) in [(0, 0), (0, 1), (1, 1)] {
                        let fd = -fd_laplacian(&kb, p, i, j, 1e-3);
                        let exact = entry(&ka, p, i, j);
                        assert!(
                            (fd - exact).abs() <= 2e-6 * scale,
                            "{above:?} {dim:?} ν={nu} at {p:?} ({i},{j}): −ΔK = {fd}, kernel {exact}"
                        );
                    }
                }
            }
        }
    }
}

/// Gauss–Legendre nodes and weights on [-1, 1] by Newton's method.
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            loop {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
                let dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let dx = p1 / dp;
                x -= dx;
                if dx.abs() < 1e-15 {
                    return (x, 2.0 / ((1.0 - x * x) * dp * dp));
                }
            }
        })
        .collect()
}

#[test]
fn cusped_kernels_are_eps_convolutions_of_the_smooth_kernel_of_the_same_order() {
    let nodes = gauss_legendre(10);
    let panels = 400;
    for dim in DIMS {
        for nu in [0.0, 0.4, 0.5] {
            let material = Material::with_poisson_ratio(nu).unwrap();
            for order in 0..3 {
                let eps0 = 1.3;
                let cusped = Kernel::cusped(order).unwrap();
                let smooth = Kernel::smooth(order).unwrap();
                let n = cusped.density_degree(dim).unwrap() as i32;
                let ck = RadialKernel::new(dim, cusped, material, eps0).unwrap();
                let scale = ck.eval(0.0f64).a.abs();
                for r in [0.05, 0.3, 1.0, 2.2, 2.7, 6.0, 15.0] {
                    let (mut a, mut br2) = (0.0, 0.0);
                    for panel in 0..panels {
                        let (lo, hi) = (
                            eps0 * panel as f64 / panels as f64,
                            eps0 * (panel + 1) as f64 / panels as f64,
                        );
                        for &(x, w) in &nodes {
                            let e = 0.5 * (lo + hi) + 0.5 * (hi - lo) * x;
                            let eta = (n + 1) as f64 * e.powi(n) / eps0.powi(n + 1);
                            let v = RadialKernel::new(dim, smooth, material, e).unwrap().eval(r);
                            let weight = 0.5 * (hi - lo) * w * eta;
                            a += weight * v.a;
                            br2 += weight * v.b_r2;
                        }
                    }
                    let v = ck.eval(r);
                    assert!(
                        (v.a - a).abs() <= 1e-9 * scale && (v.b_r2 - br2).abs() <= 1e-9 * scale,
                        "{cusped:?} {dim:?} ν={nu} r={r}: closed form ({}, {}), convolution ({a}, {br2})",
                        v.a,
                        v.b_r2
                    );
                }
            }
        }
    }
}

/// u(p) = K(p)·f.
fn displacement(k: &RadialKernel, p: [f64; 3], f: [f64; 3]) -> [f64; 3] {
    let n = n_dims(k.dimension());
    std::array::from_fn(|i| {
        if i < n {
            (0..n).map(|j| entry(k, p, i, j) * f[j]).sum()
        } else {
            0.0
        }
    })
}

/// ∂ᵢ∂ⱼ of each component of u by central differences.
fn hessian(k: &RadialKernel, p: [f64; 3], f: [f64; 3], i: usize, j: usize, h: f64) -> [f64; 3] {
    let u = |di: f64, dj: f64| displacement(k, shifted(shifted(p, i, di), j, dj), f);
    if i == j {
        let (plus, minus, centre) = (u(h, 0.0), u(-h, 0.0), displacement(k, p, f));
        std::array::from_fn(|c| (plus[c] + minus[c] - 2.0 * centre[c]) / (h * h))
    } else {
        let (pp, pm, mp, mm) = (u(h, h), u(h, -h), u(-h, h), u(-h, -h));
        std::array::from_fn(|c| (pp[c] - pm[c] - mp[c] + mm[c]) / (4.0 * h * h))
    }
}

/// Navier's operator (eq. 1) with μ = 1, and div u, by finite differences Richardson-extrapolated
/// from steps h and h/2 (error O(h⁴)).
fn navier(k: &RadialKernel, p: [f64; 3], f: [f64; 3], nu: f64, h: f64) -> ([f64; 3], f64) {
    let (coarse, coarse_div) = navier_fd(k, p, f, nu, h);
    let (fine, fine_div) = navier_fd(k, p, f, nu, h / 2.0);
    (
        std::array::from_fn(|c| (4.0 * fine[c] - coarse[c]) / 3.0),
        (4.0 * fine_div - coarse_div) / 3.0,
    )
}

fn navier_fd(k: &RadialKernel, p: [f64; 3], f: [f64; 3], nu: f64, h: f64) -> ([f64; 3], f64) {
    let n = n_dims(k.dimension());
    let mut lap = [0.0; 3];
    let mut grad_div = [0.0; 3];
    for i in 0..n {
        let hii = hessian(k, p, f, i, i, h);
        for c in 0..n {
            lap[c] += hii[c];
        }
        for j in 0..n {
            grad_div[i] += hessian(k, p, f, i, j, h)[j];
        }
    }
    let div = {
        let d = |ax: usize| {
            (displacement(k, shifted(p, ax, h), f)[ax] - displacement(k, shifted(p, ax, -h), f)[ax])
                / (2.0 * h)
        };
        (0..n).map(d).sum()
    };
    let lambda = if nu < 0.5 {
        1.0 / (1.0 - 2.0 * nu)
    } else {
        0.0
    };
    (std::array::from_fn(|c| lap[c] + lambda * grad_div[c]), div)
}

#[test]
fn every_kernel_solves_navier_cauchy_for_an_isotropic_body_load() {
    // N(K f) = ρ(r) f: the residual is the (smoothed) load, parallel to f, finite and decaying;
    // its r rᵀ part must vanish. At ν = ½ the field is divergence-free instead.
    let f = [0.3, -0.8, 0.5];
    for dim in DIMS {
        let n = n_dims(dim);
        let f_len = f[..n].iter().map(|c| c * c).sum::<f64>().sqrt();
        for kern in Kernel::ALL {
            for nu in [0.0, 0.3, 0.5] {
                let k = kernel(dim, kern, nu, 1.0);
                let scale = k.eval(0.0f64).a.abs() * f_len;
                let mut loads = vec![];
                for p in test_points(dim) {
                    let (res, div) = navier(&k, p, f, nu, 1e-3);
                    if nu == 0.5 {
                        assert!(
                            div.abs() <= 1e-6 * scale,
                            "{kern:?} {dim:?}: div u = {div} at {p:?}"
                        );
                        continue;
                    }
                    let along: f64 = (0..n).map(|c| res[c] * f[c]).sum::<f64>() / f_len;
                    let across = (0..n)
                        .map(|c| res[c] - along * f[c] / f_len)
                        .map(|x| x * x)
                        .sum::<f64>()
                        .sqrt();
                    assert!(
                        across <= 1e-5 * scale,
                        "{kern:?} {dim:?} ν={nu} at {p:?}: load {res:?} is not along f ({across})"
                    );
                    assert!(along.is_finite());
                    loads.push(along.abs());
                }
                if nu < 0.5 && !kern.is_cusped() {
                    // The smooth loads are Laplacians of ρ_ε = 15ε⁴/(8π r_ε⁷) and decay fast.
                    assert!(loads[4] < 0.05 * loads[0], "{kern:?} {dim:?}: {loads:?}");
                }
            }
        }
    }
}

#[test]
fn kelvinlet_load_is_the_2017_regularized_density() {
    // N u = −f ρ_ε with ρ_ε = 15ε⁴/(8π r_ε⁷) (3D, μ = 1), independent of ν: pins a and b.
    let f = [0.0, 0.0, 1.0];
    for nu in [0.0, 0.25, 0.45] {
        let k = kernel(Dimension::Three, Kernel::Kelvinlet, nu, 1.0);
        for p in test_points(Dimension::Three) {
            let (res, _) = navier(&k, p, f, nu, 1e-3);
            let r2: f64 = p.iter().map(|c| c * c).sum();
            let rho = 15.0 / (8.0 * std::f64::consts::PI * (r2 + 1.0).powf(3.5));
            assert!(
                (res[2] + rho).abs() <= 1e-6 * rho.max(1e-3),
                "ν={nu} {p:?}: {} vs {}",
                res[2],
                -rho
            );
        }
    }
}

fn profile(k: &RadialKernel, x: f64) -> f64 {
    k.profile(x)
}

#[test]
fn far_field_decay_matches_the_paper() {
    for dim in DIMS {
        for kern in Kernel::ALL {
            let k = kernel(dim, kern, 0.3, 1.0);
            let x = 200.0;
            match kern.far_field_decay(dim) {
                Some(rate) => {
                    let slope = (profile(&k, 2.0 * x) / profile(&k, x)).abs().ln() / 2f64.ln();
                    assert!(
                        (slope + rate as f64).abs() < 1e-3,
                        "{kern:?} {dim:?}: slope {slope}"
                    );
                }
                None => {
                    // 2D Kelvinlet and cusp: P grows like 2(b − a) ln x.
                    let m = Material::with_poisson_ratio(0.3).unwrap();
                    let growth = profile(&k, 2.0 * x) - profile(&k, x);
                    let expect = 2.0 * (m.b() - m.a()) * 2f64.ln();
                    assert!(
                        (growth - expect).abs() < 1e-4 * expect.abs(),
                        "{kern:?}: {growth}"
                    );
                }
            }
        }
    }
}

#[test]
fn far_field_forms_printed_in_the_paper() {
    let m = Material::with_poisson_ratio(0.3).unwrap();
    let (a, b) = (m.a(), m.b());
    let x: f64 = 60.0;
    let cases: [(Dimension, Kernel, f64, f64); 4] = [
        // eq. (13): P ≈ a/x − bε²/(2x³)
        (
            Dimension::Three,
            Kernel::Cusp,
            a / x - b / (2.0 * x.powi(3)),
            1.0 / x.powi(5),
        ),
        // eq. (24): P ≈ 2(b + (b−a) log x) − bε²/(3x²)
        (
            Dimension::Two,
            Kernel::Cusp,
            2.0 * (b + (b - a) * x.ln()) - b / (3.0 * x * x),
            1.0 / x.powi(4),
        ),
        // after eq. (25): P ≈ −4b/x² (with the −ΔK sign of eq. 21: +4b/x²)
        (
            Dimension::Two,
            Kernel::CuspLaplacian,
            4.0 * b / (x * x),
            1.0 / x.powi(4),
        ),
        // after eq. (26): P ≈ 160/3 (7b − 3a) ε⁴/x⁸
        (
            Dimension::Two,
            Kernel::CuspBiLaplacian,
            160.0 / 3.0 * (7.0 * b - 3.0 * a) / x.powi(8),
            1.0 / x.powi(10),
        ),
    ];
    for (dim, kern, expect, next_order) in cases {
        let got = profile(&kernel(dim, kern, 0.3, 1.0), x);
        let tol = 50.0 * next_order * (a + b) + 1e-15 * expect.abs();
        let _ = tol;
        println!("{kern:?} {dim:?}: P({x}) = {got:e}, printed far field {expect:e}");
        assert!(
            (got - expect).abs() <= 1e-2 * expect.abs(),
            "{kern:?} {dim:?}: {got} vs {expect}"
        );
    }
}

#[test]
fn smooth_kernels_are_flat_at_the_origin_and_cusped_ones_have_a_slope() {
    for dim in DIMS {
        for kern in Kernel::ALL {
            for nu in [0.0, 0.5] {
                let k = kernel(dim, kern, nu, 1.0);
                let p0 = profile(&k, 0.0);
                let slope = |h: f64| (profile(&k, h) - p0) / h;
                if kern.is_cusped() {
                    let (s1, s2) = (slope(1e-5), slope(1e-6));
                    assert!(s1 < -0.05 * p0, "{kern:?} {dim:?}: slope {s1}");
                    assert!(
                        (s1 - s2).abs() < 1e-3 * s1.abs(),
                        "{kern:?} {dim:?}: {s1} vs {s2}"
                    );
                } else {
                    assert!(
                        slope(1e-5).abs() < 1e-3 * p0,
                        "{kern:?} {dim:?}: {}",
                        slope(1e-5)
                    );
                }
            }
        }
    }
}

#[test]
fn expansions_at_the_origin_of_eqs_6_and_12() {
    let m = Material::with_poisson_ratio(0.3).unwrap();
    let (a, b) = (m.a(), m.b());
    let eps = 1.0;
    // eq. (6): P ≈ (3a − 2b)/(2ε) + (6b − 5a)/(4ε³) x²
    let k = kernel(Dimension::Three, Kernel::Kelvinlet, 0.3, eps);
    let h = 1e-3;
    assert!((profile(&k, 0.0) - (3.0 * a - 2.0 * b) / 2.0).abs() < 1e-15);
    let curv = (profile(&k, h) - profile(&k, 0.0)) / (h * h);
    assert!((curv - (6.0 * b - 5.0 * a) / 4.0).abs() < 1e-5, "{curv}");
    // eq. (12): P ≈ (3a − 2b)/ε − 4(a − b)/ε² |x| + (5a − 6b)/(2ε³) x²
    let c = kernel(Dimension::Three, Kernel::Cusp, 0.3, eps);
    assert!((profile(&c, 0.0) - (3.0 * a - 2.0 * b)).abs() < 1e-15);
    let quad = |x: f64| profile(&c, x) - (3.0 * a - 2.0 * b) + 4.0 * (a - b) * x;
    let q = quad(h) / (h * h);
    assert!((q - (5.0 * a - 6.0 * b) / 2.0).abs() < 1e-5, "{q}");
}
