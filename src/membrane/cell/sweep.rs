//! The force and energy sweeps of one cell: normals and metrics, bending, forces.

use super::*;

impl CellModel {
    /// Total area and enclosed volume of the shape `x` (the same arithmetic as the force pass).
    pub fn area_volume(&self, x: &[[f64; 3]]) -> (f64, f64) {
        assert_eq!(x.len(), self.n_vertices, "positions of one cell expected");
        SCRATCH.with(|cell| {
            let mut s = cell.borrow_mut();
            s.prepare(self.triangles.len(), self.edges.len());
            let mut xs = std::mem::take(&mut s.xs);
            load_positions(&mut xs, x);
            let r = self.normal_sweep(&xs, &mut s);
            s.xs = xs;
            r
        })
    }

    /// Adds the membrane forces F_v = −∂E/∂x_v of the shape `x` into `f` and returns the total
    /// energy. `x` and `f` hold this cell's vertices only. Allocation-free after the first call
    /// on a thread (a per-thread scratch holds the cached normals and edge factors).
    ///
    /// Sweeps: (1) over the triangles for the normals N = e1 × e2, 1/|N|, the metric
    /// g11 = e1·e1, g12 = e1·e2, g22 = e2·e2, the area and the volume (vectorised gathers);
    /// (2) over the edges for the bending energy and one scalar per edge,
    /// q = 2√3 κ_B (θ − θ^eq)/|e|; (3) over the triangles for all forces at once — shear,
    /// −tension ∇A, −pressure ∇V (the totals now known) and bending, which acts on each
    /// triangle's corners along its normal with weights built from the q of its three edges —
    /// as five scalars per triangle from a branch-free vectorised loop over a block, then
    /// scatter-added into per-vertex padded accumulators (see `force_sweep`). Where the CPU has
    /// AVX-512, sweep (1) runs as an eight-lane kernel with the gathers in registers; where it
    /// has AVX2, sweeps (1) and (2) run as four-lane kernels with the same bits as the portable
    /// loops (sweep (2) also on AVX-512 CPUs).
    pub fn forces(&self, x: &[[f64; 3]], f: &mut [[f64; 3]]) -> f64 {
        assert_eq!(x.len(), self.n_vertices, "positions of one cell expected");
        assert_eq!(f.len(), self.n_vertices, "forces of one cell expected");
        let p = &self.params;
        let on = self.terms_on();
        if on == [false; 4] {
            return 0.0;
        }
        SCRATCH.with(|cell| {
            let mut scratch = cell.borrow_mut();
            let s = &mut *scratch;
            s.prepare(self.triangles.len(), self.edges.len());
            s.clear_acc(self.n_vertices);
            // A sequential copy of the positions first: the sweeps gather vertices in mesh
            // order, which the hardware prefetcher cannot follow when x is not in cache.
            let mut xs = std::mem::take(&mut s.xs);
            load_positions(&mut xs, x);
            let x = &xs[..];
            // Edge vectors and normals for all terms, the totals A and V for the penalties.
            let (a, v) = self.normal_sweep_with(x, s, true);
            let (mut energy, tension, pressure) = self.penalties(a, v);
            if on[3] {
                energy += self.bending_sweep(x, s);
                if p.fold_barrier != 0.0 {
                    energy += self.fold_sweep(x, s);
                }
            }
            energy += match p.shear_law {
                ShearLaw::Skalak => self.force_sweep_any(&p.skalak(), on, x, s, tension, pressure),
                ShearLaw::NeoHookean => {
                    self.force_sweep_any(&p.neo_hookean(), on, x, s, tension, pressure)
                }
            };
            for (fv, a) in f.iter_mut().zip(&s.acc) {
                *fv = [fv[0] + a.0[0], fv[1] + a.0[1], fv[2] + a.0[2]];
            }
            s.xs = xs;
            energy
        })
    }

    /// Which terms have a non-zero modulus: [shear, area, volume, bending].
    pub(super) fn terms_on(&self) -> [bool; 4] {
        let p = &self.params;
        [
            p.shear_active(),
            p.kappa_a != 0.0,
            p.kappa_v != 0.0,
            p.kappa_b != 0.0 || p.fold_barrier != 0.0,
        ]
    }

