//! Pre-run check: the derived numbers of a plan and a verdict per stability criterion.
//!
//! `rheoscope check`, `run` and `tui` all use this, and so do live changes. The fluid's limits
//! are the textbook ones (PHYSICS.md §8), tightened where the measured map is stricter; the
//! membrane's are the measured map, `data/stability.toml` (written by
//! `rheoscope study stability`, compiled in here), held against dimensionless numbers:
//! κ_S Δt²/(ρ Δx³), κ_α Δt²/(ρ Δx³) and κ_B Δt²/(ρ Δx³ ℓ²) with ℓ the mesh edge (in lattice
//! units κ_S, κ_α, κ_B/ℓ²): the explicit step is limited by the inertia of the fluid under a
//! vertex's kernel, not by viscous relaxation (`study::stability` says why).

use std::fmt::Write as _;
use std::time::Instant;

use crate::fluid::Collision;
use crate::preset::Plan;
use crate::units;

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

/// The measured stability map, `data/stability.toml`, as compiled in.
pub const STABILITY_TOML: &str = include_str!("../data/stability.toml");

/// One measured limit: the last stable value, and the first unstable one if one was found.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Limit {
    /// The last value found stable.
    pub stable: f64,
    /// The first value found unstable (`None`: none up to `stable`, the largest tried).
    pub unstable: Option<f64>,
}

/// The measured limits (see `data/stability.toml` for how each was measured).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Measured {
    /// κ_S Δt²/(ρ Δx³), upper.
    pub kappa_s: Option<Limit>,
    /// κ_α Δt²/(ρ Δx³), upper.
    pub kappa_alpha: Option<Limit>,
    /// κ_B Δt²/(ρ Δx³ ℓ²), upper.
    pub kappa_b: Option<Limit>,
    /// τ with BGK, lower.
    pub tau_bgk: Option<Limit>,
    /// τ with TRT, lower.
    pub tau_trt: Option<Limit>,
    /// Wall speed, upper.
    pub wall_speed: Option<Limit>,
    /// Mesh edge (spacings), lower.
    pub edge_min: Option<Limit>,
    /// Mesh edge (spacings), upper.
    pub edge_max: Option<Limit>,
    /// κ_A (global area), upper, lattice units.
    pub kappa_a: Option<Limit>,
    /// κ_V (volume), upper, lattice units.
    pub kappa_v: Option<Limit>,
    /// Wall-layer spring (force per length), upper, lattice units.
    pub wall_spring: Option<Limit>,
    /// κ_α Δt²/(ρ Δx³) in a dense suspension (measured at 45 %), upper.
    pub suspension_kappa_alpha: Option<Limit>,
}

impl Measured {
    /// The limit to hold a scene to: a dense suspension's where one was measured and is the
    /// tighter (the measured ones are well below one cell's), with `true` when it is chosen.
    fn for_scene(
        one: Option<Limit>,
        dense: Option<Limit>,
        suspension: bool,
    ) -> (Option<Limit>, bool) {
        match (one, dense.filter(|_| suspension)) {
            (Some(a), Some(b)) if b.stable < a.stable => (Some(b), true),
            (None, Some(b)) => (Some(b), true),
            (a, _) => (a, false),
        }
    }

    /// Parses the text of a `stability.toml`.
    pub fn parse(text: &str) -> Result<Measured, String> {
        let t: toml::Table = text.parse().map_err(|e| format!("stability.toml: {e}"))?;
        let l = t
            .get("limits")
            .and_then(|v| v.as_table())
            .ok_or("stability.toml: no [limits] table")?;
        let num = |k: &str| {
            l.get(k)
                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
        };
        let lim = |k: &str| {
            num(k).map(|stable| Limit {
                stable,
                unstable: num(&format!("{k}_unstable")),
            })
        };
        Ok(Measured {
            kappa_s: lim("kappa_s_max"),
            kappa_alpha: lim("kappa_alpha_max"),
            kappa_b: lim("kappa_b_over_edge2_max"),
            tau_bgk: lim("tau_min_bgk"),
            tau_trt: lim("tau_min_trt"),
            wall_speed: lim("wall_speed_max"),
            edge_min: lim("edge_min"),
            edge_max: lim("edge_max"),
            kappa_a: lim("kappa_a_max"),
            kappa_v: lim("kappa_v_max"),
            wall_spring: lim("wall_spring_max"),
            suspension_kappa_alpha: lim("suspension_kappa_alpha_max"),
        })
    }

