//! One workbench session: the run folder, the solver thread while a run goes on, its outcome
//! once it ended, and the slow work off the UI thread ([`super::jobs`]): packing a world for
//! the first run or a restart, and writing results.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::TryRecvError;
use std::sync::Arc;
use std::time::Duration;

use crate::headless::{self, AppError};
use crate::io::lock::RunLock;
use crate::observe::Observer;
use crate::preset::{Plan, RunLength};
use crate::runner::{self, Command, Event, Fresh, Outcome, RunHandle, RunOptions, StopReason};
use crate::scene::World;

use super::app::{App, Effect, Level, Quit};
use super::jobs::Job;
use super::FRAME;

/// Most runner events folded in per tick (keeps keys responsive under a flood of samples).
const EVENTS_PER_TICK: usize = 10_000;

/// What a world being built is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Start {
    /// The session's first run (its folder is already taken).
    First,
    /// A restart of the running solver: the world is handed to it, same folder.
    Replace,
    /// A new run after the last one ended: a new folder.
    Fresh,
}

type Written = (Outcome, Result<Vec<PathBuf>, String>);

/// The session: at most one run, one world being built and one write at a time.
pub struct Session {
    handle: Option<RunHandle>,
    outcome: Option<Outcome>,
    /// The plan a restart (`r`) starts from.
    plan: Plan,
    /// The run folder.
    pub dir: PathBuf,
    out: Option<PathBuf>,
    cancel: Arc<AtomicBool>,
    /// The run folder's lock, held while the session writes there.
    lock: Option<RunLock>,
    /// The results of the ended run are on disk.
    written: bool,
    autosave: Option<Duration>,
    /// The folder of the snapshot the first run resumes: its mesh series is continued.
    pub series_from: Option<PathBuf>,
    build: Option<(Job<Result<World, String>>, Start)>,
    write: Option<Job<Written>>,
    /// A checked preset to start once the current run has ended and its results are written.
    open: Option<Plan>,
    /// An error that ends the session (the first world could not be built).
    pub fatal: Option<AppError>,
}

/// The strain at which a plan's run would end: the mark on the curves.
pub fn mark_strain(plan: &Plan) -> f64 {
    match plan.run.length {
        RunLength::Strain(s) => s,
        RunLength::Steps(n) => n as f64 * plan.shear_rate(),
    }
}

impl Session {
    /// A session for `plan` writing into `out` (or a new `output/<preset>-<time>/`), with
    /// the folder taken; no run yet.
    pub fn new(
        plan: &Plan,
        out: Option<&Path>,
        autosave: Option<Duration>,
    ) -> Result<Session, AppError> {
        let dir = crate::io::run_dir(out, &plan.name)?;
        let (lock, _took_over) = crate::io::lock::acquire(&dir)?;
        Ok(Session {
            handle: None,
            outcome: None,
            plan: plan.clone(),
            dir,
            out: out.map(Path::to_path_buf),
            cancel: Arc::new(AtomicBool::new(false)),
            lock: Some(lock),
            written: false,
            autosave,
            series_from: None,
            build: None,
            write: None,
            open: None,
            fatal: None,
        })
    }

    /// Starts the solver on a world (and the observer of a resumed run) and shows it.
    pub fn launch(&mut self, world: World, observer: Option<Observer>, app: &mut App) {
        let columns = Observer::for_world(&world).columns().to_vec();
        let first = runner::frame(&world, 0);
        self.cancel.store(false, Ordering::SeqCst);
        let opts = RunOptions {
            total_steps: self.plan.total_steps(),
            cancel: self.cancel.clone(),
            paused: false,
            out_dir: self.dir.clone(),
            frame_every: Some(FRAME),
            open_ended: true,
            autosave: self.autosave,
            series_from: self.series_from.take(),
        };
        self.handle = Some(match observer {
            Some(o) => runner::spawn_with(world, o, opts),
            None => runner::spawn(world, opts),
        });
        self.written = false;
        app.started(&self.dir, columns, self.plan.total_steps(), Some(first));
        app.mark = Some(mark_strain(&self.plan));
    }

    /// Packs the first world in the background; the run starts when it is ready.
    pub fn build_first(&mut self, app: &mut App) {
        self.spawn_build(Start::First, app);
    }

    fn spawn_build(&mut self, start: Start, app: &mut App) {
        let plan = self.plan.clone();
        let label = match start {
            Start::First => "building the scene",
            Start::Replace => "restart: building the scene",
            Start::Fresh => "new run: building the scene",
        };
        let work = move || -> Result<World, String> {
            match start {
                Start::First => {}
                // The running world is still held while the new one is built.
                Start::Replace => runner::restart_check(&plan)?,
                Start::Fresh => headless::guard(&plan, false, true).map_err(|e| e.to_string())?,
            }
            World::new(&plan).map_err(|e| e.to_string())
        };
        match Job::spawn("builder", label, work) {
            Ok(j) => self.build = Some((j, start)),
            Err(e) => app.say(Level::Error, e),
        }
    }

    /// Stops the solver without writing anything (the terminal could not be opened).
    pub fn abandon(&mut self) {
        if let Some(h) = self.handle.take() {
            let _ = h.commands.send(Command::Stop);
            let _ = h.join();
        }
    }

