//! Membrane module tests: meshes, energies and forces, batches, geometry, stretching.
//! Every test opens with its setup, its reference and why its tolerance is what it is.

use rheoscope::membrane::bending::{dihedral_angle, dihedral_gradient};
use rheoscope::membrane::geometry;
use rheoscope::membrane::mesh::{perturb_positions, rotate_positions, translate_positions};
use rheoscope::membrane::shear::{triangle_forces, triangle_reference};
use rheoscope::membrane::stretch::{self, run_stretch, StretchConfig};
use rheoscope::membrane::*;
use std::collections::HashSet;

fn zero_params() -> MembraneParams {
    MembraneParams {
        shear_law: ShearLaw::Skalak,
        kappa_s: 0.0,
        kappa_alpha: 0.0,
        area_barrier: 0.0,
        fold_barrier: 0.0,
        kappa_b: 0.0,
        kappa_a: 0.0,
        kappa_v: 0.0,
    }
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn forces_of(model: &CellModel, x: &[[f64; 3]]) -> (Vec<[f64; 3]>, f64) {
    let mut f = vec![[0.0; 3]; x.len()];
    let e = model.forces(x, &mut f);
    (f, e)
}

/// A perturbed r = 9 red blood cell, shifted away from the origin.
fn perturbed_rbc(n: usize, rel_amp: f64, seed: u64) -> (Mesh, Vec<[f64; 3]>) {
    let mesh = Mesh::rbc(9.0, n);
    let mut x = mesh.positions.clone();
    perturb_positions(&mut x, rel_amp * mesh.mean_edge_length(), seed);
    translate_positions(&mut x, [31.0, 47.0, 80.0]);
    (mesh, x)
}

/// Max over all vertex components of |F − (−∇E)_FD| divided by max_v |F_v|.
fn fd_error(model: &CellModel, x: &[[f64; 3]], h: f64) -> f64 {
    let (f, e) = forces_of(model, x);
    let e2 = model.energy(x);
    assert!(
        (e - e2).abs() <= 1e-12 * e.abs().max(1e-300),
        "forces() energy {e} vs energies() {e2}"
    );
    let fmax = f.iter().map(|v| norm(*v)).fold(0.0, f64::max);
    assert!(fmax > 0.0);
    let mut xp = x.to_vec();
    let mut worst = 0.0f64;
    for v in 0..x.len() {
        for k in 0..3 {
            xp[v][k] = x[v][k] + h;
            let ep = model.energy(&xp);
            xp[v][k] = x[v][k] - h;
            let em = model.energy(&xp);
            xp[v][k] = x[v][k];
            let fd = -(ep - em) / (2.0 * h);
            worst = worst.max((fd - f[v][k]).abs() / fmax);
        }
    }
    worst
}

#[test]
fn mesh_counts() {
    // Setup: geodesic icosahedra n = 1..5 and 9. Reference: 20 n² triangles, 30 n² edges,
    // 10 n² + 2 vertices (docs/model.md; n = 9: 1620 and 812). Exact integers: no tolerance.
    for n in [1usize, 2, 3, 4, 5, 9] {
        let m = Mesh::icosphere(n);
        assert_eq!(m.triangles.len(), 20 * n * n, "n = {n}");
        assert_eq!(m.n_vertices(), 10 * n * n + 2, "n = {n}");
        assert_eq!(m.edges.len(), 30 * n * n, "n = {n}");
    }
    let m = Mesh::rbc(9.0, 9);
    assert_eq!((m.triangles.len(), m.n_vertices()), (1620, 812));
    // a vertex on +z
    assert!(Mesh::icosphere(3)
        .positions
        .iter()
        .any(|p| (p[2] - 1.0).abs() < 1e-15));
}

#[test]
fn mesh_closed_outward_euler() {
    // Setup: RBC, sphere and ellipsoid meshes n = 1..6. Reference: a closed orientable surface of
    // genus 0 has V − E + F = 2, every edge in exactly two triangles, each directed edge once;
    // outward orientation gives positive volume and, for the sphere, every triangle normal
    // pointing away from the centre. Exact combinatorics; signs only.
    for n in 1..=6 {
        for m in [
            Mesh::rbc(9.0, n),
            Mesh::sphere(2.0, n),
            Mesh::ellipsoid([3.0, 2.0, 1.0], n),
        ] {
            let (v, e, f) = (
                m.n_vertices() as i64,
                m.edges.len() as i64,
                m.triangles.len() as i64,
            );
            assert_eq!(v - e + f, 2);
            let mut directed = HashSet::new();
            for t in &m.triangles {
                for k in 0..3 {
                    assert!(
                        directed.insert((t[k], t[(k + 1) % 3])),
                        "directed edge twice"
                    );
                }
            }
            for &(a, b) in &directed {
                assert!(directed.contains(&(b, a)), "edge {a}-{b} has one triangle");
            }
            assert_eq!(2 * m.edges.len(), 3 * m.triangles.len());
            for ed in &m.edges {
                let t0 = m.triangles[ed.tri[0] as usize];
                let t1 = m.triangles[ed.tri[1] as usize];
                assert!(t0.contains(&ed.opp[0]) && t1.contains(&ed.opp[1]));
                assert!(!ed.v.contains(&ed.opp[0]) && !ed.v.contains(&ed.opp[1]));
            }
            assert!(geometry::volume(&m.positions, &m.triangles) > 0.0);
        }
        let s = Mesh::sphere(1.0, n);
        for t in &s.triangles {
            let [a, b, c] = t.map(|i| s.positions[i as usize]);
            let nrm = cross(
                [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
                [c[0] - a[0], c[1] - a[1], c[2] - a[2]],
            );
            assert!(nrm[0] * a[0] + nrm[1] * a[1] + nrm[2] * a[2] > 0.0);
        }
        // vertex areas add up to the area
        let va: f64 = s.vertex_areas().iter().sum();
        assert!((va - geometry::area(&s.positions, &s.triangles)).abs() < 1e-12);
    }
}

#[test]
fn rbc_volume_and_inertia_ellipsoid() {
    // Setup: r = 9 Evans–Fung cell, n = 9. Reference: docs/model.md — volume 1.13–1.15·10³
    // (asked here 1.10–1.16·10³: the inscribed mesh loses a little), inertia ellipsoid
    // a = b = 1.1 r (±3 %), c = 0.36 r (±5 %), short axis along z, î = +z.
    let m = Mesh::rbc(9.0, 9);
    let v = geometry::volume(&m.positions, &m.triangles);
    let ie = geometry::inertia_ellipsoid(&m.positions, &m.triangles);
    println!(
        "rbc r=9 n=9: V = {v:.2}, A = {:.2}, semi-axes = {:?}",
        geometry::area(&m.positions, &m.triangles),
        ie.semi_axes.map(|s| s / 9.0)
    );
    assert!((1100.0..1160.0).contains(&v), "V = {v}");
    assert!((ie.volume - v).abs() < 1e-9 * v);
    let [a, b, c] = ie.semi_axes;
    assert!(
        (a / 9.9 - 1.0).abs() < 0.03 && (b / 9.9 - 1.0).abs() < 0.03,
        "a={a} b={b}"
    );
    assert!((c / 3.24 - 1.0).abs() < 0.05, "c={c}");
    assert!(ie.orientation()[2].abs() > 1.0 - 1e-9);
    let i = geometry::intrinsic_orientation(&m.positions, &m.labels);
    assert!((i[2] - 1.0).abs() < 1e-12);
    // rotating by 90° about x maps z to −y; labels stay with the body
    let mut r = m.clone();
    r.rotate([90.0, 0.0, 0.0]);
    r.translate([5.0, 6.0, 7.0]);
    let i = geometry::intrinsic_orientation(&r.positions, &r.labels);
    assert!((i[1] + 1.0).abs() < 1e-12, "{i:?}");
    let o = geometry::inertia_ellipsoid(&r.positions, &r.triangles).orientation();
    assert!(o[1].abs() > 1.0 - 1e-9);
    let c = geometry::volume_centroid(&r.positions, &r.triangles);
    assert!((c[0] - 5.0).abs() < 1e-9 && (c[1] - 6.0).abs() < 1e-9 && (c[2] - 7.0).abs() < 1e-9);
}

#[test]
fn sphere_and_ellipsoid_volumes_converge() {
    // Setup: sphere R = 2 and ellipsoid [3, 2, 1], n = 4, 8, 16, 32. Reference: 4/3 π R³ and
    // 4/3 π abc; the inscribed polyhedron's error falls like 1/n², so it must decrease
    // monotonically and be below 0.2 % at n = 32. The inertia ellipsoid must recover the axes.
    let mut last = (f64::MAX, f64::MAX);
    for n in [4usize, 8, 16, 32] {
        let s = Mesh::sphere(2.0, n);
        let e = Mesh::ellipsoid([3.0, 2.0, 1.0], n);
        let es = (geometry::volume(&s.positions, &s.triangles)
            / (4.0 / 3.0 * std::f64::consts::PI * 8.0)
            - 1.0)
            .abs();
        let ee = (geometry::volume(&e.positions, &e.triangles)
            / (4.0 / 3.0 * std::f64::consts::PI * 6.0)
            - 1.0)
            .abs();
        println!("n={n}: sphere volume error {es:.2e}, ellipsoid {ee:.2e}");
        assert!(es < last.0 && ee < last.1);
        last = (es, ee);
        if n == 32 {
            assert!(es < 2e-3 && ee < 2e-3);
            let ie = geometry::inertia_ellipsoid(&e.positions, &e.triangles);
            for (k, want) in [3.0, 2.0, 1.0].iter().enumerate() {
                assert!(
                    (ie.semi_axes[k] / want - 1.0).abs() < 2e-3,
                    "{:?}",
                    ie.semi_axes
                );
            }
        }
    }
}

fn term_params() -> Vec<(&'static str, MembraneParams)> {
    let z = zero_params();
    vec![
        (
            "skalak",
            MembraneParams {
                kappa_s: 0.02,
                kappa_alpha: 1.0,
                ..z
            },
        ),
        ("skalak-shear-only", MembraneParams { kappa_s: 0.02, ..z }),
        (
            "neo-hookean",
            MembraneParams {
                shear_law: ShearLaw::NeoHookean,
                kappa_s: 0.02,
                ..z
            },
        ),
        (
            "bending",
            MembraneParams {
                kappa_b: 0.004,
                ..z
            },
        ),
        ("area", MembraneParams { kappa_a: 1.0, ..z }),
        ("volume", MembraneParams { kappa_v: 1.0, ..z }),
        (
            "area+volume",
            MembraneParams {
                kappa_a: 1.0,
                kappa_v: 1.0,
                ..z
            },
        ),
        ("all-skalak", MembraneParams::default()),
        (
            "all-neo-hookean",
            MembraneParams {
                shear_law: ShearLaw::NeoHookean,
                ..Default::default()
            },
        ),
    ]
}

#[test]
fn forces_are_minus_energy_gradient() {
    // Setup: r = 9 cell, n = 3 (180 triangles), every vertex perturbed by up to 5 % and 10 % of
    // the mean edge length, each term alone and both full models. Reference: central finite
    // differences of the energy (computed by a separate code path, `energies`), h = 1e-4 of the
    // edge length: truncation ~ (h/l)² ≈ 1e-8, round-off ~ 1e-16·E/h ≲ 1e-10 of the force scale,
    // so a relative 1e-6 (of the largest vertex force) leaves a wide margin and still catches any
    // wrong factor or sign.
    for (amp, seed) in [(0.05, 1u64), (0.10, 2u64)] {
        let (mesh, x) = perturbed_rbc(3, amp, seed);
        let h = 1e-4 * mesh.mean_edge_length();
        for (name, p) in term_params() {
            let model = CellModel::new(&mesh, p);
            let err = fd_error(&model, &x, h);
            println!("{name} amp {amp}: max relative FD error {err:.2e}");
            assert!(err < 1e-6, "{name}: {err}");
        }
    }
}

#[test]
fn area_barrier_forces_are_minus_its_energy_gradient() {
    // Setup: a sphere mesh (n = 3) as the reference of a shape squeezed to [1.2, 0.8, 0.25], so
    // that triangles span area ratios from below 0.3 to above the barrier's onset 1/√3 (both
    // branches and the switch between them are crossed), Skalak with the barrier. Reference and
    // tolerance as in `forces_are_minus_energy_gradient`.
    let reference = Mesh::sphere(1.0, 3);
    let mut x: Vec<[f64; 3]> = reference
        .positions
        .iter()
        .map(|p| [1.2 * p[0], 0.8 * p[1], 0.25 * p[2]])
        .collect();
    perturb_positions(&mut x, 0.03, 11);
    let ratios: Vec<f64> = reference
        .triangles
        .iter()
        .map(|t| {
            let t = [t[0] as usize, t[1] as usize, t[2] as usize];
            let a = |y: &[[f64; 3]]| geometry::area(y, &[[0, 1, 2]]);
            a(&t.map(|i| x[i])) / a(&t.map(|i| reference.positions[i]))
        })
        .collect();
    let lo = ratios.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = ratios.iter().cloned().fold(0.0, f64::max);
    assert!(lo < 0.3 && hi > 0.6, "area ratios {lo}..{hi}");
    let p = MembraneParams {
        kappa_s: 0.02,
        kappa_alpha: 1.0,
        area_barrier: 0.5,
        ..zero_params()
    };
    let model = CellModel::new(&reference, p);
    let err = fd_error(&model, &x, 1e-5);
    assert!(err < 1e-6, "barrier: {err}");
}

#[test]
fn area_barrier_makes_the_resistance_to_compression_grow() {
    // Setup: one triangle compressed equibiaxially to area ratio a (λ = √a), pure dilation law
    // (κ_S = 0, κ_α = 1). Reference: the Skalak resistance −∂w/∂a = κ_α a(1 − a²)/3 peaks at
    // a = 1/√3 and falls to 0 at a = 0, so a triangle pressed past the peak collapses; with
    // κ_c = 0.02 κ_α (above the 0.018 κ_α the onset's doc derives) it grows at every a.
    // Central differences of w in a (step 1e-4; a smooth w, so truncation ~1e-8): a strict
    // comparison between points 0.02 apart is far above that.
    let law = |kc: f64| SkalakParams {
        kappa_s: 0.0,
        kappa_alpha: 1.0,
        area_barrier: kc,
    };
    let resistance = |kc: f64, a: f64| {
        let w = |a: f64| stretched_triangle_energy(&law(kc), a.sqrt(), a.sqrt(), [0.0; 3]);
        -(w(a + 1e-4) - w(a - 1e-4)) / 2e-4
    };
    let grid: Vec<f64> = (5..=49).map(|k| 0.02 * k as f64).collect();
    let falls = grid
        .windows(2)
        .any(|w| resistance(0.0, w[0]) < resistance(0.0, w[1]));
    assert!(
        falls,
        "the bare Skalak law should lose resistance below 1/√3"
    );
    for w in grid.windows(2) {
        let (lo, hi) = (resistance(0.02, w[0]), resistance(0.02, w[1]));
        assert!(lo > hi, "a = {}: {lo} ≤ {hi} at a = {}", w[0], w[1]);
    }
    // Above the onset the barrier is exactly absent: the paper's law, bit for bit.
    for a in [0.6f64, 0.9, 1.0, 1.2] {
        let l = a.sqrt();
        assert_eq!(
            stretched_triangle_energy(&law(0.0), l, l, [0.0; 3]),
            stretched_triangle_energy(&law(0.3), l, l, [0.0; 3])
        );
    }
}

#[test]
fn forces_fd_large_deformation() {
    // Setup: a sphere mesh (n = 3) used as the reference of an ellipsoid [1.6, 1, 0.6] shape
    // (strains of tens of percent, dihedral angles far from rest), each term and both laws.
    // Reference and tolerance as in `forces_are_minus_energy_gradient`.
    let reference = Mesh::sphere(1.0, 3);
    let mut x = Mesh::ellipsoid([1.6, 1.0, 0.6], 3).positions;
    perturb_positions(&mut x, 0.03, 7);
    for (name, p) in term_params() {
        let model = CellModel::new(&reference, p);
        let err = fd_error(&model, &x, 1e-5);
        assert!(err < 1e-6, "{name}: {err}");
    }
}

#[test]
fn dihedral_gradient_near_pi() {
    // Setup: two triangles of an edge folded to θ = ±(π − δ), δ = 1e-2 and 1e-4, plus generic
    // angles, with a skewed geometry. Reference: central differences of θ itself (atan2 is smooth
    // away from the exact fold); h = 1e-6 gives truncation ~ h²θ''' ≲ 1e-8 relative to |∇θ| ~ 1,
    // so 1e-6 relative is safe.
    let a = [0.1, -0.2, 0.05];
    let b = [1.3, 0.1, -0.1];
    for &target in &[
        3.13,
        -3.13,
        std::f64::consts::PI - 1e-4,
        -std::f64::consts::PI + 1e-4,
        0.0,
        1.0,
        -2.0,
    ] {
        // c in the plane y > 0 (in a frame around the edge), d rotated about the edge
        let e = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let le = norm(e);
        let t = [e[0] / le, e[1] / le, e[2] / le];
        let mut u = cross(t, [0.0, 0.0, 1.0]);
        let lu = norm(u);
        u = [u[0] / lu, u[1] / lu, u[2] / lu];
        let w = cross(t, u);
        let c = [
            a[0] + 0.3 * e[0] + 0.8 * u[0],
            a[1] + 0.3 * e[1] + 0.8 * u[1],
            a[2] + 0.3 * e[2] + 0.8 * u[2],
        ];
        // d = a + 0.6 e − 0.7 (cos φ u + sin φ w): φ = 0 is flat (θ = 0)
        let d_of = |phi: f64| {
            let (s, co) = phi.sin_cos();
            [0, 1, 2].map(|k| a[k] + 0.6 * e[k] - 0.7 * (co * u[k] + s * w[k]))
        };
        // find φ with θ(φ) = target by scanning then bisection-free Newton on the closed form
        let mut phi = 0.0;
        for _ in 0..200 {
            let th = dihedral_angle(a, b, c, d_of(phi));
            let dth = (dihedral_angle(a, b, c, d_of(phi + 1e-7))
                - dihedral_angle(a, b, c, d_of(phi - 1e-7)))
                / 2e-7;
            let diff = rheoscope::membrane::bending::wrap_angle(target - th);
            if diff.abs() < 1e-13 {
                break;
            }
            phi += (diff / dth).clamp(-0.3, 0.3);
        }
        let d = d_of(phi);
        let (theta, g) = dihedral_gradient(a, b, c, d);
        assert!(
            (theta - target).abs() < 1e-9,
            "theta {theta} target {target}"
        );
        let pts = [a, b, c, d];
        let h = 1e-6;
        let gmax = g.iter().map(|v| norm(*v)).fold(0.0, f64::max);
        for m in 0..4 {
            for k in 0..3 {
                let mut p = pts;
                p[m][k] += h;
                let tp = dihedral_angle(p[0], p[1], p[2], p[3]);
                p[m][k] -= 2.0 * h;
                let tm = dihedral_angle(p[0], p[1], p[2], p[3]);
                let fd = rheoscope::membrane::bending::wrap_angle(tp - tm) / (2.0 * h);
                assert!(
                    (fd - g[m][k]).abs() < 1e-6 * gmax,
                    "θ={target} vertex {m} comp {k}: fd {fd} vs {}",
                    g[m][k]
                );
            }
        }
        // the gradient sums to zero
        let sum = [0, 1, 2].map(|k| g[0][k] + g[1][k] + g[2][k] + g[3][k]);
        assert!(norm(sum) < 1e-12 * gmax);
    }
}

#[test]
fn zero_force_at_rest() {
    // Setup: the r = 9, n = 9 rest cell (and a sphere and an ellipsoid) with every term on, both
    // laws. Reference: the reference shape is stress-free by construction (θ = θ_eq, A = A0,
    // V = V0, C = 𝟙), so only round-off remains: max |F| < 1e-12 of the typical force scale,
    // taken as the largest vertex force of the same cell perturbed by 5 % of an edge (and the
    // rest energy, pure round-off of (I1² + 2 I1 − 2 I2), below 1e-12 of that shape's energy).
    for mesh in [
        Mesh::rbc(9.0, 9),
        Mesh::sphere(5.0, 6),
        Mesh::ellipsoid([6.0, 4.0, 3.0], 6),
    ] {
        for law in [ShearLaw::Skalak, ShearLaw::NeoHookean] {
            let model = CellModel::new(
                &mesh,
                MembraneParams {
                    shear_law: law,
                    ..Default::default()
                },
            );
            let (f, e) = forces_of(&model, &mesh.positions);
            let mut xp = mesh.positions.clone();
            perturb_positions(&mut xp, 0.05 * mesh.mean_edge_length(), 3);
            let (fp, ep) = forces_of(&model, &xp);
            let scale = fp.iter().map(|v| norm(*v)).fold(0.0, f64::max);
            let rest = f.iter().map(|v| norm(*v)).fold(0.0, f64::max);
            println!(
                "rest max |F| / scale = {:.2e} (scale {scale:.3e}), energy {e:.2e}",
                rest / scale
            );
            assert!(rest < 1e-12 * scale);
            assert!(e.abs() < 1e-12 * ep);
        }
    }
}

#[test]
fn zero_net_force_and_torque() {
    // Setup: random shapes (r = 9, n = 6, 10 % perturbations, far from the origin), every term
    // alone and together. Reference: translation and rotation invariance of every energy imply
    // Σ F = 0 and Σ (x − c) × F = 0 exactly; round-off bounds them by ~1e-15 of Σ |F| (times the
    // cell size r for torques): 1e-12 relative.
    for seed in 0..3 {
        let (mesh, x) = perturbed_rbc(6, 0.10, 100 + seed);
        let c = geometry::vertex_centroid(&x);
        for (name, p) in term_params() {
            let model = CellModel::new(&mesh, p);
            let (f, _) = forces_of(&model, &x);
            let mut net = [0.0; 3];
            let mut tor = [0.0; 3];
            let mut abs = 0.0;
            for (xv, fv) in x.iter().zip(&f) {
                let r = [xv[0] - c[0], xv[1] - c[1], xv[2] - c[2]];
                let t = cross(r, *fv);
                for k in 0..3 {
                    net[k] += fv[k];
                    tor[k] += t[k];
                }
                abs += norm(*fv);
            }
            assert!(
                norm(net) < 1e-12 * abs,
                "{name}: net force {net:?} vs {abs}"
            );
            assert!(norm(tor) < 1e-12 * abs * 9.0, "{name}: net torque {tor:?}");
        }
    }
}

#[test]
fn energy_invariant_under_rigid_motion() {
    // Setup: a random shape (r = 9, n = 6, 10 %), rotated by (30°, 40°, 50°) and translated by
    // (13, −7, 101). Reference: every energy depends on the shape only. Round-off of the moved
    // coordinates (~1e-15 relative) propagates into the penalty terms through (A − A0)² and
    // (V − V0)² with A − A0 of a few percent: 1e-10 relative leaves margin.
    let (mesh, x) = perturbed_rbc(6, 0.10, 5);
    let model = CellModel::new(&mesh, MembraneParams::default());
    let e0 = model.energies(&x);
    let mut y = x.clone();
    rotate_positions(&mut y, [30.0, 40.0, 50.0]);
    translate_positions(&mut y, [13.0, -7.0, 101.0]);
    let e1 = model.energies(&y);
    for (a, b) in [
        (e0.shear, e1.shear),
        (e0.bending, e1.bending),
        (e0.area, e1.area),
        (e0.volume, e1.volume),
    ] {
        assert!((a - b).abs() <= 1e-10 * a.abs(), "{a} vs {b}");
    }
}

#[test]
fn energy_decreases_along_force() {
    // Setup: random shape (r = 9, n = 6, 10 %), full models, a step x + ε F with ε chosen so the
    // largest displacement is 1e-4 of an edge. Reference: first-order expansion
    // E(x + εF) − E(x) = −ε |F|² + O(ε²): it must be negative and match to 1 %.
    let (mesh, x) = perturbed_rbc(6, 0.10, 9);
    for law in [ShearLaw::Skalak, ShearLaw::NeoHookean] {
        let model = CellModel::new(
            &mesh,
            MembraneParams {
                shear_law: law,
                ..Default::default()
            },
        );
        let (f, e0) = forces_of(&model, &x);
        let fmax = f.iter().map(|v| norm(*v)).fold(0.0, f64::max);
        let eps = 1e-4 * mesh.mean_edge_length() / fmax;
        let y: Vec<[f64; 3]> = x
            .iter()
            .zip(&f)
            .map(|(p, q)| [0, 1, 2].map(|k| p[k] + eps * q[k]))
            .collect();
        let e1 = model.energy(&y);
        let f2: f64 = f
            .iter()
            .map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            .sum();
        assert!(e1 < e0);
        assert!(((e0 - e1) / (eps * f2) - 1.0).abs() < 0.01);
    }
}

#[test]
fn sphere_bending_energy_is_8_pi_kappa() {
    // Setup: unit sphere meshes n = 16 and 32 with a flat reference (θ_eq = 0), κ_B = 1, the edge
    // sum √3 κ_B Σ θ². Reference: Helfrich energy of a sphere 8π κ_B (docs/model.md); the
    // geodesic triangles are not all equilateral, which leaves a discretisation offset of the
    // order of a percent: 2 %.
    let b = BendingParams {
        kappa_b: 1.0,
        fold_barrier: 0.0,
    };
    for n in [16usize, 32] {
        let m = Mesh::sphere(1.0, n);
        let e: f64 = m
            .edges
            .iter()
            .map(|ed| {
                let p = |i: u32| m.positions[i as usize];
                b.edge_energy(
                    dihedral_angle(p(ed.v[0]), p(ed.v[1]), p(ed.opp[0]), p(ed.opp[1])),
                    0.0,
                )
            })
            .sum();
        let rel = e / (8.0 * std::f64::consts::PI) - 1.0;
        println!("n={n}: E_B/(8πκ_B) − 1 = {rel:.4}");
        assert!(rel.abs() < 0.02);
        // the sphere is convex: every θ positive
        assert!(m.edges.iter().all(|ed| {
            let p = |i: u32| m.positions[i as usize];
            dihedral_angle(p(ed.v[0]), p(ed.v[1]), p(ed.opp[0]), p(ed.opp[1])) > 0.0
        }));
    }
}

fn stretched_triangle_energy<S: StrainEnergy>(law: &S, l1: f64, l2: f64, rot: [f64; 3]) -> f64 {
    let mut x = vec![[0.0, 0.0, 0.0], [1.0, 0.2, 0.0], [0.3, 0.9, 0.0]];
    let r = triangle_reference(x[0], x[1], x[2]);
    for p in x.iter_mut() {
        *p = [l1 * p[0], l2 * p[1], p[2]];
    }
    rotate_positions(&mut x, rot);
    let e1 = [x[1][0] - x[0][0], x[1][1] - x[0][1], x[1][2] - x[0][2]];
    let e2 = [x[2][0] - x[0][0], x[2][1] - x[0][1], x[2][2] - x[0][2]];
    triangle_forces(law, &r, e1, e2).0 / r[3]
}

#[test]
fn energy_densities_match_closed_forms() {
    // Setup: one triangle of arbitrary shape in the xy plane, stretched by principal stretches
    // (λ1, λ2) along x and y (uniaxial (λ, 1), equibiaxial (λ, λ), general), then rotated in
    // space. Reference: w_S = (κ_S/12)(I1² + 2I1 − 2I2) + (κ_α/12)I2², w_NH = (κ_S/6)(I1 − 1 +
    // 1/(I2 + 1)) with I1 = λ1² + λ2² − 2, I2 = λ1²λ2² − 1. Only round-off differs: 1e-12.
    let sk = SkalakParams {
        kappa_s: 0.7,
        kappa_alpha: 3.0,
        area_barrier: 0.0,
    };
    let nh = NeoHookeanParams { kappa_s: 0.7 };
    for (l1, l2) in [(1.3, 1.0), (0.8, 1.0), (1.2, 1.2), (0.9, 0.9), (1.5, 0.7)] {
        let i1: f64 = l1 * l1 + l2 * l2 - 2.0;
        let i2: f64 = l1 * l1 * l2 * l2 - 1.0;
        let ws = 0.7 / 12.0 * (i1 * i1 + 2.0 * i1 - 2.0 * i2) + 3.0 / 12.0 * i2 * i2;
        let wn = 0.7 / 6.0 * (i1 - 1.0 + 1.0 / (i2 + 1.0));
        for rot in [[0.0; 3], [20.0, -75.0, 133.0]] {
            let a = stretched_triangle_energy(&sk, l1, l2, rot);
            let b = stretched_triangle_energy(&nh, l1, l2, rot);
            assert!(
                (a - ws).abs() < 1e-12 * ws.abs().max(1e-3),
                "skalak {l1},{l2}: {a} vs {ws}"
            );
            assert!(
                (b - wn).abs() < 1e-12 * wn.abs().max(1e-3),
                "nh {l1},{l2}: {b} vs {wn}"
            );
        }
    }
}

/// One triangle's (energy, f1, f2) from its reference data and edge vectors.
type TriangleLaw = dyn Fn(&[f64; 4], [f64; 3], [f64; 3]) -> (f64, [f64; 3], [f64; 3]);

#[test]
fn small_strain_shear_modulus_is_kappa_s_over_3() {
    // Setup: a flat square patch (two triangles) in simple shear x → x + γ y, γ = 1e-4, and the
    // shear stress read off the force on the top edge. Reference: G_s = κ_S/3 for both laws
    // (docs/model.md): energy per area w = G_s γ²/2 and shear traction σ_xy = G_s γ, up to O(γ²)
    // corrections (1e-4 relative) — tolerance 1e-3.
    let ks = 0.9;
    let laws: [(&str, Box<TriangleLaw>); 2] = [
        (
            "skalak",
            Box::new(move |r, e1, e2| {
                triangle_forces(
                    &SkalakParams {
                        kappa_s: ks,
                        kappa_alpha: 5.0,
                        area_barrier: 0.0,
                    },
                    r,
                    e1,
                    e2,
                )
            }),
        ),
        (
            "neo-hookean",
            Box::new(move |r, e1, e2| {
                triangle_forces(&NeoHookeanParams { kappa_s: ks }, r, e1, e2)
            }),
        ),
    ];
    for (name, law) in laws.iter() {
        let g = 1e-4;
        let x0 = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        let tris = [[0usize, 1, 2], [0, 2, 3]];
        let x: Vec<[f64; 3]> = x0.iter().map(|p| [p[0] + g * p[1], p[1], 0.0]).collect();
        let mut f = [[0.0; 3]; 4];
        let mut w = 0.0;
        for t in tris {
            let r = triangle_reference(x0[t[0]], x0[t[1]], x0[t[2]]);
            let e1 = [0, 1, 2].map(|k| x[t[1]][k] - x[t[0]][k]);
            let e2 = [0, 1, 2].map(|k| x[t[2]][k] - x[t[0]][k]);
            let (e, f1, f2) = law(&r, e1, e2);
            w += e;
            for k in 0..3 {
                f[t[1]][k] += f1[k];
                f[t[2]][k] += f2[k];
                f[t[0]][k] -= f1[k] + f2[k];
            }
        }
        let g_energy = 2.0 * w / (g * g);
        // x-force the patch exerts against the top edge (vertices 2, 3), per edge length 1
        let traction = -(f[2][0] + f[3][0]);
        let g_force = traction / g;
        println!(
            "{name}: G_s from energy {g_energy:.6}, from traction {g_force:.6}, κ_S/3 = {:.6}",
            ks / 3.0
        );
        assert!((g_energy / (ks / 3.0) - 1.0).abs() < 1e-3);
        assert!((g_force / (ks / 3.0) - 1.0).abs() < 1e-3);
    }
}

#[test]
fn zero_moduli_remove_terms() {
    // Setup: a random shape with all moduli 0, and with each term alone. Reference: a zero
    // modulus removes its term: the forces are exactly zero, the other energies exactly zero.
    let (mesh, x) = perturbed_rbc(4, 0.1, 11);
    let (f, e) = forces_of(&CellModel::new(&mesh, zero_params()), &x);
    assert!(e == 0.0 && f.iter().all(|v| *v == [0.0; 3]));
    let m = CellModel::new(
        &mesh,
        MembraneParams {
            kappa_b: 0.004,
            ..zero_params()
        },
    );
    let eb = m.energies(&x);
    assert!(eb.shear == 0.0 && eb.area == 0.0 && eb.volume == 0.0 && eb.bending > 0.0);
    // the breakdown adds up to what forces() returns
    let full = CellModel::new(&mesh, MembraneParams::default());
    let (_, e) = forces_of(&full, &x);
    assert!((full.energies(&x).total() - e).abs() < 1e-12 * e);
}

#[test]
fn batch_forces_bit_identical_across_threads() {
    // Setup: 37 perturbed r = 9 cells (n = 4) in one flat array, evaluated in a 1-thread and a
    // 2-thread rayon pool, and cell by cell. Reference: each cell is computed by one task in a
    // fixed order, so the results must agree bit for bit (no tolerance).
    let mesh = Mesh::rbc(9.0, 4);
    let model = CellModel::new(&mesh, MembraneParams::default());
    let nv = mesh.n_vertices();
    let mut x = Vec::new();
    for c in 0..37u64 {
        let mut xc = mesh.positions.clone();
        perturb_positions(&mut xc, 0.07 * mesh.mean_edge_length(), c);
        translate_positions(&mut xc, [c as f64 * 21.0, 0.5, -3.0]);
        x.extend(xc);
    }
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut f = vec![[0.0; 3]; x.len()];
            let mut e = vec![0.0; 37];
            let tot = batch_forces(&model, &x, &mut f, &mut e);
            (f, e, tot)
        })
    };
    let (f1, e1, t1) = run(1);
    let (f2, e2, t2) = run(2);
    assert_eq!(t1.to_bits(), t2.to_bits());
    assert!(e1.iter().zip(&e2).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(f1
        .iter()
        .zip(&f2)
        .all(|(a, b)| (0..3).all(|k| a[k].to_bits() == b[k].to_bits())));
    // and the same as one cell at a time
    for c in [0usize, 17, 36] {
        let (fc, _) = forces_of(&model, &x[c * nv..(c + 1) * nv]);
        assert!(fc.iter().zip(&f1[c * nv..]).all(|(a, b)| a == b));
    }
    let mut set = CellSet::new(model.clone(), 37);
    let mut f3 = vec![[0.0; 3]; x.len()];
    assert_eq!(set.forces(&x, &mut f3).to_bits(), t1.to_bits());
}

