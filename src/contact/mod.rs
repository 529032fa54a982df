//! Short-range repulsion between membrane vertices and the walls (and, in suspensions,
//! between vertices of different cells).
//!
//! F(d) = κ_rep (1/d² − 1/d_c²) along the separation for d < d_c, zero beyond (docs/model.md,
//! after Feng & Michaelides 2004). The force is the gradient of
//! E(d) = κ_rep (1/d + d/d_c² − 2/d_c), which vanishes with its slope at d_c.
//! Vertex–wall repulsion is a test on z and needs no neighbour search. Between cells the
//! distance is from vertex to vertex, or with `contact.surface` from a vertex to the other
//! cell's surface ([`surface`]).

pub mod surface;

/// Repulsion parameters.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactParams {
    /// Strength κ_rep (force × length²). Default 1e-3.
    pub kappa_rep: f64,
    /// Range d_c in lattice spacings. Default 1.
    pub range: f64,
    /// Between cells, measure the distance from a vertex to the other cell's surface instead
    /// of to its vertices ([`surface`]). Default false.
    pub surface: bool,
}

impl Default for ContactParams {
    fn default() -> Self {
        ContactParams {
            kappa_rep: 1e-3,
            range: 1.0,
            surface: false,
        }
    }
}

impl ContactParams {
    /// Magnitude of the repulsive force at distance d (0 beyond the range).
    #[inline]
    pub fn force(&self, d: f64) -> f64 {
        if d >= self.range {
            0.0
        } else {
            // Below a hundredth of the range the force is capped: a vertex that got there is a
            // health-check matter, not a reason to produce an infinite force.
            let d = d.max(0.01 * self.range);
            self.kappa_rep * (1.0 / (d * d) - 1.0 / (self.range * self.range))
        }
    }

    /// Adds the force of a pair at separation `d` (r2 = |d|², inside the range) to `a` and
    /// lowers the closest squared distance `dmin2`.
    #[inline]
    fn add_pair(&self, d: [f64; 3], r2: f64, a: &mut [f64; 3], dmin2: &mut f64) {
        *dmin2 = dmin2.min(r2);
        let r = r2.sqrt().max(1e-12);
        let sc = self.force(r) / r;
        a[0] += sc * d[0];
        a[1] += sc * d[1];
        a[2] += sc * d[2];
    }

    /// The potential whose negative gradient is [`ContactParams::force`].
    pub fn energy(&self, d: f64) -> f64 {
        if d >= self.range {
            0.0
        } else {
            let dc = self.range;
            self.kappa_rep * (1.0 / d + d / (dc * dc) - 2.0 / dc)
        }
    }
}

/// Adds the vertex–wall repulsion (walls at z = 0 and z = `lz`) to `f`.
pub fn wall_forces(p: &ContactParams, lz: f64, x: &[[f64; 3]], f: &mut [[f64; 3]]) {
    use rayon::prelude::*;
    if p.kappa_rep == 0.0 {
        return;
    }
    x.par_iter()
        .zip(f.par_iter_mut())
        .with_min_len(8192)
        .for_each(|(xi, fi)| {
            let z = xi[2];
            if z < p.range {
                fi[2] += p.force(z);
            }
            if lz - z < p.range {
                fi[2] -= p.force(lz - z);
            }
        });
}

// ---------------------------------------------------------------------------------------------
// Cell–cell repulsion with a cell list.

/// Minimum-image separation along a periodic direction of length `l` (`l = 0`: not periodic).
/// Odd in `d` (round() rounds half away from zero), so the pair force is exactly antisymmetric.
#[inline]
fn min_image(d: f64, l: f64) -> f64 {
    if l > 0.0 {
        d - l * (d / l).round()
    } else {
        d
    }
}

/// `x.rem_euclid(l)`, bit for bit, without the division of `fmod` for the usual case of a
/// coordinate less than one box length outside [0, l).
#[inline]
fn wrap(x: f64, l: f64) -> f64 {
    if (0.0..l).contains(&x) {
        x
    } else if (l..2.0 * l).contains(&x) {
        // fmod gives x − l exactly here (Sterbenz), as does the subtraction.
        x - l
    } else if (-l..0.0).contains(&x) {
        // rem_euclid: x % l = x, then x + l.
        x + l
    } else {
        x.rem_euclid(l)
    }
}