    /// Carries out what the app asked for.
    pub fn carry_out(&mut self, effects: Vec<Effect>, app: &mut App) {
        for e in effects {
            match e {
                Effect::Send(cmd) => match &self.handle {
                    Some(h) if h.commands.send(cmd).is_ok() => {}
                    _ => app.say(Level::Warn, "the solver has stopped: r starts a new run"),
                },
                Effect::WriteResults => {
                    if self.write.is_some() {
                        app.say(Level::Info, "the results are being written…");
                    } else if let Some(o) = self.outcome.take() {
                        self.spawn_write(o, app);
                    } else {
                        app.say(Level::Warn, "nothing to export yet");
                    }
                }
                Effect::Open(name) => self.open_preset(&name, app),
                Effect::Rebuild | Effect::Respawn => {
                    if self.build.is_some() {
                        app.say(Level::Info, "a new world is being built already");
                        continue;
                    }
                    if self.write.is_some() {
                        app.say(
                            Level::Info,
                            "the results are being written: r again once they are",
                        );
                        continue;
                    }
                    if self.handle.is_some() {
                        self.spawn_build(Start::Replace, app);
                    } else {
                        // The old run's results are on disk; its state goes before the new one is built.
                        self.outcome = None;
                        self.spawn_build(Start::Fresh, app);
                    }
                }
            }
        }
    }

    /// Checks a preset like a new run; if it passes, ends the current run (its results are
    /// written as on `q`) and starts the preset once they are on disk.
    fn open_preset(&mut self, name: &str, app: &mut App) {
        let req = headless::RunRequest {
            preset: name.into(),
            ..Default::default()
        };
        let plan = headless::plan_of(&req).and_then(|p| {
            if p.is_stretch() {
                return Err(AppError::BadInput(
                    "stretching scenes have no flow to show; run them with `rheoscope run`".into(),
                ));
            }
            headless::guard(&p, false, true)?;
            Ok(p)
        });
        let plan = match plan {
            Ok(p) => p,
            Err(e) => {
                let first = e.to_string().lines().next().unwrap_or_default().to_string();
                app.say(Level::Error, format!("cannot open {name}: {first}"));
                return;
            }
        };
        // A world being built for the old preset is dropped.
        self.build = None;
        if let Some(h) = &self.handle {
            let _ = h.commands.send(Command::Stop);
            app.say(
                Level::Info,
                format!(
                    "{name}: checked; ending this run into {} first",
                    self.dir.display()
                ),
            );
        }
        self.open = Some(plan);
        self.start_opened(app);
    }

    /// Starts the preset waiting in `open` once no run, write or build is under way: a new
    /// run folder under `output/`, the scene built in the background.
    fn start_opened(&mut self, app: &mut App) {
        if self.handle.is_some() || self.write.is_some() || self.build.is_some() {
            return;
        }
        let Some(plan) = self.open.take() else {
            return;
        };
        self.outcome = None;
        self.out = None;
        app.preset = plan.name.clone();
        app.mark = Some(mark_strain(&plan));
        app.columns.clear();
        app.samples.clear();
        app.sweep_points.clear();
        app.frame = None;
        app.state = super::app::RunState::Starting;
        self.plan = plan;
        self.spawn_build(Start::Fresh, app);
    }

    fn spawn_write(&mut self, outcome: Outcome, app: &mut App) {
        let dir = self.dir.clone();
        let work = move || {
            let r = headless::write_results(&dir, &outcome).map_err(|e| e.to_string());
            (outcome, r)
        };
        match Job::spawn("writer", "writing the results", work) {
            Ok(j) => self.write = Some(j),
            Err(e) => app.say(Level::Error, e),
        }
    }

    /// Once a tick: collects finished jobs, folds in the solver's events, and shows what is
    /// under way.
    pub fn tick(&mut self, app: &mut App) {
        self.poll_build(app);
        self.poll_write(app);
        self.drain(app);
        self.start_opened(app);
        app.busy = self
            .build
            .as_ref()
            .map(|(j, _)| (j.label.clone(), j.seconds()))
            .or_else(|| self.write.as_ref().map(|j| (j.label.clone(), j.seconds())));
    }

    fn poll_build(&mut self, app: &mut App) {
        let Some(result) = self.build.as_mut().and_then(|(j, _)| j.poll()) else {
            return;
        };
        let (_, start) = self.build.take().expect("polled");
        match (result, start) {
            (Ok(world), Start::Replace) if self.handle.is_some() => {
                let h = self.handle.as_ref().expect("checked");
                if h.commands
                    .send(Command::Replace(Fresh(Box::new(world))))
                    .is_err()
                {
                    app.say(Level::Warn, "the solver has stopped: r starts a new run");
                }
            }
            (Ok(world), Start::First) => self.launch(world, None, app),
            (Ok(world), _) => {
                // A new folder for the new run; the old one's lock goes.
                self.lock = None;
                match crate::io::run_dir(self.out.as_deref(), &self.plan.name)
                    .map_err(AppError::from)
                    .and_then(|d| Ok((crate::io::lock::acquire(&d)?, d)))
                {
                    Ok(((lock, _), dir)) => {
                        self.dir = dir;
                        self.lock = Some(lock);
                        self.launch(world, None, app);
                        app.say(
                            Level::Info,
                            format!("new run from the preset; results to {}", self.dir.display()),
                        );
                    }
                    Err(e) => app.say(Level::Error, format!("cannot start a new run: {e}")),
                }
            }
            (Err(e), Start::First) => {
                // The folder was made for this run and holds nothing yet.
                self.lock = None;
                let _ = std::fs::remove_dir(&self.dir);
                self.fatal = Some(AppError::Refused(e));
                app.quit = Some(Quit::Normal);
            }
            (Err(e), _) => app.say(Level::Error, format!("cannot restart: {e}")),
        }
    }

