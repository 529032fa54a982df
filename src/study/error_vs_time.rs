//! `study error-vs-time`: for three validation cases, a ladder of settings (resolution, mesh
//! frequency, IB kernel, collision operator, storage precision), each rung's error against an
//! analytic or finest answer beside the wall-clock seconds it cost (docs/stability.md), so a user
//! can pick the cheapest setting that meets a tolerance.
//!
//! (a) `shear-wave`: the fluid alone; the lowest no-slip shear mode u_x = U sin(πz/L_z) decays as
//!     exp(−ν (π/L_z)² t); error |ν_fit − ν|/ν. No preset can start this state, so these rungs
//!     drive the fluid directly (seconds each) and leave no run folder.
//! (b) `capsule`: a spherical Skalak capsule with C = κ_α/κ_S = 1 (surface Poisson ratio ½), no
//!     bending, in shear at Ca = 0.01, against the small-deformation theory D = (25/4) Ca
//!     (Barthès-Biesel & Rallison 1981); error |D − D_th|/D_th.
//! (c) `rbc`: one soft red blood cell tumbling at the paper's Ca = 0.08; error
//!     |ω̄ − ω̄_ref|/ω̄_ref against the finest run of the ladder, |θ̄ − θ̄_ref| in the table.
//!
//! Rungs of (b) and (c) are ordinary headless runs of the `single-cell` preset with `--set`
//! overrides, one run folder each under DIR; a finished folder is read, not run again.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use super::{exec, quick_or_full, run_or_resume, Exec, Source, StudyFolder, StudyRun};
use crate::fluid::{
    equilibrium, nu_from_tau, Collision, Fluid, FluidParams, InitialFlow, Precision,
};
use crate::headless::{AppError, RunRequest};
use crate::preset::{parse_value, Override};

/// Capillary number of the capsule case, Ca = η γ̇ r/κ_S.
///
/// Convention (docs/model.md): κ_S is the surface Young modulus E_s = 3 G_s of the Skalak law
/// with C = 1 (small-strain shear modulus G_s = κ_S/3, area modulus K_s = κ_S). The linear theory
/// (rigid-sphere traction 5η E·n on a sphere balanced by a Hookean membrane) gives
/// D = (5/4)(2 + ν_s)/(1 + ν_s) η γ̇ r/G_s, i.e. (25/12) η γ̇ r/G_s = (25/4) η γ̇ r/E_s for
/// ν_s = ½: the 25/4 goes with the E_s-based Ca, which is the code's `flow.ca` (Ca = 0.01 is
/// η γ̇ r/G_s = 0.03).
pub const CAPSULE_CA: f64 = 0.01;
/// Particle Reynolds number γ̇ r²/ν of every capsule rung (κ_S follows from it).
pub const CAPSULE_RE: f64 = 0.1;
/// τ of the capsule rungs (ν = ½: a larger ν means fewer steps per strain at a given Re).
pub const CAPSULE_TAU: f64 = 2.0;
/// Capillary number of the RBC case: the paper's soft cells (its presets `paper-ht*-s`).
pub const RBC_CA: f64 = 0.08;

/// The small-deformation Taylor deformation D = (25/4) Ca, Ca = η γ̇ r/κ_S (see [`CAPSULE_CA`]).
pub fn capsule_theory(ca: f64) -> f64 {
    6.25 * ca
}

/// One setting of a ladder.
#[derive(Clone, Debug, PartialEq)]
pub struct Setting {
    /// Cell radius (nodes); for the shear wave, the channel height L_z.
    pub radius: f64,
    /// Mesh frequency (unused by the shear wave).
    pub mesh: usize,
    /// IB kernel 2, 3 or 4 (unused by the shear wave).
    pub kernel: u8,
    /// TRT (Λ = 3/16) instead of BGK.
    pub trt: bool,
    /// f32 population storage.
    pub f32: bool,
}

impl Setting {
    fn new(radius: f64, mesh: usize) -> Setting {
        Setting {
            radius,
            mesh,
            kernel: 2,
            trt: false,
            f32: false,
        }
    }

