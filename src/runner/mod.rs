//! The solver thread: commands in, samples and events out.
//!
//! The TUI and the headless mode are two producers of the same [`Command`]s and two consumers
//! of the same [`Event`]s; neither sees the `World` while it runs. Changes are applied at the
//! step boundary, validated by the same code that validates presets.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde_json::{json, Map, Value};

mod autosave;
mod frame;
mod good;
mod movie;
pub mod sweep;
use autosave::{Autosave, Periodic};
use frame::Framer;
pub use frame::{frame, Frame, ParamsView, ProfileView, SliceView};
use good::{GoodState, KEEP_EVERY};
use movie::Movie;
pub use sweep::SweepStatus;
use sweep::Sweeper;

use crate::check::Check;
use crate::io::export::RunResults;
use crate::observe::{Observer, Sample};
use crate::preset::Override;
use crate::scene::health::{self, HealthLimits, HealthScratch};
use crate::scene::World;

/// What a user (or a schedule) asks of the running solver.
#[derive(Debug)]
pub enum Command {
    /// Stop stepping until `Resume`.
    Pause,
    /// Continue stepping.
    Resume,
    /// Change parameters at the next step boundary.
    Set(Vec<Override>),
    /// Write `snapshot-<step>.h5` into the run folder (atomically).
    Snapshot,
    /// Write the results so far (run.h5, timeseries.csv, summary.json, plots, the ParaView
    /// files; the mesh series' index is rewritten).
    Export,
    /// Show cell `n` (modulo the number of cells) in the frames.
    SelectCell(usize),
    /// Cut the suspension's slice in the frames at y (modulo L_y).
    Slice(f64),
    /// Start again from a world built (off the solver thread) from the run's preset.
    Replace(Fresh),
    /// Start an automatic sweep (one point per value), or stop the one under way (None).
    Sweep(Option<crate::preset::SweepPlan>),
    /// Finish now, keeping the results.
    Stop,
}

/// A world built for [`Command::Replace`]; its `Debug` names the step only.
pub struct Fresh(pub Box<World>);

impl std::fmt::Debug for Fresh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Fresh(world at step {})", self.0.step)
    }
}

/// Why a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// Reached its length.
    Completed,
    /// Interrupted by the user.
    Interrupted,
    /// Stopped by a health check.
    Unstable,
}

impl StopReason {
    /// The summary's `stop_reason` string.
    pub fn as_str(&self) -> &'static str {
        match self {
            StopReason::Completed => "completed",
            StopReason::Interrupted => "interrupted",
            StopReason::Unstable => "unstable",
        }
    }
}

/// What the solver thread reports.
#[derive(Clone, Debug)]
pub enum Event {
    /// A new sample.
    Sample(Sample),
    /// Progress, about five times a second.
    Progress {
        /// Steps done.
        step: u64,
        /// Steps the run is to reach.
        total: u64,
        /// Strain so far.
        strain: f64,
        /// Recent steps per second.
        steps_per_second: f64,
        /// Recent million lattice updates per second.
        mlups: f64,
    },
    /// A change was applied.
    Applied(String),
    /// A change was refused, with the reason.
    Rejected(String),
    /// A snapshot was written.
    Snapshot(PathBuf),
    /// An autosave snapshot was written (the one before it removed).
    Autosaved(PathBuf),
    /// Results were exported.
    Exported(Vec<PathBuf>),
    /// A sweep point was measured (and `sweep.csv` rewritten).
    SweepPoint(crate::observe::sweep::SweepPoint),
    /// Something failed that does not stop the run (e.g. a snapshot could not be written).
    Error(String),
    /// The results so far are physically impossible or inconsistent (sent once per kind).
    Warning(String),
    /// What to draw now.
    Frame(Box<Frame>),
    /// The world was rebuilt from the preset; samples start again.
    Restarted,
    /// A health check stopped the run (which check, where, when); the world was put back to
    /// the last good state.
    Health(String),
    /// The run ended.
    Finished(StopReason),
}

