//! Studies spread over many processes: a study's runs listed in `plan.json` (from the study
//! itself, planned without running), a Slurm job array over them (`study.sbatch`, a collect
//! job after it), one task of the plan per array element, the tables collected from whatever
//! has finished, and the same plan run N runs at a time on one machine (`--jobs`).

pub mod collect;
pub mod plan;
pub mod script;
pub mod submit;
pub mod task;

pub use collect::collect;
pub use plan::{PlanFile, PlannedRun};
pub use script::SlurmOptions;
pub use submit::slurm;
pub use task::{run_jobs, task};

use std::path::Path;

use super::paper::Mode;
use crate::headless::AppError;

/// The studies and the modes each has.
pub const STUDIES: [(&str, &[&str]); 4] = [
    ("single-cell", &super::SINGLE_CELL_MODES),
    ("stability", &["quick", "full"]),
    ("paper", &["quick", "medium", "full"]),
    ("error-vs-time", &["quick", "full"]),
];

/// Checks that `name` is a study and `mode` one of its modes.
pub fn check_mode(name: &str, mode: &str) -> Result<(), AppError> {
    let Some((_, modes)) = STUDIES.iter().find(|(n, _)| *n == name) else {
        let names: Vec<&str> = STUDIES.iter().map(|s| s.0).collect();
        return Err(AppError::BadInput(format!(
            "no study `{name}`; available: {}",
            names.join(", ")
        )));
    };
    if !modes.contains(&mode) {
        return Err(AppError::BadInput(format!(
            "study `{name}` has no {mode} mode; it has {}",
            modes.join(", ")
        )));
    }
    Ok(())
}

/// Runs study `name` in `mode` into `out` (`yes`: run `paper`'s full mode rather than only
/// print its plan).
pub fn run_named(
    name: &str,
    mode: &str,
    yes: bool,
    rerun_stale: bool,
    out: &Path,
) -> Result<(), AppError> {
    check_mode(name, mode)?;
    let quick = mode == "quick";
    match name {
        "single-cell" => super::single_cell_in(mode, rerun_stale, out).map(|_| ()),
        "stability" => super::stability::stability(quick, rerun_stale, out).map(|_| ()),
        "paper" => {
            let m = match mode {
                "quick" => Mode::Quick,
                "medium" => Mode::Medium,
                _ => Mode::Full,
            };
            super::paper::paper(m, yes, rerun_stale, out).map(|_| ())
        }
        _ => super::error_vs_time::error_vs_time(quick, rerun_stale, out).map(|_| ()),
    }
}
