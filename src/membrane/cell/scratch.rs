//! Per-thread work arrays of the sweeps and their block sizes.

use super::*;

/// Triangles or edges per block of the force sweeps (the block buffers stay in L1).
pub(super) const BLOCK: usize = 64;
/// Partial sums per reduction: fixed, so energies do not depend on the vector width.
pub(super) const LANES: usize = 8;

/// Adds `v` into the lane accumulators in a fixed order (vectorisable, deterministic).
#[inline(always)]
pub(super) fn lane_sum(acc: &mut [f64; LANES], v: &[f64]) {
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
pub(super) struct Scratch {
    /// Per triangle: N = e1 × e2, padded to 32 bytes (the edge sweep gathers two per edge).
    pub(super) nrm: Vec<Acc>,
    /// Per triangle: twice its area (portable normal sweep).
    pub(super) at: Vec<f64>,
    /// Per triangle: six times its volume contribution (portable normal sweep).
    pub(super) vt: Vec<f64>,

    /// Per triangle: 1/|N|.
    pub(super) rn: Vec<f64>,
    /// Per triangle: the metric g11 = e1·e1, g12 = e1·e2, g22 = e2·e2 of its edge vectors
    /// e1 = x1 − x0, e2 = x2 − x0, written by the normal sweep and read by the force sweep.
    pub(super) metric: [Vec<f64>; 3],
    /// Per edge slot: q = 2√3 κ_B (θ − θ^eq)/|e|.
    pub(super) q: Vec<f64>,
    /// Per vertex: force accumulator, padded to 32 bytes so that every scatter-add is one
    /// full-width load and store (mixed 8/16-byte accesses to [f64; 3] stalled store forwarding).
    pub(super) acc: Vec<Acc>,
    /// Per vertex: a padded copy of the positions.
    pub(super) xs: Vec<Acc>,
}

/// Copies positions into the padded buffer (sequential, so the prefetcher streams it).
pub(super) fn load_positions(xs: &mut Vec<Acc>, x: &[[f64; 3]]) {
    xs.clear();
    xs.extend(x.iter().map(|p| Acc([p[0], p[1], p[2], 0.0])));
}

/// x1 − x0 of two padded positions.
#[inline(always)]
pub(super) fn sub3(a: [f64; 4], b: [f64; 4]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// a − b of two padded 4-vectors.
#[inline(always)]
pub(super) fn sub4(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]]
}

/// One padded force accumulator.
#[derive(Clone, Copy, Default)]
#[repr(align(32))]
pub(super) struct Acc(pub(super) [f64; 4]);

impl Acc {
    #[inline(always)]
    pub(super) fn add(&mut self, g: [f64; 4]) {
        for (a, b) in self.0.iter_mut().zip(g) {
            *a += b;
        }
    }
}

impl Scratch {
    pub(super) fn prepare(&mut self, nt: usize, ne: usize) {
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
    pub(super) fn clear_acc(&mut self, nv: usize) {
        self.acc.clear();
        self.acc.resize(nv, Acc::default());
    }
}

thread_local! {
    pub(super) static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}
