//! The module boundaries of docs/architecture.md, checked by reading src/: every `crate::…`
//! path a module names (in `use` lines and inline) must point down the layers, never up.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The layers, bottom first: a module may name the modules of the layers below its own, none
/// of its own layer (so `fluid` and `membrane` never see each other) and none above.
const LAYERS: &[&[&str]] = &[
    &["units", "stability_map", "mem", "decomp"],
    &["fluid", "membrane"],
    &["contact", "coupling"],
    &["preset"],
    &["scene"],
    &["observe", "check"],
    &["io"],
    &["runner"],
    &["headless", "bench"],
    &["study", "ui"],
];

/// Pairs the layers allow but the design does not: output writing takes plain data, not verdicts.
const FORBIDDEN: &[(&str, &str)] = &[("io", "check")];

/// Whether `module` may name `other`; None for a module in no layer.
fn allowed(module: &str, other: &str) -> Option<bool> {
    let layer = |m: &str| LAYERS.iter().position(|l| l.contains(&m));
    let own = layer(module)?;
    let ok = layer(other).is_some_and(|o| o < own) && !FORBIDDEN.contains(&(module, other));
    Some(ok)
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).expect("read src") {
        let p = e.expect("dir entry").path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Every file of src/ as (top-level module, path, text).
fn sources() -> Vec<(String, PathBuf, String)> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files
        .into_iter()
        .map(|f| {
            let text = std::fs::read_to_string(&f).expect("read");
            (module_of(&src, &f), f, text)
        })
        .collect()
}

/// The top-level module a file of src/ belongs to (`src/scene/cells.rs` → `scene`).
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).expect("under src");
    let first = rel.components().next().expect("a component");
    let s = first.as_os_str().to_string_lossy();
    s.trim_end_matches(".rs").to_string()
}

/// The top-level modules a file names: `crate::x` anywhere, and the top-level names of each
/// `crate::{…}` group (which may span lines). Comments are left out.
fn named(text: &str) -> BTreeSet<String> {
    let code: String = text
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n");
    let ident = |s: &str| -> String {
        s.trim()
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let mut out = BTreeSet::new();
    let mut rest = code.as_str();
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let (mut depth, mut start) = (0usize, 0usize);
            for (j, ch) in group.char_indices() {
                match ch {
                    '{' => depth += 1,
                    '}' if depth == 0 => {
                        out.insert(ident(&group[start..j]));
                        break;
                    }
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.insert(ident(&group[start..j]));
                        start = j + 1;
                    }
                    _ => {}
                }
            }
        } else {
            out.insert(ident(rest));
        }
    }
    out.remove("");
    out
}

#[test]
fn module_dependencies_run_one_way() {
    let mut problems = Vec::new();
    for (m, f, text) in sources() {
        if m == "main" || m == "lib" {
            continue;
        }
        if allowed(&m, "units").is_none() {
            let place = format!("{}: module `{m}` has no place in the layers", f.display());
            problems.push(place);
            continue;
        }
        for n in named(&text) {
            // Items of the crate root (`SharedPtr`) are shared by all.
            let root_item = n.chars().next().is_some_and(char::is_uppercase);
            if n == m || root_item || allowed(&m, &n) == Some(true) {
                continue;
            }
            problems.push(format!("{}: `{m}` must not use `crate::{n}`", f.display()));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn only_the_ui_uses_the_terminal_crates() {
    let mut problems = Vec::new();
    for (m, f, text) in sources() {
        if m == "ui" {
            continue;
        }
        for (i, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            if code.contains("ratatui") || code.contains("crossterm") {
                problems.push(format!("{}:{}: {}", f.display(), i + 1, line.trim()));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_physics_and_the_scene_draw_no_plots() {
    let below_output = [
        "fluid", "membrane", "contact", "coupling", "scene", "preset", "units",
    ];
    for (m, f, text) in sources() {
        if below_output.contains(&m.as_str()) {
            assert!(
                !text.contains("plotters") && !text.contains("plot::"),
                "{} draws plots: plots belong to io",
                f.display()
            );
        }
    }
}
