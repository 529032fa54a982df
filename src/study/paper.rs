//! The paper's Figs. 2, 4, 8 and 9: the Ca sweep of dense suspensions at several haematocrits
//! (soft and rigid cells) beside the single cell, as ordinary headless runs (one folder each),
//! then `paper.csv`, `paper.md` and `fig2/4/8/9.png/.svg` with the paper's fits.
//!
//! Ca is varied through the shear rate at fixed moduli, as in the paper (two rigidities, the
//! wall speed set). τ is chosen per run so that every run has the same particle Reynolds
//! number Re = γ̇ r²/ν = Ca κ_S r/ν²: at fixed τ a small Ca costs 1/Ca steps per strain, at fixed
//! Re only 1/√Ca, and inertia stays equally small everywhere (the paper neglects it).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::{jeffery, RBC_ASPECT};
use crate::headless::{self, AppError, RunRequest};
use crate::io::plot::{Line, Panel, Style};
use crate::preset::{parse_value, Override};

/// The paper's critical effective capillary number of the tumbling-to-tank-treading crossover.
pub const CA_STAR_CR: f64 = 0.2;

/// Smallest τ used (BGK grows fragile below about 0.55, docs/stability.md).
pub const TAU_MIN: f64 = 0.55;

/// The paper's Fig. 2 fits (Ht, a, b, c) of "η/η0 = a + b Ca^c".
pub const VISCOSITY_FITS: [(f64, f64, f64, f64); 4] = [
    (0.35, 0.0, 2.0, 0.78),
    (0.45, 0.004, 2.4, 0.73),
    (0.55, 0.015, 3.4, 0.72),
    (0.65, 0.043, 5.0, 0.71),
];

/// The paper's viscosity fit at `ht` read as a stress law (docs/model.md): Ca* = a + b Ca^c, so
/// η/η0 = a/Ca + b Ca^(c−1); None for a haematocrit the paper did not fit.
pub fn paper_eta_rel(ht: f64, ca: f64) -> Option<f64> {
    VISCOSITY_FITS
        .iter()
        .find(|f| (f.0 - ht).abs() < 0.02)
        .map(|&(_, a, b, c)| a / ca + b * ca.powf(c - 1.0))
}

/// The paper's Fig. 9 fit a/b|max − 1 = 0.89 Ca*^0.9, as the Taylor deformation D = (a/b − 1)/(a/b + 1).
pub fn paper_taylor_d(ca_star: f64) -> f64 {
    let x = 0.89 * ca_star.powf(0.9);
    x / (2.0 + x)
}

/// Least-squares power law y = A x^B through the points with x, y > 0: (A, B), or None with
/// fewer than two such points (or all x equal).
pub fn power_fit(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let p: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if p.len() < 2 {
        return None;
    }
    let n = p.len() as f64;
    let (mx, my) = (
        p.iter().map(|q| q.0).sum::<f64>() / n,
        p.iter().map(|q| q.1).sum::<f64>() / n,
    );
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let b = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum::<f64>() / sxx;
    Some(((my - b * mx).exp(), b))
}

/// The x where y(x) first falls through `level` between neighbouring points (sorted by x),
/// interpolated linearly in ln x; None if it never does.
pub fn crossing(points: &[(f64, f64)], level: f64) -> Option<f64> {
    let mut p: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, y)| *x > 0.0 && y.is_finite())
        .collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    p.windows(2).find_map(|w| {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        (y0 >= level && y1 < level).then(|| {
            let t = (y0 - level) / (y0 - y1);
            (x0.ln() + t * (x1.ln() - x0.ln())).exp()
        })
    })
}

/// τ at the sweep's Reynolds number: ν = √(Ca κ_S r/Re), τ = ½ + 3ν, at least [`TAU_MIN`].
pub fn tau_for(ca: f64, kappa_s: f64, radius: f64, re: f64) -> f64 {
    (0.5 + 3.0 * (ca * kappa_s * radius / re).sqrt()).max(TAU_MIN)
}

/// Steps per unit strain: 1/γ̇ with γ̇ = Ca κ_S/(η0 r), η0 = ν = (τ − ½)/3 at ρ = 1.
pub fn steps_per_strain(ca: f64, kappa_s: f64, radius: f64, tau: f64) -> f64 {
    (tau - 0.5) / 3.0 * radius / (ca * kappa_s)
}

/// One series: a preset at one haematocrit and stiffness (or the single cell), over Ca and seeds.
#[derive(Clone, Debug)]
pub struct Series {
    /// Folder and table label (`ht35-s`, `single`).
    pub label: String,
    /// Preset run.
    pub preset: String,
    /// Nominal haematocrit (None: the single cell).
    pub ht: Option<f64>,
    /// Rigid cells (κ_S three times the soft one), the paper's `r`.
    pub rigid: bool,
    /// Shear modulus.
    pub kappa_s: f64,
    /// Bare capillary numbers.
    pub ca: Vec<f64>,
    /// Seeds (independent initial placements).
    pub seeds: Vec<u64>,
    /// Overrides beyond Ca, τ and the run length.
    pub extra: Vec<(String, String)>,
    /// Total strain and warm-up strain.
    pub strain: f64,
    /// Warm-up strain (not averaged).
    pub warmup: f64,
    /// Free cells per run, for the cost estimate (the paper's counts; 1 for the single cell).
    pub cells: usize,
}

