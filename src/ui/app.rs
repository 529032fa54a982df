//! The workbench state. No terminal here: [`App::update`] turns an [`Action`] into state
//! changes and the [`Effect`]s the event loop must carry out, [`App::on_event`] folds in what
//! the solver reports, and the view renders from `&App` only.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use crate::observe::sweep::SweepPoint;
use crate::observe::Sample;
use crate::runner::{Command, Event, Frame, ParamsView, StopReason};

use super::keys::Action;
use super::picker::Picker;

/// Coarse multiplicative step of ←/→.
pub const COARSE: f64 = 1.25;
/// Fine multiplicative step of Shift+←/→.
pub const FINE: f64 = 1.05;
/// Most messages kept in the log.
const LOG_LEN: usize = 200;
/// Most samples kept for the curves; the run folder's files keep them all.
pub const DISPLAY_SAMPLES: usize = 4000;
/// Points of an automatic sweep unless changed with + and -.
pub const SWEEP_COUNT: usize = 6;
/// Strain the curves show, ending at the latest sample (older samples scroll off).
pub const WINDOW_STRAIN: f64 = 60.0;

/// The solver's state as the header shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunState {
    /// Building the scene (packing the cells) before the first step.
    Starting,
    /// Stepping.
    Running,
    /// Paused by the user.
    Paused,
    /// Asked to stop; waiting for the solver to finish its step.
    Stopping,
    /// The run ended.
    Finished(StopReason),
}

impl RunState {
    /// The header word.
    pub fn label(&self) -> &'static str {
        match self {
            RunState::Starting => "starting",
            RunState::Running => "running",
            RunState::Paused => "paused",
            RunState::Stopping => "stopping",
            RunState::Finished(StopReason::Completed) => "finished",
            RunState::Finished(StopReason::Interrupted) => "stopped",
            RunState::Finished(StopReason::Unstable) => "unstable",
        }
    }
}

/// Colours: the basic 16 named colours, or none at all (`NO_COLOR`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColorMode {
    /// The 16 basic named colours (works on xterm-256color and 16-colour terminals).
    Basic,
    /// No colours; bold, reversed, dim and underline only.
    NoColor,
}

impl ColorMode {
    /// `NoColor` when the environment variable `NO_COLOR` is set and not empty (no-color.org)
    /// or `TERM` is `dumb`; `Basic` otherwise.
    pub fn from_env() -> ColorMode {
        let no_color = std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty());
        let dumb = std::env::var("TERM").is_ok_and(|t| t == "dumb");
        if no_color || dumb {
            ColorMode::NoColor
        } else {
            ColorMode::Basic
        }
    }
}

/// A parameter that can be changed while the solver runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Param {
    /// Nominal shear rate (`flow.shear_rate`).
    ShearRate,
    /// Shear modulus (`cells.kappa_s`).
    KappaS,
    /// Bending modulus (`cells.kappa_b`).
    KappaB,
    /// Steps between samples (`run.sample_every`).
    SampleEvery,
}

/// The editable parameters in panel order.
pub const EDITABLE: [Param; 4] = [
    Param::ShearRate,
    Param::KappaS,
    Param::KappaB,
    Param::SampleEvery,
];

impl Param {
    pub(super) fn index(self) -> usize {
        EDITABLE.iter().position(|p| *p == self).unwrap_or(0)
    }

    /// The value in a parameter view (None when the scene has no such parameter).
    pub fn value(self, p: &ParamsView) -> Option<f64> {
        match self {
            Param::ShearRate => Some(p.shear_rate),
            Param::KappaS => p.kappa_s,
            Param::KappaB => p.kappa_b,
            Param::SampleEvery => Some(p.sample_every as f64),
        }
    }
}

/// How important a message is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// Plain information.
    Info,
    /// A change that was made.
    Good,
    /// Something to look at.
    Warn,
    /// Something failed.
    Error,
}

/// One line for the message line.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    /// Importance.
    pub level: Level,
    /// Text.
    pub text: String,
}

