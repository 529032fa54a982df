//! Dense suspensions (docs/model.md): packing by growth, cell–cell contact, and the
//! rheology of a small sheared suspension. CI sizes: boxes of 16³–20³ with coarse cells
//! (r = 3, n = 3: 92 vertices, mean edge ≈ 1 spacing), seconds each.

use rheoscope::contact::{self, CellList, ContactParams};
use rheoscope::headless::{self, RunRequest};
use rheoscope::preset::{parse_value, Override, Plan};
use rheoscope::scene::{SceneError, World};

fn sets(pairs: &[(&str, &str)]) -> Vec<Override> {
    pairs
        .iter()
        .map(|(k, v)| Override {
            key: k.to_string(),
            value: parse_value(v),
        })
        .collect()
}

/// The small test suspension: r = 3 cells (κ_B for the paper's reduced bending 2.5e-3) in a
/// 16³ box, plus `extra` overrides.
fn small(extra: &[(&str, &str)]) -> Vec<Override> {
    let mut v = vec![
        ("box.size", "[16, 16, 16]"),
        ("cells.radius", "3.0"),
        ("cells.mesh_frequency", "3"),
        ("cells.kappa_b", "0.00045"),
        ("cells.hematocrit", "0.35"),
    ];
    v.extend_from_slice(extra);
    sets(&v)
}

fn world(overrides: &[Override]) -> Result<World, SceneError> {
    World::new(&Plan::load("suspension", overrides).expect("valid preset"))
}

/// Packing reaches the asked haematocrit (to the rounding of one cell: |ΔHt| ≤ V0/(2 V_box))
/// with every pair of vertices of different cells more than 0.3 apart (the acceptance bound of
/// docs/model.md), and the same seed gives bit-identical positions, another seed
/// different ones.
#[test]
fn placement_reaches_target_and_is_deterministic() {
    for ht in ["0.35", "0.5"] {
        let ov = small(&[("cells.hematocrit", ht)]);
        let a = world(&ov).expect("fits");
        let c = a.cells.as_ref().unwrap();
        let rep = c.placement.as_ref().unwrap();
        let target: f64 = ht.parse().unwrap();
        let vbox = 16f64.powi(3);
        assert!(
            (rep.hematocrit - target).abs() <= 0.5 * c.rest_volume / vbox + 1e-12,
            "{}",
            rep.line()
        );
        assert!(rep.min_vertex_distance > 0.3, "{}", rep.line());
        // Measured independently of the packer.
        let d = contact::min_vertex_distance([16, 16, 16], c.nv(), &c.x, 2.0);
        assert!(d > 0.3, "min distance {d}");
        let b = world(&ov).unwrap();
        assert!(a.cells.as_ref().unwrap().x == b.cells.as_ref().unwrap().x);
        let mut ov2 = ov.clone();
        ov2.extend(sets(&[("scene.seed", "7")]));
        let other = world(&ov2).unwrap();
        assert!(a.cells.as_ref().unwrap().x != other.cells.as_ref().unwrap().x);
    }
}

/// Targets beyond the packer's limit, and boxes too thin or too narrow for a cell, are refused
/// (SceneError::Refused, exit 3 through the binary) with a message naming the limit and a way
/// out; no cell is dropped.
#[test]
fn impossible_targets_are_refused() {
    let msg = |ov: Vec<Override>| match world(&ov) {
        Err(SceneError::Refused(m)) => m,
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("accepted {ov:?}"),
    };
    let m = msg(small(&[("cells.hematocrit", "0.7")]));
    assert!(
        m.contains("at most 67 %") && m.contains("lower cells.hematocrit"),
        "{m}"
    );
    let m = msg(small(&[("box.size", "[16, 16, 4]")]));
    assert!(
        m.contains("too thin") && m.contains("raise box.size[2]"),
        "{m}"
    );
    let m = msg(small(&[("box.size", "[7, 16, 16]")]));
    assert!(
        m.contains("too small") && m.contains("enlarge box.size"),
        "{m}"
    );
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rheoscope"))
        .args([
            "run",
            "suspension",
            "--set",
            "cells.hematocrit=0.7",
            "--quiet",
            "--out",
        ])
        .arg(std::env::temp_dir().join(format!("rheoscope-refuse-{}", std::process::id())))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("at most 67 %"), "{err}");
}