    /// A short label without commas (the CSV's `setting`), also the run folder's name.
    pub fn label(&self, case: &str) -> String {
        let col = if self.trt { "trt" } else { "bgk" };
        let prec = if self.f32 { "f32" } else { "f64" };
        if case == "shear-wave" {
            format!("Lz{} {col} {prec}", self.radius)
        } else {
            format!(
                "r{} n{} phi{} {col} {prec}",
                self.radius, self.mesh, self.kernel
            )
        }
    }
}

/// One rung's result.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Row {
    /// `shear-wave`, `capsule` or `rbc`.
    pub case: String,
    /// The setting's label.
    pub setting: String,
    /// The error (definition per case; NaN if the run failed).
    pub error: f64,
    /// Wall-clock seconds of the run.
    pub wall_seconds: f64,
    /// The threads the run stepped on (its wall seconds hold for that many cores).
    pub cores: usize,
    /// The measured quantity: ν (a), D (b), ω̄/γ̇ (c).
    pub value: f64,
    /// Its reference: ν, (25/4) Ca, ω̄_ref/γ̇.
    pub reference: f64,
    /// (b): relative change of D over the last strain unit; (c): |θ̄ − θ̄_ref| in degrees.
    pub extra: f64,
    /// (c): θ̄ in degrees.
    pub theta: f64,
    /// Lattice updates (nodes × steps), the cost independent of the machine's load.
    pub updates: f64,
    /// Notes (reference run, failure, not steady).
    pub note: String,
}

/// The ladders of the three cases.
#[derive(Clone, Debug)]
pub struct Ladders {
    /// Quick version?
    pub quick: bool,
    /// (a) settings (radius = L_z).
    pub shear_wave: Vec<Setting>,
    /// (b) settings.
    pub capsule: Vec<Setting>,
    /// (c) settings; the first with the largest radius is the reference.
    pub rbc: Vec<Setting>,
    /// (b) strain.
    pub capsule_strain: f64,
    /// (c) strain and warm-up strain.
    pub rbc_strain: (f64, f64),
}

/// Icosphere frequency with a mean edge of about one lattice spacing: ℓ ≈ 1.2 r/n.
fn sphere_mesh(r: f64) -> usize {
    (1.2 * r).round() as usize
}

/// RBC mesh frequency n ≈ r (edge about one spacing, as the presets).
fn rbc_mesh(r: f64) -> usize {
    r.round() as usize
}

/// Variants of one base setting: the kernels φ3 and φ4, other mesh frequencies, f32 storage.
fn variants(base: &Setting, meshes: &[usize]) -> Vec<Setting> {
    let mut v: Vec<Setting> = [3, 4]
        .iter()
        .map(|&k| Setting {
            kernel: k,
            ..base.clone()
        })
        .collect();
    for &n in meshes {
        v.push(Setting {
            mesh: n,
            ..base.clone()
        });
    }
    v.push(Setting {
        f32: true,
        ..base.clone()
    });
    v
}

/// A radius ladder, BGK then TRT at each radius.
fn both_collisions(radii: &[f64], mesh: fn(f64) -> usize) -> Vec<Setting> {
    radii
        .iter()
        .flat_map(|&r| {
            let s = Setting::new(r, mesh(r));
            [s.clone(), Setting { trt: true, ..s }]
        })
        .collect()
}

