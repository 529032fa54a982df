//! The whole suspension in view: the slice of every cell in the shear plane x–z at one y, with
//! the walls, the cell shown filled; beside it the layer profiles Ht(z) and u_x(z), on the
//! slice's z scale. The solver cuts the cells (`runner::SliceView`); here are its keys and
//! its drawing, which read `&App` only.

use ratatui::buffer::Buffer;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::Color;
use ratatui::symbols::Marker;
use ratatui::text::Span;
use ratatui::widgets::canvas::{self, Canvas, Context, Points};
use ratatui::widgets::{Paragraph, Widget};

use super::app::{App, Effect, Level};
use super::keys::Action;
use super::view::{num, Palette};
use crate::observe::slice::Segment;
use crate::runner::{Command, Frame, SliceView};

/// Lattice spacings the slice moves per `[` or `]`.
pub const SLICE_STEP: f64 = 1.0;

/// What the user chose about the slice.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SliceChoice {
    /// The one-cell view instead of the slice, in a scene with several cells.
    pub one_cell: bool,
    /// The plane asked for and not yet shown (None: the solver's).
    pub asked: Option<f64>,
}

/// Whether the panel shows the slice: a frame carries one and the one-cell view is not chosen.
pub fn shows(app: &App) -> bool {
    !app.slice.one_cell && app.frame.as_ref().is_some_and(|f| f.slice.is_some())
}

impl App {
    /// Carries out a slice key.
    pub(super) fn slice_key(&mut self, action: Action) -> Vec<Effect> {
        let Some((s, centroid, cell)) = self
            .frame
            .as_ref()
            .and_then(|f| Some((f.slice.clone()?, f.centroid, f.cell)))
        else {
            let why = if self.frame.as_ref().is_some_and(|f| f.n_cells <= 1) {
                "the slice shows scenes with several cells; this one has one or none"
            } else {
                "no slice yet: wait for the first frame"
            };
            self.say(Level::Info, why);
            return vec![];
        };
        if action == Action::ToggleSlice {
            self.slice.one_cell = !self.slice.one_cell && !self.phase;
            self.phase = false;
            return vec![];
        }
        if !self.running() {
            self.say(Level::Info, "the run has ended: r starts it again");
            return vec![];
        }
        let ly = s.size[1];
        let base = self.slice.asked.unwrap_or(s.y);
        let y = match action {
            Action::SliceDown => base - SLICE_STEP,
            Action::SliceUp => base + SLICE_STEP,
            _ => {
                let y = centroid[1].rem_euclid(ly);
                self.say(
                    Level::Info,
                    format!("slice through cell {} at y {y:.1}", cell + 1),
                );
                y
            }
        }
        .rem_euclid(ly);
        self.slice.asked = Some(y);
        self.slice.one_cell = false;
        self.phase = false;
        vec![Effect::Send(Command::Slice(y))]
    }

    /// A frame arrived: the plane asked for is shown once it carries it.
    pub(super) fn slice_shown(&mut self, f: &Frame) {
        let shown = f.slice.as_ref().map(|s| s.y);
        if shown.is_some() && shown == self.slice.asked {
            self.slice.asked = None;
        }
    }
}

/// The x of the crossings of the segments with the line z = `z`, sorted.
fn crossings(segs: &[Segment], z: f64) -> Vec<f64> {
    let mut xs: Vec<f64> = segs
        .iter()
        .filter(|s| (s[0][1] <= z) != (s[1][1] <= z))
        .map(|s| {
            let t = (z - s[0][1]) / (s[1][1] - s[0][1]);
            s[0][0] + t * (s[1][0] - s[0][0])
        })
        .filter(|x| x.is_finite())
        .collect();
    xs.sort_by(f64::total_cmp);
    xs
}

/// Points filling the closed sections `segs` (even–odd) on a grid of spacing (dx, dz) from
/// (0, 0) to `size`: the fill of the cell shown, which tells it apart without colours too.
pub fn fill(segs: &[Segment], size: [f64; 2], dx: f64, dz: f64) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    if !(dx > 0.0 && dz > 0.0) {
        return out;
    }
    let rows = (size[1] / dz).ceil().min(4096.0) as usize;
    for j in 0..rows {
        let z = (j as f64 + 0.5) * dz;
        for pair in crossings(segs, z).chunks_exact(2) {
            let i0 = (pair[0] / dx - 0.5).ceil().max(0.0);
            let i1 = (pair[1] / dx - 0.5).floor().min(size[0] / dx);
            let mut i = i0;
            while i <= i1 {
                out.push(((i + 0.5) * dx, z));
                i += 1.0;
            }
        }
    }
    out
}

