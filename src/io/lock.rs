//! The run folder's lock: `rheoscope.lock` names the process id and host of the run writing
//! into the folder, and under Slurm its job id, so a second run given the same `--out` is
//! refused. A lock is stale and taken over when its process is gone (same host, no such
//! process), or when it names this very Slurm job (a requeued job's earlier life is over), or a
//! Slurm job that `squeue` no longer lists as running.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use super::IoError;

/// The lock file's name inside a run folder.
pub const FILE: &str = "rheoscope.lock";

/// A held lock; dropping it removes the file.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.path);
    }
}

/// This machine's name (`/proc/sys/kernel/hostname`; `unknown` where it cannot be read).
pub fn host() -> String {
    fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// This process's Slurm job (`<array job>_<task>` for an array element), if it is one.
pub fn slurm_job() -> Option<String> {
    let var = |k: &str| std::env::var(k).ok().filter(|v| !v.trim().is_empty());
    match (var("SLURM_ARRAY_JOB_ID"), var("SLURM_ARRAY_TASK_ID")) {
        (Some(a), Some(t)) => Some(format!("{a}_{t}")),
        _ => var("SLURM_JOB_ID"),
    }
}

/// The owner a lock file names.
#[derive(Debug, PartialEq)]
struct Owner {
    pid: u32,
    host: String,
    job: Option<String>,
}

fn owner(text: &str) -> Option<Owner> {
    let (mut pid, mut host, mut job) = (None, None, None);
    for l in text.lines() {
        if let Some(v) = l.strip_prefix("pid ") {
            pid = v.trim().parse().ok();
        } else if let Some(v) = l.strip_prefix("host ") {
            host = Some(v.trim().to_string());
        } else if let Some(v) = l.strip_prefix("job ") {
            job = Some(v.trim().to_string());
        }
    }
    Some(Owner {
        pid: pid?,
        host: host?,
        job,
    })
}

/// Whether Slurm still runs `job`: None when `squeue` cannot tell (not installed, no
/// controller), so that a lock is never taken from a job that may be alive.
fn slurm_running(job: &str) -> Option<bool> {
    let out = std::process::Command::new("squeue")
        .args(["-h", "-o", "%T", "-j", job])
        .output()
        .ok()?;
    if !out.status.success() {
        // squeue refuses the id of a job it has forgotten: finished long ago.
        let err = String::from_utf8_lossy(&out.stderr);
        return err.contains("Invalid job id").then_some(false);
    }
    let state = String::from_utf8_lossy(&out.stdout);
    Some(state.lines().any(|l| {
        matches!(
            l.trim(),
            "RUNNING" | "COMPLETING" | "SUSPENDED" | "CONFIGURING" | "STOPPED" | "SIGNALING"
        )
    }))
}

/// Why the lock of `o` is stale, or None when its owner may be alive.
fn stale_reason(o: &Owner) -> Option<String> {
    if o.host == host() && !alive(o.pid) {
        return Some(format!("of process {}, which is gone", o.pid));
    }
    let job = o.job.as_deref()?;
    if slurm_job().as_deref() == Some(job) {
        return Some(format!(
            "of an earlier run of this Slurm job {job} (process {} on {})",
            o.pid, o.host
        ));
    }
    (slurm_running(job) == Some(false)).then(|| {
        format!(
            "of Slurm job {job} (process {} on {}), which no longer runs",
            o.pid, o.host
        )
    })
}

fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Takes the lock of `dir`. Returns the lock and, when a stale lock was taken over, a note
/// saying so. A live owner is an error naming it (exit 5).
pub fn acquire(dir: &Path) -> Result<(RunLock, Option<String>), IoError> {
    let path = dir.join(FILE);
    let mut me = format!("pid {}\nhost {}\n", std::process::id(), host());
    if let Some(job) = slurm_job() {
        me.push_str(&format!("job {job}\n"));
    }
    let mut note = None;
    for _ in 0..2 {
        match fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
        {
            Ok(mut f) => {
                f.write_all(me.as_bytes())
                    .and_then(|()| f.sync_all())
                    .map_err(|e| super::io_err(&path, e))?;
                return Ok((RunLock { path }, note));
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let text = fs::read_to_string(&path).unwrap_or_default();
                match owner(&text) {
                    Some(o) => match stale_reason(&o) {
                        Some(why) => {
                            note =
                                Some(format!("took over the stale lock {} {why}", path.display()));
                            fs::remove_file(&path).map_err(|e| super::io_err(&path, e))?;
                        }
                        None => {
                            let job = o
                                .job
                                .map(|j| format!(" (Slurm job {j})"))
                                .unwrap_or_default();
                            let who = format!("process {} on host {}{job}", o.pid, o.host);
                            return Err(occupied(&path, &who));
                        }
                    },
                    None => return Err(occupied(&path, "an unreadable owner")),
                }
            }
            Err(e) => return Err(super::io_err(&path, e)),
        }
    }
    Err(occupied(&path, "another run that took it just now"))
}

fn occupied(path: &Path, who: &str) -> IoError {
    IoError {
        path: path.display().to_string(),
        source: std::io::Error::other(format!("the run folder is in use by {who}")),
        hint: "; give another --out, or remove the lock file if that run is gone".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn second_owner_refused_stale_taken_over_released_on_drop() {
        let dir = std::env::temp_dir().join(format!("rheoscope-lock-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let (lock, note) = acquire(&dir).unwrap();
        assert!(note.is_none());
        let e = acquire(&dir).unwrap_err().to_string();
        assert!(
            e.contains(&format!("process {}", std::process::id())),
            "{e}"
        );
        drop(lock);
        assert!(!dir.join(FILE).exists());
        // No process has pid 2^31 - 2 (above Linux's pid_max limit of 2^22).
        fs::write(dir.join(FILE), format!("pid 2147483646\nhost {}\n", host())).unwrap();
        let (_lock, note) = acquire(&dir).unwrap();
        assert!(note.unwrap().contains("stale"));
        drop(_lock);
        fs::remove_dir_all(&dir).ok();
    }
}
