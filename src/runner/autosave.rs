//! Snapshots on a schedule: autosaves by wall time for open-ended runs, and the periodic
//! snapshots of `run.snapshot_every`.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::mpsc::Sender;
use std::time::{Duration, Instant};

use super::Event;
use crate::observe::Observer;
use crate::scene::World;

/// The wall-time snapshots of an open-ended run: the previous one is removed only once the
/// next is complete (snapshots are written atomically), so one is always on disk.
pub(super) struct Autosave {
    last: Instant,
    previous: Option<PathBuf>,
}

impl Default for Autosave {
    fn default() -> Autosave {
        Autosave {
            last: Instant::now(),
            previous: None,
        }
    }
}

impl Autosave {
    pub(super) fn maybe(
        &mut self,
        every: Duration,
        dir: &std::path::Path,
        world: &mut World,
        observer: &Observer,
        events: &Sender<Event>,
    ) {
        if self.last.elapsed() < every {
            return;
        }
        self.last = Instant::now();
        world.sync();
        match crate::io::snapshot::write(dir, world, observer) {
            Ok(p) => {
                if let Some(old) = self.previous.take().filter(|old| *old != p) {
                    let _ = std::fs::remove_file(old);
                }
                self.previous = Some(p.clone());
                let _ = events.send(Event::Autosaved(p));
            }
            Err(e) => {
                let _ = events.send(Event::Error(format!("autosave: {e}")));
            }
        }
    }
}

/// The periodic snapshots of `run.snapshot_every` this run wrote, oldest first, pruned to the
/// newest `run.snapshot_keep`. Only these are removed, and only once a newer one is complete:
/// a snapshot the user took, or one from before a resume, is never touched.
#[derive(Default)]
pub(super) struct Periodic {
    written: VecDeque<PathBuf>,
}

impl Periodic {
    pub(super) fn maybe(
        &mut self,
        dir: &std::path::Path,
        world: &mut World,
        observer: &Observer,
        events: &Sender<Event>,
    ) {
        let every = world.plan.run.snapshot_every;
        if every == 0 || !world.step.is_multiple_of(every) {
            return;
        }
        world.sync();
        match crate::io::snapshot::write(dir, world, observer) {
            Ok(p) => {
                self.written.push_back(p.clone());
                let _ = events.send(Event::Snapshot(p));
                let keep = world.plan.run.snapshot_keep as usize;
                while keep > 0 && self.written.len() > keep {
                    if let Some(old) = self.written.pop_front() {
                        let _ = std::fs::remove_file(old);
                    }
                }
            }
            Err(e) => {
                let _ = events.send(Event::Error(e.to_string()));
            }
        }
    }
}