impl Ladders {
    /// The quick ladders (minutes here) or the full ones (hours: the RBC at r = 12 alone is
    /// about 2·10¹⁰ lattice updates). Quick: the shear wave to L_z = 64, the capsule to r = 9,
    /// the RBC at r = 4.5, 6, 9 against r = 9 over 14 strain units; full: L_z = 128, r = 12 and
    /// 30 strain units, the RBC variants at r = 6.
    pub fn new(quick: bool) -> Ladders {
        let sw: &[f64] = if quick {
            &[8.0, 16.0, 32.0, 64.0]
        } else {
            &[8.0, 16.0, 32.0, 64.0, 128.0]
        };
        let mut shear_wave = both_collisions(sw, |_| 0);
        shear_wave.push(Setting {
            f32: true,
            ..Setting::new(16.0, 0)
        });
        let cap: &[f64] = if quick {
            &[4.5, 6.0, 9.0]
        } else {
            &[4.5, 6.0, 9.0, 12.0]
        };
        let mut capsule = both_collisions(cap, sphere_mesh);
        capsule.extend(variants(&Setting::new(6.0, sphere_mesh(6.0)), &[5, 9]));
        let rbc_r: &[f64] = if quick {
            &[4.5, 6.0, 9.0]
        } else {
            &[4.5, 6.0, 9.0, 12.0]
        };
        let mut rbc: Vec<Setting> = rbc_r
            .iter()
            .map(|&r| Setting::new(r, rbc_mesh(r)))
            .collect();
        if quick {
            let b = Setting::new(4.5, rbc_mesh(4.5));
            rbc.push(Setting {
                kernel: 4,
                ..b.clone()
            });
            rbc.push(Setting { trt: true, ..b });
        } else {
            let b = Setting::new(6.0, rbc_mesh(6.0));
            rbc.push(Setting {
                trt: true,
                ..b.clone()
            });
            rbc.extend(variants(&b, &[4, 8]));
        }
        Ladders {
            quick,
            shear_wave,
            capsule,
            rbc,
            capsule_strain: 2.0,
            rbc_strain: if quick { (14.0, 2.0) } else { (30.0, 5.0) },
        }
    }
}

fn fluid_params(tau: f64, s: &Setting) -> FluidParams {
    FluidParams {
        tau,
        collision: if s.trt {
            Collision::Trt { magic: 3.0 / 16.0 }
        } else {
            Collision::Bgk
        },
        precision: if s.f32 {
            Precision::F32
        } else {
            Precision::F64
        },
        ..FluidParams::default()
    }
}

/// τ of the shear-wave rungs.
pub const SHEAR_WAVE_TAU: f64 = 0.8;

/// (a) One shear-wave rung in a 16×4×L_z box: the fitted ν, the wall seconds of the stepping and
/// the lattice updates. The rung is repeated until half a second has passed (at most 20 times)
/// and the fastest repetition counts: a single run of a few milliseconds on a loaded machine
/// measures the scheduler, not the setting. The amplitude is the projection of the layer-mean profile on
/// sin(πz/L_z), fitted between ν k² t = 0.2 and 1.0 (the same dimensionless times at every L_z,
/// so the higher modes excited by nothing but round-off play no part).
pub fn shear_wave(s: &Setting) -> (f64, f64, f64) {
    let (mut best, mut total, mut reps) = (f64::INFINITY, 0.0, 0);
    let (mut nu_fit, mut updates) = (f64::NAN, 0.0);
    while total < 0.5 && reps < 20 {
        let (n, w, u) = shear_wave_once(s);
        (nu_fit, updates) = (n, u);
        best = best.min(w);
        total += w;
        reps += 1;
    }
    (nu_fit, best, updates)
}

fn shear_wave_once(s: &Setting) -> (f64, f64, f64) {
    let nz = s.radius.round().max(2.0) as usize;
    let (nx, ny) = (16, 4);
    let params = fluid_params(SHEAR_WAVE_TAU, s);
    let mut f = Fluid::new([nx, ny, nz], &params, 0.0, false, InitialFlow::Rest);
    let kz = std::f64::consts::PI / nz as f64;
    let shape: Vec<f64> = (0..nz).map(|k| (kz * (k as f64 + 0.5)).sin()).collect();
    let mut pops = Vec::with_capacity(19 * nx * ny * nz);
    for &sh in &shape {
        let eq = equilibrium(1.0, [0.01 * sh, 0.0, 0.0]);
        for _ in 0..nx * ny {
            pops.extend_from_slice(&eq);
        }
    }
    f.set_populations(&pops);
    let nu = nu_from_tau(SHEAR_WAVE_TAU);
    let amp = |f: &Fluid| -> f64 {
        let u = f.ux_profile();
        let num: f64 = u.iter().zip(&shape).map(|(a, b)| a * b).sum();
        let den: f64 = shape.iter().map(|b| b * b).sum();
        num / den
    };
    let t1 = (0.2 / (nu * kz * kz)).round() as usize;
    let t2 = (1.0 / (nu * kz * kz)).round() as usize;
    let start = Instant::now();
    for _ in 0..t1 {
        f.step();
    }
    let a1 = amp(&f);
    for _ in t1..t2 {
        f.step();
    }
    let a2 = amp(&f);
    let wall = start.elapsed().as_secs_f64();
    let nu_fit = (a1 / a2).ln() / (kz * kz * (t2 - t1) as f64);
    (nu_fit, wall, (nx * ny * nz * t2) as f64)
}

