//! Discrete bending energy of the membrane (eq. 6 of the reference paper, each edge once).
//!
//! E_B = √3 κ_B Σ_edges (θ_e − θ_e^eq)², θ_e the signed angle between the outward normals of the
//! two triangles sharing edge e, θ_e^eq the same angle on the reference mesh (so the rest shape
//! carries no bending force). Source: Gompper & Kroll, J. Phys. I France 6 (1996); Krüger et al.
//! (2013) eq. 6, whose (√3/2) κ_B Σ over neighbouring facet pairs counts every edge twice.
//! With θ^eq = 0 a fine sphere mesh gives E_B → 8π κ_B, the Helfrich energy of a sphere.
//!
//! Angle and gradient (the discrete-shells form; Grinspun et al. 2003, Tamstorf & Grinspun 2013).
//! For the edge a → b with e = b − a, the triangle (a, b, c) and the triangle (b, a, d), let
//! N1 = e × (c − a), N2 = (d − a) × e be the (unnormalised, outward) normals. Then
//! θ = atan2((N1 × N2)·ê, N1·N2), positive on a convex ridge, negative in a valley.
//! Rotating triangle 1 about the edge by moving c a distance δ along −n̂1 turns n̂1 by δ/h1
//! (h1 = |N1|/|e| the height of c over the edge) towards increasing θ, so
//! ∂θ/∂c = −N1 |e|/|N1|², ∂θ/∂d = −N2 |e|/|N2|².
//! Moving a or b at fixed c, d turns the triangles about the line through c (resp. d) parallel to
//! the other end: with s1 = (c − a)·e/|e|², s2 = (d − a)·e/|e|² (the feet of c and d on the edge),
//! ∂θ/∂a = −(1 − s1) ∂θ/∂c − (1 − s2) ∂θ/∂d and ∂θ/∂b = −s1 ∂θ/∂c − s2 ∂θ/∂d,
//! which makes the four gradients sum to zero (translation) and their moments vanish (rotation).
//! None of these expressions involves θ itself, so the gradient stays exact near θ = ±π; the
//! energy uses θ − θ^eq wrapped into (−π, π], which moves the atan2 branch cut to where the edge
//! is folded by π away from its rest angle. The force sweeps take θ − θ^eq directly as the angle
//! of (x, y) rotated by −θ^eq ([`angle_diff`]), which is already wrapped and, near rest, a short
//! polynomial.

use super::mesh::{cross, dot, fma, scale, sub};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Parameters of the bending energy.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BendingParams {
    /// Bending modulus κ_B (energy; lattice units, or pN·µm = 1e-18 J in the stretch scene).
    /// Default 0.004 (the paper's soft cell). Resists changes of the dihedral angles.
    pub kappa_b: f64,
    /// Modulus κ_f of the fold barrier (energy; [`fold_barrier`]). Default 0, the paper's law.
    pub fold_barrier: f64,
}

impl Default for BendingParams {
    fn default() -> Self {
        BendingParams {
            kappa_b: 0.004,
            fold_barrier: 0.0,
        }
    }
}

impl BendingParams {
    /// Energy of one edge with angle `theta` and rest angle `theta_eq`.
    #[inline(always)]
    pub fn edge_energy(&self, theta: f64, theta_eq: f64) -> f64 {
        let d = wrap_angle(theta - theta_eq);
        let fold = if self.fold_barrier != 0.0 {
            fold_barrier(self.fold_barrier, theta.cos(), theta.sin()).0
        } else {
            0.0
        };
        3f64.sqrt() * self.kappa_b * d * d + fold
    }
}

/// cos θ below which the fold barrier acts: neighbouring normals more than 90° apart.
pub const FOLD_BARRIER_ONSET: f64 = 0.0;

