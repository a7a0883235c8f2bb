//! `status.json`: what a run is doing, for `mamstm runs`.

use super::layout::{RunDir, STATUS};
use crate::instrument::ledger::InstrumentTime;
use serde::{Deserialize, Serialize};

/// Schema of status files.
pub const STATUS_SCHEMA: u32 = 1;

/// A run's state as last written by its process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// Schema version.
    pub schema: u32,
    /// `running`, `finished`, `stopped_short` (a build with sites left open), `step_limit`, `aborted` or `failed`.
    pub state: String,
    /// Process id of the (last) process that ran it.
    pub pid: u32,
    /// Creation time, Unix s.
    pub started_s: f64,
    /// Last time anything was written, Unix s.
    pub last_activity_s: f64,
    /// Manipulations journalled (the last record's n).
    pub manipulations: u64,
    /// Goals reached.
    pub goals_reached: u64,
    /// Processes that ran it (1 + resumes).
    pub segments: u32,
    /// Why it stopped, when it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    /// Instrument time of the journalled records, all processes (the sum of their
    /// `instrument_s`, `imaging_s`, scans).
    #[serde(default)]
    pub instrument: InstrumentTime,
    /// Instrument time in no record: after each process's last record.
    #[serde(default)]
    pub unrecorded: InstrumentTime,
}

impl Status {
    /// A new running status for this process.
    pub fn running(now: f64) -> Self {
        Self {
            schema: STATUS_SCHEMA,
            state: "running".into(),
            pid: std::process::id(),
            started_s: now,
            last_activity_s: now,
            manipulations: 0,
            goals_reached: 0,
            segments: 1,
            message: None,
            instrument: InstrumentTime::default(),
            unrecorded: InstrumentTime::default(),
        }
    }

    /// All the instrument time of the run: its records and the rest.
    pub fn instrument_total(&self) -> InstrumentTime {
        self.instrument.plus(&self.unrecorded)
    }

    /// The state shown to people: `crashed` when it says running but no process holds the run's
    /// lock (the lock, not the pid, tells whether its process lives: docs/journal.md).
    pub fn effective_state(&self, dir: &RunDir) -> &str {
        if self.state == "running" && !super::lock::is_held(&dir.path) {
            "crashed"
        } else {
            &self.state
        }
    }
}

/// Writes the status atomically; on a full disk (no room for the temporary) it overwrites the
/// existing file in place instead, so that status.json still tells the truth at the end.
pub fn write(dir: &RunDir, s: &Status) -> std::io::Result<()> {
    let json = serde_json::to_vec_pretty(s).map_err(std::io::Error::other)?;
    crate::blocking::off_runtime(|| match crate::util::atomic_write(&dir.file(STATUS), &json) {
        Err(e) if e.kind() == std::io::ErrorKind::StorageFull => overwrite_in_place(&dir.file(STATUS), &json).map_err(|_| e),
        r => r,
    })
}

/// Rewrites a small file within the blocks it already has: the new text, padded with spaces
/// (JSON whitespace) to the old length so that no block must be allocated.
fn overwrite_in_place(path: &std::path::Path, json: &[u8]) -> std::io::Result<()> {
    use std::io::{Seek, Write};
    let mut f = crate::plain_file::member_with(path, std::fs::OpenOptions::new().write(true))?;
    let old = f.metadata()?.len() as usize;
    let mut bytes = json.to_vec();
    bytes.resize(bytes.len().max(old), b' ');
    f.seek(std::io::SeekFrom::Start(0))?;
    f.write_all(&bytes)?;
    f.sync_data()
}

/// Reads the status (None when absent).
pub fn read(dir: &RunDir) -> Result<Option<Status>, String> {
    let p = dir.file(STATUS);
    match crate::util::read_member(&p, crate::util::MAX_TEXT_BYTES) {
        Ok(b) => serde_json::from_slice(&b).map(Some).map_err(|e| format!("{}: {e}", p.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(format!("{}: {e}", p.display())),
    }
}
