//! Sweeps in the solver thread: one point of the phase diagram after each change of γ̇ or
//! κ_S ([`Tracker`]: settle, then average), and automatic sweeps (the workbench's keys, or a
//! preset's `[sweep]`) that apply the next value once a point is complete. The points go to
//! the run folder's `sweep.csv` and `sweep.png`/`.svg` after each one.

use std::path::Path;
use std::sync::mpsc::Sender;

use crate::observe::sweep::{PointParams, SweepPoint, Tracker};
use crate::observe::{Observer, Sample};
use crate::preset::{Override, SweepParam, SweepPlan, AVERAGE_STRAIN, SETTLE_STRAIN};
use crate::scene::World;

use super::{apply_change, Event};

/// Where a sweep stands, for the screen.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SweepStatus {
    /// Settling (true) or averaging.
    pub settling: bool,
    /// Strain units left in that phase.
    pub remaining: f64,
    /// The point being measured (1-based) and of how many in an automatic sweep (0: a
    /// point after a change by hand).
    pub point: (usize, usize),
    /// "up", "down" (in Ca) or "manual".
    pub direction: String,
}

/// An automatic sweep under way.
struct Auto {
    plan: SweepPlan,
    /// Index of the value being measured.
    at: usize,
    direction: &'static str,
    /// It came from the preset (a headless run ends with it).
    from_preset: bool,
}

/// The sweep state of a run.
#[derive(Default)]
pub struct Sweeper {
    tracker: Option<Tracker>,
    auto: Option<Auto>,
    /// The points so far.
    pub points: Vec<SweepPoint>,
    /// A preset's sweep has measured its last point.
    pub preset_done: bool,
}

/// The parameters of a world now, for a point (None without cells).
fn params_of(world: &World) -> Option<PointParams> {
    let p = &world.plan;
    let c = p.cells.as_ref()?;
    let g = p.shear_rate();
    Some(PointParams {
        ca: crate::units::capillary(p.eta(), g, c.radius, c.kappa_s),
        shear_rate: g,
        kappa_s: c.kappa_s,
        kappa_b: c.kappa_b,
        radius: c.radius,
    })
}

/// The changes that set `param` to `value`, keeping the shear rate (a κ_S change) and κ_B/κ_S.
fn changes_for(world: &World, param: SweepParam, value: f64) -> Vec<Override> {
    let float = |k: &str, v: f64| Override {
        key: k.into(),
        value: toml::Value::Float(v),
    };
    match (param, world.plan.cells.as_ref()) {
        (SweepParam::KappaS, Some(c)) => vec![
            float("cells.kappa_s", value),
            float("flow.shear_rate", world.plan.shear_rate()),
            float(
                "cells.kappa_b",
                c.kappa_b * value / c.kappa_s.max(f64::MIN_POSITIVE),
            ),
        ],
        _ => vec![float("flow.shear_rate", value)],
    }
}

impl Sweeper {
    /// The sweep of a plan's `[sweep]` table, started now (its first value applied), or an idle
    /// sweeper that measures a point after each change.
    pub fn of_plan(world: &mut World, observer: &mut Observer, events: &Sender<Event>) -> Sweeper {
        let mut s = Sweeper::default();
        if let Some(plan) = world.plan.sweep.clone() {
            s.start(world, observer, plan, true, events);
        }
        s
    }

    /// Starts an automatic sweep: applies its first value and measures a point per value.
    pub fn start(
        &mut self,
        world: &mut World,
        observer: &mut Observer,
        plan: SweepPlan,
        from_preset: bool,
        events: &Sender<Event>,
    ) {
        // The direction in Ca: γ̇ raises it, κ_S lowers it.
        let rising = plan.values.windows(2).next().is_none_or(|w| w[1] >= w[0]);
        let up = rising == (plan.param == SweepParam::ShearRate);
        self.auto = Some(Auto {
            plan,
            at: 0,
            direction: if up { "up" } else { "down" },
            from_preset,
        });
        self.apply_next(world, observer, events);
    }

