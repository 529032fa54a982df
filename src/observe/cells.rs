//! Cell observables of the paper (docs/model.md): inertia-ellipsoid semi-axes and orientation
//! ô, intrinsic orientation î, inclination θ, tumbling frequency ω̄ (unwrapped angle of ô),
//! membrane angular velocity ω*, flips of ô and î, order tensor Q, Taylor deformation D_a,
//! volume and area drift.
//!
//! Angles are tracked often enough that ô turns by less than about 0.05 rad between two
//! looks (every ⌊0.1/γ̇⌋ steps at most), so unwrapping is unambiguous; rates are Σ angle /
//! Σ time over the looks after the warm-up while the cell's centroid is in the central region.

use std::collections::VecDeque;
use std::f64::consts::PI;

use nalgebra::{Matrix3, SymmetricEigen};

use super::profiles::{ProfileObserver, Profiles};
use crate::membrane::geometry;
use crate::scene::{Cells, World};

/// Width of the θ histogram bins (degrees); 36 bins over [0°, 180°).
pub const THETA_BIN_DEG: f64 = 5.0;
/// Width of the D_a histogram bins; 50 bins over [0, 0.5) (the last bin takes larger D_a).
pub const TAYLOR_BIN: f64 = 0.01;
const N_THETA: usize = 36;
const N_TAYLOR: usize = 50;

/// The rigid-ellipsoid (Jeffery) inclination distribution P(θ) ∝ (p + 1/p)/(p cos²θ + sin²θ/p)
/// at the centres of the θ bins, normalised as a density per degree over [0°, 180°).
pub fn jeffery_theta_density(p: f64) -> Vec<f64> {
    let raw: Vec<f64> = (0..N_THETA)
        .map(|k| {
            let t = ((k as f64 + 0.5) * THETA_BIN_DEG).to_radians();
            (p + 1.0 / p) / (p * t.cos().powi(2) + t.sin().powi(2) / p)
        })
        .collect();
    let norm: f64 = raw.iter().sum::<f64>() * THETA_BIN_DEG;
    raw.into_iter().map(|v| v / norm).collect()
}

/// Per-cell angle bookkeeping.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
struct Track {
    /// Last raw angle of ô in the shear plane, atan2(o_z, o_x) (a director: mod π).
    phi_o: f64,
    /// Last raw angle of î, atan2(i_z, i_x) (a vector: mod 2π).
    phi_i: f64,
    /// Unwrapped turn of ô since the warm-up (radians, sign of −φ: positive with the vorticity).
    turn_o: f64,
    /// Unwrapped turn of î since the warm-up.
    turn_i: f64,
    /// Σ turn of ô and Σ time while in the central region, after the warm-up.
    rate_angle: f64,
    rate_time: f64,
    /// Turn of ô and time since the last sample (for the time series).
    sample_angle: f64,
    sample_time: f64,
}

/// Wraps an angle difference into (−period/2, period/2].
fn wrap(d: f64, period: f64) -> f64 {
    let mut d = d % period;
    if d > period / 2.0 {
        d -= period;
    } else if d <= -period / 2.0 {
        d += period;
    }
    d
}

/// One look at a cell.
#[derive(Clone, Copy, Debug)]
pub struct CellShape {
    /// Semi-axes a ≥ b ≥ c.
    pub semi_axes: [f64; 3],
    /// Orientation ô (unit, sign arbitrary).
    pub o: [f64; 3],
    /// Intrinsic orientation î (unit).
    pub i: [f64; 3],
    /// Volume centroid.
    pub centroid: [f64; 3],
    /// Volume.
    pub volume: f64,
}

/// Looks at cell `c`.
pub fn shape(cells: &Cells, c: usize) -> CellShape {
    let x = cells.cell(c);
    let e = geometry::inertia_ellipsoid(x, &cells.reference.triangles);
    CellShape {
        semi_axes: e.semi_axes,
        o: e.orientation(),
        i: geometry::intrinsic_orientation(x, &cells.reference.labels),
        centroid: e.centroid,
        volume: e.volume,
    }
}

