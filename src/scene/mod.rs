//! The `World` (fluid + cells + clock) and the stepper that fixes the stage order.
//!
//! One step, in order: apply pending changes (done by the caller at the step boundary) →
//! membrane and contact forces → spread → collide and stream → velocity → interpolate →
//! advect. A fluid-only scene runs the force-free kernel and allocates no force field.

pub mod cells;
pub mod health;
pub mod overlap;
pub mod part;
pub mod placement;
pub mod stretch;

use rayon::prelude::*;
use std::time::Instant;

use crate::contact::{self, ContactParams};
use crate::coupling::{Coupler, Kernel};
use crate::fluid::{Fluid, InitialFlow};
use crate::preset::{Override, Plan};
pub use cells::Cells;

/// Errors building a scene from a plan.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The plan asks for something this build cannot run yet.
    #[error("{0}")]
    Unsupported(String),
    /// Valid but refused: the cells cannot be fitted (the message names the limit and a way
    /// out). Exit code 3.
    #[error("{0}")]
    Refused(String),
}

/// Milliseconds spent per stage, accumulated over the steps since the last reset.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct StageTimes {
    /// Membrane forces.
    pub membrane: f64,
    /// Wall, cell–cell and anchor forces.
    pub contact: f64,
    /// Spreading forces to the lattice.
    pub spread: f64,
    /// Collide and stream.
    pub fluid: f64,
    /// Interpolating velocities to vertices.
    pub interpolate: f64,
    /// Advecting vertices.
    pub advect: f64,
    /// A distributed run's exchanges: the blocks' padding and the vertices' velocities.
    pub exchange: f64,
    /// Observables.
    pub observe: f64,
    /// Steps these times cover.
    pub steps: u64,
}

/// Everything that evolves in time.
pub struct World {
    /// The validated plan the world was built from (changed by live updates).
    pub plan: Plan,
    /// The fluid, absent in a stretching scene.
    pub fluid: Option<Fluid>,
    /// The cells, absent in a fluid-only scene.
    pub cells: Option<Cells>,
    /// Contact repulsion.
    pub contact: ContactParams,
    /// Immersed-boundary kernel.
    pub kernel: Kernel,
    /// Steps done since the start of the run.
    pub step: u64,
    /// Strain γ̇t accumulated so far (sums γ̇ per step, so it stays right across shear changes).
    pub strain: f64,
    /// Per-stage timers, when enabled.
    pub timers: Option<StageTimes>,
    /// Immersed-boundary work kept between steps (slab bins, written rows, node velocities).
    pub coupler: Coupler,
    /// A run over several ranks: this rank's block of the lattice and the transport (None in
    /// one process). On rank 0 `fluid` is then the whole box as of the last
    /// [`World::sync`]; on the others it is None.
    pub part: Option<Box<part::Part>>,
}

impl World {
    /// Builds the world a plan describes.
    pub fn new(plan: &Plan) -> Result<World, SceneError> {
        let cells = match (&plan.cells, plan.box_size) {
            (Some(c), Some(size)) if !plan.is_stretch() => {
                let contact = plan.contact();
                Some(
                    Cells::from_plan_with(c, size, plan.seed, &contact)
                        .map_err(SceneError::Refused)?,
                )
            }
            _ => None,
        };
        World::try_with_cells(plan, cells).map_err(|e| SceneError::Refused(e.to_string()))
    }

    /// The world of a plan around cells already built (placed, filled from a snapshot, or set
    /// on a lattice by `bench step`): the fluid starts in the developed shear flow with cells.
    ///
    /// # Panics
    /// If the memory cannot be had ([`World::try_with_cells`] returns the error instead).
    pub fn with_cells(plan: &Plan, cells: Option<Cells>) -> World {
        World::try_with_cells(plan, cells).unwrap_or_else(|e| panic!("{e}"))
    }

    /// [`World::with_cells`], with an error when the lattice's memory cannot be had.
    pub fn try_with_cells(
        plan: &Plan,
        cells: Option<Cells>,
    ) -> Result<World, crate::mem::AllocError> {
        let fluid = match plan.box_size {
            Some(size) => {
                // A fluid-only scene starts at rest (reaching the steady profile is its test);
                // cells start in the developed shear flow they are to be studied in.
                let init = if cells.is_some() {
                    InitialFlow::Couette
                } else {
                    InitialFlow::Rest
                };
                let (u, forced) = (plan.wall_speed(), cells.is_some());
                Some(Fluid::try_new(size, &plan.fluid, u, forced, init)?)
            }
            None => None,
        };
        Ok(World {
            plan: plan.clone(),
            fluid,
            cells,
            contact: plan.contact(),
            kernel: Kernel::from_points(plan.kernel),
            step: 0,
            strain: 0.0,
            timers: None,
            coupler: Coupler::default(),
            part: None,
        })
    }

