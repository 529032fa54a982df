//! The typed, validated [`Plan`] and the parts of it.

use super::*;

/// How the shear is specified (exactly one of these).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlowSpec {
    /// Nominal shear rate γ̇ = 2U/L_z (lattice units).
    ShearRate(f64),
    /// Wall speed U (lattice units; each wall moves at ∓U).
    WallSpeed(f64),
    /// Bare capillary number Ca = η γ̇ r / κ_S.
    Ca(f64),
}

/// Cell shape.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Shape {
    /// Evans–Fung biconcave disc.
    Rbc,
    /// Sphere.
    Sphere,
    /// Tri-axial ellipsoid.
    Ellipsoid,
}

/// Shear law of the membrane.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShearLawSpec {
    /// Skalak shear + dilation.
    Skalak,
    /// Neo-Hookean shear.
    NeoHookean,
}

/// Initial orientation of the cells.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OrientationSpec {
    /// Rotations about x, then y, then z, in degrees.
    Angles([f64; 3]),
    /// Random, from the scene seed.
    Random,
}

/// How many cells.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Population {
    /// A number of cells.
    Count(usize),
    /// A volume fraction in [0, 1).
    Hematocrit(f64),
}

/// The `[cells]` table, in lattice units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellsPlan {
    /// Number of cells or haematocrit. Default: one cell.
    pub population: Population,
    /// Shape. Default rbc.
    pub shape: Shape,
    /// Radius (rbc, sphere). Default 9 (the paper).
    pub radius: f64,
    /// Semi-axes (ellipsoid). Default [radius, radius, radius].
    pub axes: [f64; 3],
    /// Geodesic mesh frequency n (20 n² triangles). Default 9 (the paper's 1620 facets).
    pub mesh_frequency: usize,
    /// Shear law. Default skalak.
    pub shear_law: ShearLawSpec,
    /// Shear modulus κ_S. Default 0.02 (paper, soft).
    pub kappa_s: f64,
    /// Dilation modulus κ_α. Default 1.
    pub kappa_alpha: f64,
    /// Barrier against local area collapse (Skalak only). Default 0 (the paper's law).
    #[serde(default)]
    pub area_barrier: f64,
    /// Bending modulus κ_B. Default 0.004.
    pub kappa_b: f64,
    /// Barrier against folds (normals of neighbouring facets more than 90° apart). Default 0
    /// (the paper's law).
    #[serde(default)]
    pub fold_barrier: f64,
    /// Global area penalty κ_A. Default 1.
    pub kappa_a: f64,
    /// Volume penalty κ_V. Default 1.
    pub kappa_v: f64,
    /// Initial orientation. Default [0, 0, 0] (disc in the x-y plane) for one cell, random otherwise.
    pub orientation: OrientationSpec,
    /// One layer of cells tied to each wall. Default false.
    pub wall_layer: bool,
    /// Spring constant tying wall-layer vertices to their anchors. Default 0.1.
    pub wall_spring: f64,
}

/// The `[stretch]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StretchPlan {
    /// Force on each end, pN.
    pub forces_pn: Vec<f64>,
    /// Fraction of vertices at each end that are pulled. Default 0.05.
    pub end_fraction: f64,
    /// Convergence tolerance: largest residual force relative to the pull. Default 1e-4.
    pub tolerance: f64,
}

/// Run length.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunLength {
    /// Total steps from the start.
    Steps(u64),
    /// Total strain γ̇t from the start.
    Strain(f64),
}

/// The `[run]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunPlan {
    /// Length of the run. Default 1000 steps.
    pub length: RunLength,
    /// Strain before averages start. Default 0.
    pub warmup_strain: f64,
    /// Steps between samples. Default 100.
    pub sample_every: u64,
    /// Steps between snapshots (0 = only at the end). Default 0.
    pub snapshot_every: u64,
    /// Periodic snapshots kept, the newest ones (0 = all). Default 0.
    #[serde(default)]
    pub snapshot_keep: u64,
    /// How often the cell meshes go to the ParaView series (None: the final state only).
    #[serde(default)]
    pub mesh_every: Option<MeshEvery>,
}