/// Minimum image of a separation |d| < l of two wrapped coordinates (odd in d).
#[inline]
fn near_image(d: f64, l: f64) -> f64 {
    // A shift of 0 or ±l, subtracted (d − (−l) is d + l, bit for bit): selects, no branches.
    let s = if d > 0.5 * l {
        l
    } else if d < -0.5 * l {
        -l
    } else {
        0.0
    };
    d - s
}

/// The pair force on vertex `xi` from vertex `xj` (zero beyond the range), in a box periodic in
/// x and y with lengths `lx`, `ly`.
#[inline]
fn pair_force(p: &ContactParams, xi: [f64; 3], xj: [f64; 3], lx: f64, ly: f64) -> Option<[f64; 3]> {
    let d = [
        min_image(xi[0] - xj[0], lx),
        min_image(xi[1] - xj[1], ly),
        xi[2] - xj[2],
    ];
    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    if r2 >= p.range * p.range {
        return None;
    }
    let r = r2.sqrt().max(1e-12);
    let s = p.force(r) / r;
    Some([s * d[0], s * d[1], s * d[2]])
}

/// A uniform grid of bins over the box (periodic in x and y, bounded in z) listing the vertices
/// in each bin; the buffers are kept between rebuilds, so a rebuild does not allocate once the
/// sizes have settled. Bins are at least `range` wide, so every pair within range lies in
/// neighbouring bins.
#[derive(Debug, Default)]
pub struct CellList {
    grid: Grid,
    /// start[b]..start[b+1] indexes `items` for bin b.
    start: Vec<u32>,
    items: Vec<u32>,
    /// (bin within its plane, plane) of every vertex.
    bin_of: Vec<(u32, u32)>,
    /// Positions and cells of `items`, in bin order (contiguous reads in the pair loop).
    sorted_x: Vec<[f64; 3]>,
    sorted_cell: Vec<u32>,
    /// Per bin: the one cell its vertices belong to, [`EMPTY`] or [`MIXED`]. A bin whose
    /// neighbourhood holds one cell only has no pair to evaluate (most bins of a suspension).
    tag: Vec<u32>,
    /// Vertex indices by plane of bins (the first counting sort).
    fill: Vec<u32>,
    /// Slot in `items` of every vertex.
    pos_of: Vec<std::sync::atomic::AtomicU32>,
    acc: Vec<[f64; 3]>,
}

/// [`CellList`] tag of a bin without vertices.
const EMPTY: u32 = u32::MAX;
/// [`CellList`] tag of a bin with vertices of more than one cell.
const MIXED: u32 = u32::MAX - 1;

/// The bins' geometry: counts, widths and the box lengths (x and y periodic).
#[derive(Clone, Copy, Debug, Default)]
struct Grid {
    bins: [usize; 3],
    width: [f64; 3],
    len: [f64; 3],
}

impl Grid {
    #[inline]
    fn coords(&self, x: [f64; 3]) -> [usize; 3] {
        let mut c = [0usize; 3];
        for k in 0..2 {
            let u = wrap(x[k], self.len[k]) / self.width[k];
            c[k] = (u as usize).min(self.bins[k] - 1);
        }
        let u = (x[2] / self.width[2]).max(0.0);
        c[2] = (u as usize).min(self.bins[2] - 1);
        c
    }

    /// The position wrapped into [0, L) in x and y.
    #[inline]
    fn wrap(&self, x: [f64; 3]) -> [f64; 3] {
        [wrap(x[0], self.len[0]), wrap(x[1], self.len[1]), x[2]]
    }

    #[inline]
    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.bins[1] + c[1]) * self.bins[0] + c[0]
    }
}