#[test]
fn angular_momentum_of_rigid_rotation() {
    // Setup: sphere R = 3 (n = 16) rotating rigidly, v = ω × r, ω = (0.1, −0.2, 0.3), plus a
    // uniform translation that the centre velocity removes. Reference: for a spherical shell
    // (1/A)∮ r × (ω × r) dA = (2/3) R² ω; the polyhedral quadrature of the vertex areas is
    // accurate to ~1/n²: 1 %.
    let m = Mesh::sphere(3.0, 16);
    let w = [0.1, -0.2, 0.3];
    let cv = [1.0, 2.0, -0.5];
    let u: Vec<[f64; 3]> = m
        .positions
        .iter()
        .map(|r| {
            let c = cross(w, *r);
            [c[0] + cv[0], c[1] + cv[1], c[2] + cv[2]]
        })
        .collect();
    let l = geometry::angular_momentum(&m.positions, &u, &m.vertex_areas(), [0.0; 3], cv);
    for k in 0..3 {
        assert!((l[k] / (6.0 * w[k]) - 1.0).abs() < 0.01, "{l:?}");
    }
}

#[test]
fn si_conversion_of_stretch_units() {
    // Setup: SI moduli of a healthy cell. Reference: 1 N/m = 1e6 pN/µm, 1 N m = 1e18 pN µm,
    // 1 Pa = 1 pN/µm² (exact powers of ten; 1e-12 relative for the floating-point products).
    let p = stretch::params_from_si(ShearLaw::Skalak, 5e-6, 2.5e-4, 2e-19, 1e-4, 3.0);
    let close = |a: f64, b: f64| (a / b - 1.0).abs() < 1e-12;
    assert!(close(p.kappa_s, 5.0) && close(p.kappa_alpha, 250.0) && close(p.kappa_b, 0.2));
    assert!(close(p.kappa_a, 100.0) && close(p.kappa_v, 3.0));
    let d = StretchConfig::default().params;
    assert!(close(d.kappa_alpha / d.kappa_s, 50.0) && close(d.kappa_b, 0.2));
    // reduced bending κ_B/(κ_S r²) of the paper's healthy cell (5 µN/m, 2e-19 N m, r = 3.91 µm)
    let p5 = stretch::healthy_params(5.0);
    let reduced = p5.kappa_b / (p5.kappa_s * 3.91 * 3.91);
    assert!((reduced / 2.6e-3 - 1.0).abs() < 0.02, "{reduced}");
}

