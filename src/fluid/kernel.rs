//! The in-place (AA-pattern) fused stream–collide kernel over padded structure-of-arrays
//! populations, with half-way bounce-back walls in separate, cheap passes.
//!
//! # Storage
//! Each of the 19 populations lives in its own array of `nx · ny · (nz + 2)` values: the fluid
//! layers `k = 0..nz` sit at internal layers `kk = k + 1`; internal layers 0 and `nz + 1` are ghost
//! layers just beyond the walls (they hold populations that cross a wall during streaming). The
//! arrays are padded so that their starts are 192 bytes apart modulo 4 KiB: sizes that are
//! multiples of 4 KiB make the 19 streams collide in the cache.
//!
//! # The AA pattern (Bailey et al. 2009)
//! One lattice, two kinds of step, alternating.
//! - Even step (`steps_done` even, *canonical* layout: `f_q(x)` is in array `q` at `x`): each node
//!   reads its 19 populations from itself, collides, and writes `f*_q` into array `opp(q)` at itself.
//! - Odd step (*swapped* layout: `f_q(x)` is in array `opp(q)` at `x − c_q`): each node reads
//!   `f_q` from array `opp(q)` at `x − c_q`, collides, and writes `f*_q` into array `q` at `x + c_q`,
//!   which restores the canonical layout.
//!
//! In either step a node reads and writes exactly the same 19 memory locations, and the sets of
//! different nodes are disjoint. That makes the sweep race-free for any partition into threads and
//! makes every node's result independent of the processing order: results do not depend on the
//! thread count. It also means 2 × 19 values move per update (304 B in f64) with no
//! write-allocate traffic.
//!
//! # Walls
//! The sweep itself knows no walls: at the boundary layers it simply streams into and out of the
//! ghost layers. After each sweep, [`Lattice::walls`] visits the two boundary layers only and turns
//! each population that left the fluid towards a wall into its bounced-back partner (Ladd's moving
//! wall), accumulating the momentum exchange. Periodicity in x is handled by treating the first and
//! last node of each row with wrapped indices (one node at a time); the rest of the row is processed
//! in chunks of [`LANES`] nodes whose loads and stores are contiguous, so that the compiler
//! vectorises the collision across nodes. Periodicity in y is in the per-row pointer set-up.

use super::{C, OPP, W};
// The sweep's workers share the lattice through a `SharedPtr` (see the module doc for why the
// accesses of different nodes never overlap).
use crate::SharedPtr;
use rayon::prelude::*;

/// Nodes per vectorised chunk along x.
pub(crate) const LANES: usize = 8;

/// Population storage type. Compute is always f64.
pub(crate) trait Real: Copy + Send + Sync + Default + 'static {
    /// Store `f_q − w_q` instead of `f_q` (improves f32 round-off by about 20×).
    const SHIFT: bool;
    /// Widen to f64.
    fn get(self) -> f64;
    /// Narrow from f64.
    fn put(v: f64) -> Self;
}

impl Real for f64 {
    const SHIFT: bool = false;
    #[inline(always)]
    fn get(self) -> f64 {
        self
    }
    #[inline(always)]
    fn put(v: f64) -> Self {
        v
    }
}

impl Real for f32 {
    const SHIFT: bool = true;
    #[inline(always)]
    fn get(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn put(v: f64) -> Self {
        v as f32
    }
}

/// `i.rem_euclid(n)` for `i` in `−n..2n` (a lattice index plus a velocity component), without
/// the integer division, which costs more than a node's collision on some CPUs.
#[inline(always)]
fn wrap(i: isize, n: usize) -> usize {
    let n = n as isize;
    debug_assert!(
        (-n..2 * n).contains(&i),
        "wrap: {i} is more than one period off"
    );
    (if i < 0 {
        i + n
    } else if i >= n {
        i - n
    } else {
        i
    }) as usize
}

#[inline(always)]
fn shift<T: Real>(q: usize) -> f64 {
    if T::SHIFT {
        W[q]
    } else {
        0.0
    }
}

/// Software prefetch distance in cache lines (0 = off).
const PF: usize = 16;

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
pub(crate) struct V<const L: usize>([f64; L]);

impl<const L: usize> V<L> {
    #[inline(always)]
    fn splat(x: f64) -> Self {
        V([x; L])
    }

    /// Lane-wise fused `self * b + c`.
    #[inline(always)]
    fn fma(self, b: V<L>, c: V<L>) -> V<L> {
        let mut r = self.0;
        for ((a, b), c) in r.iter_mut().zip(b.0).zip(c.0) {
            *a = a.mul_add(b, c);
        }
        V(r)
    }

