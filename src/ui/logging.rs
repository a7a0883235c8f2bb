//! Tracing to a file: the terminal belongs to the UI, so logs never go to stdout/stderr.

use std::path::Path;
use std::sync::Mutex;
use tracing_subscriber::EnvFilter;

/// Sends tracing output (filter from `RUST_LOG`, default `info`) to `path`, appending.
pub fn init_file_log(path: &Path) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
        crate::plain_file::check_private_dir(dir, "runs directory").map_err(anyhow::Error::msg)?;
    }
    // The log sits in the runs directory: never appended to through a link planted there.
    let file = crate::plain_file::member_with(path, std::fs::OpenOptions::new().create(true).append(true))?;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(false)
        // Its own write errors would go to stderr with eprintln!, which panics when stderr is
        // host.log on a full disk: a log line that cannot be written is lost, nothing more.
        .log_internal_errors(false)
        .with_writer(Mutex::new(file))
        .try_init()
        .map_err(|e| anyhow::anyhow!("cannot start the log: {e}"))
}