impl CellList {
    /// A cell list for a box of `size` nodes and pair range `range` (bins of one spacing, or
    /// wider when the range is longer).
    pub fn new(size: [usize; 3], range: f64) -> CellList {
        let len = [size[0] as f64, size[1] as f64, size[2] as f64];
        let w = range.max(1.0);
        let bins = len.map(|l| ((l / w).floor() as usize).max(1));
        CellList {
            grid: Grid {
                bins,
                width: [
                    len[0] / bins[0] as f64,
                    len[1] / bins[1] as f64,
                    len[2] / bins[2] as f64,
                ],
                len,
            },
            ..Default::default()
        }
    }

    /// Sorts the vertices into the bins (a counting sort: within a bin, vertices keep their
    /// index order, so the result is deterministic).
    pub fn rebuild(&mut self, x: &[[f64; 3]]) {
        self.rebuild_with_cells(x, usize::MAX);
    }

    /// As [`CellList::rebuild`], also recording the cell of every vertex (vertex v belongs to
    /// cell v / `nv`). Two counting sorts: by z plane of bins (serial, a few hundred counters),
    /// then within each plane by bin, the planes in parallel, each with its counters in cache.
    /// The result is that of one stable sort by bin, whatever the thread count.
    pub fn rebuild_with_cells(&mut self, x: &[[f64; 3]], nv: usize) {
        use rayon::prelude::*;
        use std::sync::atomic::{AtomicU32, Ordering};
        let g = self.grid;
        let plane = g.bins[0] * g.bins[1];
        let (planes, n) = (g.bins[2], x.len());
        let nb = plane * planes;
        // Bin within its plane, and plane, of every vertex.
        let mut bin_of = std::mem::take(&mut self.bin_of);
        bin_of.resize(n, (0, 0));
        bin_of
            .par_iter_mut()
            .zip(x.par_iter())
            .with_min_len(4096)
            .for_each(|(b, p)| {
                let c = g.coords(*p);
                *b = ((c[1] * g.bins[0] + c[0]) as u32, c[2] as u32);
            });
        // Vertices by plane, in index order.
        let mut pstart = vec![0usize; planes + 1];
        for &(_, k) in &bin_of {
            pstart[k as usize + 1] += 1;
        }
        for k in 0..planes {
            pstart[k + 1] += pstart[k];
        }
        self.fill.clear();
        self.fill.resize(n, 0);
        let mut next = pstart.clone();
        for (i, &(_, k)) in bin_of.iter().enumerate() {
            self.fill[next[k as usize]] = i as u32;
            next[k as usize] += 1;
        }
        self.start.resize(nb + 1, 0);
        self.tag.resize(nb, EMPTY);
        self.items.resize(n, 0);
        self.sorted_x.resize(n, [0.0; 3]);
        self.sorted_cell.resize(n, 0);
        self.pos_of.resize_with(n, || AtomicU32::new(0));
        // Per plane: its bins' starts, and its vertices in bin order, into disjoint slices.
        let mut jobs = Vec::with_capacity(planes);
        {
            let (mut st, mut it) = (&mut self.start[..nb], &mut self.items[..]);
            let (mut sx, mut sc) = (&mut self.sorted_x[..], &mut self.sorted_cell[..]);
            let mut tg = &mut self.tag[..];
            for k in 0..planes {
                let m = pstart[k + 1] - pstart[k];
                let (a, b) = std::mem::take(&mut st).split_at_mut(plane);
                let (c, d) = std::mem::take(&mut it).split_at_mut(m);
                let (e, g) = std::mem::take(&mut sx).split_at_mut(m);
                let (h, i) = std::mem::take(&mut sc).split_at_mut(m);
                let (t, u) = std::mem::take(&mut tg).split_at_mut(plane);
                jobs.push((k, a, c, e, h, t));
                (st, it, sx, sc, tg) = (b, d, g, i, u);
            }
        }
        let (fill, pos_of, bins) = (&self.fill[..], &self.pos_of[..], &bin_of[..]);
        jobs.into_par_iter().for_each_init(
            || vec![0u32; plane],
            |count, (k, start, items, sx, sc, tag)| {
                let verts = &fill[pstart[k]..pstart[k + 1]];
                count.fill(0);
                for &v in verts {
                    count[bins[v as usize].0 as usize] += 1;
                }
                // Exclusive prefix sum with the running total in a register.
                let mut run = 0u32;
                for (c, st) in count.iter_mut().zip(start.iter_mut()) {
                    *st = pstart[k] as u32 + run;
                    run += std::mem::replace(c, run);
                }
                for &v in verts {
                    let b = bins[v as usize].0 as usize;
                    let at = count[b] as usize;
                    count[b] += 1;
                    let i = v as usize;
                    items[at] = v;
                    sx[at] = g.wrap(x[i]);
                    sc[at] = if nv == usize::MAX { 0 } else { (i / nv) as u32 };
                    // Every vertex is in exactly one plane and bin: one store per slot.
                    pos_of[i].store((pstart[k] + at) as u32, Ordering::Relaxed);
                }
                // count[b] is now the end of bin b within the plane.
                for ((t, &st), &end) in tag.iter_mut().zip(start.iter()).zip(count.iter()) {
                    let cells = &sc[st as usize - pstart[k]..end as usize];
                    *t = match cells.first() {
                        None => EMPTY,
                        Some(&c) if cells.iter().all(|&d| d == c) => c,
                        Some(_) => MIXED,
                    };
                }
            },
        );
        self.start[nb] = n as u32;
        self.bin_of = bin_of;
    }

