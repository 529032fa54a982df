//! The measured stability map (docs/stability.md): one-parameter sweeps around the `single-cell`
//! preset and a κ_S × τ map, each case a forced 3000-step headless run recorded as stable or
//! unstable (with the health check, its step and message). The boundaries go into
//! `data/stability.toml` in dimensionless form, which `check` compiles in.
//!
//! Held fixed in every case unless swept: the `single-cell` preset (r = 4, n = 4, 24×16×24,
//! BGK τ = 1, moduli (κ_S, κ_B, κ_α, κ_A, κ_V) = (0.02, 8e-4, 1, 1, 1), kernel φ2) and its
//! **wall speed** U = 0.018 (γ̇ = 1.5e-3), not its Ca: changing κ_S or τ at a fixed Ca would
//! change the shear too and mix the fluid's limits into the membrane's. The wall-layer spring
//! is swept with `cells.wall_layer = true` (four tied cells besides the free one).
//!
//! A second base point is a dense suspension, the `suspension-ht45` preset (30³, 45 %, r = 6,
//! n = 6, U = 0.03) run for the paper's 20 strain units (10 000 steps), with κ_α swept over three
//! seeds: its limit there is a third of one cell's, and `check` holds scenes with several cells to
//! it. Over the preset's own 8 strain units κ_α = 1.25 ran for every seed; over 20 it blew up for
//! one, so the longer run is the one that bounds production runs. A suspension case whose
//! membrane folds over (r = 6 cells crease after ≈ 10 strain at 45 %, whatever κ_α) says nothing
//! about κ_α's bound and counts as neither stable nor unstable.
//!
//! Dimensionless numbers. The first guess, a viscous relaxation per step κ Δt/(η ℓ), is refuted
//! by the map: at the base moduli τ = 0.505 runs (κ_α Δt/(η ℓ) ≈ 570) while κ_α = 10 at τ = 1
//! (≈ 57) fails at once, and the κ_α bound hardly moves with τ (0.505 … 3) or ℓ (0.5 … 2.1).
//! The explicit step is limited by inertia instead: the force on a vertex goes, within one step,
//! into the momentum of the fluid under its kernel, mass ~ ρ Δx³, so a membrane mode of
//! stiffness κ oscillates at ω ≈ √(κ/(ρ Δx³)) and the step needs ω Δt = O(1). Hence
//! κ_S Δt²/(ρ Δx³), κ_α Δt²/(ρ Δx³) (κ_S, κ_α: force/length) and κ_B Δt²/(ρ Δx³ ℓ²) (κ_B: energy,
//! a bending stiffness κ_B/ℓ² for a mesh edge ℓ ≈ 1.05 r/n); in lattice units (ρ = Δx = Δt = 1)
//! they are κ_S, κ_α and κ_B/ℓ². The κ Δt/(η ℓ) values are still listed.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use super::{exec, quick_or_full, run_or_resume, Exec, Source, StudyFolder, StudyRun};
use crate::headless::{AppError, RunRequest};
use crate::preset::{parse_value, Override};
pub use crate::stability_map::mesh_edge;

/// Steps per case.
pub const STEPS: u64 = 3000;
/// The base wall speed: the `single-cell` preset's (Ca = 0.05, τ = 1, κ_S = 0.02, r = 4, L_z = 24).
pub const BASE_WALL_SPEED: f64 = 0.018;
/// Base point values.
const BASE_TAU: f64 = 1.0;
const BASE_KS: f64 = 0.02;
const BASE_KA: f64 = 1.0;
const BASE_KB: f64 = 8e-4;
const BASE_R: f64 = 4.0;
const BASE_N: usize = 4;
/// The dense-suspension base point: the preset, the seeds each of its values runs with (a value
/// is stable only if no seed blew up and one ran to the end) and the run length (the paper's).
const SUSPENSION_PRESET: &str = "suspension-ht45";
const SUSPENSION_SEEDS: [u64; 3] = [1, 2, 3];
/// Strain units per suspension case in the full study; `--quick` keeps the preset's own 8.
const SUSPENSION_STRAIN: f64 = 20.0;