    /// Lane-wise fused `self * b + c` with a scalar factor.
    #[inline(always)]
    fn fmas(self, b: f64, c: V<L>) -> V<L> {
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
fn collide_cell<const L: usize, const FORCE: bool, const TRT: bool>(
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
unsafe fn chunk<T: Real, const L: usize, const FORCE: bool, const FIELD: bool, const TRT: bool>(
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

/// Padding (in elements) added to each array so that the 19 streams of both sweeps stay apart
/// modulo 4 KiB: a load whose address matches a pending store in the low 12 bits waits for it
/// (4K aliasing). Array q is accessed at `q·stride + offset(c_q)` in the odd sweep and at
/// `q·stride` in the even sweep; the pad minimising the number of stream pairs closer than
/// 128 B (mod 4 KiB) is chosen by a small search.
fn choose_pad(nx: usize, ny: usize, size: usize) -> usize {
    let near = |addr: &[i64]| -> usize {
        let mut bad = 0;
        for a in 0..19 {
            for b in a + 1..19 {
                let d = (addr[a] - addr[b]).rem_euclid(4096);
                if d.min(4096 - d) < 128 {
                    bad += 1;
                }
            }
        }
        bad
    };
    let (nx, ny, sz) = (nx as i64, ny as i64, size as i64);
    let mut best = (usize::MAX, 0usize);
    for pad in (64 / size..4096 / size).step_by(64 / size) {
        let odd: Vec<i64> = (0..19)
            .map(|q| {
                let c = C[q];
                (q as i64 * pad as i64 + c[0] as i64 + nx * (c[1] as i64 + ny * c[2] as i64)) * sz
            })
            .collect();
        let even: Vec<i64> = (0..19).map(|q| q as i64 * pad as i64 * sz).collect();
        let cost = 2 * near(&odd) + near(&even);
        if cost < best.0 {
            best = (cost, pad);
        }
    }
    best.1
}

/// `madvise(MADV_HUGEPAGE)` on a fresh, untouched allocation (Linux x86-64 only; a no-op
/// elsewhere, and harmless if the kernel refuses). A raw system call, so that the crate needs no
/// libc binding for it.
#[allow(unused_variables)]
fn advise_huge_pages(addr: usize, len: usize) {
    #[cfg(all(target_os = "linux", target_arch = "x86_64"))]
    if len > 0 {
        const SYS_MADVISE: usize = 28;
        const MADV_HUGEPAGE: usize = 14;
        // SAFETY: madvise only changes the paging policy of memory this process owns; the
        // result is ignored (failure just means normal pages).
        unsafe {
            let _ret: isize;
            std::arch::asm!(
                "syscall",
                inlateout("rax") SYS_MADVISE as isize => _ret,
                in("rdi") addr,
                in("rsi") len,
                in("rdx") MADV_HUGEPAGE,
                lateout("rcx") _,
                lateout("r11") _,
                options(nostack),
            );
        }
    }
}

/// A lattice's storage as a raw pointer (at fluid layer −1, array 0) with its shape: lets the
/// velocity of finished planes be read while a sweep still writes others.
#[derive(Clone, Copy)]
struct Geom<T> {
    base: *const T,
    nx: usize,
    ny: usize,
    stride: usize,
}
unsafe impl<T> Send for Geom<T> {}
unsafe impl<T> Sync for Geom<T> {}

/// u = (Σ f c + F/2)/ρ of `L` consecutive nodes whose stored f_q are at `p[q] .. p[q] + L`,
/// with F the nodes' force: ρ and the momentum summed over q in the order of [`Lattice::node`]
/// and divided as [`crate::fluid::Fluid::velocity`] does, so the same bits. The four sums stay
/// in registers (19 loads, no stores until the result).
///
/// # Safety
/// Every `p[q]` is valid for `L` reads and `u` holds `L` nodes.
#[inline(always)]
unsafe fn velocity_nodes<T: Real, const L: usize>(
    p: &[*const T; 19],
    f: [V<L>; 3],
    u: &mut [[f64; 3]],
) {
    let zero = V::<L>::splat(0.0);
    let (mut r, mut x, mut y, mut z) = (zero, zero, zero, zero);
    // Unrolled over q, so that c_q is a constant and each sum only adds or subtracts.
    macro_rules! acc {
        ($($q:literal)*) => {$({
            let v = V::<L>(std::array::from_fn(|l| {
                // SAFETY: the caller's contract.
                unsafe { (*p[$q].add(l)).get() + shift::<T>($q) }
            }));
            r = r + v;
            let [cx, cy, cz] = C[$q];
            for (s, c) in [(&mut x, cx), (&mut y, cy), (&mut z, cz)] {
                match c {
                    1 => *s = *s + v,
                    -1 => *s = *s - v,
                    _ => {}
                }
            }
        })*};
    }
    acc!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18);
    let ux = (x + f[0] * 0.5) / r;
    let uy = (y + f[1] * 0.5) / r;
    let uz = (z + f[2] * 0.5) / r;
    for (l, ul) in u[..L].iter_mut().enumerate() {
        *ul = [ux.0[l], uy.0[l], uz.0[l]];
    }
}

/// [`velocity_nodes`] for four nodes with AVX2: the same operations in the same order, so the
/// same bits (the generic form compiles to shuffles and spills).
///
/// # Safety
/// As [`velocity_nodes`] with `L = 4`; the CPU has AVX2 (checked at compile time).
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[inline(always)]
unsafe fn velocity4<T: Real>(p: &[*const T; 19], f: [V<4>; 3], u: &mut [[f64; 3]]) {
    use std::arch::x86_64::*;
    // SAFETY (all intrinsics): AVX2 is enabled at compile time; the loads are the caller's.
    unsafe {
        // `Real` is f64 or f32, told apart by size.
        let load = |q: usize| -> __m256d {
            let v = if std::mem::size_of::<T>() == 8 {
                _mm256_loadu_pd(p[q] as *const f64)
            } else {
                _mm256_cvtps_pd(_mm_loadu_ps(p[q] as *const f32))
            };
            if T::SHIFT {
                _mm256_add_pd(v, _mm256_set1_pd(W[q]))
            } else {
                // The scalar form adds a zero shift, which only turns −0 into +0; that changes
                // no sum, as every sum starts at +0 and so never is −0.
                v
            }
        };
        let zero = _mm256_setzero_pd();
        let (mut r, mut x, mut y, mut z) = (zero, zero, zero, zero);
        macro_rules! acc {
            ($($q:literal)*) => {$({
                let v = load($q);
                r = _mm256_add_pd(r, v);
                let [cx, cy, cz] = C[$q];
                for (s, c) in [(&mut x, cx), (&mut y, cy), (&mut z, cz)] {
                    match c {
                        1 => *s = _mm256_add_pd(*s, v),
                        -1 => *s = _mm256_sub_pd(*s, v),
                        _ => {}
                    }
                }
            })*};
        }
        acc!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18);
        let half = _mm256_set1_pd(0.5);
        // (m + F/2)/ρ, multiplied and added separately as in the scalar form.
        let comp = |m: __m256d, f: V<4>| {
            let f = _mm256_loadu_pd(f.0.as_ptr());
            let mut o = [0.0; 4];
            _mm256_storeu_pd(
                o.as_mut_ptr(),
                _mm256_div_pd(_mm256_add_pd(m, _mm256_mul_pd(f, half)), r),
            );
            o
        };
        let (ux, uy, uz) = (comp(x, f[0]), comp(y, f[1]), comp(z, f[2]));
        for (l, ul) in u[..4].iter_mut().enumerate() {
            *ul = [ux[l], uy[l], uz[l]];
        }
    }
}

/// Nodes per register block of [`velocity_row`].
const VLANES: usize = 4;

/// The velocity u = (Σ f c + F/2)/ρ of the streamed populations of the nx nodes of row (j, k)
/// (fluid coordinates) in the given layout, into `u` (the row's nodes; its first node has
/// canonical index `at`). Node i of a stream with x shift sx reads the row at (i − sx) mod nx:
/// the nodes 1 .. nx − 1 are contiguous in every stream and go in register blocks of
/// [`VLANES`], the two end nodes (and a short tail) one at a time with wrapped indices.
///
/// # Safety
/// `g` describes a live lattice, `j < ny`, `k < nz`, no thread writes the row's streams
/// meanwhile (array q at row (j, k + 1) unswapped; array opp(q) at row (j − c_y, k + 1 − c_z)
/// swapped), and a force field holds the row's nodes.
unsafe fn velocity_row<T: Real>(
    g: Geom<T>,
    j: usize,
    k: usize,
    swapped: bool,
    force: &ForceIn<'_>,
    at: usize,
    u: &mut [[f64; 3]],
) {
    let (nx, ny) = (g.nx, g.ny);
    assert!(
        u.len() == nx,
        "velocity_row: one velocity per node of the row"
    );
    let kk = k + 1;
    let mut rows = [std::ptr::null::<T>(); 19];
    let mut sx = [0isize; 19];
    for q in 0..19 {
        let c = C[q];
        let start = if swapped {
            // f_q of node x sits in array opp(q) at x − c_q.
            let jj = wrap(j as isize - c[1] as isize, ny);
            let kq = (kk as isize - c[2] as isize) as usize;
            sx[q] = c[0] as isize;
            OPP[q] * g.stride + nx * (jj + ny * kq)
        } else {
            q * g.stride + nx * (j + ny * kk)
        };
        // No software prefetch of the next row: the rows were swept a plane ago and are in
        // cache, and the 19 × nx/8 prefetches per row cost 1.4 ms of a 24 ms coupled fluid step
        // at the paper's box (bench step, session 15).
        // SAFETY: the caller's contract: the row is inside the lattice.
        rows[q] = unsafe { g.base.add(start) };
    }
    let b = force.body;
    // The force of the L nodes from node i: body plus field, added as `Fluid::velocity` does.
    #[inline(always)]
    fn force_of<const L: usize>(
        b: [f64; 3],
        field: Option<(&[f64], &[f64], &[f64])>,
        i: usize,
    ) -> [V<L>; 3] {
        match field {
            Some((fx, fy, fz)) => [
                V(std::array::from_fn(|l| b[0] + fx[i + l])),
                V(std::array::from_fn(|l| b[1] + fy[i + l])),
                V(std::array::from_fn(|l| b[2] + fz[i + l])),
            ],
            None => [V::splat(b[0]), V::splat(b[1]), V::splat(b[2])],
        }
    }
    let field = force.field.map(|(a, b, c)| {
        let r = at..at + nx;
        (&a[r.clone()], &b[r.clone()], &c[r])
    });
    let one = |i: usize, u: &mut [[f64; 3]]| {
        let mut p = [std::ptr::null::<T>(); 19];
        for q in 0..19 {
            // SAFETY: a wrapped index lies inside the row.
            p[q] = unsafe { rows[q].add(wrap(i as isize - sx[q], nx)) };
        }
        // SAFETY: one node's 19 values, each inside its row.
        unsafe { velocity_nodes::<T, 1>(&p, force_of::<1>(b, field, i), &mut u[i..]) };
    };
    one(0, u);
    let mut i = 1;
    while i + VLANES < nx {
        let mut p = [std::ptr::null::<T>(); 19];
        for q in 0..19 {
            // SAFETY: i − sx .. i − sx + VLANES lies in 0..nx for i ≥ 1, i + VLANES ≤ nx − 1.
            p[q] = unsafe { rows[q].offset(i as isize - sx[q]) };
        }
        let f = force_of::<VLANES>(b, field, i);
        // SAFETY: as above; u holds the block's nodes.
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        unsafe {
            velocity4::<T>(&p, f, &mut u[i..])
        };
        #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
        unsafe {
            velocity_nodes::<T, VLANES>(&p, f, &mut u[i..])
        };
        i += VLANES;
    }
    for i in i..nx {
        one(i, u);
    }
}

/// Where a step leaves the velocity u = (Σ f c + F/2)/ρ of the streamed populations (step 4 of
/// the coupled step): at the nodes of every row r = j + ny·k with `rows[r]`, canonical node
/// index; the other nodes of `u` are left as they are.
pub(crate) struct VelocityOut<'a> {
    /// Rows to fill, r = j + ny·k.
    pub rows: &'a [bool],
    /// Velocity of every node.
    pub u: &'a mut [[f64; 3]],
}

/// A [`VelocityOut`] shared by the tasks of one step (each writes the rows of its own planes).
#[derive(Clone, Copy)]
struct Sink<'a> {
    rows: &'a [bool],
    u: SharedPtr<[f64; 3]>,
}

/// The velocity of the flagged rows of plane k into the sink.
///
/// # Safety
/// As [`velocity_row`] for every flagged row of plane k, and no other thread writes plane k of
/// the sink meanwhile.
unsafe fn velocity_plane<T: Real>(
    g: Geom<T>,
    k: usize,
    swapped: bool,
    force: &ForceIn<'_>,
    sink: Sink<'_>,
) {
    let (nx, ny) = (g.nx, g.ny);
    for j in 0..ny {
        let r = j + ny * k;
        if sink.rows[r] {
            let at = nx * r;
            // SAFETY: the caller's contract; the sink holds every node (checked in `step`).
            unsafe {
                let u = std::slice::from_raw_parts_mut(sink.u.0.add(at), nx);
                velocity_row(g, j, k, swapped, force, at, u);
            }
        }
    }
}

/// Runs `sweep(k)` for every plane k in parallel. With `vel`, consecutive planes go to one task
/// in runs of planes, and a task calls `vel(k − 1)` once it has swept plane k if plane k − 2 is
/// its own too: the streamed populations of plane k − 1 come from planes k − 2..=k, so they are
/// then all written, and recently touched. Returns the planes left (each run's first and
/// last), whose velocity needs a plane of another run or a wall's bounce-back, for after the
/// walls.
fn drive(
    nz: usize,
    sweep: impl Fn(usize) + Send + Sync,
    vel: Option<&(dyn Fn(usize) + Sync)>,
) -> Vec<usize> {
    let Some(vel) = vel else {
        (0..nz).into_par_iter().for_each(sweep);
        return Vec::new();
    };
    // A few runs per thread let rayon balance a busy machine; each leaves its two edge planes
    // to a pass over memory. (How the planes are cut changes no result.)
    let runs = (4 * rayon::current_num_threads()).min(nz / 8).max(1);
    let bound = |c: usize| c * nz / runs;
    (0..runs).into_par_iter().for_each(|c| {
        let (k0, k1) = (bound(c), bound(c + 1));
        for k in k0..k1 {
            sweep(k);
            if k >= k0 + 2 {
                vel(k - 1);
            }
        }
    });
    let mut left: Vec<usize> = (0..runs)
        .flat_map(|c| [bound(c), bound(c + 1) - 1])
        .collect();
    left.dedup();
    left
}

/// Force input of one sweep: a per-node field (canonical index) and/or a uniform body force.
#[derive(Clone, Copy)]
pub(crate) struct ForceIn<'a> {
    /// Per-node force density (fx, fy, fz), canonical node index.
    pub field: Option<(&'a [f64], &'a [f64], &'a [f64])>,
    /// Uniform body force density.
    pub body: [f64; 3],
}

/// 19 padded population arrays plus two ghost layers.
pub(crate) struct Lattice<T: Real> {
    buf: Vec<T>,
    off: usize,
    stride: usize,
    nx: usize,
    ny: usize,
    nz: usize,
}

impl<T: Real> Lattice<T> {
    /// Zeroed storage for a `nx × ny × nz` fluid box.
    pub fn new(nx: usize, ny: usize, nz: usize) -> Self {
        let size = std::mem::size_of::<T>();
        let n = nx * ny * (nz + 2);
        let page = 4096 / size;
        let stride = n.div_ceil(page) * page + choose_pad(nx, ny, size);
        // Start the arrays on a 2 MiB boundary (64 B for small lattices) and ask for transparent
        // huge pages: 19 concurrent streams through 4 KiB pages cost TLB misses.
        let total = 19 * stride;
        let huge = total * size >= 8 << 20;
        let align_bytes = if huge { 2 << 20 } else { 64 };
        let align = align_bytes / size;
        let buf = vec![T::default(); total + align];
        let addr = buf.as_ptr() as usize;
        let off = ((align_bytes - addr % align_bytes) % align_bytes) / size;
        if huge {
            advise_huge_pages(addr + off * size, (total * size) & !((2 << 20) - 1));
        }
        Lattice {
            buf,
            off,
            stride,
            nx,
            ny,
            nz,
        }
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.buf.len() * std::mem::size_of::<T>()
    }

