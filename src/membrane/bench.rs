//! Membrane-force benchmark: all membrane forces of many red blood cells (Skalak + bending +
//! area + volume, the paper's soft-cell moduli, r = 9) on randomly perturbed shapes, timed with
//! one thread and with `threads` threads, each inside its own rayon pool; and the cost of one
//! cell term by term, which depends little on how loaded the machine is.

use super::cell::{batch_forces, CellModel, MembraneParams};
use super::mesh::{perturb_positions, translate_positions, Mesh};
use serde::Serialize;
use std::time::Instant;

/// Timings of `bench_membrane`.
#[derive(Clone, Debug, Serialize)]
pub struct MembraneBenchReport {
    /// Number of cells.
    pub cells: usize,
    /// Vertices per cell.
    pub vertices_per_cell: usize,
    /// Threads of the parallel timing.
    pub threads: usize,
    /// Median milliseconds per evaluation of all cells, one thread.
    pub ms_per_eval_1t: f64,
    /// Median milliseconds per evaluation of all cells, `threads` threads.
    pub ms_per_eval: f64,
    /// Vertex forces per second, one thread.
    pub vertex_forces_per_s_1t: f64,
    /// Vertex forces per second, `threads` threads.
    pub vertex_forces_per_s: f64,
    /// Timed evaluations per median.
    pub samples: usize,
    /// Median CPU time (not wall time) per one-thread evaluation, ms, from
    /// /proc/thread-self/schedstat (Linux; None elsewhere). On a shared machine the wall time
    /// includes time the thread waited for a core; this does not.
    pub cpu_ms_per_eval_1t: Option<f64>,
    /// One-thread µs per cell of the batch (`ms_per_eval_1t` / cells): `batch_forces`, which
    /// takes the cells four at a time side by side in vector lanes.
    pub us_per_cell_1t: f64,
    /// µs per cell of one cell evaluated alone (`CellModel::forces`, the one-cell path the batch
    /// keeps for its last one to three cells), minimum over many evaluations (the unpreempted
    /// cost with the cell in cache): all terms, then each term alone. Every term alone includes
    /// the shared triangle sweeps, so the parts add up to more than the whole.
    pub terms_us_per_cell: TermTimes,
}

/// One-cell cost, µs, by term (see `MembraneBenchReport::terms_us_per_cell`).
#[derive(Clone, Debug, Serialize)]
pub struct TermTimes {
    /// Skalak + bending + area + volume.
    pub all: f64,
    /// Skalak shear and dilation alone.
    pub skalak: f64,
    /// Bending alone.
    pub bending: f64,
    /// Global area and volume penalties alone.
    pub area_volume: f64,
}

/// Minimum µs of `model.forces` on `x` over `reps` evaluations.
fn one_cell_us(model: &CellModel, x: &[[f64; 3]], reps: usize) -> f64 {
    let mut f = vec![[0.0; 3]; x.len()];
    let mut best = f64::MAX;
    for _ in 0..reps {
        let t0 = Instant::now();
        std::hint::black_box(model.forces(std::hint::black_box(x), &mut f));
        best = best.min(t0.elapsed().as_secs_f64() * 1e6);
    }
    best
}

/// The per-term one-cell timings of a perturbed cell of `mesh` with the default moduli.
fn term_times(mesh: &Mesh, x: &[[f64; 3]]) -> TermTimes {
    let p = MembraneParams::default();
    let none = MembraneParams {
        kappa_s: 0.0,
        kappa_alpha: 0.0,
        kappa_b: 0.0,
        kappa_a: 0.0,
        kappa_v: 0.0,
        ..p
    };
    let time = |q: MembraneParams| one_cell_us(&CellModel::new(mesh, q), x, 2000);
    TermTimes {
        all: time(p),
        skalak: time(MembraneParams {
            kappa_s: p.kappa_s,
            kappa_alpha: p.kappa_alpha,
            ..none
        }),
        bending: time(MembraneParams {
            kappa_b: p.kappa_b,
            ..none
        }),
        area_volume: time(MembraneParams {
            kappa_a: p.kappa_a,
            kappa_v: p.kappa_v,
            ..none
        }),
    }
}

/// CPU time of the calling thread in ms (Linux schedstat), if available.
fn thread_cpu_ms() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-6)
}

