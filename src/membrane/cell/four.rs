//! Four cells at once: the membrane forces of a group of four cells of one model, lane k of
//! every value belonging to cell k. All cells share the mesh, so each gather of the one-cell
//! sweeps (a vertex, a normal, an edge's q) becomes one contiguous load of four lanes, with no
//! transposes and every lane busy. The three sweeps are those of `CellModel::forces`, operation
//! for operation and summed in the same lane order, so every cell gets the bits it gets alone.

use super::{area_bend_terms, corner_forces, fold_terms, CellModel, ShearLaw, LANES};
use crate::membrane::mesh::{cross_f, dot_f, sub};
use crate::membrane::real::{Real, V4};
use crate::membrane::shear::{triangle_stress, StrainEnergy};
use std::cell::RefCell;

/// A vector of four cells' values.
type P3 = [V4; 3];

/// Per-thread work arrays of `forces4`, grown on demand and then reused.
#[derive(Default)]
struct Scratch4 {
    /// Per vertex: the four cells' positions.
    xs: Vec<P3>,
    /// Per vertex: force accumulators.
    acc: Vec<P3>,
    /// Per triangle: N = e1 × e2.
    nrm: Vec<P3>,
    /// Per triangle: 1/|N|.
    rn: Vec<V4>,
    /// Per edge slot: q = 2√3 κ_B (θ − θ^eq)/|e|.
    q: Vec<V4>,
}

thread_local! {
    static SCRATCH4: RefCell<Scratch4> = RefCell::new(Scratch4::default());
}

/// The eight partial sums of one lane, added in order (the one-cell sweeps' `acc.iter().sum()`).
fn lane_total(acc: &[V4; LANES], lane: usize) -> f64 {
    let v: [f64; LANES] = std::array::from_fn(|k| acc[k].0[lane]);
    v.iter().sum()
}

/// Edge slots per block of the bending sweep: its geometry phase fills the block's buffers
/// (in L1) and the angle phase then runs over them as short independent steps, which the CPU
/// overlaps better than one long chain through atan2's division per edge.
const BLOCK4: usize = 32;

/// θ − θ^eq in (−π, π] and 1/s from θ = atan2(y, x) and cos θ^eq, sin θ^eq
/// (`bending::angle_diff`), in four lanes.
#[inline(always)]
fn angle_v4(y: V4, x: V4, s: V4, cos_eq: f64, sin_eq: f64) -> (V4, V4) {
    #[cfg(all(
        target_arch = "x86_64",
        target_feature = "avx2",
        target_feature = "fma"
    ))]
    {
        use std::arch::x86_64::{__m256d, _mm256_set1_pd};
        // SAFETY: V4 is four f64 with 32-byte alignment, the layout of __m256d, and the
        // target has AVX2 and FMA (cfg above); the kernel has the bits of the scalar code.
        unsafe {
            let v = |a: V4| std::mem::transmute::<V4, __m256d>(a);
            let (d, r) = super::angle_diff4(
                v(y),
                v(x),
                v(s),
                _mm256_set1_pd(cos_eq),
                _mm256_set1_pd(sin_eq),
            );
            (
                std::mem::transmute::<__m256d, V4>(d),
                std::mem::transmute::<__m256d, V4>(r),
            )
        }
    }
    #[cfg(not(all(
        target_arch = "x86_64",
        target_feature = "avx2",
        target_feature = "fma"
    )))]
    {
        let r = [0, 1, 2, 3].map(|k| super::angle_diff(y.0[k], x.0[k], s.0[k], cos_eq, sin_eq));
        (V4::from_fn(|k| r[k].0), V4::from_fn(|k| r[k].1))
    }
}