/// Inclination θ in degrees, in [0, 180): 90° lies flat in the flow.
pub fn inclination_deg(o: [f64; 3]) -> f64 {
    let t = o[2].atan2(o[0]).to_degrees();
    t.rem_euclid(180.0)
}

/// Order tensor contribution ½(3 o oᵀ − I).
fn order_term(o: [f64; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|a, b| 0.5 * (3.0 * o[a] * o[b] - if a == b { 1.0 } else { 0.0 }))
}

/// Largest eigenvalue and its eigenvector.
pub fn order_parameter(q: &Matrix3<f64>) -> (f64, [f64; 3]) {
    let e = SymmetricEigen::new(*q);
    let mut k = 0;
    for j in 1..3 {
        if e.eigenvalues[j] > e.eigenvalues[k] {
            k = j;
        }
    }
    let v = e.eigenvectors.column(k);
    (e.eigenvalues[k], [v[0], v[1], v[2]])
}

/// Accumulators of the cell observables.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct CellObserver {
    tracks: Vec<Track>,
    started: bool,
    last_look_step: u64,
    /// Steps between looks.
    pub look_every: u64,
    warmup_strain: f64,
    lz: f64,
    rest: [f64; 3],
    rest_volume: f64,
    rest_area: f64,
    // Averages after the warm-up (restart after a live change).
    q_sum: Matrix3<f64>,
    q_n: f64,
    d_sum: f64,
    d_n: f64,
    omega_star_sum: f64,
    omega_star_n: f64,
    q_window: VecDeque<(f64, Matrix3<f64>, f64)>,
    /// Largest relative volume drift seen.
    pub volume_drift_max: f64,
    /// Largest relative area drift seen.
    pub area_drift_max: f64,
    /// Cell-averaged semi-axes at the last sample.
    pub semi_axes: [f64; 3],
    /// Counts of θ of the central cells after the warm-up, bins of [`THETA_BIN_DEG`].
    #[serde(default)]
    theta_hist: Vec<f64>,
    /// Counts of D_a of the central cells after the warm-up, bins of [`TAYLOR_BIN`].
    #[serde(default)]
    taylor_hist: Vec<f64>,
    /// Layer profiles and rheology (scenes with a fluid).
    #[serde(default)]
    profiles: Option<ProfileObserver>,
    /// Smallest distance between vertices of different cells seen (packing and samples).
    #[serde(default)]
    pub min_vertex_distance: Option<f64>,
}

/// Column names of the cell observables in the time series.
pub const COLUMNS: &[&str] = &[
    "a",
    "b",
    "c",
    "theta_deg",
    "omega_over_shear",
    "omega_star_over_shear",
    "d_a",
    "order_q",
    "flips_ie",
    "flips_orient",
    "volume_drift",
];

impl CellObserver {
    /// Starts observing the cells of a world.
    pub fn new(world: &World, cells: &Cells) -> CellObserver {
        let g = world.shear_rate();
        let look_every = if g > 0.0 {
            ((0.1 / g).floor() as u64).clamp(1, world.plan.run.sample_every)
        } else {
            world.plan.run.sample_every
        };
        let mut o = CellObserver {
            tracks: vec![Track::default(); cells.free_cells()],
            started: false,
            last_look_step: world.step,
            look_every,
            warmup_strain: world.plan.run.warmup_strain,
            lz: world.plan.box_size.map(|b| b[2] as f64).unwrap_or(0.0),
            rest: cells.rest_semi_axes,
            rest_volume: cells.rest_volume,
            rest_area: cells.rest_area,
            q_sum: Matrix3::zeros(),
            q_n: 0.0,
            d_sum: 0.0,
            d_n: 0.0,
            omega_star_sum: 0.0,
            omega_star_n: 0.0,
            q_window: VecDeque::new(),
            volume_drift_max: 0.0,
            area_drift_max: 0.0,
            semi_axes: cells.rest_semi_axes,
            theta_hist: vec![0.0; N_THETA],
            taylor_hist: vec![0.0; N_TAYLOR],
            profiles: world
                .fluid
                .as_ref()
                .filter(|_| cells.n_cells > 1)
                .map(|f| ProfileObserver::new(f.size()[2], cells.rest_semi_axes[0])),
            min_vertex_distance: cells.placement.as_ref().map(|p| p.min_vertex_distance),
        };
        for c in 0..cells.free_cells() {
            let s = shape(cells, c);
            o.tracks[c].phi_o = s.o[2].atan2(s.o[0]);
            o.tracks[c].phi_i = s.i[2].atan2(s.i[0]);
        }
        o
    }

