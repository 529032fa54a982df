//! `rheoscope bench step` and `bench membrane`: time per step split by stage for a preset, and
//! the membrane forces of a heavy load beside a fluid step on the paper's box.

use std::time::Instant;

pub mod ranks;

use serde::Serialize;

use crate::contact::PairList;
use crate::coupling::Kernel;
use crate::membrane::mesh::SplitMix64;
use crate::membrane::{geometry, CellModel};
use crate::preset::{CellsPlan, Override, Plan};
use crate::scene::cells::{membrane_params, reference_mesh};
use crate::scene::{Cells, StageTimes, World};

/// The report of `bench step`.
#[derive(Clone, Debug, Serialize)]
pub struct StepBenchReport {
    /// Preset timed.
    pub preset: String,
    /// Box.
    pub size: [usize; 3],
    /// Cells.
    pub cells: usize,
    /// Vertices in all.
    pub vertices: usize,
    /// How the cells were placed for the timing.
    pub placement: String,
    /// The preset's kernel (phi2, phi3, phi4): the one the top-level figures are for.
    pub kernel: String,
    /// Threads of the timed run.
    pub threads: usize,
    /// Lattice updates per second (millions), all threads, whole step.
    pub mlups: f64,
    /// The same with one thread.
    pub mlups_1t: f64,
    /// Milliseconds per whole step, all threads.
    pub ms_per_step: f64,
    /// Milliseconds per step by stage, all threads.
    pub stages: StageTimes,
    /// Milliseconds per fluid-only step on the same box, all threads.
    pub fluid_only_ms_per_step: f64,
    /// The two fluid-only timings (before and after the cell runs) whose mean is used.
    pub fluid_only_ms_per_step_runs: [f64; 2],
    /// `ms_per_step / fluid_only_ms_per_step`.
    pub ratio_to_fluid_only: f64,
    /// The same, all threads, for each kernel.
    pub by_kernel: Vec<KernelTiming>,
    /// Steps timed.
    pub steps: usize,
    /// The whole step against the machine's memory bandwidth (the fluid's bytes per update).
    #[serde(flatten)]
    pub roofline: Roofline,
}

/// A timed rate against the memory-bandwidth limit, as `bench lbm` reports it: the in-place
/// bandwidth of a lattice of the box's size measured in the same process, divided by the bytes
/// a lattice update must move, is the rate no implementation can beat.
#[derive(Clone, Debug, Serialize)]
pub struct Roofline {
    /// Process CPU time / wall time over the timed steps (the cores the threads really got).
    pub effective_cores: f64,
    /// Bytes per lattice update the limit is computed with.
    pub bytes_per_update: f64,
    /// Bandwidth of the fluid kernel's own access pattern, all threads, GB/s.
    pub bandwidth_gbs: f64,
    /// The best access pattern of the probe (`bench lbm` lists them), all threads, GB/s.
    pub bandwidth_best_gbs: f64,
    /// best bandwidth / bytes per update, million updates per second.
    pub limit_mlups: f64,
    /// The timed MLUPS / limit_mlups.
    pub fraction_of_limit: f64,
}

impl Roofline {
    /// The roofline of `mlups` on a box of `size` in `precision` with `bytes_per_update`,
    /// measuring the bandwidth now in the current pool; `cores` as measured by the caller.
    fn measure(
        size: [usize; 3],
        precision: crate::fluid::Precision,
        bytes_per_update: f64,
        mlups: f64,
        cores: f64,
    ) -> Roofline {
        let (bw, best) = crate::fluid::bench::bandwidth_gbs(size, precision, 5);
        let limit = best * 1e3 / bytes_per_update;
        Roofline {
            effective_cores: cores,
            bytes_per_update,
            bandwidth_gbs: bw,
            bandwidth_best_gbs: best,
            limit_mlups: limit,
            fraction_of_limit: mlups / limit,
        }
    }
}

/// One kernel's line of `bench step`.
#[derive(Clone, Debug, Serialize)]
pub struct KernelTiming {
    /// phi2, phi3 or phi4.
    pub kernel: String,
    /// Milliseconds per whole step, all threads.
    pub ms_per_step: f64,
    /// `ms_per_step / fluid_only_ms_per_step`.
    pub ratio_to_fluid_only: f64,
    /// Milliseconds per step by stage, all threads.
    pub stages: StageTimes,
    /// Rebuilds of the contact pair list during the timed steps (its cost is in `contact`).
    pub pair_rebuilds: u64,
    /// Pairs in the contact list after them (each counted from both sides).
    pub pairs: usize,
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("rayon pool")
}

