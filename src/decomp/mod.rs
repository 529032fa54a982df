//! Domain decomposition of one run over several processes: the lattice is cut into equal
//! blocks in x and y (the periodic directions; z, with its walls, stays whole), each block
//! padded by [`HALO`] nodes on the sides that are cut. Geometry only, plus the transport
//! ([`Comm`]); the distributed step is `scene::part`.
//!
//! Every rank keeps all cells (positions, forces, velocities): membrane and contact forces are
//! the same arithmetic on every rank, a vertex's force is spread by every rank whose padded
//! block its stencil reaches, and its velocity is interpolated by the one rank whose block
//! holds its stencil's second node, then shared. So each node and each vertex sums the same
//! terms in the same order as in one process: results do not depend on the rank count.

pub mod comm;
#[cfg(feature = "mpi")]
pub mod mpi;

pub use comm::{Comm, CommError};

/// Nodes of padding on each cut side of a block. After a step the populations are right up to
/// one node short of the padding (each node reads its neighbours); the widest kernel (φ4)
/// reads the velocity two nodes beyond the block of the vertex it serves, so three.
pub const HALO: usize = 3;

/// Smallest block edge along a cut direction: the padded block must not reach round the
/// box onto itself (two ranks along a direction hold the whole period then).
pub const MIN_BLOCK: usize = 2 * HALO;

/// A grid of ranks `px × py` over the x–y plane.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Grid {
    /// Ranks along x.
    pub px: usize,
    /// Ranks along y.
    pub py: usize,
}

impl Grid {
    /// Parses `PXxPY` (e.g. `2x1`).
    pub fn parse(s: &str) -> Result<Grid, String> {
        let bad = || format!("--ranks-grid {s:?}: expected PXxPY with positive integers, e.g. 2x1");
        let (a, b) = s.split_once(['x', 'X']).ok_or_else(bad)?;
        let px: usize = a.trim().parse().map_err(|_| bad())?;
        let py: usize = b.trim().parse().map_err(|_| bad())?;
        if px == 0 || py == 0 {
            return Err(bad());
        }
        Ok(Grid { px, py })
    }

    /// Ranks in the grid.
    pub fn ranks(&self) -> usize {
        self.px * self.py
    }

    /// The grid chosen for `ranks` ranks on a box: the factorisation px·py = ranks whose padded
    /// blocks hold the fewest nodes (the least halo work and traffic) among those that divide
    /// the box and leave blocks of at least [`MIN_BLOCK`]; ties go to more ranks along x. A
    /// direction left whole needs no padding, so a few ranks go along x alone.
    pub fn choose(ranks: usize, size: [usize; 3]) -> Result<Grid, String> {
        let mut best: Option<(usize, Grid)> = None;
        for px in 1..=ranks {
            if !ranks.is_multiple_of(px) {
                continue;
            }
            let g = Grid { px, py: ranks / px };
            if g.check(size).is_err() {
                continue;
            }
            let pad = Decomp::new(size, g, 0).local_nodes();
            if best.is_none_or(|(p, _)| pad <= p) {
                best = Some((pad, g));
            }
        }
        best.map(|(_, g)| g).ok_or_else(|| {
            format!(
                "{ranks} ranks cannot split the {}x{}x{} box into equal x-y blocks of at least \
                 {MIN_BLOCK} nodes; run on fewer ranks or give --ranks-grid",
                size[0], size[1], size[2]
            )
        })
    }

    /// Whether the grid cuts `size` into equal blocks of at least [`MIN_BLOCK`] nodes along
    /// each cut direction; the error names the smallest valid block.
    pub fn check(&self, size: [usize; 3]) -> Result<(), String> {
        for (axis, n, p) in [("x", size[0], self.px), ("y", size[1], self.py)] {
            if !n.is_multiple_of(p) {
                return Err(format!(
                    "--ranks-grid {}x{}: {p} ranks along {axis} do not divide the box's {n} nodes; \
                     choose a divisor of {n}",
                    self.px, self.py
                ));
            }
            if p > 1 && n / p < MIN_BLOCK {
                return Err(format!(
                    "--ranks-grid {}x{}: blocks of {} nodes along {axis} are smaller than the \
                     smallest block, {MIN_BLOCK} nodes (twice the halo width); use at most {} ranks \
                     along {axis}",
                    self.px,
                    self.py,
                    n / p,
                    n / MIN_BLOCK
                ));
            }
        }
        Ok(())
    }
}

