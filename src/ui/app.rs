//! The workbench state. No terminal here: [`App::update`] turns an [`Action`] into state
//! changes and the [`Effect`]s the event loop must carry out, [`App::on_event`] folds in what
//! the solver reports, and the view renders from `&App` only.

use std::path::{Path, PathBuf};

use crate::observe::Sample;
use crate::preset::Override;
use crate::runner::{Command, Event, Frame, ParamsView, StopReason};

use super::keys::Action;

/// Coarse multiplicative step of ←/→.
pub const COARSE: f64 = 1.25;
/// Fine multiplicative step of Shift+←/→.
pub const FINE: f64 = 1.05;
/// Most messages kept in the log.
const LOG_LEN: usize = 200;

/// The solver's state as the header shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunState {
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
    fn index(self) -> usize {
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
#[derive(Clone, Debug)]
pub enum Effect {
    /// Send a command to the running solver.
    Send(Command),
    /// The run has ended: start a new one from the preset (new run folder).
    Respawn,
    /// The run has ended: write its results again.
    WriteResults,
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
    /// Samples so far (since the last restart).
    pub samples: Vec<Sample>,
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
            samples: Vec::new(),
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

    fn running(&self) -> bool {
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
        self.step = self.step.max(f.step);
        if f.step >= self.step {
            self.strain = f.strain;
        }
        self.frame = Some(f);
    }

    /// Carries out a user action; returns what the event loop must do.
    pub fn update(&mut self, action: Action) -> Vec<Effect> {
        use Action::*;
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
            Restart => {
                self.say(Level::Info, "restarting from the preset…");
                if self.running() {
                    vec![Effect::Send(Command::Restart)]
                } else {
                    vec![Effect::Respawn]
                }
            }
        }
    }

    /// The `Set` command for multiplying the selected parameter by `factor`, based on the
    /// value last sent (or the applied one).
    fn change(&mut self, factor: f64) -> Vec<Effect> {
        if !self.running() {
            self.say(
                Level::Warn,
                "the run has ended: r starts it again to change parameters",
            );
            return vec![];
        }
        let Some(p) = self.params().cloned() else {
            self.say(Level::Warn, "no parameters yet: wait for the first frame");
            return vec![];
        };
        let param = self.selected_param();
        let i = param.index();
        let Some(applied) = param.value(&p) else {
            self.say(
                Level::Warn,
                "this scene has no cells: only γ̇ and the sample interval can change",
            );
            return vec![];
        };
        let base = self.pending[i].unwrap_or(applied);
        let mut sets = Vec::new();
        let new = match param {
            Param::SampleEvery => {
                let b = base.round().max(1.0);
                let mut n = (b * factor).round();
                if n == b {
                    n = if factor > 1.0 { b + 1.0 } else { b - 1.0 };
                }
                let n = n.max(1.0);
                if n == b {
                    self.say(Level::Warn, "the sample interval is already 1 step");
                    return vec![];
                }
                sets.push(ov("run.sample_every", toml::Value::Integer(n as i64)));
                n
            }
            Param::ShearRate => {
                let n = if base > 0.0 {
                    round4(base * factor)
                } else {
                    1e-4
                };
                sets.push(ov("flow.shear_rate", toml::Value::Float(n)));
                n
            }
            Param::KappaS => {
                let n = round4(base * factor);
                sets.push(ov("cells.kappa_s", toml::Value::Float(n)));
                let g = self.pending[Param::ShearRate.index()].unwrap_or(p.shear_rate);
                sets.push(ov("flow.shear_rate", toml::Value::Float(g)));
                if self.lock_bending {
                    if let Some(kb) = p.kappa_b {
                        // Keep κ_B/κ_S as it is now (including a κ_B change in flight).
                        let kb0 = self.pending[Param::KappaB.index()].unwrap_or(kb);
                        let kb_new = round4(kb0 * n / base.max(f64::MIN_POSITIVE));
                        sets.push(ov("cells.kappa_b", toml::Value::Float(kb_new)));
                        self.pending[Param::KappaB.index()] = Some(kb_new);
                    }
                }
                n
            }
            Param::KappaB => {
                let n = round4(base * factor);
                sets.push(ov("cells.kappa_b", toml::Value::Float(n)));
                n
            }
        };
        self.pending[i] = Some(new);
        self.in_flight += 1;
        let what: Vec<String> = sets
            .iter()
            .map(|o| format!("{} = {}", o.key, o.value))
            .collect();
        self.say(Level::Info, format!("sent {} (waiting…)", what.join(", ")));
        vec![Effect::Send(Command::Set(sets))]
    }

    /// Folds in an event from the solver.
    pub fn on_event(&mut self, ev: Event) {
        match ev {
            Event::Sample(s) => {
                if s.step >= self.step {
                    self.step = s.step;
                    self.strain = s.strain;
                }
                self.samples.push(s);
            }
            Event::Progress {
                step,
                total,
                strain,
                steps_per_second,
                mlups,
            } => {
                self.step = step;
                self.total = total;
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

    /// A fresh run began (after the previous one ended): forget its samples.
    pub fn respawned(&mut self, run_dir: &Path, total: u64, first: Option<Frame>) {
        self.run_dir = run_dir.to_path_buf();
        self.total = total;
        self.samples.clear();
        self.change_points.clear();
        self.step = 0;
        self.strain = 0.0;
        self.extent = 0.0;
        self.frame = None;
        self.state = RunState::Running;
        if let Some(f) = first {
            self.set_frame(f);
        }
        self.say(
            Level::Info,
            format!("new run from the preset; results to {}", run_dir.display()),
        );
    }
}

/// `x` rounded to four significant digits, so the values sent (and echoed back when applied)
/// read as 0.002344 rather than 0.0023437500000000008.
pub fn round4(x: f64) -> f64 {
    format!("{x:.3e}").parse().unwrap_or(x)
}

fn ov(key: &str, value: toml::Value) -> Override {
    Override {
        key: key.into(),
        value,
    }
}
