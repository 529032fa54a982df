//! Validation of the D3Q19 fluid (docs/model.md) against exact solutions, plus conservation,
//! determinism and snapshot tests. Small boxes; each test runs well under a few seconds in release.
//! Boxes are at least 12 nodes along x so that the vectorised chunk path (8 nodes) and the
//! one-node edge/remainder paths of the kernel are both exercised.

use rheoscope::fluid::{
    equilibrium, nu_from_tau, Collision, Fluid, FluidParams, InitialFlow, Precision, C, CS2, OPP, W,
};

fn run(f: &mut Fluid, n: usize) {
    for _ in 0..n {
        f.step();
    }
}

fn rel_l2(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

fn couette_exact(u: f64, nz: usize) -> Vec<f64> {
    (0..nz)
        .map(|k| u * (2.0 * (k as f64 + 0.5) / nz as f64 - 1.0))
        .collect()
}

/// Steady Couette flow between the moving walls, started from rest.
fn couette(precision: Precision, collision: Collision) -> (Fluid, Vec<f64>) {
    let (nz, u) = (16, 0.05);
    let params = FluidParams {
        tau: 1.0,
        collision,
        precision,
        ..FluidParams::default()
    };
    let mut f = Fluid::new([12, 3, nz], &params, u, false, InitialFlow::Rest);
    // slowest mode decays like exp(-nu (pi/nz)^2 t): 7000 steps give exp(-45)
    run(&mut f, 7000);
    (f, couette_exact(u, nz))
}

// 1. Couette. Setup: 12×3×16, τ = 1, BGK and TRT(Λ = 3/16), walls ∓0.05, from rest, 7000 steps.
// Reference: the linear profile u_x = U(2z/nz − 1) at node centres, which half-way bounce-back
// with Ladd's moving-wall term reproduces exactly (the profile is linear, so every
// discretisation error vanishes). Tolerance 1e-10: round-off plus the residual transient e^-45.
#[test]
fn couette_profile_is_exact() {
    for col in [Collision::Bgk, Collision::Trt { magic: 3.0 / 16.0 }] {
        let (f, exact) = couette(Precision::F64, col);
        let err = rel_l2(&f.ux_profile(), &exact);
        println!("Couette {col:?}: relative L2 error {err:.3e}");
        assert!(err < 1e-10, "Couette {col:?} error {err:e}");
        // also every node, not only layer means
        let nz = f.size()[2];
        let mut worst: f64 = 0.0;
        for idx in 0..f.nodes() {
            let k = idx / (12 * 3);
            worst = worst.max((f.velocity(idx)[0] - exact[k]).abs() / 0.05);
            assert!(f.velocity(idx)[1].abs() < 1e-14 && f.velocity(idx)[2].abs() < 1e-14);
        }
        assert!(worst < 1e-10, "worst node error {worst:e} (nz {nz})");
    }
}

fn poiseuille(tau: f64, collision: Collision, steps: usize) -> (Vec<f64>, Vec<f64>, f64) {
    let nz = 16;
    let fx = 1e-5;
    let params = FluidParams {
        tau,
        collision,
        body_force: [fx, 0.0, 0.0],
        ..FluidParams::default()
    };
    let mut f = Fluid::new([12, 2, nz], &params, 0.0, false, InitialFlow::Rest);
    run(&mut f, steps);
    let nu = nu_from_tau(tau);
    let exact: Vec<f64> = (0..nz)
        .map(|k| {
            let z = k as f64 + 0.5;
            fx / (2.0 * nu) * z * (nz as f64 - z)
        })
        .collect();
    (f.ux_profile(), exact, fx / nu)
}

// 2. Body-force Poiseuille. Setup: 12×2×16, walls at rest, F_x = 1e-5, from rest, until the
// slowest mode has decayed by e^-35 or more. Reference: u = F/(2ν) z(nz − z) (docs/model.md);
// TRT with Λ = 3/16 and the split Guo source reproduces it exactly (the parabola is a solution
// of the discrete scheme), so the tolerance is round-off + residual transient, 1e-10 relative.
// BGK has a τ-dependent constant slip F(16Λ − 3)/(24ν), Λ = (τ − ½)²; it is also exact, so we
// check the shifted profile to 1e-8 relative to the profile maximum.
#[test]
fn poiseuille_trt_exact_bgk_slip() {
    for (tau, steps) in [(0.8, 12000), (1.7, 4000)] {
        let (u, exact, _) = poiseuille(tau, Collision::Trt { magic: 3.0 / 16.0 }, steps);
        let err = rel_l2(&u, &exact);
        println!("Poiseuille TRT tau={tau}: relative L2 error {err:.3e}");
        assert!(err < 1e-10, "TRT tau {tau}: {err:e}");

        let (u, exact, f_over_nu) = poiseuille(tau, Collision::Bgk, steps);
        let lam = (tau - 0.5) * (tau - 0.5);
        let slip = f_over_nu * (16.0 * lam - 3.0) / 24.0;
        let umax = exact.iter().cloned().fold(0.0, f64::max);
        let worst = u
            .iter()
            .zip(&exact)
            .map(|(a, b)| (a - b - slip).abs() / umax)
            .fold(0.0, f64::max);
        let raw = rel_l2(&u, &exact);
        println!(
            "Poiseuille BGK tau={tau}: slip {slip:.4e} ({:.2e} of u_max), raw error {raw:.3e}, after slip {worst:.3e}",
            slip / umax
        );
        assert!(worst < 1e-8, "BGK tau {tau}: {worst:e}");
    }
}

/// Fitted viscosity of the lowest no-slip shear mode u_x = U sin(πz/nz) between resting walls.
fn shear_mode_nu(nz: usize, tau: f64) -> f64 {
    let params = FluidParams {
        tau,
        ..FluidParams::default()
    };
    let (nx, ny) = (1, 1);
    let mut f = Fluid::new([nx, ny, nz], &params, 0.0, false, InitialFlow::Rest);
    let kz = std::f64::consts::PI / nz as f64;
    let shape: Vec<f64> = (0..nz).map(|k| (kz * (k as f64 + 0.5)).sin()).collect();
    let u0 = 0.01;
    let mut pops = Vec::with_capacity(19 * nx * ny * nz);
    for &s in shape.iter() {
        pops.extend_from_slice(&equilibrium(1.0, [u0 * s, 0.0, 0.0]));
    }
    f.set_populations(&pops);
    let nu = nu_from_tau(tau);
    let amp = |f: &Fluid| -> f64 {
        let u = f.ux_profile();
        let num: f64 = u.iter().zip(&shape).map(|(a, b)| a * b).sum();
        let den: f64 = shape.iter().map(|b| b * b).sum();
        num / den
    };
    // diffusive scaling: the same dimensionless times ν k² t = 0.2 and 1.0 at every resolution
    let t1 = (0.2 / (nu * kz * kz)).round() as usize;
    let t2 = (1.0 / (nu * kz * kz)).round() as usize;
    run(&mut f, t1);
    let a1 = amp(&f);
    run(&mut f, t2 - t1);
    let a2 = amp(&f);
    (a1 / a2).ln() / (kz * kz * (t2 - t1) as f64)
}

// 3. Decaying shear wave. Setup: the wave runs across the channel instead of along a periodic
// direction, because the walls are always present: u_x = U sin(πz/nz) is the lowest eigenmode of
// the diffusion equation with no-slip walls at z = 0 and nz, decaying as exp(−ν (π/nz)² t) (the
// periodic-y wave u_x(y) would be disturbed by the resting walls). BGK, τ = 0.8, nz = 16, 32, 64,
// 1×1×nz (x and y are periodic and trivial), equilibrium start, amplitude fitted by projection at
// ν k² t = 0.2 and 1.0. Reference: ν = c_s²(τ − ½). The error contains the lattice Laplacian's
// O((π/nz)²) eigenvalue shift and the bounce-back wall's O(Δx²) error, so the observed order
// should be 2; tolerance 1e-3 at nz = 64, order in [1.8, 2.2].
#[test]
fn shear_wave_viscosity_second_order() {
    let tau = 0.8;
    let nu = nu_from_tau(tau);
    let errs: Vec<f64> = [16, 32, 64]
        .iter()
        .map(|&nz| (shear_mode_nu(nz, tau) - nu).abs() / nu)
        .collect();
    let o1 = (errs[0] / errs[1]).log2();
    let o2 = (errs[1] / errs[2]).log2();
    println!("shear wave nu relative errors {errs:?}, observed orders {o1:.3}, {o2:.3}");
    assert!(errs[2] < 1e-3, "finest error {:e}", errs[2]);
    assert!((1.8..2.2).contains(&o1) && (1.8..2.2).contains(&o2));
}

// 4. Mass conservation. Setup: 12×5×10, BGK τ = 0.7, walls ∓0.08, start at rest (strongly
// unsteady), plus a body force along x and y, 1000 steps. Reference: bounce-back and the
// tangential Ladd term conserve mass exactly (the Ladd corrections of a wall node sum to zero),
// so only round-off remains: tolerance 1e-12 relative.
#[test]
fn mass_conserved_with_moving_walls() {
    for precision in [Precision::F64, Precision::F32] {
        let params = FluidParams {
            tau: 0.7,
            body_force: [1e-6, 2e-6, 0.0],
            precision,
            ..FluidParams::default()
        };
        let mut f = Fluid::new([12, 5, 10], &params, 0.08, false, InitialFlow::Rest);
        let m0 = f.total_mass();
        run(&mut f, 1000);
        let drift = (f.total_mass() - m0).abs() / m0;
        println!("mass drift {precision:?}: {drift:.3e}");
        if precision == Precision::F64 {
            assert!(drift < 1e-12, "mass drift {drift:e}");
        } else {
            // f32 storage rounds every population each step: ~1e-8 per step at most
            assert!(drift < 1e-5, "f32 mass drift {drift:e}");
        }
    }
}

// 5. Wall stress. Setup: the steady Couette flow of test 1. Reference: σ_xz = η γ̇ with
// η = ρ ν, ρ = 1, γ̇ = 2U/nz, exact for the linear profile. Momentum exchange at the walls and
// the node stress −(1 − 1/2τ) Σ f_neq c_x c_z in every layer must both give it. Tolerance 1e-6
// (the spec); round-off level is expected.
#[test]
fn wall_stress_equals_viscous_stress() {
    for col in [Collision::Bgk, Collision::Trt { magic: 3.0 / 16.0 }] {
        let (f, _) = couette(Precision::F64, col);
        let [_, _, nz] = f.size();
        let expect = nu_from_tau(1.0) * 2.0 * f.wall_speed() / nz as f64;
        let ws = f.wall_stress();
        println!(
            "{col:?}: wall stress {ws:.10e}, eta*gamma {expect:.10e}, rel {:.2e}",
            (ws - expect).abs() / expect
        );
        assert!((ws - expect).abs() / expect < 1e-6);
        let prof = f.stress_xz_profile();
        assert_eq!(prof.len(), nz);
        let worst = prof
            .iter()
            .map(|s| (s - expect).abs() / expect)
            .fold(0.0, f64::max);
        println!("{col:?}: node stress profile worst rel error {worst:.2e}");
        assert!(worst < 1e-6);
    }
}

// 6. BGK = TRT when τ− = τ+, i.e. Λ = (τ − ½)². Setup: 13×4×8, τ = 0.8, moving walls, body
// force, 300 steps, forced and force-free kernels. Reference: the two operators are
// algebraically identical; the code paths differ in operation order, so agreement is to
// round-off: tolerance 1e-14 absolute on populations of order 0.05.
#[test]
fn trt_reduces_to_bgk() {
    let tau = 0.8;
    for bf in [[0.0; 3], [2e-6, 0.0, 1e-6]] {
        let mk = |collision| {
            let p = FluidParams {
                tau,
                collision,
                body_force: bf,
                ..FluidParams::default()
            };
            let mut f = Fluid::new([13, 4, 8], &p, 0.05, false, InitialFlow::Rest);
            run(&mut f, 300);
            f.populations()
        };
        let a = mk(Collision::Bgk);
        let b = mk(Collision::Trt {
            magic: (tau - 0.5) * (tau - 0.5),
        });
        let d = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        println!("BGK vs TRT(Λ=(τ-½)²), body force {bf:?}: max |Δf| = {d:.2e}");
        assert!(d < 1e-14);
    }
}

fn busy_fluid(collision: Collision, precision: Precision) -> Fluid {
    let p = FluidParams {
        tau: 0.9,
        collision,
        body_force: [1e-6, 0.0, 0.0],
        precision,
    };
    let mut f = Fluid::new([13, 5, 7], &p, 0.04, true, InitialFlow::Couette);
    let ff = f.force_field_mut().unwrap();
    for (i, v) in ff.fx.iter_mut().enumerate() {
        *v = 1e-5 * ((i * 7919 % 101) as f64 / 101.0 - 0.5);
    }
    for (i, v) in ff.fz.iter_mut().enumerate() {
        *v = 1e-5 * ((i * 104729 % 97) as f64 / 97.0 - 0.5);
    }
    f
}

// 7. Snapshot round trip and thread-count independence. Setup: 13×5×7, TRT and BGK, moving
// walls, body force and a non-uniform force field. Reference: the uninterrupted run. Both the
// literal procedure (populations() into a brand-new Fluid, which then runs the other parity of
// the AA kernel) and the parity-preserving one (set_steps_done first) must agree bit for bit, as
// must runs in 1- and 2-thread rayon pools. Tolerance: exact equality.
#[test]
fn snapshot_round_trip_and_thread_independence() {
    for precision in [Precision::F64, Precision::F32] {
        for col in [Collision::Bgk, Collision::Trt { magic: 0.25 }] {
            let mut a = busy_fluid(col, precision);
            run(&mut a, 7);
            let snap = a.populations();
            let ff = a.force_field().unwrap().clone();
            let mut b = busy_fluid(col, precision);
            b.set_populations(&snap);
            let mut c = busy_fluid(col, precision);
            c.set_steps_done(7);
            c.set_populations(&snap);
            *b.force_field_mut().unwrap() = ff.clone();
            *c.force_field_mut().unwrap() = ff;
            assert_eq!(b.populations(), snap);
            assert_eq!(c.populations(), snap);
            run(&mut a, 10);
            run(&mut b, 10);
            run(&mut c, 10);
            assert_eq!(a.populations(), b.populations(), "{col:?} {precision:?}");
            assert_eq!(a.populations(), c.populations(), "{col:?} {precision:?}");
            assert_eq!(a.wall_stress(), b.wall_stress());
            assert_eq!(c.steps_done(), 17);
        }
    }
    let in_pool = |k: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(k)
            .build()
            .unwrap()
            .install(|| {
                let mut f = busy_fluid(Collision::Trt { magic: 3.0 / 16.0 }, Precision::F64);
                run(&mut f, 51);
                (
                    f.populations(),
                    f.wall_stress(),
                    f.total_mass(),
                    f.ux_profile(),
                )
            })
    };
    let (p1, w1, m1, u1) = in_pool(1);
    let (p2, w2, m2, u2) = in_pool(2);
    assert!(p1 == p2 && w1 == w2 && m1 == m2 && u1 == u2);
}

