//! Finding a run to attach to: by path, directory name or a unique part of it; whether it is
//! attachable (its endpoint answers) and, when not, why in one line.

use super::client::Remote;
use crate::runs::{RunSummary, summarize};
use std::path::{Path, PathBuf};

/// The run directory `run` names: a path, a directory name under `runs_dir`, or a unique part
/// of one (e.g. the short id at its end).
pub fn resolve(runs_dir: &Path, run: &str) -> Result<PathBuf, String> {
    let p = Path::new(run);
    if p.is_dir() && summarize(p).is_some() {
        return Ok(p.to_path_buf());
    }
    let named = runs_dir.join(run);
    if named.is_dir() {
        return Ok(named);
    }
    let all = crate::runs::list(runs_dir).map_err(|e| format!("{}: {e}", runs_dir.display()))?;
    let hits: Vec<&RunSummary> = all.iter().filter(|r| r.id.contains(run)).collect();
    match hits.as_slice() {
        [one] => Ok(runs_dir.join(&one.id)),
        [] => Err(format!("no run {run:?} in {} (see `mamstm runs`)", runs_dir.display())),
        many => Err(format!(
            "{run:?} matches {} runs in {}: {}",
            many.len(),
            runs_dir.display(),
            many.iter().map(|r| r.id.as_str()).collect::<Vec<_>>().join(", ")
        )),
    }
}

pub use super::transport::attachable;

/// Why a run cannot be attached, in one line (its state from the run directory).
pub fn not_attachable(run_dir: &Path, err: &str) -> String {
    // `/` or `..` has no name of its own: say the path instead.
    let id = run_dir
        .file_name()
        .map_or_else(|| run_dir.display().to_string(), |n| n.to_string_lossy().into_owned());
    match summarize(run_dir).map(|s| s.state) {
        Some(s) if s == "crashed" => format!(
            "run {id} crashed (its process is gone, {} manipulations journalled): continue it with `{}`",
            summarize(run_dir).map_or(0, |s| s.manipulations),
            crate::session::journal::layout::resume_command(run_dir)
        ),
        Some(s) if s != "running" && s != "unknown" => {
            format!("run {id} has ended ({s}): nothing runs there to attach to or steer")
        }
        _ => format!("run {id} is not attachable: {err}"),
    }
}

/// Attaches to a run, or says in one line why it cannot be.
pub async fn open(run_dir: &Path, watch: bool) -> Result<Remote, String> {
    if !super::transport::present(run_dir) {
        return Err(not_attachable(run_dir, "it hosts no endpoint (started by an older mamstm?)"));
    }
    // A connection refused (or a pipe not found) means no process serves the run: say what the
    // run directory tells; a refusal after connecting (another user, another version) is the host's.
    let silent = || {
        format!(
            "{}: no greeting (or first snapshot) from the run's host within {} s (it is overloaded or out of descriptors?)",
            run_dir.display(),
            GREETING.as_secs()
        )
    };
    let conn = tokio::time::timeout(GREETING, super::transport::connect(run_dir))
        .await
        .map_err(|_| silent())?
        .map_err(|e| not_attachable(run_dir, &e.to_string()))?;
    // A host that accepts nothing (at its descriptor limit) leaves a connection in the
    // kernel's queue unanswered: never wait for it for ever.
    tokio::time::timeout(
        GREETING,
        super::client::attach_conn(conn, watch, Some(&super::transport::run_id(run_dir))),
    )
    .await
    .map_err(|_| silent())?
    .map_err(|e| {
        // The host died as it was reached (kill -9 leaves its socket a moment: the kernel still
        // queues a connection, then the greeting meets a broken pipe): say what the run is.
        // A host that greeted as another run (a socket linked in from elsewhere) is refused for
        // that, whatever this run's state.
        let other_run = e.contains(super::client::ANOTHER_RUN);
        if other_run || crate::session::journal::lock::is_held(run_dir) {
            format!("{}: {e}", run_dir.display())
        } else {
            not_attachable(run_dir, &e)
        }
    })
}

/// How long a client waits to be connected and greeted.
pub const GREETING: std::time::Duration = std::time::Duration::from_secs(10);

/// The runs whose endpoints answer, oldest first.
pub fn live(runs_dir: &Path) -> Vec<RunSummary> {
    let all = crate::runs::list(runs_dir).unwrap_or_default();
    all.into_iter().filter(|r| attachable(&runs_dir.join(&r.id))).collect()
}
