//! Rendering: everything here reads `&App` and writes a buffer; no state changes, no I/O.
//!
//! Layout (complete at 80×24; larger terminals get bigger panels and more curves):
//! header · parameter panel | cell cross-section · curves · message line, and a help overlay.

use ratatui::buffer::Buffer;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{self, Canvas};
use ratatui::widgets::{
    Axis, Block, Borders, Chart, Clear, Dataset, GraphType, Paragraph, Widget, Wrap,
};

use super::app::{App, ColorMode, Level, RunState, WINDOW_STRAIN};
use super::keys::KEYMAP;
use crate::runner::StopReason;

/// The curves, in order of preference: (column, title).
const CURVES: &[(&str, &str)] = &[
    ("omega_over_shear", "ω̄/γ̇"),
    ("order_q", "Q_>"),
    ("d_a", "D_a"),
    ("theta_deg", "θ̄ °"),
];

/// Styles for one colour mode: basic named colours, or modifiers only.
#[derive(Clone, Copy)]
pub(super) struct Palette {
    mono: bool,
}

impl Palette {
    fn of(app: &App) -> Palette {
        Palette {
            mono: app.color == ColorMode::NoColor,
        }
    }
    /// A foreground colour, or nothing in mono.
    pub(super) fn fg(&self, c: Color) -> Style {
        if self.mono {
            Style::default()
        } else {
            Style::default().fg(c)
        }
    }
    /// A colour for canvas shapes.
    pub(super) fn color(&self, c: Color) -> Color {
        if self.mono {
            Color::Reset
        } else {
            c
        }
    }
    fn state(&self, s: RunState) -> Style {
        let c = match s {
            RunState::Starting => Color::Yellow,
            RunState::Running => Color::Green,
            RunState::Paused => Color::Yellow,
            RunState::Stopping => Color::Yellow,
            RunState::Finished(StopReason::Unstable) => Color::Red,
            RunState::Finished(_) => Color::Cyan,
        };
        if self.mono {
            Style::default().add_modifier(Modifier::REVERSED | Modifier::BOLD)
        } else {
            Style::default()
                .fg(Color::Black)
                .bg(c)
                .add_modifier(Modifier::BOLD)
        }
    }
    fn level(&self, l: Level) -> Style {
        match (self.mono, l) {
            (_, Level::Info) => Style::default(),
            (true, Level::Good) => Style::default(),
            (true, Level::Warn) => Style::default().add_modifier(Modifier::BOLD),
            (true, Level::Error) => {
                Style::default().add_modifier(Modifier::BOLD | Modifier::REVERSED)
            }
            (false, Level::Good) => Style::default().fg(Color::Green),
            (false, Level::Warn) => Style::default().fg(Color::Yellow),
            (false, Level::Error) => Style::default().fg(Color::Red).add_modifier(Modifier::BOLD),
        }
    }
    pub(super) fn dim(&self) -> Style {
        if self.mono {
            Style::default().add_modifier(Modifier::DIM)
        } else {
            Style::default().fg(Color::DarkGray)
        }
    }
    pub(super) fn title(&self) -> Style {
        Style::default().add_modifier(Modifier::BOLD)
    }
}

/// A number in about four characters of precision: 0.0500, 1.56e-3, 156.
pub fn num(x: f64) -> String {
    let a = x.abs();
    if !x.is_finite() {
        "–".into()
    } else if a == 0.0 {
        "0".into()
    } else if (1e-2..1e4).contains(&a) {
        let d = if a >= 100.0 {
            0
        } else if a >= 10.0 {
            1
        } else if a >= 1.0 {
            2
        } else if a >= 0.1 {
            3
        } else {
            4
        };
        format!("{x:.d$}")
    } else {
        format!("{x:.2e}")
    }
}

