//! `mamstm runs`: lists run directories with their state, manipulations, goals, instrument time,
//! size and last activity (summary.rs reads them); `--prune` removes old ones (prune.rs).

mod prune;
pub mod summary;
pub use prune::{PruneRule, parse_age, parse_size};
pub use summary::{RunSummary, dir_size, human_size, list, recognised_status, summarize};

use crate::session::journal::layout::utc_human;
use std::path::Path;

/// Runs `mamstm runs` on `dir`: the list, or with `prune` the removal it rules (`dry_run`:
/// said, not done).
pub fn run(dir: &Path, prune: Option<&PruneRule>, dry_run: bool) -> anyhow::Result<()> {
    let dir = dir.to_path_buf();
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
    if let Some(rule) = prune {
        return prune::run(&dir, &runs, rule, dry_run);
    }
    if runs.is_empty() {
        println!("no runs in {}", dir.display());
        return Ok(());
    }
    println!(
        "{:<28} {:<10} {:>13} {:>6} {:>10} {:>9}  {:<20}  attach",
        "run", "state", "manipulations", "goals", "instrument", "size", "last activity"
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
            "{:<28} {:<10} {:>13} {:>6} {:>10} {:>9}  {:<20}  {attach}",
            crate::util::printable(&r.id),
            crate::util::printable(&r.state),
            r.manipulations,
            r.goals_reached,
            crate::instrument::ledger::duration(r.instrument.instrument_s),
            human_size(r.size_bytes),
            utc_human(r.last_activity_s)
        );
    }
    println!(
        "{} runs, {} (mamstm runs --prune --older-than 30d, or --max-total 5G)",
        runs.len(),
        human_size(total)
    );
    println!("{}", reports_line(&dir, &runs));
    Ok(())
}

/// Where the reports are: how many runs have one and the newest's page, or how to make one.
fn reports_line(dir: &Path, runs: &[RunSummary]) -> String {
    let page = |r: &RunSummary| dir.join(&r.id).join(crate::report::DEFAULT_OUT).join(crate::report::PAGE);
    let with: Vec<&RunSummary> = runs
        .iter()
        .filter(|r| std::fs::symlink_metadata(page(r)).is_ok_and(|m| m.is_file()))
        .collect();
    match with.iter().max_by(|a, b| a.last_activity_s.total_cmp(&b.last_activity_s)) {
        Some(newest) => format!(
            "reports: {} of {} runs have one (a build writes it; mamstm report RUN_DIR for a run); newest: {}",
            with.len(),
            runs.len(),
            crate::util::printable(&page(newest).display().to_string())
        ),
        None => "reports: none yet (mamstm report RUN_DIR writes RUN_DIR/report/report.html; a build writes its own)".to_string(),
    }
}
