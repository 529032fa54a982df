//! A sweep's points: `sweep.csv` (the columns of [`CSV_COLUMNS`]) and `sweep.png`/`.svg`
//! (ω̄/γ̇ and Q_> against Ca*, beside Jeffery's 0.296 and the single cell's crossover
//! between Ca 0.1 and 0.2). Rewritten whole, atomically, after every point.

use std::path::{Path, PathBuf};

use crate::observe::sweep::{SweepPoint, CSV_COLUMNS};

use super::plot::{Line, Panel, Style};

/// Jeffery's tumbling frequency ω̄/γ̇ of a rigid oblate spheroid of the RBC's aspect ratio.
pub const JEFFERY: f64 = 0.296;
/// The single cell's tumbling-to-tank-treading crossover lies between these Ca.
pub const CROSSOVER: (f64, f64) = (0.1, 0.2);

/// Writes `sweep.csv` and the plots into `dir`; returns the files written.
pub fn write(dir: &Path, points: &[SweepPoint]) -> Result<Vec<PathBuf>, super::IoError> {
    let mut text = CSV_COLUMNS.join(",");
    text.push('\n');
    for p in points {
        text.push_str(&p.csv_row());
        text.push('\n');
    }
    let csv = dir.join("sweep.csv");
    super::write_atomic(&csv, text.as_bytes())?;
    let mut files = vec![csv];
    let xs = || points.iter().map(|p| p.ca_eff).filter(|x| x.is_finite());
    let (lo, hi) = xs().fold((CROSSOVER.0, CROSSOVER.1), |(a, b), x| (a.min(x), b.max(x)));
    let by_direction = |dir: &str, y: fn(&SweepPoint) -> f64| Line {
        label: dir.into(),
        points: points
            .iter()
            .filter(|p| p.direction == dir)
            .map(|p| (p.ca_eff, y(p)))
            .collect(),
        dashed: false,
    };
    let reference = |label: &str, pts: Vec<(f64, f64)>| Line {
        label: label.into(),
        points: pts,
        dashed: true,
    };
    let panel = |title: &str, y_label: &str, y: fn(&SweepPoint) -> f64, jeffery: bool| {
        let mut lines: Vec<Line> = ["up", "down", "manual"]
            .iter()
            .map(|d| by_direction(d, y))
            .filter(|l| !l.points.is_empty())
            .collect();
        if jeffery {
            lines.push(reference(
                "Jeffery 0.296",
                vec![(lo, JEFFERY), (hi, JEFFERY)],
            ));
        }
        for (k, ca) in [CROSSOVER.0, CROSSOVER.1].iter().enumerate() {
            let label = if k == 0 { "single-cell crossover" } else { "" };
            lines.push(reference(label, vec![(*ca, 0.0), (*ca, 1.0)]));
        }
        Panel {
            title: title.into(),
            x_label: "Ca*".into(),
            y_label: y_label.into(),
            lines,
        }
    };
    let panels = [
        panel("tumbling frequency", "ω̄/γ̇", |p| p.omega_over_shear, true),
        panel("order", "Q_>", |p| p.order_q, false),
    ];
    let style = Style {
        log_x: false,
        markers: true,
    };
    files.extend(super::plot::write_styled(dir, "sweep", &panels, 2, style)?);
    Ok(files)
}