    /// Stops an automatic sweep (the point under way is dropped).
    pub fn stop(&mut self, events: &Sender<Event>) {
        if self.auto.take().is_some() {
            self.tracker = None;
            let _ = events.send(Event::Applied("sweep stopped".into()));
        }
    }

    /// Applies the automatic sweep's current value and starts its point; ends the sweep after
    /// the last value or on a refused change.
    fn apply_next(&mut self, world: &mut World, observer: &mut Observer, events: &Sender<Event>) {
        let Some(a) = self.auto.as_ref() else {
            return;
        };
        let Some(&value) = a.plan.values.get(a.at) else {
            let n = a.plan.values.len();
            self.preset_done |= a.from_preset;
            self.auto = None;
            let _ = events.send(Event::Applied(format!(
                "sweep complete: {n} points in sweep.csv"
            )));
            return;
        };
        let changes = changes_for(world, a.plan.param, value);
        let (n, at, dir) = (a.plan.values.len(), a.at, a.direction);
        let (settle, average) = (a.plan.settle_strain, a.plan.average_strain);
        match apply_change(world, &changes) {
            Ok(what) => {
                observer.restart_averages();
                let _ = events.send(Event::Applied(format!("sweep {}/{n}: {what}", at + 1)));
                self.tracker =
                    params_of(world).map(|p| Tracker::new(p, world.strain, settle, average, dir));
            }
            Err(why) => {
                self.preset_done |= self.auto.as_ref().is_some_and(|a| a.from_preset);
                self.auto = None;
                self.tracker = None;
                let _ = events.send(Event::Rejected(format!("sweep stopped: {why}")));
            }
        }
    }

    /// After a change by hand: a point is measured if it changed γ̇ or κ_S (direction: Ca up
    /// or down). An automatic sweep under way is stopped by it.
    pub fn changed(&mut self, before: Option<PointParams>, world: &World, events: &Sender<Event>) {
        let (Some(b), Some(now)) = (before, params_of(world)) else {
            return;
        };
        if b.shear_rate == now.shear_rate && b.kappa_s == now.kappa_s {
            return;
        }
        self.stop(events);
        let dir = if now.ca >= b.ca { "up" } else { "down" };
        self.tracker = Some(Tracker::new(
            now,
            world.strain,
            SETTLE_STRAIN,
            AVERAGE_STRAIN,
            dir,
        ));
    }

    /// The parameters before a change, to compare with after it.
    pub fn before(world: &World) -> Option<PointParams> {
        params_of(world)
    }

    /// Folds in a new sample; a complete point is written and reported, and an automatic
    /// sweep moves to its next value.
    pub fn on_sample(
        &mut self,
        world: &mut World,
        observer: &mut Observer,
        sample: &Sample,
        dir: &Path,
        events: &Sender<Event>,
    ) {
        let Some(t) = self.tracker.as_mut() else {
            return;
        };
        let Some(point) = t.feed(sample, observer.columns()) else {
            return;
        };
        self.tracker = None;
        self.points.push(point.clone());
        if let Err(e) = crate::io::sweep::write(dir, &self.points) {
            let _ = events.send(Event::Error(format!("sweep: {e}")));
        }
        let _ = events.send(Event::SweepPoint(point));
        if let Some(a) = self.auto.as_mut() {
            a.at += 1;
            self.apply_next(world, observer, events);
        }
    }

    /// Where the point under way stands (None when none is).
    pub fn status(&self, strain: f64) -> Option<SweepStatus> {
        let t = self.tracker.as_ref()?;
        let (remaining, settling) = t.remaining(strain);
        let point = match &self.auto {
            Some(a) => (a.at + 1, a.plan.values.len()),
            None => (self.points.len() + 1, 0),
        };
        Some(SweepStatus {
            settling,
            remaining,
            point,
            direction: t.direction().to_string(),
        })
    }
}
