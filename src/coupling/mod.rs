//! Immersed-boundary coupling: Peskin's kernels, spreading vertex forces to the lattice and
//! interpolating lattice velocities to vertices. The only module that sees fluid and cells.
//!
//! Node (i, j, k) sits at (i + ½, j + ½, k + ½); x and y are periodic, walls at z = 0 and
//! z = L_z. A kernel's support wraps around x and y and is cut at the walls, where the
//! remaining z weights are renormalised to sum to one: spread force is conserved and a constant
//! field interpolates exactly everywhere (a linear field exactly only away from the walls).

use serde::{Deserialize, Serialize};

pub use crate::decomp::Window;

/// The discrete delta function δ(r) = φ(r_x) φ(r_y) φ(r_z).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Kernel {
    /// Linear hat, 2 nodes per direction (8 per vertex): cheapest.
    Phi2,
    /// Roma–Peskin 3-point, 27 nodes per vertex.
    Phi3,
    /// Peskin's 4-point cosine-free kernel, 64 nodes per vertex: smoothest.
    Phi4,
}

impl Kernel {
    /// From the preset's 2, 3 or 4 (also the support N of a [`Stencil`]).
    pub const fn from_points(n: u8) -> Kernel {
        match n {
            3 => Kernel::Phi3,
            4 => Kernel::Phi4,
            _ => Kernel::Phi2,
        }
    }

    /// Nodes per direction.
    pub fn support(&self) -> usize {
        match self {
            Kernel::Phi2 => 2,
            Kernel::Phi3 => 3,
            Kernel::Phi4 => 4,
        }
    }

    /// φ(r).
    #[inline(always)]
    pub fn phi(&self, r: f64) -> f64 {
        let a = r.abs();
        match self {
            Kernel::Phi2 => (1.0 - a).max(0.0),
            Kernel::Phi3 => {
                if a <= 0.5 {
                    (1.0 + (1.0 - 3.0 * r * r).sqrt()) / 3.0
                } else if a <= 1.5 {
                    (5.0 - 3.0 * a - (-2.0 + 6.0 * a - 3.0 * r * r).max(0.0).sqrt()) / 6.0
                } else {
                    0.0
                }
            }
            Kernel::Phi4 => {
                if a <= 1.0 {
                    (3.0 - 2.0 * a + (1.0 + 4.0 * a - 4.0 * r * r).sqrt()) / 8.0
                } else if a <= 2.0 {
                    (5.0 - 2.0 * a - (-7.0 + 12.0 * a - 4.0 * r * r).max(0.0).sqrt()) / 8.0
                } else {
                    0.0
                }
            }
        }
    }

    /// Visits the z layers a force at height `z` spreads into, with the weights the spreading
    /// gives them (those of [`Stencil::new`]: cut at the walls and renormalised). The x and y
    /// weights sum to one, so this is how a vertex force is shared among the lattice layers.
    pub fn for_each_layer(&self, z: f64, nz: usize, mut f: impl FnMut(usize, f64)) {
        let (k0, top) = (self.first(z), nz as i64 - 1);
        let n = self.support() as i64;
        let sum: f64 = (k0..k0 + n)
            .filter(|k| (0..=top).contains(k))
            .map(|k| self.phi(z - (k as f64 + 0.5)))
            .sum();
        if sum > 0.0 {
            for k in (k0..k0 + n).filter(|k| (0..=top).contains(k)) {
                f(k as usize, self.phi(z - (k as f64 + 0.5)) / sum);
            }
        }
    }

    /// First node index (in node coordinates, before wrapping) of the support around `x`
    /// (a position in lattice units; node i at i + ½).
    #[inline(always)]
    pub fn first(&self, x: f64) -> i64 {
        let r = x - 0.5;
        match self {
            Kernel::Phi2 => r.floor() as i64,
            Kernel::Phi3 => r.round() as i64 - 1,
            Kernel::Phi4 => r.floor() as i64 - 1,
        }
    }
}

/// The nodes and weights of one vertex's kernel, N (the support: 2, 3 or 4) per direction,
/// fixed at compile time so that every loop over the stencil unrolls.
///
/// Next to a wall the nodes beyond it get weight 0 and the index of the nearest plane inside,
/// so every stencil has N³ nodes and the loops need no bounds: a zero weight adds nothing.
#[derive(Clone, Copy, Debug)]
pub struct Stencil<const N: usize> {
    /// Wrapped x indices.
    pub ix: [usize; N],
    /// Wrapped y indices.
    pub iy: [usize; N],
    /// z indices, clamped into the fluid.
    pub iz: [usize; N],
    /// Weights per direction.
    pub wx: [f64; N],
    /// Weights per direction.
    pub wy: [f64; N],
    /// Weights per direction (renormalised at the walls, 0 beyond them).
    pub wz: [f64; N],
}

impl<const N: usize> Stencil<N> {
    /// No nodes yet: every index 0, every weight 0.
    const EMPTY: Self = Stencil {
        ix: [0; N],
        iy: [0; N],
        iz: [0; N],
        wx: [0.0; N],
        wy: [0.0; N],
        wz: [0.0; N],
    };

