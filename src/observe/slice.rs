//! The suspension in one plane: every cell's cross-section with the plane y = y0 of a box
//! periodic in x and y, and the instantaneous layer profiles Ht(z) and u_x(z).
//!
//! Vertex positions are not wrapped into the box (a cell drifts on in x), so each cell is cut
//! with the periodic images of the plane that cross it, shifted so that its vertex centroid
//! lies in 0 ≤ x < L_x, and a section reaching past x = 0 or x = L_x comes twice, whole, the
//! second copy one period over: drawn clipped to the box, a cell crossing the boundary shows
//! wrapped, and each copy stays a closed curve (so it can be filled).

use super::cells::cross_section;
use super::profiles::cell_volume_per_layer;
use crate::scene::World;

/// A segment (x, z) of a cross-section.
pub type Segment = [[f64; 2]; 2];

/// Most periodic images of the plane one cell is cut with (a wildly deformed cell of a run
/// going unstable could span many periods; it is drawn with the first few).
const MAX_IMAGES: i64 = 3;

/// Every cell's cross-section with the plane y = `y0` (any value; it is taken modulo L_y), in
/// box coordinates (x, z); `size` is the box (L_x, L_y, L_z). Cells with non-finite vertices
/// have no section. Only cells whose vertices straddle an image of the plane are cut.
pub fn sections(
    x: &[[f64; 3]],
    nv: usize,
    triangles: &[[u32; 3]],
    size: [f64; 3],
    y0: f64,
) -> Vec<Vec<Segment>> {
    let [lx, ly, _] = size;
    if nv == 0 || !(lx > 0.0 && ly > 0.0 && y0.is_finite()) {
        return Vec::new();
    }
    x.chunks_exact(nv)
        .map(|cell| {
            let (mut lo, mut hi, mut sx) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
            for p in cell {
                lo = lo.min(p[1]);
                hi = hi.max(p[1]);
                sx += p[0];
            }
            let cx = sx / nv as f64;
            if !(lo.is_finite() && hi.is_finite() && cx.is_finite()) {
                return Vec::new();
            }
            let k0 = ((lo - y0) / ly).ceil() as i64;
            let k1 = (((hi - y0) / ly).floor() as i64).min(k0 + MAX_IMAGES - 1);
            let shift = (cx / lx).floor() * lx;
            let mut out = Vec::new();
            for k in k0..=k1 {
                out.extend(
                    cross_section(cell, triangles, y0 + k as f64 * ly)
                        .into_iter()
                        .map(|s| moved(s, -shift)),
                );
            }
            let (a, b) = out
                .iter()
                .flatten()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p[0]), b.max(p[0]))
                });
            let n = out.len();
            for (past, by) in [(a < 0.0, lx), (b > lx, -lx)] {
                if past {
                    for i in 0..n {
                        out.push(moved(out[i], by));
                    }
                }
            }
            out
        })
        .collect()
}

/// A segment moved by `dx` in x.
fn moved(s: Segment, dx: f64) -> Segment {
    [[s[0][0] + dx, s[0][1]], [s[1][0] + dx, s[1][1]]]
}

