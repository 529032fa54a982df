//! Layer profiles in z and the rheology of a sheared suspension.
//!
//! Per lattice layer k (node centres z = k + ½), averaged over the samples after the warm-up:
//! - Ht(z): cell volume per layer over the layer volume, all cells (wall layers included). The
//!   volume of a closed surface in the slab k ≤ z < k + 1 is ∮ g_k(z) n_z dA with
//!   g_k(z) = clamp(z − k, 0, 1) (divergence theorem); it is evaluated with g_k at each
//!   triangle's centroid, exact for triangles inside one layer, and the layers sum exactly to
//!   the enclosed volume.
//! - u_x(z) and the fluid stress σ^f_xz(z) (layer means of the nodes).
//! - Route (i), momentum balance: σ_xz(z) = σ^f_xz(z) − F^IB_x(above z)/(L_x L_y), with the
//!   force of layer k itself counted half. F^IB is the force of the suspension's cells on the
//!   fluid; the wall-layer anchors are external forces, like the walls, so their load is left
//!   out of it and counted in the wall stress instead ([`crate::scene::World::wall_stress`]).
//!   Between the wall layers route (i) is then constant in steady state and equals the wall
//!   stress (a conservation check).
//! - Route (ii), Batchelor: in bands of `band` layers, the band's mean fluid stress plus the
//!   stresslet of the cells whose vertex centroid lies in the band,
//!   −(1/V_band) Σ_cells Σ_v (x_v − x_c)_z F_v,x, with F_v the force the membrane puts on the
//!   fluid; the same over the central region L_z/4 < z < 3L_z/4 as one band.
//!
//! Rheology: γ̇_c from a least-squares line through the mean u_x(z) of the central layers (with
//! R²); σ_c the mean of route (i) over the central layers (the total shear stress there);
//! η/η0 = σ_c/(η0 γ̇_c), Ca = η0 γ̇ r/κ_S with the nominal γ̇ = 2U/L_z, and Ca* = σ_c r/κ_S.

use crate::scene::{Cells, World};

/// The time-averaged profiles and rheology, ready to plot or to write (HDF5, JSON).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Profiles {
    /// Layer centres z = k + ½.
    pub z: Vec<f64>,
    /// Haematocrit per layer (cell volume / layer volume), wall layers included.
    pub ht: Vec<f64>,
    /// Mean u_x per layer.
    pub ux: Vec<f64>,
    /// Mean fluid shear stress σ^f_xz per layer.
    pub sigma_fluid: Vec<f64>,
    /// Route (i): σ^f_xz(z) − F^IB_x(above z)/(L_x L_y) per layer.
    pub sigma_route1: Vec<f64>,
    /// Band centres of route (ii).
    pub band_z: Vec<f64>,
    /// Route (ii): band fluid stress plus the stresslet of the cells centred in the band.
    pub sigma_route2: Vec<f64>,
    /// Samples averaged.
    pub samples: u64,
    /// Central shear rate γ̇_c (slope of u_x(z) in the central region).
    pub shear_rate_central: f64,
    /// R² of that fit.
    pub shear_fit_r2: f64,
    /// Mean wall stress σ_wall (fluid and wall-layer anchors).
    pub wall_stress: f64,
    /// Route (ii) over the central region as one band.
    pub sigma_route2_central: f64,
    /// σ_c: the mean of route (i) over the central region.
    pub sigma_route1_central: f64,
    /// Largest |route (i) − its mean| over the fluid layers, relative to σ_wall.
    pub route1_spread: f64,
    /// Largest |route (i) − σ_c| over the central layers, relative to σ_c.
    pub stress_flatness: f64,
    /// η/η0 = σ_c/(η0 γ̇_c).
    pub eta_rel: f64,
    /// Bare Ca = η0 γ̇ r/κ_S (nominal γ̇).
    pub ca: f64,
    /// Effective Ca* = σ_c r/κ_S.
    pub ca_eff: f64,
}

/// Haematocrit from which a scene counts as a suspension whose η/η0 must exceed one.
pub const SUSPENSION_HT: f64 = 0.10;

