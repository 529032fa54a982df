//! Headless runs: the same runner the TUI uses, with a progress bar on a terminal and plain
//! periodic lines otherwise. Ctrl-C, SIGTERM and a hang-up end the run early and keep the
//! results so far, with a snapshot and `RESUME.txt` ([`signals`]).

pub mod signals;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::check::Check;
use crate::io;
use crate::observe::Observer;
use crate::preset::{Override, Plan, PresetError, RunLength, Source};
use crate::runner::{self, Command, Event, Outcome, RunOptions, StopReason};
use crate::scene::World;

/// Errors that end a command, each with its exit code.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// Bad input (exit 2).
    #[error("{0}")]
    Preset(#[from] PresetError),
    /// Bad input that is not a preset problem (exit 2).
    #[error("{0}")]
    BadInput(String),
    /// Valid but refused before starting (exit 3).
    #[error("{0}")]
    Refused(String),
    /// Stopped by a health check (exit 4).
    #[error("{0}")]
    Unstable(String),
    /// Interrupted by a signal (exit 128 + the signal: 130 Ctrl-C, 143 SIGTERM, 129
    /// hang-up, 138 SIGUSR1); the snapshot and results so far were written.
    #[error("interrupted by {}; results so far are in {dir}; continue with: {resume}", signals::name(*.signal))]
    Interrupted {
        /// The run folder.
        dir: String,
        /// The signal.
        signal: i32,
        /// The command that continues the run.
        resume: String,
    },
    /// Not an error: a scene without time stepping finished and wrote its results here (exit 0).
    #[error("results in {0}")]
    Done(String),
    /// Not an error: this process was a rank other than 0 of a distributed run, which rank 0
    /// reported (exit 0).
    #[error("served rank 0")]
    Served,
    /// Writing results failed, or the run folder is unusable or in use (exit 5).
    #[error("{0}")]
    Io(#[from] io::IoError),
    /// A study's tables were written from the runs that have finished, but some have not
    /// (exit 6); the message lists them.
    #[error("{0}")]
    Partial(String),
}

impl From<io::snapshot::SnapshotError> for AppError {
    fn from(e: io::snapshot::SnapshotError) -> AppError {
        match e {
            io::snapshot::SnapshotError::Memory { .. } => AppError::Refused(e.to_string()),
            _ => AppError::BadInput(e.to_string()),
        }
    }
}

impl AppError {
    /// The documented exit code.
    pub fn code(&self) -> i32 {
        match self {
            AppError::Preset(_) | AppError::BadInput(_) => 2,
            AppError::Refused(_) => 3,
            AppError::Unstable(_) => 4,
            AppError::Interrupted { signal, .. } => 128 + signal,
            AppError::Io(_) => 5,
            AppError::Partial(_) => 6,
            AppError::Done(_) | AppError::Served => 0,
        }
    }
}

/// What `run` was asked to do.
#[derive(Clone, Debug, Default)]
pub struct RunRequest {
    /// Preset name or path.
    pub preset: String,
    /// `--set` overrides.
    pub overrides: Vec<Override>,
    /// `--steps`.
    pub steps: Option<u64>,
    /// `--strain`.
    pub strain: Option<f64>,
    /// `--seed`.
    pub seed: Option<u64>,
    /// `--out`.
    pub out: Option<PathBuf>,
    /// `--force`: run even if the check fails.
    pub force: bool,
    /// `--quiet`: no progress output.
    pub quiet: bool,
    /// Stop after this much wall time (used by `rheoscope` with no terminal).
    pub max_seconds: Option<f64>,
    /// `--resume FILE`: continue from a snapshot (the preset is then ignored).
    pub resume: Option<PathBuf>,
    /// Threads of the run's own pool (None: the process's global pool).
    pub threads: Option<usize>,
    /// `--ranks-grid`: the ranks along x and y of a run under MPI (None: chosen).
    pub ranks_grid: Option<crate::decomp::Grid>,
}

/// Loads the plan of a request, applying `--steps`, `--strain` and `--seed`.
pub fn plan_of(req: &RunRequest) -> Result<Plan, AppError> {
    let mut ov = req.overrides.clone();
    if let Some(n) = req.steps {
        ov.push(Override {
            key: "run.steps".into(),
            value: toml::Value::Integer(n as i64),
        });
    }
    if let Some(s) = req.strain {
        ov.push(Override {
            key: "run.strain".into(),
            value: toml::Value::Float(s),
        });
    }
    if let Some(s) = req.seed {
        ov.push(Override {
            key: "scene.seed".into(),
            value: toml::Value::Integer(s as i64),
        });
    }
    Ok(Plan::load(&req.preset, &ov)?)
}

/// Runs the pre-run check: refuses (exit 3) unless forced, warns otherwise.
pub fn guard(plan: &Plan, force: bool, quiet: bool) -> Result<(), AppError> {
    guard_with(&Check::of(plan), plan, force, quiet)
}

/// [`guard`] with a check already made (a resumed run checks its memory as held).
pub fn guard_with(check: &Check, plan: &Plan, force: bool, quiet: bool) -> Result<(), AppError> {
    let failures = check.failures();
    for v in &check.verdicts {
        if let (Some(w), false) = (&v.warning, quiet) {
            note!("warning: {w}");
        }
    }
    if !failures.is_empty() {
        if force {
            for f in &failures {
                note!("warning: --force: running although {f}");
            }
        } else {
            return Err(AppError::Refused(format!(
                "{}\n(`rheoscope check {}` shows the derived numbers; --force runs anyway)",
                failures.join("\n"),
                plan.name
            )));
        }
    }
    Ok(())
}

/// Writes the results of a run into its folder and returns the files written (with the index
/// of the mesh series the run kept).
pub fn write_results(dir: &Path, outcome: &Outcome) -> Result<Vec<PathBuf>, AppError> {
    let mut files = io::export::export(dir, &outcome.results())?;
    let index = dir.join(io::xdmf::INDEX);
    if outcome.world.plan.run.mesh_every.is_some() && index.is_file() {
        files.push(index);
    }
    Ok(files)
}

/// The world and observer of `--resume FILE`, with `--set`, `--steps` and `--strain` applied.
///
/// `--set` changes the parameters as a live change would (validated: bad values exit 2, an
/// unstable result exits 3 unless forced) and restarts the running averages; `--steps` and
/// `--strain` are totals from the start and change nothing else, so a run resumed with the
/// same `--steps` ends exactly where the uninterrupted run would have.
pub fn resume_world(req: &RunRequest, snapshot: &Path) -> Result<(World, Observer), AppError> {
    if !req.preset.is_empty() && !req.quiet {
        note!(
            "warning: preset `{}` ignored: with --resume the parameters come from the snapshot (change them with --set)",
            req.preset
        );
    }
    if req.seed.is_some() && !req.quiet {
        note!("warning: --seed ignored with --resume: the seed only shapes the start of a run");
    }
    let (mut world, mut observer, notes) = io::snapshot::read_noting(snapshot)?;
    if !req.quiet {
        for n in notes {
            note!("warning: {n}");
        }
    }
    let live = !req.overrides.is_empty();
    let mut changes = req.overrides.clone();
    if let Some(n) = req.steps {
        changes.push(Override {
            key: "run.steps".into(),
            value: toml::Value::Integer(n as i64),
        });
    }
    if let Some(s) = req.strain {
        changes.push(Override {
            key: "run.strain".into(),
            value: toml::Value::Float(s),
        });
    }
    if !changes.is_empty() {
        let src = Source {
            origin: format!("--set on snapshot {}", snapshot.display()),
            name: world.plan.name.clone(),
            text: world.plan.table.clone(),
        };
        let new = Plan::from_source(&src, &changes)?;
        let what = runner::apply_change(&mut world, &changes).map_err(|why| {
            let msg = format!("--set on a resumed run: {why}");
            if Check::of_live(&new).first_failure().as_deref() == Some(why.as_str()) {
                AppError::Refused(format!(
                    "{msg}\n(live changes are always checked; --force does not apply to them)"
                ))
            } else {
                AppError::BadInput(msg)
            }
        })?;
        if live {
            // The change passed the check: this prints its warnings only.
            guard_with(&Check::of_live(&new), &new, req.force, req.quiet)?;
        }
        if live {
            observer.restart_averages();
            if !req.quiet {
                note!("applied: {what}");
            }
        }
    }
    let total = world.plan.total_steps();
    if total < world.step {
        return Err(AppError::BadInput(format!(
            "the snapshot is at step {} (strain {:.4}), past the run's end at step {total}; give a larger --steps or --strain (totals from the start)",
            world.step, world.strain
        )));
    }
    Ok((world, observer))
}

/// A headless run from start to finish. Returns the outcome and the run folder.
pub fn run(req: &RunRequest) -> Result<(Outcome, PathBuf), AppError> {
    // The ranks other than 0 of a distributed run build the same world silently, then follow.
    let follower = crate::decomp::comm::rank() != 0;
    let quiet_req;
    let req = if follower {
        quiet_req = RunRequest {
            quiet: true,
            ..req.clone()
        };
        &quiet_req
    } else {
        req
    };
    let (mut world, observer) = match req.resume.as_deref() {
        Some(snap) => {
            let (w, o) = resume_world(req, snap)?;
            (w, Some(o))
        }
        None => {
            let plan = plan_of(req)?;
            guard(&plan, req.force, req.quiet)?;
            if plan.is_stretch() {
                return Err(run_stretch(&plan, req));
            }
            let w = World::new(&plan).map_err(|e| AppError::Refused(e.to_string()))?;
            if let (Some(r), false) = (
                w.cells.as_ref().and_then(|c| c.placement.as_ref()),
                req.quiet,
            ) {
                note!("placement: {}", r.line());
            }
            (w, None)
        }
    };
    if let Some(comm) = crate::decomp::comm::take().filter(|c| c.size() > 1) {
        crate::scene::part::Part::attach(&mut world, comm, req.ranks_grid)
            .map_err(AppError::BadInput)?;
        if follower {
            signals::leave_to_rank_0();
            world.serve();
            return Err(AppError::Served);
        }
        if let (Some(p), false) = (world.part.as_ref(), req.quiet) {
            note!("rheoscope: {}", p.describe());
        }
    }
    let plan = world.plan.clone();
    let total = plan.total_steps();
    let dir = io::run_dir(req.out.as_deref(), &plan.name)?;
    let (_lock, took_over) = io::lock::acquire(&dir)?;
    if let Some(t) = took_over {
        note!("rheoscope: {t}");
    }
    let cancel = Arc::new(AtomicBool::new(false));
    signals::install();
    if let (Some(snap), false) = (req.resume.as_deref(), req.quiet) {
        note!(
            "rheoscope: resuming {} from {} at step {} (strain {:.4})",
            plan.name,
            snap.display(),
            world.step,
            world.strain
        );
    }
    if !req.quiet {
        note!(
            "rheoscope: {} — {} steps ({}) on {:?}, results to {}",
            plan.name,
            total,
            match plan.run.length {
                RunLength::Steps(_) => "by steps".to_string(),
                RunLength::Strain(s) => format!("strain {s}"),
            },
            plan.box_size.unwrap_or([0; 3]),
            dir.display()
        );
    }
    let opts = RunOptions {
        total_steps: total,
        cancel: cancel.clone(),
        paused: false,
        out_dir: dir.clone(),
        frame_every: None,
        open_ended: false,
        autosave: None,
        series_from: req.resume.as_deref().map(snapshot_folder),
    };
    let (commands, crx) = std::sync::mpsc::channel();
    let (etx, events) = std::sync::mpsc::channel();
    let pool = match req.threads {
        Some(n) => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n.max(1))
                .build()
                .map_err(|e| AppError::BadInput(format!("cannot start {n} threads: {e}")))?,
        ),
        None => None,
    };
    let solver = std::thread::Builder::new()
        .name("solver".into())
        .spawn(move || {
            let go = move || match observer {
                Some(o) => runner::run_loop_with(world, o, opts, crx, etx),
                None => runner::run_loop(world, opts, crx, etx),
            };
            match pool {
                Some(p) => p.install(go),
                None => go(),
            }
        })
        .map_err(|e| AppError::BadInput(format!("cannot start the solver thread: {e}")))?;
    let tty = std::io::stderr().is_terminal();
    let bar = (!req.quiet && tty).then(|| {
        let b = indicatif::ProgressBar::new(total);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} steps  {msg}  eta {eta}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    let started = Instant::now();
    let mut last_line = Instant::now();
    let timed_out = Arc::new(AtomicBool::new(false));
    let mut signal = None;
    loop {
        if let (Some(s), None) = (signals::pending(), signal) {
            // Stop at the next step boundary; the results and a snapshot follow.
            signal = Some(s);
            cancel.store(true, Ordering::SeqCst);
        }
        let ev = match events.recv_timeout(Duration::from_millis(50)) {
            Ok(ev) => ev,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => continue,
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        };
        match ev {
            Event::Progress {
                step,
                total,
                strain,
                steps_per_second,
                mlups,
            } => {
                if let Some(b) = &bar {
                    b.set_position(step);
                    b.set_message(format!(
                        "strain {strain:.3}  {steps_per_second:.0} steps/s  {mlups:.1} MLUPS"
                    ));
                } else if !req.quiet && last_line.elapsed() > Duration::from_secs(5) {
                    note!("step {step}/{total}  strain {strain:.3}  {steps_per_second:.0} steps/s  {mlups:.1} MLUPS");
                    last_line = Instant::now();
                }
                if let Some(m) = req.max_seconds {
                    if started.elapsed().as_secs_f64() > m {
                        timed_out.store(true, Ordering::SeqCst);
                        let _ = commands.send(Command::Stop);
                    }
                }
            }
            Event::Applied(w) if !req.quiet => note!("applied: {w}"),
            Event::Rejected(w) => note!("rejected: {w}"),
            Event::Snapshot(p) if !req.quiet => note!("wrote {}", p.display()),
            Event::SweepPoint(p) if !req.quiet => note!(
                "sweep point: Ca {:.4} Ca* {:.4} ω̄/γ̇ {:.4} Q_> {:.4} over strain {:.1}–{:.1}",
                p.ca,
                p.ca_eff,
                p.omega_over_shear,
                p.order_q,
                p.strain_from,
                p.strain_to
            ),
            Event::Error(e) => note!("warning: {e}"),
            Event::Warning(w) => note!("warning: {w}"),
            Event::Finished(_) => break,
            _ => {}
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let mut outcome = match solver.join() {
        Ok(o) => o,
        Err(p) => std::panic::resume_unwind(p),
    };
    if timed_out.load(Ordering::SeqCst) && outcome.reason == StopReason::Interrupted {
        // A time-limited demo run that reached its limit ended as asked.
        outcome.reason = StopReason::Completed;
    }
    let mut files = write_results(&dir, &outcome)?;
    // The restart state at the end (also after Ctrl-C, and after a health-check stop, where
    // the runner has put the world back to the last good state), so the run can be continued.
    let snap = io::snapshot::write(&dir, &outcome.world, &outcome.observer)?;
    files.push(snap.clone());
    if !req.quiet {
        for f in &files {
            note!("wrote {}", f.display());
        }
    }
    if outcome.reason == StopReason::Unstable {
        return Err(AppError::Unstable(format!(
            "{}; last good state (step {}): {}; results so far in {}",
            outcome.health.clone().unwrap_or_default(),
            outcome.world.step,
            snap.display(),
            dir.display()
        )));
    }
    if outcome.reason == StopReason::Interrupted {
        let signal = signal.or(signals::pending()).unwrap_or(signals::SIGINT);
        let resume = resume_note(&dir, &snap, &outcome, signal)?;
        if !req.quiet {
            note!("wrote {}", dir.join(io::RESUME_FILE).display());
        }
        return Err(AppError::Interrupted {
            dir: dir.display().to_string(),
            signal,
            resume,
        });
    }
    Ok((outcome, dir))
}

/// The folder a snapshot lies in (its run folder, whose mesh series a resumed run continues).
pub fn snapshot_folder(snapshot: &Path) -> PathBuf {
    match snapshot.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// The command that continues an interrupted run from its snapshot, also written to the run
/// folder's `RESUME.txt`.
pub fn resume_note(
    dir: &Path,
    snapshot: &Path,
    outcome: &Outcome,
    signal: i32,
) -> Result<String, AppError> {
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let mut next = abs(dir).into_os_string();
    next.push("-resumed");
    let cmd = format!(
        "rheoscope run --resume {} --out {}",
        shell_word(&abs(snapshot).display().to_string()),
        shell_word(&PathBuf::from(next).display().to_string())
    );
    let why = format!(
        "The run stopped on {} at step {} (strain {:.4}) of {}; the snapshot and the results so far are in this folder.",
        signals::name(signal),
        outcome.world.step,
        outcome.world.strain,
        outcome.world.plan.total_steps()
    );
    io::write_resume(dir, &why, &cmd)?;
    Ok(cmd)
}

/// A word for a POSIX shell: as is when it is plain, else in single quotes.
pub fn shell_word(s: &str) -> String {
    let plain = s
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,".contains(c));
    if plain && !s.is_empty() {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// A stretching scene: no time stepping, a ladder of static equilibria. Always returns an
/// error value: `Done` when it went well (the caller has nothing more to do), `Unstable`
/// (exit 4, results written) when a force did not converge.
fn run_stretch(plan: &Plan, req: &RunRequest) -> AppError {
    let res = (|| -> Result<PathBuf, AppError> {
        let dir = io::run_dir(req.out.as_deref(), &plan.name)?;
        if !req.quiet {
            let forces = plan
                .stretch
                .as_ref()
                .map(|s| s.forces_pn.clone())
                .unwrap_or_default();
            note!(
                "rheoscope: {} — stretching ladder {forces:?} pN, results to {}",
                plan.name,
                dir.display()
            );
        }
        let r = crate::scene::stretch::run(plan).map_err(AppError::BadInput)?;
        let summary = crate::scene::stretch::summary(plan, &r);
        let p = io::write_summary(&dir, &summary)?;
        let plot = io::stretch::plot(&dir, &r);
        if !req.quiet {
            note!(
                "{:>10} {:>12} {:>16} {:>10}",
                "force pN",
                "axial um",
                "transverse um",
                "residual"
            );
            for s in &r.points {
                note!(
                    "{:>10.1} {:>12.3} {:>16.3} {:>10.1e}",
                    s.force_pn,
                    s.axial_um,
                    s.transverse_um,
                    s.residual
                );
            }
            note!("wrote {}", p.display());
            match &plot {
                Ok(files) => files.iter().for_each(|f| note!("wrote {}", f.display())),
                Err(e) => note!("warning: no plot: {e}"),
            }
        }
        let open: Vec<String> = r
            .points
            .iter()
            .filter(|s| !s.converged)
            .map(|s| format!("{} pN (residual {:.1e})", s.force_pn, s.residual))
            .collect();
        if !open.is_empty() {
            return Err(AppError::Unstable(format!(
                "stretching did not reach the tolerance within the iteration limit at {}; its shapes there are not equilibria (results in {}): loosen stretch.tolerance or use fewer, smaller force steps",
                open.join(", "),
                dir.display()
            )));
        }
        Ok(dir)
    })();
    match res {
        Ok(dir) => AppError::Done(dir.display().to_string()),
        Err(e) => e,
    }
}
