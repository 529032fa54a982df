//! The keymap, as data: each binding names its keys, the [`Action`] and the help text, so the
//! help overlay is generated from the same table that handles the keys and cannot drift.

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

/// What a key asks the workbench to do. [`crate::ui::app::App::update`] carries it out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// Pause a running solver, resume a paused one.
    TogglePause,
    /// Select the previous editable parameter.
    SelectPrev,
    /// Select the next editable parameter.
    SelectNext,
    /// Raise the selected parameter by a coarse step.
    Increase,
    /// Lower the selected parameter by a coarse step.
    Decrease,
    /// Raise the selected parameter by a fine step.
    IncreaseFine,
    /// Lower the selected parameter by a fine step.
    DecreaseFine,
    /// Lock κ_B to κ_S (keep the reduced bending) or free it.
    ToggleLock,
    /// Write a snapshot into the run folder.
    Snapshot,
    /// Write the results so far into the run folder.
    Export,
    /// Show the next cell.
    NextCell,
    /// Show the suspension's slice or the one cell (scenes with several cells).
    ToggleSlice,
    /// Move the slice's plane towards −y.
    SliceDown,
    /// Move the slice's plane towards +y.
    SliceUp,
    /// Move the slice's plane through the cell shown.
    SliceToCell,
    /// Start again from the preset.
    Restart,
    /// Show the phase panel (sweep points against Ca*) or the cell.
    TogglePhase,
    /// Sweep the selected γ̇ or κ_S automatically, Ca rising.
    SweepUp,
    /// Sweep the selected γ̇ or κ_S automatically, Ca falling.
    SweepDown,
    /// One more point in the next automatic sweep.
    MorePoints,
    /// One point fewer in the next automatic sweep.
    FewerPoints,
    /// Stop the automatic sweep.
    StopSweep,
    /// Open the preset picker.
    OpenPicker,
    /// Show or hide the help overlay.
    ToggleHelp,
    /// Close the help overlay.
    CloseHelp,
    /// Quit, keeping the results (exit 0).
    Quit,
    /// Interrupt: snapshot, keep the results, exit 130.
    Interrupt,
}

/// One key binding.
#[derive(Clone, Copy, Debug)]
pub struct Binding {
    /// The keys (code, modifiers) that trigger it.
    pub keys: &'static [(KeyCode, KeyModifiers)],
    /// How the help overlay names the keys.
    pub label: &'static str,
    /// What they do.
    pub action: Action,
    /// One line of help.
    pub help: &'static str,
}

const NONE: KeyModifiers = KeyModifiers::NONE;
const SHIFT: KeyModifiers = KeyModifiers::SHIFT;
const CTRL: KeyModifiers = KeyModifiers::CONTROL;

