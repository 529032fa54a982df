//! The collision of one node and the vectorised chunk of `LANES` nodes along x.

use super::*;

/// Software prefetch distance in cache lines (0 = off).
pub(super) const PF: usize = 16;

/// Relaxation coefficients for one step.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Coefs {
    /// ω+ = 1/τ+ (even part; BGK: 1/τ).
    pub om_p: f64,
    /// ω− = 1/τ− (odd part; BGK: equal to `om_p`).
    pub om_m: f64,
    /// Guo factor of the even source part, 1 − ω+/2.
    pub src_p: f64,
    /// Guo factor of the odd source part, 1 − ω−/2.
    pub src_m: f64,
}

/// `L` f64 lanes with element-wise arithmetic: written as small fixed-length loops, which the
/// compiler turns into vector instructions; `V<1>` is plain scalar code. Every lane performs
/// exactly the same IEEE operations in the same order, so results do not depend on `L`.
#[derive(Clone, Copy)]
#[repr(transparent)]
pub(crate) struct V<const L: usize>(pub(super) [f64; L]);

impl<const L: usize> V<L> {
    #[inline(always)]
    pub(super) fn splat(x: f64) -> Self {
        V([x; L])
    }

    /// Lane-wise fused `self * b + c`.
    #[inline(always)]
    pub(super) fn fma(self, b: V<L>, c: V<L>) -> V<L> {
        let mut r = self.0;
        for ((a, b), c) in r.iter_mut().zip(b.0).zip(c.0) {
            *a = a.mul_add(b, c);
        }
        V(r)
    }

    /// Lane-wise fused `self * b + c` with a scalar factor.
    #[inline(always)]
    pub(super) fn fmas(self, b: f64, c: V<L>) -> V<L> {
        let mut r = self.0;
        for (a, c) in r.iter_mut().zip(c.0) {
            *a = a.mul_add(b, c);
        }
        V(r)
    }
}

macro_rules! vop {
    ($tr:ident, $m:ident, $op:tt) => {
        impl<const L: usize> std::ops::$tr for V<L> {
            type Output = V<L>;
            #[inline(always)]
            fn $m(self, o: V<L>) -> V<L> {
                let mut r = self.0;
                for (a, b) in r.iter_mut().zip(o.0) {
                    *a $op b;
                }
                V(r)
            }
        }
        impl<const L: usize> std::ops::$tr<f64> for V<L> {
            type Output = V<L>;
            #[inline(always)]
            fn $m(self, o: f64) -> V<L> {
                let mut r = self.0;
                for a in r.iter_mut() {
                    *a $op o;
                }
                V(r)
            }
        }
    };
}
vop!(Add, add, +=);
vop!(Sub, sub, -=);
vop!(Mul, mul, *=);
vop!(Div, div, /=);

impl<const L: usize> std::ops::Neg for V<L> {
    type Output = V<L>;
    #[inline(always)]
    fn neg(self) -> V<L> {
        let mut r = self.0;
        for v in r.iter_mut() {
            *v = -*v;
        }
        V(r)
    }
}