/// Renders the whole screen.
pub fn render(app: &App, area: Rect, buf: &mut Buffer) {
    let pal = Palette::of(app);
    let msg_lines = message_height(app, area);
    let slice = !app.phase && super::slice::shows(app);
    let top_h: u16 = if area.height >= 36 && slice {
        (area.height - 2) / 2
    } else if area.height >= 36 {
        (area.height - 2) * 2 / 5
    } else {
        12
    };
    let [header, top, charts, message] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(top_h),
        Constraint::Min(3),
        Constraint::Length(msg_lines),
    ])
    .areas(area);
    render_header(app, pal, header, buf);
    let params_w = (area.width * 45 / 100).clamp(46.min(area.width), 60);
    let [params, cell] =
        Layout::horizontal([Constraint::Length(params_w), Constraint::Min(10)]).areas(top);
    super::params::render_params(app, pal, params, buf);
    if app.phase {
        super::sweep::render_phase(app, pal, cell, buf);
    } else if slice {
        super::slice::render_suspension(app, pal, cell, buf);
    } else {
        render_cell(app, pal, cell, buf);
    }
    render_charts(app, pal, charts, buf);
    render_message(app, pal, message, buf);
    if app.help {
        render_help(app, pal, area, buf);
    }
    if let Some(p) = &app.picker {
        p.render(pal, area, buf);
    }
}

/// The line for work under way off the UI thread, if any.
fn busy_text(app: &App) -> Option<String> {
    app.busy
        .as_ref()
        .map(|(what, secs)| format!("… {what}: {secs} s · q quits"))
}

fn message_text(app: &App) -> Option<String> {
    app.message.as_ref().map(|m| {
        let mark = match m.level {
            Level::Info => "·",
            Level::Good => "✓",
            Level::Warn => "!",
            Level::Error => "✗",
        };
        format!("{mark} {}", m.text)
    })
}

/// Rows of the message line: the message (wrapped, at most 2 or 3 rows), and one more for
/// work under way.
fn message_height(app: &App, area: Rect) -> u16 {
    let max = if area.height >= 32 { 3 } else { 2 };
    let busy = u16::from(app.busy.is_some());
    match message_text(app) {
        Some(t) if area.width > 0 => {
            let n = t.chars().count().div_ceil(area.width as usize).max(1);
            (n as u16).min(max) + busy
        }
        _ => 1 + busy,
    }
}

fn render_header(app: &App, pal: Palette, area: Rect, buf: &mut Buffer) {
    let icon = match app.state {
        RunState::Starting => "…",
        RunState::Running => "▶",
        RunState::Paused => "‖",
        RunState::Stopping => "…",
        RunState::Finished(StopReason::Unstable) => "✗",
        RunState::Finished(_) => "■",
    };
    let mut spans = Vec::new();
    if area.width >= 100 {
        spans.push(Span::styled(
            " rheoscope ",
            Style::default().add_modifier(Modifier::REVERSED),
        ));
    }
    spans.push(Span::styled(format!(" {} ", app.preset), pal.title()));
    spans.push(Span::styled(
        format!(" {icon} {} ", app.state.label()),
        pal.state(app.state),
    ));
    let sep = "  ";
    spans.push(Span::raw(format!(" step {}/{}", app.step, app.total)));
    spans.push(Span::raw(sep));
    spans.push(Span::raw(format!("γ̇t {:.2}", app.strain)));
    spans.push(Span::raw(sep));
    spans.push(Span::raw(format!("{:.0} steps/s", app.steps_per_second)));
    spans.push(Span::raw(sep));
    spans.push(Span::raw(format!("{:.1} MLUPS", app.mlups)));
    if area.width >= 100 {
        spans.push(Span::raw(sep));
        spans.push(Span::styled("? help", pal.dim()));
    }
    Paragraph::new(Line::from(spans)).render(area, buf);
}

pub(super) fn pad(s: &str, w: usize) -> String {
    let n = s.chars().filter(|c| !is_combining(*c)).count();
    if n >= w {
        s.to_string()
    } else {
        format!("{s}{}", " ".repeat(w - n))
    }
}

