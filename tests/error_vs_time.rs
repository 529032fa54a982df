//! Rungs of `study error-vs-time` (src/study/error_vs_time.rs), the cheap ones: the fluid-only
//! shear wave at three heights and the coarsest capsule. About 10 s in release here.

use rheoscope::headless::{self, RunRequest};
use rheoscope::study::error_vs_time::{
    capsule_overrides, capsule_theory, shear_wave, steady_taylor, taylor_series, Setting,
    CAPSULE_CA, SHEAR_WAVE_TAU,
};

fn setting(radius: f64, mesh: usize, trt: bool, f32: bool) -> Setting {
    Setting {
        radius,
        mesh,
        kernel: 2,
        trt,
        f32,
    }
}

// The shear-wave rungs, BGK at L_z = 16, 32, 64: the fitted viscosity's error comes from the
// lattice Laplacian's eigenvalue shift and the bounce-back wall, both O(Δx²), so the observed
// order must be 2 (measured 2.01 and 2.00; band [1.8, 2.2] as in tests/fluid.rs). The study's
// error column is this relative error, so the test also pins what the plot shows. f32 storage
// shifts velocities by about 1e-6 relative: ν to 1e-4. TRT with Λ = 3/16 removes most of the
// wall error: at L_z = 32 it must beat BGK at 32 by more than a factor 2 (measured 4.6), the
// reason the study's costliest shear-wave rung is not its most accurate.
#[test]
fn shear_wave_rungs_second_order_and_variants() {
    let nu = (SHEAR_WAVE_TAU - 0.5) / 3.0;
    let err = |s: &Setting| (shear_wave(s).0 - nu).abs() / nu;
    let e: Vec<f64> = [16.0, 32.0, 64.0]
        .iter()
        .map(|&l| err(&setting(l, 0, false, false)))
        .collect();
    let (o1, o2) = ((e[0] / e[1]).log2(), (e[1] / e[2]).log2());
    println!("shear wave errors {e:?}, orders {o1:.3} {o2:.3}");
    assert!((1.8..2.2).contains(&o1) && (1.8..2.2).contains(&o2));
    assert!(e[2] < 3e-4, "L_z = 64 error {:e}", e[2]);
    let f32 = shear_wave(&setting(16.0, 0, false, true)).0;
    let f64_ = shear_wave(&setting(16.0, 0, false, false)).0;
    assert!((f32 - f64_).abs() / nu < 1e-4, "f32 {f32} vs f64 {f64_}");
    let trt = err(&setting(32.0, 0, true, false));
    println!("TRT L_z = 32 error {trt:e} vs BGK {:e}", e[1]);
    assert!(trt < e[1] / 2.0);
}

// The coarsest capsule rung (r = 4.5, n = 5 in 27×23×36, 810 steps): Skalak C = 1, no bending,
// Ca = η γ̇ r/κ_S = 0.01. Reference: D = (25/4) Ca = 0.0625 (κ_S = E_s = 3 G_s; a G_s-based Ca
// would predict 0.1875). Measured 0.0534 here (−15 %), converging towards the theory with r in
// the study (−9 % at r = 9): tolerance 20 %, which a wrong modulus convention (factor 3), a
// missing membrane force or a broken coupling all fail. The deformation must also be steady:
// D's change over the last strain unit below 1 % (measured 0.2 %).
#[test]
fn coarse_capsule_matches_small_deformation_theory() {
    let dir = std::env::temp_dir().join(format!("rheoscope-evt-capsule-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let strain = 2.0;
    let req = RunRequest {
        preset: "single-cell".into(),
        overrides: capsule_overrides(&setting(4.5, 5, false, false), strain),
        out: Some(dir.clone()),
        quiet: true,
        ..Default::default()
    };
    headless::run(&req).expect("capsule run");
    let (d, change) = steady_taylor(&taylor_series(&dir).expect("time series"), strain);
    let th = capsule_theory(CAPSULE_CA);
    println!("capsule r = 4.5: D = {d:.5}, theory {th:.5}, change over the last strain unit {change:.2e}");
    assert!((d / th - 1.0).abs() < 0.2, "D = {d}, theory {th}");
    assert!(change < 0.01, "not steady: {change}");
    let _ = std::fs::remove_dir_all(&dir);
}
