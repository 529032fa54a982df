//! What the process may use: `MemAvailable` of /proc/meminfo and, where one is set, the
//! cgroup (v2 or v1) memory limit less what the group already uses. `check` holds its memory
//! estimate against it before anything is allocated.

use std::path::{Path, PathBuf};

use crate::mem::bytes;

/// Above this share of what is available the run is allowed but warned about: the estimate
/// leaves out small buffers and the system's own page cache needs, a few per cent.
const WARN_SHARE: f64 = 0.9;

/// Memory the process may still use, and where the figure comes from.
#[derive(Clone, Debug, PartialEq)]
pub struct Budget {
    /// Bytes available (None when nothing could be read: no verdict then).
    pub available: Option<u64>,
    /// How it was found, e.g. `MemAvailable 20.1 GB; cgroup v2 limit 8 GB, 1.2 GB used`.
    pub source: String,
}

impl Budget {
    /// The budget now, from /proc and /sys.
    pub fn now() -> Budget {
        let meminfo = std::fs::read_to_string("/proc/meminfo").ok();
        let mem = meminfo.as_deref().and_then(mem_available);
        let cgroup = std::fs::read_to_string("/proc/self/cgroup")
            .ok()
            .and_then(|c| cgroup_room(&c, Path::new("/sys/fs/cgroup")));
        Budget::of(mem, cgroup)
    }

    /// The budget of a `MemAvailable` figure and a cgroup's (limit, used, version), either
    /// possibly unknown.
    pub fn of(mem_available: Option<u64>, cgroup: Option<(u64, u64, u8)>) -> Budget {
        let mut parts = Vec::new();
        let mut available: Option<u64> = None;
        if let Some(m) = mem_available {
            parts.push(format!("MemAvailable {}", bytes(m)));
            available = Some(m);
        }
        if let Some((limit, used, v)) = cgroup {
            parts.push(format!(
                "cgroup v{v} limit {}, {} used",
                bytes(limit),
                bytes(used)
            ));
            let room = limit.saturating_sub(used);
            available = Some(available.map_or(room, |a| a.min(room)));
        }
        Budget {
            available,
            source: if parts.is_empty() {
                "unknown".into()
            } else {
                parts.join("; ")
            },
        }
    }
}

/// `MemAvailable` in bytes from the text of /proc/meminfo.
fn mem_available(meminfo: &str) -> Option<u64> {
    meminfo
        .lines()
        .find_map(|l| l.strip_prefix("MemAvailable:"))
        .and_then(|rest| {
            rest.trim()
                .trim_end_matches("kB")
                .trim()
                .parse::<u64>()
                .ok()
        })
        .map(|kb| kb.saturating_mul(1024))
}

/// The tightest cgroup limit on this process with its usage: (limit, used, version). The
/// limits of the parent groups apply too, so each level up to the root is read.
fn cgroup_room(self_cgroup: &str, root: &Path) -> Option<(u64, u64, u8)> {
    let mut best: Option<(u64, u64, u8)> = None;
    let mut keep = |limit: u64, used: u64, v: u8| {
        let tighter = best.is_none_or(|(l, u, _)| limit.saturating_sub(used) < l.saturating_sub(u));
        if tighter {
            best = Some((limit, used, v));
        }
    };
    for line in self_cgroup.lines() {
        let mut f = line.splitn(3, ':');
        let (_, controllers, path) = (f.next()?, f.next()?, f.next()?);
        let path = path.trim_start_matches('/');
        if controllers.is_empty() {
            // v2: memory.max ("max" when unlimited) and memory.current, less reclaimable cache.
            for dir in ancestors(&root.join(path), root) {
                let limit = read_trim(&dir.join("memory.max")).and_then(|s| s.parse().ok());
                let used = read_trim(&dir.join("memory.current")).and_then(|s| s.parse().ok());
                if let (Some(limit), Some(used)) = (limit, used) {
                    let cache = read_trim(&dir.join("memory.stat"))
                        .and_then(|s| stat_value(&s, "inactive_file"))
                        .unwrap_or(0);
                    keep(limit, used - cache.min(used), 2);
                }
            }
        } else if controllers.split(',').any(|c| c == "memory") {
            // v1: an "unlimited" group reports a limit near 2^63.
            let base = root.join("memory");
            for dir in ancestors(&base.join(path), &base) {
                let limit: Option<u64> = read_trim(&dir.join("memory.limit_in_bytes"))
                    .and_then(|s| s.parse().ok())
                    .filter(|&l: &u64| l < 1 << 60);
                let used =
                    read_trim(&dir.join("memory.usage_in_bytes")).and_then(|s| s.parse().ok());
                if let (Some(limit), Some(used)) = (limit, used) {
                    keep(limit, used, 1);
                }
            }
        }
    }
    best
}

