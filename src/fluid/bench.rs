//! Fluid kernel benchmark: MLUPS with 1 and N threads, the CPU the threads actually got, and the
//! in-place bandwidth measured in the same process with the kernel's own access pattern.

use super::kernel::{touch_in_place, Lattice};
use super::{Collision, Fluid, FluidParams, InitialFlow, Precision};
use serde::Serialize;
use std::time::Instant;

/// Result of [`bench_lbm`].
#[derive(Clone, Debug, Serialize)]
pub struct LbmBenchReport {
    /// Box size [nx, ny, nz].
    pub size: [usize; 3],
    /// Threads of the multi-threaded timing.
    pub threads: usize,
    /// Process CPU time / wall time during the multi-threaded timing (how many cores the threads
    /// really got on a shared machine).
    pub effective_cores: f64,
    /// Million lattice updates per second with `threads` threads (median of `reps`).
    pub mlups: f64,
    /// Million lattice updates per second with 1 thread (median).
    pub mlups_1t: f64,
    /// Bytes moved per node update (304 for f64 in place, 152 for f32).
    pub bytes_per_update: f64,
    /// In-place read–modify–write bandwidth, `threads` threads, GB/s (median).
    pub bandwidth_gbs: f64,
    /// The same with 1 thread, GB/s.
    pub bandwidth_gbs_1t: f64,
    /// bandwidth / bytes per update, `threads` threads.
    pub limit_mlups: f64,
    /// bandwidth / bytes per update, 1 thread.
    pub limit_mlups_1t: f64,
    /// mlups / limit_mlups.
    pub fraction_of_limit: f64,
    /// mlups_1t / limit_mlups_1t.
    pub fraction_of_limit_1t: f64,
    /// Collision operator ("bgk" or "trt").
    pub collision: String,
    /// Storage precision ("f64" or "f32").
    pub precision: String,
    /// Timed repetitions per configuration.
    pub reps: usize,
    /// Steps per repetition.
    pub steps_per_rep: usize,
    /// Every multi-threaded MLUPS sample.
    pub mlups_samples: Vec<f64>,
    /// Every 1-thread MLUPS sample.
    pub mlups_1t_samples: Vec<f64>,
}

/// The median of `v` (the mean of the middle two for an even length; 0 when empty).
pub(crate) fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Process CPU time (user + system) in seconds from `/proc/self/stat`, assuming the usual
/// 100 clock ticks per second; `None` where /proc is unavailable.
fn process_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses and may contain spaces).
    let rest = &s[s.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the full line, i.e. 11 and 12 after ")".
    let ut: f64 = fields.get(11)?.parse().ok()?;
    let st: f64 = fields.get(12)?.parse().ok()?;
    Some((ut + st) / 100.0)
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("cannot build a rayon thread pool for the benchmark")
}

/// Bandwidth probe: a lattice-sized buffer touched with the kernel's in-place pattern.
enum Probe {
    F64(Lattice<f64>),
    F32(Lattice<f32>),
}

impl Probe {
    fn new(size: [usize; 3], p: Precision) -> Probe {
        let [nx, ny, nz] = size;
        match p {
            Precision::F64 => Probe::F64(Lattice::new(nx, ny, nz)),
            Precision::F32 => Probe::F32(Lattice::new(nx, ny, nz)),
        }
    }

    fn bytes_per_sweep(&self, size: [usize; 3]) -> f64 {
        let s = match self {
            Probe::F64(_) => 8.0,
            Probe::F32(_) => 4.0,
        };
        2.0 * 19.0 * s * (size[0] * size[1] * size[2]) as f64
    }

    fn sweep(&mut self) {
        match self {
            Probe::F64(l) => touch_in_place(l, 1.0),
            Probe::F32(l) => touch_in_place(l, 1.0),
        }
    }
}

/// In the current pool: warm-up, then `reps` × (`steps_per_rep` steps, then as many bandwidth
/// sweeps), interleaved so that kernel and bandwidth see the same machine conditions. Returns
/// (MLUPS samples, GB/s samples, process CPU seconds / wall seconds over the whole block).
fn time_block(
    fluid: &mut Fluid,
    probe: &mut Probe,
    steps_per_rep: usize,
    reps: usize,
) -> (Vec<f64>, Vec<f64>, f64) {
    let size = fluid.size();
    let n = fluid.nodes() as f64;
    for _ in 0..steps_per_rep.div_ceil(2).max(2) {
        fluid.step();
    }
    probe.sweep();
    probe.sweep();
    let (mut m, mut b) = (Vec::new(), Vec::new());
    let ((), cores) = with_cores(|| {
        for _ in 0..reps {
            let t = Instant::now();
            for _ in 0..steps_per_rep {
                fluid.step();
            }
            m.push(n * steps_per_rep as f64 / t.elapsed().as_secs_f64() / 1e6);
            let t = Instant::now();
            for _ in 0..steps_per_rep {
                probe.sweep();
            }
            b.push(
                probe.bytes_per_sweep(size) * steps_per_rep as f64
                    / t.elapsed().as_secs_f64()
                    / 1e9,
            );
        }
    });
    (m, b, cores)
}

