//! The AVX2 and AVX-512 kernels of the normal and bending sweeps (x86_64 only).

use super::*;

/// Whether the CPU has the target features of the AVX-512 kernels (the check is cached by std).
#[cfg(target_arch = "x86_64")]
pub(super) fn has_avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
}

/// Whether the CPU has the target features of the AVX2 kernels (the check is cached by std),
/// in a build whose portable loops use fused multiply-adds too (`mesh::fma`): only then do
/// both give the same bits.
#[cfg(target_arch = "x86_64")]
pub(super) fn has_avx2() -> bool {
    cfg!(target_feature = "fma")
        && std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
}

/// The x, y and z lanes of four padded vectors (a 4 × 3 transpose in registers).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(super) fn transpose4(p: [std::arch::x86_64::__m256d; 4]) -> [std::arch::x86_64::__m256d; 3] {
    use std::arch::x86_64::*;
    let t0 = _mm256_unpacklo_pd(p[0], p[1]); // x0 x1 z0 z1
    let t1 = _mm256_unpackhi_pd(p[0], p[1]); // y0 y1 w0 w1
    let t2 = _mm256_unpacklo_pd(p[2], p[3]); // x2 x3 z2 z3
    let t3 = _mm256_unpackhi_pd(p[2], p[3]); // y2 y3 w2 w3
    [
        _mm256_permute2f128_pd::<0x20>(t0, t2),
        _mm256_permute2f128_pd::<0x20>(t1, t3),
        _mm256_permute2f128_pd::<0x31>(t0, t2),
    ]
}

/// The inverse of [`transpose4`]: four padded vectors (w = 0) from x, y and z lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(super) fn untranspose4(v: [std::arch::x86_64::__m256d; 3]) -> [std::arch::x86_64::__m256d; 4] {
    use std::arch::x86_64::*;
    let zero = _mm256_setzero_pd();
    let u0 = _mm256_unpacklo_pd(v[0], v[1]); // x0 y0 x2 y2
    let u1 = _mm256_unpackhi_pd(v[0], v[1]); // x1 y1 x3 y3
    let u2 = _mm256_unpacklo_pd(v[2], zero); // z0 0 z2 0
    let u3 = _mm256_unpackhi_pd(v[2], zero); // z1 0 z3 0
    [
        _mm256_permute2f128_pd::<0x20>(u0, u2),
        _mm256_permute2f128_pd::<0x20>(u1, u3),
        _mm256_permute2f128_pd::<0x31>(u0, u2),
        _mm256_permute2f128_pd::<0x31>(u1, u3),
    ]
}

/// u·v and u × v of lane vectors, with the fused multiply-adds of `dot_f` and `cross_f` (the
/// same bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(super) fn dot4(
    u: &[std::arch::x86_64::__m256d; 3],
    v: &[std::arch::x86_64::__m256d; 3],
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    _mm256_fmadd_pd(
        u[0],
        v[0],
        _mm256_fmadd_pd(u[1], v[1], _mm256_mul_pd(u[2], v[2])),
    )
}

/// See [`dot4`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(super) fn cross4(
    a: &[std::arch::x86_64::__m256d; 3],
    b: &[std::arch::x86_64::__m256d; 3],
) -> [std::arch::x86_64::__m256d; 3] {
    use std::arch::x86_64::*;
    [
        _mm256_fmsub_pd(a[1], b[2], _mm256_mul_pd(a[2], b[1])),
        _mm256_fmsub_pd(a[2], b[0], _mm256_mul_pd(a[0], b[2])),
        _mm256_fmsub_pd(a[0], b[1], _mm256_mul_pd(a[1], b[0])),
    ]
}