/// One case of the study.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Case {
    /// Case name (also the run folder).
    pub name: String,
    /// Which sweep.
    pub sweep: &'static str,
    /// τ.
    pub tau: f64,
    /// `bgk` or `trt`.
    pub collision: &'static str,
    /// Wall speed.
    pub wall_speed: f64,
    /// κ_S.
    pub kappa_s: f64,
    /// κ_α.
    pub kappa_alpha: f64,
    /// κ_B.
    pub kappa_b: f64,
    /// IB kernel (2, 3, 4).
    pub kernel: u8,
    /// Mesh frequency.
    pub mesh_frequency: usize,
    /// κ_A.
    pub kappa_a: f64,
    /// κ_V.
    pub kappa_v: f64,
    /// Wall-layer spring, with `cells.wall_layer = true` (None: the preset's, no wall layers).
    pub wall_spring: Option<f64>,
    /// The preset the case runs: `single-cell`, or the suspension base point (which keeps its
    /// own settings but the swept κ_α and the seed).
    pub preset: &'static str,
    /// `scene.seed`.
    pub seed: u64,
    /// `run.strain` for a suspension case (None: the preset's; single-cell cases run `STEPS`).
    pub strain: Option<f64>,
    /// Cell radius (for the mesh edge) and box height (for Ca), the preset's.
    pub radius: f64,
    /// Box height L_z.
    pub height: f64,
    /// Outcome: `stable`, `unstable`, `folded` (a suspension case whose membrane folded over:
    /// no verdict on its modulus), `refused` or `error`.
    pub outcome: String,
    /// Step of the failed health check (or the last step).
    pub step: u64,
    /// Health message.
    pub message: String,
    /// Wall seconds.
    pub wall_seconds: f64,
}

impl Case {
    fn base(sweep: &'static str) -> Case {
        Case {
            name: String::new(),
            sweep,
            tau: BASE_TAU,
            collision: "bgk",
            wall_speed: BASE_WALL_SPEED,
            kappa_s: BASE_KS,
            kappa_alpha: BASE_KA,
            kappa_b: BASE_KB,
            kernel: 2,
            mesh_frequency: BASE_N,
            kappa_a: 1.0,
            kappa_v: 1.0,
            wall_spring: None,
            preset: "single-cell",
            seed: 1,
            strain: None,
            radius: BASE_R,
            height: 24.0,
            outcome: String::new(),
            step: 0,
            message: String::new(),
            wall_seconds: 0.0,
        }
    }
    /// η = (τ − ½)/3.
    pub fn eta(&self) -> f64 {
        (self.tau - 0.5) / 3.0
    }
    /// Mesh edge ℓ.
    pub fn edge(&self) -> f64 {
        mesh_edge(self.radius, self.mesh_frequency)
    }
    /// κ_S Δt²/(ρ Δx³) (lattice units: κ_S).
    pub fn xs(&self) -> f64 {
        self.kappa_s
    }
    /// κ_α Δt²/(ρ Δx³).
    pub fn xa(&self) -> f64 {
        self.kappa_alpha
    }
    /// κ_B Δt²/(ρ Δx³ ℓ²).
    pub fn xb(&self) -> f64 {
        self.kappa_b / self.edge().powi(2)
    }
    /// κ_S Δt/(η ℓ), the viscous number (listed, not used for a limit).
    pub fn vs(&self) -> f64 {
        self.kappa_s / (self.eta() * self.edge())
    }
    /// κ_α Δt/(η ℓ).
    pub fn va(&self) -> f64 {
        self.kappa_alpha / (self.eta() * self.edge())
    }
    /// Ca = η γ̇ r/κ_S.
    pub fn ca(&self) -> f64 {
        self.eta() * 2.0 * self.wall_speed / self.height * self.radius / self.kappa_s
    }
    fn stable(&self) -> bool {
        self.outcome == "stable"
    }
    /// The suspension base point at κ_α and a seed, with the preset's own values recorded
    /// (read from the built-in preset, so they follow it).
    fn suspension(kappa_alpha: f64, seed: u64, strain: Option<f64>) -> Case {
        let plan = crate::preset::Plan::load(SUSPENSION_PRESET, &[])
            .expect("the built-in suspension preset loads");
        let c = plan
            .cells
            .as_ref()
            .expect("the suspension preset has cells");
        Case {
            name: format!("suspension-kappa_alpha-{kappa_alpha}-seed{seed}"),
            tau: plan.fluid.tau,
            wall_speed: plan.wall_speed(),
            kappa_s: c.kappa_s,
            kappa_alpha,
            kappa_b: c.kappa_b,
            kappa_a: c.kappa_a,
            kappa_v: c.kappa_v,
            mesh_frequency: c.mesh_frequency,
            preset: SUSPENSION_PRESET,
            seed,
            strain,
            radius: c.radius,
            height: plan.box_size.map_or(0.0, |b| b[2] as f64),
            ..Case::base("suspension-kappa_alpha")
        }
    }
    /// The suspension base point in words, from its recorded values.
    fn suspension_base() -> String {
        let c = Case::suspension(1.0, 1, None);
        format!(
            "L_z = {}, r = {}, n = {}, τ = {}, U = {}; {SUSPENSION_STRAIN} strain units, `--quick` the preset's own",
            c.height, c.radius, c.mesh_frequency, c.tau, c.wall_speed
        )
    }
    fn overrides(&self) -> Vec<Override> {
        let v = if self.preset == SUSPENSION_PRESET {
            let mut v = vec![
                ("cells.kappa_alpha", format!("{}", self.kappa_alpha)),
                ("scene.seed", format!("{}", self.seed)),
            ];
            if let Some(s) = self.strain {
                v.push(("run.strain", format!("{s:?}")));
            }
            v
        } else {
            self.single_cell_overrides()
        };
        v.into_iter()
            .map(|(k, s)| Override {
                key: k.into(),
                value: parse_value(&s),
            })
            .collect()
    }
    fn single_cell_overrides(&self) -> Vec<(&'static str, String)> {
        let mut v = vec![
            ("fluid.tau", format!("{}", self.tau)),
            ("flow.wall_speed", format!("{}", self.wall_speed)),
            ("cells.kappa_s", format!("{}", self.kappa_s)),
            ("cells.kappa_alpha", format!("{}", self.kappa_alpha)),
            ("cells.kappa_b", format!("{}", self.kappa_b)),
            ("cells.mesh_frequency", format!("{}", self.mesh_frequency)),
            ("coupling.kernel", format!("\"phi{}\"", self.kernel)),
            ("cells.kappa_a", format!("{}", self.kappa_a)),
            ("cells.kappa_v", format!("{}", self.kappa_v)),
            ("run.steps", format!("{STEPS}")),
            ("run.sample_every", "50".into()),
        ];
        if self.collision == "trt" {
            v.push(("fluid.collision", "\"trt\"".into()));
            v.push(("fluid.magic", "0.25".into()));
        }
        if let Some(k) = self.wall_spring {
            v.push(("cells.wall_layer", "true".into()));
            v.push(("cells.wall_spring", format!("{k}")));
        }
        v
    }
}