    fn central(&self, z: f64) -> bool {
        z > self.lz / 4.0 && z < 0.75 * self.lz
    }

    /// Restarts the averages (after a live change): rates, Q, D_a, ω*, flips.
    pub fn restart(&mut self) {
        for t in &mut self.tracks {
            t.turn_o = 0.0;
            t.turn_i = 0.0;
            t.rate_angle = 0.0;
            t.rate_time = 0.0;
        }
        self.q_sum = Matrix3::zeros();
        self.q_n = 0.0;
        self.d_sum = 0.0;
        self.d_n = 0.0;
        self.omega_star_sum = 0.0;
        self.omega_star_n = 0.0;
        self.q_window.clear();
        self.theta_hist.iter_mut().for_each(|v| *v = 0.0);
        self.taylor_hist.iter_mut().for_each(|v| *v = 0.0);
        if let Some(p) = self.profiles.as_mut() {
            p.restart();
        }
    }

    /// Updates the angle tracks; call after every step (it looks only every `look_every`).
    pub fn look(&mut self, world: &World, cells: &Cells, force: bool) {
        if !force && !world.step.is_multiple_of(self.look_every) {
            return;
        }
        let dt = (world.step - self.last_look_step) as f64;
        if dt <= 0.0 {
            return;
        }
        self.last_look_step = world.step;
        let after_warmup = world.strain >= self.warmup_strain;
        if after_warmup && !self.started {
            self.started = true;
        }
        for c in 0..cells.free_cells() {
            let s = shape(cells, c);
            let t = &mut self.tracks[c];
            let po = s.o[2].atan2(s.o[0]);
            let pi_ = s.i[2].atan2(s.i[0]);
            // Positive with the vorticity (turning +z towards +x decreases atan2(z, x)).
            let dpo = -wrap(po - t.phi_o, PI);
            let dpi = -wrap(pi_ - t.phi_i, 2.0 * PI);
            t.phi_o = po;
            t.phi_i = pi_;
            t.sample_angle += dpo;
            t.sample_time += dt;
            if after_warmup {
                t.turn_o += dpo;
                t.turn_i += dpi;
                if s.centroid[2] > self.lz / 4.0 && s.centroid[2] < 0.75 * self.lz {
                    t.rate_angle += dpo;
                    t.rate_time += dt;
                }
            }
        }
    }