/// The sweep: its series, the cell radius and the Reynolds number all runs share.
#[derive(Clone, Debug)]
pub struct PaperSweep {
    /// Quick (coarse cells, small box) or the paper's setup.
    pub quick: bool,
    /// Cell radius (nodes).
    pub radius: f64,
    /// Particle Reynolds number of every run.
    pub re: f64,
    /// The series.
    pub series: Vec<Series>,
}

fn sv(k: &str, v: String) -> (String, String) {
    (k.to_string(), v)
}

impl PaperSweep {
    /// Quick: the `suspension` preset (30³, r = 6, n = 6 cells) at Ht 35 % and 45 % (soft), 35 %
    /// rigid at two Ca, and the r = 6 single cell; one seed. Full: the `paper-ht*-{s,r}` presets
    /// (100×100×160, r = 9, wall layers) at all four haematocrits with the paper's 10 (soft) and
    /// 5 (rigid) seeds, and the r = 9 single cell of the `single-cell-ca*` presets.
    pub fn new(quick: bool) -> PaperSweep {
        let mut series = Vec::new();
        if quick {
            // Re = 0.432 is the `suspension` preset's own (τ = 1 at Ca = 0.1, r = 6), so the
            // 35 % soft run at Ca = 0.1 is that preset run longer.
            let radius = 6.0;
            let ca = vec![0.005, 0.01, 0.02, 0.05, 0.1];
            for (ht, rigid, ca) in [
                (0.35, false, ca.clone()),
                (0.45, false, ca.clone()),
                (0.35, true, vec![0.02, 0.1]),
            ] {
                let ks = if rigid { 0.06 } else { 0.02 };
                series.push(Series {
                    label: format!("ht{:.0}-{}", ht * 100.0, if rigid { "r" } else { "s" }),
                    preset: "suspension".into(),
                    ht: Some(ht),
                    rigid,
                    kappa_s: ks,
                    ca,
                    seeds: vec![1],
                    // The preset's r = 6, n = 6 cells in 30³ (r = 4 cells fold at 45 %).
                    extra: vec![
                        sv("cells.hematocrit", format!("{ht}")),
                        sv("cells.kappa_s", format!("{ks}")),
                        sv(
                            "cells.kappa_b",
                            format!("{}", 2.5e-3 * ks * radius * radius),
                        ),
                    ],
                    // A Jeffery half-turn of a free cell is ≈ 11 strain: 20 strain averaged.
                    strain: 25.0,
                    warmup: 5.0,
                    // An r = 6 cell holds about 335 nodes³.
                    cells: (ht * 30f64.powi(3) / 335.0).round() as usize,
                });
            }
            series.push(Series {
                label: "single".into(),
                preset: "single-cell".into(),
                ht: None,
                rigid: false,
                kappa_s: 0.02,
                ca: vec![0.02, 0.05, 0.1, 0.2, 0.4],
                seeds: vec![1],
                // The suspension cells' resolution, in the single-cell study's quick box.
                extra: vec![
                    sv("cells.radius", format!("{radius:.1}")),
                    sv("cells.mesh_frequency", "6".into()),
                    sv(
                        "cells.kappa_b",
                        format!("{}", 2.5e-3 * 0.02 * radius * radius),
                    ),
                    sv("box.size", "[36, 24, 36]".into()),
                ],
                strain: 20.0,
                warmup: 2.0,
                cells: 1,
            });
            PaperSweep {
                quick,
                radius,
                re: 0.432,
                series,
            }
        } else {
            // The paper's Ca values are not in its text; these span its Ca* range 0.03–0.5
            // through its own viscosity fits (Ca* = 0.027 at 35 %, Ca = 0.004; 1.1 at 65 %, 0.12).
            let ca = vec![0.004, 0.008, 0.015, 0.03, 0.06, 0.12];
            for (ht, count) in [(35, 494), (45, 635), (55, 776), (65, 917)] {
                for rigid in [false, true] {
                    series.push(Series {
                        label: format!("ht{ht}-{}", if rigid { "r" } else { "s" }),
                        preset: format!("paper-ht{ht}-{}", if rigid { "r" } else { "s" }),
                        ht: Some(ht as f64 / 100.0),
                        rigid,
                        kappa_s: if rigid { 0.06 } else { 0.02 },
                        ca: ca.clone(),
                        seeds: (1..=if rigid { 5 } else { 10 }).collect(),
                        extra: vec![],
                        strain: 20.0,
                        warmup: 5.0,
                        cells: count,
                    });
                }
            }
            series.push(Series {
                label: "single".into(),
                preset: "single-cell".into(),
                ht: None,
                rigid: false,
                kappa_s: 0.02,
                ca: vec![0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5],
                seeds: vec![1],
                extra: vec![
                    sv("cells.radius", "9.0".into()),
                    sv("cells.mesh_frequency", "9".into()),
                    sv("cells.kappa_b", format!("{}", 2.5e-3 * 0.02 * 81.0)),
                    sv("box.size", "[64, 48, 64]".into()),
                ],
                strain: 30.0,
                warmup: 5.0,
                cells: 1,
            });
            // Re 0.15: the `paper-ht*` presets' own (0.13–0.17 at Ca = 0.08).
            PaperSweep {
                quick,
                radius: 9.0,
                re: 0.15,
                series,
            }
        }
    }

