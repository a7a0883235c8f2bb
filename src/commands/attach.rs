//! `mamstm attach [RUN]`: take over a live run in the TUI (q detaches, the run goes on), or
//! follow it as JSON lines.

use super::files::RunsDir;
use clap::Args;
use std::process::ExitCode;

/// `mamstm attach`.
#[derive(Debug, Clone, Args)]
pub struct AttachArgs {
    /// The run: its directory, its name under runs_dir, or a unique part of the name
    /// (default: the only live run, or a choice among them).
    pub run: Option<String>,
    /// JSON lines on stdout (the headless schema) instead of the TUI, starting with the snapshot.
    #[arg(long)]
    pub json: bool,
    /// Where runs are, and the config (keys, UI) for the TUI.
    #[command(flatten)]
    pub runs: RunsDir,
}

/// Runs `mamstm attach`.
pub fn run(args: &AttachArgs) -> anyhow::Result<ExitCode> {
    let runs_dir = args.runs.dir()?;
    let settings = crate::config::files::load_settings(&args.runs.config)?;
    crate::ui::attach::run(args.run.as_deref(), args.json, &runs_dir, &settings)
}
