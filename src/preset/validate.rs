//! The validator: reads a TOML table into a [`Plan`], collecting every issue.

use super::*;

/// Finest mesh: n = 100 is 200 000 triangles a cell, far past any cell the lattice resolves;
/// finer ones only exhaust the memory building the reference mesh.
const MESH_FREQUENCY_MAX: i64 = 100;
/// Longest box edge: a million nodes, so that the node count cannot overflow (the memory
/// check refuses boxes long before).
const BOX_EDGE_MAX: i64 = 1_000_000;

pub(super) struct Validator {
    pub(super) lines: BTreeMap<String, usize>,
    pub(super) issues: Vec<Issue>,
    pub(super) overridden: Vec<String>,
}

/// A value read from the table, with its key for messages.
impl Validator {
    pub(super) fn line(&self, key: &str) -> Option<usize> {
        if self.overridden.iter().any(|k| k == key) {
            return None;
        }
        self.lines.get(key).copied().or_else(|| {
            // Fall back to the table header.
            key.rsplit_once('.')
                .and_then(|(t, _)| self.lines.get(t).copied())
        })
    }

    pub(super) fn push(&mut self, key: &str, message: String) {
        let message = if self.overridden.iter().any(|k| k == key) {
            format!("{message} (from --set)")
        } else {
            message
        };
        let line = self.line(key);
        self.issues.push(Issue {
            line,
            key: key.into(),
            message,
        });
    }