fn is_combining(c: char) -> bool {
    ('\u{0300}'..='\u{036f}').contains(&c)
}

fn render_cell(app: &App, pal: Palette, area: Rect, buf: &mut Buffer) {
    let (cell, n) = app
        .frame
        .as_ref()
        .map(|f| (f.cell + 1, f.n_cells))
        .unwrap_or((0, 0));
    let title = if n > 0 {
        format!(" cell {cell}/{n} · shear plane x–z ")
    } else {
        " cell ".to_string()
    };
    let block = super::sweep::panel(app, pal, title);
    let inner = block.inner(area);
    let outline = app.frame.as_ref().map(|f| &f.outline[..]).unwrap_or(&[]);
    if outline.is_empty() || inner.width < 4 || inner.height < 3 {
        block.render(area, buf);
        let text = if n == 0 && app.frame.is_some() {
            "no cells in this scene"
        } else {
            "waiting for the first frame…"
        };
        Paragraph::new(text).render(inner, buf);
        return;
    }
    // Braille dots are about square: 2 per column, 4 per row, a row twice as tall as a column.
    let e = if app.extent > 0.0 { app.extent } else { 5.0 };
    let r = inner.width as f64 / (2.0 * inner.height as f64);
    let (hx, hz) = if r >= 1.0 { (e * r, e) } else { (e, e / r) };
    // Room for the walls' rows above and below the cell.
    let hz = hz * (1.0 + 2.0 / inner.height as f64);
    let wall = pal.fg(Color::Blue);
    let body = pal.color(Color::Red);
    let cross = pal.color(Color::DarkGray);
    Canvas::default()
        .block(block)
        .marker(Marker::Braille)
        .x_bounds([-hx, hx])
        .y_bounds([-hz, hz])
        .paint(|ctx| {
            let line = |x1: f64, y1: f64, x2: f64, y2: f64, color: Color| canvas::Line {
                x1,
                y1,
                x2,
                y2,
                color,
            };
            let c = e * 0.06;
            ctx.draw(&line(-c, 0.0, c, 0.0, cross));
            ctx.draw(&line(0.0, -c, 0.0, c, cross));
            for s in outline {
                ctx.draw(&line(s[0][0], s[0][1], s[1][0], s[1][1], body));
            }
            ctx.layer();
            // The walls: the top one moves towards +x, the bottom one towards −x.
            let col = 2.0 * hx / inner.width as f64;
            let at = |t: &str| -(t.chars().count() as f64) * col / 2.0;
            let top = "top wall ───→ +x";
            let bottom = "−x ←─── bottom wall";
            ctx.print(at(top), hz, Line::from(Span::styled(top, wall)));
            ctx.print(at(bottom), -hz, Line::from(Span::styled(bottom, wall)));
        })
        .render(area, buf);
}

fn chart_columns(app: &App) -> Vec<(String, String)> {
    let cells: Vec<(String, String)> = CURVES
        .iter()
        .filter(|(c, _)| app.column(c).is_some())
        .map(|(c, t)| (c.to_string(), t.to_string()))
        .collect();
    if !cells.is_empty() {
        return cells;
    }
    app.columns
        .iter()
        .take(4)
        .map(|c| (c.clone(), c.clone()))
        .collect()
}

