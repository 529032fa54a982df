//! Files and results through the binary: snapshots that resume bit for bit, clear errors for
//! bad snapshots, atomic writes, and our HDF5/XDMF files as independent readers see them
//! (the mesh series itself: tests/xdmf.rs).
//!
//! Every run here is a small single-cell or Couette box (a fraction of a second each).

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Stdio;

use assert_cmd::Command;
use rheoscope::io::hdf5::Reader;
use rheoscope::io::snapshot;

fn rheoscope() -> Command {
    Command::cargo_bin("rheoscope").expect("binary built")
}

/// A fresh, empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rheoscope-io-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    fs::create_dir_all(&d).unwrap();
    d
}

/// The small single-cell scene: 16×12×16 box, r = 3, 180 facets; samples every 50 steps and
/// a periodic snapshot every 100.
const SMALL: &[&str] = &[
    "--set",
    "box.size=[16,12,16]",
    "--set",
    "cells.radius=3",
    "--set",
    "cells.mesh_frequency=3",
    "--set",
    "run.sample_every=50",
    "--set",
    "run.snapshot_every=100",
];

fn run_ok(args: &[&str]) -> String {
    let out = rheoscope().args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(0), "{args:?}: stderr was\n{stderr}");
    stderr
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// summary.json without the wall-clock figures and the thread count (they vary run to run).
fn summary_numbers(dir: &Path) -> serde_json::Map<String, serde_json::Value> {
    let text = fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(!text.contains("NaN") && !text.contains("inf"), "{text}");
    let mut m: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&text).unwrap();
    for k in ["wall_seconds", "steps_per_second", "mlups", "threads"] {
        m.remove(k);
    }
    m
}

fn assert_same_state(a: &Path, b: &Path) {
    let (wa, oa) = snapshot::read(a).unwrap();
    let (wb, ob) = snapshot::read(b).unwrap();
    assert_eq!(wa.step, wb.step);
    assert_eq!(wa.strain.to_bits(), wb.strain.to_bits());
    let (pa, pb) = (
        wa.fluid.as_ref().unwrap().populations(),
        wb.fluid.as_ref().unwrap().populations(),
    );
    assert_eq!(pa.len(), pb.len());
    let differ = pa
        .iter()
        .zip(&pb)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count();
    assert_eq!(
        differ, 0,
        "{differ} populations differ between {a:?} and {b:?}"
    );
    let (ca, cb) = (wa.cells.as_ref().unwrap(), wb.cells.as_ref().unwrap());
    let bits = |v: &[[f64; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&ca.x), bits(&cb.x), "vertex positions differ");
    assert_eq!(
        serde_json::to_string(&oa).unwrap(),
        serde_json::to_string(&ob).unwrap(),
        "observer states differ"
    );
}

/// Resume is exact: 300 steps straight equal 130 steps (off the sampling grid, so the closing
/// sample must not leak into the averages) + snapshot + resume to 300, and equal resuming from
/// the periodic snapshot the straight run wrote at step 100: identical populations (bitwise),
/// vertex positions, observer state, summary numbers and time series. This is the contract of
/// docs/interface.md (`--steps` totals from the start, bit for bit).
#[test]
fn resume_is_bit_for_bit() {
    let d = scratch("resume");
    let (full, half, res, res100) = (
        d.join("full"),
        d.join("half"),
        d.join("res"),
        d.join("res100"),
    );
    let with = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = vec!["run".into(), "single-cell".into(), "--quiet".into()];
        v.extend(SMALL.iter().map(|s| s.to_string()));
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let args = with(&["--steps", "300", "--out", path(&full)]);
    run_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        full.join("snapshot-000000100.h5").is_file(),
        "periodic snapshot"
    );
    assert!(
        full.join("snapshot-000000200.h5").is_file(),
        "periodic snapshot"
    );
    let args = with(&["--steps", "130", "--out", path(&half)]);
    run_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let snap130 = half.join("snapshot-000000130.h5");
    run_ok(&[
        "run",
        "--quiet",
        "--resume",
        path(&snap130),
        "--steps",
        "300",
        "--out",
        path(&res),
    ]);
    run_ok(&[
        "run",
        "--quiet",
        "--resume",
        path(&full.join("snapshot-000000100.h5")),
        "--steps",
        "300",
        "--out",
        path(&res100),
    ]);
    let end = "snapshot-000000300.h5";
    for other in [&res, &res100] {
        assert_same_state(&full.join(end), &other.join(end));
        assert_eq!(summary_numbers(&full), summary_numbers(other));
        assert_eq!(
            fs::read_to_string(full.join("timeseries.csv")).unwrap(),
            fs::read_to_string(other.join("timeseries.csv")).unwrap()
        );
    }
    let _ = fs::remove_dir_all(&d);
}