    /// The stencil of a vertex at `pos` in a box of `size`. Inlined, so that the stencil lives
    /// in registers inside the spreading and interpolation loops.
    #[inline(always)]
    pub fn new(pos: [f64; 3], size: [usize; 3]) -> Self {
        let kernel = const { Kernel::from_points(N as u8) };
        let mut s = Self::EMPTY;
        for (d, (idx, w)) in [
            (0usize, (&mut s.ix, &mut s.wx)),
            (1, (&mut s.iy, &mut s.wy)),
        ] {
            let i0 = kernel.first(pos[d]);
            // One remainder per direction, then step with a wrap (a division costs more than
            // the rest of the stencil for φ2), and none for the usual start inside the box.
            let m = size[d] as i64;
            let mut i = if (0..m).contains(&i0) {
                i0
            } else {
                i0.rem_euclid(m)
            } as usize;
            for m in 0..N {
                w[m] = kernel.phi(pos[d] - (i0.saturating_add(m as i64) as f64 + 0.5));
                idx[m] = i;
                i += 1;
                if i == size[d] {
                    i = 0;
                }
            }
        }
        s.set_z(pos[2], size[2]);
        s
    }

    /// The stencil of a vertex at global `pos` on a local lattice of `size` that holds the
    /// nodes of `win`: the weights of [`Stencil::new`] (the same bits: they depend on the
    /// position and the global node only), local indices, and weight 0 at the nodes the
    /// window does not hold (index 0: a zero weight adds nothing). None when the window holds
    /// none of its nodes.
    #[inline(always)]
    pub fn windowed(pos: [f64; 3], size: [usize; 3], win: &Window) -> Option<Self> {
        let kernel = const { Kernel::from_points(N as u8) };
        let mut s = Self::EMPTY;
        for (d, (idx, w)) in [
            (0usize, (&mut s.ix, &mut s.wx)),
            (1, (&mut s.iy, &mut s.wy)),
        ] {
            let i0 = kernel.first(pos[d]);
            let mut held = false;
            for m in 0..N {
                let g = i0.saturating_add(m as i64);
                if let Some(l) = win.local(d, g) {
                    w[m] = kernel.phi(pos[d] - (g as f64 + 0.5));
                    idx[m] = l;
                    held = true;
                }
            }
            if !held {
                return None;
            }
        }
        s.set_z(pos[2], size[2]);
        Some(s)
    }

    /// The z indices and weights: cut at the walls, renormalised.
    #[inline(always)]
    fn set_z(&mut self, z: f64, nz: usize) {
        let kernel = const { Kernel::from_points(N as u8) };
        let s = self;
        let (k0, top) = (kernel.first(z), nz as i64 - 1);
        let mut sum = 0.0;
        for m in 0..N {
            // Saturating: a vertex at an infinite z (a run blown up) stays in its slab's planes.
            let k = k0.saturating_add(m as i64);
            if (0..=top).contains(&k) {
                s.wz[m] = kernel.phi(z - (k as f64 + 0.5));
                sum += s.wz[m];
            }
            s.iz[m] = k.clamp(0, top) as usize;
        }
        if sum > 0.0 {
            for m in 0..N {
                s.wz[m] /= sum;
            }
        }
    }

    /// Visits every node of the stencil with its linear index and weight.
    #[inline]
    pub fn for_each(&self, size: [usize; 3], mut f: impl FnMut(usize, f64)) {
        let (nx, ny) = (size[0], size[1]);
        for c in 0..N {
            for b in 0..N {
                let wyz = self.wy[b] * self.wz[c];
                let row = nx * (self.iy[b] + ny * self.iz[c]);
                for a in 0..N {
                    f(self.ix[a] + row, self.wx[a] * wyz);
                }
            }
        }
    }
}

/// One part of a spreading buffer: SLAB planes of interleaved force and the rows written.
type Part = (Vec<[f64; 3]>, Vec<bool>);

thread_local! {
    /// Per thread: three parts of a spreading run's buffer, kept zero between slabs: the slab's
    /// own planes, and the overflow into the next slab's planes, two parts used in turn (the
    /// one the slab before filled is the carry added to this slab's own).
    static SPREAD_BUF: std::cell::RefCell<[Part; 3]> = const {
        std::cell::RefCell::new([(Vec::new(), Vec::new()), (Vec::new(), Vec::new()), (Vec::new(), Vec::new())])
    };
}

/// Planes per slab: at least the widest support, so a vertex binned to slab s (by its first z
/// node) writes only into slabs s and s + 1.
const SLAB: usize = 4;