    /// The distinct neighbour offsets along one direction (fewer than three when the box has
    /// fewer than three bins there, so no bin is visited twice).
    fn neighbours(c: usize, n: usize, periodic: bool) -> ([usize; 3], usize) {
        let mut out = [0usize; 3];
        let mut m = 0;
        for d in [-1i64, 0, 1] {
            let j = c as i64 + d;
            let j = if periodic {
                j.rem_euclid(n as i64) as usize
            } else if j < 0 || j >= n as i64 {
                continue;
            } else {
                j as usize
            };
            if !out[..m].contains(&j) {
                out[m] = j;
                m += 1;
            }
        }
        (out, m)
    }

    /// Calls `f(j)` for every vertex j in the bins around position `x` (its own bin included),
    /// in a fixed order.
    #[inline]
    fn for_near(&self, x: [f64; 3], mut f: impl FnMut(usize)) {
        let g = &self.grid;
        let c = g.coords(x);
        let (nx, mx) = Self::neighbours(c[0], g.bins[0], true);
        let (ny, my) = Self::neighbours(c[1], g.bins[1], true);
        let (nz, mz) = Self::neighbours(c[2], g.bins[2], false);
        for &k in &nz[..mz] {
            for &j in &ny[..my] {
                for &i in &nx[..mx] {
                    let b = g.index([i, j, k]);
                    for &v in &self.items[self.start[b] as usize..self.start[b + 1] as usize] {
                        f(v as usize);
                    }
                }
            }
        }
    }
}

impl CellList {
    /// The bins around bin (i, j, k), its own included, as ranges of the sorted arrays (merged
    /// where consecutive: three bins of a row are one range unless the row wraps), and whether
    /// any of them holds a vertex of a cell other than the bin's own. A bin whose neighbourhood
    /// holds one cell only has no pair to evaluate.
    #[inline]
    fn around(&self, i: usize, j: usize, k: usize) -> ([(usize, usize); 27], usize, bool) {
        let nb = self.grid.bins;
        let (nx, mx) = CellList::neighbours(i, nb[0], true);
        let (ny, my) = CellList::neighbours(j, nb[1], true);
        let (nz, mz) = CellList::neighbours(k, nb[2], false);
        let own = self.tag[self.grid.index([i, j, k])];
        let mut foreign = own == MIXED;
        let mut ranges = [(0usize, 0usize); 27];
        let mut nr = 0;
        for &kk in &nz[..mz] {
            for &jj in &ny[..my] {
                let row = (kk * nb[1] + jj) * nb[0];
                for &ii in &nx[..mx] {
                    let t = self.tag[row + ii];
                    foreign |= t != own && t != EMPTY;
                    let (rs, re) = (
                        self.start[row + ii] as usize,
                        self.start[row + ii + 1] as usize,
                    );
                    if nr > 0 && ranges[nr - 1].1 == rs {
                        ranges[nr - 1].1 = re;
                    } else {
                        ranges[nr] = (rs, re);
                        nr += 1;
                    }
                }
            }
        }
        (ranges, nr, foreign)
    }