// 8. Force field and f32 storage. (a) A uniform force field equal to a body force must give the
// same flow as the body force (the kernel adds body + field, 0 + F = F exactly): tolerance 1e-15.
// (b) f32 population storage (shifted by w_q) on the Couette case of test 1: reference the exact
// linear profile; tolerance 1e-6 relative L2 (f32 round-off of the populations ~ 3e-9 relative
// to w_q, amplified by 1/U in the relative error).
#[test]
fn force_field_matches_body_force_and_f32_couette() {
    let fb = [3e-6, -1e-6, 0.0];
    let p_body = FluidParams {
        tau: 0.9,
        body_force: fb,
        ..FluidParams::default()
    };
    let p_field = FluidParams {
        tau: 0.9,
        ..FluidParams::default()
    };
    let mut a = Fluid::new([12, 3, 10], &p_body, 0.03, false, InitialFlow::Rest);
    let mut b = Fluid::new([12, 3, 10], &p_field, 0.03, true, InitialFlow::Rest);
    assert!(a.force_field().is_none());
    {
        let ff = b.force_field_mut().unwrap();
        ff.fx.fill(fb[0]);
        ff.fy.fill(fb[1]);
    }
    run(&mut a, 500);
    run(&mut b, 500);
    let d = a
        .populations()
        .iter()
        .zip(b.populations())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    let dv = (0..a.nodes())
        .map(|i| (a.velocity(i)[0] - b.velocity(i)[0]).abs())
        .fold(0.0, f64::max);
    println!("body force vs uniform field: max |Δf| {d:.2e}, max |Δu_x| {dv:.2e}");
    assert!(d <= 1e-15 && dv <= 1e-15);
    assert!(b.memory_bytes() > a.memory_bytes());

    let (f, exact) = couette(Precision::F32, Collision::Bgk);
    let err = rel_l2(&f.ux_profile(), &exact);
    println!("f32 Couette relative L2 error {err:.3e}");
    assert!(err < 1e-6, "f32 Couette {err:e}");
}

