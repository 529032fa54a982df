//! Closed triangulated membrane meshes: the geodesic icosahedron and its maps to the
//! Evans–Fung biconcave red blood cell, a sphere and a tri-axial ellipsoid.
//!
//! The geodesic icosahedron of frequency n subdivides each of the 20 faces of an icosahedron
//! (oriented with a vertex on +z) into n² triangles and projects the vertices onto the unit
//! sphere: 20 n² triangles, 30 n² edges and 10 n² + 2 vertices (n = 9: 1620 facets, 812 vertices,
//! the mesh of Krüger et al.). The red blood cell map (docs/model.md) is
//! (x, y, z) → (R x, R y, ½ R z (C0 + C1 ρ² + C2 ρ⁴)), ρ² = x² + y², with the Evans–Fung
//! constants C0 = 0.207, C1 = 2.003, C2 = −1.123.
//!
//! Triangles are oriented outward (counter-clockwise seen from outside). Every edge stores its two
//! adjacent triangles and their opposite vertices in the order the bending energy uses: the edge
//! (v0, v1) runs v0 → v1 in `tri[0]` (whose third vertex is `opp[0]`) and v1 → v0 in `tri[1]`.

use super::real::Real;
use std::collections::HashMap;

/// Evans–Fung shape constant C0.
pub const EVANS_FUNG_C0: f64 = 0.207;
/// Evans–Fung shape constant C1.
pub const EVANS_FUNG_C1: f64 = 2.003;
/// Evans–Fung shape constant C2.
pub const EVANS_FUNG_C2: f64 = -1.123;

/// One mesh edge with its two adjacent triangles and their opposite vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Edge {
    /// The edge's end vertices (v0, v1); the edge runs v0 → v1 in `tri[0]`.
    pub v: [u32; 2],
    /// The two adjacent triangles: `tri[0]` contains v0 → v1, `tri[1]` contains v1 → v0.
    pub tri: [u32; 2],
    /// The vertex of `tri[0]` (resp. `tri[1]`) not on the edge.
    pub opp: [u32; 2],
}

/// Errors building a mesh from a triangle list.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum MeshError {
    /// A directed edge occurs in more than one triangle (non-manifold or inconsistently oriented).
    #[error("directed edge {0} -> {1} occurs in more than one triangle: the mesh is non-manifold or inconsistently oriented")]
    DuplicateDirectedEdge(u32, u32),
    /// An edge has only one adjacent triangle (the mesh has a hole).
    #[error("edge {0} -> {1} has no opposite triangle: the mesh is not closed")]
    OpenEdge(u32, u32),
    /// A triangle refers to a vertex index beyond the position list.
    #[error("triangle {0} refers to vertex {1}, but the mesh has only {2} vertices")]
    VertexOutOfRange(usize, u32, usize),
}

/// A closed, outward-oriented triangle mesh with its edge topology.
#[derive(Clone, Debug)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<[f64; 3]>,
    /// Triangles as outward-oriented vertex index triples.
    pub triangles: Vec<[u32; 3]>,
    /// Edges, each once, with adjacent triangles and opposite vertices.
    pub edges: Vec<Edge>,
    /// Intrinsic-orientation label of every vertex: +1 top (z > 0 in the undeformed body frame),
    /// −1 bottom (z < 0), 0 neither (z = 0). Fixed at construction; rigid motions keep them.
    pub labels: Vec<i8>,
}