fn ov(pairs: Vec<(&str, String)>) -> Vec<Override> {
    pairs
        .into_iter()
        .map(|(k, v)| Override {
            key: k.into(),
            value: parse_value(&v),
        })
        .collect()
}

fn common(s: &Setting) -> Vec<(&'static str, String)> {
    let mut v = vec![
        ("cells.radius", format!("{:.1}", s.radius)),
        ("cells.mesh_frequency", format!("{}", s.mesh)),
        ("coupling.kernel", format!("\"phi{}\"", s.kernel)),
        (
            "fluid.collision",
            if s.trt { "\"trt\"" } else { "\"bgk\"" }.to_string(),
        ),
        (
            "fluid.precision",
            if s.f32 { "\"f32\"" } else { "\"f64\"" }.to_string(),
        ),
    ];
    if s.trt {
        v.push(("fluid.magic", format!("{}", 3.0 / 16.0)));
    }
    v
}

fn scaled_box(r: f64, f: [f64; 3]) -> String {
    let n = |x: f64| (x * r).round() as usize;
    format!("[{}, {}, {}]", n(f[0]), n(f[1]), n(f[2]))
}

/// (b) κ_S of a capsule rung: Re = γ̇ r²/ν = Ca κ_S r/(ρ ν²) held at [`CAPSULE_RE`].
pub fn capsule_kappa_s(r: f64) -> f64 {
    let nu = nu_from_tau(CAPSULE_TAU);
    CAPSULE_RE * nu * nu / (CAPSULE_CA * r)
}

/// Steps per strain unit, 1/γ̇ = η r/(Ca κ_S) at ρ = 1.
fn steps_per_strain(tau: f64, r: f64, ca: f64, kappa_s: f64) -> f64 {
    nu_from_tau(tau) * r / (ca * kappa_s)
}

/// (b) The overrides of a capsule rung: a sphere, Skalak with κ_α = κ_S (C = 1), no bending, in a
/// 6r × 5r × 8r box (walls 4 radii from the centre), 20 samples per strain unit.
pub fn capsule_overrides(s: &Setting, strain: f64) -> Vec<Override> {
    let k = capsule_kappa_s(s.radius);
    let every = (steps_per_strain(CAPSULE_TAU, s.radius, CAPSULE_CA, k) / 20.0)
        .round()
        .max(1.0);
    let mut p = common(s);
    p.extend([
        ("cells.shape", "\"sphere\"".to_string()),
        ("cells.shear_law", "\"skalak\"".to_string()),
        ("cells.kappa_s", format!("{k}")),
        ("cells.kappa_alpha", format!("{k}")),
        ("cells.kappa_b", "0.0".to_string()),
        ("cells.orientation", "[0.0, 0.0, 0.0]".to_string()),
        ("flow.ca", format!("{CAPSULE_CA}")),
        ("fluid.tau", format!("{CAPSULE_TAU}")),
        ("box.size", scaled_box(s.radius, [6.0, 5.0, 8.0])),
        ("run.strain", format!("{strain:.1}")),
        ("run.warmup_strain", "0.5".to_string()),
        ("run.sample_every", format!("{every}")),
    ]);
    ov(p)
}

