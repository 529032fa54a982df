//! The parameter panel: the editable parameters (± marks, … while a change is in flight)
//! and the derived ones, lattice values beside physical ones when the preset has `[units]`.

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph, Widget};

use super::app::{App, Param, EDITABLE};
use super::view::{num, pad, Palette};

/// One parameter row: selection mark, edit mark, name, lattice value, physical value, extra.
struct Row {
    param: Option<Param>,
    name: String,
    value: String,
    physical: String,
    extra: String,
}

fn param_rows(app: &App) -> Vec<Row> {
    let Some(p) = app.params() else {
        return Vec::new();
    };
    let opt = |x: Option<f64>| x.map(num).unwrap_or_else(|| "–".into());
    let mut rows = vec![Row {
        param: Some(Param::ShearRate),
        name: "shear rate γ̇".into(),
        value: num(p.shear_rate),
        physical: p
            .shear_rate_unit
            .map(|u| format!("{} 1/s", num(p.shear_rate * u)))
            .unwrap_or_default(),
        extra: String::new(),
    }];
    if p.ca.is_some() {
        rows.push(Row {
            param: None,
            name: "  Ca".into(),
            value: opt(p.ca),
            physical: format!("Ca* {}", opt(p.ca_eff)),
            extra: String::new(),
        });
    }
    rows.push(Row {
        param: Some(Param::KappaS),
        name: "κ_S shear".into(),
        value: opt(p.kappa_s),
        physical: match (p.kappa_s, p.kappa_s_unit) {
            (Some(k), Some(u)) => format!("{} µN/m", num(k * u * 1e6)),
            _ => String::new(),
        },
        extra: String::new(),
    });
    rows.push(Row {
        param: None,
        name: "  κ_B/κ_S r²".into(),
        value: opt(p.reduced_bending),
        physical: String::new(),
        extra: String::new(),
    });
    rows.push(Row {
        param: Some(Param::KappaB),
        name: "κ_B bending".into(),
        value: opt(p.kappa_b),
        physical: String::new(),
        extra: if app.lock_bending {
            "locked".into()
        } else {
            "free".into()
        },
    });
    rows.push(Row {
        param: None,
        name: "haematocrit".into(),
        value: p
            .hematocrit
            .map(|h| format!("{:.2} %", 100.0 * h))
            .unwrap_or_else(|| "–".into()),
        physical: String::new(),
        extra: String::new(),
    });
    rows.push(Row {
        param: None,
        name: "τ".into(),
        value: format!("{:.3}", p.tau),
        physical: String::new(),
        extra: String::new(),
    });
    rows.push(Row {
        param: None,
        name: "wall Mach".into(),
        value: num(p.wall_mach),
        physical: String::new(),
        extra: String::new(),
    });
    rows.push(Row {
        param: None,
        name: "kernel".into(),
        value: p.kernel.clone(),
        physical: String::new(),
        extra: String::new(),
    });
    rows.push(Row {
        param: Some(Param::SampleEvery),
        name: "sample every".into(),
        value: format!("{}", p.sample_every),
        physical: "steps".into(),
        extra: String::new(),
    });
    rows
}

pub(super) fn render_params(app: &App, pal: Palette, area: Rect, buf: &mut Buffer) {
    let block = Block::default()
        .borders(Borders::ALL)
        .title(Span::styled(" parameters ", pal.title()))
        .title(Span::styled("± editable ", pal.dim()).into_right_aligned_line());
    let inner = block.inner(area);
    block.render(area, buf);
    let rows = param_rows(app);
    if rows.is_empty() {
        Paragraph::new("waiting for the first frame…").render(inner, buf);
        return;
    }
    let sel = app.selected_param();
    let lines: Vec<Line> = rows
        .iter()
        .map(|r| {
            let selected = r.param == Some(sel);
            let edit = match r.param {
                Some(p) => {
                    let i = EDITABLE.iter().position(|e| *e == p).unwrap_or(0);
                    if app.pending[i].is_some() {
                        "…"
                    } else {
                        "±"
                    }
                }
                None => " ",
            };
            let mark = if selected { "▶" } else { " " };
            let row_style = if selected {
                Style::default().add_modifier(Modifier::REVERSED)
            } else {
                Style::default()
            };
            let value_style = if r.param.is_some() {
                pal.fg(Color::Cyan).add_modifier(Modifier::BOLD)
            } else {
                Style::default()
            };
            let mut spans = vec![
                Span::raw(format!("{mark}{edit} ")),
                Span::raw(pad(&r.name, 13)),
                Span::styled(pad(&r.value, 9), value_style),
                Span::raw(" "),
                Span::styled(pad(&r.physical, 12), pal.fg(Color::Green)),
            ];
            if !r.extra.is_empty() {
                let st = if r.extra == "locked" {
                    pal.fg(Color::Yellow)
                } else {
                    pal.dim()
                };
                spans.push(Span::styled(r.extra.clone(), st));
            }
            Line::from(spans).style(row_style)
        })
        .collect();
    let mut lines = lines;
    if inner.height as usize >= lines.len() + 3 {
        lines.push(Line::raw(""));
        lines.push(Line::styled(
            " ↑↓ choose · ←→ ×1.25 · Shift+←→ ×1.05",
            pal.dim(),
        ));
        lines.push(Line::styled(
            " values show once the solver applied them",
            pal.dim(),
        ));
    }
    Paragraph::new(lines).render(inner, buf);
}
