//! `mamstm report RUN_DIR [--out DIR]`: the HTML report of a run or a build with its figures.

use clap::Args;
use std::path::PathBuf;

/// `mamstm report`.
#[derive(Debug, Clone, Args)]
pub struct ReportArgs {
    /// The run or build directory (runs/<id>).
    #[arg(value_name = "RUN_DIR")]
    pub run_dir: PathBuf,
    /// Where to write report.html and the figures (default: RUN_DIR/report).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Runs `mamstm report`.
pub fn run(args: &ReportArgs) -> anyhow::Result<()> {
    let w = crate::report::write(&args.run_dir, args.out.as_deref())?;
    println!(
        "report: {} ({} files; open it in a browser, it needs no network)",
        w.page.display(),
        w.files.len()
    );
    Ok(())
}
