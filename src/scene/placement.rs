//! Dense initial states of many cells: wall layers, random placement of
//! shrunken cells, and growth to full size by overdamped relaxation.
//!
//! 1. Wall layers (`cells.wall_layer`): one layer of flat cells (normal along z) just off each
//!    wall, on a square grid with a spacing of about one diameter plus one spacing; every vertex
//!    is tied by a spring to an anchor that later moves with its wall.
//! 2. The free cells, scaled by s0 (0.5, or smaller if random sequential placement of their
//!    bounding spheres stalls), get random positions and orientations (uniform quaternions) from
//!    the scene seed, their bounding spheres not overlapping each other, the walls or the wall
//!    layers.
//! 3. Growth: the reference shape and the cells are scaled up step by step towards s = 1 while
//!    overdamped relaxation, x ← x + μ F (+ a rigid translation μ_t ΣF per cell, which lets whole
//!    cells make room), with the membrane forces of the scaled reference and a stiffer,
//!    longer-ranged packing repulsion keeps them apart. Growth slows down as the closest pair of
//!    vertices of different cells comes nearer than half the packing range, and pauses below
//!    [`MIN_DISTANCE`] + 0.1. No fluid is involved.
//!    The wall-layer cells stay fixed during growth.
//! 4. A final relaxation at full size, then the minimum vertex distance is measured. A target
//!    that is not reached (growth stalled, or cells closer than [`MIN_DISTANCE`]) is refused
//!    with the reached numbers; no cell is ever dropped.
//!
//! Deterministic: one SplitMix64 stream from the seed, serial placement, and forces that are
//! bit-identical for any thread count (`membrane::batch_forces`, `contact::cell_forces`).

use std::time::Instant;

use super::cells::{membrane_params, reference_mesh, Cells};
use crate::contact::{self, CellList, ContactParams};
use crate::membrane::mesh::SplitMix64;
use crate::membrane::{batch_forces, geometry, CellModel, Mesh};
use crate::preset::{CellsPlan, Population};

/// Largest free-cell haematocrit (cell volume over box volume) the packer accepts. The paper's
/// densest case, 917 cells of r = 9 in 100 × 100 × 160 (65.7 % with this mesh's volume), is
/// reached in about 10 minutes here; beyond it growth jams.
pub const HT_MAX: f64 = 0.67;
/// Largest total haematocrit including the wall layers.
pub const HT_TOTAL_MAX: f64 = 0.72;
/// Smallest acceptable distance between vertices of different cells after packing (lattice
/// spacings).
pub const MIN_DISTANCE: f64 = 0.3;

/// Extent of a reference shape centred at the origin: (in-plane radius, half-thickness in z,
/// bounding radius).
pub fn extent(positions: &[[f64; 3]]) -> (f64, f64, f64) {
    positions
        .iter()
        .fold((0.0f64, 0.0f64, 0.0f64), |(r, h, b), p| {
            let rr = p[0] * p[0] + p[1] * p[1];
            (
                r.max(rr.sqrt()),
                h.max(p[2].abs()),
                b.max((rr + p[2] * p[2]).sqrt()),
            )
        })
}

/// What the packer reached.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlacementReport {
    /// Free cells (not counting the wall layers).
    pub cells: usize,
    /// Wall-layer cells.
    pub wall_cells: usize,
    /// Free-cell volume over the box volume.
    pub hematocrit: f64,
    /// All cells' volume (wall layers included) over the box volume.
    pub hematocrit_total: f64,
    /// Smallest distance between vertices of different cells at the end of packing.
    pub min_vertex_distance: f64,
    /// Vertices lying inside another cell at the end of packing (0: no membrane crosses
    /// another).
    #[serde(default)]
    pub vertices_inside: usize,
    /// Initial scale of the shrunken cells.
    pub initial_scale: f64,
    /// Relaxation steps spent growing and relaxing.
    pub relax_steps: u64,
    /// Wall-clock seconds spent packing.
    pub seconds: f64,
}

