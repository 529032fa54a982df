//! The disk the cell-mesh series of a plan takes (`run.mesh_every`, `run.mesh_every_strain`):
//! bytes per frame file times the frames of the planned run, plus the triangles once.
//!
//! The sizes follow the frame layout of `io::xdmf` (which `check` does not see): per vertex
//! `position`, `velocity`, `force` (3 f64 each) and `cell` (i32); per triangle 3 i32.
//! `tests/xdmf.rs` holds the estimate against the files a run writes.

use super::CellGeometry;
use crate::preset::Plan;

/// Bytes per vertex of a frame file.
const VERTEX_BYTES: f64 = 3.0 * 3.0 * 8.0 + 4.0;
/// Bytes per triangle of the triangles file.
const TRIANGLE_BYTES: f64 = 3.0 * 4.0;
/// A frame file's own bytes besides the values (superblock, headers, attributes), measured.
const FRAME_OVERHEAD: f64 = 9200.0;
/// The triangles file's own bytes, measured.
const TOPOLOGY_OVERHEAD: f64 = 400.0;

/// The series' disk cost.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SeriesCost {
    /// Bytes of one frame file.
    pub bytes_per_frame: f64,
    /// Frames of the planned run, the one at step 0 included (0 without a mesh cadence).
    pub frames: u64,
    /// The whole series: the frames and the triangles file.
    pub bytes: f64,
}

impl SeriesCost {
    /// The cost for a plan with cells in box `b` (None without cells).
    pub fn of(plan: &Plan, b: [usize; 3]) -> Option<SeriesCost> {
        let c = plan.cells.as_ref()?;
        let g = CellGeometry::of(c, b, plan.seed);
        let triangles = (g.cells() * 20 * c.mesh_frequency * c.mesh_frequency) as f64;
        let bytes_per_frame = g.vertices() as f64 * VERTEX_BYTES + FRAME_OVERHEAD;
        let frames = plan
            .run
            .mesh_every
            .map(|m| m.frames(plan.total_steps(), plan.shear_rate()))
            .unwrap_or(0);
        let topology = if frames > 0 {
            triangles * TRIANGLE_BYTES + TOPOLOGY_OVERHEAD
        } else {
            0.0
        };
        Some(SeriesCost {
            bytes_per_frame,
            frames,
            bytes: frames as f64 * bytes_per_frame + topology,
        })
    }

    /// The report's line: frames × size = total, or how to turn the series on.
    pub fn line(&self, plan: &Plan) -> String {
        let size = |b: f64| crate::mem::bytes(b as u64);
        match plan.run.mesh_every {
            Some(m) => format!(
                "{} frames x {} = {} ({})",
                self.frames,
                size(self.bytes_per_frame),
                size(self.bytes),
                m.describe()
            ),
            None => format!(
                "off ({} a frame with run.mesh_every or run.mesh_every_strain)",
                size(self.bytes_per_frame)
            ),
        }
    }
}