/// The cells of a suspension plan on a lattice, for timing only: flat cells (normal along z) on
/// a hexagonal grid in layers filling the free part of the box, in a shuffled order (the packer
/// too leaves neighbouring cells far apart in memory), and the wall layers the packer would
/// build. Packing the paper's boxes takes minutes; a step's cost depends on the numbers of cells
/// and vertices, and on positions only through the contact pairs (here every cell is within
/// about one spacing of its neighbours, as in a dense suspension). None if the lattice cannot
/// hold the cells.
pub fn lattice_cells(c: &CellsPlan, size: [usize; 3], seed: u64, range: f64) -> Option<Cells> {
    let reference = reference_mesh(c);
    let nv = reference.positions.len();
    let ell = geometry::inertia_ellipsoid(&reference.positions, &reference.triangles);
    let (radius_xy, half_t, _) = crate::scene::placement::extent(&reference.positions);
    let (lx, ly, lz) = (size[0] as f64, size[1] as f64, size[2] as f64);
    let n_free = crate::scene::placement::cell_count(c, size, ell.volume);
    // Wall layers as the packer builds them: a square grid `gap` off each wall.
    let gap = range + 0.5;
    let mut centres = Vec::new();
    let mut walls = Vec::new();
    let layer_top = if c.wall_layer {
        let pitch = 2.0 * radius_xy + 1.0;
        let (wx, wy) = ((lx / pitch).floor().max(1.0), (ly / pitch).floor().max(1.0));
        for z in [half_t + gap, lz - half_t - gap] {
            for j in 0..wy as usize {
                for i in 0..wx as usize {
                    walls.push([(i as f64 + 0.5) * lx / wx, (j as f64 + 0.5) * ly / wy, z]);
                }
            }
        }
        2.0 * half_t + gap
    } else {
        0.0
    };
    // Free cells: hexagonal layers (an even number of rows, so the grid is periodic).
    let d = 2.0 * radius_xy + 0.5;
    let per_row = (lx / d).floor() as usize;
    let rows = 2 * ((ly / (d * 0.75f64.sqrt())).floor() as usize / 2);
    let per_layer = per_row * rows;
    if per_layer == 0 {
        return None;
    }
    let layers = n_free.div_ceil(per_layer);
    let (zlo, zhi) = (layer_top + range + half_t, lz - layer_top - range - half_t);
    let dz = if layers > 1 {
        (zhi - zlo) / (layers - 1) as f64
    } else {
        0.0
    };
    if zhi < zlo || (layers > 1 && dz < 2.0 * half_t + 0.3) {
        return None;
    }
    let (sx, sy) = (lx / per_row as f64, ly / rows as f64);
    for l in 0..layers {
        for r in 0..rows {
            for i in 0..per_row {
                let x = (i as f64 + 0.25 + 0.5 * (r % 2) as f64) * sx;
                let z = if layers > 1 {
                    zlo + l as f64 * dz
                } else {
                    lz / 2.0
                };
                centres.push([x, (r as f64 + 0.5) * sy, z]);
            }
        }
    }
    centres.truncate(n_free);
    let mut rng = SplitMix64(seed);
    for i in (1..centres.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        centres.swap(i, j);
    }
    let n_cells = centres.len() + walls.len();
    let mut x = Vec::with_capacity(n_cells * nv);
    for p in centres.iter().chain(&walls) {
        x.extend(
            reference
                .positions
                .iter()
                .map(|q| [p[0] + q[0], p[1] + q[1], p[2] + q[2]]),
        );
    }
    let anchors = x[centres.len() * nv..].to_vec();
    let nvt = x.len();
    let rings = crate::contact::surface::Rings::new(&reference.positions, &reference.triangles);
    Some(Cells {
        model: CellModel::new(&reference, membrane_params(c)),
        n_cells,
        wall_cells: walls.len(),
        f: vec![[0.0; 3]; nvt],
        u: vec![[0.0; 3]; nvt],
        energy: vec![0.0; n_cells],
        x,
        rest_semi_axes: ell.semi_axes,
        rest_volume: ell.volume,
        rest_area: geometry::area(&reference.positions, &reference.triangles),
        reference,
        anchors,
        wall_spring: c.wall_spring,
        anchor_load: Default::default(),
        rings,
        pairs: (n_cells > 1).then(|| PairList::new(size, range)),
        placement: None,
        min_distance: f64::INFINITY,
    })
}