/// Largest relative difference of the wall stress and route (ii) that passes without a warning:
/// they agree within a few per cent in steady state; 20 % is past any averaging noise.
pub const STRESS_ROUTES_TOLERANCE: f64 = 0.20;

impl Profiles {
    /// What is physically impossible or inconsistent in these averages, as (kind, message for
    /// a user); empty when all is well. `hematocrit` is the free cells' volume fraction.
    pub fn warnings(&self, hematocrit: f64) -> Vec<(&'static str, String)> {
        let mut w = Vec::new();
        if hematocrit >= SUSPENSION_HT && self.eta_rel.is_finite() && self.eta_rel < 1.0 {
            w.push((
                "eta_rel",
                format!(
                "eta_rel {:.3} < 1: a suspension cannot be thinner than its solvent; the stress \
                 or the central shear rate is wrong (compare stress_route2_central)",
                self.eta_rel
            ),
            ));
        }
        let (wall, r2) = (self.wall_stress, self.sigma_route2_central);
        let diff = (r2 - wall).abs() / wall.abs().max(1e-300);
        if wall != 0.0 && diff > STRESS_ROUTES_TOLERANCE {
            w.push((
                "stress_routes",
                format!(
                    "the wall stress {wall:.3e} and route (ii) {r2:.3e} differ by {:.0} %: the \
                 stress is not balanced (too short an average, or a run not yet steady)",
                    100.0 * diff
                ),
            ));
        }
        w
    }
}

/// Accumulates the layer profiles after the warm-up.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct ProfileObserver {
    nz: usize,
    band: usize,
    ht: Vec<f64>,
    ux: Vec<f64>,
    sf: Vec<f64>,
    s1: Vec<f64>,
    s2: Vec<f64>,
    wall: f64,
    s2c: f64,
    n: u64,
}

/// Least-squares line through (x, y): (slope, intercept, R²).
pub fn linear_fit(x: &[f64], y: &[f64]) -> (f64, f64, f64) {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    let slope = sxy / sxx;
    let r2 = if syy > 0.0 {
        sxy * sxy / (sxx * syy)
    } else {
        1.0
    };
    (slope, my - slope * mx, r2)
}

/// Cell volume per layer (length nz) of all cells, by the divergence theorem with each
/// triangle's centroid height (see the module doc).
pub fn cell_volume_per_layer(cells: &Cells, nz: usize) -> Vec<f64> {
    let mut full = vec![0.0; nz];
    let mut part = vec![0.0; nz];
    for c in 0..cells.n_cells {
        let x = cells.cell(c);
        for t in &cells.reference.triangles {
            let (p0, p1, p2) = (x[t[0] as usize], x[t[1] as usize], x[t[2] as usize]);
            let e1 = [p1[0] - p0[0], p1[1] - p0[1]];
            let e2 = [p2[0] - p0[0], p2[1] - p0[1]];
            let az = 0.5 * (e1[0] * e2[1] - e1[1] * e2[0]);
            let zc = (p0[2] + p1[2] + p2[2]) / 3.0;
            let (k, frac) = if zc <= 0.0 {
                (0, 0.0)
            } else if zc >= nz as f64 {
                (nz - 1, 1.0)
            } else {
                let k = zc.floor() as usize;
                (k, zc - k as f64)
            };
            full[k] += az;
            part[k] += az * frac;
        }
    }
    // V_k = part_k + Σ_{k' > k} full_k'.
    let mut v = vec![0.0; nz];
    let mut above = 0.0;
    for k in (0..nz).rev() {
        v[k] = part[k] + above;
        above += full[k];
    }
    v
}

impl ProfileObserver {
    /// Profiles for a box of `nz` layers, route (ii) in bands of about a cell diameter.
    pub fn new(nz: usize, radius: f64) -> ProfileObserver {
        let band = ((2.0 * radius).round() as usize).clamp(1, nz.max(1));
        let nb = nz.div_ceil(band);
        ProfileObserver {
            nz,
            band,
            ht: vec![0.0; nz],
            ux: vec![0.0; nz],
            sf: vec![0.0; nz],
            s1: vec![0.0; nz],
            s2: vec![0.0; nb],
            ..Default::default()
        }
    }

    /// Restarts the averages.
    pub fn restart(&mut self) {
        *self = ProfileObserver::new_like(self);
    }

