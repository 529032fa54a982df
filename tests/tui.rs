//! The workbench (TUI): whole-buffer renders at several sizes against stored fixtures, key
//! handling into actions and commands, colour modes, and one real session in tmux.
//!
//! Fixtures live in `tests/fixtures/tui/*.txt`; `UPDATE_TUI_FIXTURES=1 cargo test --release
//! --test tui` rewrites them from the current output (review the diff by eye).

use std::path::{Path, PathBuf};
use std::process::Command as Proc;
use std::time::{Duration, Instant};

use ratatui::backend::TestBackend;
use ratatui::buffer::Buffer;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::style::Color;
use ratatui::Terminal;

use rheoscope::observe::sweep::SweepPoint;
use rheoscope::observe::Sample;
use rheoscope::preset::SweepParam;
use rheoscope::runner::{Command, Event, Frame, ParamsView, ProfileView, SliceView};
use rheoscope::ui::app::{App, ColorMode, Effect, Param, Quit, RunState};
use rheoscope::ui::keys::{action_of, Action, KEYMAP};
use rheoscope::ui::view;

/// The columns of a cell scene's observer (single-cell).
fn columns() -> Vec<String> {
    ["wall_stress", "mass_drift"]
        .iter()
        .chain(rheoscope::observe::cells::COLUMNS)
        .map(|s| s.to_string())
        .collect()
}

fn params(shear_rate: f64) -> ParamsView {
    ParamsView {
        shear_rate,
        ca: Some(0.05 * shear_rate / 1.5e-3),
        ca_eff: Some(0.052 * shear_rate / 1.5e-3),
        kappa_s: Some(0.02),
        kappa_b: Some(8e-4),
        reduced_bending: Some(2.5e-3),
        hematocrit: Some(0.0106),
        tau: 1.0,
        wall_mach: 0.0312 * shear_rate / 1.5e-3,
        kernel: "phi2".into(),
        sample_every: 50,
        shear_rate_unit: Some(1.0e5),
        kappa_s_unit: Some(2.5e-4),
    }
}

/// A biconcave-looking cross-section at an angle: a closed polygon of 48 segments.
fn outline(angle: f64) -> Vec<[[f64; 2]; 2]> {
    let n = 48;
    let pt = |k: usize| {
        let t = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
        let x = 4.0 * t.cos();
        let s = t.sin();
        // Thin in the middle, thick at the rims.
        let z = 1.4 * s * (0.35 + 0.65 * t.cos().powi(2));
        let (c, si) = (angle.cos(), angle.sin());
        [x * c - z * si, x * si + z * c]
    };
    (0..n).map(|k| [pt(k), pt(k + 1)]).collect()
}

fn frame(step: u64, strain: f64, shear_rate: f64) -> Frame {
    Frame {
        step,
        strain,
        cell: 0,
        n_cells: 1,
        outline: outline(0.35),
        params: params(shear_rate),
        sweep: None,
        ..Default::default()
    }
}

/// A deterministic session: 120 samples over strain 0–18, a change applied at strain 9.
fn filled(color: ColorMode) -> App {
    let mut app = App::new(
        "single-cell",
        Path::new("output/single-cell-TEST"),
        columns(),
        13334,
        Some(frame(0, 0.0, 1.5e-3)),
        color,
    );
    let cols = columns();
    let idx = |n: &str| cols.iter().position(|c| c == n).unwrap();
    for k in 0..=120u64 {
        let strain = 0.15 * k as f64;
        let mut values = vec![0.0; cols.len()];
        let ph = strain * 0.9;
        values[idx("omega_over_shear")] = if k == 0 {
            f64::NAN
        } else {
            0.5 + 0.45 * ph.cos()
        };
        values[idx("order_q")] = 0.93 + 0.06 * (2.0 * ph).cos();
        values[idx("d_a")] = 0.05 + 0.05 * (2.0 * ph).sin();
        values[idx("theta_deg")] = 45.0 * ((ph * 0.5).sin());
        app.on_event(Event::Sample(Sample {
            step: k * 50,
            strain,
            values,
        }));
        if k == 60 {
            app.on_event(Event::Applied("flow.shear_rate = 0.001875".into()));
        }
    }
    app.on_event(Event::Progress {
        step: 6000,
        total: 13334,
        strain: 18.0,
        steps_per_second: 2135.0,
        mlups: 19.7,
    });
    app.on_event(Event::Frame(Box::new(frame(6000, 18.0, 1.875e-3))));
    app.on_event(Event::Rejected(
        "wall_mach = 0.61 is outside the stable range (limit U ≤ 0.3)".into(),
    ));
    app
}

fn render(app: &App, w: u16, h: u16) -> Buffer {
    let mut t = Terminal::new(TestBackend::new(w, h)).expect("test terminal");
    t.draw(|f| view::render(app, f.area(), f.buffer_mut()))
        .expect("draw");
    t.backend().buffer().clone()
}

fn text(buf: &Buffer) -> String {
    let a = buf.area;
    let mut s = String::new();
    for y in 0..a.height {
        for x in 0..a.width {
            s.push_str(buf[(x, y)].symbol());
        }
        s.push('\n');
    }
    s
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/tui")
        .join(format!("{name}.txt"))
}

/// Compares a render with its stored buffer (or rewrites it with UPDATE_TUI_FIXTURES=1).
fn check(name: &str, buf: &Buffer) {
    let got = text(buf);
    let path = fixture(name);
    if std::env::var_os("UPDATE_TUI_FIXTURES").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &got).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|_| {
        panic!(
            "no fixture {}: run with UPDATE_TUI_FIXTURES=1 and review it",
            path.display()
        )
    });
    if got != want {
        let diff: Vec<String> = got
            .lines()
            .zip(want.lines())
            .enumerate()
            .filter(|(_, (g, w))| g != w)
            .map(|(i, (g, w))| format!("line {i}:\n  got  {g}\n  want {w}"))
            .collect();
        panic!(
            "{name} differs from {} (UPDATE_TUI_FIXTURES=1 rewrites it):\n{}\n--- got ---\n{got}",
            path.display(),
            diff.join("\n")
        );
    }
}

#[test]
fn screen_80x24_matches_fixture() {
    let app = filled(ColorMode::Basic);
    let buf = render(&app, 80, 24);
    check("main_80x24", &buf);
    let t = text(&buf);
    // Everything the screen promises is there at the smallest size.
    for want in [
        "single-cell",
        "running",
        "step 6000/13334",
        "γ̇t 18.00",
        "2135 steps/s",
        "19.7 MLUPS",
        "shear rate",
        "Ca*",
        "κ_S",
        "κ_B/κ_S r²",
        "haematocrit",
        "τ",
        "wall Mach",
        "kernel",
        "sample every",
        "188 1/s",
        "µN/m",
        "ω̄/γ̇",
        "Q_>",
        "top wall",
        "bottom wall",
        "rejected: wall_mach",
    ] {
        assert!(t.contains(want), "80×24 lacks {want:?}:\n{t}");
    }
    assert!(t.chars().any(|c| ('\u{2801}'..='\u{28ff}').contains(&c)));
}

#[test]
fn screen_120x40_matches_fixture() {
    let app = filled(ColorMode::Basic);
    let buf = render(&app, 120, 40);
    check("main_120x40", &buf);
    let t = text(&buf);
    for want in ["D_a", "θ̄", "? help", "rheoscope"] {
        assert!(t.contains(want), "120×40 lacks {want:?}:\n{t}");
    }
}

#[test]
fn help_overlay_matches_fixture_and_lists_every_key() {
    let mut app = filled(ColorMode::Basic);
    app.update(Action::ToggleHelp);
    let buf = render(&app, 80, 24);
    check("help_80x24", &buf);
    let t = text(&buf);
    for b in KEYMAP {
        assert!(t.contains(b.label), "help lacks {}", b.label);
    }
    app.update(Action::CloseHelp);
    assert!(!app.help);
}