    /// Every run of the sweep, in order.
    pub fn runs(&self) -> Vec<RunSpec> {
        let mut out = Vec::new();
        for (si, s) in self.series.iter().enumerate() {
            for &ca in &s.ca {
                for &seed in &s.seeds {
                    let tau = tau_for(ca, s.kappa_s, self.radius, self.re);
                    let mut kv = vec![
                        sv("flow.ca", format!("{ca}")),
                        sv("fluid.tau", format!("{tau:.6}")),
                        sv("run.strain", format!("{:.1}", s.strain)),
                        sv("run.warmup_strain", format!("{:.1}", s.warmup)),
                    ];
                    kv.extend(s.extra.iter().cloned());
                    let steps = (s.strain * steps_per_strain(ca, s.kappa_s, self.radius, tau))
                        .ceil() as u64;
                    out.push(RunSpec {
                        series: si,
                        ca,
                        seed,
                        tau,
                        steps,
                        folder: format!("{}/ca{ca}-seed{seed}", s.label),
                        overrides: kv
                            .into_iter()
                            .map(|(k, v)| Override {
                                key: k,
                                value: parse_value(&v),
                            })
                            .collect(),
                    });
                }
            }
        }
        out
    }
}

/// One run of the sweep.
#[derive(Clone, Debug)]
pub struct RunSpec {
    /// Index of its series.
    pub series: usize,
    /// Bare Ca.
    pub ca: f64,
    /// Seed.
    pub seed: u64,
    /// τ used.
    pub tau: f64,
    /// Steps (strain × 1/γ̇).
    pub steps: u64,
    /// Run folder relative to the study folder.
    pub folder: String,
    /// The `--set` overrides.
    pub overrides: Vec<Override>,
}

/// One row of `paper.csv`: a run's results.
#[derive(Clone, Debug, Default)]
pub struct Row {
    /// Series label.
    pub series: String,
    /// Nominal haematocrit (NaN: single cell).
    pub ht: f64,
    /// Measured haematocrit of the box.
    pub ht_measured: Option<f64>,
    /// Rigid cells.
    pub rigid: bool,
    /// Seed.
    pub seed: u64,
    /// Bare Ca.
    pub ca: f64,
    /// τ.
    pub tau: f64,
    /// Steps run.
    pub steps: u64,
    /// Effective Ca* = σ_xz r/κ_S (the single cell: its bare Ca, the paper's dilute limit).
    pub ca_eff: Option<f64>,
    /// η/η0 from the central region: σ_xz/(η0 γ̇_c), the paper's definition.
    pub eta_rel: Option<f64>,
    /// The box's apparent viscosity σ_xz/(η0 · 2U/L_z) = Ca*/Ca.
    pub eta_wall: Option<f64>,
    /// Central shear rate over the nominal 2U/L_z (1 for a linear profile, as in the paper).
    pub shear_ratio: Option<f64>,
    /// ω̄/γ̇_c: the tumbling rate over the shear rate the central cells feel.
    pub omega_over_shear: Option<f64>,
    /// ω*/γ̇_c.
    pub omega_star_over_shear: Option<f64>,
    /// ω̄ over the nominal shear rate (the run's own `omega_over_shear`).
    pub omega_over_nominal: Option<f64>,
    /// Q_>.
    pub order_q: Option<f64>,
    /// θ̄ (degrees).
    pub theta_mean_deg: Option<f64>,
    /// D_a^max.
    pub taylor_d_mode: Option<f64>,
    /// a/b at D_a^max.
    pub a_over_b_mode: Option<f64>,
    /// flips_ie / flips_orient.
    pub flip_ratio: Option<f64>,
    /// Relative change of the mean wall stress between the third and the last quarter of the
    /// strain after warm-up (at fixed wall speed: the drift of the apparent viscosity).
    pub stress_drift: Option<f64>,
    /// Wall-clock seconds.
    pub wall_seconds: f64,
    /// `completed`, or why the run stopped.
    pub status: String,
}

fn get_f(s: &serde_json::Value, k: &str) -> Option<f64> {
    s.get(k).and_then(|v| v.as_f64()).filter(|v| v.is_finite())
}

/// The drift of the wall stress in a run folder's `timeseries.csv`: (mean over the last quarter
/// of the averaged strain − mean over the quarter before) / mean over both.
pub fn stress_drift(dir: &Path, warmup: f64) -> Option<f64> {
    let text = std::fs::read_to_string(dir.join("timeseries.csv")).ok()?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next()?.split(',').collect();
    let (is, iw) = (
        head.iter().position(|h| *h == "strain")?,
        head.iter().position(|h| *h == "wall_stress")?,
    );
    let pts: Vec<(f64, f64)> = lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((f.get(is)?.parse().ok()?, f.get(iw)?.parse().ok()?))
        })
        .filter(|(s, _): &(f64, f64)| *s >= warmup)
        .collect();
    let end = pts.last()?.0;
    let q = (end - warmup) / 4.0;
    let mean = |lo: f64, hi: f64| {
        let v: Vec<f64> = pts
            .iter()
            .filter(|(s, _)| *s > lo && *s <= hi)
            .map(|p| p.1)
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let (a, b) = (mean(end - 2.0 * q, end - q)?, mean(end - q, end)?);
    Some((b - a) / (0.5 * (a + b)))
}