    /// Visits the vertex slots of bin plane k in bin order with their neighbour ranges
    /// (`visit(first, end, ranges)` per non-empty bin whose neighbourhood holds another cell).
    fn plane_bins(&self, k: usize, mut visit: impl FnMut(usize, usize, &[(usize, usize)])) {
        let nb = self.grid.bins;
        for j in 0..nb[1] {
            for i in 0..nb[0] {
                let b = self.grid.index([i, j, k]);
                let (s, e) = (self.start[b] as usize, self.start[b + 1] as usize);
                if s == e {
                    continue;
                }
                let (ranges, nr, foreign) = self.around(i, j, k);
                if foreign {
                    visit(s, e, &ranges[..nr]);
                }
            }
        }
    }
}

/// Adds the repulsion between vertices of different cells to `f` (cell of vertex v: v / `nv`),
/// using and rebuilding `list`. Gather form: every vertex sums the forces from its neighbours
/// in a fixed order, in parallel over vertices, so the result is bit-identical for any thread
/// count and needs no atomics; each pair is evaluated from both sides, and the two evaluations
/// are exact negatives (Newton's third law holds pair by pair). Returns the smallest distance
/// between vertices of different cells found within the range (`f64::INFINITY` if none).
pub fn cell_forces(
    p: &ContactParams,
    list: &mut CellList,
    nv: usize,
    x: &[[f64; 3]],
    f: &mut [[f64; 3]],
) -> f64 {
    use rayon::prelude::*;
    if p.kappa_rep == 0.0 && p.range <= 0.0 {
        return f64::INFINITY;
    }
    list.rebuild_with_cells(x, nv);
    let nb = list.grid.bins;
    let slab = nb[0] * nb[1];
    let mut acc = std::mem::take(&mut list.acc);
    acc.clear();
    acc.resize(x.len(), [0.0; 3]);
    let l = &*list;
    let (lx, ly) = (l.grid.len[0], l.grid.len[1]);
    let r2c = p.range * p.range;
    // One task per z slab of bins; each writes the forces of its own vertices (contiguous in
    // bin order), so there are no write conflicts and the order of every sum is fixed.
    let mut parts: Vec<(usize, &mut [[f64; 3]])> = Vec::with_capacity(nb[2]);
    let mut rest = &mut acc[..];
    for k in 0..nb[2] {
        let n = (l.start[(k + 1) * slab] - l.start[k * slab]) as usize;
        let (a, b) = rest.split_at_mut(n);
        parts.push((k, a));
        rest = b;
    }
    let dmin2 = parts
        .into_par_iter()
        .map(|(k, out)| {
            let base = l.start[k * slab] as usize;
            // Vertices of bins with no other cell around keep the zero of `acc`.
            let mut dmin2 = f64::INFINITY;
            l.plane_bins(k, |s, e, ranges| {
                for v in s..e {
                    let xi = l.sorted_x[v];
                    let ci = l.sorted_cell[v];
                    let mut a = [0.0; 3];
                    for &(rs, re) in ranges {
                        for (xj, &cj) in l.sorted_x[rs..re].iter().zip(&l.sorted_cell[rs..re]) {
                            // Both wrapped into [0, L): one shift gives the minimum image,
                            // and the separation stays exactly odd under i ↔ j. The
                            // distance first and one test after: most candidates are of the
                            // vertex's own cell or out of range, so the test is predictable.
                            let d = [
                                near_image(xi[0] - xj[0], lx),
                                near_image(xi[1] - xj[1], ly),
                                xi[2] - xj[2],
                            ];
                            let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                            if r2 < r2c && cj != ci {
                                p.add_pair(d, r2, &mut a, &mut dmin2);
                            }
                        }
                    }
                    out[v - base] = a;
                }
            });
            dmin2
        })
        .reduce(|| f64::INFINITY, f64::min);
    f.par_iter_mut()
        .zip(l.pos_of.par_iter())
        .with_min_len(4096)
        .for_each(|(fi, k)| {
            let a = acc[k.load(std::sync::atomic::Ordering::Relaxed) as usize];
            fi[0] += a[0];
            fi[1] += a[1];
            fi[2] += a[2];
        });
    list.acc = acc;
    dmin2.sqrt()
}

