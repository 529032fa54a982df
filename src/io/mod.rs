//! Run folders and result files: `summary.json`, `timeseries.csv`, `run.h5`, plots, the
//! ParaView files (`cells.xdmf` and its frames, `fluid.xdmf`) and snapshots, all written
//! atomically (temporary file in the same folder, then rename), so an interrupted write never
//! leaves a half file in place of a good one.

pub mod export;
pub mod hdf5;
pub mod lock;
pub mod plot;
pub mod snapshot;
pub mod stretch;
pub mod sweep;
pub mod xdmf;

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::{Map, Value};

use crate::observe::Sample;

/// Errors writing results; the message names the path.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {source}{hint}")]
pub struct IoError {
    /// The file or folder.
    pub path: String,
    /// The OS error.
    pub source: std::io::Error,
    /// A hint (e.g. for a full disk).
    pub hint: String,
}

/// An [`IoError`] for `path` with a hint on what to do.
pub(crate) fn io_err(path: &Path, e: std::io::Error) -> IoError {
    let what = match e.raw_os_error() {
        Some(28) | Some(122) => {
            "the disk is full (or the quota reached): free space or give another --out"
        }
        Some(13) | Some(1) | Some(30) => "the folder is not writable: give another --out",
        Some(17) | Some(20) => "a file stands where a folder should be: give another --out",
        _ => "give another --out, or fix the cause above",
    };
    let hint = format!("; {what} (nothing already written was removed)");
    IoError {
        path: path.display().to_string(),
        source: e,
        hint,
    }
}

/// The run folder: `--out DIR`, or `output/<preset>-<UTC timestamp>/`.
pub fn run_dir(out: Option<&Path>, preset: &str) -> Result<PathBuf, IoError> {
    let dir = match out {
        Some(d) => d.to_path_buf(),
        None => PathBuf::from("output").join(format!("{preset}-{}", utc_stamp())),
    };
    if dir.exists() && !dir.is_dir() {
        return Err(IoError {
            path: dir.display().to_string(),
            source: std::io::Error::other("it is a file, not a folder"),
            hint: "; give --out a folder that does not exist yet or is a run folder (nothing was removed)".into(),
        });
    }
    fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
    Ok(dir)
}

/// `YYYYMMDDTHHMMSSZ` from the system clock (no time-zone database needed).
pub fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = (secs / 86400, secs % 86400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

/// Writes bytes to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension()
            .map(|e| e.to_string_lossy().into_owned())
            .unwrap_or_default()
    ));
    let res = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)?;
        // Make the rename itself durable (best effort: not every platform opens folders).
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            if let Ok(d) = fs::File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    })();
    res.map_err(|e| {
        let _ = fs::remove_file(&tmp);
        io_err(path, e)
    })
}

/// The file of an interrupted run's folder that says how to continue it.
pub const RESUME_FILE: &str = "RESUME.txt";

/// Writes `RESUME.txt`: why the run stopped, then the command that continues it.
pub fn write_resume(dir: &Path, why: &str, command: &str) -> Result<PathBuf, IoError> {
    let path = dir.join(RESUME_FILE);
    write_atomic(
        &path,
        format!("{why}\nTo continue it:\n\n    {command}\n").as_bytes(),
    )?;
    Ok(path)
}

/// Writes `summary.json`. Non-finite numbers are written as `null`, never as NaN.
pub fn write_summary(dir: &Path, summary: &Map<String, Value>) -> Result<PathBuf, IoError> {
    let path = dir.join("summary.json");
    let text =
        serde_json::to_string_pretty(&Value::Object(summary.clone())).expect("JSON of a map");
    write_atomic(&path, format!("{text}\n").as_bytes())?;
    Ok(path)
}

/// Writes `timeseries.csv`: `step,strain,<columns>`; non-finite values are left empty.
pub fn write_timeseries(
    dir: &Path,
    columns: &[String],
    samples: &[Sample],
) -> Result<PathBuf, IoError> {
    let path = dir.join("timeseries.csv");
    let mut s = String::from("step,strain");
    for c in columns {
        s.push(',');
        s.push_str(c);
    }
    s.push('\n');
    for smp in samples {
        s.push_str(&format!("{},{}", smp.step, smp.strain));
        for v in &smp.values {
            if v.is_finite() {
                s.push_str(&format!(",{v}"));
            } else {
                s.push(',');
            }
        }
        s.push('\n');
    }
    write_atomic(&path, s.as_bytes())?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamp_shape() {
        let s = utc_stamp();
        assert_eq!(s.len(), 16);
        assert!(s.starts_with("20"));
        assert!(s.ends_with('Z'));
    }
}
