//! Where a preset comes from (built in, a file, a live change), `--set` overrides, and the
//! issues found in it.

use super::*;

/// One built-in preset: its name and the text of `presets/<name>.toml`.
macro_rules! builtin {
    ($name:literal) => {
        (
            $name,
            include_str!(concat!("../../presets/", $name, ".toml")),
        )
    };
}

/// The built-in presets, compiled into the binary: (name, TOML text).
pub const BUILTIN: &[(&str, &str)] = &[
    builtin!("couette"),
    builtin!("single-cell"),
    builtin!("single-cell-ca0.1"),
    builtin!("single-cell-ca0.2"),
    builtin!("single-cell-ca0.5"),
    builtin!("stretch"),
    builtin!("suspension"),
    builtin!("suspension-ht45"),
    builtin!("paper-ht35-s"),
    builtin!("paper-ht35-r"),
    builtin!("paper-ht45-s"),
    builtin!("paper-ht45-r"),
    builtin!("paper-ht55-s"),
    builtin!("paper-ht55-r"),
    builtin!("paper-ht65-s"),
    builtin!("paper-ht65-r"),
    builtin!("medium-ht35-s"),
    builtin!("medium-ht35-r"),
    builtin!("medium-ht45-s"),
    builtin!("medium-ht45-r"),
    builtin!("medium-ht55-s"),
    builtin!("medium-ht55-r"),
    builtin!("medium-ht65-s"),
    builtin!("medium-ht65-r"),
];

/// One problem in a preset.
#[derive(Clone, Debug, PartialEq)]
pub struct Issue {
    /// 1-based line in the file, when the problem has one.
    pub line: Option<usize>,
    /// Dotted key (`fluid.tau`), or the table name.
    pub key: String,
    /// What is wrong and how to fix it.
    pub message: String,
}

/// A preset that could not be read or is invalid (exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum PresetError {
    /// The file or built-in name does not exist.
    #[error("no preset `{name}`: not a file and not a built-in preset (built-in: {builtins}); `rheoscope presets` lists them")]
    NotFound {
        /// What the user gave.
        name: String,
        /// The built-in names.
        builtins: String,
    },
    /// The file exists but cannot be read.
    #[error("cannot read preset {path}: {reason}")]
    Unreadable {
        /// File path.
        path: String,
        /// The OS error.
        reason: String,
    },
    /// Invalid content; every issue found.
    #[error("{}", render_issues(origin, issues))]
    Invalid {
        /// File path or `built-in preset NAME`.
        origin: String,
        /// Everything found wrong.
        issues: Vec<Issue>,
    },
}

pub(super) fn render_issues(origin: &str, issues: &[Issue]) -> String {
    let lines: Vec<String> = issues
        .iter()
        .map(|i| match i.line {
            Some(l) => format!("{origin}:{l}: {}: {}", i.key, i.message),
            None => format!("{origin}: {}: {}", i.key, i.message),
        })
        .collect();
    lines.join("\n")
}

/// The text of a preset and where it came from.
#[derive(Clone, Debug)]
pub struct Source {
    /// File path, or `built-in preset NAME`.
    pub origin: String,
    /// The preset's name (file stem or built-in name).
    pub name: String,
    /// TOML text.
    pub text: String,
}

impl Source {
    /// Resolves a path or a built-in preset name.
    pub fn resolve(name_or_path: &str) -> Result<Source, PresetError> {
        let p = Path::new(name_or_path);
        let looks_like_path = name_or_path.ends_with(".toml") || name_or_path.contains('/');
        if p.is_file() || looks_like_path {
            let text = std::fs::read_to_string(p).map_err(|e| {
                if e.kind() == std::io::ErrorKind::NotFound {
                    PresetError::NotFound {
                        name: name_or_path.into(),
                        builtins: builtin_names(),
                    }
                } else {
                    PresetError::Unreadable {
                        path: name_or_path.into(),
                        reason: e.to_string(),
                    }
                }
            })?;
            let name = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            return Ok(Source {
                origin: name_or_path.into(),
                name,
                text,
            });
        }
        match BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
            Some((n, t)) => Ok(Source {
                origin: format!("built-in preset {n}"),
                name: (*n).into(),
                text: (*t).into(),
            }),
            None => Err(PresetError::NotFound {
                name: name_or_path.into(),
                builtins: builtin_names(),
            }),
        }
    }
}

