//! Optical-tweezers stretching of a single red blood cell without fluid (Mills, Qie, Dao, Lim &
//! Suresh, Mech. Chem. Biosyst. 1 (2004); Dao, Lim & Suresh, J. Mech. Phys. Solids 51 (2003)).
//!
//! The `end_fraction` of vertices with the largest x (resp. smallest x) of the undeformed cell —
//! the two ends of the pull axis x in the cell's plane — carry a total force +F x̂ (resp. −F x̂),
//! spread equally over that end's vertices. Static equilibrium of the membrane energy (the same
//! `CellModel` as in the flow scenes) under these loads is found with FIRE (Bitzek et al., PRL 97,
//! 170201 (2006)), continuing from the previous force of the ladder. Convergence: the largest
//! residual vertex force |F_int + F_ext| divided by max(F, 1 pN) below `tolerance`. Reported:
//! the axial diameter (extent along x) and the transverse diameter (extent along y).
//!
//! Units: µm and pN throughout, so energies are in pN·µm = 1e-18 J, κ_S, κ_α and κ_A in
//! pN/µm = µN/m = 1e-6 N/m, κ_B in pN·µm = 1e-18 N m, κ_V in pN/µm² = Pa. `params_from_si`
//! converts from SI.
//!
//! Default moduli (`healthy_params`): κ_S = 3 G_s = 18 µN/m, i.e. G_s = 6 µN/m, the upper end
//! of the measured small-strain range (2.5–6 µN/m: Hénon et al. 1999 found 2.5, Mills et al.
//! 2004 fitted μ0 = 5.3 with a strain-hardening law). The upper end is chosen because this model
//! (Skalak shear, rim patches pulled) is softer at large strain than Mills' cells: at 200 pN it
//! gives an axial diameter of ≈ 15 µm against their ≈ 12–13 µm, and κ_S = 15.9 (μ0 = 5.3) gives
//! ≈ 15.5 µm. κ_α = 50 κ_S (the paper's ratio); κ_B = 2·10⁻¹⁹ N m; κ_A = 500 µN/m and
//! κ_V = 1000 Pa as penalties, which keep area and volume within 0.2 % at 200 pN for the
//! default and within 2.5 % even for κ_S = 5 µN/m.

use super::cell::{CellModel, MembraneParams, ShearLaw};
use super::geometry;
use super::mesh::Mesh;
use serde::{Deserialize, Serialize};

/// Shear modulus κ_S of the default stretching cell, pN/µm (= 3 G_s with G_s = 6 µN/m).
pub const DEFAULT_KAPPA_S_PN_PER_UM: f64 = 18.0;

/// Converts SI moduli to the µm–pN system of the stretch scene: κ_S, κ_α, κ_A in N/m, κ_B in N m,
/// κ_V in N/m² (Pa).
pub fn params_from_si(
    shear_law: ShearLaw,
    kappa_s: f64,
    kappa_alpha: f64,
    kappa_b: f64,
    kappa_a: f64,
    kappa_v: f64,
) -> MembraneParams {
    // 1 N/m = 1e12 pN / 1e6 µm = 1e6 pN/µm; 1 N m = 1e12 pN · 1e6 µm = 1e18 pN µm;
    // 1 N/m² = 1e12 pN / 1e12 µm² = 1 pN/µm².
    MembraneParams {
        shear_law,
        kappa_s: kappa_s * 1e6,
        kappa_alpha: kappa_alpha * 1e6,
        area_barrier: 0.0,
        fold_barrier: 0.0,
        kappa_b: kappa_b * 1e18,
        kappa_a: kappa_a * 1e6,
        kappa_v,
    }
}

/// Healthy-cell moduli in µm–pN units for a given κ_S (pN/µm): Skalak, κ_α = 50 κ_S,
/// κ_B = 2e-19 N m = 0.2 pN µm, κ_A = 500 pN/µm, κ_V = 1000 pN/µm² (Pa).
pub fn healthy_params(kappa_s_pn_per_um: f64) -> MembraneParams {
    params_from_si(
        ShearLaw::Skalak,
        kappa_s_pn_per_um * 1e-6,
        50.0 * kappa_s_pn_per_um * 1e-6,
        2e-19,
        500e-6,
        1000.0,
    )
}