/// (c) The overrides of an RBC rung: the single-cell sweep's cell (κ_S = 0.02, reduced bending
/// 2.5e-3, τ raised so that Re ≤ 0.15) in a 6r × 4r × 6r box (at r = 6 the sweep's box).
pub fn rbc_overrides(s: &Setting, strain: (f64, f64)) -> Vec<Override> {
    let sweep = super::SingleCellSweep {
        ca: vec![RBC_CA],
        radius: s.radius,
        mesh_frequency: s.mesh,
        size: [0; 3],
        kappa_s: 0.02,
        re_max: 0.15,
        strain: strain.0,
        warmup: strain.1,
    };
    let mut o: Vec<Override> = sweep
        .overrides(RBC_CA)
        .into_iter()
        .filter(|o| o.key != "box.size" && o.key != "run.sample_every")
        .collect();
    let every = (steps_per_strain(sweep.tau(RBC_CA), s.radius, RBC_CA, 0.02) / 20.0)
        .round()
        .max(1.0);
    let mut p = common(s);
    p.push(("box.size", scaled_box(s.radius, [6.0, 4.0, 6.0])));
    p.push(("run.sample_every", format!("{every}")));
    o.extend(ov(p));
    o
}

/// A run folder's summary through the shared study run (read, resumed or run). `Err(message)`
/// for a run that was refused or stopped by a health check (the study goes on without it).
fn run_or_read(
    folder: &StudyFolder,
    dir: &Path,
    overrides: Vec<Override>,
) -> Result<Result<serde_json::Value, String>, AppError> {
    let req = RunRequest {
        preset: "single-cell".into(),
        overrides,
        out: Some(dir.to_path_buf()),
        quiet: true,
        ..Default::default()
    };
    match run_or_resume(folder, &req, None) {
        Ok(StudyRun {
            source: Source::Missing,
            ..
        }) => Ok(Err(NOT_FINISHED.into())),
        Ok(StudyRun {
            health_stop: Some(why),
            ..
        }) => Ok(Err(why)),
        Ok(run) => Ok(Ok(run.summary)),
        Err(e @ AppError::Refused(_)) => Ok(Err(e.to_string())),
        Err(e) => Err(e),
    }
}

/// (strain, D = (a − c)/(a + c)) of every sample in a run folder's `timeseries.csv`.
pub fn taylor_series(dir: &Path) -> Result<Vec<(f64, f64)>, AppError> {
    let path = dir.join("timeseries.csv");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| AppError::BadInput(format!("cannot read {}: {e}", path.display())))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| {
        head.iter()
            .position(|h| *h == name)
            .ok_or_else(|| AppError::BadInput(format!("{} has no `{name}` column", path.display())))
    };
    let (is, ia, ic) = (col("strain")?, col("a")?, col("c")?);
    Ok(lines
        .filter_map(|l| {
            let v: Vec<f64> = l
                .split(',')
                .map(|x| x.parse().unwrap_or(f64::NAN))
                .collect();
            let (s, a, c) = (*v.get(is)?, *v.get(ia)?, *v.get(ic)?);
            Some((s, (a - c) / (a + c)))
        })
        .collect())
}

/// Mean of the values with strain in (lo, hi].
fn window_mean(series: &[(f64, f64)], lo: f64, hi: f64) -> f64 {
    let v: Vec<f64> = series
        .iter()
        .filter(|(s, _)| *s > lo && *s <= hi + 1e-9)
        .map(|p| p.1)
        .collect();
    v.iter().sum::<f64>() / v.len() as f64
}

/// D over the last half strain unit and its relative change from the half unit one strain unit
/// earlier (the steadiness check: below 1 % counts as steady).
pub fn steady_taylor(series: &[(f64, f64)], strain: f64) -> (f64, f64) {
    let d_end = window_mean(series, strain - 0.5, strain);
    let d_before = window_mean(series, strain - 1.5, strain - 1.0);
    (d_end, ((d_end - d_before) / d_end).abs())
}

fn get_f(s: &serde_json::Value, k: &str) -> f64 {
    s.get(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN)
}

/// The threads a run folder's summary says it stepped on (0 when the summary predates the key).
fn cores_of(s: &serde_json::Value) -> usize {
    s.get("threads").and_then(|v| v.as_u64()).unwrap_or(0) as usize
}