/// The cadence of the cell-mesh series (`run.mesh_every` or `run.mesh_every_strain`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeshEvery {
    /// A frame every this many steps, from step 0.
    Steps(u64),
    /// A frame at the first step boundary at or past each multiple of this strain.
    Strain(f64),
}

impl MeshEvery {
    /// The preset key and value, for messages (`run.mesh_every = 100`).
    pub fn describe(&self) -> String {
        match self {
            MeshEvery::Steps(n) => format!("run.mesh_every = {n}"),
            MeshEvery::Strain(s) => format!("run.mesh_every_strain = {s}"),
        }
    }

    /// Whether a frame is due at the step boundary of `step` and `strain`, reached with the
    /// shear rate `shear_rate`. A pure function of that state, so a resumed run places its
    /// frames where the uninterrupted run does; `after` is the strain index of the last frame
    /// written, which keeps a changed shear rate from repeating one.
    pub fn due(&self, step: u64, strain: f64, shear_rate: f64, after: Option<i64>) -> bool {
        match *self {
            MeshEvery::Steps(n) => n > 0 && step.is_multiple_of(n),
            MeshEvery::Strain(d) => {
                let k = Self::index(strain, d);
                let crossed = step == 0 || k > Self::index(strain - shear_rate, d);
                crossed && after.is_none_or(|a| k > a)
            }
        }
    }

    /// The strain index ⌊strain / every⌋ of a frame (strain cadence).
    pub fn index(strain: f64, every: f64) -> i64 {
        (strain / every).floor() as i64
    }

    /// Frames a run of `steps` steps at `shear_rate` writes, the one at step 0 included.
    pub fn frames(&self, steps: u64, shear_rate: f64) -> u64 {
        match *self {
            MeshEvery::Steps(n) => steps / n.max(1) + 1,
            MeshEvery::Strain(d) => ((steps as f64 * shear_rate / d).floor().max(0.0)) as u64 + 1,
        }
    }
}

/// One `[[schedule]]` entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScheduleEntry {
    /// Strain at which to apply it.
    pub at_strain: f64,
    /// Dotted keys and values.
    pub set: Vec<(String, toml::Value)>,
}

/// A validated preset: everything a scene needs, in lattice units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Preset name.
    pub name: String,
    /// Where it came from.
    pub origin: String,
    /// One-line description.
    pub description: String,
    /// Random seed. Default 1.
    pub seed: u64,
    /// Box size; None only for a stretching scene.
    pub box_size: Option<[usize; 3]>,
    /// Fluid parameters.
    pub fluid: crate::fluid::FluidParams,
    /// Shear specification. Default wall speed 0.
    pub flow: FlowSpec,
    /// Cells; None for a fluid-only scene.
    pub cells: Option<CellsPlan>,
    /// Contact repulsion strength κ_rep. Default 1e-3.
    pub kappa_rep: f64,
    /// Contact range d_c. Default 1.
    pub contact_range: f64,
    /// Cell–cell contact from vertex to surface instead of vertex to vertex. Default false.
    #[serde(default)]
    pub contact_surface: bool,
    /// Immersed-boundary kernel: 2, 3 or 4 (φ2, φ3, φ4). Default 2.
    pub kernel: u8,
    /// Stretching scene (no fluid).
    pub stretch: Option<StretchPlan>,
    /// Physical scale, when the preset has a `[units]` table.
    pub scale: Option<Scale>,
    /// Run control.
    pub run: RunPlan,
    /// Scheduled changes.
    pub schedule: Vec<ScheduleEntry>,
    /// A sweep of γ̇ or κ_S, one point per value (`[sweep]`).
    #[serde(default)]
    pub sweep: Option<super::SweepPlan>,
    /// The merged TOML table (file + overrides), as recorded in snapshots and run.h5.
    pub table: String,
}

impl Plan {
    /// Loads a preset by name or path and applies `--set` overrides.
    pub fn load(name_or_path: &str, overrides: &[Override]) -> Result<Plan, PresetError> {
        Self::from_source(&Source::resolve(name_or_path)?, overrides)
    }