/// What a finished run hands back.
pub struct Outcome {
    /// The world at the end.
    pub world: World,
    /// The observer with all samples.
    pub observer: Observer,
    /// Why it ended.
    pub reason: StopReason,
    /// Wall-clock seconds spent stepping.
    pub wall_seconds: f64,
    /// Steps done by this process (excludes the steps before a resume).
    pub steps_run: u64,
    /// The health check that stopped the run, if one did.
    pub health: Option<String>,
    /// The threads of the pool that stepped.
    pub threads: usize,
}

impl Outcome {
    /// The full `summary.json` object.
    pub fn summary(&self) -> Map<String, Value> {
        summary(
            &self.world,
            &self.observer,
            self.reason,
            (self.wall_seconds, self.steps_run, self.threads),
            self.health.as_deref(),
        )
    }

    /// What an export of this outcome writes.
    pub fn results(&self) -> RunResults<'_> {
        RunResults {
            world: &self.world,
            observer: &self.observer,
            stop_reason: self.reason.as_str(),
            summary: self.summary(),
        }
    }
}

/// The `summary.json` object of a run: `steps_run` steps stepped in `wall_seconds` on
/// `threads` threads.
pub fn summary(
    w: &World,
    observer: &Observer,
    reason: StopReason,
    (wall_seconds, steps_run, threads): (f64, u64, usize),
    health: Option<&str>,
) -> Map<String, Value> {
    let mut m = Map::new();
    m.insert("preset".into(), json!(w.plan.name));
    m.insert("seed".into(), json!(w.plan.seed));
    m.insert("steps".into(), json!(w.step));
    m.insert("strain".into(), json!(w.strain));
    m.insert("wall_seconds".into(), json!(wall_seconds));
    let sps = if wall_seconds > 0.0 {
        steps_run as f64 / wall_seconds
    } else {
        0.0
    };
    m.insert("steps_per_second".into(), json!(sps));
    m.insert("mlups".into(), json!(sps * w.plan.nodes() as f64 / 1e6));
    m.insert("threads".into(), json!(threads));
    if let Some(b) = w.plan.box_size {
        m.insert("box".into(), json!(b));
    }
    m.extend(observer.summary(w));
    m.insert("stop_reason".into(), json!(reason.as_str()));
    if let Some(h) = health {
        m.insert("health".into(), json!(h));
    }
    m
}

/// Options of a run.
#[derive(Clone)]
pub struct RunOptions {
    /// Steps (counted from the start) at which the run ends.
    pub total_steps: u64,
    /// Set to end the run early (Ctrl-C).
    pub cancel: Arc<AtomicBool>,
    /// Start paused.
    pub paused: bool,
    /// The run folder (snapshots and exports go here).
    pub out_dir: PathBuf,
    /// Send a [`Frame`] about every this often (None: no frames, e.g. headless).
    pub frame_every: Option<Duration>,
    /// Keep stepping past `total_steps` until stopped (the workbench): the length is a mark.
    pub open_ended: bool,
    /// Write a snapshot about this often in wall time, removing the previous one written so
    /// once the new one is complete (None: no autosave).
    pub autosave: Option<Duration>,
    /// The folder of the snapshot a resumed run starts from: its mesh series is continued
    /// (None: the run folder's own, from the world's step on).
    pub series_from: Option<PathBuf>,
}

/// A running solver.
pub struct RunHandle {
    /// Send commands here.
    pub commands: Sender<Command>,
    /// Receive events here.
    pub events: Receiver<Event>,
    join: JoinHandle<Outcome>,
}

impl RunHandle {
    /// Waits for the solver thread to finish.
    pub fn join(self) -> Outcome {
        match self.join.join() {
            Ok(o) => o,
            Err(p) => std::panic::resume_unwind(p),
        }
    }
}

/// Starts the solver in a background thread.
pub fn spawn(world: World, opts: RunOptions) -> RunHandle {
    let observer = Observer::for_world(&world);
    spawn_with(world, observer, opts)
}

