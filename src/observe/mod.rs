//! Observables computed from `&World`: time-series samples and the final summary.
//!
//! Only what the scene needs is computed: a fluid-only scene samples the wall stress, the
//! Couette error and the mass; cell observables come with cell scenes.

pub mod cells;
pub mod profiles;
pub mod slice;
pub mod sweep;

use serde_json::{json, Map, Value};

use crate::scene::World;
use cells::CellObserver;

/// One row of the time series.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sample {
    /// Steps since the start.
    pub step: u64,
    /// Strain γ̇t.
    pub strain: f64,
    /// Values, in the order of [`Observer::columns`].
    pub values: Vec<f64>,
}

/// Relative L2 error of the layer-averaged u_x(z) against the linear Couette profile
/// U(2z/L_z − 1) at the node centres z = k + ½ (0 when U = 0 and the fluid is at rest).
pub fn couette_error(ux: &[f64], wall_speed: f64) -> f64 {
    let nz = ux.len() as f64;
    let (mut num, mut den) = (0.0, 0.0);
    for (k, u) in ux.iter().enumerate() {
        let exact = wall_speed * (2.0 * (k as f64 + 0.5) / nz - 1.0);
        num += (u - exact).powi(2);
        den += exact * exact;
    }
    if den == 0.0 {
        num.sqrt()
    } else {
        (num / den).sqrt()
    }
}

/// Accumulates samples and produces the summary. Serialisable: a snapshot stores it, so a
/// resumed run continues its averages exactly.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Observer {
    columns: Vec<String>,
    /// Samples so far.
    pub samples: Vec<Sample>,
    mass0: Option<f64>,
    couette: bool,
    cells: Option<CellObserver>,
}

impl Observer {
    /// Chooses the observables a world's scene needs.
    pub fn for_world(world: &World) -> Observer {
        let plan = &world.plan;
        let couette = plan.cells.is_none() && plan.fluid.body_force == [0.0; 3];
        let mut columns: Vec<String> = Vec::new();
        if world.fluid.is_some() {
            columns.push("wall_stress".into());
            if couette {
                columns.push("couette_error".into());
            }
            columns.push("mass_drift".into());
        }
        let cells = world.cells.as_ref().map(|c| CellObserver::new(world, c));
        if cells.is_some() {
            columns.extend(cells::COLUMNS.iter().map(|c| c.to_string()));
        }
        Observer {
            columns,
            samples: Vec::new(),
            mass0: world.fluid.as_ref().map(|f| f.total_mass()),
            couette,
            cells,
        }
    }

    /// The cell observables (profiles, histograms), for export.
    pub fn cell_observer(&self) -> Option<&CellObserver> {
        self.cells.as_ref()
    }

    /// Column names after `step` and `strain`.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// Takes a sample now.
    pub fn sample(&mut self, world: &World) -> &Sample {
        let mut values = Vec::with_capacity(self.columns.len());
        if let Some(f) = world.fluid.as_ref() {
            values.push(world.wall_stress());
            if self.couette {
                values.push(couette_error(&f.ux_profile(), f.wall_speed()));
            }
            let m0 = self.mass0.unwrap_or(1.0);
            values.push((f.total_mass() - m0) / m0);
        }
        if let (Some(co), Some(c)) = (self.cells.as_mut(), world.cells.as_ref()) {
            values.extend(co.sample(world, c));
        }
        self.samples.push(Sample {
            step: world.step,
            strain: world.strain,
            values,
        });
        self.samples.last().expect("just pushed")
    }

    /// Called after every step: tracks what must be tracked often and samples when due.
    pub fn after_step(&mut self, world: &World) -> Option<&Sample> {
        if let (Some(co), Some(c)) = (self.cells.as_mut(), world.cells.as_ref()) {
            co.look(world, c, false);
        }
        world
            .step
            .is_multiple_of(world.plan.run.sample_every.max(1))
            .then(|| self.sample(world))
    }

    /// Restarts the running averages (after a live change); samples are kept.
    pub fn restart_averages(&mut self) {
        if let Some(c) = self.cells.as_mut() {
            c.restart();
        }
    }

    /// What is physically impossible or inconsistent in the averages so far (see
    /// [`profiles::Profiles::warnings`]); empty without cells or before the first average.
    pub fn warnings(&self, world: &World) -> Vec<(&'static str, String)> {
        let (Some(co), Some(c), Some(b)) = (
            self.cells.as_ref(),
            world.cells.as_ref(),
            world.plan.box_size,
        ) else {
            return Vec::new();
        };
        co.profiles(world)
            .map_or_else(Vec::new, |p| p.warnings(c.hematocrit(b)))
    }

    /// Strain covered by the averages so far (0 before the warm-up ends).
    pub fn averaged_strain(&self, world: &World) -> f64 {
        self.cells
            .as_ref()
            .and_then(|co| co.profiles(world))
            .map_or(0.0, |p| {
                p.samples as f64 * world.plan.run.sample_every.max(1) as f64 * world.shear_rate()
            })
    }

    /// Final figures of the scene (the runner adds run-level keys).
    pub fn summary(&self, world: &World) -> Map<String, Value> {
        let mut m = Map::new();
        let plan = &world.plan;
        if let Some(f) = world.fluid.as_ref() {
            m.insert("tau".into(), json!(f.params().tau));
            m.insert("wall_speed".into(), json!(f.wall_speed()));
            m.insert("shear_rate".into(), json!(plan.shear_rate()));
            m.insert("wall_stress".into(), json!(world.wall_stress()));
            if self.couette {
                m.insert(
                    "couette_error".into(),
                    json!(couette_error(&f.ux_profile(), f.wall_speed())),
                );
                m.insert(
                    "wall_stress_expected".into(),
                    json!(plan.eta() * plan.shear_rate()),
                );
            }
            if let Some(m0) = self.mass0 {
                m.insert("mass_drift".into(), json!((f.total_mass() - m0) / m0));
            }
        }
        if let Some(co) = self.cells.as_ref() {
            co.summary(world, &mut m);
        }
        let warnings: Vec<String> = self.warnings(world).into_iter().map(|w| w.1).collect();
        m.insert("warnings".into(), json!(warnings));
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn couette_error_of_exact_profile_is_zero() {
        let nz = 16;
        let u = 0.05;
        let prof: Vec<f64> = (0..nz)
            .map(|k| u * (2.0 * (k as f64 + 0.5) / nz as f64 - 1.0))
            .collect();
        assert!(couette_error(&prof, u) < 1e-15);
        let rest = vec![0.0; nz];
        // The fluid at rest has a relative error of exactly 1.
        assert!((couette_error(&rest, u) - 1.0).abs() < 1e-15);
    }
}
