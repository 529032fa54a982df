//! One run of a study, whatever state its folder is in: a finished (or health-stopped) run is
//! read, a run that was killed or interrupted goes on from its newest snapshot, and a new one is
//! run with periodic snapshots, so that a killed study loses at most about ten minutes of
//! stepping. Every study runs its runs through [`run_or_resume`], which also lets a study be
//! planned (its runs listed, none run) or collected (finished runs read, the rest skipped).

use std::cell::{Cell, RefCell};
use std::path::{Path, PathBuf};

use super::folder::StudyFolder;
use crate::headless::{self, AppError, RunRequest};
use crate::preset::{parse_value, Override};

/// Periodic snapshots a study run keeps (sets `run.snapshot_keep`).
pub const STUDY_SNAPSHOTS_KEPT: u64 = 2;

/// Stepping a killed run may lose, in seconds (sets `run.snapshot_every`).
pub const SNAPSHOT_SECONDS: f64 = 600.0;

/// The fewest steps between periodic snapshots (a snapshot of a large box costs seconds).
pub const SNAPSHOT_MIN_STEPS: u64 = 500;

/// `run.snapshot_every` for a run of `ms_per_step`: the steps of [`SNAPSHOT_SECONDS`], rounded
/// down to a multiple of 100 and at least [`SNAPSHOT_MIN_STEPS`].
pub fn snapshot_every(ms_per_step: f64) -> u64 {
    let steps = if ms_per_step > 0.0 && ms_per_step.is_finite() {
        (SNAPSHOT_SECONDS * 1e3 / ms_per_step / 100.0).floor() as u64 * 100
    } else {
        0
    };
    steps.max(SNAPSHOT_MIN_STEPS)
}

/// How [`run_or_resume`] treats the runs of a study on this thread.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Exec {
    /// Read, resume or run each run (the default).
    #[default]
    Run,
    /// Record each run's request and run nothing: the study's plan.
    Plan,
    /// Read the runs that have finished, skip the others: the study's tables so far.
    Collect,
}

/// A run recorded while planning, with the caller's cost estimate.
#[derive(Clone, Debug)]
pub struct Recorded {
    /// The request, its `out` the run folder.
    pub req: RunRequest,
    /// The ms per step the study passed (None: `check`'s calibration).
    pub ms_per_step: Option<f64>,
}

thread_local! {
    static EXEC: Cell<Exec> = const { Cell::new(Exec::Run) };
    static RECORDED: RefCell<Vec<Recorded>> = const { RefCell::new(Vec::new()) };
}

/// Runs `f` (a study) with its runs treated as `exec` says; returns its result and the runs it
/// asked for (recorded in [`Exec::Plan`] only).
pub fn with_exec<R>(exec: Exec, f: impl FnOnce() -> R) -> (R, Vec<Recorded>) {
    let old = EXEC.replace(exec);
    RECORDED.take();
    let r = f();
    EXEC.set(old);
    (r, RECORDED.take())
}

/// How runs are treated on this thread now.
pub fn exec() -> Exec {
    EXEC.get()
}

/// Where a study run's results came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// Not there: planned, or not finished when collected (summary is null).
    Missing,
    /// Its folder held a finished (or health-stopped) run.
    Read,
    /// Run from the start.
    Ran,
    /// Continued from the snapshot of this step.
    Resumed(u64),
}

/// A study run's results.
#[derive(Clone, Debug)]
pub struct StudyRun {
    /// Its `summary.json`.
    pub summary: serde_json::Value,
    /// Why a health check stopped it (its results up to the last good state are kept); None
    /// when it completed.
    pub health_stop: Option<String>,
    /// Where the results came from.
    pub source: Source,
}

fn read_summary(dir: &Path) -> Option<serde_json::Value> {
    std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
}

/// The health message of a stopped run's summary.
fn health_of(sm: &serde_json::Value, fallback: &str) -> String {
    sm.get("health")
        .and_then(|h| h.as_str())
        .map(str::to_string)
        .unwrap_or_else(|| fallback.to_string())
}

/// The newest `snapshot-<step>.h5` in `dir` and its step (half-written `.tmp` files are not
/// snapshots).
pub fn newest_snapshot(dir: &Path) -> Option<(u64, PathBuf)> {
    std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| {
            let p = e.ok()?.path();
            let name = p.file_name()?.to_str()?;
            let step = name.strip_prefix("snapshot-")?.strip_suffix(".h5")?;
            Some((step.parse().ok()?, p))
        })
        .max_by_key(|(s, _)| *s)
}

