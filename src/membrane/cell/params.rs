//! The cell model's parameters: the shear law and the moduli, and the energy breakdown.

use super::*;

/// Which in-plane shear law a cell uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShearLaw {
    /// Skalak (eq. 2 of the paper), with a separate dilation modulus κ_α.
    #[default]
    Skalak,
    /// Neo-Hookean; κ_α is ignored.
    NeoHookean,
}

/// The membrane moduli of one cell model. Units: lattice units in flow scenes; in the stretch
/// scene µm and pN (κ_S, κ_α, κ_A in pN/µm = µN/m, κ_B in pN·µm = 1e-18 J, κ_V in pN/µm² = Pa).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MembraneParams {
    /// In-plane law. Default Skalak.
    pub shear_law: ShearLaw,
    /// Shear modulus κ_S (energy per area). Default 0.02 (the paper's soft cell); G_s = κ_S/3.
    pub kappa_s: f64,
    /// Skalak dilation modulus κ_α (energy per area). Default 1; unused by the neo-Hookean law.
    pub kappa_alpha: f64,
    /// Modulus of the Skalak law's barrier against local area collapse (energy per area; acts
    /// on triangles below 1/√3 of their rest area, `skalak::AREA_BARRIER_ONSET`). Default 0,
    /// the paper's law; unused by the neo-Hookean law.
    pub area_barrier: f64,
    /// Bending modulus κ_B (energy). Default 0.004.
    pub kappa_b: f64,
    /// Modulus of the barrier against folds (energy; acts on edges whose facets' normals are
    /// more than 90° apart, `bending::fold_barrier`). Default 0, the paper's law.
    pub fold_barrier: f64,
    /// Global area modulus κ_A (energy per area). Default 1.
    pub kappa_a: f64,
    /// Global volume modulus κ_V (energy per volume). Default 1.
    pub kappa_v: f64,
}

impl Default for MembraneParams {
    fn default() -> Self {
        MembraneParams {
            shear_law: ShearLaw::Skalak,
            kappa_s: 0.02,
            kappa_alpha: 1.0,
            area_barrier: 0.0,
            kappa_b: 0.004,
            fold_barrier: 0.0,
            kappa_a: 1.0,
            kappa_v: 1.0,
        }
    }
}

impl MembraneParams {
    /// The paper's rigid "r" cell: (κ_S, κ_B, κ_α, κ_A, κ_V) = (0.06, 0.012, 1, 1, 1), Skalak.
    pub fn paper_rigid() -> Self {
        MembraneParams {
            kappa_s: 0.06,
            kappa_b: 0.012,
            ..Default::default()
        }
    }
    /// The Skalak parameters of these moduli.
    pub fn skalak(&self) -> SkalakParams {
        SkalakParams {
            kappa_s: self.kappa_s,
            kappa_alpha: self.kappa_alpha,
            area_barrier: self.area_barrier,
        }
    }
    /// The neo-Hookean parameters of these moduli.
    pub fn neo_hookean(&self) -> NeoHookeanParams {
        NeoHookeanParams {
            kappa_s: self.kappa_s,
        }
    }
    /// The bending parameters.
    pub fn bending(&self) -> BendingParams {
        BendingParams {
            kappa_b: self.kappa_b,
            fold_barrier: self.fold_barrier,
        }
    }
    /// The global area parameters.
    pub fn area(&self) -> AreaParams {
        AreaParams {
            kappa_a: self.kappa_a,
        }
    }
    /// The global volume parameters.
    pub fn volume(&self) -> VolumeParams {
        VolumeParams {
            kappa_v: self.kappa_v,
        }
    }
    /// Whether the shear term contributes at all.
    pub fn shear_active(&self) -> bool {
        match self.shear_law {
            ShearLaw::Skalak => self.kappa_s != 0.0 || self.kappa_alpha != 0.0,
            ShearLaw::NeoHookean => self.kappa_s != 0.0,
        }
    }
}

/// The energy of a cell term by term (for diagnostics).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct EnergyBreakdown {
    /// Shear + dilation energy E_S (Skalak or neo-Hookean).
    pub shear: f64,
    /// Bending energy E_B.
    pub bending: f64,
    /// Global area penalty E_A.
    pub area: f64,
    /// Global volume penalty E_V.
    pub volume: f64,
}

impl EnergyBreakdown {
    /// E_S + E_B + E_A + E_V.
    pub fn total(&self) -> f64 {
        self.shear + self.bending + self.area + self.volume
    }
}
