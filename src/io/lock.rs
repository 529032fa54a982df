//! The run folder's lock: `rheoscope.lock` names the process id and host of the run writing
//! into the folder, so a second run given the same `--out` is refused. A lock whose process
//! is gone (same host, no such process) is stale and taken over.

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

/// The owner a lock file names: (pid, host).
fn owner(text: &str) -> Option<(u32, String)> {
    let mut pid = None;
    let mut host = None;
    for l in text.lines() {
        if let Some(v) = l.strip_prefix("pid ") {
            pid = v.trim().parse().ok();
        } else if let Some(v) = l.strip_prefix("host ") {
            host = Some(v.trim().to_string());
        }
    }
    Some((pid?, host?))
}

fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Takes the lock of `dir`. Returns the lock and, when a stale lock was taken over, a note
/// saying so. A live owner is an error naming it (exit 5).
pub fn acquire(dir: &Path) -> Result<(RunLock, Option<String>), IoError> {
    let path = dir.join(FILE);
    let me = format!("pid {}\nhost {}\n", std::process::id(), host());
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
                    Some((pid, h)) if h == host() && !alive(pid) => {
                        note = Some(format!(
                            "took over the stale lock {} of process {pid}, which is gone",
                            path.display()
                        ));
                        fs::remove_file(&path).map_err(|e| super::io_err(&path, e))?;
                    }
                    Some((pid, h)) => {
                        return Err(occupied(&path, &format!("process {pid} on host {h}")))
                    }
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