    /// The compiled-in map.
    pub fn get() -> &'static Measured {
        static M: std::sync::OnceLock<Measured> = std::sync::OnceLock::new();
        M.get_or_init(|| Measured::parse(STABILITY_TOML).expect("data/stability.toml is valid"))
    }
}

/// The cells' size and number as the scene builder will make them (from the reference mesh,
/// with the packer's rules of `scene::placement`): what the fitting verdicts and the memory need.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CellGeometry {
    /// Vertices per cell.
    pub vertices_per_cell: usize,
    /// Volume of one cell at rest.
    pub volume: f64,
    /// Largest vertex distance from the centre (half the diameter).
    pub bound: f64,
    /// Largest distance from the axis (in-plane radius).
    pub radius_xy: f64,
    /// Half the thickness (largest |z| in the body frame).
    pub half_thickness: f64,
    /// Free cells (a haematocrit rounded to whole cells, as the packer does).
    pub free_cells: usize,
    /// Wall-layer cells.
    pub wall_cells: usize,
    /// A single cell: the z range its vertices span as placed (orientation and seed applied).
    pub placed_z: Option<[f64; 2]>,
}

impl CellGeometry {
    /// The geometry of a plan's cells in a box of `size`.
    pub fn of(c: &crate::preset::CellsPlan, size: [usize; 3], seed: u64) -> CellGeometry {
        use crate::membrane::geometry;
        let mesh = crate::scene::cells::reference_mesh(c);
        let x = &mesh.positions;
        let (radius_xy, half_thickness, bound) = crate::scene::placement::extent(x);
        let volume = geometry::inertia_ellipsoid(x, &mesh.triangles).volume;
        let single = matches!(c.population, crate::preset::Population::Count(1)) && !c.wall_layer;
        let free_cells = crate::scene::placement::cell_count(c, size, volume);
        // The packer's wall layers: a square grid of pitch one diameter plus one spacing.
        let wall_cells = if c.wall_layer {
            let pitch = 2.0 * radius_xy + 1.0;
            let per = |l: usize| ((l as f64 / pitch).floor() as usize).max(1);
            2 * per(size[0]) * per(size[1])
        } else {
            0
        };
        let placed_z = single.then(|| {
            let cell = crate::scene::Cells::single(c, size, seed);
            cell.x
                .iter()
                .fold([f64::INFINITY, f64::NEG_INFINITY], |[a, b], p| {
                    [a.min(p[2]), b.max(p[2])]
                })
        });
        CellGeometry {
            vertices_per_cell: x.len(),
            volume,
            bound,
            radius_xy,
            half_thickness,
            free_cells,
            wall_cells,
            placed_z,
        }
    }

    /// All cells, wall layers included.
    pub fn cells(&self) -> usize {
        self.free_cells + self.wall_cells
    }

    /// All vertices.
    pub fn vertices(&self) -> usize {
        self.cells() * self.vertices_per_cell
    }
}

/// A verdict that the cells fit the box: `value ≥ need` (or `≤` with `upper`).
fn fit_verdict(
    name: &'static str,
    value: f64,
    need: f64,
    upper: bool,
    limit: String,
    way_out: String,
) -> Verdict {
    Verdict {
        name,
        value,
        ok: if upper { value <= need } else { value >= need },
        limit,
        warning: None,
        way_out,
        fit: true,
    }
}