#[test]
fn stretch_coarse_monotonic() {
    // Setup: r = 3.91 µm cell, coarse mesh n = 5, forces 0, 40, 80 pN, default moduli.
    // Reference: F = 0 must return the rest shape's extents exactly (≈ 2r: the inscribed mesh has
    // no vertex exactly on the rim, 2 %), the axial diameter must grow and the transverse one
    // shrink with F, and every point must converge to the tolerance.
    let cfg = StretchConfig {
        mesh_frequency: 5,
        forces_pn: vec![0.0, 40.0, 80.0],
        ..Default::default()
    };
    let pts = run_stretch(&cfg);
    for p in &pts {
        println!("{p:?}");
        assert!(p.converged, "{p:?}");
    }
    let rest = Mesh::rbc(3.91, 5);
    let ext = |k: usize| {
        let v: Vec<f64> = rest.positions.iter().map(|p| p[k]).collect();
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(
        (pts[0].axial_um - ext(0)).abs() < 1e-12 && (pts[0].transverse_um - ext(1)).abs() < 1e-12
    );
    assert!(
        (pts[0].axial_um / 7.82 - 1.0).abs() < 0.02
            && (pts[0].transverse_um / 7.82 - 1.0).abs() < 0.02
    );
    assert!(pts[1].axial_um > pts[0].axial_um && pts[2].axial_um > pts[1].axial_um);
    assert!(
        pts[1].transverse_um < pts[0].transverse_um && pts[2].transverse_um < pts[1].transverse_um
    );
}

#[test]
#[ignore]
fn stretch_full_ladder() {
    // Setup: r = 3.91 µm, n = 9, forces 0, 25, …, 200 pN, the default κ_S (18 µN/m) and the
    // paper's κ_S = 5 µN/m. Reference: Mills et al. 2004 optical tweezers — at ~190 pN an axial
    // diameter of ≈ 11–13 µm and a transverse one of ≈ 6 µm (rest 7.8 µm). This model is softer
    // at large strain (see `stretch`): the test prints both ladders and asserts the model's own
    // behaviour — convergence, monotonic axial growth and transverse shrinkage, area within 3 %
    // and volume within 2 % — and, for the default, a regression band around its measured
    // 200 pN point (axial 14.95, transverse 4.92 µm; ±0.3 µm covers mesh-order changes).
    for ks in [stretch::DEFAULT_KAPPA_S_PN_PER_UM, 5.0] {
        let cfg = StretchConfig {
            params: stretch::healthy_params(ks),
            ..Default::default()
        };
        let t0 = std::time::Instant::now();
        let pts = run_stretch(&cfg);
        println!("kappa_s = {ks} pN/um ({:.1} s)", t0.elapsed().as_secs_f64());
        println!("force_pn axial_um transverse_um thickness_um iterations residual dA/A dV/V");
        for p in &pts {
            println!(
                "{:6.1} {:7.3} {:7.3} {:7.3} {:7} {:.1e} {:+.4} {:+.4}",
                p.force_pn,
                p.axial_um,
                p.transverse_um,
                p.thickness_um,
                p.iterations,
                p.residual,
                p.area_change,
                p.volume_change
            );
            assert!(
                p.converged && p.area_change.abs() < 0.03 && p.volume_change.abs() < 0.02,
                "{p:?}"
            );
        }
        // (for κ_S = 5 the transverse diameter saturates near 3.87 µm above 125 pN, where the
        // cell has collapsed to a tube as wide as it is thick: 0.01 µm slack there)
        for w in pts.windows(2) {
            assert!(
                w[1].axial_um > w[0].axial_um && w[1].transverse_um < w[0].transverse_um + 0.01
            );
        }
        if ks == stretch::DEFAULT_KAPPA_S_PN_PER_UM {
            let p = pts.iter().find(|p| p.force_pn == 200.0).unwrap();
            assert!(
                (p.axial_um - 14.95).abs() < 0.3 && (p.transverse_um - 4.92).abs() < 0.3,
                "{p:?}"
            );
        }
    }
}

#[test]
#[ignore]
fn bench_membrane_paper_load() {
    // Setup: the paper's heaviest load, 917 cells × 812 vertices (n = 9), 1 and 2 threads.
    // Reference: the goal of ≲ 10 ms with 2 threads (one fluid step at the bandwidth limit).
    // Printed only: the machine is shared, timings vary by 2×.
    let r = bench_membrane(917, 9, 2, 20);
    println!("{}", serde_json::to_string(&r).unwrap());
}

#[test]
fn fast_atan2_matches_libm() {
    // Setup: 1e6 random (y, x) pairs of all signs and magnitudes, plus axis and diagonal cases.
    // Reference: std's atan2 (correctly rounded to within an ulp). The Cephes approximation is
    // accurate to ~2e-16 relative; the quadrant reflections add an ulp of π: 1e-15 absolute.
    use rheoscope::membrane::bending::atan2;
    let mut rng = rheoscope::membrane::mesh::SplitMix64(42);
    let mut worst = 0.0f64;
    for i in 0..1_000_000 {
        let s = if i % 3 == 0 { 1e-8 } else { 1.0 };
        let y = s * (2.0 * rng.next_f64() - 1.0);
        let x = 2.0 * rng.next_f64() - 1.0;
        worst = worst.max((atan2(y, x) - y.atan2(x)).abs());
    }
    for (y, x) in [
        (0.0, 1.0),
        (1.0, 0.0),
        (0.0, -1.0),
        (-1.0, 0.0),
        (1.0, 1.0),
        (-1.0, -1.0),
        (1e-300, -1.0),
        (-1e-300, -1.0),
    ] {
        worst = worst.max((atan2(y, x) - f64::atan2(y, x)).abs());
    }
    println!("max |atan2 − std| = {worst:.2e}");
    assert!(worst < 1e-15);
}

#[test]
fn bending_forces_fd_near_folded_edges() {
    // Setup: the cell model's bending sweep (cached normals, vectorised atan2) on a pancake
    // ellipsoid [1, 1, 0.03] (n = 2) whose rim edges are folded to |θ| close to π, with a flat
    // reference (a plane-like sphere patch is not closed, so the sphere itself is the
    // reference: θ_eq ≈ 0.37). Reference: central finite differences of the independent
    // `energies` path; tolerance as in `forces_are_minus_energy_gradient` (relative 1e-6 of the
    // largest force, h = 1e-6 because the fold makes θ vary fast).
    let reference = Mesh::sphere(1.0, 2);
    let mut x = Mesh::ellipsoid([1.0, 1.0, 0.004], 2).positions;
    perturb_positions(&mut x, 0.0003, 21);
    let model = CellModel::new(
        &reference,
        MembraneParams {
            kappa_b: 1.0,
            ..zero_params()
        },
    );
    let max_theta = reference
        .edges
        .iter()
        .map(|e| {
            let p = |i: u32| x[i as usize];
            dihedral_angle(p(e.v[0]), p(e.v[1]), p(e.opp[0]), p(e.opp[1])).abs()
        })
        .fold(0.0, f64::max);
    println!("max |θ| = {max_theta:.4}");
    assert!(max_theta > 3.0);
    let err = fd_error(&model, &x, 1e-6);
    println!("folded bending FD error {err:.2e}");
    assert!(err < 1e-6, "{err}");
}

/// An n = 3 sphere squashed to a thin disc and perturbed: along its rim neighbouring normals
/// are nearly opposite, on its faces nearly parallel, so edges lie on both sides of the fold
/// barrier's onset. Returns the shape and the smallest cos between neighbouring normals.
fn folded_disc() -> (Mesh, Vec<[f64; 3]>, usize, f64) {
    let reference = Mesh::sphere(1.0, 3);
    let mut x: Vec<[f64; 3]> = reference
        .positions
        .iter()
        .map(|p| [p[0], p[1], 0.02 * p[2]])
        .collect();
    perturb_positions(&mut x, 0.01, 13);
    let cos: Vec<f64> = reference
        .edges
        .iter()
        .map(|e| rheoscope::scene::health::facet_cos(&x, &reference.triangles, e))
        .collect();
    let beyond = cos.iter().filter(|&&c| c < 0.0).count();
    let cmin = cos.iter().cloned().fold(1.0, f64::min);
    (reference, x, beyond, cmin)
}

#[test]
fn fold_barrier_forces_are_minus_its_energy_gradient() {
    // Setup: the folded disc (edges beyond and below the onset, the sharpest nearly flat
    // folded, and the switch between them crossed by the finite differences), the barrier
    // alone and with bending. Reference and tolerance as in `forces_are_minus_energy_gradient`,
    // with h = 1e-7: the energy of a nearly flat fold changes on the disc's thickness (0.02),
    // where h = 1e-6 leaves a truncation error of 4e-6 of the largest force.
    let (reference, x, beyond, cmin) = folded_disc();
    println!("{beyond} edges beyond 90°, smallest cos {cmin:.3}");
    assert!(
        beyond >= 10 && cmin < -0.8,
        "{beyond} edges beyond 90°, cos ≥ {cmin}"
    );
    for (name, p) in [
        (
            "barrier",
            MembraneParams {
                fold_barrier: 0.01,
                ..zero_params()
            },
        ),
        (
            "barrier and bending",
            MembraneParams {
                kappa_b: 0.004,
                fold_barrier: 0.004,
                ..zero_params()
            },
        ),
    ] {
        let model = CellModel::new(&reference, p);
        let err = fd_error(&model, &x, 1e-7);
        println!("{name}: max relative FD error {err:.2e}");
        assert!(err < 1e-6, "{name}: {err}");
    }
}

#[test]
fn fold_barrier_grows_without_bound_and_is_absent_below_90_degrees() {
    // Reference: E_f(θ) = κ_f (−cos θ)²/(1 + cos θ) beyond 90°, nothing below. Its closed-form
    // dE/dθ must match central differences of E (step 1e-6 rad on a smooth function: error
    // ~1e-10 relative), grow strictly from 90° towards 180° and exceed any bound there,
    // while below 90° both are exactly zero.
    use rheoscope::membrane::bending::fold_barrier;
    let kf = 0.004;
    let at = |t: f64| fold_barrier(kf, t.cos(), t.sin());
    for k in 0..=90 {
        let t = k as f64 * std::f64::consts::FRAC_PI_2 / 90.0;
        assert_eq!(at(t), (0.0, 0.0), "θ = {t}");
    }
    let mut last = 0.0;
    for k in 1..200 {
        let t = std::f64::consts::FRAC_PI_2 * (1.0 + k as f64 / 200.0);
        let (_, de) = at(t);
        let fd = (at(t + 1e-6).0 - at(t - 1e-6).0) / 2e-6;
        assert!(
            (de - fd).abs() <= 1e-6 * de.abs().max(1e-12),
            "θ = {t}: {de} vs {fd}"
        );
        assert!(de > last, "θ = {t}: dE/dθ {de} ≤ {last}");
        last = de;
    }
    assert!(at(std::f64::consts::PI - 1e-3).1 > 1e5 * kf);
}

#[test]
fn fold_barrier_leaves_unfolded_cells_bit_for_bit() {
    // Setup: an n = 5 RBC perturbed by 10 % of an edge: every pair of neighbouring normals
    // stays well within 90°, so the barrier is absent and forces and energy must be the
    // paper's law's bits. On the folded disc, the same moduli must differ.
    let mesh = Mesh::rbc(4.0, 5);
    let mut x = mesh.positions.clone();
    perturb_positions(&mut x, 0.1 * mesh.mean_edge_length(), 3);
    let d = MembraneParams::default();
    let with = MembraneParams {
        fold_barrier: 0.004,
        ..d
    };
    let bits = |p: MembraneParams, m: &Mesh, x: &[[f64; 3]]| {
        let (f, e) = forces_of(&CellModel::new(m, p), x);
        let mut b: Vec<u64> = f.iter().flatten().map(|v| v.to_bits()).collect();
        b.push(e.to_bits());
        b
    };
    assert_eq!(bits(d, &mesh, &x), bits(with, &mesh, &x));
    let (disc, y, _, _) = folded_disc();
    assert_ne!(bits(d, &disc, &y), bits(with, &disc, &y));
}
