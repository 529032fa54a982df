//! Export of a run's results: `summary.json`, `timeseries.csv`, `run.h5`, plots
//! (`timeseries.png/.svg`, `profiles.png/.svg`), `fluid.xdmf` + `fluid.h5`, and without a mesh
//! cadence `cells.xdmf` + `cells.h5` (a one-frame series; with one the runner keeps the series).
//!
//! `run.h5` layout (format version 1):
//!
//! | path | content |
//! |---|---|
//! | `/` attributes | `format = "rheoscope-run"`, `format_version`, `rheoscope_version`, `preset`, `seed`, `steps`, `strain`, `stop_reason`, `plan_json`, `preset_toml`, `summary_json`; with a fluid `box` [nx, ny, nz], `tau`, `shear_rate`, `wall_speed`, `eta` |
//! | `/summary` attributes | every finite scalar of `summary.json` |
//! | `/timeseries` | `step`, `strain`, and one dataset per column of `timeseries.csv` (NaN where a value is undefined) |
//! | `/profiles` | `z` (node centres k + ½), `ux` (layer-mean u_x), `stress_xz` (layer-mean σ_xz), `ux_nominal` (U(2z/L_z − 1)): the fluid at the last step |
//! | `/histograms` | `theta_deg`, `p_theta`, `p_theta_rigid` (density per degree; Jeffery reference), `d_a`, `p_d_a` (density); bin widths as attributes; central region, after the warm-up |
//! | `/layers` | time averages after the warm-up per layer: `z`, `ht`, `ux`, `sigma_fluid`, `sigma_route1`; attributes `samples`, `shear_rate_central`, `shear_fit_r2`, `wall_stress`, `eta_rel`, `ca`, `ca_eff` |
//! | `/bands` | `z`, `sigma_route2` (fluid stress + cell stresslets per band) |
//!
//! Parts a scene does not have (no cells, no fluid, no samples) are left out.

use std::path::{Path, PathBuf};

use serde_json::Value;

use super::hdf5::{Attr, Group};
use super::plot::{Line, Panel};
use crate::observe::cells::{CellObserver, TAYLOR_BIN, THETA_BIN_DEG};
use crate::observe::Observer;
use crate::scene::World;

/// What an export writes: the world and observer at the end (or now), why the run ended, and
/// its `summary.json` object (the caller composes it).
pub struct RunResults<'a> {
    /// The world.
    pub world: &'a World,
    /// The observer with all samples.
    pub observer: &'a Observer,
    /// The `stop_reason` string (`completed`, `interrupted`, `unstable`).
    pub stop_reason: &'a str,
    /// The `summary.json` object.
    pub summary: serde_json::Map<String, Value>,
}

/// The `format` attribute of `run.h5`.
pub const RUN_FORMAT: &str = "rheoscope-run";

/// Writes the results so far into `dir` and returns the files written.
pub fn export(dir: &Path, outcome: &RunResults) -> Result<Vec<PathBuf>, super::IoError> {
    let summary = &outcome.summary;
    let mut files = vec![
        super::write_summary(dir, summary)?,
        super::write_timeseries(dir, outcome.observer.columns(), &outcome.observer.samples)?,
        write_run_h5(dir, outcome, summary)?,
    ];
    files.extend(super::xdmf::write(dir, outcome.world)?);
    files.extend(write_plots(dir, outcome)?);
    Ok(files)
}