/// Verlet list of the vertex pairs of different cells closer than range + skin, so that the
/// cell list is rebuilt only every few dozen steps instead of every step.
///
/// Rebuild test (exact, for any motion): every vertex moves by S (z_b − L_z/2) x̂ (the imposed
/// shear, S the strain since the build, z_b its height then) plus a rest N. A pair now closer
/// than the range d_c was at the build closer than (d_c + 2 N_max)/(1 − |S|), so no pair is
/// missed while that stays below d_c + skin; the list is rebuilt as soon as it does not.
/// A vertex sums its partners in ascending index order, so the forces do not depend on when
/// the list was built: they are bit-identical to a list rebuilt every step (resuming a run
/// gives the same result as never stopping), and to any thread count.
#[derive(Debug)]
pub struct PairList {
    list: CellList,
    size: [usize; 3],
    /// The range the list was built for (NaN: never built).
    built_range: f64,
    /// Positions and accumulated strain at the build.
    x_ref: Vec<[f64; 3]>,
    strain: f64,
    /// Vertices with partners, ascending; their partners at `starts[e]..starts[e + 1]`.
    verts: Vec<u32>,
    starts: Vec<u32>,
    partners: Vec<u32>,
    /// Rebuilds so far.
    pub rebuilds: u64,
}

impl PairList {
    /// Skin in lattice spacings: pairs up to range + skin are listed.
    pub const SKIN: f64 = 0.5;

    /// An empty list for a box of `size` (built on first use).
    pub fn new(size: [usize; 3], range: f64) -> PairList {
        PairList {
            list: CellList::new(size, range + Self::SKIN),
            size,
            built_range: f64::NAN,
            x_ref: Vec::new(),
            strain: 0.0,
            verts: Vec::new(),
            starts: vec![0],
            partners: Vec::new(),
            rebuilds: 0,
        }
    }

    /// Listed pairs (each counted from both sides).
    pub fn len(&self) -> usize {
        self.partners.len()
    }

    /// No pairs listed.
    pub fn is_empty(&self) -> bool {
        self.partners.is_empty()
    }

    /// Whether a pair now within `range` may be missing from the list (see the type's doc).
    fn stale(&self, range: f64, x: &[[f64; 3]]) -> bool {
        use rayon::prelude::*;
        if self.built_range != range || self.x_ref.len() != x.len() || self.strain.abs() >= 0.5 {
            return true;
        }
        let (lx, ly, half) = (
            self.size[0] as f64,
            self.size[1] as f64,
            0.5 * self.size[2] as f64,
        );
        let s = self.strain;
        let n2 = x
            .par_iter()
            .zip(self.x_ref.par_iter())
            .with_min_len(4096)
            .map(|(p, q)| {
                let d = [
                    min_image(p[0] - q[0] - s * (q[2] - half), lx),
                    min_image(p[1] - q[1], ly),
                    p[2] - q[2],
                ];
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            })
            .reduce(|| 0.0, f64::max);
        // 1e-9: a margin for the round-off of the displacements.
        range + 2.0 * n2.sqrt() + 1e-9 >= (1.0 - s.abs()) * (range + Self::SKIN)
    }