/// Draws the suspension panel into `area`: title, the slice, and the profiles beside it when
/// they fit (narrow below 120 columns).
pub(super) fn render_suspension(app: &App, pal: Palette, area: Rect, buf: &mut Buffer) {
    let Some((f, s)) = app
        .frame
        .as_ref()
        .and_then(|f| Some((f, f.slice.as_deref()?)))
    else {
        return;
    };
    let wide = area.width >= 50;
    let off = s.cells.get(f.cell).is_none_or(|c| c.is_empty());
    let title = if wide {
        format!(
            " suspension · slice y {:.1} · cell {}/{} {}",
            s.y,
            f.cell + 1,
            f.n_cells,
            if off {
                "(not in this plane) "
            } else {
                "(filled) "
            }
        )
    } else {
        format!(
            " y {:.1} · cell {}/{}{} ",
            s.y,
            f.cell + 1,
            f.n_cells,
            if off { " off" } else { "" }
        )
    };
    let block = super::sweep::panel(app, pal, title);
    let inner = block.inner(area);
    block.render(area, buf);
    if inner.width < 6 || inner.height < 4 {
        return;
    }
    // A label row on top; an axis row below once there is room.
    let axis = inner.height >= 14;
    let [labels, body, bottom] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Min(1),
        Constraint::Length(u16::from(axis)),
    ])
    .areas(inner);
    // Braille dots are about square: the box keeps its aspect, within the room left.
    let [lx, _, lz] = s.size;
    let prof = f.profiles.as_deref().filter(|_| inner.width >= 24);
    let pw: u16 = match prof {
        None => 0,
        Some(_) if wide => ((inner.width / 4).clamp(6, 20)) * 2 + 2,
        Some(_) => 14,
    };
    let want = (2.0 * body.height as f64 * lx / lz).round() as u16;
    let sw = want.clamp(6, inner.width.saturating_sub(pw).max(6));
    let [slice_r, _, prof_r] = Layout::horizontal([
        Constraint::Length(sw),
        Constraint::Length(1),
        Constraint::Min(0),
    ])
    .areas(body);
    let [slice_l, _, prof_l] = Layout::horizontal([
        Constraint::Length(sw),
        Constraint::Length(1),
        Constraint::Min(0),
    ])
    .areas(labels);
    let [slice_b, _, prof_b] = Layout::horizontal([
        Constraint::Length(sw),
        Constraint::Length(1),
        Constraint::Min(0),
    ])
    .areas(bottom);
    let wall = pal.fg(Color::Blue);
    let top = if sw >= 16 {
        "top wall ───→ +x"
    } else {
        "wall → +x"
    };
    Paragraph::new(Span::styled(top, wall)).render(slice_l, buf);
    if axis {
        let low = if sw >= 19 {
            "−x ←─── bottom wall"
        } else {
            "−x ← wall"
        };
        Paragraph::new(Span::styled(low, wall)).render(slice_b, buf);
    }
    draw_slice(f, s, pal, slice_r, buf);
    if let Some(p) = prof {
        let [ht_r, ux_r] = Layout::horizontal([Constraint::Ratio(1, 2); 2]).areas(prof_r);
        let [ht_l, ux_l] = Layout::horizontal([Constraint::Ratio(1, 2); 2]).areas(prof_l);
        let [ht_b, ux_b] = Layout::horizontal([Constraint::Ratio(1, 2); 2]).areas(prof_b);
        let box_ht = f.params.hematocrit.unwrap_or(f64::NAN);
        let (ht_t, ux_t) = if wide {
            (
                format!("Ht(z) {}", num(mean(&p.ht))),
                format!("u_x(z) ±{}", num(p.wall_speed)),
            )
        } else {
            ("Ht".to_string(), "u_x".to_string())
        };
        Paragraph::new(Span::styled(ht_t, pal.fg(Color::Magenta))).render(ht_l, buf);
        Paragraph::new(Span::styled(ux_t, pal.fg(Color::Cyan))).render(ux_l, buf);
        if axis {
            Paragraph::new(Span::styled("0    1", pal.dim())).render(ht_b, buf);
            Paragraph::new(Span::styled("−U  0  U", pal.dim())).render(ux_b, buf);
        }
        let ht_mean = p.mean.as_ref().map(|m| &m.0[..]);
        let ux_mean = p.mean.as_ref().map(|m| &m.1[..]);
        let u = if p.wall_speed.abs() > 0.0 {
            p.wall_speed.abs()
        } else {
            1.0
        };
        let ht_ref = [(box_ht, 0.0), (box_ht, lz)];
        let ux_ref = [(-u, 0.0), (u, lz)];
        let ht = Profile {
            now: &p.ht,
            mean: ht_mean,
            reference: &ht_ref,
            bounds: [0.0, 1.0],
            color: Color::Magenta,
        };
        ht.draw(pal, lz, ht_r, buf);
        let ux = Profile {
            now: &p.ux,
            mean: ux_mean,
            reference: &ux_ref,
            bounds: [-1.1 * u, 1.1 * u],
            color: Color::Cyan,
        };
        ux.draw(pal, lz, ux_r, buf);
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The slice: walls at z = 0 and z = L_z, every cell's section clipped to the box (a cell
/// across x = 0 or L_x shows wrapped), the cell shown filled.
fn draw_slice(f: &Frame, s: &SliceView, pal: Palette, area: Rect, buf: &mut Buffer) {
    let [lx, _, lz] = s.size;
    let (dx, dz) = (
        lx / (2.0 * area.width.max(1) as f64),
        lz / (4.0 * area.height.max(1) as f64),
    );
    let body = pal.color(Color::Red);
    let shown = pal.color(Color::Yellow);
    let wall = pal.color(Color::Blue);
    let filled = s
        .cells
        .get(f.cell)
        .map(|c| fill(c, [lx, lz], dx, dz))
        .unwrap_or_default();
    let line = |p: [[f64; 2]; 2], color: Color| canvas::Line {
        x1: p[0][0],
        y1: p[0][1],
        x2: p[1][0],
        y2: p[1][1],
        color,
    };
    Canvas::default()
        .marker(Marker::Braille)
        .x_bounds([0.0, lx])
        .y_bounds([0.0, lz])
        .paint(|ctx: &mut Context| {
            for (k, c) in s.cells.iter().enumerate() {
                let color = if k == f.cell { shown } else { body };
                for seg in c {
                    ctx.draw(&line(*seg, color));
                }
            }
            ctx.draw(&Points {
                coords: &filled,
                color: shown,
            });
            ctx.layer();
            ctx.draw(&line([[0.0, 0.0], [lx, 0.0]], wall));
            ctx.draw(&line([[0.0, lz], [lx, lz]], wall));
        })
        .render(area, buf);
}

/// One layer profile against z: now (a line), the average since the warm-up (dots) and a
/// reference (dim): the box's Ht, or the Couette line −U…U.
struct Profile<'a> {
    now: &'a [f64],
    mean: Option<&'a [f64]>,
    reference: &'a [(f64, f64); 2],
    bounds: [f64; 2],
    color: Color,
}