/// Runs the sweep (quick, or the full one when `yes`), or with neither writes the full sweep's
/// run list and cost estimate only. Outputs in `out`.
pub fn paper(quick: bool, yes: bool, out: &Path) -> Result<Vec<Row>, AppError> {
    let sweep = PaperSweep::new(quick);
    std::fs::create_dir_all(out)
        .map_err(|e| AppError::BadInput(format!("cannot create {}: {e}", out.display())))?;
    let runs = sweep.runs();
    if !quick && !yes {
        let text = cost_estimate(&sweep, &runs)?;
        crate::io::write_atomic(&out.join("paper-cost.md"), text.as_bytes())?;
        print!("{text}");
        println!(
            "\nNot run: this is the paper's full setup. Add --yes to run it, or --quick for the small version."
        );
        return Ok(Vec::new());
    }
    let mut rows = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        let s = &sweep.series[r.series];
        let dir: PathBuf = out.join(&r.folder);
        eprintln!(
            "study paper: [{}/{}] {} Ca = {} seed {} (τ = {:.3}, {} steps) → {}",
            k + 1,
            runs.len(),
            s.label,
            r.ca,
            r.seed,
            r.tau,
            r.steps,
            dir.display()
        );
        // A study continues where it stopped: a finished run folder is read, not run again (a
        // health stop too: the same preset and seed stop again at the same step).
        let read = || {
            std::fs::read_to_string(dir.join("summary.json"))
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        };
        let status_of = |sm: &serde_json::Value| {
            if sm["stop_reason"] == "completed" {
                "completed".to_string()
            } else {
                format!(
                    "health stop at strain {:.2} of {}",
                    get_f(sm, "strain").unwrap_or(0.0),
                    s.strain
                )
            }
        };
        let done =
            read().filter(|sm| sm["stop_reason"] == "completed" || sm["stop_reason"] == "unstable");
        let (summary, status) = match done {
            Some(s) => {
                let st = status_of(&s);
                (s, st)
            }
            None => {
                let req = RunRequest {
                    preset: s.preset.clone(),
                    overrides: r.overrides.clone(),
                    seed: Some(r.seed),
                    out: Some(dir.clone()),
                    quiet: true,
                    ..Default::default()
                };
                match headless::run(&req) {
                    Ok((outcome, _)) => (
                        serde_json::Value::Object(outcome.summary()),
                        "completed".to_string(),
                    ),
                    // A health stop loses the rest of one run, not the study: its averages
                    // up to the stop are kept and marked.
                    Err(AppError::Unstable(why)) => {
                        eprintln!("study paper: {} Ca = {} stopped: {why}", s.label, r.ca);
                        let sm = read().unwrap_or(serde_json::Value::Null);
                        let st = status_of(&sm);
                        (sm, st)
                    }
                    Err(e) => return Err(e),
                }
            }
        };
        let single = s.ht.is_none();
        // The single cell has no profiles: its box's shear is the nominal one.
        let shear_ratio = if single {
            Some(1.0)
        } else {
            get_f(&summary, "shear_rate_central")
                .zip(get_f(&summary, "shear_rate"))
                .map(|(c, n)| c / n)
        };
        let per_central = |k: &str| get_f(&summary, k).zip(shear_ratio).map(|(v, q)| v / q);
        let row = Row {
            series: s.label.clone(),
            ht: s.ht.unwrap_or(f64::NAN),
            ht_measured: get_f(&summary, "hematocrit"),
            rigid: s.rigid,
            seed: r.seed,
            ca: r.ca,
            tau: r.tau,
            steps: summary["steps"].as_u64().unwrap_or(0),
            ca_eff: if single {
                Some(r.ca)
            } else {
                get_f(&summary, "ca_eff")
            },
            eta_rel: get_f(&summary, "eta_rel"),
            eta_wall: if single {
                None
            } else {
                get_f(&summary, "ca_eff").map(|c| c / r.ca)
            },
            shear_ratio,
            omega_over_shear: per_central("omega_over_shear"),
            omega_star_over_shear: per_central("omega_star_over_shear"),
            omega_over_nominal: get_f(&summary, "omega_over_shear"),
            order_q: get_f(&summary, "order_q"),
            theta_mean_deg: get_f(&summary, "theta_mean_deg"),
            taylor_d_mode: get_f(&summary, "taylor_d_mode"),
            a_over_b_mode: get_f(&summary, "a_over_b_mode"),
            flip_ratio: get_f(&summary, "flip_ratio"),
            stress_drift: if single {
                None
            } else {
                stress_drift(&dir, s.warmup)
            },
            wall_seconds: get_f(&summary, "wall_seconds").unwrap_or(0.0),
            status,
        };
        rows.push(row);
    }
    write_csv(out, &rows)?;
    let md = report(&sweep, &rows);
    crate::io::write_atomic(&out.join("paper.md"), md.as_bytes())?;
    plots(out, &sweep, &rows)?;
    print!("{md}");
    Ok(rows)
}

fn opt(v: Option<f64>, d: usize) -> String {
    v.map(|x| format!("{x:.d$}")).unwrap_or_else(|| "–".into())
}

fn write_csv(out: &Path, rows: &[Row]) -> Result<(), AppError> {
    let mut csv = String::from("series,ht,ht_measured,rigid,seed,ca,tau,steps,ca_eff,eta_rel,eta_wall,shear_ratio,omega_over_shear,omega_star_over_shear,omega_over_nominal,order_q,theta_mean_deg,taylor_d_mode,a_over_b_mode,flip_ratio,stress_drift,wall_seconds,status\n");
    let o = |v: Option<f64>| v.map(|x| format!("{x}")).unwrap_or_default();
    for r in rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.series,
            if r.ht.is_finite() {
                format!("{}", r.ht)
            } else {
                String::new()
            },
            o(r.ht_measured),
            r.rigid,
            r.seed,
            r.ca,
            r.tau,
            r.steps,
            o(r.ca_eff),
            o(r.eta_rel),
            o(r.eta_wall),
            o(r.shear_ratio),
            o(r.omega_over_shear),
            o(r.omega_star_over_shear),
            o(r.omega_over_nominal),
            o(r.order_q),
            o(r.theta_mean_deg),
            o(r.taylor_d_mode),
            o(r.a_over_b_mode),
            o(r.flip_ratio),
            o(r.stress_drift),
            r.wall_seconds,
            r.status.replace(',', ";")
        );
    }
    crate::io::write_atomic(&out.join("paper.csv"), csv.as_bytes())?;
    Ok(())
}