/// `bending::atan2_inv` on four lanes, operation for operation (selects as blends, IEEE
/// division): the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(super) fn atan2_inv4(
    y: std::arch::x86_64::__m256d,
    x: std::arch::x86_64::__m256d,
    s: std::arch::x86_64::__m256d,
) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d) {
    use std::arch::x86_64::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    const MOREBITS: f64 = ATAN_MOREBITS;
    let c = |v: f64| _mm256_set1_pd(v);
    let [p0, p1, p2, p3, p4] = ATAN_P.map(c);
    let [q0, q1, q2, q3, q4] = ATAN_Q.map(c);
    let sign = c(-0.0);
    let ax = _mm256_andnot_pd(sign, x);
    let ay = _mm256_andnot_pd(sign, y);
    let swap = _mm256_cmp_pd::<_CMP_GT_OQ>(ay, ax);
    let num = _mm256_blendv_pd(ay, ax, swap);
    let den = _mm256_blendv_pd(ax, ay, swap);
    let den = _mm256_blendv_pd(den, c(1.0), _mm256_cmp_pd::<_CMP_EQ_OQ>(den, c(0.0)));
    // 2^−e for den = m 2^e from the exponent bits (den ≥ 0), the exponent clamped to 2045.
    let e = _mm256_srli_epi64::<52>(_mm256_castpd_si256(den));
    let emax = _mm256_set1_epi64x(2045);
    let e = _mm256_blendv_epi8(e, emax, _mm256_cmpgt_epi64(e, emax));
    let sc = _mm256_castsi256_pd(_mm256_slli_epi64::<52>(_mm256_sub_epi64(
        _mm256_set1_epi64x(2046),
        e,
    )));
    let (num, den) = (_mm256_mul_pd(num, sc), _mm256_mul_pd(den, sc));
    let big = _mm256_cmp_pd::<_CMP_GT_OQ>(num, _mm256_mul_pd(c(0.66), den));
    let n = _mm256_blendv_pd(num, _mm256_sub_pd(num, den), big);
    let d = _mm256_blendv_pd(den, _mm256_add_pd(num, den), big);
    let base = _mm256_and_pd(big, c(FRAC_PI_4 + 0.5 * MOREBITS));
    let u = _mm256_mul_pd(n, n);
    let w = _mm256_mul_pd(d, d);
    let w2 = _mm256_mul_pd(w, w);
    let w3 = _mm256_mul_pd(w2, w);
    let w4 = _mm256_mul_pd(w2, w2);
    let ph = _mm256_fmadd_pd(p3, w, _mm256_mul_pd(p4, u));
    let ph = _mm256_fmadd_pd(ph, u, _mm256_mul_pd(p2, w2));
    let ph = _mm256_fmadd_pd(ph, u, _mm256_mul_pd(p1, w3));
    let ph = _mm256_fmadd_pd(ph, u, _mm256_mul_pd(p0, w4));
    let qh = _mm256_fmadd_pd(q4, w, u);
    let qh = _mm256_fmadd_pd(qh, u, _mm256_mul_pd(q3, w2));
    let qh = _mm256_fmadd_pd(qh, u, _mm256_mul_pd(q2, w3));
    let qh = _mm256_fmadd_pd(qh, u, _mm256_mul_pd(q1, w4));
    let qh = _mm256_fmadd_pd(qh, u, _mm256_mul_pd(q0, _mm256_mul_pd(w4, w)));
    let dq = _mm256_mul_pd(d, qh);
    let rs = _mm256_div_pd(c(1.0), _mm256_mul_pd(dq, s));
    let r = _mm256_fmadd_pd(
        _mm256_mul_pd(n, _mm256_fmadd_pd(u, ph, qh)),
        _mm256_mul_pd(rs, s),
        base,
    );
    let r = _mm256_blendv_pd(r, _mm256_sub_pd(c(FRAC_PI_2 + MOREBITS), r), swap);
    let neg = _mm256_cmp_pd::<_CMP_LT_OQ>(x, c(0.0));
    let r = _mm256_blendv_pd(r, _mm256_sub_pd(c(PI + 2.0 * MOREBITS), r), neg);
    let th = _mm256_or_pd(_mm256_andnot_pd(sign, r), _mm256_and_pd(sign, y));
    (th, _mm256_mul_pd(rs, dq))
}