/// Positions with many contacts: a packed 50 % suspension whose cells are then inflated by
/// 4 % about their centroids, so that pairs come well inside the range.
fn crowded() -> (Vec<[f64; 3]>, usize) {
    let w = world(&small(&[("cells.hematocrit", "0.5")])).unwrap();
    let c = w.cells.unwrap();
    let nv = c.nv();
    let mut x = c.x.clone();
    for cell in x.chunks_mut(nv) {
        let cen = rheoscope::membrane::geometry::vertex_centroid(cell);
        for p in cell.iter_mut() {
            for d in 0..3 {
                p[d] = cen[d] + 1.04 * (p[d] - cen[d]);
            }
        }
    }
    (x, nv)
}

/// The cell list finds exactly the pairs of the all-pairs sum: forces agree to round-off
/// (relative 1e-12 of the largest force: the two sum the same terms in different orders).
/// Every pair is evaluated from both sides as exact negatives, so the total force vanishes to
/// round-off (1e-12 of Σ|F|). The result is bit-identical with 1 and 2 threads (gather form,
/// fixed order).
#[test]
fn cell_list_contact_equals_brute_force() {
    let (x, nv) = crowded();
    let size = [16, 16, 16];
    let p = ContactParams {
        kappa_rep: 1e-3,
        range: 1.0,
        surface: false,
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut f = vec![[0.0; 3]; x.len()];
            let mut list = CellList::new(size, p.range);
            let d = contact::cell_forces(&p, &mut list, nv, &x, &mut f);
            (f, d)
        })
    };
    let (f1, d1) = run(1);
    let (f2, d2) = run(2);
    assert!(
        f1 == f2 && d1 == d2,
        "thread count changed the contact forces"
    );
    let mut fb = vec![[0.0; 3]; x.len()];
    contact::cell_forces_brute(&p, size, nv, &x, &mut fb);
    let fmax = fb
        .iter()
        .flat_map(|v| v.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let pairs = fb.iter().filter(|v| v.iter().any(|c| *c != 0.0)).count();
    assert!(
        pairs > 50,
        "only {pairs} vertices in contact: the test needs contacts"
    );
    for (a, b) in f1.iter().zip(&fb) {
        for d in 0..3 {
            assert!((a[d] - b[d]).abs() <= 1e-12 * fmax, "{a:?} vs {b:?}");
        }
    }
    let mut tot = [0.0; 3];
    let mut abs = 0.0;
    for v in &f1 {
        for d in 0..3 {
            tot[d] += v[d];
            abs += v[d].abs();
        }
    }
    for t in tot {
        assert!(
            t.abs() <= 1e-12 * abs,
            "net contact force {tot:?} (Σ|F| = {abs})"
        );
    }
}

