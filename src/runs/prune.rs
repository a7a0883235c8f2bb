//! `mamstm runs --prune`: removes run directories by age and by total size, never one in use.
//!
//! A run is removed only while this process holds its lock (the lock a session takes first), so
//! a run that is running — or that a resume takes at that moment — is never touched. Only real
//! directories that are run directories are considered; links are neither followed nor removed
//! through (`std::fs::remove_dir_all` does not follow them).

use super::summary::{RunSummary, human_size, recognised_status};
use crate::session::journal::layout::{RunDir, now_s, utc_human};
use crate::session::journal::lock;
use std::path::Path;

/// Which runs to remove.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PruneRule {
    /// Runs idle longer than this, s.
    pub older_than_s: Option<f64>,
    /// Then the oldest, until the rest fit in this many bytes.
    pub max_total_bytes: Option<u64>,
}

impl PruneRule {
    /// The runs to remove (oldest first), given every run oldest first and the time now.
    pub fn select<'a>(&self, runs: &'a [RunSummary], now_s: f64) -> Vec<&'a RunSummary> {
        let mut by_age: Vec<&RunSummary> = runs.iter().collect();
        by_age.sort_by(|a, b| a.last_activity_s.total_cmp(&b.last_activity_s));
        // A running run is never removed; an unrecognised directory is not a run at all.
        let removable = |r: &RunSummary| r.state != "running" && r.state != "unknown";
        let mut out: Vec<&RunSummary> = by_age
            .iter()
            .copied()
            .filter(|r| removable(r) && self.older_than_s.is_some_and(|age| now_s - r.last_activity_s > age))
            .collect();
        if let Some(max) = self.max_total_bytes {
            // What stays counts, running runs included (they take the disk too).
            let mut total: u64 = by_age.iter().filter(|r| !out.contains(r)).map(|r| r.size_bytes).sum();
            for r in &by_age {
                if total <= max {
                    break;
                }
                if !out.contains(r) && removable(r) {
                    total -= r.size_bytes;
                    out.push(r);
                }
            }
        }
        out
    }
}

/// Removes (or with `dry_run` lists) the runs `rule` selects.
pub fn run(runs_dir: &Path, runs: &[RunSummary], rule: &PruneRule, dry_run: bool) -> anyhow::Result<()> {
    if rule.older_than_s.is_none() && rule.max_total_bytes.is_none() {
        anyhow::bail!("--prune needs --older-than AGE (e.g. 30d) or --max-total SIZE (e.g. 5G), or both");
    }
    let chosen = rule.select(runs, now_s());
    let (mut freed, mut removed, mut kept_busy) = (0u64, 0usize, Vec::new());
    for r in &chosen {
        let what = format!(
            "{} ({}, {}, last activity {})",
            r.id,
            r.state,
            human_size(r.size_bytes),
            utc_human(r.last_activity_s)
        );
        if dry_run {
            println!("would remove {what}");
            (freed, removed) = (freed + r.size_bytes, removed + 1);
            continue;
        }
        match remove_run(&runs_dir.join(&r.id)) {
            Ok(()) => {
                println!("removed {what}");
                (freed, removed) = (freed + r.size_bytes, removed + 1);
            }
            Err(e) => {
                eprintln!("kept {}: {e}", r.id);
                kept_busy.push(r.id.clone());
            }
        }
    }
    let verb = if dry_run { "would free" } else { "freed" };
    println!(
        "{removed} of {} runs {}, {verb} {}",
        runs.len(),
        if dry_run { "selected" } else { "removed" },
        human_size(freed)
    );
    if !kept_busy.is_empty() {
        anyhow::bail!("{} selected runs were kept (see above)", kept_busy.len());
    }
    Ok(())
}

