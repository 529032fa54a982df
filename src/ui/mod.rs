//! The interactive workbench (TUI): the only module that uses ratatui and crossterm.
//!
//! The solver runs in the runner's thread; this thread owns the terminal and loops
//! receive → handle → update → draw: crossterm key events are polled here (the only reader of
//! the terminal), runner events are drained every tick, [`app::App::update`] turns keys into
//! state and commands, and [`view::render`] draws from `&App` about ten times a second
//! whatever the solver's speed. The terminal is restored on every way out: normal return,
//! error, and panic (ratatui's panic hook).

pub mod app;
mod edit;
mod hangup;
mod jobs;
pub mod keys;
mod params;
pub mod picker;
mod session;
pub mod slice;
mod sweep;
pub mod view;

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use ratatui::crossterm::event::{self, Event as TermEvent};

use crate::check::Check;
use crate::headless::signals::{SIGHUP, SIGINT};
use crate::headless::{self, AppError, RunRequest};
use app::{App, ColorMode, Level, Quit, RunState};
use session::Session;

/// Time between frames drawn (and between frames asked of the solver).
pub const FRAME: Duration = Duration::from_millis(100);
/// Longest wait for a key before the runner events are drained again.
pub const TICK: Duration = Duration::from_millis(25);
/// Minutes between autosave snapshots unless `--autosave` says otherwise.
pub const AUTOSAVE_MINUTES: f64 = 5.0;

/// Opens the workbench on a request's preset (with its `--set`s and `--force`), or on the
/// snapshot of `--resume`, and runs it until `q` (exit code 0), Ctrl-C (130), SIGTERM (143)
/// or a hang-up (129; also when the terminal goes away). Either way the results of the run
/// are written into its run folder before leaving; a signal also writes a snapshot and
/// `RESUME.txt`.
pub fn run_tui(req: &RunRequest) -> Result<i32, AppError> {
    run_workbench(req, None)
}

/// [`run_tui`] with the minutes between autosave snapshots (None: [`AUTOSAVE_MINUTES`];
/// 0: none).
pub fn run_workbench(req: &RunRequest, autosave_minutes: Option<f64>) -> Result<i32, AppError> {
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
    let minutes = autosave_minutes.unwrap_or(AUTOSAVE_MINUTES);
    let autosave = if minutes == 0.0 {
        None
    } else if minutes.is_finite() && minutes > 0.0 {
        Some(Duration::from_secs_f64(minutes * 60.0))
    } else {
        return Err(AppError::BadInput(format!(
            "--autosave {minutes}: give the minutes between autosaves, > 0, or 0 for none"
        )));
    };
    let mut session = Session::new(&plan, req.out.as_deref(), autosave)?;
    session.series_from = req.resume.as_deref().map(headless::snapshot_folder);
    let mut app = App::new(
        &plan.name,
        &session.dir,
        Vec::new(),
        plan.total_steps(),
        None,
        ColorMode::from_env(),
    );
    app.mark = Some(session::mark_strain(&plan));
    match resumed {
        Some((w, o)) => session.launch(w, Some(o), &mut app),
        None => {
            app.state = RunState::Starting;
            session.build_first(&mut app);
        }
    }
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
    if quit.signal() != Some(SIGHUP) && session.fatal.is_none() {
        app.state = RunState::Stopping;
        app.busy = None;
        app.say(Level::Info, "stopping: writing the results…");
        let _ = terminal.draw(|f| view::render(&app, f.area(), f.buffer_mut()));
    }
    let finished = session.finish(quit);
    drop(terminal);
    // Restoring a terminal that has gone away fails: nothing is left to restore then.
    let _ = ratatui::try_restore();
    if let Some(e) = session.fatal.take() {
        return Err(e);
    }
    let notes = finished?;
    for n in &notes {
        note!("{n}");
    }
    match (quit.signal(), session.has_results()) {
        (_, false) => {}
        (None, true) => note!("rheoscope: results in {}", session.dir.display()),
        (Some(sig), true) => note!(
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
    let mut next_draw = Instant::now();
    let mut redraw_now = true;
    loop {
        let now = Instant::now();
        if redraw_now || now >= next_draw {
            terminal.draw(|f| view::render(app, f.area(), f.buffer_mut()))?;
            redraw_now = false;
            // A fixed cadence, so the loop's own latency does not stretch every frame: a late
            // draw is caught up; one more than five frames late starts the cadence again.
            if now >= next_draw {
                next_draw = if now - next_draw < 5 * FRAME {
                    next_draw + FRAME
                } else {
                    now + FRAME
                };
            }
        }
        let wait = next_draw
            .saturating_duration_since(Instant::now())
            .clamp(Duration::from_millis(1), TICK);
        if event::poll(wait)? {
            // Everything the terminal has queued, then draw once.
            loop {
                match event::read()? {
                    TermEvent::Key(k) if app.picker.is_some() => {
                        let effects = app.picker_key(k);
                        session.carry_out(effects, app);
                        redraw_now = true;
                    }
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
        session.tick(app);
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