/// The cases of the study.
pub fn cases(quick: bool) -> Vec<Case> {
    let pick = |full: &[f64], q: &[f64]| if quick { q.to_vec() } else { full.to_vec() };
    let mut out = Vec::new();
    for ks in pick(
        &[
            0.001, 0.003, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0,
        ],
        &[0.001, 0.02, 0.2, 1.0, 3.0, 10.0],
    ) {
        let mut c = Case::base("kappa_s");
        c.kappa_s = ks;
        c.name = format!("kappa_s-{ks}");
        out.push(c);
    }
    for ka in pick(
        &[0.1, 0.3, 1.0, 3.0, 10.0, 20.0, 50.0, 100.0],
        &[0.1, 1.0, 10.0, 30.0, 100.0],
    ) {
        let mut c = Case::base("kappa_alpha");
        c.kappa_alpha = ka;
        c.name = format!("kappa_alpha-{ka}");
        out.push(c);
    }
    for kb in pick(
        &[8e-5, 8e-4, 4e-3, 0.02, 0.08, 0.3, 1.0],
        &[8e-4, 0.02, 0.3],
    ) {
        let mut c = Case::base("kappa_b");
        c.kappa_b = kb;
        c.name = format!("kappa_b-{kb}");
        out.push(c);
    }
    for (sweep, full, q) in [
        (
            "kappa_a",
            &[2.0, 3.0, 5.0, 10.0, 100.0][..],
            &[5.0, 10.0][..],
        ),
        ("kappa_v", &[2.0, 3.0, 4.0, 5.0, 10.0], &[3.0, 5.0]),
        ("wall_spring", &[0.1, 1.0, 3.0, 5.0], &[1.0, 3.0]),
    ] {
        for x in pick(full, q) {
            let mut c = Case::base(sweep);
            match sweep {
                "kappa_a" => c.kappa_a = x,
                "kappa_v" => c.kappa_v = x,
                _ => c.wall_spring = Some(x),
            }
            c.name = format!("{sweep}-{x}");
            out.push(c);
        }
    }
    let (seeds, strain): (&[u64], _) = if quick {
        (&[1], None)
    } else {
        (&SUSPENSION_SEEDS, Some(SUSPENSION_STRAIN))
    };
    for ka in pick(&[1.0, 1.25, 1.5, 2.0, 3.0], &[1.25, 2.0]) {
        for &seed in seeds {
            out.push(Case::suspension(ka, seed, strain));
        }
    }
    for coll in ["bgk", "trt"] {
        for tau in pick(
            &[0.505, 0.51, 0.52, 0.53, 0.55, 0.6, 0.7, 1.0, 1.5, 2.0, 3.0],
            &[0.505, 0.52, 0.55, 1.0, 3.0],
        ) {
            let mut c = Case::base("tau");
            c.tau = tau;
            c.collision = coll;
            c.name = format!("tau-{coll}-{tau}");
            out.push(c);
        }
    }
    for u in pick(
        &[0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.35, 0.4, 0.5],
        &[0.01, 0.1, 0.3, 0.5],
    ) {
        let mut c = Case::base("wall_speed");
        c.wall_speed = u;
        c.name = format!("wall_speed-{u}");
        out.push(c);
    }
    for k in [2u8, 3, 4] {
        let mut c = Case::base("kernel");
        c.kernel = k;
        c.name = format!("kernel-phi{k}");
        out.push(c);
    }
    let ns: &[usize] = if quick {
        &[1, 2, 4, 8, 14]
    } else {
        &[1, 2, 3, 4, 6, 8, 10, 14]
    };
    for &n in ns {
        let mut c = Case::base("mesh");
        c.mesh_frequency = n;
        c.name = format!("mesh-n{n}");
        out.push(c);
    }
    let (kss, taus): (&[f64], &[f64]) = if quick {
        (&[0.02, 0.2, 2.0], &[0.52, 0.6, 1.0, 3.0])
    } else {
        (
            &[0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0],
            &[0.505, 0.51, 0.52, 0.55, 0.6, 0.7, 0.8, 1.0, 1.5, 2.0, 3.0],
        )
    };
    for &tau in taus {
        for &ks in kss {
            let mut c = Case::base("map");
            c.tau = tau;
            c.kappa_s = ks;
            c.name = format!("map-tau{tau}-ks{ks}");
            out.push(c);
        }
    }
    out
}

