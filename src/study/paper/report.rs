//! `report.md`: the sweep's results beside the paper's.

use super::*;

/// `paper.md`: the table of runs and the comparison with the paper's numbers.
pub(super) fn report(sweep: &PaperSweep, rows: &[Row]) -> String {
    let mut md = format!(
        "# The paper's Figs. 2, 4, 8, 9 ({})\n\nCells r = {}, Re = γ̇r²/ν = {} in every run (τ from Ca), Ca varied through the shear rate at fixed moduli (soft κ_S = 0.02, rigid 0.06, reduced bending 2.5e-3). Averages over the central region L_z/4 < z < 3L_z/4 after the warm-up, over seeds. The single cell's Ca* is its bare Ca (the paper's dilute limit). γ̇_c/γ̇: the central region's shear rate over the nominal 2U/L_z; η/η0 = σ_xz/(η0 γ̇_c) (the paper's definition), η_wall = σ_xz/(η0 · 2U/L_z) = Ca*/Ca; ω̄ and ω* are over γ̇_c (the rate the central cells feel; the paper's profile is linear so its two rates agree). Stress drift: change of the mean wall stress from the third to the last quarter of the averaged strain.\n\n| series | Ca | τ | Ht | Ca* | γ̇_c/γ̇ | η/η0 | η_wall/η0 | paper η/η0 | ω̄/γ̇_c | ω*/γ̇_c | Q_> | θ̄ (°) | D_a^max | a/b−1 | paper a/b−1 | flips ô/î | stress drift | steps | s |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        sweep.mode.name(),
        sweep.radius,
        sweep.re
    );
    let mut all = Vec::new();
    for s in &sweep.series {
        for r in averaged(rows, &s.label) {
            let paper_eta = s.ht.and_then(|h| paper_eta_rel(h, r.ca));
            let paper_ab = r.ca_eff.map(|c| 0.89 * c.powf(0.9));
            let _ = writeln!(
                md,
                "| {} | {} | {:.3} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} |{}",
                s.label,
                r.ca,
                r.tau,
                opt(r.ht_measured, 3),
                opt(r.ca_eff, 3),
                opt(r.shear_ratio, 2),
                opt(r.eta_rel, 2),
                opt(r.eta_wall, 2),
                opt(paper_eta, 2),
                opt(r.omega_over_shear, 3),
                opt(r.omega_star_over_shear, 3),
                opt(r.order_q, 3),
                opt(r.theta_mean_deg, 1),
                opt(r.taylor_d_mode, 3),
                opt(r.a_over_b_mode.map(|v| v - 1.0), 3),
                opt(paper_ab, 3),
                opt(r.flip_ratio, 2),
                opt(r.stress_drift.map(|v| 100.0 * v), 1) + if r.stress_drift.is_some() { " %" } else { "" },
                r.steps,
                r.wall_seconds,
                if r.status == "completed" { String::new() } else { format!(" {}", r.status) }
            );
            all.push((s.clone(), r));
        }
    }
    md.push_str("\n## Beside the paper\n\n");
    // Fig. 2: viscosity.
    md.push_str("**Fig. 2, viscosity against Ca.** The paper's fits read as a stress law Ca* = a + b Ca^c (η/η0 = a/Ca + b Ca^(c−1), docs/model.md). Ours: a power law η/η0 = B Ca^(C−1) (a = 0) fitted per series, to the central η/η0 and to η_wall.\n\n| series | B, C (central η) | B, C (η_wall) | paper (a, b, c) | central η / paper (mean over Ca) | η_wall / paper |\n|---|---|---|---|---|---|\n");
    for s in sweep.series.iter().filter(|s| s.ht.is_some()) {
        let ht = s.ht.unwrap_or(0.0);
        let pts = |f: &dyn Fn(&Row) -> Option<f64>| -> Vec<(f64, f64)> {
            all.iter()
                .filter(|(t, _)| t.label == s.label)
                .filter_map(|(_, r)| Some((r.ca, f(r)?)))
                .collect()
        };
        let fit = |p: &[(f64, f64)]| {
            power_fit(p)
                .map(|f| format!("{:.2}, {:.2}", f.0, f.1 + 1.0))
                .unwrap_or_else(|| "–".into())
        };
        let ratio = |p: &[(f64, f64)]| {
            let v: Vec<f64> = p
                .iter()
                .filter_map(|(c, e)| Some(e / paper_eta_rel(ht, *c)?))
                .collect();
            opt(
                (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64),
                2,
            )
        };
        let (central, wall) = (pts(&|r| r.eta_rel), pts(&|r| r.eta_wall));
        let paper = VISCOSITY_FITS.iter().find(|f| (f.0 - ht).abs() < 0.02);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} |",
            s.label,
            fit(&central),
            fit(&wall),
            paper
                .map(|f| format!("({}, {}, {})", f.1, f.2, f.3))
                .unwrap_or_else(|| "–".into()),
            ratio(&central),
            ratio(&wall)
        );
    }
    // Fig. 4: the crossover.
    let half = 0.5 * jeffery(RBC_ASPECT);
    let _ = write!(
        md,
        "\n**Fig. 4, crossover.** Ca*_cr taken where ω̄/γ̇ falls through half of Jeffery's rigid value ({half:.3}), interpolated in ln Ca*; the paper: Ca*_cr ≈ {CA_STAR_CR} for every Ht and both stiffnesses. Decay above Ca*_cr: power-law exponent of ω̄/γ̇ against Ca* over the points with Ca* ≥ {CA_STAR_CR} (paper: ≈ −3, ad hoc over 0.2–0.3).\n\n| series | Ca*_cr | ω̄/γ̇ exponent above Ca*_cr | mean ω*/γ̇ |\n|---|---|---|---|\n"
    );
    for s in &sweep.series {
        let mine: Vec<&Row> = all
            .iter()
            .filter(|(t, _)| t.label == s.label)
            .map(|(_, r)| r)
            .collect();
        let om: Vec<(f64, f64)> = mine
            .iter()
            .filter_map(|r| Some((r.ca_eff?, r.omega_over_shear?)))
            .collect();
        let above: Vec<(f64, f64)> = om.iter().copied().filter(|p| p.0 >= CA_STAR_CR).collect();
        let ws: Vec<f64> = mine
            .iter()
            .filter_map(|r| r.omega_star_over_shear)
            .collect();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} |",
            s.label,
            crossing(&om, half)
                .map(|c| format!("{c:.3}"))
                .unwrap_or_else(|| "not crossed in range".into()),
            opt(power_fit(&above).map(|f| f.1), 2),
            opt(
                (!ws.is_empty()).then(|| ws.iter().sum::<f64>() / ws.len() as f64),
                3
            )
        );
    }
    // Fig. 9: deformation.
    let def: Vec<(f64, f64)> = all
        .iter()
        .filter(|(s, _)| s.ht.is_some())
        .filter_map(|(_, r)| Some((r.ca_eff?, r.a_over_b_mode? - 1.0)))
        .collect();
    let fit = power_fit(&def);
    let ratio: Vec<f64> = def.iter().map(|(c, y)| y / (0.89 * c.powf(0.9))).collect();
    let _ = writeln!(
        md,
        "\n**Fig. 9, deformation.** Suspensions, all series: a/b|max − 1 = {} Ca*^{} (paper: 0.89 Ca*^0.9); ours / paper's fit at our Ca*: mean {} (D_a^max from P(D_a) bins of 0.01, so ±0.005).",
        opt(fit.map(|f| f.0), 2),
        opt(fit.map(|f| f.1), 2),
        opt(
            (!ratio.is_empty()).then(|| ratio.iter().sum::<f64>() / ratio.len() as f64),
            2
        )
    );
    let walls: f64 = rows.iter().map(|r| r.wall_seconds).sum();
    let _ = writeln!(
        md,
        "\nRuns: {}, wall time stepping {:.0} s ({:.1} min; loaded shared machine).",
        rows.len(),
        walls,
        walls / 60.0
    );
    md
}