/// Writes `run.h5` and returns its path.
pub fn write_run_h5(
    dir: &Path,
    outcome: &RunResults,
    summary: &serde_json::Map<String, Value>,
) -> Result<PathBuf, super::IoError> {
    let w = outcome.world;
    let plan = &w.plan;
    let mut root = Group::new();
    root.attr("format", Attr::Str(RUN_FORMAT.into()))
        .attr("format_version", Attr::U64(1))
        .attr(
            "rheoscope_version",
            Attr::Str(env!("CARGO_PKG_VERSION").into()),
        )
        .attr("preset", Attr::Str(plan.name.clone()))
        .attr("seed", Attr::U64(plan.seed))
        .attr("steps", Attr::U64(w.step))
        .attr("strain", Attr::F64(w.strain))
        .attr("stop_reason", Attr::Str(outcome.stop_reason.into()))
        .attr(
            "plan_json",
            Attr::Str(serde_json::to_string(plan).expect("a plan serialises")),
        )
        .attr("preset_toml", Attr::Str(plan.table.clone()))
        .attr(
            "summary_json",
            Attr::Str(Value::Object(summary.clone()).to_string()),
        );
    if let Some(f) = w.fluid.as_ref() {
        let s = f.size();
        root.attr("box", Attr::U64s(s.iter().map(|&n| n as u64).collect()))
            .attr("tau", Attr::F64(f.params().tau))
            .attr("shear_rate", Attr::F64(plan.shear_rate()))
            .attr("wall_speed", Attr::F64(f.wall_speed()))
            .attr("eta", Attr::F64(plan.eta()));
    }
    let sg = root.group("summary");
    for (k, v) in summary {
        match v {
            Value::Number(n) => {
                if let Some(u) = n.as_u64() {
                    sg.attr(k, Attr::U64(u));
                } else if let Some(i) = n.as_i64() {
                    sg.attr(k, Attr::I64(i));
                } else if let Some(x) = n.as_f64().filter(|x| x.is_finite()) {
                    sg.attr(k, Attr::F64(x));
                }
            }
            Value::String(s) => {
                sg.attr(k, Attr::Str(s.clone()));
            }
            Value::Array(a) if !a.is_empty() && a.iter().all(|x| x.is_number()) => {
                let xs: Vec<f64> = a.iter().filter_map(Value::as_f64).collect();
                if xs.iter().all(|x| x.is_finite()) {
                    sg.attr(k, Attr::F64s(xs));
                }
            }
            _ => {}
        }
    }
    let o = outcome.observer;
    if !o.samples.is_empty() {
        let tg = root.group("timeseries");
        let ns = o.samples.len();
        tg.u64s("step", &[ns], o.samples.iter().map(|s| s.step).collect());
        tg.f64s(
            "strain",
            &[ns],
            o.samples.iter().map(|s| s.strain).collect(),
        );
        for (i, c) in o.columns().iter().enumerate() {
            tg.f64s(c, &[ns], o.samples.iter().map(|s| s.values[i]).collect());
        }
    }
    if let Some(f) = w.fluid.as_ref() {
        let nz = f.size()[2];
        let z: Vec<f64> = (0..nz).map(|k| k as f64 + 0.5).collect();
        let u = f.wall_speed();
        let nominal: Vec<f64> = z.iter().map(|z| u * (2.0 * z / nz as f64 - 1.0)).collect();
        let pg = root.group("profiles");
        pg.f64s("z", &[nz], z);
        pg.f64s("ux", &[nz], f.ux_profile());
        pg.f64s("stress_xz", &[nz], f.stress_xz_profile());
        pg.f64s("ux_nominal", &[nz], nominal);
    }
    if let Some(co) = o.cell_observer() {
        write_cell_results(&mut root, co, w);
    }
    let path = dir.join("run.h5");
    let bytes = super::hdf5::to_bytes(root).map_err(|e| super::IoError {
        path: path.display().to_string(),
        source: std::io::Error::other(e.to_string()),
        hint: String::new(),
    })?;
    super::write_atomic(&path, &bytes)?;
    Ok(path)
}

/// The suspension results of `run.h5`: `/histograms` (P(θ) with its rigid reference, P(D_a))
/// and `/layers` + `/bands` (the time-averaged profiles behind η/η0 and Ca*).
fn write_cell_results(root: &mut Group, co: &CellObserver, w: &crate::scene::World) {
    let centres = |n: usize, width: f64| (0..n).map(|k| (k as f64 + 0.5) * width).collect();
    if let Some((p, rigid)) = co.theta_density() {
        let n = p.len();
        let hg = root.group("histograms");
        hg.attr("theta_bin_deg", Attr::F64(THETA_BIN_DEG));
        hg.f64s("theta_deg", &[n], centres(n, THETA_BIN_DEG));
        hg.f64s("p_theta", &[n], p);
        hg.f64s("p_theta_rigid", &[n], rigid);
    }
    if let Some(p) = co.taylor_density() {
        let n = p.len();
        let hg = root.group("histograms");
        hg.attr("taylor_bin", Attr::F64(TAYLOR_BIN));
        hg.f64s("d_a", &[n], centres(n, TAYLOR_BIN));
        hg.f64s("p_d_a", &[n], p);
    }
    if let Some(p) = co.profiles(w) {
        let n = p.z.len();
        let lg = root.group("layers");
        lg.attr("samples", Attr::U64(p.samples))
            .attr("shear_rate_central", Attr::F64(p.shear_rate_central))
            .attr("shear_fit_r2", Attr::F64(p.shear_fit_r2))
            .attr("wall_stress", Attr::F64(p.wall_stress))
            .attr("eta_rel", Attr::F64(p.eta_rel))
            .attr("ca", Attr::F64(p.ca))
            .attr("ca_eff", Attr::F64(p.ca_eff));
        lg.f64s("z", &[n], p.z);
        lg.f64s("ht", &[n], p.ht);
        lg.f64s("ux", &[n], p.ux);
        lg.f64s("sigma_fluid", &[n], p.sigma_fluid);
        lg.f64s("sigma_route1", &[n], p.sigma_route1);
        let nb = p.band_z.len();
        let bg = root.group("bands");
        bg.f64s("z", &[nb], p.band_z);
        bg.f64s("sigma_route2", &[nb], p.sigma_route2);
    }
}

