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

mod collide;
mod lattice;
mod probe;
mod velocity;

pub(crate) use collide::Coefs;
use collide::*;
use lattice::*;
pub(crate) use lattice::{ForceIn, Lattice};
pub(crate) use probe::Pattern;
pub(crate) use velocity::VelocityOut;
use velocity::*;

use super::{ExactSum, C, OPP, W};
// The sweep's workers share the lattice through a `SharedPtr` (see the module doc for why the
// accesses of different nodes never overlap).
use crate::SharedPtr;
use rayon::prelude::*;

/// Nodes per vectorised chunk along x.
pub(crate) const LANES: usize = 8;

/// Population storage type. Compute is always f64.
pub(crate) trait Real:
    Copy + Send + Sync + Default + crate::mem::Zeroable + 'static
{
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
pub(super) fn wrap(i: isize, n: usize) -> usize {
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
pub(super) fn shift<T: Real>(q: usize) -> f64 {
    if T::SHIFT {
        W[q]
    } else {
        0.0
    }
}
