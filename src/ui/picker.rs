//! The preset picker: the built-in presets, the `presets/*.toml` files of the current folder
//! and a typed path. Enter opens the choice (the session checks it, ends the current run into
//! its folder and builds the new one in the background); Esc closes the picker.

use ratatui::buffer::Buffer;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use ratatui::layout::Rect;
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph, Widget};

use super::view::Palette;

/// What a key in the picker asks for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PickerKey {
    /// Nothing beyond the picker's own state.
    Stay,
    /// Close the picker.
    Close,
    /// Open this preset (name or path).
    Open(String),
    /// Ctrl-C: interrupt the session.
    Interrupt,
}

/// The picker's state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Picker {
    /// Preset names and paths; the typed path is the row after them.
    pub entries: Vec<String>,
    /// The selected row (`entries.len()`: the typed path).
    pub selected: usize,
    /// The path typed so far.
    pub path: String,
}

impl Picker {
    /// The built-in presets, then the `presets/*.toml` files of the current folder that are
    /// not built in.
    pub fn discover() -> Picker {
        let mut entries: Vec<String> = crate::preset::BUILTIN
            .iter()
            .map(|(n, _)| n.to_string())
            .collect();
        let mut files: Vec<String> = std::fs::read_dir("presets")
            .map(|d| {
                d.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                    .filter(|p| {
                        let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned());
                        !stem.is_some_and(|s| entries.contains(&s))
                    })
                    .map(|p| p.display().to_string())
                    .collect()
            })
            .unwrap_or_default();
        files.sort();
        entries.extend(files);
        Picker {
            entries,
            selected: 0,
            path: String::new(),
        }
    }

    /// Handles a key: ↑↓ choose, Enter opens, Esc closes, typing edits the path.
    pub fn key(&mut self, k: KeyEvent) -> PickerKey {
        if k.kind == KeyEventKind::Release {
            return PickerKey::Stay;
        }
        let rows = self.entries.len() + 1;
        match k.code {
            KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => {
                PickerKey::Interrupt
            }
            KeyCode::Esc => PickerKey::Close,
            KeyCode::Up => {
                self.selected = (self.selected + rows - 1) % rows;
                PickerKey::Stay
            }
            KeyCode::Down => {
                self.selected = (self.selected + 1) % rows;
                PickerKey::Stay
            }
            KeyCode::Enter => match self.entries.get(self.selected) {
                Some(e) => PickerKey::Open(e.clone()),
                None if !self.path.trim().is_empty() => PickerKey::Open(self.path.trim().into()),
                None => PickerKey::Stay,
            },
            KeyCode::Backspace => {
                self.path.pop();
                self.selected = self.entries.len();
                PickerKey::Stay
            }
            KeyCode::Char(c) if !k.modifiers.contains(KeyModifiers::CONTROL) => {
                self.path.push(c);
                self.selected = self.entries.len();
                PickerKey::Stay
            }
            _ => PickerKey::Stay,
        }
    }

    /// Draws the picker over `area`.
    pub(super) fn render(&self, pal: Palette, area: Rect, buf: &mut Buffer) {
        let w = area.width.saturating_sub(4).min(64);
        let h = area
            .height
            .saturating_sub(2)
            .min(self.entries.len() as u16 + 5);
        let rect = Rect::new(
            area.x + area.width.saturating_sub(w) / 2,
            area.y + area.height.saturating_sub(h) / 2,
            w,
            h,
        );
        Clear.render(rect, buf);
        let block = Block::default()
            .borders(Borders::ALL)
            .title(Span::styled(" open a preset — Esc closes ", pal.title()));
        let inner = block.inner(rect);
        block.render(rect, buf);
        // The typed path first, then the presets that fit, scrolled to keep the selection in
        // view; the hint takes the last row.
        let row = |text: String, selected: bool, style: Style| {
            let style = if selected {
                Style::default().add_modifier(Modifier::REVERSED)
            } else {
                style
            };
            Line::styled(text, style)
        };
        let n = self.entries.len();
        let mut lines = vec![row(
            format!("  path: {}_", self.path),
            self.selected == n,
            pal.fg(Color::Green),
        )];
        let room = (inner.height as usize).saturating_sub(2).max(1);
        let at = self.selected.min(n.saturating_sub(1));
        let first = at.saturating_sub(room - 1).min(n.saturating_sub(room));
        lines.extend((first..n.min(first + room)).map(|i| {
            row(
                format!("  {}", self.entries[i]),
                i == self.selected,
                Style::default(),
            )
        }));
        lines.push(Line::styled(
            "↑↓ choose · type a path · Enter: end this run, open",
            pal.dim(),
        ));
        Paragraph::new(lines).render(inner, buf);
    }
}