#[test]
fn paused_and_waiting_screens_render() {
    let mut app = filled(ColorMode::Basic);
    app.update(Action::TogglePause);
    let t = text(&render(&app, 80, 24));
    assert!(t.contains("paused"));
    // Before any sample or frame: no panic, a waiting note.
    let empty = App::new(
        "single-cell",
        Path::new("out"),
        columns(),
        10,
        None,
        ColorMode::Basic,
    );
    for (w, h) in [(80, 24), (120, 40), (200, 60), (40, 12)] {
        let t = text(&render(&empty, w, h));
        assert!(t.contains("waiting"), "{w}×{h}:\n{t}");
    }
}

#[test]
fn no_color_has_no_colours_and_basic_uses_only_the_16_named() {
    let app = filled(ColorMode::NoColor);
    for (w, h) in [(80, 24), (120, 40)] {
        let buf = render(&app, w, h);
        for c in buf.content() {
            assert_eq!(c.fg, Color::Reset, "colour {:?} at {:?}", c.fg, c.symbol());
            assert_eq!(c.bg, Color::Reset, "colour {:?} at {:?}", c.bg, c.symbol());
        }
        // Same text as in colour.
        assert_eq!(text(&buf), text(&render(&filled(ColorMode::Basic), w, h)));
    }
    let basic = render(&filled(ColorMode::Basic), 120, 40);
    let named = |c: Color| !matches!(c, Color::Indexed(_) | Color::Rgb(..));
    assert!(basic.content().iter().all(|c| named(c.fg) && named(c.bg)));
    assert!(basic.content().iter().any(|c| c.fg != Color::Reset));

    // NO_COLOR (set, non-empty) selects the mode; this is the only test touching it.
    std::env::set_var("NO_COLOR", "1");
    assert_eq!(ColorMode::from_env(), ColorMode::NoColor);
    std::env::set_var("NO_COLOR", "");
    std::env::set_var("TERM", "xterm-256color");
    assert_eq!(ColorMode::from_env(), ColorMode::Basic);
    std::env::remove_var("NO_COLOR");
}

fn key(code: KeyCode, m: KeyModifiers) -> KeyEvent {
    KeyEvent::new(code, m)
}

#[test]
fn keys_map_to_actions() {
    let n = KeyModifiers::NONE;
    let cases = [
        (key(KeyCode::Char(' '), n), Some(Action::TogglePause)),
        (key(KeyCode::Up, n), Some(Action::SelectPrev)),
        (key(KeyCode::Down, n), Some(Action::SelectNext)),
        (key(KeyCode::Right, n), Some(Action::Increase)),
        (key(KeyCode::Left, n), Some(Action::Decrease)),
        (
            key(KeyCode::Right, KeyModifiers::SHIFT),
            Some(Action::IncreaseFine),
        ),
        (
            key(KeyCode::Left, KeyModifiers::SHIFT),
            Some(Action::DecreaseFine),
        ),
        (key(KeyCode::Char('b'), n), Some(Action::ToggleLock)),
        (key(KeyCode::Char('s'), n), Some(Action::Snapshot)),
        (key(KeyCode::Char('e'), n), Some(Action::Export)),
        (key(KeyCode::Char('c'), n), Some(Action::NextCell)),
        (key(KeyCode::Char('r'), n), Some(Action::Restart)),
        (key(KeyCode::Char('?'), n), Some(Action::ToggleHelp)),
        (
            key(KeyCode::Char('?'), KeyModifiers::SHIFT),
            Some(Action::ToggleHelp),
        ),
        (key(KeyCode::Esc, n), Some(Action::CloseHelp)),
        (key(KeyCode::Char('q'), n), Some(Action::Quit)),
        (
            key(KeyCode::Char('c'), KeyModifiers::CONTROL),
            Some(Action::Interrupt),
        ),
        (key(KeyCode::Char('p'), n), Some(Action::TogglePhase)),
        (key(KeyCode::Char('w'), n), Some(Action::SweepUp)),
        (
            key(KeyCode::Char('W'), KeyModifiers::SHIFT),
            Some(Action::SweepDown),
        ),
        (key(KeyCode::Char('+'), n), Some(Action::MorePoints)),
        (key(KeyCode::Char('='), n), Some(Action::MorePoints)),
        (key(KeyCode::Char('-'), n), Some(Action::FewerPoints)),
        (key(KeyCode::Char('x'), n), Some(Action::StopSweep)),
        (key(KeyCode::Char('o'), n), Some(Action::OpenPicker)),
        (key(KeyCode::Char('v'), n), Some(Action::ToggleSlice)),
        (key(KeyCode::Char('['), n), Some(Action::SliceDown)),
        (key(KeyCode::Char(']'), n), Some(Action::SliceUp)),
        (key(KeyCode::Char('y'), n), Some(Action::SliceToCell)),
        (key(KeyCode::Char('z'), n), None),
        (key(KeyCode::Right, KeyModifiers::CONTROL), None),
    ];
    for (k, want) in cases {
        assert_eq!(action_of(k), want, "{k:?}");
    }
}

fn sets(effects: &[Effect]) -> Vec<(String, String)> {
    effects
        .iter()
        .flat_map(|e| match e {
            Effect::Send(Command::Set(v)) => v
                .iter()
                .map(|o| (o.key.clone(), o.value.to_string()))
                .collect(),
            _ => vec![],
        })
        .collect()
}

fn fresh() -> App {
    App::new(
        "single-cell",
        Path::new("out"),
        columns(),
        100,
        Some(frame(0, 0.0, 1.6e-3)),
        ColorMode::Basic,
    )
}

