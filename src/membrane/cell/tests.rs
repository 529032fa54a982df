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
        if c % 2 == 1 {
            // Squashed flat, so that rim edges fold past the fold barrier's onset.
            p.iter_mut().for_each(|v| v[2] *= 0.05);
        }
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
        MembraneParams {
            fold_barrier: 0.004,
            area_barrier: 0.05,
            ..d
        },
        MembraneParams {
            kappa_b: 0.0,
            fold_barrier: 0.004,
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
