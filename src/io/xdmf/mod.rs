//! Files for ParaView (File → Open, reader "XDMF Reader"; XDMF 3 with HDF5 heavy data): the
//! cell meshes as a time series in `cells.xdmf`, the lattice in `fluid.xdmf` + `fluid.h5`.
//!
//! `cells.xdmf` is one temporal collection (`GridType="Collection"`,
//! `CollectionType="Temporal"`) of triangle grids, one per frame, which ParaView opens as one
//! animated dataset and `meshio.xdmf.TimeSeriesReader` reads. Each frame grid has a `<Time>`
//! (the strain with `run.mesh_every_strain`, else the step), `<Information>` items `step` and
//! `strain`, the topology, the geometry (vertex positions, unwrapped: a cell crossing the
//! periodic x/y boundary stays whole) and the point data `position`, `velocity`, `force` and
//! `cell` (the cell index). `position` repeats the geometry (the same dataset) so readers
//! that take the geometry of the first frame only still see the motion.
//!
//! With `run.mesh_every` or `run.mesh_every_strain` the runner writes a frame file
//! `mesh/frame-<step:09>.h5` when one is due and rewrites the index after every frame
//! ([`Series`]); the triangles, the same for every frame, are in `mesh/triangles.h5`. Every
//! file is written atomically, so a run killed at any moment leaves a readable series up to
//! its last frame. Without either key the export writes a one-frame series of the state
//! it has, its heavy data in `cells.h5`.
//!
//! Array layouts are C order (last index fastest): vectors are [N, 3] in the order of the
//! snapshot's `cells/positions`; the lattice's are [nz, ny, nx, 3], x fastest.

mod fluid;
mod series;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::hdf5::{Attr, Group, Values};
use crate::preset::MeshEvery;
use crate::scene::{Cells, World};

pub use series::{frame_file, read_index, Frame, Series};

/// The index of the cell-mesh series.
pub const INDEX: &str = "cells.xdmf";
/// The heavy data of the one-frame series the export writes without a mesh cadence.
pub const DATA_FILE: &str = "cells.h5";
/// The folder of the series' frame files.
pub const MESH_DIR: &str = "mesh";
/// The triangles of every frame, relative to the run folder.
pub const TOPOLOGY_FILE: &str = "mesh/triangles.h5";
/// The `format` attribute of a frame file.
pub const FRAME_FORMAT: &str = "rheoscope-mesh-frame";

/// Writes the ParaView files of the export into `dir` and returns the files written:
/// `fluid.xdmf` + `fluid.h5` with a fluid and, when the plan has no mesh cadence (whose
/// series the runner keeps), `cells.xdmf` + `cells.h5` as a one-frame series.
pub fn write(dir: &Path, world: &World) -> Result<Vec<PathBuf>, super::IoError> {
    let mut files = Vec::new();
    if let (Some(c), None) = (world.cells.as_ref(), world.plan.run.mesh_every) {
        let mut h5 = frame_group(world, c);
        let (tris, nt) = triangles(c);
        h5.data("triangles", &[nt, 3], Values::I32(tris));
        let h5_path = dir.join(DATA_FILE);
        write_h5(&h5_path, h5)?;
        let frame = Frame {
            step: world.step,
            strain: world.strain,
        };
        let xml = index_xml(world, &[frame], |_| DATA_FILE.to_string(), DATA_FILE);
        let xdmf = dir.join(INDEX);
        super::write_atomic(&xdmf, xml.as_bytes())?;
        files.extend([xdmf, h5_path]);
    }
    files.extend(fluid::write(dir, world)?);
    Ok(files)
}

/// The datasets of one frame: `position`, `velocity`, `force` [N, 3] and `cell` \[N\], with
/// the attributes `format`, `step`, `strain` and `preset`.
fn frame_group(world: &World, c: &Cells) -> Group {
    let n = c.x.len();
    let nv = c.nv().max(1);
    let flat = |v: &[[f64; 3]]| v.iter().flatten().copied().collect::<Vec<f64>>();
    let mut g = Group::new();
    g.attr("format", Attr::Str(FRAME_FORMAT.into()))
        .attr("step", Attr::U64(world.step))
        .attr("strain", Attr::F64(world.strain))
        .attr("preset", Attr::Str(world.plan.name.clone()));
    g.f64s("position", &[n, 3], flat(&c.x));
    g.f64s("velocity", &[n, 3], flat(&c.u));
    g.f64s("force", &[n, 3], flat(&c.f));
    g.data(
        "cell",
        &[n],
        Values::I32((0..n).map(|i| (i / nv) as i32).collect()),
    );
    g
}

