//! Many cells sharing one reference mesh: `batch_forces` and `CellSet`.

use super::*;

/// Writes the membrane forces of many cells sharing one reference mesh to `f` (overwritten:
/// callers need not clear it, which spares the step a pass over all forces) and returns the
/// total energy. Cell c owns vertices `c·nv .. (c+1)·nv` of `x` and `f`; its energy is
/// written to `cell_energy[c]`. Parallel over groups of four cells (rayon, in the current
/// pool), each group computed side by side in vector lanes (`four`) with the bits every cell
/// gets alone (the last one to three cells one by one), and the total summed in cell order:
/// the result is bit-identical for any number of threads.
pub fn batch_forces(
    model: &CellModel,
    x: &[[f64; 3]],
    f: &mut [[f64; 3]],
    cell_energy: &mut [f64],
) -> f64 {
    let nv = model.n_vertices();
    assert_eq!(
        x.len(),
        f.len(),
        "positions and forces must have the same length"
    );
    assert_eq!(x.len() % nv, 0, "positions must hold whole cells");
    assert_eq!(
        cell_energy.len(),
        x.len() / nv,
        "one energy slot per cell expected"
    );
    f.par_chunks_mut(4 * nv)
        .zip(x.par_chunks(4 * nv))
        .zip(cell_energy.par_chunks_mut(4))
        .for_each(|((fc, xc), ec)| {
            if ec.len() == 4 {
                model.forces4(xc, fc, ec);
            } else {
                fc.fill([0.0; 3]);
                for ((fv, xv), e) in fc.chunks_mut(nv).zip(xc.chunks(nv)).zip(ec) {
                    *e = model.forces(xv, fv);
                }
            }
        });
    cell_energy.iter().sum()
}

/// Many cells of one model stored contiguously (see `batch_forces`).
#[derive(Clone, Debug)]
pub struct CellSet {
    /// The shared cell model.
    pub model: CellModel,
    /// Number of cells.
    pub n_cells: usize,
    /// Energy of every cell at the last `forces` call.
    pub cell_energy: Vec<f64>,
}

impl CellSet {
    /// `n_cells` cells of `model`.
    pub fn new(model: CellModel, n_cells: usize) -> CellSet {
        CellSet {
            model,
            n_cells,
            cell_energy: vec![0.0; n_cells],
        }
    }
    /// Total number of vertices (cells × vertices per cell).
    pub fn n_vertices(&self) -> usize {
        self.n_cells * self.model.n_vertices()
    }
    /// Writes the forces of all cells to `f` and returns the total energy (see `batch_forces`).
    pub fn forces(&mut self, x: &[[f64; 3]], f: &mut [[f64; 3]]) -> f64 {
        batch_forces(&self.model, x, f, &mut self.cell_energy)
    }
}
