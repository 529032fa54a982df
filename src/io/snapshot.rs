//! Snapshots: the full restart state in `snapshot-<step:09>.h5`, written atomically
//! (temporary file in the same folder, fsync, rename).
//!
//! Layout (format version 3; every name is read back by [`read`] and by the h5py test):
//!
//! | path | content |
//! |---|---|
//! | `/` attributes | `format = "rheoscope-snapshot"`, `format_version`, `rheoscope_version`, `step`, `strain`, `preset`, `plan_json` (the [`Plan`] as JSON), `preset_toml` (the merged TOML text) |
//! | `/fluid` | attributes `size` [nx, ny, nz], `steps_done`, `wall_speed`, `tau`; `populations` [nz, ny, nx, 19] (canonical direction order), `force` [nz, ny, nx, 3] when the scene has a force field |
//! | `/cells` | attributes `n_cells`, `n_vertices`, `wall_cells`, `min_distance` (when finite), `placement_json` (the packer's report, when packed); `positions`, `velocities`, `forces` [N, 3]; `energy` \[n_cells\]; `anchors` [wall_cells·nv, 3] (the wall-layer springs' anchors, which move with the walls) |
//! | `/cells/reference` | the reference mesh: `positions` [nv, 3], `triangles` [nt, 3], `labels` \[nv\] |
//! | `/observer` | attributes `state_json` (the [`Observer`] without its samples), `columns`, `n_samples`; `step` \[ns\], `strain` \[ns\], `values` [ns, ncol] |
//!
//! Every dataset carries a `crc32` attribute (CRC-32 of its values' little-endian bytes),
//! verified on reading: a damaged dataset is refused, naming it and the file.
//!
//! Version 3 added the checksums (older files are read with a warning); version 2 added
//! `wall_cells`, `anchors`, `min_distance` and `placement_json`; reading a snapshot never
//! re-runs the packer. Version 1 files are read when they hold no wall layers. Every shape is
//! held against the file's length before anything is allocated for it.
//!
//! The time series is stored as datasets rather than inside the JSON because JSON has no NaN
//! (the first sample's ω̄/γ̇ is NaN by design) and the datasets keep every value bit for bit.
//! JSON numbers round-trip exactly (serde_json's `float_roundtrip`).

use std::path::{Path, PathBuf};

use serde_json::Value;

use super::hdf5::{Attr, Group, Reader, Values};
use crate::membrane::{geometry, CellModel, Mesh};
use crate::observe::{Observer, Sample};
use crate::preset::{Plan, Population};
use crate::scene::{Cells, World};

/// The `format` attribute of a snapshot.
pub const FORMAT: &str = "rheoscope-snapshot";
/// The layout version this build writes and reads.
pub const FORMAT_VERSION: u64 = 3;

/// Errors reading a snapshot.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// Not readable, damaged (a checksum differs), or not a rheoscope snapshot (exit 2).
    #[error("cannot read snapshot {path}: {reason}")]
    Unreadable {
        /// File.
        path: String,
        /// Why.
        reason: String,
    },
    /// Sound, but its world does not fit in memory (exit 3).
    #[error("cannot resume snapshot {path}: {source}")]
    Memory {
        /// File.
        path: String,
        /// What could not be allocated.
        source: crate::mem::AllocError,
    },
}

/// The file name of the snapshot at `step`.
pub fn file_name(step: u64) -> String {
    format!("snapshot-{step:09}.h5")
}

/// Writes `snapshot-<step:09>.h5` into `dir` atomically and returns its path.
pub fn write(dir: &Path, world: &World, observer: &Observer) -> Result<PathBuf, super::IoError> {
    let path = dir.join(file_name(world.step));
    let bytes = super::hdf5::to_bytes(encode(world, observer)).map_err(|e| super::IoError {
        path: path.display().to_string(),
        source: std::io::Error::other(e.to_string()),
        hint: String::new(),
    })?;
    super::write_atomic(&path, &bytes)?;
    Ok(path)
}

