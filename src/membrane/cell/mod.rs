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
//! holds the AVX-512 path to round-off and the AVX2 path to the bit. `energies` is an
//! independent, plain evaluation of the same energies (libm atan2, no caching, no fused multiply-adds) that the tests
//! differentiate numerically. `batch_forces` evaluates many cells sharing one reference mesh in
//! parallel (rayon, one task per group of four cells, each group writing only its own force
//! slices), the four side by side in vector lanes (`four`: the same three sweeps with the bits
//! of the portable loops), bit-identical for any thread count.

use super::area::AreaParams;
use super::bending::{
    angle_diff, dihedral_angle, fold_barrier, BendingParams, ANGLE_SMALL_C, ANGLE_SMALL_T,
    ANGLE_XS_RANGE, ATAN_MOREBITS, ATAN_P, ATAN_Q, FOLD_BARRIER_ONSET,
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

mod batch;
mod build;
mod four;
mod params;
mod scratch;
mod simd;
mod sweep;
#[cfg(test)]
mod tests;

pub use batch::{batch_forces, CellSet};
pub use params::{EnergyBreakdown, MembraneParams, ShearLaw};
use scratch::*;
#[cfg(target_arch = "x86_64")]
use simd::*;
use sweep::*;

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
