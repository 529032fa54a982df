//! The arithmetic behind `study paper`: the paper's fits as the study reads them, the power-law
//! fit and the crossing it reports, and the τ rule that holds Re fixed. No simulation (< 1 s).

use rheoscope::study::paper::{
    ca_for, crossing, paper_eta_rel, paper_taylor_d, power_fit, steps_per_strain, tau_for, Mode,
    PaperSweep, CA_MIN, CA_STAR_TARGETS,
};

/// docs/model.md: the 35 % fit read as a stress law gives η/η0 ≈ 3.3 at Ca = 0.1
/// (2.0 × 0.1^−0.22 = 3.32), and the 45 % one adds the yield term a/Ca.
#[test]
fn viscosity_fit_reading() {
    let e35 = paper_eta_rel(0.35, 0.1).unwrap();
    assert!((e35 - 2.0 * 0.1f64.powf(-0.22)).abs() < 1e-12 && (e35 - 3.32).abs() < 0.01);
    let e45 = paper_eta_rel(0.45, 0.01).unwrap();
    assert!((e45 - (0.4 + 2.4 * 0.01f64.powf(-0.27))).abs() < 1e-12);
    // Shear-thinning at every Ht, as the caption says.
    for ht in [0.35, 0.45, 0.55, 0.65] {
        assert!(paper_eta_rel(ht, 0.01).unwrap() > paper_eta_rel(ht, 0.1).unwrap());
    }
    assert!(paper_eta_rel(0.40, 0.1).is_none());
}

/// a/b − 1 = 0.89 Ca*^0.9 converted to D = (a/b − 1)/(a/b + 1) and back.
#[test]
fn deformation_fit() {
    for c in [0.05, 0.2, 0.6] {
        let d = paper_taylor_d(c);
        let ab = (1.0 + d) / (1.0 - d);
        assert!((ab - 1.0 - 0.89 * c.powf(0.9)).abs() < 1e-12);
    }
}

/// The log-log least-squares fit recovers an exact power law to round-off, and a crossing
/// interpolated in ln x lands where a power law through the two points crosses.
#[test]
fn fit_and_crossing() {
    let pts: Vec<(f64, f64)> = [0.03, 0.1, 0.3, 0.5]
        .iter()
        .map(|&x| (x, 0.89 * f64::powf(x, 0.9)))
        .collect();
    let (a, b) = power_fit(&pts).unwrap();
    assert!((a - 0.89).abs() < 1e-12 && (b - 0.9).abs() < 1e-12);
    // Non-positive values are left out, not fitted.
    let mut with_zero = pts.clone();
    with_zero.push((0.2, 0.0));
    assert_eq!(power_fit(&with_zero), power_fit(&pts));
    assert!(power_fit(&pts[..1]).is_none());
    // Sorted, y first falls through 0.1 between (0.1, 0.3) and (0.4, 0.0): linear in ln x that
    // is at t = (0.3 − 0.1)/(0.3 − 0.0) = 2/3 of the way from ln 0.1 to ln 0.4.
    let c = crossing(&[(0.4, 0.0), (0.1, 0.3), (0.05, 0.31)], 0.1).unwrap();
    let want = (0.1f64.ln() + (2.0 / 3.0) * (0.4f64.ln() - 0.1f64.ln())).exp();
    assert!((c - want).abs() < 1e-12, "{c} vs {want}");
    assert!(crossing(&[(0.1, 0.3), (0.4, 0.2)], 0.1).is_none());
}

/// Every run of a sweep has the sweep's Reynolds number (unless τ hit its floor), so the step
/// count per strain falls like Ca^−1/2 rather than 1/Ca.
#[test]
fn tau_holds_re() {
    let (ks, r, re) = (0.02, 4.0, 0.3);
    for ca in [0.01, 0.05, 0.1] {
        let nu = (tau_for(ca, ks, r, re) - 0.5) / 3.0;
        let shear = ca * ks / (nu * r);
        assert!((shear * r * r / nu - re).abs() < 1e-12);
        assert!((steps_per_strain(ca, ks, r, tau_for(ca, ks, r, re)) * shear - 1.0).abs() < 1e-12);
    }
    let s = |ca| steps_per_strain(ca, ks, r, tau_for(ca, ks, r, re));
    assert!((s(0.01) / s(0.04) - 2.0).abs() < 1e-12);
    // The quick sweep reproduces the `suspension` preset's τ = 1 at Ca = 0.1 (its Re is the
    // preset's own to three digits, hence 1e-3).
    let quick = PaperSweep::new(Mode::Quick);
    assert!((tau_for(0.1, 0.02, quick.radius, quick.re) - 1.0).abs() < 1e-3);
    // The full sweep holds the paper's 10 soft and 5 rigid seeds at four haematocrits.
    let full = PaperSweep::new(Mode::Full);
    let runs = full.runs();
    let count = |label: &str| {
        let s = full.series.iter().find(|s| s.label == label).unwrap();
        let n = runs
            .iter()
            .filter(|r| full.series[r.series].label == label)
            .count();
        (n, s.ca.len() * s.seeds.len(), s.seeds.len())
    };
    assert_eq!(count("ht35-s"), (50, 50, 10));
    assert_eq!(count("ht65-r"), (20, 20, 5));
}

