//! The figures of the paper study (PNG and SVG).

use super::*;

pub(super) fn series_line(
    rows: &[(Series, Row)],
    s: &Series,
    x: &dyn Fn(&Row) -> Option<f64>,
    y: &dyn Fn(&Row) -> Option<f64>,
) -> Line {
    let mut pts: Vec<(f64, f64)> = rows
        .iter()
        .filter(|(t, _)| t.label == s.label)
        .map(|(_, r)| (x(r).unwrap_or(f64::NAN), y(r).unwrap_or(f64::NAN)))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    Line {
        label: match s.ht {
            Some(h) => format!(
                "Ht {:.0} % {}",
                h * 100.0,
                if s.rigid { "rigid" } else { "soft" }
            ),
            None => "single cell (Ca* = Ca)".into(),
        },
        points: pts,
        dashed: false,
    }
}

pub(super) fn dashed(label: &str, points: Vec<(f64, f64)>) -> Line {
    Line {
        label: label.into(),
        points,
        dashed: true,
    }
}

/// A log-spaced grid from `a` to `b`.
pub(super) fn grid(a: f64, b: f64) -> Vec<f64> {
    (0..=40)
        .map(|k| (a.ln() + (b.ln() - a.ln()) * k as f64 / 40.0).exp())
        .collect()
}

/// The y extent of finite values of some lines.
pub(super) fn y_extent(lines: &[Line]) -> (f64, f64) {
    let v = lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.1))
        .filter(|y| y.is_finite());
    let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
        (a.min(y), b.max(y))
    });
    if lo.is_finite() {
        (lo, hi)
    } else {
        (0.0, 1.0)
    }
}

/// Adds the paper's Ca*_cr ≈ 0.2 as a dashed vertical line over the panel's data.
pub(super) fn with_cr(mut lines: Vec<Line>) -> Vec<Line> {
    let (lo, hi) = y_extent(&lines);
    lines.push(dashed(
        "paper Ca*_cr = 0.2",
        vec![(CA_STAR_CR, lo), (CA_STAR_CR, hi)],
    ));
    lines
}