/// Starts the solver of a resumed run (its observer carried on) in a background thread.
pub fn spawn_with(world: World, observer: Observer, opts: RunOptions) -> RunHandle {
    let (ctx, crx) = channel();
    let (etx, erx) = channel();
    let join = std::thread::Builder::new()
        .name("solver".into())
        .spawn(move || run_loop_with(world, observer, opts, crx, etx))
        .expect("spawn solver thread");
    RunHandle {
        commands: ctx,
        events: erx,
        join,
    }
}

/// The solver loop (also callable in the current thread).
pub fn run_loop(
    world: World,
    opts: RunOptions,
    commands: Receiver<Command>,
    events: Sender<Event>,
) -> Outcome {
    let observer = Observer::for_world(&world);
    run_loop_with(world, observer, opts, commands, events)
}

/// The solver loop continuing with an existing observer (a resumed run).
pub fn run_loop_with(
    mut world: World,
    mut observer: Observer,
    opts: RunOptions,
    commands: Receiver<Command>,
    events: Sender<Event>,
) -> Outcome {
    let mut framer = Framer::new(opts.frame_every);
    let mut paused = opts.paused;
    let mut stepping = Duration::ZERO;
    let start_step = world.step;
    let mut last_report = Instant::now();
    let mut steps_since = 0u64;
    let mut time_since = Duration::ZERO;
    let mut schedule = world.plan.schedule.clone();
    schedule.sort_by(|a, b| a.at_strain.total_cmp(&b.at_strain));
    if world.step == 0 {
        schedule.retain(|e| e.at_strain >= world.strain);
    } else {
        // A resumed run: snapshots are taken at a step boundary before that boundary's
        // schedule pass, so the entries applied already are those due by the strain before
        // the last step (σ − γ̇); the ones due now are applied again at this boundary.
        let before = world.strain - world.shear_rate();
        schedule.retain(|e| e.at_strain > before);
    }
    let mut next_sched = 0usize;
    if world.step == 0 && observer.samples.is_empty() {
        let s = observer.sample(&world).clone();
        let _ = events.send(Event::Sample(s));
    }
    let health_limits = HealthLimits::default();
    let mut health_scratch = HealthScratch::default();
    let mut health_issue: Option<String> = None;
    let mut last_good = Some(GoodState::of(&world, &observer));
    world.keep();
    let mut next_keep = world.step + KEEP_EVERY;
    let mut warned: Vec<&'static str> = Vec::new();
    let mut autosave = Autosave::default();
    let mut periodic = Periodic::default();
    let mut movie = Movie::continuing(opts.series_from.clone());
    let mut sweeper = if world.step == 0 {
        Sweeper::of_plan(&mut world, &mut observer, &events)
    } else {
        Sweeper::default()
    };
    let reason = loop {
        // Commands at the step boundary; block while paused.
        loop {
            let cmd = if paused {
                match commands.recv_timeout(Duration::from_millis(100)) {
                    Ok(c) => Some(c),
                    Err(RecvTimeoutError::Timeout) => None,
                    Err(RecvTimeoutError::Disconnected) => Some(Command::Stop),
                }
            } else {
                commands.try_recv().ok()
            };
            let got = cmd.is_some();
            let stop = matches!(cmd, Some(Command::Stop));
            match cmd {
                Some(Command::Pause) => paused = true,
                Some(Command::Resume) => paused = false,
                Some(Command::Set(changes)) => {
                    let before = Sweeper::before(&world);
                    match apply_change(&mut world, &changes) {
                        Ok(what) => {
                            observer.restart_averages();
                            let _ = events.send(Event::Applied(what));
                            sweeper.changed(before, &world, &events);
                        }
                        Err(why) => {
                            let _ = events.send(Event::Rejected(why));
                        }
                    }
                }
                Some(Command::Sweep(Some(plan))) => {
                    sweeper.start(&mut world, &mut observer, plan, false, &events);
                }
                Some(Command::Sweep(None)) => sweeper.stop(&events),
                Some(Command::Snapshot) => {
                    world.sync();
                    match crate::io::snapshot::write(&opts.out_dir, &world, &observer) {
                        Ok(p) => {
                            let _ = events.send(Event::Snapshot(p));
                        }
                        Err(e) => {
                            let _ = events.send(Event::Error(e.to_string()));
                        }
                    }
                }
                Some(Command::Export) => {
                    world.sync();
                    let reason = StopReason::Completed;
                    let results = RunResults {
                        world: &world,
                        observer: &observer,
                        stop_reason: reason.as_str(),
                        summary: summary(
                            &world,
                            &observer,
                            reason,
                            (stepping.as_secs_f64(), 0, rayon::current_num_threads()),
                            None,
                        ),
                    };
                    match crate::io::export::export(&opts.out_dir, &results) {
                        Ok(mut files) => {
                            match movie.write_index(&world) {
                                Ok(index) => files.extend(index),
                                Err(e) => {
                                    let _ = events.send(Event::Error(e));
                                }
                            }
                            let _ = events.send(Event::Exported(files));
                        }
                        Err(e) => {
                            let _ = events.send(Event::Error(e.to_string()));
                        }
                    }
                }
                Some(Command::SelectCell(n)) => framer.select_cell(n),
                Some(Command::Slice(y)) => {
                    if let Err(why) = framer.slice_at(y) {
                        let _ = events.send(Event::Rejected(why));
                    }
                }
                Some(Command::Replace(Fresh(w))) => {
                    // The mesh series drops its frames from the new world's step on.
                    world = *w;
                    observer = Observer::for_world(&world);
                    sweeper = Sweeper::default();
                    framer.replaced();
                    last_good = Some(GoodState::of(&world, &observer));
                    next_keep = world.step + KEEP_EVERY;
                    let s = observer.sample(&world).clone();
                    let _ = events.send(Event::Restarted);
                    let _ = events.send(Event::Sample(s));
                }
                Some(Command::Stop) => paused = false,
                None => {}
            }
            if let Some(mut f) = framer.due(&world, &observer) {
                f.sweep = sweeper.status(world.strain);
                let _ = events.send(Event::Frame(Box::new(f)));
            }
            if stop {
                opts.cancel.store(true, Ordering::SeqCst);
            }
            if opts.cancel.load(Ordering::SeqCst) || (!paused && !got) {
                break;
            }
        }
        // The mesh frame of this step, also when the run ends here.
        movie.at_boundary(&opts.out_dir, &world, &events);
        if opts.cancel.load(Ordering::SeqCst) {
            break StopReason::Interrupted;
        }
        if !opts.open_ended && (world.step >= opts.total_steps || sweeper.preset_done) {
            break StopReason::Completed;
        }
        if let Some(every) = opts.autosave {
            autosave.maybe(every, &opts.out_dir, &mut world, &observer, &events);
        }
        // Periodic snapshots (`run.snapshot_every`); the one at the end is the caller's.
        if world.step > start_step {
            periodic.maybe(&opts.out_dir, &mut world, &observer, &events);
        }
        while next_sched < schedule.len() && world.strain >= schedule[next_sched].at_strain {
            let changes: Vec<Override> = schedule[next_sched]
                .set
                .iter()
                .map(|(k, v)| Override {
                    key: k.clone(),
                    value: v.clone(),
                })
                .collect();
            match apply_change(&mut world, &changes) {
                Ok(what) => {
                    observer.restart_averages();
                    let _ = events.send(Event::Applied(format!(
                        "schedule at strain {}: {what}",
                        schedule[next_sched].at_strain
                    )));
                }
                Err(why) => {
                    let _ = events.send(Event::Rejected(why));
                }
            }
            next_sched += 1;
        }
        let t0 = Instant::now();
        world.step();
        let dt = t0.elapsed();
        stepping += dt;
        time_since += dt;
        steps_since += 1;
        if world.step.is_multiple_of(health_limits.every) {
            world.sync();
            if let Some(issue) = health::check(&world, &health_limits, &mut health_scratch) {
                // Back to the last good state: that is what goes to disk.
                if let Some(good) = last_good.take() {
                    good.restore(&mut world, &mut observer);
                    world.restore_kept();
                }
                let _ = events.send(Event::Health(issue.to_string()));
                health_issue = Some(issue.to_string());
                break StopReason::Unstable;
            }
            if world.step >= next_keep {
                last_good = Some(GoodState::of(&world, &observer));
                world.keep();
                next_keep = world.step + KEEP_EVERY;
            }
        }
        // A distributed run's view of the fluid, where the observer samples it.
        let last = !opts.open_ended && world.step == opts.total_steps;
        if last
            || world
                .step
                .is_multiple_of(world.plan.run.sample_every.max(1))
        {
            world.sync();
        }
        if let Some(s) = observer.after_step(&world).cloned() {
            let _ = events.send(Event::Sample(s.clone()));
            sweeper.on_sample(&mut world, &mut observer, &s, &opts.out_dir, &events);
            if observer.averaged_strain(&world) >= WARN_AFTER_STRAIN {
                warn_new(&observer, &world, &mut warned, &events);
            }
        } else if !opts.open_ended && world.step == opts.total_steps {
            // The closing sample off the sampling grid is taken on a copy: the running
            // averages stay those of the regular samples, so a run resumed from the snapshot
            // written now continues exactly as one that never stopped.
            let s = observer.clone().sample(&world).clone();
            observer.samples.push(s.clone());
            let _ = events.send(Event::Sample(s));
        }
        if let Some(mut f) = framer.due(&world, &observer) {
            f.sweep = sweeper.status(world.strain);
            let _ = events.send(Event::Frame(Box::new(f)));
        }
        if last_report.elapsed() > Duration::from_millis(200) {
            let sps = steps_since as f64 / time_since.as_secs_f64().max(1e-9);
            let _ = events.send(Event::Progress {
                step: world.step,
                total: opts.total_steps,
                strain: world.strain,
                steps_per_second: sps,
                mlups: sps * world.plan.nodes() as f64 / 1e6,
            });
            last_report = Instant::now();
            steps_since = 0;
            time_since = Duration::ZERO;
        }
    };
    world.sync();
    warn_new(&observer, &world, &mut warned, &events);
    let _ = events.send(Event::Finished(reason));
    Outcome {
        steps_run: world.step - start_step,
        world,
        observer,
        reason,
        wall_seconds: stepping.as_secs_f64(),
        health: health_issue,
        threads: rayon::current_num_threads(),
    }
}

