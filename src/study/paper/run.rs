//! Running the sweep: one headless run per case, a row of `paper.csv` each.

use super::*;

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

pub(super) fn get_f(s: &serde_json::Value, k: &str) -> Option<f64> {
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

/// Runs the sweep in `mode` into `out` after printing its plan and cost (also `plan.md`); the
/// full mode runs only when `yes`, else stops after the plan. Finished runs are read, killed
/// ones resumed ([`run_or_resume`]); `rerun_stale` runs those of another results version again.
pub fn paper(mode: Mode, yes: bool, rerun_stale: bool, out: &Path) -> Result<Vec<Row>, AppError> {
    let sweep = PaperSweep::new(mode);
    let folder = StudyFolder::open(out, "paper", mode.name(), rerun_stale)?;
    let runs = sweep.runs();
    let exec = crate::study::exec();
    // Collecting reads finished runs only: no cost basis needed.
    let cost = match exec {
        Exec::Collect => Cost {
            ms_per_step: vec![0.0; sweep.series.len()],
            hours: 0.0,
            text: String::new(),
        },
        _ => plan_and_cost(&sweep, &runs)?,
    };
    if exec != Exec::Collect {
        crate::io::write_atomic(&out.join("plan.md"), cost.text.as_bytes())?;
        print!("{}", cost.text);
    }
    if mode == Mode::Full && !yes && exec == Exec::Run {
        println!(
            "\nNot run: this is the paper's full setup. Add --yes to run it, or --medium or --quick for a smaller version."
        );
        return Ok(Vec::new());
    }
    if exec == Exec::Run {
        println!(
            "\nRunning {} runs, ≈ {:.0} hours; a killed study goes on from its runs' last snapshots when started again with the same --out.",
            runs.len(),
            cost.hours
        );
    }
    let mut rows = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        let s = &sweep.series[r.series];
        let dir: PathBuf = out.join(&r.folder);
        if exec == Exec::Run {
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
        }
        let req = RunRequest {
            preset: s.preset.clone(),
            overrides: r.overrides.clone(),
            seed: Some(r.seed),
            out: Some(dir.clone()),
            quiet: true,
            ..Default::default()
        };
        // A health stop loses the rest of one run, not the study: its averages up to the last
        // good state are kept and marked.
        let run = run_or_resume(&folder, &req, Some(cost.ms_per_step[r.series]))?;
        if run.source == Source::Missing {
            continue;
        }
        let status = match &run.health_stop {
            None => "completed".to_string(),
            Some(why) => {
                eprintln!("study paper: {} Ca = {} stopped: {why}", s.label, r.ca);
                format!(
                    "health stop at strain {:.2} of {} ({})",
                    get_f(&run.summary, "strain").unwrap_or(0.0),
                    s.strain,
                    why.split(" at step").next().unwrap_or(why)
                )
            }
        };
        let summary = run.summary;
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
    if exec == Exec::Plan {
        return Ok(rows);
    }
    write_csv(out, &rows)?;
    let md = report(&sweep, &rows);
    crate::io::write_atomic(&out.join("paper.md"), md.as_bytes())?;
    plots(out, &sweep, &rows)?;
    print!("{md}");
    Ok(rows)
}

pub(super) fn opt(v: Option<f64>, d: usize) -> String {
    v.map(|x| format!("{x:.d$}")).unwrap_or_else(|| "–".into())
}

pub(super) fn write_csv(out: &Path, rows: &[Row]) -> Result<(), AppError> {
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
pub(super) fn averaged(rows: &[Row], label: &str) -> Vec<Row> {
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
