//! The plot of a stretching ladder: diameters against force beside Mills et al. (2004).

use std::path::{Path, PathBuf};

use super::plot::{Line, Panel};
use crate::scene::stretch::{StretchRun, MILLS_2004};

/// Plots diameters against force beside the measured means, PNG and SVG.
pub fn plot(dir: &Path, r: &StretchRun) -> Result<Vec<PathBuf>, String> {
    let line = |label: &str, points: Vec<(f64, f64)>, dashed: bool| Line {
        label: label.into(),
        points,
        dashed,
    };
    let m = MILLS_2004;
    let panel = Panel {
        title: format!(
            "optical-tweezers stretch, kappa_S = {:.1} uN/m",
            r.config.params.kappa_s
        ),
        x_label: "force per end (pN)".into(),
        y_label: "diameter (um)".into(),
        lines: vec![
            line(
                "axial",
                r.points.iter().map(|p| (p.force_pn, p.axial_um)).collect(),
                false,
            ),
            line(
                "transverse",
                r.points
                    .iter()
                    .map(|p| (p.force_pn, p.transverse_um))
                    .collect(),
                false,
            ),
            line(
                "axial, Mills et al. 2004",
                m.iter().map(|p| (p.force_pn, p.axial_um)).collect(),
                true,
            ),
            line(
                "transverse, Mills et al. 2004",
                m.iter().map(|p| (p.force_pn, p.transverse_um)).collect(),
                true,
            ),
        ],
    };
    super::plot::write(dir, "stretch", &[panel], 1).map_err(|e| e.to_string())
}