/// The immersed-boundary work of one step, kept between steps: vertices binned into slabs of
/// `SLAB` (4) z planes and the force-field rows (y, z) the last spreading wrote.
///
/// Spreading runs over runs of slabs in parallel, each run slab by slab: a slab's vertices
/// write only into its own planes and the next slab's, so once slab s is spread its planes are
/// final and go to the field in one pass, as the sum of the slab's own part and the carry from
/// slab s − 1 (each summed in vertex order). A run's last carry waits in a halo and is added
/// after all runs: a float sum of two terms is the same either way round, so every node gets
/// the same bits for any thread count and any split into runs.
#[derive(Debug, Default)]
pub struct Coupler {
    /// Vertex indices by slab, in vertex order within a slab.
    order: Vec<u32>,
    /// Start of each slab's vertices in `order` (slabs + 1 entries).
    starts: Vec<usize>,
    /// Rows j + ny·k that hold spread force (and so need the velocity).
    rows: Vec<bool>,
    /// Position of every vertex in `order`.
    pos_of: Vec<u32>,
    /// Per spreading run: the carry of its last slab into the next run's first, kept zero.
    halos: Vec<Part>,
    /// Lattice velocity, every node (filled by the fluid's step on the rows in `rows`).
    u: Vec<[f64; 3]>,
}

/// How many vertices ahead interpolation prefetches the lattice velocity.
const PREFETCH: usize = 8;

/// Slabs per run of spreading and interpolation: a few runs per thread.
fn slabs_per_run(slabs: usize) -> usize {
    slabs.div_ceil(4 * rayon::current_num_threads()).max(1)
}

impl Coupler {
    /// Bytes kept between steps for `vertices` vertices in a box of `size`: per vertex its slab
    /// order and its place in it; per node the lattice velocity; per thread and per spreading
    /// run a buffer of `SLAB` planes (three per thread).
    pub fn memory_bytes(size: [usize; 3], vertices: usize) -> usize {
        let [nx, ny, nz] = size;
        let slabs = nz.div_ceil(SLAB);
        let buffers = 3 * rayon::current_num_threads() + slabs.div_ceil(slabs_per_run(slabs));
        vertices * (4 + 4) + nx * ny * nz * 24 + ny * nz + buffers * SLAB * nx * ny * 25
    }

    /// Where the fluid's step leaves the lattice velocity for [`Coupler::interpolate`]: the rows
    /// the last spreading wrote (r = j + ny·k; the vertices' stencils cover exactly these) and
    /// the velocity of every node of a box of `nodes` (for
    /// [`crate::fluid::Fluid::step_with_velocity`]).
    ///
    /// # Panics
    /// Before the first [`Coupler::spread`].
    pub fn velocity_out(&mut self, nodes: usize) -> (&[bool], &mut [[f64; 3]]) {
        assert!(!self.rows.is_empty(), "velocity_out: spread first");
        self.u.resize(nodes, [0.0; 3]);
        (&self.rows, &mut self.u)
    }

    /// Zeroes the force left by the last spreading and adds the vertex forces to the field:
    /// F(x) = Σ_v F_v δ(x − X_v). On a new `Coupler` the whole field is zeroed first (so a field
    /// of unknown content, e.g. after a restore, is fine).
    #[allow(clippy::too_many_arguments)]
    pub fn spread(
        &mut self,
        kernel: Kernel,
        size: [usize; 3],
        positions: &[[f64; 3]],
        forces: &[[f64; 3]],
        fx: &mut [f64],
        fy: &mut [f64],
        fz: &mut [f64],
    ) {
        self.spread_in(kernel, size, None, positions, forces, [fx, fy, fz]);
    }

    /// [`Coupler::spread`] on a local lattice of `size` that holds the nodes of `win` (None:
    /// the whole box): each node gets the terms of the vertices whose stencil reaches it, in
    /// the order and with the bits of the whole box.
    pub fn spread_in(
        &mut self,
        kernel: Kernel,
        size: [usize; 3],
        win: Option<&Window>,
        positions: &[[f64; 3]],
        forces: &[[f64; 3]],
        [fx, fy, fz]: [&mut [f64]; 3],
    ) {
        match kernel {
            Kernel::Phi2 => self.spread_n::<2>(size, win, positions, forces, fx, fy, fz),
            Kernel::Phi3 => self.spread_n::<3>(size, win, positions, forces, fx, fy, fz),
            Kernel::Phi4 => self.spread_n::<4>(size, win, positions, forces, fx, fy, fz),
        }
    }

