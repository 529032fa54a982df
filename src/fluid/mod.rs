//! D3Q19 lattice-Boltzmann fluid between moving walls (docs/model.md; limits in docs/stability.md).
//!
//! Lattice units throughout (Δx = Δt = 1, ρ0 = 1). The box is `[nx, ny, nz]`, periodic in x and
//! y, with half-way bounce-back walls at z = 0 (velocity (−U, 0, 0)) and z = nz (velocity
//! (+U, 0, 0)), so the nominal shear rate is γ̇ = 2U/nz. Node (i, j, k) sits at (i+½, j+½, k+½);
//! every public per-node field uses the linear index `idx = i + nx·(j + ny·k)` ([`Fluid::index`]).
//!
//! Collision: BGK or TRT (magic parameter Λ = (τ+ − ½)(τ− − ½)), with Guo's forcing whose source
//! is split into an odd part (factor 1 − 1/(2τ−)) and an even part (factor 1 − 1/(2τ+)); for BGK
//! both factors are 1 − 1/(2τ). The macroscopic velocity is u = (Σ f c + F/2)/ρ everywhere.
//!
//! The kernel (see `kernel.rs`) is one fused, in-place stream–collide sweep (the AA pattern:
//! one lattice, 304 B per node update in f64, 152 B in f32), vectorised across nodes along x and
//! parallel over z layers with rayon; results do not depend on the thread count. Memory:
//! 19 × 8 B (f64) or 19 × 4 B (f32) per node plus two ghost layers, plus 24 B per node for the
//! optional force field.
//!
//! Stability (docs/stability.md): τ must exceed ½ (BGK is fragile below ≈ 0.55, prefer TRT there); the
//! wall speed is a Mach number Ma = √3 U, density varies by about Ma², so keep U ≲ 0.1.

mod kernel;

pub mod bench;

use kernel::{Coefs, ForceIn, Lattice, VelocityOut};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Lattice speed of sound squared, c_s² = 1/3.
pub const CS2: f64 = 1.0 / 3.0;

/// D3Q19 velocities. Opposite directions are adjacent: `OPP[q] = q + 1` for odd q.
pub const C: [[i32; 3]; 19] = [
    [0, 0, 0],
    [1, 0, 0],
    [-1, 0, 0],
    [0, 1, 0],
    [0, -1, 0],
    [0, 0, 1],
    [0, 0, -1],
    [1, 1, 0],
    [-1, -1, 0],
    [1, -1, 0],
    [-1, 1, 0],
    [1, 0, 1],
    [-1, 0, -1],
    [1, 0, -1],
    [-1, 0, 1],
    [0, 1, 1],
    [0, -1, -1],
    [0, 1, -1],
    [0, -1, 1],
];

/// D3Q19 weights: 1/3 rest, 1/18 axis, 1/36 face diagonals.
pub const W: [f64; 19] = [
    1.0 / 3.0,
    1.0 / 18.0,
    1.0 / 18.0,
    1.0 / 18.0,
    1.0 / 18.0,
    1.0 / 18.0,
    1.0 / 18.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
    1.0 / 36.0,
];

/// Index of the opposite direction: `C[OPP[q]] = −C[q]`.
pub const OPP: [usize; 19] = [
    0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15, 18, 17,
];

/// Kinematic viscosity of relaxation time τ: ν = c_s²(τ − ½).
pub fn nu_from_tau(tau: f64) -> f64 {
    CS2 * (tau - 0.5)
}

/// Equilibrium populations f_q^eq(ρ, u) = w_q ρ [1 + 3 c·u + 4.5 (c·u)² − 1.5 u²].
pub fn equilibrium(rho: f64, u: [f64; 3]) -> [f64; 19] {
    let usq = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    let mut f = [0.0; 19];
    for q in 0..19 {
        let c = C[q];
        let cu = c[0] as f64 * u[0] + c[1] as f64 * u[1] + c[2] as f64 * u[2];
        f[q] = W[q] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * usq);
    }
    f
}

/// Collision operator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Collision {
    /// Single relaxation time τ (Bhatnagar–Gross–Krook).
    Bgk,
    /// Two relaxation times: the even part relaxes with τ+ = τ (sets ν), the odd part with τ−
    /// from the magic parameter Λ = (τ+ − ½)(τ− − ½). Λ = 3/16 puts a bounce-back wall exactly
    /// half-way for Poiseuille flow; Λ = 1/4 is the most stable; Λ = (τ − ½)² is BGK.
    Trt {
        /// Λ (dimensionless, > 0). Suggested 3/16.
        magic: f64,
    },
}