fn xyz(v: &[[f64; 3]]) -> Vec<f64> {
    v.iter().flatten().copied().collect()
}

/// The HDF5 tree of a snapshot.
fn encode(world: &World, observer: &Observer) -> Group {
    let plan = &world.plan;
    let mut root = Group::new();
    root.attr("format", Attr::Str(FORMAT.into()))
        .attr("format_version", Attr::U64(FORMAT_VERSION))
        .attr(
            "rheoscope_version",
            Attr::Str(env!("CARGO_PKG_VERSION").into()),
        )
        .attr("step", Attr::U64(world.step))
        .attr("strain", Attr::F64(world.strain))
        .attr("preset", Attr::Str(plan.name.clone()))
        .attr(
            "plan_json",
            Attr::Str(serde_json::to_string(plan).expect("a plan serialises")),
        )
        .attr("preset_toml", Attr::Str(plan.table.clone()));
    if let Some(f) = world.fluid.as_ref() {
        let [nx, ny, nz] = f.size();
        let g = root.group("fluid");
        g.attr("size", Attr::U64s(vec![nx as u64, ny as u64, nz as u64]))
            .attr("steps_done", Attr::U64(f.steps_done()))
            .attr("wall_speed", Attr::F64(f.wall_speed()))
            .attr("tau", Attr::F64(f.params().tau));
        g.f64s("populations", &[nz, ny, nx, 19], f.populations());
        if let Some(ff) = f.force_field() {
            let mut v = Vec::with_capacity(3 * ff.fx.len());
            for i in 0..ff.fx.len() {
                v.extend([ff.fx[i], ff.fy[i], ff.fz[i]]);
            }
            g.f64s("force", &[nz, ny, nx, 3], v);
        }
    }
    if let Some(c) = world.cells.as_ref() {
        let n = c.x.len();
        let g = root.group("cells");
        g.attr("n_cells", Attr::U64(c.n_cells as u64))
            .attr("n_vertices", Attr::U64(c.nv() as u64))
            .attr("wall_cells", Attr::U64(c.wall_cells as u64));
        if c.min_distance.is_finite() {
            g.attr("min_distance", Attr::F64(c.min_distance));
        }
        if let Some(p) = c.placement.as_ref() {
            g.attr(
                "placement_json",
                Attr::Str(serde_json::to_string(p).expect("a placement report serialises")),
            );
        }
        if !c.anchors.is_empty() {
            g.f64s("anchors", &[c.anchors.len(), 3], xyz(&c.anchors));
        }
        g.f64s("positions", &[n, 3], xyz(&c.x));
        g.f64s("velocities", &[n, 3], xyz(&c.u));
        g.f64s("forces", &[n, 3], xyz(&c.f));
        g.f64s("energy", &[c.energy.len()], c.energy.clone());
        let r = g.group("reference");
        let m = &c.reference;
        r.f64s("positions", &[m.positions.len(), 3], xyz(&m.positions));
        r.u64s(
            "triangles",
            &[m.triangles.len(), 3],
            m.triangles
                .iter()
                .flatten()
                .map(|&v| u64::from(v))
                .collect(),
        );
        r.data("labels", &[m.labels.len()], Values::I8(m.labels.clone()));
    }
    let mut state = serde_json::to_value(observer).expect("an observer serialises");
    state["samples"] = Value::Array(Vec::new());
    let g = root.group("observer");
    // Samples up to the world's step only: after a health-check stop the world is back at the
    // last good state while the observer keeps the samples that led to the failure (they go to
    // the exports), and a run resumed from here must not take them twice.
    let samples: Vec<_> = observer
        .samples
        .iter()
        .filter(|s| s.step <= world.step)
        .collect();
    let ns = samples.len();
    let ncol = observer.columns().len();
    g.attr("state_json", Attr::Str(state.to_string()))
        .attr("n_samples", Attr::U64(ns as u64));
    if ncol > 0 {
        g.attr("columns", Attr::Strs(observer.columns().to_vec()));
    }
    if ns > 0 {
        g.u64s("step", &[ns], samples.iter().map(|s| s.step).collect());
        g.f64s("strain", &[ns], samples.iter().map(|s| s.strain).collect());
        if ncol > 0 {
            let mut v = Vec::with_capacity(ns * ncol);
            for s in &samples {
                v.extend_from_slice(&s.values);
            }
            g.f64s("values", &[ns, ncol], v);
        }
    }
    root
}

