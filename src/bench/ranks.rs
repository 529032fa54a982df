//! `bench step` under `mpirun`: a preset's whole step spread over the ranks, by stage, with
//! the exchanges' share of the step and the bytes each rank exchanges per step.

use serde::Serialize;

use crate::decomp::{Decomp, Grid};
use crate::preset::{Override, Plan};
use crate::scene::{part::Part, StageTimes};

/// The report of `bench step` over several ranks (rank 0's timings).
#[derive(Clone, Debug, Serialize)]
pub struct RanksBenchReport {
    /// The preset.
    pub preset: String,
    /// Box.
    pub size: [usize; 3],
    /// Cells and vertices in all (every rank holds them all).
    pub cells: usize,
    /// Vertices in all.
    pub vertices: usize,
    /// How the cells were placed for the timing.
    pub placement: String,
    /// Ranks.
    pub ranks: usize,
    /// The rank grid, PXxPY.
    pub grid: String,
    /// Rayon threads of each rank.
    pub threads_per_rank: usize,
    /// Cores the ranks' threads ask for (ranks × threads per rank).
    pub effective_cores: usize,
    /// The whole step, ms.
    pub ms_per_step: f64,
    /// Per stage, ms per step; `exchange` is the padding's refresh and the velocities' share.
    pub stages: StageTimes,
    /// The exchanges' part of the step.
    pub exchange_share: f64,
    /// Bytes one rank sends per step, by stage.
    pub bytes_per_step: Exchanged,
    /// Steps timed.
    pub steps: usize,
}

/// What one rank sends per step, bytes (it receives as much, but for the velocities: the
/// others' shares).
#[derive(Clone, Debug, Serialize)]
pub struct Exchanged {
    /// The populations of the padding (19 per node, 8 B).
    pub padding: f64,
    /// The velocities of the vertices it serves (24 B each; about 1/P of them).
    pub velocities: f64,
    /// Its block to rank 0's view (22 values per node), once per 50 steps: per step.
    pub view: f64,
}

impl Exchanged {
    /// The bytes of rank 0's block on `decomp` with `vertices` vertices shared evenly.
    pub fn of(d: &Decomp, vertices: usize) -> Exchanged {
        let [lx, ly, nz] = d.local_size();
        let [bx, by] = d.block;
        let [hx, hy] = d.pad;
        let rows_x = if d.grid.py > 1 { by } else { ly };
        let nodes = 2 * hx * rows_x * nz + 2 * hy * lx * nz;
        let ranks = d.grid.ranks() as f64;
        Exchanged {
            padding: (nodes * 19 * 8) as f64,
            velocities: 24.0 * vertices as f64 / ranks,
            view: (bx * by * nz * 22 * 8) as f64 / 50.0,
        }
    }
}

/// Times `steps` steps of the preset's world (the timing lattice for suspensions, as `bench
/// step`) over the ranks of this run; None on ranks other than 0, which follow.
pub fn step(
    preset: &str,
    overrides: &[Override],
    steps: usize,
    grid: Option<Grid>,
) -> Result<Option<RanksBenchReport>, String> {
    let plan = Plan::load(preset, overrides).map_err(|e| e.to_string())?;
    let size = plan
        .box_size
        .ok_or("`bench step` needs a scene with a fluid")?;
    let (mut world, placement) = super::timing_world(&plan, size)?;
    let comm = crate::decomp::comm::take().ok_or("`bench step` over ranks needs mpirun")?;
    let (ranks, rank) = (comm.size(), comm.rank());
    Part::attach(&mut world, comm, grid)?;
    if rank != 0 {
        world.serve();
        return Ok(None);
    }
    let grid = world.part.as_ref().map(|p| p.grid()).expect("attached");
    let cells = world.cells.as_ref().map_or(0, |c| c.n_cells);
    let vertices = world.cells.as_ref().map_or(0, |c| c.x.len());
    let (ms, stages, _) = super::time_world(&mut world, steps);
    let threads = rayon::current_num_threads();
    Ok(Some(RanksBenchReport {
        preset: plan.name.clone(),
        size,
        cells,
        vertices,
        placement,
        ranks,
        grid: format!("{}x{}", grid.px, grid.py),
        threads_per_rank: threads,
        effective_cores: ranks * threads,
        ms_per_step: ms,
        exchange_share: stages.exchange / ms,
        stages,
        bytes_per_step: Exchanged::of(&Decomp::new(size, grid, 0), vertices),
        steps,
    }))
}

impl std::fmt::Display for RanksBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = self;
        let s = &r.stages;
        let mb = |b: f64| b / 1e6;
        writeln!(
            f,
            "{}: box {:?}, {} cells ({} vertices) on {} ranks ({}) x {} threads, {} steps",
            r.preset, r.size, r.cells, r.vertices, r.ranks, r.grid, r.threads_per_rank, r.steps
        )?;
        writeln!(f, "  cells: {}", r.placement)?;
        writeln!(
            f,
            "  {:.2} ms per step | membrane {:.2}, contact {:.2}, spread {:.2}, fluid {:.2}, interp {:.2}, advect {:.2}, exchange {:.2} ({:.1} %)",
            r.ms_per_step,
            s.membrane,
            s.contact,
            s.spread,
            s.fluid,
            s.interpolate,
            s.advect,
            s.exchange,
            100.0 * r.exchange_share
        )?;
        let b = &r.bytes_per_step;
        writeln!(
            f,
            "  sent per rank and step: padding {:.2} MB, velocities {:.2} MB, view {:.2} MB (its block every 50 steps)",
            mb(b.padding),
            mb(b.velocities),
            mb(b.view)
        )
    }
}
