//! One run over several MPI ranks gives the bits of one process: the summary (but timings),
//! the time series and every dataset and attribute of the snapshot, for the fluid alone, a
//! cell that straddles the blocks, and dense suspensions; a snapshot resumes under any rank
//! count; bad grids and the workbench are refused; a rank that dies stops the run.
//!
//! Needs `mpirun` (MPICH) and builds the binary with the `mpi` feature into target/mpi. Where
//! either is missing the tests are skipped with the reason, unless `CI` or
//! `RHEOSCOPE_REQUIRE_MPI=1` is set: then they fail.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

const PLAIN: &str = env!("CARGO_BIN_EXE_rheoscope");

/// One MPI job at a time: the ranks share the machine's two cores.
static SERIAL: Mutex<()> = Mutex::new(());

fn required() -> bool {
    std::env::var("CI").is_ok() || std::env::var("RHEOSCOPE_REQUIRE_MPI").is_ok_and(|v| v == "1")
}

/// The binary built with `--features mpi`, or why there is none.
fn mpi_binary() -> Result<PathBuf, String> {
    static BIN: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    BIN.get_or_init(|| {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let ok = Command::new("mpirun").arg("--version").output();
        if !ok.is_ok_and(|o| o.status.success()) {
            return Err(
                "mpirun not found (Debian: apt-get install mpich libmpich-dev libclang-dev)".into(),
            );
        }
        let target = root.join("target").join("mpi");
        let out = Command::new(env!("CARGO"))
            .args([
                "build",
                "--release",
                "--features",
                "mpi",
                "--bin",
                "rheoscope",
            ])
            .arg("--target-dir")
            .arg(&target)
            .current_dir(root)
            .output()
            .map_err(|e| format!("cargo: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "the mpi build failed:\n{}",
                String::from_utf8_lossy(&out.stderr)
            ));
        }
        Ok(target.join("release").join("rheoscope"))
    })
    .clone()
}