impl Mesh {
    /// Builds a mesh from positions and outward-oriented triangles, deriving the edge list and
    /// labelling vertices by the sign of their z coordinate.
    pub fn from_triangles(
        positions: Vec<[f64; 3]>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<Mesh, MeshError> {
        let nv = positions.len();
        let mut directed: HashMap<(u32, u32), (u32, u32)> =
            HashMap::with_capacity(3 * triangles.len());
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                if tri[k] as usize >= nv {
                    return Err(MeshError::VertexOutOfRange(t, tri[k], nv));
                }
                let (a, b, c) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
                if directed.insert((a, b), (t as u32, c)).is_some() {
                    return Err(MeshError::DuplicateDirectedEdge(a, b));
                }
            }
        }
        let mut edges = Vec::with_capacity(directed.len() / 2);
        for (t, tri) in triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b, c) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
                if a < b {
                    let &(t2, d) = directed.get(&(b, a)).ok_or(MeshError::OpenEdge(a, b))?;
                    edges.push(Edge {
                        v: [a, b],
                        tri: [t as u32, t2],
                        opp: [c, d],
                    });
                } else if !directed.contains_key(&(b, a)) {
                    return Err(MeshError::OpenEdge(a, b));
                }
            }
        }
        let labels = label_by_z(&positions);
        Ok(Mesh {
            positions,
            triangles,
            edges,
            labels,
        })
    }

    /// The geodesic icosahedron of frequency `n ≥ 1` on the unit sphere, with a vertex on +z.
    pub fn icosphere(n: usize) -> Mesh {
        assert!(n >= 1, "mesh frequency must be at least 1");
        let (corners, faces) = icosahedron();
        let mut positions: Vec<[f64; 3]> = corners.to_vec();
        // Interior points of each icosahedron edge, keyed by (min corner, max corner).
        let mut edge_base: HashMap<(usize, usize), usize> = HashMap::new();
        let mut edge_point =
            |p: usize, q: usize, t: usize, positions: &mut Vec<[f64; 3]>| -> usize {
                // Point at weight t (of n) towards q on the edge p–q, canonical in (min, max).
                let (lo, hi, tt) = if p < q { (p, q, t) } else { (q, p, n - t) };
                let base = *edge_base.entry((lo, hi)).or_insert_with(|| {
                    let base = positions.len();
                    for s in 1..n {
                        let w = s as f64 / n as f64;
                        let pnt = lerp(corners[lo], corners[hi], w);
                        positions.push(normalize(pnt));
                    }
                    base
                });
                base + tt - 1
            };
        let mut triangles = Vec::with_capacity(20 * n * n);
        let mut grid = vec![0usize; (n + 1) * (n + 1)];
        for f in faces.iter() {
            let c = [f[0], f[1], f[2]];
            // grid index (i, j): weight i on corner 1, j on corner 2, k = n - i - j on corner 0.
            for i in 0..=n {
                for j in 0..=(n - i) {
                    let k = n - i - j;
                    let id = if i == 0 && j == 0 {
                        c[0]
                    } else if i == n {
                        c[1]
                    } else if j == n {
                        c[2]
                    } else if j == 0 {
                        edge_point(c[0], c[1], i, &mut positions)
                    } else if i == 0 {
                        edge_point(c[0], c[2], j, &mut positions)
                    } else if k == 0 {
                        edge_point(c[1], c[2], j, &mut positions)
                    } else {
                        let w = 1.0 / n as f64;
                        let p0 = corners[c[0]];
                        let p1 = corners[c[1]];
                        let p2 = corners[c[2]];
                        let mut p = [0.0; 3];
                        for a in 0..3 {
                            p[a] = (k as f64 * p0[a] + i as f64 * p1[a] + j as f64 * p2[a]) * w;
                        }
                        positions.push(normalize(p));
                        positions.len() - 1
                    };
                    grid[i * (n + 1) + j] = id;
                }
            }
            let g = |i: usize, j: usize| grid[i * (n + 1) + j] as u32;
            for i in 0..n {
                for j in 0..(n - i) {
                    triangles.push([g(i, j), g(i + 1, j), g(i, j + 1)]);
                    if i + j + 1 < n {
                        triangles.push([g(i + 1, j), g(i + 1, j + 1), g(i, j + 1)]);
                    }
                }
            }
        }
        Mesh::from_triangles(positions, triangles).expect("the geodesic icosahedron is closed")
    }

    /// A sphere of radius `radius` (geodesic icosahedron of frequency `n`).
    pub fn sphere(radius: f64, n: usize) -> Mesh {
        let mut m = Mesh::icosphere(n);
        for p in m.positions.iter_mut() {
            *p = [radius * p[0], radius * p[1], radius * p[2]];
        }
        m
    }

    /// A tri-axial ellipsoid with semi-axes `axes = [a, b, c]` along x, y, z.
    pub fn ellipsoid(axes: [f64; 3], n: usize) -> Mesh {
        let mut m = Mesh::icosphere(n);
        for p in m.positions.iter_mut() {
            *p = [axes[0] * p[0], axes[1] * p[1], axes[2] * p[2]];
        }
        m
    }

    /// The Evans–Fung biconcave red blood cell of radius `radius`, lying in the xy plane.
    pub fn rbc(radius: f64, n: usize) -> Mesh {
        let mut m = Mesh::icosphere(n);
        for p in m.positions.iter_mut() {
            let rho2 = p[0] * p[0] + p[1] * p[1];
            let shape = EVANS_FUNG_C0 + EVANS_FUNG_C1 * rho2 + EVANS_FUNG_C2 * rho2 * rho2;
            *p = [radius * p[0], radius * p[1], 0.5 * radius * p[2] * shape];
        }
        m
    }

    /// Number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Vertex areas: one third of the areas of the adjacent triangles (sums to the total area).
    pub fn vertex_areas(&self) -> Vec<f64> {
        vertex_areas(&self.positions, &self.triangles)
    }

    /// Mean edge length.
    pub fn mean_edge_length(&self) -> f64 {
        let s: f64 = self
            .edges
            .iter()
            .map(|e| {
                dist(
                    self.positions[e.v[0] as usize],
                    self.positions[e.v[1] as usize],
                )
            })
            .sum();
        s / self.edges.len() as f64
    }

    /// Rotates the mesh about the origin: about x by `deg[0]`, then y by `deg[1]`, then z by
    /// `deg[2]` (degrees). Labels are kept (they belong to the body frame).
    pub fn rotate(&mut self, deg: [f64; 3]) {
        rotate_positions(&mut self.positions, deg);
    }

    /// Translates every vertex by `d`.
    pub fn translate(&mut self, d: [f64; 3]) {
        translate_positions(&mut self.positions, d);
    }
}

