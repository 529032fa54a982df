//! Vertex–surface repulsion: the contact force of a vertex acts at its distance from the other
//! cell's surface (its triangles), not from the other cell's vertices.
//!
//! With vertex–vertex repulsion a vertex can pass through a facet between another cell's
//! vertices: in the plane of a facet its distance to the three corners is still about 0.6 of
//! an edge, and their pushes cancel along the normal. Here every vertex v and every other cell
//! B near it interact once, through the point q of B's surface closest to v, with the same
//! law F(d) = κ_rep (1/d² − 1/d_c²) along (x_v − q)/d. The reaction −F goes to the corners of
//! q's triangle by its barycentric weights, so momentum and angular momentum are conserved
//! ((x_v − q) × F = 0), and the forces are the gradient of E = Σ_v Σ_B φ(dist(x_v, B)).
//!
//! The closest point is searched on the triangles around the two vertices of B nearest to v
//! (their one-rings), where it lies for a vertex near a mesh of fairly regular triangles. Every point
//! of a triangle lies within its circumradius of a corner, so the pair list is built for the
//! contact range plus [`Rings::reach`] (1.25 times the reference mesh's largest circumradius,
//! room for stretched triangles): the nearest vertex of every cell within range is listed.
//!
//! Deterministic: forces on v are summed in partner order, and the reactions are gathered per
//! receiving vertex in the order of the contacts (ascending v), so the result does not depend
//! on the thread count.

use rayon::prelude::*;

use super::{min_image, ContactParams};

/// The triangles around each vertex of the shared reference mesh (compressed rows).
#[derive(Clone, Debug, Default)]
pub struct Rings {
    starts: Vec<u32>,
    tris: Vec<u32>,
    triangles: Vec<[u32; 3]>,
    /// How far beyond the contact range the nearest vertex of a surface in range may lie.
    pub reach: f64,
}

impl Rings {
    /// The one-rings of a mesh with vertices at `positions`.
    pub fn new(positions: &[[f64; 3]], triangles: &[[u32; 3]]) -> Rings {
        let nv = positions.len();
        let circumradius = |t: &[u32; 3]| {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            let len = |p: [f64; 3], q: [f64; 3]| {
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
            };
            let (x, y, z) = (len(a, b), len(b, c), len(c, a));
            let s = 0.5 * (x + y + z);
            let area = (s * (s - x) * (s - y) * (s - z)).max(1e-300).sqrt();
            x * y * z / (4.0 * area)
        };
        let reach = 1.25 * triangles.iter().map(circumradius).fold(0.0, f64::max);
        let mut count = vec![0u32; nv + 1];
        for t in triangles {
            for &v in t {
                count[v as usize + 1] += 1;
            }
        }
        for i in 0..nv {
            count[i + 1] += count[i];
        }
        let mut next = count.clone();
        let mut tris = vec![0u32; count[nv] as usize];
        for (k, t) in triangles.iter().enumerate() {
            for &v in t {
                tris[next[v as usize] as usize] = k as u32;
                next[v as usize] += 1;
            }
        }
        Rings {
            starts: count,
            tris,
            triangles: triangles.to_vec(),
            reach,
        }
    }

    /// Vertices per cell.
    pub fn nv(&self) -> usize {
        self.starts.len() - 1
    }

    fn ring(&self, v: usize) -> &[u32] {
        &self.tris[self.starts[v] as usize..self.starts[v + 1] as usize]
    }
}

