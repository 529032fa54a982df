//! The preset schema: every table and key a preset may use, with its type.
//!
//! Kept as data so that validation, "did you mean" suggestions and `--set` share one list.

use crate::units::Dim;

/// What a key's value must look like.
#[derive(Clone, Copy, Debug)]
pub enum Kind {
    /// Any string.
    Str,
    /// One of the listed strings.
    Choice(&'static [&'static str]),
    /// A non-negative integer.
    UInt,
    /// A number (integer or float) in lattice units.
    Float,
    /// A number in lattice units, or a string with a unit of the given dimension.
    Quantity(Dim),
    /// A boolean.
    Bool,
    /// Three positive integers.
    UInt3,
    /// Three numbers.
    Float3,
    /// A list of numbers.
    FloatList,
    /// Three numbers (degrees) or the string "random".
    Orientation,
    /// A physical scale given as a string with a unit of the given dimension.
    Scale(Dim),
    /// An inline table of dotted keys (used by `[[schedule]]`'s `set`).
    Settings,
}

impl Kind {
    /// A short description for error messages.
    pub fn describe(&self) -> String {
        match self {
            Kind::Str => "a string".into(),
            Kind::Choice(c) => {
                let q: Vec<String> = c.iter().map(|s| format!("\"{s}\"")).collect();
                format!("one of {}", q.join(", "))
            }
            Kind::UInt => "a non-negative integer".into(),
            Kind::Float => "a number".into(),
            Kind::Quantity(d) => format!("a number (lattice units) or a string with a unit of {d}"),
            Kind::Bool => "true or false".into(),
            Kind::UInt3 => "an array of three positive integers".into(),
            Kind::Float3 => "an array of three numbers".into(),
            Kind::FloatList => "an array of numbers".into(),
            Kind::Orientation => "an array of three angles in degrees or \"random\"".into(),
            Kind::Scale(d) => format!("a string with a unit of {d}, e.g. \"0.5 um\""),
            Kind::Settings => "an inline table of dotted keys, e.g. { \"flow.ca\" = 0.3 }".into(),
        }
    }
}

/// One key of the schema.
#[derive(Clone, Copy, Debug)]
pub struct KeySpec {
    /// Table name (`fluid`).
    pub table: &'static str,
    /// Key name within the table (`tau`).
    pub key: &'static str,
    /// Expected value.
    pub kind: Kind,
}

const fn k(table: &'static str, key: &'static str, kind: Kind) -> KeySpec {
    KeySpec { table, key, kind }
}