/// "… at step N, …" → N.
fn step_of(msg: &str) -> Option<u64> {
    let i = msg.find("at step ")?;
    msg[i + 8..]
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}

/// The outcome of a case that is planned or not finished when collected.
const MISSING: &str = "missing";

fn run_case(c: &mut Case, folder: &StudyFolder) -> Result<(), AppError> {
    let req = RunRequest {
        preset: c.preset.into(),
        overrides: c.overrides(),
        out: Some(folder.out.join("cases").join(&c.name)),
        force: true,
        quiet: true,
        ..Default::default()
    };
    let t0 = Instant::now();
    let res = run_or_resume(folder, &req, None);
    c.wall_seconds = t0.elapsed().as_secs_f64();
    match res {
        Ok(StudyRun {
            source: Source::Missing,
            ..
        }) => c.outcome = MISSING.into(),
        Ok(StudyRun {
            health_stop: None,
            summary,
            ..
        }) => {
            c.outcome = "stable".into();
            c.step = summary["steps"].as_u64().unwrap_or(0);
        }
        Ok(StudyRun {
            health_stop: Some(m),
            ..
        }) => {
            let fold = m.contains("health check `triangle`") && m.contains("folded over");
            c.outcome = if fold && c.preset == SUSPENSION_PRESET {
                "folded"
            } else {
                "unstable"
            }
            .into();
            c.step = step_of(&m).unwrap_or(0);
            c.message = m.split("; last good state").next().unwrap_or(&m).into();
        }
        // A stale run or an interrupted study ends the study, as elsewhere.
        Err(e @ (AppError::BadInput(_) | AppError::Interrupted { .. })) => return Err(e),
        Err(e @ AppError::Refused(_)) => {
            c.outcome = "refused".into();
            c.message = e.to_string();
        }
        Err(e) => {
            c.outcome = "error".into();
            c.message = e.to_string();
        }
    }
    Ok(())
}