impl PlacementReport {
    /// One line for the start of a run.
    pub fn line(&self) -> String {
        format!(
            "placed {} cells (+{} wall-layer cells): haematocrit {:.2} % ({:.2} % with the wall layers), minimum vertex distance {:.3}, {} vertices inside another cell, {} relaxation steps in {:.1} s",
            self.cells,
            self.wall_cells,
            100.0 * self.hematocrit,
            100.0 * self.hematocrit_total,
            self.min_vertex_distance,
            self.vertices_inside,
            self.relax_steps,
            self.seconds
        )
    }
}

/// Knobs of the packer (defaults are what the presets use).
#[derive(Clone, Copy, Debug)]
pub struct PackParams {
    /// Vertex mobility μ of the overdamped relaxation (length per force per step). Default 0.2.
    pub mobility: f64,
    /// Largest vertex displacement per relaxation step. Default 0.05.
    pub max_step: f64,
    /// Growth of the cell radius per step while cells touch, in lattice spacings (five times
    /// faster while none does). Default 0.004.
    pub growth_per_step: f64,
    /// Packing repulsion strength relative to `contact.kappa_rep`. Default 10.
    pub kappa_factor: f64,
    /// Packing range relative to `contact.range`. Default 1.5.
    pub range_factor: f64,
    /// Relaxation steps at full size. Default 300.
    pub final_steps: u64,
    /// Upper bound on all relaxation steps. Default 20000.
    pub max_steps: u64,
    /// Least bending modulus of the packer's cells over the squared mean edge, κ_B/ℓ² (the
    /// run keeps its own κ_B). Default 0.015, a fifth of the coupled run's stability limit:
    /// with the run's κ_B, r = 4 cells left the packer at 45 % with neighbouring facets up to
    /// 134° apart (cos −0.70; 34° at rest), with the floor at most 67° (cos 0.39).
    pub bending_floor: f64,
}

impl Default for PackParams {
    fn default() -> Self {
        PackParams {
            mobility: 0.2,
            max_step: 0.05,
            growth_per_step: 0.004,
            kappa_factor: 10.0,
            range_factor: 1.5,
            final_steps: 300,
            max_steps: 20_000,
            bending_floor: 0.015,
        }
    }
}

/// A cell's placement: centre and rotation matrix.
type Pose = ([f64; 3], [[f64; 3]; 3]);

/// A uniformly distributed random rotation matrix (unit quaternion, Shoemake 1992).
fn random_rotation(r: &mut SplitMix64) -> [[f64; 3]; 3] {
    use std::f64::consts::TAU;
    let (u1, u2, u3) = (r.next_f64(), r.next_f64(), r.next_f64());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (w, x, y, z) = (
        a * (TAU * u2).sin(),
        a * (TAU * u2).cos(),
        b * (TAU * u3).sin(),
        b * (TAU * u3).cos(),
    );
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

fn apply(m: &[[f64; 3]; 3], p: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * p[0] + m[0][1] * p[1] + m[0][2] * p[2],
        m[1][0] * p[0] + m[1][1] * p[1] + m[1][2] * p[2],
        m[2][0] * p[0] + m[2][1] * p[1] + m[2][2] * p[2],
    ]
}

fn scaled(mesh: &Mesh, s: f64) -> Mesh {
    let mut m = mesh.clone();
    for p in m.positions.iter_mut() {
        *p = [p[0] * s, p[1] * s, p[2] * s];
    }
    m
}

/// The number of free cells a plan asks for (a haematocrit is rounded to whole cells).
pub fn cell_count(c: &CellsPlan, size: [usize; 3], v0: f64) -> usize {
    let vbox = (size[0] * size[1] * size[2]) as f64;
    match c.population {
        Population::Count(n) => n,
        Population::Hematocrit(h) => (h * vbox / v0).round() as usize,
    }
}

/// The cells the packer places for `c` in `size`: (free cells, wall-layer cells), counted by
/// the packer's own rules without packing (for cost estimates).
pub fn placed_counts(c: &CellsPlan, size: [usize; 3]) -> (usize, usize) {
    let reference = reference_mesh(c);
    let ell = geometry::inertia_ellipsoid(&reference.positions, &reference.triangles);
    let (radius_xy, half_t, _) = extent(&reference.positions);
    let walls = if c.wall_layer {
        wall_layer_centres(size, radius_xy, half_t, 0.0).len()
    } else {
        0
    };
    (cell_count(c, size, ell.volume), walls)
}

