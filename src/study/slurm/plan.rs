//! `plan.json`: the study, its mode and results version, and one entry per run (preset,
//! overrides, seed, folder, cost and memory from `check`), grouped into the tasks of the array.

use std::collections::HashMap;
use std::path::{Component, Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::headless::{self, AppError, RunRequest};
use crate::preset::{parse_value, Override};
use crate::study::resume::Recorded;
use crate::study::RESULTS_VERSION;

/// The plan file's name in the study folder.
pub const FILE: &str = "plan.json";

/// The layout version of `plan.json`.
pub const FORMAT: u32 = 1;

/// One run of the plan.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PlannedRun {
    /// Run folder relative to the study folder (`ht35-s/ca0.01-seed1`).
    pub folder: String,
    /// Preset name or path.
    pub preset: String,
    /// `--set` overrides in order: (key, TOML value).
    pub overrides: Vec<(String, String)>,
    /// `--seed`.
    pub seed: Option<u64>,
    /// `--steps`.
    pub steps: Option<u64>,
    /// `--strain`.
    pub strain: Option<f64>,
    /// `--force`.
    pub force: bool,
    /// The study's own ms per step estimate (sets the snapshot interval as a local run would).
    pub ms_per_step: Option<f64>,
    /// Time steps of the run.
    pub total_steps: u64,
    /// Core-hours on the planning machine, packing included: the study's own ms per step where
    /// it has one, else `check`'s calibration.
    pub core_hours: f64,
    /// Memory the run needs (MiB), from `check`.
    pub memory_mib: u64,
}

impl PlannedRun {
    /// The run's request, its folder under `out`.
    pub fn request(&self, out: &Path, threads: Option<usize>) -> RunRequest {
        RunRequest {
            preset: self.preset.clone(),
            overrides: self
                .overrides
                .iter()
                .map(|(k, v)| Override {
                    key: k.clone(),
                    value: parse_value(v),
                })
                .collect(),
            steps: self.steps,
            strain: self.strain,
            seed: self.seed,
            out: Some(out.join(&self.folder)),
            force: self.force,
            quiet: true,
            max_seconds: None,
            resume: None,
            threads,
            ranks_grid: None,
        }
    }

    /// A short name for job names and messages (`ht35-s-ca0.01-seed1`).
    pub fn label(&self) -> String {
        self.folder.replace('/', "-")
    }
}

/// The plan of a study.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PlanFile {
    /// Layout version ([`FORMAT`]).
    pub format: u32,
    /// Study name.
    pub study: String,
    /// Mode (`quick`, `medium`, `full`, `tiny`).
    pub mode: String,
    /// Results version of the rheoscope that made the plan.
    pub results_version: u32,
    /// Its crate version.
    pub crate_version: String,
    /// Cores of each task.
    pub cpus_per_task: usize,
    /// The runs.
    pub runs: Vec<PlannedRun>,
    /// The tasks of the array: indices into `runs`, costliest task first.
    pub tasks: Vec<Vec<usize>>,
    /// CRC-32 of the runs and tasks as written: a plan edited by hand is refused.
    pub digest: String,
}

fn digest(runs: &[PlannedRun], tasks: &[Vec<usize>]) -> String {
    let text = serde_json::to_string(&(runs, tasks)).unwrap_or_default();
    format!("{:08x}", crc32fast::hash(text.as_bytes()))
}

/// A folder that stays inside the study folder.
fn inside(folder: &str) -> bool {
    let p = Path::new(folder);
    !folder.is_empty() && p.components().all(|c| matches!(c, Component::Normal(_)))
}

/// The cost class of a run: its preset and overrides but those that leave the cost per step
/// alone (flow, τ, run length, seed), so that one calibration serves a series.
fn cost_key(req: &RunRequest) -> String {
    let mut key = req.preset.clone();
    for o in &req.overrides {
        let k = o.key.as_str();
        if !(k.starts_with("flow.")
            || k.starts_with("run.")
            || k == "fluid.tau"
            || k == "scene.seed")
        {
            key.push_str(&format!(";{k}={}", o.value));
        }
    }
    key
}

/// Steps, cost (core-hours) and memory (MiB) of one run: `check`'s calibration, once per cost
/// class, for the packing and, unless the study gave its own (`ms_per_step`), the stepping.
fn estimate(
    req: &RunRequest,
    ms_per_step: Option<f64>,
    cache: &mut HashMap<String, Option<(f64, f64, usize)>>,
) -> Result<(u64, f64, u64), AppError> {
    let plan = headless::plan_of(req)?;
    let memory = crate::check::Check::of(&plan).memory_bytes;
    let est = cache.entry(cost_key(req)).or_insert_with(|| {
        crate::check::Estimate::calibrate(&plan)
            .map(|e| (e.ms_per_step, e.placement_seconds.unwrap_or(0.0), e.threads))
    });
    let steps = plan.total_steps();
    // A scene without a fluid (stretching) is costed as a minute.
    let core_hours = match *est {
        Some((ms, pack, threads)) => {
            let ms = ms_per_step.filter(|m| *m > 0.0).unwrap_or(ms);
            (ms * steps as f64 / 1e3 + pack) * threads as f64 / 3600.0
        }
        None => 1.0 / 60.0,
    };
    Ok((steps, core_hours, (memory / (1 << 20) as f64).ceil() as u64))
}

/// Core-hours for messages: core-minutes below a tenth of an hour.
pub fn core_time(hours: f64) -> String {
    if hours < 0.1 {
        format!("{:.1} core-minutes", hours * 60.0)
    } else {
        format!("{hours:.2} core-hours")
    }
}