/// The benchmark's load: `cells` red blood cells of radius 9 and mesh frequency
/// `mesh_frequency` with the default moduli, each vertex perturbed by up to 5 % of the mean edge
/// length, the cells side by side in space (as in a suspension).
pub struct Load {
    mesh: Mesh,
    model: CellModel,
    x: Vec<[f64; 3]>,
    f: Vec<[f64; 3]>,
    e: Vec<f64>,
}

impl Load {
    /// Builds the load.
    pub fn new(cells: usize, mesh_frequency: usize) -> Load {
        let mesh = Mesh::rbc(9.0, mesh_frequency);
        let model = CellModel::new(&mesh, MembraneParams::default());
        let nv = mesh.n_vertices();
        let amp = 0.05 * mesh.mean_edge_length();
        let mut x = Vec::with_capacity(cells * nv);
        for c in 0..cells {
            let mut xc = mesh.positions.clone();
            perturb_positions(&mut xc, amp, 0x5eed + c as u64);
            let d = [
                20.0 * (c % 5) as f64,
                20.0 * ((c / 5) % 5) as f64,
                8.0 * (c / 25) as f64,
            ];
            translate_positions(&mut xc, d);
            x.extend_from_slice(&xc);
        }
        Load {
            f: vec![[0.0; 3]; x.len()],
            e: vec![0.0; cells],
            mesh,
            model,
            x,
        }
    }

    /// One evaluation of all membrane forces in the current rayon pool; returns its wall ms and
    /// the calling thread's CPU ms (where available). `batch_forces` overwrites the forces, as
    /// in the coupled step, so nothing is cleared first.
    pub fn eval_ms(&mut self) -> (f64, Option<f64>) {
        let c0 = thread_cpu_ms();
        let t0 = Instant::now();
        std::hint::black_box(batch_forces(&self.model, &self.x, &mut self.f, &mut self.e));
        let wall = t0.elapsed().as_secs_f64() * 1e3;
        (wall, c0.zip(thread_cpu_ms()).map(|(a, b)| b - a))
    }
}

/// Times `reps` evaluations (after two warm-up evaluations) of the membrane forces of the
/// [`Load`] of `cells` cells with mesh frequency `mesh_frequency` and reports the medians for 1
/// and `threads` threads.
pub fn bench_membrane(
    cells: usize,
    mesh_frequency: usize,
    threads: usize,
    reps: usize,
) -> MembraneBenchReport {
    bench_membrane_on(&mut Load::new(cells, mesh_frequency), threads, reps)
}

/// [`bench_membrane`] on a load already built (which the caller may time further).
pub fn bench_membrane_on(load: &mut Load, threads: usize, reps: usize) -> MembraneBenchReport {
    let cells = load.e.len();
    let nv = load.mesh.n_vertices();
    let reps = reps.max(1);
    let mut time_with = |n: usize| -> (f64, Option<f64>) {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("thread pool");
        pool.install(|| {
            let mut samples = Vec::with_capacity(reps);
            let mut cpu = Vec::with_capacity(reps);
            for k in 0..reps + 2 {
                let (dt, c) = load.eval_ms();
                if k >= 2 {
                    samples.push(dt);
                    cpu.extend(c);
                }
            }
            samples.sort_by(f64::total_cmp);
            cpu.sort_by(f64::total_cmp);
            let cpu_med = (cpu.len() == samples.len()).then(|| cpu[cpu.len() / 2]);
            (samples[samples.len() / 2], cpu_med)
        })
    };
    let (ms1, cpu1) = time_with(1);
    let threads = threads.max(1);
    let (msn, _) = time_with(threads);
    let terms = term_times(&load.mesh, &load.x[..nv]);
    let nvf = (cells * nv) as f64;
    MembraneBenchReport {
        cells,
        vertices_per_cell: nv,
        threads,
        ms_per_eval_1t: ms1,
        ms_per_eval: msn,
        vertex_forces_per_s_1t: nvf / (ms1 * 1e-3),
        vertex_forces_per_s: nvf / (msn * 1e-3),
        samples: reps,
        cpu_ms_per_eval_1t: cpu1,
        us_per_cell_1t: ms1 * 1e3 / cells as f64,
        terms_us_per_cell: terms,
    }
}