/// The contact pair list's (rebuilds, pairs) so far.
fn pair_stats(world: &World) -> (u64, usize) {
    let p = world.cells.as_ref().and_then(|c| c.pairs.as_ref());
    p.map_or((0, 0), |p| (p.rebuilds, p.len()))
}

/// Times `steps` steps of a world after a short warm-up; returns (ms per step, stage times,
/// contact pair-list rebuilds during the timed steps).
pub(crate) fn time_world(world: &mut World, steps: usize) -> (f64, StageTimes, u64) {
    for _ in 0..3 {
        world.step();
    }
    world.timers = Some(StageTimes::default());
    let r0 = pair_stats(world).0;
    let t0 = Instant::now();
    for _ in 0..steps {
        world.step();
    }
    let ms = t0.elapsed().as_secs_f64() * 1e3 / steps as f64;
    let rebuilds = pair_stats(world).0 - r0;
    let mut st = world.timers.take().unwrap_or_default();
    let n = st.steps.max(1) as f64;
    for v in [
        &mut st.membrane,
        &mut st.contact,
        &mut st.spread,
        &mut st.fluid,
        &mut st.interpolate,
        &mut st.advect,
        &mut st.observe,
        &mut st.exchange,
    ] {
        *v /= n;
    }
    (ms, st, rebuilds)
}

/// Times a preset's step, stage by stage: with all threads for each of φ2, φ3 and φ4, with one
/// thread for the preset's kernel, and the fluid-only step on the same box (timed before and
/// after the cell runs, the mean used, as the machine may be shared).
pub fn step(
    preset: &str,
    overrides: &[Override],
    steps: usize,
    threads: usize,
) -> Result<StepBenchReport, String> {
    let plan = Plan::load(preset, overrides).map_err(|e| e.to_string())?;
    let size = plan
        .box_size
        .ok_or("`bench step` needs a scene with a fluid")?;
    let (mut world, placement) = timing_world(&plan, size)?;
    let cells = world.cells.as_ref().map(|c| c.n_cells).unwrap_or(0);
    let vertices = world.cells.as_ref().map(|c| c.x.len()).unwrap_or(0);
    let mut fluid_plan = plan.clone();
    fluid_plan.flow = crate::preset::FlowSpec::WallSpeed(plan.wall_speed());
    fluid_plan.cells = None;
    let mut wf = World::with_cells(&fluid_plan, None);
    let all = pool(threads);
    let (msf_a, ..) = all.install(|| time_world(&mut wf, steps));
    let (kernels, cores) = crate::fluid::bench::with_cores(|| {
        [2u8, 3, 4].map(|k| {
            world.kernel = Kernel::from_points(k);
            let (ms, stages, rebuilds) = all.install(|| time_world(&mut world, steps));
            (k, ms, stages, rebuilds, pair_stats(&world).1)
        })
    });
    world.kernel = Kernel::from_points(plan.kernel);
    let (ms1, ..) = pool(1).install(|| time_world(&mut world, steps.div_ceil(2).max(1)));
    let (msf_b, ..) = all.install(|| time_world(&mut wf, steps));
    let msf = 0.5 * (msf_a + msf_b);
    let nodes = plan.nodes() as f64;
    let by_kernel: Vec<KernelTiming> = kernels
        .into_iter()
        .map(|(k, ms, stages, pair_rebuilds, pairs)| KernelTiming {
            kernel: format!("phi{k}"),
            ms_per_step: ms,
            ratio_to_fluid_only: ms / msf,
            stages,
            pair_rebuilds,
            pairs,
        })
        .collect();
    let main = by_kernel
        .iter()
        .find(|t| t.kernel == format!("phi{}", plan.kernel))
        .expect("the preset's kernel is one of the three")
        .clone();
    let mlups = nodes / (main.ms_per_step * 1e3);
    let bytes = crate::fluid::Fluid::bytes_per_update_of(plan.fluid.precision);
    let roofline =
        all.install(|| Roofline::measure(size, plan.fluid.precision, bytes, mlups, cores));
    Ok(StepBenchReport {
        preset: plan.name.clone(),
        size,
        cells,
        vertices,
        placement,
        kernel: main.kernel,
        threads,
        roofline,
        mlups,
        mlups_1t: nodes / (ms1 * 1e3),
        ms_per_step: main.ms_per_step,
        stages: main.stages,
        fluid_only_ms_per_step: msf,
        fluid_only_ms_per_step_runs: [msf_a, msf_b],
        ratio_to_fluid_only: main.ratio_to_fluid_only,
        by_kernel,
        steps,
    })
}