    /// Nodes per layer.
    #[inline]
    fn layer(&self) -> usize {
        self.nx * self.ny
    }

    /// Internal index of the neighbour `x + c` of internal node `(i, j, kk)`, wrapped in x and y.
    #[inline]
    fn nb(&self, i: usize, j: usize, kk: usize, c: [i32; 3]) -> usize {
        let ii = wrap(i as isize + c[0] as isize, self.nx);
        let jj = wrap(j as isize + c[1] as isize, self.ny);
        let kq = (kk as isize + c[2] as isize) as usize;
        ii + self.nx * (jj + self.ny * kq)
    }

    /// Storage location (array, internal index) of `f_q` at fluid node `idx` (canonical index).
    #[inline]
    fn loc(&self, idx: usize, q: usize, swapped: bool) -> usize {
        let x = idx + self.layer();
        if !swapped {
            q * self.stride + x
        } else {
            let i = x % self.nx;
            let j = (x / self.nx) % self.ny;
            let kk = x / self.layer();
            let c = C[q];
            OPP[q] * self.stride + self.nb(i, j, kk, [-c[0], -c[1], -c[2]])
        }
    }

    /// `f_q` at fluid node `idx` in the given layout.
    #[inline]
    pub fn get(&self, idx: usize, q: usize, swapped: bool) -> f64 {
        self.buf[self.off + self.loc(idx, q, swapped)].get() + shift::<T>(q)
    }