/// A boundary found in one direction.
#[derive(Clone, Copy, Debug)]
pub struct Bound {
    /// The last stable value before the first unstable one (or the last tested).
    pub value: f64,
    /// The first unstable value, if one was found.
    pub first_unstable: Option<f64>,
}

/// Largest stable x below the smallest unstable x (points: (x, stable)).
fn upper(points: &[(f64, bool)]) -> Option<Bound> {
    let bad = points
        .iter()
        .filter(|p| !p.1)
        .map(|p| p.0)
        .fold(f64::INFINITY, f64::min);
    let value = points
        .iter()
        .filter(|p| p.1 && p.0 < bad)
        .map(|p| p.0)
        .fold(f64::NEG_INFINITY, f64::max);
    value.is_finite().then_some(Bound {
        value,
        first_unstable: bad.is_finite().then_some(bad),
    })
}

/// Smallest stable x above the largest unstable x.
fn lower(points: &[(f64, bool)]) -> Option<Bound> {
    let neg: Vec<(f64, bool)> = points.iter().map(|p| (-p.0, p.1)).collect();
    upper(&neg).map(|b| Bound {
        value: -b.value,
        first_unstable: b.first_unstable.map(|x| -x),
    })
}

fn pts(cases: &[Case], sweep: &str, f: impl Fn(&Case) -> Option<f64>) -> Vec<(f64, bool)> {
    cases
        .iter()
        .filter(|c| c.sweep == sweep && c.outcome != "error" && c.outcome != "folded")
        .filter_map(|c| f(c).map(|x| (x, c.stable())))
        .collect()
}

/// The boundaries of a finished study, as (key, bound, comment) rows.
pub fn boundaries(cases: &[Case]) -> Vec<(&'static str, Option<Bound>, String)> {
    let mut rows = Vec::new();
    let tau_bgk = lower(&pts(cases, "tau", |c| {
        (c.collision == "bgk").then_some(c.tau)
    }));
    let tau_trt = lower(&pts(cases, "tau", |c| {
        (c.collision == "trt").then_some(c.tau)
    }));
    // κ_S/(η ℓ): the κ_S sweep at τ = 1 and each τ row of the map above the BGK τ limit; the
    // smallest of the bounded ones (a row without an unstable point bounds nothing).
    let mut xs = upper(&pts(cases, "kappa_s", |c| Some(c.xs())));
    let tmin = tau_bgk.map(|b| b.value).unwrap_or(0.5);
    let mut taus: Vec<f64> = cases
        .iter()
        .filter(|c| c.sweep == "map")
        .map(|c| c.tau)
        .collect();
    taus.dedup();
    for t in taus.into_iter().filter(|t| *t >= tmin) {
        let row = upper(&pts(cases, "map", |c| (c.tau == t).then_some(c.xs())));
        if let Some(r) = row.filter(|r| r.first_unstable.is_some()) {
            if xs.is_none_or(|x| x.first_unstable.is_none() || r.value < x.value) {
                xs = Some(r);
            }
        }
    }
    rows.push((
        "kappa_s_max",
        xs,
        "largest stable κ_S Δt²/(ρ Δx³) (κ_S sweep at τ = 1 and the κ_S × τ map)".into(),
    ));
    rows.push((
        "kappa_alpha_max",
        upper(&pts(cases, "kappa_alpha", |c| Some(c.xa()))),
        "largest stable κ_α Δt²/(ρ Δx³) (κ_α sweep at τ = 1)".into(),
    ));
    for (key, sweep, f, what) in [
        (
            "kappa_a_max",
            "kappa_a",
            (|c: &Case| c.kappa_a) as fn(&Case) -> f64,
            "largest stable κ_A (κ_A sweep, r = 4)",
        ),
        (
            "kappa_v_max",
            "kappa_v",
            |c| c.kappa_v,
            "largest stable κ_V (κ_V sweep, r = 4)",
        ),
        (
            "wall_spring_max",
            "wall_spring",
            |c| c.wall_spring.unwrap_or(0.0),
            "largest stable wall-layer spring (r = 4, cells.wall_layer = true)",
        ),
        (
            "suspension_kappa_alpha_max",
            "suspension-kappa_alpha",
            |c| c.xa(),
            "largest stable κ_α Δt²/(ρ Δx³) in a dense suspension (suspension-ht45; stable: no seed blew up, folds excepted)",
        ),
    ] {
        rows.push((key, upper(&pts(cases, sweep, |c| Some(f(c)))), what.into()));
    }
    rows.push((
        "kappa_b_over_edge2_max",
        upper(&pts(cases, "kappa_b", |c| Some(c.xb()))),
        "largest stable κ_B Δt²/(ρ Δx³ ℓ²) (κ_B sweep at τ = 1, ℓ = 1.05)".into(),
    ));
    rows.push((
        "tau_min_bgk",
        tau_bgk,
        "smallest stable τ, BGK, base moduli, U = 0.018".into(),
    ));
    rows.push((
        "tau_min_trt",
        tau_trt,
        "smallest stable τ, TRT Λ = 1/4, base moduli, U = 0.018".into(),
    ));
    rows.push((
        "wall_speed_max",
        upper(&pts(cases, "wall_speed", |c| Some(c.wall_speed))),
        "largest stable wall speed U (τ = 1, BGK, κ_S = 0.02: Ca grows with U, so this is the membrane at high Ca, not the fluid; `check` keeps its fluid limit 0.3)".into(),
    ));
    rows.push((
        "edge_min",
        lower(&pts(cases, "mesh", |c| {
            (c.edge() <= mesh_edge(BASE_R, BASE_N)).then_some(c.edge())
        })),
        "finest stable mesh edge ℓ (spacings; r = 4, n varied)".into(),
    ));
    rows.push((
        "edge_max",
        upper(&pts(cases, "mesh", |c| {
            (c.edge() >= mesh_edge(BASE_R, BASE_N)).then_some(c.edge())
        })),
        "coarsest stable mesh edge ℓ (spacings; r = 4, n varied)".into(),
    ));
    rows
}

