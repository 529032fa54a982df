//! A seeded fuzzer of the inputs: mutated built-in presets (keys dropped, renamed,
//! duplicated, values of the wrong type, extreme numbers, NaN and infinities, huge arrays,
//! garbage bytes), mutated `--set` values, and random bytes and truncations of a real small
//! snapshot. The bulk runs in-process (preset parsing, validation, `Check`, snapshot reading)
//! under `catch_unwind`; a few hundred `check` runs of the binary check the exit codes and the
//! length of the messages. Never a panic, an abort or a hang; only documented exit codes.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rheoscope::check::Check;
use rheoscope::io::snapshot;
use rheoscope::observe::Observer;
use rheoscope::preset::{Override, Plan, Source, BUILTIN};
use rheoscope::scene::World;
use toml::{Table, Value};

/// xorshift64*: small, seeded, the same sequence on every machine.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn pick<'a, T>(&mut self, v: &'a [T]) -> &'a T {
        &v[self.below(v.len())]
    }
}

/// Values that break assumptions: wrong types, extremes, non-finite numbers, huge arrays.
fn odd_value(r: &mut Rng) -> Value {
    let floats = [
        0.0,
        -0.0,
        -1.0,
        0.5,
        1e-300,
        1e300,
        -1e300,
        f64::MAX,
        f64::MIN_POSITIVE,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    let ints = [0, 1, -1, 2, 3, 1 << 20, 1 << 40, i64::MAX, i64::MIN, 4000];
    match r.below(9) {
        0 => Value::Float(*r.pick(&floats)),
        1 => Value::Integer(*r.pick(&ints)),
        2 => Value::String(["", "x", "phi9", "1 parsec", "nan", "😀"][r.below(6)].into()),
        3 => Value::Boolean(r.below(2) == 1),
        4 => Value::Array(vec![]),
        5 => {
            // Huge arrays: box sizes, forces, orientations of up to 100 000 entries.
            let n = [3, 4, 1000, 100_000][r.below(4)];
            let v = if r.below(2) == 0 {
                Value::Integer(*r.pick(&ints))
            } else {
                Value::Float(*r.pick(&floats))
            };
            Value::Array(vec![v; n])
        }
        6 => Value::Array((0..3).map(|_| Value::Integer(*r.pick(&ints))).collect()),
        7 => Value::Table(Table::new()),
        _ => Value::Array((0..3).map(|_| Value::Float(*r.pick(&floats))).collect()),
    }
}

/// Every (table, key) of a preset.
fn keys(t: &Table) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for (tk, tv) in t {
        match tv {
            Value::Table(inner) => {
                out.extend(inner.keys().map(|k| (tk.clone(), k.clone())));
            }
            _ => out.push((String::new(), tk.clone())),
        }
    }
    out
}

fn table_of<'a>(t: &'a mut Table, name: &str) -> &'a mut Table {
    if name.is_empty() || !matches!(t.get(name), Some(Value::Table(_))) {
        return t;
    }
    match t.get_mut(name) {
        Some(Value::Table(inner)) => inner,
        _ => unreachable!("checked above"),
    }
}

/// One mutation of a preset's text.
fn mutate_preset(text: &str, r: &mut Rng) -> String {
    let mut t: Table = text.parse().expect("built-in presets parse");
    let ks = keys(&t);
    match r.below(7) {
        0 if !ks.is_empty() => {
            let (tab, k) = r.pick(&ks).clone();
            table_of(&mut t, &tab).remove(&k);
        }
        1 if !ks.is_empty() => {
            let (tab, k) = r.pick(&ks).clone();
            let tb = table_of(&mut t, &tab);
            if let Some(v) = tb.remove(&k) {
                let renamed = match r.below(3) {
                    0 => format!("{k}x"),
                    1 => k.chars().rev().collect(),
                    _ => k.to_uppercase(),
                };
                tb.insert(renamed, v);
            }
        }
        2 => {
            // A duplicated line is a TOML error (duplicate key or table).
            let lines: Vec<&str> = text.lines().collect();
            let i = r.below(lines.len());
            let mut out: Vec<&str> = lines.clone();
            out.insert(i, lines[i]);
            return out.join("\n");
        }
        3 => {
            // Garbage bytes at a random place.
            let mut b = text.as_bytes().to_vec();
            let at = r.below(b.len() + 1);
            let junk: Vec<u8> = (0..1 + r.below(16)).map(|_| r.next() as u8).collect();
            b.splice(at..at, junk);
            return String::from_utf8_lossy(&b).into_owned();
        }
        4 => {
            // A truncation.
            let mut b = text.as_bytes().to_vec();
            b.truncate(r.below(b.len() + 1));
            return String::from_utf8_lossy(&b).into_owned();
        }
        _ if !ks.is_empty() => {
            let (tab, k) = r.pick(&ks).clone();
            let v = odd_value(r);
            table_of(&mut t, &tab).insert(k, v);
        }
        _ => {}
    }
    toml::to_string(&t).unwrap_or_default()
}