/// Rotation matrix R = R_z R_y R_x for rotations about x, then y, then z by the given degrees.
pub fn rotation_matrix(deg: [f64; 3]) -> [[f64; 3]; 3] {
    let (sx, cx) = deg[0].to_radians().sin_cos();
    let (sy, cy) = deg[1].to_radians().sin_cos();
    let (sz, cz) = deg[2].to_radians().sin_cos();
    let rx = [[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]];
    let ry = [[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]];
    let rz = [[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]];
    matmul(rz, matmul(ry, rx))
}

/// Rotates positions about the origin (about x, then y, then z; degrees).
pub fn rotate_positions(x: &mut [[f64; 3]], deg: [f64; 3]) {
    let r = rotation_matrix(deg);
    for p in x.iter_mut() {
        *p = [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2],
        ];
    }
}

/// Translates positions by `d`.
pub fn translate_positions(x: &mut [[f64; 3]], d: [f64; 3]) {
    for p in x.iter_mut() {
        *p = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
    }
}

/// Vertex areas (one third of the adjacent triangle areas) of a triangulated surface.
pub fn vertex_areas(x: &[[f64; 3]], triangles: &[[u32; 3]]) -> Vec<f64> {
    let mut a = vec![0.0; x.len()];
    for t in triangles {
        let p0 = x[t[0] as usize];
        let e1 = sub(x[t[1] as usize], p0);
        let e2 = sub(x[t[2] as usize], p0);
        let n = cross(e1, e2);
        let third = dot(n, n).sqrt() / 6.0;
        for &v in t {
            a[v as usize] += third;
        }
    }
    a
}

/// Adds a deterministic uniform random displacement in [−amplitude, amplitude]³ to every vertex
/// (splitmix64 stream from `seed`): the randomly perturbed shapes of tests and benchmarks.
pub fn perturb_positions(x: &mut [[f64; 3]], amplitude: f64, seed: u64) {
    let mut rng = SplitMix64(seed);
    for p in x.iter_mut() {
        for c in p.iter_mut() {
            *c += amplitude * (2.0 * rng.next_f64() - 1.0);
        }
    }
}