/// One rank's block of the lattice and its padding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Decomp {
    /// The whole box.
    pub size: [usize; 3],
    /// The rank grid.
    pub grid: Grid,
    /// This rank (row-major: rank = rx + px·ry).
    pub rank: usize,
    /// Block edge [bx, by].
    pub block: [usize; 2],
    /// Padding per side [hx, hy]: [`HALO`] along a cut direction, 0 along a whole one.
    pub pad: [usize; 2],
}

impl Decomp {
    /// The block of `rank` (the grid must pass [`Grid::check`]).
    pub fn new(size: [usize; 3], grid: Grid, rank: usize) -> Decomp {
        let pad = |p: usize| if p > 1 { HALO } else { 0 };
        Decomp {
            size,
            grid,
            rank,
            block: [size[0] / grid.px, size[1] / grid.py],
            pad: [pad(grid.px), pad(grid.py)],
        }
    }

    /// This rank's place in the grid [rx, ry].
    pub fn coords(&self) -> [usize; 2] {
        [self.rank % self.grid.px, self.rank / self.grid.px]
    }

    /// The rank at grid place [rx, ry] (wrapped: the grid is periodic like the box).
    pub fn rank_at(&self, rx: isize, ry: isize) -> usize {
        let x = rx.rem_euclid(self.grid.px as isize) as usize;
        let y = ry.rem_euclid(self.grid.py as isize) as usize;
        x + self.grid.px * y
    }

    /// Size of the padded local lattice [lx, ly, nz].
    pub fn local_size(&self) -> [usize; 3] {
        [
            self.block[0] + 2 * self.pad[0],
            self.block[1] + 2 * self.pad[1],
            self.size[2],
        ]
    }

    /// Nodes of the padded local lattice.
    pub fn local_nodes(&self) -> usize {
        self.local_size().iter().product()
    }

    /// Global x and y of local node (0, 0) (possibly negative: the padding wraps).
    pub fn origin(&self) -> [i64; 2] {
        let [rx, ry] = self.coords();
        [
            (rx * self.block[0]) as i64 - self.pad[0] as i64,
            (ry * self.block[1]) as i64 - self.pad[1] as i64,
        ]
    }

    /// The window of the local lattice in the global box, for the immersed-boundary stencils.
    pub fn window(&self) -> Window {
        let l = self.local_size();
        Window {
            origin: self.origin(),
            period: [self.size[0], self.size[1]],
            extent: [l[0], l[1]],
        }
    }

    /// The global index of local node index `l`.
    pub fn global_index(&self, l: usize) -> usize {
        let [lx, ly, _] = self.local_size();
        let (i, j, k) = (l % lx, (l / lx) % ly, l / (lx * ly));
        let [ox, oy] = self.origin();
        let gi = (ox + i as i64).rem_euclid(self.size[0] as i64) as usize;
        let gj = (oy + j as i64).rem_euclid(self.size[1] as i64) as usize;
        gi + self.size[0] * (gj + self.size[1] * k)
    }

    /// The block's own nodes as runs of the local lattice: (local index of the run's first
    /// node, global index of it, length), row by row in global order within the block.
    pub fn block_rows(&self) -> Vec<(usize, usize, usize)> {
        let [lx, ly, nz] = self.local_size();
        let [hx, hy] = self.pad;
        let mut rows = Vec::with_capacity(self.block[1] * nz);
        for k in 0..nz {
            for j in hy..hy + self.block[1] {
                let l = hx + lx * (j + ly * k);
                rows.push((l, self.global_index(l), self.block[0]));
            }
        }
        rows
    }

