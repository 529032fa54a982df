//! A world spread over ranks (`crate::decomp`): each rank steps its padded block of the
//! lattice and all the cells; rank 0 leads (its runner sends the others an [`Order`] before
//! each collective call) and keeps the whole box as a view for observables and output.
//!
//! One distributed step, on every rank:
//! 1. membrane and contact forces of all cells (the same arithmetic everywhere);
//! 2. spreading onto the padded block: each node gets the terms of every vertex whose
//!    stencil reaches it, in vertex order (the bits of one process);
//! 3. the fluid's step on the padded block, then the padding is refreshed from the
//!    neighbours' blocks (x first, then y with the x padding, so corners come along);
//! 4. each vertex's velocity is interpolated by the rank whose block holds its stencil's second
//!    node ([`Decomp::owner_of`]) and shared with all;
//! 5. advection of all cells.

use super::{advect, cell_forces, Lap, World};
use crate::coupling::Coupler;
use crate::decomp::{Comm, Decomp, Grid};
use crate::fluid::{ExactSum, Fluid, InitialFlow};
use crate::preset::Override;

/// What rank 0 tells the others to do next (each then makes the same collective calls).
#[derive(serde::Serialize, serde::Deserialize)]
enum Order {
    /// One time step.
    Step,
    /// Send the block to rank 0 (its view of the whole box).
    Gather,
    /// Keep the current state in memory (the last good state).
    Keep,
    /// Go back to the state kept.
    Restore,
    /// A live change, as keys and TOML values.
    Adopt(Vec<(String, toml::Value)>),
    /// The run is over.
    Stop,
}

/// This rank's share of a distributed world.
pub struct Part {
    comm: Box<dyn Comm>,
    decomp: Decomp,
    /// The padded block.
    local: Fluid,
    /// Spreading and interpolation on the padded block.
    coupler: Coupler,
    /// Per vertex, the rank that interpolates its velocity.
    owner: Vec<u32>,
    /// Rank 0: the view is behind the blocks.
    stale: bool,
    kept: Option<Kept>,
    /// Rank 0: the process id of every rank (what the MPI launcher names a failed one by).
    pids: Vec<u32>,
}

/// The state kept by [`Order::Keep`].
struct Kept {
    populations: Vec<f64>,
    fluid_steps: u64,
    cells: Option<[Vec<[f64; 3]>; 4]>,
    energy: Vec<f64>,
    min_distance: f64,
    step: u64,
    strain: f64,
}

impl Part {
    /// Spreads a world built in full on every rank (from the same plan, or the same snapshot)
    /// over the ranks of `comm` on `grid` (None: [`Grid::choose`]). Rank 0 keeps the whole
    /// fluid as its view; the others drop it.
    pub fn attach(
        world: &mut World,
        comm: Box<dyn Comm>,
        grid: Option<Grid>,
    ) -> Result<(), String> {
        let Some(size) = world.plan.box_size.filter(|_| world.fluid.is_some()) else {
            return Err("a scene without a fluid (a stretching test) runs in one process only; run it without mpirun".into());
        };
        let grid = match grid {
            Some(g) => g,
            None => Grid::choose(comm.size(), size)?,
        };
        if grid.ranks() != comm.size() {
            return Err(format!(
                "--ranks-grid {}x{} has {} ranks but the run has {}; give a grid of {} ranks",
                grid.px,
                grid.py,
                grid.ranks(),
                comm.size(),
                comm.size()
            ));
        }
        grid.check(size)?;
        let decomp = Decomp::new(size, grid, comm.rank());
        let global = world.fluid.as_ref().expect("checked above");
        let lsize = decomp.local_size();
        let forced = global.force_field().is_some();
        let mut local = Fluid::try_new(
            lsize,
            global.params(),
            global.wall_speed(),
            forced,
            InitialFlow::Rest,
        )
        .map_err(|e| e.to_string())?;
        local.relabel_steps(global.steps_done());
        let [lx, ly, nz] = lsize;
        let mut run = Vec::with_capacity(19 * lx);
        for k in 0..nz {
            for j in 0..ly {
                let g = decomp.global_index(lx * (j + ly * k));
                let [nx, ny] = [size[0], size[1]];
                run.clear();
                global.read_run([g % nx, (g / nx) % ny, k], lx, &mut run);
                local.write_run([0, j, k], &run);
            }
        }
        if let (Some(lf), Some(gf)) = (local.force_field_mut(), global.force_field()) {
            for l in 0..lx * ly * nz {
                let g = decomp.global_index(l);
                (lf.fx[l], lf.fy[l], lf.fz[l]) = (gf.fx[g], gf.fy[g], gf.fz[g]);
            }
        }
        let [hx, hy] = decomp.pad;
        local.count_walls_in([hx, hx + decomp.block[0], hy, hy + decomp.block[1]]);
        if comm.rank() != 0 {
            world.fluid = None;
        }
        let pids = comm
            .gather(&[std::process::id() as f64])
            .map_or(Vec::new(), |all| all.iter().map(|p| p[0] as u32).collect());
        world.part = Some(Box::new(Part {
            comm,
            decomp,
            local,
            coupler: Coupler::default(),
            owner: Vec::new(),
            stale: false,
            kept: None,
            pids,
        }));
        Ok(())
    }