/// `f`'s result and the process CPU seconds per wall second it took: how many cores its
/// threads really got on a shared machine (NaN where /proc is unavailable).
pub fn with_cores<R>(f: impl FnOnce() -> R) -> (R, f64) {
    let c0 = process_cpu_seconds();
    let t0 = Instant::now();
    let r = f();
    let wall = t0.elapsed().as_secs_f64();
    let cores = match (c0, process_cpu_seconds()) {
        (Some(a), Some(c)) => (c - a) / wall,
        _ => f64::NAN,
    };
    (r, cores)
}

/// The in-place read–modify–write bandwidth of a lattice of `size` in `precision`, GB/s, in
/// the current pool: the median of `reps` sweeps after two warm-up sweeps (the roofline the
/// whole-step benchmarks compare against).
pub fn bandwidth_gbs(size: [usize; 3], precision: Precision, reps: usize) -> f64 {
    let mut probe = Probe::new(size, precision);
    probe.sweep();
    probe.sweep();
    let samples: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let t = Instant::now();
            probe.sweep();
            probe.bytes_per_sweep(size) / t.elapsed().as_secs_f64() / 1e9
        })
        .collect();
    median(&samples)
}

/// Benchmark the fluid step on a `size` box with `params` (walls moving at U = 0.05, Couette
/// start, no force field): `reps` timed repetitions of `steps_per_rep` steps after a warm-up,
/// once in a 1-thread pool and once in a `threads`-thread pool; medians reported. The in-place
/// bandwidth (19 padded arrays of the lattice's size, read–modify–write row by row, the same
/// pool) is timed in repetitions interleaved with the kernel's, so a disturbance of the shared
/// machine hits both alike.
pub fn bench_lbm(
    size: [usize; 3],
    threads: usize,
    params: &FluidParams,
    steps_per_rep: usize,
    reps: usize,
) -> LbmBenchReport {
    let threads = threads.max(1);
    let reps = reps.max(1);
    let steps_per_rep = steps_per_rep.max(1);
    let mut fluid = Fluid::new(size, params, 0.05, false, InitialFlow::Couette);
    let mut probe = Probe::new(size, params.precision);
    let (s1, b1, _) = pool(1).install(|| time_block(&mut fluid, &mut probe, steps_per_rep, reps));
    let (sn, bn, cores) =
        pool(threads).install(|| time_block(&mut fluid, &mut probe, steps_per_rep, reps));
    let (bw1, bwn) = (median(&b1), median(&bn));
    let bpu = fluid.bytes_per_update();
    let (m1, mn) = (median(&s1), median(&sn));
    let (l1, ln) = (bw1 * 1e9 / bpu / 1e6, bwn * 1e9 / bpu / 1e6);
    LbmBenchReport {
        size,
        threads,
        effective_cores: cores,
        mlups: mn,
        mlups_1t: m1,
        bytes_per_update: bpu,
        bandwidth_gbs: bwn,
        bandwidth_gbs_1t: bw1,
        limit_mlups: ln,
        limit_mlups_1t: l1,
        fraction_of_limit: mn / ln,
        fraction_of_limit_1t: m1 / l1,
        collision: match params.collision {
            Collision::Bgk => "bgk".into(),
            Collision::Trt { .. } => "trt".into(),
        },
        precision: match params.precision {
            Precision::F64 => "f64".into(),
            Precision::F32 => "f32".into(),
        },
        reps,
        steps_per_rep,
        mlups_samples: sn,
        mlups_1t_samples: s1,
    }
}

impl std::fmt::Display for LbmBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = self;
        writeln!(
            f,
            "D3Q19 {} {} on {}x{}x{}",
            r.collision, r.precision, r.size[0], r.size[1], r.size[2]
        )?;
        writeln!(
            f,
            "  {:>10} {:>10} {:>12} {:>12} {:>10}",
            "threads", "MLUPS", "bandwidth", "limit", "fraction"
        )?;
        writeln!(
            f,
            "  {:>10} {:>10.1} {:>9.1} GB/s {:>7.1} MLUPS {:>9.0}%",
            1,
            r.mlups_1t,
            r.bandwidth_gbs_1t,
            r.limit_mlups_1t,
            100.0 * r.fraction_of_limit_1t
        )?;
        writeln!(
            f,
            "  {:>10} {:>10.1} {:>9.1} GB/s {:>7.1} MLUPS {:>9.0}%",
            r.threads,
            r.mlups,
            r.bandwidth_gbs,
            r.limit_mlups,
            100.0 * r.fraction_of_limit
        )?;
        writeln!(
            f,"  {} bytes per lattice update; effective cores {:.2}; median of {} repetitions of {} steps", r.bytes_per_update, r.effective_cores, r.reps, r.steps_per_rep)?;
        Ok(())
    }
}