/// Cores per task for runs of up to `nodes` lattice nodes: a power of two giving each core at
/// least 50 000 nodes, 1 to 16.
pub fn default_cpus(nodes: usize) -> usize {
    let mut c = 1;
    while c < 16 && nodes / (2 * c) >= 50_000 {
        c *= 2;
    }
    c
}

impl PlanFile {
    /// The plan of the runs a study asked for (`out`: the study folder the requests point
    /// into), `runs_per_task` runs of similar cost per task.
    pub fn build(
        study: &str,
        mode: &str,
        out: &Path,
        recorded: &[Recorded],
        runs_per_task: usize,
        cpus: Option<usize>,
    ) -> Result<PlanFile, AppError> {
        if recorded.is_empty() {
            return Err(AppError::BadInput(format!(
                "study `{study}` in mode {mode} has no runs to plan"
            )));
        }
        let mut cache = HashMap::new();
        let mut runs = Vec::new();
        let mut nodes = 0;
        for r in recorded {
            let dir = r.req.out.clone().unwrap_or_default();
            let folder = dir
                .strip_prefix(out)
                .ok()
                .and_then(|p| p.to_str())
                .filter(|f| inside(f))
                .ok_or_else(|| {
                    AppError::BadInput(format!(
                        "run folder {} is not inside the study folder {}",
                        dir.display(),
                        out.display()
                    ))
                })?
                .to_string();
            let (total_steps, core_hours, memory_mib) =
                estimate(&r.req, r.ms_per_step, &mut cache)?;
            nodes = nodes.max(headless::plan_of(&r.req)?.nodes());
            runs.push(PlannedRun {
                folder,
                preset: r.req.preset.clone(),
                overrides: r
                    .req
                    .overrides
                    .iter()
                    .map(|o| (o.key.clone(), o.value.to_string()))
                    .collect(),
                seed: r.req.seed,
                steps: r.req.steps,
                strain: r.req.strain,
                force: r.req.force,
                ms_per_step: r.ms_per_step,
                total_steps,
                core_hours,
                memory_mib,
            });
        }
        // Costliest first; neighbours in that order have similar costs.
        let mut order: Vec<usize> = (0..runs.len()).collect();
        order.sort_by(|&a, &b| runs[b].core_hours.total_cmp(&runs[a].core_hours));
        let tasks: Vec<Vec<usize>> = order
            .chunks(runs_per_task.max(1))
            .map(|c| c.to_vec())
            .collect();
        let digest = digest(&runs, &tasks);
        Ok(PlanFile {
            format: FORMAT,
            study: study.into(),
            mode: mode.into(),
            results_version: RESULTS_VERSION,
            crate_version: env!("CARGO_PKG_VERSION").into(),
            cpus_per_task: cpus.unwrap_or_else(|| default_cpus(nodes)).max(1),
            runs,
            tasks,
            digest,
        })
    }

    /// Writes `plan.json` into `out`.
    pub fn write(&self, out: &Path) -> Result<PathBuf, AppError> {
        let path = out.join(FILE);
        let text = serde_json::to_string_pretty(self).expect("a plan is JSON");
        crate::io::write_atomic(&path, text.as_bytes())?;
        Ok(path)
    }

    /// Reads and checks `out/plan.json` for study `study`: a missing, malformed, edited or
    /// stale plan (another results version) is bad input.
    pub fn read(out: &Path, study: &str) -> Result<PlanFile, AppError> {
        let path = out.join(FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            AppError::BadInput(format!(
                "cannot read {} ({e}); make the plan first with `rheoscope study {study} --slurm --out {}`",
                path.display(),
                out.display()
            ))
        })?;
        let plan: PlanFile = serde_json::from_str(&text).map_err(|e| {
            AppError::BadInput(format!(
                "{} is not a study plan ({e}); make it again with --slurm",
                path.display()
            ))
        })?;
        plan.check(&path, study)?;
        Ok(plan)
    }

    fn check(&self, path: &Path, study: &str) -> Result<(), AppError> {
        let bad = |why: String| {
            Err(AppError::BadInput(format!(
                "{}: {why}; make the plan again with `rheoscope study {study} --slurm`",
                path.display()
            )))
        };
        if self.format != FORMAT {
            return bad(format!(
                "plan layout {} where this rheoscope reads {FORMAT}",
                self.format
            ));
        }
        if self.study != study {
            return bad(format!(
                "the plan is of study `{}`, not `{study}`",
                self.study
            ));
        }
        if self.results_version != RESULTS_VERSION {
            return bad(format!(
                "a stale plan: made for results version {}, this rheoscope makes results version {RESULTS_VERSION}",
                self.results_version
            ));
        }
        super::check_mode(&self.study, &self.mode)?;
        if self.digest != digest(&self.runs, &self.tasks) {
            return bad("its runs or tasks were changed after it was made".into());
        }
        let mut seen = vec![0u32; self.runs.len()];
        for i in self.tasks.iter().flatten() {
            match seen.get_mut(*i) {
                Some(n) => *n += 1,
                None => return bad(format!("a task names run {i}, which does not exist")),
            }
        }
        if self.runs.is_empty() || seen.iter().any(|&n| n != 1) {
            return bad("its tasks do not hold every run exactly once".into());
        }
        if let Some(r) = self.runs.iter().find(|r| !inside(&r.folder)) {
            return bad(format!(
                "run folder `{}` is not inside the study folder",
                r.folder
            ));
        }
        Ok(())
    }
}