    /// [`Coupler::spread_in`] with the kernel of support N.
    #[allow(clippy::too_many_arguments)]
    fn spread_n<const N: usize>(
        &mut self,
        size: [usize; 3],
        win: Option<&Window>,
        positions: &[[f64; 3]],
        forces: &[[f64; 3]],
        fx: &mut [f64],
        fy: &mut [f64],
        fz: &mut [f64],
    ) {
        let kernel = const { Kernel::from_points(N as u8) };
        use rayon::prelude::*;
        let [nx, ny, nz] = size;
        let (layer, n) = (nx * ny, nx * ny * nz);
        assert!(
            fx.len() == n && fy.len() == n && fz.len() == n && forces.len() == positions.len(),
            "spread: the force field must hold {n} nodes and every vertex a force"
        );
        if self.rows.len() != ny * nz {
            fx.par_iter_mut().for_each(|v| *v = 0.0);
            fy.par_iter_mut().for_each(|v| *v = 0.0);
            fz.par_iter_mut().for_each(|v| *v = 0.0);
            self.rows = vec![false; ny * nz];
        }
        self.bin(kernel, size, positions);
        let (order, starts) = (&self.order[..], &self.starts[..]);
        let slabs = starts.len() - 1;
        let per = slabs_per_run(slabs);
        let runs = slabs.div_ceil(per);
        self.halos.resize_with(runs, Default::default);
        let (part, part_rows) = (SLAB * layer, SLAB * ny);
        let (span, span_rows) = (per * part, per * part_rows);
        // Moves the rows of one slab's planes into the field, as the sum of the slab's own part
        // and the carry from the slab before, leaving both zero; rows written by neither are
        // zeroed where the last step wrote them.
        fn emit(
            nx: usize,
            own: &mut Part,
            carry: &mut Part,
            field: [&mut [f64]; 3],
            dirty: &mut [bool],
        ) {
            let [gx, gy, gz] = field;
            for (r, dirty) in dirty.iter_mut().enumerate() {
                let row = r * nx..(r + 1) * nx;
                let o = std::mem::take(&mut own.1[r]);
                let c = std::mem::take(&mut carry.1[r]);
                let (x, y, z) = (
                    &mut gx[row.clone()],
                    &mut gy[row.clone()],
                    &mut gz[row.clone()],
                );
                let mut put = |src: &mut [[f64; 3]]| {
                    for (i, n) in src.iter_mut().enumerate() {
                        (x[i], y[i], z[i]) = std::mem::take(n).into();
                    }
                };
                match (o, c) {
                    (true, true) => {
                        let (src, cr) = (&mut own.0[row.clone()], &mut carry.0[row]);
                        for (i, (n, m)) in src.iter_mut().zip(cr.iter_mut()).enumerate() {
                            let ([a, b, e], [d, g, h]) = (std::mem::take(n), std::mem::take(m));
                            (x[i], y[i], z[i]) = (d + a, g + b, h + e);
                        }
                    }
                    (true, false) => put(&mut own.0[row]),
                    (false, true) => put(&mut carry.0[row]),
                    (false, false) => {
                        if *dirty {
                            x.fill(0.0);
                            y.fill(0.0);
                            z.fill(0.0);
                        }
                    }
                }
                *dirty = o || c;
            }
        }
        fx.par_chunks_mut(span)
            .zip(fy.par_chunks_mut(span))
            .zip(fz.par_chunks_mut(span))
            .zip(self.rows.par_chunks_mut(span_rows))
            .zip(self.halos.par_iter_mut())
            .enumerate()
            .for_each(|(run, ((((gx, gy), gz), gr), halo))| {
                let (s0, s1) = (run * per, (run * per + per).min(slabs));
                SPREAD_BUF.with_borrow_mut(|parts| {
                    for p in parts.iter_mut() {
                        p.0.resize(part, [0.0; 3]);
                        p.1.resize(part_rows, false);
                    }
                    let [own, odd, even] = parts;
                    for s in s0..s1 {
                        // The overflow part alternates, so the carry of slab s − 1 is the other.
                        let (over, carry) = if s % 2 == 0 {
                            (&mut *odd, &mut *even)
                        } else {
                            (&mut *even, &mut *odd)
                        };
                        let plane0 = s * SLAB;
                        for &v in &order[starts[s]..starts[s + 1]] {
                            let v = v as usize;
                            let st = match win {
                                None => Stencil::<N>::new(positions[v], size),
                                Some(w) => match Stencil::<N>::windowed(positions[v], size, w) {
                                    Some(st) => st,
                                    None => continue,
                                },
                            };
                            let f = forces[v];
                            // The x weights and the force per value of the stencil's N
                            // interleaved nodes, for rows that do not wrap in x: their 3N
                            // values are contiguous, and the loop over them vectorises (the
                            // same products and sums as node by node).
                            let (mut wl, mut fl) = ([0.0; 12], [0.0; 12]);
                            for a in 0..N {
                                for k in 0..3 {
                                    (wl[3 * a + k], fl[3 * a + k]) = (st.wx[a], f[k]);
                                }
                            }
                            let straight = st.ix[N - 1] == st.ix[0] + N - 1;
                            for c in 0..N {
                                let p = st.iz[c] - plane0;
                                let (buf, touched, p) = if p < SLAB {
                                    (&mut own.0, &mut own.1, p)
                                } else {
                                    (&mut over.0, &mut over.1, p - SLAB)
                                };
                                for b in 0..N {
                                    let r = st.iy[b] + ny * p;
                                    touched[r] = true;
                                    let wyz = st.wy[b] * st.wz[c];
                                    let row = r * nx;
                                    if straight {
                                        let i = st.ix[0] + row;
                                        let d = buf[i..i + N].as_flattened_mut();
                                        for l in 0..3 * N {
                                            d[l] += (wl[l] * wyz) * fl[l];
                                        }
                                        continue;
                                    }
                                    for a in 0..N {
                                        let (i, w) = (st.ix[a] + row, st.wx[a] * wyz);
                                        let n = &mut buf[i];
                                        n[0] += w * f[0];
                                        n[1] += w * f[1];
                                        n[2] += w * f[2];
                                    }
                                }
                            }
                        }
                        let rows0 = (s - s0) * part_rows;
                        let rows1 = (rows0 + part_rows).min(gr.len());
                        let (a, b) = (rows0 * nx, rows1 * nx);
                        emit(
                            nx,
                            own,
                            carry,
                            [&mut gx[a..b], &mut gy[a..b], &mut gz[a..b]],
                            &mut gr[rows0..rows1],
                        );
                    }
                    // The last slab's overflow belongs to the next run's first slab.
                    if s1 < slabs {
                        let over = if (s1 - 1) % 2 == 0 { odd } else { even };
                        std::mem::swap(over, halo);
                        over.0.resize(part, [0.0; 3]);
                        over.1.resize(part_rows, false);
                    }
                });
            });
        // Each halo into the first slab of the run after it (disjoint planes: in parallel).
        if runs > 1 {
            let (o, r) = (per * part, per * part_rows);
            fx[o..]
                .par_chunks_mut(span)
                .zip(fy[o..].par_chunks_mut(span))
                .zip(fz[o..].par_chunks_mut(span))
                .zip(self.rows[r..].par_chunks_mut(span_rows))
                .zip(self.halos.par_iter_mut())
                .for_each(|((((gx, gy), gz), gr), halo)| {
                    let rows = part_rows.min(gr.len());
                    for (r, dirty) in gr[..rows].iter_mut().enumerate() {
                        if std::mem::take(&mut halo.1[r]) {
                            let row = r * nx..(r + 1) * nx;
                            let (x, y, z) = (
                                &mut gx[row.clone()],
                                &mut gy[row.clone()],
                                &mut gz[row.clone()],
                            );
                            for (i, n) in halo.0[row].iter_mut().enumerate() {
                                let [a, b, c] = std::mem::take(n);
                                x[i] += a;
                                y[i] += b;
                                z[i] += c;
                            }
                            *dirty = true;
                        }
                    }
                });
        }
    }

