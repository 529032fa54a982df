//! The command line as a user meets it: exit codes and exact messages for bad input
//! (docs/interface.md), and every shipped preset loading and passing `check`.

use std::fs;
use std::path::Path;

use assert_cmd::Command;

fn rheoscope() -> Command {
    Command::cargo_bin("rheoscope").expect("binary built")
}

/// Each `tests/fixtures/<dir>/NAME.toml` must make `rheoscope check` exit with `code` and print
/// exactly `NAME.expected` on stderr: messages are part of the interface, so a change to one is
/// a deliberate edit of its fixture.
fn check_fixtures(dir: &str, code: i32) {
    let mut n = 0;
    for e in fs::read_dir(Path::new("tests/fixtures").join(dir)).unwrap() {
        let p = e.unwrap().path();
        if p.extension().and_then(|s| s.to_str()) != Some("toml") {
            continue;
        }
        let expected = fs::read_to_string(p.with_extension("expected")).unwrap();
        let out = rheoscope().arg("check").arg(&p).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(code),
            "{}: stderr was\n{stderr}",
            p.display()
        );
        assert_eq!(stderr, expected, "{}", p.display());
        n += 1;
    }
    assert!(n >= 2, "fixtures found in {dir}: {n}");
}

#[test]
fn bad_presets_exit_2_with_exact_messages() {
    check_fixtures("bad", 2);
}

#[test]
fn unstable_presets_exit_3_with_exact_messages() {
    check_fixtures("unstable", 3);
}