/// Seed averages of one series: one entry per Ca, each field the mean over the seeds that have it.
fn averaged(rows: &[Row], label: &str) -> Vec<Row> {
    let mut cas: Vec<f64> = rows
        .iter()
        .filter(|r| r.series == label)
        .map(|r| r.ca)
        .collect();
    cas.dedup();
    cas.into_iter()
        .map(|ca| {
            let g: Vec<&Row> = rows
                .iter()
                .filter(|r| r.series == label && r.ca == ca)
                .collect();
            let m = |f: &dyn Fn(&Row) -> Option<f64>| {
                let v: Vec<f64> = g.iter().filter_map(|r| f(r)).collect();
                (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
            };
            Row {
                series: label.into(),
                ht: g[0].ht,
                ht_measured: m(&|r| r.ht_measured),
                rigid: g[0].rigid,
                seed: g.len() as u64,
                ca,
                tau: g[0].tau,
                steps: g.iter().map(|r| r.steps).sum(),
                ca_eff: m(&|r| r.ca_eff),
                eta_rel: m(&|r| r.eta_rel),
                eta_wall: m(&|r| r.eta_wall),
                shear_ratio: m(&|r| r.shear_ratio),
                omega_over_shear: m(&|r| r.omega_over_shear),
                omega_star_over_shear: m(&|r| r.omega_star_over_shear),
                omega_over_nominal: m(&|r| r.omega_over_nominal),
                order_q: m(&|r| r.order_q),
                theta_mean_deg: m(&|r| r.theta_mean_deg),
                taylor_d_mode: m(&|r| r.taylor_d_mode),
                a_over_b_mode: m(&|r| r.a_over_b_mode),
                flip_ratio: m(&|r| r.flip_ratio),
                stress_drift: m(&|r| r.stress_drift),
                wall_seconds: g.iter().map(|r| r.wall_seconds).sum(),
                status: g
                    .iter()
                    .map(|r| r.status.as_str())
                    .find(|s| *s != "completed")
                    .unwrap_or("completed")
                    .to_string(),
            }
        })
        .collect()
}

/// `paper.md`: the table of runs and the comparison with the paper's numbers.
fn report(sweep: &PaperSweep, rows: &[Row]) -> String {
    let mut md = format!(
        "# The paper's Figs. 2, 4, 8, 9 ({})\n\nCells r = {}, Re = γ̇r²/ν = {} in every run (τ from Ca), Ca varied through the shear rate at fixed moduli (soft κ_S = 0.02, rigid 0.06, reduced bending 2.5e-3). Averages over the central region L_z/4 < z < 3L_z/4 after the warm-up, over seeds. The single cell's Ca* is its bare Ca (the paper's dilute limit). γ̇_c/γ̇: the central region's shear rate over the nominal 2U/L_z; η/η0 = σ_xz/(η0 γ̇_c) (the paper's definition), η_wall = σ_xz/(η0 · 2U/L_z) = Ca*/Ca; ω̄ and ω* are over γ̇_c (the rate the central cells feel; the paper's profile is linear so its two rates agree). Stress drift: change of the mean wall stress from the third to the last quarter of the averaged strain.\n\n| series | Ca | τ | Ht | Ca* | γ̇_c/γ̇ | η/η0 | η_wall/η0 | paper η/η0 | ω̄/γ̇_c | ω*/γ̇_c | Q_> | θ̄ (°) | D_a^max | a/b−1 | paper a/b−1 | flips ô/î | stress drift | steps | s |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        if sweep.quick { "quick" } else { "full" },
        sweep.radius,
        sweep.re
    );
    let mut all = Vec::new();
    for s in &sweep.series {
        for r in averaged(rows, &s.label) {
            let paper_eta = s.ht.and_then(|h| paper_eta_rel(h, r.ca));
            let paper_ab = r.ca_eff.map(|c| 0.89 * c.powf(0.9));
            let _ = writeln!(
                md,
                "| {} | {} | {:.3} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} |{}",
                s.label,
                r.ca,
                r.tau,
                opt(r.ht_measured, 3),
                opt(r.ca_eff, 3),
                opt(r.shear_ratio, 2),
                opt(r.eta_rel, 2),
                opt(r.eta_wall, 2),
                opt(paper_eta, 2),
                opt(r.omega_over_shear, 3),
                opt(r.omega_star_over_shear, 3),
                opt(r.order_q, 3),
                opt(r.theta_mean_deg, 1),
                opt(r.taylor_d_mode, 3),
                opt(r.a_over_b_mode.map(|v| v - 1.0), 3),
                opt(paper_ab, 3),
                opt(r.flip_ratio, 2),
                opt(r.stress_drift.map(|v| 100.0 * v), 1) + if r.stress_drift.is_some() { " %" } else { "" },
                r.steps,
                r.wall_seconds,
                if r.status == "completed" { String::new() } else { format!(" {}", r.status) }
            );
            all.push((s.clone(), r));
        }
    }
    md.push_str("\n## Beside the paper\n\n");
    // Fig. 2: viscosity.
    md.push_str("**Fig. 2, viscosity against Ca.** The paper's fits read as a stress law Ca* = a + b Ca^c (η/η0 = a/Ca + b Ca^(c−1), docs/model.md). Ours: a power law η/η0 = B Ca^(C−1) (a = 0) fitted per series, to the central η/η0 and to η_wall.\n\n| series | B, C (central η) | B, C (η_wall) | paper (a, b, c) | central η / paper (mean over Ca) | η_wall / paper |\n|---|---|---|---|---|---|\n");
    for s in sweep.series.iter().filter(|s| s.ht.is_some()) {
        let ht = s.ht.unwrap_or(0.0);
        let pts = |f: &dyn Fn(&Row) -> Option<f64>| -> Vec<(f64, f64)> {
            all.iter()
                .filter(|(t, _)| t.label == s.label)
                .filter_map(|(_, r)| Some((r.ca, f(r)?)))
                .collect()
        };
        let fit = |p: &[(f64, f64)]| {
            power_fit(p)
                .map(|f| format!("{:.2}, {:.2}", f.0, f.1 + 1.0))
                .unwrap_or_else(|| "–".into())
        };
        let ratio = |p: &[(f64, f64)]| {
            let v: Vec<f64> = p
                .iter()
                .filter_map(|(c, e)| Some(e / paper_eta_rel(ht, *c)?))
                .collect();
            opt(
                (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64),
                2,
            )
        };
        let (central, wall) = (pts(&|r| r.eta_rel), pts(&|r| r.eta_wall));
        let paper = VISCOSITY_FITS.iter().find(|f| (f.0 - ht).abs() < 0.02);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} |",
            s.label,
            fit(&central),
            fit(&wall),
            paper
                .map(|f| format!("({}, {}, {})", f.1, f.2, f.3))
                .unwrap_or_else(|| "–".into()),
            ratio(&central),
            ratio(&wall)
        );
    }
    // Fig. 4: the crossover.
    let half = 0.5 * jeffery(RBC_ASPECT);
    let _ = write!(
        md,
        "\n**Fig. 4, crossover.** Ca*_cr taken where ω̄/γ̇ falls through half of Jeffery's rigid value ({half:.3}), interpolated in ln Ca*; the paper: Ca*_cr ≈ {CA_STAR_CR} for every Ht and both stiffnesses. Decay above Ca*_cr: power-law exponent of ω̄/γ̇ against Ca* over the points with Ca* ≥ {CA_STAR_CR} (paper: ≈ −3, ad hoc over 0.2–0.3).\n\n| series | Ca*_cr | ω̄/γ̇ exponent above Ca*_cr | mean ω*/γ̇ |\n|---|---|---|---|\n"
    );
    for s in &sweep.series {
        let mine: Vec<&Row> = all
            .iter()
            .filter(|(t, _)| t.label == s.label)
            .map(|(_, r)| r)
            .collect();
        let om: Vec<(f64, f64)> = mine
            .iter()
            .filter_map(|r| Some((r.ca_eff?, r.omega_over_shear?)))
            .collect();
        let above: Vec<(f64, f64)> = om.iter().copied().filter(|p| p.0 >= CA_STAR_CR).collect();
        let ws: Vec<f64> = mine
            .iter()
            .filter_map(|r| r.omega_star_over_shear)
            .collect();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} |",
            s.label,
            crossing(&om, half)
                .map(|c| format!("{c:.3}"))
                .unwrap_or_else(|| "not crossed in range".into()),
            opt(power_fit(&above).map(|f| f.1), 2),
            opt(
                (!ws.is_empty()).then(|| ws.iter().sum::<f64>() / ws.len() as f64),
                3
            )
        );
    }
    // Fig. 9: deformation.
    let def: Vec<(f64, f64)> = all
        .iter()
        .filter(|(s, _)| s.ht.is_some())
        .filter_map(|(_, r)| Some((r.ca_eff?, r.a_over_b_mode? - 1.0)))
        .collect();
    let fit = power_fit(&def);
    let ratio: Vec<f64> = def.iter().map(|(c, y)| y / (0.89 * c.powf(0.9))).collect();
    let _ = writeln!(
        md,
        "\n**Fig. 9, deformation.** Suspensions, all series: a/b|max − 1 = {} Ca*^{} (paper: 0.89 Ca*^0.9); ours / paper's fit at our Ca*: mean {} (D_a^max from P(D_a) bins of 0.01, so ±0.005).",
        opt(fit.map(|f| f.0), 2),
        opt(fit.map(|f| f.1), 2),
        opt(
            (!ratio.is_empty()).then(|| ratio.iter().sum::<f64>() / ratio.len() as f64),
            2
        )
    );
    let walls: f64 = rows.iter().map(|r| r.wall_seconds).sum();
    let _ = writeln!(
        md,
        "\nRuns: {}, wall time stepping {:.0} s ({:.1} min; loaded shared machine).",
        rows.len(),
        walls,
        walls / 60.0
    );
    md
}

