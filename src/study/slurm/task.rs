//! `study NAME --task I`: the runs of one task of the plan, one after another, each read,
//! resumed or run ([`run_or_resume`]); and `--jobs N`: every run of a study, N at a time on
//! this machine, the cores split between them, then the tables.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use super::plan::{PlanFile, PlannedRun};
use crate::headless::{signals, AppError};
use crate::study::resume::Recorded;
use crate::study::{run_or_resume, with_exec, Exec, StudyFolder};

/// A file a task leaves in a run folder that `check` refused: the collect step lists it.
pub const REFUSED_FILE: &str = "REFUSED.txt";

/// The task index: `index`, else `SLURM_ARRAY_TASK_ID`.
fn task_index(index: Option<usize>) -> Result<usize, AppError> {
    if let Some(i) = index {
        return Ok(i);
    }
    let v = std::env::var("SLURM_ARRAY_TASK_ID").map_err(|_| {
        AppError::BadInput(
            "--task needs the task index: give --task I, or run it as a Slurm array element".into(),
        )
    })?;
    v.trim().parse().map_err(|_| {
        AppError::BadInput(format!(
            "SLURM_ARRAY_TASK_ID `{v}` is not a task index; give --task I"
        ))
    })
}

/// Cores this process may use under Slurm (`SLURM_CPUS_PER_TASK`), if set.
fn slurm_cpus() -> Option<usize> {
    std::env::var("SLURM_CPUS_PER_TASK")
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .filter(|&n| n > 0)
}

/// Runs one planned run in `folder`; a refusal is a result (written to the run folder).
fn run_one(
    folder: &StudyFolder,
    run: &PlannedRun,
    threads: Option<usize>,
) -> Result<String, AppError> {
    let req = run.request(&folder.out, threads);
    match run_or_resume(folder, &req, run.ms_per_step) {
        Ok(r) => Ok(match r.health_stop {
            None => format!("completed ({:?})", r.source),
            Some(why) => format!("stopped by a health check: {why}"),
        }),
        Err(e @ AppError::Refused(_)) => {
            let dir = folder.out.join(&run.folder);
            crate::io::write_atomic(&dir.join(REFUSED_FILE), format!("{e}\n").as_bytes())?;
            Ok(format!("refused: {e}"))
        }
        Err(e) => Err(e),
    }
}

/// Runs task `index` (None: `SLURM_ARRAY_TASK_ID`) of the plan in `out`.
pub fn task(name: &str, index: Option<usize>, out: &Path) -> Result<(), AppError> {
    let plan = PlanFile::read(out, name)?;
    let i = task_index(index)?;
    let runs = plan.tasks.get(i).ok_or_else(|| {
        AppError::BadInput(format!(
            "task {i} is not in the plan: it has tasks 0 to {}",
            plan.tasks.len() - 1
        ))
    })?;
    signals::keep_pending();
    let folder = StudyFolder::open(out, &plan.study, &plan.mode, false)?;
    let threads = slurm_cpus();
    for (k, &r) in runs.iter().enumerate() {
        let run = &plan.runs[r];
        if let Some(signal) = signals::pending() {
            return Err(interrupted(name, out, signal, i));
        }
        eprintln!(
            "study {name}: task {i} run {}/{} {} ({} steps, ≈ {})",
            k + 1,
            runs.len(),
            run.folder,
            run.total_steps,
            super::plan::core_time(run.core_hours)
        );
        let what = run_one(&folder, run, threads)?;
        eprintln!("study {name}: {} {what}", run.folder);
    }
    Ok(())
}

/// A task stopped by a signal between two runs: its runs so far are finished.
fn interrupted(name: &str, out: &Path, signal: i32, task: usize) -> AppError {
    AppError::Interrupted {
        dir: out.display().to_string(),
        signal,
        resume: format!(
            "rheoscope study {name} --task {task} --out {}",
            out.display()
        ),
    }
}

/// Runs study `name` in `mode` into `out` with `jobs` runs at a time, each in its own pool of
/// an equal share of the cores, then writes its tables as the one-process study would.
pub fn run_jobs(
    name: &str,
    mode: &str,
    jobs: usize,
    yes: bool,
    rerun_stale: bool,
    out: &Path,
) -> Result<(), AppError> {
    if name == "error-vs-time" && jobs > 1 {
        return Err(AppError::BadInput(
            "study error-vs-time times each rung, so it runs one run at a time on all cores; drop --jobs"
                .into(),
        ));
    }
    if jobs <= 1 {
        return super::run_named(name, mode, yes, rerun_stale, out);
    }
    if name == "paper" && mode == "full" && !yes {
        // Prints the plan and cost only, as without --jobs.
        return super::run_named(name, mode, false, rerun_stale, out);
    }
    let (res, recorded) = with_exec(Exec::Plan, || {
        super::run_named(name, mode, true, rerun_stale, out)
    });
    res?;
    signals::keep_pending();
    let folder = StudyFolder::open(out, name, mode, rerun_stale)?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = (cores / jobs).max(1);
    eprintln!(
        "study {name}: {} runs, {jobs} at a time with {threads} threads each",
        recorded.len()
    );
    let next = AtomicUsize::new(0);
    let first_error: Mutex<Option<AppError>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| worker(&folder, &recorded, threads, &next, &first_error));
        }
    });
    if let Some(e) = first_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    if let Some(signal) = signals::pending() {
        return Err(AppError::Interrupted {
            dir: out.display().to_string(),
            signal,
            resume: format!(
                "rheoscope study {name} --jobs {jobs} --out {} (the same flags)",
                out.display()
            ),
        });
    }
    // Every run has finished: the study reads them and writes its tables.
    super::run_named(name, mode, yes, rerun_stale, out)
}

fn worker(
    folder: &StudyFolder,
    recorded: &[Recorded],
    threads: usize,
    next: &AtomicUsize,
    first_error: &Mutex<Option<AppError>>,
) {
    let pool = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(p) => p,
        Err(e) => {
            let msg = format!("cannot start {threads} threads: {e}");
            first_error
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .get_or_insert(AppError::BadInput(msg));
            return;
        }
    };
    loop {
        let stop = signals::pending().is_some()
            || first_error
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .is_some();
        let i = next.fetch_add(1, Ordering::SeqCst);
        if stop || i >= recorded.len() {
            return;
        }
        let r = &recorded[i];
        let mut req = r.req.clone();
        req.threads = Some(threads);
        // A refusal or health stop is the study's to report when it reads the run.
        let res = pool.install(|| run_or_resume(folder, &req, r.ms_per_step));
        match res {
            Ok(_) | Err(AppError::Refused(_)) => {}
            Err(e) => {
                first_error
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .get_or_insert(e);
            }
        }
    }
}