/// The wall-layer geometry: centres of the flat cells on both walls.
fn wall_layer_centres(size: [usize; 3], radius_xy: f64, half_t: f64, gap: f64) -> Vec<[f64; 3]> {
    let (lx, ly, lz) = (size[0] as f64, size[1] as f64, size[2] as f64);
    let pitch = 2.0 * radius_xy + 1.0;
    let nx = ((lx / pitch).floor() as usize).max(1);
    let ny = ((ly / pitch).floor() as usize).max(1);
    let (sx, sy) = (lx / nx as f64, ly / ny as f64);
    let mut out = Vec::new();
    for z in [half_t + gap, lz - half_t - gap] {
        for j in 0..ny {
            for i in 0..nx {
                out.push([(i as f64 + 0.5) * sx, (j as f64 + 0.5) * sy, z]);
            }
        }
    }
    out
}

/// Builds and packs the cells of a suspension (more than one cell, or wall layers).
pub fn pack(
    c: &CellsPlan,
    size: [usize; 3],
    seed: u64,
    contact_params: &ContactParams,
    pp: PackParams,
) -> Result<Cells, String> {
    let started = Instant::now();
    let reference = reference_mesh(c);
    let nv = reference.positions.len();
    // The packer's cells resist bending at least `pp.bending_floor` ℓ², so that neighbours
    // pressing during growth do not crease the rim or push the thin dimple through itself.
    let mut params = membrane_params(c);
    let ell_edge = reference.mean_edge_length();
    params.kappa_b = params.kappa_b.max(pp.bending_floor * ell_edge * ell_edge);
    let ell = geometry::inertia_ellipsoid(&reference.positions, &reference.triangles);
    let v0 = ell.volume;
    let (lx, ly, lz) = (size[0] as f64, size[1] as f64, size[2] as f64);
    let vbox = lx * ly * lz;
    let range = contact_params.range;
    let (radius_xy, half_t, bound) = extent(&reference.positions);
    let n_free = cell_count(c, size, v0);
    if n_free == 0 && !c.wall_layer {
        return Err(
            "cells: the haematocrit gives no cell in this box; raise cells.hematocrit or give cells.count"
                .into(),
        );
    }
    // A cell must not reach round the periodic box to itself.
    let need_xy = 2.0 * bound + 2.0 * range;
    if lx < need_xy || ly < need_xy {
        return Err(format!(
            "the box ({lx} x {ly} in x, y) is too small for a cell of diameter {:.1}: each of x and y needs at least {:.1} (two radii and twice contact.range); enlarge box.size or lower cells.radius",
            2.0 * bound,
            need_xy
        ));
    }
    // The wall layers, `gap` off each wall (beyond the wall repulsion).
    let gap = range + 0.5;
    let wall_centres = if c.wall_layer {
        wall_layer_centres(size, radius_xy, half_t, gap)
    } else {
        Vec::new()
    };
    let layer_top = if c.wall_layer {
        2.0 * half_t + gap
    } else {
        0.0
    };
    let free_height = lz - 2.0 * layer_top;
    let need_z = 2.0 * half_t + 2.0 * range + 1.0;
    if n_free > 0 && free_height < need_z {
        return Err(format!(
            "the box is too thin for a cell: between the walls{} there are {:.1} spacings, a cell lying flat needs at least {:.1} (its thickness {:.1} plus room for the repulsion); raise box.size[2]{}",
            if c.wall_layer { " and the wall layers" } else { "" },
            free_height,
            need_z,
            2.0 * half_t,
            if c.wall_layer { " or set cells.wall_layer = false" } else { "" }
        ));
    }
    let ht = n_free as f64 * v0 / vbox;
    let ht_total = (n_free + wall_centres.len()) as f64 * v0 / vbox;
    if ht > HT_MAX {
        return Err(format!(
            "cannot fit {n_free} cells (haematocrit {:.1} %): the packer reaches at most {:.0} % (the paper's densest case, 65 %); lower cells.hematocrit or cells.count, or enlarge the box",
            100.0 * ht,
            100.0 * HT_MAX
        ));
    }
    if ht_total > HT_TOTAL_MAX {
        return Err(format!(
            "cannot fit {n_free} cells beside {} wall-layer cells (together {:.1} % of the box, at most {:.0} %): lower cells.hematocrit or cells.count, or set cells.wall_layer = false",
            wall_centres.len(),
            100.0 * ht_total,
            100.0 * HT_TOTAL_MAX
        ));
    }

    // Random sequential placement of the shrunken free cells' bounding spheres.
    let mut rng = SplitMix64(seed ^ 0x0005_EEDC_E115_u64);
    let (zlo, zhi) = (layer_top + range, lz - layer_top - range);
    let mut chosen: Option<(f64, Vec<Pose>)> = None;
    'scales: for s0 in [0.5, 0.45, 0.4, 0.35, 0.3, 0.25] {
        let rb = s0 * bound + 0.5 * pp.range_factor * range;
        if zhi - zlo < 2.0 * rb {
            continue;
        }
        let mut r = rng.clone();
        let mut placed: Vec<Pose> = Vec::with_capacity(n_free);
        for _ in 0..n_free {
            let mut ok = false;
            for _attempt in 0..5000 {
                let p = [
                    r.next_f64() * lx,
                    r.next_f64() * ly,
                    zlo + rb + r.next_f64() * (zhi - zlo - 2.0 * rb),
                ];
                let clear = placed.iter().all(|(q, _)| {
                    let mut dx = p[0] - q[0];
                    dx -= lx * (dx / lx).round();
                    let mut dy = p[1] - q[1];
                    dy -= ly * (dy / ly).round();
                    let dz = p[2] - q[2];
                    dx * dx + dy * dy + dz * dz >= 4.0 * rb * rb
                });
                if clear {
                    placed.push((p, random_rotation(&mut r)));
                    ok = true;
                    break;
                }
            }
            if !ok {
                continue 'scales;
            }
        }
        rng = r;
        chosen = Some((s0, placed));
        break;
    }
    let Some((s0, placed)) = chosen else {
        return Err(format!(
            "cannot place {n_free} shrunken cells at random in the free part of the box ({lx} x {ly} x {free_height:.1}); lower cells.hematocrit or cells.count, or enlarge the box"
        ));
    };
    let _ = rng;

    // Assemble: free cells first (scaled by s0 about their centres), wall-layer cells last.
    let n_wall = wall_centres.len();
    let n_cells = n_free + n_wall;
    let mut x: Vec<[f64; 3]> = Vec::with_capacity(n_cells * nv);
    for (p, rot) in &placed {
        for q in &reference.positions {
            let y = apply(rot, *q);
            x.push([p[0] + s0 * y[0], p[1] + s0 * y[1], p[2] + s0 * y[2]]);
        }
    }
    for p in &wall_centres {
        for q in &reference.positions {
            x.push([p[0] + q[0], p[1] + q[1], p[2] + q[2]]);
        }
    }
    let anchors = x[n_free * nv..].to_vec();

    // Growth by overdamped relaxation.
    let pack_contact = ContactParams {
        kappa_rep: contact_params.kappa_rep.max(1e-4) * pp.kappa_factor,
        range: range * pp.range_factor,
        surface: contact_params.surface,
    };
    let mut list = CellList::new(size, pack_contact.range);
    let mut pairs = contact::PairList::new(size, pack_contact.range);
    let rings = contact::surface::Rings::new(&reference.positions, &reference.triangles);
    let nfv = n_free * nv;
    let mut f = vec![[0.0; 3]; n_cells * nv];
    let mut energy = vec![0.0; n_free];
    let mut s = s0;
    let mut model = CellModel::new(&scaled(&reference, s), params);
    let ds = pp.growth_per_step / bound;
    let mut steps = 0u64;
    let mut final_left = pp.final_steps;
    let mut dmin = f64::INFINITY;
    let mu_t = pp.mobility * 10.0 / nv as f64;
    while n_free > 0 && (s < 1.0 || final_left > 0) && steps < pp.max_steps {
        // Grow fast while no two cells are within the packing range, slowly while the closest
        // pair is comfortably apart, not at all otherwise.
        let (d_lo, d_hi) = (MIN_DISTANCE + 0.1, 0.5 * pack_contact.range);
        let rate = if dmin.is_infinite() {
            5.0
        } else {
            ((dmin - d_lo) / (d_hi - d_lo).max(1e-9)).clamp(0.0, 1.0)
        };
        if s < 1.0 && rate > 0.0 {
            let s_new = (s + rate * ds).min(1.0);
            let k = s_new / s;
            for cell in x[..nfv].chunks_mut(nv) {
                let cen = geometry::vertex_centroid(cell);
                for p in cell.iter_mut() {
                    for d in 0..3 {
                        p[d] = cen[d] + k * (p[d] - cen[d]);
                    }
                }
            }
            s = s_new;
            model = CellModel::new(&scaled(&reference, s), params);
        } else if s >= 1.0 {
            final_left -= 1;
        }
        // The free cells' forces are overwritten; the fixed cells' only collect contact.
        batch_forces(&model, &x[..nfv], &mut f[..nfv], &mut energy);
        f[nfv..].fill([0.0; 3]);
        dmin = if pack_contact.surface {
            // Growth moves the vertices; the list's rebuild test sees that as displacement.
            pairs.surface_forces(&pack_contact, &rings, &x, 0.0, &mut f)
        } else {
            contact::cell_forces(&pack_contact, &mut list, nv, &x, &mut f)
        };
        contact::wall_forces(&pack_contact, lz, &x[..nfv], &mut f[..nfv]);
        for (cell, fc) in x[..nfv].chunks_mut(nv).zip(f[..nfv].chunks(nv)) {
            let mut net = [0.0; 3];
            for g in fc {
                for d in 0..3 {
                    net[d] += g[d];
                }
            }
            for (p, g) in cell.iter_mut().zip(fc) {
                let mut dx = [0.0; 3];
                for d in 0..3 {
                    dx[d] = pp.mobility * g[d] + mu_t * net[d];
                }
                let n = (dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2]).sqrt();
                let cap = if n > pp.max_step {
                    pp.max_step / n
                } else {
                    1.0
                };
                for d in 0..3 {
                    p[d] += cap * dx[d];
                }
            }
        }
        steps += 1;
    }
    if n_free > 0 && s < 1.0 {
        return Err(format!(
            "cannot fit {n_free} cells (haematocrit {:.1} %): growing the shrunken cells stalled at {:.0} % of full size after {steps} relaxation steps (they fill {:.1} % of the box); lower cells.hematocrit or cells.count, or enlarge the box",
            100.0 * ht,
            100.0 * s,
            100.0 * ht * s * s * s
        ));
    }
    let min_d = if n_cells > 1 {
        contact::min_vertex_distance(size, nv, &x, 2.0 * range)
    } else {
        f64::INFINITY
    };
    if min_d < MIN_DISTANCE {
        return Err(format!(
            "cannot fit {n_free} cells (haematocrit {:.1} %) without overlap: after packing two cells' vertices are {min_d:.3} apart (at least {MIN_DISTANCE} needed); lower cells.hematocrit or cells.count, or enlarge the box",
            100.0 * ht
        ));
    }
    let inside = super::overlap::intruders(&x, nv, &reference.triangles, size).len();
    let report = PlacementReport {
        cells: n_free,
        wall_cells: n_wall,
        hematocrit: ht,
        hematocrit_total: ht_total,
        min_vertex_distance: min_d,
        vertices_inside: inside,
        initial_scale: s0,
        relax_steps: steps,
        seconds: started.elapsed().as_secs_f64(),
    };
    let mut cells = Cells::unplaced(c, size, n_cells, n_wall, range);
    cells.x = x;
    cells.anchors = anchors;
    cells.placement = Some(report);
    cells.min_distance = min_d;
    Ok(cells)
}