/// The fold barrier of one edge with cos θ = `c`, sin θ = `s`: (energy, dE/dθ).
///
/// E_f = κ_f (c_f − c)²/(1 + c) for c < c_f = [`FOLD_BARRIER_ONSET`], nothing above. The
/// quadratic bending energy gives a crease a finite cost up to θ = π; this one grows without
/// bound as the facets fold onto each other, and is exactly absent where normals stay within
/// 90° of each other (the paper's law, bit for bit). dE/dθ = κ_f d (2w + d) sin θ / w² with
/// d = c_f − c, w = 1 + c (floored at 1e-12 so that a flat fold gives a large, finite force).
#[inline(always)]
pub fn fold_barrier(kf: f64, c: f64, s: f64) -> (f64, f64) {
    if !(c < FOLD_BARRIER_ONSET) {
        return (0.0, 0.0);
    }
    let d = FOLD_BARRIER_ONSET - c;
    let w = (1.0 + c).max(1e-12);
    let iw = 1.0 / w;
    let e = kf * d * d * iw;
    (e, kf * d * (2.0 * w + d) * iw * iw * s)
}

/// atan2(y, x) in (−π, π], accurate to about one ulp, without the libm call: the hot bending
/// loop evaluates one per edge and glibc's atan2 took half of its time. The reduced argument
/// t = min(|x|,|y|)/max(|x|,|y|) ∈ [0, 1] is mapped to |z| ≤ 0.66 (z = (t − 1)/(t + 1) above
/// 0.66, plus π/4) and atan z is the Cephes rational approximation z + z³ P(z²)/Q(z²)
/// (S. L. Moshier, Cephes Math Library, atan.c; peak relative error 2.2e-16 there).
#[inline(always)]
pub fn atan2(y: f64, x: f64) -> f64 {
    atan2_inv(y, x, 1.0).0
}

/// `atan2(y, x)` and 1/`s` for an `s` > 0 from the one division atan2 needs anyway (the
/// bending sweep wants 1/|e| beside each angle; divisions bound its throughput).
///
/// With z = N/D (N = num, D = den, or N = num − den, D = num + den above 0.66), the Cephes form
/// z + z³ P(z²)/Q(z²) (P of degree 4, Q monic of degree 5) is, multiplied out with u = N²,
/// w = D², N (Q̂ + u P̂)/(D Q̂) for the homogeneous P̂(u, w) = w⁴ P(u/w), Q̂(u, w) = w⁵ Q(u/w):
/// one reciprocal 1/(D Q̂ s) gives it and 1/s. num and den are first scaled by a power of two
/// (exact) that brings den into [1, 2), so Q̂ (of degree 10 in D) neither overflows nor underflows.
#[inline(always)]
pub fn atan2_inv(y: f64, x: f64, s: f64) -> (f64, f64) {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    const MOREBITS: f64 = ATAN_MOREBITS;
    const P: [f64; 5] = ATAN_P;
    const Q: [f64; 5] = ATAN_Q;
    let ax = x.abs();
    let ay = y.abs();
    let swap = ay > ax;
    let num = if swap { ax } else { ay };
    let den = if swap { ay } else { ax };
    // Written as selects, not branches, so that loops over arrays of angles vectorise and the
    // random signs of bending angles cost no mispredictions. atan2(±0, ±0) gives ±0 or ±π.
    let den = if den == 0.0 { 1.0 } else { den };
    // 2^−e for den = m 2^e (m ∈ [1, 2)), from the exponent bits; the clamp keeps it normal.
    let e = (den.to_bits() >> 52).min(2045);
    let sc = f64::from_bits((2046 - e) << 52);
    let (num, den) = (num * sc, den * sc);
    let big = num > 0.66 * den;
    let n = if big { num - den } else { num };
    let d = if big { num + den } else { den };
    let base = if big { FRAC_PI_4 + 0.5 * MOREBITS } else { 0.0 };
    let u = n * n;
    let w = d * d;
    let (w2, w3) = (w * w, w * w * w);
    let w4 = w2 * w2;
    let ph = fma(P[3], w, P[4] * u);
    let ph = fma(ph, u, P[2] * w2);
    let ph = fma(ph, u, P[1] * w3);
    let ph = fma(ph, u, P[0] * w4);
    let qh = fma(Q[4], w, u);
    let qh = fma(qh, u, Q[3] * w2);
    let qh = fma(qh, u, Q[2] * w3);
    let qh = fma(qh, u, Q[1] * w4);
    let qh = fma(qh, u, Q[0] * (w4 * w));
    let dq = d * qh;
    let rs = 1.0 / (dq * s);
    let r = fma(n * fma(u, ph, qh), rs * s, base);
    let r = if swap { FRAC_PI_2 + MOREBITS - r } else { r };
    let r = if x < 0.0 { PI + 2.0 * MOREBITS - r } else { r };
    (r.copysign(y), rs * dq)
}