    /// Set `f_q` at fluid node `idx` in the given layout.
    #[inline]
    pub fn set(&mut self, idx: usize, q: usize, swapped: bool, v: f64) {
        let l = self.off + self.loc(idx, q, swapped);
        self.buf[l] = T::put(v - shift::<T>(q));
    }

    /// All 19 populations of node `idx`.
    #[inline]
    pub fn node(&self, idx: usize, swapped: bool) -> [f64; 19] {
        let mut f = [0.0; 19];
        for (q, v) in f.iter_mut().enumerate() {
            *v = self.get(idx, q, swapped);
        }
        f
    }

    /// The storage's shape with `base`, a pointer to it at fluid layer −1, array 0 (a sweep
    /// passes the one it writes through).
    fn geom(&self, base: *const T) -> Geom<T> {
        Geom {
            base,
            nx: self.nx,
            ny: self.ny,
            stride: self.stride,
        }
    }

    /// One step: the sweep, the walls ([`Lattice::walls`], whose momentum exchange it returns)
    /// and, with `out`, the velocity of the streamed populations: [`crate::fluid::Fluid::velocity`]
    /// after the step, the same bits. Most planes' velocity is taken inside the sweep,
    /// right after their last neighbour plane is swept; the runs' edge planes after the walls
    /// (see [`drive`]).
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        swapped: bool,
        trt: bool,
        k: &Coefs,
        force: ForceIn<'_>,
        u_wall: f64,
        out: Option<VelocityOut<'_>>,
    ) -> (f64, f64) {
        let (nx, ny, nz) = (self.nx, self.ny, self.nz);
        let sink = out.map(|o| {
            assert!(
                o.u.len() == nx * ny * nz && o.rows.len() == ny * nz,
                "step: the velocity needs a value per node and a flag per row"
            );
            Sink {
                rows: o.rows,
                u: SharedPtr(o.u.as_mut_ptr()),
            }
        });
        let left = self.sweep(swapped, trt, k, force, sink);
        let mom = self.walls(!swapped, u_wall);
        if let Some(sink) = sink {
            let g = self.geom(self.buf[self.off..].as_ptr());
            left.into_par_iter().for_each(|p| {
                // SAFETY: the sweep is over; the planes left are distinct.
                unsafe { velocity_plane(g, p, !swapped, &force, sink) }
            });
        }
        mom
    }