    /// This rank.
    pub fn rank(&self) -> usize {
        self.comm.rank()
    }

    /// The rank grid.
    pub fn grid(&self) -> Grid {
        self.decomp.grid
    }

    /// Rank 0: the ranks, their grid and process ids, for the run's first lines.
    pub fn describe(&self) -> String {
        let [bx, by] = self.decomp.block;
        let pids: Vec<String> = self
            .pids
            .iter()
            .enumerate()
            .map(|(r, p)| format!("rank {r} pid {p}"))
            .collect();
        format!(
            "{} ranks, grid {}x{}, blocks {bx}x{by}x{}: {}",
            self.comm.size(),
            self.decomp.grid.px,
            self.decomp.grid.py,
            self.decomp.size[2],
            pids.join(", ")
        )
    }

    /// The padded block's fluid.
    pub fn local_mut(&mut self) -> &mut Fluid {
        &mut self.local
    }

    /// Rank 0 passes a live change on (the others apply it when told).
    pub(super) fn adopt(&mut self, changes: &[Override]) {
        if self.rank() == 0 {
            let c = changes
                .iter()
                .map(|o| (o.key.clone(), o.value.clone()))
                .collect();
            self.order(Order::Adopt(c));
        }
    }

    fn order(&self, o: Order) {
        let mut bytes = serde_json::to_vec(&o).expect("an order serialises");
        self.comm.broadcast(&mut bytes);
    }

    fn next_order(&self) -> Order {
        let mut bytes = Vec::new();
        self.comm.broadcast(&mut bytes);
        serde_json::from_slice(&bytes).unwrap_or_else(|e| {
            note!("rank {}: a garbled order from rank 0: {e}", self.rank());
            self.comm.abort(4)
        })
    }

