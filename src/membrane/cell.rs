//! The cell model: a composition of a shear law (Skalak or neo-Hookean), bending, and the global
//! area and volume penalties, with all reference data precomputed once in flat arrays.
//!
//! E = E_S + E_B + E_A + E_V (eq. 1 of Krüger, Gross, Raabe & Varnik 2013, with eqs. 2, 4, 5, 6;
//! each term's energy and source is stated in its own module: `skalak`, `neohookean`, `bending`,
//! `area`, `volume`). Forces are F_v = −∂E/∂x_v. A first sweep over the triangles caches their
//! normals and metrics and sums A and V (the global penalties need the totals before any
//! force); a sweep over the edges computes the bending energy and one scalar per edge from the
//! cached normals; a second triangle sweep computes all forces together (bending acts along each
//! triangle's normal, so its edges' scalars become three weights per triangle). A modulus of 0
//! removes its term from the work entirely. On CPUs with AVX-512 the first sweep runs as an
//! eight-lane kernel (`normal_avx512`) that also does the bending of the edges each triangle
//! owns (every edge is assigned to one of its triangles, see `CellModel`), so the edge sweep
//! only finishes the tails. On CPUs with AVX2 (and no AVX-512) both sweeps run as four-lane
//! kernels (`normal_avx2`, `bending_avx2`) that do the portable loops' operations in the same
//! order, so they give the same bits. The portable loops are the fallback and the tails; a test
//! holds the AVX-512 path to round-off and the AVX2 path to the bit. `energies` is an independent, plain evaluation
//! of the same energies (libm atan2, no caching, no fused multiply-adds) that the tests
//! differentiate numerically. `batch_forces` evaluates many cells sharing one reference mesh in
//! parallel (rayon, one task per group of four cells, each group writing only its own force
//! slices), the four side by side in vector lanes (`four`: the same three sweeps with the bits
//! of the portable loops), bit-identical for any thread count.

use super::area::AreaParams;
use super::bending::{
    angle_diff, dihedral_angle, BendingParams, ANGLE_SMALL_C, ANGLE_SMALL_T, ANGLE_XS_RANGE,
    ATAN_MOREBITS, ATAN_P, ATAN_Q,
};
use super::mesh::{cross_f, dot_f, sub, Mesh};
use super::neohookean::NeoHookeanParams;
use super::real::Real;
use super::shear::{triangle_reference, triangle_stress, StrainEnergy, TriangleRef};
use super::skalak::SkalakParams;
use super::volume::VolumeParams;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;

mod four;

/// Which in-plane shear law a cell uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShearLaw {
    /// Skalak (eq. 2 of the paper), with a separate dilation modulus κ_α.
    #[default]
    Skalak,
    /// Neo-Hookean; κ_α is ignored.
    NeoHookean,
}

/// The membrane moduli of one cell model. Units: lattice units in flow scenes; in the stretch
/// scene µm and pN (κ_S, κ_α, κ_A in pN/µm = µN/m, κ_B in pN·µm = 1e-18 J, κ_V in pN/µm² = Pa).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MembraneParams {
    /// In-plane law. Default Skalak.
    pub shear_law: ShearLaw,
    /// Shear modulus κ_S (energy per area). Default 0.02 (the paper's soft cell); G_s = κ_S/3.
    pub kappa_s: f64,
    /// Skalak dilation modulus κ_α (energy per area). Default 1; unused by the neo-Hookean law.
    pub kappa_alpha: f64,
    /// Bending modulus κ_B (energy). Default 0.004.
    pub kappa_b: f64,
    /// Global area modulus κ_A (energy per area). Default 1.
    pub kappa_a: f64,
    /// Global volume modulus κ_V (energy per volume). Default 1.
    pub kappa_v: f64,
}

impl Default for MembraneParams {
    fn default() -> Self {
        MembraneParams {
            shear_law: ShearLaw::Skalak,
            kappa_s: 0.02,
            kappa_alpha: 1.0,
            kappa_b: 0.004,
            kappa_a: 1.0,
            kappa_v: 1.0,
        }
    }
}