    /// One sweep (collide + stream) without walls; `swapped` is the layout on entry (odd step).
    /// With a sink, the velocity of the planes it can finish (see [`drive`]); returns the rest.
    fn sweep(
        &mut self,
        swapped: bool,
        trt: bool,
        k: &Coefs,
        force: ForceIn<'_>,
        sink: Option<Sink<'_>>,
    ) -> Vec<usize> {
        let forced = force.field.is_some() || force.body != [0.0; 3];
        macro_rules! go {
            ($f:expr, $fi:expr, $t:expr) => {
                if swapped {
                    self.sweep_odd::<$f, $fi, $t>(k, force, sink)
                } else {
                    self.sweep_even::<$f, $fi, $t>(k, force, sink)
                }
            };
        }
        match (forced, force.field.is_some(), trt) {
            (false, _, false) => go!(false, false, false),
            (false, _, true) => go!(false, false, true),
            (true, false, false) => go!(true, false, false),
            (true, false, true) => go!(true, false, true),
            (true, true, false) => go!(true, true, false),
            (true, true, true) => go!(true, true, true),
        }
    }

    /// Sweeps every plane with `plane` through [`drive`], with the velocity of the planes it
    /// can finish when there is a sink; the storage starts at `base` and the sweep leaves the
    /// layout `swapped`. Returns the planes left.
    fn drive_planes(
        &self,
        plane: impl Fn(usize) + Send + Sync,
        base: *const T,
        swapped: bool,
        force: ForceIn<'_>,
        sink: Option<Sink<'_>>,
    ) -> Vec<usize> {
        let g = self.geom(base);
        let vel = sink.map(|s| {
            move |p: usize| {
                // SAFETY: `drive` calls this for a plane whose source planes are swept and
                // that no other task writes (see its doc), each plane once.
                unsafe { velocity_plane(g, p, swapped, &force, s) }
            }
        });
        drive(
            self.nz,
            plane,
            vel.as_ref().map(|v| v as &(dyn Fn(usize) + Sync)),
        )
    }

