//! The sweep of the paper study: its series, runs and their cost.

use super::*;

/// One series: a preset at one haematocrit and stiffness (or the single cell), over Ca and seeds.
#[derive(Clone, Debug)]
pub struct Series {
    /// Folder and table label (`ht35-s`, `single`).
    pub label: String,
    /// Preset run.
    pub preset: String,
    /// Nominal haematocrit (None: the single cell).
    pub ht: Option<f64>,
    /// Rigid cells (κ_S three times the soft one), the paper's `r`.
    pub rigid: bool,
    /// Shear modulus.
    pub kappa_s: f64,
    /// Bare capillary numbers.
    pub ca: Vec<f64>,
    /// Seeds (independent initial placements).
    pub seeds: Vec<u64>,
    /// Overrides beyond Ca, τ and the run length.
    pub extra: Vec<(String, String)>,
    /// Total strain and warm-up strain.
    pub strain: f64,
    /// Warm-up strain (not averaged).
    pub warmup: f64,
    /// Free cells per run, for the cost estimate (the paper's counts; 1 for the single cell).
    pub cells: usize,
}

/// The sweep: its series, the cell radius and the Reynolds number all runs share.
#[derive(Clone, Debug)]
pub struct PaperSweep {
    /// Quick (coarse cells, small box) or the paper's setup.
    pub quick: bool,
    /// Cell radius (nodes).
    pub radius: f64,
    /// Particle Reynolds number of every run.
    pub re: f64,
    /// The series.
    pub series: Vec<Series>,
}

pub(super) fn sv(k: &str, v: String) -> (String, String) {
    (k.to_string(), v)
}