impl MembraneParams {
    /// The paper's rigid "r" cell: (κ_S, κ_B, κ_α, κ_A, κ_V) = (0.06, 0.012, 1, 1, 1), Skalak.
    pub fn paper_rigid() -> Self {
        MembraneParams {
            kappa_s: 0.06,
            kappa_b: 0.012,
            ..Default::default()
        }
    }
    /// The Skalak parameters of these moduli.
    pub fn skalak(&self) -> SkalakParams {
        SkalakParams {
            kappa_s: self.kappa_s,
            kappa_alpha: self.kappa_alpha,
        }
    }
    /// The neo-Hookean parameters of these moduli.
    pub fn neo_hookean(&self) -> NeoHookeanParams {
        NeoHookeanParams {
            kappa_s: self.kappa_s,
        }
    }
    /// The bending parameters.
    pub fn bending(&self) -> BendingParams {
        BendingParams {
            kappa_b: self.kappa_b,
        }
    }
    /// The global area parameters.
    pub fn area(&self) -> AreaParams {
        AreaParams {
            kappa_a: self.kappa_a,
        }
    }
    /// The global volume parameters.
    pub fn volume(&self) -> VolumeParams {
        VolumeParams {
            kappa_v: self.kappa_v,
        }
    }
    /// Whether the shear term contributes at all.
    pub fn shear_active(&self) -> bool {
        match self.shear_law {
            ShearLaw::Skalak => self.kappa_s != 0.0 || self.kappa_alpha != 0.0,
            ShearLaw::NeoHookean => self.kappa_s != 0.0,
        }
    }
}

/// The energy of a cell term by term (for diagnostics).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct EnergyBreakdown {
    /// Shear + dilation energy E_S (Skalak or neo-Hookean).
    pub shear: f64,
    /// Bending energy E_B.
    pub bending: f64,
    /// Global area penalty E_A.
    pub area: f64,
    /// Global volume penalty E_V.
    pub volume: f64,
}

impl EnergyBreakdown {
    /// E_S + E_B + E_A + E_V.
    pub fn total(&self) -> f64 {
        self.shear + self.bending + self.area + self.volume
    }
}

/// A cell model: reference data of one mesh plus the moduli, precomputed once.
///
/// Internally the triangles are renumbered and their corners rotated (orientation kept) so that
/// every triangle owns one or two of its edges (E = 3T/2 on a closed mesh): edge slot j < T is
/// triangle j's edge v0 → v1, slot T + j (for the first triangles, which own two) triangle
/// j's edge v2 → v0. The bending
/// sweep then reads one normal and the edge vector of each edge contiguously from the normal
/// sweep's cache and gathers only the neighbour's normal. The public mesh order (triangles,
/// edges, rest angles) is unchanged.
#[derive(Clone, Debug)]
pub struct CellModel {
    params: MembraneParams,
    n_vertices: usize,
    /// The mesh's triangles in mesh order (the public order).
    triangles: Vec<[u32; 3]>,
    /// The triangles in internal order, corners rotated (see the type's doc).
    tri: Vec<[u32; 3]>,
    /// Per internal triangle, as structure of arrays: D_m⁻¹ entries m00, m01, m11 and A0.
    tri_ref: [Vec<f64>; 4],
    /// Per internal triangle [v0, v1, v2]: its edges v0–v1, v0–v2, v1–v2 as edge slots.
    tri_edges: Vec<[u32; 3]>,
    /// Per edge in mesh order: [a, b, c, d] with triangles (a, b, c) and (b, a, d).
    edges: Vec<[u32; 4]>,
    /// Per edge slot as structure of arrays: a, b, t1, t2 (internal triangles), with t1 the
    /// triangle containing a → b (the owner) and t2 the one containing b → a.
    edge_v: [Vec<u32>; 4],
    /// The internal triangles' vertices as structure of arrays (v0, v1, v2).
    tri_v: [Vec<u32>; 3],
    /// Rest dihedral angles in mesh edge order.
    theta_eq: Vec<f64>,
    /// cos θ^eq and sin θ^eq per edge slot (`bending::angle_diff` rotates by −θ^eq).
    slot_cos: Vec<f64>,
    slot_sin: Vec<f64>,
    area0: f64,
    volume0: f64,
}

/// Which triangle owns each edge, such that every triangle owns one or two: the depth-first
/// orientation of the dual graph (an edge belongs to the triangle that reaches it first), which
/// is strongly connected because the dual of a closed mesh has no bridge (Robbins 1939), so
/// every triangle has an outgoing and an incoming dual edge. Returns the owner per mesh edge.
fn edge_owners(mesh: &Mesh) -> Vec<u32> {
    let nt = mesh.triangles.len();
    let mut tri_edges = vec![Vec::with_capacity(3); nt];
    for (i, e) in mesh.edges.iter().enumerate() {
        for &t in &e.tri {
            tri_edges[t as usize].push(i as u32);
        }
    }
    let mut owner = vec![u32::MAX; mesh.edges.len()];
    let mut seen = vec![false; nt];
    let mut stack: Vec<(u32, usize)> = Vec::new();
    for root in 0..nt {
        if seen[root] {
            continue;
        }
        seen[root] = true;
        stack.push((root as u32, 0));
        while let Some(top) = stack.last_mut() {
            let (t, k) = *top;
            let Some(&i) = tri_edges[t as usize].get(k) else {
                stack.pop();
                continue;
            };
            top.1 += 1;
            if owner[i as usize] != u32::MAX {
                continue;
            }
            owner[i as usize] = t;
            let e = &mesh.edges[i as usize];
            let u = if e.tri[0] == t { e.tri[1] } else { e.tri[0] };
            if !seen[u as usize] {
                seen[u as usize] = true;
                stack.push((u, 0));
            }
        }
    }
    owner
}