/// A preset given with --resume is ignored with a warning; --set applies as a live change
/// (validated: an unknown key or a geometry change is bad input, exit 2).
#[test]
fn resume_with_preset_and_set() {
    let d = scratch("resume-set");
    let mut args = vec!["run", "single-cell", "--quiet", "--steps", "50"];
    args.extend_from_slice(SMALL);
    let out = d.join("a");
    args.extend(["--out", path(&out)]);
    run_ok(&args);
    let snap = out.join("snapshot-000000050.h5");
    let b = d.join("b");
    let err = run_ok(&[
        "run",
        "couette",
        "--resume",
        path(&snap),
        "--steps",
        "60",
        "--set",
        "flow.ca=0.06",
        "--out",
        path(&b),
    ]);
    assert!(err.contains("preset `couette` ignored"), "{err}");
    assert!(err.contains("applied: flow.ca = 0.06"), "{err}");
    let (w, _) = snapshot::read(&b.join("snapshot-000000060.h5")).unwrap();
    assert_eq!(w.step, 60);
    assert_eq!(w.plan.name, "single-cell");
    for (set, needle) in [
        ("flow.nope=1", "flow.nope"),
        ("cells.radius=2.5", "cannot change during a run"),
    ] {
        let o = rheoscope()
            .args(["run", "--resume", path(&snap), "--set", set, "--out"])
            .arg(d.join("c"))
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {e}");
        assert!(e.contains(needle), "{set}: {e}");
    }
    // A snapshot past the requested end is bad input too.
    let o = rheoscope()
        .args(["run", "--resume", path(&snap), "--steps", "10", "--out"])
        .arg(d.join("c"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let _ = fs::remove_dir_all(&d);
}

/// Unreadable snapshots (garbage bytes, a truncated file, a missing file, an HDF5 file that is
/// not a snapshot, a folder) end with exit code 2 and one clear line naming the file: never a
/// panic.
#[test]
fn bad_snapshots_exit_2() {
    let d = scratch("bad");
    let mut args = vec!["run", "couette", "--quiet", "--steps", "20"];
    args.extend(["--set", "box.size=[4,4,8]", "--out", path(&d)]);
    run_ok(&args);
    let good = fs::read(d.join("snapshot-000000020.h5")).unwrap();
    let garbage = d.join("garbage.h5");
    fs::write(
        &garbage,
        b"this is not an HDF5 file at all, just some bytes",
    )
    .unwrap();
    let truncated = d.join("truncated.h5");
    fs::write(&truncated, &good[..good.len() / 2]).unwrap();
    let cut_header = d.join("cut-header.h5");
    fs::write(&cut_header, &good[..64]).unwrap();
    let cases: Vec<(PathBuf, &str)> = vec![
        (garbage, "not an HDF5 file"),
        (truncated, ""),
        (cut_header, ""),
        (d.join("missing.h5"), "no such file"),
        (d.join("run.h5"), "not a snapshot"),
        (d.join("fluid.h5"), "not a rheoscope snapshot"),
        (d.clone(), "folder"),
    ];
    for (p, needle) in cases {
        let o = rheoscope()
            .args(["run", "--resume"])
            .arg(&p)
            .arg("--out")
            .arg(d.join("never"))
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{}: {e}", p.display());
        assert!(
            e.starts_with(&format!("error: cannot read snapshot {}", p.display())),
            "{}: {e}",
            p.display()
        );
        assert!(e.contains(needle), "{}: {e}", p.display());
        assert!(!e.contains("panicked"), "{e}");
        assert!(e.lines().count() <= 3, "{e}");
    }
    let _ = fs::remove_dir_all(&d);
}

/// Writes are atomic (temporary file in the same folder, fsync, rename): after a run and after
/// rewriting a snapshot in place, no temporary file is left, and the rewritten snapshot reads.
#[test]
fn atomic_writes_leave_no_temporary_files() {
    let d = scratch("atomic");
    let mut args = vec!["run", "single-cell", "--quiet", "--steps", "40"];
    args.extend_from_slice(SMALL);
    args.extend(["--out", path(&d)]);
    run_ok(&args);
    let snap = d.join("snapshot-000000040.h5");
    let (w, o) = snapshot::read(&snap).unwrap();
    assert_eq!(snapshot::write(&d, &w, &o).unwrap(), snap);
    snapshot::read(&snap).unwrap();
    let names: Vec<String> = fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        names.iter().all(|n| !n.contains(".tmp")),
        "temporary files left: {names:?}"
    );
    for f in [
        "summary.json",
        "timeseries.csv",
        "run.h5",
        "cells.xdmf",
        "cells.h5",
        "fluid.xdmf",
        "fluid.h5",
        "timeseries.png",
        "timeseries.svg",
        "profiles.png",
        "profiles.svg",
    ] {
        assert!(names.iter().any(|n| n == f), "{f} missing in {names:?}");
    }
    let _ = fs::remove_dir_all(&d);
}

/// Ctrl-C (SIGINT) ends a run with exit code 130 and leaves a snapshot and the results so far.
#[test]
fn interrupt_writes_snapshot_and_results() {
    let d = scratch("sigint");
    let child = std::process::Command::new(assert_cmd::cargo::cargo_bin("rheoscope"))
        .args(["run", "couette", "--quiet", "--steps", "100000000"])
        .args(["--set", "box.size=[4,4,8]", "--out"])
        .arg(&d)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(700));
    let k = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let snaps: Vec<PathBuf> = fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().contains("snapshot-"))
        .collect();
    assert_eq!(snaps.len(), 1, "{snaps:?}");
    let (w, _) = snapshot::read(&snaps[0]).unwrap();
    assert!(w.step > 0);
    let s = summary_numbers(&d);
    assert_eq!(s["stop_reason"], "interrupted");
    assert_eq!(s["steps"], w.step);
    let _ = fs::remove_dir_all(&d);
}

