//! Global volume penalty (eq. 5 of the reference paper).
//!
//! E_V = (κ_V/2)(V − V0)²/V0 with V = Σ_t y_a·(y_b × y_c)/6 over outward triangles, y = x − x_ref
//! for any fixed point x_ref (the enclosed volume of a closed surface does not depend on it; the
//! cell model takes its first vertex, which keeps round-off independent of where the cell is);
//! ∇_a of one triangle's term is (y_b × y_c)/6. Source: Krüger et al. (2013); docs/model.md.

use serde::{Deserialize, Serialize};

/// Parameters of the global volume penalty.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct VolumeParams {
    /// Global volume modulus κ_V (energy per volume; lattice units, or pN/µm² = Pa in the
    /// stretch scene). Default 1. Penalises changes of the enclosed volume.
    pub kappa_v: f64,
}

impl Default for VolumeParams {
    fn default() -> Self {
        VolumeParams { kappa_v: 1.0 }
    }
}

impl VolumeParams {
    /// Energy at volume `v` for the reference volume `v0`.
    #[inline(always)]
    pub fn energy(&self, v: f64, v0: f64) -> f64 {
        0.5 * self.kappa_v * (v - v0) * (v - v0) / v0
    }
    /// dE_V/dV: the pressure-like factor multiplying ∂V/∂x in the force.
    #[inline(always)]
    pub fn pressure(&self, v: f64, v0: f64) -> f64 {
        self.kappa_v * (v - v0) / v0
    }
}
