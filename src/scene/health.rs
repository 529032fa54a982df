//! Health checks during a run: cheap tests, every few steps, that catch a blow-up before it
//! fills the output with NaN. Each failure says which check, where (cell, vertex or node) and
//! when (step, strain); the runner then stops and keeps the last good state.

use std::fmt;

use super::World;

/// Bounds of the checks.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HealthLimits {
    /// Steps between two checks. Default 50.
    pub every: u64,
    /// Density must stay inside [1 − band, 1 + band]. Default 0.5 (a blow-up, not noise).
    pub density_band: f64,
    /// Fluid and vertex speeds |u| must stay below this (lattice units; c_s = 0.577). Default 0.4.
    pub max_speed: f64,
    /// Largest relative volume drift of a cell. Default 0.05.
    pub max_volume_drift: f64,
    /// A triangle whose area falls below this fraction of its rest area is degenerate. Default
    /// 0.05. (Two neighbouring facets whose normals differ by more than 155° are a fold.)
    pub min_area_ratio: f64,
}

impl Default for HealthLimits {
    fn default() -> Self {
        HealthLimits {
            every: 50,
            density_band: 0.5,
            max_speed: 0.4,
            max_volume_drift: 0.05,
            min_area_ratio: 0.05,
        }
    }
}

/// Where a check tripped.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub enum Place {
    /// A lattice node (i, j, k).
    Node([usize; 3]),
    /// A vertex of a cell.
    Vertex {
        /// Cell index.
        cell: usize,
        /// Vertex index within the cell.
        vertex: usize,
    },
    /// A triangle of a cell.
    Triangle {
        /// Cell index.
        cell: usize,
        /// Triangle index.
        triangle: usize,
    },
    /// A whole cell.
    Cell(usize),
}

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Place::Node([i, j, k]) => write!(f, "node ({i}, {j}, {k})"),
            Place::Vertex { cell, vertex } => write!(f, "cell {cell}, vertex {vertex}"),
            Place::Triangle { cell, triangle } => write!(f, "cell {cell}, triangle {triangle}"),
            Place::Cell(c) => write!(f, "cell {c}"),
        }
    }
}

/// A failed check.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct HealthIssue {
    /// Which check (`nan`, `density`, `speed`, `triangle`, `volume_drift`).
    pub check: &'static str,
    /// Where.
    pub place: Place,
    /// The offending value.
    pub value: f64,
    /// Step at which it was found.
    pub step: u64,
    /// Strain at which it was found.
    pub strain: f64,
    /// What it means and what to try.
    pub advice: &'static str,
}

impl fmt::Display for HealthIssue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "health check `{}` failed at {} (value {:.4e}) at step {}, strain {:.3}: {}",
            self.check, self.place, self.value, self.step, self.strain, self.advice
        )
    }
}

/// Scratch space for the fluid scan, allocated on first use.
#[derive(Default)]
pub struct HealthScratch {
    rho: Vec<f64>,
    ux: Vec<f64>,
    uy: Vec<f64>,
    uz: Vec<f64>,
}

