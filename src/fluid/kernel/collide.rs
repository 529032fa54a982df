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

/// The collision of `L` nodes, BGK or TRT, with or without the Guo source: `load(q)` gives
/// `f_q` and `store(q, v)` takes `f*_q`. The moments come from a first pass of loads; then each
/// opposite pair (a, b) is loaded again and stored, both loads before either store, so `store(a)`
/// may overwrite what `load(b)` read (as it does in the AA pattern). Loading twice from L1 costs
/// less than keeping 19 vectors live through the collision, which spills registers.
#[inline(always)]
pub(super) fn collide_cell<const L: usize, const FORCE: bool, const TRT: bool>(
    load: impl Fn(usize) -> V<L>,
    mut store: impl FnMut(usize, V<L>),
    fx: V<L>,
    fy: V<L>,
    fz: V<L>,
    k: &Coefs,
) {
    // Sums as a balanced tree: a chain of 18 dependent additions would bound the sweep.
    let s = |a: usize| load(a) + load(a + 1);
    let d = |a: usize| load(a) - load(a + 1);
    let rho =
        ((load(0) + s(1)) + (s(3) + s(5))) + (((s(7) + s(9)) + (s(11) + s(13))) + (s(15) + s(17)));
    let jx = ((d(1) + d(7)) + (d(9) + d(11))) + d(13);
    let jy = ((d(3) + d(7)) - (d(9) - d(15))) + d(17);
    let jz = ((d(5) + d(11)) - (d(13) - d(15))) - d(17);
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
    // TRT's weights of f_a and its opposite f_b (1 − ω and 0 when ω− = ω+: BGK's bits)
    let (a1, a2) = (1.0 - 0.5 * (om_p + om_m), 0.5 * (om_m - om_p));
    {
        let mut v = load(0).fmas(keep, rp[0] * base);
        if FORCE {
            v = uf3.fmas(-(k.src_p * W[0]), v);
        }
        store(0, v);
    }
    macro_rules! pair {
        ($a:expr, $b:expr, $g:expr, $c3:expr, $cf3:expr) => {{
            let c3: V<L> = $c3;
            let e = rp[$g] * (c3 * 0.5).fma(c3, base); // ω+ × even equilibrium
            let (fa, fb) = (load($a), load($b));
            let (mut na, mut nb);
            if TRT {
                // f*_a = f_a − ω+ (f+ − e+) − ω− (f− − e−) = a1 f_a + a2 f_b + ω+ e+ + ω− e−
                let o = rm[$g - 1] * c3; // ω− × odd equilibrium
                na = fa.fmas(a1, fb.fmas(a2, e + o));
                nb = fb.fmas(a1, fa.fmas(a2, e - o));
            } else {
                let o = rp[$g] * c3;
                na = fa.fmas(keep, e + o);
                nb = fb.fmas(keep, e - o);
            }
            if FORCE {
                let w = [W[0], W[1], W[7]][$g];
                let cf3: V<L> = $cf3;
                let sp = c3.fma(cf3, -uf3) * (k.src_p * w);
                let sm = cf3 * (k.src_m * w);
                na = na + (sp + sm);
                nb = nb + (sp - sm);
            }
            store($a, na);
            store($b, nb);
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

/// Collide `L` nodes in place. `at(q, l)` is where `f_q` of lane `l` is read, and `f*_q` goes
/// to `at(opp q, l)`, where `f_opp(q)` was read: the AA pattern's exchange, in both of its steps.
/// `field(c, l)` points to component `c` of lane `l`'s force density (read only with `FIELD`). Lanes
/// are consecutive nodes along x, except for a row's two wrapped end nodes.
/// Safety: the pointers must be valid, and these locations must belong to these `L` nodes only
/// (true by construction of the AA pattern).
#[inline(always)]
pub(super) unsafe fn chunk<
    T: Real,
    const L: usize,
    const FORCE: bool,
    const FIELD: bool,
    const TRT: bool,
>(
    at: impl Fn(usize, usize) -> *mut T,
    field: impl Fn(usize, usize) -> *const f64,
    body: [f64; 3],
    k: &Coefs,
) {
    #[cfg(target_arch = "x86_64")]
    if PF > 0 && L >= 8 {
        for q in 1..19 {
            // SAFETY: prefetch is a hint; it never faults, even past the allocation.
            unsafe {
                std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                    at(q, 0).wrapping_add(PF * 64 / std::mem::size_of::<T>()) as *const i8,
                );
            }
        }
    }
    // SAFETY (both closures): see the function's contract; `collide_cell` loads a pair before
    // storing it.
    let load = |q: usize| {
        let v = V(std::array::from_fn(|l| unsafe { *at(q, l) }.get()));
        if T::SHIFT {
            v + W[q]
        } else {
            v
        }
    };
    let store = |q: usize, v: V<L>| {
        let v = if T::SHIFT { v - W[q] } else { v };
        for l in 0..L {
            unsafe { *at(OPP[q], l) = T::put(v.0[l]) };
        }
    };
    let (mut fx, mut fy, mut fz) = (V::splat(body[0]), V::splat(body[1]), V::splat(body[2]));
    #[cfg(target_arch = "x86_64")]
    if FORCE && FIELD && PF > 0 && L >= 8 {
        for c in 0..3 {
            // SAFETY: a prefetch hint never faults.
            unsafe {
                std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                    field(c, 0).wrapping_add(PF * 8) as *const i8,
                );
            }
        }
    }
    if FORCE && FIELD {
        fx = fx + V(std::array::from_fn(|l| *field(0, l)));
        fy = fy + V(std::array::from_fn(|l| *field(1, l)));
        fz = fz + V(std::array::from_fn(|l| *field(2, l)));
    }
    collide_cell::<L, FORCE, TRT>(load, store, fx, fy, fz, k);
}
