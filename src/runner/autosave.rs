//! Autosave snapshots by wall time for open-ended runs.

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
        world: &World,
        observer: &Observer,
        events: &Sender<Event>,
    ) {
        if self.last.elapsed() < every {
            return;
        }
        self.last = Instant::now();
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