fn size_of(s: &serde_json::Value) -> f64 {
    s.get("box")
        .and_then(|b| b.as_array())
        .map(|b| b.iter().filter_map(|x| x.as_f64()).product())
        .unwrap_or(f64::NAN)
}

/// The note of a rung that is planned or not finished when collected.
const NOT_FINISHED: &str = "not finished";

fn failed(case: &str, setting: String, why: String) -> Row {
    if why == NOT_FINISHED {
        return Row {
            note: NOT_FINISHED.into(),
            ..failed_row(case, setting)
        };
    }
    eprintln!("study error-vs-time: {case} {setting} failed: {why}");
    Row {
        note: format!("failed: {}", why.lines().next().unwrap_or("")),
        ..failed_row(case, setting)
    }
}

fn failed_row(case: &str, setting: String) -> Row {
    Row {
        case: case.into(),
        setting,
        error: f64::NAN,
        wall_seconds: f64::NAN,
        cores: 0,
        value: f64::NAN,
        reference: f64::NAN,
        extra: f64::NAN,
        theta: f64::NAN,
        updates: f64::NAN,
        note: String::new(),
    }
}

/// Runs the three ladders into `out` and writes `error_vs_time.csv`, `.md`, `.json`, `.png`
/// and `.svg`.
pub fn error_vs_time(quick: bool, rerun_stale: bool, out: &Path) -> Result<Vec<Row>, AppError> {
    let lad = Ladders::new(quick);
    let folder = StudyFolder::open(out, "error-vs-time", quick_or_full(quick), rerun_stale)?;
    let mut rows = Vec::new();
    let nu = nu_from_tau(SHEAR_WAVE_TAU);
    // The shear-wave rungs leave no run folder: they are run when the table is made.
    let shear_wave_rungs = if exec() == Exec::Plan {
        &[][..]
    } else {
        &lad.shear_wave[..]
    };
    for s in shear_wave_rungs {
        let label = s.label("shear-wave");
        let (nu_fit, wall, updates) = shear_wave(s);
        eprintln!("study error-vs-time: shear-wave {label}: ν = {nu_fit:.6} ({wall:.2} s)");
        rows.push(Row {
            case: "shear-wave".into(),
            setting: label,
            error: (nu_fit - nu).abs() / nu,
            wall_seconds: wall,
            cores: rayon::current_num_threads(),
            value: nu_fit,
            reference: nu,
            extra: f64::NAN,
            theta: f64::NAN,
            updates,
            note: String::new(),
        });
    }
    let d_th = capsule_theory(CAPSULE_CA);
    for s in &lad.capsule {
        let label = s.label("capsule");
        let dir = out.join("capsule").join(label.replace(' ', "-"));
        eprintln!("study error-vs-time: capsule {label} → {}", dir.display());
        match run_or_read(&folder, &dir, capsule_overrides(s, lad.capsule_strain))? {
            Ok(sum) => {
                let (d, change) = steady_taylor(&taylor_series(&dir)?, lad.capsule_strain);
                rows.push(Row {
                    case: "capsule".into(),
                    setting: label,
                    error: (d - d_th).abs() / d_th,
                    wall_seconds: get_f(&sum, "wall_seconds"),
                    cores: cores_of(&sum),
                    value: d,
                    reference: d_th,
                    extra: change,
                    theta: f64::NAN,
                    updates: size_of(&sum) * get_f(&sum, "steps"),
                    note: if change < 0.01 {
                        String::new()
                    } else {
                        format!("not steady: D changed {:.1} %", 100.0 * change)
                    },
                });
            }
            Err(why) => rows.push(failed("capsule", label, why)),
        }
    }
    let mut rbc = Vec::new();
    for s in &lad.rbc {
        let label = s.label("rbc");
        let dir = out.join("rbc").join(label.replace(' ', "-"));
        eprintln!("study error-vs-time: rbc {label} → {}", dir.display());
        rbc.push(
            match run_or_read(&folder, &dir, rbc_overrides(s, lad.rbc_strain))? {
                Ok(sum) => Row {
                    case: "rbc".into(),
                    setting: label,
                    error: f64::NAN,
                    wall_seconds: get_f(&sum, "wall_seconds"),
                    cores: cores_of(&sum),
                    value: get_f(&sum, "omega_over_shear"),
                    reference: f64::NAN,
                    extra: f64::NAN,
                    theta: get_f(&sum, "theta_mean_deg"),
                    updates: size_of(&sum) * get_f(&sum, "steps"),
                    note: String::new(),
                },
                Err(why) => failed("rbc", label, why),
            },
        );
    }
    // The reference: the first rung of the largest radius (φ2, BGK, f64, n ≈ r).
    let r_max = lad.rbc.iter().map(|s| s.radius).fold(0.0, f64::max);
    let iref = lad.rbc.iter().position(|s| s.radius == r_max).unwrap_or(0);
    let (w_ref, t_ref) = (rbc[iref].value, rbc[iref].theta);
    for (i, r) in rbc.iter_mut().enumerate() {
        r.reference = w_ref;
        r.error = (r.value - w_ref).abs() / w_ref.abs();
        r.extra = (r.theta - t_ref).abs();
        if i == iref {
            r.note = "reference (finest)".into();
        }
    }
    rows.extend(rbc);
    if exec() == Exec::Plan {
        return Ok(rows);
    }
    write_outputs(out, &lad, &rows)?;
    Ok(rows)
}