/// `bending::angle_diff` on four lanes, operation for operation: the same bits. The
/// polynomial when every lane is in its range, the general `atan2_inv4` when none is, and
/// both, blended lane by lane, for a mixed vector.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(super) fn angle_diff4(
    y: std::arch::x86_64::__m256d,
    x: std::arch::x86_64::__m256d,
    s: std::arch::x86_64::__m256d,
    cos_eq: std::arch::x86_64::__m256d,
    sin_eq: std::arch::x86_64::__m256d,
) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d) {
    use std::arch::x86_64::*;
    let c = |v: f64| _mm256_set1_pd(v);
    let xr = _mm256_fmadd_pd(y, sin_eq, _mm256_mul_pd(x, cos_eq));
    let yr = _mm256_fnmadd_pd(x, sin_eq, _mm256_mul_pd(y, cos_eq));
    let xs = _mm256_mul_pd(xr, s);
    let ay = _mm256_andnot_pd(c(-0.0), yr);
    let ok = _mm256_and_pd(
        _mm256_cmp_pd::<_CMP_LE_OQ>(ay, _mm256_mul_pd(c(ANGLE_SMALL_T), xr)),
        _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GE_OQ>(xs, c(ANGLE_XS_RANGE[0])),
            _mm256_cmp_pd::<_CMP_LE_OQ>(xs, c(ANGLE_XS_RANGE[1])),
        ),
    );
    let mask = _mm256_movemask_pd(ok);
    if mask == 0 {
        return atan2_inv4(yr, xr, s);
    }
    let r = _mm256_div_pd(c(1.0), xs);
    let t = _mm256_mul_pd(yr, _mm256_mul_pd(s, r));
    let u = _mm256_mul_pd(t, t);
    let k = ANGLE_SMALL_C;
    let mut p = c(k[k.len() - 1]);
    for &ck in k[..k.len() - 1].iter().rev() {
        p = _mm256_fmadd_pd(p, u, c(ck));
    }
    let small = (
        _mm256_fmadd_pd(_mm256_mul_pd(t, u), p, t),
        _mm256_mul_pd(xr, r),
    );
    if mask == 0xf {
        return small;
    }
    let (d, il) = atan2_inv4(yr, xr, s);
    (
        _mm256_blendv_pd(d, small.0, ok),
        _mm256_blendv_pd(il, small.1, ok),
    )
}

/// The normal sweep (see `CellModel::normal_sweep_with`) over the first ⌊nt/8⌋·8 triangles,
/// four per step with AVX2: each corner's four padded positions transposed in registers, the
/// normals transposed back into their padded slots, the area and volume sums kept in two
/// registers of four lanes (triangle j in lane j mod 8, as the portable loop's sums). Operation
/// for operation the portable loop, so every cached value and sum has the same bits. Returns
/// the eight lane sums of |N| and of (x_0 − x_ref)·N, and the number of triangles done.
///
/// # Safety
/// The CPU must support AVX2 and FMA. Every vertex index is clamped to `x` before a load; all
/// other reads and writes go to indices below the shortest length of their arrays.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn normal_avx2(
    x: &[Acc],
    tri_v: &[Vec<u32>; 3],
    s: &mut Scratch,
) -> ([f64; LANES], [f64; LANES], usize) {
    use std::arch::x86_64::*;
    let Scratch {
        metric, nrm, rn, ..
    } = s;
    let nt = tri_v
        .iter()
        .map(|v| v.len())
        .chain(metric.iter().map(|v| v.len()))
        .chain([nrm.len(), rn.len()])
        .min()
        .unwrap_or(0);
    let n8 = nt / 8 * 8;
    if n8 == 0 || x.is_empty() {
        return ([0.0; LANES], [0.0; LANES], 0);
    }
    let last = x.len() - 1;
    let xp = x.as_ptr() as *const f64;
    let np = nrm.as_mut_ptr() as *mut f64;
    let ld =
        |v: &[u32], j: usize| _mm256_loadu_pd(xp.add(4 * (*v.get_unchecked(j) as usize).min(last)));
    let corner =
        |v: &[u32], j: usize| transpose4([ld(v, j), ld(v, j + 1), ld(v, j + 2), ld(v, j + 3)]);
    let sub = |a: &[__m256d; 3], b: &[__m256d; 3]| [0, 1, 2].map(|k| _mm256_sub_pd(a[k], b[k]));
    let xr = [0, 1, 2].map(|k| _mm256_set1_pd(x[0].0[k]));
    let [g11, g12, g22] = metric;
    let mut acc_a = [_mm256_setzero_pd(); 2];
    let mut acc_v = [_mm256_setzero_pd(); 2];
    for j in (0..n8).step_by(4) {
        let h = (j / 4) % 2;
        let x0 = corner(&tri_v[0], j);
        let x1 = corner(&tri_v[1], j);
        let x2 = corner(&tri_v[2], j);
        let a = sub(&x1, &x0);
        let c = sub(&x2, &x0);
        _mm256_storeu_pd(g11.as_mut_ptr().add(j), dot4(&a, &a));
        _mm256_storeu_pd(g12.as_mut_ptr().add(j), dot4(&a, &c));
        _mm256_storeu_pd(g22.as_mut_ptr().add(j), dot4(&c, &c));
        let nv = cross4(&a, &c);
        let n2 = dot4(&nv, &nv);
        let r = _mm256_div_pd(_mm256_set1_pd(1.0), _mm256_sqrt_pd(n2));
        _mm256_storeu_pd(rn.as_mut_ptr().add(j), r);
        acc_a[h] = _mm256_add_pd(acc_a[h], _mm256_mul_pd(n2, r));
        acc_v[h] = _mm256_add_pd(acc_v[h], dot4(&sub(&x0, &xr), &nv));
        for (k, p) in untranspose4(nv).into_iter().enumerate() {
            _mm256_storeu_pd(np.add(4 * (j + k)), p);
        }
    }
    let mut a = [0.0; LANES];
    let mut v = [0.0; LANES];
    for h in 0..2 {
        _mm256_storeu_pd(a.as_mut_ptr().add(4 * h), acc_a[h]);
        _mm256_storeu_pd(v.as_mut_ptr().add(4 * h), acc_v[h]);
    }
    (a, v, n8)
}

