//! The arithmetic behind `study paper`: the paper's fits as the study reads them, the power-law
//! fit and the crossing it reports, and the τ rule that holds Re fixed. No simulation (< 1 s).

use rheoscope::study::paper::{
    crossing, paper_eta_rel, paper_taylor_d, power_fit, steps_per_strain, tau_for, PaperSweep,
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
    let quick = PaperSweep::new(true);
    assert!((tau_for(0.1, 0.02, quick.radius, quick.re) - 1.0).abs() < 1e-3);
    // The full sweep holds the paper's 10 soft and 5 rigid seeds at four haematocrits.
    let full = PaperSweep::new(false);
    let runs = full.runs();
    let soft35 = runs
        .iter()
        .filter(|r| full.series[r.series].label == "ht35-s")
        .count();
    let rigid65 = runs
        .iter()
        .filter(|r| full.series[r.series].label == "ht65-r")
        .count();
    assert_eq!((soft35, rigid65), (60, 30));
}
