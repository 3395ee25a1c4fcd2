//! The numbers that explain how brush profiles differ: the far-field decay (the slope of the
//! log-log plot, labelled as "O(1/r⁹)"), the radii where |P| falls to 1% and to 0.01% of the
//! tip, and whether the tip is cusped.

use kelvinlets::{BrushShape, Falloff};

/// What a profile's plot shows, in numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileFacts {
    /// |P(r)| = O(r⁻ᵏ) far away (see [`profile_decay`]).
    pub decay: u32,
    /// Beyond this radius (world units) |P| stays under 1% of P(0).
    pub radius_1_percent: f64,
    /// Beyond this radius |P| stays under 0.01% of P(0).
    pub radius_1e4: f64,
    /// The tip has a corner: P has a nonzero slope at 0⁺.
    pub cusped: bool,
}

impl ProfileFacts {
    /// The facts of `shape`'s grab profile.
    pub fn of(shape: &BrushShape) -> Self {
        Self {
            decay: profile_decay(shape),
            radius_1_percent: profile_radius(shape, 1e-2),
            radius_1e4: profile_radius(shape, 1e-4),
            cusped: is_cusped(shape.falloff()),
        }
    }

    /// `O(1/r⁹)`.
    pub fn decay_label(&self) -> String {
        decay_label(self.decay)
    }

    /// One line for a legend: `O(1/r⁹) · 1% at 2.31ε · 0.01% at 4.12ε · cusped tip`, radii
    /// in units of `eps`.
    pub fn summary(&self, eps: f64) -> String {
        format!(
            "{} · 1% at {}ε · 0.01% at {}ε · {} tip",
            self.decay_label(),
            short(self.radius_1_percent / eps),
            short(self.radius_1e4 / eps),
            if self.cusped { "cusped" } else { "smooth" }
        )
    }
}

/// Three significant digits, plain up to 10⁵.
pub fn short(v: f64) -> String {
    if !v.is_finite() || v == 0.0 {
        return format!("{v}");
    }
    let magnitude = v.abs().log10().floor();
    if (-2.0..5.0).contains(&magnitude) {
        format!("{v:.*}", (2.0 - magnitude).max(0.0) as usize)
    } else {
        format!("{v:.2e}")
    }
}

/// `O(1/r)`, `O(1/r³)`, `O(1/r⁹)`, `O(1/r¹⁰)`.
pub fn decay_label(k: u32) -> String {
    const DIGITS: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    if k == 1 {
        return "O(1/r)".into();
    }
    let power: String = k
        .to_string()
        .chars()
        .filter_map(|c| c.to_digit(10).and_then(|d| DIGITS.get(d as usize)))
        .collect();
    format!("O(1/r{power})")
}

/// The far-field decay of the profile P, |P| = O(r⁻ᵏ): the brush's, except for the
/// tri-scale preset at ν = 0, whose P decays two orders faster than its field.
///
/// A Kelvinlet's profile is P = a/r_ε + (a/2 − b)·ε²/r_ε³, which far away is
/// a/r − b·ε²/r³ + (3b/2 − 3a/8)·ε⁴/r⁵ plus O(r⁻⁷). The tri-scale weights cancel the 1/r
/// and ε²/r³ terms (Σw = Σwε² = 0), leaving (3b/2 − 3a/8)·Σwε⁴/r⁵, which vanishes at
/// b = a/4, that is ν = 0. The field across the pull, A alone, keeps its 1/r⁵ term at every
/// ν, so the brush's reach is still O(r⁻⁵).
pub fn profile_decay(shape: &BrushShape) -> u32 {
    let decay = shape.far_field_decay();
    if shape.falloff() == Falloff::TriScale && shape.material().poisson_ratio() == 0.0 {
        decay + 2
    } else {
        decay
    }
}

/// Whether the blend holds a cusped kernel (the only kernels with a corner at the tip).
pub fn is_cusped(falloff: Falloff) -> bool {
    matches!(falloff, Falloff::Sharp { sharpness, .. } if sharpness > 0.0)
}

/// The slope −ε·P′(0⁺), measured by a one-sided difference over 10⁻⁶ε: about zero for a
/// smooth tip (its P is 1 − O(x²)), of order one for a cusp.
pub fn tip_slope(shape: &BrushShape) -> f64 {
    let h = 1e-6 * shape.eps();
    (shape.profile(0.0) - shape.profile(h)) / 1e-6
}

