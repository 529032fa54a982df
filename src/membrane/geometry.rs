//! Geometric observables of a closed, outward-oriented triangle mesh (docs/model.md): area,
//! enclosed volume, centroids, the inertia tensor of the enclosed uniform solid, the equivalent
//! inertia ellipsoid and its orientation ô, the intrinsic orientation î, and the membrane angular
//! momentum.
//!
//! Volume integrals use the divergence theorem: the solid is the signed sum of the tetrahedra
//! (p, a, b, c) spanned by a fixed point p (the vertex centroid) and each outward triangle. For
//! the tetrahedron with vertices 0, q1, q2, q3 (relative to p) and signed volume V_t,
//! ∫ y dV = V_t (q1 + q2 + q3)/4 and ∫ y yᵀ dV = (V_t/20)(Σ_k q_k q_kᵀ + s sᵀ), s = q1 + q2 + q3.
//! A solid ellipsoid of mass M with semi-axes a, b, c has central second moments M a²/5, M b²/5,
//! M c²/5 along its axes (equivalently I_1 = M(b² + c²)/5 and cyclic), so the semi-axes of the
//! equivalent ellipsoid are √(5 λ_k/M) from the eigenvalues λ_k of the central second-moment
//! tensor of the enclosed volume (unit density, M = V).

use super::mesh::{cross, dot, sub};
use nalgebra::{Matrix3, SymmetricEigen};
use serde::Serialize;

/// Total area of a triangulated surface.
pub fn area(x: &[[f64; 3]], triangles: &[[u32; 3]]) -> f64 {
    triangles
        .iter()
        .map(|t| {
            let p0 = x[t[0] as usize];
            let n = cross(sub(x[t[1] as usize], p0), sub(x[t[2] as usize], p0));
            0.5 * dot(n, n).sqrt()
        })
        .sum()
}

/// Enclosed volume of a closed outward-oriented surface (positive).
pub fn volume(x: &[[f64; 3]], triangles: &[[u32; 3]]) -> f64 {
    let p = vertex_centroid(x);
    triangles
        .iter()
        .map(|t| {
            let q0 = sub(x[t[0] as usize], p);
            let q1 = sub(x[t[1] as usize], p);
            let q2 = sub(x[t[2] as usize], p);
            dot(q0, cross(q1, q2)) / 6.0
        })
        .sum()
}

/// Mean of the vertex positions.
pub fn vertex_centroid(x: &[[f64; 3]]) -> [f64; 3] {
    let mut c = [0.0; 3];
    for p in x {
        for k in 0..3 {
            c[k] += p[k];
        }
    }
    let s = 1.0 / x.len() as f64;
    [c[0] * s, c[1] * s, c[2] * s]
}

/// Volume, volume centroid and central second-moment tensor ∫ (y − ȳ)(y − ȳ)ᵀ dV of the solid.
fn volume_moments(x: &[[f64; 3]], triangles: &[[u32; 3]]) -> (f64, [f64; 3], [[f64; 3]; 3]) {
    let p = vertex_centroid(x);
    let mut vol = 0.0;
    let mut first = [0.0; 3];
    let mut second = [[0.0; 3]; 3];
    for t in triangles {
        let q = [
            sub(x[t[0] as usize], p),
            sub(x[t[1] as usize], p),
            sub(x[t[2] as usize], p),
        ];
        let vt = dot(q[0], cross(q[1], q[2])) / 6.0;
        let s = [
            q[0][0] + q[1][0] + q[2][0],
            q[0][1] + q[1][1] + q[2][1],
            q[0][2] + q[1][2] + q[2][2],
        ];
        vol += vt;
        for i in 0..3 {
            first[i] += vt * s[i] / 4.0;
            for j in 0..3 {
                let qq = q[0][i] * q[0][j] + q[1][i] * q[1][j] + q[2][i] * q[2][j];
                second[i][j] += vt / 20.0 * (qq + s[i] * s[j]);
            }
        }
    }
    let c = [first[0] / vol, first[1] / vol, first[2] / vol];
    for i in 0..3 {
        for j in 0..3 {
            second[i][j] -= vol * c[i] * c[j];
        }
    }
    (vol, [p[0] + c[0], p[1] + c[1], p[2] + c[2]], second)
}

