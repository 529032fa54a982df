//! The cost estimate: a calibration of `World::step` on a cut-down world of the plan.

use std::fmt::{self, Write as _};
use std::time::Instant;

use super::CellGeometry;
use crate::preset::{FlowSpec, Plan};
use crate::scene::{Cells, StageTimes, World};

/// The cost of a run, from a calibration timed on this machine just now: `World::step` on a
/// cut-down world of the plan (see `CutWorld`) for about half a second, each stage's mean time
/// scaled by nodes or by vertices.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Estimate {
    /// Estimated milliseconds per step.
    pub ms_per_step: f64,
    /// The lowest and highest of the same figure over the calibration's three thirds.
    pub ms_per_step_range: [f64; 2],
    /// Membrane forces, ms per step.
    pub membrane_ms: f64,
    /// Wall repulsion, cell–cell contact and wall-layer anchors, ms per step.
    pub contact_ms: f64,
    /// Spreading forces to the lattice (clearing the last spread included), ms per step.
    pub spread_ms: f64,
    /// Collide and stream, ms per step.
    pub fluid_ms: f64,
    /// Interpolating velocities to the vertices and advecting them, ms per step.
    pub interpolate_ms: f64,
    /// Steps of the run.
    pub steps: u64,
    /// Estimated seconds for all steps (stepping only: packing, observables and output apart).
    pub run_seconds: f64,
    /// Relaxation steps the packer is expected to need (a suspension), see `placement_basis`.
    pub placement_steps: Option<u64>,
    /// Estimated seconds of packing for `placement_steps`.
    pub placement_seconds: Option<f64>,
    /// Estimated seconds of packing if growth stalls and the packer runs to its step cap.
    pub placement_seconds_max: Option<f64>,
    /// The box of the cut-down world timed.
    pub calibration_box: [usize; 3],
    /// Seconds the calibration took.
    pub calibration_seconds: f64,
    /// Threads of the pool the calibration ran in (the run's).
    pub threads: usize,
    /// Whether the plan has cells (the report then lists the cell stages).
    #[serde(skip)]
    pub has_cells: bool,
}

impl Estimate {
    /// Times the calibration for a plan with a fluid (None: a stretching scene, or cells too
    /// large for any box, which the fit check refuses).
    pub fn calibrate(plan: &Plan) -> Option<Estimate> {
        let b = plan.box_size?;
        let started = Instant::now();
        let cut = CutWorld::of(plan, b)?;
        let CutWorld {
            mut world,
            scale,
            model_ms,
            geometry,
        } = cut;
        let cal = world.plan.box_size.expect("a cut-down world has a box");
        let fluid_scale = plan.nodes() as f64 / world.plan.nodes() as f64;
        // Stage times summed: membrane, contact, spread, fluid, interpolate + advect.
        let sums = |t: &StageTimes| {
            [
                t.membrane,
                t.contact,
                t.spread,
                t.fluid,
                t.interpolate + t.advect,
            ]
        };
        let mut pass_ms = Vec::new();
        let mut t = [0.0f64; 5];
        let mut n = 0usize;
        let loop_start = Instant::now();
        // One warm-up step, then pairs of steps (even and odd steps of the in-place pattern
        // differ) for about 0.6 s, at least 4 steps.
        while n < 5 || n.is_multiple_of(2) || loop_start.elapsed().as_secs_f64() < 0.6 && n < 4001 {
            world.timers = Some(StageTimes::default());
            world.step();
            let d = sums(&world.timers.take().unwrap_or_default());
            if n >= 1 {
                for i in 0..5 {
                    t[i] += d[i];
                }
                pass_ms.push((d[0] + d[1] + d[2] + d[4]) * scale + d[3] * fluid_scale);
            }
            n += 1;
        }
        let per = |i: usize| t[i] / (n - 1) as f64;
        let fluid_ms = per(3) * fluid_scale;
        // The spread of the three thirds of the calibration: how steady the machine was.
        let third = pass_ms.len() / 3;
        let blocks: Vec<f64> = pass_ms
            .chunks(third.max(1))
            .take(3)
            .map(|c| c.iter().sum::<f64>() / c.len() as f64)
            .collect();
        let ms_per_step_range = [
            blocks.iter().copied().fold(f64::INFINITY, f64::min),
            blocks.iter().copied().fold(0.0, f64::max),
        ];
        let (membrane_ms, contact_ms, spread_ms, interpolate_ms) = (
            per(0) * scale,
            per(1) * scale,
            per(2) * scale,
            per(4) * scale,
        );
        let (mut placement_steps, mut placement_seconds, mut placement_seconds_max) =
            (None, None, None);
        if let Some(g) = geometry.as_ref().filter(|g| g.cells() > 1) {
            // Packing (scene::placement): growth from half size by `growth_per_step` radius per
            // relaxation step while cells touch (five times faster while none does), then
            // `final_steps` at full size; each step evaluates the free cells' membrane forces
            // with a rebuilt model, and contact at 1.5 times the range (about 1.5³ times the
            // pairs: counted as twice the contact time).
            let pp = crate::scene::placement::PackParams::default();
            let steps = (0.5 * g.bound / pp.growth_per_step).ceil() as u64 + pp.final_steps;
            let free = g.free_cells as f64 / g.cells() as f64;
            let per_step_ms = membrane_ms * free + 2.0 * contact_ms + model_ms;
            placement_steps = Some(steps);
            placement_seconds = Some(steps as f64 * per_step_ms / 1e3);
            placement_seconds_max = Some(pp.max_steps as f64 * per_step_ms / 1e3);
        }
        let ms_per_step = membrane_ms + contact_ms + spread_ms + fluid_ms + interpolate_ms;
        let steps = plan.total_steps();
        Some(Estimate {
            ms_per_step,
            ms_per_step_range,
            membrane_ms,
            contact_ms,
            spread_ms,
            fluid_ms,
            interpolate_ms,
            steps,
            run_seconds: ms_per_step * steps as f64 / 1e3,
            placement_steps,
            placement_seconds,
            placement_seconds_max,
            calibration_box: cal,
            calibration_seconds: started.elapsed().as_secs_f64(),
            threads: rayon::current_num_threads(),
            has_cells: plan.cells.is_some(),
        })
    }
}

