//! One run directory read back for the list: its state, counts, size and last activity.

use crate::session::journal::layout::{JOURNAL, RunDir, STATUS};
use crate::session::journal::{lines, status};
use std::path::{Path, PathBuf};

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
    /// Instrument time, its records and the rest (status.json; zero for runs made before).
    pub instrument: crate::instrument::ledger::InstrumentTime,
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
        instrument: st.as_ref().map(|s| s.instrument_total()).unwrap_or_default(),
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
