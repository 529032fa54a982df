//! Multi-run studies: validation ladders and sweeps, each a sequence of ordinary headless runs
//! (one run folder each) followed by a table, a CSV and a plot.

pub mod error_vs_time;
pub mod folder;
pub mod paper;
pub mod resume;
pub mod slurm;
pub mod stability;

pub use folder::{quick_or_full, StudyFolder, RESULTS_VERSION};
pub use resume::{exec, run_or_resume, with_exec, Exec, Source, StudyRun};

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::headless::{AppError, RunRequest};
use crate::preset::{parse_value, Override};

/// Jeffery's tumbling rate of a rigid ellipsoid of aspect ratio p = a/c: 1/(p + 1/p).
pub fn jeffery(p: f64) -> f64 {
    1.0 / (p + 1.0 / p)
}

/// The paper's undeformed-cell aspect ratio a/c = 1.1/0.36 (its Fig. 3).
pub const RBC_ASPECT: f64 = 1.1 / 0.36;

/// One point of the single-cell sweep.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SingleCellPoint {
    /// Bare capillary number.
    pub ca: f64,
    /// Relaxation time used.
    pub tau: f64,
    /// Particle Reynolds number γ̇ r²/ν.
    pub re: f64,
    /// ω̄/γ̇.
    pub omega_over_shear: Option<f64>,
    /// ω*/γ̇.
    pub omega_star_over_shear: Option<f64>,
    /// θ̄ in degrees.
    pub theta_mean_deg: Option<f64>,
    /// Mean Taylor deformation D_a.
    pub taylor_d_mean: Option<f64>,
    /// Flips of ô.
    pub flips_ie: Option<u64>,
    /// Flips of î.
    pub flips_orient: Option<u64>,
    /// flips_ie / flips_orient.
    pub flip_ratio: Option<f64>,
    /// Largest volume drift.
    pub volume_drift_max: Option<f64>,
    /// Wall-clock seconds of the run.
    pub wall_seconds: f64,
}

/// Settings of the single-cell sweep.
#[derive(Clone, Debug)]
pub struct SingleCellSweep {
    /// Capillary numbers.
    pub ca: Vec<f64>,
    /// Cell radius (nodes).
    pub radius: f64,
    /// Mesh frequency.
    pub mesh_frequency: usize,
    /// Box.
    pub size: [usize; 3],
    /// Shear modulus (the soft cell's 0.02); κ_B keeps the reduced bending 2.5e-3.
    pub kappa_s: f64,
    /// Largest particle Reynolds number allowed: τ is raised where needed to stay below it.
    pub re_max: f64,
    /// Total strain and warm-up strain.
    pub strain: f64,
    /// Warm-up strain (not averaged).
    pub warmup: f64,
}

/// The single-cell study's modes: `quick`, `full`, and `tiny` (three Ca, the coarse default
/// cell for four strain units: seconds, a smoke test of the machinery, not of the physics).
pub const SINGLE_CELL_MODES: [&str; 3] = ["quick", "full", "tiny"];

impl SingleCellSweep {
    /// The sweep of a mode in [`SINGLE_CELL_MODES`].
    pub fn of_mode(mode: &str) -> SingleCellSweep {
        match mode {
            "tiny" => SingleCellSweep {
                ca: vec![0.05, 0.2, 0.5],
                radius: 4.0,
                mesh_frequency: 4,
                size: [24, 16, 24],
                kappa_s: 0.02,
                re_max: 0.15,
                strain: 4.0,
                warmup: 1.0,
            },
            m => SingleCellSweep::new(m == "quick"),
        }
    }

    /// The quick version (r = 6, n = 6, a 36×24×36 box: minutes here) or the paper's resolution
    /// (r = 9, n = 9 in 64×48×64, the `single-cell-ca*` presets' setup).
    pub fn new(quick: bool) -> SingleCellSweep {
        let ca = vec![0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5];
        if quick {
            SingleCellSweep {
                ca,
                radius: 6.0,
                mesh_frequency: 6,
                size: [36, 24, 36],
                kappa_s: 0.02,
                re_max: 0.15,
                strain: 30.0,
                warmup: 5.0,
            }
        } else {
            SingleCellSweep {
                ca,
                radius: 9.0,
                mesh_frequency: 9,
                size: [64, 48, 64],
                kappa_s: 0.02,
                re_max: 0.15,
                strain: 30.0,
                warmup: 5.0,
            }
        }
    }

