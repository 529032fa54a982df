//! The sweep of the paper study: its modes, series and runs, and the Ca of each haematocrit.

use super::*;

/// Which version of the sweep runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Coarse cells (r = 6) in the `suspension` preset's small box: minutes.
    Quick,
    /// The `medium-ht*` presets: r = 9 with wall layers in half the paper's box edges, one seed.
    Medium,
    /// The paper's own setup (`paper-ht*`, 100×100×160, 10 and 5 seeds).
    Full,
}

impl Mode {
    /// `quick`, `medium` or `full` (as in `study.json`).
    pub fn name(self) -> &'static str {
        match self {
            Mode::Quick => "quick",
            Mode::Medium => "medium",
            Mode::Full => "full",
        }
    }
}

/// The Ca* the medium and full sweeps aim at: the paper's range 0.03–0.5 around Ca*_cr = 0.2.
pub const CA_STAR_TARGETS: [f64; 5] = [0.05, 0.1, 0.2, 0.3, 0.5];

/// Smallest Ca the medium and full sweeps run. At fixed Re a run costs ∝ Ca^−1/2 steps per
/// strain: at Ca = 0.0015 soft r = 9 cells need 12 700 steps per strain (2.5·10⁵ for 20 strain
/// units), three times the cost at Ca = 0.015.
pub const CA_MIN: f64 = 0.0015;

/// The paper's viscosity fit at `ht` inverted: the Ca where Ca* = a + b Ca^c equals `ca_star`,
/// to three significant digits; None without a fit or where the fit never reaches it (Ca* ≤ a).
pub fn ca_for(ht: f64, ca_star: f64) -> Option<f64> {
    let &(_, a, b, c) = VISCOSITY_FITS.iter().find(|f| (f.0 - ht).abs() < 0.02)?;
    let ca = ((ca_star - a) / b).powf(1.0 / c);
    (ca_star > a).then(|| format!("{ca:.2e}").parse().unwrap_or(ca))
}

/// One Ca* target of a series: the Ca that reaches it, or why it is dropped.
#[derive(Clone, Debug)]
pub struct Target {
    /// The aimed-at Ca*.
    pub ca_star: f64,
    /// Its Ca (None: dropped).
    pub ca: Option<f64>,
    /// Why it was dropped (empty when kept).
    pub dropped: String,
}

/// The [`CA_STAR_TARGETS`] at `ht` through the paper's fit there, for cells of `kappa_s` at the
/// sweep's `radius` and `re`: those below the fit's yield term or needing Ca < [`CA_MIN`] are
/// dropped, with the reason.
pub fn targets(ht: f64, kappa_s: f64, radius: f64, re: f64) -> Vec<Target> {
    CA_STAR_TARGETS
        .iter()
        .map(|&ca_star| {
            let (ca, dropped) = match ca_for(ht, ca_star) {
                None => (
                    None,
                    "the fit never reaches it (Ca* ≤ its yield term a)".to_string(),
                ),
                Some(ca) if ca < CA_MIN => {
                    let per =
                        steps_per_strain(ca, kappa_s, radius, tau_for(ca, kappa_s, radius, re));
                    (
                        None,
                        format!("Ca = {ca:.1e} < {CA_MIN} would cost {per:.0} steps per strain"),
                    )
                }
                Some(ca) => (Some(ca), String::new()),
            };
            Target {
                ca_star,
                ca,
                dropped,
            }
        })
        .collect()
}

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
    /// The Ca* targets its Ca were chosen for (empty: a fixed Ca list).
    pub targets: Vec<Target>,
}

/// The sweep: its series, the cell radius and the Reynolds number all runs share.
#[derive(Clone, Debug)]
pub struct PaperSweep {
    /// Quick, medium or full.
    pub mode: Mode,
    /// Cell radius (nodes).
    pub radius: f64,
    /// Particle Reynolds number of every run.
    pub re: f64,
    /// The series.
    pub series: Vec<Series>,
}