    /// Parses and validates a preset text.
    pub fn from_source(src: &Source, overrides: &[Override]) -> Result<Plan, PresetError> {
        let mut table: Table = match src.text.parse::<Table>() {
            Ok(t) => t,
            Err(e) => {
                let line = e
                    .span()
                    .map(|s| src.text[..s.start].matches('\n').count() + 1);
                return Err(PresetError::Invalid {
                    origin: src.origin.clone(),
                    issues: vec![Issue {
                        line,
                        key: "TOML".into(),
                        message: e.message().trim().to_string(),
                    }],
                });
            }
        };
        let lines = key_lines(&src.text);
        let mut v = Validator {
            lines,
            issues: Vec::new(),
            overridden: Vec::new(),
        };
        // Two members of one exactly-one-of group in the file itself are an error.
        for (t, members) in EXACTLY_ONE_OF {
            if let Some(Value::Table(sub)) = table.get(*t) {
                let given: Vec<&str> = members
                    .iter()
                    .copied()
                    .filter(|m| sub.contains_key(*m))
                    .collect();
                if given.len() > 1 {
                    let key = format!("{t}.{}", given[1]);
                    v.push(
                        &key,
                        format!(
                            "give only one of {}; found {}",
                            members
                                .iter()
                                .map(|m| format!("{t}.{m}"))
                                .collect::<Vec<_>>()
                                .join(", "),
                            given
                                .iter()
                                .map(|m| format!("{t}.{m}"))
                                .collect::<Vec<_>>()
                                .join(" and ")
                        ),
                    );
                }
            }
        }
        for o in overrides {
            v.overridden.push(o.key.clone());
            apply_override(&mut table, &o.key, o.value.clone());
        }
        let plan = v.build(src, &table);
        // Report in file order; issues without a line (from --set) come last.
        v.issues
            .sort_by_key(|i| (i.line.is_none(), i.line, i.key.clone()));
        match plan {
            Some(p) if v.issues.is_empty() => Ok(p),
            _ => Err(PresetError::Invalid {
                origin: src.origin.clone(),
                issues: v.issues,
            }),
        }
    }

    /// True when the scene has no fluid (a stretching scene).
    pub fn is_stretch(&self) -> bool {
        self.stretch.is_some()
    }

    /// Number of lattice nodes (0 for a stretching scene).
    pub fn nodes(&self) -> usize {
        self.box_size.map(|b| b[0] * b[1] * b[2]).unwrap_or(0)
    }

    /// The contact repulsion's parameters.
    pub fn contact(&self) -> crate::contact::ContactParams {
        crate::contact::ContactParams {
            kappa_rep: self.kappa_rep,
            range: self.contact_range,
            surface: self.contact_surface,
        }
    }

    /// Dynamic viscosity of the suspending fluid, η0 = ρ c_s² (τ − ½).
    pub fn eta(&self) -> f64 {
        (self.fluid.tau - 0.5) / 3.0
    }

    /// Wall speed U from the flow specification (lattice units).
    pub fn wall_speed(&self) -> f64 {
        let nz = self.box_size.map(|b| b[2] as f64).unwrap_or(1.0);
        match self.flow {
            FlowSpec::WallSpeed(u) => u,
            FlowSpec::ShearRate(g) => g * nz / 2.0,
            FlowSpec::Ca(ca) => {
                // Validation refuses Ca without cells; 0 keeps a plan under validation harmless.
                let Some(c) = self.cells.as_ref() else {
                    return 0.0;
                };
                ca * c.kappa_s / (self.eta() * c.radius) * nz / 2.0
            }
        }
    }

    /// Nominal shear rate γ̇ = 2U/L_z.
    pub fn shear_rate(&self) -> f64 {
        let nz = self.box_size.map(|b| b[2] as f64).unwrap_or(1.0);
        2.0 * self.wall_speed() / nz
    }

    /// Total number of steps the run is to reach.
    pub fn total_steps(&self) -> u64 {
        match self.run.length {
            RunLength::Steps(n) => n,
            RunLength::Strain(s) => {
                let g = self.shear_rate();
                if g > 0.0 {
                    (s / g).ceil() as u64
                } else {
                    0
                }
            }
        }
    }
}
