//! The interactive workbench (TUI): the only module that uses ratatui and crossterm.
//!
//! The solver runs in the runner's thread; this thread owns the terminal and loops
//! receive → handle → update → draw: crossterm key events are polled here (the only reader of
//! the terminal), runner events are drained every tick, [`app::App::update`] turns keys into
//! state and commands, and [`view::render`] draws from `&App` about ten times a second
//! whatever the solver's speed. The terminal is restored on every way out: normal return,
//! error, and panic (ratatui's panic hook).

pub mod app;
mod hangup;
pub mod keys;
pub mod view;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::TryRecvError;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ratatui::crossterm::event::{self, Event as TermEvent};

use crate::check::Check;
use crate::headless::signals::{SIGHUP, SIGINT};
use crate::headless::{self, AppError, RunRequest};
use crate::observe::Observer;
use crate::preset::Plan;
use crate::runner::{self, Command, Event, Outcome, RunHandle, RunOptions, StopReason};
use crate::scene::World;
use app::{App, ColorMode, Effect, Level, Quit, RunState};

/// Time between frames drawn (and between frames asked of the solver).
pub const FRAME: Duration = Duration::from_millis(100);
/// Longest wait for a key before the runner events are drained again.
pub const TICK: Duration = Duration::from_millis(25);
/// Most runner events folded in per tick (keeps keys responsive under a flood of samples).
const EVENTS_PER_TICK: usize = 10_000;

/// Opens the workbench on a request's preset (with its `--set`s and `--force`), or on the
/// snapshot of `--resume`, and runs it until `q` (exit code 0), Ctrl-C (130), SIGTERM (143)
/// or a hang-up (129; also when the terminal goes away). Either way the results of the run
/// are written into its run folder before leaving; a signal also writes a snapshot and
/// `RESUME.txt`.
pub fn run_tui(req: &RunRequest) -> Result<i32, AppError> {
    // The preset and the stability check first: their errors do not need a terminal.
    let (plan, resumed) = match req.resume.as_deref() {
        Some(snap) => {
            let mut quiet = req.clone();
            quiet.quiet = true;
            let (w, o) = headless::resume_world(&quiet, snap)?;
            (w.plan.clone(), Some((w, o)))
        }
        None => {
            let plan = headless::plan_of(req)?;
            headless::guard(&plan, req.force, true)?;
            (plan, None)
        }
    };
    if plan.is_stretch() {
        return Err(AppError::BadInput(
            "stretching scenes have no flow to show; run them with `rheoscope run`".into(),
        ));
    }
    if !(std::io::stdin().is_terminal() && std::io::stdout().is_terminal()) {
        return Err(AppError::BadInput(
            "the workbench needs a terminal (stdin and stdout); `rheoscope run PRESET` runs without one".into(),
        ));
    }
    let check = if resumed.is_some() {
        Check::of_live(&plan)
    } else {
        Check::of(&plan)
    };
    let mut warnings: Vec<String> = check
        .verdicts
        .iter()
        .filter_map(|v| v.warning.clone())
        .collect();
    if req.force {
        warnings.extend(
            check
                .failures()
                .into_iter()
                .map(|f| format!("--force: running although {f}")),
        );
    }

    // Raw mode turns Ctrl-C into a key; the handlers catch SIGINT sent from elsewhere, SIGTERM
    // and SIGHUP, which the event loop then treats like Ctrl-C (snapshot, results, exit).
    headless::signals::install();
    let cancel = Arc::new(AtomicBool::new(false));
    let (world, observer) = match resumed {
        Some((w, o)) => (w, Some(o)),
        None => (
            World::new(&plan).map_err(|e| AppError::Refused(e.to_string()))?,
            None,
        ),
    };
    let (mut session, columns, first) =
        Session::start(&plan, world, observer, req.out.as_deref(), cancel)?;
    let mut app = App::new(
        &plan.name,
        &session.dir,
        columns,
        plan.total_steps(),
        Some(first),
        ColorMode::from_env(),
    );
    if !warnings.is_empty() {
        app.say(Level::Warn, format!("warning: {}", warnings.join(" · ")));
    } else {
        app.say(
            Level::Info,
            format!("results go to {} · ? shows the keys", session.dir.display()),
        );
    }

    let mut terminal = match ratatui::try_init() {
        Ok(t) => t,
        Err(e) => {
            let _ = ratatui::try_restore();
            session.abandon();
            return Err(AppError::BadInput(format!("cannot open the terminal: {e}")));
        }
    };
    let watch = hangup::Watch::start();
    event_loop(&mut terminal, &mut app, &mut session);
    watch.stop();
    let quit = app.quit.unwrap_or(Quit::Normal);
    if quit.signal() != Some(SIGHUP) {
        app.state = RunState::Stopping;
        app.say(Level::Info, "stopping: writing the results…");
        let _ = terminal.draw(|f| view::render(&app, f.area(), f.buffer_mut()));
    }
    let finished = session.finish(quit);
    drop(terminal);
    // Restoring a terminal that has gone away fails: nothing is left to restore then.
    let _ = ratatui::try_restore();
    let notes = finished?;
    for n in &notes {
        note!("{n}");
    }
    match quit.signal() {
        None => note!("rheoscope: results in {}", session.dir.display()),
        Some(sig) => note!(
            "rheoscope: interrupted by {}; results so far are in {}",
            headless::signals::name(sig),
            session.dir.display()
        ),
    }
    Ok(quit.code())
}