/// The triangles of all cells (vertex indices into the [N, 3] arrays) and their number.
fn triangles(c: &Cells) -> (Vec<i32>, usize) {
    let nv = c.nv();
    let nt = c.reference.triangles.len() * c.n_cells;
    let mut tris = Vec::with_capacity(3 * nt);
    for cell in 0..c.n_cells {
        for t in &c.reference.triangles {
            tris.extend(t.iter().map(|&v| (v as usize + cell * nv) as i32));
        }
    }
    (tris, nt)
}

/// Encodes a tree and writes it atomically.
fn write_h5(path: &Path, root: Group) -> Result<(), super::IoError> {
    let bytes = super::hdf5::to_bytes(root).map_err(|e| super::IoError {
        path: path.display().to_string(),
        source: std::io::Error::other(e.to_string()),
        hint: String::new(),
    })?;
    super::write_atomic(path, &bytes)
}

/// The text of `cells.xdmf` for `frames` of the world's cells: `file` names each frame's HDF5
/// file and `topology` the one with the triangles, both relative to the run folder.
fn index_xml(
    world: &World,
    frames: &[Frame],
    file: impl Fn(&Frame) -> String,
    topology: &str,
) -> String {
    let (n, nt) = world
        .cells
        .as_ref()
        .map(|c| (c.x.len(), c.reference.triangles.len() * c.n_cells))
        .unwrap_or((0, 0));
    let by_strain = matches!(world.plan.run.mesh_every, Some(MeshEvery::Strain(_)));
    let item = data_item;
    let vector = |f: &str, name: &str| item(&format!("{n} 3"), "Float", 8, &format!("{f}:/{name}"));
    let mut grids = String::new();
    for fr in frames {
        let f = file(fr);
        let time = if by_strain {
            format!("{}", fr.strain)
        } else {
            format!("{}", fr.step)
        };
        let pos = vector(&f, "position");
        let _ = write!(
            grids,
            r#"      <Grid Name="step {step}" GridType="Uniform">
        <Time Value="{time}"/>
        <Information Name="step" Value="{step}"/>
        <Information Name="strain" Value="{strain}"/>
        <Topology TopologyType="Triangle" NumberOfElements="{nt}">
          {tri}
        </Topology>
        <Geometry GeometryType="XYZ">
          {pos}
        </Geometry>
{attrs}
      </Grid>
"#,
            step = fr.step,
            strain = fr.strain,
            tri = item(
                &format!("{nt} 3"),
                "Int",
                4,
                &format!("{topology}:/triangles")
            ),
            attrs = [
                attribute(8, "position", "Vector", &pos),
                attribute(8, "velocity", "Vector", &vector(&f, "velocity")),
                attribute(8, "force", "Vector", &vector(&f, "force")),
                attribute(
                    8,
                    "cell",
                    "Scalar",
                    &item(&format!("{n}"), "Int", 4, &format!("{f}:/cell"))
                ),
            ]
            .join("\n"),
        );
    }
    let cadence = world
        .plan
        .run
        .mesh_every
        .map(|m| m.describe())
        .unwrap_or_else(|| "the state at the export".into());
    format!(
        r#"<?xml version="1.0" encoding="utf-8"?>
<!-- rheoscope {version}: {name}, cell meshes, {count} frame(s), {cadence}; time is the {time}. -->
<Xdmf Version="3.0">
  <Domain>
    <Grid Name="cells" GridType="Collection" CollectionType="Temporal">
{grids}    </Grid>
  </Domain>
</Xdmf>
"#,
        version = env!("CARGO_PKG_VERSION"),
        name = escape(&world.plan.name),
        count = frames.len(),
        cadence = escape(&cadence),
        time = if by_strain { "strain" } else { "step" },
    )
}

/// An XDMF `DataItem` that points to the HDF5 dataset `at` (`file:/path`).
fn data_item(dims: &str, ty: &str, prec: u8, at: &str) -> String {
    format!(
        "<DataItem Dimensions=\"{dims}\" NumberType=\"{ty}\" Precision=\"{prec}\" Format=\"HDF\">{at}</DataItem>"
    )
}

/// A node-centred XDMF `Attribute` of `kind` ("Vector" or "Scalar") holding `item`, indented
/// by `indent` spaces (its three lines, without a final newline).
fn attribute(indent: usize, name: &str, kind: &str, item: &str) -> String {
    let pad = " ".repeat(indent);
    format!(
        "{pad}<Attribute Name=\"{name}\" AttributeType=\"{kind}\" Center=\"Node\">\n{pad}  {item}\n{pad}</Attribute>"
    )
}

/// XML-escapes text for a comment or attribute.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace("--", "- -")
}