/// Removes one run directory while holding its lock, once it is still recognisably a run.
fn remove_run(path: &Path) -> Result<(), String> {
    let meta = std::fs::symlink_metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_dir() {
        return Err("not a directory (a link is never followed)".into());
    }
    let dir = RunDir::lock(path)?;
    if recognised_status(&dir).is_none() {
        lock::release(&dir.path);
        return Err("no longer recognisably a run directory (status.json): left alone".into());
    }
    let result = remove_locked(path);
    lock::release(&dir.path);
    let partly = |e: String| format!("partly removed, remove the rest by hand: {e}");
    result.map_err(partly)?;
    #[cfg(not(unix))]
    remove_lock_files(path).map_err(partly)?;
    Ok(())
}

/// Unix: the whole directory at once, lock file included (unlinking a locked file is allowed).
/// `remove_dir_all` works through directory handles (openat/unlinkat, no links followed), so a
/// directory swapped for a link while it runs cannot make it delete what lies elsewhere.
#[cfg(unix)]
fn remove_locked(path: &Path) -> Result<(), String> {
    std::fs::remove_dir_all(path).map_err(|e| format!("{}: {e}", path.display()))
}

/// Windows: a locked file cannot be deleted: everything but the lock files while the lock is
/// held ([`remove_lock_files`] follows once it is given up). Making links needs a privilege
/// there, so the swap that Unix guards against is not open to an ordinary user.
#[cfg(not(unix))]
fn remove_locked(path: &Path) -> Result<(), String> {
    remove_contents(path)
}

/// Windows: the lock files and the directory, after the lock is given up.
#[cfg(not(unix))]
fn remove_lock_files(path: &Path) -> Result<(), String> {
    for name in [lock::LOCK, lock::HOLDER] {
        match std::fs::remove_file(path.join(name)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(format!("{name}: {e}")),
            _ => {}
        }
    }
    std::fs::remove_dir(path).map_err(|e| format!("{}: {e}", path.display()))
}

/// Removes every entry of the directory except its lock files; subdirectories whole, links as
/// links.
#[cfg(not(unix))]
fn remove_contents(path: &Path) -> Result<(), String> {
    let entries = std::fs::read_dir(path).map_err(|e| format!("{}: {e}", path.display()))?;
    for e in entries {
        let e = e.map_err(|e| e.to_string())?;
        let name = e.file_name();
        if name == lock::LOCK || name == lock::HOLDER {
            continue;
        }
        let p = e.path();
        let real_dir = std::fs::symlink_metadata(&p).is_ok_and(|m| m.is_dir());
        let r = if real_dir {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        r.map_err(|err| format!("{}: {err}", p.display()))?;
    }
    Ok(())
}

/// `30d`, `12h`, `90m`, `45s` (a number and a unit) in seconds.
pub fn parse_age(s: &str) -> Result<f64, String> {
    let (num, unit) = split_unit(s);
    let scale = match unit {
        "d" => 86400.0,
        "h" => 3600.0,
        "m" => 60.0,
        "s" => 1.0,
        _ => return Err(format!("{s:?}: expected a number and a unit d, h, m or s (e.g. 30d)")),
    };
    match num.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v * scale),
        _ => Err(format!("{s:?}: expected a number ≥ 0 and a unit d, h, m or s (e.g. 30d)")),
    }
}

/// `5G`, `500M`, `100K`, `4096` (bytes; K, M, G, T are powers of 1024, an optional `iB`/`B`).
pub fn parse_size(s: &str) -> Result<u64, String> {
    // One suffix: `KiB` (after a unit letter only) or `B`.
    let t = s
        .strip_suffix("iB")
        .filter(|t| t.ends_with(['K', 'k', 'M', 'G', 'T']))
        .or_else(|| s.strip_suffix('B'))
        .unwrap_or(s);
    let (num, unit) = split_unit(t);
    let scale: f64 = match unit {
        "" => 1.0,
        "K" | "k" => 1024.0,
        "M" => 1024f64.powi(2),
        "G" => 1024f64.powi(3),
        "T" => 1024f64.powi(4),
        _ => return Err(format!("{s:?}: expected a size like 5G, 500M, 100K or bytes")),
    };
    match num.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 && v * scale < u64::MAX as f64 => Ok((v * scale) as u64),
        _ => Err(format!("{s:?}: expected a size from 0 to 16 EiB like 5G, 500M, 100K or bytes")),
    }
}