impl PaperSweep {
    /// Quick: the `suspension` preset (30³, r = 6, n = 6 cells) at Ht 35 % and 45 % (soft), 35 %
    /// rigid at two Ca, and the r = 6 single cell; one seed. Full: the `paper-ht*-{s,r}` presets
    /// (100×100×160, r = 9, wall layers) at all four haematocrits with the paper's 10 (soft) and
    /// 5 (rigid) seeds, and the r = 9 single cell of the `single-cell-ca*` presets.
    pub fn new(quick: bool) -> PaperSweep {
        let mut series = Vec::new();
        if quick {
            // Re = 0.432 is the `suspension` preset's own (τ = 1 at Ca = 0.1, r = 6), so the
            // 35 % soft run at Ca = 0.1 is that preset run longer.
            let radius = 6.0;
            let ca = vec![0.005, 0.01, 0.02, 0.05, 0.1];
            for (ht, rigid, ca) in [
                (0.35, false, ca.clone()),
                (0.45, false, ca.clone()),
                (0.35, true, vec![0.02, 0.1]),
            ] {
                let ks = if rigid { 0.06 } else { 0.02 };
                series.push(Series {
                    label: format!("ht{:.0}-{}", ht * 100.0, if rigid { "r" } else { "s" }),
                    preset: "suspension".into(),
                    ht: Some(ht),
                    rigid,
                    kappa_s: ks,
                    ca,
                    seeds: vec![1],
                    // The preset's r = 6, n = 6 cells in 30³ (r = 4 cells fold at 45 %).
                    extra: vec![
                        sv("cells.hematocrit", format!("{ht}")),
                        sv("cells.kappa_s", format!("{ks}")),
                        sv(
                            "cells.kappa_b",
                            format!("{}", 2.5e-3 * ks * radius * radius),
                        ),
                    ],
                    // A Jeffery half-turn of a free cell is ≈ 11 strain: 20 strain averaged.
                    strain: 25.0,
                    warmup: 5.0,
                    // An r = 6 cell holds about 335 nodes³.
                    cells: (ht * 30f64.powi(3) / 335.0).round() as usize,
                });
            }
            series.push(Series {
                label: "single".into(),
                preset: "single-cell".into(),
                ht: None,
                rigid: false,
                kappa_s: 0.02,
                ca: vec![0.02, 0.05, 0.1, 0.2, 0.4],
                seeds: vec![1],
                // The suspension cells' resolution, in the single-cell study's quick box.
                extra: vec![
                    sv("cells.radius", format!("{radius:.1}")),
                    sv("cells.mesh_frequency", "6".into()),
                    sv(
                        "cells.kappa_b",
                        format!("{}", 2.5e-3 * 0.02 * radius * radius),
                    ),
                    sv("box.size", "[36, 24, 36]".into()),
                ],
                strain: 20.0,
                warmup: 2.0,
                cells: 1,
            });
            PaperSweep {
                quick,
                radius,
                re: 0.432,
                series,
            }
        } else {
            // The paper's Ca values are not in its text; these span its Ca* range 0.03–0.5
            // through its own viscosity fits (Ca* = 0.027 at 35 %, Ca = 0.004; 1.1 at 65 %, 0.12).
            let ca = vec![0.004, 0.008, 0.015, 0.03, 0.06, 0.12];
            for (ht, count) in [(35, 494), (45, 635), (55, 776), (65, 917)] {
                for rigid in [false, true] {
                    series.push(Series {
                        label: format!("ht{ht}-{}", if rigid { "r" } else { "s" }),
                        preset: format!("paper-ht{ht}-{}", if rigid { "r" } else { "s" }),
                        ht: Some(ht as f64 / 100.0),
                        rigid,
                        kappa_s: if rigid { 0.06 } else { 0.02 },
                        ca: ca.clone(),
                        seeds: (1..=if rigid { 5 } else { 10 }).collect(),
                        extra: vec![],
                        strain: 20.0,
                        warmup: 5.0,
                        cells: count,
                    });
                }
            }
            series.push(Series {
                label: "single".into(),
                preset: "single-cell".into(),
                ht: None,
                rigid: false,
                kappa_s: 0.02,
                ca: vec![0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5],
                seeds: vec![1],
                extra: vec![
                    sv("cells.radius", "9.0".into()),
                    sv("cells.mesh_frequency", "9".into()),
                    sv("cells.kappa_b", format!("{}", 2.5e-3 * 0.02 * 81.0)),
                    sv("box.size", "[64, 48, 64]".into()),
                ],
                strain: 30.0,
                warmup: 5.0,
                cells: 1,
            });
            // Re 0.15: the `paper-ht*` presets' own (0.13–0.17 at Ca = 0.08).
            PaperSweep {
                quick,
                radius: 9.0,
                re: 0.15,
                series,
            }
        }
    }

    /// Every run of the sweep, in order.
    pub fn runs(&self) -> Vec<RunSpec> {
        let mut out = Vec::new();
        for (si, s) in self.series.iter().enumerate() {
            for &ca in &s.ca {
                for &seed in &s.seeds {
                    let tau = tau_for(ca, s.kappa_s, self.radius, self.re);
                    let mut kv = vec![
                        sv("flow.ca", format!("{ca}")),
                        sv("fluid.tau", format!("{tau:.6}")),
                        sv("run.strain", format!("{:.1}", s.strain)),
                        sv("run.warmup_strain", format!("{:.1}", s.warmup)),
                    ];
                    kv.extend(s.extra.iter().cloned());
                    let steps = (s.strain * steps_per_strain(ca, s.kappa_s, self.radius, tau))
                        .ceil() as u64;
                    out.push(RunSpec {
                        series: si,
                        ca,
                        seed,
                        tau,
                        steps,
                        folder: format!("{}/ca{ca}-seed{seed}", s.label),
                        overrides: kv
                            .into_iter()
                            .map(|(k, v)| Override {
                                key: k,
                                value: parse_value(&v),
                            })
                            .collect(),
                    });
                }
            }
        }
        out
    }
}

