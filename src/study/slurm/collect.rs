//! `study NAME --collect`: the study's tables and figures from the runs of its plan that have
//! finished, a list of the others (missing, running, stopped, refused), and the tables marked
//! partial until every run is in (exit 6).

use std::fmt::Write as _;
use std::path::Path;

use super::plan::PlanFile;
use super::task::REFUSED_FILE;
use crate::headless::AppError;
use crate::study::resume::newest_snapshot;
use crate::study::{with_exec, Exec, StudyFolder};

/// The file that lists what a partial table lacks (removed once the study is complete).
pub const PARTIAL_FILE: &str = "PARTIAL.txt";

/// Where a planned run stands.
#[derive(Clone, Debug, PartialEq)]
pub enum Status {
    /// Finished: its results are in the tables.
    Completed,
    /// Stopped by a health check: its results up to the last good state are in the tables.
    HealthStop(String),
    /// A process holds its lock (the lock's owner).
    Running(String),
    /// Interrupted with a snapshot at this step: its task resumes it.
    Stopped(u64),
    /// Refused by `check` (the reason).
    Refused(String),
    /// Of another results version.
    Stale,
    /// Not started.
    Missing,
}

impl Status {
    /// Whether its results are in the tables.
    pub fn done(&self) -> bool {
        matches!(self, Status::Completed | Status::HealthStop(_))
    }

    /// One line for the list of unfinished runs.
    pub fn describe(&self) -> String {
        match self {
            Status::Completed => "completed".into(),
            Status::HealthStop(w) => format!("stopped by a health check: {w}"),
            Status::Running(o) => format!("running ({o})"),
            Status::Stopped(s) => {
                format!("stopped at step {s} with a snapshot; its task resumes it")
            }
            Status::Refused(w) => format!("refused: {w}"),
            Status::Stale => "of another results version".into(),
            Status::Missing => "not started".into(),
        }
    }
}

/// The status of the run folder `dir`.
pub fn status(folder: &StudyFolder, dir: &Path) -> Status {
    if !folder.is_current(dir) {
        return if dir.join(crate::study::folder::RUN_STAMP).exists() {
            Status::Stale
        } else {
            Status::Missing
        };
    }
    let summary = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    if let Some(s) = &summary {
        if s["stop_reason"] == "completed" {
            return Status::Completed;
        }
        if s["stop_reason"] == "unstable" {
            let why = s["health"].as_str().unwrap_or("a health check");
            return Status::HealthStop(why.split("; last good state").next().unwrap_or(why).into());
        }
    }
    if let Ok(text) = std::fs::read_to_string(dir.join(crate::io::lock::FILE)) {
        let owner: Vec<&str> = text.lines().map(str::trim).collect();
        return Status::Running(owner.join(", "));
    }
    if let Ok(text) = std::fs::read_to_string(dir.join(REFUSED_FILE)) {
        return Status::Refused(text.lines().next().unwrap_or("").into());
    }
    match newest_snapshot(dir) {
        Some((step, _)) => Status::Stopped(step),
        None => Status::Missing,
    }
}

/// Builds the tables of the plan in `out` from what has finished. Ok when every run is in;
/// `Partial` (exit 6) listing the others when not.
pub fn collect(name: &str, out: &Path) -> Result<(), AppError> {
    let plan = PlanFile::read(out, name)?;
    let folder = StudyFolder::open(out, &plan.study, &plan.mode, false)?;
    let statuses: Vec<_> = plan
        .runs
        .iter()
        .map(|r| (r, status(&folder, &out.join(&r.folder))))
        .collect();
    let done = statuses.iter().filter(|(_, s)| s.done()).count();
    let (res, _) = with_exec(Exec::Collect, || {
        super::run_named(&plan.study, &plan.mode, true, false, out)
    });
    res?;
    let partial_path = out.join(PARTIAL_FILE);
    let n = plan.runs.len();
    for (r, s) in statuses
        .iter()
        .filter(|(_, s)| matches!(s, Status::HealthStop(_)))
    {
        println!("{}: {}", r.folder, s.describe());
    }
    if done == n {
        let _ = std::fs::remove_file(&partial_path);
        println!(
            "study {name}: complete, all {n} runs collected into {}",
            out.display()
        );
        return Ok(());
    }
    let mut list = format!(
        "Partial: {done} of {n} runs of study {name} ({}) have finished; the tables hold those.\n",
        plan.mode
    );
    for (r, s) in statuses.iter().filter(|(_, s)| !s.done()) {
        let _ = writeln!(list, "{}: {}", r.folder, s.describe());
    }
    crate::io::write_atomic(&partial_path, list.as_bytes())?;
    mark_partial(out, name, done, n)?;
    print!("{list}");
    Err(AppError::Partial(format!(
        "study {name}: partial, {} of {n} runs not finished (listed in {}); collect again when they have",
        n - done,
        partial_path.display()
    )))
}

/// Puts a partial note at the top of the study's Markdown table.
fn mark_partial(out: &Path, name: &str, done: usize, n: usize) -> Result<(), AppError> {
    let md = out.join(format!("{}.md", name.replace('-', "_")));
    if let Ok(text) = std::fs::read_to_string(&md) {
        let note = format!(
            "**Partial: {done} of {n} runs have finished; the runs not yet in are listed in {PARTIAL_FILE}.**\n\n"
        );
        crate::io::write_atomic(&md, format!("{note}{text}").as_bytes())?;
    }
    Ok(())
}
