//! `study NAME --slurm`: the study planned (nothing run), `plan.json`, `study.sbatch` and
//! `collect.sbatch` written into the study folder, the `sbatch` line and the cost printed, and
//! with `--submit` the jobs submitted.

use std::path::{Path, PathBuf};

use super::plan::{core_time, PlanFile};
use super::script::{self, Resources, SlurmOptions};
use crate::headless::AppError;
use crate::study::{with_exec, Exec};

/// An absolute path (relative ones are taken from the current folder).
fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

/// Plans study `name` in `mode` into `out` for Slurm; returns the plan.
pub fn slurm(
    name: &str,
    mode: &str,
    rerun_stale: bool,
    out: &Path,
    o: &SlurmOptions,
) -> Result<PlanFile, AppError> {
    super::check_mode(name, mode)?;
    let out = absolute(out);
    if o.time_margin.is_nan() || o.time_margin < 1.0 {
        return Err(AppError::BadInput(format!(
            "--time-margin {} is below 1: the time limit would be shorter than the estimate; give 1.5 or more",
            o.time_margin
        )));
    }
    if o.runs_per_task == 0 || o.max_running == Some(0) || o.cpus == Some(0) {
        return Err(AppError::BadInput(
            "--runs-per-task, --max-running and --cpus-per-task take a whole number of at least 1"
                .into(),
        ));
    }
    eprintln!("study {name}: planning its runs (none is run) and timing each kind of run…");
    let (res, recorded) = with_exec(Exec::Plan, || {
        super::run_named(name, mode, true, rerun_stale, &out)
    });
    res?;
    let plan = PlanFile::build(name, mode, &out, &recorded, o.runs_per_task, o.cpus)?;
    let exe = absolute(&std::env::current_exe().map_err(|e| {
        AppError::BadInput(format!("cannot find the rheoscope binary's path: {e}"))
    })?);
    let r = Resources::of(&plan, o);
    let logs = out.join(script::LOGS);
    std::fs::create_dir_all(&logs)
        .map_err(|e| AppError::BadInput(format!("cannot create {}: {e}", logs.display())))?;
    let path = plan.write(&out)?;
    let array = out.join(script::ARRAY_SCRIPT);
    crate::io::write_atomic(
        &array,
        script::array_script(&plan, o, &r, &out, &exe).as_bytes(),
    )?;
    crate::io::write_atomic(
        &out.join(script::COLLECT_SCRIPT),
        script::collect_script(&plan, o, &out, &exe).as_bytes(),
    )?;
    print_summary(&plan, o, &r, &path);
    let line = script::submit_line(&out);
    println!("Submit with:\n  {line}");
    if o.submit {
        submit(&line)?;
    } else {
        println!("(nothing submitted: add --submit to submit it now)");
    }
    Ok(plan)
}

fn print_summary(plan: &PlanFile, o: &SlurmOptions, r: &Resources, path: &Path) {
    let n = plan.runs.len();
    let (lo, hi) = plan
        .runs
        .iter()
        .map(|r| r.core_hours)
        .fold((f64::INFINITY, 0.0f64), |(a, b), h| (a.min(h), b.max(h)));
    println!(
        "study {} ({}): {n} runs in {} tasks of up to {} runs, wrote {}",
        plan.study,
        plan.mode,
        plan.tasks.len(),
        o.runs_per_task,
        path.display()
    );
    println!(
        "each task: {} cores, {} MiB, time limit {}{}",
        r.cpus,
        r.memory_mib,
        script::slurm_time(r.minutes),
        if r.minutes < r.minutes_uncapped {
            format!(
                " (capped by --time-max; the longest task needs about {}, and goes on over requeues)",
                script::slurm_time(r.minutes_uncapped)
            )
        } else {
            String::new()
        }
    );
    println!(
        "cost: {} to {} per run, {} in total (on this machine as loaded now: the study's own estimate or check's calibration, packing included; without the margin ×{})",
        core_time(lo),
        core_time(hi),
        core_time(r.core_hours),
        o.time_margin
    );
}

/// Runs the submit line's two steps, stopping at the first that fails.
fn submit(line: &str) -> Result<(), AppError> {
    let steps = line.replacen(" && ", "\n", 1);
    let st = std::process::Command::new("bash")
        .args([
            "-c",
            &format!("set -e\n{steps}\necho \"submitted array job $jid\""),
        ])
        .status()
        .map_err(|e| AppError::BadInput(format!("cannot run bash to submit: {e}")))?;
    if !st.success() {
        return Err(AppError::Refused(
            "sbatch did not accept the jobs (its message is above); the scripts are in the study folder"
                .into(),
        ));
    }
    Ok(())
}