    /// The shear stress the walls transmit, averaged over the two walls: the fluid's momentum
    /// exchange with them plus the load of the wall-layer anchors, which move with them (the
    /// top pulls +x, the bottom −x). Zero without a fluid.
    pub fn wall_stress(&self) -> f64 {
        let Some(f) = self.fluid.as_ref() else {
            return 0.0;
        };
        let [nx, ny, _] = f.size();
        let anchors = self.cells.as_ref().map_or(0.0, |c| {
            let [bottom, top] = c.anchor_load.fx;
            (top - bottom) / (2.0 * (nx * ny) as f64)
        });
        f.wall_stress() + anchors
    }

    /// Nominal shear rate now.
    pub fn shear_rate(&self) -> f64 {
        self.plan.shear_rate()
    }

    /// Advances one time step.
    pub fn step(&mut self) {
        if self.part.is_some() {
            return part::step(self);
        }
        let mut lap = Lap::new(self.timers.is_some());
        let Some(fluid) = self.fluid.as_mut() else {
            return;
        };
        let size = fluid.size();
        if let Some(c) = self.cells.as_mut() {
            // (1) membrane and contact forces from the current positions
            let shear = self.plan.shear_rate();
            cell_forces(
                c,
                &self.contact,
                self.kernel,
                shear,
                size,
                &mut lap,
                &mut self.timers,
            );
            // (2) spread them to the lattice
            let ff = fluid
                .force_field_mut()
                .expect("a scene with cells has a force field");
            self.coupler.spread(
                self.kernel,
                size,
                &c.x,
                &c.f,
                &mut ff.fx,
                &mut ff.fy,
                &mut ff.fz,
            );
            lap.add(self.timers.as_mut().map(|t| &mut t.spread));
        }
        // (3) collide with the force and stream, walls included, and (4) the velocity with the
        // half-force correction where the vertices will read it (taken during the sweep)
        if self.cells.is_some() {
            let (rows, u) = self.coupler.velocity_out(fluid.nodes());
            fluid.step_with_velocity(rows, u);
        } else {
            fluid.step();
        }
        lap.add(self.timers.as_mut().map(|t| &mut t.fluid));
        if let Some(c) = self.cells.as_mut() {
            // (5) the velocity interpolated to the vertices
            self.coupler.interpolate(self.kernel, size, &c.x, &mut c.u);
            lap.add(self.timers.as_mut().map(|t| &mut t.interpolate));
            // (6) explicit Euler advection
            advect(c, fluid.wall_speed(), size);
            lap.add(self.timers.as_mut().map(|t| &mut t.advect));
        }
        self.count_step();
    }

    fn count_step(&mut self) {
        if let Some(t) = self.timers.as_mut() {
            t.steps += 1;
        }
        self.step += 1;
        self.strain += self.plan.shear_rate();
    }

    /// The plan a live change gives, validated like a preset; refused if it changes what a
    /// running world cannot (the box, the cells' number, shape, size or mesh). The caller checks
    /// its stability (`check`) before handing it to [`World::adopt`].
    pub fn changed_plan(&self, changes: &[Override]) -> Result<Plan, String> {
        let src = crate::preset::Source {
            origin: "live change".into(),
            name: self.plan.name.clone(),
            text: self.plan.table.clone(),
        };
        let new = Plan::from_source(&src, changes).map_err(|e| e.to_string())?;
        let (a, b) = (&self.plan.fluid, &new.fluid);
        if a.precision != b.precision || a.body_force != b.body_force {
            return Err("the fluid's storage precision and body force cannot change during a run; restart with the new preset".into());
        }
        if new.box_size != self.plan.box_size || new.cells.is_some() != self.plan.cells.is_some() {
            return Err(
                "the box and the cells cannot change during a run; restart with the new preset"
                    .into(),
            );
        }
        if let (Some(a), Some(b)) = (&self.plan.cells, &new.cells) {
            let geometry = |c: &crate::preset::CellsPlan| {
                (
                    c.population,
                    c.shape,
                    c.radius.to_bits(),
                    c.axes.map(f64::to_bits),
                    c.mesh_frequency,
                    c.wall_layer,
                )
            };
            if geometry(a) != geometry(b) {
                return Err("the cells' number, shape, size and mesh cannot change during a run; restart with the new preset".into());
            }
        }
        Ok(new)
    }