/// Every key the presets use, for `--set` mutations.
fn all_keys() -> Vec<String> {
    let mut out: Vec<String> = BUILTIN
        .iter()
        .flat_map(|(_, text)| keys(&text.parse::<Table>().unwrap()))
        .map(|(t, k)| format!("{t}.{k}"))
        .collect();
    out.sort();
    out.dedup();
    out
}

/// One mutated `--set` argument.
fn mutate_set(keys: &[String], r: &mut Rng) -> String {
    let k = r.pick(keys).clone();
    let v = match r.below(4) {
        0 => toml::to_string(&Table::from_iter([("v".to_string(), odd_value(r))]))
            .unwrap_or_default()
            .trim_start_matches("v = ")
            .trim()
            .to_string(),
        1 => [
            "", "[", "]]", "\"", "{", "1e999", "0x10", "--", "nan", "-inf",
        ][r.below(10)]
        .into(),
        2 => (0..r.below(12))
            .map(|_| (32 + r.below(95)) as u8 as char)
            .collect(),
        _ => format!("{}", r.next() as i64),
    };
    match r.below(6) {
        0 => format!("{k}{v}"),
        1 => format!("{}={v}", k.replace('.', "")),
        _ => format!("{k}={v}"),
    }
}

/// Longest any in-process case may take: the slowest valid mutations (a check of the paper's
/// 917 cells) take about 50 ms here; 10 s means a hang or a runaway loop.
const CASE_LIMIT: Duration = Duration::from_secs(10);

thread_local! {
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Installs a panic hook that is silent while [`case`] runs on the thread (the cases'
/// panics are findings, reported by the test's assertion); elsewhere it is the default.
fn install_quiet_hook() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(|q| q.get()) {
                default(info);
            }
        }));
    });
}

/// Runs one case and reports a panic or an overlong run as a finding.
fn case(what: &str, findings: &mut Vec<String>, f: impl FnOnce()) {
    if let Some(trace) = std::env::var_os("FUZZ_TRACE") {
        // Debugging an abort: the case that was running is the file's last content.
        let _ = std::fs::write(trace, what);
    }
    let t0 = Instant::now();
    QUIET.with(|q| q.set(true));
    let res = catch_unwind(AssertUnwindSafe(f));
    QUIET.with(|q| q.set(false));
    if let Err(p) = res {
        let msg = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        findings.push(format!("panic: {what}: {msg}"));
    }
    if t0.elapsed() > CASE_LIMIT {
        findings.push(format!("took {:?}: {what}", t0.elapsed()));
    }
}

/// A plan the fuzzer may check: `Check::of` of every valid mutation (it estimates memory and
/// fits cells, it allocates nothing large).
fn load_and_check(src: &Source, ov: &[Override]) {
    if let Ok(plan) = Plan::from_source(src, ov) {
        let c = Check::of(&plan);
        let _ = c.failures();
    }
}

fn source(name: &str, text: String) -> Source {
    Source {
        origin: format!("fuzz:{name}"),
        name: name.to_string(),
        text,
    }
}