/// θ − θ^eq in (−π, π] and 1/`s` (`s` > 0) for θ = atan2(y, x), given cos θ^eq and
/// sin θ^eq: (x, y) rotated by −θ^eq is (x', y') with θ − θ^eq = atan2(y', x'), already
/// wrapped. The bending sweep's angles stay near their rest values, so usually |y'| ≤ T x'
/// (T = 0.4, `ANGLE_SMALL_T`) and atan(t), t = y'/x', is the odd polynomial t + t³ p(t²) of
/// `ANGLE_SMALL_C` (a least-squares fit on Chebyshev nodes, relative error ≤ 1.16·2^−53 on
/// |t| ≤ T): a third of the general atan2's work. Otherwise (folded edges, or x' out of the
/// range where 1/(x' s) is safe) the general [`atan2_inv`] of (y', x'); `small_angle` says
/// which.
#[inline(always)]
pub fn angle_diff(y: f64, x: f64, s: f64, cos_eq: f64, sin_eq: f64) -> (f64, f64) {
    let (xr, yr) = rotate(y, x, cos_eq, sin_eq);
    if small_angle(yr, xr, s) {
        small_atan(yr, xr, s)
    } else {
        atan2_inv(yr, xr, s)
    }
}

/// (x', y') = (x, y) rotated by −θ^eq: x' = x cos + y sin, y' = y cos − x sin (each a product
/// and one fused multiply-add, as the vector kernels do it).
#[inline(always)]
pub(crate) fn rotate(y: f64, x: f64, cos_eq: f64, sin_eq: f64) -> (f64, f64) {
    (fma(y, sin_eq, x * cos_eq), fma(-x, sin_eq, y * cos_eq))
}

/// Whether [`angle_diff`] takes the polynomial: |y'| ≤ T x' and x' s within about 2^±900, so
/// that 1/(x' s) is a normal number. A NaN fails the test and goes to the general path.
#[inline(always)]
pub(crate) fn small_angle(yr: f64, xr: f64, s: f64) -> bool {
    let xs = xr * s;
    yr.abs() <= ANGLE_SMALL_T * xr && (ANGLE_XS_RANGE[0]..=ANGLE_XS_RANGE[1]).contains(&xs)
}

/// The polynomial branch of [`angle_diff`]: with r = 1/(x' s), t = y' s r and 1/s = x' r.
#[inline(always)]
pub(crate) fn small_atan(yr: f64, xr: f64, s: f64) -> (f64, f64) {
    let r = 1.0 / (xr * s);
    let t = yr * (s * r);
    let u = t * t;
    let c = ANGLE_SMALL_C;
    let mut p = c[c.len() - 1];
    for &ck in c[..c.len() - 1].iter().rev() {
        p = fma(p, u, ck);
    }
    (fma(t * u, p, t), xr * r)
}