pub(super) fn builtin_names() -> String {
    BUILTIN
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The line of every key in the source text, by dotted path (`schedule[0].at_strain`).
pub(super) fn key_lines(text: &str) -> BTreeMap<String, usize> {
    use toml::de::{DeTable, DeValue};
    pub(super) fn line_of(text: &str, offset: usize) -> usize {
        text[..offset.min(text.len())]
            .bytes()
            .filter(|&b| b == b'\n')
            .count()
            + 1
    }
    pub(super) fn walk(
        text: &str,
        prefix: &str,
        t: &DeTable<'_>,
        out: &mut BTreeMap<String, usize>,
    ) {
        for (k, v) in t.iter() {
            let path = if prefix.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{prefix}.{}", k.get_ref())
            };
            out.insert(path.clone(), line_of(text, k.span().start));
            match v.get_ref() {
                DeValue::Table(sub) => walk(text, &path, sub, out),
                DeValue::Array(arr) => {
                    for (i, item) in arr.iter().enumerate() {
                        if let DeValue::Table(sub) = item.get_ref() {
                            let p = format!("{path}[{i}]");
                            out.insert(p.clone(), line_of(text, item.span().start));
                            walk(text, &p, sub, out);
                        }
                    }
                }
                _ => {}
            }
        }
    }
    let mut out = BTreeMap::new();
    if let Ok(doc) = DeTable::parse(text) {
        walk(text, "", doc.get_ref(), &mut out);
    }
    out
}

/// A parsed `--set K=V` override.
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    /// Dotted key.
    pub key: String,
    /// TOML value (a bare word that is not TOML becomes a string).
    pub value: Value,
}

impl Override {
    /// Parses `K=V`.
    pub fn parse(s: &str) -> Result<Override, PresetError> {
        let bad = |msg: String| PresetError::Invalid {
            origin: format!("--set {s}"),
            issues: vec![Issue {
                line: None,
                key: s.split('=').next().unwrap_or("").into(),
                message: msg,
            }],
        };
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| bad("expected KEY=VALUE, e.g. --set flow.ca=0.2".into()))?;
        let k = k.trim();
        let v = v.trim();
        if !k.contains('.') {
            return Err(bad(
                "the key must be dotted, TABLE.KEY (e.g. fluid.tau)".into()
            ));
        }
        if v.is_empty() {
            return Err(bad(format!(
                "empty value; give a TOML value, e.g. --set {k}=1.0"
            )));
        }
        Ok(Override {
            key: k.into(),
            value: parse_value(v),
        })
    }
}

/// A TOML value, or the text as a string when it is a bare word.
pub fn parse_value(v: &str) -> Value {
    let doc = format!("v = {v}");
    match doc.parse::<Table>() {
        Ok(mut t) => t.remove("v").unwrap_or(Value::String(v.into())),
        Err(_) => Value::String(v.into()),
    }
}

/// Sets a dotted key in a table, removing the other members of its exactly-one-of group.
pub fn apply_override(table: &mut Table, key: &str, value: Value) {
    let (t, k) = key.split_once('.').unwrap_or(("", key));
    let sub = table
        .entry(t.to_string())
        .or_insert_with(|| Value::Table(Table::new()));
    if !sub.is_table() {
        *sub = Value::Table(Table::new());
    }
    let sub = sub.as_table_mut().expect("just made a table");
    for (gt, members) in EXACTLY_ONE_OF {
        if *gt == t && members.contains(&k) {
            for m in members.iter() {
                sub.remove(*m);
            }
        }
    }
    sub.insert(k.to_string(), value);
}

// ---------------------------------------------------------------------------------------------
// The typed plan.

impl fmt::Display for Issue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "line {l}: {}: {}", self.key, self.message),
            None => write!(f, "{}: {}", self.key, self.message),
        }
    }
}