    /// Refreshes the padding from the neighbours' blocks: along x over the block's rows, then
    /// along y over whole padded rows.
    fn exchange(&mut self) {
        let d = self.decomp;
        let [lx, ly, nz] = d.local_size();
        let [bx, by] = d.block;
        let [hx, hy] = d.pad;
        let [rx, ry] = d.coords();
        let (rx, ry) = (rx as isize, ry as isize);
        if d.grid.px > 1 {
            let ys = if d.grid.py > 1 { hy..hy + by } else { 0..ly };
            let runs = |x0: usize| -> Vec<[usize; 3]> {
                (0..nz)
                    .flat_map(|k| ys.clone().map(move |j| [x0, j, k]))
                    .collect()
            };
            let (lo, hi) = (d.rank_at(rx - 1, ry), d.rank_at(rx + 1, ry));
            self.swap_strips(&runs(hx), hx, lo, &runs(hx + bx), hi, 0);
            self.swap_strips(&runs(bx), hx, hi, &runs(0), lo, 1);
        }
        if d.grid.py > 1 {
            let runs = |y0: usize| -> Vec<[usize; 3]> {
                (0..nz)
                    .flat_map(|k| (y0..y0 + hy).map(move |j| [0, j, k]))
                    .collect()
            };
            let (lo, hi) = (d.rank_at(rx, ry - 1), d.rank_at(rx, ry + 1));
            self.swap_strips(&runs(hy), lx, lo, &runs(hy + by), hi, 2);
            self.swap_strips(&runs(by), lx, hi, &runs(0), lo, 3);
        }
    }

    /// Sends the runs `send` (each `n` nodes along x) to `to` and fills the runs `recv` with
    /// what `from` sends.
    fn swap_strips(
        &mut self,
        send: &[[usize; 3]],
        n: usize,
        to: usize,
        recv: &[[usize; 3]],
        from: usize,
        tag: i32,
    ) {
        let mut out = Vec::with_capacity(send.len() * n * 19);
        for &at in send {
            self.local.read_run(at, n, &mut out);
        }
        let mut inb = vec![0.0; recv.len() * n * 19];
        self.comm.exchange(&out, to, &mut inb, from, tag);
        for (at, src) in recv.iter().zip(inb.chunks(n * 19)) {
            self.local.write_run(*at, src);
        }
    }

    /// Which rank interpolates each vertex (by its position now).
    fn assign(&mut self, kernel: crate::coupling::Kernel, x: &[[f64; 3]]) {
        use rayon::prelude::*;
        let d = self.decomp;
        self.owner.resize(x.len(), 0);
        self.owner
            .par_iter_mut()
            .zip(x.par_iter())
            .for_each(|(o, p)| *o = d.owner_of([kernel.first(p[0]), kernel.first(p[1])]) as u32);
    }

    /// Every vertex's velocity from the rank that interpolated it, in vertex order.
    fn share(&self, u: &mut [[f64; 3]]) {
        let me = self.rank() as u32;
        let mine: Vec<f64> = self
            .owner
            .iter()
            .zip(u.iter())
            .filter(|(o, _)| **o == me)
            .flat_map(|(_, u)| *u)
            .collect();
        let all = self.comm.all_gather(&mine);
        let mut at = vec![0usize; all.len()];
        for (o, u) in self.owner.iter().zip(u.iter_mut()) {
            let r = *o as usize;
            let s = &all[r][3 * at[r]..3 * at[r] + 3];
            *u = [s[0], s[1], s[2]];
            at[r] += 1;
        }
    }

    /// The block's populations, force field and wall sums, to rank 0.
    fn send_block(&self) -> Option<Vec<Vec<f64>>> {
        let rows = self.decomp.block_rows();
        let n = self.decomp.block[0];
        let lx = self.decomp.local_size()[0];
        let ly = self.decomp.local_size()[1];
        let mut out = Vec::with_capacity(rows.len() * n * 22 + 6);
        for &(l, _, _) in &rows {
            let (i, j, k) = (l % lx, (l / lx) % ly, l / (lx * ly));
            self.local.read_run([i, j, k], n, &mut out);
        }
        if let Some(f) = self.local.force_field() {
            for &(l, _, _) in &rows {
                for c in [&f.fx, &f.fy, &f.fz] {
                    out.extend_from_slice(&c[l..l + n]);
                }
            }
        }
        let [b, t] = self.local.wall_sums();
        out.extend(b.to_words());
        out.extend(t.to_words());
        self.comm.gather(&out)
    }