/// Reads a snapshot back into a world and its observer, ready to continue bit for bit.
///
/// A closing sample the runner took at the end of a run off the sampling grid (its step is not
/// a multiple of `run.sample_every`) is dropped, so the resumed time series matches that of a
/// run that never stopped.
pub fn read(path: &Path) -> Result<(World, Observer), SnapshotError> {
    read_noting(path).map(|(w, o, _)| (w, o))
}

/// [`read`], with the warnings about the file (a snapshot written before checksums).
pub fn read_noting(path: &Path) -> Result<(World, Observer, Vec<String>), SnapshotError> {
    let fail = |reason: String| SnapshotError::Unreadable {
        path: path.display().to_string(),
        reason,
    };
    if !path.exists() {
        return Err(fail("no such file".into()));
    }
    if path.is_dir() {
        return Err(fail(
            "that is a folder; give the snapshot-<step>.h5 file in it".into(),
        ));
    }
    let r = Reader::open(path).map_err(|e| fail(e.to_string()))?;
    let mut memory = None;
    let (world, observer) = decode(&r, &mut memory).map_err(|reason| match memory {
        Some(source) => SnapshotError::Memory {
            path: path.display().to_string(),
            source,
        },
        None => fail(reason),
    })?;
    let unchecked = r.unchecked();
    let mut notes = Vec::new();
    if !unchecked.is_empty() {
        let version = r.attr_u64("/", "format_version").unwrap_or(0);
        if version >= 3 {
            return Err(fail(format!(
                "dataset {} has no checksum although the file's format has them: the file is damaged",
                unchecked[0]
            )));
        }
        notes.push(format!(
            "{} was written without checksums (format version {version}): damage to it cannot be detected",
            path.display()
        ));
    }
    Ok((world, observer, notes))
}

/// The bytes the plan's fluid needs stored: a box larger than the file cannot be its box.
fn check_sizes(plan: &Plan, file_len: u64) -> Result<(), String> {
    let Some([nx, ny, nz]) = plan.box_size else {
        return Ok(());
    };
    let need = [nx, ny, nz, 19, 8]
        .iter()
        .try_fold(1u64, |a, &d| a.checked_mul(d as u64));
    if need.is_none_or(|b| b > file_len) {
        return Err(format!(
            "its box {:?} needs more population bytes than the file holds ({file_len}): the file is damaged",
            [nx, ny, nz]
        ));
    }
    // Positions, velocities and forces of one cell: 72 bytes per vertex of 10n² + 2.
    let n = plan.cells.as_ref().map_or(0, |c| c.mesh_frequency as u64);
    let per_cell = n
        .checked_mul(n)
        .and_then(|m| m.checked_mul(720)?.checked_add(144));
    if per_cell.is_none_or(|b| b > file_len) {
        return Err(format!(
            "its cells' mesh frequency {n} needs more vertex bytes than the file holds ({file_len}): the file is damaged"
        ));
    }
    Ok(())
}