    /// The rank whose block serves a vertex whose stencil starts at global node column
    /// `first` (x) and row `first_y` (y): the block holding the stencil's second node, so
    /// that the whole stencil (at most four nodes) lies within two nodes of the block.
    pub fn owner_of(&self, first: [i64; 2]) -> usize {
        let b = |d: usize| {
            let g = (first[d] + 1).rem_euclid(self.size[d] as i64) as usize;
            (g / self.block[d]) as isize
        };
        self.rank_at(b(0), b(1))
    }
}

/// Where a local lattice sits in the periodic box: local node (i, j) is global node
/// ((origin + i) mod period, …); nodes outside `extent` are not held.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// Global x and y of local node (0, 0).
    pub origin: [i64; 2],
    /// The box's period [nx, ny].
    pub period: [usize; 2],
    /// The local lattice's [lx, ly].
    pub extent: [usize; 2],
}

impl Window {
    /// The local index along direction `d` of unwrapped global node `g`, if held.
    #[inline(always)]
    pub fn local(&self, d: usize, g: i64) -> Option<usize> {
        let l = g
            .wrapping_sub(self.origin[d])
            .rem_euclid(self.period[d] as i64) as usize;
        (l < self.extent[d]).then_some(l)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_parse_and_check() {
        assert_eq!(Grid::parse("2x1"), Ok(Grid { px: 2, py: 1 }));
        assert!(Grid::parse("2").is_err() && Grid::parse("0x2").is_err());
        let g = Grid { px: 3, py: 1 };
        assert!(g.check([30, 30, 10]).is_ok());
        let e = g.check([31, 30, 10]).unwrap_err();
        assert!(e.contains("divide"), "{e}");
        let e = Grid { px: 16, py: 1 }.check([32, 8, 8]).unwrap_err();
        assert!(
            e.contains("smallest block, 6 nodes") && e.contains("at most 5"),
            "{e}"
        );
    }

    #[test]
    fn the_chosen_grid_pads_least() {
        // 4x1: 16 x 40 padded nodes per layer, 2x2: 26 x 26.
        assert_eq!(Grid::choose(4, [40, 40, 8]), Ok(Grid { px: 4, py: 1 }));
        // 16x1: 31 x 400, 4x4: 106 x 106.
        assert_eq!(Grid::choose(16, [400, 400, 8]), Ok(Grid { px: 4, py: 4 }));
        assert_eq!(Grid::choose(2, [40, 40, 8]), Ok(Grid { px: 2, py: 1 }));
        assert_eq!(Grid::choose(3, [40, 30, 8]), Ok(Grid { px: 1, py: 3 }));
        assert!(Grid::choose(7, [40, 40, 8]).is_err());
    }

    /// Every global node is a block node of exactly one rank, and its local index maps back.
    #[test]
    fn blocks_tile_the_box() {
        let size = [12, 18, 2];
        let g = Grid { px: 2, py: 3 };
        let mut seen = vec![0; size.iter().product()];
        for r in 0..g.ranks() {
            let d = Decomp::new(size, g, r);
            for (l, gl, n) in d.block_rows() {
                for a in 0..n {
                    assert_eq!(d.global_index(l + a), gl + a);
                    seen[gl + a] += 1;
                }
            }
        }
        assert!(seen.iter().all(|&s| s == 1));
    }

    /// The owner's padded block holds the whole stencil of a vertex (four nodes, φ4).
    #[test]
    fn the_owner_holds_the_stencil() {
        let size = [24, 12, 4];
        let g = Grid { px: 4, py: 2 };
        for fx in -30..50i64 {
            let o = Decomp::new(size, g, Decomp::new(size, g, 0).owner_of([fx, 0]));
            let w = o.window();
            for a in 0..4 {
                let l = w.local(0, fx + a).expect("held");
                assert!(l >= 1 && l + 1 < w.extent[0], "node {a} of {fx} at {l}");
            }
        }
    }
}