    fn poll_write(&mut self, app: &mut App) {
        let Some((outcome, result)) = self.write.as_mut().and_then(Job::poll) else {
            return;
        };
        self.write = None;
        match result {
            Ok(files) => {
                self.written = true;
                let what = match outcome.reason {
                    StopReason::Completed => "run complete".to_string(),
                    StopReason::Interrupted => "run stopped".to_string(),
                    StopReason::Unstable => {
                        let health = outcome
                            .summary()
                            .get("health")
                            .and_then(|h| h.as_str().map(str::to_string))
                            .unwrap_or_else(|| "a health check failed".into());
                        format!("run stopped: {health}")
                    }
                };
                app.say(
                    if outcome.reason == StopReason::Unstable {
                        Level::Error
                    } else {
                        Level::Good
                    },
                    format!(
                        "{what} at γ̇t {:.2}; {} files in {} · r runs again, q quits",
                        outcome.world.strain,
                        files.len(),
                        self.dir.display()
                    ),
                );
            }
            Err(e) => app.say(Level::Error, format!("writing the results failed: {e}")),
        }
        self.outcome = Some(outcome);
    }

    /// Folds the solver's events into the app; when the run ended, joins the solver and
    /// writes its results in the background.
    fn drain(&mut self, app: &mut App) {
        let Some(h) = &self.handle else {
            return;
        };
        let mut ended = false;
        for _ in 0..EVENTS_PER_TICK {
            match h.events.try_recv() {
                Ok(ev) => {
                    let last = matches!(ev, Event::Finished(_));
                    app.on_event(ev);
                    if last {
                        ended = true;
                        break;
                    }
                }
                Err(TryRecvError::Empty) => break,
                // The solver thread died: joining re-raises its panic here, where the panic
                // hook restores the terminal.
                Err(TryRecvError::Disconnected) => {
                    ended = true;
                    break;
                }
            }
        }
        if !ended {
            return;
        }
        let outcome = self.handle.take().expect("checked").join();
        if app.quit.is_none() {
            self.spawn_write(outcome, app);
        } else {
            self.outcome = Some(outcome);
        }
    }

    /// Ends the session: abandons a world being built, stops the run (snapshot first on an
    /// interrupt or signal), writes its results and for a signal `RESUME.txt`; returns lines
    /// for stderr.
    pub fn finish(&mut self, quit: Quit) -> Result<Vec<String>, AppError> {
        let mut notes = Vec::new();
        let mut snapshot = None;
        // A world still being built is left to the end of the process.
        let building_first = matches!(self.build.take(), Some((_, Start::First)));
        if let Some(j) = self.write.take() {
            if let Some((o, r)) = j.wait() {
                self.written = r.is_ok();
                self.outcome = Some(o);
            }
        }
        if let Some(h) = self.handle.take() {
            if quit.signal().is_some() {
                let _ = h.commands.send(Command::Snapshot);
            }
            let _ = h.commands.send(Command::Stop);
            for ev in h.events.iter() {
                match ev {
                    Event::Snapshot(p) => {
                        notes.push(format!("snapshot: {}", p.display()));
                        snapshot = Some(p);
                    }
                    Event::Error(e) => notes.push(format!("warning: {e}")),
                    Event::Finished(_) => break,
                    _ => {}
                }
            }
            self.outcome = Some(h.join());
            self.written = false;
        } else if building_first && self.outcome.is_none() {
            notes.push("stopped before the run started: nothing was written".into());
            self.lock = None;
            // The folder was made for this run and holds nothing.
            let _ = std::fs::remove_dir(&self.dir);
            return Ok(notes);
        } else if quit.signal().is_some() {
            notes.push("no snapshot: the run had already ended".into());
        }
        if let (Some(o), false) = (&self.outcome, self.written) {
            headless::write_results(&self.dir, o)?;
            self.written = true;
        }
        if let (Some(sig), Some(snap), Some(o)) = (quit.signal(), &snapshot, &self.outcome) {
            let cmd = headless::resume_note(&self.dir, snap, o, sig)?;
            notes.push(format!("continue with: {cmd}"));
        }
        self.lock = None;
        Ok(notes)
    }

    /// Whether a run's results exist to point at (false when quitting before the first run).
    pub fn has_results(&self) -> bool {
        self.dir.is_dir()
    }
}
