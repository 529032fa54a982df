//! The paper's Figs. 2, 4, 8 and 9: the Ca sweep of dense suspensions at several haematocrits
//! (soft and rigid cells) beside the single cell, as ordinary headless runs (one folder each),
//! then `paper.csv`, `paper.md` and `fig2/4/8/9.png/.svg` with the paper's fits.
//!
//! Ca is varied through the shear rate at fixed moduli, as in the paper (two rigidities, the
//! wall speed set). τ is chosen per run so that every run has the same particle Reynolds
//! number Re = γ̇ r²/ν = Ca κ_S r/ν²: at fixed τ a small Ca costs 1/Ca steps per strain, at fixed
//! Re only 1/√Ca, and inertia stays equally small everywhere (the paper neglects it).

mod cost;
mod figures;
mod plan;
mod report;
mod run;

pub use cost::*;
use figures::*;
pub use plan::*;
use report::*;
pub use run::*;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::{jeffery, run_or_resume, Exec, SingleCellSweep, Source, StudyFolder, RBC_ASPECT};
use crate::headless::{AppError, RunRequest};
use crate::io::plot::{Line, Panel, Style};
use crate::preset::{parse_value, Override};

/// The paper's critical effective capillary number of the tumbling-to-tank-treading crossover.
pub const CA_STAR_CR: f64 = 0.2;

/// Smallest τ used (BGK grows fragile below about 0.55, docs/stability.md).
pub const TAU_MIN: f64 = 0.55;

/// The paper's Fig. 2 fits (Ht, a, b, c) of "η/η0 = a + b Ca^c".
pub const VISCOSITY_FITS: [(f64, f64, f64, f64); 4] = [
    (0.35, 0.0, 2.0, 0.78),
    (0.45, 0.004, 2.4, 0.73),
    (0.55, 0.015, 3.4, 0.72),
    (0.65, 0.043, 5.0, 0.71),
];

/// The paper's viscosity fit at `ht` read as a stress law (docs/model.md): Ca* = a + b Ca^c, so
/// η/η0 = a/Ca + b Ca^(c−1); None for a haematocrit the paper did not fit.
pub fn paper_eta_rel(ht: f64, ca: f64) -> Option<f64> {
    VISCOSITY_FITS
        .iter()
        .find(|f| (f.0 - ht).abs() < 0.02)
        .map(|&(_, a, b, c)| a / ca + b * ca.powf(c - 1.0))
}

/// The paper's Fig. 9 fit a/b|max − 1 = 0.89 Ca*^0.9, as the Taylor deformation D = (a/b − 1)/(a/b + 1).
pub fn paper_taylor_d(ca_star: f64) -> f64 {
    let x = 0.89 * ca_star.powf(0.9);
    x / (2.0 + x)
}

/// Least-squares power law y = A x^B through the points with x, y > 0: (A, B), or None with
/// fewer than two such points (or all x equal).
pub fn power_fit(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let p: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if p.len() < 2 {
        return None;
    }
    let n = p.len() as f64;
    let (mx, my) = (
        p.iter().map(|q| q.0).sum::<f64>() / n,
        p.iter().map(|q| q.1).sum::<f64>() / n,
    );
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let b = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum::<f64>() / sxx;
    Some(((my - b * mx).exp(), b))
}

/// The x where y(x) first falls through `level` between neighbouring points (sorted by x),
/// interpolated linearly in ln x; None if it never does.
pub fn crossing(points: &[(f64, f64)], level: f64) -> Option<f64> {
    let mut p: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, y)| *x > 0.0 && y.is_finite())
        .collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    p.windows(2).find_map(|w| {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        (y0 >= level && y1 < level).then(|| {
            let t = (y0 - level) / (y0 - y1);
            (x0.ln() + t * (x1.ln() - x0.ln())).exp()
        })
    })
}

/// τ at the sweep's Reynolds number: ν = √(Ca κ_S r/Re), τ = ½ + 3ν, at least [`TAU_MIN`].
pub fn tau_for(ca: f64, kappa_s: f64, radius: f64, re: f64) -> f64 {
    (0.5 + 3.0 * (ca * kappa_s * radius / re).sqrt()).max(TAU_MIN)
}

/// Steps per unit strain: 1/γ̇ with γ̇ = Ca κ_S/(η0 r), η0 = ν = (τ − ½)/3 at ρ = 1.
pub fn steps_per_strain(ca: f64, kappa_s: f64, radius: f64, tau: f64) -> f64 {
    (tau - 0.5) / 3.0 * radius / (ca * kappa_s)
}