    fn new_like(o: &ProfileObserver) -> ProfileObserver {
        ProfileObserver {
            nz: o.nz,
            band: o.band,
            ht: vec![0.0; o.nz],
            ux: vec![0.0; o.nz],
            sf: vec![0.0; o.nz],
            s1: vec![0.0; o.nz],
            s2: vec![0.0; o.s2.len()],
            ..Default::default()
        }
    }

    /// The instantaneous profiles now: (ht, ux, σ^f, route i, route ii per band, route ii central).
    #[allow(clippy::type_complexity)]
    pub fn instant(
        &self,
        world: &World,
        cells: &Cells,
    ) -> Option<(Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>, f64)> {
        let fluid = world.fluid.as_ref()?;
        let [nx, ny, nz] = fluid.size();
        let area = (nx * ny) as f64;
        let ht: Vec<f64> = cell_volume_per_layer(cells, nz)
            .into_iter()
            .map(|v| v / area)
            .collect();
        let ux = fluid.ux_profile();
        let sf = fluid.stress_xz_profile();
        // IB x-force per layer, less the anchors' load (an external force).
        let mut fl = vec![0.0; nz];
        if let Some(ff) = fluid.force_field() {
            for (k, slot) in fl.iter_mut().enumerate() {
                let mut s = 0.0;
                for j in 0..ny {
                    for i in 0..nx {
                        s += ff.fx[fluid.index(i, j, k)];
                    }
                }
                *slot = s - cells.anchor_load.layers.get(k).copied().unwrap_or(0.0);
            }
        }
        let mut s1 = vec![0.0; nz];
        let mut above = 0.0;
        for k in (0..nz).rev() {
            s1[k] = sf[k] - (above + 0.5 * fl[k]) / area;
            above += fl[k];
        }
        // Route (ii): stresslets by the band of the cell's vertex centroid.
        let nb = self.s2.len();
        let mut stresslet = vec![0.0; nb];
        let lz = nz as f64;
        let mut central = 0.0;
        let nv = cells.nv();
        for c in 0..cells.n_cells {
            let x = cells.cell(c);
            let f = &cells.f[c * nv..(c + 1) * nv];
            let cen = crate::membrane::geometry::vertex_centroid(x);
            let s: f64 = -x
                .iter()
                .zip(f)
                .map(|(p, g)| (p[2] - cen[2]) * g[0])
                .sum::<f64>();
            let b = ((cen[2].max(0.0) / self.band as f64) as usize).min(nb - 1);
            stresslet[b] += s;
            if cen[2] > lz / 4.0 && cen[2] < 0.75 * lz {
                central += s;
            }
        }
        let mut s2 = vec![0.0; nb];
        for (b, slot) in s2.iter_mut().enumerate() {
            let (k0, k1) = (b * self.band, ((b + 1) * self.band).min(nz));
            let mean_f = sf[k0..k1].iter().sum::<f64>() / (k1 - k0) as f64;
            *slot = mean_f + stresslet[b] / (area * (k1 - k0) as f64);
        }
        let cl: Vec<usize> = (0..nz)
            .filter(|&k| {
                let z = k as f64 + 0.5;
                z > lz / 4.0 && z < 0.75 * lz
            })
            .collect();
        let mean_fc = cl.iter().map(|&k| sf[k]).sum::<f64>() / cl.len().max(1) as f64;
        let s2c = mean_fc + central / (area * lz / 2.0);
        Some((ht, ux, sf, s1, s2, s2c))
    }

    /// Adds a sample (call after the warm-up).
    pub fn sample(&mut self, world: &World, cells: &Cells) {
        let Some((ht, ux, sf, s1, s2, s2c)) = self.instant(world, cells) else {
            return;
        };
        for (acc, v) in [
            (&mut self.ht, &ht),
            (&mut self.ux, &ux),
            (&mut self.sf, &sf),
            (&mut self.s1, &s1),
            (&mut self.s2, &s2),
        ] {
            for (a, b) in acc.iter_mut().zip(v) {
                *a += b;
            }
        }
        self.s2c += s2c;
        self.wall += world.wall_stress();
        self.n += 1;
    }