/// A number and the unit letters that end it (`1e3K`: `1e3` and `K`).
fn split_unit(s: &str) -> (&str, &str) {
    let k = s.trim_end_matches(|c: char| c.is_ascii_alphabetic()).len();
    (&s[..k], &s[k..])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(id: &str, state: &str, age_days: f64, mib: u64) -> RunSummary {
        RunSummary {
            id: id.into(),
            state: state.into(),
            manipulations: 0,
            goals_reached: 0,
            last_activity_s: 1e9 - age_days * 86400.0,
            size_bytes: mib << 20,
            instrument: Default::default(),
        }
    }

    #[test]
    fn selects_by_age_then_by_size_never_a_running_run() {
        let runs = [
            run("a", "finished", 40.0, 100),
            run("b", "running", 35.0, 100),
            run("c", "aborted", 10.0, 300),
            run("d", "crashed", 2.0, 50),
        ];
        let ids = |r: PruneRule| r.select(&runs, 1e9).iter().map(|r| r.id.clone()).collect::<Vec<_>>();
        let age = PruneRule {
            older_than_s: Some(30.0 * 86400.0),
            max_total_bytes: None,
        };
        assert_eq!(ids(age), ["a"], "b is older but running");
        let size = PruneRule {
            older_than_s: None,
            max_total_bytes: Some(200 << 20),
        };
        // 550 MiB: a (−100) → 450, b running, c (−300) → 150 ≤ 200.
        assert_eq!(ids(size), ["a", "c"]);
        let both = PruneRule {
            older_than_s: Some(30.0 * 86400.0),
            max_total_bytes: Some(500 << 20),
        };
        assert_eq!(ids(both), ["a"], "after the old one goes 450 MiB fit");
        // An old running run picked by age neither goes nor hides its size from --max-total.
        let tight = PruneRule {
            older_than_s: Some(30.0 * 86400.0),
            max_total_bytes: Some(200 << 20),
        };
        assert_eq!(ids(tight), ["a", "c"], "as with --max-total alone");
    }

    #[test]
    fn a_directory_not_recognised_as_a_run_is_never_selected() {
        let runs = [run("src", "unknown", 400.0, 1), run("a", "finished", 40.0, 1)];
        let rule = PruneRule {
            older_than_s: Some(0.0),
            max_total_bytes: Some(0),
        };
        let ids: Vec<&str> = rule.select(&runs, 1e9).iter().map(|r| r.id.as_str()).collect();
        assert_eq!(ids, ["a"]);
    }

    #[test]
    fn ages_and_sizes_parse_with_units_and_refuse_the_rest() {
        assert_eq!(parse_age("30d"), Ok(30.0 * 86400.0));
        assert_eq!(parse_age("1.5h"), Ok(5400.0));
        assert!(parse_age("30").unwrap_err().contains("unit d, h, m or s"));
        assert!(parse_age("-1d").is_err() && parse_age("NaNd").is_err());
        assert_eq!(parse_size("5G"), Ok(5 << 30));
        assert_eq!(parse_size("500MiB"), Ok(500 << 20));
        assert_eq!(parse_size("4096"), Ok(4096));
        assert!(parse_size("5X").unwrap_err().contains("5G"));
        // One suffix only; a number in scientific notation is a number.
        assert!(parse_size("5BBB").is_err() && parse_size("5GiBiB").is_err() && parse_size("5iB").is_err());
        assert_eq!(parse_size("1e3K"), Ok(1_024_000));
        assert_eq!(parse_age("1e2s"), Ok(100.0));
        assert!(parse_size("99999999T").unwrap_err().contains("16 EiB"));
    }
}
