//! The report `rheoscope check` prints, and its number formatting.

use std::fmt;

use super::Check;

/// The report `rheoscope check` prints.
impl fmt::Display for Check {
    fn fmt(&self, s: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(s, "{}", self.title)?;
        let w = self.derived.iter().map(|(k, _)| k.len()).max().unwrap_or(0);
        for (k, v) in &self.derived {
            writeln!(s, "  {k:<w$}  {v}")?;
        }
        let parts: Vec<String> = self
            .memory
            .iter()
            .map(|(k, b)| format!("{k} {:.1}", b / 1e6))
            .collect();
        writeln!(
            s,
            "  {:<w$}  {:.1} MB ({})",
            "memory",
            self.memory_bytes / 1e6,
            parts.join(", ")
        )?;
        for (title, fit) in [("stability:", false), ("fit:", true)] {
            if self.verdicts.iter().any(|v| v.fit == fit) {
                writeln!(s, "{title}")?;
            }
            for v in self.verdicts.iter().filter(|v| v.fit == fit) {
                let mark = if v.ok { "ok  " } else { "FAIL" };
                writeln!(
                    s,
                    "  {mark} {:<16} {} (limit {})",
                    v.name,
                    sig(v.value),
                    v.limit
                )?;
                if let Some(wn) = &v.warning {
                    writeln!(s, "       warning: {wn}")?;
                }
                if !v.ok {
                    writeln!(s, "       way out: {}", v.way_out)?;
                }
            }
            if !fit {
                for u in &self.unmapped {
                    writeln!(s, "  --   {u}: not mapped (no measured limit)")?;
                }
            }
        }
        Ok(())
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