impl CellModel {
    /// Builds the model with `reference` (its current positions) as the stress-free shape.
    pub fn new(reference: &Mesh, params: MembraneParams) -> CellModel {
        let x = &reference.positions;
        let nt = reference.triangles.len();
        let edges: Vec<[u32; 4]> = reference
            .edges
            .iter()
            .map(|e| [e.v[0], e.v[1], e.opp[0], e.opp[1]])
            .collect();
        let theta_eq: Vec<f64> = edges
            .iter()
            .map(|e| {
                dihedral_angle(
                    x[e[0] as usize],
                    x[e[1] as usize],
                    x[e[2] as usize],
                    x[e[3] as usize],
                )
            })
            .collect();
        // Owned edges per triangle, as positions k of the edge t[k] → t[k+1].
        let owner = edge_owners(reference);
        let mut owned: Vec<Vec<usize>> = vec![Vec::new(); nt];
        for (i, e) in reference.edges.iter().enumerate() {
            let t = owner[i] as usize;
            let tv = reference.triangles[t];
            let k = (0..3)
                .find(|&k| {
                    let (p, q) = (tv[k], tv[(k + 1) % 3]);
                    (p, q) == (e.v[0], e.v[1]) || (p, q) == (e.v[1], e.v[0])
                })
                .expect("an edge lies on its triangles");
            owned[t].push(k);
        }
        assert!(
            owned.iter().all(|o| o.len() == 1 || o.len() == 2),
            "every triangle of a closed mesh owns one or two edges"
        );
        // Internal order: the triangles owning two edges first (stable), corners rotated so
        // that the owned edges are v0 → v1 and, for pairs, v2 → v0.
        let mut order: Vec<usize> = (0..nt).filter(|&t| owned[t].len() == 2).collect();
        let n_pair = order.len();
        order.extend((0..nt).filter(|&t| owned[t].len() == 1));
        let mut internal = vec![0u32; nt];
        for (j, &t) in order.iter().enumerate() {
            internal[t] = j as u32;
        }
        let tri: Vec<[u32; 3]> = order
            .iter()
            .map(|&t| {
                let o = &owned[t];
                let r = match o[..] {
                    [k] => k,
                    [k1, k2] if (k1 + 1) % 3 == k2 => k2,
                    [k1, _] => k1,
                    _ => unreachable!(),
                };
                let tv = reference.triangles[t];
                [tv[r], tv[(r + 1) % 3], tv[(r + 2) % 3]]
            })
            .collect();
        let mut tri_ref: [Vec<f64>; 4] = Default::default();
        for t in &tri {
            let r = triangle_reference(x[t[0] as usize], x[t[1] as usize], x[t[2] as usize]);
            for k in 0..4 {
                tri_ref[k].push(r[k]);
            }
        }
        // Edge slots: j → triangle j's v0 → v1, T + j → triangle j's v2 → v0.
        let index: std::collections::HashMap<(u32, u32), u32> = reference
            .edges
            .iter()
            .enumerate()
            .map(|(i, e)| ((e.v[0].min(e.v[1]), e.v[0].max(e.v[1])), i as u32))
            .collect();
        let edge_of = |a: u32, b: u32| index[&(a.min(b), a.max(b))] as usize;
        let ne = reference.edges.len();
        let mut slot_of = vec![u32::MAX; ne];
        let mut edge_v: [Vec<u32>; 4] = Default::default();
        let mut slot_cos = Vec::with_capacity(ne);
        let mut slot_sin = Vec::with_capacity(ne);
        let slots = (0..nt)
            .map(|j| (j, 0, 1))
            .chain((0..n_pair).map(|j| (j, 2, 0)));
        for (s, (j, ka, kb)) in slots.enumerate() {
            let (a, b) = (tri[j][ka], tri[j][kb]);
            let i = edge_of(a, b);
            let e = &reference.edges[i];
            let other = if owner[i] == e.tri[0] {
                e.tri[1]
            } else {
                e.tri[0]
            };
            debug_assert_eq!(internal[owner[i] as usize], j as u32);
            for (k, v) in [a, b, j as u32, internal[other as usize]]
                .into_iter()
                .enumerate()
            {
                edge_v[k].push(v);
            }
            slot_cos.push(theta_eq[i].cos());
            slot_sin.push(theta_eq[i].sin());
            slot_of[i] = s as u32;
        }
        assert_eq!(slot_cos.len(), ne, "E = 3T/2 on a closed mesh");
        let slot = |a: u32, b: u32| slot_of[edge_of(a, b)];
        let tri_edges = tri
            .iter()
            .map(|t| [slot(t[0], t[1]), slot(t[0], t[2]), slot(t[1], t[2])])
            .collect();
        let tri_v = [0, 1, 2].map(|k| tri.iter().map(|t| t[k]).collect());
        let mut m = CellModel {
            params,
            edge_v,
            tri_v,
            n_vertices: x.len(),
            triangles: reference.triangles.clone(),
            tri,
            tri_ref,
            tri_edges,
            edges,
            theta_eq,
            slot_cos,
            slot_sin,
            area0: 0.0,
            volume0: 0.0,
        };
        let (a, v) = m.area_volume(x);
        m.area0 = a;
        m.volume0 = v;
        m
    }