/// Decodes the world and observer; an allocation that fails is put in `memory` (and the
/// error string is empty).
fn decode(
    r: &Reader,
    memory: &mut Option<crate::mem::AllocError>,
) -> Result<(World, Observer), String> {
    let e = |e: super::hdf5::H5Error| e.to_string();
    let root = r
        .attrs("/")
        .map_err(|err| format!("the file is damaged or truncated ({err})"))?;
    match root.get("format").and_then(Attr::as_str) {
        Some(FORMAT) => {}
        Some("rheoscope-run") => {
            return Err("this is a run.h5 of results, not a snapshot; resume from a snapshot-<step>.h5 of the run folder".into())
        }
        Some(other) => return Err(format!("not a rheoscope snapshot (format = {other:?})")),
        None => return Err("not a rheoscope snapshot, or a damaged or truncated one (no `format` attribute at its root)".into()),
    }
    let version = r.attr_u64("/", "format_version").map_err(e)?;
    if !(1..=FORMAT_VERSION).contains(&version) {
        return Err(format!(
            "snapshot format version {version}; this rheoscope {} reads versions 1 to {FORMAT_VERSION}",
            env!("CARGO_PKG_VERSION")
        ));
    }
    let plan_json = r.attr_str("/", "plan_json").map_err(e)?;
    let plan: Plan = serde_json::from_str(&plan_json)
        .map_err(|err| format!("its parameters (plan_json) do not parse: {err}"))?;
    check_sizes(&plan, r.file_len())?;
    let cells = match (&plan.cells, plan.box_size) {
        (Some(c), Some(size)) if !plan.is_stretch() => {
            let attrs = r.attrs("cells").map_err(e)?;
            let count = |name: &str| match attrs.get(name) {
                Some(Attr::U64(n)) => Ok(Some(*n as usize)),
                None => Ok(None),
                Some(other) => Err(format!("cells attribute {name} = {other:?} is not a count")),
            };
            let n_cells = count("n_cells")?.ok_or("its cells have no n_cells attribute")?;
            let nv = 10 * c.mesh_frequency * c.mesh_frequency + 2;
            if n_cells
                .checked_mul(nv)
                .is_none_or(|v| v as u64 > r.file_len() / 72)
            {
                return Err(format!(
                    "its {n_cells} cells need more vertex bytes than the file holds: the file is damaged"
                ));
            }
            let wall_cells = match count("wall_cells")? {
                Some(n) => n,
                None if !c.wall_layer => 0,
                None => return Err("it was written by a rheoscope that did not store the wall-layer anchors (format 1), so the wall layers cannot be restored; rerun from the preset".into()),
            };
            if wall_cells > n_cells || (wall_cells > 0) != c.wall_layer || n_cells == 0 {
                return Err(format!("its {n_cells} cells with {wall_cells} in wall layers do not match its parameters (wall_layer = {})", c.wall_layer));
            }
            if let Population::Count(n) = c.population {
                if n != n_cells - wall_cells {
                    return Err(format!(
                        "{} free cells stored, but its parameters ask for {n}",
                        n_cells - wall_cells
                    ));
                }
            }
            Some(Cells::unplaced(
                c,
                size,
                n_cells,
                wall_cells,
                plan.contact_range,
            ))
        }
        _ => None,
    };
    let mut world = match World::try_with_cells(&plan, cells) {
        Ok(w) => w,
        Err(m) => {
            *memory = Some(m);
            return Err(String::new());
        }
    };
    world.step = r.attr_u64("/", "step").map_err(e)?;
    world.strain = r.attr_f64("/", "strain").map_err(e)?;

    if let Some(f) = world.fluid.as_mut() {
        let [nx, ny, nz] = f.size();
        let size = r.attr("fluid", "size").map_err(e)?;
        if size != Attr::U64s(vec![nx as u64, ny as u64, nz as u64]) {
            return Err(format!(
                "fluid size {size:?} does not match the box {:?} of its parameters",
                [nx, ny, nz]
            ));
        }
        let pop = r.f64s("fluid/populations").map_err(e)?;
        if pop.shape != [nz as u64, ny as u64, nx as u64, 19] {
            return Err(format!(
                "fluid/populations has shape {:?}, expected {:?}",
                pop.shape,
                [nz, ny, nx, 19]
            ));
        }
        let tau = r.attr_f64("fluid", "tau").map_err(e)?;
        if tau.to_bits() != f.params().tau.to_bits() {
            if !(tau > 0.5 && tau.is_finite()) {
                return Err(format!("fluid tau = {tau} must exceed 0.5"));
            }
            f.set_tau(tau);
        }
        f.set_wall_speed(r.attr_f64("fluid", "wall_speed").map_err(e)?);
        // The step parity picks the internal layout: set it before the populations.
        f.set_steps_done(r.attr_u64("fluid", "steps_done").map_err(e)?);
        f.set_populations(&pop.values);
        if let Some(ff) = f.force_field_mut() {
            if r.has_dataset("fluid/force") {
                let v = r.f64s("fluid/force").map_err(e)?;
                if v.values.len() != 3 * ff.fx.len() {
                    return Err(format!(
                        "fluid/force has shape {:?}, expected {:?}",
                        v.shape,
                        [nz, ny, nx, 3]
                    ));
                }
                for i in 0..ff.fx.len() {
                    ff.fx[i] = v.values[3 * i];
                    ff.fy[i] = v.values[3 * i + 1];
                    ff.fz[i] = v.values[3 * i + 2];
                }
            }
        }
    }

    if let Some(c) = world.cells.as_mut() {
        // The reference mesh as stored wins over the one this build generates, so a change in
        // the mesh generator cannot silently change a resumed run.
        let rp = triples(
            r.f64s("cells/reference/positions").map_err(e)?,
            "cells/reference/positions",
        )?;
        let rt = r.u64s("cells/reference/triangles").map_err(e)?;
        if rt.shape.len() != 2 || rt.shape[1] != 3 {
            return Err(format!(
                "cells/reference/triangles has shape {:?}, expected [nt, 3]",
                rt.shape
            ));
        }
        let rt: Vec<[u32; 3]> = rt
            .values
            .chunks_exact(3)
            .map(|t| [t[0] as u32, t[1] as u32, t[2] as u32])
            .collect();
        let labels = r.i8s("cells/reference/labels").map_err(e)?.values;
        if rp != c.reference.positions
            || rt != c.reference.triangles
            || labels != c.reference.labels
        {
            if labels.len() != rp.len() {
                return Err("cells/reference/labels does not match its positions".into());
            }
            let mut mesh = Mesh::from_triangles(rp, rt)
                .map_err(|err| format!("its reference mesh is invalid: {err}"))?;
            mesh.labels = labels;
            c.model = CellModel::new(&mesh, *c.model.params());
            let ell = geometry::inertia_ellipsoid(&mesh.positions, &mesh.triangles);
            c.rest_semi_axes = ell.semi_axes;
            c.rest_volume = ell.volume;
            c.rest_area = geometry::area(&mesh.positions, &mesh.triangles);
            c.reference = mesh;
        }
        let n = c.n_cells * c.nv();
        for (name, dst) in [
            ("cells/positions", &mut c.x),
            ("cells/velocities", &mut c.u),
            ("cells/forces", &mut c.f),
        ] {
            let v = triples(r.f64s(name).map_err(e)?, name)?;
            if v.len() != n {
                return Err(format!("{name} holds {} vertices, expected {n}", v.len()));
            }
            *dst = v;
        }
        let energy = r.f64s("cells/energy").map_err(e)?.values;
        if energy.len() != c.n_cells {
            return Err(format!(
                "cells/energy holds {} values, expected {}",
                energy.len(),
                c.n_cells
            ));
        }
        c.energy = energy;
        if c.wall_cells > 0 {
            let a = triples(r.f64s("cells/anchors").map_err(e)?, "cells/anchors")?;
            if a.len() != c.wall_cells * c.nv() {
                return Err(format!(
                    "cells/anchors holds {} anchors, expected {}",
                    a.len(),
                    c.wall_cells * c.nv()
                ));
            }
            c.anchors = a;
        }
        if let Ok(Attr::F64(d)) = r.attr("cells", "min_distance") {
            c.min_distance = d;
        }
        if let Ok(p) = r.attr_str("cells", "placement_json") {
            c.placement = Some(
                serde_json::from_str(&p)
                    .map_err(|err| format!("cells placement_json does not parse: {err}"))?,
            );
        }
    }

    let state = r.attr_str("observer", "state_json").map_err(e)?;
    let mut observer: Observer = serde_json::from_str(&state).map_err(|err| {
        format!("its observer state does not parse ({err}); a state with non-finite numbers comes from a run that had become unstable")
    })?;
    let ns = r.attr_u64("observer", "n_samples").map_err(e)? as usize;
    let ncol = observer.columns().len();
    if ns > 0 {
        let steps = r.u64s("observer/step").map_err(e)?.values;
        let strains = r.f64s("observer/strain").map_err(e)?.values;
        let values = if ncol > 0 {
            let v = r.f64s("observer/values").map_err(e)?;
            if v.shape != [ns as u64, ncol as u64] {
                return Err(format!(
                    "observer/values has shape {:?}, expected {:?}",
                    v.shape,
                    [ns, ncol]
                ));
            }
            v.values
        } else {
            Vec::new()
        };
        if steps.len() != ns || strains.len() != ns {
            return Err(format!("observer time series is not {ns} samples long"));
        }
        observer.samples = (0..ns)
            .map(|i| Sample {
                step: steps[i],
                strain: strains[i],
                values: values[i * ncol..(i + 1) * ncol].to_vec(),
            })
            .collect();
    }
    let every = world.plan.run.sample_every.max(1);
    if observer
        .samples
        .last()
        .is_some_and(|s| s.step == world.step && s.step % every != 0)
    {
        observer.samples.pop();
    }
    Ok((world, observer))
}