#[test]
fn actions_make_commands_and_values_show_only_once_applied() {
    let mut app = fresh();
    assert!(matches!(
        app.update(Action::TogglePause)[..],
        [Effect::Send(Command::Pause)]
    ));
    assert_eq!(app.state, RunState::Paused);
    assert!(matches!(
        app.update(Action::TogglePause)[..],
        [Effect::Send(Command::Resume)]
    ));

    // Shear rate: ×1.25, then a second press builds on the value in flight.
    assert_eq!(app.selected_param(), Param::ShearRate);
    let e = app.update(Action::Increase);
    assert_eq!(sets(&e), vec![("flow.shear_rate".into(), "0.002".into())]);
    let e = app.update(Action::IncreaseFine);
    assert_eq!(sets(&e), vec![("flow.shear_rate".into(), "0.0021".into())]);
    // Not shown until applied (the view reads the frame's parameters).
    assert_eq!(app.params().unwrap().shear_rate, 1.6e-3);
    assert!(text(&render(&app, 80, 24)).contains("1.60e-3"));
    app.on_event(Event::Applied("flow.shear_rate = 0.002".into()));
    app.on_event(Event::Applied("flow.shear_rate = 0.0021".into()));
    assert_eq!(app.change_points.len(), 2);
    app.on_event(Event::Frame(Box::new(frame(10, 0.1, 2.1e-3))));
    assert!(text(&render(&app, 80, 24)).contains("2.10e-3"));

    // κ_S keeps the shear rate and, locked, carries κ_B along.
    app.update(Action::SelectNext);
    assert_eq!(app.selected_param(), Param::KappaS);
    let e = app.update(Action::Decrease);
    assert_eq!(
        sets(&e),
        vec![
            ("cells.kappa_s".into(), "0.016".into()),
            ("flow.shear_rate".into(), "0.0021".into()),
            ("cells.kappa_b".into(), "0.00064".into()),
        ]
    );
    app.on_event(Event::Rejected("ca = 9 is too large".into()));
    assert!(app
        .message
        .as_ref()
        .unwrap()
        .text
        .contains("ca = 9 is too large"));
    assert!(text(&render(&app, 80, 24)).contains("rejected: ca = 9"));
    // Unlocked: κ_S alone (with the shear rate).
    app.update(Action::ToggleLock);
    assert!(!app.lock_bending);
    let e = app.update(Action::Increase);
    assert_eq!(
        sets(&e),
        vec![
            ("cells.kappa_s".into(), "0.025".into()),
            ("flow.shear_rate".into(), "0.0021".into()),
        ]
    );
    app.on_event(Event::Applied("cells.kappa_s = 0.025".into()));

    // κ_B and the sample interval.
    app.update(Action::SelectNext);
    assert_eq!(
        sets(&app.update(Action::Increase)),
        vec![("cells.kappa_b".into(), "0.001".into())]
    );
    app.update(Action::SelectNext);
    assert_eq!(app.selected_param(), Param::SampleEvery);
    assert_eq!(
        sets(&app.update(Action::Increase)),
        vec![("run.sample_every".into(), "63".into())]
    );
    app.update(Action::SelectNext);
    assert_eq!(app.selected_param(), Param::ShearRate);
    app.update(Action::SelectPrev);
    assert_eq!(app.selected_param(), Param::SampleEvery);

    assert!(matches!(
        app.update(Action::Snapshot)[..],
        [Effect::Send(Command::Snapshot)]
    ));
    app.on_event(Event::Error(
        "cannot write out/snapshot-000000010.h5: not implemented".into(),
    ));
    assert!(app
        .message
        .as_ref()
        .unwrap()
        .text
        .contains("snapshot-000000010"));
    assert!(matches!(
        app.update(Action::Export)[..],
        [Effect::Send(Command::Export)]
    ));
    assert!(matches!(app.update(Action::Restart)[..], [Effect::Rebuild]));
    app.on_event(Event::Restarted);
    assert!(app.samples.is_empty() && app.change_points.is_empty());

    // One cell: `c` says so; several: it asks for the next.
    assert!(app.update(Action::NextCell).is_empty());
    let mut f = frame(20, 0.2, 2.1e-3);
    f.n_cells = 3;
    f.cell = 2;
    app.on_event(Event::Frame(Box::new(f)));
    assert!(matches!(
        app.update(Action::NextCell)[..],
        [Effect::Send(Command::SelectCell(0))]
    ));

    // After the run ended: restart spawns a new run, export writes from the outcome.
    app.on_event(Event::Finished(rheoscope::runner::StopReason::Completed));
    assert!(matches!(app.update(Action::Restart)[..], [Effect::Respawn]));
    assert!(matches!(
        app.update(Action::Export)[..],
        [Effect::WriteResults]
    ));
    assert!(app.update(Action::Increase).is_empty());

    app.update(Action::Quit);
    assert_eq!(app.quit, Some(Quit::Normal));
    app.update(Action::Interrupt);
    assert_eq!(app.quit, Some(Quit::Interrupt));
}

// ------------------------------------------------------------------------------------------
// A real session in tmux.

struct Tmux {
    socket: String,
}