/// 4000 preset mutations, 2000 `--set` mutations, 1500 damaged snapshots: all in-process.
#[test]
fn fuzz_presets_sets_and_snapshots_in_process() {
    let t0 = Instant::now();
    let mut r = Rng(0x5eed_0001);
    let mut findings = Vec::new();
    install_quiet_hook();
    for i in 0..4000 {
        let (name, text) = BUILTIN[i % BUILTIN.len()];
        let mut m = mutate_preset(text, &mut r);
        if r.below(4) == 0 && m.parse::<Table>().is_ok() {
            m = mutate_preset(&m, &mut r);
        }
        let src = source(name, m.clone());
        case(&format!("preset {name}:\n{m}"), &mut findings, || {
            load_and_check(&src, &[])
        });
    }
    let ks = all_keys();
    for i in 0..2000 {
        let (name, text) = BUILTIN[i % BUILTIN.len()];
        let set = mutate_set(&ks, &mut r);
        let src = source(name, text.to_string());
        case(&format!("{name} --set {set}"), &mut findings, || {
            if let Ok(o) = Override::parse(&set) {
                load_and_check(&src, &[o]);
            }
        });
    }
    let (good, dir) = small_snapshot();
    for i in 0..1500 {
        let mut b = good.clone();
        match r.below(4) {
            0 => b.truncate(r.below(b.len())),
            1 => {
                for _ in 0..1 + r.below(8) {
                    let at = r.below(b.len());
                    b[at] ^= 1 << r.below(8);
                }
            }
            2 => {
                let at = r.below(b.len());
                let end = (at + 1 + r.below(64)).min(b.len());
                for x in &mut b[at..end] {
                    *x = r.next() as u8;
                }
            }
            _ => b = (0..r.below(4096)).map(|_| r.next() as u8).collect(),
        }
        let p = dir.join(format!("case-{}.h5", i % 8));
        std::fs::write(&p, &b).unwrap();
        case(&format!("snapshot case {i}"), &mut findings, || {
            let _ = snapshot::read(&p);
        });
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!("fuzzed 7500 cases in {:.1} s", t0.elapsed().as_secs_f64());
    assert!(
        findings.is_empty(),
        "{} findings, the first: {}",
        findings.len(),
        findings[..findings.len().min(3)].join("\n---\n")
    );
}

/// The bytes of a real snapshot of a small cell scene, and a scratch folder.
fn small_snapshot() -> (Vec<u8>, PathBuf) {
    let dir = std::env::temp_dir().join(format!("rheoscope-fuzz-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let ov: Vec<Override> = [
        "box.size=[8,6,8]",
        "cells.radius=2",
        "cells.mesh_frequency=1",
        "run.sample_every=2",
    ]
    .iter()
    .map(|s| Override::parse(s).unwrap())
    .collect();
    let plan = Plan::load("single-cell", &ov).unwrap();
    let mut w = World::new(&plan).unwrap();
    let mut o = Observer::for_world(&w);
    o.sample(&w);
    for _ in 0..5 {
        w.step();
        o.after_step(&w);
    }
    let p = snapshot::write(&dir, &w, &o).unwrap();
    (std::fs::read(p).unwrap(), dir)
}

/// Runs the binary with a time limit; returns (exit code, stderr).
fn run_limited(args: &[&str], limit: Duration) -> (Option<i32>, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rheoscope"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run rheoscope");
    // Read stderr as it comes: a full pipe would block the child.
    let mut pipe = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut err = String::new();
        let _ = std::io::Read::read_to_string(&mut pipe, &mut err);
        err
    });
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return (status.code(), reader.join().unwrap_or_default());
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return (None, format!("hung for {limit:?}"));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Most lines of an error: one line per problem (a preset issue or a failed criterion) and
/// the refusal's closing line. One extreme value (a radius of 1e300) fails the mesh edge and
/// the fit of width, height and haematocrit at once; two mutations may add as many again.
const MAX_ERROR_LINES: usize = 9;

/// 240 `check` runs of mutated presets and `--set`s: exit 0, 2 or 3 only, within 30 s (a
/// check takes under a second; 30 s is a hang), with a short message on failure.
#[test]
fn fuzz_check_exit_codes_and_messages() {
    let mut r = Rng(0x5eed_0002);
    let dir = std::env::temp_dir().join(format!("rheoscope-fuzzbin-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let ks = all_keys();
    let mut bad = Vec::new();
    for i in 0..240 {
        let (name, text) = BUILTIN[i % BUILTIN.len()];
        let file = dir.join(format!("p{}.toml", i % 4));
        let args: Vec<String> = if i % 2 == 0 {
            std::fs::write(&file, mutate_preset(text, &mut r)).unwrap();
            vec!["check".into(), file.display().to_string()]
        } else {
            let set = mutate_set(&ks, &mut r);
            vec!["check".into(), name.into(), "--set".into(), set]
        };
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, err) = run_limited(&a, Duration::from_secs(30));
        let lines = err
            .lines()
            .filter(|l| l.starts_with("error") || !l.starts_with("warning"))
            .count();
        let ok = match code {
            Some(0) => true,
            Some(2) | Some(3) => err.starts_with("error: ") && lines <= MAX_ERROR_LINES,
            _ => false,
        };
        if !ok {
            let shown = if i % 2 == 0 {
                std::fs::read_to_string(&file).unwrap_or_default()
            } else {
                String::new()
            };
            bad.push(format!("{a:?} -> {code:?}, {lines} lines:\n{err}\n{shown}"));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let report = std::env::temp_dir().join("rheoscope-fuzz-bad.txt");
    let _ = std::fs::write(report, bad.join("\n=====\n"));
    assert!(
        bad.is_empty(),
        "{} bad runs, the first:\n{}",
        bad.len(),
        bad[0]
    );
}