    /// The time-series values of [`COLUMNS`] now (also accumulates the averages).
    pub fn sample(&mut self, world: &World, cells: &Cells) -> Vec<f64> {
        self.look(world, cells, true);
        let g = world.shear_rate();
        let after_warmup = world.strain >= self.warmup_strain;
        let n = cells.free_cells().max(1) as f64;
        let many = cells.free_cells() > 1;
        let mut axes = [0.0; 3];
        let mut theta = 0.0;
        let mut d_a = 0.0;
        let mut omega_star = 0.0;
        let mut q_now = Matrix3::zeros();
        let mut n_central: f64 = 0.0;
        let mut vdrift: f64 = 0.0;
        let mut omega = 0.0;
        let mut omega_n = 0.0;
        let areas = |c: usize| geometry::area(cells.cell(c), &cells.reference.triangles);
        if cells.n_cells > 1 && cells.min_distance.is_finite() {
            let m = self.min_vertex_distance.unwrap_or(f64::INFINITY);
            self.min_vertex_distance = Some(m.min(cells.min_distance));
        }
        for c in cells.free_cells()..cells.n_cells {
            let v = geometry::volume(cells.cell(c), &cells.reference.triangles);
            vdrift = vdrift.max((v - self.rest_volume).abs() / self.rest_volume);
        }
        for c in 0..cells.free_cells() {
            let s = shape(cells, c);
            for (a, sa) in axes.iter_mut().zip(s.semi_axes) {
                *a += sa / n;
            }
            vdrift = vdrift.max((s.volume - self.rest_volume).abs() / self.rest_volume);
            self.area_drift_max = self
                .area_drift_max
                .max((areas(c) - self.rest_area).abs() / self.rest_area);
            let t = &mut self.tracks[c];
            if t.sample_time > 0.0 && g > 0.0 {
                omega += t.sample_angle / t.sample_time / g;
                omega_n += 1.0;
            }
            t.sample_angle = 0.0;
            t.sample_time = 0.0;
            if !self.central(s.centroid[2]) && many {
                continue;
            }
            n_central += 1.0;
            let th = inclination_deg(s.o);
            theta += th;
            let [a, b, _] = s.semi_axes;
            let (ra, rb) = (a / self.rest[0], b / self.rest[1]);
            let d = (ra - rb) / (ra + rb);
            d_a += d;
            if after_warmup {
                let kt = ((th / THETA_BIN_DEG) as usize).min(N_THETA - 1);
                self.theta_hist[kt] += 1.0;
                let kd = ((d.max(0.0) / TAYLOR_BIN) as usize).min(N_TAYLOR - 1);
                self.taylor_hist[kd] += 1.0;
            }
            q_now += order_term(s.o);
            // ω* = L_y / (a c γ̇), with r and v relative to the centre and its velocity.
            let x = cells.cell(c);
            let u = cells.cell_u(c);
            let va = crate::membrane::mesh::vertex_areas(x, &cells.reference.triangles);
            let atot: f64 = va.iter().sum();
            let mut uc = [0.0; 3];
            for (w, a) in u.iter().zip(&va) {
                for k in 0..3 {
                    uc[k] += w[k] * a / atot;
                }
            }
            let l = geometry::angular_momentum(x, u, &va, s.centroid, uc);
            if g > 0.0 {
                omega_star += l[1] / (s.semi_axes[0] * s.semi_axes[2] * g);
            }
        }
        self.semi_axes = axes;
        self.volume_drift_max = self.volume_drift_max.max(vdrift);
        if after_warmup {
            if let Some(p) = self.profiles.as_mut() {
                p.sample(world, cells);
            }
        }
        let nc = n_central.max(1.0);
        let (theta, d_a, omega_star) = (theta / nc, d_a / nc, omega_star / nc);
        let q_now = q_now / nc;
        if after_warmup && n_central > 0.0 {
            self.q_sum += q_now;
            self.q_n += 1.0;
            self.d_sum += d_a;
            self.d_n += 1.0;
            self.omega_star_sum += omega_star;
            self.omega_star_n += 1.0;
        }
        self.q_window.push_back((world.strain, q_now, 1.0));
        while let Some((s0, _, _)) = self.q_window.front() {
            if world.strain - s0 > 1.0 {
                self.q_window.pop_front();
            } else {
                break;
            }
        }
        let mut qw = Matrix3::zeros();
        let mut wn = 0.0;
        for (_, q, w) in &self.q_window {
            qw += q * *w;
            wn += w;
        }
        let (q_win, _) = order_parameter(&(qw / wn.max(1.0)));
        let (fi, fo) = self.flips();
        vec![
            axes[0],
            axes[1],
            axes[2],
            theta,
            if omega_n > 0.0 {
                omega / omega_n
            } else {
                f64::NAN
            },
            omega_star,
            d_a,
            q_win,
            fi as f64,
            fo as f64,
            vdrift,
        ]
    }

    /// (flips of ô, flips of î) since the warm-up, summed over cells.
    pub fn flips(&self) -> (u64, u64) {
        let ie = self
            .tracks
            .iter()
            .map(|t| (t.turn_o.abs() / PI).floor() as u64)
            .sum();
        let orient = self
            .tracks
            .iter()
            .map(|t| (t.turn_i.abs() / PI).floor() as u64)
            .sum();
        (ie, orient)
    }