/// Every key a preset may use. `schedule` is an array of tables.
pub const KEYS: &[KeySpec] = &[
    k("scene", "name", Kind::Str),
    k("scene", "description", Kind::Str),
    k("scene", "seed", Kind::UInt),
    k("box", "size", Kind::UInt3),
    k("fluid", "tau", Kind::Float),
    k("fluid", "collision", Kind::Choice(&["bgk", "trt"])),
    k("fluid", "magic", Kind::Float),
    k("fluid", "body_force", Kind::Float3),
    k("fluid", "precision", Kind::Choice(&["f64", "f32"])),
    k("flow", "shear_rate", Kind::Quantity(Dim::RATE)),
    k("flow", "wall_speed", Kind::Quantity(Dim::VELOCITY)),
    k("flow", "ca", Kind::Float),
    k("cells", "count", Kind::UInt),
    k("cells", "hematocrit", Kind::Float),
    k(
        "cells",
        "shape",
        Kind::Choice(&["rbc", "sphere", "ellipsoid"]),
    ),
    k("cells", "radius", Kind::Quantity(Dim::LENGTH)),
    k("cells", "axes", Kind::Float3),
    k("cells", "mesh_frequency", Kind::UInt),
    k(
        "cells",
        "shear_law",
        Kind::Choice(&["skalak", "neo-hookean"]),
    ),
    k("cells", "kappa_s", Kind::Quantity(Dim::TENSION)),
    k("cells", "kappa_alpha", Kind::Quantity(Dim::TENSION)),
    k("cells", "area_barrier", Kind::Quantity(Dim::TENSION)),
    k("cells", "kappa_b", Kind::Quantity(Dim::ENERGY)),
    k("cells", "fold_barrier", Kind::Quantity(Dim::ENERGY)),
    k("cells", "kappa_a", Kind::Quantity(Dim::TENSION)),
    k("cells", "kappa_v", Kind::Quantity(Dim::PRESSURE)),
    k("cells", "orientation", Kind::Orientation),
    k("cells", "wall_layer", Kind::Bool),
    k("cells", "wall_spring", Kind::Quantity(Dim::TENSION)),
    k("contact", "kappa_rep", Kind::Float),
    k("contact", "range", Kind::Float),
    k("contact", "surface", Kind::Bool),
    k(
        "coupling",
        "kernel",
        Kind::Choice(&["phi2", "phi3", "phi4"]),
    ),
    k("stretch", "forces_pn", Kind::FloatList),
    k("stretch", "end_fraction", Kind::Float),
    k("stretch", "tolerance", Kind::Float),
    k("units", "dx", Kind::Scale(Dim::LENGTH)),
    k("units", "rho", Kind::Scale(Dim::DENSITY)),
    k("units", "eta", Kind::Scale(Dim::VISCOSITY)),
    k("run", "steps", Kind::UInt),
    k("run", "strain", Kind::Float),
    k("run", "warmup_strain", Kind::Float),
    k("run", "sample_every", Kind::UInt),
    k("run", "snapshot_every", Kind::UInt),
    k("run", "snapshot_keep", Kind::UInt),
    k("run", "mesh_every", Kind::UInt),
    k("run", "mesh_every_strain", Kind::Float),
    k("schedule", "at_strain", Kind::Float),
    k("schedule", "set", Kind::Settings),
    k("sweep", "param", Kind::Choice(&["shear_rate", "kappa_s"])),
    k("sweep", "values", Kind::FloatList),
    k("sweep", "settle_strain", Kind::Float),
    k("sweep", "average_strain", Kind::Float),
];

/// Groups of keys of which at most one may be given.
pub const EXACTLY_ONE_OF: &[(&str, &[&str])] = &[
    ("flow", &["shear_rate", "wall_speed", "ca"]),
    ("cells", &["count", "hematocrit"]),
    ("run", &["steps", "strain"]),
    ("run", &["mesh_every", "mesh_every_strain"]),
];

/// The tables, in the order they are documented.
pub fn tables() -> Vec<&'static str> {
    let mut t: Vec<&'static str> = Vec::new();
    for s in KEYS {
        if !t.contains(&s.table) {
            t.push(s.table);
        }
    }
    t
}

/// Looks up a key.
pub fn spec(table: &str, key: &str) -> Option<&'static KeySpec> {
    KEYS.iter().find(|s| s.table == table && s.key == key)
}

/// Levenshtein distance, for "did you mean".
pub fn distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The valid dotted key nearest to `dotted` (`fluid.tua` → `fluid.tau`).
pub fn nearest_key(dotted: &str) -> &'static KeySpec {
    KEYS.iter()
        .min_by_key(|s| {
            let full = format!("{}.{}", s.table, s.key);
            // A matching table is a strong hint: weigh the key part alone then.
            match dotted.split_once('.') {
                Some((t, key)) if t == s.table => distance(key, s.key),
                _ => distance(dotted, &full) + 1,
            }
        })
        .expect("schema is not empty")
}

/// The table nearest to `name`.
pub fn nearest_table(name: &str) -> &'static str {
    tables()
        .into_iter()
        .min_by_key(|t| distance(name, t))
        .expect("schema is not empty")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suggestions() {
        assert_eq!(nearest_key("fluid.tua").key, "tau");
        assert_eq!(nearest_key("cells.kapa_s").key, "kappa_s");
        assert_eq!(nearest_table("flwo"), "flow");
    }
}