    /// Sorts the vertices into slabs by the first z node of their support (counting sort, so
    /// vertex order within a slab: a cell's vertices stay together, which measured faster than
    /// sorting by row, where neighbouring vertices wait on each other's writes to shared nodes).
    /// Counted and placed in parallel over fixed chunks of vertices: a chunk's vertices of a
    /// slab go after those of the chunks before it, which is the serial order.
    fn bin(&mut self, kernel: Kernel, size: [usize; 3], positions: &[[f64; 3]]) {
        use rayon::prelude::*;
        let nz = size[2];
        let slabs = nz.div_ceil(SLAB);
        let slab_of = |p: &[f64; 3]| (kernel.first(p[2]).clamp(0, nz as i64 - 1) as usize) / SLAB;
        // Any fixed chunk length gives the serial order; 2^15 makes a few chunks per thread at
        // the paper's load (556 k vertices).
        let chunk = 1 << 15;
        let mut next: Vec<Vec<usize>> = positions
            .par_chunks(chunk)
            .map(|ps| {
                let mut count = vec![0usize; slabs];
                for p in ps {
                    count[slab_of(p)] += 1;
                }
                count
            })
            .collect();
        // Each chunk's first place per slab: slab by slab, chunk by chunk.
        self.starts.clear();
        let mut at = 0;
        for s in 0..slabs {
            self.starts.push(at);
            for c in next.iter_mut() {
                (c[s], at) = (at, at + c[s]);
            }
        }
        self.starts.push(at);
        self.pos_of.resize(positions.len(), 0);
        self.pos_of
            .par_chunks_mut(chunk)
            .zip(positions.par_chunks(chunk))
            .zip(next.par_iter_mut())
            .for_each(|((pos_of, ps), next)| {
                for (k, p) in pos_of.iter_mut().zip(ps) {
                    let s = slab_of(p);
                    *k = next[s] as u32;
                    next[s] += 1;
                }
            });
        self.order.resize(positions.len(), 0);
        for (v, &k) in self.pos_of.iter().enumerate() {
            self.order[k as usize] = v as u32;
        }
    }

    /// Interpolates the lattice velocity that the fluid's step left in [`Coupler::velocity_out`]
    /// to every vertex, U_v = Σ_x u(x) δ(x − X_v). The positions must be those of the last
    /// [`Coupler::spread`] (the velocity is there only on the rows it wrote).
    ///
    /// Slab by slab in the spreading's vertex order (a cell's vertices together, so neighbouring
    /// vertices read the same cache lines), runs of slabs in parallel; each vertex sums its nodes
    /// in a fixed order, so the result is the same for any thread count.
    pub fn interpolate(
        &mut self,
        kernel: Kernel,
        size: [usize; 3],
        positions: &[[f64; 3]],
        out: &mut [[f64; 3]],
    ) {
        self.interpolate_in(kernel, size, None, positions, out);
    }

    /// [`Coupler::interpolate`] on a local lattice of `size` that holds the nodes of the
    /// window, for the vertices flagged in its mask only (the others' `out` is left as it is):
    /// the same bits as in the whole box where the local velocity is right.
    pub fn interpolate_in(
        &mut self,
        kernel: Kernel,
        size: [usize; 3],
        part: Option<(&Window, &[bool])>,
        positions: &[[f64; 3]],
        out: &mut [[f64; 3]],
    ) {
        match kernel {
            Kernel::Phi2 => self.interpolate_n::<2>(size, part, positions, out),
            Kernel::Phi3 => self.interpolate_n::<3>(size, part, positions, out),
            Kernel::Phi4 => self.interpolate_n::<4>(size, part, positions, out),
        }
    }