/// The world `bench step` and `bench ibm` time: a suspension on the timing lattice (packing the
/// paper's boxes takes minutes), anything else as a run builds it; with a line saying which.
pub(crate) fn timing_world(plan: &Plan, size: [usize; 3]) -> Result<(World, String), String> {
    let suspension = plan.cells.as_ref().is_some_and(|c| {
        c.wall_layer || !matches!(c.population, crate::preset::Population::Count(1))
    });
    let lattice = match (&plan.cells, suspension) {
        (Some(c), true) => lattice_cells(c, size, plan.seed, plan.contact_range),
        _ => None,
    };
    let placement = match (suspension, lattice.is_some()) {
        (false, _) => "one cell at the centre, as in a run".to_string(),
        (true, true) => "suspension on a lattice for timing (flat cells in hexagonal layers, shuffled order); a run packs them instead, which takes minutes".to_string(),
        (true, false) => "suspension packed as in a run (it does not fit the timing lattice)".to_string(),
    };
    let world = match lattice {
        Some(c) => World::with_cells(plan, Some(c)),
        None => World::new(plan).map_err(|e| e.to_string())?,
    };
    Ok((world, placement))
}

/// The report of `bench ibm`.
#[derive(Clone, Debug, Serialize)]
pub struct IbmBenchReport {
    /// Preset whose cells are timed.
    pub preset: String,
    /// Box.
    pub size: [usize; 3],
    /// Vertices in all.
    pub vertices: usize,
    /// How the cells were placed for the timing.
    pub placement: String,
    /// The preset's kernel: the one the top-level figures are for.
    pub kernel: String,
    /// Threads of the timed run.
    pub threads: usize,
    /// Lattice nodes per second (millions) through spreading, velocity and interpolation, all threads.
    pub mlups: f64,
    /// The same with one thread.
    pub mlups_1t: f64,
    /// Spreading + velocity + interpolation, ms per step, all threads, preset's kernel.
    pub ms_per_step: f64,
    /// Each kernel, all threads.
    pub by_kernel: Vec<IbmTiming>,
    /// Repetitions timed.
    pub steps: usize,
    /// Against the bandwidth limit: per node, spreading writes the force (3 values) and the
    /// velocity reads the 19 populations and the force.
    #[serde(flatten)]
    pub roofline: Roofline,
}

/// One kernel's line of `bench ibm`.
#[derive(Clone, Debug, Serialize)]
pub struct IbmTiming {
    /// phi2, phi3 or phi4.
    pub kernel: String,
    /// Binning the vertices into slabs and spreading their forces, ms.
    pub spread_ms: f64,
    /// Interpolation (the gather from the lattice velocity), ms.
    pub interpolate_ms: f64,
    /// The lattice velocity: what it adds to the fluid step that takes it, ms (median over
    /// alternated pairs of steps with and without it).
    pub velocity_ms: f64,
    /// Vertices spread and interpolated per second (millions), all threads.
    pub mvertices_per_s: f64,
}