    /// The averages so far (None before the first sample).
    pub fn profiles(&self, world: &World) -> Option<Profiles> {
        if self.n == 0 {
            return None;
        }
        let n = self.n as f64;
        let avg = |v: &[f64]| v.iter().map(|x| x / n).collect::<Vec<f64>>();
        let nz = self.nz;
        let lz = nz as f64;
        let z: Vec<f64> = (0..nz).map(|k| k as f64 + 0.5).collect();
        let ux = avg(&self.ux);
        let s1 = avg(&self.s1);
        let (zc, uc): (Vec<f64>, Vec<f64>) = z
            .iter()
            .zip(&ux)
            .filter(|(z, _)| **z > lz / 4.0 && **z < 0.75 * lz)
            .map(|(a, b)| (*a, *b))
            .unzip();
        let (slope, _, r2) = if zc.len() >= 2 {
            linear_fit(&zc, &uc)
        } else {
            (f64::NAN, 0.0, f64::NAN)
        };
        let wall = self.wall / n;
        let s1c: Vec<f64> = z
            .iter()
            .zip(&s1)
            .filter(|(z, _)| **z > lz / 4.0 && **z < 0.75 * lz)
            .map(|(_, s)| *s)
            .collect();
        let s1_mean = s1.iter().sum::<f64>() / nz as f64;
        let spread =
            s1.iter().map(|s| (s - s1_mean).abs()).fold(0.0, f64::max) / wall.abs().max(1e-300);
        let sigma_c = s1c.iter().sum::<f64>() / s1c.len().max(1) as f64;
        let flatness =
            s1c.iter().map(|s| (s - sigma_c).abs()).fold(0.0, f64::max) / sigma_c.abs().max(1e-300);
        let plan = &world.plan;
        let (r, ks) = plan
            .cells
            .as_ref()
            .map_or((f64::NAN, f64::NAN), |c| (c.radius, c.kappa_s));
        let eta0 = plan.eta();
        Some(Profiles {
            band_z: (0..self.s2.len())
                .map(|b| ((b * self.band) as f64 + ((b + 1) * self.band).min(nz) as f64) / 2.0)
                .collect(),
            sigma_route2: avg(&self.s2),
            ht: avg(&self.ht),
            sigma_fluid: avg(&self.sf),
            sigma_route1: s1,
            samples: self.n,
            shear_rate_central: slope,
            shear_fit_r2: r2,
            wall_stress: wall,
            sigma_route2_central: self.s2c / n,
            sigma_route1_central: sigma_c,
            route1_spread: spread,
            stress_flatness: flatness,
            eta_rel: sigma_c / (eta0 * slope),
            ca: crate::units::capillary(eta0, plan.shear_rate(), r, ks),
            ca_eff: sigma_c * r / ks,
            z,
            ux,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// η/η0 < 1 is flagged for a suspension (not for a dilute scene), and so are stress routes
    /// more than 20 % apart; consistent figures give no warning.
    #[test]
    fn impossible_results_are_flagged() {
        let ok = Profiles {
            eta_rel: 3.0,
            wall_stress: 1e-3,
            sigma_route2_central: 1.1e-3,
            ..Default::default()
        };
        assert!(ok.warnings(0.45).is_empty());
        let thin = Profiles {
            eta_rel: 0.07,
            ..ok.clone()
        };
        assert_eq!(thin.warnings(0.45)[0].0, "eta_rel");
        assert!(thin.warnings(0.05).is_empty());
        let apart = Profiles {
            sigma_route2_central: 1.3e-3,
            ..ok
        };
        assert_eq!(apart.warnings(0.45)[0].0, "stress_routes");
    }

    /// A straight line is fitted exactly with R² = 1 (round-off).
    #[test]
    fn fit_of_a_line() {
        let x: Vec<f64> = (0..10).map(|k| k as f64 + 0.5).collect();
        let y: Vec<f64> = x.iter().map(|x| 0.3 - 0.02 * x).collect();
        let (s, b, r2) = linear_fit(&x, &y);
        assert!((s + 0.02).abs() < 1e-15 && (b - 0.3).abs() < 1e-14 && (r2 - 1.0).abs() < 1e-12);
    }
}