pub(super) fn plots(out: &Path, sweep: &PaperSweep, rows: &[Row]) -> Result<(), AppError> {
    let all: Vec<(Series, Row)> = sweep
        .series
        .iter()
        .flat_map(|s| averaged(rows, &s.label).into_iter().map(|r| (s.clone(), r)))
        .collect();
    let susp: Vec<&Series> = sweep.series.iter().filter(|s| s.ht.is_some()).collect();
    let style = Style {
        log_x: true,
        markers: true,
    };
    let range = |f: &dyn Fn(&Row) -> Option<f64>| {
        let v: Vec<f64> = all.iter().filter_map(|(_, r)| f(r)).collect();
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() && lo > 0.0 {
            (lo, hi)
        } else {
            (0.01, 1.0)
        }
    };
    let ca_eff = |r: &Row| r.ca_eff;
    // Fig. 2.
    let (c0, c1) = range(&|r| r.ht.is_finite().then_some(r.ca));
    let mut lines: Vec<Line> = susp
        .iter()
        .map(|s| series_line(&all, s, &|r| Some(r.ca), &|r| r.eta_rel))
        .collect();
    let mut hts: Vec<f64> = susp.iter().filter_map(|s| s.ht).collect();
    hts.sort_by(f64::total_cmp);
    hts.dedup();
    for h in hts {
        lines.push(dashed(
            &format!("paper fit Ht {:.0} %", h * 100.0),
            grid(c0, c1)
                .into_iter()
                .filter_map(|c| Some((c, paper_eta_rel(h, c)?)))
                .collect(),
        ));
    }
    let paper_lines: Vec<Line> = lines[susp.len()..].to_vec();
    let mut wall: Vec<Line> = susp
        .iter()
        .map(|s| series_line(&all, s, &|r| Some(r.ca), &|r| r.eta_wall))
        .collect();
    wall.extend(paper_lines);
    let fig2 = [
        Panel {
            title: "Fig. 2: relative viscosity (central region)".into(),
            x_label: "Ca (bare)".into(),
            y_label: "eta / eta0 = sigma / (eta0 shear_c)".into(),
            lines,
        },
        Panel {
            title: "apparent viscosity of the box".into(),
            x_label: "Ca (bare)".into(),
            y_label: "sigma / (eta0 2U/Lz)".into(),
            lines: wall,
        },
    ];
    crate::io::plot::write_styled(out, "fig2", &fig2, 2, style)?;
    // Fig. 4.
    let (s0, s1) = range(&ca_eff);
    let rate = |f: &dyn Fn(&Row) -> Option<f64>| -> Vec<Line> {
        sweep
            .series
            .iter()
            .map(|s| series_line(&all, s, &ca_eff, f))
            .collect()
    };
    let mut b = rate(&|r| r.omega_over_shear);
    b.push(dashed(
        "Jeffery ellipsoid p = 1.1/0.36",
        vec![(s0, jeffery(RBC_ASPECT)), (s1, jeffery(RBC_ASPECT))],
    ));
    b.push(dashed("rigid sphere 0.5", vec![(s0, 0.5), (s1, 0.5)]));
    // The paper's ω̄/γ̇ ∝ Ca*^-3 has no prefactor: anchored at the suspension point nearest Ca* = 0.25.
    if let Some((ca, om)) = all
        .iter()
        .filter(|(s, _)| s.ht.is_some())
        .filter_map(|(_, r)| Some((r.ca_eff?, r.omega_over_shear?)))
        .filter(|p| p.1 > 0.0)
        .min_by(|a, b| (a.0 / 0.25).ln().abs().total_cmp(&(b.0 / 0.25).ln().abs()))
    {
        b.push(dashed(
            "paper: prop. to Ca*^-3 (anchored)",
            grid(0.15, 0.4)
                .into_iter()
                .map(|c| (c, om * (c / ca).powi(-3)))
                .collect(),
        ));
    }
    let fig4 = [
        Panel {
            title: "Fig. 4a: membrane angular velocity".into(),
            x_label: "Ca*".into(),
            y_label: "omega* / central shear rate".into(),
            lines: with_cr(rate(&|r| r.omega_star_over_shear)),
        },
        Panel {
            title: "Fig. 4b: tumbling frequency".into(),
            x_label: "Ca*".into(),
            y_label: "omega / central shear rate".into(),
            lines: with_cr(b),
        },
    ];
    crate::io::plot::write_styled(out, "fig4", &fig4, 2, style)?;
    // Fig. 8.
    let fig8 = [
        Panel {
            title: "Fig. 8a: order parameter".into(),
            x_label: "Ca*".into(),
            y_label: "Q_>".into(),
            lines: with_cr(rate(&|r| r.order_q)),
        },
        Panel {
            title: "Fig. 8b: mean inclination".into(),
            x_label: "Ca*".into(),
            y_label: "theta (deg)".into(),
            lines: with_cr(rate(&|r| r.theta_mean_deg)),
        },
    ];
    crate::io::plot::write_styled(out, "fig8", &fig8, 2, style)?;
    // Fig. 9.
    let mut d: Vec<Line> = sweep
        .series
        .iter()
        .map(|s| series_line(&all, s, &ca_eff, &|r| r.taylor_d_mode))
        .collect();
    d.push(dashed(
        "paper: a/b - 1 = 0.89 Ca*^0.9",
        grid(s0, s1)
            .into_iter()
            .map(|c| (c, paper_taylor_d(c)))
            .collect(),
    ));
    let fig9 = [Panel {
        title: "Fig. 9b: most probable deformation".into(),
        x_label: "Ca*".into(),
        y_label: "D_a max".into(),
        lines: with_cr(d),
    }];
    crate::io::plot::write_styled(out, "fig9", &fig9, 1, style)?;
    Ok(())
}
