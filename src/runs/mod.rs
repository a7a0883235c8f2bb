//! `mamstm runs`: lists run directories with their state, manipulations, goals, size and last
//! activity; `--prune` removes old ones (prune.rs).

mod prune;
pub use prune::{PruneRule, parse_age, parse_size};

use crate::session::journal::layout::{JOURNAL, RunDir, STATUS, utc_human};
use crate::session::journal::{lines, status};
use clap::Args;
use std::path::{Path, PathBuf};

/// `mamstm runs`.
#[derive(Debug, Clone, Args)]
pub struct RunsArgs {
    /// Where run directories are (default: config [journal] runs_dir).
    #[arg(long, value_name = "DIR")]
    pub runs_dir: Option<PathBuf>,
    /// The config file (for its runs_dir).
    #[arg(long, value_name = "FILE", default_value = crate::config::files::DEFAULT_CONFIG)]
    pub config: PathBuf,
    /// Remove runs (never a running one): those idle longer than --older-than, then the oldest
    /// until the rest fit in --max-total.
    #[arg(long)]
    pub prune: bool,
    /// With --prune: runs whose last activity is older than this (e.g. 30d, 12h, 90m).
    #[arg(long, value_name = "AGE", value_parser = parse_age, requires = "prune")]
    pub older_than: Option<f64>,
    /// With --prune: keep the newest runs that fit in this much disk (e.g. 2G, 500M).
    #[arg(long, value_name = "SIZE", value_parser = parse_size, requires = "prune")]
    pub max_total: Option<u64>,
    /// With --prune: say what would be removed, remove nothing.
    #[arg(long, requires = "prune")]
    pub dry_run: bool,
}

/// One run as listed.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    /// Directory name.
    pub id: String,
    /// finished, stopped_short (a build), step_limit, aborted, failed, running or crashed.
    pub state: String,
    /// Manipulations journalled.
    pub manipulations: u64,
    /// Goals reached.
    pub goals_reached: u64,
    /// Last activity, Unix s.
    pub last_activity_s: f64,
    /// Bytes on disk (files of the directory and its subdirectories; links not followed).
    pub size_bytes: u64,
}

/// Seconds since the epoch of a file's modification time.
fn mtime_s(p: &Path) -> f64 {
    std::fs::metadata(p)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The status of a run directory when it is recognisably one of ours: a regular `status.json`
/// (not a link) that parses as mamstm's status of the current schema. A directory that merely
/// holds a file of that name is not a run (prune must never take it for one).
pub fn recognised_status(dir: &RunDir) -> Option<status::Status> {
    // Checked before reading: a link, a FIFO or a device is not read at all.
    if !std::fs::symlink_metadata(dir.file(STATUS)).is_ok_and(|m| m.is_file()) {
        return None;
    }
    status::read(dir).ok().flatten().filter(|st| st.schema == status::STATUS_SCHEMA)
}

/// The summary of one run directory (None when it is not one); its state is `unknown` unless
/// [`recognised_status`] recognises it.
pub fn summarize(path: &Path) -> Option<RunSummary> {
    let dir = RunDir::open(path).ok()?;
    let st = recognised_status(&dir);
    // The journal's last record is the truth for the count: status.json is not rewritten per step.
    let last_n = lines::last_line(&dir.file(JOURNAL))
        .and_then(|l| serde_json::from_str::<serde_json::Value>(&l).ok())
        .and_then(|v| v["n"].as_u64())
        .unwrap_or(0);
    let activity = mtime_s(&dir.file(JOURNAL));
    Some(RunSummary {
        id: dir.id(),
        state: st.as_ref().map_or("unknown".into(), |s| s.effective_state(&dir).to_string()),
        manipulations: last_n.max(st.as_ref().map_or(0, |s| s.manipulations)),
        goals_reached: st.as_ref().map_or(0, |s| s.goals_reached),
        last_activity_s: activity.max(st.as_ref().map_or(0.0, |s| s.last_activity_s)),
        size_bytes: dir_size(path),
    })
}

/// Bytes of the files under `path`, without following symbolic links (a run directory is
/// untrusted: a link must not make it count, or later remove, what lies elsewhere).
pub fn dir_size(path: &Path) -> u64 {
    let Ok(entries) = std::fs::read_dir(path) else { return 0 };
    entries
        .filter_map(Result::ok)
        .map(|e| match std::fs::symlink_metadata(e.path()) {
            Ok(m) if m.is_dir() => dir_size(&e.path()),
            Ok(m) if m.is_file() => m.len(),
            _ => 0,
        })
        .sum()
}

/// `1.5 GiB`, `151.2 MiB`, `12 KiB`, `512 B`.
pub fn human_size(bytes: u64) -> String {
    const UNITS: [&str; 4] = ["KiB", "MiB", "GiB", "TiB"];
    if bytes < 1024 {
        return format!("{bytes} B");
    }
    let (mut v, mut unit) = (bytes as f64 / 1024.0, 0);
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        (v, unit) = (v / 1024.0, unit + 1);
    }
    if v < 10.0 {
        format!("{v:.1} {}", UNITS[unit])
    } else {
        format!("{v:.0} {}", UNITS[unit])
    }
}