/// Centroid of the enclosed (uniform) volume.
pub fn volume_centroid(x: &[[f64; 3]], triangles: &[[u32; 3]]) -> [f64; 3] {
    volume_moments(x, triangles).1
}

/// Inertia tensor of the enclosed uniform solid of unit density about its volume centroid:
/// I = tr(Σ) 𝟙 − Σ with Σ the central second-moment tensor.
pub fn inertia_tensor(x: &[[f64; 3]], triangles: &[[u32; 3]]) -> [[f64; 3]; 3] {
    let (_, _, s) = volume_moments(x, triangles);
    let tr = s[0][0] + s[1][1] + s[2][2];
    let mut i = [[0.0; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            i[a][b] = if a == b { tr } else { 0.0 } - s[a][b];
        }
    }
    i
}

/// The equivalent inertia ellipsoid of a closed surface.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct InertiaEllipsoid {
    /// Semi-axes [a, b, c] with a ≥ b ≥ c.
    pub semi_axes: [f64; 3],
    /// Unit axis directions, `axes[k]` belonging to `semi_axes[k]` (signs arbitrary).
    pub axes: [[f64; 3]; 3],
    /// Enclosed volume (the mass of the unit-density solid).
    pub volume: f64,
    /// Volume centroid.
    pub centroid: [f64; 3],
}

impl InertiaEllipsoid {
    /// Orientation ô: the direction of the shortest semi-axis c (a director, ô ≡ −ô).
    pub fn orientation(&self) -> [f64; 3] {
        self.axes[2]
    }
}

/// The solid ellipsoid with the same volume-centroid inertia tensor as the enclosed volume.
pub fn inertia_ellipsoid(x: &[[f64; 3]], triangles: &[[u32; 3]]) -> InertiaEllipsoid {
    let (vol, centroid, s) = volume_moments(x, triangles);
    let m = Matrix3::from_fn(|i, j| s[i][j]);
    let eig = SymmetricEigen::new(m);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let mut semi_axes = [0.0; 3];
    let mut axes = [[0.0; 3]; 3];
    for (k, &i) in order.iter().enumerate() {
        semi_axes[k] = (5.0 * eig.eigenvalues[i].max(0.0) / vol).sqrt();
        let v = eig.eigenvectors.column(i);
        axes[k] = [v[0], v[1], v[2]];
    }
    InertiaEllipsoid {
        semi_axes,
        axes,
        volume: vol,
        centroid,
    }
}

/// Intrinsic orientation î: centroid of the top-labelled vertices minus that of the
/// bottom-labelled ones (labels from `Mesh::labels`), normalised.
pub fn intrinsic_orientation(x: &[[f64; 3]], labels: &[i8]) -> [f64; 3] {
    let mut top = [0.0; 3];
    let mut bot = [0.0; 3];
    let (mut nt, mut nb) = (0usize, 0usize);
    for (p, &l) in x.iter().zip(labels) {
        if l > 0 {
            nt += 1;
            for k in 0..3 {
                top[k] += p[k];
            }
        } else if l < 0 {
            nb += 1;
            for k in 0..3 {
                bot[k] += p[k];
            }
        }
    }
    let d = [
        top[0] / nt as f64 - bot[0] / nb as f64,
        top[1] / nt as f64 - bot[1] / nb as f64,
        top[2] / nt as f64 - bot[2] / nb as f64,
    ];
    let n = dot(d, d).sqrt();
    [d[0] / n, d[1] / n, d[2] / n]
}

/// Membrane angular momentum per area L = (1/A) Σ_v A_v (r_v × v_v), r_v = x_v − `centre`,
/// v_v = u_v − `centre_velocity`, with `vertex_area` the vertex areas (one third of the adjacent
/// triangle areas, `mesh::vertex_areas`).
pub fn angular_momentum(
    x: &[[f64; 3]],
    u: &[[f64; 3]],
    vertex_area: &[f64],
    centre: [f64; 3],
    centre_velocity: [f64; 3],
) -> [f64; 3] {
    let mut l = [0.0; 3];
    let mut a = 0.0;
    for ((p, w), &av) in x.iter().zip(u).zip(vertex_area) {
        let r = sub(*p, centre);
        let v = sub(*w, centre_velocity);
        let c = cross(r, v);
        for k in 0..3 {
            l[k] += av * c[k];
        }
        a += av;
    }
    [l[0] / a, l[1] / a, l[2] / a]
}
