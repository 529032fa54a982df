//! Fluid kernel benchmark: MLUPS with 1 and N threads, the CPU the threads actually got, and the
//! bandwidth measured in the same process: with the kernel's own access pattern and with the
//! other patterns the probe knows, the best of which gives the limit.

use super::kernel::{Lattice, Pattern};
use super::{Collision, Fluid, FluidParams, InitialFlow, Precision};
use serde::Serialize;
use std::collections::BTreeMap;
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
    /// Bandwidth of the kernel's own access pattern (each population's row in turn, read and
    /// written in place), `threads` threads, GB/s (median).
    pub bandwidth_gbs: f64,
    /// The same with 1 thread, GB/s.
    pub bandwidth_gbs_1t: f64,
    /// The best of `bandwidth_patterns`, `threads` threads, GB/s.
    pub bandwidth_best_gbs: f64,
    /// The best of `bandwidth_patterns_1t`, GB/s.
    pub bandwidth_best_gbs_1t: f64,
    /// Median GB/s of every probe pattern on the lattice's storage, `threads` threads: `rows`
    /// (the kernel's pattern), `streams` (19 streams together), `rmw` (one in-place stream),
    /// `copy_nt` (a copy with non-temporal stores, where the CPU has them).
    pub bandwidth_patterns: BTreeMap<String, f64>,
    /// The same with 1 thread.
    pub bandwidth_patterns_1t: BTreeMap<String, f64>,
    /// best bandwidth / bytes per update, `threads` threads.
    pub limit_mlups: f64,
    /// best bandwidth / bytes per update, 1 thread.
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

/// Bandwidth probe: a lattice-sized buffer touched with each [`Pattern`].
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

    /// One pass of `p`; returns the bytes it moved.
    fn sweep(&mut self, p: Pattern) -> f64 {
        // 1 at run time, so that the passes cannot be optimised away
        let s = std::hint::black_box(1.0);
        match self {
            Probe::F64(l) => {
                p.run(l, s);
                p.bytes(l)
            }
            Probe::F32(l) => {
                p.run(l, s);
                p.bytes(l)
            }
        }
    }

    /// GB/s of `passes` passes of `p`.
    fn time(&mut self, p: Pattern, passes: usize) -> f64 {
        let t = Instant::now();
        let mut bytes = 0.0;
        for _ in 0..passes {
            bytes += self.sweep(p);
        }
        bytes / t.elapsed().as_secs_f64() / 1e9
    }
}

/// Samples of one timed block: MLUPS, and GB/s per pattern.
struct Block {
    mlups: Vec<f64>,
    gbs: BTreeMap<&'static str, Vec<f64>>,
    cores: f64,
}

impl Block {
    /// Median GB/s per pattern by name, and the best of them.
    fn bandwidth(&self) -> (BTreeMap<String, f64>, f64) {
        let m: BTreeMap<String, f64> = self
            .gbs
            .iter()
            .map(|(k, v)| (k.to_string(), median(v)))
            .collect();
        let best = m.values().copied().fold(0.0, f64::max);
        (m, best)
    }
}