fn series_line(
    rows: &[(Series, Row)],
    s: &Series,
    x: &dyn Fn(&Row) -> Option<f64>,
    y: &dyn Fn(&Row) -> Option<f64>,
) -> Line {
    let mut pts: Vec<(f64, f64)> = rows
        .iter()
        .filter(|(t, _)| t.label == s.label)
        .map(|(_, r)| (x(r).unwrap_or(f64::NAN), y(r).unwrap_or(f64::NAN)))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    Line {
        label: match s.ht {
            Some(h) => format!(
                "Ht {:.0} % {}",
                h * 100.0,
                if s.rigid { "rigid" } else { "soft" }
            ),
            None => "single cell (Ca* = Ca)".into(),
        },
        points: pts,
        dashed: false,
    }
}

fn dashed(label: &str, points: Vec<(f64, f64)>) -> Line {
    Line {
        label: label.into(),
        points,
        dashed: true,
    }
}

/// A log-spaced grid from `a` to `b`.
fn grid(a: f64, b: f64) -> Vec<f64> {
    (0..=40)
        .map(|k| (a.ln() + (b.ln() - a.ln()) * k as f64 / 40.0).exp())
        .collect()
}

/// The y extent of finite values of some lines.
fn y_extent(lines: &[Line]) -> (f64, f64) {
    let v = lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.1))
        .filter(|y| y.is_finite());
    let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
        (a.min(y), b.max(y))
    });
    if lo.is_finite() {
        (lo, hi)
    } else {
        (0.0, 1.0)
    }
}