    fn field_ptrs(force: &ForceIn<'_>, at: usize) -> [*const f64; 3] {
        match force.field {
            Some((a, b, c)) => [a[at..].as_ptr(), b[at..].as_ptr(), c[at..].as_ptr()],
            None => [std::ptr::null(); 3],
        }
    }

    #[allow(clippy::int_plus_one)]
    fn sweep_even<const FORCE: bool, const FIELD: bool, const TRT: bool>(
        &mut self,
        k: &Coefs,
        force: ForceIn<'_>,
        sink: Option<Sink<'_>>,
    ) -> Vec<usize> {
        let (nx, ny, stride) = (self.nx, self.ny, self.stride);
        let base = SharedPtr(unsafe { self.buf.as_mut_ptr().add(self.off) });
        let body = force.body;
        let plane = move |kz: usize| {
            let base = base;
            for j in 0..ny {
                let row = nx * (j + ny * (kz + 1));
                let crow = nx * (j + ny * kz);
                let mut src = [std::ptr::null::<T>(); 19];
                let mut dst = [std::ptr::null_mut::<T>(); 19];
                let mut i = 0;
                // SAFETY: node-local in-place update; each node touches only its own 19 slots.
                unsafe {
                    macro_rules! run {
                        ($l:expr) => {
                            while i + $l <= nx {
                                for q in 0..19 {
                                    src[q] = base.0.add(q * stride + row + i);
                                    dst[q] = base.0.add(OPP[q] * stride + row + i);
                                }
                                let fp = if FIELD {
                                    Self::field_ptrs(&force, crow + i)
                                } else {
                                    [std::ptr::null(); 3]
                                };
                                chunk::<T, $l, FORCE, FIELD, TRT>(&src, &dst, fp, body, k);
                                i += $l;
                            }
                        };
                    }
                    run!(LANES);
                    run!(4);
                    run!(2);
                    run!(1);
                }
            }
        };
        self.drive_planes(plane, base.0, true, force, sink)
    }