/// Configuration of a stretching run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StretchConfig {
    /// Cell radius R, µm. Default 3.91 (rest diameter 7.82 µm).
    pub radius_um: f64,
    /// Geodesic mesh frequency n (20 n² triangles). Default 9.
    pub mesh_frequency: usize,
    /// Membrane moduli in µm–pN units (see the module doc). Default `healthy_params(18)`.
    pub params: MembraneParams,
    /// The force on each end, pN, in the order run (each continues from the previous one).
    /// Default 0, 25, …, 200.
    pub forces_pn: Vec<f64>,
    /// Fraction of the vertices held by each end (by extreme x). Default 0.05.
    pub end_fraction: f64,
    /// Convergence: max residual vertex force / max(F, 1 pN). Default 1e-4.
    pub tolerance: f64,
    /// Maximum FIRE iterations per force. Default 200 000.
    pub max_iter: usize,
}

impl Default for StretchConfig {
    fn default() -> Self {
        StretchConfig {
            radius_um: 3.91,
            mesh_frequency: 9,
            params: healthy_params(DEFAULT_KAPPA_S_PN_PER_UM),
            forces_pn: (0..=8).map(|k| 25.0 * k as f64).collect(),
            end_fraction: 0.05,
            tolerance: 1e-4,
            max_iter: 200_000,
        }
    }
}

/// The equilibrium of one force of the ladder.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct StretchPoint {
    /// Force on each end, pN.
    pub force_pn: f64,
    /// Extent along the pull axis x, µm.
    pub axial_um: f64,
    /// Extent across the pull in the cell's plane, µm: along the major principal axis of the
    /// vertices' (y, z) spread (y for the undeformed cell; it follows the cell if the free
    /// rigid rotation about the pull axis turns it).
    pub transverse_um: f64,
    /// Extent across the pull normal to the cell's plane, µm (the cell's thickness).
    pub thickness_um: f64,
    /// FIRE iterations used.
    pub iterations: usize,
    /// Final max residual vertex force / max(F, 1 pN).
    pub residual: f64,
    /// Whether the residual reached `tolerance` within `max_iter`.
    pub converged: bool,
    /// Relative change of the total area, (A − A0)/A0.
    pub area_change: f64,
    /// Relative change of the volume, (V − V0)/V0.
    pub volume_change: f64,
}

/// Vertex indices of the two ends: the `fraction` of vertices with the largest and with the
/// smallest x (ties at the threshold included, so symmetric meshes give symmetric ends).
pub fn end_vertices(x: &[[f64; 3]], fraction: f64) -> (Vec<usize>, Vec<usize>) {
    let n = x.len();
    let k = ((fraction * n as f64).round() as usize).clamp(1, n / 2);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| x[j][0].total_cmp(&x[i][0]));
    let span = x[order[0]][0] - x[order[n - 1]][0];
    let tol = 1e-9 * span;
    let hi = x[order[k - 1]][0] - tol;
    let lo = x[order[n - k]][0] + tol;
    let plus = (0..n).filter(|&i| x[i][0] >= hi).collect();
    let minus = (0..n).filter(|&i| x[i][0] <= lo).collect();
    (plus, minus)
}

/// Unit directions ⟂ x of the largest and smallest spread of the vertices in the (y, z) plane.
fn cross_section_axes(x: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let n = x.len() as f64;
    let my = x.iter().map(|q| q[1]).sum::<f64>() / n;
    let mz = x.iter().map(|q| q[2]).sum::<f64>() / n;
    let (mut syy, mut syz, mut szz) = (0.0, 0.0, 0.0);
    for q in x {
        let (dy, dz) = (q[1] - my, q[2] - mz);
        syy += dy * dy;
        syz += dy * dz;
        szz += dz * dz;
    }
    // major axis angle of the 2×2 covariance
    let phi = 0.5 * (2.0 * syz).atan2(syy - szz);
    let (s, c) = phi.sin_cos();
    ([0.0, c, s], [0.0, -s, c])
}

