//! The phase panel: the sweep points of the run, ω̄/γ̇ (▲ Ca up, ▼ down, ● by hand) and Q_>
//! (◆) against Ca*, beside Jeffery's 0.296 and the single cell's crossover (Ca 0.1–0.2).
//! Reads `&App` only.

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::Color;
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{self, Canvas};
use ratatui::widgets::{Block, Borders, Paragraph, Widget};

use super::app::App;
use super::view::{num, Palette};
use crate::io::sweep::{CROSSOVER, JEFFERY};

/// A bordered panel titled `title`, with the countdown of the sweep point under way (if any)
/// as its bottom title.
pub fn panel(app: &App, pal: Palette, title: String) -> Block<'static> {
    let block = Block::default()
        .borders(Borders::ALL)
        .title(Span::styled(title, pal.title()));
    match countdown(app) {
        Some(c) => block.title_bottom(Line::from(Span::styled(c, pal.fg(Color::Yellow)))),
        None => block,
    }
}

/// The countdown of the sweep point under way, for a panel's bottom title.
fn countdown(app: &App) -> Option<String> {
    let s = app.frame.as_ref()?.sweep.as_ref()?;
    let what = if s.settling { "settle" } else { "average" };
    let point = match s.point {
        (k, 0) => format!("point {k}"),
        (k, n) => format!("{k}/{n} {}", s.direction),
    };
    Some(format!(" {point}: {what} {} left ", num(s.remaining)))
}

/// Draws the phase panel into `area`.
pub fn render_phase(app: &App, pal: Palette, area: Rect, buf: &mut Buffer) {
    let block = panel(app, pal, " phase: ▲▼● ω̄/γ̇ ◆ Q_> vs Ca* ".into());
    let inner = block.inner(area);
    let points: Vec<_> = app
        .sweep_points
        .iter()
        .filter(|p| p.ca_eff.is_finite())
        .collect();
    if points.is_empty() || inner.width < 8 || inner.height < 4 {
        block.render(area, buf);
        Paragraph::new(vec![
            Line::raw("no points yet: a change of γ̇ or κ_S"),
            Line::raw("adds one once settled; w / W sweep"),
            Line::styled(format!("Jeffery ω̄/γ̇ {JEFFERY}"), pal.dim()),
        ])
        .render(inner, buf);
        return;
    }
    let x_max = points
        .iter()
        .map(|p| p.ca_eff)
        .fold(CROSSOVER.1 * 1.5, f64::max)
        * 1.1;
    let (y_lo, y_hi) = (-0.05, 1.1);
    let dim = pal.color(Color::DarkGray);
    let omega = pal.fg(Color::Cyan);
    let order = pal.fg(Color::Magenta);
    Canvas::default()
        .block(block)
        .marker(Marker::Braille)
        .x_bounds([0.0, x_max])
        .y_bounds([y_lo, y_hi])
        .paint(|ctx| {
            let line = |x1: f64, y1: f64, x2: f64, y2: f64| canvas::Line {
                x1,
                y1,
                x2,
                y2,
                color: dim,
            };
            ctx.draw(&line(0.0, JEFFERY, x_max, JEFFERY));
            for ca in [CROSSOVER.0, CROSSOVER.1] {
                ctx.draw(&line(ca, y_lo, ca, y_hi));
            }
            ctx.layer();
            let col = x_max / inner.width as f64;
            let j = format!("J {JEFFERY}");
            ctx.print(
                x_max - col * j.len() as f64,
                JEFFERY,
                Line::styled(j, pal.dim()),
            );
            ctx.print(CROSSOVER.0, y_hi, Line::styled("Ca 0.1–0.2", pal.dim()));
            for p in &points {
                let mark = match p.direction.as_str() {
                    "up" => "▲",
                    "down" => "▼",
                    _ => "●",
                };
                if p.order_q.is_finite() {
                    ctx.print(p.ca_eff, p.order_q, Line::styled("◆", order));
                }
                if p.omega_over_shear.is_finite() {
                    ctx.print(p.ca_eff, p.omega_over_shear, Line::styled(mark, omega));
                }
            }
            ctx.print(
                x_max * 0.6,
                y_lo,
                Line::styled(format!("Ca* 0–{}", num(x_max)), pal.dim()),
            );
        })
        .render(area, buf);
}