/// The time-series panels: the paper's cell observables for cell scenes, the wall stress,
/// Couette error and mass drift for fluid-only ones.
fn timeseries_panels(outcome: &RunResults) -> Vec<Panel> {
    let o = outcome.observer;
    let wanted: &[(&str, &str, &str)] = if outcome.world.cells.is_some() {
        &[
            ("omega_over_shear", "tumbling rate ω/γ̇", "ω/γ̇"),
            ("order_q", "order parameter Q (1-strain window)", "Q"),
            ("theta_deg", "inclination θ", "θ (degrees)"),
            ("d_a", "Taylor deformation Dₐ", "Dₐ"),
        ]
    } else {
        &[
            (
                "wall_stress",
                "wall shear stress σ_xz",
                "σ_xz (lattice units)",
            ),
            (
                "couette_error",
                "Couette profile error (relative L2)",
                "error",
            ),
            ("mass_drift", "relative mass drift", "Δm/m₀"),
        ]
    };
    wanted
        .iter()
        .filter_map(|(col, title, y)| {
            let i = o.columns().iter().position(|c| c == col)?;
            Some(Panel {
                title: title.to_string(),
                x_label: "strain γ̇t".into(),
                y_label: y.to_string(),
                lines: vec![Line {
                    label: String::new(),
                    points: o.samples.iter().map(|s| (s.strain, s.values[i])).collect(),
                    dashed: false,
                }],
            })
        })
        .collect()
}

/// Writes `timeseries.png/.svg` (when there are samples) and `profiles.png/.svg` (when there
/// is a fluid).
pub fn write_plots(dir: &Path, outcome: &RunResults) -> Result<Vec<PathBuf>, super::IoError> {
    let mut files = Vec::new();
    if outcome.observer.samples.len() > 1 {
        let panels = timeseries_panels(outcome);
        if !panels.is_empty() {
            files.extend(super::plot::write(dir, "timeseries", &panels, 2)?);
        }
    }
    if let Some(f) = outcome.world.fluid.as_ref() {
        let nz = f.size()[2];
        let z: Vec<f64> = (0..nz).map(|k| k as f64 + 0.5).collect();
        let u = f.wall_speed();
        let eta_g = outcome.world.plan.eta() * outcome.world.plan.shear_rate();
        let ux = f.ux_profile();
        let sxz = f.stress_xz_profile();
        let panels = vec![
            Panel {
                title: format!("velocity u_x(z), step {}", outcome.world.step),
                x_label: "u_x (lattice units)".into(),
                y_label: "z".into(),
                lines: vec![
                    Line {
                        label: "layer mean".into(),
                        points: ux.iter().zip(&z).map(|(u, z)| (*u, *z)).collect(),
                        dashed: false,
                    },
                    Line {
                        label: "nominal shear".into(),
                        points: vec![(-u, 0.0), (u, nz as f64)],
                        dashed: true,
                    },
                ],
            },
            Panel {
                title: format!("shear stress σ_xz(z), step {}", outcome.world.step),
                x_label: "σ_xz (lattice units)".into(),
                y_label: "z".into(),
                lines: vec![
                    Line {
                        label: "layer mean".into(),
                        points: sxz.iter().zip(&z).map(|(s, z)| (*s, *z)).collect(),
                        dashed: false,
                    },
                    Line {
                        label: "η γ̇ (no cells)".into(),
                        points: vec![(eta_g, 0.0), (eta_g, nz as f64)],
                        dashed: true,
                    },
                ],
            },
        ];
        files.extend(super::plot::write(dir, "profiles", &panels, 2)?);
    }
    Ok(files)
}
