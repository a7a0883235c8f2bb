//! `mamstm runs`: list run directories, or prune old ones.

use super::files::RunsDir;
use crate::runs::{PruneRule, parse_age, parse_size};
use clap::Args;

/// `mamstm runs`.
#[derive(Debug, Clone, Args)]
pub struct RunsArgs {
    /// Where runs are.
    #[command(flatten)]
    pub runs: RunsDir,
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

/// Runs `mamstm runs`.
pub fn run(args: &RunsArgs) -> anyhow::Result<()> {
    let rule = args.prune.then_some(PruneRule {
        older_than_s: args.older_than,
        max_total_bytes: args.max_total,
    });
    crate::runs::run(&args.runs.dir()?, rule.as_ref(), args.dry_run)
}