/// One run of the sweep.
#[derive(Clone, Debug)]
pub struct RunSpec {
    /// Index of its series.
    pub series: usize,
    /// Bare Ca.
    pub ca: f64,
    /// Seed.
    pub seed: u64,
    /// τ used.
    pub tau: f64,
    /// Steps (strain × 1/γ̇).
    pub steps: u64,
    /// Run folder relative to the study folder.
    pub folder: String,
    /// The `--set` overrides.
    pub overrides: Vec<Override>,
}

/// The paper box's cells (the paper's counts) plus the wall layers: 4 × 4 flat cells on each
/// wall at the placement's pitch 2 × 1.105 r + 1 = 20.9 in 100 × 100.
pub(super) const PAPER_WALL_CELLS: usize = 32;

/// The full sweep's run list and cost: ms per step on the paper box scaled from `bench step` on
/// the `suspension` preset measured now (fluid stage ∝ nodes, the rest ∝ vertices).
pub(super) fn cost_estimate(sweep: &PaperSweep, runs: &[RunSpec]) -> Result<String, AppError> {
    let threads = rayon::current_num_threads();
    eprintln!(
        "study paper: timing `bench step --preset suspension` (100 steps) for the cost basis…"
    );
    let b = crate::bench::step("suspension", &[], 100, threads).map_err(AppError::BadInput)?;
    let st = &b.stages;
    let rest = st.membrane + st.spread + st.interpolate + st.advect;
    let nodes_s = (b.size[0] * b.size[1] * b.size[2]) as f64;
    let paper_nodes = 100.0 * 100.0 * 160.0;
    let mut md = format!(
        "# The paper's full sweep: run list and cost (not run)\n\nBasis: `bench step --preset suspension` now, {threads} threads on a loaded shared machine: {:.2} ms/step for {} nodes and {} vertices (fluid {:.2} ms, membrane + contact {:.2}, spread {:.2}, interpolate {:.2}, advect {:.2}). Scaled to the paper box: fluid × nodes ({:.0} ×), the rest × vertices (n = 9 cells have 812 vertices; {PAPER_WALL_CELLS} wall-layer cells added). Packing (growing the cells) not included. Every run at Re = {}, τ from Ca.\n\n| series | preset | Ca | seeds | τ | steps per run | ms/step (scaled) | core-hours |\n|---|---|---|---|---|---|---|---|\n",
        b.ms_per_step,
        nodes_s,
        b.vertices,
        st.fluid,
        st.membrane,
        st.spread,
        st.interpolate,
        st.advect,
        paper_nodes / nodes_s,
        sweep.re
    );
    let mut total_h = 0.0;
    let mut total_steps = 0u64;
    for (si, s) in sweep.series.iter().enumerate() {
        let (nodes, verts) = if s.ht.is_some() {
            (paper_nodes, ((s.cells + PAPER_WALL_CELLS) * 812) as f64)
        } else {
            (64.0 * 48.0 * 64.0, 812.0)
        };
        let ms = st.fluid * nodes / nodes_s + rest * verts / b.vertices.max(1) as f64;
        for &ca in &s.ca {
            let rs: Vec<&RunSpec> = runs
                .iter()
                .filter(|r| r.series == si && r.ca == ca)
                .collect();
            let steps = rs.first().map(|r| r.steps).unwrap_or(0);
            let h = rs.len() as f64 * steps as f64 * ms * threads as f64 / 3.6e6;
            total_h += h;
            total_steps += steps * rs.len() as u64;
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {:.3} | {} | {:.0} | {:.0} |",
                s.label,
                s.preset,
                ca,
                rs.len(),
                rs.first().map(|r| r.tau).unwrap_or(0.0),
                steps,
                ms,
                h
            );
        }
    }
    let _ = writeln!(
        md,
        "\nTotal: {} runs, {:.3e} steps, ≈ {:.0} core-hours ({:.0} days on these {threads} cores); the paper's box alone is {:.0} × the quick box in nodes.",
        runs.len(),
        total_steps as f64,
        total_h,
        total_h / threads as f64 / 24.0,
        paper_nodes / nodes_s
    );
    Ok(md)
}