/// Verdicts of fitting the cells: the packer's limits (`scene::placement`) for a suspension,
/// room between the walls and beside the periodic images for a single cell.
fn fit_verdicts(plan: &Plan, c: &crate::preset::CellsPlan, g: &CellGeometry) -> Vec<Verdict> {
    use crate::scene::placement::{HT_MAX, HT_TOTAL_MAX};
    let Some(size) = plan.box_size else {
        return Vec::new();
    };
    let (lx, ly, lz) = (size[0] as f64, size[1] as f64, size[2] as f64);
    let range = plan.contact_range;
    let mut v = Vec::new();
    let d = 2.0 * g.bound;
    // A cell must not reach round the periodic box to itself. In a suspension this is the
    // packer's rule (it refuses such a box); one cell has no contact with its own image and ran
    // stable down to L_x = L_y = 6 at a diameter of 8 (3000 steps), so there it only warns.
    let need_xy = d + 2.0 * range;
    let width = lx.min(ly);
    let mut w = fit_verdict(
        "box_width",
        width,
        need_xy,
        false,
        format!(
            "box x and y ≥ {} = cell diameter {} + 2 × contact.range: a cell must not touch its own periodic image",
            sig(need_xy),
            sig(d)
        ),
        format!(
            "enlarge box.size[0] and box.size[1] to at least {}, or lower cells.radius",
            need_xy.ceil()
        ),
    );
    if g.placed_z.is_some() && !w.ok {
        w.ok = true;
        w.limit = format!(
            "box x and y ≥ {} warned, not refused: one cell has no contact with its own image",
            sig(need_xy)
        );
        w.warning = Some(format!(
            "box_width: the box ({lx} x {ly} in x, y) is narrower than the cell's diameter {} plus 2 × contact.range: the cell feels its own periodic image through the fluid (it ran stable, but is then a row of crowded cells); enlarge box.size to at least {} in x and y",
            sig(d),
            need_xy.ceil()
        ));
    }
    v.push(w);
    match g.placed_z {
        Some([z0, z1]) => {
            // One cell as placed must start between the walls. Measured (`single-cell`, r = 4,
            // tilted 45°, 6.40 high, 3000 steps): L_z = 7 and a 6.88-high cell in L_z = 7 (0.06
            // from each wall, well inside the wall repulsion's range) ran stable, L_z = 6
            // (vertices beyond the walls) folded at step 50; no margin for the repulsion needed.
            let need = z1 - z0;
            v.push(fit_verdict(
                "box_thickness",
                lz,
                need,
                false,
                format!(
                    "box z ≥ {} = the cell's extent in z as placed: it must start between the walls",
                    sig(need)
                ),
                format!(
                    "raise box.size[2] to at least {}, or turn the cell flat (cells.orientation = [0, 0, 0] spans {} in z)",
                    need.ceil(),
                    sig(2.0 * g.half_thickness)
                ),
            ));
        }
        None => {
            let gap = range + 0.5;
            let layer_top = if c.wall_layer {
                2.0 * g.half_thickness + gap
            } else {
                0.0
            };
            let free_height = lz - 2.0 * layer_top;
            let need_z = 2.0 * g.half_thickness + 2.0 * range + 1.0;
            if g.free_cells > 0 {
                v.push(fit_verdict(
                    "box_thickness",
                    free_height,
                    need_z,
                    false,
                    format!(
                        "free height between the walls{} ≥ {} = cell thickness {} + 2 × contact.range + 1",
                        if c.wall_layer { " and the wall layers" } else { "" },
                        sig(need_z),
                        sig(2.0 * g.half_thickness)
                    ),
                    format!(
                        "raise box.size[2] to at least {}{}",
                        (need_z + 2.0 * layer_top).ceil(),
                        if c.wall_layer { ", or set cells.wall_layer = false" } else { "" }
                    ),
                ));
            } else if !c.wall_layer {
                v.push(fit_verdict(
                    "cells",
                    0.0,
                    1.0,
                    false,
                    "at least one cell".into(),
                    "the haematocrit gives no cell in this box: raise cells.hematocrit or give cells.count".into(),
                ));
            }
            let vbox = lx * ly * lz;
            let ht = g.free_cells as f64 * g.volume / vbox;
            if g.free_cells > 1 && c.shape == crate::preset::Shape::Rbc {
                v.push(coarse_suspension_verdict(c.radius, ht));
            }
            v.push(fit_verdict(
                "hematocrit",
                ht,
                HT_MAX,
                true,
                format!(
                    "free-cell haematocrit ≤ {HT_MAX}: the packer reaches at most {:.0} % (the paper's densest case, 65 %); {} cells here",
                    100.0 * HT_MAX,
                    g.free_cells
                ),
                "lower cells.hematocrit or cells.count, or enlarge the box".into(),
            ));
            if c.wall_layer {
                let ht_total = g.cells() as f64 * g.volume / vbox;
                v.push(fit_verdict(
                    "hematocrit_total",
                    ht_total,
                    HT_TOTAL_MAX,
                    true,
                    format!(
                        "haematocrit with the {} wall-layer cells ≤ {HT_TOTAL_MAX}: the packer fits at most {:.0} %",
                        g.wall_cells,
                        100.0 * HT_TOTAL_MAX
                    ),
                    "lower cells.hematocrit or cells.count, or set cells.wall_layer = false".into(),
                ));
            }
        }
    }
    v
}