    /// [`Coupler::interpolate_in`] with the kernel of support N.
    fn interpolate_n<const N: usize>(
        &mut self,
        size: [usize; 3],
        part: Option<(&Window, &[bool])>,
        positions: &[[f64; 3]],
        out: &mut [[f64; 3]],
    ) {
        use rayon::prelude::*;
        let [nx, ny, nz] = size;
        let layer = nx * ny;
        assert!(
            self.rows.len() == ny * nz
                && self.u.len() == layer * nz
                && out.len() == positions.len()
                && self.order.len() == positions.len()
                && part.is_none_or(|(_, serve)| serve.len() == positions.len()),
            "interpolate: call spread at the same positions first, and step the fluid into velocity_out"
        );
        let (order, starts, u) = (&self.order[..], &self.starts[..], &self.u[..]);
        let slabs = starts.len() - 1;
        let per = slabs_per_run(slabs);
        // `out`, written by the runs at the vertices of their own slabs: each vertex is in
        // exactly one slab, so no two runs write the same element.
        let dst = crate::SharedPtr(out.as_mut_ptr());
        let kernel = const { Kernel::from_points(N as u8) };
        // The first node of the stencil of the vertex at `p` (wrapped in x and y, clamped in z).
        let corner = |p: &[f64; 3]| {
            let i = kernel.first(p[0]).rem_euclid(nx as i64) as usize;
            let j = kernel.first(p[1]).rem_euclid(ny as i64) as usize;
            let k = kernel.first(p[2]).clamp(0, nz as i64 - 1) as usize;
            i + nx * (j + ny * k)
        };
        (0..slabs).into_par_iter().step_by(per).for_each(|s0| {
            let mine = &order[starts[s0]..starts[(s0 + per).min(slabs)]];
            for (k, &v) in mine.iter().enumerate() {
                if part.is_some_and(|(_, serve)| !serve[v as usize]) {
                    continue;
                }
                // The velocity is mostly in memory (written by the fluid's sweep): for φ2 ask
                // for the rows of the vertex PREFETCH places ahead (bench ibm: 17 → 12–14 ms).
                // Wider kernels' neighbouring vertices share most of their rows, and there the
                // prefetches measured no gain.
                #[cfg(target_arch = "x86_64")]
                if let Some(&w) = mine.get(k + PREFETCH).filter(|_| N == 2 && part.is_none()) {
                    let at = corner(&positions[w as usize]);
                    for c in 0..N {
                        for b in 0..N {
                            let r = at + b * nx + c * layer;
                            for a in [r, r + N - 1] {
                                // SAFETY: a prefetch is a hint; it never faults.
                                unsafe {
                                    std::arch::x86_64::_mm_prefetch::<
                                        { std::arch::x86_64::_MM_HINT_T0 },
                                    >(
                                        u.as_ptr().wrapping_add(a) as *const i8
                                    );
                                }
                            }
                        }
                    }
                }
                let st = match part {
                    None => Stencil::<N>::new(positions[v as usize], size),
                    // A served vertex's stencil lies in the window (`Decomp::owner_of`).
                    Some((w, _)) => match Stencil::<N>::windowed(positions[v as usize], size, w) {
                        Some(st) => st,
                        None => continue,
                    },
                };
                let mut acc = [0.0; 3];
                for c in 0..N {
                    for b in 0..N {
                        let wyz = st.wy[b] * st.wz[c];
                        let row = st.iz[c] * layer + st.iy[b] * nx;
                        for a in 0..N {
                            let (u, w) = (&u[st.ix[a] + row], st.wx[a] * wyz);
                            acc[0] += w * u[0];
                            acc[1] += w * u[1];
                            acc[2] += w * u[2];
                        }
                    }
                }
                // SAFETY: `v` < out.len() (checked: order holds every vertex once) and no
                // other run holds it.
                unsafe { *dst.at(v as usize) = acc };
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KERNELS: [Kernel; 3] = [Kernel::Phi2, Kernel::Phi3, Kernel::Phi4];

    /// Every node of the stencil of a vertex at `pos` with its linear index and weight, the
    /// kernel chosen at run time.
    fn for_each_node(k: Kernel, pos: [f64; 3], size: [usize; 3], f: impl FnMut(usize, f64)) {
        match k {
            Kernel::Phi2 => Stencil::<2>::new(pos, size).for_each(size, f),
            Kernel::Phi3 => Stencil::<3>::new(pos, size).for_each(size, f),
            Kernel::Phi4 => Stencil::<4>::new(pos, size).for_each(size, f),
        }
    }

    /// A vertex blown to an infinite or huge coordinate (a run that exploded, timed by the cost
    /// calibration) spreads without a panic, in a box taller than one slab: its stencil's z
    /// planes stay inside the box and in its own slab's.
    #[test]
    fn a_vertex_at_infinity_spreads_without_a_panic() {
        let size = [8, 8, 3 * SLAB + 5];
        let n = size.iter().product::<usize>();
        let positions = vec![
            [3.2, 4.1, f64::INFINITY],
            [1e300, -1e300, 1e300],
            [2.0, 2.0, f64::NEG_INFINITY],
            [f64::NAN, 1.0, 2.0],
            [3.0, 3.0, 7.5],
        ];
        let forces = vec![[1e-3; 3]; positions.len()];
        for k in KERNELS {
            let mut c = Coupler::default();
            let (mut fx, mut fy, mut fz) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            c.spread(k, size, &positions, &forces, &mut fx, &mut fy, &mut fz);
        }
    }

    /// The layer weights are the stencil's weights summed over each z layer, walls included
    /// (round-off: the stencil multiplies x, y and z weights that each sum to one).
    #[test]
    fn layer_weights_are_the_stencils() {
        let size = [8, 8, 12];
        for k in KERNELS {
            for t in 0..60 {
                let z = 0.05 + t as f64 * 0.2;
                let mut stencil = [0.0; 12];
                for_each_node(k, [3.3, 4.7, z], size, |i, w| stencil[i / 64] += w);
                let mut layers = [0.0; 12];
                k.for_each_layer(z, 12, |l, w| layers[l] += w);
                for (a, b) in stencil.iter().zip(&layers) {
                    assert!(
                        (a - b).abs() < 1e-14,
                        "{k:?} z={z}: {stencil:?} vs {layers:?}"
                    );
                }
            }
        }
    }

    /// Every kernel's weights sum to one and have zero first moment (Peskin's conditions), so
    /// constant and linear fields interpolate exactly away from the walls. Round-off only.
    #[test]
    fn moments() {
        for k in KERNELS {
            for t in 0..50 {
                let x = 10.0 + t as f64 / 50.0;
                // The x weights: the nodes of one x-row of the stencil (y and z weights summed).
                let mut wx = [0.0; 32];
                for_each_node(k, [x, x, x], [32, 32, 32], |i, w| wx[i % 32] += w);
                let (mut m0, mut m1) = (0.0, 0.0);
                for (i, w) in wx.iter().enumerate() {
                    m0 += w;
                    m1 += w * (i as f64 + 0.5 - x);
                }
                assert!((m0 - 1.0).abs() < 1e-14, "{k:?} x={x} sum {m0}");
                assert!(m1.abs() < 1e-14, "{k:?} x={x} first moment {m1}");
            }
        }
    }

    /// A vertex's own share of the force it spreads, Σ φ² over its stencil, sets how hard the
    /// lattice answers a force in one step (the explicit limit of stiff membrane modes). φ3 and
    /// φ4 satisfy Peskin's condition Σ φ² = const (1/2 and 3/8 per direction: the answer does
    /// not depend on where the vertex sits); φ2's runs from 1/2 between nodes to 1 on a node.
    #[test]
    fn self_weight_per_direction() {
        let sq = |k: Kernel, x: f64| (0..8).map(|i| k.phi(x - (i as f64 + 0.5)).powi(2)).sum();
        for t in 0..=40 {
            let x = 3.5 + t as f64 / 40.0;
            let s2: f64 = sq(Kernel::Phi2, x);
            let d = x - 3.5;
            assert!(
                (s2 - (d * d + (1.0 - d) * (1.0 - d))).abs() < 1e-14,
                "φ2 at {x}: {s2}"
            );
            let s3: f64 = sq(Kernel::Phi3, x);
            assert!((s3 - 0.5).abs() < 1e-14, "φ3 at {x}: {s3}");
            let s4: f64 = sq(Kernel::Phi4, x);
            assert!((s4 - 0.375).abs() < 1e-14, "φ4 at {x}: {s4}");
        }
    }

    /// A linear velocity field u = (a + b z, c y, 0) interpolates exactly away from the walls,
    /// for every kernel, also across the periodic x boundary (round-off tolerance).
    #[test]
    fn linear_field_exact() {
        let size = [8, 12, 20];
        for k in KERNELS {
            let pos = vec![[0.2, 5.3, 9.7], [7.9, 6.1, 4.4]];
            let mut out = vec![[0.0; 3]; 2];
            let mut ib = Coupler::default();
            let mut f = vec![vec![0.0; 8 * 12 * 20]; 3];
            let [fx, fy, fz] = &mut f[..] else {
                unreachable!()
            };
            ib.spread(k, size, &pos, &[[0.0; 3]; 2], fx, fy, fz);
            let (_, u) = ib.velocity_out(8 * 12 * 20);
            for (n, u) in u.iter_mut().enumerate() {
                let (y, z) = ((n / 8) % 12, n / (8 * 12));
                *u = [0.3 + 0.01 * (z as f64 + 0.5), 0.02 * (y as f64 + 0.5), 0.0];
            }
            ib.interpolate(k, size, &pos, &mut out);
            for (p, u) in pos.iter().zip(&out) {
                assert!((u[0] - (0.3 + 0.01 * p[2])).abs() < 1e-14, "{k:?} {u:?}");
                assert!((u[1] - 0.02 * p[1]).abs() < 1e-14, "{k:?} {u:?}");
            }
        }
    }

    /// Spread force equals the vertex force to round-off, also next to a wall where the
    /// support is cut and renormalised, and across the periodic boundaries.
    #[test]
    fn spread_conserves_force() {
        let size = [6, 6, 10];
        let n = 360;
        for k in KERNELS {
            let pos = vec![[0.1, 5.95, 0.3], [3.0, 3.0, 9.9], [2.2, 0.4, 5.0]];
            let f = vec![[1.0, -2.0, 0.5], [0.3, 0.7, -1.1], [-0.4, 0.1, 2.0]];
            let (mut fx, mut fy, mut fz) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            Coupler::default().spread(k, size, &pos, &f, &mut fx, &mut fy, &mut fz);
            let tot = [
                fx.iter().sum::<f64>(),
                fy.iter().sum::<f64>(),
                fz.iter().sum::<f64>(),
            ];
            let want = [0.9, -1.2, 1.4];
            for d in 0..3 {
                assert!((tot[d] - want[d]).abs() < 1e-14, "{k:?} {tot:?}");
            }
        }
    }

    /// The slab-parallel spreading equals a plain serial sum over the vertices (to round-off:
    /// only the order of the additions differs), is bit-identical with 1 and 3 threads, and a
    /// second spreading at other positions leaves nothing of the first behind.
    #[test]
    fn spread_parallel_matches_serial() {
        let size = [10, 9, 23];
        let n = 10 * 9 * 23;
        let mut r = crate::membrane::mesh::SplitMix64(7);
        let mut cloud = |m: usize| -> Vec<[f64; 3]> {
            (0..m)
                .map(|_| {
                    [
                        r.next_f64() * 10.0,
                        r.next_f64() * 9.0,
                        r.next_f64() * 23.6 - 0.3,
                    ]
                })
                .collect()
        };
        let (p1, p2, f) = (cloud(400), cloud(300), cloud(400));
        for k in KERNELS {
            let mut want = vec![vec![0.0; n]; 3];
            for (p, g) in p2.iter().zip(&f) {
                for_each_node(k, *p, size, |i, w| {
                    for d in 0..3 {
                        want[d][i] += w * g[d];
                    }
                });
            }
            let mut got = Vec::new();
            for threads in [1, 3] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let mut ib = Coupler::default();
                let mut ff = vec![vec![f64::NAN; n]; 3];
                pool.install(|| {
                    let [fx, fy, fz] = &mut ff[..] else {
                        unreachable!()
                    };
                    ib.spread(k, size, &p1, &f, fx, fy, fz);
                    ib.spread(k, size, &p2, &f[..300], fx, fy, fz);
                });
                for d in 0..3 {
                    for i in 0..n {
                        assert!((ff[d][i] - want[d][i]).abs() < 1e-13, "{k:?} node {i}");
                    }
                }
                got.push(ff);
            }
            assert!(
                got[0] == got[1],
                "{k:?}: the thread count changed the spread force"
            );
        }
    }

    /// The velocity a step leaves behind (most planes taken inside the sweep, the runs' edge
    /// planes and the wall planes after it) is `Fluid::velocity` after the step, bit for bit,
    /// in both layouts, both precisions and for any thread count, on the flagged rows only.
    #[test]
    fn step_velocity_matches_nodes() {
        use crate::fluid::{Fluid, FluidParams, InitialFlow, Precision};
        // nz = 40 gives several runs of planes with 2 or more threads; nz = 3 one run
        // with no plane inside it. nx = 9 and 13: rows with one and two register blocks of
        // four nodes and a tail; nx = 5: the end nodes only.
        for (size, threads) in [
            ([9, 6, 40], 2),
            ([13, 6, 40], 3),
            ([9, 6, 40], 1),
            ([5, 4, 3], 2),
        ] {
            let [nx, ny, nz] = size;
            let n = nx * ny * nz;
            let rows: Vec<bool> = (0..ny * nz).map(|r| r % 5 != 3).collect();
            for precision in [Precision::F64, Precision::F32] {
                let params = FluidParams {
                    precision,
                    ..Default::default()
                };
                let mut fl = Fluid::new(size, &params, 0.05, true, InitialFlow::Couette);
                let ff = fl.force_field_mut().unwrap();
                for i in 0..n {
                    ff.fx[i] = 1e-4 * (i % 7) as f64;
                    ff.fy[i] = 3e-5 * (i % 3) as f64;
                    ff.fz[i] = -2e-4 * (i % 5) as f64;
                }
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                for _ in 0..3 {
                    let mut u = vec![[7.0; 3]; n];
                    pool.install(|| fl.step_with_velocity(&rows, &mut u));
                    for (i, ui) in u.iter().enumerate() {
                        let want = if rows[i / nx] {
                            fl.velocity(i)
                        } else {
                            [7.0; 3]
                        };
                        assert!(
                            want == *ui,
                            "{size:?} {threads} threads {precision:?} node {i}: {ui:?} vs {want:?}"
                        );
                    }
                }
            }
        }
    }
}
