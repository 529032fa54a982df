//! Global surface-area penalty (eq. 4 of the reference paper).
//!
//! E_A = (κ_A/2)(A − A0)²/A0 with A = Σ_t A_t; ∂E_A/∂x = κ_A (A − A0)/A0 · ∂A/∂x and, for the
//! triangle (a, b, c) with unit normal n̂, ∇_a A_t = ½ (x_b − x_c) × n̂ (and cyclic).
//! Source: Krüger et al. (2013); docs/model.md.

use serde::{Deserialize, Serialize};

/// Parameters of the global area penalty.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AreaParams {
    /// Global area modulus κ_A (energy per area; lattice units, or pN/µm in the stretch scene).
    /// Default 1. Penalises changes of the total membrane area.
    pub kappa_a: f64,
}

impl Default for AreaParams {
    fn default() -> Self {
        AreaParams { kappa_a: 1.0 }
    }
}

impl AreaParams {
    /// Energy at total area `a` for the reference area `a0`.
    #[inline(always)]
    pub fn energy(&self, a: f64, a0: f64) -> f64 {
        0.5 * self.kappa_a * (a - a0) * (a - a0) / a0
    }
    /// dE_A/dA: the factor multiplying ∂A/∂x in the force.
    #[inline(always)]
    pub fn tension(&self, a: f64, a0: f64) -> f64 {
        self.kappa_a * (a - a0) / a0
    }
}