/// The medium and full sweeps choose Ca per haematocrit: each Ca gives its Ca* target through
/// the paper's fit (to the 3 significant digits Ca is rounded to: |ΔCa*/Ca*| ≤ c · 0.5 % <
/// 0.5 %), none is below the floor, and the dropped targets are the ones the fit reaches only
/// below it (65 %: Ca* = 0.05 needs Ca ≈ 1e-4). No series goes past Ca* 0.5 (the fixed list
/// 0.004–0.12 reached 1.1 at 65 %).
#[test]
fn ca_per_haematocrit() {
    assert!(
        ca_for(0.65, 0.04).is_none(),
        "below the 65 % yield term 0.043"
    );
    assert!(ca_for(0.40, 0.2).is_none(), "no fit at 40 %");
    for mode in [Mode::Medium, Mode::Full] {
        let sweep = PaperSweep::new(mode);
        for s in sweep.series.iter().filter(|s| s.ht.is_some()) {
            let ht = s.ht.unwrap();
            assert_eq!(s.targets.len(), CA_STAR_TARGETS.len());
            for t in &s.targets {
                match t.ca {
                    Some(ca) => {
                        assert!(ca >= CA_MIN, "{}: Ca {ca}", s.label);
                        let cs = ca * paper_eta_rel(ht, ca).unwrap();
                        assert!(
                            (cs / t.ca_star - 1.0).abs() < 5e-3,
                            "{}: {cs} vs {}",
                            s.label,
                            t.ca_star
                        );
                    }
                    None => assert!(
                        t.dropped.contains(&CA_MIN.to_string()),
                        "{}: {}",
                        s.label,
                        t.dropped
                    ),
                }
            }
            let dropped: Vec<f64> = s
                .targets
                .iter()
                .filter(|t| t.ca.is_none())
                .map(|t| t.ca_star)
                .collect();
            let want: &[f64] = if (ht - 0.65).abs() < 1e-9 {
                &[0.05]
            } else {
                &[]
            };
            assert_eq!(dropped, want, "{}", s.label);
        }
    }
    // Medium: the five medium presets, one seed, 20 strain units (5 warm-up), and the full
    // sweep's r = 9 single cell; its rigid cells take the 45 % fit's Ca.
    let m = PaperSweep::new(Mode::Medium);
    let labels: Vec<&str> = m.series.iter().map(|s| s.label.as_str()).collect();
    assert_eq!(
        labels,
        ["ht35-s", "ht45-s", "ht55-s", "ht65-s", "ht45-r", "single"]
    );
    for s in &m.series[..5] {
        assert_eq!(s.preset, format!("medium-{}", s.label));
        assert_eq!((s.seeds.clone(), s.strain, s.warmup), (vec![1], 20.0, 5.0));
    }
    assert_eq!(m.series[4].ca, m.series[1].ca);
    let full = PaperSweep::new(Mode::Full);
    let (ms, fs) = (m.series.last().unwrap(), full.series.last().unwrap());
    assert_eq!(
        (&ms.ca, &ms.extra, ms.strain),
        (&fs.ca, &fs.extra, fs.strain)
    );
}

/// The cost estimate counts the wall-layer cells the packer places: flat cells on a square grid
/// of pitch 2 r_xy + 1, between 16.7 and 20 for the r = 9 mesh, so 2 × 2 per wall in 50 × 50
/// and 5 × 5 in 100 × 100, beside the presets' free cells.
#[test]
fn wall_cells_as_placed() {
    use rheoscope::scene::placement::placed_counts;
    for (preset, want) in [
        ("medium-ht45-s", (71, 8)),
        ("medium-ht65-s", (103, 8)),
        ("paper-ht45-s", (635, 50)),
        ("single-cell", (1, 0)),
    ] {
        let plan = rheoscope::preset::Plan::load(preset, &[]).unwrap();
        let got = placed_counts(plan.cells.as_ref().unwrap(), plan.box_size.unwrap());
        assert_eq!(got, want, "{preset}");
    }
}
