//! Pre-run check: the derived numbers of a plan and a verdict per stability criterion.
//!
//! `rheoscope check`, `run` and `tui` use it, and the runner checks every live change with it
//! before the change reaches the `World`. The fluid's limits are the textbook ones, tightened
//! where the measured map (`crate::stability_map`) is stricter; the membrane's are the map,
//! held against κ_S Δt²/(ρ Δx³), κ_α Δt²/(ρ Δx³) and κ_B Δt²/(ρ Δx³ ℓ²) (docs/stability.md).
//!
//! Layer: above `scene` (it reads plans and, for the cost, times `World::step`), below the
//! runner and the front ends. Parts: `limits` (stability verdicts), `fit` (fitting the cells
//! into the box), `cost` (the calibrated cost estimate), `disk` (the mesh series' disk),
//! `report` (the printed report).

mod cost;
mod disk;
mod fit;
mod limits;
pub mod memory;
mod report;

use crate::fluid::Collision;
use crate::preset::Plan;
use crate::units;

pub use crate::stability_map::{Limit, Measured, STABILITY_TOML};
pub use cost::Estimate;
pub use disk::SeriesCost;
pub use fit::CellGeometry;
pub use memory::Budget;
pub use report::sig;

/// One criterion's verdict.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Verdict {
    /// Short name (`tau`, `wall_mach`).
    pub name: &'static str,
    /// The value checked.
    pub value: f64,
    /// The limit it is held against, in words.
    pub limit: String,
    /// Passed?
    pub ok: bool,
    /// A warning that does not refuse the run (accuracy rather than stability).
    pub warning: Option<String>,
    /// For a failure: how to get inside the limit.
    pub way_out: String,
    /// A limit of fitting the cells into the box (not of stability): worded so on failure.
    pub fit: bool,
}

/// Derived numbers and verdicts for a plan.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Check {
    /// The report's first lines: the preset, where it came from, its description.
    #[serde(skip)]
    pub title: String,
    /// (name, value, unit or meaning) rows for display.
    pub derived: Vec<(String, String)>,
    /// The criteria.
    pub verdicts: Vec<Verdict>,
    /// Parameters with no measured limit (`name = value`): listed as not mapped.
    pub unmapped: Vec<String>,
    /// Estimated memory in bytes, all of it.
    pub memory_bytes: f64,
    /// The parts of `memory_bytes`: (what, bytes).
    pub memory: Vec<(&'static str, f64)>,
    /// The disk of the cell-mesh series (None without cells).
    pub mesh_series: Option<SeriesCost>,
}

/// Largest wall speed for a stable run: Ma = √3 U ≈ 0.52. Beyond it BGK and TRT
/// both lose positivity of the equilibrium near the walls.
pub const WALL_SPEED_MAX: f64 = 0.3;
/// Wall speed above which compressibility errors (∝ Ma²) exceed about 3 % density variation.
pub const WALL_SPEED_ACCURATE: f64 = 0.1;
/// Smallest τ for BGK: below it BGK between moving walls is fragile; TRT tolerates less.
pub const TAU_MIN_BGK: f64 = 0.55;
/// Smallest τ for TRT (Λ = 1/4 is its most stable choice).
pub const TAU_MIN_TRT: f64 = 0.505;

/// What to do when the memory does not fit.
const MEMORY_WAY_OUT: &str =
    "use a smaller box.size or fewer cells, or fluid.precision = \"f32\" (the populations take half)";

impl Check {
    /// Evaluates a plan, its memory against what the process may use now.
    pub fn of(plan: &Plan) -> Check {
        Check::against(plan, &Budget::now(), false)
    }

    /// Evaluates a live change of a running world (or a resumed one): the world keeps its
    /// memory, as a change cannot alter the box, the cells or the storage precision.
    pub fn of_live(plan: &Plan) -> Check {
        Check::against(plan, &Budget::now(), true)
    }