impl CellModel {
    /// Writes the forces of four cells (`x` and `f` hold cell k's vertices at k·nv ..
    /// (k+1)·nv) and each cell's energy to `energy[k]`: the bits of four `forces` calls
    /// adding into zeroed forces.
    pub(super) fn forces4(&self, x: &[[f64; 3]], f: &mut [[f64; 3]], energy: &mut [f64]) {
        let nv = self.n_vertices;
        assert_eq!(x.len(), 4 * nv, "positions of four cells expected");
        assert_eq!(f.len(), 4 * nv, "forces of four cells expected");
        assert_eq!(energy.len(), 4, "four energy slots expected");
        let p = &self.params;
        let on = self.terms_on();
        if on == [false; 4] {
            energy.fill(0.0);
            f.fill([0.0; 3]);
            return;
        }
        SCRATCH4.with(|cell| {
            let mut scratch = cell.borrow_mut();
            let s = &mut *scratch;
            let nt = self.tri.len();
            let ne = self.slot_cos.len();
            let zero = [V4::default(); 3];
            let (x0, rest) = x.split_at(nv);
            let (x1, rest) = rest.split_at(nv);
            let (x2, x3) = rest.split_at(nv);
            s.xs.clear();
            s.xs.extend(
                x0.iter()
                    .zip(x1)
                    .zip(x2)
                    .zip(x3)
                    .map(|(((a, b), c), d)| [0, 1, 2].map(|k| V4([a[k], b[k], c[k], d[k]]))),
            );
            s.acc.clear();
            s.acc.resize(nv, zero);
            s.nrm.resize(nt, zero);
            s.rn.resize(nt, V4::default());
            s.q.resize(ne, V4::default());
            let (a, v) = self.normal_sweep4(s);
            let mut e = [0.0; 4];
            let (mut tension, mut pressure) = (V4::default(), V4::default());
            for c in 0..4 {
                (e[c], tension.0[c], pressure.0[c]) = self.penalties(a[c], v[c]);
            }
            if on[3] {
                let eb = self.bending_sweep4(s);
                for c in 0..4 {
                    e[c] += eb[c];
                }
                if p.fold_barrier != 0.0 {
                    let ef = self.fold_sweep4(s);
                    for c in 0..4 {
                        e[c] += ef[c];
                    }
                }
            }
            let es = match p.shear_law {
                ShearLaw::Skalak => self.force_sweep4(&p.skalak(), on, s, tension, pressure),
                ShearLaw::NeoHookean => {
                    self.force_sweep4(&p.neo_hookean(), on, s, tension, pressure)
                }
            };
            for c in 0..4 {
                energy[c] = e[c] + es[c];
            }
            let (f0, rest) = f.split_at_mut(nv);
            let (f1, rest) = rest.split_at_mut(nv);
            let (f2, f3) = rest.split_at_mut(nv);
            for ((((a, p0), p1), p2), p3) in s.acc.iter().zip(f0).zip(f1).zip(f2).zip(f3) {
                for (c, fv) in [p0, p1, p2, p3].into_iter().enumerate() {
                    *fv = [a[0].0[c], a[1].0[c], a[2].0[c]];
                }
            }
        })
    }

    /// Sweep 1 of `normal_sweep`: N and 1/|N| per triangle; returns each cell's (A, V).
    fn normal_sweep4(&self, s: &mut Scratch4) -> ([f64; 4], [f64; 4]) {
        let [t0, t1, t2] = &self.tri_v;
        let xs = &s.xs;
        let xr = xs[0];
        let mut acc_a = [V4::default(); LANES];
        let mut acc_v = [V4::default(); LANES];
        let tris = t0
            .iter()
            .zip(t1)
            .zip(t2)
            .zip(s.nrm.iter_mut().zip(&mut s.rn));
        for (j, (((&i0, &i1), &i2), (nrm, rn))) in tris.enumerate() {
            let x0 = xs[i0 as usize];
            let a = sub(xs[i1 as usize], x0);
            let c = sub(xs[i2 as usize], x0);
            let nv = cross_f(a, c);
            let n2 = dot_f(nv, nv);
            let r = V4::splat(1.0) / n2.sqrt();
            *nrm = nv;
            *rn = r;
            let l = j % LANES;
            acc_a[l] = acc_a[l] + n2 * r;
            acc_v[l] = acc_v[l] + dot_f(sub(x0, xr), nv);
        }
        let a = [0, 1, 2, 3].map(|c| 0.5 * lane_total(&acc_a, c));
        let v = [0, 1, 2, 3].map(|c| lane_total(&acc_v, c) / 6.0);
        (a, v)
    }

