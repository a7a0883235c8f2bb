//! `mamstm runs --prune`: removes run directories by age and by total size, never one in use.
//!
//! A run is removed only while this process holds its lock (the lock a session takes first), so
//! a run that is running — or that a resume takes at that moment — is never touched. Only real
//! directories that are run directories are considered; links are neither followed nor removed
//! through (`std::fs::remove_dir_all` does not follow them).

use super::{RunSummary, human_size};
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
        let mut out: Vec<&RunSummary> = by_age
            .iter()
            .copied()
            .filter(|r| self.older_than_s.is_some_and(|age| now_s - r.last_activity_s > age))
            .collect();
        if let Some(max) = self.max_total_bytes {
            let mut total: u64 = by_age.iter().filter(|r| !out.contains(r)).map(|r| r.size_bytes).sum();
            for r in &by_age {
                if total <= max {
                    break;
                }
                if !out.contains(r) && r.state != "running" {
                    total -= r.size_bytes;
                    out.push(r);
                }
            }
        }
        out.retain(|r| r.state != "running");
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

/// Removes one run directory while holding its lock: everything but the lock file, then (the
/// lock given up) the lock file and the directory.
fn remove_run(path: &Path) -> Result<(), String> {
    let meta = std::fs::symlink_metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_dir() {
        return Err("not a directory (a link is never followed)".into());
    }
    let dir = RunDir::lock(path)?;
    let result = remove_contents(path);
    lock::release(&dir);
    result?;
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
    let t = s.trim_end_matches("iB").trim_end_matches('B');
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
        _ => Err(format!("{s:?}: expected a size ≥ 0 like 5G, 500M, 100K or bytes")),
    }
}

/// A number and the letters after it.
fn split_unit(s: &str) -> (&str, &str) {
    let k = s.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(s.len());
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
    }
}
