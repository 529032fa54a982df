//! The cells of a scene: one reference mesh and model shared by all, vertex positions of every
//! cell stored contiguously (cell c owns vertices c·nv .. (c+1)·nv). In a suspension the free
//! cells come first and the wall-layer cells (if any) last: cells `n_cells − wall_cells ..
//! n_cells` are tied to the walls and never enter the central-region observables.

use crate::contact::{ContactParams, PairList};
use crate::membrane::{geometry, CellModel, MembraneParams, Mesh, ShearLaw};
use crate::preset::{CellsPlan, OrientationSpec, Population, Shape, ShearLawSpec};

/// All cells of a scene and their per-vertex state.
pub struct Cells {
    /// Reference mesh in the body frame, centred at the origin (labels for î).
    pub reference: Mesh,
    /// The shared membrane model (reference data precomputed).
    pub model: CellModel,
    /// Number of cells, wall-layer cells included.
    pub n_cells: usize,
    /// Wall-layer cells (the last `wall_cells` cells).
    pub wall_cells: usize,
    /// Vertex positions.
    pub x: Vec<[f64; 3]>,
    /// Vertex forces of the current step.
    pub f: Vec<[f64; 3]>,
    /// Vertex velocities interpolated in the current step.
    pub u: Vec<[f64; 3]>,
    /// Membrane energy per cell at the last force evaluation.
    pub energy: Vec<f64>,
    /// Semi-axes of the undeformed cell's inertia ellipsoid (a0, b0, c0).
    pub rest_semi_axes: [f64; 3],
    /// Reference volume and area.
    pub rest_volume: f64,
    /// Reference area.
    pub rest_area: f64,
    /// Anchors of the wall-layer vertices (one per vertex of the last `wall_cells` cells); they
    /// move with their wall (bottom −U, top +U per step).
    pub anchors: Vec<[f64; 3]>,
    /// Spring constant tying wall-layer vertices to their anchors (force per length).
    pub wall_spring: f64,
    /// What the anchors put on the fluid in the last step.
    pub anchor_load: AnchorLoad,
    /// The triangles around each vertex of the reference mesh (vertex–surface contact).
    pub rings: crate::contact::surface::Rings,
    /// The neighbour search of the cell–cell repulsion; None for a single cell (none needed).
    pub pairs: Option<PairList>,
    /// What the packer reached (None for a single cell).
    pub placement: Option<super::placement::PlacementReport>,
    /// Smallest distance between vertices of different cells seen in the last contact pass
    /// (within the contact range; infinite when no pair is that close or there is one cell).
    pub min_distance: f64,
}

/// The x-force the wall-layer anchors put on the fluid in a step, through the cells they hold.
/// Anchors are external forces, like the walls: their load belongs to the wall stress, not to
/// the immersed-boundary force inside the suspension.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AnchorLoad {
    /// Total x-force of the anchors of the bottom and of the top wall.
    pub fx: [f64; 2],
    /// Its share per lattice layer (the spreading's z weights); empty without wall layers.
    pub layers: Vec<f64>,
}

/// The membrane parameters of a plan's `[cells]` table.
pub fn membrane_params(c: &CellsPlan) -> MembraneParams {
    MembraneParams {
        shear_law: match c.shear_law {
            ShearLawSpec::Skalak => ShearLaw::Skalak,
            ShearLawSpec::NeoHookean => ShearLaw::NeoHookean,
        },
        kappa_s: c.kappa_s,
        kappa_alpha: c.kappa_alpha,
        area_barrier: c.area_barrier,
        kappa_b: c.kappa_b,
        fold_barrier: c.fold_barrier,
        kappa_a: c.kappa_a,
        kappa_v: c.kappa_v,
    }
}

/// The reference mesh of a plan's `[cells]` table, centred at the origin.
pub fn reference_mesh(c: &CellsPlan) -> Mesh {
    match c.shape {
        Shape::Rbc => Mesh::rbc(c.radius, c.mesh_frequency),
        Shape::Sphere => Mesh::sphere(c.radius, c.mesh_frequency),
        Shape::Ellipsoid => Mesh::ellipsoid(c.axes, c.mesh_frequency),
    }
}