#[test]
fn every_shipped_preset_passes_check() {
    for e in fs::read_dir("presets").unwrap() {
        let p = e.unwrap().path();
        let name = p.file_stem().unwrap().to_string_lossy().into_owned();
        // By name: the built-in copy must exist and equal the file.
        let builtin = rheoscope::preset::BUILTIN.iter().find(|(n, _)| *n == name);
        assert!(
            builtin.is_some(),
            "presets/{name}.toml is not compiled into the binary (preset::BUILTIN)"
        );
        assert_eq!(builtin.unwrap().1, fs::read_to_string(&p).unwrap());
        let out = rheoscope().args(["check", &name]).output().unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn set_overrides_are_validated() {
    let out = rheoscope()
        .args(["check", "couette", "--set", "fluid.tua=1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(
        String::from_utf8_lossy(&out.stderr),
        "error: built-in preset couette: fluid.tua: unknown key (did you mean `fluid.tau`?) (from --set)\n"
    );
    let out = rheoscope()
        .args(["check", "couette", "--set", "flow.wall_speed="])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    // Setting one member of an exactly-one-of group replaces the others.
    let out = rheoscope()
        .args(["check", "couette", "--set", "flow.shear_rate=0.001"])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("wall speed U                0.016000"));
}

#[test]
fn missing_preset_and_bad_size_exit_2() {
    let out = rheoscope()
        .args(["check", "no-such-preset"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no preset `no-such-preset`"));
    let out = rheoscope()
        .args(["bench", "lbm", "--size", "10x0x5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    // A bench flag that the chosen figure does not use is refused, not ignored.
    for args in [
        ["bench", "membrane", "--size", "10x10x10"],
        ["bench", "membrane", "--set", "fluid.tau=0.8"],
        ["bench", "membrane", "--steps", "3"],
        ["bench", "lbm", "--preset", "suspension"],
    ] {
        let out = rheoscope().args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&format!(
                "{} does not apply to `bench {}`",
                args[2], args[1]
            )),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn couette_run_writes_summary_and_timeseries() {
    let dir = std::env::temp_dir().join(format!("rheoscope-cli-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    // One thread: the summary must say so (its rates hold for that many cores).
    let out = rheoscope()
        .env("RAYON_NUM_THREADS", "1")
        .args(["run", "couette", "--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["threads"], 1, "summary.json's threads");
    for k in [
        "couette_error",
        "wall_stress",
        "shear_rate",
        "mlups",
        "steps",
        "wall_seconds",
        "stop_reason",
    ] {
        assert!(s.get(k).is_some(), "summary.json lacks {k}");
    }
    // The built-in couette preset runs to steady state: the profile is linear to round-off
    // (half-way bounce-back makes Couette flow exact), and the wall stress is η γ̇.
    assert!(
        s["couette_error"].as_f64().unwrap() < 1e-10,
        "{}",
        s["couette_error"]
    );
    let eta_gamma = s["wall_stress_expected"].as_f64().unwrap();
    assert!((s["wall_stress"].as_f64().unwrap() - eta_gamma).abs() < 1e-6 * eta_gamma);
    let csv = fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    assert!(csv.starts_with("step,strain,wall_stress,couette_error,mass_drift\n"));
    assert!(csv.lines().count() > 10);
    let _ = fs::remove_dir_all(&dir);
}

/// `check` times a short calibration and prints the cost: the lines are there and the numbers
/// finite and positive (their size depends on the machine, so nothing more is asserted here;
/// the README compares them with real runs). The memory counts every big array.
#[test]
fn check_estimates_time_and_memory() {
    let out = rheoscope().args(["check", "single-cell"]).output().unwrap();
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    for line in ["  ms per step ", "  run ", "  memory "] {
        assert!(text.contains(line), "no `{line}` line in\n{text}");
    }
    let out = rheoscope()
        .args(["check", "suspension", "--json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("check --json is JSON");
    assert_eq!(v["ok"], true);
    let e = &v["estimate"];
    for k in [
        "ms_per_step",
        "run_seconds",
        "membrane_ms",
        "contact_ms",
        "spread_ms",
        "fluid_ms",
        "interpolate_ms",
        "placement_seconds",
    ] {
        let x = e[k].as_f64().unwrap_or(f64::NAN);
        assert!(x.is_finite() && x > 0.0, "estimate.{k} = {x}");
    }
    let parts = |name: &str| -> f64 {
        v["check"]["memory"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| p[0] == name)
            .map(|p| p[1].as_f64().unwrap())
            .sum()
    };
    // 30³ nodes: 19 f64 populations (with a ghost plane beyond each wall) and 3 f64 forces.
    assert_eq!(parts("populations"), 19.0 * 8.0 * (30.0 * 30.0 * 32.0));
    assert_eq!(parts("force field"), 3.0 * 8.0 * 30.0 * 30.0 * 30.0);
    assert!(parts("cells") > 0.0 && parts("cell list") > 0.0);
    // The health-check copy: populations (f64, no ghost planes), force field, vertex arrays.
    assert!(parts("last good state") > (19.0 + 3.0) * 8.0 * 30.0 * 30.0 * 30.0);
    let total = v["check"]["memory_bytes"].as_f64().unwrap();
    let sum: f64 = [
        "populations",
        "force field",
        "cells",
        "cell list",
        "last good state",
    ]
    .iter()
    .map(|k| parts(k))
    .sum();
    assert!((total - sum).abs() < 1e-6 * total, "{total} vs {sum}");
}

/// `bench ibm` and `bench step` print the JSON keys docs/interface.md asks of every `bench`, with
/// values that are measurements (positive, the fraction the ratio of the two figures it names);
/// `bench ibm` on a scene without cells is refused as bad input.
#[test]
fn bench_ibm_and_step_report_the_interface_keys() {
    for what in ["ibm", "step"] {
        let j = bench_json(&[what, "--preset", "suspension", "--steps", "2"]);
        for key in [
            "mlups",
            "mlups_1t",
            "effective_cores",
            "bytes_per_update",
            "bandwidth_gbs",
            "limit_mlups",
            "fraction_of_limit",
            "ms_per_step",
        ] {
            let v = j[key]
                .as_f64()
                .unwrap_or_else(|| panic!("bench {what}: no number `{key}`"));
            assert!(v > 0.0 && v.is_finite(), "bench {what}: {key} = {v}");
        }
        assert_eq!(j["threads"].as_u64().map(|t| t > 0), Some(true));
        let f = j["mlups"].as_f64().unwrap() / j["limit_mlups"].as_f64().unwrap();
        assert!((j["fraction_of_limit"].as_f64().unwrap() - f).abs() < 1e-12 * f);
        assert_eq!(
            j["by_kernel"].as_array().map(|k| k.len()),
            Some(3),
            "bench {what}"
        );
    }
    let out = rheoscope()
        .args(["bench", "ibm", "--preset", "couette"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("`bench ibm` needs cells"));
    // --size replaces the preset's box.
    let j = bench_json(&[
        "ibm",
        "--preset",
        "suspension",
        "--size",
        "30x30x32",
        "--steps",
        "1",
    ]);
    assert_eq!(j["size"], serde_json::json!([30, 30, 32]));
}

/// `rheoscope bench ARGS… --json`, which must succeed, as parsed JSON.
/// `bench lbm` reports the bandwidth of every probe pattern with 1 and N threads; the limit is
/// the best of them over the bytes per update (so no pattern it lists beats it), and the
/// fraction is the timed rate over that limit.
#[test]
fn bench_lbm_limit_is_the_best_probe_pattern() {
    let j = bench_json(&["lbm", "--size", "24x8x8", "--steps", "2"]);
    let bpu = j["bytes_per_update"].as_f64().unwrap();
    for (sfx, mlups) in [("", "mlups"), ("_1t", "mlups_1t")] {
        let pats = j[format!("bandwidth_patterns{sfx}")]
            .as_object()
            .unwrap()
            .clone();
        for name in ["rows", "streams", "rmw"] {
            let v = pats[name].as_f64().unwrap();
            assert!(v > 0.0 && v.is_finite(), "{name}{sfx} = {v}");
        }
        let best = j[format!("bandwidth_best_gbs{sfx}")].as_f64().unwrap();
        let top = pats
            .values()
            .map(|v| v.as_f64().unwrap())
            .fold(0.0, f64::max);
        assert_eq!(best, top, "the best of the patterns{sfx}");
        assert_eq!(j[format!("bandwidth_gbs{sfx}")], pats["rows"]);
        let limit = j[format!("limit_mlups{sfx}")].as_f64().unwrap();
        assert!((limit - best * 1e3 / bpu).abs() < 1e-9 * limit);
        let f = j[mlups].as_f64().unwrap() / limit;
        assert!((j[format!("fraction_of_limit{sfx}")].as_f64().unwrap() - f).abs() < 1e-12 * f);
    }
}

fn bench_json(args: &[&str]) -> serde_json::Value {
    let out = rheoscope()
        .arg("bench")
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "bench {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}
