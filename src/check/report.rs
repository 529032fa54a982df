//! The report `rheoscope check` prints, and its number formatting.

use std::fmt::Write as _;

use super::Check;
use crate::preset::Plan;

impl Check {
    /// The report `rheoscope check` prints.
    pub fn report(&self, plan: &Plan) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "preset {} ({})", plan.name, plan.origin);
        if !plan.description.is_empty() {
            let _ = writeln!(s, "  {}", plan.description);
        }
        let w = self.derived.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
        for (k, v) in &self.derived {
            let _ = writeln!(s, "  {k:<w$}  {v}");
        }
        let parts: Vec<String> = self
            .memory
            .iter()
            .map(|(k, b)| format!("{k} {:.1}", b / 1e6))
            .collect();
        let _ = writeln!(
            s,
            "  {:<w$}  {:.1} MB ({})",
            "memory",
            self.memory_bytes / 1e6,
            parts.join(", ")
        );
        for (title, fit) in [("stability:", false), ("fit:", true)] {
            if self.verdicts.iter().any(|v| v.fit == fit) {
                let _ = writeln!(s, "{title}");
            }
            for v in self.verdicts.iter().filter(|v| v.fit == fit) {
                let mark = if v.ok { "ok  " } else { "FAIL" };
                let _ = writeln!(
                    s,
                    "  {mark} {:<16} {} (limit {})",
                    v.name,
                    sig(v.value),
                    v.limit
                );
                if let Some(wn) = &v.warning {
                    let _ = writeln!(s, "       warning: {wn}");
                }
                if !v.ok {
                    let _ = writeln!(s, "       way out: {}", v.way_out);
                }
            }
            if !fit {
                for u in &self.unmapped {
                    let _ = writeln!(s, "  --   {u}: not mapped (no measured limit)");
                }
            }
        }
        s
    }
}

/// A number with six significant digits, trailing zeros trimmed (`0.018`, not `0.018000000000000002`).
pub fn sig(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    if !(1e-12..1e12).contains(&x.abs()) {
        // Far outside any sensible range: six digits in exponent form, not hundreds of digits.
        return format!("{x:.5e}");
    }
    let digits = (6 - 1 - x.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}