    /// The moduli.
    pub fn params(&self) -> &MembraneParams {
        &self.params
    }
    /// Number of vertices of one cell.
    pub fn n_vertices(&self) -> usize {
        self.n_vertices
    }
    /// The triangles (outward oriented).
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }
    /// Reference (rest) area A0.
    pub fn reference_area(&self) -> f64 {
        self.area0
    }
    /// Reference (rest) volume V0.
    pub fn reference_volume(&self) -> f64 {
        self.volume0
    }
    /// Rest dihedral angles θ^eq, one per edge in the mesh's edge order.
    pub fn rest_angles(&self) -> &[f64] {
        &self.theta_eq
    }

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
    fn terms_on(&self) -> [bool; 4] {
        let p = &self.params;
        [
            p.shear_active(),
            p.kappa_a != 0.0,
            p.kappa_v != 0.0,
            p.kappa_b != 0.0,
        ]
    }

    /// The global area and volume penalties at total area `a` and volume `v`, each if on:
    /// (their energy, the tension, the pressure); 0 for a term that is off.
    fn penalties(&self, a: f64, v: f64) -> (f64, f64, f64) {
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
    fn normal_sweep(&self, x: &[Acc], s: &mut Scratch) -> (f64, f64) {
        self.normal_sweep_with(x, s, true)
    }

    /// `normal_sweep`, with a vector kernel where `simd` and the CPU allow (else portable).
    fn normal_sweep_with(&self, x: &[Acc], s: &mut Scratch, simd: bool) -> (f64, f64) {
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
    fn bending_sweep(&self, x: &[Acc], s: &mut Scratch) -> f64 {
        self.bending_sweep_with(x, s, true)
    }

    /// `bending_sweep`, with a vector kernel where `simd` and the CPU allow (else portable).
    fn bending_sweep_with(&self, x: &[Acc], s: &mut Scratch, simd: bool) -> f64 {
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

    /// The portable bending loop over the edge slots `slots`, energies added into `acc`.
    fn bending_portable(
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

    fn force_sweep_any<S: StrainEnergy>(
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
    fn force_sweep<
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
                let (i1, i2) = super::shear::invariants(&r, e1, e2);
                let w = match p.shear_law {
                    ShearLaw::Skalak => sk.energy_density(i1, i2),
                    ShearLaw::NeoHookean => nh.energy_density(i1, i2),
                };
                out.shear += r[3] * w;
            }
        }
        if p.kappa_b != 0.0 {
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

/// Whether the CPU has the target features of the AVX-512 kernels (the check is cached by std).
#[cfg(target_arch = "x86_64")]
fn has_avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
}

/// Whether the CPU has the target features of the AVX2 kernels (the check is cached by std),
/// in a build whose portable loops use fused multiply-adds too (`mesh::fma`): only then do
/// both give the same bits.
#[cfg(target_arch = "x86_64")]
fn has_avx2() -> bool {
    cfg!(target_feature = "fma")
        && std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
}

/// The x, y and z lanes of four padded vectors (a 4 × 3 transpose in registers).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn transpose4(p: [std::arch::x86_64::__m256d; 4]) -> [std::arch::x86_64::__m256d; 3] {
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
fn untranspose4(v: [std::arch::x86_64::__m256d; 3]) -> [std::arch::x86_64::__m256d; 4] {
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
fn dot4(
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
fn cross4(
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
fn atan2_inv4(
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
fn angle_diff4(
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
unsafe fn normal_avx2(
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
unsafe fn bending_avx2(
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
unsafe fn normal_avx512(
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

/// The area and bending terms of one triangle's force coefficients (formulas in
/// `CellModel::force_sweep`), each if on: −tension ∇A into c = (c11, c12, c22) and bending's
/// normal weights into y = (y1, y2), from the metric g, 1/|N|, ½ tension and the three edges'
/// q = (q01, q02, q12). Generic so that one cell and four side by side share the formulas.
#[inline(always)]
fn area_bend_terms<R: Real>(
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
fn corner_forces<R: Real, const N: usize>(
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

/// Triangles or edges per block of the force sweeps (the block buffers stay in L1).
const BLOCK: usize = 64;
/// Partial sums per reduction: fixed, so energies do not depend on the vector width.
const LANES: usize = 8;

/// Adds `v` into the lane accumulators in a fixed order (vectorisable, deterministic).
#[inline(always)]
fn lane_sum(acc: &mut [f64; LANES], v: &[f64]) {
    let mut chunks = v.chunks_exact(LANES);
    for c in &mut chunks {
        for k in 0..LANES {
            acc[k] += c[k];
        }
    }
    for (a, r) in acc.iter_mut().zip(chunks.remainder()) {
        *a += r;
    }
}

/// Per-thread work arrays of `CellModel::forces`, grown on demand and then reused.
#[derive(Default)]
struct Scratch {
    /// Per triangle: N = e1 × e2, padded to 32 bytes (the edge sweep gathers two per edge).
    nrm: Vec<Acc>,
    /// Per triangle: twice its area (portable normal sweep).
    at: Vec<f64>,
    /// Per triangle: six times its volume contribution (portable normal sweep).
    vt: Vec<f64>,

    /// Per triangle: 1/|N|.
    rn: Vec<f64>,
    /// Per triangle: the metric g11 = e1·e1, g12 = e1·e2, g22 = e2·e2 of its edge vectors
    /// e1 = x1 − x0, e2 = x2 − x0, written by the normal sweep and read by the force sweep.
    metric: [Vec<f64>; 3],
    /// Per edge slot: q = 2√3 κ_B (θ − θ^eq)/|e|.
    q: Vec<f64>,
    /// Per vertex: force accumulator, padded to 32 bytes so that every scatter-add is one
    /// full-width load and store (mixed 8/16-byte accesses to [f64; 3] stalled store forwarding).
    acc: Vec<Acc>,
    /// Per vertex: a padded copy of the positions.
    xs: Vec<Acc>,
}

/// Copies positions into the padded buffer (sequential, so the prefetcher streams it).
fn load_positions(xs: &mut Vec<Acc>, x: &[[f64; 3]]) {
    xs.clear();
    xs.extend(x.iter().map(|p| Acc([p[0], p[1], p[2], 0.0])));
}

/// x1 − x0 of two padded positions.
#[inline(always)]
fn sub3(a: [f64; 4], b: [f64; 4]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// a − b of two padded 4-vectors.
#[inline(always)]
fn sub4(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]]
}

/// One padded force accumulator.
#[derive(Clone, Copy, Default)]
#[repr(align(32))]
struct Acc([f64; 4]);

impl Acc {
    #[inline(always)]
    fn add(&mut self, g: [f64; 4]) {
        for (a, b) in self.0.iter_mut().zip(g) {
            *a += b;
        }
    }
}

impl Scratch {
    fn prepare(&mut self, nt: usize, ne: usize) {
        if self.rn.len() < nt {
            self.rn.resize(nt, 0.0);
            for v in &mut self.metric {
                v.resize(nt, 0.0);
            }
            self.nrm.resize(nt, Acc::default());
            self.at.resize(nt, 0.0);
            self.vt.resize(nt, 0.0);
        }
        if self.q.len() < ne {
            self.q.resize(ne, 0.0);
        }
    }
    fn clear_acc(&mut self, nv: usize) {
        self.acc.clear();
        self.acc.resize(nv, Acc::default());
    }
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// Writes the membrane forces of many cells sharing one reference mesh to `f` (overwritten:
/// callers need not clear it, which spares the step a pass over all forces) and returns the
/// total energy. Cell c owns vertices `c·nv .. (c+1)·nv` of `x` and `f`; its energy is
/// written to `cell_energy[c]`. Parallel over groups of four cells (rayon, in the current
/// pool), each group computed side by side in vector lanes (`four`) with the bits every cell
/// gets alone (the last one to three cells one by one), and the total summed in cell order:
/// the result is bit-identical for any number of threads.
pub fn batch_forces(
    model: &CellModel,
    x: &[[f64; 3]],
    f: &mut [[f64; 3]],
    cell_energy: &mut [f64],
) -> f64 {
    let nv = model.n_vertices();
    assert_eq!(
        x.len(),
        f.len(),
        "positions and forces must have the same length"
    );
    assert_eq!(x.len() % nv, 0, "positions must hold whole cells");
    assert_eq!(
        cell_energy.len(),
        x.len() / nv,
        "one energy slot per cell expected"
    );
    f.par_chunks_mut(4 * nv)
        .zip(x.par_chunks(4 * nv))
        .zip(cell_energy.par_chunks_mut(4))
        .for_each(|((fc, xc), ec)| {
            if ec.len() == 4 {
                model.forces4(xc, fc, ec);
            } else {
                fc.fill([0.0; 3]);
                for ((fv, xv), e) in fc.chunks_mut(nv).zip(xc.chunks(nv)).zip(ec) {
                    *e = model.forces(xv, fv);
                }
            }
        });
    cell_energy.iter().sum()
}

/// Many cells of one model stored contiguously (see `batch_forces`).
#[derive(Clone, Debug)]
pub struct CellSet {
    /// The shared cell model.
    pub model: CellModel,
    /// Number of cells.
    pub n_cells: usize,
    /// Energy of every cell at the last `forces` call.
    pub cell_energy: Vec<f64>,
}

impl CellSet {
    /// `n_cells` cells of `model`.
    pub fn new(model: CellModel, n_cells: usize) -> CellSet {
        CellSet {
            model,
            n_cells,
            cell_energy: vec![0.0; n_cells],
        }
    }
    /// Total number of vertices (cells × vertices per cell).
    pub fn n_vertices(&self) -> usize {
        self.n_cells * self.model.n_vertices()
    }
    /// Writes the forces of all cells to `f` and returns the total energy (see `batch_forces`).
    pub fn forces(&mut self, x: &[[f64; 3]], f: &mut [[f64; 3]]) -> f64 {
        batch_forces(&self.model, x, f, &mut self.cell_energy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::membrane::mesh::perturb_positions;

    /// The normal sweep's (A, V) and the bending sweep's q and energy on `x`, with or without
    /// the vector kernels, and the largest relative difference of the cached 1/|N| and metric.
    fn sweeps(model: &CellModel, x: &[[f64; 3]], simd: bool) -> (f64, f64, Vec<f64>, f64, Scratch) {
        let mut s = Scratch::default();
        s.prepare(model.triangles.len(), model.edges.len());
        let mut xs = Vec::new();
        load_positions(&mut xs, x);
        let (a, v) = model.normal_sweep_with(&xs, &mut s, simd);
        let e = model.bending_sweep_with(&xs, &mut s, simd);
        (a, v, s.q[..model.edges.len()].to_vec(), e, s)
    }

    /// Largest |a − b| over the largest |b|.
    fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
        let m = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        a.iter()
            .zip(b)
            .fold(0.0f64, |w, (x, y)| w.max((x - y).abs()))
            / m
    }

    #[test]
    fn angle_diff_is_the_wrapped_angle_difference() {
        // Setup: random (x, y) = R (cos θ, sin θ) with R from 1e-6 to 1e6 and θ^eq anywhere in
        // (−π, π], θ − θ^eq near rest (|Δ| < 0.5, both sides of the polynomial's bound
        // atan 0.4 ≈ 0.38) or anywhere, so that both branches run. Reference: atan2(y, x) − θ^eq
        // wrapped (libm). The rotation rounds x' and y' to about an ulp of R, i.e. ≈ 2e-16 rad,
        // the polynomial and atan2 add an ulp of the angle, the reference one ulp of π:
        // 1e-15 rad bounds all of it with room, and is 1e-13 of any modelling error (the
        // FD gradient tests check the bending force to 1e-6). Skipped: the reference's
        // values within 1e-12 of ±π, where the wrap may pick the other end.
        let mut rng = crate::membrane::mesh::SplitMix64(7);
        let mut u = || rng.next_f64();
        let mut branches = [0usize; 2];
        let mut cases = Vec::new();
        for i in 0..20000 {
            let r = 10f64.powf(12.0 * u() - 6.0);
            let th0 = std::f64::consts::PI * (2.0 * u() - 1.0);
            let dev = if i % 2 == 0 {
                0.5
            } else {
                std::f64::consts::PI
            };
            let th = th0 + dev * (2.0 * u() - 1.0);
            let (y, x) = (r * th.sin(), r * th.cos());
            let s = 0.1 + u();
            cases.push((y, x, s, th0));
            let (d, il) = angle_diff(y, x, s, th0.cos(), th0.sin());
            let (xr, yr) = crate::membrane::bending::rotate(y, x, th0.cos(), th0.sin());
            branches[crate::membrane::bending::small_angle(yr, xr, s) as usize] += 1;
            let want = crate::membrane::bending::wrap_angle(y.atan2(x) - th0);
            if want.abs() < std::f64::consts::PI - 1e-12 {
                assert!((d - want).abs() <= 1e-15, "θ − θeq {d} vs {want}");
            }
            // 1/s: three roundings in x' s, 1/(x' s) and the product, one more in il·s.
            assert!((il * s - 1.0).abs() <= 6.7e-16, "1/s {il} for s = {s}");
        }
        assert!(
            branches[0] > 5000 && branches[1] > 5000,
            "both branches: {branches:?}"
        );
        // The four-lane kernel: the scalar bits in every lane, for vectors of four small angles,
        // of none and mixed (the cases alternate), so every blend is taken.
        #[cfg(target_arch = "x86_64")]
        if has_avx2() {
            use std::arch::x86_64::*;
            for c in cases.chunks_exact(4) {
                // Column k of the four cases: y, x, s, cos θ^eq, sin θ^eq.
                let col = |k: usize| {
                    let a: [f64; 4] = std::array::from_fn(|l| {
                        let (y, x, s, th0) = c[l];
                        [y, x, s, th0.cos(), th0.sin()][k]
                    });
                    unsafe { _mm256_loadu_pd(a.as_ptr()) }
                };
                let (d, il) = unsafe { angle_diff4(col(0), col(1), col(2), col(3), col(4)) };
                let (mut dv, mut iv) = ([0.0; 4], [0.0; 4]);
                unsafe {
                    _mm256_storeu_pd(dv.as_mut_ptr(), d);
                    _mm256_storeu_pd(iv.as_mut_ptr(), il);
                }
                for (k, &(y, x, s, th0)) in c.iter().enumerate() {
                    let (ds, is) = angle_diff(y, x, s, th0.cos(), th0.sin());
                    assert_eq!(dv[k].to_bits(), ds.to_bits(), "lane {k} of {c:?}");
                    assert_eq!(iv[k].to_bits(), is.to_bits(), "lane {k} of {c:?}");
                }
            }
        }
    }

    #[test]
    fn four_cells_side_by_side_match_one_by_one() {
        // Setup: six differently perturbed n = 4 RBCs (a group of four in vector lanes, then
        // two cells one by one) under every shear law and term mix, with stale values in `f`
        // (they must be overwritten). Reference: `forces` per cell, added into zeros. The
        // lanes do the one-cell sweeps' operations in the same order (and sum in the same lane
        // order), so forces and energies must have the same bits wherever the one-cell path is
        // the portable or AVX2 one; with AVX-512 the one-cell normal kernel's 1/|N| rounds
        // differently, and 1e-12 of the largest value is a few ulp of round-off, far below any
        // modelling error.
        let mesh = Mesh::rbc(4.0, 4);
        let nv = mesh.positions.len();
        let mut x = Vec::new();
        for c in 0..6 {
            let mut p = mesh.positions.clone();
            perturb_positions(&mut p, 0.15 * mesh.mean_edge_length(), 40 + c);
            x.extend(p);
        }
        let f_start: Vec<[f64; 3]> = (0..x.len())
            .map(|i| [i as f64 * 1e-3, -0.5, 0.25])
            .collect();
        let d = MembraneParams::default();
        let mixes = [
            d,
            MembraneParams {
                shear_law: ShearLaw::NeoHookean,
                kappa_v: 0.0,
                ..d
            },
            MembraneParams {
                kappa_s: 0.0,
                kappa_alpha: 0.0,
                kappa_b: 0.0,
                ..d
            },
            MembraneParams {
                kappa_a: 0.0,
                kappa_v: 0.0,
                ..d
            },
            MembraneParams {
                kappa_s: 0.0,
                kappa_alpha: 0.0,
                kappa_a: 0.0,
                ..d
            },
        ];
        #[cfg(target_arch = "x86_64")]
        let exact = !has_avx512();
        #[cfg(not(target_arch = "x86_64"))]
        let exact = true;
        for params in mixes {
            let model = CellModel::new(&mesh, params);
            let mut f = f_start.clone();
            let mut e = vec![0.0; 6];
            let total = batch_forces(&model, &x, &mut f, &mut e);
            let mut f1 = vec![[0.0; 3]; x.len()];
            let e1: Vec<f64> = (0..6)
                .map(|c| {
                    let r = c * nv..(c + 1) * nv;
                    model.forces(&x[r.clone()], &mut f1[r])
                })
                .collect();
            let flat = |f: &[[f64; 3]]| f.iter().flatten().copied().collect::<Vec<f64>>();
            let (a, b) = (flat(&f), flat(&f1));
            if exact {
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&a), bits(&b), "forces, {params:?}");
                assert_eq!(bits(&e), bits(&e1), "energies, {params:?}");
            }
            assert!(rel_diff(&a, &b) <= 1e-12, "forces differ, {params:?}");
            assert!(rel_diff(&e, &e1) <= 1e-12, "energies differ, {params:?}");
            assert_eq!(total, e.iter().sum::<f64>());
        }
    }

    #[test]
    fn vector_kernels_match_portable_loops() {
        // Setup: a perturbed r = 9 cell (n = 9, 1620 triangles and 2430 edges: vector steps
        // and tails of 4 and 6) and a sphere (n = 2) squashed into a pancake whose rim edges
        // fold to |θ| near π (the atan2 quadrants and the wrap). Reference: the portable loops,
        // the same formulas with divisions and square roots where the kernels refine 14-bit
        // estimates by two Newton steps: every cached value, q, A, V and the energy agree to a
        // few ulp, so 1e-12 of the largest value (resp. relative 1e-12) is generous and still
        // far below any modelling error. On a CPU with AVX2 but without AVX-512 the kernels are
        // the AVX2 ones, which do the portable loops' operations in the same order: there every
        // value must have the same bits (without AVX2 both runs are the portable loops).
        let rbc = Mesh::rbc(9.0, 9);
        let mut x1 = rbc.positions.clone();
        perturb_positions(&mut x1, 0.1 * rbc.mean_edge_length(), 3);
        let sphere = Mesh::sphere(1.0, 2);
        let mut x2 = Mesh::ellipsoid([1.0, 1.0, 0.004], 2).positions;
        perturb_positions(&mut x2, 0.0003, 21);
        for (mesh, x) in [(&rbc, &x1), (&sphere, &x2)] {
            let model = CellModel::new(mesh, MembraneParams::default());
            let (av, vv, qv, ev, sv) = sweeps(&model, x, true);
            let (ap, vp, qp, ep, sp) = sweeps(&model, x, false);
            let nt = model.triangles.len();
            let flat = |s: &Scratch| -> Vec<f64> { s.nrm[..nt].iter().flat_map(|n| n.0).collect() };
            #[cfg(target_arch = "x86_64")]
            let exact = !has_avx512();
            #[cfg(not(target_arch = "x86_64"))]
            let exact = true;
            if exact {
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&flat(&sv)), bits(&flat(&sp)), "normals");
                assert_eq!(bits(&sv.rn[..nt]), bits(&sp.rn[..nt]), "1/|N|");
                for k in 0..3 {
                    assert_eq!(
                        bits(&sv.metric[k][..nt]),
                        bits(&sp.metric[k][..nt]),
                        "metric"
                    );
                }
                assert_eq!(bits(&qv), bits(&qp), "q");
                assert_eq!(
                    bits(&[av, vv, ev]),
                    bits(&[ap, vp, ep]),
                    "area, volume, bending energy"
                );
            }
            let mut worst = rel_diff(&flat(&sv), &flat(&sp));
            worst = worst.max(rel_diff(&sv.rn[..nt], &sp.rn[..nt]));
            for k in 0..3 {
                worst = worst.max(rel_diff(&sv.metric[k][..nt], &sp.metric[k][..nt]));
            }
            println!("kernel vs portable: normal sweep {worst:.1e}");
            assert!(worst <= 1e-12, "normal sweep caches differ by {worst:e}");
            assert!((av - ap).abs() <= 1e-12 * ap && (vv - vp).abs() <= 1e-12 * vp.abs());
            let worst = rel_diff(&qv, &qp);
            println!("kernel vs portable: max |Δq| {worst:.1e} of max |q|");
            assert!(worst <= 1e-12, "q differs by {worst:e} of the largest |q|");
            assert!((ev - ep).abs() <= 1e-12 * ep.abs(), "energy {ev} vs {ep}");
        }
    }
}
