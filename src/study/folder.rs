//! The study folder's `study.json` and each run folder's `study-run.json`: which study, mode and
//! results version made the runs, so that runs of another version of the code are never mixed
//! into one table silently.

use std::path::{Path, PathBuf};

use crate::headless::AppError;

/// The version of the studies' results. Bump it whenever a code change can change a run's
/// results (numerics, observables, defaults, a study's runs or their settings): finished runs
/// of another version are then stale, and a study refuses to mix them in.
pub const RESULTS_VERSION: u32 = 2;

/// The study folder's stamp.
pub const STUDY_FILE: &str = "study.json";

/// A run folder's stamp, written before the run starts (so its snapshots are stamped too).
pub const RUN_STAMP: &str = "study-run.json";

/// An opened study folder: its stamp checked and written.
#[derive(Clone, Debug)]
pub struct StudyFolder {
    /// The folder (`--out`).
    pub out: PathBuf,
    /// Study name (`paper`).
    pub name: String,
    /// Mode (`quick`, `medium`, `full`).
    pub mode: String,
    /// `--rerun-stale`: run stale runs again instead of refusing.
    pub rerun_stale: bool,
}

fn stamp(name: &str, mode: &str) -> serde_json::Value {
    serde_json::json!({
        "study": name,
        "mode": mode,
        "results_version": RESULTS_VERSION,
        "crate_version": env!("CARGO_PKG_VERSION"),
    })
}

fn read_json(path: &Path) -> Result<Option<serde_json::Value>, AppError> {
    match std::fs::read_to_string(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(AppError::BadInput(format!(
            "cannot read {}: {e}",
            path.display()
        ))),
        Ok(t) => serde_json::from_str(&t).map(Some).map_err(|e| {
            AppError::BadInput(format!(
                "{} is not a study stamp ({e}); give a new --out",
                path.display()
            ))
        }),
    }
}

/// The results version a stamp names ("none" for a folder without one).
fn version_of(v: Option<&serde_json::Value>) -> String {
    v.and_then(|v| v.get("results_version"))
        .map(|x| x.to_string())
        .unwrap_or_else(|| "none".into())
}

fn has_files(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|mut d| d.next().is_some())
}

/// The mode name of a study with a quick and a full version.
pub fn quick_or_full(quick: bool) -> &'static str {
    if quick {
        "quick"
    } else {
        "full"
    }
}

impl StudyFolder {
    /// Opens (or creates) the study folder `out` for study `name` in `mode`. A folder of another
    /// study or mode is bad input; one of another results version (or with files but no
    /// `study.json`) too, unless `rerun_stale`, when its stale runs are run again.
    pub fn open(
        out: &Path,
        name: &str,
        mode: &str,
        rerun_stale: bool,
    ) -> Result<StudyFolder, AppError> {
        let path = out.join(STUDY_FILE);
        let old = read_json(&path)?;
        if let Some(o) = &old {
            if o["study"] != name || o["mode"] != mode {
                return Err(AppError::BadInput(format!(
                    "{} holds the study `{}` in mode {}, not `{name}` in mode {mode}; give another --out",
                    out.display(),
                    o["study"].as_str().unwrap_or("?"),
                    o["mode"].as_str().unwrap_or("?"),
                )));
            }
        }
        let same = old
            .as_ref()
            .is_some_and(|o| o["results_version"] == RESULTS_VERSION);
        let stale = !same && (old.is_some() || has_files(out));
        if stale {
            let was = version_of(old.as_ref());
            if !rerun_stale {
                return Err(AppError::BadInput(format!(
                    "{} holds runs of results version {was}, this rheoscope makes results version {RESULTS_VERSION}: they are not mixed in. Give a new --out to start afresh, or add --rerun-stale to run the stale runs again in this folder",
                    out.display()
                )));
            }
            eprintln!(
                "study {name}: --rerun-stale: {} holds runs of results version {was}; they are run again under version {RESULTS_VERSION}",
                out.display()
            );
        }
        std::fs::create_dir_all(out)
            .map_err(|e| AppError::BadInput(format!("cannot create {}: {e}", out.display())))?;
        // Unchanged stamps are not rewritten: the tasks of a job array open one folder at once.
        let new = stamp(name, mode);
        if old.as_ref() != Some(&new) {
            let text = serde_json::to_string_pretty(&new).expect("JSON");
            crate::io::write_atomic(&path, text.as_bytes())?;
        }
        Ok(StudyFolder {
            out: out.to_path_buf(),
            name: name.into(),
            mode: mode.into(),
            rerun_stale,
        })
    }

    /// Whether a run folder is stamped with this results version (its results may be read).
    pub fn is_current(&self, dir: &Path) -> bool {
        read_json(&dir.join(RUN_STAMP))
            .ok()
            .flatten()
            .is_some_and(|o| o["results_version"] == RESULTS_VERSION)
    }

    /// Checks a run folder's stamp before it is read, resumed or run. A folder with files but
    /// another (or no) stamp is stale: bad input, or with `--rerun-stale` emptied to run again.
    /// Stamps a folder that is to be run.
    pub fn claim_run(&self, dir: &Path) -> Result<(), AppError> {
        let path = dir.join(RUN_STAMP);
        let old = read_json(&path)?;
        let same = old
            .as_ref()
            .is_some_and(|o| o["results_version"] == RESULTS_VERSION);
        if !same && has_files(dir) {
            let was = version_of(old.as_ref());
            if !self.rerun_stale {
                return Err(AppError::BadInput(format!(
                    "{} is a run of results version {was}, this rheoscope makes results version {RESULTS_VERSION}: it is not mixed in. Give a new --out, or add --rerun-stale to run it again",
                    dir.display()
                )));
            }
            eprintln!(
                "study {}: --rerun-stale: running {} again (results version {was} → {RESULTS_VERSION})",
                self.name,
                dir.display()
            );
            std::fs::remove_dir_all(dir)
                .map_err(|e| AppError::BadInput(format!("cannot clear {}: {e}", dir.display())))?;
        }
        if !same {
            std::fs::create_dir_all(dir)
                .map_err(|e| AppError::BadInput(format!("cannot create {}: {e}", dir.display())))?;
            let text = serde_json::to_string_pretty(&stamp(&self.name, &self.mode)).expect("JSON");
            crate::io::write_atomic(&path, text.as_bytes())?;
        }
        Ok(())
    }
}
