//! Studies on a cluster, against a real Slurm: a one-node cluster (munged, slurmctld, slurmd, a
//! generated slurm.conf in a temporary folder) runs `study single-cell --tiny` from the
//! generated scripts, and the collected table must equal the same study run in one process,
//! every column but the timings; an array element sent SIGUSR1 mid-run is requeued and still
//! gives that table. Where Slurm cannot be installed or started the cluster tests are skipped
//! with the reason, unless `CI` or `RHEOSCOPE_REQUIRE_SLURM=1` is set: then they fail.
//!
//! Without Slurm: a malformed, edited or stale plan is refused (exit 2), a partial collect exits
//! 6 and marks its table, and `--jobs 2` gives the one-process table.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_rheoscope");

/// One cluster at a time: the tests share the node's name.
static CLUSTER: Mutex<()> = Mutex::new(());

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rheoscope-slurm-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    fs::create_dir_all(&d).unwrap();
    d
}

fn rheoscope(args: &[&str], conf: Option<&Path>) -> Output {
    let mut c = Command::new(BIN);
    c.args(args);
    if let Some(conf) = conf {
        c.env("SLURM_CONF", conf);
    }
    c.output().expect("run rheoscope")
}

fn text(o: &Output) -> String {
    format!(
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `single_cell.csv` without the wall-clock column.
fn table(dir: &Path) -> Vec<Vec<String>> {
    let csv = fs::read_to_string(dir.join("single_cell.csv"))
        .unwrap_or_else(|e| panic!("{}/single_cell.csv: {e}", dir.display()));
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let wall = head.iter().position(|h| *h == "wall_seconds").unwrap();
    csv.lines()
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| *i != wall)
                .map(|(_, s)| s.to_string())
                .collect()
        })
        .collect()
}

/// The tiny study run in one process (once per test binary).
fn reference() -> &'static Vec<Vec<String>> {
    static REF: OnceLock<Vec<Vec<String>>> = OnceLock::new();
    REF.get_or_init(|| {
        let d = scratch("local");
        let o = rheoscope(
            &[
                "study",
                "single-cell",
                "--tiny",
                "--out",
                d.to_str().unwrap(),
            ],
            None,
        );
        assert!(o.status.success(), "{}", text(&o));
        table(&d)
    })
}

fn required() -> bool {
    std::env::var_os("CI").is_some()
        || std::env::var("RHEOSCOPE_REQUIRE_SLURM").is_ok_and(|v| v == "1")
}

