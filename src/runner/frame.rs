//! What the UI draws: the frame of a world (the selected cell's cross-section, the
//! parameters and dimensionless groups), made in the solver thread about ten times a second.

use super::SweepStatus;
use crate::scene::World;

/// What the UI draws, sent about ten times a second: small, owned, no locks.
#[derive(Clone, Debug, Default)]
pub struct Frame {
    /// Steps done.
    pub step: u64,
    /// Strain so far.
    pub strain: f64,
    /// The cell shown.
    pub cell: usize,
    /// Number of cells.
    pub n_cells: usize,
    /// Its cross-section with the plane through its centroid normal to y, as (x, z) segments
    /// relative to the centroid.
    pub outline: Vec<[[f64; 2]; 2]>,
    /// Current parameters for the parameter panel.
    pub params: ParamsView,
    /// The sweep point under way, if one is.
    pub sweep: Option<SweepStatus>,
}

/// The parameters a UI shows, in lattice units, with the dimensionless groups.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParamsView {
    /// Nominal shear rate 2U/L_z.
    pub shear_rate: f64,
    /// Bare capillary number (None without cells).
    pub ca: Option<f64>,
    /// Effective capillary number σ_xz r/κ_S from the wall stress (None without cells).
    pub ca_eff: Option<f64>,
    /// Shear modulus (None without cells).
    pub kappa_s: Option<f64>,
    /// Bending modulus (None without cells).
    pub kappa_b: Option<f64>,
    /// Reduced bending κ_B/(κ_S r²).
    pub reduced_bending: Option<f64>,
    /// Haematocrit of the box (None without cells).
    pub hematocrit: Option<f64>,
    /// Relaxation time.
    pub tau: f64,
    /// Wall Mach number √3 U.
    pub wall_mach: f64,
    /// Kernel name (phi2, phi3, phi4).
    pub kernel: String,
    /// Steps between samples.
    pub sample_every: u64,
    /// Physical scale of the shear rate (1/s per lattice unit), when the preset has `[units]`.
    pub shear_rate_unit: Option<f64>,
    /// Physical scale of κ_S (N/m per lattice unit), when the preset has `[units]`.
    pub kappa_s_unit: Option<f64>,
}

impl ParamsView {
    /// The view of a world now.
    pub fn of(world: &World) -> ParamsView {
        let p = &world.plan;
        let g = p.shear_rate();
        let cells = p.cells.as_ref();
        let ws = world.wall_stress();
        ParamsView {
            shear_rate: g,
            ca: cells.map(|c| crate::units::capillary(p.eta(), g, c.radius, c.kappa_s)),
            ca_eff: cells.map(|c| ws * c.radius / c.kappa_s),
            kappa_s: cells.map(|c| c.kappa_s),
            kappa_b: cells.map(|c| c.kappa_b),
            reduced_bending: cells
                .map(|c| crate::units::reduced_bending(c.kappa_b, c.kappa_s, c.radius)),
            hematocrit: world
                .cells
                .as_ref()
                .zip(p.box_size)
                .map(|(c, b)| c.hematocrit(b)),
            tau: p.fluid.tau,
            wall_mach: crate::units::mach(p.wall_speed()),
            kernel: format!("phi{}", p.kernel),
            sample_every: p.run.sample_every,
            shear_rate_unit: p.scale.map(|s| 1.0 / s.dt),
            kappa_s_unit: p.scale.map(|s| s.unit(crate::units::Dim::TENSION)),
        }
    }
}

/// The frame of a world now, showing cell `cell`.
pub fn frame(world: &World, cell: usize) -> Frame {
    let mut f = Frame {
        step: world.step,
        strain: world.strain,
        params: ParamsView::of(world),
        ..Default::default()
    };
    if let Some(c) = world.cells.as_ref() {
        let k = cell % c.n_cells.max(1);
        let x = c.cell(k);
        let s = crate::observe::cells::shape(c, k);
        let mut outline =
            crate::observe::cells::cross_section(x, &c.reference.triangles, s.centroid[1]);
        for seg in &mut outline {
            for p in seg.iter_mut() {
                p[0] -= s.centroid[0];
                p[1] -= s.centroid[2];
            }
        }
        f.cell = k;
        f.n_cells = c.n_cells;
        f.outline = outline;
    }
    f
}