/// Applies a live change at the step boundary: the changed plan is checked like a preset
/// before it reaches the world. Returns what changed, or why it was refused.
pub fn apply_change(world: &mut World, changes: &[Override]) -> Result<String, String> {
    let new = world.changed_plan(changes)?;
    if let Some(bad) = Check::of_live(&new).first_failure() {
        return Err(bad);
    }
    Ok(world.adopt(new, changes))
}

/// Refuses a restart whose new world would not fit in memory beside the running one (the
/// running world is still held while the new one is built).
pub fn restart_check(plan: &crate::preset::Plan) -> Result<(), String> {
    let check = Check::of(plan);
    if let Some(bad) = check.verdicts.iter().find(|v| v.name == "memory" && !v.ok) {
        return Err(format!(
            "restart refused: it needs {} beside the running world, but {}; quit (q) and start again",
            crate::mem::bytes(bad.value as u64),
            bad.limit
        ));
    }
    Ok(())
}

/// Strain of averaging after which the live run reports impossible results: shorter averages
/// of a suspension's stress routes fluctuate by more than their tolerance.
const WARN_AFTER_STRAIN: f64 = 5.0;

/// Sends the observer's warnings of kinds not sent yet.
fn warn_new(
    observer: &Observer,
    world: &World,
    warned: &mut Vec<&'static str>,
    events: &Sender<Event>,
) {
    for (kind, text) in observer.warnings(world) {
        if !warned.contains(&kind) {
            warned.push(kind);
            let _ = events.send(Event::Warning(text));
        }
    }
}
