//! Neo-Hookean in-plane membrane law (a zero-thickness incompressible neo-Hookean sheet).
//!
//! w_NH = (κ_S/6)(I1 − 1 + 1/(I2 + 1)) per reference area, integrated over linear triangles by
//! `shear`. Source: Ramanujan & Pozrikidis, J. Fluid Mech. 361 (1998); Barthès-Biesel, Diaz &
//! Dhenin, J. Fluid Mech. 460 (2002); docs/model.md. κ_S is the surface Young modulus
//! E_s = 3 G_s, so the small-strain shear modulus is G_s = κ_S/3 (surface Poisson ratio ½).

use super::real::Real;
use super::shear::StrainEnergy;
use serde::{Deserialize, Serialize};

/// Parameters of the neo-Hookean law.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NeoHookeanParams {
    /// Surface Young modulus κ_S = E_s = 3 G_s (energy per area; lattice units, or pN/µm in the
    /// stretch scene). Default 0.02. Sets the resistance to shear and dilation together.
    pub kappa_s: f64,
}

impl Default for NeoHookeanParams {
    fn default() -> Self {
        NeoHookeanParams { kappa_s: 0.02 }
    }
}

impl NeoHookeanParams {
    /// Energy density w_NH(I1, I2) per reference area.
    pub fn energy_density(&self, i1: f64, i2: f64) -> f64 {
        self.density(i1, i2).0
    }
}

impl StrainEnergy for NeoHookeanParams {
    #[inline(always)]
    fn density<R: Real>(&self, i1: R, i2: R) -> (R, R, R) {
        let c = R::splat;
        let k = self.kappa_s / 6.0;
        let j2 = c(1.0) / (i2 + c(1.0));
        (c(k) * (i1 - c(1.0) + j2), c(k), c(-k) * j2 * j2)
    }
}