    /// Sweep 2 of `bending_sweep`: q per edge slot; returns each cell's bending energy.
    fn bending_sweep4(&self, s: &mut Scratch4) -> [f64; 4] {
        let kb = V4::splat(3f64.sqrt() * self.params.kappa_b);
        let nt = self.tri.len();
        let ne = self.slot_cos.len();
        let [va, vb, ta, tb] = &self.edge_v;
        let (xs, nrm) = (&s.xs, &s.nrm);
        let mut acc = [V4::default(); LANES];
        let mut geo = [[V4::default(); 3]; BLOCK4];
        // Each kind of slot whole before the next, slot i of a kind in lane i mod 8.
        for r in [0..nt, nt..ne] {
            for b0 in r.clone().step_by(BLOCK4) {
                let b = b0..(b0 + BLOCK4).min(r.end);
                for (j, g) in b.clone().zip(&mut geo) {
                    let e = sub(xs[vb[j] as usize], xs[va[j] as usize]);
                    let (n1, n2) = (nrm[ta[j] as usize], nrm[tb[j] as usize]);
                    // θ = atan2((N1 × N2)·e, |e| N1·N2), with 1/|e| from atan2's reciprocal.
                    let l = dot_f(e, e).sqrt();
                    *g = [dot_f(cross_f(n1, n2), e), dot_f(n1, n2) * l, l];
                }
                for (j, g) in b.zip(&geo) {
                    let (d, il) = angle_v4(g[0], g[1], g[2], self.slot_cos[j], self.slot_sin[j]);
                    let kd = kb * d;
                    let k = (j - r.start) % LANES;
                    acc[k] = acc[k] + kd * d;
                    s.q[j] = V4::splat(2.0) * kd * il;
                }
            }
        }
        [0, 1, 2, 3].map(|c| lane_total(&acc, c))
    }

    /// Sweep 2b of `fold_sweep`, lane by lane with its scalar arithmetic (the barrier acts on
    /// few edges, so there is nothing to vectorise): each cell's fold-barrier energy.
    fn fold_sweep4(&self, s: &mut Scratch4) -> [f64; 4] {
        let kf = self.params.fold_barrier;
        let [va, vb, ta, tb] = &self.edge_v;
        let mut out = [0.0; 4];
        for j in 0..self.slot_cos.len() {
            let e = sub(s.xs[vb[j] as usize], s.xs[va[j] as usize]);
            let (t1, t2) = (ta[j] as usize, tb[j] as usize);
            let (n1, n2) = (s.nrm[t1], s.nrm[t2]);
            let rr = s.rn[t1] * s.rn[t2];
            for (c, o) in out.iter_mut().enumerate() {
                let lane = |v: [V4; 3]| [v[0].0[c], v[1].0[c], v[2].0[c]];
                let (en, dq) = fold_terms(kf, lane(e), lane(n1), lane(n2), rr.0[c]);
                *o += en;
                s.q[j].0[c] += dq;
            }
        }
        out
    }

    /// Sweep 3 of `force_sweep` (its formulas are documented there), the terms chosen by `on`
    /// = [shear, area, volume, bending]; returns each cell's shear energy.
    fn force_sweep4<S: StrainEnergy>(
        &self,
        law: &S,
        on: [bool; 4],
        s: &mut Scratch4,
        tension: V4,
        pressure: V4,
    ) -> [f64; 4] {
        let [shear, area, vol, bend] = on;
        let mut acc = [V4::default(); LANES];
        let ht = V4::splat(0.5) * tension;
        let p6 = if vol {
            pressure.map(|p| p / 6.0)
        } else {
            V4::default()
        };
        let gs = V4::splat(-3.0) * p6;
        let [m00, m01, m11, a0] = &self.tri_ref;
        let (xs, nrm, rn, q) = (&s.xs, &s.nrm, &s.rn, &s.q);
        for (j, (t, te)) in self.tri.iter().zip(&self.tri_edges).enumerate() {
            let i = t.map(|v| v as usize);
            let x0 = xs[i[0]];
            let e1 = sub(xs[i[1]], x0);
            let e2 = sub(xs[i[2]], x0);
            let (g11, g12, g22) = (dot_f(e1, e1), dot_f(e1, e2), dot_f(e2, e2));
            let mut c = [V4::default(); 3];
            let mut y = [-p6, -p6];
            if shear {
                let tr = [m00[j], m01[j], m11[j], a0[j]];
                let (w, h00, h01, h11) = triangle_stress(law, &tr, g11, g12, g22);
                acc[j % LANES] = acc[j % LANES] + w;
                c = [h00, h01, h11];
            }
            let qs = if bend {
                [q[j], q[te[1] as usize], q[te[2] as usize]]
            } else {
                [V4::default(); 3]
            };
            area_bend_terms([area, bend], [g11, g12, g22], rn[j], ht, qs, &mut c, &mut y);
            let fs = corner_forces([vol, bend], c, y, [e1, e2, nrm[j]], gs);
            for (v, g) in i.into_iter().zip(fs) {
                let a = &mut s.acc[v];
                for k in 0..3 {
                    a[k] = a[k] + g[k];
                }
            }
        }
        [0, 1, 2, 3].map(|c| lane_total(&acc, c))
    }
}