/// Runs `req` (whose `out` is the run folder) as a study run in `folder`: reads a finished or
/// health-stopped folder, resumes from the newest snapshot of one that was killed or
/// interrupted, else runs it with `run.snapshot_every` from `ms_per_step` (the caller's cost
/// estimate; None: `check`'s calibration of the plan) unless the request sets it. A health stop
/// is a result (`health_stop`); a refusal or bad input is an error.
pub fn run_or_resume(
    folder: &StudyFolder,
    req: &RunRequest,
    ms_per_step: Option<f64>,
) -> Result<StudyRun, AppError> {
    let dir = req.out.clone().ok_or_else(|| {
        AppError::BadInput("a study run needs its run folder (RunRequest.out)".into())
    })?;
    let missing = StudyRun {
        summary: serde_json::Value::Null,
        health_stop: None,
        source: Source::Missing,
    };
    match exec() {
        Exec::Plan => {
            RECORDED.with_borrow_mut(|r| {
                r.push(Recorded {
                    req: req.clone(),
                    ms_per_step,
                })
            });
            return Ok(missing);
        }
        Exec::Collect if !folder.is_current(&dir) => return Ok(missing),
        _ => {}
    }
    if exec() == Exec::Run {
        folder.claim_run(&dir)?;
    }
    if let Some(sm) = read_summary(&dir) {
        if sm["stop_reason"] == "completed" {
            return Ok(StudyRun {
                summary: sm,
                health_stop: None,
                source: Source::Read,
            });
        }
        if sm["stop_reason"] == "unstable" {
            let why = health_of(&sm, "stopped by a health check");
            return Ok(StudyRun {
                summary: sm,
                health_stop: Some(why),
                source: Source::Read,
            });
        }
    }
    if exec() == Exec::Collect {
        return Ok(missing);
    }
    let (run, source) = match newest_snapshot(&dir) {
        Some((step, snap)) => {
            eprintln!(
                "study {}: resuming {} from step {step}",
                folder.name,
                dir.display()
            );
            // The snapshot carries the plan (run length and snapshot interval included).
            let run = RunRequest {
                preset: String::new(),
                overrides: Vec::new(),
                steps: req.steps,
                strain: req.strain,
                seed: None,
                out: Some(dir.clone()),
                force: req.force,
                quiet: req.quiet,
                max_seconds: None,
                resume: Some(snap),
                threads: req.threads,
                ranks_grid: None,
            };
            (run, Source::Resumed(step))
        }
        None => {
            let mut run = req.clone();
            // A study resumes from the newest snapshot: two are enough (the older one covers a
            // newest cut short), and a long study would otherwise fill its disk.
            if !run.overrides.iter().any(|o| o.key == "run.snapshot_keep") {
                run.overrides.push(Override {
                    key: "run.snapshot_keep".into(),
                    value: parse_value(&STUDY_SNAPSHOTS_KEPT.to_string()),
                });
            }
            if !run.overrides.iter().any(|o| o.key == "run.snapshot_every") {
                let ms = match ms_per_step {
                    Some(ms) => Some(ms),
                    // A run too short to snapshot is not timed.
                    None => {
                        let plan = headless::plan_of(&run)?;
                        (plan.total_steps() > SNAPSHOT_MIN_STEPS)
                            .then(|| crate::check::Estimate::calibrate(&plan))
                            .flatten()
                            .map(|e| e.ms_per_step)
                    }
                };
                if let Some(ms) = ms {
                    run.overrides.push(Override {
                        key: "run.snapshot_every".into(),
                        value: parse_value(&snapshot_every(ms).to_string()),
                    });
                }
            }
            (run, Source::Ran)
        }
    };
    match headless::run(&run) {
        Ok((outcome, _)) => Ok(StudyRun {
            summary: serde_json::Value::Object(outcome.summary()),
            health_stop: None,
            source,
        }),
        Err(AppError::Unstable(why)) => {
            let sm = read_summary(&dir).unwrap_or(serde_json::Value::Null);
            Ok(StudyRun {
                health_stop: Some(health_of(&sm, &why)),
                summary: sm,
                source,
            })
        }
        Err(e) => Err(e),
    }
}