fn render_charts(app: &App, pal: Palette, area: Rect, buf: &mut Buffer) {
    let cols = chart_columns(app);
    if cols.is_empty() {
        let b = Block::default().borders(Borders::ALL).title(" curves ");
        let inner = b.inner(area);
        b.render(area, buf);
        let text = if app.state == RunState::Starting {
            "building the scene (packing the cells)…"
        } else {
            "no time series in this scene"
        };
        Paragraph::new(text).render(inner, buf);
        return;
    }
    let areas: Vec<Rect> = if area.width >= 160 && cols.len() >= 4 {
        Layout::horizontal([Constraint::Ratio(1, 4); 4])
            .split(area)
            .to_vec()
    } else if area.height >= 16 && area.width >= 100 && cols.len() >= 3 {
        let [a, b] = Layout::vertical([Constraint::Ratio(1, 2); 2]).areas(area);
        let mut v = Layout::horizontal([Constraint::Ratio(1, 2); 2])
            .split(a)
            .to_vec();
        v.extend(
            Layout::horizontal([Constraint::Ratio(1, 2); 2])
                .split(b)
                .iter(),
        );
        v
    } else {
        let n = cols.len().min(2) as u32;
        Layout::horizontal(vec![Constraint::Ratio(1, n); n as usize])
            .split(area)
            .to_vec()
    };
    let colors = [Color::Cyan, Color::Magenta, Color::Green, Color::Blue];
    for (k, (rect, (col, title))) in areas.iter().zip(cols.iter()).enumerate() {
        render_chart(app, pal, col, title, colors[k % 4], *rect, buf);
    }
}

fn render_chart(
    app: &App,
    pal: Palette,
    col: &str,
    title: &str,
    color: Color,
    area: Rect,
    buf: &mut Buffer,
) {
    let mut data = app.series(col);
    let last = app.last(col);
    let head = format!(" {title} {} ", last.map(num).unwrap_or_else(|| "–".into()));
    // A window of the latest WINDOW_STRAIN that scrolls; the preset's length shows within it.
    let newest = app.strain.max(data.last().map(|d| d.0).unwrap_or(0.0));
    let first = app.samples.front().map(|s| s.strain).unwrap_or(0.0);
    let x0 = first.max(newest - WINDOW_STRAIN);
    data.retain(|p| p.0 >= x0);
    let mark = app.mark.filter(|m| *m > x0 && *m - x0 <= WINDOW_STRAIN);
    let x1 = newest.max(x0 + 0.5).max(mark.unwrap_or(0.0));
    let mut block = Block::default()
        .borders(Borders::ALL)
        .title(Span::styled(head, pal.title().patch(pal.fg(color))));
    let inner = block.inner(area);
    let with_axes = inner.height >= 10;
    if !with_axes {
        block = block.title_bottom(
            Line::from(Span::styled(
                format!(" γ̇t {}–{} ", num(x0), num(x1)),
                pal.dim(),
            ))
            .right_aligned(),
        );
    }
    if data.is_empty() {
        let inner = block.inner(area);
        block.render(area, buf);
        Paragraph::new("waiting for samples…").render(inner, buf);
        return;
    }
    // At most about two points per braille column.
    let budget = (inner.width as usize * 4).max(8);
    if data.len() > budget {
        let stride = data.len().div_ceil(budget);
        let lastp = *data.last().expect("not empty");
        data = data.into_iter().step_by(stride).collect();
        data.push(lastp);
    }
    let (mut lo, mut hi) = data
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    let span = (hi - lo).max(1e-3 * lo.abs().max(hi.abs())).max(1e-9);
    lo -= 0.08 * span;
    hi += 0.08 * span;
    if hi - lo < 1e-9 {
        hi = lo + 1e-9;
    }
    let marks: Vec<[(f64, f64); 2]> = app
        .change_points
        .iter()
        .filter(|x| **x >= x0 && **x <= x1)
        .map(|x| [(*x, lo), (*x, hi)])
        .collect();
    let end: Vec<[(f64, f64); 2]> = mark.iter().map(|x| [(*x, lo), (*x, hi)]).collect();
    let mut sets: Vec<Dataset> = marks
        .iter()
        .map(|m| {
            Dataset::default()
                .marker(Marker::Dot)
                .graph_type(GraphType::Line)
                .style(pal.fg(Color::Yellow))
                .data(m)
        })
        .chain(end.iter().map(|m| {
            Dataset::default()
                .marker(Marker::Dot)
                .graph_type(GraphType::Line)
                .style(pal.dim())
                .data(m)
        }))
        .collect();
    sets.push(
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(pal.fg(color))
            .data(&data),
    );
    let mut x_axis = Axis::default().bounds([x0, x1]);
    let mut y_axis = Axis::default().bounds([lo, hi]);
    if with_axes {
        x_axis = x_axis
            .labels([Span::raw(num(x0)), Span::raw(format!("γ̇t {}", num(x1)))])
            .style(pal.dim());
        y_axis = y_axis
            .labels([Span::raw(num(lo)), Span::raw(num(hi))])
            .style(pal.dim());
    } else {
        y_axis = y_axis
            .labels([Span::raw(num(lo)), Span::raw(num(hi))])
            .style(pal.dim());
    }
    Chart::new(sets)
        .block(block)
        .x_axis(x_axis)
        .y_axis(y_axis)
        .legend_position(None)
        .render(area, buf);
}

