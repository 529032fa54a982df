//! Vertices inside another cell: the test that no membrane has passed through another.
//!
//! A point p lies inside a closed triangulated surface when its generalised winding number
//! w(p) = (1/4π) Σ_T Ω_T(p) is 1 (0 outside; Ω_T the solid angle of triangle T seen from p,
//! by Van Oosterom & Strackee 1983), and |w| > ½ is the robust test for a surface that is
//! closed but deformed. Only cells whose bounding spheres meet are compared, and only the
//! vertices within the host cell's bounding sphere are tested.

use rayon::prelude::*;

/// A vertex that lies inside another cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Intruder {
    /// Cell of the vertex.
    pub cell: usize,
    /// The vertex, within its cell.
    pub vertex: usize,
    /// The cell it lies inside.
    pub host: usize,
}

/// Minimum image of a separation in a direction of period `l`.
#[inline]
fn image(d: f64, l: f64) -> f64 {
    d - l * (d / l).round()
}

/// Every vertex (of `n_cells` cells of `nv` vertices in `x`, meshes `triangles`) that lies
/// inside another cell, in a box periodic in x and y with lengths `size[0]`, `size[1]`;
/// ordered by host cell, then by vertex index.
pub fn intruders(
    x: &[[f64; 3]],
    nv: usize,
    triangles: &[[u32; 3]],
    size: [usize; 3],
) -> Vec<Intruder> {
    let n_cells = x.len() / nv.max(1);
    let (lx, ly) = (size[0] as f64, size[1] as f64);
    let rel =
        |p: [f64; 3], c: [f64; 3]| [image(p[0] - c[0], lx), image(p[1] - c[1], ly), p[2] - c[2]];
    // Each cell's vertices unwrapped around its first vertex, its centroid and bounding radius.
    let shapes: Vec<(Vec<[f64; 3]>, [f64; 3], f64)> = (0..n_cells)
        .into_par_iter()
        .map(|c| {
            let cell = &x[c * nv..(c + 1) * nv];
            let o = cell[0];
            let local: Vec<[f64; 3]> = cell.iter().map(|p| rel(*p, o)).collect();
            let mut m = [0.0; 3];
            for p in &local {
                for d in 0..3 {
                    m[d] += p[d] / nv as f64;
                }
            }
            let radius = local
                .iter()
                .map(|p| {
                    ((p[0] - m[0]).powi(2) + (p[1] - m[1]).powi(2) + (p[2] - m[2]).powi(2)).sqrt()
                })
                .fold(0.0, f64::max);
            let local = local
                .iter()
                .map(|p| [p[0] - m[0], p[1] - m[1], p[2] - m[2]])
                .collect();
            (local, [o[0] + m[0], o[1] + m[1], o[2] + m[2]], radius)
        })
        .collect();
    (0..n_cells)
        .into_par_iter()
        .flat_map_iter(|host| {
            let (surface, centre, radius) = &shapes[host];
            let mut out = Vec::new();
            for (cell, (_, c, r)) in shapes.iter().enumerate() {
                let d = rel(*c, *centre);
                if cell == host || d[0] * d[0] + d[1] * d[1] + d[2] * d[2] >= (r + radius).powi(2) {
                    continue;
                }
                for (v, p) in x[cell * nv..(cell + 1) * nv].iter().enumerate() {
                    let q = rel(*p, *centre);
                    if q[0] * q[0] + q[1] * q[1] + q[2] * q[2] < radius * radius
                        && winding_number(q, surface, triangles).abs() > 0.5
                    {
                        out.push(Intruder {
                            cell,
                            vertex: v,
                            host,
                        });
                    }
                }
            }
            out.sort_by_key(|i| (i.cell, i.vertex));
            out
        })
        .collect()
}

/// The generalised winding number of the closed surface (`positions`, `triangles`) at `p`.
pub fn winding_number(p: [f64; 3], positions: &[[f64; 3]], triangles: &[[u32; 3]]) -> f64 {
    let mut sum = 0.0;
    for t in triangles {
        let [a, b, c] = t.map(|i| {
            let q = positions[i as usize];
            [q[0] - p[0], q[1] - p[1], q[2] - p[2]]
        });
        let norm = |u: [f64; 3]| (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        let dot = |u: [f64; 3], v: [f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
        let det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0]);
        let (la, lb, lc) = (norm(a), norm(b), norm(c));
        let den = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
        sum += 2.0 * det.atan2(den);
    }
    sum / (4.0 * std::f64::consts::PI)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::membrane::Mesh;

    /// A sphere's winding number is 1 inside and 0 outside (round-off: the solid angles of a
    /// closed mesh sum to exactly 4π or 0 up to rounding).
    #[test]
    fn winding_number_of_a_sphere() {
        let m = Mesh::sphere(3.0, 4);
        for (p, w) in [
            ([0.0, 0.0, 0.0], 1.0),
            ([1.0, 2.0, 0.5], 1.0),
            ([4.0, 0.0, 0.0], 0.0),
            ([2.0, 2.0, 2.0], 0.0),
        ] {
            let got = winding_number(p, &m.positions, &m.triangles);
            assert!((got.abs() - w).abs() < 1e-9, "{p:?}: {got}");
        }
    }

    /// Two spheres of radius 3 whose centres are 5 apart overlap: the vertices of each within 3
    /// of the other's centre are found, and nothing when they are 7 apart; the periodic image
    /// counts.
    #[test]
    fn overlapping_cells_are_found() {
        let m = Mesh::sphere(3.0, 4);
        let nv = m.positions.len();
        let place = |gap: f64, x0: f64| -> Vec<[f64; 3]> {
            let mut x: Vec<[f64; 3]> = m
                .positions
                .iter()
                .map(|p| [p[0] + x0, p[1] + 10.0, p[2] + 10.0])
                .collect();
            x.extend(
                m.positions
                    .iter()
                    .map(|p| [p[0] + x0 + gap, p[1] + 10.0, p[2] + 10.0]),
            );
            x
        };
        let size = [40, 20, 20];
        let expect = |x: &[[f64; 3]]| {
            let mut n = 0;
            for (i, p) in x.iter().enumerate() {
                let other = if i < nv { nv } else { 0 };
                let c = x[other..other + nv].iter().fold([0.0; 3], |a, q| {
                    [
                        a[0] + q[0] / nv as f64,
                        a[1] + q[1] / nv as f64,
                        a[2] + q[2] / nv as f64,
                    ]
                });
                let d = image(p[0] - c[0], 40.0).powi(2)
                    + (p[1] - c[1]).powi(2)
                    + (p[2] - c[2]).powi(2);
                // Strictly inside the mesh (its facets cut inside the sphere by < 0.2 here).
                if d.sqrt() < 2.7 {
                    n += 1;
                }
            }
            n
        };
        let x = place(5.0, 10.0);
        let found = intruders(&x, nv, &m.triangles, size).len();
        assert!(
            found > 0 && found >= expect(&x),
            "{found} vs at least {}",
            expect(&x)
        );
        assert!(intruders(&place(7.0, 10.0), nv, &m.triangles, size).is_empty());
        // The same pair across the periodic boundary in x.
        let x = place(5.0, 37.5);
        assert_eq!(intruders(&x, nv, &m.triangles, size).len(), found);
    }
}