/// Bound T on |y'|/x' of [`angle_diff`]'s polynomial: |θ − θ^eq| ≤ atan 0.4 ≈ 21.8°.
pub(crate) const ANGLE_SMALL_T: f64 = 0.4;
/// Range of x' s in which [`angle_diff`] divides directly.
pub(crate) const ANGLE_XS_RANGE: [f64; 2] = [1.2e-271, 8.4e270];
/// p(u) of atan t = t + t u p(u), u = t², on |t| ≤ 0.4, constant term first: the weighted
/// least-squares fit (weight u/(1 + u/3), about atan's relative error per unit of p's) of
/// (atan t − t)/(t u) at 400 Chebyshev nodes of u ∈ [0, 0.16], in 40-digit arithmetic (mpmath).
/// Evaluated by Horner with fused multiply-adds: relative error at most 1.16·2^−53 at the 6000
/// points checked (uniform and random on |t| ≤ 0.4, and random below 1e-3).
pub(crate) const ANGLE_SMALL_C: [f64; 10] = [
    -0.333_333_333_333_316_2,
    0.199_999_999_994_811_83,
    -0.142_857_142_308_016_85,
    0.111_111_082_201_449_47,
    -0.090_908_212_403_791_77,
    0.076_906_466_923_572_92,
    -0.066_464_071_190_205_61,
    0.057_215_438_043_516_24,
    -0.044_467_686_066_769_07,
    0.022_381_618_046_698_77,
];

/// Cephes' π/2 − fl(π/2), added back to the reduced-argument constants (π/4, π/2, π).
pub(crate) const ATAN_MOREBITS: f64 = 6.123_233_995_736_766e-17;
/// Cephes atan numerator P(z²), constant term first.
pub(crate) const ATAN_P: [f64; 5] = [
    -6.485_021_904_942_025e1,
    -1.228_866_684_490_136e2,
    -7.500_855_792_314_705e1,
    -1.615_753_718_733_365e1,
    -8.750_608_600_031_904e-1,
];
/// Cephes atan denominator Q(z²) (monic, degree 5), constant term first.
pub(crate) const ATAN_Q: [f64; 5] = [
    1.945_506_571_482_614e2,
    4.853_903_996_359_137e2,
    4.328_810_604_912_903e2,
    1.650_270_098_316_988_5e2,
    2.485_846_490_142_306e1,
];

/// Wraps an angle difference into (−π, π].
#[inline(always)]
pub fn wrap_angle(d: f64) -> f64 {
    if d > PI {
        d - 2.0 * PI
    } else if d <= -PI {
        d + 2.0 * PI
    } else {
        d
    }
}

/// Signed dihedral angle θ of the edge a → b between the triangles (a, b, c) and (b, a, d).
#[inline(always)]
pub fn dihedral_angle(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> f64 {
    let e = sub(b, a);
    let n1 = cross(e, sub(c, a));
    let n2 = cross(sub(d, a), e);
    let y = dot(cross(n1, n2), e) / dot(e, e).sqrt();
    y.atan2(dot(n1, n2))
}

/// Signed dihedral angle θ and its gradients with respect to a, b, c, d (see the module doc).
#[inline(always)]
pub fn dihedral_gradient(
    a: [f64; 3],
    b: [f64; 3],
    c: [f64; 3],
    d: [f64; 3],
) -> (f64, [[f64; 3]; 4]) {
    let e = sub(b, a);
    let u = sub(c, a);
    let v = sub(d, a);
    let n1 = cross(e, u);
    let n2 = cross(v, e);
    let l2 = dot(e, e);
    let inv_l = 1.0 / l2.sqrt();
    let l = l2 * inv_l;
    let y = dot(cross(n1, n2), e) * inv_l;
    let theta = y.atan2(dot(n1, n2));
    let gc = scale(n1, -l / dot(n1, n1));
    let gd = scale(n2, -l / dot(n2, n2));
    let inv_l2 = inv_l * inv_l;
    let s1 = dot(u, e) * inv_l2;
    let s2 = dot(v, e) * inv_l2;
    let ga = [
        -(1.0 - s1) * gc[0] - (1.0 - s2) * gd[0],
        -(1.0 - s1) * gc[1] - (1.0 - s2) * gd[1],
        -(1.0 - s1) * gc[2] - (1.0 - s2) * gd[2],
    ];
    let gb = [
        -s1 * gc[0] - s2 * gd[0],
        -s1 * gc[1] - s2 * gd[1],
        -s1 * gc[2] - s2 * gd[2],
    ];
    (theta, [ga, gb, gc, gd])
}
