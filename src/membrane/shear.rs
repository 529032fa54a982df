//! Linear-triangle finite-element kinematics shared by the in-plane shear laws
//! (Skalak in `skalak`, neo-Hookean in `neohookean`).
//!
//! Source: Krüger, Varnik & Raabe, "Efficient and accurate simulations of deformable particles
//! immersed in a fluid using a combined immersed boundary lattice Boltzmann finite element
//! method", Comput. Math. Appl. 61 (2011); docs/model.md. Energy of one triangle:
//! E_t = A0_t w(I1, I2) with I1 = tr C − 2, I2 = det C − 1, C = FᵀF, F = D_s D_m⁻¹.
//! The first Piola stress is P = ∂w/∂F = 2 w₁ F + 2 w₂ F adj(C) (w_k = ∂w/∂I_k), and the forces
//! on vertices 1 and 2 are the columns of H = −A0 P D_m⁻ᵀ = −A0 D_s K with the symmetric 2×2
//! K = D_m⁻¹ S D_m⁻ᵀ, S = 2 w₁ 𝟙 + 2 w₂ adj(C); vertex 0 takes −(f₁ + f₂).
//! D_m is written in an orthonormal frame of the reference triangle whose first axis is the edge
//! x1 − x0, so D_m and its inverse are upper triangular: only (m00, m01, m11) are stored.

use super::mesh::{cross, dot, sub};
use super::real::Real;

/// An in-plane hyperelastic law: energy per reference area as a function of the strain invariants.
pub trait StrainEnergy {
    /// Returns (w, ∂w/∂I1, ∂w/∂I2) at the invariants I1 = λ1² + λ2² − 2, I2 = λ1²λ2² − 1 (of
    /// one triangle, or of four cells' triangles side by side).
    fn density<R: Real>(&self, i1: R, i2: R) -> (R, R, R);
}

/// Reference data of one triangle: the upper-triangular D_m⁻¹ = [[m00, m01], [0, m11]] and the
/// reference area A0, packed as `[m00, m01, m11, a0]`.
pub type TriangleRef = [f64; 4];

/// Precomputes the reference data of a triangle from its undeformed vertex positions.
pub fn triangle_reference(x0: [f64; 3], x1: [f64; 3], x2: [f64; 3]) -> TriangleRef {
    let e1 = sub(x1, x0);
    let e2 = sub(x2, x0);
    let l1 = dot(e1, e1).sqrt();
    let n = cross(e1, e2);
    let a2 = dot(n, n).sqrt(); // twice the area
                               // Frame: t1 = e1/|e1|, t2 in plane, orthogonal: D_m = [[l1, e2·t1], [0, e2·t2]].
    let d01 = dot(e2, e1) / l1;
    let d11 = a2 / l1;
    let m00 = 1.0 / l1;
    let m11 = 1.0 / d11;
    let m01 = -d01 / (l1 * d11);
    [m00, m01, m11, 0.5 * a2]
}

/// Strain invariants (I1, I2) of a triangle with current edge vectors e1 = x1 − x0, e2 = x2 − x0.
#[inline(always)]
pub fn invariants(r: &TriangleRef, e1: [f64; 3], e2: [f64; 3]) -> (f64, f64) {
    let c = right_cauchy_green(r, e1, e2);
    (c[0] + c[2] - 2.0, c[0] * c[2] - c[1] * c[1] - 1.0)
}

#[inline(always)]
fn right_cauchy_green(r: &TriangleRef, e1: [f64; 3], e2: [f64; 3]) -> [f64; 3] {
    let (m00, m01, m11) = (r[0], r[1], r[2]);
    let g11 = dot(e1, e1);
    let g12 = dot(e1, e2);
    let g22 = dot(e2, e2);
    // C = Mᵀ G M with M upper triangular.
    let c00 = m00 * m00 * g11;
    let c01 = m00 * (m01 * g11 + m11 * g12);
    let c11 = m01 * m01 * g11 + 2.0 * m01 * m11 * g12 + m11 * m11 * g22;
    [c00, c01, c11]
}

/// Energy of one triangle and the forces on its vertices 1 and 2 (vertex 0 takes −(f1 + f2)).
#[inline(always)]
pub fn triangle_forces<S: StrainEnergy>(
    law: &S,
    r: &TriangleRef,
    e1: [f64; 3],
    e2: [f64; 3],
) -> (f64, [f64; 3], [f64; 3]) {
    let (w, h00, h01, h11) = triangle_stress(law, r, dot(e1, e1), dot(e1, e2), dot(e2, e2));
    let f1 = [0, 1, 2].map(|k| h00 * e1[k] + h01 * e2[k]);
    let f2 = [0, 1, 2].map(|k| h01 * e1[k] + h11 * e2[k]);
    (w, f1, f2)
}

/// Energy of one triangle and −A0 K (see the module doc) from its metric g11 = e1·e1,
/// g12 = e1·e2, g22 = e2·e2: the forces on vertices 1 and 2 are h00 e1 + h01 e2 and
/// h01 e1 + h11 e2. Returns (A0 w, h00, h01, h11); the force sweep needs only these scalars.
/// Generic over [`Real`] so that four cells' triangles run side by side with the same bits.
#[inline(always)]
pub fn triangle_stress<S: StrainEnergy, R: Real>(
    law: &S,
    r: &TriangleRef,
    g11: R,
    g12: R,
    g22: R,
) -> (R, R, R, R) {
    let c = R::splat;
    let fma = R::fma;
    // Products of reference data alone are formed in f64 (as before the lanes existed).
    let (m00, m01, m11, a0) = (r[0], r[1], r[2], r[3]);
    // C = Mᵀ G M with M upper triangular.
    let c00 = c(m00 * m00) * g11;
    let c01 = c(m00) * fma(c(m01), g11, c(m11) * g12);
    let c11 = fma(
        c(m01 * m01),
        g11,
        fma(c(2.0 * m01 * m11), g12, c(m11 * m11) * g22),
    );
    let i1 = c00 + c11 - c(2.0);
    let i2 = fma(c00, c11, -fma(c01, c01, c(1.0)));
    let (w, w1, w2) = law.density(i1, i2);
    // −A0 S/2 with S = 2 w1 I + 2 w2 adj(C).
    let (w1, w2) = (c(-2.0 * a0) * w1, c(-2.0 * a0) * w2);
    let s00 = fma(w2, c11, w1);
    let s11 = fma(w2, c00, w1);
    let s01 = -w2 * c01;
    // −A0 K = M (−A0 S) Mᵀ (symmetric)
    let (m00, m01, m11) = (c(m00), c(m01), c(m11));
    let q0 = fma(m00, s01, m01 * s11);
    let k00 = fma(fma(m00, s00, m01 * s01), m00, q0 * m01);
    let k01 = q0 * m11;
    let k11 = m11 * s11 * m11;
    (c(a0) * w, k00, k01, k11)
}