    /// The global area and volume penalties at total area `a` and volume `v`, each if on:
    /// (their energy, the tension, the pressure); 0 for a term that is off.
    pub(super) fn penalties(&self, a: f64, v: f64) -> (f64, f64, f64) {
        let p = &self.params;
        let mut energy = 0.0;
        let (mut tension, mut pressure) = (0.0, 0.0);
        if p.kappa_a != 0.0 {
            energy += p.area().energy(a, self.area0);
            tension = p.area().tension(a, self.area0);
        }
        if p.kappa_v != 0.0 {
            energy += p.volume().energy(v, self.volume0);
            pressure = p.volume().pressure(v, self.volume0);
        }
        (energy, tension, pressure)
    }

    /// Sweep 1: caches N = e1 × e2 (padded, for the edge gather), 1/|N| and the metric per
    /// triangle and returns (area, volume), the volume as Σ_t (x_0 − x_ref)·N_t/6 with x_ref the cell's first
    /// vertex.
    pub(super) fn normal_sweep(&self, x: &[Acc], s: &mut Scratch) -> (f64, f64) {
        self.normal_sweep_with(x, s, true)
    }

    /// `normal_sweep`, with a vector kernel where `simd` and the CPU allow (else portable).
    pub(super) fn normal_sweep_with(&self, x: &[Acc], s: &mut Scratch, simd: bool) -> (f64, f64) {
        let xr = x[0].0;
        let last = x.len() - 1;
        let nt = self.tri.len();
        let mut acc_a = [0.0; LANES];
        let mut acc_v = [0.0; LANES];
        let mut start = 0;
        #[cfg(target_arch = "x86_64")]
        if simd && has_avx512() {
            // SAFETY: the CPU supports the kernel's target features (checked above).
            (acc_a, acc_v, start) = unsafe { normal_avx512(x, &self.tri_v, s) };
        } else if simd && has_avx2() {
            // SAFETY: the CPU supports the kernel's target features (checked here).
            (acc_a, acc_v, start) = unsafe { normal_avx2(x, &self.tri_v, s) };
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = simd;
        let [t0, t1, t2] = &self.tri_v;
        let [g11, g12, g22] = &mut s.metric;
        let r = start..nt;
        let (g11, g12, g22) = (
            &mut g11[r.clone()],
            &mut g12[r.clone()],
            &mut g22[r.clone()],
        );
        let nrm = &mut s.nrm[r.clone()];
        let rn = &mut s.rn[r.clone()];
        let at = &mut s.at[r.clone()];
        let vt = &mut s.vt[r.clone()];
        let (t0, t1, t2) = (&t0[r.clone()], &t1[r.clone()], &t2[r]);
        for j in 0..nt - start {
            let x0 = x[(t0[j] as usize).min(last)].0;
            let x1 = x[(t1[j] as usize).min(last)].0;
            let x2 = x[(t2[j] as usize).min(last)].0;
            let a = sub3(x1, x0);
            let c = sub3(x2, x0);
            g11[j] = dot_f(a, a);
            g12[j] = dot_f(a, c);
            g22[j] = dot_f(c, c);
            let nv = cross_f(a, c);
            let n2 = dot_f(nv, nv);
            let r = 1.0 / n2.sqrt();
            nrm[j] = Acc([nv[0], nv[1], nv[2], 0.0]);
            rn[j] = r;
            at[j] = n2 * r;
            vt[j] = dot_f(sub3(x0, xr), nv);
        }
        lane_sum(&mut acc_a, at);
        lane_sum(&mut acc_v, vt);
        (
            0.5 * acc_a.iter().sum::<f64>(),
            acc_v.iter().sum::<f64>() / 6.0,
        )
    }

    /// Sweep 2: the bending energy, and per edge q = 2√3 κ_B (θ − θ^eq)/|e| (formulas in
    /// `bending`), from the triangle normals cached by sweep 1.
    pub(super) fn bending_sweep(&self, x: &[Acc], s: &mut Scratch) -> f64 {
        self.bending_sweep_with(x, s, true)
    }

    /// `bending_sweep`, with a vector kernel where `simd` and the CPU allow (else portable).
    pub(super) fn bending_sweep_with(&self, x: &[Acc], s: &mut Scratch, simd: bool) -> f64 {
        let kb = 3f64.sqrt() * self.params.kappa_b;
        let nt = self.tri.len();
        let ne = self.slot_cos.len();
        let mut acc = [0.0; LANES];
        // Slots of the edges v0 → v1 and of the edges v2 → v0 left to the portable loop.
        let rest = [0..nt, nt..ne];
        #[cfg(target_arch = "x86_64")]
        let avx2 = simd && has_avx2();
        #[cfg(not(target_arch = "x86_64"))]
        let _ = simd;
        // Each kind of slot whole (vector steps, then its tail) before the next, so that every
        // lane sums its slots in the portable loop's order.
        for mut r in rest {
            #[cfg(target_arch = "x86_64")]
            if avx2 {
                let (nrm, q) = (&s.nrm, &mut s.q);
                // SAFETY: the CPU supports the kernel's target features (checked above).
                r.start += unsafe {
                    bending_avx2(
                        x,
                        nrm,
                        &self.edge_v,
                        [&self.slot_cos, &self.slot_sin],
                        q,
                        r.clone(),
                        kb,
                        &mut acc,
                    )
                };
            }
            self.bending_portable(x, s, r, kb, &mut acc);
        }
        acc.iter().sum()
    }

    /// Sweep 2b: the fold barrier of every edge slot, its dE/dθ/|e| added to q; returns its
    /// energy (summed in slot order, as `four` does per lane).
    pub(super) fn fold_sweep(&self, x: &[Acc], s: &mut Scratch) -> f64 {
        let kf = self.params.fold_barrier;
        let [va, vb, ta, tb] = &self.edge_v;
        let mut energy = 0.0;
        for j in 0..self.slot_cos.len() {
            let (xa, xb) = (x[va[j] as usize].0, x[vb[j] as usize].0);
            let (t1, t2) = (ta[j] as usize, tb[j] as usize);
            let (n1, n2) = (s.nrm[t1].0, s.nrm[t2].0);
            let (e, dq) = fold_terms(
                kf,
                [xb[0] - xa[0], xb[1] - xa[1], xb[2] - xa[2]],
                [n1[0], n1[1], n1[2]],
                [n2[0], n2[1], n2[2]],
                s.rn[t1] * s.rn[t2],
            );
            energy += e;
            s.q[j] += dq;
        }
        energy
    }

    /// The portable bending loop over the edge slots `slots`, energies added into `acc`.
    pub(super) fn bending_portable(
        &self,
        x: &[Acc],
        s: &mut Scratch,
        slots: std::ops::Range<usize>,
        kb: f64,
        acc: &mut [f64; LANES],
    ) {
        let lastv = x.len() - 1;
        let lastt = s.nrm.len() - 1;
        let mut ev = [[0.0; BLOCK]; 3];
        let mut n1 = [[0.0; BLOCK]; 3];
        let mut n2 = [[0.0; BLOCK]; 3];
        let mut en = [0.0; BLOCK];
        for b0 in slots.clone().step_by(BLOCK) {
            let r = b0..(b0 + BLOCK).min(slots.end);
            let n = r.len();
            let [va, vb, ta, tb] = self.edge_v.each_ref().map(|v| &v[r.clone()]);
            for j in 0..n {
                let xa = x[(va[j] as usize).min(lastv)].0;
                let xb = x[(vb[j] as usize).min(lastv)].0;
                let na = s.nrm[(ta[j] as usize).min(lastt)].0;
                let nb = s.nrm[(tb[j] as usize).min(lastt)].0;
                for k in 0..3 {
                    ev[k][j] = xb[k] - xa[k];
                    n1[k][j] = na[k];
                    n2[k][j] = nb[k];
                }
            }
            let (ceq, seq) = (&self.slot_cos[r.clone()], &self.slot_sin[r.clone()]);
            let q = &mut s.q[r];
            for j in 0..n {
                let e = [ev[0][j], ev[1][j], ev[2][j]];
                let a = [n1[0][j], n1[1][j], n1[2][j]];
                let c = [n2[0][j], n2[1][j], n2[2][j]];
                // θ = atan2((N1 × N2)·e, |e| N1·N2), with 1/|e| from atan2's reciprocal.
                let l = dot_f(e, e).sqrt();
                let (d, il) =
                    angle_diff(dot_f(cross_f(a, c), e), dot_f(a, c) * l, l, ceq[j], seq[j]);
                let kd = kb * d;
                en[j] = kd * d;
                q[j] = 2.0 * kd * il;
            }
            lane_sum(acc, &en[..n]);
        }
    }

    pub(super) fn force_sweep_any<S: StrainEnergy>(
        &self,
        law: &S,
        on: [bool; 4],
        x: &[Acc],
        s: &mut Scratch,
        tension: f64,
        pressure: f64,
    ) -> f64 {
        macro_rules! sweep {
            ($($sh:literal $ar:literal $vo:literal $be:literal),*) => {
                match on {
                    $([$sh, $ar, $vo, $be] => {
                        self.force_sweep::<S, $sh, $ar, $vo, $be>(law, x, s, tension, pressure)
                    })*
                    _ => 0.0,
                }
            };
        }
        sweep!(
            true true true true, true true true false, true true false true,
            true true false false, true false true true, true false true false,
            true false false true, true false false false, false true true true,
            false true true false, false true false true, false true false false,
            false false true true, false false true false, false false false true
        )
    }

    /// Sweep 3: all forces of each triangle, returning the shear energy.
    ///
    /// Every term's force on a corner is a combination of the edge vectors e1, e2 and the normal
    /// N = e1 × e2, so a first, vectorised loop over a block computes five scalars per triangle
    /// from the metric g11 = e1·e1, g12 = e1·e2, g22 = e2·e2 and 1/|N| alone, and a second loop
    /// forms f1 = c11 e1 + c12 e2 + γ1 N, f2 = c12 e1 + c22 e2 + γ2 N,
    /// f0 = −f1 − f2 − (pressure/2) N in padded 4-vectors and scatter-adds them.
    ///
    /// Shear from `shear::triangle_stress`. −tension ∇A with ∇_1 A_t = ½ e2 × n̂,
    /// ∇_2 A_t = −½ e1 × n̂, where e2 × N = g22 e1 − g12 e2 and e1 × N = g12 e1 − g11 e2.
    /// −pressure ∇V with ∇_v V = Σ_t∋v N_t/6 on a closed surface
    /// (Σ_t∋v y_b × y_c = Σ_t∋v N_t + y_v × Σ_ring (y_c − y_b), and the ring sum telescopes to 0).
    /// Bending: by `bending`, the force of edge i → j with opposite vertex k in this triangle is
    /// 2√3 κ_B (θ − θ^eq) |e| N/|N|² times (−(1 − s), −s, 1) on (i, j, k), s = (x_k − x_i)·e/|e|²:
    /// with q = 2√3 κ_B (θ − θ^eq)/|e| that is q N/|N|² times (−(x_j − x_i)·(x_j − x_k),
    /// −(x_k − x_i)·(x_j − x_i), |e|²), dot products of the metric. The three edges' weights are
    /// summed per corner; the corner-0 weight is minus the other two (each edge's three weights
    /// sum to zero), so bending adds nothing to the −f1 − f2 of corner 0 beyond N's share.
    #[inline(always)]
    pub(super) fn force_sweep<
        S: StrainEnergy,
        const SHEAR: bool,
        const AREA: bool,
        const VOL: bool,
        const BEND: bool,
    >(
        &self,
        law: &S,
        x: &[Acc],
        s: &mut Scratch,
        tension: f64,
        pressure: f64,
    ) -> f64 {
        let mut acc = [0.0; LANES];
        let mut qe = [[0.0; BLOCK]; 3];
        let mut co = [[0.0; BLOCK]; 5];
        let mut en = [0.0; BLOCK];
        let ht = 0.5 * tension;
        let p6 = if VOL { pressure / 6.0 } else { 0.0 };
        let gs = -3.0 * p6;
        let [m00, m01, m11, a0] = &self.tri_ref;
        // One length for the positions and the accumulators, so that the clamped indices
        // below need no further bounds checks.
        let n_v = self.n_vertices;
        let (x, last) = (&x[..n_v], n_v.saturating_sub(1));
        for (b, (tris, tedges)) in self
            .tri
            .chunks(BLOCK)
            .zip(self.tri_edges.chunks(BLOCK))
            .enumerate()
        {
            let n = tris.len();
            let r = b * BLOCK..b * BLOCK + n;
            if BEND {
                // The edge v0 → v1 of triangle j is slot j (contiguous); the other two are
                // gathered (clamped: the slots are below the edge count by construction).
                let q = &s.q[..self.slot_cos.len()];
                let lastq = q.len().saturating_sub(1);
                qe[0][..n].copy_from_slice(&q[r.clone()]);
                for (j, te) in tedges.iter().enumerate() {
                    for k in 1..3 {
                        qe[k][j] = q[(te[k] as usize).min(lastq)];
                    }
                }
            }
            let (m00, m01, m11, a0) = (
                &m00[r.clone()],
                &m01[r.clone()],
                &m11[r.clone()],
                &a0[r.clone()],
            );
            let rn = &s.rn[r.clone()];
            let [g11, g12, g22] = &s.metric;
            let (g11, g12, g22) = (&g11[r.clone()], &g12[r.clone()], &g22[r.clone()]);
            for j in 0..n {
                let (g11, g12, g22) = (g11[j], g12[j], g22[j]);
                let mut c = [0.0; 3];
                let mut y = [-p6, -p6];
                if SHEAR {
                    let tr = [m00[j], m01[j], m11[j], a0[j]];
                    let (w, h00, h01, h11) = triangle_stress(law, &tr, g11, g12, g22);
                    en[j] = w;
                    c = [h00, h01, h11];
                }
                let qs = [qe[0][j], qe[1][j], qe[2][j]];
                area_bend_terms([AREA, BEND], [g11, g12, g22], rn[j], ht, qs, &mut c, &mut y);
                let ([c11, c12, c22], [y1, y2]) = (c, y);
                co[0][j] = c11;
                co[1][j] = c12;
                co[2][j] = c22;
                co[3][j] = y1;
                co[4][j] = y2;
            }
            if SHEAR {
                lane_sum(&mut acc, &en[..n]);
            }
            let nrm = &s.nrm[r];
            let acc_v = &mut s.acc[..n_v];
            for (j, t) in tris.iter().enumerate() {
                let i = [0, 1, 2].map(|k| (t[k] as usize).min(last));
                let p0 = x[i[0]].0;
                let e1 = sub4(x[i[1]].0, p0);
                let e2 = sub4(x[i[2]].0, p0);
                let c = [co[0][j], co[1][j], co[2][j]];
                let y = [co[3][j], co[4][j]];
                let [f0, f1, f2] = corner_forces([VOL, BEND], c, y, [e1, e2, nrm[j].0], gs);
                acc_v[i[0]].add(f0);
                acc_v[i[1]].add(f1);
                acc_v[i[2]].add(f2);
            }
        }
        acc.iter().sum()
    }

    /// The energy of the shape `x`, term by term (terms with a zero modulus are 0).
    pub fn energies(&self, x: &[[f64; 3]]) -> EnergyBreakdown {
        assert_eq!(x.len(), self.n_vertices, "positions of one cell expected");
        let p = &self.params;
        let mut out = EnergyBreakdown::default();
        let (a, v) = self.area_volume(x);
        if p.kappa_a != 0.0 {
            out.area = p.area().energy(a, self.area0);
        }
        if p.kappa_v != 0.0 {
            out.volume = p.volume().energy(v, self.volume0);
        }
        if p.shear_active() {
            let sk = p.skalak();
            let nh = p.neo_hookean();
            for (i, t) in self.tri.iter().enumerate() {
                let r: TriangleRef = [0, 1, 2, 3].map(|k| self.tri_ref[k][i]);
                let x0 = x[t[0] as usize];
                let e1 = sub(x[t[1] as usize], x0);
                let e2 = sub(x[t[2] as usize], x0);
                let (i1, i2) = crate::membrane::shear::invariants(&r, e1, e2);
                let w = match p.shear_law {
                    ShearLaw::Skalak => sk.energy_density(i1, i2),
                    ShearLaw::NeoHookean => nh.energy_density(i1, i2),
                };
                out.shear += r[3] * w;
            }
        }
        if p.kappa_b != 0.0 || p.fold_barrier != 0.0 {
            let b = p.bending();
            for (e, &th0) in self.edges.iter().zip(self.theta_eq.iter()) {
                let th = dihedral_angle(
                    x[e[0] as usize],
                    x[e[1] as usize],
                    x[e[2] as usize],
                    x[e[3] as usize],
                );
                out.bending += b.edge_energy(th, th0);
            }
        }
        out
    }

    /// Total energy of the shape `x`.
    pub fn energy(&self, x: &[[f64; 3]]) -> f64 {
        self.energies(x).total()
    }
}

/// The fold barrier of one edge slot with edge vector `e`, normals `n1`, `n2` (N = e1 × e2)
/// and `rr` = 1/(|N1| |N2|): (energy, its addition to q = (dE/dθ)/|e|). Zero, with no
/// division, on edges below the onset.
#[inline(always)]
pub(super) fn fold_terms(kf: f64, e: [f64; 3], n1: [f64; 3], n2: [f64; 3], rr: f64) -> (f64, f64) {
    let c = dot_f(n1, n2) * rr;
    if !(c < FOLD_BARRIER_ONSET) {
        return (0.0, 0.0);
    }
    let il = 1.0 / dot_f(e, e).sqrt();
    let sin = dot_f(cross_f(n1, n2), e) * il * rr;
    let (energy, de) = fold_barrier(kf, c, sin);
    (energy, de * il)
}

/// The area and bending terms of one triangle's force coefficients (formulas in
/// `CellModel::force_sweep`), each if on: −tension ∇A into c = (c11, c12, c22) and bending's
/// normal weights into y = (y1, y2), from the metric g, 1/|N|, ½ tension and the three edges'
/// q = (q01, q02, q12). Generic so that one cell and four side by side share the formulas.
#[inline(always)]
pub(super) fn area_bend_terms<R: Real>(
    [area, bend]: [bool; 2],
    [g11, g12, g22]: [R; 3],
    rn: R,
    ht: R,
    [q01, q02, q12]: [R; 3],
    c: &mut [R; 3],
    y: &mut [R; 2],
) {
    let fma = R::fma;
    if area {
        let h = ht * rn;
        c[0] = fma(-h, g22, c[0]);
        c[1] = fma(h, g12, c[1]);
        c[2] = fma(-h, g11, c[2]);
    }
    if bend {
        let (h1, h2) = (g11 - g12, g22 - g12);
        let b1 = fma(q02, g22, -fma(q01, g12, q12 * h2));
        let b2 = fma(q01, g11, -fma(q02, g12, q12 * h1));
        let r2 = rn * rn;
        y[0] = fma(b1, r2, y[0]);
        y[1] = fma(b2, r2, y[1]);
    }
}

/// The forces on one triangle's corners 0, 1, 2 (formulas in `CellModel::force_sweep`) from
/// its coefficients c = (c11, c12, c22), y = (y1, y2), its edge vectors e1, e2 and normal N
/// (N components: 3, or 4 with padding) and the volume term's −3 p/6 in `gs`; the N terms only
/// if volume or bending is on. Generic so that one cell and four side by side share it.
#[inline(always)]
pub(super) fn corner_forces<R: Real, const N: usize>(
    [vol, bend]: [bool; 2],
    [c11, c12, c22]: [R; 3],
    [y1, y2]: [R; 2],
    [e1, e2, nv]: [[R; N]; 3],
    gs: R,
) -> [[R; N]; 3] {
    let fma = R::fma;
    let zero = R::splat(0.0);
    let mut f = [[zero; N]; 3];
    for k in 0..N {
        let (z1, z2) = if vol || bend {
            (y1 * nv[k], y2 * nv[k])
        } else {
            (zero, zero)
        };
        f[1][k] = fma(c11, e1[k], fma(c12, e2[k], z1));
        f[2][k] = fma(c12, e1[k], fma(c22, e2[k], z2));
        f[0][k] = -f[1][k] - f[2][k];
        if vol {
            f[0][k] = fma(gs, nv[k], f[0][k]);
        }
    }
    f
}