    /// Takes on a plan from [`World::changed_plan`] at the step boundary (moduli, wall spring,
    /// wall speed, τ, collision, contact, kernel); returns a description of `changes`.
    pub fn adopt(&mut self, new: Plan, changes: &[Override]) -> String {
        if let (Some(cells), Some(c)) = (self.cells.as_mut(), new.cells.as_ref()) {
            let params = cells::membrane_params(c);
            if params != *cells.model.params() {
                cells.model = crate::membrane::CellModel::new(&cells.reference, params);
            }
            cells.wall_spring = c.wall_spring;
        }
        if let Some(p) = self.part.as_mut() {
            p.adopt(changes);
        }
        let local = self.part.as_mut().map(|p| p.local_mut());
        for f in self.fluid.as_mut().into_iter().chain(local) {
            f.set_wall_speed(new.wall_speed());
            if new.fluid.tau != self.plan.fluid.tau {
                f.set_tau(new.fluid.tau);
            }
            if new.fluid.collision != self.plan.fluid.collision {
                f.set_collision(new.fluid.collision);
            }
        }
        self.kernel = Kernel::from_points(new.kernel);
        // The pair list follows a new range by itself (it rebuilds for another range).
        self.contact = new.contact();
        let what: Vec<String> = changes
            .iter()
            .map(|c| format!("{} = {}", c.key, c.value))
            .collect();
        self.plan = new;
        what.join(", ")
    }
}

/// Membrane, wall, cell–cell and anchor forces at the current positions (stage 1 of a step).
fn cell_forces(
    c: &mut Cells,
    contact: &ContactParams,
    kernel: Kernel,
    shear: f64,
    size: [usize; 3],
    lap: &mut Lap,
    timers: &mut Option<StageTimes>,
) {
    crate::membrane::batch_forces(&c.model, &c.x, &mut c.f, &mut c.energy);
    lap.add(timers.as_mut().map(|t| &mut t.membrane));
    contact::wall_forces(contact, size[2] as f64, &c.x, &mut c.f);
    if let Some(pairs) = c.pairs.as_mut() {
        // Cell–cell repulsion (only scenes with several cells have a pair list); the
        // imposed shear of one step is the list's reference motion.
        let nv = c.model.n_vertices();
        c.min_distance = if contact.surface {
            pairs.surface_forces(contact, &c.rings, &c.x, shear, &mut c.f)
        } else {
            pairs.forces(contact, nv, &c.x, shear, &mut c.f)
        };
    }
    if c.wall_cells > 0 {
        let start = (c.n_cells - c.wall_cells) * c.model.n_vertices();
        contact::anchor_forces(c.wall_spring, &c.x[start..], &c.anchors, &mut c.f[start..]);
        c.measure_anchor_load(kernel, size);
    }
    lap.add(timers.as_mut().map(|t| &mut t.contact));
}

/// Explicit Euler advection of the vertices (stage 6); wall-layer anchors move with their
/// wall: bottom −U, top +U per step.
fn advect(c: &mut Cells, wall_speed: f64, size: [usize; 3]) {
    c.x.par_iter_mut()
        .zip(c.u.par_iter())
        .with_min_len(8192)
        .for_each(|(x, u)| {
            x[0] += u[0];
            x[1] += u[1];
            x[2] += u[2];
        });
    let half = size[2] as f64 / 2.0;
    for a in c.anchors.iter_mut() {
        a[0] += if a[2] < half { -wall_speed } else { wall_speed };
    }
}

/// A stopwatch that is free when timing is off.
struct Lap(Option<Instant>);

impl Lap {
    fn new(on: bool) -> Lap {
        Lap(on.then(Instant::now))
    }
    /// Adds the time since the last lap to `slot` (milliseconds).
    fn add(&mut self, slot: Option<&mut f64>) {
        if let (Some(t0), Some(slot)) = (self.0, slot) {
            let now = Instant::now();
            *slot += (now - t0).as_secs_f64() * 1e3;
            self.0 = Some(now);
        }
    }
}