// Consistency of the public helpers: density, velocity and fill_macroscopic agree; the
// equilibrium has the requested moments; set_tau keeps Λ.
#[test]
fn helpers_consistent() {
    let f0 = equilibrium(1.1, [0.01, -0.02, 0.03]);
    let rho: f64 = f0.iter().sum();
    assert!((rho - 1.1).abs() < 1e-15);
    let mut f = busy_fluid(Collision::Trt { magic: 0.25 }, Precision::F64);
    run(&mut f, 5);
    let n = f.nodes();
    let (mut r, mut x, mut y, mut z) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    f.fill_macroscopic(&mut r, &mut x, &mut y, &mut z);
    for i in 0..n {
        assert_eq!(r[i], f.density(i));
        assert_eq!([x[i], y[i], z[i]], f.velocity(i));
    }
    let tm = f.tau_minus();
    f.set_tau(1.2);
    assert!(((f.tau_minus() - 0.5) * 0.7 - 0.25).abs() < 1e-15);
    assert!(((tm - 0.5) * 0.4 - 0.25).abs() < 1e-15);
    assert!((nu_from_tau(0.8) - CS2 * 0.3).abs() < 1e-16);
}

/// One step of the model written the plain way: pull streaming between two lattices, periodic in
/// x and y, Ladd's moving half-way bounce-back at z = 0 (wall velocity −u) and z = nz (+u), and
/// the BGK/TRT collision with the Guo source of `force` (per node, body force included).
/// `f` is `[node][q]` in canonical order, as `Fluid::populations` gives it.
fn plain_step(
    f: &[f64],
    size: [usize; 3],
    tau: (f64, f64),
    u_wall: f64,
    force: &[[f64; 3]],
) -> Vec<f64> {
    let [nx, ny, nz] = size;
    let n = nx * ny * nz;
    let (op, om) = (1.0 / tau.0, 1.0 / tau.1);
    // post-collision populations
    let mut post = vec![0.0; 19 * n];
    for x in 0..n {
        let g = &f[19 * x..19 * x + 19];
        let rho: f64 = g.iter().sum();
        let mut u = [0.0; 3];
        for (q, c) in C.iter().enumerate() {
            for d in 0..3 {
                u[d] += g[q] * c[d] as f64;
            }
        }
        let fo = force[x];
        let u: [f64; 3] = std::array::from_fn(|d| (u[d] + 0.5 * fo[d]) / rho);
        let feq = equilibrium(rho, u);
        let cu = |q: usize| (0..3).map(|d| C[q][d] as f64 * u[d]).sum::<f64>();
        let cf = |q: usize| (0..3).map(|d| C[q][d] as f64 * fo[d]).sum::<f64>();
        let uf: f64 = (0..3).map(|d| u[d] * fo[d]).sum();
        for q in 0..19 {
            let o = OPP[q];
            let (fp, fm) = (0.5 * (g[q] + g[o]), 0.5 * (g[q] - g[o]));
            let (ep, em) = (0.5 * (feq[q] + feq[o]), 0.5 * (feq[q] - feq[o]));
            // Guo: w [9 (c·u)(c·F) − 3 u·F] (even) + w 3 c·F (odd), each with its (1 − ω/2)
            let sp = W[q] * (9.0 * cu(q) * cf(q) - 3.0 * uf);
            let sm = W[q] * 3.0 * cf(q);
            post[19 * x + q] = g[q] - op * (fp - ep) - om * (fm - em)
                + (1.0 - 0.5 * op) * sp
                + (1.0 - 0.5 * om) * sm;
        }
    }
    let mut out = vec![0.0; 19 * n];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let x = i + nx * (j + ny * k);
                for q in 0..19 {
                    let c = C[q];
                    let ks = k as isize - c[2] as isize;
                    out[19 * x + q] = if ks < 0 || ks >= nz as isize {
                        // came back from the wall: f_q = f*_opp − 6 w (c_opp · u_w)
                        let uw = if ks < 0 { -u_wall } else { u_wall };
                        let o = OPP[q];
                        post[19 * x + o] - 6.0 * W[o] * C[o][0] as f64 * uw
                    } else {
                        let is = (i as isize - c[0] as isize).rem_euclid(nx as isize) as usize;
                        let js = (j as isize - c[1] as isize).rem_euclid(ny as isize) as usize;
                        post[19 * (is + nx * (js + ny * ks as usize)) + q]
                    };
                }
            }
        }
    }
    out
}