fn triples(d: super::hdf5::Read<f64>, name: &str) -> Result<Vec<[f64; 3]>, String> {
    if d.shape.len() != 2 || d.shape[1] != 3 {
        return Err(format!("{name} has shape {:?}, expected [n, 3]", d.shape));
    }
    Ok(d.values
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]])
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preset::Override;

    fn small_cell_plan() -> Plan {
        let ov: Vec<Override> = [
            "box.size=[12,10,12]",
            "cells.radius=3",
            "cells.mesh_frequency=2",
            "run.sample_every=7",
        ]
        .iter()
        .map(|s| Override::parse(s).unwrap())
        .collect();
        Plan::load("single-cell", &ov).unwrap()
    }

    /// The plan survives its JSON round trip exactly (float_roundtrip), so the rebuilt world
    /// has the same parameters bit for bit.
    #[test]
    fn plan_json_round_trip() {
        let plan = small_cell_plan();
        let back: Plan = serde_json::from_str(&serde_json::to_string(&plan).unwrap()).unwrap();
        assert_eq!(back, plan);
    }

    /// Write, read, and step both: identical populations and vertices after a few steps, and
    /// the observer (time series with its NaN) comes back whole.
    #[test]
    fn round_trip_continues() {
        let plan = small_cell_plan();
        let mut w = World::new(&plan).unwrap();
        let mut o = Observer::for_world(&w);
        o.sample(&w);
        for _ in 0..15 {
            w.step();
            o.after_step(&w);
        }
        let dir = std::env::temp_dir().join(format!("rheoscope-snap-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = write(&dir, &w, &o).unwrap();
        assert!(p.ends_with("snapshot-000000015.h5"));
        let (mut w2, o2) = read(&p).unwrap();
        assert_eq!(o2.samples.len(), o.samples.len());
        assert!(o2.samples[0].values.iter().any(|v| v.is_nan()));
        for _ in 0..5 {
            w.step();
            w2.step();
        }
        let (a, b) = (w.fluid.as_ref().unwrap(), w2.fluid.as_ref().unwrap());
        assert!(a
            .populations()
            .iter()
            .zip(b.populations())
            .all(|(x, y)| x.to_bits() == y.to_bits()));
        assert_eq!(w.cells.as_ref().unwrap().x, w2.cells.as_ref().unwrap().x);
        assert_eq!(w.strain.to_bits(), w2.strain.to_bits());
        std::fs::remove_dir_all(&dir).ok();
    }
}