/// Times the immersed-boundary stages alone on a preset's cells: spreading, interpolation, and
/// the lattice velocity inside interpolation, for φ2, φ3 and φ4 with all threads, and the
/// preset's kernel with one thread. The forces are those of the first two steps.
pub fn ibm(
    preset: &str,
    overrides: &[Override],
    steps: usize,
    threads: usize,
) -> Result<IbmBenchReport, String> {
    let plan = Plan::load(preset, overrides).map_err(|e| e.to_string())?;
    let size = plan
        .box_size
        .ok_or("`bench ibm` needs a scene with a fluid")?;
    if plan.cells.is_none() {
        return Err(format!(
            "`bench ibm` needs cells; preset {} has none",
            plan.name
        ));
    }
    let (mut world, placement) = timing_world(&plan, size)?;
    let all = pool(threads);
    all.install(|| {
        for _ in 0..2 {
            world.step();
        }
    });
    let World {
        fluid,
        cells,
        coupler,
        ..
    } = &mut world;
    let (fluid, c) = (
        fluid.as_mut().expect("a scene with cells has a fluid"),
        cells.as_mut().expect("checked above"),
    );
    let vertices = c.x.len();
    let mut time = |kernel: Kernel| {
        let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3 / steps as f64;
        let t = Instant::now();
        for _ in 0..steps {
            let ff = fluid
                .force_field_mut()
                .expect("a scene with cells has a force field");
            coupler.spread(kernel, size, &c.x, &c.f, &mut ff.fx, &mut ff.fy, &mut ff.fz);
        }
        let spread = ms(t);
        // The fluid step with the velocity and without it, two steps (an even and an odd one)
        // of each in turn, so that both see the same machine; the velocity's cost is the
        // median of the pairs' differences (a shared machine's swings move whole pairs, not
        // the difference within one).
        let nodes = fluid.nodes();
        let mut diffs: Vec<f64> = (0..steps.div_ceil(2))
            .map(|_| {
                let t = Instant::now();
                fluid.step();
                fluid.step();
                let plain = t.elapsed().as_secs_f64();
                let t = Instant::now();
                for _ in 0..2 {
                    let (rows, u) = coupler.velocity_out(nodes);
                    fluid.step_with_velocity(rows, u);
                }
                (t.elapsed().as_secs_f64() - plain) * 1e3 / 2.0
            })
            .collect();
        diffs.sort_by(f64::total_cmp);
        let velocity = diffs.get(diffs.len() / 2).map_or(0.0, |d| d.max(0.0));
        let t = Instant::now();
        for _ in 0..steps {
            coupler.interpolate(kernel, size, &c.x, &mut c.u);
        }
        (spread, ms(t), velocity)
    };
    let (by_kernel, cores) = crate::fluid::bench::with_cores(|| {
        [2u8, 3, 4].map(|k| {
            let (spread, interp, velocity) = all.install(|| time(Kernel::from_points(k)));
            IbmTiming {
                kernel: format!("phi{k}"),
                spread_ms: spread,
                interpolate_ms: interp,
                velocity_ms: velocity,
                mvertices_per_s: vertices as f64 / ((spread + interp) * 1e3),
            }
        })
    });
    let (s1, i1, v1) = pool(1).install(|| time(Kernel::from_points(plan.kernel)));
    let main = by_kernel
        .iter()
        .find(|t| t.kernel == format!("phi{}", plan.kernel))
        .expect("the preset's kernel is one of the three");
    let ms = main.spread_ms + main.velocity_ms + main.interpolate_ms;
    let nodes = plan.nodes() as f64;
    let mlups = nodes / (ms * 1e3);
    // Per node: the spreading writes 3 force values; the velocity reads 19 populations and the
    // 3 force values (populations in the fluid's precision, force in f64). Taken inside the
    // sweep it still reads them mostly from memory (README, Performance); the u it writes is
    // not counted.
    let population = crate::fluid::Fluid::bytes_per_update_of(plan.fluid.precision) / 38.0;
    let bytes = 19.0 * population + 6.0 * 8.0;
    let roofline =
        all.install(|| Roofline::measure(size, plan.fluid.precision, bytes, mlups, cores));
    Ok(IbmBenchReport {
        preset: plan.name.clone(),
        size,
        vertices,
        placement,
        kernel: main.kernel.clone(),
        threads,
        mlups,
        mlups_1t: nodes / ((s1 + v1 + i1) * 1e3),
        ms_per_step: ms,
        by_kernel: by_kernel.to_vec(),
        steps,
        roofline,
    })
}

