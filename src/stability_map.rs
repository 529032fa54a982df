//! The measured stability map: `data/stability.toml`, compiled in, parsed into [`Measured`].
//!
//! Data only. `rheoscope study stability` measures and writes the file; `check` reads it and
//! holds plans against it. Why the limits are dimensionless in κ Δt²/(ρ Δx³) is in
//! docs/stability.md. This module depends on nothing else in the crate.

/// The measured stability map, `data/stability.toml`, as compiled in.
pub const STABILITY_TOML: &str = include_str!("../data/stability.toml");

/// One measured limit: the last stable value, and the first unstable one if one was found.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Limit {
    /// The last value found stable.
    pub stable: f64,
    /// The first value found unstable (`None`: none up to `stable`, the largest tried).
    pub unstable: Option<f64>,
}

/// The measured limits (see `data/stability.toml` for how each was measured).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Measured {
    /// κ_S Δt²/(ρ Δx³), upper.
    pub kappa_s: Option<Limit>,
    /// κ_α Δt²/(ρ Δx³), upper.
    pub kappa_alpha: Option<Limit>,
    /// κ_B Δt²/(ρ Δx³ ℓ²), upper.
    pub kappa_b: Option<Limit>,
    /// τ with BGK, lower.
    pub tau_bgk: Option<Limit>,
    /// τ with TRT, lower.
    pub tau_trt: Option<Limit>,
    /// Wall speed, upper.
    pub wall_speed: Option<Limit>,
    /// Mesh edge (spacings), lower.
    pub edge_min: Option<Limit>,
    /// Mesh edge (spacings), upper.
    pub edge_max: Option<Limit>,
    /// κ_A (global area), upper, lattice units.
    pub kappa_a: Option<Limit>,
    /// κ_V (volume), upper, lattice units.
    pub kappa_v: Option<Limit>,
    /// Wall-layer spring (force per length), upper, lattice units.
    pub wall_spring: Option<Limit>,
    /// κ_α Δt²/(ρ Δx³) in a dense suspension (measured at 45 %), upper.
    pub suspension_kappa_alpha: Option<Limit>,
}

impl Measured {
    /// The limit to hold a scene to: a dense suspension's where one was measured and is the
    /// tighter (the measured ones are well below one cell's), with `true` when it is chosen.
    pub fn for_scene(
        one: Option<Limit>,
        dense: Option<Limit>,
        suspension: bool,
    ) -> (Option<Limit>, bool) {
        match (one, dense.filter(|_| suspension)) {
            (Some(a), Some(b)) if b.stable < a.stable => (Some(b), true),
            (None, Some(b)) => (Some(b), true),
            (a, _) => (a, false),
        }
    }

    /// Parses the text of a `stability.toml`.
    pub fn parse(text: &str) -> Result<Measured, String> {
        let t: toml::Table = text.parse().map_err(|e| format!("stability.toml: {e}"))?;
        let l = t
            .get("limits")
            .and_then(|v| v.as_table())
            .ok_or("stability.toml: no [limits] table")?;
        let num = |k: &str| {
            l.get(k)
                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
        };
        let lim = |k: &str| {
            num(k).map(|stable| Limit {
                stable,
                unstable: num(&format!("{k}_unstable")),
            })
        };
        Ok(Measured {
            kappa_s: lim("kappa_s_max"),
            kappa_alpha: lim("kappa_alpha_max"),
            kappa_b: lim("kappa_b_over_edge2_max"),
            tau_bgk: lim("tau_min_bgk"),
            tau_trt: lim("tau_min_trt"),
            wall_speed: lim("wall_speed_max"),
            edge_min: lim("edge_min"),
            edge_max: lim("edge_max"),
            kappa_a: lim("kappa_a_max"),
            kappa_v: lim("kappa_v_max"),
            wall_spring: lim("wall_spring_max"),
            suspension_kappa_alpha: lim("suspension_kappa_alpha_max"),
        })
    }

    /// The compiled-in map.
    pub fn get() -> &'static Measured {
        static M: std::sync::OnceLock<Measured> = std::sync::OnceLock::new();
        M.get_or_init(|| Measured::parse(STABILITY_TOML).expect("data/stability.toml is valid"))
    }
}

/// Approximate mean mesh edge (lattice spacings) of a cell of radius `r` and mesh frequency `n`:
/// the icosphere edge ≈ 1.05 r/n (the RBC map shortens some edges). The map's ℓ.
pub fn mesh_edge(radius: f64, n: usize) -> f64 {
    1.05 * radius / n.max(1) as f64
}