/// A tiny deterministic random number generator (splitmix64), for tests and benchmarks.
#[derive(Clone, Debug)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

fn label_by_z(x: &[[f64; 3]]) -> Vec<i8> {
    let zmax = x.iter().fold(0.0f64, |m, p| m.max(p[2].abs()));
    let tol = 1e-12 * zmax.max(1e-300);
    x.iter()
        .map(|p| {
            if p[2] > tol {
                1
            } else if p[2] < -tol {
                -1
            } else {
                0
            }
        })
        .collect()
}

/// The 12 unit-sphere corners and 20 outward-oriented faces of an icosahedron with a vertex on +z.
fn icosahedron() -> ([[f64; 3]; 12], [[usize; 3]; 20]) {
    let mut c = [[0.0; 3]; 12];
    c[0] = [0.0, 0.0, 1.0];
    c[11] = [0.0, 0.0, -1.0];
    let z = 1.0 / 5f64.sqrt();
    let r = 2.0 / 5f64.sqrt();
    for i in 0..5 {
        let phi_u = (72.0 * i as f64).to_radians();
        let phi_l = (36.0 + 72.0 * i as f64).to_radians();
        c[1 + i] = [r * phi_u.cos(), r * phi_u.sin(), z];
        c[6 + i] = [r * phi_l.cos(), r * phi_l.sin(), -z];
    }
    let mut f = [[0usize; 3]; 20];
    for i in 0..5 {
        let u0 = 1 + i;
        let u1 = 1 + (i + 1) % 5;
        let l0 = 6 + i;
        let l1 = 6 + (i + 1) % 5;
        f[i] = [0, u0, u1];
        f[5 + i] = [u0, l0, u1];
        f[10 + i] = [u1, l0, l1];
        f[15 + i] = [11, l1, l0];
    }
    for face in f.iter_mut() {
        let n = cross(sub(c[face[1]], c[face[0]]), sub(c[face[2]], c[face[0]]));
        if dot(n, c[face[0]]) < 0.0 {
            face.swap(1, 2);
        }
    }
    (c, f)
}

#[inline(always)]
pub(crate) fn sub<R: Real>(a: [R; 3], b: [R; 3]) -> [R; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline(always)]
pub(crate) fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline(always)]
pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline(always)]
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
/// a b + c, fused (one rounding) where the target has FMA, else plain: the force sweeps use it
/// to halve their additions; `mul_add` without hardware FMA would be a slow libm call.
#[inline(always)]
pub(crate) fn fma(a: f64, b: f64, c: f64) -> f64 {
    if cfg!(target_feature = "fma") {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}
/// `dot` with fused multiply-adds (the force sweeps; `dot` stays plain for `energies`).
#[inline(always)]
pub(crate) fn dot_f<R: Real>(a: [R; 3], b: [R; 3]) -> R {
    R::fma(a[0], b[0], R::fma(a[1], b[1], a[2] * b[2]))
}
/// `cross` with fused multiply-adds.
#[inline(always)]
pub(crate) fn cross_f<R: Real>(a: [R; 3], b: [R; 3]) -> [R; 3] {
    [
        R::fma(a[1], b[2], -(a[2] * b[1])),
        R::fma(a[2], b[0], -(a[0] * b[2])),
        R::fma(a[0], b[1], -(a[1] * b[0])),
    ]
}
#[inline(always)]
pub(crate) fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = sub(a, b);
    dot(d, d).sqrt()
}
fn normalize(a: [f64; 3]) -> [f64; 3] {
    scale(a, 1.0 / dot(a, a).sqrt())
}
fn lerp(a: [f64; 3], b: [f64; 3], w: f64) -> [f64; 3] {
    [
        a[0] + w * (b[0] - a[0]),
        a[1] + w * (b[1] - a[1]),
        a[2] + w * (b[2] - a[2]),
    ]
}
fn matmul(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    c
}