impl Tmux {
    fn cmd(&self, args: &[&str]) -> std::process::Output {
        Proc::new("tmux")
            .arg("-u")
            .arg("-L")
            .arg(&self.socket)
            .args(args)
            .output()
            .expect("run tmux")
    }
    /// A detached 80×24 session `t` running `sh -c script`.
    fn start(&self, script: &str) {
        self.start_sized(script, 80, 24);
    }
    /// The same at w×h.
    fn start_sized(&self, script: &str, w: u16, h: u16) {
        let (w, h) = (w.to_string(), h.to_string());
        let size = ["-x", w.as_str(), "-y", h.as_str()];
        let out = self.cmd(
            &[
                &["new-session", "-d", "-s", "t"],
                &size[..],
                &["sh", "-c", script],
            ]
            .concat(),
        );
        assert!(out.status.success(), "tmux new-session: {out:?}");
    }
    fn capture(&self) -> String {
        String::from_utf8_lossy(&self.cmd(&["capture-pane", "-p", "-t", "t"]).stdout).into_owned()
    }
    fn keys(&self, k: &str) {
        self.cmd(&["send-keys", "-t", "t", k]);
    }
    /// Types `s` as it is (no key names).
    fn literal(&self, s: &str) {
        self.cmd(&["send-keys", "-t", "t", "-l", s]);
    }
    fn wait_for(&self, what: &str, secs: u64, ok: impl Fn(&str) -> bool) -> String {
        let t0 = Instant::now();
        loop {
            let c = self.capture();
            if ok(&c) {
                return c;
            }
            if t0.elapsed() > Duration::from_secs(secs) {
                panic!("tmux: no {what} within {secs} s; the pane shows:\n{c}");
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        // Only our own server (its own socket).
        let _ = self.cmd(&["kill-server"]);
    }
}

#[test]
fn tmux_session_pause_change_snapshot_quit() {
    if !have_tmux() {
        return;
    }
    let dir = scratch("rheoscope-tui-");
    let bin = env!("CARGO_BIN_EXE_rheoscope");
    let script = format!(
        "cd '{}' && '{bin}' tui single-cell --set 'box.size=[16,12,16]' --set cells.radius=3 \
         --set cells.mesh_frequency=3 --set run.strain=500; echo EXIT=$?; sleep 60",
        dir.display()
    );
    let tmux = Tmux {
        socket: format!("rheoscope-test-{}", std::process::id()),
    };
    tmux.start(&script);
    let is_braille = |c: char| ('\u{2801}'..='\u{28ff}').contains(&c);
    // The first frame with the cell and live curves.
    tmux.wait_for("first frame", 30, |c| {
        c.contains("parameters")
            && c.contains("running")
            && c.contains("ω̄/γ̇")
            && c.chars().filter(|ch| is_braille(*ch)).count() > 20
    });
    tmux.keys("Space");
    tmux.wait_for("pause", 10, |c| c.contains("paused"));
    tmux.keys("Right");
    // The message first, then the next frame shows the new value (flow.ca = 0.05 gave 2e-3).
    tmux.wait_for("applied change", 10, |c| {
        c.contains("applied") && c.contains("2.50e-3")
    });
    tmux.keys("s");
    let snap = tmux.wait_for("snapshot message", 10, |c| c.contains("snapshot-"));
    tmux.keys("q");
    let after = tmux.wait_for("exit", 30, |c| c.contains("EXIT="));
    assert!(after.contains("EXIT=0"), "exit code:\n{after}");
    assert!(
        !after.contains("parameters") && !after.contains("ω̄/γ̇"),
        "the TUI frame is still on the screen after exit:\n{after}"
    );
    assert!(after.contains("results in output/"), "{after}");
    let runs: Vec<PathBuf> = std::fs::read_dir(dir.join("output"))
        .expect("output folder")
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    let run = &runs[0];
    assert!(
        run.join("summary.json").is_file(),
        "no summary.json in {}",
        run.display()
    );
    assert!(run.join("timeseries.csv").is_file());
    // The `s` key must have written a snapshot into the run folder, and said so.
    let snapshots: Vec<_> = std::fs::read_dir(run)
        .unwrap()
        .filter_map(|e| {
            let n = e.unwrap().file_name().to_string_lossy().into_owned();
            (n.starts_with("snapshot-") && n.ends_with(".h5")).then_some(n)
        })
        .collect();
    assert!(
        !snapshots.is_empty(),
        "the s key wrote no snapshot into {}; the pane showed:\n{snap}",
        run.display()
    );
    assert!(snap.contains("snapshot written"), "{snap}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A fresh folder `<tmp>/<prefix><pid>`.
fn scratch(prefix: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("{prefix}{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// True when tmux can be run; without it the test is skipped, except under CI.
fn have_tmux() -> bool {
    let have = Proc::new("tmux")
        .arg("-V")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !have {
        assert!(
            std::env::var_os("CI").is_none(),
            "tmux is not installed, and CI is set: install tmux"
        );
        println!("note: tmux is not installed; skipping the tmux session test");
    }
    have
}

/// The keys of a small, fast single-cell run (about 2000 steps/s on 2 cores).
const SMALL: [&str; 8] = [
    "--set",
    "box.size=[16,12,16]",
    "--set",
    "cells.radius=3",
    "--set",
    "cells.mesh_frequency=3",
    "--set",
    "run.strain=500",
];

/// Killing the pane mid-run hangs the workbench up: it writes a snapshot, the results so far
/// and RESUME.txt and exits 129; resuming that snapshot to step k + 40 gives the same state,
/// bit for bit, as a run straight to k + 40.
#[test]
fn tmux_hang_up_saves_the_run_and_resuming_equals_the_uninterrupted_run() {
    if !have_tmux() {
        return;
    }
    let dir = scratch("rheoscope-tui-hup-");
    let bin = env!("CARGO_BIN_EXE_rheoscope");
    // The shell ignores the hang-up so that it can record the exit code; rheoscope installs
    // its own handler over the inherited "ignore".
    let script = format!(
        "cd '{}' && trap '' HUP; '{bin}' tui single-cell {}; echo $? > code.txt",
        dir.display(),
        SMALL.map(|a| format!("'{a}'")).join(" ")
    );
    let tmux = Tmux {
        socket: format!("rheoscope-hup-{}", std::process::id()),
    };
    tmux.start(&script);
    tmux.wait_for("first frame", 30, |c| {
        c.contains("running") && c.contains("ω̄/γ̇")
    });
    std::thread::sleep(Duration::from_millis(1500));
    tmux.cmd(&["kill-pane", "-t", "t"]);
    let code_file = dir.join("code.txt");
    let t0 = Instant::now();
    while !std::fs::read_to_string(&code_file).is_ok_and(|c| c.ends_with('\n')) {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no exit within 60 s"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let code = std::fs::read_to_string(&code_file).unwrap();
    assert_eq!(code.trim(), "129", "exit code after the hang-up");
    let runs: Vec<PathBuf> = std::fs::read_dir(dir.join("output"))
        .expect("output folder")
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    let run = &runs[0];
    for f in ["summary.json", "timeseries.csv", "run.h5", "RESUME.txt"] {
        assert!(run.join(f).is_file(), "no {f} in {}", run.display());
    }
    assert!(
        !run.join("rheoscope.lock").exists(),
        "the lock outlived the run"
    );
    let snap = std::fs::read_dir(run)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("snapshot-")
        })
        .expect("a snapshot in the run folder");
    let note = std::fs::read_to_string(run.join("RESUME.txt")).unwrap();
    assert!(
        note.contains(&format!("--resume {}", snap.display())),
        "{note}"
    );
    let (world, _) = rheoscope::io::snapshot::read(&snap).unwrap();
    assert!(world.step > 0, "the hang-up came before the first step");
    let end = (world.step + 40).to_string();
    let go = |args: &[&str]| {
        let out = Proc::new(bin).args(args).output().expect("run rheoscope");
        assert!(out.status.success(), "{args:?}: {out:?}");
    };
    let (resumed, straight) = (dir.join("resumed"), dir.join("straight"));
    go(&[
        "run",
        "--resume",
        snap.to_str().unwrap(),
        "--steps",
        &end,
        "--quiet",
        "--out",
        resumed.to_str().unwrap(),
    ]);
    let straight_args = [
        &["run", "single-cell"][..],
        &SMALL[..],
        &["--steps", &end, "--quiet"],
    ];
    go(&[
        &straight_args.concat()[..],
        &["--out", straight.to_str().unwrap()],
    ]
    .concat());
    let last = rheoscope::io::snapshot::file_name(world.step + 40);
    let (a, _) = rheoscope::io::snapshot::read(&resumed.join(&last)).unwrap();
    let (b, _) = rheoscope::io::snapshot::read(&straight.join(&last)).unwrap();
    let bits = |w: &rheoscope::scene::World| -> Vec<u64> {
        let f = w.fluid.as_ref().unwrap().populations();
        let x = w.cells.as_ref().unwrap().x.concat();
        f.iter()
            .chain(&x)
            .chain([&w.strain])
            .map(|v| v.to_bits())
            .collect()
    };
    assert!(
        bits(&a) == bits(&b),
        "the resumed run differs from the uninterrupted one"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn tui_without_a_terminal_checks_the_preset_then_refuses() {
    let bin = env!("CARGO_BIN_EXE_rheoscope");
    let run = |args: &[&str]| {
        let out = Proc::new(bin)
            .args(args)
            .stdin(std::process::Stdio::null())
            .output()
            .expect("run rheoscope");
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, err) = run(&["tui", "single-cell"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("needs a terminal"), "{err}");
    let (code, err) = run(&["tui", "single-cell", "--set", "fluid.tua=1"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("fluid.tua"), "{err}");
    let unstable = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/unstable/fast_walls.toml"
    );
    let (code, err) = run(&["tui", unstable]);
    assert_eq!(code, Some(3), "{err}");
    assert!(err.contains("--force"), "{err}");
}

/// A tmux session running `script` in `dir`, its socket named after `tag` and the test's pid.
fn tmux_in(tag: &str) -> Tmux {
    Tmux {
        socket: format!("rheoscope-{tag}-{}", std::process::id()),
    }
}

/// The first number after `prefix` on the screen.
fn number_after(screen: &str, prefix: &str) -> Option<u64> {
    let at = screen.find(prefix)? + prefix.len();
    let digits: String = screen[at..]
        .chars()
        .skip_while(|c| *c == ' ')
        .take_while(|c| c.is_ascii_digit())
        .collect();
    digits.parse().ok()
}

/// The files of the one run folder under `dir/output`.
fn run_files(dir: &Path) -> (PathBuf, Vec<String>) {
    let runs: Vec<PathBuf> = std::fs::read_dir(dir.join("output"))
        .expect("output folder")
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    let files = std::fs::read_dir(&runs[0])
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    (runs[0].clone(), files)
}

/// Packing the cells runs off the UI thread: while a suspension is packed for a restart the
/// solver goes on (the step count grows), the packing's clock counts, the help opens and
/// closes; the restart then lands; and `q` while a second restart is being packed exits at
/// once, with the terminal restored and the results written.
#[test]
fn tmux_restart_of_a_suspension_keeps_the_screen_live_and_q_quits_mid_packing() {
    if !have_tmux() {
        return;
    }
    let dir = scratch("rheoscope-tui-restart-");
    let bin = env!("CARGO_BIN_EXE_rheoscope");
    let script = format!(
        "cd '{}' && '{bin}' tui suspension-ht45 --set run.strain=500 --autosave 0; echo EXIT=$?; sleep 60",
        dir.display()
    );
    let tmux = tmux_in("restart");
    tmux.start(&script);
    tmux.wait_for("the first run", 120, |c| {
        c.contains("running") && c.contains("ω̄/γ̇") && c.contains("cell 1/")
    });
    tmux.keys("r");
    let a = tmux.wait_for("the restart's packing", 10, |c| {
        c.contains("restart: building the scene")
    });
    let step_a = number_after(&a, "step ").expect("a step count");
    // The clock counts and the solver steps on while the cells are packed.
    let b = tmux.wait_for("the packing clock at 2 s", 20, |c| {
        number_after(c, "restart: building the scene:").is_some_and(|s| s >= 2)
    });
    assert!(
        number_after(&b, "step ").expect("a step count") > step_a,
        "the solver stood still during the packing:\n{a}\n{b}"
    );
    tmux.keys("?");
    tmux.wait_for("the help during the packing", 5, |c| {
        c.contains("keys — ? or Esc closes")
    });
    tmux.keys("Escape");
    tmux.wait_for("the help closed", 5, |c| {
        !c.contains("keys — ? or Esc closes")
    });
    tmux.wait_for("the restart", 120, |c| {
        c.contains("restarted from the preset")
    });
    tmux.keys("r");
    tmux.wait_for("the second restart's packing", 10, |c| {
        c.contains("restart: building the scene")
    });
    let t0 = Instant::now();
    tmux.keys("q");
    let after = tmux.wait_for("exit", 30, |c| c.contains("EXIT="));
    assert!(after.contains("EXIT=0"), "exit code:\n{after}");
    assert!(
        t0.elapsed() < Duration::from_secs(20),
        "q waited for the packing"
    );
    assert!(
        !after.contains("parameters") && !after.contains("ω̄/γ̇"),
        "the TUI frame is still on the screen after exit:\n{after}"
    );
    let (run, files) = run_files(&dir);
    for f in ["summary.json", "timeseries.csv"] {
        assert!(files.iter().any(|n| n == f), "no {f} in {}", run.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The first packing shows its progress in a live screen, and `q` during it exits 0 with
/// the terminal restored, writing nothing and leaving no empty run folder.
#[test]
fn tmux_first_packing_is_live_and_q_quits_it() {
    if !have_tmux() {
        return;
    }
    let dir = scratch("rheoscope-tui-first-");
    let bin = env!("CARGO_BIN_EXE_rheoscope");
    let script = format!(
        "cd '{}' && '{bin}' tui suspension-ht45; echo EXIT=$?; sleep 60",
        dir.display()
    );
    let tmux = tmux_in("first");
    tmux.start(&script);
    tmux.wait_for("the packing screen", 20, |c| {
        c.contains("starting") && c.contains("building the scene:")
    });
    tmux.keys("Space");
    tmux.wait_for("the note that keys wait for the run", 5, |c| {
        c.contains("this key works once the run starts")
    });
    tmux.keys("?");
    tmux.wait_for("the help", 5, |c| c.contains("keys — ? or Esc closes"));
    tmux.keys("q");
    let after = tmux.wait_for("exit", 20, |c| c.contains("EXIT="));
    assert!(after.contains("EXIT=0"), "exit code:\n{after}");
    assert!(after.contains("nothing was written"), "{after}");
    assert!(!after.contains("parameters"), "{after}");
    let left: Vec<_> = std::fs::read_dir(dir.join("output"))
        .map(|d| d.map(|e| e.unwrap().path()).collect())
        .unwrap_or_default();
    assert!(left.is_empty(), "run folders left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The workbench's run does not end at the preset's length: it steps on past it (a mark on
/// the curves) until `q`, and autosaves every --autosave minutes, keeping one autosave.
#[test]
fn tmux_open_ended_run_passes_its_length_and_autosaves() {
    if !have_tmux() {
        return;
    }
    let dir = scratch("rheoscope-tui-open-");
    let bin = env!("CARGO_BIN_EXE_rheoscope");
    let mut args = SMALL.map(|a| format!("'{a}'"));
    args[7] = "'run.strain=0.5'".into();
    let script = format!(
        "cd '{}' && '{bin}' tui single-cell {} --autosave 0.01; echo EXIT=$?; sleep 60",
        dir.display(),
        args.join(" ")
    );
    let tmux = tmux_in("open");
    tmux.start(&script);
    let mark = tmux.wait_for("the first frame", 30, |c| c.contains("running"));
    let total = number_after(&mark, "/").expect("the step total");
    let past = tmux.wait_for("steps past the preset's length", 30, |c| {
        c.contains("running") && number_after(c, "step ").is_some_and(|s| s > 2 * total)
    });
    assert!(past.contains("running"), "{past}");
    // Two autosaves at least (0.6 s apart); the older goes once the newer is complete.
    tmux.wait_for("an autosave", 10, |c| c.contains("autosaved: "));
    std::thread::sleep(Duration::from_millis(1500));
    tmux.keys("q");
    let after = tmux.wait_for("exit", 30, |c| c.contains("EXIT="));
    assert!(after.contains("EXIT=0"), "exit code:\n{after}");
    let (run, files) = run_files(&dir);
    let snaps: Vec<&String> = files
        .iter()
        .filter(|n| n.starts_with("snapshot-"))
        .collect();
    assert_eq!(
        snaps.len(),
        1,
        "one autosave kept in {}: {files:?}",
        run.display()
    );
    let summary = std::fs::read_to_string(run.join("summary.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert!(v["steps"].as_u64().unwrap() > 2 * total, "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Resident memory of a process, in bytes (Linux).
fn rss_bytes(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// A long session stays small: 10⁵ samples (one per step of the fluid-only scene) grow the
/// workbench process by less than 20 MB; the curves keep a bounded window.
#[test]
fn tmux_hundred_thousand_samples_grow_the_workbench_by_less_than_20_mb() {
    if !have_tmux() {
        return;
    }
    let dir = scratch("rheoscope-tui-mem-");
    let bin = env!("CARGO_BIN_EXE_rheoscope");
    let script = format!(
        "cd '{}' && echo $$ > pid.txt && exec '{bin}' tui couette --set run.sample_every=1 --autosave 0",
        dir.display()
    );
    let tmux = tmux_in("mem");
    tmux.start(&script);
    let step = |c: &str| number_after(c, "step ").unwrap_or(0);
    tmux.wait_for("10⁴ steps", 30, |c| step(c) >= 10_000);
    let pid: u32 = std::fs::read_to_string(dir.join("pid.txt"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let before = rss_bytes(pid).expect("VmRSS");
    tmux.wait_for("1.1 × 10⁵ steps", 80, |c| step(c) >= 110_000);
    let after = rss_bytes(pid).expect("VmRSS");
    tmux.keys("q");
    let grown = after.saturating_sub(before);
    assert!(
        grown < 20 << 20,
        "10⁵ samples grew the workbench by {} MB",
        grown >> 20
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn curves_keep_a_bounded_window_of_samples() {
    let mut app = fresh();
    let n = columns().len();
    for k in 0..100_000u64 {
        app.on_event(Event::Sample(Sample {
            step: k,
            strain: k as f64 * 0.01,
            values: vec![0.5; n],
        }));
    }
    assert_eq!(app.samples.len(), rheoscope::ui::app::DISPLAY_SAMPLES);
    assert_eq!(app.samples.back().unwrap().step, 99_999);
    // The window ends at the newest sample.
    let t = text(&render(&app, 80, 24));
    assert!(t.contains("γ̇t 960–1000"), "{t}");
}

fn point(ca_eff: f64, omega: f64, q: f64, direction: &str) -> SweepPoint {
    SweepPoint {
        ca: ca_eff * 0.9,
        ca_eff,
        shear_rate: 2e-3,
        kappa_s: 0.02,
        kappa_b: 8e-4,
        omega_over_shear: omega,
        omega_star_over_shear: 0.1,
        flip_ratio: 1.0,
        order_q: q,
        theta_mean_deg: 10.0,
        taylor_d_mean: 0.1,
        strain_from: 5.0,
        strain_to: 25.0,
        direction: direction.into(),
    }
}

fn sweep_of(effects: &[Effect]) -> Option<(SweepParam, Vec<f64>)> {
    effects.iter().find_map(|e| match e {
        Effect::Send(Command::Sweep(Some(p))) => Some((p.param, p.values.clone())),
        _ => None,
    })
}

#[test]
fn sweep_keys_start_sweeps_and_the_phase_panel_shows_points_and_the_countdown() {
    let mut app = fresh();
    // γ̇ selected: Ca up multiplies it, six points ×1.25 apart from the applied 1.6e-3.
    let (param, values) = sweep_of(&app.update(Action::SweepUp)).expect("a sweep");
    assert_eq!(param, SweepParam::ShearRate);
    assert_eq!(values.len(), 6);
    assert_eq!(values[0], 1.6e-3);
    assert_eq!(values[1], 2e-3);
    assert!(app.phase, "the sweep shows the phase panel");
    app.update(Action::MorePoints);
    app.update(Action::FewerPoints);
    app.update(Action::FewerPoints);
    assert_eq!(app.sweep_count, 5);
    // κ_S selected: Ca down raises κ_S.
    app.update(Action::SelectNext);
    let (param, values) = sweep_of(&app.update(Action::SweepDown)).expect("a sweep");
    assert_eq!(param, SweepParam::KappaS);
    assert_eq!(values, vec![0.02, 0.025, 0.03125, 0.03906, 0.04883]);
    // κ_B cannot be swept.
    app.update(Action::SelectNext);
    assert!(sweep_of(&app.update(Action::SweepUp)).is_none());
    assert!(app
        .message
        .as_ref()
        .unwrap()
        .text
        .contains("choose γ̇ or κ_S"));
    assert!(matches!(
        app.update(Action::StopSweep)[..],
        [Effect::Send(Command::Sweep(None))]
    ));

    // Without points the panel says how to get them; with points it plots them.
    let t = text(&render(&app, 80, 24));
    assert!(t.contains("phase") && t.contains("no points yet"), "{t}");
    app.on_event(Event::SweepPoint(point(0.05, 0.3, 0.6, "up")));
    app.on_event(Event::SweepPoint(point(0.25, 0.02, 0.95, "down")));
    let mut f = frame(30, 12.0, 2e-3);
    f.sweep = Some(rheoscope::runner::SweepStatus {
        settling: true,
        remaining: 3.25,
        point: (3, 5),
        direction: "up".into(),
    });
    app.on_event(Event::Frame(Box::new(f)));
    for (w, h) in [(80, 24), (120, 40)] {
        let t = text(&render(&app, w, h));
        for want in [
            "phase",
            "▲",
            "▼",
            "◆",
            "J 0.296",
            "3/5 up: settle 3.25 left",
        ] {
            assert!(t.contains(want), "{w}×{h} lacks {want:?}:\n{t}");
        }
    }
    assert!(app
        .message
        .as_ref()
        .unwrap()
        .text
        .contains("sweep point: Ca* 0.250"));
    // p goes back to the cell, which shows the countdown too.
    app.update(Action::TogglePhase);
    let t = text(&render(&app, 80, 24));
    assert!(
        t.contains("shear plane") && t.contains("settle 3.25"),
        "{t}"
    );
}

/// An automatic sweep in a real session: `-` to three points, `w` starts it, the countdown
/// shows, each point lands in the phase panel and in sweep.csv with the documented columns
/// and the direction.
#[test]
fn tmux_automatic_sweep_writes_points_to_the_panel_and_sweep_csv() {
    if !have_tmux() {
        return;
    }
    let dir = scratch("rheoscope-tui-sweep-");
    let bin = env!("CARGO_BIN_EXE_rheoscope");
    let script = format!(
        "cd '{}' && '{bin}' tui single-cell {} --autosave 0; echo EXIT=$?; sleep 60",
        dir.display(),
        SMALL.map(|a| format!("'{a}'")).join(" ")
    );
    let tmux = tmux_in("sweep");
    tmux.start(&script);
    tmux.wait_for("the first frame", 30, |c| {
        c.contains("running") && c.contains("cell 1/1")
    });
    tmux.keys("p");
    tmux.wait_for("the phase panel", 5, |c| c.contains("no points yet"));
    for _ in 0..4 {
        tmux.keys("-");
    }
    tmux.wait_for("two points", 5, |c| c.contains("next sweep: 2 points"));
    tmux.keys("w");
    tmux.wait_for("the countdown", 10, |c| c.contains("1/2 up: settle"));
    tmux.wait_for("averaging", 30, |c| c.contains("up: average"));
    let done = tmux.wait_for("the sweep's end", 90, |c| c.contains("sweep complete"));
    assert!(done.contains("▲"), "no point in the panel:\n{done}");
    tmux.keys("q");
    let after = tmux.wait_for("exit", 30, |c| c.contains("EXIT="));
    assert!(after.contains("EXIT=0"), "{after}");
    let (run, files) = run_files(&dir);
    for f in ["sweep.csv", "sweep.png", "sweep.svg"] {
        assert!(files.iter().any(|n| n == f), "no {f} in {}", run.display());
    }
    let csv = std::fs::read_to_string(run.join("sweep.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("ca,ca_eff,shear_rate,kappa_s,kappa_b,omega_over_shear,omega_star_over_shear,flip_ratio,order_q,theta_mean_deg,taylor_d_mean,strain_from,strain_to,direction")
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 2, "{csv}");
    assert!(rows.iter().all(|r| r.ends_with(",up")), "{csv}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_picker_lists_presets_takes_a_path_and_opens_the_choice() {
    let mut app = fresh();
    assert!(app.update(Action::OpenPicker).is_empty());
    let t = text(&render(&app, 80, 24));
    for want in ["open a preset", "couette", "single-cell", "path: _"] {
        assert!(t.contains(want), "the picker lacks {want:?}:\n{t}");
    }
    let k = |c: KeyCode| key(c, KeyModifiers::NONE);
    app.picker_key(k(KeyCode::Down));
    assert_eq!(app.picker.as_ref().unwrap().selected, 1);
    assert!(matches!(
        &app.picker_key(k(KeyCode::Enter))[..],
        [Effect::Open(n)] if n == "single-cell"
    ));
    assert!(app.picker.is_none());
    // A typed path.
    app.update(Action::OpenPicker);
    for c in "my.toml".chars() {
        app.picker_key(k(KeyCode::Char(c)));
    }
    app.picker_key(k(KeyCode::Backspace));
    assert!(text(&render(&app, 80, 24)).contains("path: my.tom_"));
    assert!(matches!(
        &app.picker_key(k(KeyCode::Enter))[..],
        [Effect::Open(n)] if n == "my.tom"
    ));
    app.update(Action::OpenPicker);
    assert!(app.picker_key(k(KeyCode::Esc)).is_empty());
    assert!(app.picker.is_none());
}

/// Another preset without quitting: a bad path is refused with the run going on; a good
/// choice ends the run into its folder (results written) and starts the new preset in a new
/// folder, the screen live throughout.
#[test]
fn tmux_picker_ends_the_run_and_opens_another_preset() {
    if !have_tmux() {
        return;
    }
    let dir = scratch("rheoscope-tui-picker-");
    let bin = env!("CARGO_BIN_EXE_rheoscope");
    let script = format!(
        "cd '{}' && '{bin}' tui single-cell {} --autosave 0; echo EXIT=$?; sleep 60",
        dir.display(),
        SMALL.map(|a| format!("'{a}'")).join(" ")
    );
    let tmux = tmux_in("picker");
    tmux.start(&script);
    tmux.wait_for("the first frame", 30, |c| {
        c.contains("single-cell") && c.contains("running")
    });
    tmux.keys("o");
    tmux.wait_for("the picker", 5, |c| c.contains("open a preset"));
    for c in ["n", "o", "p", "e", ".", "t", "o", "m", "l"] {
        tmux.keys(c);
    }
    tmux.keys("Enter");
    tmux.wait_for("the refusal", 10, |c| {
        c.contains("cannot open nope.toml") && c.contains("running")
    });
    tmux.keys("o");
    tmux.wait_for("the picker", 5, |c| c.contains("open a preset"));
    // couette is the first entry.
    tmux.keys("Enter");
    tmux.wait_for("the new run", 30, |c| {
        c.contains("couette") && c.contains("running") && c.contains("wall_stress")
    });
    tmux.keys("q");
    let after = tmux.wait_for("exit", 30, |c| c.contains("EXIT="));
    assert!(after.contains("EXIT=0"), "{after}");
    let mut runs: Vec<String> = std::fs::read_dir(dir.join("output"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    runs.sort();
    assert_eq!(runs.len(), 2, "{runs:?}");
    assert!(
        runs[0].starts_with("couette-") && runs[1].starts_with("single-cell-"),
        "{runs:?}"
    );
    for r in &runs {
        let f = dir.join("output").join(r).join("summary.json");
        assert!(f.is_file(), "no summary.json in {r}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

// ------------------------------------------------------------------------------------------
// The whole suspension in view.

/// A closed ellipse of 24 segments centred at (cx, cz), with a whole copy one period back when
/// it reaches past x = 30 (as the solver sends a section across the boundary).
fn ellipse(cx: f64, cz: f64, a: f64, b: f64) -> Vec<[[f64; 2]; 2]> {
    let n = 24;
    let pt = |k: usize| {
        let t = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
        [cx + a * t.cos(), cz + b * t.sin()]
    };
    let mut segs: Vec<[[f64; 2]; 2]> = (0..n).map(|k| [pt(k), pt(k + 1)]).collect();
    if cx + a > 30.0 {
        let back: Vec<[[f64; 2]; 2]> = segs
            .iter()
            .map(|s| [[s[0][0] - 30.0, s[0][1]], [s[1][0] - 30.0, s[1][1]]])
            .collect();
        segs.extend(back);
    }
    segs
}

/// A frame of a four-cell scene in a 30³ box cut at y = 15: cell 2 of 4 is shown, crosses
/// x = 30 and shows wrapped; cell 4 is not in the plane.
fn suspension_frame(shown: usize) -> Frame {
    let mut f = frame(6000, 18.0, 1.5e-3);
    f.n_cells = 4;
    f.cell = shown;
    f.centroid = [28.5, 43.2, 20.0];
    f.params.hematocrit = Some(0.2);
    f.slice = Some(std::sync::Arc::new(SliceView {
        y: 15.0,
        size: [30.0, 30.0, 30.0],
        cells: vec![
            ellipse(8.0, 8.0, 5.0, 2.5),
            ellipse(28.0, 20.0, 5.0, 3.0),
            ellipse(17.0, 14.0, 4.0, 4.0),
            vec![],
        ],
    }));
    let ht: Vec<f64> = (0..30)
        .map(|k| 0.2 + 0.15 * (k as f64 * 0.4).sin())
        .collect();
    let ux: Vec<f64> = (0..30)
        .map(|k| 0.03 * (2.0 * (k as f64 + 0.5) / 30.0 - 1.0) + 0.002 * (k as f64).sin())
        .collect();
    let mean = Some((vec![0.2; 30], ux.iter().map(|u| u * 0.9).collect()));
    f.profiles = Some(std::sync::Arc::new(ProfileView {
        ht,
        ux,
        wall_speed: 0.03,
        mean,
    }));
    f
}

fn suspension_app(color: ColorMode, shown: usize) -> App {
    let mut app = filled(color);
    app.on_event(Event::Frame(Box::new(suspension_frame(shown))));
    app
}

/// The braille dots (0–8) of the character at (x, y).
fn dots(buf: &Buffer, x: u16, y: u16) -> u32 {
    buf[(x, y)]
        .symbol()
        .chars()
        .next()
        .filter(|c| ('\u{2800}'..='\u{28ff}').contains(c))
        .map_or(0, |c| (c as u32 - 0x2800).count_ones())
}

/// At 80×24 the slice comes with compact profiles, at 120×40 with labelled ones; the walls
/// are drawn, the cell across x = 30 shows at both edges, and the shown cell is filled.
#[test]
fn suspension_slice_and_profiles_at_80x24_and_120x40() {
    let app = suspension_app(ColorMode::Basic, 1);
    let small = render(&app, 80, 24);
    check("slice_80x24", &small);
    let t = text(&small);
    for want in [
        "y 15.0 · cell 2/4",
        "top wall",
        "Ht",
        "u_x",
        "parameters",
        "ω̄/γ̇",
    ] {
        assert!(t.contains(want), "80×24 lacks {want:?}:\n{t}");
    }
    let big = render(&app, 120, 40);
    check("slice_120x40", &big);
    let t = text(&big);
    for want in [
        "suspension · slice y 15.0 · cell 2/4 (filled)",
        "bottom wall",
        "Ht(z) 0.2",
        "u_x(z) ±0.0300",
        "−U  0  U",
        "D_a",
    ] {
        assert!(t.contains(want), "120×40 lacks {want:?}:\n{t}");
    }
    // The slice's first column is the wall label's; its first row is under the label.
    for buf in [&small, &big] {
        let (x0, top) = find_cells(buf, "top wall ───→ +x")
            .or_else(|| find_cells(buf, "wall → +x"))
            .expect("the wall label");
        // The top wall: a full row of dots.
        let wall: u32 = (x0..x0 + 6).map(|x| dots(buf, x, top + 1)).sum();
        assert!(wall >= 12, "no top wall under the label:\n{}", text(buf));
        // The cell across x = 30 (z 17–23) shows in the slice's first column too.
        let left: u32 = (top + 2..top + 9).map(|y| dots(buf, x0, y)).sum();
        assert!(
            left > 0,
            "the cell across x = 30 is not wrapped:\n{}",
            text(buf)
        );
    }
    // The shown cell is filled: far more dots than the same scene with cell 4 (not in the
    // plane) shown, in colour and without.
    for color in [ColorMode::Basic, ColorMode::NoColor] {
        let count = |b: &Buffer| -> u32 {
            (0..b.area.height)
                .flat_map(|y| (0..b.area.width).map(move |x| (x, y)))
                .map(|(x, y)| dots(b, x, y))
                .sum()
        };
        let shown = render(&suspension_app(color, 1), 120, 40);
        let off = render(&suspension_app(color, 3), 120, 40);
        assert!(
            count(&shown) > count(&off) + 100,
            "{} vs {}",
            count(&shown),
            count(&off)
        );
        assert!(text(&off).contains("cell 4/4 (not in this plane)"));
    }
    assert!(text(&render(&suspension_app(ColorMode::Basic, 3), 80, 24)).contains("cell 4/4 off"));
    // NO_COLOR: no colour anywhere, the same text.
    let mono = render(&suspension_app(ColorMode::NoColor, 1), 120, 40);
    assert!(mono
        .content()
        .iter()
        .all(|c| c.fg == Color::Reset && c.bg == Color::Reset));
    assert_eq!(text(&mono), text(&big));
    // Any size, no panic.
    for (w, h) in [(40, 12), (60, 20), (200, 60), (24, 8)] {
        render(&app, w, h);
    }
}

/// `[` and `]` move the plane by one spacing (building on a plane asked for and not yet
/// shown, wrapping in y), `y` puts it through the cell shown, `v` switches to the one-cell
/// view and back; a scene with one cell says it has no slice.
#[test]
fn slice_keys_move_the_plane_and_switch_the_view() {
    let mut app = suspension_app(ColorMode::Basic, 1);
    let slice_of = |e: &[Effect]| match e {
        [Effect::Send(Command::Slice(y))] => Some(*y),
        _ => None,
    };
    assert_eq!(slice_of(&app.update(Action::SliceUp)), Some(16.0));
    assert_eq!(slice_of(&app.update(Action::SliceUp)), Some(17.0));
    for _ in 0..3 {
        app.update(Action::SliceDown);
    }
    assert_eq!(app.slice.asked, Some(14.0));
    // The frame that shows the plane clears the request.
    let mut f = suspension_frame(1);
    std::sync::Arc::make_mut(f.slice.as_mut().unwrap()).y = 14.0;
    app.on_event(Event::Frame(Box::new(f)));
    assert_eq!(app.slice.asked, None);
    assert!(text(&render(&app, 80, 24)).contains("y 14.0 · cell 2/4"));
    // Through the cell shown: its centroid y (43.2) modulo L_y.
    let y = slice_of(&app.update(Action::SliceToCell)).expect("a plane");
    assert!((y - 13.2).abs() < 1e-9, "{y}");
    assert!(app
        .message
        .as_ref()
        .unwrap()
        .text
        .contains("slice through cell 2"));
    // Wrapping below y = 0.
    app.slice.asked = Some(0.5);
    assert_eq!(slice_of(&app.update(Action::SliceDown)), Some(29.5));
    // v: the one cell, then the slice again.
    assert!(app.update(Action::ToggleSlice).is_empty());
    let t = text(&render(&app, 80, 24));
    assert!(t.contains("cell 2/4 · shear plane x–z"), "{t}");
    app.update(Action::ToggleSlice);
    assert!(text(&render(&app, 80, 24)).contains("y 14.0 · cell 2/4"));
    // From the phase panel, v goes to the slice.
    app.update(Action::TogglePhase);
    app.update(Action::ToggleSlice);
    assert!(!app.phase && !app.slice.one_cell);
    // The run ended: the plane stays, the view still switches.
    app.on_event(Event::Finished(rheoscope::runner::StopReason::Completed));
    assert!(app.update(Action::SliceUp).is_empty());
    assert!(app.message.as_ref().unwrap().text.contains("run has ended"));
    // One cell: no slice.
    let mut one = fresh();
    for a in [Action::ToggleSlice, Action::SliceUp, Action::SliceToCell] {
        assert!(one.update(a).is_empty());
        assert!(one.message.as_ref().unwrap().text.contains("several cells"));
    }
}

/// Drawing the slice changes nothing in the run: a suspension stepped with a frame, slice and
/// profiles at every step boundary (and the plane moved) ends bit for bit where one stepped
/// with no frames ends.
#[test]
fn the_slice_does_not_change_the_run() {
    use rheoscope::preset::{Override, Plan};
    use rheoscope::runner::{run_loop, RunOptions};
    let sets: Vec<Override> = [
        ("box.size", "[16, 16, 16]"),
        ("cells.radius", "3.0"),
        ("cells.mesh_frequency", "3"),
        ("cells.kappa_b", "0.00045"),
        ("cells.hematocrit", "0.2"),
    ]
    .iter()
    .map(|(k, v)| Override::parse(&format!("{k}={v}")).unwrap())
    .collect();
    let plan = Plan::load("suspension", &sets).unwrap();
    let dir = scratch("rheoscope-slice-bits-");
    let go = |frames: Option<Duration>| {
        let world = rheoscope::scene::World::new(&plan).unwrap();
        let (ctx, crx) = std::sync::mpsc::channel();
        let (etx, erx) = std::sync::mpsc::channel();
        for y in [3.0, 7.5, f64::NAN] {
            ctx.send(Command::Slice(y)).unwrap();
        }
        let opts = RunOptions {
            total_steps: 30,
            cancel: Default::default(),
            paused: false,
            out_dir: dir.clone(),
            frame_every: frames,
            open_ended: false,
            autosave: None,
            series_from: None,
        };
        let out = run_loop(world, opts, crx, etx);
        let events: Vec<Event> = erx.try_iter().collect();
        (out, events)
    };
    let (a, ea) = go(Some(Duration::ZERO));
    let (b, _) = go(None);
    let slices = ea
        .iter()
        .filter(|e| matches!(e, Event::Frame(f) if f.slice.is_some() && f.profiles.is_some()))
        .count();
    assert!(slices >= 30, "{slices} frames with a slice");
    assert!(ea
        .iter()
        .any(|e| matches!(e, Event::Rejected(w) if w.contains("finite"))));
    assert!(ea
        .iter()
        .any(|e| matches!(e, Event::Frame(f) if f.slice.as_ref().is_some_and(|s| s.y == 7.5))));
    let bits = |w: &rheoscope::scene::World| -> Vec<u64> {
        let f = w.fluid.as_ref().unwrap().populations();
        let x = w.cells.as_ref().unwrap().x.concat();
        f.iter().chain(&x).map(|v| v.to_bits()).collect()
    };
    assert_eq!(a.world.step, 30);
    assert!(
        bits(&a.world) == bits(&b.world),
        "the slice changed the run"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The column and row where `pat` starts, one character per cell.
fn find_cells(buf: &Buffer, pat: &str) -> Option<(u16, u16)> {
    let pat: Vec<String> = pat.chars().map(|c| c.to_string()).collect();
    let a = buf.area;
    for y in 0..a.height {
        for x in 0..a.width.saturating_sub(pat.len() as u16) {
            if pat
                .iter()
                .enumerate()
                .all(|(i, c)| buf[(x + i as u16, y)].symbol() == c)
            {
                return Some((x, y));
            }
        }
    }
    None
}

/// The slice of a real suspension: at 120×40 the labelled profiles beside it; `]` and `[` move
/// the plane, `c` and `y` put it through the next cell, `v` switches to the one cell and back,
/// the help lists the keys, and at 80×24 the compact form shows; `q` exits 0.
#[test]
fn tmux_suspension_slice_moves_switches_and_fits_80x24() {
    if !have_tmux() {
        return;
    }
    let dir = scratch("rheoscope-tui-slice-");
    let bin = env!("CARGO_BIN_EXE_rheoscope");
    let script = format!(
        "cd '{}' && '{bin}' tui suspension-ht45 --set run.strain=500 --autosave 0; echo EXIT=$?; sleep 60",
        dir.display()
    );
    let tmux = tmux_in("slice");
    tmux.start_sized(&script, 120, 40);
    let is_braille = |c: char| ('\u{2801}'..='\u{28ff}').contains(&c);
    tmux.wait_for("the slice", 120, |c| {
        c.contains("suspension · slice y 15.0 · cell 1/36")
            && c.contains("Ht(z)")
            && c.contains("u_x(z) ±")
            && c.contains("bottom wall")
            && c.chars().filter(|ch| is_braille(*ch)).count() > 200
    });
    tmux.literal("]");
    tmux.wait_for("the plane at y 16", 10, |c| c.contains("slice y 16.0"));
    tmux.literal("[");
    tmux.literal("[");
    tmux.wait_for("the plane at y 14", 10, |c| c.contains("slice y 14.0"));
    tmux.keys("c");
    tmux.wait_for("the next cell", 10, |c| c.contains("cell 2/36"));
    tmux.keys("y");
    let through = tmux.wait_for("the plane through cell 2", 10, |c| {
        c.contains("slice through cell 2 at y") && c.contains("cell 2/36 (filled)")
    });
    let at = through.find("slice through cell 2 at y ").unwrap() + 26;
    let y: String = through[at..]
        .chars()
        .take_while(|c| *c != ' ' && *c != '\n')
        .collect();
    tmux.wait_for("the title at the cell's y", 10, |c| {
        c.contains(&format!("slice y {y} · cell 2/36"))
    });
    tmux.keys("v");
    tmux.wait_for("the one-cell view", 10, |c| {
        c.contains("cell 2/36 · shear plane x–z") && !c.contains("Ht(z)")
    });
    tmux.keys("v");
    tmux.wait_for("the slice again", 10, |c| {
        c.contains("suspension · slice y")
    });
    tmux.keys("?");
    tmux.wait_for("the help with the slice keys", 5, |c| {
        c.contains("suspension slice / one cell") && c.contains("slice through the cell shown")
    });
    tmux.keys("Escape");
    tmux.cmd(&["resize-window", "-t", "t", "-x", "80", "-y", "24"]);
    tmux.wait_for("the compact form at 80×24", 10, |c| {
        c.lines().count() <= 25
            && c.contains(&format!("y {y} · cell 2/36"))
            && c.contains("Ht")
            && c.contains("u_x")
            && c.contains("wall")
    });
    tmux.keys("q");
    let after = tmux.wait_for("exit", 30, |c| c.contains("EXIT="));
    assert!(after.contains("EXIT=0"), "exit code:\n{after}");
    assert!(
        !after.contains("Ht(z)") && !after.contains("parameters"),
        "{after}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