/// Adds the paper's Ca*_cr ≈ 0.2 as a dashed vertical line over the panel's data.
fn with_cr(mut lines: Vec<Line>) -> Vec<Line> {
    let (lo, hi) = y_extent(&lines);
    lines.push(dashed(
        "paper Ca*_cr = 0.2",
        vec![(CA_STAR_CR, lo), (CA_STAR_CR, hi)],
    ));
    lines
}

fn plots(out: &Path, sweep: &PaperSweep, rows: &[Row]) -> Result<(), AppError> {
    let all: Vec<(Series, Row)> = sweep
        .series
        .iter()
        .flat_map(|s| averaged(rows, &s.label).into_iter().map(|r| (s.clone(), r)))
        .collect();
    let susp: Vec<&Series> = sweep.series.iter().filter(|s| s.ht.is_some()).collect();
    let style = Style {
        log_x: true,
        markers: true,
    };
    let range = |f: &dyn Fn(&Row) -> Option<f64>| {
        let v: Vec<f64> = all.iter().filter_map(|(_, r)| f(r)).collect();
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() && lo > 0.0 {
            (lo, hi)
        } else {
            (0.01, 1.0)
        }
    };
    let ca_eff = |r: &Row| r.ca_eff;
    // Fig. 2.
    let (c0, c1) = range(&|r| r.ht.is_finite().then_some(r.ca));
    let mut lines: Vec<Line> = susp
        .iter()
        .map(|s| series_line(&all, s, &|r| Some(r.ca), &|r| r.eta_rel))
        .collect();
    let mut hts: Vec<f64> = susp.iter().filter_map(|s| s.ht).collect();
    hts.sort_by(f64::total_cmp);
    hts.dedup();
    for h in hts {
        lines.push(dashed(
            &format!("paper fit Ht {:.0} %", h * 100.0),
            grid(c0, c1)
                .into_iter()
                .filter_map(|c| Some((c, paper_eta_rel(h, c)?)))
                .collect(),
        ));
    }
    let paper_lines: Vec<Line> = lines[susp.len()..].to_vec();
    let mut wall: Vec<Line> = susp
        .iter()
        .map(|s| series_line(&all, s, &|r| Some(r.ca), &|r| r.eta_wall))
        .collect();
    wall.extend(paper_lines);
    let fig2 = [
        Panel {
            title: "Fig. 2: relative viscosity (central region)".into(),
            x_label: "Ca (bare)".into(),
            y_label: "eta / eta0 = sigma / (eta0 shear_c)".into(),
            lines,
        },
        Panel {
            title: "apparent viscosity of the box".into(),
            x_label: "Ca (bare)".into(),
            y_label: "sigma / (eta0 2U/Lz)".into(),
            lines: wall,
        },
    ];
    crate::io::plot::write_styled(out, "fig2", &fig2, 2, style)?;
    // Fig. 4.
    let (s0, s1) = range(&ca_eff);
    let rate = |f: &dyn Fn(&Row) -> Option<f64>| -> Vec<Line> {
        sweep
            .series
            .iter()
            .map(|s| series_line(&all, s, &ca_eff, f))
            .collect()
    };
    let mut b = rate(&|r| r.omega_over_shear);
    b.push(dashed(
        "Jeffery ellipsoid p = 1.1/0.36",
        vec![(s0, jeffery(RBC_ASPECT)), (s1, jeffery(RBC_ASPECT))],
    ));
    b.push(dashed("rigid sphere 0.5", vec![(s0, 0.5), (s1, 0.5)]));
    // The paper's ω̄/γ̇ ∝ Ca*^-3 has no prefactor: anchored at the suspension point nearest Ca* = 0.25.
    if let Some((ca, om)) = all
        .iter()
        .filter(|(s, _)| s.ht.is_some())
        .filter_map(|(_, r)| Some((r.ca_eff?, r.omega_over_shear?)))
        .filter(|p| p.1 > 0.0)
        .min_by(|a, b| (a.0 / 0.25).ln().abs().total_cmp(&(b.0 / 0.25).ln().abs()))
    {
        b.push(dashed(
            "paper: prop. to Ca*^-3 (anchored)",
            grid(0.15, 0.4)
                .into_iter()
                .map(|c| (c, om * (c / ca).powi(-3)))
                .collect(),
        ));
    }
    let fig4 = [
        Panel {
            title: "Fig. 4a: membrane angular velocity".into(),
            x_label: "Ca*".into(),
            y_label: "omega* / central shear rate".into(),
            lines: with_cr(rate(&|r| r.omega_star_over_shear)),
        },
        Panel {
            title: "Fig. 4b: tumbling frequency".into(),
            x_label: "Ca*".into(),
            y_label: "omega / central shear rate".into(),
            lines: with_cr(b),
        },
    ];
    crate::io::plot::write_styled(out, "fig4", &fig4, 2, style)?;
    // Fig. 8.
    let fig8 = [
        Panel {
            title: "Fig. 8a: order parameter".into(),
            x_label: "Ca*".into(),
            y_label: "Q_>".into(),
            lines: with_cr(rate(&|r| r.order_q)),
        },
        Panel {
            title: "Fig. 8b: mean inclination".into(),
            x_label: "Ca*".into(),
            y_label: "theta (deg)".into(),
            lines: with_cr(rate(&|r| r.theta_mean_deg)),
        },
    ];
    crate::io::plot::write_styled(out, "fig8", &fig8, 2, style)?;
    // Fig. 9.
    let mut d: Vec<Line> = sweep
        .series
        .iter()
        .map(|s| series_line(&all, s, &ca_eff, &|r| r.taylor_d_mode))
        .collect();
    d.push(dashed(
        "paper: a/b - 1 = 0.89 Ca*^0.9",
        grid(s0, s1)
            .into_iter()
            .map(|c| (c, paper_taylor_d(c)))
            .collect(),
    ));
    let fig9 = [Panel {
        title: "Fig. 9b: most probable deformation".into(),
        x_label: "Ca*".into(),
        y_label: "D_a max".into(),
        lines: with_cr(d),
    }];
    crate::io::plot::write_styled(out, "fig9", &fig9, 1, style)?;
    Ok(())
}

