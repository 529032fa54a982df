//! `study.sbatch` (the job array over the plan's tasks) and `collect.sbatch` (the job that
//! builds the tables after it), with resources from the plan's estimates.

use std::fmt::Write as _;
use std::path::Path;

use super::plan::PlanFile;
use crate::headless::{shell_word as sh, AppError};

/// The job array's script in the study folder.
pub const ARRAY_SCRIPT: &str = "study.sbatch";
/// The collect job's script in the study folder.
pub const COLLECT_SCRIPT: &str = "collect.sbatch";
/// The folder of the per-task logs inside the study folder.
pub const LOGS: &str = "logs";

/// Seconds before the time limit at which Slurm warns the batch script with SIGUSR1.
pub const WARN_SECONDS: u64 = 180;

/// What `--slurm` was given.
#[derive(Clone, Debug)]
pub struct SlurmOptions {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--account`.
    pub account: Option<String>,
    /// `--qos`.
    pub qos: Option<String>,
    /// `--constraint`: the node feature that pins the CPU type.
    pub constraint: Option<String>,
    /// `--runs-per-task`.
    pub runs_per_task: usize,
    /// `--max-running`: the array's `%M` throttle (None: no throttle).
    pub max_running: Option<usize>,
    /// `--time-margin`: the estimate is multiplied by it.
    pub time_margin: f64,
    /// `--time-max`, in minutes: no task asks for more (longer runs go on over requeues).
    pub time_max_minutes: u64,
    /// `--cpus-per-task` (None: from the box size).
    pub cpus: Option<usize>,
    /// `--submit`.
    pub submit: bool,
}

/// `--time-max`: minutes, `H:MM`, `H:MM:SS` or `D-H[:MM[:SS]]` as Slurm writes times.
pub fn parse_time(text: &str) -> Result<u64, AppError> {
    let bad = || {
        AppError::BadInput(format!(
            "--time-max `{text}` is not a time; give minutes (`90`), `HH:MM:SS` or `D-HH:MM:SS`"
        ))
    };
    let (days, rest) = match text.split_once('-') {
        Some((d, r)) => (d.trim().parse::<u64>().map_err(|_| bad())?, r),
        None => (0, text),
    };
    let parts: Vec<u64> = rest
        .split(':')
        .map(|p| p.trim().parse::<u64>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    let minutes = match (text.contains('-'), parts.as_slice()) {
        (false, [m]) => *m,
        (true, [h]) => h * 60,
        (_, [h, m]) => h * 60 + m,
        (_, [h, m, s]) => h * 60 + m + s.div_ceil(60),
        _ => return Err(bad()),
    } + days * 1440;
    if minutes == 0 {
        return Err(bad());
    }
    Ok(minutes)
}

/// Minutes as Slurm's `D-HH:MM:SS`.
pub fn slurm_time(minutes: u64) -> String {
    let (d, h, m) = (minutes / 1440, minutes / 60 % 24, minutes % 60);
    if d > 0 {
        format!("{d}-{h:02}:{m:02}:00")
    } else {
        format!("{h:02}:{m:02}:00")
    }
}

/// The resources of the array: one request for every element, the largest task's.
#[derive(Clone, Debug)]
pub struct Resources {
    /// Cores per task.
    pub cpus: usize,
    /// Memory per task (MiB).
    pub memory_mib: u64,
    /// Time limit per task (minutes), capped.
    pub minutes: u64,
    /// The largest task's estimate before the cap (minutes).
    pub minutes_uncapped: u64,
    /// Core-hours of the whole plan (the estimate, without the margin).
    pub core_hours: f64,
}

impl Resources {
    /// From the plan's estimates: memory plus a quarter and 256 MiB, the time of the costliest
    /// task at `cpus` cores (perfect scaling) times the margin plus five minutes of start-up.
    pub fn of(plan: &PlanFile, o: &SlurmOptions) -> Resources {
        let cpus = plan.cpus_per_task;
        let memory = plan.runs.iter().map(|r| r.memory_mib).max().unwrap_or(0);
        let task_minutes = |t: &Vec<usize>| {
            let h: f64 = t.iter().map(|&i| plan.runs[i].core_hours).sum();
            (h * 60.0 / cpus as f64 * o.time_margin).ceil() as u64 + 5
        };
        let longest = plan.tasks.iter().map(task_minutes).max().unwrap_or(5);
        Resources {
            cpus,
            memory_mib: memory + memory / 4 + 256,
            minutes: longest.min(o.time_max_minutes),
            minutes_uncapped: longest,
            core_hours: plan.runs.iter().map(|r| r.core_hours).sum(),
        }
    }
}

/// The `#SBATCH` lines every script has: name, one node, resources, log, and the site's flags.
fn header(name: &str, r: &Resources, log: &str, o: &SlurmOptions) -> String {
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(s, "#SBATCH --job-name={name}");
    let _ = writeln!(s, "#SBATCH --nodes=1");
    let _ = writeln!(s, "#SBATCH --ntasks=1");
    let _ = writeln!(s, "#SBATCH --cpus-per-task={}", r.cpus);
    let _ = writeln!(s, "#SBATCH --mem={}M", r.memory_mib);
    let _ = writeln!(s, "#SBATCH --time={}", slurm_time(r.minutes));
    let _ = writeln!(s, "#SBATCH --output={log}");
    for (flag, v) in [
        ("partition", &o.partition),
        ("account", &o.account),
        ("qos", &o.qos),
        ("constraint", &o.constraint),
    ] {
        if let Some(v) = v {
            let _ = writeln!(s, "#SBATCH --{flag}={v}");
        }
    }
    s
}

/// The job array's script. `out` and `exe` are absolute.
pub fn array_script(
    plan: &PlanFile,
    o: &SlurmOptions,
    r: &Resources,
    out: &Path,
    exe: &Path,
) -> String {
    let last = plan.tasks.len() - 1;
    let throttle = o.max_running.map(|m| format!("%{m}")).unwrap_or_default();
    let outs = out.display().to_string();
    let mut s = header(
        &format!("rheoscope-{}", plan.study),
        r,
        &format!("{outs}/{LOGS}/task-%a.log"),
        o,
    );
    let _ = writeln!(s, "#SBATCH --array=0-{last}{throttle}");
    let _ = writeln!(s, "#SBATCH --open-mode=append");
    let _ = writeln!(s, "#SBATCH --requeue");
    let _ = writeln!(s, "#SBATCH --signal=B:USR1@{WARN_SECONDS}");
    let names: Vec<String> = plan
        .tasks
        .iter()
        .map(|t| {
            let first = plan.runs[t[0]].label();
            let more = if t.len() > 1 {
                format!("+{}", t.len() - 1)
            } else {
                String::new()
            };
            sh(&format!("rheoscope-{}-{first}{more}", plan.study))
        })
        .collect();
    let _ = write!(
        s,
        r#"
# One task of the plan ({study}, {mode}): its runs one after another, each resumed from its last
# snapshot. SIGUSR1 (Slurm's warning {WARN_SECONDS} s before the time limit) and SIGTERM are
# passed to rheoscope, which writes a snapshot and exits 138 or 143; the task is then requeued
# and goes on where it stopped. Written by `rheoscope study {study} --slurm`.
set -u
RHEOSCOPE=${{RHEOSCOPE:-{exe}}}
OUT={out}
NAMES=({names})
TASK=${{SLURM_ARRAY_TASK_ID:?this script is a Slurm job array element}}
ME="${{SLURM_ARRAY_JOB_ID}}_${{TASK}}"
# sacct shows each element under its runs' name.
scontrol update JobId="$ME" JobName="${{NAMES[$TASK]}}" >/dev/null 2>&1 || true
echo "rheoscope task $TASK of $OUT on $(hostname), job $ME, restart ${{SLURM_RESTART_COUNT:-0}}"
"$RHEOSCOPE" study {study} --task "$TASK" --out "$OUT" &
CHILD=$!
trap 'kill -USR1 "$CHILD" 2>/dev/null' USR1
trap 'kill -TERM "$CHILD" 2>/dev/null' TERM
# wait returns early when a trapped signal arrives: wait again until rheoscope has exited.
while :; do
  wait "$CHILD"
  CODE=$?
  kill -0 "$CHILD" 2>/dev/null || break
done
STATE=$(squeue -h -j "$ME" -o %T 2>/dev/null)
case "$CODE:$STATE" in
  138:*|143:RUNNING|143:COMPLETING)
    echo "rheoscope stopped on a signal (exit $CODE) with a snapshot; requeueing $ME"
    scontrol requeue "$ME" || echo "could not requeue $ME: submit the array again to resume"
    exit 0 ;;
esac
exit "$CODE"
"#,
        study = plan.study,
        mode = plan.mode,
        exe = sh(&exe.display().to_string()),
        out = sh(&outs),
        names = names.join(" "),
    );
    s
}