/// The lines `rheoscope check` prints.
impl fmt::Display for Estimate {
    fn fmt(&self, s: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            s,
            "cost (calibrated just now on this machine, {} threads, {:.2} s; scales with the machine's load):",
            self.threads, self.calibration_seconds
        )?;
        let mut stages = format!("membrane {:.3}", self.membrane_ms);
        if self.placement_steps.is_some() {
            let _ = write!(stages, ", contact {:.3}", self.contact_ms);
        }
        if self.has_cells {
            let _ = write!(stages, ", spread {:.3}", self.spread_ms);
        }
        let _ = write!(stages, ", fluid {:.3}", self.fluid_ms);
        if self.has_cells {
            let _ = write!(stages, ", interpolate+advect {:.3}", self.interpolate_ms);
        }
        if !self.has_cells {
            stages = format!("fluid {:.3}", self.fluid_ms);
        }
        writeln!(
            s,
            "  ms per step   {:.3} (thirds of the calibration: {:.3} to {:.3}; {stages}; fluid timed on {}x{}x{})",
            self.ms_per_step,
            self.ms_per_step_range[0],
            self.ms_per_step_range[1],
            self.calibration_box[0],
            self.calibration_box[1],
            self.calibration_box[2]
        )?;
        writeln!(
            s,
            "  run           {} steps: {} (stepping only)",
            self.steps,
            duration(self.run_seconds)
        )?;
        if let (Some(n), Some(t), Some(tmax)) = (
            self.placement_steps,
            self.placement_seconds,
            self.placement_seconds_max,
        ) {
            writeln!(
                s,
                "  placement     about {n} relaxation steps: {} (up to {} if growth stalls to the step cap)",
                duration(t),
                duration(tmax)
            )?;
        }
        Ok(())
    }
}

/// Seconds as `12.3 s`, `4.5 min` or `2.1 h`.
fn duration(t: f64) -> String {
    if t < 120.0 {
        format!("{t:.1} s")
    } else if t < 7200.0 {
        format!("{:.1} min", t / 60.0)
    } else {
        format!("{:.1} h", t / 3600.0)
    }
}

/// A small piece of a plan's scene whose `World::step` is timed: a fluid box of at most 64³
/// nodes with up to 8 of its cells, or for a suspension a column of cells at the box's cell
/// density in a box one cell pitch wide (periodic in x and y, so each cell has neighbours).
/// Neighbours in the column sit no farther apart than a cell's thickness plus half the contact
/// range, face to face, so that their vertices are in contact as in a packed suspension (a
/// packed 35 % suspension lists about 5 contact partners per vertex; a column at its density
/// alone would list none).
struct CutWorld {
    world: World,
    /// All vertices of the plan over those of the cut-down world.
    scale: f64,
    /// Milliseconds to build the cell model (the packer rebuilds it every step).
    model_ms: f64,
    /// The plan's cells as the scene builder makes them.
    geometry: Option<CellGeometry>,
}