/// What the event loop must do for an action (the App never touches the solver itself).
#[derive(Debug)]
pub enum Effect {
    /// Send a command to the running solver.
    Send(Command),
    /// The run goes on: build a new world from the preset in the background and restart
    /// the solver on it (same run folder).
    Rebuild,
    /// The run has ended: start a new one from the preset (new run folder).
    Respawn,
    /// The run has ended: write its results again.
    WriteResults,
    /// Check a preset (name or path), end the current run into its folder and start it.
    Open(String),
}

/// How the user asked to leave.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quit {
    /// `q`: exit 0.
    Normal,
    /// Ctrl-C (or SIGINT): exit 130.
    Interrupt,
    /// SIGTERM, a hang-up, or the terminal gone: exit 128 + the signal (143, 129).
    Signal(i32),
}

impl Quit {
    /// The exit code.
    pub fn code(self) -> i32 {
        match self {
            Quit::Normal => 0,
            Quit::Interrupt => 130,
            Quit::Signal(s) => 128 + s,
        }
    }

    /// The signal that ended the session, if one did.
    pub fn signal(self) -> Option<i32> {
        match self {
            Quit::Normal => None,
            Quit::Interrupt => Some(2),
            Quit::Signal(s) => Some(s),
        }
    }
}

/// The workbench state.
#[derive(Clone, Debug)]
pub struct App {
    /// Preset name.
    pub preset: String,
    /// Where results go.
    pub run_dir: PathBuf,
    /// Solver state.
    pub state: RunState,
    /// Steps done.
    pub step: u64,
    /// Steps the run is to reach.
    pub total: u64,
    /// Strain γ̇t.
    pub strain: f64,
    /// Recent steps per second.
    pub steps_per_second: f64,
    /// Recent million lattice updates per second.
    pub mlups: f64,
    /// Sample columns after `step` and `strain`.
    pub columns: Vec<String>,
    /// The latest samples (since the last restart), at most [`DISPLAY_SAMPLES`].
    pub samples: VecDeque<Sample>,
    /// Strain at which the preset's run would end (a mark on the curves; the run goes on).
    pub mark: Option<f64>,
    /// Work under way off the UI thread and its seconds so far ("building the scene", 12).
    pub busy: Option<(String, u64)>,
    /// The curves have passed [`App::mark`] (said once).
    pub mark_passed: bool,
    /// The sweep points of this run.
    pub sweep_points: Vec<SweepPoint>,
    /// The phase panel is shown instead of the cell.
    pub phase: bool,
    /// Points of the next automatic sweep.
    pub sweep_count: usize,
    /// The preset picker, while it is open.
    pub picker: Option<Picker>,
    /// Strains at which changes were applied.
    pub change_points: Vec<f64>,
    /// The latest frame.
    pub frame: Option<Frame>,
    /// Half-size of the cell drawing (lattice units); grows only, so the picture does not jump.
    pub extent: f64,
    /// Index into [`EDITABLE`].
    pub selected: usize,
    /// κ_B follows κ_S (keeps the reduced bending).
    pub lock_bending: bool,
    /// Values sent and not yet applied or rejected, by [`EDITABLE`] index.
    pub pending: [Option<f64>; 4],
    /// `Set` commands in flight.
    pub in_flight: usize,
    /// The current message.
    pub message: Option<Message>,
    /// Every message, oldest first (capped).
    pub log: Vec<Message>,
    /// Help overlay shown.
    pub help: bool,
    /// Colours.
    pub color: ColorMode,
    /// Set when the user asked to leave.
    pub quit: Option<Quit>,
    /// The cell asked for.
    pub wanted_cell: usize,
    /// The suspension slice: shown or not, the plane asked for.
    pub slice: super::slice::SliceChoice,
}