/// Population storage precision (the arithmetic is always f64).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Precision {
    /// 8 B per population: 152 B per node.
    F64,
    /// 4 B per population, stored as f − w (shifted by the rest equilibrium to keep the
    /// round-off small): 76 B per node, about half the memory traffic; velocity errors of about
    /// 1e-6 relative.
    F32,
}

/// Fluid parameters (plain data).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FluidParams {
    /// Relaxation time τ (τ+ for TRT), lattice time units; default 1.0; must exceed ½.
    /// Sets the viscosity ν = (τ − ½)/3: raising it makes the fluid more viscous.
    pub tau: f64,
    /// Collision operator; default BGK.
    pub collision: Collision,
    /// Uniform body force density (lattice force per node) added to the force field in every
    /// step; default [0, 0, 0]. A non-zero value selects the forced kernel.
    pub body_force: [f64; 3],
    /// Population storage precision; default F64. F32 halves memory and traffic.
    pub precision: Precision,
}

impl Default for FluidParams {
    fn default() -> Self {
        FluidParams {
            tau: 1.0,
            collision: Collision::Bgk,
            body_force: [0.0; 3],
            precision: Precision::F64,
        }
    }
}

/// Initial velocity field (the populations start at equilibrium with ρ = 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum InitialFlow {
    /// u = 0.
    Rest,
    /// The linear Couette profile u_x = U (2z/nz − 1) at node centres z = k + ½.
    Couette,
}

/// Per-node force density (lattice units, force per node), canonical node index. The fluid never
/// clears it: the caller zeroes it and spreads into it before each step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ForceField {
    /// x components.
    pub fx: Vec<f64>,
    /// y components.
    pub fy: Vec<f64>,
    /// z components.
    pub fz: Vec<f64>,
}

impl ForceField {
    /// A zero field of `n` nodes.
    pub fn zeros(n: usize) -> Self {
        ForceField {
            fx: vec![0.0; n],
            fy: vec![0.0; n],
            fz: vec![0.0; n],
        }
    }

    /// A zero field of `n` nodes, or an error when the memory cannot be had.
    pub fn try_zeros(n: usize) -> Result<Self, crate::mem::AllocError> {
        let part = || crate::mem::zeroed(n, "force field");
        Ok(ForceField {
            fx: part()?,
            fy: part()?,
            fz: part()?,
        })
    }

    /// Set every component to zero (keeps the allocation).
    pub fn clear(&mut self) {
        self.fx.fill(0.0);
        self.fy.fill(0.0);
        self.fz.fill(0.0);
    }
}

enum Store {
    F64(Lattice<f64>),
    F32(Lattice<f32>),
}

macro_rules! with_lat {
    ($store:expr, $l:ident => $e:expr) => {
        match $store {
            Store::F64($l) => $e,
            Store::F32($l) => $e,
        }
    };
}

/// A sum whose result does not depend on the order of its terms: each term is cut to a
/// multiple of 2⁻⁸⁰ and added as an integer (terms of 2²⁴ or more, or not finite, are added as
/// floats, so a blow-up still shows). The wall momentum is summed so, node by node: the same
/// bits for any thread count and any split of the walls among processes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ExactSum {
    fixed: i128,
    rest: f64,
}

impl ExactSum {
    const SCALE: f64 = (1u128 << 80) as f64;

    /// Adds a term.
    #[inline]
    pub fn add(&mut self, v: f64) {
        if v.abs() < (1 << 24) as f64 {
            self.fixed = self.fixed.wrapping_add((v * Self::SCALE) as i128);
        } else {
            self.rest += v;
        }
    }

    /// Adds another sum's terms.
    pub fn merge(&mut self, o: ExactSum) {
        self.fixed = self.fixed.wrapping_add(o.fixed);
        self.rest += o.rest;
    }

    /// The sum, rounded once.
    pub fn value(&self) -> f64 {
        self.fixed as f64 / Self::SCALE + self.rest
    }

    /// The sum as three floats (bit patterns) for a transport of floats.
    pub fn to_words(self) -> [f64; 3] {
        let f = self.fixed as u128;
        [
            f64::from_bits((f >> 64) as u64),
            f64::from_bits(f as u64),
            self.rest,
        ]
    }

    /// Inverse of [`ExactSum::to_words`].
    pub fn from_words(w: &[f64]) -> ExactSum {
        let f = ((w[0].to_bits() as u128) << 64) | w[1].to_bits() as u128;
        ExactSum {
            fixed: f as i128,
            rest: w[2],
        }
    }
}