/// The text of `stability.toml`.
pub fn limits_toml(cases: &[Case], quick: bool) -> String {
    let mut s = format!(
        "# Measured stability limits (docs/stability.md), compiled into `rheoscope check`.\n\
         # Written by `rheoscope study stability{}` on {} ({} cases, {STEPS} steps each but the suspension ones;\n\
         # base point: the single-cell preset r = 4, n = 4, 24x16x24, BGK tau = 1,\n\
         # moduli (kS, kB, ka, kA, kV) = (0.02, 8e-4, 1, 1, 1), wall speed held at {BASE_WALL_SPEED};\n\
         # the wall-layer spring with cells.wall_layer = true; `suspension_*`: the {SUSPENSION_PRESET}\n\
         # preset ({base}), seeds {seeds}).\n\
         # Membrane numbers: kS dt^2/(rho dx^3), ka dt^2/(rho dx^3), kB dt^2/(rho dx^3 edge^2), edge = 1.05 r/n\n\
         # (lattice units: kS, ka, kB/edge^2); the viscous kappa dt/(eta edge) does not describe the map.\n\
         # `<key>` is the last stable value before the first unstable one, `<key>_unstable`\n\
         # that first unstable value (absent: none found up to the largest value tried, which\n\
         # is then `<key>` itself).\n\n[limits]\n",
        if quick { " --quick" } else { "" },
        crate::io::utc_stamp(),
        cases.len(),
        seeds = if quick { "1".to_string() } else { format!("{SUSPENSION_SEEDS:?}") },
        base = Case::suspension_base(),
    );
    for (k, b, comment) in boundaries(cases) {
        let _ = writeln!(s, "# {comment}");
        match b {
            Some(b) => {
                let _ = writeln!(s, "{k} = {:e}", b.value);
                if let Some(u) = b.first_unstable {
                    let _ = writeln!(s, "{k}_unstable = {u:e}");
                }
            }
            None => {
                let _ = writeln!(s, "# {k}: no stable point");
            }
        }
    }
    s
}