/// The instantaneous layer profiles at the node centres z = k + ½: Ht(z), the cell volume per
/// layer over the layer's volume (all cells), and the layer mean of u_x (None without a fluid
/// or cells).
pub fn instant_profiles(world: &World) -> Option<(Vec<f64>, Vec<f64>)> {
    let (fluid, cells) = (world.fluid.as_ref()?, world.cells.as_ref()?);
    let [nx, ny, nz] = fluid.size();
    let area = (nx * ny) as f64;
    let ht = cell_volume_per_layer(cells, nz)
        .into_iter()
        .map(|v| v / area)
        .collect();
    Some((ht, fluid.ux_profile()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::membrane::mesh::Mesh;

    fn sphere_at(r: f64, n: usize, c: [f64; 3]) -> Mesh {
        let mut m = Mesh::sphere(r, n);
        m.translate(c);
        m
    }

    /// Radii from (cx, cz) of the section's end points.
    fn radii(segs: &[Segment], cx: f64, cz: f64) -> (f64, f64) {
        segs.iter()
            .flatten()
            .map(|p| ((p[0] - cx).powi(2) + (p[1] - cz).powi(2)).sqrt())
            .fold((f64::INFINITY, 0.0), |(a, b), r| (a.min(r), b.max(r)))
    }

    /// A sphere of radius R cut at distance d from its centre gives a closed circle of radius
    /// √(R² − d²): the end points lie on the mesh's edges, chords of the sphere, so within the
    /// mesh's sagitta inside it and never outside (planes clear of the mesh's vertices).
    #[test]
    fn a_spheres_section_is_its_circle() {
        let (r, c) = (5.0, [10.0, 8.0, 12.0]);
        let m = sphere_at(r, 8, c);
        let size = [30.0, 20.0, 24.0];
        for d in [0.3, 1.7, 3.1, 4.3] {
            let s = sections(
                &m.positions,
                m.positions.len(),
                &m.triangles,
                size,
                c[1] + d,
            );
            assert_eq!(s.len(), 1);
            let want = (r * r - d * d).sqrt();
            let (lo, hi) = radii(&s[0], c[0], c[2]);
            assert!(hi <= want + 1e-9, "d {d}: {hi} > {want}");
            // An edge of length e lies at least R − e²/(8R) from the centre; twice the mean
            // edge bounds the longest.
            let sag = (2.0 * m.mean_edge_length()).powi(2) / (8.0 * r);
            let least = ((r - sag).powi(2) - d * d).sqrt();
            assert!(lo >= least - 1e-9, "d {d}: {lo} < {least}");
            // Closed: every end point is shared by two segments.
            let pts: Vec<[f64; 2]> = s[0].iter().flatten().copied().collect();
            for p in &pts {
                let same = pts
                    .iter()
                    .filter(|q| (q[0] - p[0]).hypot(q[1] - p[1]) < 1e-12);
                assert_eq!(same.count(), 2, "d {d}: an open end at {p:?}");
            }
        }
        // Past the sphere, and for a non-finite plane, nothing.
        let s = sections(
            &m.positions,
            m.positions.len(),
            &m.triangles,
            size,
            c[1] + 5.5,
        );
        assert!(s[0].is_empty());
        let s = sections(
            &m.positions,
            m.positions.len(),
            &m.triangles,
            size,
            f64::NAN,
        );
        assert!(s.is_empty());
    }

    /// The plane is periodic in y and the cell is put back into the box in x: a sphere one
    /// period over in each gives the same section, and so does the plane one period over.
    #[test]
    fn periodic_images_give_the_same_section() {
        let size = [30.0, 20.0, 24.0];
        let a = sphere_at(4.0, 6, [10.0, 8.0, 12.0]);
        let b = sphere_at(4.0, 6, [10.0 + 60.0, 8.0 - 20.0, 12.0]);
        let n = a.positions.len();
        let sa = sections(&a.positions, n, &a.triangles, size, 9.0);
        let sb = sections(&b.positions, n, &b.triangles, size, 9.0);
        let sc = sections(&a.positions, n, &a.triangles, size, 29.0);
        let close = |u: &[Segment], v: &[Segment]| {
            u.len() == v.len()
                && u.iter()
                    .zip(v)
                    .all(|(p, q)| (0..2).all(|i| (0..2).all(|j| (p[i][j] - q[i][j]).abs() < 1e-9)))
        };
        assert!(!sa[0].is_empty());
        assert!(close(&sa[0], &sb[0]) && close(&sa[0], &sc[0]));
    }

    /// A cell across x = L_x shows on both sides: its section, and a copy one period over.
    #[test]
    fn a_cell_across_the_x_boundary_shows_wrapped() {
        let size = [30.0, 20.0, 24.0];
        let m = sphere_at(4.0, 6, [29.0, 8.0, 12.0]);
        let s = sections(&m.positions, m.positions.len(), &m.triangles, size, 8.0);
        let xs: Vec<f64> = s[0].iter().flatten().map(|p| p[0]).collect();
        // Both sides of the box are reached: near x = 25…30 and, wrapped, near 0…3.
        assert!(xs.iter().any(|x| (24.0..26.0).contains(x)));
        assert!(xs.iter().any(|x| (2.0..4.0).contains(x)));
        // The whole section, then the whole of it one period back: two closed curves.
        let n = s[0].len() / 2;
        assert_eq!(s[0].len(), 2 * n);
        for (g, back) in s[0][..n].iter().zip(&s[0][n..]) {
            assert_eq!(*back, moved(*g, -30.0));
        }
        assert!(s[0][..n].iter().flatten().any(|p| p[0] > 30.0));
    }

    /// Several cells in one array: each gets its own list, in order; a cell with a non-finite
    /// vertex has none.
    #[test]
    fn cells_are_cut_one_by_one() {
        let size = [30.0, 20.0, 24.0];
        let a = sphere_at(3.0, 4, [5.0, 10.0, 6.0]);
        let b = sphere_at(3.0, 4, [20.0, 2.0, 15.0]);
        let mut c = sphere_at(3.0, 4, [12.0, 10.0, 12.0]);
        c.positions[3][0] = f64::NAN;
        let x: Vec<[f64; 3]> = [&a, &b, &c]
            .iter()
            .flat_map(|m| m.positions.iter().copied())
            .collect();
        let s = sections(&x, a.positions.len(), &a.triangles, size, 10.0);
        assert_eq!(s.len(), 3);
        assert!(!s[0].is_empty() && s[1].is_empty() && s[2].is_empty());
    }
}
