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
    /// Modulus κ_c of the barrier against local area collapse (energy per area). Default 0,
    /// the paper's law. See [`AREA_BARRIER_ONSET`].
    #[serde(default)]
    pub area_barrier: f64,
}

/// Area ratio a = A/A0 below which the collapse barrier acts: 1/√3, where the Skalak law's own
/// resistance to compression, ∂w/∂a = κ_α a(a² − 1)/3 (at κ_S = 0), is largest and beyond which
/// it falls to zero at a = 0, so a triangle pressed past it collapses with nothing to stop it.
/// The barrier adds κ_c (a_c − a)²/a per reference area for a < a_c (nothing above), whose
/// resistance κ_c (a_c²/a² − 1) grows without bound; κ_c ≥ 0.018 κ_α makes the sum's resistance
/// grow monotonically under compression.
pub const AREA_BARRIER_ONSET: f64 = 0.577_350_269_189_625_8;

impl Default for SkalakParams {
    fn default() -> Self {
        SkalakParams {
            kappa_s: 0.02,
            kappa_alpha: 1.0,
            area_barrier: 0.0,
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
        let (w1, w2) = (k6 * (i1 + c(1.0)), a6 * i2 - k6);
        if self.area_barrier == 0.0 {
            return (w, w1, w2);
        }
        // a = √(1 + I2); d = (a_c − a)⁺; w_c = κ_c d²/a, ∂w_c/∂I2 = −κ_c d (a_c + a)/(2a³).
        let ac = c(AREA_BARRIER_ONSET);
        let a = (c(1.0) + i2).max(c(1e-12)).sqrt();
        let d = (ac - a).max(c(0.0));
        let kc = c(self.area_barrier);
        let wc = kc * d * d / a;
        let w2c = c(-0.5 * self.area_barrier) * d * (ac + a) / (a * a * a);
        (w + wc, w1, w2 + w2c)
    }
}