impl CutWorld {
    fn of(plan: &Plan, b: [usize; 3]) -> Option<CutWorld> {
        let mut cut = plan.clone();
        // The plan's wall speed, whatever the box: the flow must stay as stable as the run's.
        cut.flow = FlowSpec::WallSpeed(plan.wall_speed());
        cut.box_size = Some(b.map(|l| l.min(64)));
        let Some(c) = plan.cells.as_ref() else {
            return Some(CutWorld {
                world: World::try_with_cells(&cut, None).ok()?,
                scale: 0.0,
                model_ms: 0.0,
                geometry: None,
            });
        };
        let g = CellGeometry::of(c, b, plan.seed);
        let mesh = crate::scene::cells::reference_mesh(c);
        let nv = g.vertices_per_cell;
        let lz = b[2].min(64) as f64;
        // Cell centres (body frame flat, as the reference mesh is).
        let (centres, size) = if g.cells() > 1 {
            let pitch = (2.0 * g.bound + plan.contact_range).ceil();
            let vbox = (b[0] * b[1] * b[2]) as f64;
            let dz = (vbox / g.cells() as f64 / (pitch * pitch))
                .min(2.0 * g.half_thickness + 0.5 * plan.contact_range);
            let fit = ((lz - 2.0 * g.half_thickness) / dz).floor().max(1.0) as usize;
            let k = g.cells().min(8).min(fit).max(1);
            let centres: Vec<[f64; 3]> = (0..k)
                .map(|j| {
                    let z = g.half_thickness + 0.5 + (j as f64 + 0.5) * dz;
                    [pitch / 2.0 + 0.37 * j as f64, pitch / 2.0, z.min(lz - 1.0)]
                })
                .collect();
            (centres, [pitch as usize, pitch as usize, lz as usize])
        } else {
            let size = b.map(|l| l.min(64));
            (vec![size.map(|l| l as f64 / 2.0)], size)
        };
        let k = centres.len();
        let wall_cells = if g.cells() > 1 {
            ((k * g.wall_cells) as f64 / g.cells() as f64).round() as usize
        } else {
            0
        };
        // A pitch beyond this many nodes is a cell of radius beyond half of it: no box fits
        // one (the fit check says so), and there is nothing sensible to time.
        const MAX_PITCH: usize = 4096;
        if size.iter().any(|&l| l > MAX_PITCH) {
            return None;
        }
        cut.box_size = Some(size);
        let t_model = Instant::now();
        let mut cells = Cells::unplaced(c, size, k, wall_cells, plan.contact_range);
        let model_ms = t_model.elapsed().as_secs_f64() * 1e3;
        cells.x.clear();
        // Unwrapped, as the scene keeps every cell whole: a vertex wrapped alone across the
        // periodic boundary would stretch its edges across the box and blow the cell up.
        for p in &centres {
            for q in &mesh.positions {
                cells
                    .x
                    .push([p[0] + q[0], p[1] + q[1], (p[2] + q[2]).clamp(0.5, lz - 0.5)]);
            }
        }
        let first_wall = (k - wall_cells) * nv;
        cells.anchors = cells.x[first_wall..].to_vec();
        Some(CutWorld {
            world: World::try_with_cells(&cut, Some(cells)).ok()?,
            scale: g.vertices() as f64 / (k * nv) as f64,
            model_ms,
            geometry: Some(g),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The timed world must be a calm suspension, not a blow-up: vertex speeds stay of the
    /// order of the wall speed (the health check stops a run at 0.4; a cell torn apart by a
    /// wrapped vertex reached hundreds within six steps), and the contact pair list is rebuilt
    /// rarely, as in a real run (a rebuild every step would time the list, not the forces).
    #[test]
    fn the_calibration_world_stays_calm_and_in_contact() {
        for name in ["medium-ht35-s", "medium-ht65-s"] {
            let plan = Plan::load(name, &[]).unwrap();
            let mut w = CutWorld::of(&plan, plan.box_size.unwrap()).unwrap().world;
            for _ in 0..20 {
                w.step();
            }
            let c = w.cells.as_ref().unwrap();
            let umax =
                c.u.iter()
                    .map(|u| u.iter().map(|v| v * v).sum::<f64>().sqrt());
            let umax = umax.fold(0.0, f64::max);
            let bound = 5.0 * plan.wall_speed();
            assert!(umax < bound, "{name}: vertex speed {umax} (bound {bound})");
            let pairs = c.pairs.as_ref().unwrap();
            assert!(
                pairs.rebuilds <= 3,
                "{name}: {} rebuilds in 20 steps",
                pairs.rebuilds
            );
            let per_vertex = pairs.len() as f64 / c.x.len() as f64;
            assert!(
                per_vertex > 2.0,
                "{name}: {per_vertex} contact partners per vertex"
            );
        }
    }
}
