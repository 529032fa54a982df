//! The velocity with the half-force correction, read from finished planes during a sweep.

use super::*;

/// u = (Σ f c + F/2)/ρ of `L` consecutive nodes whose stored f_q are at `p[q] .. p[q] + L`,
/// with F the nodes' force: ρ and the momentum summed over q in the order of [`Lattice::node`]
/// and divided as [`crate::fluid::Fluid::velocity`] does, so the same bits. The four sums stay
/// in registers (19 loads, no stores until the result).
///
/// # Safety
/// Every `p[q]` is valid for `L` reads and `u` holds `L` nodes.
#[inline(always)]
pub(super) unsafe fn velocity_nodes<T: Real, const L: usize>(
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
pub(super) unsafe fn velocity4<T: Real>(p: &[*const T; 19], f: [V<4>; 3], u: &mut [[f64; 3]]) {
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
pub(super) const VLANES: usize = 4;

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
pub(super) unsafe fn velocity_row<T: Real>(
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
        // at the paper's box (`bench step`).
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
pub(super) struct Sink<'a> {
    pub(super) rows: &'a [bool],
    pub(super) u: SharedPtr<[f64; 3]>,
}

/// The velocity of the flagged rows of plane k into the sink.
///
/// # Safety
/// As [`velocity_row`] for every flagged row of plane k, and no other thread writes plane k of
/// the sink meanwhile.
pub(super) unsafe fn velocity_plane<T: Real>(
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