/// The report of `bench membrane`.
#[derive(Clone, Debug, Serialize)]
pub struct MembraneVsFluid {
    /// The membrane timings.
    pub membrane: crate::membrane::MembraneBenchReport,
    /// A BGK fluid step on the same box as the paper (100×100×160), all threads, ms (median of
    /// `bench lbm`'s timing).
    pub fluid_ms_per_step: f64,
    /// Fluid MLUPS of that step.
    pub fluid_mlups: f64,
    /// membrane ms / fluid ms, all threads (goal: ≤ 1): the median of `pair_ratios`.
    pub ratio: f64,
    /// The ratio of one membrane evaluation to the fluid step right after it, for each of the
    /// [`PAIRS`] alternations in one pool: both see the same state of a shared machine, which
    /// medians timed seconds apart do not.
    pub pair_ratios: Vec<f64>,
    /// Median membrane ms of the alternations.
    pub pair_membrane_ms: f64,
    /// Median fluid ms of the alternations.
    pub pair_fluid_ms: f64,
}

/// Alternations of one membrane evaluation and one fluid step in `bench membrane`.
pub const PAIRS: usize = 11;

/// Membrane forces of `cells` cells (the paper's heaviest load: 917 × 812 vertices) against one
/// fluid step on the paper's box, measured in the same run: each alone (`bench_membrane`,
/// `bench_lbm`), then alternated [`PAIRS`] times in one pool of `threads` threads.
pub fn membrane(
    cells: usize,
    mesh_frequency: usize,
    threads: usize,
    reps: usize,
) -> MembraneVsFluid {
    let mut load = crate::membrane::bench::Load::new(cells, mesh_frequency);
    let membrane = crate::membrane::bench::bench_membrane_on(&mut load, threads, reps);
    let params = crate::fluid::FluidParams::default();
    let size = [100, 100, 160];
    let f = crate::fluid::bench::bench_lbm(size, threads, &params, 10, 3);
    let fluid_ms = (size[0] * size[1] * size[2]) as f64 / (f.mlups * 1e3);
    let mut fluid = crate::fluid::Fluid::new(
        size,
        &params,
        0.05,
        false,
        crate::fluid::InitialFlow::Couette,
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .expect("cannot build a rayon thread pool for the benchmark");
    let pairs: Vec<(f64, f64)> = pool.install(|| {
        load.eval_ms();
        fluid.step();
        (0..PAIRS)
            .map(|_| {
                let (m, _) = load.eval_ms();
                let t0 = Instant::now();
                fluid.step();
                (m, t0.elapsed().as_secs_f64() * 1e3)
            })
            .collect()
    });
    let ratios: Vec<f64> = pairs.iter().map(|&(m, f)| m / f).collect();
    let ms: Vec<f64> = pairs.iter().map(|p| p.0).collect();
    let fs: Vec<f64> = pairs.iter().map(|p| p.1).collect();
    MembraneVsFluid {
        ratio: crate::fluid::bench::median(&ratios),
        pair_ratios: ratios,
        pair_membrane_ms: crate::fluid::bench::median(&ms),
        pair_fluid_ms: crate::fluid::bench::median(&fs),
        membrane,
        fluid_ms_per_step: fluid_ms,
        fluid_mlups: f.mlups,
    }
}

impl std::fmt::Display for MembraneVsFluid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = self;
        let m = &r.membrane;
        writeln!(
            f,
            "membrane forces of {} cells x {} vertices (Skalak + bending + area + volume)",
            m.cells, m.vertices_per_cell
        )?;
        writeln!(
            f,
            "  1 thread : {:8.2} ms per evaluation, {:.3e} vertex forces/s",
            m.ms_per_eval_1t, m.vertex_forces_per_s_1t
        )?;
        writeln!(
            f,
            "  {} threads: {:8.2} ms per evaluation, {:.3e} vertex forces/s",
            m.threads, m.ms_per_eval, m.vertex_forces_per_s
        )?;
        let t = &m.terms_us_per_cell;
        writeln!(
            f,"  us per cell, 1 thread: batch {:.2}; one cell alone {:.2} = Skalak {:.2}, bending {:.2}, area+volume {:.2} each alone", m.us_per_cell_1t, t.all, t.skalak, t.bending, t.area_volume)?;
        writeln!(
            f,
            "  fluid step on 100x100x160, same run: {:.2} ms ({:.1} MLUPS); membrane / fluid from the two medians {:.2}",
            r.fluid_ms_per_step, r.fluid_mlups, m.ms_per_eval / r.fluid_ms_per_step
        )?;
        let (lo, hi) = r
            .pair_ratios
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        writeln!(
            f,
            "  alternated {} times ({} threads): membrane {:.2} ms, fluid step {:.2} ms (medians)",
            r.pair_ratios.len(),
            m.threads,
            r.pair_membrane_ms,
            r.pair_fluid_ms
        )?;
        writeln!(
            f,
            "  membrane / fluid = {:.2} (median of the pairs, range {:.2}-{:.2}; goal <= 1)",
            r.ratio, lo, hi
        )?;
        Ok(())
    }
}