impl App {
    /// A new workbench for a run of `preset` writing into `run_dir`, with the sample columns of
    /// its observer, the run length in steps and the frame of the initial world.
    pub fn new(
        preset: &str,
        run_dir: &Path,
        columns: Vec<String>,
        total: u64,
        first: Option<Frame>,
        color: ColorMode,
    ) -> App {
        let mut app = App {
            preset: preset.to_string(),
            run_dir: run_dir.to_path_buf(),
            state: RunState::Running,
            step: 0,
            total,
            strain: 0.0,
            steps_per_second: 0.0,
            mlups: 0.0,
            columns,
            samples: VecDeque::new(),
            mark: None,
            busy: None,
            mark_passed: false,
            sweep_points: Vec::new(),
            phase: false,
            sweep_count: SWEEP_COUNT,
            picker: None,
            change_points: Vec::new(),
            frame: None,
            extent: 0.0,
            selected: 0,
            lock_bending: true,
            pending: [None; 4],
            in_flight: 0,
            message: None,
            log: Vec::new(),
            help: false,
            color,
            quit: None,
            wanted_cell: 0,
            slice: Default::default(),
        };
        if let Some(f) = first {
            app.set_frame(f);
        }
        app
    }

    /// The current parameters (from the latest frame).
    pub fn params(&self) -> Option<&ParamsView> {
        self.frame.as_ref().map(|f| &f.params)
    }

    /// The selected editable parameter.
    pub fn selected_param(&self) -> Param {
        EDITABLE[self.selected % EDITABLE.len()]
    }

    /// Index of a sample column.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// The latest finite value of a column.
    pub fn last(&self, name: &str) -> Option<f64> {
        let i = self.column(name)?;
        self.samples
            .iter()
            .rev()
            .map(|s| s.values.get(i).copied().unwrap_or(f64::NAN))
            .find(|v| v.is_finite())
    }

    /// (strain, value) of a column, skipping non-finite values.
    pub fn series(&self, name: &str) -> Vec<(f64, f64)> {
        let Some(i) = self.column(name) else {
            return Vec::new();
        };
        self.samples
            .iter()
            .filter_map(|s| {
                let v = *s.values.get(i)?;
                v.is_finite().then_some((s.strain, v))
            })
            .collect()
    }

    /// Shows a message (and logs it).
    pub fn say(&mut self, level: Level, text: impl Into<String>) {
        let m = Message {
            level,
            text: text.into(),
        };
        self.log.push(m.clone());
        if self.log.len() > LOG_LEN {
            self.log.remove(0);
        }
        self.message = Some(m);
    }

    pub(super) fn running(&self) -> bool {
        matches!(self.state, RunState::Running | RunState::Paused)
    }

    fn set_frame(&mut self, f: Frame) {
        let far = f
            .outline
            .iter()
            .flat_map(|s| s.iter())
            .map(|p| p[0].abs().max(p[1].abs()))
            .fold(0.0, f64::max);
        self.extent = self.extent.max(far * 1.15);
        self.slice_shown(&f);
        self.step = self.step.max(f.step);
        if f.step >= self.step {
            self.strain = f.strain;
        }
        self.frame = Some(f);
    }