    /// τ for a capillary number: ν = max(1/6, √(Ca κ_S r / Re_max)), since
    /// Re = γ̇ r²/ν = Ca κ_S r / ν² at ρ = 1.
    pub fn tau(&self, ca: f64) -> f64 {
        let nu = (ca * self.kappa_s * self.radius / self.re_max)
            .sqrt()
            .max(1.0 / 6.0);
        0.5 + 3.0 * nu
    }

    /// The `--set` overrides of one run (on the `single-cell` preset).
    pub fn overrides(&self, ca: f64) -> Vec<Override> {
        let r = self.radius;
        let kb = 2.5e-3 * self.kappa_s * r * r;
        let [nx, ny, nz] = self.size;
        [
            ("flow.ca", format!("{ca}")),
            ("fluid.tau", format!("{}", self.tau(ca))),
            ("cells.radius", format!("{r:.1}")),
            ("cells.mesh_frequency", format!("{}", self.mesh_frequency)),
            ("cells.kappa_s", format!("{}", self.kappa_s)),
            ("cells.kappa_b", format!("{kb}")),
            ("box.size", format!("[{nx}, {ny}, {nz}]")),
            ("run.strain", format!("{:.1}", self.strain)),
            ("run.warmup_strain", format!("{:.1}", self.warmup)),
            ("run.sample_every", "20".to_string()),
        ]
        .into_iter()
        .map(|(k, v)| Override {
            key: k.into(),
            value: parse_value(&v),
        })
        .collect()
    }
}

fn get_f(s: &serde_json::Value, k: &str) -> Option<f64> {
    s.get(k).and_then(|v| v.as_f64())
}

/// Runs the single-cell Ca sweep into `out` and writes `single_cell.csv` and `single_cell.md`
/// (`rerun_stale`: run the runs of another results version again, see [`StudyFolder`]).
pub fn single_cell(
    quick: bool,
    rerun_stale: bool,
    out: &Path,
) -> Result<Vec<SingleCellPoint>, AppError> {
    single_cell_in(quick_or_full(quick), rerun_stale, out)
}

/// [`single_cell`] in a mode of [`SINGLE_CELL_MODES`].
pub fn single_cell_in(
    mode: &str,
    rerun_stale: bool,
    out: &Path,
) -> Result<Vec<SingleCellPoint>, AppError> {
    let sweep = SingleCellSweep::of_mode(mode);
    let folder = StudyFolder::open(out, "single-cell", mode, rerun_stale)?;
    let mut points = Vec::new();
    for &ca in &sweep.ca {
        let dir: PathBuf = out.join(format!("ca{ca}"));
        if exec() == Exec::Run {
            eprintln!(
                "study single-cell: Ca = {ca} (τ = {:.3}) → {}",
                sweep.tau(ca),
                dir.display()
            );
        }
        let req = RunRequest {
            preset: "single-cell".into(),
            overrides: sweep.overrides(ca),
            out: Some(dir.clone()),
            quiet: true,
            ..Default::default()
        };
        let run = run_or_resume(&folder, &req, None)?;
        if run.source == Source::Missing {
            continue;
        }
        if let Some(why) = run.health_stop {
            return Err(AppError::Unstable(format!(
                "{why}; results so far in {}",
                dir.display()
            )));
        }
        let s = run.summary;
        let g = get_f(&s, "shear_rate").unwrap_or(0.0);
        let nu = (sweep.tau(ca) - 0.5) / 3.0;
        points.push(SingleCellPoint {
            ca,
            tau: sweep.tau(ca),
            re: g * sweep.radius * sweep.radius / nu,
            omega_over_shear: get_f(&s, "omega_over_shear"),
            omega_star_over_shear: get_f(&s, "omega_star_over_shear"),
            theta_mean_deg: get_f(&s, "theta_mean_deg"),
            taylor_d_mean: get_f(&s, "taylor_d_mean"),
            flips_ie: s.get("flips_ie").and_then(|v| v.as_u64()),
            flips_orient: s.get("flips_orient").and_then(|v| v.as_u64()),
            flip_ratio: get_f(&s, "flip_ratio"),
            volume_drift_max: get_f(&s, "volume_drift_max"),
            wall_seconds: get_f(&s, "wall_seconds").unwrap_or(0.0),
        });
    }
    if exec() == Exec::Plan {
        return Ok(points);
    }
    let opt =
        |v: Option<f64>, d: usize| v.map(|x| format!("{x:.d$}")).unwrap_or_else(|| "–".into());
    let mut csv = String::from("ca,tau,re,omega_over_shear,omega_star_over_shear,theta_mean_deg,taylor_d_mean,flips_ie,flips_orient,flip_ratio,volume_drift_max,wall_seconds\n");
    let mut md = format!(
        "Single cell, r = {}, n = {}, box {:?}, κ_S = {}, reduced bending 2.5e-3, strain {} (averages after {}). Jeffery (rigid, p = 1.1/0.36): ω̄/γ̇ = {:.4}.\n\n| Ca | τ | Re | ω̄/γ̇ | ω*/γ̇ | θ̄ (°) | D_a | flips ô / î | volume drift | s |\n|---|---|---|---|---|---|---|---|---|---|\n",
        sweep.radius, sweep.mesh_frequency, sweep.size, sweep.kappa_s, sweep.strain, sweep.warmup, jeffery(RBC_ASPECT)
    );
    for p in &points {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            p.ca,
            p.tau,
            p.re,
            opt(p.omega_over_shear, 6),
            opt(p.omega_star_over_shear, 6),
            opt(p.theta_mean_deg, 3),
            opt(p.taylor_d_mean, 6),
            p.flips_ie.map(|v| v.to_string()).unwrap_or_default(),
            p.flips_orient.map(|v| v.to_string()).unwrap_or_default(),
            opt(p.flip_ratio, 3),
            opt(p.volume_drift_max, 6),
            p.wall_seconds
        );
        let _ = writeln!(
            md,
            "| {} | {:.3} | {:.3} | {} | {} | {} | {} | {} / {} | {} | {:.0} |",
            p.ca,
            p.tau,
            p.re,
            opt(p.omega_over_shear, 3),
            opt(p.omega_star_over_shear, 3),
            opt(p.theta_mean_deg, 1),
            opt(p.taylor_d_mean, 3),
            p.flips_ie.unwrap_or(0),
            p.flips_orient.unwrap_or(0),
            opt(p.volume_drift_max.map(|v| v * 100.0), 2) + " %",
            p.wall_seconds
        );
    }
    crate::io::write_atomic(&out.join("single_cell.csv"), csv.as_bytes())?;
    crate::io::write_atomic(&out.join("single_cell.md"), md.as_bytes())?;
    plot_single_cell(out, &points)?;
    print!("{md}");
    Ok(points)
}