impl std::fmt::Display for StepBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = self;
        writeln!(
            f,
            "{}: box {:?}, {} cells ({} vertices), {} threads, {} steps per figure",
            r.preset, r.size, r.cells, r.vertices, r.threads, r.steps
        )?;
        writeln!(f, "  cells: {}", r.placement)?;
        writeln!(
            f,
            "  fluid-only step {:.3} ms (runs before and after: {:.3}, {:.3})",
            r.fluid_only_ms_per_step,
            r.fluid_only_ms_per_step_runs[0],
            r.fluid_only_ms_per_step_runs[1]
        )?;
        writeln!(
            f,
            "  {:>6} {:>9} {:>7} | ms per stage: {:>9} {:>8} {:>8} {:>8} {:>8} {:>8}",
            "kernel",
            "ms/step",
            "ratio",
            "membrane",
            "contact",
            "spread",
            "fluid",
            "interp",
            "advect"
        )?;
        for k in &r.by_kernel {
            let s = &k.stages;
            writeln!(
                f,
                "  {:>6} {:>9.2} {:>7.2} | {:>23.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2}",
                k.kernel,
                k.ms_per_step,
                k.ratio_to_fluid_only,
                s.membrane,
                s.contact,
                s.spread,
                s.fluid,
                s.interpolate,
                s.advect
            )?;
        }
        if let Some(k) = r.by_kernel.first().filter(|_| r.cells > 1) {
            let rebuilds: u64 = r.by_kernel.iter().map(|k| k.pair_rebuilds).sum();
            writeln!(
                f,
                "  contact: pair list rebuilt {rebuilds} times in {} steps, {} pairs listed",
                3 * r.steps,
                k.pairs
            )?;
        }
        let rf = &r.roofline;
        writeln!(
            f,"  {}: {:.1} MLUPS, {:.1} with 1 thread; the fluid's limit {:.1} MLUPS ({:.0} B per update at {:.1} GB/s), {:.0}% of it; effective cores {:.2}", r.kernel, r.mlups, r.mlups_1t, rf.limit_mlups, rf.bytes_per_update, rf.bandwidth_best_gbs, 100.0 * rf.fraction_of_limit, rf.effective_cores)?;
        Ok(())
    }
}

impl std::fmt::Display for IbmBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = self;
        writeln!(
            f,
            "{}: box {:?}, {} vertices, {} threads, {} repetitions per figure",
            r.preset, r.size, r.vertices, r.threads, r.steps
        )?;
        writeln!(f, "  cells: {}", r.placement)?;
        writeln!(
            f,
            "  {:>6} {:>10} {:>16} {:>12} {:>16}",
            "kernel", "spread ms", "u(x) in step ms", "interp ms", "Mvertices/s"
        )?;
        for k in &r.by_kernel {
            writeln!(
                f,
                "  {:>6} {:>10.2} {:>16.2} {:>12.2} {:>16.1}",
                k.kernel, k.spread_ms, k.velocity_ms, k.interpolate_ms, k.mvertices_per_s
            )?;
        }
        let rf = &r.roofline;
        writeln!(
            f,"  {}: {:.1} MLUPS through spreading, velocity and interpolation, {:.1} with 1 thread; limit {:.1} MLUPS ({:.0} B per node at {:.1} GB/s), {:.0}% of it; effective cores {:.2}", r.kernel, r.mlups, r.mlups_1t, rf.limit_mlups, rf.bytes_per_update, rf.bandwidth_best_gbs, 100.0 * rf.fraction_of_limit, rf.effective_cores)?;
        Ok(())
    }
}