/// In the current pool: warm-up, then `reps` × (`steps_per_rep` steps, then a few passes of each
/// probe pattern), interleaved so that kernel and bandwidth see the same machine conditions.
fn time_block(fluid: &mut Fluid, probe: &mut Probe, steps_per_rep: usize, reps: usize) -> Block {
    let n = fluid.nodes() as f64;
    let patterns = Pattern::all();
    for _ in 0..steps_per_rep.div_ceil(2).max(2) {
        fluid.step();
    }
    for &p in &patterns {
        probe.sweep(p);
    }
    let passes = steps_per_rep.div_ceil(4).max(2);
    let mut mlups = Vec::new();
    let mut gbs: BTreeMap<&'static str, Vec<f64>> = BTreeMap::new();
    let ((), cores) = with_cores(|| {
        for _ in 0..reps {
            let t = Instant::now();
            for _ in 0..steps_per_rep {
                fluid.step();
            }
            mlups.push(n * steps_per_rep as f64 / t.elapsed().as_secs_f64() / 1e6);
            for &p in &patterns {
                gbs.entry(p.name()).or_default().push(probe.time(p, passes));
            }
        }
    });
    Block { mlups, gbs, cores }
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

/// The bandwidth of a lattice of `size` in `precision` in the current pool, GB/s: the kernel's
/// own pattern and the best probe pattern, each the median of `reps` passes after a warm-up
/// pass (the roofline the whole-step benchmarks compare against).
pub fn bandwidth_gbs(size: [usize; 3], precision: Precision, reps: usize) -> (f64, f64) {
    let mut probe = Probe::new(size, precision);
    let mut best: f64 = 0.0;
    let mut rows = 0.0;
    for p in Pattern::all() {
        probe.sweep(p);
        let samples: Vec<f64> = (0..reps.max(1)).map(|_| probe.time(p, 1)).collect();
        let m = median(&samples);
        if p == Pattern::Rows {
            rows = m;
        }
        best = best.max(m);
    }
    (rows, best)
}

/// Benchmark the fluid step on a `size` box with `params` (walls moving at U = 0.05, Couette
/// start, no force field): `reps` timed repetitions of `steps_per_rep` steps after a warm-up,
/// once in a 1-thread pool and once in a `threads`-thread pool; medians reported. The in-place
/// bandwidth (every probe pattern on a second lattice of the same size, the same pool) is timed
/// in repetitions interleaved with the kernel's, so a disturbance of the shared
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
    let one = pool(1).install(|| time_block(&mut fluid, &mut probe, steps_per_rep, reps));
    let many = pool(threads).install(|| time_block(&mut fluid, &mut probe, steps_per_rep, reps));
    let (p1, best1) = one.bandwidth();
    let (pn, bestn) = many.bandwidth();
    let bpu = fluid.bytes_per_update();
    let (m1, mn) = (median(&one.mlups), median(&many.mlups));
    let (l1, ln) = (best1 * 1e9 / bpu / 1e6, bestn * 1e9 / bpu / 1e6);
    LbmBenchReport {
        size,
        threads,
        effective_cores: many.cores,
        mlups: mn,
        mlups_1t: m1,
        bytes_per_update: bpu,
        bandwidth_gbs: pn[Pattern::Rows.name()],
        bandwidth_gbs_1t: p1[Pattern::Rows.name()],
        bandwidth_best_gbs: bestn,
        bandwidth_best_gbs_1t: best1,
        bandwidth_patterns: pn,
        bandwidth_patterns_1t: p1,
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
        mlups_samples: many.mlups,
        mlups_1t_samples: one.mlups,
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
        for (t, m, bw, l, fr) in [
            (
                1,
                r.mlups_1t,
                r.bandwidth_best_gbs_1t,
                r.limit_mlups_1t,
                r.fraction_of_limit_1t,
            ),
            (
                r.threads,
                r.mlups,
                r.bandwidth_best_gbs,
                r.limit_mlups,
                r.fraction_of_limit,
            ),
        ] {
            writeln!(
                f,
                "  {t:>10} {m:>10.1} {bw:>9.1} GB/s {l:>7.1} MLUPS {:>9.0}%",
                100.0 * fr
            )?;
        }
        let by: Vec<String> = r
            .bandwidth_patterns
            .iter()
            .map(|(k, v)| format!("{k} {:.1}/{v:.1}", r.bandwidth_patterns_1t[k]))
            .collect();
        writeln!(
            f,
            "  bandwidth is the best pattern's; GB/s with 1/{} threads: {}",
            r.threads,
            by.join(", ")
        )?;
        writeln!(
            f,"  {} bytes per lattice update; effective cores {:.2}; median of {} repetitions of {} steps", r.bytes_per_update, r.effective_cores, r.reps, r.steps_per_rep)?;
        Ok(())
    }
}