impl Series {
    /// The soft single cell of radius `r` and mesh frequency `n` (reduced bending 2.5e-3) in
    /// `size`, over `ca`.
    fn single(r: f64, n: usize, size: &str, ca: Vec<f64>, strain: f64, warmup: f64) -> Series {
        Series {
            label: "single".into(),
            preset: "single-cell".into(),
            ht: None,
            rigid: false,
            kappa_s: 0.02,
            ca,
            seeds: vec![1],
            extra: vec![
                sv("cells.radius", format!("{r:.1}")),
                sv("cells.mesh_frequency", format!("{n}")),
                sv("cells.kappa_b", format!("{}", 2.5e-3 * 0.02 * r * r)),
                sv("box.size", size.into()),
            ],
            strain,
            warmup,
            targets: Vec::new(),
        }
    }
}

pub(super) fn sv(k: &str, v: String) -> (String, String) {
    (k.to_string(), v)
}

impl PaperSweep {
    /// Quick: the `suspension` preset (30³, r = 6, n = 6 cells) at Ht 35 % and 45 % (soft), 35 %
    /// rigid at two Ca, and the r = 6 single cell; one seed. Medium: the `medium-ht*` presets
    /// (50×50×80, r = 9, wall layers) at 35–65 % soft and 45 % rigid, one seed. Full: the
    /// `paper-ht*-{s,r}` presets (100×100×160) at all four haematocrits with the paper's 10
    /// (soft) and 5 (rigid) seeds. Medium and full choose Ca per haematocrit from
    /// [`CA_STAR_TARGETS`] and add the r = 9 single cell of the `single-cell-ca*` presets.
    pub fn new(mode: Mode) -> PaperSweep {
        match mode {
            Mode::Quick => PaperSweep::quick(),
            Mode::Medium => {
                let dense = [
                    (35, false),
                    (45, false),
                    (55, false),
                    (65, false),
                    (45, true),
                ];
                PaperSweep::r9(mode, "medium", &dense, |_| vec![1])
            }
            Mode::Full => {
                let dense: Vec<(u32, bool)> = [35, 45, 55, 65]
                    .iter()
                    .flat_map(|&h| [(h, false), (h, true)])
                    .collect();
                PaperSweep::r9(mode, "paper", &dense, |rigid| {
                    (1..=if rigid { 5 } else { 10 }).collect()
                })
            }
        }
    }

    fn quick() -> PaperSweep {
        let mode = Mode::Quick;
        let mut series = Vec::new();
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
                targets: Vec::new(),
            });
        }
        // The suspension cells' resolution, in the single-cell study's quick box.
        let ca = vec![0.02, 0.05, 0.1, 0.2, 0.4];
        series.push(Series::single(radius, 6, "[36, 24, 36]", ca, 20.0, 2.0));
        PaperSweep {
            mode,
            radius,
            re: 0.432,
            series,
        }
    }

    /// The r = 9 sweeps: preset `{family}-ht<Ht>-{s,r}` for each (Ht %, rigid), Ca per Ht from
    /// the Ca* targets (rigid cells through the same Ht's fit), 20 strain units (5 warm-up),
    /// then the single cell.
    fn r9(
        mode: Mode,
        family: &str,
        dense: &[(u32, bool)],
        seeds: impl Fn(bool) -> Vec<u64>,
    ) -> PaperSweep {
        // Re 0.15: the `paper-ht*` presets' own (0.13–0.17 at Ca = 0.08).
        let (radius, re) = (9.0, 0.15);
        let mut series: Vec<Series> = dense
            .iter()
            .map(|&(ht, rigid)| {
                let label = format!("ht{ht}-{}", if rigid { "r" } else { "s" });
                let kappa_s = if rigid { 0.06 } else { 0.02 };
                let targets = targets(ht as f64 / 100.0, kappa_s, radius, re);
                Series {
                    preset: format!("{family}-{label}"),
                    label,
                    ht: Some(ht as f64 / 100.0),
                    rigid,
                    kappa_s,
                    ca: targets.iter().filter_map(|t| t.ca).collect(),
                    seeds: seeds(rigid),
                    extra: vec![],
                    strain: 20.0,
                    warmup: 5.0,
                    targets,
                }
            })
            .collect();
        let ca = SingleCellSweep::new(false).ca;
        series.push(Series::single(radius, 9, "[64, 48, 64]", ca, 30.0, 5.0));
        PaperSweep {
            mode,
            radius,
            re,
            series,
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
