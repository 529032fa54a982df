//! What the UI draws: the frame of a world (the selected cell's cross-section, the
//! parameters and dimensionless groups; for several cells the slice of the whole suspension
//! and its layer profiles), made in the solver thread about ten times a second.

use std::sync::Arc;
use std::time::{Duration, Instant};

use super::SweepStatus;
use crate::observe::slice::{instant_profiles, sections, Segment};
use crate::observe::Observer;
use crate::scene::World;

/// The slice and the profiles are made again no sooner than this many times their own cost
/// after the last: they take at most 2 % of the solver's time, whatever the box.
const EXTRAS_BUDGET: u32 = 50;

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
    /// The vertex centroid of the cell shown (not wrapped into the box).
    pub centroid: [f64; 3],
    /// Every cell's cross-section with one plane y = const (scenes with several cells).
    pub slice: Option<Arc<SliceView>>,
    /// The layer profiles Ht(z) and u_x(z) (scenes with several cells and a fluid).
    pub profiles: Option<Arc<ProfileView>>,
}

/// The suspension cut by the plane y = `y`, in box coordinates (x, z).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SliceView {
    /// The plane, 0 ≤ y < L_y.
    pub y: f64,
    /// The box (L_x, L_y, L_z): periodic in x and y, walls at z = 0 and z = L_z.
    pub size: [f64; 3],
    /// Each cell's section, in cell order (empty for a cell the plane misses); a section
    /// across x = 0 or x = L_x comes with its copy one period over, to be clipped to the box.
    pub cells: Vec<Vec<Segment>>,
}

/// The layer profiles at the node centres z = k + ½.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ProfileView {
    /// Haematocrit per layer now (cell volume over layer volume).
    pub ht: Vec<f64>,
    /// Mean u_x per layer now.
    pub ux: Vec<f64>,
    /// The wall speed U (top wall +U, bottom −U).
    pub wall_speed: f64,
    /// The averages since the warm-up (Ht, u_x), once there are samples.
    pub mean: Option<(Vec<f64>, Vec<f64>)>,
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
        f.centroid = s.centroid;
    }
    f
}

/// The slice through y = `y` (modulo L_y) of a world with several cells.
pub fn slice(world: &World, y: f64) -> Option<SliceView> {
    let c = world.cells.as_ref().filter(|c| c.n_cells > 1)?;
    let size = world.plan.box_size?.map(|n| n as f64);
    let y = y.rem_euclid(size[1]);
    Some(SliceView {
        y,
        size,
        cells: sections(&c.x, c.nv(), &c.reference.triangles, size, y),
    })
}

/// The profiles of a world with several cells now, with the observer's averages.
pub fn profiles(world: &World, observer: &Observer) -> Option<ProfileView> {
    world.cells.as_ref().filter(|c| c.n_cells > 1)?;
    let (ht, ux) = instant_profiles(world)?;
    let mean = observer
        .cell_observer()
        .and_then(|co| co.profiles(world))
        .map(|p| (p.ht, p.ux));
    Some(ProfileView {
        ht,
        ux,
        wall_speed: world.fluid.as_ref().map_or(0.0, |f| f.wall_speed()),
        mean,
    })
}

/// Makes a run's frames: when they are due, which cell they show, the plane of the slice, and
/// the slice and profiles kept between their updates (which keep to [`EXTRAS_BUDGET`]).
/// Everything here reads the world; nothing it does changes the run.
pub(super) struct Framer {
    every: Option<Duration>,
    last: Instant,
    /// The cell shown.
    pub cell: usize,
    /// The plane asked for (None: the middle of the box).
    slice_y: Option<f64>,
    slice: Option<Arc<SliceView>>,
    profiles: Option<Arc<ProfileView>>,
    next_extras: Instant,
}

impl Framer {
    /// Frames about every `every` (None: none, e.g. headless).
    pub fn new(every: Option<Duration>) -> Framer {
        let now = Instant::now();
        Framer {
            every,
            last: now - Duration::from_secs(1),
            cell: 0,
            slice_y: None,
            slice: None,
            profiles: None,
            next_extras: now,
        }
    }

    /// Show cell `n`; the next frame goes at once.
    pub fn select_cell(&mut self, n: usize) {
        self.cell = n;
        self.last = Instant::now() - Duration::from_secs(1);
    }

    /// Cut the plane y = `y`; the next frame goes at once and carries it. A non-finite `y`
    /// is refused.
    pub fn slice_at(&mut self, y: f64) -> Result<(), String> {
        if !y.is_finite() {
            return Err(format!("slice at y = {y}: give a finite y"));
        }
        self.slice_y = Some(y);
        self.now();
        Ok(())
    }

    /// A new world (a restart): the slice and profiles of the old one go; the plane stays.
    pub fn replaced(&mut self) {
        self.slice = None;
        self.profiles = None;
        self.now();
    }

    fn now(&mut self) {
        let now = Instant::now();
        self.next_extras = now;
        self.last = now - Duration::from_secs(1);
    }

    /// The frame of the world now if one is due.
    pub fn due(&mut self, world: &World, observer: &Observer) -> Option<Frame> {
        let every = self.every?;
        if self.last.elapsed() < every {
            return None;
        }
        let mut f = frame(world, self.cell);
        if f.n_cells > 1 && Instant::now() >= self.next_extras {
            let t0 = Instant::now();
            let y = self
                .slice_y
                .unwrap_or_else(|| world.plan.box_size.map_or(0.0, |b| b[1] as f64 / 2.0));
            self.slice = slice(world, y).map(Arc::new);
            self.profiles = profiles(world, observer).map(Arc::new);
            self.next_extras = Instant::now() + every.max(t0.elapsed() * EXTRAS_BUDGET);
        }
        f.slice = self.slice.clone();
        f.profiles = self.profiles.clone();
        self.last = Instant::now();
        Some(f)
    }
}