impl Profile<'_> {
    fn draw(&self, pal: Palette, lz: f64, area: Rect, buf: &mut Buffer) {
        if area.width == 0 || area.height == 0 {
            return;
        }
        let pts = |v: &[f64]| -> Vec<(f64, f64)> {
            v.iter()
                .enumerate()
                .filter(|(_, x)| x.is_finite())
                .map(|(k, x)| (*x, k as f64 + 0.5))
                .collect()
        };
        let now = pts(self.now);
        let mean = self.mean.map(pts).unwrap_or_default();
        let (color, dim) = (pal.color(self.color), pal.color(Color::DarkGray));
        let r = self.reference;
        Canvas::default()
            .marker(Marker::Braille)
            .x_bounds(self.bounds)
            .y_bounds([0.0, lz])
            .paint(|ctx: &mut Context| {
                if r[0].0.is_finite() {
                    ctx.draw(&canvas::Line::new(r[0].0, r[0].1, r[1].0, r[1].1, dim));
                }
                ctx.draw(&Points {
                    coords: &mean,
                    color: dim,
                });
                ctx.layer();
                for w in now.windows(2) {
                    ctx.draw(&canvas::Line::new(w[0].0, w[0].1, w[1].0, w[1].1, color));
                }
            })
            .render(area, buf);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square polygon of side 2 centred at (c, c).
    fn square(c: f64) -> Vec<Segment> {
        let p = [
            [c - 1.0, c - 1.0],
            [c + 1.0, c - 1.0],
            [c + 1.0, c + 1.0],
            [c - 1.0, c + 1.0],
        ];
        (0..4).map(|k| [p[k], p[(k + 1) % 4]]).collect()
    }

    /// The fill of a closed section covers its inside on the grid and nothing outside it: a
    /// 2 × 2 square on a grid of 0.25 gets 8 × 8 points, all inside.
    #[test]
    fn fill_covers_the_inside_only() {
        let pts = fill(&square(5.0), [10.0, 10.0], 0.25, 0.25);
        assert_eq!(pts.len(), 64);
        assert!(pts
            .iter()
            .all(|(x, z)| (4.0..=6.0).contains(x) && (4.0..=6.0).contains(z)));
        // Two squares: both filled; a degenerate grid: nothing, no panic.
        let mut two = square(2.0);
        two.extend(square(7.0));
        assert_eq!(fill(&two, [10.0, 10.0], 0.25, 0.25).len(), 128);
        assert!(fill(&two, [10.0, 10.0], 0.0, 0.25).is_empty());
        assert!(fill(&two, [10.0, 10.0], f64::NAN, 0.25).is_empty());
    }

    /// A section reaching past the box is filled within the box only.
    #[test]
    fn fill_stays_in_the_box() {
        let pts = fill(&square(0.5), [10.0, 10.0], 0.25, 0.25);
        assert!(pts.iter().all(|(x, _)| *x >= 0.0));
        assert_eq!(pts.len(), 6 * 6);
    }
}
