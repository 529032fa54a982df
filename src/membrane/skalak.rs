//! Skalak shear and dilation energy of the membrane (eq. 2 of the reference paper).
//!
//! w_S = (κ_S/12)(I1² + 2 I1 − 2 I2) + (κ_α/12) I2² per reference area, integrated over linear
//! triangles by `shear` (E_S = Σ_t A0_t w_S). Source: Skalak, Tozeren, Zarda & Chien, Biophys. J.
//! 13 (1973); Krüger et al., Comput. Math. Appl. 61 (2011). Small-strain surface shear modulus
//! G_s = κ_S/3; area-dilation modulus κ_S/3 + κ_α (for κ_α ≫ κ_S the area is nearly conserved).

use super::real::Real;
use super::shear::StrainEnergy;
use serde::{Deserialize, Serialize};

/// Parameters of the Skalak law.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SkalakParams {
    /// Shear modulus κ_S (energy per area; lattice units, or pN/µm = µN/m in the stretch scene).
    /// Default 0.02 (the paper's soft cell). Sets the resistance to in-plane shear: G_s = κ_S/3.
    pub kappa_s: f64,
    /// Dilation modulus κ_α (energy per area, units as κ_S). Default 1. Penalises local area
    /// change through I2.
    pub kappa_alpha: f64,
}

impl Default for SkalakParams {
    fn default() -> Self {
        SkalakParams {
            kappa_s: 0.02,
            kappa_alpha: 1.0,
        }
    }
}

impl SkalakParams {
    /// Energy density w_S(I1, I2) per reference area.
    pub fn energy_density(&self, i1: f64, i2: f64) -> f64 {
        self.density(i1, i2).0
    }
}

impl StrainEnergy for SkalakParams {
    #[inline(always)]
    fn density<R: Real>(&self, i1: R, i2: R) -> (R, R, R) {
        let c = R::splat;
        let ks = self.kappa_s;
        let ka = self.kappa_alpha;
        let w = c(ks / 12.0) * (i1 * i1 + c(2.0) * i1 - c(2.0) * i2) + c(ka / 12.0) * i2 * i2;
        // Constant quotients first: a division per triangle bounded the force sweep.
        let (k6, a6) = (c(ks / 6.0), c(ka / 6.0));
        (w, k6 * (i1 + c(1.0)), a6 * i2 - k6)
    }
}