/// Runs the workbench until a way out is chosen (`app.quit`). A terminal that cannot be read
/// or written any more has gone away: that ends the session as a hang-up.
fn event_loop(terminal: &mut ratatui::DefaultTerminal, app: &mut App, session: &mut Session) {
    if event_loop_io(terminal, app, session).is_err() {
        app.quit = Some(Quit::Signal(SIGHUP));
    }
}

fn event_loop_io(
    terminal: &mut ratatui::DefaultTerminal,
    app: &mut App,
    session: &mut Session,
) -> std::io::Result<()> {
    let mut last_draw = Instant::now() - FRAME;
    let mut redraw_now = true;
    loop {
        if redraw_now || last_draw.elapsed() >= FRAME {
            terminal.draw(|f| view::render(app, f.area(), f.buffer_mut()))?;
            last_draw = Instant::now();
            redraw_now = false;
        }
        let wait = FRAME
            .saturating_sub(last_draw.elapsed())
            .clamp(Duration::from_millis(1), TICK);
        if event::poll(wait)? {
            // Everything the terminal has queued, then draw once.
            loop {
                match event::read()? {
                    TermEvent::Key(k) => {
                        if let Some(a) = keys::action_of(k) {
                            let effects = app.update(a);
                            session.carry_out(effects, app);
                            redraw_now = true;
                        }
                    }
                    TermEvent::Resize(..) => redraw_now = true,
                    _ => {}
                }
                if app.quit.is_some() || !event::poll(Duration::ZERO)? {
                    break;
                }
            }
        }
        session.drain(app);
        if let (Some(sig), None) = (headless::signals::pending(), app.quit) {
            app.quit = Some(if sig == SIGINT {
                Quit::Interrupt
            } else {
                Quit::Signal(sig)
            });
        }
        if app.quit.is_some() {
            return Ok(());
        }
    }
}

/// One run: the solver thread while it runs, its outcome once it ended.
struct Session {
    handle: Option<RunHandle>,
    outcome: Option<Outcome>,
    /// The plan a restart (`r`) starts from.
    plan: Plan,
    dir: PathBuf,
    out: Option<PathBuf>,
    cancel: Arc<AtomicBool>,
    /// The run folder's lock, held while the session writes there.
    lock: Option<crate::io::lock::RunLock>,
    /// The results of the ended run are on disk.
    written: bool,
}