fn have(prog: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {prog}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn sh(cmd: &str) -> Result<String, String> {
    let o = Command::new("sh")
        .args(["-c", cmd])
        .output()
        .map_err(|e| format!("{cmd}: {e}"))?;
    if o.status.success() {
        Ok(String::from_utf8_lossy(&o.stdout).trim().to_string())
    } else {
        Err(format!("{cmd}: {}", text(&o)))
    }
}

/// A one-node cluster in a temporary folder; dropping it stops its daemons.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn start() -> Result<Cluster, String> {
        if !have("slurmctld") || !have("munged") {
            if sh("id -u")? != "0" {
                return Err(
                    "slurm-wlm and munge are not installed, and installing them needs root".into(),
                );
            }
            eprintln!("installing slurm-wlm and munge with apt-get…");
            sh("DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null 2>&1 || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null)")?;
        }
        let dir = scratch("cluster");
        let d = dir.display().to_string();
        let host = sh("hostname -s")?;
        let port = 20000 + (std::process::id() % 2000) * 2;
        for sub in ["state", "spool", "log"] {
            fs::create_dir_all(dir.join(sub)).map_err(|e| e.to_string())?;
        }
        let conf = dir.join("slurm.conf");
        fs::write(
            &conf,
            format!(
                "ClusterName=rheotest\nSlurmctldHost={host}\nSlurmctldPort={port}\nSlurmdPort={}\n\
                 SlurmUser=root\nSlurmdUser=root\nAuthType=auth/munge\nAuthInfo=socket={d}/munge.sock\n\
                 CredType=cred/munge\nStateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\n\
                 SlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
                 SlurmctldLogFile={d}/log/slurmctld.log\nSlurmdLogFile={d}/log/slurmd.log\n\
                 ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nJobAcctGatherType=jobacct_gather/none\n\
                 AccountingStorageType=accounting_storage/none\nJobCompType=jobcomp/none\nMpiDefault=none\n\
                 SelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\nSchedulerType=sched/backfill\n\
                 ReturnToService=2\nJobRequeue=1\nKillWait=30\nMinJobAge=600\n\
                 NodeName={host} CPUs=2 RealMemory=20000 State=UNKNOWN\n\
                 PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
                port + 1
            ),
        )
        .map_err(|e| e.to_string())?;
        let c = Cluster { dir, conf };
        sh(&format!("dd if=/dev/urandom of={d}/munge.key bs=1024 count=1 2>/dev/null && chmod 400 {d}/munge.key"))?;
        sh(&format!(
            "munged --force --socket={d}/munge.sock --key-file={d}/munge.key --pid-file={d}/munged.pid --log-file={d}/log/munged.log --seed-file={d}/munge.seed"
        ))?;
        let env = format!("SLURM_CONF={}", c.conf.display());
        sh(&format!("{env} slurmctld -i"))?;
        sh(&format!("{env} slurmd"))?;
        let t = Instant::now();
        loop {
            let state = c.run("sinfo -h -o %T").unwrap_or_default();
            if state == "idle" {
                return Ok(c);
            }
            if t.elapsed() > Duration::from_secs(40) {
                let log = fs::read_to_string(c.dir.join("log/slurmd.log")).unwrap_or_default();
                let tail: Vec<&str> = log.lines().rev().take(8).collect();
                return Err(format!(
                    "the node did not become idle (sinfo: `{state}`); slurmd log: {tail:?}"
                ));
            }
            std::thread::sleep(Duration::from_millis(300));
        }
    }

    /// A shell command with this cluster's configuration.
    fn run(&self, cmd: &str) -> Result<String, String> {
        sh(&format!("SLURM_CONF={} {cmd}", self.conf.display()))
    }

    /// Waits until no job is left in the queue.
    fn drain(&self, limit: Duration) {
        let t = Instant::now();
        while !self.run("squeue -h -o %i").unwrap_or_default().is_empty() {
            assert!(
                t.elapsed() < limit,
                "jobs still queued after {limit:?}: {:?}",
                self.run("squeue -o '%i %j %T %r'")
            );
            std::thread::sleep(Duration::from_millis(300));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for daemon in ["slurmd", "slurmctld", "munged"] {
            let pidfile = self.dir.join(format!("{daemon}.pid"));
            if let Ok(pid) = fs::read_to_string(&pidfile) {
                let pid = pid.trim();
                let _ = sh(&format!(
                    "kill {pid} 2>/dev/null; for i in $(seq 50); do kill -0 {pid} 2>/dev/null || exit 0; sleep 0.1; done; kill -9 {pid} 2>/dev/null"
                ));
            }
        }
    }
}

/// The cluster, or None (after printing why) where the tests may skip.
fn cluster() -> Option<Cluster> {
    match Cluster::start() {
        Ok(c) => Some(c),
        Err(why) if required() => panic!("Slurm could not be started: {why}"),
        Err(why) => {
            eprintln!("skipped: Slurm could not be started here ({why}); set RHEOSCOPE_REQUIRE_SLURM=1 to make this a failure");
            None
        }
    }
}

/// Plans the tiny study into `d` with `extra` flags and submits it: the output and the array
/// job id it printed.
fn submit(c: &Cluster, d: &Path, extra: &[&str]) -> (Output, String) {
    let mut args = vec!["study", "single-cell", "--tiny", "--slurm", "--submit"];
    args.extend(extra);
    args.extend(["--out", d.to_str().unwrap()]);
    let o = rheoscope(&args, Some(&c.conf));
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let job = out
        .lines()
        .find_map(|l| l.strip_prefix("submitted array job "))
        .map(|j| j.split(';').next().unwrap_or(j).trim().to_string())
        .unwrap_or_else(|| panic!("no job id: {}", text(&o)));
    (o, job)
}