    /// Cell-averaged tumbling frequency ω̄/γ̇ after the warm-up (Σ angle / Σ time).
    pub fn omega_over_shear(&self, shear_rate: f64) -> Option<f64> {
        let a: f64 = self.tracks.iter().map(|t| t.rate_angle).sum();
        let t: f64 = self.tracks.iter().map(|t| t.rate_time).sum();
        (t > 0.0 && shear_rate > 0.0).then(|| a / t / shear_rate)
    }

    /// The layer profiles and rheology averaged so far (None without a fluid, for a single
    /// cell, or before the first sample after the warm-up).
    pub fn profiles(&self, world: &World) -> Option<Profiles> {
        self.profiles.as_ref()?.profiles(world)
    }

    /// The θ histogram as a density per degree (bins of [`THETA_BIN_DEG`]), with the Jeffery
    /// reference at the same bin centres; None before the first sample after the warm-up.
    pub fn theta_density(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        let nt: f64 = self.theta_hist.iter().sum();
        (nt > 0.0).then(|| {
            (
                self.theta_hist
                    .iter()
                    .map(|v| v / (nt * THETA_BIN_DEG))
                    .collect(),
                jeffery_theta_density(self.rest[0] / self.rest[2]),
            )
        })
    }

    /// The D_a histogram as a density (bins of [`TAYLOR_BIN`]).
    pub fn taylor_density(&self) -> Option<Vec<f64>> {
        let nd: f64 = self.taylor_hist.iter().sum();
        (nd > 0.0).then(|| {
            self.taylor_hist
                .iter()
                .map(|v| v / (nd * TAYLOR_BIN))
                .collect()
        })
    }

    /// Summary keys.
    pub fn summary(&self, world: &World, m: &mut serde_json::Map<String, serde_json::Value>) {
        use serde_json::json;
        let g = world.shear_rate();
        let put = |m: &mut serde_json::Map<String, serde_json::Value>, k: &str, v: Option<f64>| {
            if let Some(v) = v.filter(|v| v.is_finite()) {
                m.insert(k.into(), json!(v));
            }
        };
        put(m, "omega_over_shear", self.omega_over_shear(g));
        put(
            m,
            "omega_star_over_shear",
            (self.omega_star_n > 0.0).then(|| self.omega_star_sum / self.omega_star_n),
        );
        let (fi, fo) = self.flips();
        m.insert("flips_ie".into(), json!(fi));
        m.insert("flips_orient".into(), json!(fo));
        if fo > 0 {
            m.insert("flip_ratio".into(), json!(fi as f64 / fo as f64));
        }
        if self.q_n > 0.0 {
            let (q, n) = order_parameter(&(self.q_sum / self.q_n));
            m.insert("order_q".into(), json!(q));
            m.insert("theta_mean_deg".into(), json!(inclination_deg(n)));
        }
        put(
            m,
            "taylor_d_mean",
            (self.d_n > 0.0).then(|| self.d_sum / self.d_n),
        );
        m.insert("semi_axes".into(), json!(self.semi_axes));
        if let Some(c) = world.cells.as_ref() {
            m.insert("cells".into(), json!(c.free_cells()));
            m.insert("wall_cells".into(), json!(c.wall_cells));
            if let Some(b) = world.plan.box_size {
                m.insert("hematocrit".into(), json!(c.hematocrit(b)));
            }
            if let Some(p) = c.placement.as_ref() {
                m.insert("placement".into(), json!(p));
            }
        }
        put(m, "min_vertex_distance", self.min_vertex_distance);
        if let (Some(c), Some(b)) = (world.cells.as_ref(), world.plan.box_size) {
            if c.n_cells > 1 {
                let inside =
                    crate::scene::overlap::intruders(&c.x, c.nv(), &c.reference.triangles, b);
                m.insert("vertices_inside".into(), json!(inside.len()));
            }
        }
        let nt: f64 = self.theta_hist.iter().sum();
        if nt > 0.0 {
            let p_theta: Vec<f64> = self
                .theta_hist
                .iter()
                .map(|v| v / (nt * THETA_BIN_DEG))
                .collect();
            m.insert("theta_bin_deg".into(), json!(THETA_BIN_DEG));
            m.insert("p_theta".into(), json!(p_theta));
            m.insert(
                "p_theta_jeffery".into(),
                json!(jeffery_theta_density(self.rest[0] / self.rest[2])),
            );
        }
        let nd: f64 = self.taylor_hist.iter().sum();
        if nd > 0.0 {
            let p_d: Vec<f64> = self
                .taylor_hist
                .iter()
                .map(|v| v / (nd * TAYLOR_BIN))
                .collect();
            let mut k = 0;
            for j in 1..N_TAYLOR {
                if self.taylor_hist[j] > self.taylor_hist[k] {
                    k = j;
                }
            }
            let mode = (k as f64 + 0.5) * TAYLOR_BIN;
            m.insert("taylor_bin".into(), json!(TAYLOR_BIN));
            m.insert("p_taylor_d".into(), json!(p_d));
            m.insert("taylor_d_mode".into(), json!(mode));
            m.insert("a_over_b_mode".into(), json!((1.0 + mode) / (1.0 - mode)));
        }
        if let Some(p) = self.profiles(world) {
            for (k, v) in [
                ("shear_rate_central", p.shear_rate_central),
                ("shear_fit_r2", p.shear_fit_r2),
                ("eta_rel", p.eta_rel),
                ("ca", p.ca),
                ("ca_eff", p.ca_eff),
                ("stress_route2_central", p.sigma_route2_central),
                ("stress_route1_central", p.sigma_route1_central),
                ("stress_route1_spread", p.route1_spread),
                ("stress_flatness", p.stress_flatness),
                ("wall_stress_mean", p.wall_stress),
            ] {
                put(m, k, Some(v));
            }
            m.insert("profiles".into(), json!(p));
        }
        m.insert("volume_drift_max".into(), json!(self.volume_drift_max));
        m.insert("area_drift_max".into(), json!(self.area_drift_max));
    }
}