/// Smallest RBC radius that held its shape in sheared suspensions (lattice spacings).
const SUSPENSION_MIN_RADIUS: f64 = 6.0;
/// The paper's cell radius, and the haematocrit from which r below it is warned for long runs.
const PAPER_RADIUS: f64 = 9.0;
const DENSE_HT: f64 = 0.4;

/// Biconcave cells of r < 6 in a suspension crease and fold where neighbours press. Measured at
/// Ca = 0.1 up to strain 8 with edges ≈ 1: r = 4 folded at 45 % (strain 3.3 and 4.1) and at 35 %
/// (strain ≈ 5, both packings with the packer's bending floor); r = 5 at 35 % on one seed of
/// four; r = 6 finished four seeds of four at 35 % and two of two at 45 %, r = 9 two of two at
/// 45 %. The dimple of r = 4 is 0.8 spacings thick, under the IB kernel's reach. A warning, not a
/// refusal: short and dilute runs of coarse cells finish. Over 20 strain units (session 20,
/// `suspension-ht45`, the paper's moduli, seeds 1–6) r = 6 at 45 % ran for three seeds, folded
/// for two (strain 4.4 and 10.6) and blew up for one (8.4), so dense scenes below the paper's
/// r = 9 are warned too.
fn coarse_suspension_verdict(radius: f64, hematocrit: f64) -> Verdict {
    let ok = radius >= SUSPENSION_MIN_RADIUS;
    let dense = hematocrit >= DENSE_HT && radius < PAPER_RADIUS;
    Verdict {
        name: "cell_radius",
        value: radius,
        limit: format!(
            "r ≥ {SUSPENSION_MIN_RADIUS} for biconcave cells in a suspension (warned, not refused)"
        ),
        ok: true,
        warning: if !ok {
            Some(format!(
                "cell_radius: biconcave cells of r = {radius} in a suspension crease where neighbours press and usually fold within a few strain units (the health check then stops the run); use cells.radius ≥ {SUSPENSION_MIN_RADIUS} with cells.mesh_frequency = radius (edges ≈ 1 spacing)"
            ))
        } else if dense {
            Some(format!(
                "cell_radius: at {:.0} % cells of r = {radius} may not last 20 strain units: about half such runs fold or blow up first (measured at 45 %, r = 6, the paper's moduli: of six seeds two folded, at strain 4.4 and 10.6, and one blew up, at 8.4); a health check then stops the run and keeps its last good snapshot; the paper's r = {PAPER_RADIUS} was not run that long here",
                100.0 * hematocrit
            ))
        } else {
            None
        },
        way_out: String::new(),
        fit: false,
    }
}