/// Runs `script` with python3 + h5py, the independent reader. Without h5py the check is
/// skipped with a note, unless `CI` is set (CI installs h5py, so there it must run).
fn python_h5py(script: &str, args: &[&Path]) {
    let have = std::process::Command::new("python3")
        .args(["-c", "import h5py"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !have {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but `import h5py` fails: .ci/run should have installed it"
        );
        eprintln!("note: python3 with h5py not found; skipping the independent-reader check");
        return;
    }
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "h5py check failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// run.h5, a snapshot, cells.h5 and fluid.h5 read back with h5py: dataset names, shapes, string
/// attributes as `str` (variable-length strings) and a few values against summary.json and
/// the physics (mass ≈ 1 per node, Couette profile, time-series length).
#[test]
fn h5py_reads_our_files() {
    let d = scratch("h5py");
    let mut args = vec!["run", "single-cell", "--quiet", "--steps", "120"];
    args.extend_from_slice(SMALL);
    args.extend(["--out", path(&d)]);
    run_ok(&args);
    let script = r#"
import sys, json, h5py, numpy as np
d = sys.argv[1]
summary = json.load(open(d + "/summary.json"))
with h5py.File(d + "/run.h5", "r") as f:
    a = f.attrs
    assert a["format"] == "rheoscope-run", a["format"]
    assert isinstance(a["preset_toml"], str) and "[cells]" in a["preset_toml"]
    plan = json.loads(a["plan_json"])
    assert plan["box_size"] == [16, 12, 16], plan["box_size"]
    assert list(a["box"]) == [16, 12, 16]
    assert int(a["steps"]) == 120 == summary["steps"]
    ts = f["timeseries"]
    ns = ts["step"].shape[0]
    assert list(ts["step"][:]) == [0, 50, 100, 120], ts["step"][:]
    for c in ["strain", "omega_over_shear", "order_q", "theta_deg", "d_a", "wall_stress"]:
        assert ts[c].shape == (ns,), (c, ts[c].shape)
    assert np.isnan(ts["omega_over_shear"][0])
    assert abs(f["summary"].attrs["wall_stress"] - summary["wall_stress"]) == 0
    p = f["profiles"]
    for c in ["z", "ux", "stress_xz", "ux_nominal"]:
        assert p[c].shape == (16,), (c, p[c].shape)
    assert p["z"][0] == 0.5 and p["ux"][0] < 0 < p["ux"][15]
with h5py.File(d + "/snapshot-000000120.h5", "r") as f:
    assert f.attrs["format"] == "rheoscope-snapshot" and int(f.attrs["format_version"]) == 3
    assert int(f.attrs["step"]) == 120
    pop = f["fluid/populations"]
    assert pop.shape == (16, 12, 16, 19) and pop.dtype == np.float64, pop.shape
    # The checksum is zlib's CRC-32 of the values' little-endian bytes in C order.
    import zlib
    for name in ["fluid/populations", "cells/positions", "cells/reference/triangles"]:
        ds = f[name]
        crc = zlib.crc32(ds[:].astype(ds.dtype.newbyteorder("<")).tobytes())
        assert int(ds.attrs["crc32"]) == crc, (name, ds.attrs["crc32"], crc)
    rho = pop[:].sum(axis=3)
    assert abs(rho.mean() - 1.0) < 1e-6, rho.mean()
    x = f["cells/positions"]
    nv = int(f["cells"].attrs["n_vertices"])
    assert x.shape == (nv, 3) and f["cells/reference/triangles"].shape[1] == 3
    assert f["cells/reference/labels"].shape == (nv,)
    c = x[:].mean(axis=0)
    assert np.all(np.abs(c - [8, 6, 8]) < 1.0), c
    o = f["observer"]
    cols = list(o.attrs["columns"])
    assert "order_q" in cols
    assert o["values"].shape == (int(o.attrs["n_samples"]), len(cols))
    json.loads(o.attrs["state_json"])
with h5py.File(d + "/fluid.h5", "r") as f:
    assert f["velocity"].shape == (16, 12, 16, 3)
    assert f["density"].shape == (16, 12, 16)
with h5py.File(d + "/cells.h5", "r") as f:
    assert f["triangles"].shape[1] == 3 and f["position"].shape[1] == 3
    assert int(f.attrs["step"]) == 120 and f["cell"].shape == (f["position"].shape[0],)
print("ok")
"#;
    python_h5py(script, &[&d]);
    let _ = fs::remove_dir_all(&d);
}

/// A minimal XML well-formedness check: balanced tags, quoted attributes, declarations and
/// comments skipped. Returns every (Dimensions, text) of the DataItems.
fn xml_data_items(xml: &str) -> Vec<(String, String)> {
    let mut stack: Vec<String> = Vec::new();
    let mut items = Vec::new();
    let mut rest = xml;
    let mut text_since = String::new();
    let mut dims: Option<String> = None;
    while let Some(lt) = rest.find('<') {
        text_since.push_str(&rest[..lt]);
        rest = &rest[lt..];
        if rest.starts_with("<?") {
            rest = &rest[rest.find("?>").expect("unclosed <?") + 2..];
            continue;
        }
        if rest.starts_with("<!--") {
            let end = rest.find("-->").expect("unclosed comment");
            assert!(!rest[4..end].contains("--"), "-- inside a comment");
            rest = &rest[end + 3..];
            continue;
        }
        let gt = rest.find('>').expect("unclosed tag");
        let tag = &rest[1..gt];
        rest = &rest[gt + 1..];
        if let Some(name) = tag.strip_prefix('/') {
            let open = stack.pop().expect("closing tag without an opening one");
            assert_eq!(open, name.trim(), "mismatched tags");
            if open == "DataItem" {
                items.push((
                    dims.take().unwrap_or_default(),
                    text_since.trim().to_string(),
                ));
            }
            text_since.clear();
            continue;
        }
        let self_closing = tag.ends_with('/');
        let body = tag.trim_end_matches('/');
        let mut parts = body.splitn(2, char::is_whitespace);
        let name = parts.next().unwrap().to_string();
        assert!(
            !name.is_empty()
                && name
                    .chars()
                    .all(|c| c.is_alphanumeric() || c == ':' || c == '_'),
            "bad tag name {name:?}"
        );
        // Attributes: name="value" pairs.
        let mut a = parts.next().unwrap_or("").trim();
        while !a.is_empty() {
            let eq = a.find('=').expect("attribute without =");
            let key = a[..eq].trim();
            let v = &a[eq + 1..];
            assert!(v.starts_with('"'), "unquoted attribute {key}");
            let close = v[1..].find('"').expect("unterminated attribute") + 1;
            if name == "DataItem" && key == "Dimensions" {
                dims = Some(v[1..close].to_string());
            }
            a = v[close + 1..].trim();
        }
        if !self_closing {
            stack.push(name);
        }
        text_since.clear();
    }
    assert!(stack.is_empty(), "unclosed tags {stack:?}");
    items
}

/// cells.xdmf (a one-frame series without a mesh cadence) and fluid.xdmf are well-formed XML
/// whose HDF data items name datasets that exist in their HDF5 files with the declared
/// dimensions (for a cell scene and a fluid-only one, which has no cells.xdmf).
#[test]
fn xdmf_is_well_formed_and_names_existing_datasets() {
    let d = scratch("xdmf");
    let cell = d.join("cell");
    let mut args = vec!["run", "single-cell", "--quiet", "--steps", "20"];
    args.extend_from_slice(SMALL);
    args.extend(["--out", path(&cell)]);
    run_ok(&args);
    let fluid = d.join("fluid");
    run_ok(&[
        "run",
        "couette",
        "--quiet",
        "--steps",
        "20",
        "--set",
        "box.size=[4,5,6]",
        "--out",
        path(&fluid),
    ]);
    // (folder, index, its data file, data items, of which inline XML)
    for (dir, index, data, expect_items, inline) in [
        (&cell, "cells.xdmf", "cells.h5", 6, 0),
        (&cell, "fluid.xdmf", "fluid.h5", 4, 2),
        (&fluid, "fluid.xdmf", "fluid.h5", 4, 2),
    ] {
        let xml = fs::read_to_string(dir.join(index)).unwrap();
        let items = xml_data_items(&xml);
        assert_eq!(items.len(), expect_items, "{xml}");
        let h5 = Reader::open(&dir.join(data)).unwrap();
        let mut hdf = 0;
        for (dims, text) in items {
            let Some(ds) = text.strip_prefix(&format!("{data}:")) else {
                continue;
            };
            hdf += 1;
            let want: Vec<u64> = dims
                .split_whitespace()
                .map(|n| n.parse().unwrap())
                .collect();
            let shape = if ds.ends_with("triangles") || ds.ends_with("/cell") {
                h5.i32s(ds).unwrap().shape
            } else {
                h5.f64s(ds).unwrap().shape
            };
            assert_eq!(shape, want, "{ds}");
        }
        assert_eq!(hdf, expect_items - inline, "{xml}");
    }
    let xml = fs::read_to_string(cell.join("cells.xdmf")).unwrap();
    assert!(xml.contains(r#"CollectionType="Temporal""#), "{xml}");
    assert_eq!(xml.matches("<Time ").count(), 1, "one frame: {xml}");
    let xml = fs::read_to_string(fluid.join("fluid.xdmf")).unwrap();
    assert!(xml.contains(r#"Dimensions="6 5 4""#), "{xml}");
    assert!(
        !fluid.join("cells.xdmf").exists(),
        "a fluid-only scene has no meshes"
    );
    let _ = fs::remove_dir_all(&d);
}

/// A suspension with wall layers resumes bit for bit too: the snapshot carries the wall-layer
/// anchors (which move with the walls, so re-deriving them from the placement would be wrong)
/// and resuming never re-runs the packer. 160 steps straight equal 70 + resume to 160.
#[test]
fn wall_layer_suspension_resumes_bit_for_bit() {
    let d = scratch("resume-wall");
    let (full, half, res) = (d.join("full"), d.join("half"), d.join("res"));
    let base: Vec<&str> = vec![
        "run",
        "suspension",
        "--quiet",
        "--set",
        "box.size=[16,16,20]",
        "--set",
        "cells.radius=3",
        "--set",
        "cells.mesh_frequency=3",
        "--set",
        "cells.hematocrit=0.2",
        "--set",
        "cells.wall_layer=true",
        "--set",
        "run.sample_every=20",
        "--set",
        "run.warmup_strain=0.05",
    ];
    let with = |extra: &[&str]| -> Vec<String> {
        base.iter().chain(extra).map(|s| s.to_string()).collect()
    };
    for (steps, out) in [("160", &full), ("70", &half)] {
        let args = with(&["--steps", steps, "--out", path(out)]);
        run_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    }
    let stderr = run_ok(&[
        "run",
        "--quiet",
        "--resume",
        path(&half.join("snapshot-000000070.h5")),
        "--steps",
        "160",
        "--out",
        path(&res),
    ]);
    assert!(
        !stderr.contains("placement:"),
        "resume re-ran the packer:\n{stderr}"
    );
    let end = "snapshot-000000160.h5";
    assert_same_state(&full.join(end), &res.join(end));
    let (wa, _) = snapshot::read(&full.join(end)).unwrap();
    let (wb, _) = snapshot::read(&res.join(end)).unwrap();
    let (ca, cb) = (wa.cells.as_ref().unwrap(), wb.cells.as_ref().unwrap());
    assert!(ca.wall_cells > 0 && ca.anchors.len() == ca.wall_cells * ca.nv());
    let bits = |v: &[[f64; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&ca.anchors), bits(&cb.anchors), "anchors differ");
    // The packer's own wall-clock time is the one figure a resumed run cannot reproduce.
    let strip = |dir: &Path| {
        let mut m = summary_numbers(dir);
        if let Some(p) = m.get_mut("placement").and_then(|p| p.as_object_mut()) {
            p.remove("seconds");
        }
        m
    };
    assert_eq!(strip(&full), strip(&res));
    assert_eq!(
        fs::read_to_string(full.join("timeseries.csv")).unwrap(),
        fs::read_to_string(res.join("timeseries.csv")).unwrap()
    );
    // The suspension results in run.h5 as an independent reader sees them: the histograms
    // are densities (they integrate to 1) and the layer profiles span the box.
    let script = r#"
import sys, json, h5py, numpy as np
d = sys.argv[1]
summary = json.load(open(d + "/summary.json"))
with h5py.File(d + "/run.h5", "r") as f:
    h = f["histograms"]
    w = h.attrs["theta_bin_deg"]
    assert h["theta_deg"].shape == h["p_theta"].shape == h["p_theta_rigid"].shape
    assert abs(np.sum(h["p_theta"][()]) * w - 1) < 1e-12
    assert abs(np.sum(h["p_theta_rigid"][()]) * w - 1) < 1e-9
    assert abs(np.sum(h["p_d_a"][()]) * h.attrs["taylor_bin"] - 1) < 1e-12
    l = f["layers"]
    assert l["z"].shape == l["ht"].shape == l["ux"].shape == (20,)
    assert l.attrs["eta_rel"] == summary["eta_rel"]
    assert f["bands/z"].shape == f["bands/sigma_route2"].shape
"#;
    python_h5py(script, &[&full]);
    let _ = fs::remove_dir_all(&d);
}

/// A run stopped by a health check writes the last good state, and that snapshot is the one a
/// run to that step writes, dataset by dataset and bit for bit: positions, the velocities and
/// forces of that step (not of the broken one), the wall-layer anchors (which move with the
/// walls: left at the failed step, they sat 110 spacings off), the fluid's populations and
/// force field, and only the samples up to that step (a resumed run takes the later ones
/// again). `single-cell` with wall layers at U = 0.2 blows up at step 1550 here; the state
/// kept in memory is the one of step 1000.
#[test]
fn health_stop_snapshot_is_the_state_of_its_step() {
    let d = scratch("health-stop");
    let (bad, good) = (d.join("bad"), d.join("good"));
    let base = [
        "run",
        "single-cell",
        "--quiet",
        "--force",
        "--set",
        "flow.wall_speed=0.2",
        "--set",
        "cells.wall_layer=true",
        "--set",
        "run.steps=3000",
    ];
    let out = rheoscope()
        .args(base)
        .args(["--out", path(&bad)])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(4), "a health-check stop:\n{stderr}");
    let i = stderr
        .find("last good state (step ")
        .expect("names the good state")
        + 22;
    let step: u64 = stderr[i..]
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|s| s.parse().ok())
        .expect("a step");
    assert!(step >= 1000, "the good state is past the start:\n{stderr}");
    let steps = step.to_string();
    run_ok(
        &base
            .iter()
            .copied()
            .chain(["--steps", &steps, "--out", path(&good)])
            .collect::<Vec<_>>(),
    );
    let name = format!("snapshot-{step:09}.h5");
    let (a, b) = (
        Reader::open(&bad.join(&name)).unwrap(),
        Reader::open(&good.join(&name)).unwrap(),
    );
    for ds in [
        "fluid/populations",
        "fluid/force",
        "cells/positions",
        "cells/velocities",
        "cells/forces",
        "cells/energy",
        "cells/anchors",
        "observer/strain",
        "observer/values",
    ] {
        let bits = |r: &Reader| -> Vec<u64> {
            r.f64s(ds)
                .unwrap()
                .values
                .iter()
                .map(|v| v.to_bits())
                .collect()
        };
        assert!(
            bits(&a) == bits(&b),
            "{ds} differs from a run to step {step}"
        );
    }
    assert_eq!(
        a.u64s("observer/step").unwrap().values,
        b.u64s("observer/step").unwrap().values
    );
    assert_eq!(
        a.attr_u64("fluid", "steps_done").unwrap(),
        b.attr_u64("fluid", "steps_done").unwrap()
    );
    // The exports keep what led up to the failure.
    let rows = |p: &Path| {
        fs::read_to_string(p.join("timeseries.csv"))
            .unwrap()
            .lines()
            .count()
    };
    assert!(
        rows(&bad) > rows(&good),
        "the failed run's samples after step {step} are kept"
    );
    let _ = fs::remove_dir_all(&d);
}