/// The cross-section of a closed mesh with the plane y = `y0`, as (x, z) segments: what the
/// paper's Fig. 5 draws, and what the TUI shows.
pub fn cross_section(x: &[[f64; 3]], triangles: &[[u32; 3]], y0: f64) -> Vec<[[f64; 2]; 2]> {
    let mut segs = Vec::new();
    for t in triangles {
        let p = [x[t[0] as usize], x[t[1] as usize], x[t[2] as usize]];
        let mut pts = [[0.0; 2]; 2];
        let mut n = 0;
        for e in 0..3 {
            let (a, b) = (p[e], p[(e + 1) % 3]);
            let (da, db) = (a[1] - y0, b[1] - y0);
            if (da < 0.0) != (db < 0.0) && n < 2 {
                let s = da / (da - db);
                pts[n] = [a[0] + s * (b[0] - a[0]), a[2] + s * (b[2] - a[2])];
                n += 1;
            }
        }
        if n == 2 {
            segs.push(pts);
        }
    }
    segs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrapping() {
        assert!((wrap(3.0, PI) - (3.0 - PI)).abs() < 1e-15);
        assert!((wrap(-3.0, 2.0 * PI) + 3.0).abs() < 1e-15);
        assert_eq!(inclination_deg([0.0, 0.0, 1.0]), 90.0);
        assert_eq!(inclination_deg([0.0, 0.0, -1.0]), 90.0);
        // Leaning into the extensional quadrant (o towards −x, +z) gives θ > 90°.
        assert!(inclination_deg([-0.5, 0.0, 0.8]) > 90.0);
    }

    /// A perfectly aligned set of directors has Q_> = 1; an isotropic set (the three axes)
    /// has Q_> = 0 (round-off).
    #[test]
    fn order() {
        let q = order_term([0.0, 0.0, 1.0]);
        assert!((order_parameter(&q).0 - 1.0).abs() < 1e-14);
        let iso = (order_term([1.0, 0.0, 0.0])
            + order_term([0.0, 1.0, 0.0])
            + order_term([0.0, 0.0, 1.0]))
            / 3.0;
        assert!(order_parameter(&iso).0.abs() < 1e-14);
    }
}