impl Cells {
    /// The cells of a plan with their model, reference data and buffers but every vertex at the
    /// origin: `n_cells` cells, the last `wall_cells` of them in the wall layers. Placement (or a
    /// snapshot) fills in the positions and the wall-layer anchors.
    pub fn unplaced(
        c: &CellsPlan,
        size: [usize; 3],
        n_cells: usize,
        wall_cells: usize,
        contact_range: f64,
    ) -> Cells {
        let reference = reference_mesh(c);
        let model = CellModel::new(&reference, membrane_params(c));
        let rings = crate::contact::surface::Rings::new(&reference.positions, &reference.triangles);
        let ell = geometry::inertia_ellipsoid(&reference.positions, &reference.triangles);
        let nv = reference.positions.len();
        let n = n_cells * nv;
        Cells {
            model,
            n_cells,
            wall_cells,
            f: vec![[0.0; 3]; n],
            u: vec![[0.0; 3]; n],
            energy: vec![0.0; n_cells],
            x: vec![[0.0; 3]; n],
            rest_semi_axes: ell.semi_axes,
            rest_volume: ell.volume,
            rest_area: geometry::area(&reference.positions, &reference.triangles),
            reference,
            anchors: vec![[0.0; 3]; wall_cells * nv],
            wall_spring: c.wall_spring,
            anchor_load: AnchorLoad::default(),
            rings,
            pairs: (n_cells > 1).then(|| PairList::new(size, contact_range)),
            placement: None,
            min_distance: f64::INFINITY,
        }
    }

    /// One cell at the centre of the box with the plan's orientation (random draws from `seed`).
    pub fn single(c: &CellsPlan, size: [usize; 3], seed: u64) -> Cells {
        let mut cells = Cells::unplaced(c, size, 1, 0, 0.0);
        let angles = match c.orientation {
            OrientationSpec::Angles(a) => a,
            OrientationSpec::Random => {
                let mut r = crate::membrane::mesh::SplitMix64(seed);
                [
                    r.next_f64() * 360.0,
                    r.next_f64() * 360.0,
                    r.next_f64() * 360.0,
                ]
            }
        };
        cells.x = cells.reference.positions.clone();
        crate::membrane::mesh::rotate_positions(&mut cells.x, angles);
        let centre = [
            size[0] as f64 / 2.0,
            size[1] as f64 / 2.0,
            size[2] as f64 / 2.0,
        ];
        crate::membrane::mesh::translate_positions(&mut cells.x, centre);
        cells
    }

    /// Builds the cells a plan asks for, with the default contact parameters.
    pub fn from_plan(c: &CellsPlan, size: [usize; 3], seed: u64) -> Result<Cells, String> {
        Cells::from_plan_with(c, size, seed, &ContactParams::default())
    }

    /// Builds the cells a plan asks for: one cell at the centre, or a packed suspension
    /// (`scene::placement`) when there are several cells or wall layers.
    pub fn from_plan_with(
        c: &CellsPlan,
        size: [usize; 3],
        seed: u64,
        contact: &ContactParams,
    ) -> Result<Cells, String> {
        match c.population {
            Population::Count(1) if !c.wall_layer => Ok(Cells::single(c, size, seed)),
            Population::Count(0) if !c.wall_layer => {
                Err("cells.count = 0: remove the [cells] table for a fluid-only scene".into())
            }
            _ => super::placement::pack(
                c,
                size,
                seed,
                contact,
                super::placement::PackParams::default(),
            ),
        }
    }

    /// Free cells (not in the wall layers): cells `0 .. free_cells()`.
    pub fn free_cells(&self) -> usize {
        self.n_cells - self.wall_cells
    }

    /// Free-cell volume (at rest) over the box volume.
    pub fn hematocrit(&self, size: [usize; 3]) -> f64 {
        self.rest_volume * self.free_cells() as f64 / (size[0] * size[1] * size[2]) as f64
    }

    /// Measures [`Cells::anchor_load`] from the current positions (call where the anchor
    /// forces are added: spreading then carries exactly this load into the fluid).
    pub fn measure_anchor_load(&mut self, kernel: crate::coupling::Kernel, size: [usize; 3]) {
        let nz = size[2];
        let start = (self.n_cells - self.wall_cells) * self.nv();
        let load = &mut self.anchor_load;
        load.fx = [0.0; 2];
        load.layers.clear();
        load.layers.resize(nz, 0.0);
        let half = nz as f64 / 2.0;
        for (x, a) in self.x[start..].iter().zip(&self.anchors) {
            let fx = -self.wall_spring * (x[0] - a[0]);
            load.fx[usize::from(a[2] >= half)] += fx;
            kernel.for_each_layer(x[2], nz, |k, w| load.layers[k] += fx * w);
        }
    }

    /// Vertices per cell.
    pub fn nv(&self) -> usize {
        self.reference.positions.len()
    }

    /// The vertices of cell `c`.
    pub fn cell(&self, c: usize) -> &[[f64; 3]] {
        let nv = self.nv();
        &self.x[c * nv..(c + 1) * nv]
    }

    /// Velocities of cell `c`'s vertices.
    pub fn cell_u(&self, c: usize) -> &[[f64; 3]] {
        let nv = self.nv();
        &self.u[c * nv..(c + 1) * nv]
    }

    /// Mean edge length of the reference mesh in lattice spacings.
    pub fn edge_length(&self) -> f64 {
        self.reference.mean_edge_length()
    }
}
