//! The sweep's plan and cost, printed and written to `plan.md` before anything runs.

use super::*;
use crate::scene::cells::reference_mesh;
use crate::scene::placement::placed_counts;

/// What one series' runs hold, read from its preset and the packer's rules.
struct Shape {
    size: [usize; 3],
    free: usize,
    wall: usize,
    vertices: usize,
}

fn shape(s: &Series, run: &RunSpec) -> Result<Shape, AppError> {
    let plan = crate::preset::Plan::load(&s.preset, &run.overrides)?;
    let size = plan.box_size.unwrap_or([0; 3]);
    let c = plan.cells.as_ref().ok_or_else(|| {
        AppError::BadInput(format!("preset `{}` has no cells for the sweep", s.preset))
    })?;
    let (free, wall) = placed_counts(c, size);
    let nv = reference_mesh(c).positions.len();
    Ok(Shape {
        size,
        free,
        wall,
        vertices: (free + wall) * nv,
    })
}

/// The sweep's plan and cost: estimated ms per step of each series (same order as
/// `sweep.series`), the total hours and `plan.md`'s text.
pub struct Cost {
    /// Estimated ms per step of each series on this machine now.
    pub ms_per_step: Vec<f64>,
    /// Estimated wall-clock hours of stepping, all runs.
    pub hours: f64,
    /// The plan in Markdown.
    pub text: String,
}

/// The plan and its cost: ms per step of every series scaled from `bench step` on the
/// `suspension` preset measured now: the fluid stage ∝ lattice nodes, the cell stages (membrane,
/// contact, spreading, interpolation, advection) ∝ vertices, with the wall-layer cells the
/// packer places counted.
pub fn plan_and_cost(sweep: &PaperSweep, runs: &[RunSpec]) -> Result<Cost, AppError> {
    let threads = rayon::current_num_threads();
    eprintln!(
        "study paper: timing `bench step --preset suspension` (100 steps) for the cost basis…"
    );
    let b = crate::bench::step("suspension", &[], 100, threads).map_err(AppError::BadInput)?;
    let st = &b.stages;
    let cells_ms = st.membrane + st.contact + st.spread + st.interpolate + st.advect;
    let nodes_b = (b.size[0] * b.size[1] * b.size[2]) as f64;
    let mut md = format!(
        "# `study paper`, {} mode: plan and cost\n\n{} runs. Every run at Re = γ̇r²/ν = {} (τ from Ca); cells r = {}.\n",
        sweep.mode.name(),
        runs.len(),
        sweep.re,
        sweep.radius
    );
    ca_choice(&mut md, sweep);
    let _ = write!(
        md,
        "\n## Cost\n\nBasis: `bench step --preset suspension` now, {threads} threads on this machine as loaded now: {:.2} ms/step for {} nodes and {} vertices (fluid {:.2} ms, membrane {:.2}, contact {:.2}, spread {:.2}, interpolate {:.2}, advect {:.2}). Scaled per series: fluid × nodes, the cell stages × vertices (free and wall-layer cells as the packer places them). Packing (minutes per suspension run) and output not included. Snapshots every `snapshot` steps: about {:.0} minutes of stepping, at least {} steps.\n\n| series | preset | box | cells (free + wall) | Ca | runs | τ | steps per run | snapshot | ms/step | hours |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
        b.ms_per_step,
        nodes_b,
        b.vertices,
        st.fluid,
        st.membrane,
        st.contact,
        st.spread,
        st.interpolate,
        st.advect,
        crate::study::resume::SNAPSHOT_SECONDS / 60.0,
        crate::study::resume::SNAPSHOT_MIN_STEPS,
    );
    let (mut hours, mut steps_all, mut ms_per_step) = (0.0, 0u64, Vec::new());
    for (si, s) in sweep.series.iter().enumerate() {
        let mine: Vec<&RunSpec> = runs.iter().filter(|r| r.series == si).collect();
        let Some(first) = mine.first() else {
            ms_per_step.push(0.0);
            continue;
        };
        let sh = shape(s, first)?;
        let nodes = (sh.size[0] * sh.size[1] * sh.size[2]) as f64;
        let ms =
            st.fluid * nodes / nodes_b + cells_ms * sh.vertices as f64 / b.vertices.max(1) as f64;
        ms_per_step.push(ms);
        for &ca in &s.ca {
            let rs: Vec<&&RunSpec> = mine.iter().filter(|r| r.ca == ca).collect();
            let (n, steps, tau) = (rs.len(), rs[0].steps, rs[0].tau);
            let h = n as f64 * steps as f64 * ms / 3.6e6;
            hours += h;
            steps_all += steps * n as u64;
            let _ = writeln!(
                md,
                "| {} | {} | {}×{}×{} | {} + {} | {ca} | {n} | {tau:.3} | {steps} | {} | {ms:.0} | {h:.1} |",
                s.label,
                s.preset,
                sh.size[0],
                sh.size[1],
                sh.size[2],
                sh.free,
                sh.wall,
                crate::study::resume::snapshot_every(ms),
            );
        }
    }
    let _ = writeln!(
        md,
        "\nTotal: {} runs, {:.3e} steps, ≈ {hours:.0} hours ({:.1} days) of stepping on this machine, {:.0} core-hours.",
        runs.len(),
        steps_all as f64,
        hours / 24.0,
        hours * threads as f64
    );
    Ok(Cost {
        ms_per_step,
        hours,
        text: md,
    })
}

/// The Ca of each series and the Ca* it aims at through the paper's fit; the dropped targets.
fn ca_choice(md: &mut String, sweep: &PaperSweep) {
    let _ = write!(
        md,
        "\n## Ca per series\n\n| series | preset | Ht (between the wall layers) | seeds | strain (warm-up) | Ca (the paper's Ca* there) | Ca* targets dropped |\n|---|---|---|---|---|---|---|\n"
    );
    for s in &sweep.series {
        let ca: Vec<String> =
            s.ca.iter()
                .map(|&ca| match s.ht.and_then(|h| paper_eta_rel(h, ca)) {
                    Some(e) => format!("{ca} ({:.3})", e * ca),
                    None => format!("{ca}"),
                })
                .collect();
        let dropped: Vec<String> = s
            .targets
            .iter()
            .filter(|t| t.ca.is_none())
            .map(|t| format!("{}: {}", t.ca_star, t.dropped))
            .collect();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} ({}) | {} | {} |",
            s.label,
            s.preset,
            s.ht.map(|h| format!("{:.0} %", 100.0 * h))
                .unwrap_or_else(|| "single cell".into()),
            s.seeds.len(),
            s.strain,
            s.warmup,
            ca.join(", "),
            if dropped.is_empty() {
                "–".into()
            } else {
                dropped.join("; ")
            }
        );
    }
    if sweep.mode != Mode::Quick {
        let _ = writeln!(
            md,
            "\nCa per haematocrit: the Ca* targets {CA_STAR_TARGETS:?} through the paper's viscosity fit read as a stress law, Ca* = a + b Ca^c, inverted (rigid cells through the same haematocrit's fit); a target is dropped where the fit never reaches it (Ca* ≤ a) or its Ca is below {CA_MIN} (the cost per strain grows as Ca^−1/2)."
        );
    }
}
