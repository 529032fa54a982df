//! The `[sweep]` table: a parameter stepped through values, one point of the phase diagram
//! per value (settle, then average), as the workbench's automatic sweep does.

use super::*;

/// Strain units a sweep waits after each change before averaging, unless set.
pub const SETTLE_STRAIN: f64 = 5.0;
/// Strain units a sweep averages into each point (ω̄ needs about this many), unless set.
pub const AVERAGE_STRAIN: f64 = 20.0;

/// The parameter a sweep steps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepParam {
    /// `flow.shear_rate` (Ca rises with it).
    ShearRate,
    /// `cells.kappa_s` (Ca falls as it rises); κ_B keeps its ratio to κ_S.
    KappaS,
}

impl SweepParam {
    /// The preset key it changes.
    pub fn key(self) -> &'static str {
        match self {
            SweepParam::ShearRate => "flow.shear_rate",
            SweepParam::KappaS => "cells.kappa_s",
        }
    }
}

/// A validated `[sweep]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepPlan {
    /// What is stepped.
    pub param: SweepParam,
    /// Its values, in order (lattice units).
    pub values: Vec<f64>,
    /// Strain units waited after each change. Default 5.
    pub settle_strain: f64,
    /// Strain units averaged into each point. Default 20.
    pub average_strain: f64,
}

impl SweepPlan {
    /// Strain the whole sweep takes.
    pub fn strain(&self) -> f64 {
        self.values.len() as f64 * (self.settle_strain + self.average_strain)
    }
}

impl Validator {
    /// Reads `[sweep]`, if there is one; `cells` says whether the scene has cells.
    pub(super) fn sweep(
        &mut self,
        table: &Table,
        cells: bool,
        length: RunLength,
    ) -> Option<SweepPlan> {
        let t = table.get("sweep")?.as_table()?;
        let num = |v: &Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
        let param = match t.get("param").and_then(|v| v.as_str()) {
            Some("shear_rate") => SweepParam::ShearRate,
            Some("kappa_s") => SweepParam::KappaS,
            Some(_) => return None,
            None => {
                self.push(
                    "sweep.param",
                    "missing required key: \"shear_rate\" or \"kappa_s\"".into(),
                );
                return None;
            }
        };
        let values: Vec<f64> = match t.get("values").and_then(|v| v.as_array()) {
            Some(a) => a.iter().filter_map(num).collect(),
            None => {
                self.push(
                    "sweep.values",
                    "missing required key: the values to step through, e.g. [0.001, 0.002]".into(),
                );
                return None;
            }
        };
        if values.is_empty() {
            self.push("sweep.values", "give at least one value".into());
        }
        if let Some(bad) = values.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            self.push(
                "sweep.values",
                format!("every value must be > 0, found {bad}"),
            );
        }
        let mut strain = |key: &str, default: f64, positive: bool| match t.get(key).and_then(num) {
            Some(s) if s.is_finite() && (s > 0.0 || (!positive && s == 0.0)) => s,
            Some(s) => {
                let need = if positive { "> 0" } else { "≥ 0" };
                self.push(
                    &format!("sweep.{key}"),
                    format!("must be {need} strain units, found {s}"),
                );
                default
            }
            None => default,
        };
        let settle_strain = strain("settle_strain", SETTLE_STRAIN, false);
        let average_strain = strain("average_strain", AVERAGE_STRAIN, true);
        if !cells {
            self.push(
                "sweep",
                "a sweep measures cells: add a [cells] table or remove [sweep]".into(),
            );
        }
        let plan = SweepPlan {
            param,
            values,
            settle_strain,
            average_strain,
        };
        if let RunLength::Strain(s) = length {
            if s < plan.strain() {
                self.push(
                    "run.strain",
                    format!(
                        "{s} is shorter than the sweep: {} values × ({} + {}) = {} strain units; raise run.strain",
                        plan.values.len(),
                        plan.settle_strain,
                        plan.average_strain,
                        plan.strain()
                    ),
                );
            }
        }
        Some(plan)
    }
}