/// ω̄/γ̇ and ω*/γ̇, θ̄ and D_a against Ca, with Jeffery's rigid value: `single_cell.png/.svg`.
fn plot_single_cell(out: &Path, points: &[SingleCellPoint]) -> Result<(), AppError> {
    use crate::io::plot::{Line, Panel};
    let series = |f: &dyn Fn(&SingleCellPoint) -> Option<f64>| -> Vec<(f64, f64)> {
        points
            .iter()
            .map(|p| (p.ca, f(p).unwrap_or(f64::NAN)))
            .collect()
    };
    let line = |label: &str, points: Vec<(f64, f64)>, dashed: bool| Line {
        label: label.into(),
        points,
        dashed,
    };
    let (c0, c1) = (
        points.first().map(|p| p.ca).unwrap_or(0.0),
        points.last().map(|p| p.ca).unwrap_or(1.0),
    );
    let panels = [
        Panel {
            title: "tumbling frequency and membrane rotation".into(),
            x_label: "Ca".into(),
            y_label: "rate / shear rate".into(),
            lines: vec![
                line(
                    "tumbling omega/shear",
                    series(&|p| p.omega_over_shear),
                    false,
                ),
                line(
                    "membrane omega*/shear",
                    series(&|p| p.omega_star_over_shear),
                    false,
                ),
                line(
                    "Jeffery, rigid p = 1.1/0.36",
                    vec![(c0, jeffery(RBC_ASPECT)), (c1, jeffery(RBC_ASPECT))],
                    true,
                ),
            ],
        },
        Panel {
            title: "inclination".into(),
            x_label: "Ca".into(),
            y_label: "theta (deg)".into(),
            lines: vec![line(
                "mean inclination",
                series(&|p| p.theta_mean_deg),
                false,
            )],
        },
        Panel {
            title: "Taylor deformation".into(),
            x_label: "Ca".into(),
            y_label: "D_a".into(),
            lines: vec![line("mean D_a", series(&|p| p.taylor_d_mean), false)],
        },
    ];
    crate::io::plot::write(out, "single_cell", &panels, 3)?;
    Ok(())
}