/// Every run under `runs_dir`, oldest first (names start with their UTC time); a symbolic link
/// is not a run directory, whatever it points to.
pub fn list(runs_dir: &Path) -> std::io::Result<Vec<RunSummary>> {
    // A name that is not UTF-8 is never one a run was given; lossy names could name another.
    let mut paths: Vec<PathBuf> = std::fs::read_dir(runs_dir)?
        .filter_map(|e| e.ok().filter(|e| e.file_name().to_str().is_some()).map(|e| e.path()))
        .filter(|p| std::fs::symlink_metadata(p).is_ok_and(|m| m.is_dir()))
        .collect();
    paths.sort();
    Ok(paths.iter().filter_map(|p| summarize(p)).collect())
}

/// Where the runs are: `--runs-dir`, else the config's `runs_dir` (relative to the working
/// directory, as a run writes them).
fn runs_dir(args: &RunsArgs) -> anyhow::Result<PathBuf> {
    Ok(match &args.runs_dir {
        Some(d) => d.clone(),
        None => PathBuf::from(crate::config::files::load_settings(&args.config)?.journal.runs_dir),
    })
}

/// Runs `mamstm runs`.
pub fn run(args: &RunsArgs) -> anyhow::Result<()> {
    let dir = runs_dir(args)?;
    let runs = match list(&dir) {
        Ok(r) => r,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => anyhow::bail!(
            "{}: no such directory{}: no run was made here yet, or the runs are elsewhere: \
             give --runs-dir DIR, or run from the directory whose config/mamstm.toml names runs_dir",
            dir.display(),
            match std::env::current_dir() {
                Ok(cwd) if dir.is_relative() => format!(" (in {})", cwd.display()),
                _ => String::new(),
            }
        ),
        Err(e) => anyhow::bail!("{}: {e}", dir.display()),
    };
    if args.prune {
        let rule = PruneRule {
            older_than_s: args.older_than,
            max_total_bytes: args.max_total,
        };
        return prune::run(&dir, &runs, &rule, args.dry_run);
    }
    if runs.is_empty() {
        println!("no runs in {}", dir.display());
        return Ok(());
    }
    println!(
        "{:<28} {:<10} {:>13} {:>6} {:>9}  {:<20}  attach",
        "run", "state", "manipulations", "goals", "size", "last activity"
    );
    let total: u64 = runs.iter().map(|r| r.size_bytes).sum();
    for r in &runs {
        // Attachable = its endpoint answers now (the host process is there and serving).
        let attach = if crate::host::transport::attachable(&dir.join(&r.id)) {
            "yes"
        } else {
            "-"
        };
        println!(
            "{:<28} {:<10} {:>13} {:>6} {:>9}  {:<20}  {attach}",
            crate::util::printable(&r.id),
            crate::util::printable(&r.state),
            r.manipulations,
            r.goals_reached,
            human_size(r.size_bytes),
            utc_human(r.last_activity_s)
        );
    }
    println!(
        "{} runs, {} (mamstm runs --prune --older-than 30d, or --max-total 5G)",
        runs.len(),
        human_size(total)
    );
    Ok(())
}