/// The MPI binary, or None after printing why the test is skipped (a failure under CI).
fn setup() -> Option<PathBuf> {
    match mpi_binary() {
        Ok(b) => Some(b),
        Err(why) if required() => panic!("MPI tests must run here: {why}"),
        Err(why) => {
            eprintln!("skipped: {why}; set RHEOSCOPE_REQUIRE_MPI=1 to make this a failure");
            None
        }
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("mpi")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

/// `mpirun -n P bin args…`, one rayon thread per rank (two cores).
fn mpirun(bin: &Path, ranks: usize, args: &[&str]) -> Output {
    Command::new("mpirun")
        .args(["-n", &ranks.to_string()])
        .arg(bin)
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .expect("mpirun starts")
}

fn plain(args: &[&str]) -> Output {
    Command::new(PLAIN)
        .args(args)
        .output()
        .expect("rheoscope starts")
}

fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: exit {:?}\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The summary without the keys that time the run.
fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    let mut v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    untimed(&mut v);
    v
}

fn untimed(v: &mut serde_json::Value) {
    if let Some(m) = v.as_object_mut() {
        m.retain(|k, _| {
            !["seconds", "mlups", "steps_per_second", "threads"]
                .iter()
                .any(|t| k.contains(t))
        });
        m.values_mut().for_each(untimed);
    }
}

/// Every dataset of two HDF5 files bit for bit, and every attribute (JSON ones without their
/// timings), read by h5py.
fn same_h5(a: &Path, b: &Path, ignore: &[&str]) {
    let script = r#"
import h5py, json, sys, numpy as np
IGNORE = sys.argv[3:]
def clean(v):
    if isinstance(v, dict):
        return {k: clean(x) for k, x in v.items() if not any(t in k for t in ("seconds", "mlups", "steps_per_second", "threads")) and k not in IGNORE}
    if isinstance(v, list):
        return [clean(x) for x in v]
    return v
def items(f):
    out = {}
    def visit(name, o):
        for k, x in o.attrs.items():
            if isinstance(x, bytes): x = x.decode()
            if k.endswith("_json"): x = json.dumps(clean(json.loads(x)), sort_keys=True)
            out[name + "@" + k] = str(x)
        if isinstance(o, h5py.Dataset):
            x = o[()]
            out[name] = x.tobytes() if isinstance(x, np.ndarray) else str(x)
    visit("/", f)
    f.visititems(visit)
    return out
a, b = items(h5py.File(sys.argv[1])), items(h5py.File(sys.argv[2]))
bad = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
if bad: sys.exit("differ: " + ", ".join(bad))
print(len(a), "items equal")
"#;
    let o = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(a)
        .arg(b)
        .args(ignore)
        .output()
        .expect("python3");
    if !o.status.success() && String::from_utf8_lossy(&o.stderr).contains("No module named") {
        assert!(!required(), "h5py is missing under CI: .ci/run installs it");
        eprintln!("note: h5py not found; snapshot datasets not compared");
        return;
    }
    assert!(
        o.status.success(),
        "{} vs {}: {}",
        a.display(),
        b.display(),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The results of a run folder equal those of the reference folder.
fn same_results(reference: &Path, dir: &Path, snapshot: &str, ignore: &[&str]) {
    assert_eq!(
        summary(reference),
        summary(dir),
        "summary of {}",
        dir.display()
    );
    let ts = |d: &Path| std::fs::read_to_string(d.join("timeseries.csv")).expect("timeseries");
    assert!(ts(reference) == ts(dir), "time series of {}", dir.display());
    same_h5(&reference.join(snapshot), &dir.join(snapshot), ignore);
}

/// Runs `args` in one process and under each grid; all must agree.
fn agree(name: &str, args: &[&str], grids: &[&str], snapshot: &str) {
    let Some(bin) = setup() else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let d = scratch(name);
    let reference = d.join("plain");
    let r = reference.to_str().expect("utf-8");
    ok(
        &plain(&[args, &["--out", r, "--quiet"]].concat()),
        "the plain run",
    );
    for g in grids {
        let (px, py) = g.split_once('x').expect("PXxPY");
        let n: usize = px.parse::<usize>().unwrap() * py.parse::<usize>().unwrap();
        let dir = d.join(format!("grid-{g}"));
        let o = mpirun(
            &bin,
            n,
            &[
                args,
                &["--out", dir.to_str().unwrap(), "--quiet", "--ranks-grid", g],
            ]
            .concat(),
        );
        ok(&o, &format!("mpirun -n {n} --ranks-grid {g}"));
        same_results(&reference, &dir, snapshot, &[]);
    }
}

#[test]
fn the_fluid_alone_is_the_same_on_one_to_four_ranks() {
    let args = [
        "run",
        "couette",
        "--set",
        "box.size=[24,12,16]",
        "--steps",
        "300",
    ];
    agree(
        "fluid",
        &args,
        &["1x1", "2x1", "3x1", "2x2"],
        "snapshot-000000300.h5",
    );
}

/// The cell sits at the box's centre, where the 2x1 and 1x2 grids cut it in two and 2x2 in
/// four; 3x1 cuts it off-centre.
#[test]
fn a_cell_cut_by_the_blocks_is_the_same() {
    let args = ["run", "single-cell", "--steps", "400"];
    agree(
        "cell",
        &args,
        &["2x1", "1x2", "2x2", "3x1"],
        "snapshot-000000400.h5",
    );
}

#[test]
fn a_dense_suspension_is_the_same() {
    let args = ["run", "suspension", "--steps", "150", "--force"];
    agree(
        "suspension",
        &args,
        &["2x1", "2x2"],
        "snapshot-000000150.h5",
    );
}

/// Wall-layer cells: anchors, their load and the wall stress with them.
#[test]
fn a_suspension_with_wall_layers_is_the_same() {
    let args = [
        "run",
        "suspension",
        "--set",
        "cells.wall_layer=true",
        "--set",
        "box.size=[30,30,40]",
        "--steps",
        "100",
        "--force",
    ];
    agree("wall-layers", &args, &["1x2"], "snapshot-000000100.h5");
}

/// A snapshot of a run on two ranks, resumed on three and in one process, ends where the
/// uninterrupted run ends.
#[test]
fn a_snapshot_resumes_under_any_rank_count() {
    let Some(bin) = setup() else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let d = scratch("resume");
    let path = |n: &str| d.join(n).to_str().unwrap().to_owned();
    let run = [
        "run",
        "single-cell",
        "--steps",
        "600",
        "--quiet",
        "--set",
        "run.snapshot_every=300",
    ];
    ok(
        &plain(&[&run[..], &["--out", &path("whole")]].concat()),
        "whole",
    );
    let cut = ["--out", &path("two")];
    ok(&mpirun(&bin, 2, &[&run[..], &cut].concat()), "two ranks");
    let snap = d.join("two").join("snapshot-000000300.h5");
    let snap = snap.to_str().unwrap();
    let resume = [
        "run", "--resume", snap, "--steps", "600", "--quiet", "--out",
    ];
    ok(
        &mpirun(&bin, 3, &[&resume[..], &[&path("three")]].concat()),
        "resumed on three",
    );
    ok(
        &plain(&[&resume[..], &[&path("one")]].concat()),
        "resumed in one process",
    );
    for dir in ["two", "three", "one"] {
        // A resumed plan records its `--steps` as a change: its origin says so.
        let ignore: &[&str] = if dir == "two" { &[] } else { &["origin"] };
        same_results(
            &d.join("whole"),
            &d.join(dir),
            "snapshot-000000600.h5",
            ignore,
        );
    }
}

#[test]
fn bad_grids_and_the_workbench_are_refused() {
    let Some(bin) = setup() else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let d = scratch("refused");
    let out = d.to_str().unwrap();
    let refused = |o: Output, words: &str| {
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(words), "expected `{words}` in: {err}");
        // One message, from rank 0.
        assert_eq!(err.matches("error:").count(), 1, "{err}");
    };
    let run = |grid: &str| {
        let o = format!("{out}/{grid}");
        mpirun(
            &bin,
            2,
            &[
                "run",
                "single-cell",
                "--steps",
                "10",
                "--ranks-grid",
                grid,
                "--out",
                &o,
            ],
        )
    };
    refused(run("3x1"), "needs 3 ranks");
    // Two blocks of 5 along y are below the smallest block; 25 does not split in two.
    let o = mpirun(
        &bin,
        2,
        &[
            "run",
            "couette",
            "--set",
            "box.size=[24,10,16]",
            "--ranks-grid",
            "1x2",
            "--out",
            out,
        ],
    );
    refused(o, "smallest block, 6 nodes");
    let o = mpirun(
        &bin,
        2,
        &[
            "run",
            "couette",
            "--set",
            "box.size=[25,16,16]",
            "--ranks-grid",
            "2x1",
            "--out",
            out,
        ],
    );
    refused(o, "do not divide");
    refused(mpirun(&bin, 2, &["tui"]), "not under mpirun");
    refused(
        mpirun(Path::new(PLAIN), 2, &["run", "single-cell"]),
        "built without MPI",
    );
}

/// A rank killed mid-run ends the run on every rank: mpirun names the process it lost by its
/// pid, which the run's first line gives for every rank.
#[test]
fn a_rank_that_dies_stops_every_rank() {
    let Some(bin) = setup() else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let d = scratch("dies");
    let mut child = Command::new("mpirun")
        .args(["-n", "2"])
        .arg(&bin)
        .args(["run", "single-cell", "--steps", "1000000", "--out"])
        .arg(&d)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("mpirun");
    // Rank 1 is the process whose launcher-given rank is 1.
    let start = Instant::now();
    let rank1 = loop {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "rank 1 never appeared"
        );
        std::thread::sleep(Duration::from_millis(500));
        let found = std::fs::read_dir("/proc")
            .expect("/proc")
            .flatten()
            .find_map(|e| {
                let env = std::fs::read(e.path().join("environ")).ok()?;
                let exe = std::fs::read_link(e.path().join("exe")).ok()?;
                let ours = exe == bin && env.split(|&b| b == 0).any(|v| v == b"PMI_RANK=1");
                ours.then(|| e.file_name().to_string_lossy().into_owned())
            });
        if let Some(pid) = found {
            // Let it get into the run.
            std::thread::sleep(Duration::from_secs(2));
            break pid;
        }
    };
    Command::new("kill")
        .args(["-9", &rank1])
        .status()
        .expect("kill");
    let killed = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            assert!(!status.success(), "mpirun succeeded after a rank died");
            break;
        }
        if killed.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("the run hung after rank 1 died");
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    use std::io::Read;
    let (mut out, mut err) = (String::new(), String::new());
    let mut o = child.stdout.take().expect("stdout");
    o.read_to_string(&mut out).expect("read");
    let mut e = child.stderr.take().expect("stderr");
    e.read_to_string(&mut err).expect("read");
    assert!(
        err.contains(&format!("rank 1 pid {rank1}")) && out.contains(&format!("PID {rank1}")),
        "the pid of rank 1 ({rank1}) is not both in the run's first line and in mpirun's message:\n{out}\n{err}"
    );
}