/// Runs every check on a world. Returns the first failure found.
pub fn check(
    world: &World,
    lim: &HealthLimits,
    scratch: &mut HealthScratch,
) -> Option<HealthIssue> {
    let issue = |check, place, value, advice| HealthIssue {
        check,
        place,
        value,
        step: world.step,
        strain: world.strain,
        advice,
    };
    if let Some(c) = world.cells.as_ref() {
        let nv = c.nv();
        for (i, x) in c.x.iter().enumerate() {
            if !(x[0].is_finite() && x[1].is_finite() && x[2].is_finite()) {
                return Some(issue("nan", Place::Vertex { cell: i / nv, vertex: i % nv }, f64::NAN, "a vertex position is not finite: the membrane or the coupling went unstable; lower the moduli or the shear rate, or raise τ"));
            }
        }
        // A vertex outrunning the fluid's speed limit: the explicit membrane update went
        // unstable (reported before the shape checks, which a blow-up trips as well). The
        // fastest is named (a NaN first), not the first in index order: by the next check a
        // blow-up has usually spread through the fluid to every cell.
        let mut worst: Option<(usize, f64)> = None;
        for (i, u) in c.u.iter().enumerate() {
            let speed = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
            if speed.is_nan() {
                worst = Some((i, speed));
                break;
            }
            if speed > lim.max_speed && worst.is_none_or(|w| speed > w.1) {
                worst = Some((i, speed));
            }
        }
        if let Some((i, speed)) = worst {
            return Some(issue("vertex_speed", Place::Vertex { cell: i / nv, vertex: i % nv }, speed, "a vertex moved faster than the speed limit (spacings per step): the membrane forces went unstable under the explicit time step, usually a stiff local mode (κ_α on strongly sheared triangles of a coarse mesh, or κ_rep); refine the cells (r ≥ 6 in dense suspensions), or lower κ_α (dense suspensions have a lower limit: `rheoscope check` gives it), κ_rep or the shear rate"));
        }
        let tris = &c.reference.triangles;
        for cell in 0..c.n_cells {
            let x = c.cell(cell);
            let r = &c.reference.positions;
            for (t, tri) in tris.iter().enumerate() {
                let [a, b, d] = tri.map(|v| v as usize);
                let n = normal(x[a], x[b], x[d]);
                let n0 = normal(r[a], r[b], r[d]);
                let area = norm(n);
                let area0 = norm(n0);
                if area < lim.min_area_ratio * area0 {
                    return Some(issue("triangle", Place::Triangle { cell, triangle: t }, area / area0, "a membrane triangle collapsed (area below 5 % of its rest area): the mesh is too coarse for the flow, or the membrane too soft; use a finer mesh, a stiffer κ_α, or a lower shear rate"));
                }
            }
            // A fold: two neighbouring facets whose normals differ by more than 155°, i.e. the
            // membrane lies folded back on itself (rest shapes have dihedral angles below 60°;
            // r = 6 cells sheared at 45 % reached 127° and recovered).
            for e in &c.reference.edges {
                let cos = facet_cos(x, tris, e);
                if cos < -0.9 {
                    return Some(issue("triangle", Place::Triangle { cell, triangle: e.tri[0] as usize }, cos, "the membrane folded over (neighbouring facets inverted): the mesh is too coarse for the flow (in dense suspensions coarse cells crease where neighbours press: r < 6 within a few strain units, r = 6 at 45 % after about 10), or the bending modulus too small; use a finer mesh (a larger r, with edges ≈ 1 spacing), a larger κ_B, or a lower shear rate"));
                }
            }
            let v = crate::membrane::geometry::volume(x, tris);
            let drift = (v - c.rest_volume).abs() / c.rest_volume;
            if !(drift <= lim.max_volume_drift) {
                return Some(issue("volume_drift", Place::Cell(cell), drift, "the cell's volume drifted by more than 5 %: fluid leaks through the membrane; raise κ_V, refine the mesh (edge ≈ 1 spacing) or lower the shear rate"));
            }
        }
    }
    if let Some(f) = world.fluid.as_ref() {
        let n = world.plan.nodes();
        if scratch.rho.len() != n {
            *scratch = HealthScratch {
                rho: vec![0.0; n],
                ux: vec![0.0; n],
                uy: vec![0.0; n],
                uz: vec![0.0; n],
            };
        }
        f.fill_macroscopic(
            &mut scratch.rho,
            &mut scratch.ux,
            &mut scratch.uy,
            &mut scratch.uz,
        );
        let [nx, ny, _] = f.size();
        let at = |i: usize| Place::Node([i % nx, (i / nx) % ny, i / (nx * ny)]);
        for i in 0..n {
            let r = scratch.rho[i];
            let u2 = scratch.ux[i].powi(2) + scratch.uy[i].powi(2) + scratch.uz[i].powi(2);
            if !(r.is_finite() && u2.is_finite()) {
                return Some(issue("nan", at(i), r, "the fluid produced NaN/Inf: lower the wall speed or forces, raise τ, or use TRT"));
            }
            if (r - 1.0).abs() > lim.density_band {
                return Some(issue("density", at(i), r, "the density left [0.5, 1.5]: the flow is far too compressible; lower the wall speed (Mach number) or raise τ"));
            }
            if u2 > lim.max_speed * lim.max_speed {
                return Some(issue(
                    "speed",
                    at(i),
                    u2.sqrt(),
                    "|u| exceeded 0.4 (Mach 0.7): lower the wall speed or the membrane forces",
                ));
            }
        }
    }
    None
}