/// The outermost radius where |P| = `tolerance` (P(0) = 1): beyond it |P| stays below, up
/// to 10⁷ε (and past that by the far-field decay). On a logarithmic grid from 10⁻³ε, 200
/// samples a decade, refined by bisection.
pub fn profile_radius(shape: &BrushShape, tolerance: f64) -> f64 {
    const PER_DECADE: f64 = 200.0;
    const DECADES: (f64, f64) = (-3.0, 7.0);
    let eps = shape.eps();
    let above = |r: f64| shape.profile(r).abs() > tolerance;
    let n = ((DECADES.1 - DECADES.0) * PER_DECADE) as usize;
    let at = |i: usize| eps * 10f64.powf(DECADES.0 + i as f64 / PER_DECADE);
    let last = at(n);
    if above(last) {
        let tail = shape.profile(last).abs();
        return last * (tail / tolerance).powf(1.0 / f64::from(shape.far_field_decay()));
    }
    let Some(i) = (0..n).rev().find(|&i| above(at(i))) else {
        return 0.0;
    };
    let (mut lo, mut hi) = (at(i), at(i + 1));
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if above(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compare::brushes::{NamedBrush, PRESETS, figure_11, parse_brush};
    use kelvinlets::Material;

    fn shape(name: &str, nu: f64) -> BrushShape {
        parse_brush(name)
            .unwrap()
            .shape(1.0, Material::new(1.0, nu).unwrap())
            .unwrap()
    }

    /// The log-log slope of |P| fitted by least squares over 100ε … 1000ε (over 20ε … 60ε
    /// for tri-scale at ν = 0, whose sum of Kelvinlets cancels to rounding beyond a few
    /// hundred ε where its P falls as r⁻⁷).
    fn fitted_slope(shape: &BrushShape) -> f64 {
        let noisy = profile_decay(shape) != shape.far_field_decay();
        let (from, decades) = if noisy {
            (20f64.log10(), 3f64.log10())
        } else {
            (2.0, 1.0)
        };
        let points: Vec<(f64, f64)> = (0..=40)
            .map(|i| {
                let r = shape.eps() * 10f64.powf(from + decades * i as f64 / 40.0);
                (r.ln(), shape.profile(r).abs().ln())
            })
            .collect();
        let n = points.len() as f64;
        let (sx, sy) = points
            .iter()
            .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x, b + y));
        let (mx, my) = (sx / n, sy / n);
        let num: f64 = points.iter().map(|&(x, y)| (x - mx) * (y - my)).sum();
        let den: f64 = points.iter().map(|&(x, _)| (x - mx) * (x - mx)).sum();
        num / den
    }

    #[test]
    fn the_slope_label_is_the_slope_fitted_far_away() {
        let mut brushes = figure_11();
        brushes.extend((0..PRESETS.len()).filter_map(NamedBrush::preset));
        brushes.push(parse_brush("s=0.5,l=1.5").unwrap());
        for brush in brushes {
            for nu in [0.0, 0.2, 0.3, 0.4, 0.5] {
                let s = brush.shape(1.0, Material::new(1.0, nu).unwrap()).unwrap();
                let facts = ProfileFacts::of(&s);
                let fitted = fitted_slope(&s);
                assert!(
                    (fitted + f64::from(facts.decay)).abs() < 0.1,
                    "{} at ν = {nu}: fitted slope {fitted}, label {}",
                    brush.label,
                    facts.decay_label()
                );
            }
        }
    }

    #[test]
    fn labels_use_superscripts() {
        assert_eq!(decay_label(1), "O(1/r)");
        assert_eq!(decay_label(3), "O(1/r³)");
        assert_eq!(decay_label(9), "O(1/r⁹)");
        assert_eq!(decay_label(10), "O(1/r¹⁰)");
    }

    #[test]
    fn kelvinlet_radii_follow_its_closed_form() {
        // ν = ½: b = a/2, P(x)/P(0) = ε/r_ε + ε³/(2r_ε³) − ε³/(2r_ε³) = ε/r_ε (eq. 5), so |P|
        // falls to t at r = ε·√(1/t² − 1)
        let s = shape("kelvinlet", 0.5);
        let facts = ProfileFacts::of(&s);
        for (got, t) in [(facts.radius_1_percent, 1e-2), (facts.radius_1e4, 1e-4)] {
            let expect = (1.0 / (t * t) - 1.0f64).sqrt();
            assert!((got / expect - 1.0).abs() < 1e-9, "{got} vs {expect}");
        }
        assert!(!facts.cusped);
    }

    #[test]
    fn the_radii_bound_the_profile_and_sit_inside_the_brush_reach() {
        for name in [
            "laplacian",
            "bilaplacian",
            "cusp",
            "cusp_bilaplacian",
            "triscale",
        ] {
            let s = shape(name, 0.4);
            for t in [1e-2, 1e-4] {
                let r = profile_radius(&s, t);
                assert!(
                    (s.profile(r).abs() - t).abs() < 1e-9,
                    "{name}: |P({r})| ≠ {t}"
                );
                for k in 1..200 {
                    let beyond = r * (1.0 + k as f64 * 0.05);
                    assert!(
                        s.profile(beyond).abs() <= t * (1.0 + 1e-9),
                        "{name} at {beyond}"
                    );
                }
                // the brush's reach bounds |u| in every direction, |P| along the pull only
                let reach = s.influence_radius(t).unwrap();
                assert!(r <= reach, "{name}: {r} beyond the reach {reach}");
            }
        }
    }

    #[test]
    fn cusped_tips_have_a_slope_and_smooth_ones_do_not() {
        for brush in figure_11()
            .into_iter()
            .chain([parse_brush("s=0.3,l=0.5").unwrap()])
        {
            let s = brush.shape(0.7, Material::new(1.0, 0.3).unwrap()).unwrap();
            let slope = tip_slope(&s);
            let facts = ProfileFacts::of(&s);
            if facts.cusped {
                assert!(slope > 0.1, "{}: slope {slope}", brush.label);
            } else {
                assert!(slope.abs() < 1e-4, "{}: slope {slope}", brush.label);
            }
        }
        assert!(ProfileFacts::of(&shape("cusp", 0.5)).cusped);
        assert!(!ProfileFacts::of(&shape("triscale", 0.5)).cusped);
    }

    #[test]
    fn tri_scale_at_nu_zero_has_a_faster_profile_than_field() {
        assert_eq!(ProfileFacts::of(&shape("triscale", 0.0)).decay, 7);
        assert_eq!(ProfileFacts::of(&shape("triscale", 0.25)).decay, 5);
        assert_eq!(shape("triscale", 0.0).far_field_decay(), 5);
    }

    #[test]
    fn numbers_are_short() {
        assert_eq!(short(2.3456), "2.35");
        assert_eq!(short(99.995), "100.0");
        assert_eq!(short(9876.4), "9876");
        assert_eq!(short(0.01234), "0.0123");
        assert_eq!(short(1.5e6), "1.50e6");
    }
}