    /// Rank 0: the blocks into the view.
    fn receive_blocks(&self, view: &mut Fluid, blocks: Vec<Vec<f64>>) {
        let [nx, ny, _] = view.size();
        view.relabel_steps(self.local.steps_done());
        let mut sums = [ExactSum::default(); 2];
        for (r, data) in blocks.iter().enumerate() {
            let d = Decomp::new(self.decomp.size, self.decomp.grid, r);
            let rows = d.block_rows();
            let n = d.block[0];
            let pops = rows.len() * n * 19;
            for (&(_, g, _), src) in rows.iter().zip(data[..pops].chunks(19 * n)) {
                view.write_run([g % nx, (g / nx) % ny, g / (nx * ny)], src);
            }
            if let Some(f) = view.force_field_mut() {
                let mut at = pops;
                for &(_, g, _) in &rows {
                    for c in [&mut f.fx, &mut f.fy, &mut f.fz] {
                        c[g..g + n].copy_from_slice(&data[at..at + n]);
                        at += n;
                    }
                }
            }
            let w = &data[data.len() - 6..];
            sums[0].merge(ExactSum::from_words(&w[..3]));
            sums[1].merge(ExactSum::from_words(&w[3..]));
        }
        view.set_wall_sums(sums);
    }

    fn keep(&mut self, cells: Option<&super::Cells>, step: u64, strain: f64) {
        let [lx, ly, nz] = self.decomp.local_size();
        let mut populations = Vec::with_capacity(19 * lx * ly * nz);
        for k in 0..nz {
            for j in 0..ly {
                self.local.read_run([0, j, k], lx, &mut populations);
            }
        }
        self.kept = Some(Kept {
            populations,
            fluid_steps: self.local.steps_done(),
            cells: cells.map(|c| [c.x.clone(), c.u.clone(), c.f.clone(), c.anchors.clone()]),
            energy: cells.map_or(Vec::new(), |c| c.energy.clone()),
            min_distance: cells.map_or(f64::INFINITY, |c| c.min_distance),
            step,
            strain,
        });
    }

    /// Back to the kept state: the step and strain it was kept at, or None if nothing was kept.
    fn restore(&mut self, world_cells: Option<&mut super::Cells>) -> Option<(u64, f64)> {
        let k = self.kept.as_ref()?;
        let [lx, ly, nz] = self.decomp.local_size();
        self.local.relabel_steps(k.fluid_steps);
        for (r, src) in k.populations.chunks(19 * lx).enumerate() {
            self.local.write_run([0, r % ly, r / ly], src);
        }
        debug_assert_eq!(k.populations.len(), 19 * lx * ly * nz);
        if let (Some(c), Some([x, u, f, a])) = (world_cells, k.cells.as_ref()) {
            (c.x, c.u, c.f, c.anchors) = (x.clone(), u.clone(), f.clone(), a.clone());
            c.energy = k.energy.clone();
            c.min_distance = k.min_distance;
        }
        self.coupler = Coupler::default();
        self.stale = true;
        Some((k.step, k.strain))
    }
}

