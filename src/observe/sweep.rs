//! One point of a parameter sweep from the time series: after a change of γ̇ or κ_S the run
//! settles for `settle` strain units, then the samples of the next `average` strain units are
//! averaged into a [`SweepPoint`] (ω̄/γ̇, ω*/γ̇, flips, Q_>, θ̄, D_a against Ca and Ca*).
//! The runner feeds it; the workbench and headless runs share it.

use super::Sample;

pub use crate::preset::{AVERAGE_STRAIN, SETTLE_STRAIN};

/// The columns of `sweep.csv`, in order.
pub const CSV_COLUMNS: [&str; 14] = [
    "ca",
    "ca_eff",
    "shear_rate",
    "kappa_s",
    "kappa_b",
    "omega_over_shear",
    "omega_star_over_shear",
    "flip_ratio",
    "order_q",
    "theta_mean_deg",
    "taylor_d_mean",
    "strain_from",
    "strain_to",
    "direction",
];

/// One point of the phase diagram: the parameters and the averages over one window.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepPoint {
    /// Bare capillary number.
    pub ca: f64,
    /// Effective capillary number from the mean wall stress.
    pub ca_eff: f64,
    /// Shear rate (lattice units).
    pub shear_rate: f64,
    /// Shear modulus.
    pub kappa_s: f64,
    /// Bending modulus.
    pub kappa_b: f64,
    /// Mean tumbling frequency over the shear rate.
    pub omega_over_shear: f64,
    /// Mean membrane rotation over the shear rate.
    pub omega_star_over_shear: f64,
    /// Flips of the shape axis over flips of the membrane in the window (NaN without flips).
    pub flip_ratio: f64,
    /// Mean order Q_>.
    pub order_q: f64,
    /// Mean inclination, degrees.
    pub theta_mean_deg: f64,
    /// Mean Taylor deformation D_a.
    pub taylor_d_mean: f64,
    /// Strain at which the window began.
    pub strain_from: f64,
    /// Strain at which it ended.
    pub strain_to: f64,
    /// "up", "down" or "manual".
    pub direction: String,
}

impl SweepPoint {
    /// The point as a `sweep.csv` row (empty fields for undefined values).
    pub fn csv_row(&self) -> String {
        let f = |x: f64| {
            if x.is_finite() {
                format!("{x}")
            } else {
                String::new()
            }
        };
        [
            self.ca,
            self.ca_eff,
            self.shear_rate,
            self.kappa_s,
            self.kappa_b,
            self.omega_over_shear,
            self.omega_star_over_shear,
            self.flip_ratio,
            self.order_q,
            self.theta_mean_deg,
            self.taylor_d_mean,
            self.strain_from,
            self.strain_to,
        ]
        .iter()
        .map(|x| f(*x))
        .chain([self.direction.clone()])
        .collect::<Vec<_>>()
        .join(",")
    }
}

/// The parameters a point is measured at (from the plan at the change).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointParams {
    /// Bare capillary number.
    pub ca: f64,
    /// Shear rate.
    pub shear_rate: f64,
    /// Shear modulus.
    pub kappa_s: f64,
    /// Bending modulus.
    pub kappa_b: f64,
    /// Cell radius: Ca* = σ_xz r / κ_S.
    pub radius: f64,
}

/// Where the measurement of one point stands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Phase {
    /// Waiting for the run to settle until this strain.
    Settling {
        /// Strain at which averaging starts.
        until: f64,
    },
    /// Averaging from `from` until `until`.
    Averaging {
        /// Strain at which averaging started.
        from: f64,
        /// Strain at which the point is complete.
        until: f64,
    },
}

/// Measures one point from the samples after a change.
#[derive(Clone, Debug)]
pub struct Tracker {
    params: PointParams,
    average: f64,
    direction: String,
    /// Where it stands.
    pub phase: Phase,
    sums: [f64; 6],
    counts: [u64; 6],
    flips_start: Option<(f64, f64)>,
    flips_end: (f64, f64),
}

/// The averaged columns, in the order of [`Tracker`]'s sums.
const AVERAGED: [&str; 6] = [
    "wall_stress",
    "omega_over_shear",
    "omega_star_over_shear",
    "order_q",
    "theta_deg",
    "d_a",
];