/// The fluid: populations, walls, optional force field.
pub struct Fluid {
    size: [usize; 3],
    params: FluidParams,
    wall_speed: f64,
    force: Option<ForceField>,
    store: Store,
    steps: u64,
    wall_stress: f64,
    /// The nodes [x0, x1, y0, y1] whose wall momentum is counted (a block of a larger box).
    wall_region: [usize; 4],
    /// Their momentum handed to the (bottom, top) wall in the last step.
    wall_sums: [ExactSum; 2],
}

impl Fluid {
    /// A fluid box of `size = [nx, ny, nz]` nodes at ρ = 1 and equilibrium, with walls moving at
    /// ∓`wall_speed` (bottom −x, top +x). With `with_force_field` a zeroed [`ForceField`] is
    /// allocated and used by every step; without it the force-free kernel runs (unless
    /// `params.body_force` is non-zero).
    ///
    /// # Panics
    /// If a dimension is zero, τ ≤ ½, TRT's Λ ≤ 0, or the memory cannot be had.
    pub fn new(
        size: [usize; 3],
        params: &FluidParams,
        wall_speed: f64,
        with_force_field: bool,
        init: InitialFlow,
    ) -> Fluid {
        Fluid::try_new(size, params, wall_speed, with_force_field, init)
            .unwrap_or_else(|e| panic!("{e}"))
    }

    /// [`Fluid::new`], with an error instead of a panic when the memory cannot be had.
    ///
    /// # Panics
    /// If a dimension is zero, τ ≤ ½, or TRT's Λ ≤ 0 (a plan's validation excludes them).
    pub fn try_new(
        size: [usize; 3],
        params: &FluidParams,
        wall_speed: f64,
        with_force_field: bool,
        init: InitialFlow,
    ) -> Result<Fluid, crate::mem::AllocError> {
        assert!(
            size.iter().all(|&n| n > 0),
            "fluid box size {size:?} must be positive in every direction"
        );
        check_params(params);
        let [nx, ny, nz] = size;
        let store = match params.precision {
            Precision::F64 => Store::F64(Lattice::try_new(nx, ny, nz)?),
            Precision::F32 => Store::F32(Lattice::try_new(nx, ny, nz)?),
        };
        let n = nx * ny * nz;
        let force = match with_force_field {
            true => Some(ForceField::try_zeros(n)?),
            false => None,
        };
        let mut fluid = Fluid {
            size,
            params: *params,
            wall_speed,
            force,
            store,
            steps: 0,
            wall_stress: 0.0,
            wall_region: [0, nx, 0, ny],
            wall_sums: [ExactSum::default(); 2],
        };
        let layer = nx * ny;
        with_lat!(&mut fluid.store, lat => {
            for idx in 0..n {
                let z = (idx / layer) as f64 + 0.5;
                let ux = match init {
                    InitialFlow::Rest => 0.0,
                    InitialFlow::Couette => wall_speed * (2.0 * z / nz as f64 - 1.0),
                };
                let f = equilibrium(1.0, [ux, 0.0, 0.0]);
                for (q, v) in f.iter().enumerate() {
                    lat.set(idx, q, false, *v);
                }
            }
        });
        Ok(fluid)
    }

    /// Box size `[nx, ny, nz]`.
    pub fn size(&self) -> [usize; 3] {
        self.size
    }

    /// Number of fluid nodes nx·ny·nz.
    pub fn nodes(&self) -> usize {
        self.size.iter().product()
    }