/// The collect job's script: the tables and figures from what has finished.
pub fn collect_script(plan: &PlanFile, o: &SlurmOptions, out: &Path, exe: &Path) -> String {
    let outs = out.display().to_string();
    // One core, 2 GiB and an hour: the collect job reads summaries and draws figures.
    let r = Resources {
        cpus: 1,
        memory_mib: 2048,
        minutes: 60,
        minutes_uncapped: 60,
        core_hours: 0.0,
    };
    let s = header(
        &format!("rheoscope-{}-collect", plan.study),
        &r,
        &format!("{outs}/{LOGS}/collect-%j.log"),
        o,
    );
    let mut s = s;
    let _ = write!(
        s,
        r#"
# The tables and figures of the study from the runs that have finished (exit 6: partial).
RHEOSCOPE=${{RHEOSCOPE:-{exe}}}
exec "$RHEOSCOPE" study {study} --collect --out {out}
"#,
        study = plan.study,
        exe = sh(&exe.display().to_string()),
        out = sh(&outs),
    );
    s
}

/// The shell line that submits the array and the collect job after it.
pub fn submit_line(out: &Path) -> String {
    let dir = out.display().to_string();
    format!(
        "jid=$(sbatch --parsable {}) && sbatch --dependency=afterany:${{jid%%;*}} {}",
        sh(&format!("{dir}/{ARRAY_SCRIPT}")),
        sh(&format!("{dir}/{COLLECT_SCRIPT}"))
    )
}