    /// Lists every pair of vertices of different cells closer than range + skin.
    fn rebuild(&mut self, range: f64, nv: usize, x: &[[f64; 3]]) {
        use rayon::prelude::*;
        if self.built_range != range {
            self.list = CellList::new(self.size, range + Self::SKIN);
        }
        let l = &mut self.list;
        l.rebuild_with_cells(x, nv);
        let l = &*l;
        let (lx, ly) = (l.grid.len[0], l.grid.len[1]);
        let cut2 = (range + Self::SKIN).powi(2);
        // Pairs as (vertex << 32 | partner): sorted, they are the list in canonical order.
        let mut keys: Vec<u64> = (0..l.grid.bins[2])
            .into_par_iter()
            .flat_map_iter(|k| {
                let mut out = Vec::new();
                l.plane_bins(k, |s, e, ranges| {
                    for v in s..e {
                        let (xi, ci) = (l.sorted_x[v], l.sorted_cell[v]);
                        let vi = (l.items[v] as u64) << 32;
                        for &(rs, re) in ranges {
                            for w in rs..re {
                                let xj = l.sorted_x[w];
                                let d = [
                                    near_image(xi[0] - xj[0], lx),
                                    near_image(xi[1] - xj[1], ly),
                                    xi[2] - xj[2],
                                ];
                                if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < cut2
                                    && l.sorted_cell[w] != ci
                                {
                                    out.push(vi | l.items[w] as u64);
                                }
                            }
                        }
                    }
                });
                out
            })
            .collect();
        keys.par_sort_unstable();
        self.verts.clear();
        self.starts.clear();
        self.partners.clear();
        for &key in &keys {
            let v = (key >> 32) as u32;
            if self.verts.last() != Some(&v) {
                self.verts.push(v);
                self.starts.push(self.partners.len() as u32);
            }
            self.partners.push(key as u32);
        }
        self.starts.push(self.partners.len() as u32);
        self.x_ref.clear();
        self.x_ref.extend_from_slice(x);
        self.strain = 0.0;
        self.built_range = range;
        self.rebuilds += 1;
    }

    /// Brings the list up to date for positions `x` after an imposed shear `strain_step`.
    fn update(&mut self, range: f64, nv: usize, x: &[[f64; 3]], strain_step: f64) {
        self.strain += strain_step;
        if self.stale(range, x) {
            self.rebuild(range, nv, x);
        }
    }

    /// Adds the vertex–surface repulsion between different cells to `f` (see [`surface`]),
    /// `strain_step` as in [`PairList::forces`]. Returns the smallest vertex–surface distance
    /// within the range (`f64::INFINITY` if none).
    pub fn surface_forces(
        &mut self,
        p: &ContactParams,
        rings: &surface::Rings,
        x: &[[f64; 3]],
        strain_step: f64,
        f: &mut [[f64; 3]],
    ) -> f64 {
        if p.kappa_rep == 0.0 && p.range <= 0.0 {
            return f64::INFINITY;
        }
        self.update(p.range + rings.reach, rings.nv(), x, strain_step);
        surface::forces(
            p,
            rings,
            self.size,
            x,
            &self.verts,
            &self.starts,
            &self.partners,
            f,
        )
    }

    /// Adds the repulsion between vertices of different cells to `f` (as [`cell_forces`], whose
    /// forces these equal to round-off), `strain_step` being the imposed shear strain since the
    /// last call (the reference motion of the rebuild test). Returns the smallest distance
    /// between vertices of different cells within the range (`f64::INFINITY` if none).
    pub fn forces(
        &mut self,
        p: &ContactParams,
        nv: usize,
        x: &[[f64; 3]],
        strain_step: f64,
        f: &mut [[f64; 3]],
    ) -> f64 {
        use rayon::prelude::*;
        if p.kappa_rep == 0.0 && p.range <= 0.0 {
            return f64::INFINITY;
        }
        self.update(p.range, nv, x, strain_step);
        let (lx, ly) = (self.size[0] as f64, self.size[1] as f64);
        let r2c = p.range * p.range;
        let (verts, starts, partners) = (&self.verts[..], &self.starts[..], &self.partners[..]);
        // Blocks of vertices in parallel, each adding to its own slice of f. Only vertices with
        // a partner in range are touched, so which vertices happen to be listed does not show.
        const BLOCK: usize = 4096;
        let dmin2 = f
            .par_chunks_mut(BLOCK)
            .enumerate()
            .map(|(b, fb)| {
                let base = (b * BLOCK) as u32;
                let lo = verts.partition_point(|&v| v < base);
                let hi = lo + verts[lo..].partition_point(|&v| v < base + BLOCK as u32);
                let mut dmin2 = f64::INFINITY;
                for e in lo..hi {
                    let v = verts[e] as usize;
                    let xi = x[v];
                    let (mut a, mut hit) = ([0.0; 3], false);
                    for &j in &partners[starts[e] as usize..starts[e + 1] as usize] {
                        let xj = x[j as usize];
                        let d = [
                            min_image(xi[0] - xj[0], lx),
                            min_image(xi[1] - xj[1], ly),
                            xi[2] - xj[2],
                        ];
                        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                        if r2 < r2c {
                            p.add_pair(d, r2, &mut a, &mut dmin2);
                            hit = true;
                        }
                    }
                    if hit {
                        let fi = &mut fb[v - base as usize];
                        fi[0] += a[0];
                        fi[1] += a[1];
                        fi[2] += a[2];
                    }
                }
                dmin2
            })
            .reduce(|| f64::INFINITY, f64::min);
        dmin2.sqrt()
    }
}