fn render_message(app: &App, pal: Palette, area: Rect, buf: &mut Buffer) {
    let mut area = area;
    if let Some(b) = busy_text(app) {
        let [top, rest] = Layout::vertical([Constraint::Length(1), Constraint::Min(0)]).areas(area);
        Paragraph::new(Line::from(Span::styled(b, pal.level(Level::Warn)))).render(top, buf);
        area = rest;
    }
    let line = match (&app.message, message_text(app)) {
        (Some(m), Some(t)) => Line::from(Span::styled(t, pal.level(m.level))),
        _ => Line::from(Span::styled(
            "space pause  ↑↓ choose  ←→ change  b lock  s snapshot  e export  r restart  ? help  q quit",
            pal.dim(),
        )),
    };
    Paragraph::new(line)
        .wrap(Wrap { trim: false })
        .render(area, buf);
}

fn render_help(app: &App, pal: Palette, area: Rect, buf: &mut Buffer) {
    let key = pal.title().patch(pal.fg(Color::Cyan));
    let mut lines: Vec<Line> = if area.height as usize >= KEYMAP.len() + 8 {
        KEYMAP
            .iter()
            .map(|b| {
                Line::from(vec![
                    Span::styled(format!("{:>8}  ", b.label), key),
                    Span::raw(b.help),
                ])
            })
            .collect()
    } else {
        // Two columns of keys when one does not fit.
        let half = KEYMAP.len().div_ceil(2);
        (0..half)
            .map(|i| {
                let mut spans = Vec::new();
                for b in [KEYMAP.get(i), KEYMAP.get(i + half)].into_iter().flatten() {
                    spans.push(Span::styled(format!("{:>7} ", b.label), key));
                    spans.push(Span::raw(pad(b.help, 29)));
                }
                Line::from(spans)
            })
            .collect()
    };
    let notes = [
        "± editable while running: γ̇, κ_S, κ_B, sample interval; rest read-only",
        "a value shows once the solver applied it; • marks changes on curves",
    ];
    if area.height as usize >= lines.len() + notes.len() + 6 {
        lines.push(Line::raw(""));
    }
    lines.extend(notes.iter().map(|n| Line::styled(*n, pal.dim())));
    lines.push(Line::from(vec![
        Span::raw("run folder: "),
        Span::styled(app.run_dir.display().to_string(), pal.fg(Color::Green)),
    ]));
    let w = area.width.saturating_sub(4).min(76);
    let h = (lines.len() as u16 + 2).min(area.height.saturating_sub(2));
    let x = area.x + (area.width.saturating_sub(w)) / 2;
    let y = area.y + (area.height.saturating_sub(h)) / 2;
    let rect = Rect::new(x, y, w, h);
    Clear.render(rect, buf);
    let block = Block::default()
        .borders(Borders::ALL)
        .title(Span::styled(" keys — ? or Esc closes ", pal.title()));
    Paragraph::new(lines)
        .block(block)
        .wrap(Wrap { trim: false })
        .render(rect, buf);
}