/// All bindings, in the order the help overlay lists them.
pub const KEYMAP: &[Binding] = &[
    Binding {
        keys: &[(KeyCode::Char(' '), NONE)],
        label: "space",
        action: Action::TogglePause,
        help: "pause / resume the solver",
    },
    Binding {
        keys: &[(KeyCode::Up, NONE), (KeyCode::Char('k'), NONE)],
        label: "↑",
        action: Action::SelectPrev,
        help: "previous editable parameter",
    },
    Binding {
        keys: &[(KeyCode::Down, NONE), (KeyCode::Char('j'), NONE)],
        label: "↓",
        action: Action::SelectNext,
        help: "next editable parameter",
    },
    Binding {
        keys: &[(KeyCode::Right, NONE), (KeyCode::Char('l'), NONE)],
        label: "→",
        action: Action::Increase,
        help: "raise it (×1.25)",
    },
    Binding {
        keys: &[(KeyCode::Left, NONE), (KeyCode::Char('h'), NONE)],
        label: "←",
        action: Action::Decrease,
        help: "lower it (÷1.25)",
    },
    Binding {
        keys: &[(KeyCode::Right, SHIFT), (KeyCode::Char('L'), NONE)],
        label: "Shift+→",
        action: Action::IncreaseFine,
        help: "raise it a little (×1.05)",
    },
    Binding {
        keys: &[(KeyCode::Left, SHIFT), (KeyCode::Char('H'), NONE)],
        label: "Shift+←",
        action: Action::DecreaseFine,
        help: "lower it a little (÷1.05)",
    },
    Binding {
        keys: &[(KeyCode::Char('b'), NONE)],
        label: "b",
        action: Action::ToggleLock,
        help: "lock / free κ_B (follows κ_S)",
    },
    Binding {
        keys: &[(KeyCode::Char('s'), NONE)],
        label: "s",
        action: Action::Snapshot,
        help: "snapshot into the run folder",
    },
    Binding {
        keys: &[(KeyCode::Char('e'), NONE)],
        label: "e",
        action: Action::Export,
        help: "export the results so far",
    },
    Binding {
        keys: &[(KeyCode::Char('c'), NONE)],
        label: "c",
        action: Action::NextCell,
        help: "show the next cell",
    },
    Binding {
        keys: &[(KeyCode::Char('v'), NONE)],
        label: "v",
        action: Action::ToggleSlice,
        help: "suspension slice / one cell",
    },
    Binding {
        keys: &[(KeyCode::Char('['), NONE)],
        label: "[",
        action: Action::SliceDown,
        help: "move the slice −1 in y",
    },
    Binding {
        keys: &[(KeyCode::Char(']'), NONE)],
        label: "]",
        action: Action::SliceUp,
        help: "move the slice +1 in y",
    },
    Binding {
        keys: &[(KeyCode::Char('y'), NONE)],
        label: "y",
        action: Action::SliceToCell,
        help: "slice through the cell shown",
    },
    Binding {
        keys: &[(KeyCode::Char('r'), NONE)],
        label: "r",
        action: Action::Restart,
        help: "restart from the preset",
    },
    Binding {
        keys: &[(KeyCode::Char('p'), NONE)],
        label: "p",
        action: Action::TogglePhase,
        help: "phase panel / cell view",
    },
    Binding {
        keys: &[(KeyCode::Char('w'), NONE)],
        label: "w",
        action: Action::SweepUp,
        help: "sweep γ̇ or κ_S, Ca up",
    },
    Binding {
        keys: &[(KeyCode::Char('W'), NONE)],
        label: "W",
        action: Action::SweepDown,
        help: "sweep γ̇ or κ_S, Ca down",
    },
    Binding {
        keys: &[(KeyCode::Char('+'), NONE), (KeyCode::Char('='), NONE)],
        label: "+",
        action: Action::MorePoints,
        help: "more points in next sweep",
    },
    Binding {
        keys: &[(KeyCode::Char('-'), NONE)],
        label: "-",
        action: Action::FewerPoints,
        help: "fewer points in next sweep",
    },
    Binding {
        keys: &[(KeyCode::Char('x'), NONE)],
        label: "x",
        action: Action::StopSweep,
        help: "stop the sweep",
    },
    Binding {
        keys: &[(KeyCode::Char('o'), NONE)],
        label: "o",
        action: Action::OpenPicker,
        help: "open another preset",
    },
    Binding {
        keys: &[(KeyCode::Char('?'), NONE), (KeyCode::F(1), NONE)],
        label: "?",
        action: Action::ToggleHelp,
        help: "this help",
    },
    Binding {
        keys: &[(KeyCode::Esc, NONE)],
        label: "Esc",
        action: Action::CloseHelp,
        help: "close the help",
    },
    Binding {
        keys: &[(KeyCode::Char('q'), NONE)],
        label: "q",
        action: Action::Quit,
        help: "quit, results kept (exit 0)",
    },
    Binding {
        keys: &[(KeyCode::Char('c'), CTRL)],
        label: "Ctrl-C",
        action: Action::Interrupt,
        help: "snapshot + results (exit 130)",
    },
];

/// The action of a key event, if it has one. Releases are ignored; for character keys the
/// Shift modifier is ignored (`?` arrives with Shift on some terminals), for other keys the
/// modifiers must match exactly.
pub fn action_of(key: KeyEvent) -> Option<Action> {
    if key.kind == KeyEventKind::Release {
        return None;
    }
    let mods = match key.code {
        KeyCode::Char(_) => key.modifiers - SHIFT,
        _ => key.modifiers,
    };
    let mods = mods & (SHIFT | CTRL | KeyModifiers::ALT);
    KEYMAP
        .iter()
        .find(|b| {
            b.keys.iter().any(|(code, m)| {
                let want = match code {
                    KeyCode::Char(_) => *m - SHIFT,
                    _ => *m,
                };
                *code == key.code && want == mods
            })
        })
        .map(|b| b.action)
}
