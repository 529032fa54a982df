//! Nothing lost, nothing started that cannot run: the memory refusal, the exit code of an
//! unusable run folder, the folder's lock, SIGTERM on a headless run, and snapshot checksums.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use rheoscope::io::snapshot;

const BIN: &str = env!("CARGO_BIN_EXE_rheoscope");

/// A fresh scratch folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rheoscope-robust-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> (Option<i32>, String) {
    let out: Output = Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run rheoscope");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (out.status.code(), err)
}

/// A box of 4000³ nodes needs about 19 TB: more than any machine this runs on has.
const HUGE_BOX: &str = "box.size=[4000,4000,4000]";

#[test]
fn memory_is_refused_before_anything_is_allocated() {
    let (code, err) = run(&["check", "couette", "--set", HUGE_BOX]);
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("memory: the run needs 19.461 TB"), "{err}");
    assert!(err.contains("available") && err.contains("f32"), "{err}");
    // Forced past the check, the allocation itself fails as an error, not an abort.
    let d = scratch("memory");
    let out = d.join("run");
    let args = ["run", "couette", "--set", HUGE_BOX, "--force", "--quiet"];
    let (code, err) = run(&[&args[..], &["--out", out.to_str().unwrap()]].concat());
    assert_eq!(code, Some(3), "{err}");
    assert!(
        err.contains("not enough memory for the lattice populations"),
        "{err}"
    );
    assert!(!err.contains("memory allocation of"), "{err}");
    assert!(err.lines().count() <= 3, "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn an_out_that_is_a_file_exits_5() {
    let d = scratch("outfile");
    let f = d.join("taken");
    std::fs::write(&f, "a file").unwrap();
    let (code, err) = run(&[
        "run",
        "couette",
        "--steps",
        "10",
        "--out",
        f.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(5), "{err}");
    assert!(
        err.contains("not a folder") && err.contains("nothing was removed"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&f).unwrap(), "a file");
    let _ = std::fs::remove_dir_all(&d);
}

fn wait_for(what: &str, secs: u64, ok: impl Fn() -> bool) {
    let t0 = Instant::now();
    while !ok() {
        assert!(
            t0.elapsed() < Duration::from_secs(secs),
            "no {what} within {secs} s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A second run on a locked folder is refused naming the owner; SIGTERM then ends the first
/// with 143, its snapshot, results and RESUME.txt, and the lock gone; a stale lock is taken
/// over.
#[test]
fn the_lock_refuses_a_second_run_and_sigterm_saves_the_first() {
    let d = scratch("lock");
    let out = d.join("run");
    let o = out.to_str().unwrap();
    let mut first = Command::new(BIN)
        .args([
            "run",
            "single-cell",
            "--set",
            "run.strain=500",
            "--quiet",
            "--out",
            o,
        ])
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lock = out.join("rheoscope.lock");
    wait_for("lock file", 30, || lock.is_file());
    let (code, err) = run(&["run", "couette", "--steps", "10", "--out", o]);
    assert_eq!(code, Some(5), "{err}");
    assert!(err.contains(&format!("process {}", first.id())), "{err}");
    // Let it step a little, then terminate it.
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(first.id() as i32, libc::SIGTERM) }, 0);
    let status = first.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut first.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(143), "{err}");
    assert!(
        err.contains("SIGTERM") && err.contains("rheoscope run --resume"),
        "{err}"
    );
    assert!(!lock.exists(), "the lock outlived its run");
    let note = std::fs::read_to_string(out.join("RESUME.txt")).unwrap();
    let snap = note
        .split_whitespace()
        .find(|w| w.ends_with(".h5"))
        .expect("RESUME.txt names the snapshot");
    assert!(Path::new(snap).is_file(), "{note}");
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"interrupted\""), "{summary}");
    // A lock left by a process that is gone: pid 2^31 - 2 is above Linux's pid_max (2^22).
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap();
    std::fs::write(&lock, format!("pid 2147483646\nhost {}\n", host.trim())).unwrap();
    let (code, err) = run(&["run", "couette", "--steps", "10", "--out", o]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("stale lock"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

/// `rheoscope run --resume SNAPSHOT --steps 40 --out OUT`.
fn resume_to_40(snapshot: &Path, out: &Path) -> (Option<i32>, String) {
    let (s, o) = (snapshot.to_str().unwrap(), out.to_str().unwrap());
    run(&["run", "--resume", s, "--steps", "40", "--out", o])
}

/// Where `values` start in `bytes`: their little-endian image (the dataset is contiguous).
fn offset_of(bytes: &[u8], values: &[f64]) -> usize {
    let pattern: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    bytes
        .windows(pattern.len())
        .position(|w| w == pattern.as_slice())
        .expect("the dataset's bytes are in the file")
}

/// One flipped byte in the populations, and one in the positions, of a real snapshot: each is
/// refused (exit 2) naming the dataset and the file. The intact file resumes.
#[test]
fn a_damaged_snapshot_is_refused_naming_the_dataset() {
    let d = scratch("crc");
    let out = d.join("run");
    let (code, err) = run(&[
        "run",
        "single-cell",
        "--set",
        "box.size=[12,10,12]",
        "--set",
        "cells.radius=3",
        "--set",
        "cells.mesh_frequency=2",
        "--steps",
        "30",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    let snap = out.join("snapshot-000000030.h5");
    let (w, _) = snapshot::read(&snap).unwrap();
    let bytes = std::fs::read(&snap).unwrap();
    let pops = w.fluid.as_ref().unwrap().populations();
    let x = w.cells.as_ref().unwrap().x.concat();
    for (name, values) in [("fluid/populations", &pops), ("cells/positions", &x)] {
        let at = offset_of(&bytes, &values[..4]) + 8 * (values.len() / 2);
        let mut bad = bytes.clone();
        bad[at] ^= 0x10;
        let file = d.join(format!("damaged-{}.h5", name.replace('/', "-")));
        std::fs::write(&file, bad).unwrap();
        let (code, err) = resume_to_40(&file, &d.join("resumed"));
        assert_eq!(code, Some(2), "{name}: {err}");
        assert!(err.contains(name) && err.contains("checksum"), "{err}");
        assert!(err.contains(file.to_str().unwrap()), "{err}");
    }
    let (code, err) = resume_to_40(&snap, &d.join("ok"));
    assert_eq!(code, Some(0), "{err}");
    assert!(!err.contains("checksum"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

/// A snapshot of format version 2 (written before checksums, kept as a fixture) resumes with
/// a warning.
#[test]
fn an_old_snapshot_without_checksums_resumes_with_a_warning() {
    let old = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/snapshots/couette-v2.h5"
    );
    let d = scratch("v2");
    let out = d.join("run");
    let (code, err) = resume_to_40(Path::new(old), &out);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("without checksums"), "{err}");
    assert!(out.join("snapshot-000000040.h5").is_file());
    let _ = std::fs::remove_dir_all(&d);
}
