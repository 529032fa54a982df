//! Plots in PNG and SVG with plotters: panels of line series, non-finite points left out (the
//! line breaks there). PNG text needs a font registered from bytes: DejaVu Sans ships in
//! `assets/fonts/` with its licence and is compiled in.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are compiled in and known good; a failure would only lose PNG text.
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

/// One line of a panel.
#[derive(Clone, Debug)]
pub struct Line {
    /// Legend label (empty: no legend entry).
    pub label: String,
    /// Points (x, y); non-finite ones are skipped and break the line.
    pub points: Vec<(f64, f64)>,
    /// Dashed (a reference line) rather than solid.
    pub dashed: bool,
}

/// One panel: a title, axis labels and lines.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Title above the panel.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// The lines.
    pub lines: Vec<Line>,
}

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.05 * span
    } else if lo != 0.0 {
        0.1 * lo.abs()
    } else {
        1.0
    };
    (lo - pad, hi + pad)
}

/// A tick label with enough digits to tell ticks `span` apart.
fn tick(v: f64, span: f64) -> String {
    let scale = v.abs().max(span.abs());
    if scale == 0.0 || !scale.is_finite() {
        return format!("{v}");
    }
    // Decimal places needed to resolve about a tenth of the span.
    let places = (-(span.abs() / 10.0).log10()).ceil().max(0.0) as usize;
    if (1e-3..1e5).contains(&scale) && places <= 6 {
        format!("{v:.places$}")
    } else {
        let sig = ((scale / (span.abs() / 10.0)).log10().ceil().max(1.0) as usize + 1).min(9);
        format!("{v:.prec$e}", prec = sig.saturating_sub(1))
    }
}

const COLOURS: [RGBColor; 7] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];

/// How a figure is drawn: the defaults are linear axes and bare lines.
#[derive(Clone, Copy, Debug, Default)]
pub struct Style {
    /// Logarithmic x axis (points with x ≤ 0 are left out).
    pub log_x: bool,
    /// A marker at every point of a solid line (data rather than a curve).
    pub markers: bool,
}

/// A tick label of a log10 axis position: the value 10^v to two significant digits.
fn log_tick(v: f64) -> String {
    let x = 10f64.powf(v);
    let places = (1.0 - x.log10().floor()).max(0.0) as usize;
    format!("{x:.places$}")
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[Panel],
    cols: usize,
    style: Style,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| format!("{e:?}");
    // A log axis is drawn as a linear axis of log10 x with 10^v tick labels.
    let fx = |x: f64| {
        if style.log_x {
            if x > 0.0 {
                x.log10()
            } else {
                f64::NAN
            }
        } else {
            x
        }
    };
    root.fill(&WHITE).map_err(e)?;
    let rows = panels.len().div_ceil(cols.max(1));
    let areas = root.split_evenly((rows.max(1), cols.max(1)));
    for (area, p) in areas.iter().zip(panels) {
        let (x0, x1) = range(
            p.lines
                .iter()
                .flat_map(|l| l.points.iter().map(|q| fx(q.0))),
        );
        let (y0, y1) = range(p.lines.iter().flat_map(|l| l.points.iter().map(|q| q.1)));
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, (FAMILY, 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(p.x_label.as_str())
            .y_desc(p.y_label.as_str())
            .label_style((FAMILY, 13))
            .x_labels(6)
            .x_label_formatter(&|v| {
                if style.log_x {
                    log_tick(*v)
                } else {
                    tick(*v, x1 - x0)
                }
            })
            .y_label_formatter(&|v| tick(*v, y1 - y0))
            .draw()
            .map_err(e)?;
        let mut legend = false;
        for (i, l) in p.lines.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            // Runs of finite points.
            let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
            for &(x, y) in &l.points {
                let x = fx(x);
                if x.is_finite() && y.is_finite() {
                    runs.last_mut().expect("one run").push((x, y));
                } else if !runs.last().expect("one run").is_empty() {
                    runs.push(Vec::new());
                }
            }
            for (k, run) in runs.into_iter().filter(|r| !r.is_empty()).enumerate() {
                let series = if l.dashed {
                    chart.draw_series(DashedLineSeries::new(run, 6, 4, style_line(colour)))
                } else if run.len() == 1 || style.markers {
                    if run.len() > 1 {
                        chart
                            .draw_series(LineSeries::new(run.clone(), style_line(colour)))
                            .map_err(e)?;
                    }
                    chart.draw_series(PointSeries::of_element(
                        run,
                        3,
                        colour.filled(),
                        &|c, s, st| Circle::new(c, s, st),
                    ))
                } else {
                    chart.draw_series(LineSeries::new(run, style_line(colour)))
                }
                .map_err(e)?;
                if k == 0 && !l.label.is_empty() {
                    legend = true;
                    series.label(l.label.clone()).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                    });
                }
            }
        }
        if legend {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font((FAMILY, 13))
                .draw()
                .map_err(e)?;
        }
    }
    root.present().map_err(e)?;
    Ok(())
}

fn style_line(c: RGBColor) -> ShapeStyle {
    c.stroke_width(2)
}

/// Draws `panels` (in `cols` columns) into `<dir>/<stem>.png` and `<dir>/<stem>.svg`, each
/// written to a temporary name first and renamed, and returns the two paths.
pub fn write(
    dir: &Path,
    stem: &str,
    panels: &[Panel],
    cols: usize,
) -> Result<Vec<PathBuf>, super::IoError> {
    write_styled(dir, stem, panels, cols, Style::default())
}

/// [`write()`] with a [`Style`] (log x axis, markers).
pub fn write_styled(
    dir: &Path,
    stem: &str,
    panels: &[Panel],
    cols: usize,
    style: Style,
) -> Result<Vec<PathBuf>, super::IoError> {
    register_font();
    let rows = panels.len().div_ceil(cols.max(1)).max(1) as u32;
    let size = (520 * cols.max(1) as u32, 400 * rows);
    let fail = |path: &Path, why: String| super::IoError {
        path: path.display().to_string(),
        source: std::io::Error::other(why),
        hint: String::new(),
    };
    let png = dir.join(format!("{stem}.png"));
    // The temporary name keeps the .png extension: the encoder picks the format from it.
    let tmp = dir.join(format!(".{stem}.tmp.png"));
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        if let Err(why) = draw(&root, panels, cols, style) {
            let _ = std::fs::remove_file(&tmp);
            return Err(fail(&png, why));
        }
    }
    std::fs::rename(&tmp, &png).map_err(|e| super::io_err(&png, e))?;
    let svg = dir.join(format!("{stem}.svg"));
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        draw(&root, panels, cols, style).map_err(|why| fail(&svg, why))?;
    }
    super::write_atomic(&svg, text.as_bytes())?;
    Ok(vec![png, svg])
}