    fn sweep_odd<const FORCE: bool, const FIELD: bool, const TRT: bool>(
        &mut self,
        k: &Coefs,
        force: ForceIn<'_>,
        sink: Option<Sink<'_>>,
    ) -> Vec<usize> {
        let (nx, ny, stride) = (self.nx, self.ny, self.stride);
        let base = SharedPtr(unsafe { self.buf.as_mut_ptr().add(self.off) });
        let body = force.body;
        let plane = move |kz: usize| {
            let base = base;
            let kk = kz + 1;
            for j in 0..ny {
                let crow = nx * (j + ny * kz);
                // Row starts of the source (array opp(q), row of x − c_q) and destination
                // (array q, row of x + c_q) for each q; x is added per node.
                let mut srow = [0usize; 19];
                let mut drow = [0usize; 19];
                for q in 0..19 {
                    let c = C[q];
                    let js = wrap(j as isize - c[1] as isize, ny);
                    let jd = wrap(j as isize + c[1] as isize, ny);
                    let ks = (kk as isize - c[2] as isize) as usize;
                    let kd = (kk as isize + c[2] as isize) as usize;
                    srow[q] = OPP[q] * stride + nx * (js + ny * ks);
                    drow[q] = q * stride + nx * (jd + ny * kd);
                }
                let mut src = [std::ptr::null::<T>(); 19];
                let mut dst = [std::ptr::null_mut::<T>(); 19];
                // SAFETY: node x touches exactly {(x + c_q, array q)}: disjoint across nodes.
                unsafe {
                    let wrapped = |i: usize, src: &mut [*const T; 19], dst: &mut [*mut T; 19]| {
                        for q in 0..19 {
                            let cx = C[q][0] as isize;
                            let is = wrap(i as isize - cx, nx);
                            let id = wrap(i as isize + cx, nx);
                            src[q] = base.0.add(srow[q] + is);
                            dst[q] = base.0.add(drow[q] + id);
                        }
                    };
                    // interior nodes: x offsets folded into per-row pointers once
                    let mut sp = [std::ptr::null::<T>(); 19];
                    let mut dp = [std::ptr::null_mut::<T>(); 19];
                    for q in 0..19 {
                        let cx = C[q][0] as isize;
                        sp[q] = base.0.add(srow[q] + 1).offset(-cx);
                        dp[q] = base.0.add(drow[q] + 1).offset(cx);
                    }
                    let direct = |i: usize, src: &mut [*const T; 19], dst: &mut [*mut T; 19]| {
                        for q in 0..19 {
                            src[q] = sp[q].add(i - 1);
                            dst[q] = dp[q].add(i - 1);
                        }
                    };
                    let fp = |i: usize| {
                        if FIELD {
                            Self::field_ptrs(&force, crow + i)
                        } else {
                            [std::ptr::null(); 3]
                        }
                    };
                    // first node of the row (wrapped)
                    wrapped(0, &mut src, &mut dst);
                    chunk::<T, 1, FORCE, FIELD, TRT>(&src, &dst, fp(0), body, k);
                    if nx > 1 {
                        let mut i = 1;
                        macro_rules! run {
                            ($l:expr) => {
                                while i + $l < nx {
                                    direct(i, &mut src, &mut dst);
                                    chunk::<T, $l, FORCE, FIELD, TRT>(&src, &dst, fp(i), body, k);
                                    i += $l;
                                }
                            };
                        }
                        run!(LANES);
                        run!(4);
                        run!(2);
                        run!(1);
                        wrapped(nx - 1, &mut src, &mut dst);
                        chunk::<T, 1, FORCE, FIELD, TRT>(&src, &dst, fp(nx - 1), body, k);
                    }
                }
            }
        };
        self.drive_planes(plane, base.0, false, force, sink)
    }