/// The distance from `q` to the nearest triangle of the cell whose vertices are `cell` (all
/// triangles searched; minimum image in x and y of a 16³ box, each triangle imaged whole).
fn surface_distance(q: [f64; 3], cell: &[[f64; 3]], triangles: &[[u32; 3]]) -> f64 {
    let img = |d: f64| d - 16.0 * (d / 16.0).round();
    let rel = |p: [f64; 3], o: [f64; 3]| [img(p[0] - o[0]), img(p[1] - o[1]), p[2] - o[2]];
    triangles
        .iter()
        .map(|t| {
            let a = rel(cell[t[0] as usize], q);
            let [b, c] = [t[1], t[2]].map(|i| {
                let e = rel(cell[i as usize], cell[t[0] as usize]);
                [a[0] + e[0], a[1] + e[1], a[2] + e[2]]
            });
            let w = contact::surface::closest_weights(a, b, c);
            let p = [0, 1, 2].map(|d| w[0] * a[d] + w[1] * b[d] + w[2] * c[d]);
            (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Vertex–surface contact is the gradient of E = Σ_v Σ_B φ(dist(x_v, surface of B)), each
/// distance found by brute force over all of B's triangles: central differences (step 1e-6)
/// of the terms that involve vertex u match its force within 1e-6 of the largest force, for
/// 40 vertices in contact (measured ≤ 5e-10: truncation and round-off; a facet missed by the
/// search shows as 1e-4). So the pair list's search finds each cell's closest facet, and
/// the reactions reach the right corners. The net force vanishes to round-off, and 1 and 2
/// threads give the same bits.
#[test]
fn surface_contact_is_the_gradient_of_its_energy() {
    let w = world(&small(&[
        ("cells.hematocrit", "0.5"),
        ("contact.surface", "true"),
    ]))
    .unwrap();
    let cells = w.cells.as_ref().unwrap();
    let (x, nv) = (cells.x.clone(), cells.nv());
    let reference = &cells.reference;
    let tris = &reference.triangles;
    let rings = contact::surface::Rings::new(&reference.positions, tris);
    let size = [16, 16, 16];
    let p = ContactParams {
        kappa_rep: 1e-3,
        range: 1.0,
        surface: true,
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut f = vec![[0.0; 3]; x.len()];
            let d =
                contact::PairList::new(size, p.range).surface_forces(&p, &rings, &x, 0.0, &mut f);
            (f, d)
        })
    };
    let (f, d1) = run(1);
    assert!((f.clone(), d1) == run(2), "thread count changed the forces");
    let n_cells = x.len() / nv;
    // The energy terms that involve vertex u.
    let local = |x: &[[f64; 3]], u: usize| {
        let cu = u / nv;
        let mut e = 0.0;
        for b in (0..n_cells).filter(|&b| b != cu) {
            e += p.energy(surface_distance(x[u], &x[b * nv..(b + 1) * nv], tris));
        }
        for (_, q) in x.iter().enumerate().filter(|(v, _)| v / nv != cu) {
            e += p.energy(surface_distance(*q, &x[cu * nv..(cu + 1) * nv], tris));
        }
        e
    };
    let fmax = f.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let touched: Vec<usize> = (0..x.len()).filter(|&v| f[v] != [0.0; 3]).collect();
    assert!(
        touched.len() > 50,
        "only {} vertices in contact",
        touched.len()
    );
    for &u in touched.iter().step_by(touched.len() / 40) {
        for d in 0..3 {
            let h = 1e-6;
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[u][d] += h;
            xm[u][d] -= h;
            let fd = -(local(&xp, u) - local(&xm, u)) / (2.0 * h);
            assert!(
                (fd - f[u][d]).abs() <= 1e-6 * fmax,
                "vertex {u} axis {d}: force {} vs −dE/dx {fd}",
                f[u][d]
            );
        }
    }
    let (mut tot, mut abs) = ([0.0; 3], 0.0);
    for v in &f {
        for d in 0..3 {
            tot[d] += v[d];
            abs += v[d].abs();
        }
    }
    assert!(
        tot.iter().all(|t| t.abs() <= 1e-12 * abs),
        "net force {tot:?}"
    );
}

/// The Verlet pair list never misses a pair: over 80 steps of shear (strain 0.004 per step,
/// the reference motion) plus a drift of every cell (up to 0.01 per step and direction, so that
/// cells close in on each other by more than the skin) and jitter of every vertex (±0.002),
/// its forces and closest distance are bit-identical to those of a list rebuilt every step
/// (partners are summed in index order, whenever the list was built) and agree with the
/// every-step cell list to round-off (1e-12 of the largest force), while it is rebuilt on only
/// a few of the steps.
#[test]
fn pair_list_never_misses_a_pair() {
    let (mut x, nv) = crowded();
    let size = [16, 16, 16];
    let p = ContactParams {
        kappa_rep: 1e-3,
        range: 1.0,
        surface: false,
    };
    let (gamma, drift, jitter) = (0.004, 0.01, 0.002);
    let mut rng = rheoscope::membrane::mesh::SplitMix64(11);
    let pm =
        |a: f64, rng: &mut rheoscope::membrane::mesh::SplitMix64| a * (2.0 * rng.next_f64() - 1.0);
    let drifts: Vec<[f64; 3]> = (0..x.len() / nv)
        .map(|_| [0; 3].map(|_| pm(drift, &mut rng)))
        .collect();
    let mut kept = contact::PairList::new(size, p.range);
    let mut contacts = 0;
    for step in 0..80 {
        if step > 0 {
            for (v, q) in x.iter_mut().enumerate() {
                q[0] += gamma * (q[2] - 8.0);
                for (d, c) in q.iter_mut().enumerate() {
                    *c += drifts[v / nv][d] + pm(jitter, &mut rng);
                }
            }
        }
        let mut fk = vec![[0.0; 3]; x.len()];
        let dk = kept.forces(&p, nv, &x, if step > 0 { gamma } else { 0.0 }, &mut fk);
        let mut ff = vec![[0.0; 3]; x.len()];
        let df = contact::PairList::new(size, p.range).forces(&p, nv, &x, 0.0, &mut ff);
        assert!(
            fk == ff && dk == df,
            "step {step}: the kept list missed a pair"
        );
        let mut fc = vec![[0.0; 3]; x.len()];
        let dc = contact::cell_forces(&p, &mut CellList::new(size, p.range), nv, &x, &mut fc);
        assert!(
            (dk - dc).abs() <= 1e-12,
            "step {step}: closest {dk} vs {dc}"
        );
        let fmax = fc.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in fk.iter().zip(&fc) {
            for d in 0..3 {
                assert!(
                    (a[d] - b[d]).abs() <= 1e-12 * fmax,
                    "step {step}: {a:?} vs {b:?}"
                );
            }
        }
        contacts = contacts.max(fc.iter().filter(|v| v.iter().any(|c| *c != 0.0)).count());
    }
    assert!(contacts > 50, "only {contacts} vertices in contact");
    // Each step moves a vertex by up to 0.021 off the reference: a 0.5 skin lasts ≈ 10 steps.
    assert!(
        (2..=20).contains(&kept.rebuilds),
        "{} rebuilds in 80 steps",
        kept.rebuilds
    );
}

fn run(overrides: Vec<Override>, name: &str) -> serde_json::Value {
    let dir = std::env::temp_dir().join(format!("rheoscope-susp-{name}-{}", std::process::id()));
    let req = RunRequest {
        preset: "suspension".into(),
        overrides,
        out: Some(dir.clone()),
        quiet: true,
        ..Default::default()
    };
    let (outcome, _) = headless::run(&req).expect("run");
    let _ = std::fs::remove_dir_all(&dir);
    serde_json::Value::Object(outcome.summary())
}

/// A short sheared small suspension (25 %, 20³ box, r = 3, Ca = 0.05, γ̇ = 2e-3, 12 strain
/// units, the last 8 averaged; Re = γ̇ r²/ν ≈ 0.1). 25 % rather than 35 %: the immersed
/// boundary thickens r = 3 cells by about half a spacing, so their hydrodynamic volume fraction
/// is nearly twice the nominal one; at 35 % the centre of this box turns plug-like (R² 0.98).
/// - no overlap: the closest vertices of different cells stay more than 0.3 apart;
/// - u_x(z) is linear in the central region (R² > 0.99 of the time-averaged profile);
/// - route (i) (momentum balance) is constant across the box within 10 % of the wall stress
///   (its spread is the unsteadiness of the time average: fluctuations of the layer stresses
///   over 8 strain units of a few dozen cells);
/// - route (ii) (fluid stress + stresslet of the central cells) agrees with the wall stress
///   within 10 %: the model asks 5 % in steady state; with ~17 cells in the central band the
///   stresslet average over 8 strain units fluctuates by several percent (measured: 1.8 %
///   at 25 %, 5 % at 35 %), so 10 % is what a CI-size run can promise.
#[test]
fn sheared_small_suspension() {
    let s = run(
        small(&[
            ("box.size", "[20, 20, 20]"),
            ("flow.ca", "0.05"),
            ("cells.hematocrit", "0.25"),
            ("run.strain", "12.0"),
            ("run.warmup_strain", "4.0"),
            ("run.sample_every", "20"),
        ]),
        "shear",
    );
    eprintln!(
        "Ht {} cells {} Ca {} Ca* {} eta_rel {} Q {} theta {} route2 {} wall {} r1 spread {} r2fit {} dmin {}",
        s["hematocrit"], s["cells"], s["ca"], s["ca_eff"], s["eta_rel"], s["order_q"],
        s["theta_mean_deg"], s["stress_route2_central"], s["wall_stress_mean"],
        s["stress_route1_spread"], s["shear_fit_r2"], s["min_vertex_distance"]
    );
    let dmin = s["min_vertex_distance"].as_f64().unwrap();
    assert!(dmin > 0.3, "overlap: min vertex distance {dmin}");
    let r2 = s["shear_fit_r2"].as_f64().unwrap();
    assert!(r2 > 0.99, "u_x(z) not linear in the centre: R² = {r2}");
    let wall = s["wall_stress_mean"].as_f64().unwrap();
    let route2 = s["stress_route2_central"].as_f64().unwrap();
    assert!(
        (route2 - wall).abs() < 0.10 * wall,
        "route (ii) {route2} vs wall stress {wall}"
    );
    let spread = s["stress_route1_spread"].as_f64().unwrap();
    assert!(
        spread < 0.10,
        "route (i) varies by {spread} of the wall stress"
    );
    let eta = s["eta_rel"].as_f64().unwrap();
    assert!(
        eta > 1.0,
        "a suspension is more viscous than its solvent: {eta}"
    );
}

/// With wall layers the shear reaches the suspension through the anchor springs as well as
/// the walls: the `suspension` preset (r = 6, Ca = 0.1) at 25 % with wall layers in 30×30×40,
/// 12 strain units, the last 8 averaged (≈ 17 s). Without the anchors' load in the wall stress,
/// η/η0 read 0.07 here.
/// - route (i) in the central region equals the wall stress within 2 %: both are the same
///   momentum balance, apart by the change of the fluid's momentum over the window (measured
///   0.4–0.6 % for seeds 1 and 2);
/// - route (i) is flat over the central layers within 5 % (measured 0.2–0.7 %);
/// - route (ii) agrees with the wall stress within 10 %: a cell counts in the central band
///   wholly or not at all, and with ~14 cells there the 8-strain average of the stresslets
///   scatters by several per cent (measured −1.1 % and +5.9 % for seeds 2 and 1);
/// - η/η0 > 1 and no warning in the summary.
#[test]
fn wall_layer_stress_routes_agree() {
    let s = run(
        sets(&[
            ("cells.wall_layer", "true"),
            ("box.size", "[30, 30, 40]"),
            ("cells.hematocrit", "0.25"),
            ("run.strain", "12.0"),
            ("run.warmup_strain", "4.0"),
        ]),
        "walls",
    );
    assert_eq!(s["stop_reason"], "completed", "{}", s["health"]);
    assert!(s["wall_cells"].as_u64().unwrap() > 0);
    let wall = s["wall_stress_mean"].as_f64().unwrap();
    let r1 = s["stress_route1_central"].as_f64().unwrap();
    let r2 = s["stress_route2_central"].as_f64().unwrap();
    let flat = s["stress_flatness"].as_f64().unwrap();
    let eta = s["eta_rel"].as_f64().unwrap();
    eprintln!("wall {wall} route1 {r1} route2 {r2} flatness {flat} eta_rel {eta}");
    assert!(
        (r1 - wall).abs() < 0.02 * wall,
        "route (i) {r1} vs wall {wall}"
    );
    assert!(flat < 0.05, "route (i) not flat: {flat}");
    assert!(
        (r2 - wall).abs() < 0.10 * wall,
        "route (ii) {r2} vs wall {wall}"
    );
    assert!(eta > 1.0, "η/η0 = {eta}");
    assert_eq!(s["warnings"], serde_json::json!([]));
}

/// Every live change reaches the step: after each change is applied, the next step's state
/// differs from that of the unchanged world (the packed cells are in contact, so κ_rep acts;
/// the kernel moves the velocity the vertices read; the wall spring pulls the wall layers once they trail their anchors).
/// What a running world cannot take (the storage precision) is refused, not ignored.
#[test]
fn live_changes_take_effect() {
    let plan = Plan::load("suspension", &small(&[("cells.wall_layer", "true")])).unwrap();
    let steps = |w: &mut World| (0..3).for_each(|_| w.step());
    let mut kept = World::new(&plan).unwrap();
    steps(&mut kept);
    let kept = kept.cells.unwrap();
    for (key, value) in [
        ("contact.kappa_rep", "0.0"),
        ("coupling.kernel", "\"phi3\""),
        ("cells.wall_spring", "0.3"),
        ("fluid.collision", "\"trt\""),
    ] {
        let mut changed = World::new(&plan).unwrap();
        rheoscope::runner::apply_change(&mut changed, &sets(&[(key, value)])).unwrap();
        steps(&mut changed);
        let c = changed.cells.unwrap();
        assert!(
            c.f != kept.f || c.x != kept.x,
            "{key} = {value} did not reach the step"
        );
    }
    let mut w = World::new(&plan).unwrap();
    let err = rheoscope::runner::apply_change(&mut w, &sets(&[("fluid.precision", "\"f32\"")]))
        .unwrap_err();
    assert!(err.contains("precision"), "{err}");
}

/// The same sheared suspension, 150 steps with 1 and with 2 threads, ends bit for bit in the
/// same state (membrane and contact forces are computed in a fixed order; spreading is serial).
#[test]
fn suspension_is_independent_of_thread_count() {
    let plan = Plan::load("suspension", &small(&[])).unwrap();
    let go = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut w = World::new(&plan).unwrap();
            for _ in 0..150 {
                w.step();
            }
            let c = w.cells.unwrap();
            (c.x, c.f)
        })
    };
    let a = go(1);
    let b = go(2);
    assert!(a == b, "thread count changed the result");
}

