//! The optical-tweezers stretching scene: one cell, no fluid, a ladder of pulling forces,
//! static equilibrium for each (see `membrane::stretch`). Physical units throughout: the
//! preset's quantities are converted back from lattice units with its `[units]` scale. The
//! plot of a ladder is drawn by `io::stretch`.

use serde_json::{json, Map, Value};

use crate::membrane::stretch::{run_stretch, StretchConfig, StretchPoint};
use crate::membrane::MembraneParams;
use crate::preset::Plan;
use crate::units::Dim;

/// One optical-tweezers measurement: mean diameters and the range over the cells measured.
#[derive(Clone, Copy, Debug)]
pub struct Measurement {
    /// Force on each end, pN.
    pub force_pn: f64,
    /// Mean axial diameter, µm.
    pub axial_um: f64,
    /// Range of the axial diameter over the cells, µm.
    pub axial_range: (f64, f64),
    /// Mean transverse diameter, µm.
    pub transverse_um: f64,
    /// Range of the transverse diameter, µm.
    pub transverse_range: (f64, f64),
}

/// Healthy red cells stretched with optical tweezers: Mills, Qie, Dao, Lim & Suresh,
/// Mech. Chem. Biosyst. 1 (2004) 169, Fig. 6, as digitised for the RBC-stretching validation
/// case of the Korali/Mirheo projects (force, mean and range of the diameters).
pub const MILLS_2004: &[Measurement] = &[
    Measurement {
        force_pn: 0.0,
        axial_um: 7.738,
        axial_range: (7.16, 8.492),
        transverse_um: 7.74,
        transverse_range: (7.113, 8.355),
    },
    Measurement {
        force_pn: 15.987,
        axial_um: 9.155,
        axial_range: (8.344, 9.995),
        transverse_um: 6.707,
        transverse_range: (5.942, 7.451),
    },
    Measurement {
        force_pn: 19.338,
        axial_um: 9.648,
        axial_range: (8.695, 10.617),
        transverse_um: 6.489,
        transverse_range: (5.864, 7.102),
    },
    Measurement {
        force_pn: 30.754,
        axial_um: 10.029,
        axial_range: (8.905, 11.16),
        transverse_um: 6.107,
        transverse_range: (5.321, 6.836),
    },
    Measurement {
        force_pn: 38.365,
        axial_um: 10.905,
        axial_range: (9.718, 12.08),
        transverse_um: 5.944,
        transverse_range: (5.093, 6.823),
    },
    Measurement {
        force_pn: 47.245,
        axial_um: 11.341,
        axial_range: (10.063, 12.753),
        transverse_um: 5.399,
        transverse_range: (4.488, 6.472),
    },
    Measurement {
        force_pn: 67.964,
        axial_um: 12.322,
        axial_range: (10.898, 13.796),
        transverse_um: 4.963,
        transverse_range: (3.874, 6.067),
    },
    Measurement {
        force_pn: 87.837,
        axial_um: 13.027,
        axial_range: (11.436, 14.682),
        transverse_um: 4.747,
        transverse_range: (3.603, 5.864),
    },
    Measurement {
        force_pn: 108.949,
        axial_um: 13.626,
        axial_range: (11.783, 15.512),
        transverse_um: 4.475,
        transverse_range: (3.395, 5.578),
    },
    Measurement {
        force_pn: 130.513,
        axial_um: 14.062,
        axial_range: (12.144, 16.056),
        transverse_um: 4.529,
        transverse_range: (3.448, 5.511),
    },
    Measurement {
        force_pn: 150.809,
        axial_um: 14.553,
        axial_range: (12.426, 16.73),
        transverse_um: 4.475,
        transverse_range: (3.457, 5.45),
    },
    Measurement {
        force_pn: 172.374,
        axial_um: 14.825,
        axial_range: (12.701, 17.03),
        transverse_um: 4.475,
        transverse_range: (3.591, 5.383),
    },
    Measurement {
        force_pn: 192.688,
        axial_um: 15.261,
        axial_range: (12.954, 17.65),
        transverse_um: 4.257,
        transverse_range: (3.44, 5.091),
    },
];