/// The portable bending loop (see `CellModel::bending_portable`) over the first ⌊len/8⌋·8 of
/// the edge `slots`, four per step with AVX2: the edge vectors and both normals transposed in
/// registers, `angle_diff4`, the energies added into `acc` (slot `slots.start` + i in lane
/// i mod 8, as the portable loop). Operation for operation the portable loop: the same bits.
/// Returns the number of slots done.
///
/// # Safety
/// The CPU must support AVX2 and FMA. Vertex and triangle indices are clamped to `x` and `nrm`
/// before a load; all other reads and writes go to indices below the shortest length of their
/// arrays.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn bending_avx2(
    x: &[Acc],
    nrm: &[Acc],
    edge_v: &[Vec<u32>; 4],
    [cos_eq, sin_eq]: [&[f64]; 2],
    q: &mut [f64],
    slots: std::ops::Range<usize>,
    kb: f64,
    acc: &mut [f64; LANES],
) -> usize {
    use std::arch::x86_64::*;
    let end = edge_v
        .iter()
        .map(|v| v.len())
        .chain([slots.end, cos_eq.len(), sin_eq.len(), q.len()])
        .min()
        .unwrap_or(0);
    let n8 = end.saturating_sub(slots.start) / 8 * 8;
    if n8 == 0 || x.is_empty() || nrm.is_empty() {
        return 0;
    }
    let (lastv, lastt) = (x.len() - 1, nrm.len() - 1);
    let (xp, np) = (x.as_ptr() as *const f64, nrm.as_ptr() as *const f64);
    let ld = |p: *const f64, v: &[u32], j: usize, last: usize| {
        _mm256_loadu_pd(p.add(4 * (*v.get_unchecked(j) as usize).min(last)))
    };
    let c = |v: f64| _mm256_set1_pd(v);
    let [va, vb, ta, tb] = edge_v;
    let mut en = [
        _mm256_loadu_pd(acc.as_ptr()),
        _mm256_loadu_pd(acc.as_ptr().add(4)),
    ];
    for j in (slots.start..slots.start + n8).step_by(4) {
        let h = ((j - slots.start) / 4) % 2;
        let ev = |l: usize| _mm256_sub_pd(ld(xp, vb, j + l, lastv), ld(xp, va, j + l, lastv));
        let e = transpose4([ev(0), ev(1), ev(2), ev(3)]);
        let nt = |t: &[u32]| {
            transpose4([
                ld(np, t, j, lastt),
                ld(np, t, j + 1, lastt),
                ld(np, t, j + 2, lastt),
                ld(np, t, j + 3, lastt),
            ])
        };
        let (a, b) = (nt(ta), nt(tb));
        // θ = atan2((N1 × N2)·e, |e| N1·N2), with 1/|e| from atan2's reciprocal.
        let l = _mm256_sqrt_pd(dot4(&e, &e));
        let (d, il) = angle_diff4(
            dot4(&cross4(&a, &b), &e),
            _mm256_mul_pd(dot4(&a, &b), l),
            l,
            _mm256_loadu_pd(cos_eq.as_ptr().add(j)),
            _mm256_loadu_pd(sin_eq.as_ptr().add(j)),
        );
        let kd = _mm256_mul_pd(c(kb), d);
        en[h] = _mm256_add_pd(en[h], _mm256_mul_pd(kd, d));
        let qv = _mm256_mul_pd(_mm256_mul_pd(c(2.0), kd), il);
        _mm256_storeu_pd(q.as_mut_ptr().add(j), qv);
    }
    _mm256_storeu_pd(acc.as_mut_ptr(), en[0]);
    _mm256_storeu_pd(acc.as_mut_ptr().add(4), en[1]);
    n8
}