    /// Checks table and key names and value types against the schema.
    pub(super) fn check_names_and_types(&mut self, table: &Table) {
        for (t, v) in table {
            let known = schema::tables();
            if !known.contains(&t.as_str()) {
                let near = schema::nearest_table(t);
                self.push(
                    t,
                    format!("unknown table `[{t}]` (did you mean `[{near}]`?)"),
                );
                continue;
            }
            let entries: Vec<(String, &Table)> = match (t.as_str(), v) {
                ("schedule", Value::Array(items)) => {
                    let mut out = Vec::new();
                    for (i, item) in items.iter().enumerate() {
                        match item {
                            Value::Table(tb) => out.push((format!("schedule[{i}]"), tb)),
                            _ => self.push(
                                t,
                                "`schedule` must be an array of tables: [[schedule]]".into(),
                            ),
                        }
                    }
                    out
                }
                ("schedule", _) => {
                    self.push(
                        t,
                        "`schedule` must be an array of tables: write [[schedule]]".into(),
                    );
                    continue;
                }
                (_, Value::Table(tb)) => vec![(t.clone(), tb)],
                _ => {
                    self.push(
                        t,
                        format!("`{t}` must be a table: write [{t}] and its keys below it"),
                    );
                    continue;
                }
            };
            for (prefix, tb) in entries {
                for (k, val) in tb {
                    let dotted = format!("{prefix}.{k}");
                    match schema::spec(t, k) {
                        None => {
                            let near = schema::nearest_key(&format!("{t}.{k}"));
                            self.push(
                                &dotted,
                                format!(
                                    "unknown key (did you mean `{}.{}`?)",
                                    near.table, near.key
                                ),
                            );
                        }
                        Some(s) => {
                            if !type_ok(&s.kind, val) {
                                let hint = match (&s.kind, val.as_str()) {
                                    (Kind::Choice(c), Some(found)) => c
                                        .iter()
                                        .min_by_key(|x| schema::distance(found, x))
                                        .map(|x| format!(" (did you mean \"{x}\"?)"))
                                        .unwrap_or_default(),
                                    _ => String::new(),
                                };
                                self.push(
                                    &dotted,
                                    format!(
                                        "expected {}, found {}{hint}",
                                        s.kind.describe(),
                                        show(val)
                                    ),
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    pub(super) fn build(&mut self, src: &Source, table: &Table) -> Option<Plan> {
        self.check_names_and_types(table);
        let get = |t: &str, k: &str| {
            table
                .get(t)
                .and_then(|v| v.as_table())
                .and_then(|tb| tb.get(k))
        };
        let num = |v: &Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));

        // [scene]
        let name = match get("scene", "name").and_then(|v| v.as_str()) {
            Some(n) if !n.trim().is_empty() => n.to_string(),
            Some(_) => {
                self.push("scene.name", "must not be empty".into());
                src.name.clone()
            }
            None => {
                if get("scene", "name").is_none() {
                    self.push(
                        "scene.name",
                        "missing required key: add `name = \"...\"` under [scene]".into(),
                    );
                }
                src.name.clone()
            }
        };
        let description = get("scene", "description")
            .and_then(|v| v.as_str())
            .unwrap_or("")
            .to_string();
        let seed = get("scene", "seed")
            .and_then(|v| v.as_integer())
            .unwrap_or(1)
            .max(0) as u64;

        let is_stretch = table.contains_key("stretch");

        // [units]: needed before any quantity with a unit.
        let mut fluid = crate::fluid::FluidParams::default();
        if let Some(t) = get("fluid", "tau").and_then(num) {
            if !(t > 0.5) || !t.is_finite() {
                self.push("fluid.tau", format!(
                    "τ = {t} gives a viscosity c_s²(τ − ½) ≤ 0; τ must exceed 0.5 (0.6–1.5 is comfortable)"
                ));
            } else {
                fluid.tau = t;
            }
        }
        let scale = self.units(table, fluid.tau);

        // [box]
        let box_size = match get("box", "size") {
            Some(v) => {
                let a = v
                    .as_array()
                    .map(|a| a.iter().filter_map(|x| x.as_integer()).collect::<Vec<_>>());
                match a {
                    Some(a) if a.len() == 3 && a.iter().any(|&n| n > BOX_EDGE_MAX) => {
                        self.push(
                            "box.size",
                            format!("every size must be ≤ {BOX_EDGE_MAX}, found {a:?}"),
                        );
                        None
                    }
                    Some(a) if a.len() == 3 && a.iter().all(|&n| n > 0) => {
                        Some([a[0] as usize, a[1] as usize, a[2] as usize])
                    }
                    Some(a) if a.len() == 3 => {
                        self.push("box.size", format!("every size must be > 0, found {a:?}"));
                        None
                    }
                    _ => None, // type issue already reported
                }
            }
            None => {
                if !is_stretch {
                    self.push(
                        "box.size",
                        "missing required key: add `size = [nx, ny, nz]` under [box]".into(),
                    );
                }
                None
            }
        };

        // [fluid]
        match get("fluid", "collision").and_then(|v| v.as_str()) {
            Some("trt") => {
                let magic = get("fluid", "magic").and_then(num).unwrap_or(3.0 / 16.0);
                if !(magic > 0.0) {
                    self.push("fluid.magic", format!("Λ must be > 0, found {magic}; 3/16 puts walls half-way, 1/4 is the most stable"));
                }
                fluid.collision = crate::fluid::Collision::Trt { magic };
            }
            _ => {
                if get("fluid", "magic").is_some() {
                    self.push(
                        "fluid.magic",
                        "Λ only applies to TRT: add `collision = \"trt\"` or remove `magic`".into(),
                    );
                }
            }
        }
        if let Some(a) = get("fluid", "body_force").and_then(|v| v.as_array()) {
            let f: Vec<f64> = a.iter().filter_map(num).collect();
            if f.len() == 3 {
                fluid.body_force = [f[0], f[1], f[2]];
                if f[2] != 0.0 {
                    self.push("fluid.body_force", "a force along z (towards the walls) has no steady state between walls; use x or y".into());
                }
            }
        }
        if get("fluid", "precision").and_then(|v| v.as_str()) == Some("f32") {
            fluid.precision = crate::fluid::Precision::F32;
        }

        // [cells]
        let cells = if table.contains_key("cells") {
            self.cells(table, scale)
        } else {
            None
        };

        // [flow]
        let flow_given: Vec<&str> = ["shear_rate", "wall_speed", "ca"]
            .into_iter()
            .filter(|k| get("flow", k).is_some())
            .collect();
        let mut flow = FlowSpec::WallSpeed(0.0);
        if let Some(k) = flow_given.first() {
            let key = format!("flow.{k}");
            let v = get("flow", k).expect("present");
            let x = match *k {
                "ca" => num(v),
                "shear_rate" => self.quantity(&key, v, Dim::RATE, scale),
                _ => self.quantity(&key, v, Dim::VELOCITY, scale),
            };
            if let Some(x) = x {
                if !(x >= 0.0) || !x.is_finite() {
                    self.push(&key, format!("must be ≥ 0 and finite, found {x}"));
                } else {
                    flow = match *k {
                        "ca" => FlowSpec::Ca(x),
                        "shear_rate" => FlowSpec::ShearRate(x),
                        _ => FlowSpec::WallSpeed(x),
                    };
                }
            }
            if *k == "ca" && cells.is_none() {
                self.push(&key, "Ca needs cells (it is η γ̇ r/κ_S): add a [cells] table, or give flow.shear_rate or flow.wall_speed".into());
            }
        }

        // [contact], [coupling]
        let kappa_rep = get("contact", "kappa_rep").and_then(num).unwrap_or(1e-3);
        if kappa_rep < 0.0 {
            self.push(
                "contact.kappa_rep",
                format!("must be ≥ 0, found {kappa_rep}"),
            );
        }
        let contact_range = get("contact", "range").and_then(num).unwrap_or(1.0);
        if !(contact_range > 0.0) {
            self.push(
                "contact.range",
                format!("must be > 0, found {contact_range}"),
            );
        }
        let contact_surface = get("contact", "surface")
            .and_then(|v| v.as_bool())
            .unwrap_or(false);
        let kernel = match get("coupling", "kernel").and_then(|v| v.as_str()) {
            Some("phi3") => 3,
            Some("phi4") => 4,
            _ => 2,
        };

        // [stretch]
        let stretch = if is_stretch {
            let forces_pn: Vec<f64> = get("stretch", "forces_pn")
                .and_then(|v| v.as_array())
                .map(|a| a.iter().filter_map(num).collect())
                .unwrap_or_else(|| (0..=8).map(|i| 25.0 * i as f64).collect());
            if forces_pn.iter().any(|f| !(*f >= 0.0)) {
                self.push(
                    "stretch.forces_pn",
                    "forces must be ≥ 0 (each end is pulled outwards)".into(),
                );
            }
            let end_fraction = get("stretch", "end_fraction").and_then(num).unwrap_or(0.05);
            if !(end_fraction > 0.0 && end_fraction < 0.5) {
                self.push(
                    "stretch.end_fraction",
                    format!("must lie in (0, 0.5), found {end_fraction}"),
                );
            }
            let tolerance = get("stretch", "tolerance").and_then(num).unwrap_or(1e-4);
            if !(tolerance > 0.0) {
                self.push(
                    "stretch.tolerance",
                    format!("must be > 0, found {tolerance}"),
                );
            }
            if cells.is_none() {
                self.push(
                    "cells",
                    "a stretching scene needs a [cells] table (the cell to stretch)".into(),
                );
            }
            Some(StretchPlan {
                forces_pn,
                end_fraction,
                tolerance,
            })
        } else {
            None
        };

        let run = self.run(table, cells.is_some());

        // [[schedule]]
        let mut schedule = Vec::new();
        if let Some(Value::Array(items)) = table.get("schedule") {
            for (i, item) in items.iter().enumerate() {
                let Some(tb) = item.as_table() else { continue };
                let key = format!("schedule[{i}]");
                let at = tb.get("at_strain").and_then(num);
                if at.is_none() {
                    self.push(
                        &format!("{key}.at_strain"),
                        "missing required key: the strain at which to apply `set`".into(),
                    );
                }
                let mut set = Vec::new();
                match tb.get("set").and_then(|v| v.as_table()) {
                    Some(s) => {
                        for (k, v) in s {
                            let ok = k
                                .split_once('.')
                                .and_then(|(t, kk)| schema::spec(t, kk))
                                .map(|sp| type_ok(&sp.kind, v));
                            match ok {
                                Some(true) => set.push((k.clone(), v.clone())),
                                Some(false) => self.push(
                                    &format!("{key}.set"),
                                    format!("`{k}`: wrong type, found {}", show(v)),
                                ),
                                None => {
                                    let near = schema::nearest_key(k);
                                    self.push(
                                        &format!("{key}.set"),
                                        format!(
                                            "unknown key `{k}` (did you mean `{}.{}`?)",
                                            near.table, near.key
                                        ),
                                    );
                                }
                            }
                        }
                    }
                    None => self.push(
                        &format!("{key}.set"),
                        "missing required key: `set = { \"flow.ca\" = 0.3 }`".into(),
                    ),
                }
                if let Some(at) = at {
                    schedule.push(ScheduleEntry { at_strain: at, set });
                }
            }
        }

        let sweep = self.sweep(table, cells.is_some(), run.length);
        let plan = Plan {
            name,
            origin: src.origin.clone(),
            description,
            seed,
            box_size,
            fluid,
            flow,
            cells,
            kappa_rep,
            contact_range,
            contact_surface,
            kernel,
            stretch,
            scale,
            run,
            schedule,
            sweep,
            table: toml::to_string(table).unwrap_or_default(),
        };
        if !plan.is_stretch()
            && plan.box_size.is_some()
            && matches!(plan.run.length, RunLength::Strain(_))
            && plan.shear_rate() == 0.0
        {
            self.push("run.strain", "a run given in strain needs a shear: set flow.wall_speed, flow.shear_rate or flow.ca, or give run.steps".into());
        }
        Some(plan)
    }

    pub(super) fn units(&mut self, table: &Table, tau: f64) -> Option<Scale> {
        let t = table.get("units")?.as_table()?;
        let mut parts = [None; 3];
        for (i, (k, dim)) in [
            ("dx", Dim::LENGTH),
            ("rho", Dim::DENSITY),
            ("eta", Dim::VISCOSITY),
        ]
        .iter()
        .enumerate()
        {
            let key = format!("units.{k}");
            match t.get(*k).and_then(|v| v.as_str()) {
                Some(s) => match Quantity::parse(s) {
                    Ok(q) if q.dim == *dim && q.si > 0.0 => parts[i] = Some(q.si),
                    Ok(q) if q.dim == *dim => self.push(&key, format!("must be > 0, found {s}")),
                    Ok(q) => self.push(
                        &key,
                        format!("`{s}` has the unit {} but {k} needs {dim}", q.dim),
                    ),
                    Err(e) => self.push(&key, e),
                },
                None => {
                    if t.get(*k).is_none() {
                        let default = match *k {
                            "dx" => "\"0.5 um\"",
                            "rho" => "\"1025 kg/m^3\"",
                            _ => "\"1.2 mPa s\"",
                        };
                        self.push(&key, format!("missing: a [units] table needs dx, rho and eta (e.g. {k} = {default})"));
                    }
                }
            }
        }
        match parts {
            [Some(dx), Some(rho), Some(eta)] => Some(Scale::new(dx, rho, eta, tau)),
            _ => None,
        }
    }

    /// A number in lattice units, or a unit string converted with the scale.
    pub(super) fn quantity(
        &mut self,
        key: &str,
        v: &Value,
        dim: Dim,
        scale: Option<Scale>,
    ) -> Option<f64> {
        if let Some(x) = v.as_float().or_else(|| v.as_integer().map(|i| i as f64)) {
            return Some(x);
        }
        let s = v.as_str()?;
        match Quantity::parse(s) {
            Ok(q) if q.dim != dim => {
                self.push(
                    key,
                    format!("`{s}` has the unit {} but this key needs {dim}", q.dim),
                );
                None
            }
            Ok(q) => match scale {
                Some(sc) => Some(sc.to_lattice(q)),
                None => {
                    // A [units] table that failed has said so already: no error per value.
                    if !self.issues.iter().any(|i| i.key.starts_with("units.")) {
                        self.push(key, format!("`{s}` has a unit but the preset has no [units] table (dx, rho, eta) to convert it; add one or give lattice units"));
                    }
                    None
                }
            },
            Err(e) => {
                self.push(key, e);
                None
            }
        }
    }

    pub(super) fn cells(&mut self, table: &Table, scale: Option<Scale>) -> Option<CellsPlan> {
        let t = table.get("cells")?.as_table()?.clone();
        let num = |k: &str| {
            t.get(k)
                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
        };
        let population = if let Some(n) = t.get("count").and_then(|v| v.as_integer()) {
            Population::Count(n.max(0) as usize)
        } else if let Some(h) = num("hematocrit") {
            if !(0.0..1.0).contains(&h) {
                self.push(
                    "cells.hematocrit",
                    format!("a volume fraction in [0, 1), found {h} (write 0.45 for 45 %)"),
                );
            }
            Population::Hematocrit(h)
        } else {
            Population::Count(1)
        };
        let shape = match t.get("shape").and_then(|v| v.as_str()) {
            Some("sphere") => Shape::Sphere,
            Some("ellipsoid") => Shape::Ellipsoid,
            _ => Shape::Rbc,
        };
        let q = |k: &str, dim: Dim, default: f64, this: &mut Self| -> f64 {
            match t.get(k) {
                Some(v) => this
                    .quantity(&format!("cells.{k}"), v, dim, scale)
                    .unwrap_or(default),
                None => default,
            }
        };
        let radius = q("radius", Dim::LENGTH, 9.0, self);
        if !(radius > 0.0) {
            self.push("cells.radius", format!("must be > 0, found {radius}"));
        }
        let axes = match t.get("axes").and_then(|v| v.as_array()) {
            Some(a) => {
                let v: Vec<f64> = a
                    .iter()
                    .filter_map(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)))
                    .collect();
                if v.len() == 3 && v.iter().all(|x| *x > 0.0) {
                    [v[0], v[1], v[2]]
                } else {
                    if v.len() == 3 {
                        self.push(
                            "cells.axes",
                            format!("every semi-axis must be > 0, found {v:?}"),
                        );
                    }
                    [radius; 3]
                }
            }
            None => {
                if shape == Shape::Ellipsoid {
                    self.push("cells.axes", "an ellipsoid needs `axes = [a, b, c]`".into());
                }
                [radius; 3]
            }
        };
        let mesh_frequency = t
            .get("mesh_frequency")
            .and_then(|v| v.as_integer())
            .unwrap_or(9);
        if mesh_frequency < 1 {
            self.push(
                "cells.mesh_frequency",
                "must be ≥ 1 (20 n² triangles)".into(),
            );
        } else if mesh_frequency > MESH_FREQUENCY_MAX {
            self.push(
                "cells.mesh_frequency",
                format!("{mesh_frequency} is too fine: at most {MESH_FREQUENCY_MAX} (200 000 triangles a cell; the paper's cells have n = 9)"),
            );
        }
        let shear_law = match t.get("shear_law").and_then(|v| v.as_str()) {
            Some("neo-hookean") => ShearLawSpec::NeoHookean,
            _ => ShearLawSpec::Skalak,
        };
        let kappa_s = q("kappa_s", Dim::TENSION, 0.02, self);
        let kappa_alpha = q("kappa_alpha", Dim::TENSION, 1.0, self);
        let area_barrier = q("area_barrier", Dim::TENSION, 0.0, self);
        let kappa_b = q("kappa_b", Dim::ENERGY, 0.004, self);
        let fold_barrier = q("fold_barrier", Dim::ENERGY, 0.0, self);
        let kappa_a = q("kappa_a", Dim::TENSION, 1.0, self);
        let kappa_v = q("kappa_v", Dim::PRESSURE, 1.0, self);
        let wall_spring = q("wall_spring", Dim::TENSION, 0.1, self);
        for (k, v) in [
            ("kappa_s", kappa_s),
            ("kappa_alpha", kappa_alpha),
            ("area_barrier", area_barrier),
            ("kappa_b", kappa_b),
            ("fold_barrier", fold_barrier),
            ("kappa_a", kappa_a),
            ("kappa_v", kappa_v),
            ("wall_spring", wall_spring),
        ] {
            if !(v >= 0.0) || !v.is_finite() {
                self.push(
                    &format!("cells.{k}"),
                    format!("a modulus must be ≥ 0 and finite, found {v} (0 removes the term)"),
                );
            }
        }
        let single = matches!(population, Population::Count(1));
        let orientation = match t.get("orientation") {
            Some(Value::String(s)) if s == "random" => OrientationSpec::Random,
            Some(Value::Array(a)) => {
                let v: Vec<f64> = a
                    .iter()
                    .filter_map(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)))
                    .collect();
                if v.len() == 3 {
                    OrientationSpec::Angles([v[0], v[1], v[2]])
                } else {
                    OrientationSpec::Angles([0.0; 3])
                }
            }
            _ => {
                if single {
                    OrientationSpec::Angles([0.0; 3])
                } else {
                    OrientationSpec::Random
                }
            }
        };
        let wall_layer = t
            .get("wall_layer")
            .and_then(|v| v.as_bool())
            .unwrap_or(false);
        Some(CellsPlan {
            population,
            shape,
            radius,
            axes,
            mesh_frequency: mesh_frequency.max(1) as usize,
            shear_law,
            kappa_s,
            kappa_alpha,
            area_barrier,
            kappa_b,
            fold_barrier,
            kappa_a,
            kappa_v,
            orientation,
            wall_layer,
            wall_spring,
        })
    }
}

pub(super) fn type_ok(kind: &Kind, v: &Value) -> bool {
    let is_num = |v: &Value| v.is_float() || v.is_integer();
    match kind {
        Kind::Str => v.is_str(),
        Kind::Choice(c) => v.as_str().is_some_and(|s| c.contains(&s)),
        Kind::UInt => v.as_integer().is_some_and(|i| i >= 0),
        Kind::Float => is_num(v),
        Kind::Quantity(_) => is_num(v) || v.is_str(),
        Kind::Bool => v.is_bool(),
        Kind::UInt3 => v
            .as_array()
            .is_some_and(|a| a.len() == 3 && a.iter().all(|x| x.is_integer())),
        Kind::Float3 => v
            .as_array()
            .is_some_and(|a| a.len() == 3 && a.iter().all(is_num)),
        Kind::FloatList => v.as_array().is_some_and(|a| a.iter().all(is_num)),
        Kind::Orientation => {
            v.as_str() == Some("random")
                || v.as_array()
                    .is_some_and(|a| a.len() == 3 && a.iter().all(is_num))
        }
        Kind::Scale(_) => v.is_str(),
        Kind::Settings => v.is_table(),
    }
}

pub(super) fn show(v: &Value) -> String {
    /// Longest value shown in a message: a huge array or string is cut, not printed whole.
    const SHOWN: usize = 60;
    let s = match v {
        Value::String(s) => format!("\"{s}\""),
        Value::Table(_) => "a table".into(),
        Value::Array(a) if a.len() > 8 => format!("an array of {} values", a.len()),
        other => other.to_string(),
    };
    match s.char_indices().nth(SHOWN) {
        Some((cut, _)) => format!("{}…", &s[..cut]),
        None => s,
    }
}