fn normal(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ]
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Cosine of the angle between the normals of the two facets beside edge `e` of a cell at `x`.
pub fn facet_cos(x: &[[f64; 3]], tris: &[[u32; 3]], e: &crate::membrane::mesh::Edge) -> f64 {
    let n1 = tri_normal(x, &tris[e.tri[0] as usize]);
    let n2 = tri_normal(x, &tris[e.tri[1] as usize]);
    dot(n1, n2) / (norm(n1) * norm(n2))
}

fn tri_normal(x: &[[f64; 3]], t: &[u32; 3]) -> [f64; 3] {
    normal(x[t[0] as usize], x[t[1] as usize], x[t[2] as usize])
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preset::{parse_value, Override, Plan};

    fn world() -> World {
        let o = |k: &str, v: &str| Override {
            key: k.into(),
            value: parse_value(v),
        };
        let plan = Plan::load(
            "single-cell",
            &[
                o("box.size", "[16, 12, 16]"),
                o("cells.radius", "3.0"),
                o("cells.mesh_frequency", "3"),
            ],
        )
        .unwrap();
        World::new(&plan).unwrap()
    }

    #[test]
    fn healthy_world_passes() {
        let w = world();
        assert_eq!(
            check(&w, &HealthLimits::default(), &mut HealthScratch::default()),
            None
        );
    }

    #[test]
    fn nan_vertex_is_reported_with_its_place() {
        let mut w = world();
        w.cells.as_mut().unwrap().x[7][1] = f64::NAN;
        let i = check(&w, &HealthLimits::default(), &mut HealthScratch::default()).unwrap();
        assert_eq!(i.check, "nan");
        assert_eq!(i.place, Place::Vertex { cell: 0, vertex: 7 });
    }

    /// A blown-up vertex is named as such (its speed), not as the folds it also causes: the
    /// speed check runs before the shape checks. 0.5 > the 0.4 limit; the shape is untouched.
    /// Of two runaways the faster is named, not the first in index order (vertex 3, 0.45).
    #[test]
    fn runaway_vertex_is_reported_before_shape_checks() {
        let mut w = world();
        let c = w.cells.as_mut().unwrap();
        c.u[3] = [0.45, 0.0, 0.0];
        c.u[11] = [0.3, -0.4, 0.0];
        let i = check(&w, &HealthLimits::default(), &mut HealthScratch::default()).unwrap();
        assert_eq!(i.check, "vertex_speed");
        assert_eq!(
            i.place,
            Place::Vertex {
                cell: 0,
                vertex: 11
            }
        );
        assert!((i.value - 0.5).abs() < 1e-15, "{i}");
        assert!(i.advice.contains("explicit time step"), "{i}");
    }

    #[test]
    fn crushed_cell_is_reported() {
        let mut w = world();
        // Flatten the cell onto its mid-plane: facets fold and the volume vanishes.
        let c = w.cells.as_mut().unwrap();
        let zc = c.x.iter().map(|p| p[2]).sum::<f64>() / c.x.len() as f64;
        for p in c.x.iter_mut() {
            p[2] = zc + 0.01 * (p[2] - zc);
        }
        let i = check(&w, &HealthLimits::default(), &mut HealthScratch::default()).unwrap();
        assert!(i.check == "triangle" || i.check == "volume_drift", "{i}");
    }
}
