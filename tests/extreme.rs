//! Extreme parameters: each case ends in exactly one of three ways — ran stably with a sensible
//! result (exit 0), refused by `check` naming the limit (exit 3), or stopped by a health check
//! with the reason (exit 4) — never a panic, never NaN in an output file. Small boxes and at
//! most 1000 steps each (one 1500), so the file stays fast.

use std::path::{Path, PathBuf};

use assert_cmd::Command;

#[derive(Debug)]
enum Expect {
    /// Exit 0, with a sensible summary.
    Stable,
    /// Exit 3; stderr names this limit.
    Refused(&'static str),
    /// Exit 3, the cells cannot be fitted: stderr names this limit and contains this text.
    NotFitted(&'static str, &'static str),
    /// Exit 4; stderr names this health check.
    Unstable(&'static str),
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rheoscope-extreme-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn no_nan(dir: &Path) {
    let s = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    let v: serde_json::Value = serde_json::from_str(&s).expect("summary.json is JSON");
    assert!(
        !s.contains("NaN") && !s.contains("null") && !s.contains("Infinity"),
        "{}: non-finite value in summary.json:\n{s}",
        dir.display()
    );
    assert!(v.get("stop_reason").is_some());
    let ts = std::fs::read_to_string(dir.join("timeseries.csv")).expect("timeseries.csv written");
    assert!(
        !ts.to_ascii_lowercase().contains("nan") && !ts.contains("inf"),
        "{}: NaN in timeseries.csv",
        dir.display()
    );
}

/// `rheoscope check single-cell` with `sets`: its exit code and stderr.
fn check(sets: &[&str]) -> (Option<i32>, String) {
    check_preset("single-cell", sets)
}

/// `rheoscope check PRESET` with `sets`: its exit code and stderr.
fn check_preset(preset: &str, sets: &[&str]) -> (Option<i32>, String) {
    let mut cmd = Command::cargo_bin("rheoscope").expect("binary built");
    cmd.args(["check", preset]);
    for s in sets {
        cmd.args(["--set", s]);
    }
    let out = cmd.output().expect("runs");
    let text = String::from_utf8_lossy(&out.stdout) + String::from_utf8_lossy(&out.stderr);
    (out.status.code(), text.into_owned())
}

/// Runs `single-cell` with `sets` for `steps` steps and asserts the outcome (for a refusal,
/// `check` must refuse alike).
fn case(name: &str, sets: &[&str], steps: u64, expect: Expect) {
    let dir = out_dir(name);
    let mut cmd = Command::cargo_bin("rheoscope").expect("binary built");
    cmd.args([
        "run",
        "single-cell",
        "--quiet",
        "--steps",
        &steps.to_string(),
    ]);
    for s in sets {
        cmd.args(["--set", s]);
    }
    cmd.arg("--out").arg(&dir);
    let out = cmd.output().expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{name}: panic\n{stderr}");
    let code = out.status.code();
    match expect {
        Expect::Stable => {
            assert_eq!(code, Some(0), "{name}: expected a stable run\n{stderr}");
            no_nan(&dir);
            let s: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                    .unwrap();
            assert_eq!(s["stop_reason"], "completed", "{name}");
            assert_eq!(s["steps"], steps, "{name}");
            let drift = s["volume_drift_max"].as_f64().expect("volume drift");
            assert!(drift.abs() < 0.05, "{name}: volume drift {drift}");
        }
        Expect::Refused(limit) => {
            assert_eq!(code, Some(3), "{name}: expected a refusal\n{stderr}");
            assert!(
                stderr.contains(&format!("{limit} = "))
                    && stderr.contains("outside the stable range"),
                "{name}: the refusal does not name `{limit}`:\n{stderr}"
            );
            assert!(
                !dir.join("summary.json").exists(),
                "{name}: refused but ran"
            );
            let (c, e) = check(sets);
            assert_eq!(c, Some(3), "{name}: check did not refuse\n{e}");
        }
        Expect::NotFitted(limit, text) => {
            assert_eq!(code, Some(3), "{name}: expected a refusal\n{stderr}");
            for s in [stderr.clone(), check(sets).1] {
                assert!(
                    s.contains(&format!("{limit} = "))
                        && s.contains("outside the fitting range")
                        && s.contains(text),
                    "{name}: the refusal does not name `{limit}` with `{text}`:\n{s}"
                );
            }
            assert_eq!(check(sets).0, Some(3), "{name}: check did not refuse");
            assert!(
                !dir.join("summary.json").exists(),
                "{name}: refused but ran"
            );
        }
        Expect::Unstable(check) => {
            assert_eq!(
                code,
                Some(4),
                "{name}: expected a health-check stop\n{stderr}"
            );
            assert!(
                stderr.contains(&format!("health check `{check}`")) && stderr.contains("at step"),
                "{name}: the stop does not name `{check}`:\n{stderr}"
            );
            no_nan(&dir);
            let s: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                    .unwrap();
            assert_eq!(s["stop_reason"], "unstable", "{name}");
            assert!(s["health"].as_str().unwrap_or("").contains(check), "{name}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The shear held at the preset's own (U = 0.018): with Ca held instead, a stiffer κ_S would
/// also mean faster walls.
const U: &str = "flow.wall_speed=0.018";

#[test]
fn stiff_shear_modulus_1_runs() {
    case("ks1", &["cells.kappa_s=1", U], 1000, Expect::Stable);
}

#[test]
fn stiff_shear_modulus_10_is_refused() {
    case(
        "ks10",
        &["cells.kappa_s=10", U],
        1000,
        Expect::Refused("kappa_s"),
    );
}

#[test]
fn stiff_area_modulus_100() {
    case(
        "ka100",
        &["cells.kappa_alpha=100", U],
        1000,
        Expect::Refused("kappa_alpha"),
    );
}

/// κ_α = 2 is inside one cell's map (stable up to 3, and 5 ran) but not a dense suspension's:
/// `suspension-ht45` forced at κ_α = 2 blew up at steps 1100 and 1000 for seeds 1 and 2, so
/// `check` holds suspensions to their own measured limit (1, unstable at 1.25 over 20 strain
/// units, data/stability.toml) and says so.
#[test]
fn area_modulus_2_is_refused_in_a_dense_suspension_only() {
    let (c, e) = check(&["cells.kappa_alpha=2", U]);
    assert_eq!(c, Some(0), "one cell at κ_α = 2 is inside the map\n{e}");
    let (c, e) = check_preset("suspension-ht45", &["cells.kappa_alpha=2"]);
    assert_eq!(
        c,
        Some(3),
        "a 45 % suspension at κ_α = 2 must be refused\n{e}"
    );
    assert!(
        e.contains("kappa_alpha = 2")
            && e.contains("in a suspension")
            && e.contains("unstable at 1.25"),
        "the refusal names the suspension limit:\n{e}"
    );
    let (c, e) = check_preset("suspension-ht45", &["cells.kappa_alpha=1.1"]);
    assert_eq!(
        c,
        Some(3),
        "κ_α = 1.1 is past the last value without a blow-up\n{e}"
    );
    let (c, e) = check_preset("suspension-ht45", &[]);
    assert_eq!(c, Some(0), "the preset itself (κ_α = 1) passes\n{e}");
    assert!(
        e.contains("may not last 20 strain units"),
        "at 45 % with r = 6 check warns that long runs often stop:\n{e}"
    );
    let (c, e) = check_preset("suspension", &[]);
    assert_eq!(c, Some(0), "{e}");
    assert!(
        !e.contains("may not last"),
        "35 % is not warned (measured at 45 % only):\n{e}"
    );
}

#[test]
fn tau_0501_bgk_is_refused() {
    case(
        "tau-bgk",
        &["fluid.tau=0.501", U],
        1000,
        Expect::Refused("tau"),
    );
}

#[test]
fn tau_0501_trt_is_refused() {
    case(
        "tau-trt",
        &[
            "fluid.tau=0.501",
            "fluid.collision=trt",
            "fluid.magic=0.25",
            U,
        ],
        1000,
        Expect::Refused("tau"),
    );
}

#[test]
fn wall_speed_04_is_refused() {
    case(
        "u04",
        &["flow.wall_speed=0.4"],
        1000,
        Expect::Refused("wall_mach"),
    );
}

#[test]
fn ca_2_is_refused_for_its_wall_speed() {
    // Ca = 2 at τ = 1 and κ_S = 0.02 needs U = 0.72.
    case("ca2", &["flow.ca=2"], 1000, Expect::Refused("wall_mach"));
}

#[test]
fn mesh_much_finer_than_the_lattice() {
    // n = 14 at r = 4: edge ≈ 0.3 spacings.
    case("fine", &["cells.mesh_frequency=14", U], 500, Expect::Stable);
}

#[test]
fn mesh_much_coarser_than_the_lattice() {
    // n = 1 at r = 4: edge ≈ 4 spacings, 20 facets.
    case(
        "coarse",
        &["cells.mesh_frequency=1", U],
        1000,
        Expect::Refused("mesh_edge"),
    );
}

#[test]
fn cell_touching_a_wall_runs() {
    // L_z = 9 with r = 4 tilted 45°: the rim reaches the wall layer.
    case("touch", &["box.size=[24,16,9]", U], 1000, Expect::Stable);
}

#[test]
fn box_too_thin_for_the_cell_is_refused() {
    // The preset's cell (r = 4, tilted 45°) spans about 7.6 in z: L_z = 5 cannot hold it
    // (it used to start with vertices beyond the walls and stop on a health check).
    case(
        "thin",
        &["box.size=[24,16,5]", U],
        1000,
        Expect::NotFitted("box_thickness", "raise box.size[2] to at least"),
    );
}

#[test]
fn flat_cell_in_a_box_barely_thicker_stops() {
    // Flat (2.6 high) between walls 5 apart fits and passes `check`, but folds under shear
    // (measured: health stop at step 1350; L_z = 3 and 4 ran 3000 steps stable, so this is no
    // clean limit `check` could refuse by).
    case(
        "flat5",
        &["box.size=[24,16,5]", "cells.orientation=[0,0,0]", U],
        1500,
        Expect::Unstable("triangle"),
    );
}

#[test]
fn box_narrower_than_the_cell_runs_with_a_warning() {
    // r = 4, diameter 8, in L_x = 7: one cell has no contact with its own periodic image and
    // runs stably (measured down to L_x = 6); `check` warns instead of refusing. A suspension
    // in such a box is refused (tests/fixtures/unstable/narrow_suspension.toml).
    case("narrow", &["box.size=[7,16,24]", U], 1000, Expect::Stable);
    let (c, e) = check(&["box.size=[7,16,24]", U]);
    assert_eq!(c, Some(0), "{e}");
}

#[test]
fn hematocrit_70_percent_is_refused() {
    // 64 cells of r = 4 in 24 x 16 x 24: beyond what the packer can fit (67 %).
    case(
        "ht70",
        &["cells.hematocrit=0.7", U],
        1000,
        Expect::NotFitted("hematocrit", "at most 67 %"),
    );
}

/// Settings measured to stop early are warned by `check` (exit 0: short runs finish), with
/// their cause: r = 6 with wall layers (stopped within 8 strain units at 35 %), and r = 9 at
/// the paper's 65 % between the wall layers (stopped within 2.5 strain units), naming each
/// remedy the plan leaves out (φ3, the collapse and fold barriers, vertex–surface contact),
/// and saying that 20 strain units are not shown yet when it uses them all. 45 % at r = 9 (which lasts) is not warned.
#[test]
fn dense_settings_measured_to_fail_are_warned() {
    let (c, e) = check_preset(
        "suspension",
        &["cells.wall_layer=true", "box.size=[32,32,44]"],
    );
    assert_eq!(c, Some(0), "{e}");
    assert!(e.contains("with wall layers, cells of r = 6"), "{e}");
    let stop = "between the wall layers, r = 9 suspensions were measured to stop";
    let (c, e) = check_preset("medium-ht65-s", &[]);
    assert_eq!(c, Some(0), "{e}");
    assert!(e.contains("not yet shown to last 20 strain units"), "{e}");
    let (_, e) = check_preset("medium-ht65-s", &["coupling.kernel=\"phi2\""]);
    assert!(
        e.contains(stop) && e.contains("coupling.kernel = \"phi3\""),
        "{e}"
    );
    assert!(
        !e.contains("contact.surface") && !e.contains("area_barrier"),
        "{e}"
    );
    let (_, e) = check_preset("medium-ht65-s", &["contact.surface=false"]);
    assert!(e.contains("contact.surface = true"), "{e}");
    let (_, e) = check_preset("medium-ht65-s", &["cells.area_barrier=0"]);
    assert!(e.contains("cells.area_barrier = 0.05"), "{e}");
    let (_, e) = check_preset("medium-ht65-s", &["cells.fold_barrier=0"]);
    assert!(
        e.contains(stop) && e.contains("cells.fold_barrier = κ_B"),
        "{e}"
    );
    let (_, e) = check_preset("medium-ht45-s", &[]);
    assert!(!e.contains("warning"), "{e}");
}

/// `run single-cell --force --steps 600` with `sets`: its exit code and stderr.
fn forced(name: &str, sets: &[&str]) -> (Option<i32>, String) {
    let dir = out_dir(name);
    let mut cmd = Command::cargo_bin("rheoscope").expect("binary built");
    cmd.args(["run", "single-cell", "--quiet", "--force", "--steps", "600"]);
    for s in sets {
        cmd.args(["--set", s]);
    }
    let out = cmd.arg("--out").arg(&dir).output().expect("runs");
    let _ = std::fs::remove_dir_all(&dir);
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The explicit limit of the local dilation mode is set by how hard the lattice answers a force
/// within one step, which the kernel sets and the viscosity does not: on the r = 4 cell φ2
/// holds κ_α = 6 and blows up at 7 whether τ is 1 or 3 (2.5× the viscosity), while φ3 holds 8
/// (unstable at 10) and φ4 16 (unstable at 24). Each value sits one measured step inside or
/// outside its limit, so a change of the coupling or the membrane forces that moves a limit by
/// a step shows here.
#[test]
fn kappa_alpha_limit_is_the_kernels_not_the_viscositys() {
    for (kernel, ka, tau, stable) in [
        ("phi2", "6", "1.0", true),
        ("phi2", "7", "1.0", false),
        ("phi2", "7", "3.0", false),
        ("phi3", "8", "1.0", true),
        ("phi4", "16", "1.0", true),
    ] {
        let sets = [
            format!("coupling.kernel=\"{kernel}\""),
            format!("cells.kappa_alpha={ka}"),
            format!("fluid.tau={tau}"),
        ];
        let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
        let (code, err) = forced(&format!("ka-{kernel}-{ka}-{tau}"), &sets);
        let want = if stable { Some(0) } else { Some(4) };
        assert_eq!(code, want, "{kernel} κ_α = {ka} τ = {tau}:\n{err}");
        if !stable {
            assert!(err.contains("health check `vertex_speed`"), "{err}");
        }
    }
}