/// A verdict against a measured upper limit: refused only where an unstable case was found;
/// beyond the largest stable value tried with no unstable one found it warns.
fn upper_verdict(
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

impl Check {
    /// Evaluates a plan.
    pub fn of(plan: &Plan) -> Check {
        let mut derived = Vec::new();
        let mut verdicts = Vec::new();
        let mut fits = Vec::new();
        let mut unmapped = Vec::new();
        let mut row = |k: &str, v: String| derived.push((k.to_string(), v));
        let mut memory = Vec::new();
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
                fits = fit_verdicts(plan, c, &g);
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
            let m = Measured::get();
            let tighter_min = |c: f64, l: Option<Limit>| match l {
                Some(Limit {
                    stable,
                    unstable: Some(_),
                }) => c.max(stable),
                _ => c,
            };
            if let Some(c) = plan.cells.as_ref() {
                let edge = crate::study::stability::mesh_edge(c.radius, c.mesh_frequency);
                // Lattice units: ρ = Δx = Δt = 1.
                let xs = c.kappa_s;
                let xa = c.kappa_alpha;
                let xb = c.kappa_b / (edge * edge);
                row("kappa_S dt^2/(rho dx^3)", sig(xs));
                row("kappa_alpha dt^2/(rho dx^3)", sig(xa));
                row("kappa_B dt^2/(rho dx^3 l^2)", sig(xb));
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
        }
        verdicts.extend(fits);
        Check {
            derived,
            verdicts,
            unmapped,
            memory_bytes: memory.iter().map(|m| m.1).sum(),
            memory,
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

    /// The report `rheoscope check` prints.
    pub fn report(&self, plan: &Plan) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "preset {} ({})", plan.name, plan.origin);
        if !plan.description.is_empty() {
            let _ = writeln!(s, "  {}", plan.description);
        }
        let w = self.derived.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
        for (k, v) in &self.derived {
            let _ = writeln!(s, "  {k:<w$}  {v}");
        }
        let parts: Vec<String> = self
            .memory
            .iter()
            .map(|(k, b)| format!("{k} {:.1}", b / 1e6))
            .collect();
        let _ = writeln!(
            s,
            "  {:<w$}  {:.1} MB ({})",
            "memory",
            self.memory_bytes / 1e6,
            parts.join(", ")
        );
        for (title, fit) in [("stability:", false), ("fit:", true)] {
            if self.verdicts.iter().any(|v| v.fit == fit) {
                let _ = writeln!(s, "{title}");
            }
            for v in self.verdicts.iter().filter(|v| v.fit == fit) {
                let mark = if v.ok { "ok  " } else { "FAIL" };
                let _ = writeln!(
                    s,
                    "  {mark} {:<16} {} (limit {})",
                    v.name,
                    sig(v.value),
                    v.limit
                );
                if let Some(wn) = &v.warning {
                    let _ = writeln!(s, "       warning: {wn}");
                }
                if !v.ok {
                    let _ = writeln!(s, "       way out: {}", v.way_out);
                }
            }
            if !fit {
                for u in &self.unmapped {
                    let _ = writeln!(s, "  --   {u}: not mapped (no measured limit)");
                }
            }
        }
        s
    }
}

/// A number with six significant digits, trailing zeros trimmed (`0.018`, not `0.018000000000000002`).
pub fn sig(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (6 - 1 - x.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The cost of a run, from a calibration timed on this machine just now: the stages of a step
/// run in order, as in a step, on a small piece of the preset (a fluid box of at most 64³ nodes
/// with the preset's collision, forced if there are cells; up to 8 of its cells for the membrane
/// forces and the immersed-boundary spreading and interpolation with its kernel; contact among
/// them at the suspension's vertex density) for about half a second, each stage's mean time
/// scaled by nodes or by vertices.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Estimate {
    /// Estimated milliseconds per step.
    pub ms_per_step: f64,
    /// The lowest and highest of the same figure over the calibration's three thirds.
    pub ms_per_step_range: [f64; 2],
    /// Membrane, wall-repulsion and wall-anchor forces, ms per step.
    pub membrane_ms: f64,
    /// Cell–cell contact (cell list), ms per step (a suspension; near zero otherwise).
    pub contact_ms: f64,
    /// Spreading forces to the lattice (clearing the last spread included), ms per step.
    pub spread_ms: f64,
    /// Collide and stream, ms per step.
    pub fluid_ms: f64,
    /// Interpolating velocities to the vertices and advecting them, ms per step.
    pub interpolate_ms: f64,
    /// Steps of the run.
    pub steps: u64,
    /// Estimated seconds for all steps (stepping only: packing, observables and output apart).
    pub run_seconds: f64,
    /// Relaxation steps the packer is expected to need (a suspension), see `placement_basis`.
    pub placement_steps: Option<u64>,
    /// Estimated seconds of packing for `placement_steps`.
    pub placement_seconds: Option<f64>,
    /// Estimated seconds of packing if growth stalls and the packer runs to its step cap.
    pub placement_seconds_max: Option<f64>,
    /// The fluid calibration box.
    pub calibration_box: [usize; 3],
    /// Seconds the calibration took.
    pub calibration_seconds: f64,
    /// Threads of the pool the calibration ran in (the run's).
    pub threads: usize,
}

impl Estimate {
    /// Times the calibration for a plan with a fluid (None: a stretching scene).
    pub fn calibrate(plan: &Plan) -> Option<Estimate> {
        use crate::contact::{self, PairList};
        use crate::coupling::{self, Kernel};
        use crate::fluid::{Fluid, InitialFlow};
        let b = plan.box_size?;
        let started = Instant::now();
        let cal = b.map(|l| l.min(64));
        let cal_nodes = (cal[0] * cal[1] * cal[2]) as f64;
        let mut fluid = Fluid::new(
            cal,
            &plan.fluid,
            plan.wall_speed(),
            plan.cells.is_some(),
            InitialFlow::Couette,
        );
        let wall = plan.contact();
        let kernel = Kernel::from_points(plan.kernel);
        let lz = cal[2] as f64;
        // The cells' part: k copies of the preset's cell side by side along x in the fluid box
        // (overlap does not matter for the cost), kept inside the walls; for a suspension also a
        // column of k flat cells, one diameter plus the range apart in the periodic x and y and
        // stacked in z at the spacing that gives the box's cell number density, for contact.
        /// Contact forces, positions and pair list of the column (built in the warm-up pass,
        /// then only checked, as in a run between its rebuilds every few dozen steps).
        type Column = (Vec<[f64; 3]>, Vec<[f64; 3]>, PairList);
        struct Part {
            g: CellGeometry,
            model: crate::membrane::CellModel,
            model_ms: f64,
            x: Vec<[f64; 3]>,
            f: Vec<[f64; 3]>,
            energy: Vec<f64>,
            anchors: Option<Vec<[f64; 3]>>,
            wall_spring: f64,
            coupler: coupling::Coupler,
            uv: Vec<[f64; 3]>,
            xa: Vec<[f64; 3]>,
            column: Option<Column>,
            scale: f64,
        }
        let mut part = plan.cells.as_ref().map(|c| {
            let g = CellGeometry::of(c, b, plan.seed);
            let mesh = crate::scene::cells::reference_mesh(c);
            let t_model = Instant::now();
            let model =
                crate::membrane::CellModel::new(&mesh, crate::scene::cells::membrane_params(c));
            let model_ms = t_model.elapsed().as_secs_f64() * 1e3;
            let nv = g.vertices_per_cell;
            let k = g.cells().clamp(1, 8);
            let centre = cal.map(|l| l as f64 / 2.0);
            let mut x = Vec::with_capacity(k * nv);
            for j in 0..k {
                for p in &mesh.positions {
                    x.push([
                        (centre[0] + p[0] + j as f64 * 2.0 * g.bound).rem_euclid(cal[0] as f64),
                        (centre[1] + p[1]).rem_euclid(cal[1] as f64),
                        (centre[2] + p[2]).clamp(0.5, lz - 0.5),
                    ]);
                }
            }
            let column = (g.cells() > 1).then(|| {
                let pitch = (2.0 * g.bound + plan.contact_range).ceil();
                let vbox = (b[0] * b[1] * b[2]) as f64;
                let dz = vbox / g.cells() as f64 / (pitch * pitch);
                let h = ((k as f64 * dz).ceil() as usize).max(2);
                let col: Vec<[f64; 3]> = (0..k)
                    .flat_map(|j| {
                        let z = (j as f64 + 0.5) * dz;
                        let s = 0.37 * j as f64;
                        mesh.positions
                            .iter()
                            .map(move |p| [p[0] + pitch / 2.0 + s, p[1] + pitch / 2.0, z + p[2]])
                    })
                    .collect();
                let list = PairList::new([pitch as usize, pitch as usize, h], plan.contact_range);
                (vec![[0.0; 3]; col.len()], col, list)
            });
            Part {
                scale: g.vertices() as f64 / (k * nv) as f64,
                model,
                model_ms,
                f: vec![[0.0; 3]; x.len()],
                energy: vec![0.0; k],
                anchors: c.wall_layer.then(|| x.clone()),
                wall_spring: c.wall_spring,
                coupler: coupling::Coupler::default(),
                uv: vec![[0.0; 3]; x.len()],
                xa: x.clone(),
                x,
                column,
                g,
            }
        });
        let scale = part.as_ref().map_or(0.0, |p| p.scale);
        let fluid_scale = plan.nodes() as f64 / cal_nodes;
        let mut pass_ms = Vec::new();
        // Stage times summed: membrane, contact, spread, fluid, interpolate + advect.
        let mut t = [0.0f64; 5];
        let lap = |slot: usize, t0: &mut Instant, t: &mut [f64; 5]| {
            let now = Instant::now();
            t[slot] += (now - *t0).as_secs_f64() * 1e3;
            *t0 = now;
        };
        let mut n = 0usize;
        let loop_start = Instant::now();
        // One warm-up pass, then pairs of steps (even and odd steps of the in-place pattern
        // differ) for about 0.6 s, at least 4 steps.
        while n < 5 || n.is_multiple_of(2) || loop_start.elapsed().as_secs_f64() < 0.6 && n < 4001 {
            if n == 1 {
                t = [0.0; 5];
            }
            let before = t;
            let mut t0 = Instant::now();
            if let Some(p) = part.as_mut() {
                crate::membrane::batch_forces(&p.model, &p.x, &mut p.f, &mut p.energy);
                contact::wall_forces(&wall, lz, &p.x, &mut p.f);
                if let Some(a) = &p.anchors {
                    contact::anchor_forces(p.wall_spring, &p.x, a, &mut p.f);
                }
                lap(0, &mut t0, &mut t);
                if let Some((fc, col, list)) = p.column.as_mut() {
                    list.forces(&wall, p.g.vertices_per_cell, &col[..], 0.0, &mut fc[..]);
                }
                lap(1, &mut t0, &mut t);
                let ff = fluid
                    .force_field_mut()
                    .expect("a fluid with cells has a force field");
                p.coupler
                    .spread(kernel, cal, &p.x, &p.f, &mut ff.fx, &mut ff.fy, &mut ff.fz);
                lap(2, &mut t0, &mut t);
            }
            match part.as_mut() {
                Some(p) => {
                    let (rows, u) = p.coupler.velocity_out(fluid.nodes());
                    fluid.step_with_velocity(rows, u);
                }
                None => fluid.step(),
            }
            lap(3, &mut t0, &mut t);
            if let Some(p) = part.as_mut() {
                p.coupler.interpolate(kernel, cal, &p.x, &mut p.uv);
                for (q, v) in p.xa.iter_mut().zip(&p.uv) {
                    for d in 0..3 {
                        q[d] += v[d];
                    }
                }
                lap(4, &mut t0, &mut t);
            }
            if n >= 1 {
                let d: Vec<f64> = (0..5).map(|i| t[i] - before[i]).collect();
                pass_ms.push((d[0] + d[1] + d[2] + d[4]) * scale + d[3] * fluid_scale);
            }
            n += 1;
        }
        let per = |i: usize| t[i] / (n - 1) as f64;
        let fluid_ms = per(3) * fluid_scale;
        // The spread of the three thirds of the calibration: how steady the machine was.
        let third = pass_ms.len() / 3;
        let blocks: Vec<f64> = pass_ms
            .chunks(third.max(1))
            .take(3)
            .map(|c| c.iter().sum::<f64>() / c.len() as f64)
            .collect();
        let ms_per_step_range = [
            blocks.iter().copied().fold(f64::INFINITY, f64::min),
            blocks.iter().copied().fold(0.0, f64::max),
        ];
        let (membrane_ms, contact_ms, spread_ms, interpolate_ms) = (
            per(0) * scale,
            per(1) * scale,
            per(2) * scale,
            per(4) * scale,
        );
        let (mut placement_steps, mut placement_seconds, mut placement_seconds_max) =
            (None, None, None);
        if let Some(p) = part.as_ref().filter(|p| p.column.is_some()) {
            // Packing (scene::placement): growth from half size by `growth_per_step` radius per
            // relaxation step while cells touch (five times faster while none does), then
            // `final_steps` at full size; each step evaluates the free cells' membrane forces
            // with a rebuilt model, and contact at 1.5 times the range (about 1.5³ times the
            // pairs: counted as twice the contact time).
            let pp = crate::scene::placement::PackParams::default();
            let steps = (0.5 * p.g.bound / pp.growth_per_step).ceil() as u64 + pp.final_steps;
            let free = p.g.free_cells as f64 / p.g.cells() as f64;
            let per_step_ms = membrane_ms * free + 2.0 * contact_ms + p.model_ms;
            placement_steps = Some(steps);
            placement_seconds = Some(steps as f64 * per_step_ms / 1e3);
            placement_seconds_max = Some(pp.max_steps as f64 * per_step_ms / 1e3);
        }
        let ms_per_step = membrane_ms + contact_ms + spread_ms + fluid_ms + interpolate_ms;
        let steps = plan.total_steps();
        Some(Estimate {
            ms_per_step,
            ms_per_step_range,
            membrane_ms,
            contact_ms,
            spread_ms,
            fluid_ms,
            interpolate_ms,
            steps,
            run_seconds: ms_per_step * steps as f64 / 1e3,
            placement_steps,
            placement_seconds,
            placement_seconds_max,
            calibration_box: cal,
            calibration_seconds: started.elapsed().as_secs_f64(),
            threads: rayon::current_num_threads(),
        })
    }

    /// The lines `rheoscope check` prints.
    pub fn report(&self, plan: &Plan) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "cost (calibrated just now on this machine, {} threads, {:.2} s; scales with the machine's load):",
            self.threads, self.calibration_seconds
        );
        let mut stages = format!("membrane {:.3}", self.membrane_ms);
        if self.placement_steps.is_some() {
            let _ = write!(stages, ", contact {:.3}", self.contact_ms);
        }
        if plan.cells.is_some() {
            let _ = write!(stages, ", spread {:.3}", self.spread_ms);
        }
        let _ = write!(stages, ", fluid {:.3}", self.fluid_ms);
        if plan.cells.is_some() {
            let _ = write!(stages, ", interpolate+advect {:.3}", self.interpolate_ms);
        }
        if plan.cells.is_none() {
            stages = format!("fluid {:.3}", self.fluid_ms);
        }
        let _ = writeln!(
            s,
            "  ms per step   {:.3} (thirds of the calibration: {:.3} to {:.3}; {stages}; fluid timed on {}x{}x{})",
            self.ms_per_step,
            self.ms_per_step_range[0],
            self.ms_per_step_range[1],
            self.calibration_box[0],
            self.calibration_box[1],
            self.calibration_box[2]
        );
        let _ = writeln!(
            s,
            "  run           {} steps: {} (stepping only)",
            self.steps,
            duration(self.run_seconds)
        );
        if let (Some(n), Some(t), Some(tmax)) = (
            self.placement_steps,
            self.placement_seconds,
            self.placement_seconds_max,
        ) {
            let _ = writeln!(
                s,
                "  placement     about {n} relaxation steps: {} (up to {} if growth stalls to the step cap)",
                duration(t),
                duration(tmax)
            );
        }
        s
    }
}

/// Seconds as `12.3 s`, `4.5 min` or `2.1 h`.
fn duration(t: f64) -> String {
    if t < 120.0 {
        format!("{t:.1} s")
    } else if t < 7200.0 {
        format!("{:.1} min", t / 60.0)
    } else {
        format!("{:.1} h", t / 3600.0)
    }
}
