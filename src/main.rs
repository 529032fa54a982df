//! The `rheoscope` command line: a thin layer over the library (see docs/interface.md).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};
use rheoscope::check::Check;
use rheoscope::headless::{self, AppError, RunRequest};
use rheoscope::preset::{Override, Plan, PresetError, BUILTIN};

/// The built-in default preset.
const DEFAULT_PRESET: &str = "single-cell";

#[derive(Parser)]
#[command(
    name = "rheoscope",
    version,
    about = "Red blood cell suspensions in shear flow: an IB-LB-FE workbench"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
}

#[derive(Args, Clone, Default)]
struct Common {
    /// Override a preset key: --set flow.ca=0.2 (repeatable)
    #[arg(long = "set", value_name = "K=V")]
    set: Vec<String>,
}

#[derive(Subcommand)]
enum Cmd {
    /// The interactive workbench
    Tui {
        /// Preset name or TOML path
        preset: Option<String>,
        #[command(flatten)]
        common: Common,
        /// Run even if the stability check fails
        #[arg(long)]
        force: bool,
        /// Continue from a snapshot (snapshot-<step>.h5)
        #[arg(long, value_name = "FILE")]
        resume: Option<PathBuf>,
        /// Minutes of wall time between autosave snapshots (default 5; 0: none)
        #[arg(long, value_name = "MINUTES")]
        autosave: Option<f64>,
    },
    /// A headless run
    Run {
        /// Preset name or TOML path
        preset: Option<String>,
        /// Total steps from the start (replaces run.steps / run.strain)
        #[arg(long, conflicts_with = "strain")]
        steps: Option<u64>,
        /// Total strain from the start (replaces run.steps / run.strain)
        #[arg(long)]
        strain: Option<f64>,
        #[command(flatten)]
        common: Common,
        /// Random seed (replaces scene.seed)
        #[arg(long)]
        seed: Option<u64>,
        /// Run folder (default output/<preset>-<UTC timestamp>/)
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run even if the stability check fails
        #[arg(long)]
        force: bool,
        /// No progress output
        #[arg(long)]
        quiet: bool,
        /// Continue from a snapshot (snapshot-<step>.h5); PRESET may be left out
        #[arg(long, value_name = "FILE")]
        resume: Option<PathBuf>,
        /// Under mpirun: the ranks along x and y (default: the grid whose blocks pad least)
        #[arg(long, value_name = "PXxPY")]
        ranks_grid: Option<String>,
    },
    /// Validate a preset, print the derived numbers and the stability verdict
    Check {
        /// Preset name or TOML path
        preset: String,
        #[command(flatten)]
        common: Common,
        /// Print one JSON object (derived numbers, verdicts, cost estimate)
        #[arg(long)]
        json: bool,
    },
    /// Performance figures
    Bench {
        /// What to time
        #[arg(value_enum, default_value = "lbm")]
        what: BenchWhat,
        /// Box size NXxNYxNZ (lbm: default 100x100x160; step and ibm: replaces the preset's box)
        #[arg(long)]
        size: Option<String>,
        /// Preset for `step` and `ibm` (default: the built-in default preset for `step`, paper-ht45-s for `ibm`)
        #[arg(long)]
        preset: Option<String>,
        #[command(flatten)]
        common: Common,
        /// Steps per timed repetition (default 20; not for membrane)
        #[arg(long)]
        steps: Option<usize>,
        /// Threads for the all-threads figure (default: all cores)
        #[arg(long)]
        threads: Option<usize>,
        /// Print one JSON object
        #[arg(long)]
        json: bool,
    },
    /// Multi-run studies (validation ladders, sweeps)
    Study {
        /// Study name
        name: String,
        /// The short version
        #[arg(long)]
        quick: bool,
        /// `paper` only: the r = 9 medium version (50x50x80 boxes with wall layers, one seed)
        #[arg(long, conflicts_with = "quick")]
        medium: bool,
        /// Output folder
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run a study's heavy full version (`paper` without --quick or --medium only prints its plan and cost)
        #[arg(long)]
        yes: bool,
        /// Run again the runs in --out made by another results version (instead of refusing)
        #[arg(long)]
        rerun_stale: bool,
        /// `single-cell` only: three Ca of the coarse default cell for 4 strain units (seconds; a smoke test of the machinery)
        #[arg(long, conflicts_with_all = ["quick", "medium"])]
        tiny: bool,
        /// Write plan.json, study.sbatch and collect.sbatch for a Slurm job array (nothing runs)
        #[arg(long, conflicts_with_all = ["task", "collect", "jobs"])]
        slurm: bool,
        #[command(flatten)]
        cluster: SlurmArgs,
        /// Run task I of the plan in --out (default: SLURM_ARRAY_TASK_ID)
        #[arg(long, num_args = 0..=1, value_name = "I", conflicts_with_all = ["collect", "jobs"])]
        task: Option<Option<usize>>,
        /// Build the tables from the plan's finished runs in --out; exit 6 while some are not
        #[arg(long, conflicts_with = "jobs")]
        collect: bool,
        /// Run this many runs at once on this machine, the cores split between them
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// List the built-in presets
    Presets,
}

/// The flags of `study --slurm`.
#[derive(Args, Clone)]
struct SlurmArgs {
    /// --slurm: the partition
    #[arg(long, requires = "slurm")]
    partition: Option<String>,
    /// --slurm: the account to charge
    #[arg(long, requires = "slurm")]
    account: Option<String>,
    /// --slurm: the quality of service
    #[arg(long, requires = "slurm")]
    qos: Option<String>,
    /// --slurm: a node feature that pins the CPU type the binary was built for
    #[arg(long, requires = "slurm")]
    constraint: Option<String>,
    /// --slurm: runs of similar cost per array element, run one after another
    #[arg(long, requires = "slurm", default_value_t = 1)]
    runs_per_task: usize,
    /// --slurm: at most this many array elements run at once (the array's %M)
    #[arg(long, requires = "slurm")]
    max_running: Option<usize>,
    /// --slurm: the time limit is the estimate times this
    #[arg(long, requires = "slurm", default_value_t = 1.5)]
    time_margin: f64,
    /// --slurm: the longest time limit to ask for (minutes, HH:MM:SS or D-HH:MM:SS); longer runs go on over requeues
    #[arg(long, requires = "slurm", default_value = "1-00:00:00")]
    time_max: String,
    /// --slurm: cores per array element (default: from the box size)
    #[arg(long, requires = "slurm")]
    cpus_per_task: Option<usize>,
    /// --slurm: submit the array and its collect job with sbatch
    #[arg(long, requires = "slurm")]
    submit: bool,
}

impl SlurmArgs {
    fn options(self) -> Result<rheoscope::study::slurm::SlurmOptions, AppError> {
        Ok(rheoscope::study::slurm::SlurmOptions {
            time_max_minutes: rheoscope::study::slurm::script::parse_time(&self.time_max)?,
            partition: self.partition,
            account: self.account,
            qos: self.qos,
            constraint: self.constraint,
            runs_per_task: self.runs_per_task,
            max_running: self.max_running,
            time_margin: self.time_margin,
            cpus: self.cpus_per_task,
            submit: self.submit,
        })
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum BenchWhat {
    /// The fluid step alone against the memory bandwidth.
    Lbm,
    /// Membrane forces of the paper's heaviest load beside a fluid step.
    Membrane,
    /// Spreading and interpolation alone, by kernel.
    Ibm,
    /// A preset's whole step by stage, against the fluid-only step.
    Step,
}

fn overrides(c: &Common) -> Result<Vec<Override>, AppError> {
    c.set
        .iter()
        .map(|s| Override::parse(s).map_err(AppError::from))
        .collect()
}

fn parse_size(s: &str) -> Result<[usize; 3], AppError> {
    let v: Vec<Option<usize>> = s.split(['x', 'X']).map(|p| p.trim().parse().ok()).collect();
    match v.as_slice() {
        [Some(a), Some(b), Some(c)] if *a > 0 && *b > 0 && *c > 0 => Ok([*a, *b, *c]),
        _ => Err(AppError::BadInput(format!(
            "--size {s}: expected NXxNYxNZ with positive integers, e.g. 100x100x160"
        ))),
    }
}

fn run_cmd(req: RunRequest) -> Result<(), AppError> {
    let (outcome, dir) = match headless::run(&req) {
        Err(AppError::Done(dir)) => {
            if !req.quiet {
                out(&format!("results in {dir}"));
            }
            return Ok(());
        }
        r => r?,
    };
    if !req.quiet {
        out(&format!(
            "{} steps, strain {:.3}, {:.1} s: results in {}",
            outcome.world.step,
            outcome.world.strain,
            outcome.wall_seconds,
            dir.display()
        ));
    }
    Ok(())
}

fn main_inner(cli: Cli) -> Result<(), AppError> {
    match cli.command {
        None => {
            let tty = std::io::stdout().is_terminal() && std::io::stdin().is_terminal();
            if tty {
                // The workbench says where the results went; 130 after Ctrl-C.
                let code = rheoscope::ui::run_tui(&RunRequest {
                    preset: DEFAULT_PRESET.into(),
                    ..Default::default()
                })?;
                if code != 0 {
                    std::process::exit(code);
                }
                return Ok(());
            }
            run_cmd(RunRequest {
                preset: DEFAULT_PRESET.into(),
                max_seconds: Some(30.0),
                ..Default::default()
            })
        }
        Some(Cmd::Tui {
            preset,
            common,
            force,
            resume,
            autosave,
        }) => {
            if rheoscope::decomp::comm::ranks() > 1 {
                return Err(AppError::BadInput(format!(
                    "the workbench runs in one process, not under mpirun ({} ranks here); start `rheoscope tui` alone, or use `mpirun -n P rheoscope run PRESET`",
                    rheoscope::decomp::comm::ranks()
                )));
            }
            // The workbench says where the results went; 130 after Ctrl-C.
            let req = RunRequest {
                preset: preset.unwrap_or_else(|| DEFAULT_PRESET.into()),
                overrides: overrides(&common)?,
                force,
                resume,
                ..Default::default()
            };
            let code = rheoscope::ui::run_workbench(&req, autosave)?;
            if code != 0 {
                std::process::exit(code);
            }
            Ok(())
        }
        Some(Cmd::Run {
            preset,
            steps,
            strain,
            common,
            seed,
            out,
            force,
            quiet,
            resume,
            ranks_grid,
        }) => {
            let ranks_grid = ranks_grid
                .map(|g| rheoscope::decomp::Grid::parse(&g))
                .transpose()
                .map_err(AppError::BadInput)?;
            if let Some(g) = ranks_grid.filter(|g| g.ranks() != rheoscope::decomp::comm::ranks()) {
                return Err(AppError::BadInput(format!(
                    "--ranks-grid {}x{} needs {} ranks but this run has {}; start it with `mpirun -n {} rheoscope run ...`",
                    g.px, g.py, g.ranks(), rheoscope::decomp::comm::ranks(), g.ranks()
                )));
            }
            let preset = match (preset, &resume) {
                (Some(p), _) => p,
                (None, Some(_)) => String::new(),
                (None, None) => return Err(AppError::BadInput("give a preset: `rheoscope run PRESET` (`rheoscope presets` lists the built-in ones)".into())),
            };
            run_cmd(RunRequest {
                preset,
                overrides: overrides(&common)?,
                steps,
                strain,
                seed,
                out,
                force,
                quiet,
                max_seconds: None,
                resume,
                threads: None,
                ranks_grid,
            })
        }
        Some(Cmd::Check {
            preset,
            common,
            json,
        }) => {
            let plan = Plan::load(&preset, &overrides(&common)?)?;
            let check = Check::of(&plan);
            let estimate = rheoscope::check::Estimate::calibrate(&plan);
            let fails = check.failures();
            if json {
                let v = serde_json::json!({ "check": check, "estimate": estimate, "ok": fails.is_empty() });
                println!("{}", serde_json::to_string_pretty(&v).expect("JSON"));
            } else {
                print!("{}", check);
                if let Some(e) = &estimate {
                    print!("{}", e);
                }
            }
            if fails.is_empty() {
                if !json {
                    println!("verdict: ok");
                }
                Ok(())
            } else {
                Err(AppError::Refused(format!("refused: {}", fails.join("\n"))))
            }
        }
        Some(Cmd::Bench {
            what,
            size,
            preset,
            common,
            steps,
            threads,
            json,
        }) => {
            let threads = threads.unwrap_or_else(|| {
                std::thread::available_parallelism()
                    .map(|n| n.get())
                    .unwrap_or(1)
            });
            // A flag the chosen figure does not use is refused, not silently ignored.
            let unused = match what {
                BenchWhat::Lbm => preset.is_some().then_some("--preset"),
                BenchWhat::Membrane => [
                    (size.is_some(), "--size"),
                    (steps.is_some(), "--steps"),
                    (preset.is_some(), "--preset"),
                    (!common.set.is_empty(), "--set"),
                ]
                .into_iter()
                .find_map(|(given, flag)| given.then_some(flag)),
                BenchWhat::Step | BenchWhat::Ibm => None,
            };
            if let Some(flag) = unused {
                return Err(AppError::BadInput(format!(
                    "{flag} does not apply to `bench {}`: {}",
                    what.to_possible_value().map_or(String::new(), |v| v.get_name().to_owned()),
                    match what {
                        BenchWhat::Lbm => "it times the fluid alone (give the box with --size, fluid keys with --set)",
                        _ => "it times the membrane forces of the paper's heaviest load (917 cells x 812 vertices) against a fluid step on 100x100x160, and neither can be changed",
                    }
                )));
            }
            let steps = steps.unwrap_or(20);
            // For step and ibm, --size replaces the preset's box (as --set box.size would).
            let bench_overrides = |common: &Common| -> Result<Vec<Override>, AppError> {
                let mut o = overrides(common)?;
                if let (Some(s), BenchWhat::Step | BenchWhat::Ibm) = (&size, what) {
                    if o.iter().any(|o| o.key == "box.size") {
                        return Err(AppError::BadInput(
                            "--size and --set box.size both give the box; give one".into(),
                        ));
                    }
                    let [nx, ny, nz] = parse_size(s)?;
                    o.push(Override::parse(&format!("box.size=[{nx},{ny},{nz}]"))?);
                }
                Ok(o)
            };
            match what {
                BenchWhat::Lbm => {
                    let size = parse_size(size.as_deref().unwrap_or("100x100x160"))?;
                    let mut params = rheoscope::fluid::FluidParams::default();
                    if !common.set.is_empty() {
                        // Fluid keys only: reuse the preset validation on a fluid-only scene.
                        let src = rheoscope::preset::Source {
                            origin: "bench".into(),
                            name: "bench".into(),
                            text: format!(
                                "[scene]\nname = \"bench\"\n[box]\nsize = [{}, {}, {}]\n",
                                size[0], size[1], size[2]
                            ),
                        };
                        params = Plan::from_source(&src, &overrides(&common)?)?.fluid;
                    }
                    let r = rheoscope::fluid::bench::bench_lbm(size, threads, &params, steps, 5);
                    print_report(json, &r);
                    Ok(())
                }
                BenchWhat::Membrane => {
                    let r = rheoscope::bench::membrane(917, 9, threads, 5);
                    print_report(json, &r);
                    Ok(())
                }
                BenchWhat::Step if rheoscope::decomp::comm::ranks() > 1 => {
                    let preset = preset.unwrap_or_else(|| DEFAULT_PRESET.into());
                    let r = rheoscope::bench::ranks::step(
                        &preset,
                        &bench_overrides(&common)?,
                        steps.max(1),
                        None,
                    )
                    .map_err(AppError::BadInput)?;
                    if let Some(r) = r {
                        print_report(json, &r);
                    }
                    Ok(())
                }
                BenchWhat::Step => {
                    let preset = preset.unwrap_or_else(|| DEFAULT_PRESET.into());
                    let r = rheoscope::bench::step(
                        &preset,
                        &bench_overrides(&common)?,
                        steps.max(1),
                        threads,
                    )
                    .map_err(AppError::BadInput)?;
                    print_report(json, &r);
                    Ok(())
                }
                BenchWhat::Ibm => {
                    let preset = preset.unwrap_or_else(|| "paper-ht45-s".into());
                    let r = rheoscope::bench::ibm(
                        &preset,
                        &bench_overrides(&common)?,
                        steps.max(1),
                        threads,
                    )
                    .map_err(AppError::BadInput)?;
                    print_report(json, &r);
                    Ok(())
                }
            }
        }
        Some(Cmd::Study {
            name,
            quick,
            medium,
            out,
            yes,
            rerun_stale,
            tiny,
            slurm,
            cluster,
            task,
            collect,
            jobs,
        }) => {
            use rheoscope::study::slurm;
            for (given, flag, study) in [
                (medium, "--medium", "paper"),
                (tiny, "--tiny", "single-cell"),
            ] {
                if given && name != study {
                    return Err(AppError::BadInput(format!(
                        "{flag} applies to `study {study}` only; `study {name}` has --quick and its full version"
                    )));
                }
            }
            let mode = match (quick, medium, tiny) {
                (true, _, _) => "quick",
                (_, true, _) => "medium",
                (_, _, true) => "tiny",
                _ => "full",
            };
            slurm::check_mode(&name, mode)?;
            if task.is_some() || collect {
                let out = out.ok_or_else(|| {
                    AppError::BadInput(
                        "--task and --collect need the study folder: give --out DIR (where --slurm wrote plan.json)"
                            .into(),
                    )
                })?;
                return match task {
                    Some(i) => slurm::task(&name, i, &out),
                    None => slurm::collect(&name, &out),
                };
            }
            let suffix = match mode {
                "full" => String::new(),
                m => format!("-{m}"),
            };
            let out = out.unwrap_or_else(|| {
                PathBuf::from("output").join(format!(
                    "study-{name}{suffix}-{}",
                    rheoscope::io::utc_stamp()
                ))
            });
            if slurm {
                let opts = cluster.options()?;
                return slurm::slurm(&name, mode, rerun_stale, &out, &opts).map(|_| ());
            }
            match jobs {
                Some(0) => Err(AppError::BadInput(
                    "--jobs takes a whole number of at least 1".into(),
                )),
                Some(n) => slurm::run_jobs(&name, mode, n, yes, rerun_stale, &out),
                None => slurm::run_named(&name, mode, yes, rerun_stale, &out),
            }
        }
        Some(Cmd::Presets) => {
            for (name, text) in BUILTIN {
                let desc = Plan::from_source(
                    &rheoscope::preset::Source {
                        origin: name.to_string(),
                        name: name.to_string(),
                        text: text.to_string(),
                    },
                    &[],
                )
                .map(|p| p.description)
                .unwrap_or_else(|e: PresetError| format!("(invalid: {e})"));
                println!("{name:<20} {desc}");
            }
            Ok(())
        }
    }
}

/// A line on stdout; a closed stdout (a hung-up terminal) is not an error here.
fn out(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout(), "{line}");
}

/// The global allocator: the system's, except that a request it refuses ends the process with
/// a message and exit 3 instead of an abort with a backtrace. The large buffers are allocated
/// fallibly ([`rheoscope::mem`]) and refused with a clear error before this is reached.
struct OutOfMemoryExits;

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl std::alloc::GlobalAlloc for OutOfMemoryExits {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        let p = unsafe { std::alloc::System.alloc(layout) };
        if p.is_null() {
            out_of_memory(layout.size());
        }
        p
    }
    unsafe fn alloc_zeroed(&self, layout: std::alloc::Layout) -> *mut u8 {
        unsafe { std::alloc::System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new: usize) -> *mut u8 {
        let p = unsafe { std::alloc::System.realloc(ptr, layout, new) };
        if p.is_null() {
            out_of_memory(new);
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: OutOfMemoryExits = OutOfMemoryExits;

/// Writes the out-of-memory message with no allocation (plain `write` of stack bytes) and
/// exits 3 at once. `alloc_zeroed` is left out: [`rheoscope::mem::zeroed`] handles its null.
fn out_of_memory(size: usize) -> ! {
    let mut buf = [0u8; 160];
    let mut n = 0;
    let mut put = |b: &[u8]| {
        let k = b.len().min(buf.len() - n);
        buf[n..n + k].copy_from_slice(&b[..k]);
        n += k;
    };
    put(b"error: out of memory: the system refused ");
    let mut digits = [0u8; 20];
    let (mut v, mut d) = (size, digits.len());
    loop {
        d -= 1;
        digits[d] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    put(&digits[d..]);
    put(b" bytes; use a smaller box or fewer cells (snapshots already written are kept)\n");
    // SAFETY: write(2) of an initialised stack buffer, then _exit(2); neither allocates.
    unsafe {
        libc::write(2, buf.as_ptr().cast(), n);
        libc::_exit(3)
    }
}

/// A bench report: one JSON object with `--json`, else its text.
fn print_report<R: serde::Serialize + std::fmt::Display>(json: bool, r: &R) {
    if json {
        println!("{}", serde_json::to_string_pretty(r).expect("JSON"));
    } else {
        print!("{r}");
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = start_ranks(&cli) {
        // Every rank fails alike here: the first speaks.
        if rheoscope::decomp::comm::launched_rank() == 0 {
            rheoscope::note!("error: {e}");
        }
        return ExitCode::from(e.code() as u8);
    }
    let code = match main_inner(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // Only rank 0 speaks for a run over several ranks.
        Err(e) if rheoscope::decomp::comm::rank() != 0 => ExitCode::from(e.code() as u8),
        Err(e) => {
            rheoscope::note!("error: {e}");
            ExitCode::from(e.code() as u8)
        }
    };
    // Ends MPI where the run did not take the transport (one rank, or another command).
    drop(rheoscope::decomp::comm::take());
    code
}

/// Under an MPI launcher: joins the other ranks (a build with the `mpi` feature) or refuses
/// (a build without it would run the same simulation once per rank).
fn start_ranks(cli: &Cli) -> Result<(), AppError> {
    let launched = rheoscope::decomp::comm::launched_ranks();
    let spreads = matches!(
        cli.command,
        Some(Cmd::Run { .. })
            | Some(Cmd::Tui { .. })
            | Some(Cmd::Bench {
                what: BenchWhat::Step,
                ..
            })
    );
    #[cfg(feature = "mpi")]
    if spreads || launched > 1 {
        let mpi = rheoscope::decomp::mpi::Mpi::init()
            .ok_or_else(|| AppError::BadInput("MPI could not be initialised".into()))?;
        rheoscope::decomp::mpi::on_panic_abort();
        rheoscope::decomp::comm::install(Box::new(mpi));
        if !spreads && rheoscope::decomp::comm::ranks() > 1 {
            return Err(AppError::BadInput(
                "only `rheoscope run` and `bench step` spread over MPI ranks; start other commands without mpirun"
                    .into(),
            ));
        }
        return Ok(());
    }
    #[cfg(not(feature = "mpi"))]
    let _ = spreads;
    if launched > 1 {
        return Err(AppError::BadInput(format!(
            "started as one of {launched} MPI ranks, but this rheoscope was built without MPI; build it with `cargo build --release --features mpi` (needs an MPI library and libclang), or run it without mpirun"
        )));
    }
    Ok(())
}
