//! `mamstm runs`: lists run directories with their state, manipulations, goals and last activity.

use crate::session::journal::layout::{JOURNAL, RunDir, utc_human};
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
}

/// Seconds since the epoch of a file's modification time.
fn mtime_s(p: &Path) -> f64 {
    std::fs::metadata(p)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The summary of one run directory (None when it is not one).
pub fn summarize(path: &Path) -> Option<RunSummary> {
    let dir = RunDir::open(path).ok()?;
    let st = status::read(&dir).ok().flatten();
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
    })
}

/// Every run under `runs_dir`, oldest first (names start with their UTC time).
pub fn list(runs_dir: &Path) -> std::io::Result<Vec<RunSummary>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(runs_dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    paths.sort();
    Ok(paths.iter().filter_map(|p| summarize(p)).collect())
}

/// Runs `mamstm runs`.
pub fn run(args: &RunsArgs) -> anyhow::Result<()> {
    let dir = match &args.runs_dir {
        Some(d) => d.clone(),
        None => {
            let s = crate::config::files::load_settings(&args.config)?;
            PathBuf::from(s.journal.runs_dir)
        }
    };
    let runs = list(&dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
    if runs.is_empty() {
        println!("no runs in {}", dir.display());
        return Ok(());
    }
    println!(
        "{:<28} {:<10} {:>13} {:>6}  {:<20}  attach",
        "run", "state", "manipulations", "goals", "last activity"
    );
    for r in runs {
        // Attachable = its endpoint answers now (the host process is there and serving).
        let attach = if crate::host::transport::attachable(&dir.join(&r.id)) {
            "yes"
        } else {
            "-"
        };
        println!(
            "{:<28} {:<10} {:>13} {:>6}  {:<20}  {attach}",
            r.id,
            r.state,
            r.manipulations,
            r.goals_reached,
            utc_human(r.last_activity_s)
        );
    }
    Ok(())
}