    /// Carries out a user action; returns what the event loop must do.
    pub fn update(&mut self, action: Action) -> Vec<Effect> {
        use Action::*;
        let needs_run = !matches!(
            action,
            ToggleHelp
                | CloseHelp
                | Quit
                | Interrupt
                | SelectPrev
                | SelectNext
                | ToggleLock
                | TogglePhase
                | MorePoints
                | FewerPoints
                | OpenPicker
                | ToggleSlice
        );
        if self.state == RunState::Starting && needs_run {
            self.say(
                Level::Info,
                "the scene is being built: this key works once the run starts (q quits)",
            );
            return vec![];
        }
        match action {
            ToggleHelp => {
                self.help = !self.help;
                vec![]
            }
            CloseHelp => {
                self.help = false;
                vec![]
            }
            Quit => {
                self.quit = Some(self::Quit::Normal);
                vec![]
            }
            Interrupt => {
                self.quit = Some(self::Quit::Interrupt);
                vec![]
            }
            SelectPrev => {
                self.selected = (self.selected + EDITABLE.len() - 1) % EDITABLE.len();
                vec![]
            }
            SelectNext => {
                self.selected = (self.selected + 1) % EDITABLE.len();
                vec![]
            }
            ToggleLock => {
                self.lock_bending = !self.lock_bending;
                self.say(
                    Level::Info,
                    if self.lock_bending {
                        "κ_B locked to κ_S: it follows κ_S and keeps the reduced bending"
                    } else {
                        "κ_B free: κ_S changes leave it as it is"
                    },
                );
                vec![]
            }
            TogglePause => match self.state {
                RunState::Running => {
                    self.state = RunState::Paused;
                    vec![Effect::Send(Command::Pause)]
                }
                RunState::Paused => {
                    self.state = RunState::Running;
                    vec![Effect::Send(Command::Resume)]
                }
                _ => {
                    self.say(Level::Info, "the run has ended: r starts it again, q quits");
                    vec![]
                }
            },
            Increase => self.change(COARSE),
            Decrease => self.change(1.0 / COARSE),
            IncreaseFine => self.change(FINE),
            DecreaseFine => self.change(1.0 / FINE),
            Snapshot => {
                if self.running() {
                    self.say(Level::Info, "snapshot asked for…");
                    vec![Effect::Send(Command::Snapshot)]
                } else {
                    self.say(
                        Level::Warn,
                        "no snapshot: the run has ended (its results are in the run folder)",
                    );
                    vec![]
                }
            }
            Export => {
                if self.running() {
                    self.say(Level::Info, "export asked for…");
                    vec![Effect::Send(Command::Export)]
                } else {
                    vec![Effect::WriteResults]
                }
            }
            NextCell => {
                let n = self.frame.as_ref().map(|f| f.n_cells).unwrap_or(0);
                if n <= 1 {
                    self.say(Level::Info, "this scene has one cell");
                    return vec![];
                }
                if !self.running() {
                    self.say(Level::Info, "the run has ended: r starts it again");
                    return vec![];
                }
                let cur = self.frame.as_ref().map(|f| f.cell).unwrap_or(0);
                self.wanted_cell = (cur + 1) % n;
                vec![Effect::Send(Command::SelectCell(self.wanted_cell))]
            }
            TogglePhase => {
                self.phase = !self.phase;
                if self.phase && self.sweep_points.is_empty() {
                    self.say(
                        Level::Info,
                        "each change of γ̇ or κ_S adds a point once settled; w / W sweep by themselves",
                    );
                }
                vec![]
            }
            MorePoints | FewerPoints => {
                let n = if action == MorePoints {
                    self.sweep_count + 1
                } else {
                    self.sweep_count.saturating_sub(1)
                };
                self.sweep_count = n.clamp(1, 40);
                self.say(
                    Level::Info,
                    format!(
                        "next sweep: {} points ×{COARSE} apart from the selected value (w up, W down in Ca)",
                        self.sweep_count
                    ),
                );
                vec![]
            }
            OpenPicker => {
                self.picker = Some(Picker::discover());
                vec![]
            }
            ToggleSlice | SliceDown | SliceUp | SliceToCell => self.slice_key(action),
            SweepUp => self.sweep(true),
            SweepDown => self.sweep(false),
            StopSweep => vec![Effect::Send(Command::Sweep(None))],
            Restart => {
                self.say(Level::Info, "restarting from the preset…");
                if self.running() {
                    vec![Effect::Rebuild]
                } else {
                    vec![Effect::Respawn]
                }
            }
        }
    }

