//! The workbench's edits as commands: a parameter change (checked by the solver before it
//! applies it), an automatic sweep, and the preset picker's keys.

use crate::preset::{Override, SweepParam, SweepPlan, AVERAGE_STRAIN, SETTLE_STRAIN};
use crate::runner::Command;

use super::app::{round4, App, Effect, Level, Param, Quit, COARSE};
use super::picker::PickerKey;

impl App {
    /// Handles a key while the preset picker is open.
    pub fn picker_key(&mut self, k: ratatui::crossterm::event::KeyEvent) -> Vec<Effect> {
        let Some(p) = self.picker.as_mut() else {
            return vec![];
        };
        match p.key(k) {
            PickerKey::Stay => vec![],
            PickerKey::Close => {
                self.picker = None;
                vec![]
            }
            PickerKey::Interrupt => {
                self.picker = None;
                self.quit = Some(Quit::Interrupt);
                vec![]
            }
            PickerKey::Open(name) => {
                self.picker = None;
                self.say(Level::Info, format!("checking {name}…"));
                vec![Effect::Open(name)]
            }
        }
    }

    /// The command for an automatic sweep of the selected γ̇ or κ_S from its applied value,
    /// `sweep_count` points ×1.25 apart, Ca rising (`up`) or falling.
    pub(super) fn sweep(&mut self, up: bool) -> Vec<Effect> {
        if !self.running() {
            self.say(Level::Warn, "the run has ended: r starts it again to sweep");
            return vec![];
        }
        let Some(p) = self.params().cloned() else {
            self.say(Level::Warn, "no parameters yet: wait for the first frame");
            return vec![];
        };
        let (param, base) = match (self.selected_param(), p.kappa_s) {
            (_, None) => {
                self.say(Level::Warn, "a sweep measures cells: this scene has none");
                return vec![];
            }
            (Param::ShearRate, _) => (SweepParam::ShearRate, p.shear_rate),
            (Param::KappaS, Some(k)) => (SweepParam::KappaS, k),
            _ => {
                self.say(Level::Warn, "choose γ̇ or κ_S (↑↓) to sweep, then w or W");
                return vec![];
            }
        };
        // Ca rises with γ̇ and falls with κ_S.
        let grow = up == (param == SweepParam::ShearRate);
        let values: Vec<f64> = (0..self.sweep_count as i32)
            .map(|k| round4(base * COARSE.powi(if grow { k } else { -k })))
            .collect();
        let name = if param == SweepParam::ShearRate {
            "γ̇"
        } else {
            "κ_S"
        };
        self.say(
            Level::Info,
            format!(
                "sweep {name} {} → {} in {} points, Ca {}: each settles {SETTLE_STRAIN}, then averages {AVERAGE_STRAIN} strain units",
                crate::ui::view::num(values[0]),
                crate::ui::view::num(*values.last().expect("one value at least")),
                values.len(),
                if up { "up" } else { "down" }
            ),
        );
        self.phase = true;
        vec![Effect::Send(Command::Sweep(Some(SweepPlan {
            param,
            values,
            settle_strain: SETTLE_STRAIN,
            average_strain: AVERAGE_STRAIN,
        })))]
    }

    /// The `Set` command for multiplying the selected parameter by `factor`, based on the
    /// value last sent (or the applied one).
    pub(super) fn change(&mut self, factor: f64) -> Vec<Effect> {
        if !self.running() {
            self.say(
                Level::Warn,
                "the run has ended: r starts it again to change parameters",
            );
            return vec![];
        }
        let Some(p) = self.params().cloned() else {
            self.say(Level::Warn, "no parameters yet: wait for the first frame");
            return vec![];
        };
        let param = self.selected_param();
        let i = param.index();
        let Some(applied) = param.value(&p) else {
            self.say(
                Level::Warn,
                "this scene has no cells: only γ̇ and the sample interval can change",
            );
            return vec![];
        };
        let base = self.pending[i].unwrap_or(applied);
        let mut sets = Vec::new();
        let new = match param {
            Param::SampleEvery => {
                let b = base.round().max(1.0);
                let mut n = (b * factor).round();
                if n == b {
                    n = if factor > 1.0 { b + 1.0 } else { b - 1.0 };
                }
                let n = n.max(1.0);
                if n == b {
                    self.say(Level::Warn, "the sample interval is already 1 step");
                    return vec![];
                }
                sets.push(ov("run.sample_every", toml::Value::Integer(n as i64)));
                n
            }
            Param::ShearRate => {
                let n = if base > 0.0 {
                    round4(base * factor)
                } else {
                    1e-4
                };
                sets.push(ov("flow.shear_rate", toml::Value::Float(n)));
                n
            }
            Param::KappaS => {
                let n = round4(base * factor);
                sets.push(ov("cells.kappa_s", toml::Value::Float(n)));
                let g = self.pending[Param::ShearRate.index()].unwrap_or(p.shear_rate);
                sets.push(ov("flow.shear_rate", toml::Value::Float(g)));
                if self.lock_bending {
                    if let Some(kb) = p.kappa_b {
                        // Keep κ_B/κ_S as it is now (including a κ_B change in flight).
                        let kb0 = self.pending[Param::KappaB.index()].unwrap_or(kb);
                        let kb_new = round4(kb0 * n / base.max(f64::MIN_POSITIVE));
                        sets.push(ov("cells.kappa_b", toml::Value::Float(kb_new)));
                        self.pending[Param::KappaB.index()] = Some(kb_new);
                    }
                }
                n
            }
            Param::KappaB => {
                let n = round4(base * factor);
                sets.push(ov("cells.kappa_b", toml::Value::Float(n)));
                n
            }
        };
        self.pending[i] = Some(new);
        self.in_flight += 1;
        let what: Vec<String> = sets
            .iter()
            .map(|o| format!("{} = {}", o.key, o.value))
            .collect();
        self.say(Level::Info, format!("sent {} (waiting…)", what.join(", ")));
        vec![Effect::Send(Command::Set(sets))]
    }
}

fn ov(key: &str, value: toml::Value) -> Override {
    Override {
        key: key.into(),
        value,
    }
}
