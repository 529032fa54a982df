//! Triangulated cell membranes: reference meshes, the membrane energies and their vertex forces,
//! many-cell batches, geometric observables, and the optical-tweezers stretching scene.
//!
//! One model per file: `skalak` and `neohookean` (in-plane laws, integrated over linear
//! triangles by `shear`), `bending`, `area`, `volume`; `cell` composes them into a `CellModel`
//! and evaluates batches of cells in parallel, four at a time side by side in vector lanes
//! (the formulas are generic over `real::Real`). This module never sees the lattice.

pub mod area;
pub mod bench;
pub mod bending;
pub mod cell;
pub mod geometry;
pub mod mesh;
pub mod neohookean;
pub mod real;
pub mod shear;
pub mod skalak;
pub mod stretch;
pub mod volume;

pub use area::AreaParams;
pub use bench::{bench_membrane, MembraneBenchReport};
pub use bending::BendingParams;
pub use cell::{batch_forces, CellModel, CellSet, EnergyBreakdown, MembraneParams, ShearLaw};
pub use geometry::InertiaEllipsoid;
pub use mesh::{Edge, Mesh, MeshError};
pub use neohookean::NeoHookeanParams;
pub use shear::StrainEnergy;
pub use skalak::SkalakParams;
pub use stretch::{run_stretch, StretchConfig, StretchPoint};
pub use volume::VolumeParams;