/// One distributed step (every rank; rank 0 first tells the others).
pub(super) fn step(w: &mut World) {
    let mut p = w.part.take().expect("a distributed world");
    if p.rank() == 0 {
        p.order(Order::Step);
    }
    let mut lap = Lap::new(w.timers.is_some());
    let size = w.plan.box_size.expect("a distributed world has a box");
    let (lsize, win) = (p.decomp.local_size(), p.decomp.window());
    if let Some(c) = w.cells.as_mut() {
        let shear = w.plan.shear_rate();
        cell_forces(
            c,
            &w.contact,
            w.kernel,
            shear,
            size,
            &mut lap,
            &mut w.timers,
        );
        let ff = p
            .local
            .force_field_mut()
            .expect("a scene with cells has a force field");
        p.coupler.spread_in(
            w.kernel,
            lsize,
            Some(&win),
            &c.x,
            &c.f,
            [&mut ff.fx, &mut ff.fy, &mut ff.fz],
        );
        lap.add(w.timers.as_mut().map(|t| &mut t.spread));
        let (rows, u) = p.coupler.velocity_out(p.local.nodes());
        p.local.step_with_velocity(rows, u);
    } else {
        p.local.step();
    }
    lap.add(w.timers.as_mut().map(|t| &mut t.fluid));
    p.exchange();
    lap.add(w.timers.as_mut().map(|t| &mut t.exchange));
    if let Some(c) = w.cells.as_mut() {
        p.assign(w.kernel, &c.x);
        let me = p.rank() as u32;
        let serve: Vec<bool> = p.owner.iter().map(|&o| o == me).collect();
        p.coupler
            .interpolate_in(w.kernel, lsize, Some((&win, &serve)), &c.x, &mut c.u);
        lap.add(w.timers.as_mut().map(|t| &mut t.interpolate));
        p.share(&mut c.u);
        lap.add(w.timers.as_mut().map(|t| &mut t.exchange));
        advect(c, p.local.wall_speed(), size);
        lap.add(w.timers.as_mut().map(|t| &mut t.advect));
    }
    p.stale = true;
    w.part = Some(p);
    w.count_step();
}

impl World {
    /// Rank 0 of a distributed run: brings the view of the whole fluid up to date (every rank
    /// sends its block). Free in one process or when nothing has changed.
    pub fn sync(&mut self) {
        let Some(p) = self.part.as_mut() else {
            return;
        };
        if !p.stale || p.rank() != 0 {
            return;
        }
        p.order(Order::Gather);
        let blocks = p.send_block().expect("rank 0 gathers");
        let view = self.fluid.as_mut().expect("rank 0 keeps the view");
        p.receive_blocks(view, blocks);
        p.stale = false;
    }

    /// Rank 0: every rank keeps its state as the last good one (beside the runner's copy).
    pub fn keep(&mut self) {
        if let Some(p) = self.part.as_mut() {
            p.order(Order::Keep);
            p.keep(self.cells.as_ref(), self.step, self.strain);
        }
    }

    /// Rank 0: every rank goes back to the state of the last [`World::keep`] (the runner
    /// restores rank 0's view itself).
    pub fn restore_kept(&mut self) {
        if let Some(p) = self.part.as_mut() {
            p.order(Order::Restore);
            p.restore(None);
        }
    }

    /// Ranks other than 0: follow rank 0's orders until the run is over.
    pub fn serve(&mut self) {
        loop {
            let order = self
                .part
                .as_ref()
                .expect("a distributed world")
                .next_order();
            match order {
                Order::Step => self.step(),
                Order::Gather => {
                    self.part.as_ref().map(|p| p.send_block());
                }
                Order::Keep => {
                    let (step, strain) = (self.step, self.strain);
                    if let Some(p) = self.part.as_mut() {
                        p.keep(self.cells.as_ref(), step, strain);
                    }
                }
                Order::Restore => {
                    let cells = self.cells.as_mut();
                    if let Some((step, strain)) = self.part.as_mut().and_then(|p| p.restore(cells))
                    {
                        (self.step, self.strain) = (step, strain);
                    }
                }
                Order::Adopt(c) => {
                    let changes: Vec<Override> = c
                        .into_iter()
                        .map(|(key, value)| Override { key, value })
                        .collect();
                    match self.changed_plan(&changes) {
                        Ok(new) => {
                            self.adopt(new, &changes);
                        }
                        Err(why) => {
                            let p = self.part.as_ref().expect("a distributed world");
                            note!(
                                "rank {}: a live change rank 0 took failed here: {why}",
                                p.rank()
                            );
                            p.comm.abort(4);
                        }
                    }
                }
                Order::Stop => return,
            }
        }
    }
}

/// The end of rank 0's world ends the run on every rank.
impl Drop for Part {
    fn drop(&mut self) {
        if self.rank() == 0 {
            self.order(Order::Stop);
        }
    }
}
