//! Stability verdicts against the measured map and the textbook limits.

use super::report::sig;
use super::{Limit, Measured, Verdict};
use super::{TAU_MIN_BGK, TAU_MIN_TRT, WALL_SPEED_ACCURATE, WALL_SPEED_MAX};
use crate::fluid::Collision;
use crate::preset::Plan;
use crate::units;

/// Smallest RBC radius that held its shape in sheared suspensions (lattice spacings).
const SUSPENSION_MIN_RADIUS: f64 = 6.0;
/// The paper's cell radius, and the haematocrit from which r below it is warned for long runs.
const PAPER_RADIUS: f64 = 9.0;
const DENSE_HT: f64 = 0.4;

/// Haematocrit between the wall layers from which r = 9 suspensions were measured to stop
/// within 2.5 strain units (the paper's 55 and 65 % settings).
const PAPER_DENSE_HT: f64 = 0.58;

/// The numerical remedies of a dense suspension a plan uses (see [`coarse_suspension_verdict`]).
#[derive(Clone, Copy, Debug)]
pub(super) struct DenseNumerics {
    /// Vertex–surface contact.
    pub surface: bool,
    /// IB kernel support (2, 3, 4).
    pub kernel: u8,
    /// The collapse barrier's modulus.
    pub area_barrier: f64,
    /// The fold barrier's modulus.
    pub fold_barrier: f64,
}

/// Settings of dense suspensions measured to stop before 20 strain units: biconcave cells of
/// r < 6 crease and fold where neighbours press; cells below the paper's r = 9 often stop at
/// ≥ 40 %, and with wall layers at 35 % already; r = 9 with wall layers stops within two strain
/// units at the paper's 55–65 % (between the layers): with φ2 a stiff mode of a vertex on a
/// node blows up, with φ3 a triangle pressed past 1/√3 of its area collapses, and with the
/// collapse barrier too a crease folds over; vertex–vertex contact leaves membranes passing
/// through each other there. Warned, not refused: short runs finish. The measurements are in
/// docs/stability.md. `ht_between` is the free cells' haematocrit between the wall layers (None
/// without them); `numerics` says which of the remedies the plan uses.
pub(super) fn coarse_suspension_verdict(
    radius: f64,
    hematocrit: f64,
    ht_between: Option<f64>,
    numerics: DenseNumerics,
) -> Verdict {
    let ok = radius >= SUSPENSION_MIN_RADIUS;
    let dense = hematocrit >= DENSE_HT && radius < PAPER_RADIUS;
    let walls_small = ht_between.is_some_and(|h| h >= 0.3) && radius < PAPER_RADIUS;
    let walls_dense = ht_between.filter(|&h| h >= PAPER_DENSE_HT);
    let warning = if !ok {
        Some(format!(
            "cell_radius: cells of r = {radius} fold in a suspension within a few strain units; use cells.radius ≥ {SUSPENSION_MIN_RADIUS} and cells.mesh_frequency = radius (docs/stability.md)"
        ))
    } else if walls_small {
        Some(format!(
            "cell_radius: with wall layers, cells of r = {radius} were measured to stop within 8 strain units (fold or blow-up); use r = 9 (docs/stability.md)"
        ))
    } else if dense {
        Some(format!(
            "cell_radius: at {:.0} % cells of r = {radius} may not last 20 strain units (about half fold or blow up first, and the health check stops them); see docs/stability.md",
            100.0 * hematocrit
        ))
    } else {
        walls_dense.map(|h| {
            let n = numerics;
            let ways: Vec<&str> = [
                (n.kernel < 3, "coupling.kernel = \"phi3\" (φ2 blew up at strain 1.3)"),
                (n.area_barrier <= 0.0, "cells.area_barrier = 0.05 (without it a triangle collapsed at 2.3)"),
                (n.fold_barrier <= 0.0, "cells.fold_barrier = κ_B (without it a crease folded at 2.5)"),
                (!n.surface, "contact.surface = true (without it membranes pass through each other)"),
            ]
            .iter()
            .filter(|w| w.0)
            .map(|w| w.1)
            .collect();
            let h = 100.0 * h;
            if ways.is_empty() {
                format!("hematocrit: at {h:.0} % between the wall layers, r = 9 suspensions are not yet shown to last 20 strain units at every seed and Ca (one run with these settings did; docs/stability.md)")
            } else {
                format!(
                    "hematocrit: at {h:.0} % between the wall layers, r = 9 suspensions were measured to stop within 2.5 strain units; use {} (docs/stability.md)",
                    ways.join(" and ")
                )
            }
        })
    };
    Verdict {
        name: "cell_radius",
        value: radius,
        limit: format!(
            "r ≥ {SUSPENSION_MIN_RADIUS} for biconcave cells in a suspension (warned, not refused)"
        ),
        ok: true,
        warning,
        way_out: String::new(),
        fit: false,
    }
}