/// The point of triangle (a, b, c) closest to the origin, as barycentric weights of a, b, c
/// (Ericson, Real-Time Collision Detection, §5.1.5, with the point at the origin).
#[inline]
pub fn closest_weights(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let sub = |u: [f64; 3], v: [f64; 3]| [u[0] - v[0], u[1] - v[1], u[2] - v[2]];
    let dot = |u: [f64; 3], v: [f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
    let (ab, ac) = (sub(b, a), sub(c, a));
    let ap = [-a[0], -a[1], -a[2]];
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = [-b[0], -b[1], -b[2]];
    let (d3, d4) = (dot(ab, bp), dot(ac, bp));
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = [-c[0], -c[1], -c[2]];
    let (d5, d6) = (dot(ab, cp), dot(ac, cp));
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    [1.0 - v - w, v, w]
}

/// A closest-point candidate: squared distance, corners, their weights, the point.
type Closest = (f64, [u32; 3], [f64; 3], [f64; 3]);

/// One vertex–surface contact: the force on the vertex and where its reaction goes.
#[derive(Clone, Copy, Debug)]
struct Contact {
    /// Global indices of the corners of the closest triangle.
    corners: [u32; 3],
    /// Their barycentric weights at the closest point.
    weights: [f64; 3],
    /// Force on the vertex (the corners get −weights · force).
    force: [f64; 3],
}

/// Adds the vertex–surface repulsion to `f` for the vertex pairs of a pair list (`verts`
/// ascending, the partners of `verts[e]` at `partners[starts[e]..starts[e + 1]]`, ascending).
/// Returns the smallest vertex–surface distance within the range (`f64::INFINITY` if none).
#[allow(clippy::too_many_arguments)]
pub fn forces(
    p: &ContactParams,
    rings: &Rings,
    size: [usize; 3],
    x: &[[f64; 3]],
    verts: &[u32],
    starts: &[u32],
    partners: &[u32],
    f: &mut [[f64; 3]],
) -> f64 {
    let nv = rings.nv();
    let (lx, ly) = (size[0] as f64, size[1] as f64);
    let rel = |from: [f64; 3], to: [f64; 3]| {
        [
            min_image(to[0] - from[0], lx),
            min_image(to[1] - from[1], ly),
            to[2] - from[2],
        ]
    };
    // Pass 1, per block of listed vertices: the contacts of each vertex with each nearby cell.
    const BLOCK: usize = 1024;
    let blocks: Vec<(Vec<(u32, Contact)>, f64)> = verts
        .par_chunks(BLOCK)
        .enumerate()
        .map(|(b, vs)| {
            let mut out = Vec::new();
            let mut dmin = f64::INFINITY;
            for (i, &v) in vs.iter().enumerate() {
                let e = b * BLOCK + i;
                let xv = x[v as usize];
                let list = &partners[starts[e] as usize..starts[e + 1] as usize];
                // Partners ascend, so those of one cell are consecutive.
                let mut k = 0;
                while k < list.len() {
                    let cell = list[k] as usize / nv;
                    let mut end = k;
                    // The two nearest vertices of this cell: the closest facet lies around
                    // one of them (around the nearest alone it misses a few per cent of
                    // contacts, where the nearest vertex sits across an obtuse corner).
                    let mut near = [(f64::INFINITY, usize::MAX); 2];
                    while end < list.len() && list[end] as usize / nv == cell {
                        let d = rel(xv, x[list[end] as usize]);
                        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                        if r2 < near[0].0 {
                            near = [(r2, list[end] as usize), near[0]];
                        } else if r2 < near[1].0 {
                            near[1] = (r2, list[end] as usize);
                        }
                        end += 1;
                    }
                    k = end;
                    if near[0].0 >= (p.range + rings.reach).powi(2) {
                        // No facet of this cell is within range.
                        continue;
                    }
                    let base = cell * nv;
                    // (squared distance, corners, weights, closest point from the vertex)
                    let mut best: Option<Closest> = None;
                    for &(_, w) in near.iter().filter(|n| n.1 != usize::MAX) {
                        for &t in rings.ring(w - base) {
                            let tri = rings.triangles[t as usize];
                            let g = tri.map(|u| u + base as u32);
                            let (a, bb, c) = (
                                rel(xv, x[g[0] as usize]),
                                rel(xv, x[g[1] as usize]),
                                rel(xv, x[g[2] as usize]),
                            );
                            let w = closest_weights(a, bb, c);
                            let q = [
                                w[0] * a[0] + w[1] * bb[0] + w[2] * c[0],
                                w[0] * a[1] + w[1] * bb[1] + w[2] * c[1],
                                w[0] * a[2] + w[1] * bb[2] + w[2] * c[2],
                            ];
                            let d2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
                            if best.is_none_or(|b| d2 < b.0) {
                                best = Some((d2, g, w, q));
                            }
                        }
                    }
                    let Some((d2, corners, weights, q)) = best else {
                        continue;
                    };
                    if d2 >= p.range * p.range {
                        continue;
                    }
                    let d = d2.sqrt().max(1e-12);
                    dmin = dmin.min(d);
                    // q points from the vertex to the surface: push the vertex the other way.
                    let s = -p.force(d) / d;
                    out.push((
                        v,
                        Contact {
                            corners,
                            weights,
                            force: [s * q[0], s * q[1], s * q[2]],
                        },
                    ));
                }
            }
            (out, dmin)
        })
        .collect();
    let dmin = blocks.iter().map(|b| b.1).fold(f64::INFINITY, f64::min);
    let contacts: Vec<(u32, Contact)> = blocks.into_iter().flat_map(|b| b.0).collect();
    // Pass 2: the reactions gathered per receiving vertex, in contact order (a counting sort).
    let n = x.len();
    let mut start = vec![0u32; n + 1];
    for (_, c) in &contacts {
        for &u in &c.corners {
            start[u as usize + 1] += 1;
        }
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut next = start.clone();
    let mut slots = vec![[0.0f64; 3]; start[n] as usize];
    for (_, c) in &contacts {
        for (&u, &w) in c.corners.iter().zip(&c.weights) {
            slots[next[u as usize] as usize] = [-w * c.force[0], -w * c.force[1], -w * c.force[2]];
            next[u as usize] += 1;
        }
    }
    // The vertices' own forces, in contact order (contacts of one vertex are consecutive).
    let mut own = vec![[0.0f64; 3]; n];
    let mut touched = vec![false; n];
    for (v, c) in &contacts {
        let o = &mut own[*v as usize];
        for (od, cd) in o.iter_mut().zip(&c.force) {
            *od += cd;
        }
        touched[*v as usize] = true;
    }
    f.par_iter_mut()
        .enumerate()
        .with_min_len(4096)
        .for_each(|(i, fi)| {
            if touched[i] {
                for d in 0..3 {
                    fi[d] += own[i][d];
                }
            }
            for s in &slots[start[i] as usize..start[i + 1] as usize] {
                for d in 0..3 {
                    fi[d] += s[d];
                }
            }
        });
    dmin
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute-force closest point: the minimum over a fine barycentric grid is never closer than
    /// the exact answer, and comes within the grid's resolution of it.
    #[test]
    fn closest_point_beats_a_grid() {
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for _ in 0..200 {
            let a = [rnd(), rnd(), rnd()];
            let b = [rnd(), rnd(), rnd()];
            let c = [rnd(), rnd(), rnd()];
            let w = closest_weights(a, b, c);
            assert!(w.iter().all(|&x| (-1e-12..=1.0 + 1e-12).contains(&x)));
            assert!((w[0] + w[1] + w[2] - 1.0).abs() < 1e-12);
            let at = |w: [f64; 3]| {
                let q = [0, 1, 2].map(|d| w[0] * a[d] + w[1] * b[d] + w[2] * c[d]);
                (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt()
            };
            let exact = at(w);
            let n = 200;
            let mut grid = f64::INFINITY;
            for i in 0..=n {
                for j in 0..=(n - i) {
                    let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                    grid = grid.min(at([1.0 - u - v, u, v]));
                }
            }
            // Grid spacing ≤ 2/200 in barycentric units over edges of length ≤ 3.5.
            assert!(grid >= exact - 1e-12, "grid {grid} below exact {exact}");
            assert!(grid - exact < 0.04, "grid {grid} vs exact {exact}");
        }
    }
}