// 9. The in-place kernel against the plain step. Setup: boxes whose x sizes hit every path of the
// sweep (one node; two end nodes only; end nodes with chunks of 1, 2, 4 and 8), populations
// 10 % off equilibrium at random, moving walls, a non-uniform force field plus a body force,
// BGK and TRT, six steps (both parities of the AA pattern, twice over). Reference: `plain_step`.
// Tolerance: 1e-15 absolute on populations of about 0.05, i.e. a few units in the last place:
// the two differ only in the order of their sums.
#[test]
fn in_place_kernel_equals_the_plain_step() {
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for size in [[1, 1, 3], [2, 3, 4], [5, 2, 3], [12, 3, 4], [27, 4, 5]] {
        for collision in [Collision::Bgk, Collision::Trt { magic: 0.25 }] {
            let params = FluidParams {
                tau: 0.8,
                collision,
                body_force: [2e-6, -1e-6, 0.0],
                precision: Precision::F64,
            };
            let u_wall = 0.03;
            let mut fl = Fluid::new(size, &params, u_wall, true, InitialFlow::Rest);
            let n = fl.nodes();
            let mut pops = Vec::with_capacity(19 * n);
            for _ in 0..n {
                let u = [0.02 * rnd(), 0.02 * rnd(), 0.02 * rnd()];
                let rho = 1.0 + 0.05 * rnd();
                for v in equilibrium(rho, u) {
                    pops.push(v * (1.0 + 0.1 * rnd()));
                }
            }
            fl.set_populations(&pops);
            let ff = fl.force_field_mut().unwrap();
            let mut force = vec![[0.0; 3]; n];
            for (x, fo) in force.iter_mut().enumerate() {
                for (d, v) in [&mut ff.fx, &mut ff.fy, &mut ff.fz].into_iter().enumerate() {
                    v[x] = 1e-4 * rnd();
                    fo[d] = v[x] + params.body_force[d];
                }
            }
            let tau_m = fl.tau_minus();
            let mut want = pops;
            for step in 0..6 {
                fl.step();
                want = plain_step(&want, size, (params.tau, tau_m), u_wall, &force);
                let got = fl.populations();
                let worst = got
                    .iter()
                    .zip(&want)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(
                    worst < 1e-15,
                    "{size:?} {collision:?} step {step}: populations differ by {worst:e}"
                );
            }
        }
    }
}
