//! `fluid.xdmf` + `fluid.h5`: the lattice at the export, a 3-D co-rectilinear grid whose node
//! (i, j, k) sits at (i + ½, j + ½, k + ½), with the velocity (Guo's half-force corrected) and
//! the density.

use std::path::{Path, PathBuf};

use super::super::hdf5::{Attr, Group};
use crate::scene::World;

/// The index of the lattice fields.
pub const INDEX: &str = "fluid.xdmf";
/// Its heavy data.
pub const DATA_FILE: &str = "fluid.h5";

/// Writes `fluid.xdmf` and `fluid.h5` into `dir` when the world has a fluid.
pub fn write(dir: &Path, world: &World) -> Result<Vec<PathBuf>, super::super::IoError> {
    let Some(f) = world.fluid.as_ref() else {
        return Ok(Vec::new());
    };
    let [nx, ny, nz] = f.size();
    let nn = f.nodes();
    let (mut rho, mut ux, mut uy, mut uz) =
        (vec![0.0; nn], vec![0.0; nn], vec![0.0; nn], vec![0.0; nn]);
    f.fill_macroscopic(&mut rho, &mut ux, &mut uy, &mut uz);
    let mut u = Vec::with_capacity(3 * nn);
    for i in 0..nn {
        u.extend([ux[i], uy[i], uz[i]]);
    }
    drop((ux, uy, uz));
    let mut h5 = Group::new();
    h5.attr("format", Attr::Str("rheoscope-fluid-fields".into()))
        .attr("step", Attr::U64(world.step))
        .attr("strain", Attr::F64(world.strain));
    h5.f64s("velocity", &[nz, ny, nx, 3], u);
    h5.f64s("density", &[nz, ny, nx], rho);
    let h5_path = dir.join(DATA_FILE);
    super::write_h5(&h5_path, h5)?;
    let item =
        |dims: &str, path: &str| super::data_item(dims, "Float", 8, &format!("{DATA_FILE}:{path}"));
    let xml = format!(
        r#"<?xml version="1.0" encoding="utf-8"?>
<!-- rheoscope {version}: {name}, lattice at step {step}, strain {strain}. Heavy data in {DATA_FILE}. -->
<Xdmf Version="3.0">
  <Domain>
    <Grid Name="lattice" GridType="Uniform">
      <Time Value="{step}"/>
      <Topology TopologyType="3DCoRectMesh" Dimensions="{nz} {ny} {nx}"/>
      <Geometry GeometryType="ORIGIN_DXDYDZ">
        <DataItem Dimensions="3" NumberType="Float" Precision="8" Format="XML">0.5 0.5 0.5</DataItem>
        <DataItem Dimensions="3" NumberType="Float" Precision="8" Format="XML">1 1 1</DataItem>
      </Geometry>
{vel}
{rho}
    </Grid>
  </Domain>
</Xdmf>
"#,
        version = env!("CARGO_PKG_VERSION"),
        name = super::escape(&world.plan.name),
        step = world.step,
        strain = world.strain,
        vel = super::attribute(
            6,
            "velocity",
            "Vector",
            &item(&format!("{nz} {ny} {nx} 3"), "/velocity")
        ),
        rho = super::attribute(
            6,
            "density",
            "Scalar",
            &item(&format!("{nz} {ny} {nx}"), "/density")
        ),
    );
    let xdmf = dir.join(INDEX);
    super::super::write_atomic(&xdmf, xml.as_bytes())?;
    Ok(vec![xdmf, h5_path])
}
