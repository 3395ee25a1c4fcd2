//! Linear-elastic material and the validated parameters every kernel needs.

use std::fmt;

/// Why a set of brush or material parameters was refused.
///
/// Parameters are validated once, when a [`Material`] or brush is built, so the hot loops never
/// see a `Result`.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamError {
    /// The shear modulus μ must be finite and positive.
    ShearModulus(f64),
    /// The Poisson ratio ν must lie in [0, ½].
    PoissonRatio(f64),
    /// The brush scale ε must be finite and positive.
    Scale(f64),
    /// The sharpness must lie in [0, 1].
    Sharpness(f64),
    /// The locality must lie in [0, 2].
    Locality(f64),
    /// Affine brushes (twist, scale, pinch) exist only for the smooth kernels: sharpness must
    /// be 0 (the cusped kernels' gradients are discontinuous at the centre).
    AffineSharpness(f64),
    /// Affine brushes have no multi-scale presets (BiScale, TriScale); use the locality.
    AffineMultiScale,
    /// A scale brush's factor s must be finite and > −1 (s = −1 collapses the centre to a
    /// point, s < −1 turns it inside out).
    ScaleFactor(f64),
    /// A brush centre or displacement had a NaN or infinite component.
    NonFiniteVector(&'static str),
    /// A sparse pass needs strictly increasing indices inside the slice.
    BadIndices(String),
    /// An influence-radius tolerance must lie in (0, 1).
    Tolerance(f64),
    /// Input and output slices of a pass differ in length.
    LengthMismatch {
        /// Length of the rest positions.
        rest: usize,
        /// Length of the output.
        out: usize,
    },
    /// A flow needs at least one sub-step.
    SubSteps(usize),
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ShearModulus(v) => write!(f, "shear modulus μ must be finite and > 0, got {v}"),
            Self::PoissonRatio(v) => write!(f, "Poisson ratio ν must lie in [0, 0.5], got {v}"),
            Self::Scale(v) => write!(f, "brush scale ε must be finite and > 0, got {v}"),
            Self::Sharpness(v) => write!(f, "sharpness must lie in [0, 1], got {v}"),
            Self::Locality(v) => write!(f, "locality must lie in [0, 2], got {v}"),
            Self::AffineSharpness(v) => write!(
                f,
                "affine brushes (twist, scale, pinch) exist only for the smooth kernels: \
                 sharpness must be 0, got {v} (cusped gradients are discontinuous at the centre)"
            ),
            Self::AffineMultiScale => write!(
                f,
                "affine brushes have no multi-scale presets (bi-/tri-scale): use the locality"
            ),
            Self::ScaleFactor(v) => write!(
                f,
                "scale factor must be finite and > -1 (-1 collapses the centre), got {v}"
            ),
            Self::NonFiniteVector(what) => write!(f, "the brush {what} must be finite"),
            Self::BadIndices(why) => write!(f, "bad index list for a sparse pass: {why}"),
            Self::Tolerance(v) => write!(f, "tolerance must lie in (0, 1), got {v}"),
            Self::LengthMismatch { rest, out } => {
                write!(f, "rest has {rest} points but the output has {out}")
            }
            Self::SubSteps(n) => write!(f, "a flow needs at least one sub-step, got {n}"),
        }
    }
}

impl std::error::Error for ParamError {}

/// An isotropic linear-elastic material: shear modulus μ and Poisson ratio ν.
///
/// The kernels only see the two constants of eq. (3): a = 1/(4πμ) and b = a/(4(1−ν)).
/// ν = ½ is allowed (incompressible: the displacement is divergence-free).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    mu: f64,
    nu: f64,
}

impl Material {
    /// A validated material (μ > 0 finite, 0 ≤ ν ≤ ½).
    pub fn new(shear_modulus: f64, poisson_ratio: f64) -> Result<Self, ParamError> {
        if !(shear_modulus.is_finite() && shear_modulus > 0.0) {
            return Err(ParamError::ShearModulus(shear_modulus));
        }
        if !(poisson_ratio.is_finite() && (0.0..=0.5).contains(&poisson_ratio)) {
            return Err(ParamError::PoissonRatio(poisson_ratio));
        }
        Ok(Self {
            mu: shear_modulus,
            nu: poisson_ratio,
        })
    }

    /// μ = 1 with the given Poisson ratio: the paper's normalisation.
    pub fn with_poisson_ratio(poisson_ratio: f64) -> Result<Self, ParamError> {
        Self::new(1.0, poisson_ratio)
    }

    /// Shear modulus μ.
    pub fn shear_modulus(&self) -> f64 {
        self.mu
    }

    /// Poisson ratio ν.
    pub fn poisson_ratio(&self) -> f64 {
        self.nu
    }

    /// a = 1/(4πμ).
    pub fn a(&self) -> f64 {
        1.0 / (4.0 * std::f64::consts::PI * self.mu)
    }

    /// b = a/(4(1−ν)).
    pub fn b(&self) -> f64 {
        self.a() / (4.0 * (1.0 - self.nu))
    }
}

impl Default for Material {
    /// μ = 1, ν = 0.4: a soft, nearly incompressible rubber.
    fn default() -> Self {
        Self { mu: 1.0, nu: 0.4 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_follow_eq_3() {
        let m = Material::new(2.0, 0.25).unwrap();
        let a = 1.0 / (8.0 * std::f64::consts::PI);
        assert!((m.a() - a).abs() < 1e-18);
        assert!((m.b() - a / 3.0).abs() < 1e-18);
    }

    #[test]
    fn refuses_bad_parameters() {
        assert_eq!(Material::new(0.0, 0.3), Err(ParamError::ShearModulus(0.0)));
        assert!(Material::new(f64::NAN, 0.3).is_err());
        assert!(Material::new(1.0, 0.51).is_err());
        assert!(Material::new(1.0, -0.01).is_err());
        assert!(Material::new(1.0, f64::INFINITY).is_err());
        assert!(Material::new(1.0, 0.5).is_ok());
        assert!(Material::new(1.0, 0.0).is_ok());
    }
}
