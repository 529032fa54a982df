//! The cell-mesh series of a run folder: frame files in `mesh/`, the triangles once, and the
//! index `cells.xdmf` rewritten after every frame.
//!
//! A resumed run continues the series of the folder its snapshot came from: the frames before
//! the resume step are kept (linked, or copied, into a new run folder), later ones are
//! dropped, and the resumed run writes the rest on the steps the uninterrupted run would.

use std::fs;
use std::path::{Path, PathBuf};

use super::{frame_group, index_xml, triangles, write_h5, INDEX, MESH_DIR, TOPOLOGY_FILE};
use crate::io::hdf5::{Attr, Group, Values};
use crate::io::{io_err, IoError};
use crate::scene::World;

/// One frame of the series.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// The step it shows.
    pub step: u64,
    /// The strain at that step.
    pub strain: f64,
}

/// The frame file of `step`, relative to the run folder.
pub fn frame_file(step: u64) -> String {
    format!("{MESH_DIR}/frame-{step:09}.h5")
}

/// The series being written into one run folder.
#[derive(Debug)]
pub struct Series {
    dir: PathBuf,
    frames: Vec<Frame>,
}

impl Series {
    /// Opens the series of run folder `dir` for a world at its step: keeps the frames before
    /// that step of `from` (the folder of the snapshot a resumed run continues; `dir` itself
    /// when None), removes the other frame files of `dir`'s index, and writes the triangles
    /// and the index. Also returns notes on frames that could not be kept.
    pub fn open(
        dir: &Path,
        from: Option<&Path>,
        world: &World,
    ) -> Result<(Series, Vec<String>), IoError> {
        let mut notes = Vec::new();
        let own = read_index(&dir.join(INDEX));
        let from = from.unwrap_or(dir);
        let same = from == dir
            || matches!((fs::canonicalize(from), fs::canonicalize(dir)), (Ok(a), Ok(b)) if a == b);
        let earlier = |fr: &Frame| fr.step < world.step;
        let source = if same {
            own.clone()
        } else {
            read_index(&from.join(INDEX))
        };
        let mut kept: Vec<Frame> = Vec::new();
        for fr in source.into_iter().filter(earlier) {
            if from.join(frame_file(fr.step)).is_file() {
                kept.push(fr);
            } else {
                notes.push(format!(
                    "the mesh frame of step {} is missing in {}; the series goes on without it",
                    fr.step,
                    from.display()
                ));
            }
        }
        for fr in &own {
            let keep = kept.iter().any(|k| k.step == fr.step);
            if !(same && keep) {
                let _ = fs::remove_file(dir.join(frame_file(fr.step)));
            }
        }
        let mesh = dir.join(MESH_DIR);
        fs::create_dir_all(&mesh).map_err(|e| io_err(&mesh, e))?;
        if !same {
            for fr in &kept {
                let name = frame_file(fr.step);
                link_or_copy(&from.join(&name), &dir.join(&name))?;
            }
        }
        if let Some(c) = world.cells.as_ref() {
            let (tris, nt) = triangles(c);
            let mut g = Group::new();
            g.attr("n_cells", Attr::U64(c.n_cells as u64))
                .attr("n_vertices", Attr::U64(c.nv() as u64));
            g.data("triangles", &[nt, 3], Values::I32(tris));
            write_h5(&dir.join(TOPOLOGY_FILE), g)?;
        }
        let series = Series {
            dir: dir.to_path_buf(),
            frames: kept,
        };
        series.write_index(world)?;
        Ok((series, notes))
    }

    /// The frames, in step order.
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    /// Drops the frames at or after `step` (a world started again), with their files.
    pub fn drop_from(&mut self, step: u64, world: &World) -> Result<(), IoError> {
        let (keep, gone): (Vec<Frame>, Vec<Frame>) =
            self.frames.iter().partition(|f| f.step < step);
        if gone.is_empty() {
            return Ok(());
        }
        self.frames = keep;
        self.write_index(world)?;
        for fr in gone {
            let _ = fs::remove_file(self.dir.join(frame_file(fr.step)));
        }
        Ok(())
    }

    /// Writes the frame of the world's step, then the index; returns the frame file.
    pub fn write_frame(&mut self, world: &World) -> Result<PathBuf, IoError> {
        let Some(c) = world.cells.as_ref() else {
            return Ok(self.dir.join(INDEX));
        };
        let path = self.dir.join(frame_file(world.step));
        write_h5(&path, frame_group(world, c))?;
        self.frames.retain(|f| f.step < world.step);
        self.frames.push(Frame {
            step: world.step,
            strain: world.strain,
        });
        self.write_index(world)?;
        Ok(path)
    }

    /// Rewrites `cells.xdmf` for the frames so far; returns its path.
    pub fn write_index(&self, world: &World) -> Result<PathBuf, IoError> {
        let xml = index_xml(world, &self.frames, |f| frame_file(f.step), TOPOLOGY_FILE);
        let path = self.dir.join(INDEX);
        crate::io::write_atomic(&path, xml.as_bytes())?;
        Ok(path)
    }
}

/// The frames an index of ours lists (none when it is missing or not a series), read from the
/// `step` and `strain` items of each grid whose data is a frame file.
pub fn read_index(path: &Path) -> Vec<Frame> {
    let Ok(text) = fs::read_to_string(path) else {
        return Vec::new();
    };
    let value = |grid: &str, name: &str| -> Option<String> {
        let tag = format!("<Information Name=\"{name}\" Value=\"");
        let at = grid.find(&tag)? + tag.len();
        Some(grid[at..].split('"').next()?.to_string())
    };
    let mut frames: Vec<Frame> = text
        .split("<Grid Name=\"step ")
        .skip(1)
        .filter_map(|grid| {
            let step: u64 = value(grid, "step")?.parse().ok()?;
            let strain: f64 = value(grid, "strain")?.parse().ok()?;
            grid.contains(&format!(">{}:/position<", frame_file(step)))
                .then_some(Frame { step, strain })
        })
        .collect();
    frames.sort_by_key(|f| f.step);
    frames.dedup_by_key(|f| f.step);
    frames
}

/// Puts `dst` in place as a hard link to `src`, or a copy where links do not work (another
/// file system), atomically. Frame files are only ever replaced, never changed in place, so
/// a link shares nothing that changes.
fn link_or_copy(src: &Path, dst: &Path) -> Result<(), IoError> {
    let tmp = dst.with_extension("h5.tmp");
    let _ = fs::remove_file(&tmp);
    let res = fs::hard_link(src, &tmp)
        .or_else(|_| fs::copy(src, &tmp).map(|_| ()))
        .and_then(|()| fs::rename(&tmp, dst));
    res.map_err(|e| {
        let _ = fs::remove_file(&tmp);
        io_err(dst, e)
    })
}
