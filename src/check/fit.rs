//! Fitting verdicts: do the cells of a plan fit its box (the packer's rules of
//! `scene::placement`, room between the walls and beside the periodic images)?

use super::limits::{coarse_suspension_verdict, DenseNumerics};
use super::report::sig;
use super::Verdict;
use crate::preset::Plan;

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
pub(super) fn fit_verdicts(
    plan: &Plan,
    c: &crate::preset::CellsPlan,
    g: &CellGeometry,
) -> Vec<Verdict> {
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
                let ht_free = g.free_cells as f64 * g.volume / (lx * ly * free_height.max(1.0));
                v.push(coarse_suspension_verdict(
                    c.radius,
                    ht,
                    c.wall_layer.then_some(ht_free),
                    DenseNumerics {
                        surface: plan.contact_surface,
                        kernel: plan.kernel,
                        area_barrier: c.area_barrier,
                        fold_barrier: c.fold_barrier,
                    },
                ));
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
