//! A preset's `[sweep]` in a headless run: the same table as the workbench's sweep, and its
//! validation.

use std::path::PathBuf;
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rheoscope-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// `--set` before each of `pairs`.
fn sets(pairs: &[&str]) -> Vec<String> {
    pairs
        .iter()
        .flat_map(|kv| ["--set".to_string(), kv.to_string()])
        .collect()
}

/// Runs a small single cell (16×12×16, r = 3) with `--set`s and more arguments.
fn run(set: &[&str], extra: &[&str]) -> (Option<i32>, String) {
    let small = [
        "box.size=[16,12,16]",
        "cells.radius=3",
        "cells.mesh_frequency=3",
    ];
    let out = Command::new(env!("CARGO_BIN_EXE_rheoscope"))
        .args(["run", "single-cell"])
        .args(sets(&small))
        .args(sets(set))
        .args(extra)
        .output()
        .expect("run rheoscope");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A sweep of two shear rates, 1 + 2 strain units each, in a run long enough for it.
const TWO_POINTS: [&str; 5] = [
    "sweep.param=\"shear_rate\"",
    "sweep.values=[0.002, 0.003]",
    "sweep.settle_strain=1",
    "sweep.average_strain=2",
    "run.strain=100",
];

#[test]
fn a_preset_sweep_writes_one_row_per_value_and_ends_the_run() {
    let dir = scratch("run");
    let (code, err) = run(&TWO_POINTS, &["--out", dir.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{err}");
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).expect("sweep.csv");
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("ca,ca_eff,shear_rate,kappa_s,kappa_b,omega_over_shear,omega_star_over_shear,flip_ratio,order_q,theta_mean_deg,taylor_d_mean,strain_from,strain_to,direction")
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2, "{csv}");
    assert_eq!(rows[0][2], "0.002");
    assert_eq!(rows[1][2], "0.003");
    assert!(rows.iter().all(|r| r.len() == 14 && r[13] == "up"), "{csv}");
    // The run ends with the sweep (2 × 3 strain units), long before run.strain.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let strain = summary["strain"].as_f64().unwrap();
    assert!((6.0..8.0).contains(&strain), "strain {strain}");
    assert!(dir.join("sweep.png").is_file() && dir.join("sweep.svg").is_file());
    // The same preset and seed give the same table, to the last digit.
    let again = scratch("again");
    let (code, err) = run(&TWO_POINTS, &["--out", again.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(
        std::fs::read_to_string(again.join("sweep.csv")).unwrap(),
        csv
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&again);
}

#[test]
fn a_bad_sweep_table_is_refused_with_the_key_named() {
    for (set, want) in [
        ("sweep.param=\"ca\"", "sweep.param"),
        ("sweep.values=[0.002, -1]", "sweep.values"),
        ("sweep.average_strain=0", "sweep.average_strain"),
    ] {
        let mut args = vec![set];
        if !set.starts_with("sweep.param") {
            args.push("sweep.param=\"shear_rate\"");
        }
        if !set.starts_with("sweep.values") {
            args.push("sweep.values=[0.002]");
        }
        let (code, err) = run(&args, &["--steps", "10"]);
        assert_eq!(code, Some(2), "{set}: {err}");
        assert!(err.contains(want), "{set}: {err}");
    }
    let (code, err) = run(
        &[
            "sweep.param=\"shear_rate\"",
            "sweep.values=[0.002, 0.003]",
            "run.strain=10",
        ],
        &[],
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("shorter than the sweep"), "{err}");
}