impl Tracker {
    /// A point measured from a change applied at strain `now`.
    pub fn new(
        params: PointParams,
        now: f64,
        settle: f64,
        average: f64,
        direction: &str,
    ) -> Tracker {
        Tracker {
            params,
            average,
            direction: direction.into(),
            phase: Phase::Settling {
                until: now + settle,
            },
            sums: [0.0; 6],
            counts: [0; 6],
            flips_start: None,
            flips_end: (0.0, 0.0),
        }
    }

    /// Folds in a sample (`columns` names its values); returns the point once its window is
    /// complete.
    pub fn feed(&mut self, s: &Sample, columns: &[String]) -> Option<SweepPoint> {
        let col = |name: &str| {
            columns
                .iter()
                .position(|c| c == name)
                .and_then(|i| s.values.get(i).copied())
        };
        if let Phase::Settling { until } = self.phase {
            if s.strain < until {
                return None;
            }
            self.phase = Phase::Averaging {
                from: s.strain,
                until: s.strain + self.average,
            };
        }
        let Phase::Averaging { from, until } = self.phase else {
            return None;
        };
        for (k, name) in AVERAGED.iter().enumerate() {
            if let Some(v) = col(name).filter(|v| v.is_finite()) {
                self.sums[k] += v;
                self.counts[k] += 1;
            }
        }
        let flips = (
            col("flips_ie").unwrap_or(f64::NAN),
            col("flips_orient").unwrap_or(f64::NAN),
        );
        self.flips_start.get_or_insert(flips);
        self.flips_end = flips;
        if s.strain < until {
            return None;
        }
        let mean = |k: usize| {
            if self.counts[k] > 0 {
                self.sums[k] / self.counts[k] as f64
            } else {
                f64::NAN
            }
        };
        let (i0, o0) = self.flips_start.unwrap_or((f64::NAN, f64::NAN));
        let (di, d_o) = (self.flips_end.0 - i0, self.flips_end.1 - o0);
        let p = self.params;
        Some(SweepPoint {
            ca: p.ca,
            ca_eff: mean(0) * p.radius / p.kappa_s,
            shear_rate: p.shear_rate,
            kappa_s: p.kappa_s,
            kappa_b: p.kappa_b,
            omega_over_shear: mean(1),
            omega_star_over_shear: mean(2),
            flip_ratio: if d_o > 0.0 { di / d_o } else { f64::NAN },
            order_q: mean(3),
            theta_mean_deg: mean(4),
            taylor_d_mean: mean(5),
            strain_from: from,
            strain_to: s.strain,
            direction: self.direction.clone(),
        })
    }

    /// "up", "down" or "manual".
    pub fn direction(&self) -> &str {
        &self.direction
    }

    /// The strain still to go in the current phase, and whether it is the settling.
    pub fn remaining(&self, strain: f64) -> (f64, bool) {
        match self.phase {
            Phase::Settling { until } => ((until - strain).max(0.0), true),
            Phase::Averaging { until, .. } => ((until - strain).max(0.0), false),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_point_averages_the_window_after_the_settling() {
        let columns: Vec<String> = [
            "wall_stress",
            "omega_over_shear",
            "flips_ie",
            "flips_orient",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let params = PointParams {
            ca: 0.1,
            shear_rate: 1e-3,
            kappa_s: 0.02,
            kappa_b: 1e-3,
            radius: 4.0,
        };
        let mut t = Tracker::new(params, 10.0, 5.0, 20.0, "up");
        let mut got = None;
        for k in 0..=400 {
            let strain = 10.0 + 0.1 * k as f64;
            // Settling samples are 9; the window's are 1.
            let v = if strain < 15.0 { 9.0 } else { 1.0 };
            let s = Sample {
                step: k,
                strain,
                values: vec![1e-4 * v, 0.25 * v, k as f64, 2.0 * k as f64],
            };
            if let Some(p) = t.feed(&s, &columns) {
                got = Some(p);
                break;
            }
        }
        let p = got.expect("a point");
        assert!((p.strain_from - 15.0).abs() < 0.11 && (p.strain_to - 35.0).abs() < 0.11);
        assert!((p.omega_over_shear - 0.25).abs() < 1e-12);
        assert!((p.ca_eff - 1e-4 * 4.0 / 0.02).abs() < 1e-12);
        assert!((p.flip_ratio - 0.5).abs() < 1e-12);
        assert!(p.order_q.is_nan());
        let row = p.csv_row();
        assert_eq!(row.split(',').count(), CSV_COLUMNS.len());
        assert!(row.ends_with(",up"));
    }
}