/// Runs the study into `out`: `stability.csv`, `stability.md`, `stability.toml`; the full
/// study also writes `data/stability.toml` when run from the source tree.
pub fn stability(quick: bool, rerun_stale: bool, out: &Path) -> Result<Vec<Case>, AppError> {
    let folder = StudyFolder::open(out, "stability", quick_or_full(quick), rerun_stale)?;
    let mut all = cases(quick);
    let n = all.len();
    for (i, c) in all.iter_mut().enumerate() {
        run_case(c, &folder)?;
        if c.outcome == MISSING {
            continue;
        }
        eprintln!(
            "study stability [{}/{n}] {:<28} {:<8} step {:>5}  {:.1} s  {}",
            i + 1,
            c.name,
            c.outcome,
            c.step,
            c.wall_seconds,
            c.message.chars().take(90).collect::<String>()
        );
    }
    if exec() == Exec::Plan {
        return Ok(all);
    }
    // A collected study's table holds the cases that have finished.
    let complete = all.iter().all(|c| c.outcome != MISSING);
    all.retain(|c| c.outcome != MISSING);
    let mut csv = String::from("case,sweep,tau,collision,wall_speed,kappa_s,kappa_alpha,kappa_b,kernel,mesh_frequency,edge,eta,ca,ks_inertial,ka_inertial,kb_over_edge2,ks_over_eta_edge,ka_over_eta_edge,outcome,step,message,wall_seconds,preset,seed,kappa_a,kappa_v,wall_spring,strain\n");
    for c in &all {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},phi{},{},{:.4},{:.6},{:.4e},{:.4e},{:.4e},{:.4e},{:.4e},{:.4e},{},{},\"{}\",{:.2},{},{},{},{},{},{}",
            c.name,
            c.sweep,
            c.tau,
            c.collision,
            c.wall_speed,
            c.kappa_s,
            c.kappa_alpha,
            c.kappa_b,
            c.kernel,
            c.mesh_frequency,
            c.edge(),
            c.eta(),
            c.ca(),
            c.xs(),
            c.xa(),
            c.xb(),
            c.vs(),
            c.va(),
            c.outcome,
            c.step,
            c.message.replace('"', "'"),
            c.wall_seconds,
            c.preset,
            c.seed,
            c.kappa_a,
            c.kappa_v,
            c.wall_spring.map(|k| k.to_string()).unwrap_or_default(),
            c.strain.map(|k| k.to_string()).unwrap_or_default()
        );
    }
    let mut md = format!(
        "# Stability map\n\n`rheoscope study stability{}`, {n} cases of {STEPS} steps (the suspension cases: see below), forced past the check. Base: the \
         `single-cell` preset (r = 4, n = 4, 24×16×24, BGK τ = 1, moduli (κ_S, κ_B, κ_α, κ_A, κ_V) = (0.02, 8e-4, 1, 1, 1), φ2); \
         the wall speed U = {BASE_WALL_SPEED} is held (not Ca) unless swept. The `suspension-kappa_alpha` cases run the `{SUSPENSION_PRESET}` preset ({}) but for κ_α and the seed; a case whose membrane folded over (`folded`) counts as neither stable nor unstable. η = (τ − ½)/3, ℓ = 1.05 r/n; membrane numbers κ_S Δt²/(ρΔx³), κ_α Δt²/(ρΔx³), κ_B Δt²/(ρΔx³ℓ²) (see the module doc), κ_S/(ηℓ) listed for comparison.\n\n\
         ## Boundaries\n\n| limit | value | first unstable | from |\n|---|---|---|---|\n",
        if quick { " --quick" } else { "" },
        Case::suspension_base()
    );
    for (k, b, comment) in boundaries(&all) {
        let _ = writeln!(
            md,
            "| `{k}` | {} | {} | {comment} |",
            b.map(|b| format!("{:.4}", b.value)).unwrap_or("–".into()),
            b.and_then(|b| b.first_unstable)
                .map(|x| format!("{x:.4}"))
                .unwrap_or("none found".into())
        );
    }
    let _ = writeln!(md, "\n## Cases\n\n| case | τ | coll. | U | κ_S | κ_α | κ_B | kernel | n (ℓ) | κ_B/ℓ² | κ_S/(ηℓ) | κ_α/(ηℓ) | outcome | step | message |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for c in &all {
        let msg: String = c.message.chars().take(120).collect();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | φ{} | {} ({:.2}) | {:.3} | {:.3} | {:.3} | {} | {} | {} |",
            c.name,
            c.tau,
            c.collision,
            c.wall_speed,
            c.kappa_s,
            c.kappa_alpha,
            c.kappa_b,
            c.kernel,
            c.mesh_frequency,
            c.edge(),
            c.xb(),
            c.vs(),
            c.va(),
            if c.stable() { "stable".to_string() } else { format!("**{}**", c.outcome) },
            c.step,
            msg.replace('|', "/")
        );
    }
    // The κ_S × τ map as a grid.
    let mut taus: Vec<f64> = all
        .iter()
        .filter(|c| c.sweep == "map")
        .map(|c| c.tau)
        .collect();
    taus.dedup();
    let mut kss: Vec<f64> = all
        .iter()
        .filter(|c| c.sweep == "map")
        .map(|c| c.kappa_s)
        .collect();
    kss.sort_by(f64::total_cmp);
    kss.dedup();
    let _ = write!(
        md,
        "\n## κ_S × τ map (S stable, U@step unstable; in brackets κ_S/(ηℓ))\n\n| τ \\ κ_S |"
    );
    for k in &kss {
        let _ = write!(md, " {k} |");
    }
    let _ = write!(md, "\n|---|");
    for _ in &kss {
        let _ = write!(md, "---|");
    }
    md.push('\n');
    for t in &taus {
        let _ = write!(md, "| {t} |");
        for k in &kss {
            let c = all
                .iter()
                .find(|c| c.sweep == "map" && c.tau == *t && c.kappa_s == *k);
            let cell = match c {
                Some(c) if c.stable() => format!("S ({:.2})", c.vs()),
                Some(c) => format!("U@{} ({:.2})", c.step, c.vs()),
                None => "".into(),
            };
            let _ = write!(md, " {cell} |");
        }
        md.push('\n');
    }
    let toml = limits_toml(&all, quick);
    crate::io::write_atomic(&out.join("stability.csv"), csv.as_bytes())?;
    crate::io::write_atomic(&out.join("stability.md"), md.as_bytes())?;
    crate::io::write_atomic(&out.join("stability.toml"), toml.as_bytes())?;
    if complete && !quick && Path::new("data").is_dir() && Path::new("Cargo.toml").is_file() {
        crate::io::write_atomic(Path::new("data/stability.toml"), toml.as_bytes())?;
        eprintln!("wrote data/stability.toml (rebuild to compile it into `check`)");
    }
    print!("{md}");
    Ok(all)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds() {
        let p = [(1.0, true), (2.0, true), (3.0, false), (4.0, true)];
        let b = upper(&p).unwrap();
        assert_eq!((b.value, b.first_unstable), (2.0, Some(3.0)));
        let p = [(0.505, false), (0.52, true), (1.0, true)];
        let b = lower(&p).unwrap();
        assert_eq!((b.value, b.first_unstable), (0.52, Some(0.505)));
        assert_eq!(
            step_of("failed at cell 0 (value 1) at step 350, strain"),
            Some(350)
        );
    }

    /// A suspension value is stable only if no seed blew up, and a fold counts neither way (as
    /// in the measured runs over 20 strain units: κ_α = 1 folded for seed 1 and ran for seeds 2
    /// and 3; 1.25 folded for seed 1, ran for seed 2 and blew up for seed 3), so the boundary is
    /// 1 / 1.25 and `check` reads it back; had seed 3 folded too, 1.25 would be the bound.
    #[test]
    fn suspension_bound_ignores_folds_and_needs_every_seed() {
        let mut cases: Vec<Case> = cases(false)
            .into_iter()
            .filter(|c| c.sweep == "suspension-kappa_alpha")
            .collect();
        assert_eq!(cases.len(), 5 * SUSPENSION_SEEDS.len());
        assert!(cases
            .iter()
            .all(|c| c.preset == SUSPENSION_PRESET && c.strain == Some(SUSPENSION_STRAIN)));
        let overrides = cases[0].overrides();
        assert!(overrides
            .iter()
            .any(|o| o.key == "run.strain" && o.value.as_float() == Some(SUSPENSION_STRAIN)));
        let outcome = |c: &Case, three: &'static str| match (c.kappa_alpha, c.seed) {
            (k, 1) if k <= 1.25 => "folded",
            (1.25, 3) => three,
            (k, _) if k <= 1.25 => "stable",
            _ => "unstable",
        };
        let bound = |cases: &[Case]| {
            boundaries(cases)
                .iter()
                .find(|r| r.0 == "suspension_kappa_alpha_max")
                .and_then(|r| r.1)
                .map(|b| (b.value, b.first_unstable))
        };
        for c in cases.iter_mut() {
            c.outcome = outcome(c, "unstable").into();
        }
        assert_eq!(bound(&cases), Some((1.0, Some(1.25))));
        let m = crate::stability_map::Measured::parse(&limits_toml(&cases, false)).unwrap();
        let l = m.suspension_kappa_alpha.expect("read back");
        assert_eq!((l.stable, l.unstable), (1.0, Some(1.25)));
        for c in cases.iter_mut() {
            c.outcome = outcome(c, "folded").into();
        }
        assert_eq!(bound(&cases), Some((1.25, Some(1.5))));
    }
}