/// The tiny study through the generated scripts: three array elements (two at once), the
/// collect job after them, the table equal to the one-process table but for the timings;
/// `--collect` again says complete (exit 0).
#[test]
fn array_study_collects_the_one_process_table() {
    let _one = CLUSTER.lock().unwrap_or_else(|p| p.into_inner());
    let Some(c) = cluster() else { return };
    let expected = reference();
    let d = scratch("array");
    let ds = d.to_str().unwrap();
    let (o, job) = submit(&c, &d, &["--max-running", "2"]);
    let printed = String::from_utf8_lossy(&o.stdout);
    assert!(printed.contains("sbatch --parsable"), "{printed}");
    assert!(printed.contains(" in total"), "{printed}");
    let script = fs::read_to_string(d.join("study.sbatch")).unwrap();
    for line in [
        "#SBATCH --array=0-2%2",
        "#SBATCH --requeue",
        "#SBATCH --signal=B:USR1@180",
    ] {
        assert!(script.contains(line), "{line} not in\n{script}");
    }
    // sacct-friendly names: each element renames itself after its run.
    let t = Instant::now();
    let mut names = String::new();
    while t.elapsed() < Duration::from_secs(60) && !names.contains("rheoscope-single-cell-ca") {
        names = c
            .run(&format!("squeue -h -j {job} -o %j"))
            .unwrap_or_default();
        std::thread::sleep(Duration::from_millis(200));
    }
    c.drain(Duration::from_secs(300));
    assert!(
        names.contains("rheoscope-single-cell-ca"),
        "job names: {names}"
    );
    let logs: Vec<_> = fs::read_dir(d.join("logs")).unwrap().flatten().collect();
    assert!(
        logs.len() >= 4,
        "a log per task and the collect job's: {logs:?}"
    );
    assert!(!d.join("PARTIAL.txt").exists());
    assert_eq!(&table(&d), expected);
    let again = rheoscope(&["study", "single-cell", "--collect", "--out", ds], None);
    assert_eq!(again.status.code(), Some(0), "{}", text(&again));
}

/// One element holds the three runs; SIGUSR1 to its batch shell mid-run makes rheoscope write a
/// snapshot and exit 138, the script requeues the element, and the requeued element resumes
/// that run from its snapshot: the collected table still equals the one-process table.
#[test]
fn sigusr1_requeues_and_the_element_resumes_to_the_same_table() {
    let _one = CLUSTER.lock().unwrap_or_else(|p| p.into_inner());
    let Some(c) = cluster() else { return };
    let expected = reference();
    let d = scratch("requeue");
    let (_, job) = submit(&c, &d, &["--runs-per-task", "3"]);
    let plan: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(d.join("plan.json")).unwrap()).unwrap();
    let first = plan["tasks"][0][0].as_u64().unwrap() as usize;
    let folder = d.join(plan["runs"][first]["folder"].as_str().unwrap());
    // Mid-run: the run holds its lock and steps (its 2667 steps take seconds).
    let t = Instant::now();
    while !folder.join("rheoscope.lock").exists() {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "the first run never started"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(500));
    c.run(&format!("scancel -s USR1 -b {job}_0")).unwrap();
    // Slurm holds a requeued job for a while; release it at once.
    let t = Instant::now();
    loop {
        let state = c
            .run(&format!("squeue -h -j {job}_0 -o %T"))
            .unwrap_or_default();
        let log = fs::read_to_string(d.join("logs/task-0.log")).unwrap_or_default();
        if state == "PENDING" && log.contains("requeueing") {
            c.run(&format!("scontrol update JobId={job}_0 StartTime=now"))
                .unwrap();
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "not requeued (state `{state}`), log:\n{log}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    c.drain(Duration::from_secs(300));
    let log = fs::read_to_string(d.join("logs/task-0.log")).unwrap();
    assert!(log.contains("restart 1"), "{log}");
    assert!(
        log.contains("resuming"),
        "the run did not resume from a snapshot:\n{log}"
    );
    assert_eq!(&table(&d), expected, "log:\n{log}");
    // The interrupted run's summary equals the one-process run's, bit for bit.
    let name = plan["runs"][first]["folder"].as_str().unwrap();
    let local = std::env::temp_dir().join(format!("rheoscope-slurm-{}-local", std::process::id()));
    assert_eq!(numbers(&folder), numbers(&local.join(name)));
}

/// A run folder's summary.json without the wall-clock figures and the thread count.
fn numbers(dir: &Path) -> serde_json::Map<String, serde_json::Value> {
    let text = fs::read_to_string(dir.join("summary.json")).unwrap();
    let mut m: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&text).unwrap();
    for k in ["wall_seconds", "steps_per_second", "mlups", "threads"] {
        m.remove(k);
    }
    m
}

