//! The last good state, kept in memory so that a run stopped by a health check writes it
//! instead of the broken one.

use crate::observe::Observer;
use crate::scene::World;

/// Steps between two in-memory copies of the state kept for a health-check stop.
pub(super) const KEEP_EVERY: u64 = 1000;

/// A copy of everything that evolves, held in memory so that a run stopped by a health check
/// can write the last good state instead of the broken one: every array a snapshot stores, so
/// that the snapshot written after the stop is the one a run to that step would have written.
pub(super) struct GoodState {
    /// Populations (canonical order), force field and step counter (layout parity).
    fluid: Option<(Vec<f64>, Option<crate::fluid::ForceField>, u64)>,
    cells: Option<CellState>,
    step: u64,
    strain: f64,
    observer: Observer,
}

/// The evolving arrays of the cells (positions, and what the last step left with them).
struct CellState {
    x: Vec<[f64; 3]>,
    u: Vec<[f64; 3]>,
    f: Vec<[f64; 3]>,
    energy: Vec<f64>,
    anchors: Vec<[f64; 3]>,
    min_distance: f64,
}

impl GoodState {
    pub(super) fn of(world: &World, observer: &Observer) -> GoodState {
        GoodState {
            fluid: world
                .fluid
                .as_ref()
                .map(|f| (f.populations(), f.force_field().cloned(), f.steps_done())),
            cells: world.cells.as_ref().map(|c| CellState {
                x: c.x.clone(),
                u: c.u.clone(),
                f: c.f.clone(),
                energy: c.energy.clone(),
                anchors: c.anchors.clone(),
                min_distance: c.min_distance,
            }),
            step: world.step,
            strain: world.strain,
            observer: observer.clone(),
        }
    }

    pub(super) fn restore(self, world: &mut World, observer: &mut Observer) {
        if let (Some(f), Some((p, force, steps))) = (world.fluid.as_mut(), self.fluid) {
            // The parity picks the layout: set it before the populations.
            f.set_steps_done(steps);
            f.set_populations(&p);
            if let (Some(ff), Some(g)) = (f.force_field_mut(), force) {
                *ff = g;
            }
        }
        if let (Some(c), Some(g)) = (world.cells.as_mut(), self.cells) {
            c.x = g.x;
            c.u = g.u;
            c.f = g.f;
            c.energy = g.energy;
            c.anchors = g.anchors;
            c.min_distance = g.min_distance;
        }
        // The immersed-boundary work of the broken step (rows written, bins) goes too: a fresh
        // coupler clears the force field at the next spread, as in a resumed run.
        world.coupler = Default::default();
        world.step = self.step;
        world.strain = self.strain;
        // Keep the samples taken since (they are what led up to the failure), but the
        // averages of the good state.
        let samples = std::mem::take(&mut observer.samples);
        *observer = self.observer;
        observer.samples = samples;
    }
}
