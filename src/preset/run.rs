//! The `[run]` table: the run's length, sampling, snapshots and the cadence of the cell-mesh
//! series for ParaView.

use super::*;

impl Validator {
    /// Reads `[run]`; `cells`: the scene has cells (the mesh series needs them).
    pub(super) fn run(&mut self, table: &Table, cells: bool) -> RunPlan {
        let get = |k: &str| {
            table
                .get("run")
                .and_then(|v| v.as_table())
                .and_then(|tb| tb.get(k))
        };
        let num = |v: &Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
        let mut run = RunPlan {
            length: RunLength::Steps(1000),
            warmup_strain: 0.0,
            sample_every: 100,
            snapshot_every: 0,
            snapshot_keep: 0,
            mesh_every: None,
        };
        if let Some(n) = get("steps").and_then(|v| v.as_integer()) {
            run.length = RunLength::Steps(n.max(0) as u64);
        }
        if let Some(s) = get("strain").and_then(num) {
            if !(s >= 0.0) {
                self.push("run.strain", format!("must be ≥ 0, found {s}"));
            }
            run.length = RunLength::Strain(s);
        }
        if let Some(w) = get("warmup_strain").and_then(num) {
            if !(w >= 0.0) {
                self.push("run.warmup_strain", format!("must be ≥ 0, found {w}"));
            }
            run.warmup_strain = w;
        }
        if let Some(n) = get("sample_every").and_then(|v| v.as_integer()) {
            if n < 1 {
                self.push("run.sample_every", "must be ≥ 1 step".into());
            }
            run.sample_every = n.max(1) as u64;
        }
        if let Some(n) = get("snapshot_every").and_then(|v| v.as_integer()) {
            run.snapshot_every = n.max(0) as u64;
        }
        if let Some(n) = get("snapshot_keep").and_then(|v| v.as_integer()) {
            run.snapshot_keep = n.max(0) as u64;
        }
        if let Some(n) = get("mesh_every").and_then(|v| v.as_integer()) {
            if n >= 1 {
                run.mesh_every = Some(MeshEvery::Steps(n as u64));
            } else {
                self.push(
                    "run.mesh_every",
                    format!("must be ≥ 1 step between frames, found {n}"),
                );
            }
        }
        if let Some(s) = get("mesh_every_strain").and_then(num) {
            if s > 0.0 && s.is_finite() {
                run.mesh_every = Some(MeshEvery::Strain(s));
            } else {
                self.push(
                    "run.mesh_every_strain",
                    format!("must be a finite strain > 0 between frames, found {s}"),
                );
            }
        }
        if let (Some(m), false) = (run.mesh_every, cells) {
            let key = match m {
                MeshEvery::Steps(_) => "run.mesh_every",
                MeshEvery::Strain(_) => "run.mesh_every_strain",
            };
            self.push(
                key,
                "the scene has no cells, so there are no meshes to write: add a [cells] table or remove the key".into(),
            );
        }
        run
    }
}