    /// Evaluates a plan against a memory budget; `live`: the memory is held already.
    pub fn against(plan: &Plan, budget: &Budget, live: bool) -> Check {
        let mut derived = Vec::new();
        let mut verdicts = Vec::new();
        let mut fits = Vec::new();
        let mut unmapped = Vec::new();
        let mut row = |k: &str, v: String| derived.push((k.to_string(), v));
        let mut memory = Vec::new();
        let mut mesh_series = None;
        // Several cells: the suspension limits of the map apply where tighter.
        let mut suspension = false;
        if let Some(b) = plan.box_size {
            let tau = plan.fluid.tau;
            let nu = crate::fluid::nu_from_tau(tau);
            let u = plan.wall_speed();
            let g = plan.shear_rate();
            let ma = units::mach(u);
            row(
                "box",
                format!("{} x {} x {} ({} nodes)", b[0], b[1], b[2], plan.nodes()),
            );
            row("tau", format!("{tau}"));
            row(
                "collision",
                match plan.fluid.collision {
                    Collision::Bgk => "BGK".into(),
                    Collision::Trt { magic } => format!("TRT, magic Λ = {magic}"),
                },
            );
            row("nu (lattice)", format!("{nu:.6}"));
            row("eta (lattice)", format!("{:.6}", plan.eta()));
            row("wall speed U", format!("{u:.6}"));
            row(
                "wall Mach number",
                format!("{ma:.4} (density varies by about Ma² = {:.2e})", ma * ma),
            );
            row("shear rate (nominal 2U/Lz)", format!("{g:.6e}"));
            let bytes_per_value = match plan.fluid.precision {
                crate::fluid::Precision::F64 => 8.0,
                crate::fluid::Precision::F32 => 4.0,
            };
            // 19 populations per node, in place (AA pattern), with a ghost layer beyond each wall.
            let planes = (b[0] * b[1] * (b[2] + 2)) as f64;
            memory.push(("populations", 19.0 * bytes_per_value * planes));
            if let Some(sc) = plan.scale {
                row("dx", format!("{:.4} um", sc.dx * 1e6));
                row("dt", format!("{:.4e} s", sc.dt));
                if g > 0.0 {
                    row("shear rate (physical)", format!("{:.4} 1/s", g / sc.dt));
                }
            }
            if let Some(c) = plan.cells.as_ref() {
                let r = c.radius;
                row(
                    "cell shape",
                    format!(
                        "{:?}, mesh frequency {} ({} facets)",
                        c.shape,
                        c.mesh_frequency,
                        20 * c.mesh_frequency * c.mesh_frequency
                    ),
                );
                row("cell radius (nodes)", format!("{r}"));
                // Icosphere edge ≈ 1.05 R / n on the sphere; the RBC map shortens some.
                let edge = 1.05 * r / c.mesh_frequency as f64;
                row("mesh edge (spacings, approx.)", format!("{edge:.2}"));
                let ca = units::capillary(plan.eta(), g, r, c.kappa_s);
                row("Ca = eta shear r / kappa_S", format!("{ca:.4}"));
                row("Re = shear r^2 / nu", format!("{:.4}", g * r * r / nu));
                row(
                    "reduced bending kB/(kS r^2)",
                    format!("{:.3e}", units::reduced_bending(c.kappa_b, c.kappa_s, r)),
                );
                row(
                    "moduli (kS, kB, ka, kA, kV)",
                    format!(
                        "({}, {}, {}, {}, {})",
                        c.kappa_s, c.kappa_b, c.kappa_alpha, c.kappa_a, c.kappa_v
                    ),
                );
                let steps = plan.total_steps();
                row("steps", format!("{steps} (strain {:.2})", steps as f64 * g));
                let g = CellGeometry::of(c, b, plan.seed);
                suspension = g.cells() > 1;
                if g.cells() > 1 {
                    row(
                        "cells",
                        format!(
                            "{} free + {} wall-layer, {} vertices each",
                            g.free_cells, g.wall_cells, g.vertices_per_cell
                        ),
                    );
                }
                let nvt = g.vertices() as f64;
                memory.push(("force field", (plan.nodes() * 3 * 8) as f64));
                // Per vertex: position, force, velocity, and an anchor for wall-layer vertices;
                // the reference model once; the coupling's own buffers.
                memory.push((
                    "cells",
                    nvt * 72.0
                        + (g.wall_cells * g.vertices_per_cell * 24) as f64
                        + 400.0 * g.vertices_per_cell as f64
                        + crate::coupling::Coupler::memory_bytes(b, g.vertices()) as f64,
                ));
                if g.cells() > 1 {
                    let w = plan.contact_range.max(1.0);
                    let bins: f64 = b.iter().map(|&l| (l as f64 / w).floor().max(1.0)).product();
                    memory.push(("cell list", 4.0 * bins + 72.0 * nvt));
                }
                fits = fit::fit_verdicts(plan, c, &g);
                mesh_series = SeriesCost::of(plan, b);
                if let Some(s) = &mesh_series {
                    row("mesh series (disk)", s.line(plan));
                }
            }
            // The copy of the state a health-check stop writes (runner's last good state, renewed
            // every 1000 steps): populations in f64 canonical order, the force field, and per
            // vertex position, velocity, force (and anchor).
            let vertex_arrays = plan
                .cells
                .as_ref()
                .map(|c| {
                    let g = CellGeometry::of(c, b, plan.seed);
                    (g.vertices() * 72 + g.wall_cells * g.vertices_per_cell * 24) as f64
                        + (plan.nodes() * 24) as f64
                })
                .unwrap_or(0.0);
            memory.push((
                "last good state",
                (19 * 8 * plan.nodes()) as f64 + vertex_arrays,
            ));
            let (rows, stable, more_unmapped) = limits::verdicts(plan, suspension);
            for (k, v) in rows {
                row(k, v);
            }
            verdicts.extend(stable);
            unmapped.extend(more_unmapped);
        }
        verdicts.extend(fits);
        let memory_bytes: f64 = memory.iter().map(|m| m.1).sum();
        if plan.box_size.is_some() {
            let held = if live { memory_bytes } else { 0.0 };
            let (ok, warning, limit) = memory::verdict(memory_bytes, held, budget);
            verdicts.push(Verdict {
                name: "memory",
                value: memory_bytes,
                limit,
                ok,
                warning,
                way_out: MEMORY_WAY_OUT.into(),
                fit: false,
            });
        }
        let mut title = format!("preset {} ({})", plan.name, plan.origin);
        if !plan.description.is_empty() {
            title += &format!("\n  {}", plan.description);
        }
        Check {
            title,
            derived,
            verdicts,
            unmapped,
            memory_bytes,
            memory,
            mesh_series,
        }
    }

    /// The first failed criterion as a one-line message, if any.
    pub fn first_failure(&self) -> Option<String> {
        self.failures().into_iter().next()
    }

    /// All failures, one line each.
    pub fn failures(&self) -> Vec<String> {
        self.verdicts
            .iter()
            .filter(|v| !v.ok)
            .map(|v| {
                if v.name == "memory" {
                    return format!(
                        "memory: the run needs {} but {}; {}",
                        crate::mem::bytes(v.value as u64),
                        v.limit,
                        v.way_out
                    );
                }
                format!(
                    "{} = {} is outside the {} range ({}); {}",
                    v.name,
                    sig(v.value),
                    if v.fit { "fitting" } else { "stable" },
                    v.limit,
                    v.way_out
                )
            })
            .collect()
    }
}