    /// Half-way bounce-back at both walls after a sweep; `swapped_after` is the layout the sweep
    /// produced (true after an even sweep). Bottom wall velocity (−u, 0, 0), top (+u, 0, 0), wall
    /// density ρ0 = 1. Returns the x-momentum handed to the (bottom, top) wall during this step.
    pub fn walls(&mut self, swapped_after: bool, u: f64) -> (f64, f64) {
        let (nx, ny, nz, stride) = (self.nx, self.ny, self.nz, self.stride);
        let off = self.off;
        let mut mom = [0.0f64; 2];
        for (side, (kk, cz, uw)) in [(1usize, -1i32, -u), (nz, 1, u)].into_iter().enumerate() {
            let mut m = 0.0;
            for j in 0..ny {
                for i in 0..nx {
                    let x = i + nx * (j + ny * kk);
                    for q in 0..19 {
                        let c = C[q];
                        if c[2] != cz {
                            continue;
                        }
                        let g = self.nb(i, j, kk, c);
                        // delta = 2 w ρ_w (c·u_w)/c_s² with ρ_w = 1
                        let delta = 6.0 * W[q] * (c[0] as f64) * uw;
                        let o = OPP[q];
                        if swapped_after {
                            // f*_q is at (array opp q, x); f_opp(x) will be read at (array q, x + c_q)
                            let fs = self.buf[off + o * stride + x].get() + shift::<T>(q);
                            self.buf[off + q * stride + g] = T::put(fs - delta - shift::<T>(o));
                            m += c[0] as f64 * (2.0 * fs - delta);
                        } else {
                            // f*_q is at (array q, x + c_q); f_opp(x) belongs at (array opp q, x)
                            let fs = self.buf[off + q * stride + g].get() + shift::<T>(q);
                            self.buf[off + o * stride + x] = T::put(fs - delta - shift::<T>(o));
                            m += c[0] as f64 * (2.0 * fs - delta);
                        }
                    }
                }
            }
            mom[side] = m;
        }
        (mom[0], mom[1])
    }
}

/// The in-place read–modify–write pattern of the kernel without its arithmetic: every node of the
/// padded lattice's fluid layers gets each of its 19 values scaled, row by row (19 concurrent
/// streams), parallel over z layers. Used by the benchmark to measure the attainable bandwidth.
pub(crate) fn touch_in_place<T: Real>(lat: &mut Lattice<T>, s: f64) {
    let (nx, ny, nz, stride) = (lat.nx, lat.ny, lat.nz, lat.stride);
    let base = SharedPtr(unsafe { lat.buf.as_mut_ptr().add(lat.off) });
    (0..nz).into_par_iter().for_each(move |kz| {
        let base = base;
        for j in 0..ny {
            let row = nx * (j + ny * (kz + 1));
            for q in 0..19 {
                // SAFETY: disjoint rows per task.
                let r = unsafe { std::slice::from_raw_parts_mut(base.0.add(q * stride + row), nx) };
                for v in r.iter_mut() {
                    *v = T::put(v.get() * s);
                }
            }
        }
    });
}