    /// Linear node index of (i, j, k): `i + nx·(j + ny·k)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.size[0] * (j + self.size[1] * k)
    }

    fn coefs(&self) -> (Coefs, bool) {
        let tp = self.params.tau;
        let (tm, trt) = match self.params.collision {
            Collision::Bgk => (tp, false),
            Collision::Trt { magic } => (0.5 + magic / (tp - 0.5), true),
        };
        let (om_p, om_m) = (1.0 / tp, 1.0 / tm);
        (
            Coefs {
                om_p,
                om_m,
                src_p: 1.0 - 0.5 * om_p,
                src_m: 1.0 - 0.5 * om_m,
            },
            trt,
        )
    }

    /// τ− of the current parameters (equal to τ for BGK).
    pub fn tau_minus(&self) -> f64 {
        match self.params.collision {
            Collision::Bgk => self.params.tau,
            Collision::Trt { magic } => 0.5 + magic / (self.params.tau - 0.5),
        }
    }

    /// One time step: the fused collision (with the Guo source of force field + body force) and
    /// streaming, then the walls. Updates [`Fluid::wall_stress`].
    pub fn step(&mut self) {
        self.advance(None);
    }

    /// [`Fluid::step`], leaving the velocity u = (Σ f c + F/2)/ρ of the streamed populations —
    /// [`Fluid::velocity`] after the step, the same bits — in `u` at the nodes of every row
    /// r = j + ny·k with `rows[r]` (the other nodes are left as they are). Most rows are taken
    /// inside the sweep, right after their neighbour planes, to read populations that were just
    /// touched; on the paper's box that saves less than hoped (README, Performance).
    ///
    /// # Panics
    /// If `rows` does not hold ny·nz flags or `u` a value per node.
    pub fn step_with_velocity(&mut self, rows: &[bool], u: &mut [[f64; 3]]) {
        self.advance(Some(VelocityOut { rows, u }));
    }

    fn advance(&mut self, out: Option<VelocityOut<'_>>) {
        let (k, trt) = self.coefs();
        let swapped = self.steps % 2 == 1;
        let force = force_in(&self.force, self.params.body_force);
        let u = self.wall_speed;
        let region = self.wall_region;
        let (bottom, top) =
            with_lat!(&mut self.store, lat => lat.step(swapped, trt, &k, force, u, out, region));
        self.set_wall_sums([bottom, top]);
        self.steps += 1;
    }

    /// The wall momentum of the last step from the nodes of [`Fluid::count_walls_in`].
    pub fn wall_sums(&self) -> [ExactSum; 2] {
        self.wall_sums
    }

    /// Sets the wall momentum of the last step (a whole box's, from the sums of its blocks)
    /// and with it [`Fluid::wall_stress`].
    pub fn set_wall_sums(&mut self, sums: [ExactSum; 2]) {
        let area = (self.size[0] * self.size[1]) as f64;
        self.wall_sums = sums;
        self.wall_stress = (sums[0].value() - sums[1].value()) / (2.0 * area);
    }

    /// Counts the wall momentum of the nodes [x0, x1) × [y0, y1) only (a block of a larger
    /// box; its padding belongs to other blocks).
    pub fn count_walls_in(&mut self, region: [usize; 4]) {
        self.wall_region = region;
    }

    /// Appends the 19 populations of each of the `n` nodes from (i, j, k) on along x (wrapping)
    /// to `out`, in the order of [`Fluid::populations`].
    pub fn read_run(&self, at: [usize; 3], n: usize, out: &mut Vec<f64>) {
        let s = self.swapped();
        with_lat!(&self.store, lat => lat.read_run(at, n, s, out));
    }

    /// Sets the populations of the nodes from (i, j, k) on along x from `src` (19 per node, as
    /// [`Fluid::read_run`] gives them).
    pub fn write_run(&mut self, at: [usize; 3], src: &[f64]) {
        let s = self.swapped();
        with_lat!(&mut self.store, lat => lat.write_run(at, src, s));
    }

    /// Sets the step counter without touching the storage: the populations are about to be
    /// written in full in the layout of the new parity.
    pub fn relabel_steps(&mut self, steps: u64) {
        self.steps = steps;
    }

    /// Steps done since construction (or since [`Fluid::set_steps_done`]).
    pub fn steps_done(&self) -> u64 {
        self.steps
    }

    /// Set the step counter (for restoring a snapshot); the populations are kept. The internal
    /// layout alternates with the step parity, so the populations are re-laid out if needed.
    pub fn set_steps_done(&mut self, steps: u64) {
        if steps % 2 != self.steps % 2 {
            let f = self.populations();
            self.steps = steps;
            self.set_populations(&f);
        } else {
            self.steps = steps;
        }
    }

    /// Set the wall speed U (bottom −U, top +U along x), taking effect at the next step.
    pub fn set_wall_speed(&mut self, u: f64) {
        self.wall_speed = u;
    }

    /// The wall speed U.
    pub fn wall_speed(&self) -> f64 {
        self.wall_speed
    }

    /// Change τ (τ+ for TRT) from the next step on; TRT keeps its Λ, so τ− follows.
    ///
    /// # Panics
    /// If τ ≤ ½.
    pub fn set_tau(&mut self, tau: f64) {
        let mut p = self.params;
        p.tau = tau;
        check_params(&p);
        self.params = p;
    }

    /// Change the collision operator from the next step on.
    ///
    /// # Panics
    /// If a TRT magic parameter is not positive.
    pub fn set_collision(&mut self, collision: Collision) {
        let mut p = self.params;
        p.collision = collision;
        check_params(&p);
        self.params = p;
    }

    /// Set the uniform body force density from the next step on.
    pub fn set_body_force(&mut self, f: [f64; 3]) {
        self.params.body_force = f;
    }

    /// The parameters in force.
    pub fn params(&self) -> &FluidParams {
        &self.params
    }

    /// The force field, if the fluid was built with one. The caller zeroes it and fills it
    /// before each step.
    pub fn force_field_mut(&mut self) -> Option<&mut ForceField> {
        self.force.as_mut()
    }

    /// The force field, if the fluid was built with one.
    pub fn force_field(&self) -> Option<&ForceField> {
        self.force.as_ref()
    }

    fn swapped(&self) -> bool {
        self.steps % 2 == 1
    }

    /// Total force density on node `idx`: force field (as it is now, i.e. as used by the last
    /// step unless the caller changed it since) + body force.
    #[inline]
    pub fn force_at(&self, idx: usize) -> [f64; 3] {
        let b = self.params.body_force;
        match &self.force {
            Some(f) => [b[0] + f.fx[idx], b[1] + f.fy[idx], b[2] + f.fz[idx]],
            None => b,
        }
    }

    /// The 19 current populations of node `idx` (direction order of [`C`]).
    pub fn node_populations(&self, idx: usize) -> [f64; 19] {
        let s = self.swapped();
        with_lat!(&self.store, lat => lat.node(idx, s))
    }

    /// Density ρ = Σ f of node `idx`.
    pub fn density(&self, idx: usize) -> f64 {
        self.node_populations(idx).iter().sum()
    }

    fn moments(&self, idx: usize) -> (f64, [f64; 3], [f64; 19]) {
        let f = self.node_populations(idx);
        let mut rho = 0.0;
        let mut j = [0.0; 3];
        for q in 0..19 {
            rho += f[q];
            for a in 0..3 {
                j[a] += f[q] * C[q][a] as f64;
            }
        }
        let ff = self.force_at(idx);
        let u = [
            (j[0] + 0.5 * ff[0]) / rho,
            (j[1] + 0.5 * ff[1]) / rho,
            (j[2] + 0.5 * ff[2]) / rho,
        ];
        (rho, u, f)
    }

    /// Velocity u = (Σ f c + F/2)/ρ of node `idx`, F = force field + body force.
    pub fn velocity(&self, idx: usize) -> [f64; 3] {
        self.moments(idx).1
    }

    /// ρ and u of every node (slices of length nx·ny·nz, canonical index), in parallel.
    ///
    /// # Panics
    /// If a slice has the wrong length.
    pub fn fill_macroscopic(
        &self,
        rho: &mut [f64],
        ux: &mut [f64],
        uy: &mut [f64],
        uz: &mut [f64],
    ) {
        let n = self.nodes();
        assert!(
            rho.len() == n && ux.len() == n && uy.len() == n && uz.len() == n,
            "fill_macroscopic: every slice must hold {n} nodes"
        );
        let layer = self.size[0] * self.size[1];
        rho.par_chunks_mut(layer)
            .zip(ux.par_chunks_mut(layer))
            .zip(uy.par_chunks_mut(layer))
            .zip(uz.par_chunks_mut(layer))
            .enumerate()
            .for_each(|(k, (((r, x), y), z))| {
                for l in 0..layer {
                    let (rr, u, _) = self.moments(k * layer + l);
                    r[l] = rr;
                    x[l] = u[0];
                    y[l] = u[1];
                    z[l] = u[2];
                }
            });
    }

    /// Per-layer map, reduced in a fixed order per layer (deterministic).
    fn layer_map(&self, f: impl Fn(usize) -> f64 + Sync) -> Vec<f64> {
        let layer = self.size[0] * self.size[1];
        (0..self.size[2])
            .into_par_iter()
            .map(|k| {
                let mut s = 0.0;
                for l in 0..layer {
                    s += f(k * layer + l);
                }
                s
            })
            .collect()
    }

    /// Total mass Σ ρ; summed per layer then over layers in order, so independent of threads.
    pub fn total_mass(&self) -> f64 {
        self.layer_map(|i| self.density(i)).iter().sum()
    }

    /// Wall shear stress of the last step from momentum exchange: (x-momentum handed to the
    /// bottom wall − that handed to the top wall)/(2 nx ny) = σ_xz; steady Couette gives +η γ̇.
    pub fn wall_stress(&self) -> f64 {
        self.wall_stress
    }

    /// Viscous shear stress σ_xz of node `idx` from the current populations:
    /// −(1 − 1/(2τ)) [Σ f_neq c_x c_z + ½ (F_x u_z + u_x F_z)] (Guo's force correction; τ = τ+ for
    /// TRT since the stress is an even moment).
    pub fn node_stress_xz(&self, idx: usize) -> f64 {
        let (rho, u, f) = self.moments(idx);
        let feq = equilibrium(rho, u);
        let mut s = 0.0;
        for q in 0..19 {
            s += (f[q] - feq[q]) * (C[q][0] * C[q][2]) as f64;
        }
        let ff = self.force_at(idx);
        s += 0.5 * (ff[0] * u[2] + u[0] * ff[2]);
        -(1.0 - 0.5 / self.params.tau) * s
    }

    /// Per z layer, the mean node σ_xz ([`Fluid::node_stress_xz`]); length nz.
    pub fn stress_xz_profile(&self) -> Vec<f64> {
        let a = (self.size[0] * self.size[1]) as f64;
        self.layer_map(|i| self.node_stress_xz(i))
            .into_iter()
            .map(|s| s / a)
            .collect()
    }

    /// Per z layer, the mean u_x; length nz.
    pub fn ux_profile(&self) -> Vec<f64> {
        let a = (self.size[0] * self.size[1]) as f64;
        self.layer_map(|i| self.velocity(i)[0])
            .into_iter()
            .map(|s| s / a)
            .collect()
    }

    /// All populations in canonical order `[node idx][19 directions]`, independent of the
    /// internal layout and step parity (for snapshots).
    pub fn populations(&self) -> Vec<f64> {
        let n = self.nodes();
        let mut out = vec![0.0; 19 * n];
        let s = self.swapped();
        with_lat!(&self.store, lat => {
            out.par_chunks_mut(19).enumerate().for_each(|(idx, o)| {
                o.copy_from_slice(&lat.node(idx, s));
            })
        });
        out
    }

    /// Inverse of [`Fluid::populations`]: stepping afterwards continues bit for bit as the
    /// fluid the populations came from (given the same step parity, parameters, wall speed and
    /// force field; set the step counter first with [`Fluid::set_steps_done`]). In f32 mode the
    /// values are rounded to storage precision.
    ///
    /// # Panics
    /// If `f.len() != 19 · nodes`.
    pub fn set_populations(&mut self, f: &[f64]) {
        let n = self.nodes();
        assert_eq!(f.len(), 19 * n, "set_populations: expected 19 × {n} values");
        let s = self.swapped();
        with_lat!(&mut self.store, lat => {
            for idx in 0..n {
                for q in 0..19 {
                    lat.set(idx, q, s, f[19 * idx + q]);
                }
            }
        });
    }

    /// Bytes held by the populations and the force field.
    pub fn memory_bytes(&self) -> usize {
        let lat = with_lat!(&self.store, lat => lat.bytes());
        let ff = self
            .force
            .as_ref()
            .map_or(0, |f| (f.fx.len() + f.fy.len() + f.fz.len()) * 8);
        lat + ff
    }

    /// Bytes moved per node update by the kernel: 2 × 19 × the storage size (in-place).
    pub fn bytes_per_update(&self) -> f64 {
        Self::bytes_per_update_of(self.params.precision)
    }

    /// Bytes an in-place update moves in `precision`: 19 populations read and written.
    pub fn bytes_per_update_of(precision: Precision) -> f64 {
        match precision {
            Precision::F64 => 304.0,
            Precision::F32 => 152.0,
        }
    }
}

/// The force of the Guo source and of the velocity: the field (if any) + the body force.
fn force_in(field: &Option<ForceField>, body: [f64; 3]) -> ForceIn<'_> {
    ForceIn {
        field: field.as_ref().map(|f| (&f.fx[..], &f.fy[..], &f.fz[..])),
        body,
    }
}

fn check_params(p: &FluidParams) {
    assert!(
        p.tau > 0.5 && p.tau.is_finite(),
        "fluid tau = {} must exceed 0.5 (viscosity (tau - 0.5)/3 must be positive)",
        p.tau
    );
    if let Collision::Trt { magic } = p.collision {
        assert!(
            magic > 0.0 && magic.is_finite(),
            "TRT magic parameter {magic} must be positive (3/16 or 1/4 are usual)"
        );
    }
}