/// The same forces as [`cell_forces`] by brute force over all pairs (O(N²); the reference
/// for tests).
pub fn cell_forces_brute(
    p: &ContactParams,
    size: [usize; 3],
    nv: usize,
    x: &[[f64; 3]],
    f: &mut [[f64; 3]],
) {
    let (lx, ly) = (size[0] as f64, size[1] as f64);
    for i in 0..x.len() {
        for j in 0..x.len() {
            if i / nv == j / nv {
                continue;
            }
            if let Some(g) = pair_force(p, x[i], x[j], lx, ly) {
                for k in 0..3 {
                    f[i][k] += g[k];
                }
            }
        }
    }
}

/// Smallest distance between vertices of different cells (minimum image in x and y), by
/// brute force over cell pairs whose bounding boxes come closer than `cutoff`; the distances
/// beyond `cutoff` are not resolved (returns `cutoff` if no pair is nearer).
pub fn min_vertex_distance(size: [usize; 3], nv: usize, x: &[[f64; 3]], cutoff: f64) -> f64 {
    let mut list = CellList::new(size, cutoff);
    list.rebuild(x);
    let (lx, ly) = (size[0] as f64, size[1] as f64);
    let mut best2 = cutoff * cutoff;
    for (i, xi) in x.iter().enumerate() {
        list.for_near(*xi, |j| {
            if j / nv == i / nv {
                return;
            }
            let d = [
                min_image(xi[0] - x[j][0], lx),
                min_image(xi[1] - x[j][1], ly),
                xi[2] - x[j][2],
            ];
            best2 = best2.min(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        });
    }
    best2.sqrt()
}

/// Adds the springs tying wall-layer vertices to their anchors: F = −k (x − anchor).
pub fn anchor_forces(k: f64, x: &[[f64; 3]], anchors: &[[f64; 3]], f: &mut [[f64; 3]]) {
    for ((xi, a), fi) in x.iter().zip(anchors).zip(f.iter_mut()) {
        for d in 0..3 {
            fi[d] -= k * (xi[d] - a[d]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The force is −dE/dd by central differences (relative 1e-7: the step is 1e-6 of d, so
    /// the truncation error is ~1e-12 relative and round-off ~1e-10).
    #[test]
    fn force_is_gradient() {
        let p = ContactParams {
            kappa_rep: 2e-3,
            range: 1.0,
            surface: false,
        };
        for d in [0.2, 0.5, 0.9] {
            let h = 1e-6 * d;
            let fd = -(p.energy(d + h) - p.energy(d - h)) / (2.0 * h);
            assert!(
                (fd - p.force(d)).abs() < 1e-7 * p.force(d).abs(),
                "d={d}: {fd} vs {}",
                p.force(d)
            );
        }
        assert_eq!(p.force(1.0), 0.0);
        assert!(p.energy(1.0).abs() < 1e-18);
    }

    #[test]
    fn walls_push_inwards() {
        let p = ContactParams::default();
        let x = vec![[1.0, 1.0, 0.5], [1.0, 1.0, 9.5], [1.0, 1.0, 5.0]];
        let mut f = vec![[0.0; 3]; 3];
        wall_forces(&p, 10.0, &x, &mut f);
        assert!(f[0][2] > 0.0 && f[1][2] < 0.0 && f[2][2] == 0.0);
        assert!((f[0][2] + f[1][2]).abs() < 1e-18);
    }
}