/// Mills et al.'s mean (axial, transverse) diameters at `force`, linearly interpolated in their
/// table (None outside its force range).
pub fn mills_at(force: f64) -> Option<(f64, f64)> {
    let m = MILLS_2004;
    m.windows(2)
        .find(|w| w[0].force_pn <= force && force <= w[1].force_pn)
        .map(|w| {
            let t = (force - w[0].force_pn) / (w[1].force_pn - w[0].force_pn);
            (
                w[0].axial_um + t * (w[1].axial_um - w[0].axial_um),
                w[0].transverse_um + t * (w[1].transverse_um - w[0].transverse_um),
            )
        })
}

/// The stretching configuration of a plan, in µm and pN.
pub fn config(plan: &Plan) -> Result<StretchConfig, String> {
    let c = plan
        .cells
        .as_ref()
        .ok_or("a stretching scene needs a [cells] table")?;
    let st = plan.stretch.as_ref().ok_or("not a stretching scene")?;
    let sc = plan.scale.ok_or(
        "a stretching scene works in physical units: add a [units] table (dx, rho, eta) and give the moduli with units, e.g. kappa_s = \"15.9 uN/m\"",
    )?;
    let si = |v: f64, d: Dim| v * sc.unit(d);
    let params = crate::membrane::stretch::params_from_si(
        crate::scene::cells::membrane_params(c).shear_law,
        si(c.kappa_s, Dim::TENSION),
        si(c.kappa_alpha, Dim::TENSION),
        si(c.kappa_b, Dim::ENERGY),
        si(c.kappa_a, Dim::TENSION),
        si(c.kappa_v, Dim::PRESSURE),
    );
    Ok(StretchConfig {
        radius_um: si(c.radius, Dim::LENGTH) * 1e6,
        mesh_frequency: c.mesh_frequency,
        params,
        forces_pn: st.forces_pn.clone(),
        end_fraction: st.end_fraction,
        tolerance: st.tolerance,
        ..StretchConfig::default()
    })
}

/// Result of a stretching run.
pub struct StretchRun {
    /// The configuration run.
    pub config: StretchConfig,
    /// One equilibrium per force.
    pub points: Vec<StretchPoint>,
    /// Wall-clock seconds.
    pub wall_seconds: f64,
}

/// Runs the ladder.
pub fn run(plan: &Plan) -> Result<StretchRun, String> {
    let config = config(plan)?;
    let t0 = std::time::Instant::now();
    let points = run_stretch(&config);
    Ok(StretchRun {
        config,
        points,
        wall_seconds: t0.elapsed().as_secs_f64(),
    })
}

/// `summary.json` of a stretching run.
pub fn summary(plan: &Plan, r: &StretchRun) -> Map<String, Value> {
    let mut m = Map::new();
    m.insert("preset".into(), json!(plan.name));
    m.insert("seed".into(), json!(plan.seed));
    m.insert("wall_seconds".into(), json!(r.wall_seconds));
    m.insert("cells".into(), json!(1));
    let p: &MembraneParams = &r.config.params;
    m.insert("kappa_s_un_per_m".into(), json!(p.kappa_s));
    m.insert("kappa_b_j".into(), json!(p.kappa_b * 1e-18));
    m.insert("radius_um".into(), json!(r.config.radius_um));
    m.insert(
        "stretch".into(),
        Value::Array(
            r.points
                .iter()
                .map(|s| {
                    let mills = mills_at(s.force_pn);
                    json!({
                        "mills2004_axial_um": mills.map(|m| m.0),
                        "mills2004_transverse_um": mills.map(|m| m.1),
                        "force_pn": s.force_pn,
                        "axial_um": s.axial_um,
                        "transverse_um": s.transverse_um,
                        "iterations": s.iterations,
                        "residual": s.residual,
                        "converged": s.converged,
                        "area_change": s.area_change,
                        "volume_change": s.volume_change,
                    })
                })
                .collect(),
        ),
    );
    let all = r.points.iter().all(|s| s.converged);
    m.insert(
        "stop_reason".into(),
        json!(if all { "completed" } else { "unstable" }),
    );
    if !all {
        m.insert("health".into(), json!("some forces did not reach the tolerance within the iteration limit (see `converged`)"));
    }
    m
}