fn plan_tiny(d: &Path) {
    let o = rheoscope(
        &[
            "study",
            "single-cell",
            "--tiny",
            "--slurm",
            "--out",
            d.to_str().unwrap(),
        ],
        None,
    );
    assert!(o.status.success(), "{}", text(&o));
}

/// A malformed plan, one edited by hand, one of another results version, a task index out of
/// range and `--task` for another study are refused with exit 2 and a message.
#[test]
fn malformed_edited_or_stale_plan_is_refused() {
    let d = scratch("bad-plan");
    let ds = d.to_str().unwrap();
    plan_tiny(&d);
    let good = fs::read_to_string(d.join("plan.json")).unwrap();
    let refused = |what: &str, needle: &str, args: &[&str]| {
        let o = rheoscope(args, None);
        assert_eq!(o.status.code(), Some(2), "{what}: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{what}: `{needle}` not in {err}");
    };
    let task = ["study", "single-cell", "--task", "0", "--out", ds];
    let coll = ["study", "single-cell", "--collect", "--out", ds];
    refused(
        "out of range",
        "task 9 is not in the plan",
        &["study", "single-cell", "--task", "9", "--out", ds],
    );
    refused(
        "another study",
        "not `paper`",
        &["study", "paper", "--task", "0", "--out", ds],
    );
    fs::write(d.join("plan.json"), &good[..good.len() / 2]).unwrap();
    refused("truncated", "is not a study plan", &task);
    refused("truncated, collect", "is not a study plan", &coll);
    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    v["runs"][0]["overrides"][0][1] = serde_json::json!("0.07");
    fs::write(d.join("plan.json"), v.to_string()).unwrap();
    refused("edited", "changed after it was made", &task);
    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    v["results_version"] = serde_json::json!(0);
    fs::write(d.join("plan.json"), v.to_string()).unwrap();
    refused("stale", "a stale plan", &task);
    fs::remove_file(d.join("plan.json")).unwrap();
    refused("missing", "make the plan first", &coll);
}

/// One task of three run by hand, then `--collect`: exit 6, the other two runs listed as not
/// started, the table marked partial with the one finished row.
#[test]
fn partial_collect_exits_6_and_marks_the_table() {
    let d = scratch("partial");
    let ds = d.to_str().unwrap();
    plan_tiny(&d);
    let o = rheoscope(&["study", "single-cell", "--task", "0", "--out", ds], None);
    assert!(o.status.success(), "{}", text(&o));
    let o = rheoscope(&["study", "single-cell", "--collect", "--out", ds], None);
    assert_eq!(o.status.code(), Some(6), "{}", text(&o));
    let partial = fs::read_to_string(d.join("PARTIAL.txt")).unwrap();
    assert_eq!(partial.matches(": not started").count(), 2, "{partial}");
    let md = fs::read_to_string(d.join("single_cell.md")).unwrap();
    assert!(md.starts_with("**Partial: 1 of 3 runs"), "{md}");
    assert_eq!(table(&d).len(), 2, "the header and one row");
}

/// `--jobs 2` runs two runs at once with a core each: the same table as one process;
/// error-vs-time refuses `--jobs` (its timings must mean something).
#[test]
fn two_jobs_give_the_one_process_table() {
    let expected = reference();
    let d = scratch("jobs");
    let o = rheoscope(
        &[
            "study",
            "single-cell",
            "--tiny",
            "--jobs",
            "2",
            "--out",
            d.to_str().unwrap(),
        ],
        None,
    );
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(&table(&d), expected);
    let e = scratch("evt");
    let o = rheoscope(
        &[
            "study",
            "error-vs-time",
            "--quick",
            "--jobs",
            "2",
            "--out",
            e.to_str().unwrap(),
        ],
        None,
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("drop --jobs"));
}
