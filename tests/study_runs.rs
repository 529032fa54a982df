//! The runs every study shares (src/study/resume.rs, src/study/folder.rs): a killed run goes on
//! from its newest snapshot to the result the uninterrupted run gives, bit for bit, and a study
//! folder of another results version is refused (exit 2) unless `--rerun-stale`.
//!
//! Every run here is the small single-cell box (16×12×16, r = 3: about a second each).

use std::fs;
use std::path::{Path, PathBuf};

use assert_cmd::Command;
use rheoscope::headless::RunRequest;
use rheoscope::preset::Override;
use rheoscope::study::{run_or_resume, Source, StudyFolder, RESULTS_VERSION};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rheoscope-study-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    fs::create_dir_all(&d).unwrap();
    d
}

/// The small single-cell run of `steps` steps into `dir`, a periodic snapshot every 250 steps.
fn small(dir: &Path, steps: u64) -> RunRequest {
    let set = [
        "box.size=[16,12,16]",
        "cells.radius=3",
        "cells.mesh_frequency=3",
        "run.sample_every=50",
        "run.snapshot_every=250",
    ];
    RunRequest {
        preset: "single-cell".into(),
        overrides: set.iter().map(|s| Override::parse(s).unwrap()).collect(),
        steps: Some(steps),
        out: Some(dir.to_path_buf()),
        quiet: true,
        ..Default::default()
    }
}

/// summary.json without the wall-clock figures and the thread count (they vary run to run).
fn numbers(v: &serde_json::Value) -> serde_json::Map<String, serde_json::Value> {
    let mut m = v.as_object().unwrap().clone();
    for k in ["wall_seconds", "steps_per_second", "mlups", "threads"] {
        m.remove(k);
    }
    m
}

/// 1000 steps straight equal a run killed after its snapshot at step 500 (its later files and
/// summary gone) continued by the shared study function: the same summary numbers and time
/// series bit for bit. The source must say it resumed at 500 (a restart from step 0 would give
/// the same numbers and prove nothing), and a finished folder is read, not run again.
#[test]
fn killed_run_resumes_to_the_uninterrupted_result() {
    let d = scratch("resume");
    let folder = StudyFolder::open(&d, "test", "quick", false).unwrap();
    let (a, b) = (d.join("straight"), d.join("killed"));
    let straight = run_or_resume(&folder, &small(&a, 1000), None).unwrap();
    assert_eq!(straight.source, Source::Ran);
    assert!(straight.health_stop.is_none());
    // A study run keeps its newest two periodic snapshots (750 and 500) and the one at its end.
    let mut snaps: Vec<String> = fs::read_dir(&a)
        .unwrap()
        .map(|f| f.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("snapshot-"))
        .collect();
    snaps.sort();
    assert_eq!(
        snaps,
        [
            "snapshot-000000500.h5",
            "snapshot-000000750.h5",
            "snapshot-000001000.h5"
        ]
    );
    run_or_resume(&folder, &small(&b, 1000), None).unwrap();
    // What a kill after step 500 leaves behind: the snapshots up to 500 and no results.
    for f in fs::read_dir(&b).unwrap() {
        let p = f.unwrap().path();
        let name = p.file_name().unwrap().to_str().unwrap().to_string();
        let keep = name == "study-run.json"
            || name == "snapshot-000000250.h5"
            || name == "snapshot-000000500.h5";
        if !keep {
            fs::remove_file(&p).unwrap();
        }
    }
    let resumed = run_or_resume(&folder, &small(&b, 1000), None).unwrap();
    assert_eq!(resumed.source, Source::Resumed(500));
    assert_eq!(resumed.summary["steps"], 1000);
    assert_eq!(numbers(&straight.summary), numbers(&resumed.summary));
    let on_disk: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(b.join("summary.json")).unwrap()).unwrap();
    assert_eq!(numbers(&on_disk), numbers(&resumed.summary));
    assert_eq!(
        fs::read_to_string(a.join("timeseries.csv")).unwrap(),
        fs::read_to_string(b.join("timeseries.csv")).unwrap()
    );
    let again = run_or_resume(&folder, &small(&a, 1000), None).unwrap();
    assert_eq!(again.source, Source::Read);
    assert_eq!(numbers(&again.summary), numbers(&straight.summary));
    let _ = fs::remove_dir_all(&d);
}

/// A study folder stamped with another results version is refused with both versions and the
/// two ways out named; with `--rerun-stale` its stale run is run again (and stamped anew).
#[test]
fn another_results_version_is_refused_or_rerun() {
    let d = scratch("stale");
    let old = RESULTS_VERSION + 1;
    let stamp = |p: &Path| {
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        let v = serde_json::json!({"study": "test", "mode": "quick", "results_version": old});
        fs::write(p, v.to_string()).unwrap();
    };
    stamp(&d.join("study.json"));
    let run = d.join("run");
    stamp(&run.join("study-run.json"));
    fs::write(run.join("summary.json"), r#"{"stop_reason": "completed"}"#).unwrap();
    let e = StudyFolder::open(&d, "test", "quick", false).unwrap_err();
    let msg = e.to_string();
    assert_eq!(e.code(), 2, "{msg}");
    for want in [
        format!("results version {old}"),
        format!("results version {RESULTS_VERSION}"),
        "--out".to_string(),
        "--rerun-stale".to_string(),
    ] {
        assert!(msg.contains(&want), "`{want}` not in: {msg}");
    }
    // Another mode in the same folder is refused too, whatever the version.
    let e = StudyFolder::open(&d, "test", "full", true).unwrap_err();
    assert_eq!(e.code(), 2);
    assert!(e.to_string().contains("mode quick"), "{e}");
    let folder = StudyFolder::open(&d, "test", "quick", true).unwrap();
    let stamped: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(d.join("study.json")).unwrap()).unwrap();
    assert_eq!(stamped["results_version"], RESULTS_VERSION);
    // The stale run's fake summary would be read as finished; rerun, it is a real one.
    let r = run_or_resume(&folder, &small(&run, 100), None).unwrap();
    assert_eq!(r.source, Source::Ran);
    assert_eq!(r.summary["steps"], 100);
    // Without --rerun-stale a stale run folder inside a current study folder is refused.
    stamp(&run.join("study-run.json"));
    let strict = StudyFolder::open(&d, "test", "quick", false).unwrap();
    let e = run_or_resume(&strict, &small(&run, 100), None).unwrap_err();
    assert_eq!(e.code(), 2);
    assert!(e.to_string().contains("--rerun-stale"), "{e}");
    let _ = fs::remove_dir_all(&d);
}

/// Through the binary: a stale study folder exits 2 before any run, and `--medium` goes with
/// `study paper` alone, never with `--quick`.
#[test]
fn study_refusals_exit_2() {
    let d = scratch("cli");
    let v = serde_json::json!({"study": "single-cell", "mode": "quick", "results_version": RESULTS_VERSION + 1});
    fs::write(d.join("study.json"), v.to_string()).unwrap();
    let bin = || Command::cargo_bin("rheoscope").unwrap();
    let out = bin()
        .args(["study", "single-cell", "--quick", "--out"])
        .arg(&d)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--rerun-stale"), "{stderr}");
    assert!(fs::read_dir(&d).unwrap().count() == 1, "a run started");
    for args in [
        &["study", "paper", "--medium", "--quick"][..],
        &["study", "single-cell", "--medium"][..],
    ] {
        let out = bin().args(args).arg("--out").arg(&d).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains("--medium"), "{args:?}: {stderr}");
    }
    let _ = fs::remove_dir_all(&d);
}
