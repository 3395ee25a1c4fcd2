//! Profiles sampled for a plot, linear and log-log, with their colours and the facts that
//! explain them: what the brush panel's plot and the SVG export both draw.

use super::quantities::ProfileFacts;
use kelvinlets::BrushShape;

/// The colours of overlaid curves, in order (sRGB): the first is the brush being edited.
pub const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [23, 190, 207],
];

/// The linear plot's range of x/ε.
pub const LINEAR_RANGE: (f64, f64) = (-5.0, 5.0);
/// The log-log plot's range of log₁₀ x/ε.
pub const LOG_RANGE: (f64, f64) = (-2.0, 3.0);
/// Where the log-log plot stops drawing a curve: |P| below 10⁻¹² (rounding, or a zero).
pub const LOG_FLOOR: f64 = -12.0;

/// One profile, sampled.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// The legend's name.
    pub label: String,
    /// sRGB.
    pub color: [u8; 3],
    /// (x/ε, P/P(0)) over [`LINEAR_RANGE`]; x = 0 is a sample, so a cusp keeps its point.
    pub linear: Vec<[f64; 2]>,
    /// (log₁₀ x/ε, log₁₀ |P|) over [`LOG_RANGE`], clamped below at [`LOG_FLOOR`].
    pub log: Vec<[f64; 2]>,
    /// Slope, radii and tip, where the curve is a grab profile.
    pub facts: Option<ProfileFacts>,
    /// ε, the radii's unit.
    pub eps: f64,
}

impl Curve {
    /// The curve of `profile` (normalised to 1 at 0, x in world units) at scale `eps`:
    /// `linear_samples` + 1 points on the linear plot, `log_samples` + 1 on the log-log one.
    pub fn sample(
        label: impl Into<String>,
        color: [u8; 3],
        eps: f64,
        profile: impl Fn(f64) -> f64,
        (linear_samples, log_samples): (usize, usize),
    ) -> Self {
        let linear_samples = linear_samples.max(2) & !1; // even: x = 0 is the middle sample
        let (lo, hi) = LINEAR_RANGE;
        let linear = (0..=linear_samples)
            .map(|i| {
                let t = lo + (hi - lo) * i as f64 / linear_samples as f64;
                [t, profile(t * eps)]
            })
            .collect();
        let (lo, hi) = LOG_RANGE;
        let log = (0..=log_samples.max(1))
            .map(|i| {
                let t = lo + (hi - lo) * i as f64 / log_samples.max(1) as f64;
                let p = profile(eps * 10f64.powf(t)).abs();
                [t, p.log10().max(LOG_FLOOR)]
            })
            .collect();
        Self {
            label: label.into(),
            color,
            linear,
            log,
            facts: None,
            eps,
        }
    }

    /// A grab profile with its facts; `samples` as in [`Curve::sample`].
    pub fn of_shape(
        label: impl Into<String>,
        color: [u8; 3],
        shape: &BrushShape,
        samples: (usize, usize),
    ) -> Self {
        let mut curve = Self::sample(label, color, shape.eps(), |x| shape.profile(x), samples);
        curve.facts = Some(ProfileFacts::of(shape));
        curve
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kelvinlets::{Falloff, Material};

    #[test]
    fn samples_hit_the_tip_and_the_ends() {
        let shape = BrushShape::new(
            2.0,
            Material::new(1.0, 0.5).unwrap(),
            Falloff::Sharp {
                sharpness: 0.0,
                locality: 0.0,
            },
        )
        .unwrap();
        let c = Curve::of_shape("k", PALETTE[0], &shape, (161, 120));
        assert_eq!(
            c.linear.len(),
            161,
            "rounded down to an even count, plus one"
        );
        assert_eq!(c.linear[80][0], 0.0);
        assert!((c.linear[80][1] - 1.0).abs() < 1e-12);
        assert_eq!(c.linear[0][0], -5.0);
        assert_eq!(c.linear[160][0], 5.0);
        // ν = ½ Kelvinlet: P = ε/r_ε, so at x = 1000ε log₁₀ P ≈ −3
        let last = c.log.last().unwrap();
        assert_eq!(last[0], 3.0);
        assert!((last[1] + 3.0).abs() < 1e-6, "{last:?}");
        assert_eq!(c.facts.unwrap().decay, 1);
    }
}