    /// Folds in an event from the solver.
    pub fn on_event(&mut self, ev: Event) {
        match ev {
            Event::Sample(s) => {
                if s.step >= self.step {
                    self.step = s.step;
                    self.strain = s.strain;
                }
                if let Some(m) = self.mark.filter(|m| !self.mark_passed && s.strain >= *m) {
                    self.mark_passed = true;
                    self.say(
                        Level::Info,
                        format!(
                            "γ̇t {m:.2}: the preset's run length; the run goes on until q (e exports)"
                        ),
                    );
                }
                if self.samples.len() >= DISPLAY_SAMPLES {
                    self.samples.pop_front();
                }
                self.samples.push_back(s);
            }
            Event::Progress {
                step,
                total: _,
                strain,
                steps_per_second,
                mlups,
            } => {
                self.step = step;
                self.strain = strain;
                self.steps_per_second = steps_per_second;
                self.mlups = mlups;
            }
            Event::Applied(what) => {
                if !what.starts_with("schedule") {
                    self.in_flight = self.in_flight.saturating_sub(1);
                }
                if self.in_flight == 0 {
                    self.pending = [None; 4];
                }
                self.change_points.push(self.strain);
                self.say(
                    Level::Good,
                    format!("applied at γ̇t {:.2}: {what}", self.strain),
                );
            }
            Event::Rejected(why) => {
                self.in_flight = self.in_flight.saturating_sub(1);
                if self.in_flight == 0 {
                    self.pending = [None; 4];
                }
                self.say(Level::Warn, format!("rejected: {why}"));
            }
            Event::Snapshot(path) => {
                self.say(Level::Good, format!("snapshot written: {}", path.display()));
            }
            Event::SweepPoint(p) => {
                self.say(
                    Level::Good,
                    format!(
                        "sweep point: Ca* {} ω̄/γ̇ {} Q_> {} ({}) → sweep.csv",
                        crate::ui::view::num(p.ca_eff),
                        crate::ui::view::num(p.omega_over_shear),
                        crate::ui::view::num(p.order_q),
                        p.direction
                    ),
                );
                self.sweep_points.push(p);
            }
            Event::Autosaved(path) => {
                self.say(Level::Info, format!("autosaved: {}", path.display()));
            }
            Event::Exported(files) => {
                self.say(
                    Level::Good,
                    format!(
                        "exported {} file{} to {}",
                        files.len(),
                        if files.len() == 1 { "" } else { "s" },
                        self.run_dir.display()
                    ),
                );
            }
            Event::Error(e) => self.say(Level::Error, format!("error: {e}")),
            Event::Warning(w) => self.say(Level::Warn, format!("warning: {w}")),
            Event::Health(h) => self.say(
                Level::Error,
                format!("stopped: {h}; the last good state is kept"),
            ),
            Event::Frame(f) => self.set_frame(*f),
            Event::Restarted => {
                self.mark_passed = false;
                self.sweep_points.clear();
                self.samples.clear();
                self.change_points.clear();
                self.step = 0;
                self.strain = 0.0;
                self.extent = 0.0;
                self.pending = [None; 4];
                self.in_flight = 0;
                self.say(Level::Info, "restarted from the preset");
            }
            Event::Finished(reason) => {
                self.state = RunState::Finished(reason);
                self.pending = [None; 4];
                self.in_flight = 0;
            }
        }
    }

    /// A run began on a new world (the first, or one after the last ended): the solver's
    /// sample columns, its length in steps and its first frame; older samples are forgotten.
    pub fn started(
        &mut self,
        run_dir: &Path,
        columns: Vec<String>,
        total: u64,
        first: Option<Frame>,
    ) {
        self.run_dir = run_dir.to_path_buf();
        self.columns = columns;
        self.total = total;
        self.samples.clear();
        self.mark_passed = false;
        self.sweep_points.clear();
        self.change_points.clear();
        self.pending = [None; 4];
        self.in_flight = 0;
        self.step = 0;
        self.strain = 0.0;
        self.extent = 0.0;
        self.frame = None;
        self.slice.asked = None;
        self.state = RunState::Running;
        if let Some(f) = first {
            self.set_frame(f);
        }
    }
}

/// `x` rounded to four significant digits, so the values sent (and echoed back when applied)
/// read as 0.002344 rather than 0.0023437500000000008.
pub fn round4(x: f64) -> f64 {
    format!("{x:.3e}").parse().unwrap_or(x)
}