/// The 19 populations of `L` nodes, collided in place: BGK or TRT, with or without the Guo
/// source. Pure arithmetic on registers (no memory aliasing).
#[inline(always)]
pub(super) fn collide_cell<const L: usize, const FORCE: bool, const TRT: bool>(
    f: &mut [V<L>; 19],
    fx: V<L>,
    fy: V<L>,
    fz: V<L>,
    k: &Coefs,
) {
    let rho = f[0]
        + f[1]
        + f[2]
        + f[3]
        + f[4]
        + f[5]
        + f[6]
        + f[7]
        + f[8]
        + f[9]
        + f[10]
        + f[11]
        + f[12]
        + f[13]
        + f[14]
        + f[15]
        + f[16]
        + f[17]
        + f[18];
    let jx = (f[1] - f[2]) + (f[7] - f[8]) + (f[9] - f[10]) + (f[11] - f[12]) + (f[13] - f[14]);
    let jy = (f[3] - f[4]) + (f[7] - f[8]) - (f[9] - f[10]) + (f[15] - f[16]) + (f[17] - f[18]);
    let jz = (f[5] - f[6]) + (f[11] - f[12]) - (f[13] - f[14]) + (f[15] - f[16]) - (f[17] - f[18]);
    let inv = V::splat(1.0) / rho;
    let (ux, uy, uz) = if FORCE {
        (
            fx.fmas(0.5, jx) * inv,
            fy.fmas(0.5, jy) * inv,
            fz.fmas(0.5, jz) * inv,
        )
    } else {
        (jx * inv, jy * inv, jz * inv)
    };
    // Equilibrium f_eq = w ρ [base + ½ (3 c·u)² ± 3 c·u] with base = 1 − 1.5 u².
    let usq = ux * ux + uy * uy + uz * uz;
    let base = usq.fmas(-1.5, V::splat(1.0));
    let (u3x, u3y, u3z) = (ux * 3.0, uy * 3.0, uz * 3.0);
    // Guo source: with F3 = 3F, the even part is w (3c·u · c·F3 − u·F3) and the odd part w c·F3.
    let (f3x, f3y, f3z) = (fx * 3.0, fy * 3.0, fz * 3.0);
    let uf3 = if FORCE {
        ux * f3x + uy * f3y + uz * f3z
    } else {
        V::splat(0.0)
    };
    let (om_p, om_m) = (k.om_p, k.om_m);
    // ω+ ρ w for the three weight classes (ω− ρ w for TRT's odd part)
    let rp = [
        rho * (om_p * W[0]),
        rho * (om_p * W[1]),
        rho * (om_p * W[7]),
    ];
    let rm = [rho * (om_m * W[1]), rho * (om_m * W[7])];
    let keep = 1.0 - om_p;
    {
        let mut v = f[0].fmas(keep, rp[0] * base);
        if FORCE {
            v = uf3.fmas(-(k.src_p * W[0]), v);
        }
        f[0] = v;
    }
    macro_rules! pair {
        ($a:expr, $b:expr, $g:expr, $c3:expr, $cf3:expr) => {{
            let c3: V<L> = $c3;
            let e = rp[$g] * (c3 * 0.5).fma(c3, base); // ω+ × even equilibrium
            let (mut na, mut nb);
            if TRT {
                let o = rm[$g - 1] * c3; // ω− × odd equilibrium
                let np = (f[$a] + f[$b]).fmas(-0.5 * om_p, e);
                let nm = (f[$a] - f[$b]).fmas(-0.5 * om_m, o);
                na = f[$a] + np + nm;
                nb = f[$b] + np - nm;
            } else {
                let o = rp[$g] * c3;
                na = f[$a].fmas(keep, e + o);
                nb = f[$b].fmas(keep, e - o);
            }
            if FORCE {
                let w = [W[0], W[1], W[7]][$g];
                let cf3: V<L> = $cf3;
                let sp = c3.fma(cf3, -uf3) * (k.src_p * w);
                let sm = cf3 * (k.src_m * w);
                na = na + (sp + sm);
                nb = nb + (sp - sm);
            }
            f[$a] = na;
            f[$b] = nb;
        }};
    }
    pair!(1, 2, 1, u3x, f3x);
    pair!(3, 4, 1, u3y, f3y);
    pair!(5, 6, 1, u3z, f3z);
    pair!(7, 8, 2, u3x + u3y, f3x + f3y);
    pair!(9, 10, 2, u3x - u3y, f3x - f3y);
    pair!(11, 12, 2, u3x + u3z, f3x + f3z);
    pair!(13, 14, 2, u3x - u3z, f3x - f3z);
    pair!(15, 16, 2, u3y + u3z, f3y + f3z);
    pair!(17, 18, 2, u3y - u3z, f3y - f3z);
}

/// Load `L` consecutive nodes from each of 19 source pointers, collide, store to 19 destination
/// pointers. Safety: the pointers must be valid for `L` elements, and the 38 ranges must belong
/// to these `L` nodes only (true by construction of the AA pattern).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn chunk<
    T: Real,
    const L: usize,
    const FORCE: bool,
    const FIELD: bool,
    const TRT: bool,
>(
    src: &[*const T; 19],
    dst: &[*mut T; 19],
    field: [*const f64; 3],
    body: [f64; 3],
    k: &Coefs,
) {
    let mut f = [V::<L>::splat(0.0); 19];
    #[cfg(target_arch = "x86_64")]
    if PF > 0 && L >= 8 {
        for p in &src[1..] {
            // SAFETY: prefetch is a hint; it never faults, even past the allocation.
            unsafe {
                std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                    p.wrapping_add(PF * 64 / std::mem::size_of::<T>()) as *const i8,
                );
            }
        }
    }
    for q in 0..19 {
        let p = src[q];
        let mut v = V(std::array::from_fn(|l| (*p.add(l)).get()));
        if T::SHIFT {
            v = v + W[q];
        }
        f[q] = v;
    }
    let (mut fx, mut fy, mut fz) = (V::splat(body[0]), V::splat(body[1]), V::splat(body[2]));
    #[cfg(target_arch = "x86_64")]
    if FORCE && FIELD && PF > 0 && L >= 8 {
        for p in field {
            // SAFETY: a prefetch hint never faults.
            unsafe {
                std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                    p.wrapping_add(PF * 8) as *const i8,
                );
            }
        }
    }
    if FORCE && FIELD {
        fx = fx + V(std::array::from_fn(|l| *field[0].add(l)));
        fy = fy + V(std::array::from_fn(|l| *field[1].add(l)));
        fz = fz + V(std::array::from_fn(|l| *field[2].add(l)));
    }
    collide_cell::<L, FORCE, TRT>(&mut f, fx, fy, fz, k);
    for q in 0..19 {
        let mut v = f[q];
        if T::SHIFT {
            v = v - W[q];
        }
        let p = dst[q];
        for l in 0..L {
            *p.add(l) = T::put(v.0[l]);
        }
    }
}