/// A verdict against a measured upper limit: refused only where an unstable case was found;
/// beyond the largest stable value tried with no unstable one found it warns.
pub(super) fn upper_verdict(
    name: &'static str,
    what: &str,
    value: f64,
    lim: Option<Limit>,
    way_out: &str,
) -> Option<Verdict> {
    let l = lim?;
    let (ok, limit) = match l.unstable {
        Some(u) => (
            value <= l.stable,
            format!(
                "{what} ≤ {} (measured; unstable at {})",
                sig(l.stable),
                sig(u)
            ),
        ),
        None => (
            true,
            format!("{what} ≤ {} tried, all stable", sig(l.stable)),
        ),
    };
    Some(Verdict {
        name,
        value,
        limit,
        ok,
        warning: (l.unstable.is_none() && value > l.stable).then(|| {
            format!(
                "{name}: {what} = {} is beyond the measured map (stable up to {}): watch the health checks; {way_out}",
                sig(value),
                sig(l.stable)
            )
        }),
        way_out: way_out.into(),
        fit: false,
    })
}

/// The stability verdicts of a plan with a fluid (`suspension`: several cells, held to the
/// dense suspension's limits where tighter), with their derived rows and the parameters that
/// have no measured limit.
pub(super) fn verdicts(
    plan: &Plan,
    suspension: bool,
) -> (Vec<(&'static str, String)>, Vec<Verdict>, Vec<String>) {
    let mut row = Vec::new();
    let mut verdicts = Vec::new();
    let mut unmapped = Vec::new();
    let tau = plan.fluid.tau;
    let u = plan.wall_speed();
    let ma = units::mach(u);
    let m = Measured::get();
    let tighter_min = |c: f64, l: Option<Limit>| match l {
        Some(Limit {
            stable,
            unstable: Some(_),
        }) => c.max(stable),
        _ => c,
    };
    if let Some(c) = plan.cells.as_ref() {
        let edge = crate::stability_map::mesh_edge(c.radius, c.mesh_frequency);
        // Lattice units: ρ = Δx = Δt = 1.
        let xs = c.kappa_s;
        let xa = c.kappa_alpha;
        let xb = c.kappa_b / (edge * edge);
        row.push(("kappa_S dt^2/(rho dx^3)", sig(xs)));
        row.push(("kappa_alpha dt^2/(rho dx^3)", sig(xa)));
        row.push(("kappa_B dt^2/(rho dx^3 l^2)", sig(xb)));
        let (lim_a, dense) =
            Measured::for_scene(m.kappa_alpha, m.suspension_kappa_alpha, suspension);
        let what_a = if dense {
            "κ_α Δt²/(ρ Δx³) in a suspension (measured at 45 % over 20 strain units)"
        } else {
            "κ_α Δt²/(ρ Δx³)"
        };
        verdicts.extend(upper_verdict(
            "kappa_s",
            "κ_S Δt²/(ρ Δx³)",
            xs,
            m.kappa_s,
            "a smaller cells.kappa_s in lattice units, keeping Ca by lowering the shear rate with it (raising τ does not help: the limit is inertial); for fixed physical moduli a finer lattice at the same τ (κ Δt²/(ρ Δx³) ∝ Δx)",
        ));
        verdicts.extend(upper_verdict(
            "kappa_alpha",
            what_a,
            xa,
            lim_a,
            "a smaller cells.kappa_alpha (local area is then held more loosely; κ_A still holds the total area)",
        ));
        verdicts.extend(upper_verdict(
            "kappa_b",
            "κ_B Δt²/(ρ Δx³ ℓ²)",
            xb,
            m.kappa_b,
            "a smaller cells.kappa_b, or a coarser mesh (smaller cells.mesh_frequency)",
        ));
        // Measured at the map's base point only (r = 4, n = 4): how these move with the
        // radius and the mesh is not mapped; without a measured limit they are listed
        // as not mapped.
        for (name, what, value, lim, way) in [
            (
                "kappa_a",
                "κ_A",
                c.kappa_a,
                m.kappa_a,
                "a smaller cells.kappa_a (the total area is then held more loosely)",
            ),
            (
                "kappa_v",
                "κ_V",
                c.kappa_v,
                m.kappa_v,
                "a smaller cells.kappa_v (the volume is then held more loosely)",
            ),
        ] {
            match upper_verdict(name, what, value, lim, way) {
                Some(v) => verdicts.push(v),
                None => unmapped.push(format!("{name} = {}", sig(value))),
            }
        }
        if c.wall_layer {
            match upper_verdict(
                "wall_spring",
                "wall-layer spring",
                c.wall_spring,
                m.wall_spring,
                "a smaller cells.wall_spring (the wall layers then trail their anchors further)",
            ) {
                Some(v) => verdicts.push(v),
                None => unmapped.push(format!("wall_spring = {}", sig(c.wall_spring))),
            }
        }
        if let Some(l) = m.edge_max.filter(|l| l.unstable.is_some()) {
            verdicts.push(Verdict {
                name: "mesh_edge",
                value: edge,
                limit: format!("ℓ ≤ {} spacings (measured)", sig(l.stable)),
                ok: edge <= l.stable,
                warning: None,
                way_out: format!(
                    "a finer mesh: cells.mesh_frequency ≥ {}",
                    (1.05 * c.radius / l.stable).ceil()
                ),
                fit: false,
            });
        }
        if let Some(l) = m.edge_min.filter(|l| l.unstable.is_some()) {
            verdicts.push(Verdict {
                name: "mesh_edge_min",
                value: edge,
                limit: format!("ℓ ≥ {} spacings (measured)", sig(l.stable)),
                ok: edge >= l.stable,
                warning: None,
                way_out: format!(
                    "a coarser mesh: cells.mesh_frequency ≤ {}",
                    (1.05 * c.radius / l.stable).floor()
                ),
                fit: false,
            });
        }
    }
    let (tau_min, way) = match plan.fluid.collision {
        Collision::Bgk => (
            tighter_min(TAU_MIN_BGK, m.tau_bgk),
            "raise fluid.tau, or use fluid.collision = \"trt\" with magic = 0.25",
        ),
        Collision::Trt { .. } => (tighter_min(TAU_MIN_TRT, m.tau_trt), "raise fluid.tau"),
    };
    verdicts.push(Verdict {
        name: "tau",
        value: tau,
        limit: format!("τ ≥ {tau_min}"),
        ok: tau >= tau_min,
        warning: None,
        way_out: way.into(),
        fit: false,
    });
    // The measured wall-speed bound (data/stability.toml) is the membrane folding at high
    // Ca, not the fluid: the fluid's limit stays the textbook one.
    let wall_max = WALL_SPEED_MAX;
    verdicts.push(Verdict {
        name: "wall_mach",
        value: u,
        limit: format!("U ≤ {wall_max} (Ma ≤ {:.2})", units::mach(wall_max)),
        ok: u <= wall_max,
        warning: (u > WALL_SPEED_ACCURATE).then(|| {
            format!("U = {} > {WALL_SPEED_ACCURATE}: compressibility error ~ Ma² = {:.1e}; for accuracy lower the wall speed and raise τ at the same Ca", sig(u), ma * ma)
        }),
        way_out: "lower flow.wall_speed (at a fixed shear rate: a smaller box or more steps)".into(),
        fit: false,
    });
    (row, verdicts, unmapped)
}