impl Session {
    /// Starts the solver on a world (and the observer of a resumed run); returns the sample
    /// columns and the first frame.
    fn start(
        plan: &Plan,
        world: World,
        observer: Option<Observer>,
        out: Option<&Path>,
        cancel: Arc<AtomicBool>,
    ) -> Result<(Session, Vec<String>, runner::Frame), AppError> {
        let columns = Observer::for_world(&world).columns().to_vec();
        let first = runner::frame(&world, 0);
        let dir = crate::io::run_dir(out, &plan.name)?;
        let (lock, _took_over) = crate::io::lock::acquire(&dir)?;
        cancel.store(false, Ordering::SeqCst);
        let opts = RunOptions {
            total_steps: plan.total_steps(),
            cancel: cancel.clone(),
            paused: false,
            out_dir: dir.clone(),
            frame_every: Some(FRAME),
        };
        let handle = match observer {
            Some(o) => runner::spawn_with(world, o, opts),
            None => runner::spawn(world, opts),
        };
        Ok((
            Session {
                handle: Some(handle),
                outcome: None,
                plan: plan.clone(),
                dir,
                out: out.map(Path::to_path_buf),
                cancel,
                lock: Some(lock),
                written: false,
            },
            columns,
            first,
        ))
    }

    /// A new run of the session's plan from its start (`r` after the run ended): checked like
    /// a new run, memory included, with the old run's state released first.
    fn restart(&mut self) -> Result<(Session, runner::Frame), AppError> {
        let plan = self.plan.clone();
        headless::guard(&plan, false, true)?;
        self.outcome = None;
        self.lock = None;
        let world = World::new(&plan).map_err(|e| AppError::Refused(e.to_string()))?;
        let (s, _, first) =
            Session::start(&plan, world, None, self.out.as_deref(), self.cancel.clone())?;
        Ok((s, first))
    }

    /// Stops the solver without writing anything (the terminal could not be opened).
    fn abandon(&mut self) {
        if let Some(h) = self.handle.take() {
            let _ = h.commands.send(Command::Stop);
            let _ = h.join();
        }
    }

    fn carry_out(&mut self, effects: Vec<Effect>, app: &mut App) {
        for e in effects {
            match e {
                Effect::Send(cmd) => match &self.handle {
                    Some(h) if h.commands.send(cmd).is_ok() => {}
                    _ => app.say(Level::Warn, "the solver has stopped: r starts a new run"),
                },
                Effect::WriteResults => match &self.outcome {
                    Some(o) => match headless::write_results(&self.dir, o) {
                        Ok(files) => app.say(
                            Level::Good,
                            format!("wrote {} files to {}", files.len(), self.dir.display()),
                        ),
                        Err(e) => app.say(Level::Error, format!("export failed: {e}")),
                    },
                    None => app.say(Level::Warn, "nothing to export yet"),
                },
                Effect::Respawn => {
                    if self.handle.is_some() {
                        continue;
                    }
                    match self.restart() {
                        Ok((s, first)) => {
                            *self = s;
                            app.respawned(&self.dir, self.plan.total_steps(), Some(first));
                        }
                        Err(e) => app.say(Level::Error, format!("cannot restart: {e}")),
                    }
                }
            }
        }
    }

    /// Folds the solver's events into the app; when the run ended, joins the solver and
    /// writes its results.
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
            match headless::write_results(&self.dir, &outcome) {
                Ok(_) => {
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
                            "{what} at γ̇t {:.2}; results in {} · r runs again, q quits",
                            outcome.world.strain,
                            self.dir.display()
                        ),
                    );
                    self.written = true;
                }
                Err(e) => app.say(Level::Error, format!("writing the results failed: {e}")),
            }
        }
        self.outcome = Some(outcome);
    }

    /// Ends the run (snapshot first on an interrupt or signal) and writes its results, and
    /// for a signal `RESUME.txt`; returns lines for stderr.
    fn finish(&mut self, quit: Quit) -> Result<Vec<String>, AppError> {
        let mut notes = Vec::new();
        let mut snapshot = None;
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
}
