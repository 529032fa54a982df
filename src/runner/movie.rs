//! The cell-mesh series for ParaView (`run.mesh_every`, `run.mesh_every_strain`): a frame at
//! each step boundary where the plan's cadence is due, the index rewritten after each.

use std::path::{Path, PathBuf};
use std::sync::mpsc::Sender;

use super::Event;
use crate::io::xdmf::Series;
use crate::preset::MeshEvery;
use crate::scene::World;

/// The series of a run: opened at the first boundary the plan asks for one.
#[derive(Default)]
pub(super) struct Movie {
    series: Option<Series>,
    /// The folder whose series a resumed run continues, until the series is open.
    from: Option<PathBuf>,
    /// Opening failed once: try again only when a frame is due (one message per frame).
    failed: bool,
}

impl Movie {
    /// A movie continuing the series of folder `from` (a resumed run's snapshot folder).
    pub(super) fn continuing(from: Option<PathBuf>) -> Movie {
        Movie {
            from,
            ..Movie::default()
        }
    }

    /// At a step boundary: opens the series, drops frames a restart left ahead of the world,
    /// and writes the frame of this step when it is due. Failures are reported, not fatal.
    pub(super) fn at_boundary(&mut self, dir: &Path, world: &World, events: &Sender<Event>) {
        let (Some(every), Some(_)) = (world.plan.run.mesh_every, world.cells.as_ref()) else {
            return;
        };
        let due_now = |after| every.due(world.step, world.strain, world.shear_rate(), after);
        if self.series.is_none() {
            if self.failed && !due_now(None) {
                return;
            }
            match Series::open(dir, self.from.as_deref(), world) {
                Ok((s, notes)) => {
                    for n in notes {
                        let _ = events.send(Event::Warning(n));
                    }
                    self.series = Some(s);
                    self.from = None;
                }
                Err(e) => {
                    self.failed = true;
                    let _ = events.send(Event::Error(format!("mesh series: {e}")));
                    return;
                }
            }
        }
        let Some(s) = self.series.as_mut() else {
            return;
        };
        if s.frames().last().is_some_and(|f| f.step >= world.step) {
            if let Err(e) = s.drop_from(world.step, world) {
                let _ = events.send(Event::Error(format!("mesh series: {e}")));
            }
        }
        let after = match every {
            MeshEvery::Strain(d) => s.frames().last().map(|f| MeshEvery::index(f.strain, d)),
            MeshEvery::Steps(_) => None,
        };
        if due_now(after) {
            if let Err(e) = s.write_frame(world) {
                let _ = events.send(Event::Error(format!("mesh series: {e}")));
            }
        }
    }

    /// Rewrites the index of the series so far (an export); None without a series.
    pub(super) fn write_index(&self, world: &World) -> Result<Option<PathBuf>, String> {
        match &self.series {
            Some(s) => s
                .write_index(world)
                .map(Some)
                .map_err(|e| format!("mesh series: {e}")),
            None => Ok(None),
        }
    }
}