/// Within a case: is the costliest rung (by wall seconds, the RBC reference left out) the most
/// accurate? Returns (costliest setting, most accurate setting).
pub fn costliest_and_best(rows: &[Row], case: &str) -> Option<(String, String)> {
    let r: Vec<&Row> = rows
        .iter()
        .filter(|r| r.case == case && r.error.is_finite() && !r.note.starts_with("reference"))
        .collect();
    let cost = r
        .iter()
        .max_by(|a, b| a.wall_seconds.total_cmp(&b.wall_seconds))?;
    let best = r.iter().min_by(|a, b| a.error.total_cmp(&b.error))?;
    Some((cost.setting.clone(), best.setting.clone()))
}

fn write_outputs(out: &Path, lad: &Ladders, rows: &[Row]) -> Result<(), AppError> {
    let mut csv = String::from("case,setting,error,wall_seconds,cores\n");
    for r in rows {
        let _ = writeln!(
            csv,
            "{},{},{:e},{:.6},{}",
            r.case, r.setting, r.error, r.wall_seconds, r.cores
        );
    }
    let f = |x: f64, d: usize| {
        if x.is_finite() {
            format!("{x:.d$}")
        } else {
            "–".into()
        }
    };
    let (rs, rw) = lad.rbc_strain;
    let mut md = format!(
        "Error against wall-clock time ({}; wall seconds on the `cores` threads each run had, updates = nodes × steps).\n\n\
         - shear-wave: lowest no-slip shear mode in 16×4×L_z, τ = {SHEAR_WAVE_TAU}; error |ν_fit − ν|/ν.\n\
         - capsule: sphere, Skalak C = 1, no bending, Ca = η γ̇ r/κ_S = {CAPSULE_CA} (κ_S = E_s = 3 G_s), Re = {CAPSULE_RE}, τ = {CAPSULE_TAU}, box 6r×5r×8r, strain {}; D = (a − c)/(a + c) over the last half strain unit; error |D − (25/4) Ca|/((25/4) Ca), (25/4) Ca = {:.4}; \"ΔD\" is D's relative change over the last strain unit (steady: < 1 %).\n\
         - rbc: soft RBC (κ_S = 0.02, reduced bending 2.5e-3, Re ≤ 0.15), Ca = {RBC_CA}, box 6r×4r×6r, strain {rs} (averages after {rw}); error |ω̄ − ω̄_ref|/ω̄_ref against the finest run, r = {}{}; \"Δθ̄\" = |θ̄ − θ̄_ref|.\n\n\
         | case | setting | error | wall s | cores | updates | value | reference | ΔD / Δθ̄ (°) | θ̄ (°) | note |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
        if lad.quick { "`--quick`: smaller ladders" } else { "full ladders" },
        lad.capsule_strain,
        capsule_theory(CAPSULE_CA),
        lad.rbc.iter().map(|s| s.radius).fold(0.0, f64::max),
        if lad.quick { " (quick: r = 4.5, 6, 9 against r = 9 over 14 strain units, not the full ladder's r = 12 over 30)" } else { "" },
    );
    for r in rows {
        let extra = match r.case.as_str() {
            "capsule" => format!("{} %", f(100.0 * r.extra, 2)),
            "rbc" => f(r.extra, 2),
            _ => "".into(),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {:.2e} | {} | {} | {} | {} | {} |",
            r.case,
            r.setting,
            if r.error.is_finite() {
                format!("{:.2e}", r.error)
            } else {
                "–".into()
            },
            f(r.wall_seconds, if r.wall_seconds < 10.0 { 3 } else { 1 }),
            r.cores,
            r.updates,
            f(r.value, 5),
            f(r.reference, 5),
            extra,
            f(r.theta, 1),
            r.note
        );
    }
    md.push('\n');
    for case in ["shear-wave", "capsule", "rbc"] {
        if let Some((cost, best)) = costliest_and_best(rows, case) {
            let _ = writeln!(
                md,
                "- {case}: costliest setting `{cost}`; most accurate `{best}`{}",
                if cost == best {
                    " — the costliest is the most accurate."
                } else {
                    " — not the same (docs/validation.md says why)."
                }
            );
        }
    }
    crate::io::write_atomic(&out.join("error_vs_time.csv"), csv.as_bytes())?;
    crate::io::write_atomic(&out.join("error_vs_time.md"), md.as_bytes())?;
    let json = serde_json::to_string_pretty(rows).unwrap_or_default();
    crate::io::write_atomic(&out.join("error_vs_time.json"), json.as_bytes())?;
    plot(out, rows)?;
    print!("{md}");
    Ok(())
}

