//! The cell-mesh series for ParaView (`run.mesh_every`, `run.mesh_every_strain`): meshio reads
//! it as one time series whose frame k is the state of its step, a resumed run's series equals
//! the uninterrupted one, an export leaves the series so far complete and a killed run a
//! readable one, bad cadences are bad input, and `check` prices the series.
//!
//! Every run here is the small single-cell box of tests/io.rs (a fraction of a second each).

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::mpsc::RecvTimeoutError;
use std::time::{Duration, Instant};

use assert_cmd::Command;
use rheoscope::io::hdf5::Reader;
use rheoscope::io::snapshot;
use rheoscope::io::xdmf::{self, Frame};

fn rheoscope() -> Command {
    Command::cargo_bin("rheoscope").expect("binary built")
}

/// A fresh, empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rheoscope-xdmf-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    fs::create_dir_all(&d).unwrap();
    d
}

/// The small single-cell scene: 16×12×16 box, r = 3, 180 facets, samples every 50 steps.
const SMALL: &[&str] = &[
    "--set",
    "box.size=[16,12,16]",
    "--set",
    "cells.radius=3",
    "--set",
    "cells.mesh_frequency=3",
    "--set",
    "run.sample_every=50",
];

/// `rheoscope run single-cell --quiet` on the small scene with `extra`; asserts exit 0.
fn run_small(extra: &[&str]) {
    let mut args = vec!["run", "single-cell", "--quiet"];
    args.extend_from_slice(SMALL);
    args.extend_from_slice(extra);
    let out = rheoscope().args(&args).output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{args:?}: stderr was\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The frames of a run folder's index.
fn frames(dir: &Path) -> Vec<Frame> {
    xdmf::read_index(&dir.join(xdmf::INDEX))
}

/// Every dataset of a frame file, bit for bit.
fn frame_data(dir: &Path, step: u64) -> Vec<Vec<u64>> {
    let r = Reader::open(&dir.join(xdmf::frame_file(step))).unwrap();
    let mut out: Vec<Vec<u64>> = ["position", "velocity", "force"]
        .iter()
        .map(|ds| bits(&r.f64s(ds).unwrap().values))
        .collect();
    out.push(
        r.i32s("cell")
            .unwrap()
            .values
            .iter()
            .map(|&c| c as u64)
            .collect(),
    );
    out
}

/// Runs `script` with python3, meshio and h5py and returns its stdout. Without them the check
/// is skipped (None) with a note, unless `CI` is set (CI installs both, so there it must run).
fn python_meshio(script: &str, args: &[&Path]) -> Option<String> {
    let have = std::process::Command::new("python3")
        .args(["-c", "import meshio, h5py"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !have {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but `import meshio, h5py` fails: .ci/run should have installed them"
        );
        eprintln!("note: python3 with meshio and h5py not found; skipping the meshio check");
        return None;
    }
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "meshio check failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    Some(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// meshio's `TimeSeriesReader` reads the series of a 120-step run with `run.mesh_every = 40`:
/// four frames at steps 0, 40, 80, 120, the 180 triangles of the cell, and frame 2's
/// `position` equal, bit for bit, to the positions of the snapshot written at step 80; and
/// without a cadence, the one-frame series of the final state.
#[test]
fn meshio_reads_the_series_and_frame_k_is_the_snapshot_of_its_step() {
    let d = scratch("meshio");
    run_small(&[
        "--steps",
        "120",
        "--set",
        "run.mesh_every=40",
        "--set",
        "run.snapshot_every=40",
        "--out",
        path(&d),
    ]);
    let steps: Vec<u64> = frames(&d).iter().map(|f| f.step).collect();
    assert_eq!(steps, [0, 40, 80, 120]);
    assert!(
        !d.join(xdmf::DATA_FILE).exists(),
        "with a mesh cadence the export writes no one-frame cells.h5"
    );
    let (w, _) = snapshot::read(&d.join("snapshot-000000080.h5")).unwrap();
    let snap: Vec<f64> = w
        .cells
        .as_ref()
        .unwrap()
        .x
        .iter()
        .flatten()
        .copied()
        .collect();
    // Our own reader first (always), then meshio (the independent one).
    assert_eq!(frame_data(&d, 80)[0], bits(&snap), "frame file of step 80");
    let script = r#"
import sys, json
import numpy as np
import meshio
d = sys.argv[1]
with meshio.xdmf.TimeSeriesReader(d + "/cells.xdmf") as r:
    points, cells = r.read_points_cells()
    assert len(cells) == 1 and cells[0].type == "triangle", cells
    times = []
    for k in range(r.num_steps):
        t, pd, cd = r.read_data(k)
        times.append(t)
        assert sorted(pd) == ["cell", "force", "position", "velocity"], sorted(pd)
        assert pd["position"].shape == points.shape == (points.shape[0], 3)
        assert pd["velocity"].shape == pd["force"].shape == points.shape
        assert pd["cell"].shape == (points.shape[0],) and (pd["cell"] == 0).all()
        if k == 0:
            assert (pd["position"] == points).all(), "the geometry is frame 0's"
        if k == 2:
            np.ascontiguousarray(pd["position"], dtype="<f8").tofile(d + "/frame2.bin")
print(json.dumps({"frames": r.num_steps, "triangles": int(cells[0].data.shape[0]), "times": times}))
"#;
    if let Some(out) = python_meshio(script, &[&d]) {
        let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
        assert_eq!(v["frames"], 4, "{v}");
        assert_eq!(v["triangles"], 180, "{v}");
        assert_eq!(
            v["times"],
            serde_json::json!([0.0, 40.0, 80.0, 120.0]),
            "{v}"
        );
        let raw = fs::read(d.join("frame2.bin")).unwrap();
        let got: Vec<u64> = raw
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()).to_bits())
            .collect();
        assert_eq!(
            got,
            bits(&snap),
            "meshio's frame 2 against snapshot-000000080.h5"
        );
    }
    // Without a cadence the export's cells.xdmf is a one-frame series of the final state.
    let one = d.join("one");
    run_small(&["--steps", "30", "--out", path(&one)]);
    let script = r#"
import sys
import numpy as np
import meshio
import h5py
d = sys.argv[1]
with meshio.xdmf.TimeSeriesReader(d + "/cells.xdmf") as r:
    points, cells = r.read_points_cells()
    assert r.num_steps == 1 and cells[0].data.shape == (180, 3), (r.num_steps, cells)
    t, pd, _ = r.read_data(0)
    assert t == 30, t
with h5py.File(d + "/snapshot-000000030.h5", "r") as f:
    assert (pd["position"] == f["cells/positions"][()]).all()
"#;
    python_meshio(script, &[&one]);
    let _ = fs::remove_dir_all(&d);
}

/// A resumed run continues the series: 120 steps straight equal 60 steps on one thread +
/// resume into a new folder, and equal resuming the straight run's folder from its snapshot
/// at step 40 in place: the same frames on the same steps, the same data bit for bit.
#[test]
fn a_resumed_series_equals_the_uninterrupted_one() {
    let d = scratch("resume");
    let (full, half, res) = (d.join("full"), d.join("half"), d.join("res"));
    let cadence = [
        "--set",
        "run.mesh_every=40",
        "--set",
        "run.snapshot_every=40",
    ];
    let mut a = vec!["--steps", "120", "--out", path(&full)];
    a.extend(cadence);
    run_small(&a);
    let reference: Vec<Vec<Vec<u64>>> = [0, 40, 80, 120]
        .iter()
        .map(|&s| frame_data(&full, s))
        .collect();
    let mut args = vec!["run", "single-cell", "--quiet"];
    args.extend_from_slice(SMALL);
    args.extend(cadence);
    args.extend(["--steps", "60", "--out", path(&half)]);
    let out = rheoscope()
        .args(&args)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    let resume = |snap: &Path, out: &Path| {
        let o = rheoscope()
            .args(["run", "--quiet", "--resume", path(snap), "--steps", "120"])
            .args(["--out", path(out)])
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    resume(&half.join("snapshot-000000060.h5"), &res);
    resume(&full.join("snapshot-000000040.h5"), &full);
    for dir in [&res, &full] {
        assert_eq!(frames(dir), frames(&d.join("full")), "{}", dir.display());
        let steps: Vec<u64> = frames(dir).iter().map(|f| f.step).collect();
        assert_eq!(steps, [0, 40, 80, 120], "{}", dir.display());
        for (i, s) in steps.iter().enumerate() {
            assert!(
                frame_data(dir, *s) == reference[i],
                "frame of step {s} differs in {}",
                dir.display()
            );
        }
    }
    assert_eq!(
        fs::read_to_string(res.join(xdmf::INDEX)).unwrap(),
        fs::read_to_string(full.join(xdmf::INDEX)).unwrap()
    );
    let _ = fs::remove_dir_all(&d);
}

/// With `run.mesh_every_strain` a frame lands on the first step at or past each multiple of
/// the strain, its `<Time>` is the strain, and a run resumed off that grid places the later
/// frames where the uninterrupted one does.
#[test]
fn strain_cadence_frames_land_on_the_same_steps_after_a_resume() {
    let d = scratch("strain");
    let (full, half, res) = (d.join("full"), d.join("half"), d.join("res"));
    let every = 0.01;
    let cadence = ["--set", "run.mesh_every_strain=0.01"];
    let mut a = vec!["--steps", "150", "--out", path(&full)];
    a.extend(cadence);
    run_small(&a);
    let mut a = vec!["--steps", "77", "--out", path(&half)];
    a.extend(cadence);
    run_small(&a);
    let o = rheoscope()
        .args(["run", "--quiet", "--resume"])
        .arg(half.join("snapshot-000000077.h5"))
        .args(["--steps", "150", "--out", path(&res)])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    let f = frames(&full);
    assert!(f.len() >= 3, "a few frames: {f:?}");
    assert_eq!(frames(&res), f);
    // One frame per strain index, in order, each the first step at or past k · every.
    for (k, fr) in f.iter().enumerate() {
        assert_eq!((fr.strain / every).floor() as usize, k, "{f:?}");
    }
    let xml = fs::read_to_string(full.join(xdmf::INDEX)).unwrap();
    assert!(
        xml.contains(&format!("<Time Value=\"{}\"/>", f[1].strain)),
        "{xml}"
    );
    let _ = fs::remove_dir_all(&d);
}

/// An export (the workbench's `e`) while the run goes on leaves the series so far complete:
/// the index lists every frame written, and each listed frame file is there.
#[test]
fn an_export_leaves_the_series_so_far_complete() {
    use rheoscope::runner::{self, Command as Cmd, Event, RunOptions};
    let d = scratch("export");
    let ov = |k: &str, v: &str| rheoscope::preset::Override {
        key: k.into(),
        value: v
            .parse::<toml::Value>()
            .unwrap_or(toml::Value::String(v.into())),
    };
    let overrides = vec![
        ov("box.size", "[16,12,16]"),
        ov("cells.radius", "3"),
        ov("cells.mesh_frequency", "3"),
        ov("run.mesh_every", "10"),
    ];
    let plan = rheoscope::preset::Plan::load("single-cell", &overrides).unwrap();
    let world = rheoscope::scene::World::new(&plan).unwrap();
    let opts = RunOptions {
        total_steps: plan.total_steps(),
        cancel: Default::default(),
        paused: false,
        out_dir: d.clone(),
        frame_every: None,
        open_ended: true,
        autosave: None,
        series_from: None,
    };
    let h = runner::spawn(world, opts);
    // The frame files on disk, by step.
    let on_disk = || -> Vec<u64> {
        let mut v: Vec<u64> = fs::read_dir(d.join(xdmf::MESH_DIR))
            .unwrap()
            .filter_map(|e| {
                let n = e.unwrap().file_name().to_string_lossy().into_owned();
                n.strip_prefix("frame-")?.strip_suffix(".h5")?.parse().ok()
            })
            .collect();
        v.sort();
        v
    };
    let steps = |dir: &Path| frames(dir).iter().map(|f| f.step).collect::<Vec<u64>>();
    let start = Instant::now();
    let mut asked = false;
    let mut exported = None;
    while exported.is_none() && start.elapsed() < Duration::from_secs(60) {
        match h.events.recv_timeout(Duration::from_millis(50)) {
            Ok(Event::Progress { step, .. }) if step >= 30 && !asked => {
                // Paused, the export sees a still series.
                h.commands.send(Cmd::Pause).unwrap();
                h.commands.send(Cmd::Export).unwrap();
                asked = true;
            }
            Ok(Event::Exported(files)) => exported = Some(files),
            Ok(Event::Error(e)) => panic!("{e}"),
            Ok(_) | Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
    let files = exported.expect("the export was written");
    assert!(files.contains(&d.join(xdmf::INDEX)), "{files:?}");
    assert!(files.contains(&d.join("fluid.xdmf")), "{files:?}");
    let listed = steps(&d);
    assert!(listed.len() >= 3, "{listed:?}");
    assert_eq!(listed, on_disk(), "the index lists every frame written");
    h.commands.send(Cmd::Stop).unwrap();
    let outcome = h.join();
    let listed = steps(&d);
    assert_eq!(listed, on_disk());
    let want: Vec<u64> = (0..=outcome.world.step / 10).map(|k| 10 * k).collect();
    assert_eq!(listed, want, "a frame every 10 steps up to the last");
    let _ = fs::remove_dir_all(&d);
}

/// A run killed (SIGKILL) while it writes frames leaves a series that reads: every frame the
/// index lists is on disk and whole, and at most the one frame written last is not listed yet.
#[test]
fn a_killed_run_leaves_a_readable_series() {
    let d = scratch("killed");
    let mut child = std::process::Command::new(assert_cmd::cargo::cargo_bin("rheoscope"))
        .args(["run", "single-cell", "--quiet", "--steps", "100000000"])
        .args(SMALL)
        .args(["--set", "run.mesh_every=20", "--out"])
        .arg(&d)
        .spawn()
        .unwrap();
    let start = Instant::now();
    while frames(&d).len() < 5 && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let listed: Vec<u64> = frames(&d).iter().map(|f| f.step).collect();
    assert!(listed.len() >= 5, "{listed:?}");
    let whole: Vec<u64> = fs::read_dir(d.join(xdmf::MESH_DIR))
        .unwrap()
        .filter_map(|e| {
            let n = e.unwrap().file_name().to_string_lossy().into_owned();
            n.strip_prefix("frame-")?.strip_suffix(".h5")?.parse().ok()
        })
        .collect();
    for s in &listed {
        assert!(whole.contains(s), "frame {s} listed but missing");
        assert_eq!(frame_data(&d, *s)[0].len(), 3 * 92, "frame {s}");
    }
    assert!(
        whole.len() <= listed.len() + 1,
        "{whole:?} against {listed:?}"
    );
    let script = r#"
import sys
import meshio
with meshio.xdmf.TimeSeriesReader(sys.argv[1] + "/cells.xdmf") as r:
    r.read_points_cells()
    for k in range(r.num_steps):
        r.read_data(k)
print(r.num_steps)
"#;
    if let Some(out) = python_meshio(script, &[&d]) {
        assert_eq!(out.trim(), listed.len().to_string());
    }
    let _ = fs::remove_dir_all(&d);
}

/// Bad cadences are bad input (exit 2) with a message that names the key: zero, a negative or
/// infinite strain, and a fluid-only scene (it has no meshes).
#[test]
fn bad_mesh_cadences_exit_2() {
    for (preset, set, says) in [
        (
            "single-cell",
            "run.mesh_every=0",
            "run.mesh_every: must be ≥ 1",
        ),
        (
            "single-cell",
            "run.mesh_every_strain=-1",
            "run.mesh_every_strain: must be a finite strain > 0",
        ),
        (
            "single-cell",
            "run.mesh_every_strain=inf",
            "run.mesh_every_strain: must be a finite strain > 0",
        ),
        ("couette", "run.mesh_every=10", "the scene has no cells"),
    ] {
        let out = rheoscope()
            .args(["check", preset, "--set", set])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{set}: {stderr}");
        assert!(stderr.contains(says), "{set}: {stderr}");
    }
}

/// `check` prints the series' disk: frames × bytes per frame for the planned run, its per-frame
/// figure within 2 % of the frame files a run writes, and about 60 MB a frame for the
/// paper's densest box.
#[test]
fn check_prices_the_series() {
    let d = scratch("check");
    run_small(&[
        "--steps",
        "20",
        "--set",
        "run.mesh_every=10",
        "--out",
        path(&d),
    ]);
    let mut args = vec![
        "check",
        "single-cell",
        "--json",
        "--set",
        "run.mesh_every=10",
    ];
    args.extend_from_slice(SMALL);
    args.extend(["--set", "run.steps=20"]);
    let out = rheoscope().args(&args).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let s = &v["check"]["mesh_series"];
    assert_eq!(s["frames"], 3, "{s}");
    let per = s["bytes_per_frame"].as_f64().unwrap();
    let real = fs::metadata(d.join(xdmf::frame_file(10))).unwrap().len() as f64;
    assert!(
        (per / real - 1.0).abs() < 0.02,
        "estimate {per} B against a frame file of {real} B"
    );
    // 917 cells and 50 wall-layer cells of 812 vertices: 76 bytes a vertex, about 60 MB.
    let paper = ["check", "paper-ht65-s", "--set", "run.mesh_every=1000"];
    let out = rheoscope().args(paper).arg("--json").output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let s = &v["check"]["mesh_series"];
    let per = s["bytes_per_frame"].as_f64().unwrap();
    assert!((per / (967.0 * 812.0 * 76.0) - 1.0).abs() < 0.001, "{s}");
    assert_eq!(s["frames"], 38, "37 500 steps: {s}");
    let out = rheoscope().args(paper).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find(|l| l.contains("mesh series (disk)"))
        .unwrap_or_else(|| panic!("no mesh series line in\n{text}"));
    assert!(line.contains("38 frames x 59.685 MB = 2.287 GB"), "{line}");
    let _ = fs::remove_dir_all(&d);
}