/// `dir` and its parents down to `root`, both included.
fn ancestors(dir: &Path, root: &Path) -> Vec<PathBuf> {
    dir.ancestors()
        .take_while(|d| d.starts_with(root))
        .map(Path::to_path_buf)
        .collect()
}

fn read_trim(p: &Path) -> Option<String> {
    std::fs::read_to_string(p)
        .ok()
        .map(|s| s.trim().to_string())
}

fn stat_value(stat: &str, key: &str) -> Option<u64> {
    stat.lines().find_map(|l| {
        let (k, v) = l.split_once(' ')?;
        (k == key).then(|| v.trim().parse().ok()).flatten()
    })
}

/// The memory verdict of a need of `need` bytes against `budget`, of which `held` bytes are
/// this run's own and freed before the need is allocated (a live change keeps its world).
/// Returns (fits, warning, limit text).
pub fn verdict(need: f64, held: f64, budget: &Budget) -> (bool, Option<String>, String) {
    let Some(avail) = budget.available else {
        return (true, None, "available memory unknown".into());
    };
    let room = avail as f64 + held;
    let limit = format!("{} available: {}", bytes(room as u64), budget.source);
    let warning = (need <= room && need > WARN_SHARE * room).then(|| {
        format!(
            "the run needs {} of the {} available: close to the limit",
            bytes(need as u64),
            bytes(room as u64)
        )
    });
    (need <= room, warning, limit)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_meminfo_and_cgroup_files() {
        let info = "MemTotal:       24000000 kB\nMemAvailable:   20000000 kB\n";
        assert_eq!(mem_available(info), Some(20_000_000 * 1024));
        let dir = std::env::temp_dir().join(format!("rheoscope-cg-{}", std::process::id()));
        let leaf = dir.join("a/b");
        std::fs::create_dir_all(&leaf).unwrap();
        // The parent's limit is the tighter one: 4 GB with 1 GB used, of which 0.5 GB is cache.
        std::fs::write(leaf.join("memory.max"), "max\n").unwrap();
        std::fs::write(leaf.join("memory.current"), "100\n").unwrap();
        std::fs::write(dir.join("a/memory.max"), "4000000000\n").unwrap();
        std::fs::write(dir.join("a/memory.current"), "1000000000\n").unwrap();
        std::fs::write(
            dir.join("a/memory.stat"),
            "anon 1\ninactive_file 500000000\n",
        )
        .unwrap();
        let got = cgroup_room("0::/a/b\n", &dir);
        assert_eq!(got, Some((4_000_000_000, 500_000_000, 2)));
        let b = Budget::of(Some(20_000_000_000), got);
        assert_eq!(b.available, Some(3_500_000_000));
        assert!(b.source.contains("cgroup v2"), "{}", b.source);
        let (ok, _, limit) = verdict(9.7e12, 0.0, &b);
        assert!(!ok && limit.contains("3.500 GB"), "{limit}");
        assert!(verdict(3.4e9, 0.0, &b).1.is_some());
        assert!(verdict(1e9, 0.0, &b).0);
        std::fs::remove_dir_all(&dir).ok();
    }
}