/// Largest angle (degrees) between the normals of two neighbouring facets over all cells: 34°
/// for the r = 4, n = 4 rest shape; a crease or fold shows as 120°–180°.
fn worst_facet_angle(c: &rheoscope::scene::cells::Cells) -> f64 {
    let mut worst: f64 = 0.0;
    for cell in 0..c.n_cells {
        let x = c.cell(cell);
        for e in &c.reference.edges {
            let cos = rheoscope::scene::health::facet_cos(x, &c.reference.triangles, e);
            worst = worst.max(cos.clamp(-1.0, 1.0).acos().to_degrees());
        }
    }
    worst
}

/// The packer leaves cells uncreased: its cells resist bending at least 0.015 ℓ², so that
/// growth at 45 % does not press the soft r = 4 membranes (κ_B = 8e-4, the paper's reduced
/// bending) into creases that the sheared run then folds. Measured with `suspension-ht45`'s old
/// r = 4 cells in 24³, seed 1: worst neighbouring facets 66° with the floor, 134° without
/// (34° at rest). Bound 90°: a third of the way from the fixed packing to the creased one.
#[test]
fn packing_does_not_crease_cells() {
    use rheoscope::scene::placement::{pack, PackParams};
    let plan = Plan::load(
        "suspension-ht45",
        &sets(&[
            ("box.size", "[24, 24, 24]"),
            ("cells.radius", "4.0"),
            ("cells.mesh_frequency", "4"),
            ("cells.kappa_b", "0.0008"),
        ]),
    )
    .unwrap();
    let c = plan.cells.as_ref().unwrap();
    let size = plan.box_size.unwrap();
    let contact = plan.contact();
    let packed = pack(c, size, plan.seed, &contact, PackParams::default()).unwrap();
    let worst = worst_facet_angle(&packed);
    assert!(worst < 90.0, "packed cells creased: {worst:.1}°");
}