/// The normal sweep (see `CellModel::normal_sweep_with`) over the first ⌊nt/8⌋·8 triangles,
/// eight per step with AVX-512: vertex gathers into registers, 1/|N| from the 14-bit estimate
/// refined by two Newton steps instead of a square root and a division, the normals transposed
/// into their padded slots, and the area and volume sums kept in registers. Returns the eight
/// lane sums of |N| and of (x_0 − x_ref)·N, and the number of triangles done.
///
/// # Safety
/// The CPU must support AVX-512F, AVX2 and FMA. Every vertex index is clamped to `x` before a
/// gather (as the portable loop's `min`); all other reads and writes go to indices below the
/// shortest length of their arrays.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
pub(super) unsafe fn normal_avx512(
    x: &[Acc],
    tri_v: &[Vec<u32>; 3],
    s: &mut Scratch,
) -> ([f64; LANES], [f64; LANES], usize) {
    use std::arch::x86_64::*;
    let Scratch {
        metric, nrm, rn, ..
    } = s;
    let nt = tri_v
        .iter()
        .map(|v| v.len())
        .chain(metric.iter().map(|v| v.len()))
        .chain([nrm.len(), rn.len()])
        .min()
        .unwrap_or(0);
    let n8 = nt / 8 * 8;
    if n8 == 0 || x.is_empty() {
        return ([0.0; LANES], [0.0; LANES], 0);
    }
    let c = |v: f64| _mm512_set1_pd(v);
    let xp = x.as_ptr() as *const f64;
    let np = nrm.as_mut_ptr() as *mut f64;
    let vmax = _mm256_set1_epi32((x.len() - 1).min(i32::MAX as usize / 4) as i32);
    let ld = |v: &[u32], j: usize| {
        // Clamped, then ×4: the index of the first f64 of an `Acc`.
        _mm256_slli_epi32::<2>(_mm256_min_epu32(
            _mm256_loadu_si256(v.as_ptr().add(j) as *const __m256i),
            vmax,
        ))
    };
    let gather3 = |i: __m256i| {
        [
            _mm512_i32gather_pd::<8>(i, xp),
            _mm512_i32gather_pd::<8>(i, xp.add(1)),
            _mm512_i32gather_pd::<8>(i, xp.add(2)),
        ]
    };
    let dot = |u: &[__m512d; 3], v: &[__m512d; 3]| {
        _mm512_fmadd_pd(
            u[0],
            v[0],
            _mm512_fmadd_pd(u[1], v[1], _mm512_mul_pd(u[2], v[2])),
        )
    };
    let cross = |a: &[__m512d; 3], b: &[__m512d; 3]| {
        [
            _mm512_fmsub_pd(a[1], b[2], _mm512_mul_pd(a[2], b[1])),
            _mm512_fmsub_pd(a[2], b[0], _mm512_mul_pd(a[0], b[2])),
            _mm512_fmsub_pd(a[0], b[1], _mm512_mul_pd(a[1], b[0])),
        ]
    };
    let sub = |a: &[__m512d; 3], b: &[__m512d; 3]| [0, 1, 2].map(|k| _mm512_sub_pd(a[k], b[k]));
    let xr = [c(x[0].0[0]), c(x[0].0[1]), c(x[0].0[2])];
    // Transpose of the normals into padded rows: [x0 y0 x1 y1 ..] from x, y; [z0 0 z1 0 ..]
    // from z; then two padded rows per register.
    let ixy = |h: i64| _mm512_setr_epi64(h, 8 + h, h + 1, 9 + h, h + 2, 10 + h, h + 3, 11 + h);
    let (ixy_lo, ixy_hi) = (ixy(0), ixy(4));
    let iz = |h: i64| _mm512_setr_epi64(h, 0, h + 1, 0, h + 2, 0, h + 3, 0);
    let (iz_lo, iz_hi) = (iz(0), iz(4));
    let irow = |h: i64| _mm512_setr_epi64(h, h + 1, 8 + h, 9 + h, h + 2, h + 3, 10 + h, 11 + h);
    let (irow_lo, irow_hi) = (irow(0), irow(4));
    let [g11, g12, g22] = metric;
    let mut acc_a = _mm512_setzero_pd();
    let mut acc_v = _mm512_setzero_pd();
    let mut j = 0;
    while j < n8 {
        let x0 = gather3(ld(&tri_v[0], j));
        let x1 = gather3(ld(&tri_v[1], j));
        let x2 = gather3(ld(&tri_v[2], j));
        let a = sub(&x1, &x0);
        let b = sub(&x2, &x0);
        let (d11, d22) = (dot(&a, &a), dot(&b, &b));
        _mm512_storeu_pd(g11.as_mut_ptr().add(j), d11);
        let d12 = dot(&a, &b);
        _mm512_storeu_pd(g12.as_mut_ptr().add(j), d12);
        _mm512_storeu_pd(g22.as_mut_ptr().add(j), d22);
        let nv = cross(&a, &b);
        let n2 = dot(&nv, &nv);
        // 1/|N| by two Newton steps from the estimate: r ← r (3/2 − (n2/2) r²).
        let h = _mm512_mul_pd(c(0.5), n2);
        let mut r = _mm512_rsqrt14_pd(n2);
        for _ in 0..2 {
            r = _mm512_mul_pd(r, _mm512_fnmadd_pd(h, _mm512_mul_pd(r, r), c(1.5)));
        }
        _mm512_storeu_pd(rn.as_mut_ptr().add(j), r);
        acc_a = _mm512_fmadd_pd(n2, r, acc_a);
        let y0 = sub(&x0, &xr);
        acc_v = _mm512_add_pd(acc_v, dot(&y0, &nv));
        let base = np.add(4 * j);
        for (h, (ixy, iz)) in [(ixy_lo, iz_lo), (ixy_hi, iz_hi)].into_iter().enumerate() {
            let xy = _mm512_permutex2var_pd(nv[0], ixy, nv[1]);
            let z0 = _mm512_maskz_permutexvar_pd(0x55, iz, nv[2]);
            let rows = [
                _mm512_permutex2var_pd(xy, irow_lo, z0),
                _mm512_permutex2var_pd(xy, irow_hi, z0),
            ];
            for (k, r) in rows.into_iter().enumerate() {
                _mm512_storeu_pd(base.add(16 * h + 8 * k), r);
            }
        }
        j += 8;
    }
    let mut a = [0.0; LANES];
    let mut v = [0.0; LANES];
    _mm512_storeu_pd(a.as_mut_ptr(), acc_a);
    _mm512_storeu_pd(v.as_mut_ptr(), acc_v);
    (a, v, n8)
}
