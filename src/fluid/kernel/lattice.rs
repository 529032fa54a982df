//! The padded lattice storage, its sweeps over planes, walls and populations.

use super::*;
use crate::mem::AllocError;

/// Padding (in elements) added to each array so that the 19 streams of both sweeps stay apart
/// modulo 4 KiB: a load whose address matches a pending store in the low 12 bits waits for it
/// (4K aliasing). Array q is accessed at `q·stride + offset(c_q)` in the odd sweep and at
/// `q·stride` in the even sweep; the pad minimising the number of stream pairs closer than
/// 128 B (mod 4 KiB) is chosen by a small search.
pub(super) fn choose_pad(nx: usize, ny: usize, size: usize) -> usize {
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
pub(super) fn advise_huge_pages(addr: usize, len: usize) {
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
pub(super) struct Geom<T> {
    pub(super) base: *const T,
    pub(super) nx: usize,
    pub(super) ny: usize,
    pub(super) stride: usize,
}
unsafe impl<T> Send for Geom<T> {}
unsafe impl<T> Sync for Geom<T> {}

/// Runs `sweep(k)` for every plane k in parallel. With `vel`, consecutive planes go to one task
/// in runs of planes, and a task calls `vel(k − 1)` once it has swept plane k if plane k − 2 is
/// its own too: the streamed populations of plane k − 1 come from planes k − 2..=k, so they are
/// then all written, and recently touched. Returns the planes left (each run's first and
/// last), whose velocity needs a plane of another run or a wall's bounce-back, for after the
/// walls.
pub(super) fn drive(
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

/// Collides the nodes `xs` of a row, [`LANES`] at a time and the rest in smaller chunks:
/// `slot[q]` points to where `f_q` of node `xs.start` is read, `fp[c]` to component c of the
/// force density at the row's node 0. Safety: as for [`chunk`], for every node of `xs`.
#[inline(always)]
#[allow(clippy::int_plus_one)] // `i + L <= end` reads as "L more nodes fit", also for L = 1
unsafe fn run<T: Real, const FORCE: bool, const FIELD: bool, const TRT: bool>(
    slot: &[*mut T; 19],
    xs: std::ops::Range<usize>,
    fp: [*const f64; 3],
    body: [f64; 3],
    k: &Coefs,
) {
    let mut i = xs.start;
    macro_rules! lanes {
        ($l:expr) => {
            while i + $l <= xs.end {
                let at = |q: usize, l: usize| slot[q].add(i - xs.start + l);
                let fi = |c: usize, l: usize| fp[c].wrapping_add(i + l);
                chunk::<T, $l, FORCE, FIELD, TRT>(at, fi, body, k);
                i += $l;
            }
        };
    }
    lanes!(LANES);
    lanes!(4);
    lanes!(2);
    lanes!(1);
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
    ///
    /// # Panics
    /// If the memory cannot be had (the world's builder uses [`Lattice::try_new`]).
    pub fn new(nx: usize, ny: usize, nz: usize) -> Self {
        Self::try_new(nx, ny, nz).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Zeroed storage for a `nx × ny × nz` fluid box, or an error when it cannot be had.
    pub fn try_new(nx: usize, ny: usize, nz: usize) -> Result<Self, AllocError> {
        let size = std::mem::size_of::<T>();
        let too_big = || AllocError {
            what: "lattice populations".into(),
            bytes: u64::MAX,
            cause: "more than the address space".into(),
        };
        let n = nx
            .checked_mul(ny)
            .and_then(|l| l.checked_mul(nz.checked_add(2)?))
            .ok_or_else(too_big)?;
        let page = 4096 / size;
        let stride = n
            .div_ceil(page)
            .checked_mul(page)
            .and_then(|s| s.checked_add(choose_pad(nx, ny, size)))
            .ok_or_else(too_big)?;
        // Start the arrays on a 2 MiB boundary (64 B for small lattices) and ask for transparent
        // huge pages: 19 concurrent streams through 4 KiB pages cost TLB misses.
        let total = stride.checked_mul(19).ok_or_else(too_big)?;
        let huge = total.saturating_mul(size) >= 8 << 20;
        let align_bytes = if huge { 2 << 20 } else { 64 };
        let align = align_bytes / size;
        let buf: Vec<T> = crate::mem::zeroed(
            total.checked_add(align).ok_or_else(too_big)?,
            "lattice populations",
        )?;
        let addr = buf.as_ptr() as usize;
        let off = ((align_bytes - addr % align_bytes) % align_bytes) / size;
        if huge {
            advise_huge_pages(addr + off * size, (total * size) & !((2 << 20) - 1));
        }
        Ok(Lattice {
            buf,
            off,
            stride,
            nx,
            ny,
            nz,
        })
    }

    /// The 19 arrays (ghost layers and padding included) as one slice, with the shape: what the
    /// bandwidth probe touches.
    pub(super) fn storage_mut(&mut self) -> (&mut [T], Geom<T>) {
        let g = self.geom(self.buf[self.off..].as_ptr());
        (&mut self.buf[self.off..self.off + 19 * self.stride], g)
    }

    /// Fluid layers.
    pub(super) fn nz(&self) -> usize {
        self.nz
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.buf.len() * std::mem::size_of::<T>()
    }

    /// Nodes per layer.
    #[inline]
    pub(super) fn layer(&self) -> usize {
        self.nx * self.ny
    }

    /// Internal index of the neighbour `x + c` of internal node `(i, j, kk)`, wrapped in x and y.
    #[inline]
    pub(super) fn nb(&self, i: usize, j: usize, kk: usize, c: [i32; 3]) -> usize {
        let ii = wrap(i as isize + c[0] as isize, self.nx);
        let jj = wrap(j as isize + c[1] as isize, self.ny);
        let kq = (kk as isize + c[2] as isize) as usize;
        ii + self.nx * (jj + self.ny * kq)
    }

    /// Storage location (array, internal index) of `f_q` at fluid node `idx` (canonical index).
    #[inline]
    pub(super) fn loc(&self, idx: usize, q: usize, swapped: bool) -> usize {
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
    pub(super) fn geom(&self, base: *const T) -> Geom<T> {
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
        region: [usize; 4],
    ) -> (ExactSum, ExactSum) {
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
        let mom = self.walls(!swapped, u_wall, region);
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
    pub(super) fn sweep(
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
    pub(super) fn drive_planes(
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

    pub(super) fn field_ptrs(force: &ForceIn<'_>, at: usize) -> [*const f64; 3] {
        match force.field {
            Some((a, b, c)) => [a[at..].as_ptr(), b[at..].as_ptr(), c[at..].as_ptr()],
            None => [std::ptr::null(); 3],
        }
    }

    pub(super) fn sweep_even<const FORCE: bool, const FIELD: bool, const TRT: bool>(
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
                // f_q is read from array q at x; f*_q goes to array opp(q) at x
                // SAFETY: offsets within the allocation.
                let slot: [*mut T; 19] =
                    std::array::from_fn(|q| unsafe { base.0.add(q * stride + row) });
                let fp = Self::field_ptrs(&force, crow);
                // SAFETY: node-local in-place update; each node touches only its own 19 slots.
                unsafe { run::<T, FORCE, FIELD, TRT>(&slot, 0..nx, fp, body, k) };
            }
        };
        self.drive_planes(plane, base.0, true, force, sink)
    }

    pub(super) fn sweep_odd<const FORCE: bool, const FIELD: bool, const TRT: bool>(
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
                // f_q is read from array opp(q) at x − c_q, and f*_q goes to array q at
                // x + c_q, where f_opp(q) was read: one slot per q. `srow` is the slot's row start.
                let srow: [usize; 19] = std::array::from_fn(|q| {
                    let c = C[q];
                    let js = wrap(j as isize - c[1] as isize, ny);
                    let ks = (kk as isize - c[2] as isize) as usize;
                    OPP[q] * stride + nx * (js + ny * ks)
                });
                let fp = Self::field_ptrs(&force, crow);
                // SAFETY: node x touches exactly {(x − c_q, array opp q)}: disjoint across nodes.
                unsafe {
                    // the row's two end nodes, with x wrapped, as the lanes of one chunk
                    let end = |i: usize| -> [*mut T; 19] {
                        std::array::from_fn(|q| {
                            base.0
                                .add(srow[q] + wrap(i as isize - C[q][0] as isize, nx))
                        })
                    };
                    let ends = [end(0), end(nx - 1)];
                    let xs = [0, nx - 1];
                    let fe = |c: usize, l: usize| fp[c].wrapping_add(xs[l]);
                    if nx == 1 {
                        chunk::<T, 1, FORCE, FIELD, TRT>(|q, _| ends[0][q], fe, body, k);
                    } else {
                        chunk::<T, 2, FORCE, FIELD, TRT>(|q, l| ends[l][q], fe, body, k);
                    }
                    // interior nodes: the x offset folded into the slot's pointer at node 1 (so
                    // that it stays inside the storage)
                    let slot: [*mut T; 19] = std::array::from_fn(|q| {
                        base.0.add(srow[q] + 1).offset(-(C[q][0] as isize))
                    });
                    run::<T, FORCE, FIELD, TRT>(&slot, 1..nx - 1, fp, body, k);
                }
            }
        };
        self.drive_planes(plane, base.0, false, force, sink)
    }

    /// Half-way bounce-back at both walls after a sweep; `swapped_after` is the layout the sweep
    /// produced (true after an even sweep). Bottom wall velocity (−u, 0, 0), top (+u, 0, 0), wall
    /// density ρ0 = 1. Returns the x-momentum handed to the (bottom, top) wall during this step
    /// by the nodes of `region` ([x0, x1, y0, y1]), each node's share summed exactly.
    pub fn walls(
        &mut self,
        swapped_after: bool,
        u: f64,
        region: [usize; 4],
    ) -> (ExactSum, ExactSum) {
        let (nx, ny, nz, stride) = (self.nx, self.ny, self.nz, self.stride);
        let off = self.off;
        let mut mom = [ExactSum::default(); 2];
        let inside = |i: usize, j: usize| {
            (region[0]..region[1]).contains(&i) && (region[2]..region[3]).contains(&j)
        };
        for (side, (kk, cz, uw)) in [(1usize, -1i32, -u), (nz, 1, u)].into_iter().enumerate() {
            for j in 0..ny {
                for i in 0..nx {
                    let mut m = 0.0;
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
                    if inside(i, j) {
                        mom[side].add(m);
                    }
                }
            }
        }
        (mom[0], mom[1])
    }

    /// Appends the populations of the `n` nodes from fluid node (i, j, k) on along x
    /// (canonical direction order per node, as [`Lattice::node`]) to `out`.
    pub fn read_run(&self, [i, j, k]: [usize; 3], n: usize, swapped: bool, out: &mut Vec<f64>) {
        let at = out.len();
        out.resize(at + 19 * n, 0.0);
        let dst = &mut out[at..];
        for q in 0..19 {
            let (base, mut col) = self.run_slots(q, [i, j, k], swapped);
            for a in 0..n {
                dst[19 * a + q] = self.buf[base + col].get() + shift::<T>(q);
                col += 1;
                if col == self.nx {
                    col = 0;
                }
            }
        }
    }

    /// Sets the populations of the `n` nodes from fluid node (i, j, k) on along x from `src`
    /// (the layout of [`Lattice::read_run`]).
    pub fn write_run(&mut self, [i, j, k]: [usize; 3], src: &[f64], swapped: bool) {
        let n = src.len() / 19;
        for q in 0..19 {
            let (base, mut col) = self.run_slots(q, [i, j, k], swapped);
            for a in 0..n {
                self.buf[base + col] = T::put(src[19 * a + q] - shift::<T>(q));
                col += 1;
                if col == self.nx {
                    col = 0;
                }
            }
        }
    }

    /// Where `f_q` of fluid node (i, j, k) is: the start of its storage row (offset included)
    /// and the column, which steps by one (wrapping) along the row's nodes.
    fn run_slots(&self, q: usize, [i, j, k]: [usize; 3], swapped: bool) -> (usize, usize) {
        let (nx, ny, kk) = (self.nx, self.ny, k + 1);
        if !swapped {
            return (self.off + q * self.stride + nx * (j + ny * kk), i);
        }
        let c = C[q];
        let col = wrap(i as isize - c[0] as isize, nx);
        let jj = wrap(j as isize - c[1] as isize, ny);
        let kq = (kk as isize - c[2] as isize) as usize;
        (self.off + OPP[q] * self.stride + nx * (jj + ny * kq), col)
    }
}
