//! One-term Ogden hyperelasticity, incompressible, uniaxial.

use serde::{Deserialize, Serialize};

/// One-term Ogden material in the Miller/Budday convention, where `mu` is the
/// initial shear modulus: `W = (2 mu / alpha^2)(l1^alpha + l2^alpha + l3^alpha - 3)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ogden {
    /// Initial shear modulus `mu`, Pa.
    pub mu_pa: f64,
    /// Ogden exponent `alpha`, dimensionless (negative for brain tissue).
    pub alpha: f64,
}

impl Ogden {
    /// Nominal (first Piola) uniaxial stress at stretch `l`, Pa:
    /// `P(l) = (2 mu / alpha)(l^(alpha-1) - l^(-alpha/2-1))`.
    /// Zero at `l = 1`; `P'(1) = 3 mu`.
    #[inline]
    pub fn nominal_stress_pa(&self, stretch: f64) -> f64 {
        let a = self.alpha;
        (2.0 * self.mu_pa / a) * (stretch.powf(a - 1.0) - stretch.powf(-0.5 * a - 1.0))
    }

    /// Derivative `dP/dl` at stretch `l`, Pa.
    pub fn stiffness_pa(&self, stretch: f64) -> f64 {
        let a = self.alpha;
        (2.0 * self.mu_pa / a)
            * ((a - 1.0) * stretch.powf(a - 2.0) + (0.5 * a + 1.0) * stretch.powf(-0.5 * a - 2.0))
    }
}