/// log10 error against log10 wall seconds, one dot per rung and one colour per case (the RBC
/// reference, error 0, left out): `error_vs_time.png/.svg`. A one-point line is drawn as a dot,
/// and the plot colours lines by position, so empty lines pad each dot to its case's colour.
fn plot(out: &Path, rows: &[Row]) -> Result<(), AppError> {
    use crate::io::plot::{Line, Panel};
    let dots = |cases: &[(&str, &str)], err: &dyn Fn(&Row) -> f64| -> Vec<Line> {
        let mut lines: Vec<Line> = Vec::new();
        for (c, (case, label)) in cases.iter().enumerate() {
            let mut first = true;
            for r in rows.iter().filter(|r| r.case == *case) {
                let p = (r.wall_seconds.log10(), err(r).log10());
                if !(p.0.is_finite() && p.1.is_finite()) {
                    continue;
                }
                while lines.len() % 4 != c {
                    lines.push(Line {
                        label: String::new(),
                        points: Vec::new(),
                        dashed: false,
                    });
                }
                lines.push(Line {
                    label: if first {
                        label.to_string()
                    } else {
                        String::new()
                    },
                    points: vec![p],
                    dashed: false,
                });
                first = false;
            }
        }
        lines
    };
    let panels = [
        Panel {
            title: "error against wall-clock time".into(),
            x_label: "log10 wall seconds".into(),
            y_label: "log10 error".into(),
            lines: dots(
                &[
                    ("shear-wave", "shear wave |nu - nu0|/nu0"),
                    ("capsule", "capsule |D - 25Ca/4|/(25Ca/4)"),
                    ("rbc", "RBC |w - w_ref|/w_ref"),
                ],
                &|r| r.error,
            ),
        },
        Panel {
            title: "RBC inclination against the finest run".into(),
            x_label: "log10 wall seconds".into(),
            y_label: "log10 |theta - theta_ref| (deg)".into(),
            lines: dots(&[("rbc", "RBC |theta - theta_ref|")], &|r| r.extra),
        },
    ];
    crate::io::plot::write(out, "error_vs_time", &panels, 2)?;
    Ok(())
}