/// The paper box's cells (the paper's counts) plus the wall layers: 4 × 4 flat cells on each
/// wall at the placement's pitch 2 × 1.105 r + 1 = 20.9 in 100 × 100.
const PAPER_WALL_CELLS: usize = 32;

/// The full sweep's run list and cost: ms per step on the paper box scaled from `bench step` on
/// the `suspension` preset measured now (fluid stage ∝ nodes, the rest ∝ vertices).
fn cost_estimate(sweep: &PaperSweep, runs: &[RunSpec]) -> Result<String, AppError> {
    let threads = rayon::current_num_threads();
    eprintln!(
        "study paper: timing `bench step --preset suspension` (100 steps) for the cost basis…"
    );
    let b = crate::bench::step("suspension", &[], 100, threads).map_err(AppError::BadInput)?;
    let st = &b.stages;
    let rest = st.membrane + st.spread + st.interpolate + st.advect;
    let nodes_s = (b.size[0] * b.size[1] * b.size[2]) as f64;
    let paper_nodes = 100.0 * 100.0 * 160.0;
    let mut md = format!(
        "# The paper's full sweep: run list and cost (not run)\n\nBasis: `bench step --preset suspension` now, {threads} threads on a loaded shared machine: {:.2} ms/step for {} nodes and {} vertices (fluid {:.2} ms, membrane + contact {:.2}, spread {:.2}, interpolate {:.2}, advect {:.2}). Scaled to the paper box: fluid × nodes ({:.0} ×), the rest × vertices (n = 9 cells have 812 vertices; {PAPER_WALL_CELLS} wall-layer cells added). Packing (growing the cells) not included. Every run at Re = {}, τ from Ca.\n\n| series | preset | Ca | seeds | τ | steps per run | ms/step (scaled) | core-hours |\n|---|---|---|---|---|---|---|---|\n",
        b.ms_per_step,
        nodes_s,
        b.vertices,
        st.fluid,
        st.membrane,
        st.spread,
        st.interpolate,
        st.advect,
        paper_nodes / nodes_s,
        sweep.re
    );
    let mut total_h = 0.0;
    let mut total_steps = 0u64;
    for (si, s) in sweep.series.iter().enumerate() {
        let (nodes, verts) = if s.ht.is_some() {
            (paper_nodes, ((s.cells + PAPER_WALL_CELLS) * 812) as f64)
        } else {
            (64.0 * 48.0 * 64.0, 812.0)
        };
        let ms = st.fluid * nodes / nodes_s + rest * verts / b.vertices.max(1) as f64;
        for &ca in &s.ca {
            let rs: Vec<&RunSpec> = runs
                .iter()
                .filter(|r| r.series == si && r.ca == ca)
                .collect();
            let steps = rs.first().map(|r| r.steps).unwrap_or(0);
            let h = rs.len() as f64 * steps as f64 * ms * threads as f64 / 3.6e6;
            total_h += h;
            total_steps += steps * rs.len() as u64;
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {:.3} | {} | {:.0} | {:.0} |",
                s.label,
                s.preset,
                ca,
                rs.len(),
                rs.first().map(|r| r.tau).unwrap_or(0.0),
                steps,
                ms,
                h
            );
        }
    }
    let _ = writeln!(
        md,
        "\nTotal: {} runs, {:.3e} steps, ≈ {:.0} core-hours ({:.0} days on these {threads} cores); the paper's box alone is {:.0} × the quick box in nodes.",
        runs.len(),
        total_steps as f64,
        total_h,
        total_h / threads as f64 / 24.0,
        paper_nodes / nodes_s
    );
    Ok(md)
}