/// Runs the force ladder and returns one equilibrium per force.
pub fn run_stretch(cfg: &StretchConfig) -> Vec<StretchPoint> {
    let mesh = Mesh::rbc(cfg.radius_um, cfg.mesh_frequency);
    let model = CellModel::new(&mesh, cfg.params);
    let (plus, minus) = end_vertices(&mesh.positions, cfg.end_fraction);
    let nv = mesh.n_vertices();
    let mut x = mesh.positions.clone();
    let mut v = vec![[0.0; 3]; nv];
    let mut f = vec![[0.0; 3]; nv];
    let p = &cfg.params;
    let l = mesh.mean_edge_length();
    // Stiffest local mode ~ (κ_S + κ_α) + κ_B/l² (per unit vertex mass); global penalties are
    // softer per vertex. FIRE's time step is capped well below the stability limit 2/ω_max.
    let k_est = 4.0 * (p.kappa_s + p.kappa_alpha)
        + 0.1 * p.kappa_a
        + 0.3 * p.kappa_v
        + 20.0 * p.kappa_b / (l * l);
    let dt_max = 0.5 / k_est.sqrt();
    let mut out = Vec::with_capacity(cfg.forces_pn.len());
    for &force in &cfg.forces_pn {
        let scale = force.abs().max(1.0);
        let fp = force / plus.len() as f64;
        let fm = force / minus.len() as f64;
        let eval = |x: &[[f64; 3]], f: &mut [[f64; 3]]| -> f64 {
            f.iter_mut().for_each(|q| *q = [0.0; 3]);
            model.forces(x, f);
            for &i in &plus {
                f[i][0] += fp;
            }
            for &i in &minus {
                f[i][0] -= fm;
            }
            f.iter()
                .map(|q| q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
                .fold(0.0, f64::max)
                .sqrt()
        };
        // FIRE
        let (n_min, f_inc, f_dec, alpha0, f_alpha) = (5usize, 1.1, 0.5, 0.1, 0.99);
        let mut dt = 0.1 * dt_max;
        let mut alpha = alpha0;
        let mut n_pos = 0usize;
        v.iter_mut().for_each(|q| *q = [0.0; 3]);
        let mut res = eval(&x, &mut f);
        let mut it = 0usize;
        while res > cfg.tolerance * scale && it < cfg.max_iter {
            it += 1;
            let mut pw = 0.0;
            let mut vv = 0.0;
            let mut ff = 0.0;
            for (a, b) in v.iter().zip(f.iter()) {
                for k in 0..3 {
                    pw += a[k] * b[k];
                    vv += a[k] * a[k];
                    ff += b[k] * b[k];
                }
            }
            if pw > 0.0 {
                n_pos += 1;
                if n_pos > n_min {
                    dt = (dt * f_inc).min(dt_max);
                    alpha *= f_alpha;
                }
                let mix = alpha * (vv / ff).sqrt();
                for (a, b) in v.iter_mut().zip(f.iter()) {
                    for k in 0..3 {
                        a[k] = (1.0 - alpha) * a[k] + mix * b[k];
                    }
                }
            } else {
                n_pos = 0;
                dt *= f_dec;
                alpha = alpha0;
                for (q, a) in x.iter_mut().zip(v.iter_mut()) {
                    for k in 0..3 {
                        q[k] -= 0.5 * dt * a[k];
                        a[k] = 0.0;
                    }
                }
            }
            for ((q, a), b) in x.iter_mut().zip(v.iter_mut()).zip(f.iter()) {
                for k in 0..3 {
                    a[k] += dt * b[k];
                    q[k] += dt * a[k];
                }
            }
            res = eval(&x, &mut f);
        }
        let ext = |dir: [f64; 3]| {
            let (lo, hi) = x.iter().fold((f64::MAX, f64::MIN), |(lo, hi), q| {
                let s = q[0] * dir[0] + q[1] * dir[1] + q[2] * dir[2];
                (lo.min(s), hi.max(s))
            });
            hi - lo
        };
        let (across, normal) = cross_section_axes(&x);
        let a = geometry::area(&x, &mesh.triangles);
        let vol = geometry::volume(&x, &mesh.triangles);
        out.push(StretchPoint {
            force_pn: force,
            axial_um: ext([1.0, 0.0, 0.0]),
            transverse_um: ext(across),
            thickness_um: ext(normal),
            iterations: it,
            residual: res / scale,
            converged: res <= cfg.tolerance * scale,
            area_change: a / model.reference_area() - 1.0,
            volume_change: vol / model.reference_volume() - 1.0,
        });
    }
    out
}
