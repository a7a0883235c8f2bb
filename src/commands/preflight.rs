//! `mamstm preflight`: connect to the configured instrument read-only and report what a session
//! would use (exit 1 with the reasons when it could not start).

use super::files::Common;
use crate::config::settings::InstrumentKind;
use clap::Args;
use std::process::ExitCode;

/// `mamstm preflight`.
#[derive(Debug, Args)]
pub struct PreflightArgs {
    /// Input and config files.
    #[command(flatten)]
    pub common: Common,
    /// One JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// With `instrument.kind = "createc"`: every STMAFM call and answer as JSON lines (an existing
    /// file is refused), so anyone can see that preflight only reads.
    #[arg(long, value_name = "FILE")]
    pub record: Option<std::path::PathBuf>,
}

/// Runs `mamstm preflight`.
pub fn run(args: &PreflightArgs) -> anyhow::Result<ExitCode> {
    let (input, settings) = args.common.load()?;
    if let Some(p) = &args.record {
        if settings.instrument.kind != InstrumentKind::Createc {
            anyhow::bail!("--record: only with instrument.kind = \"createc\" (the sim-server has its own --record)");
        }
        if p.exists() {
            anyhow::bail!("--record {}: the file exists (a transcript is never overwritten)", p.display());
        }
    }
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let report = rt.block_on(crate::preflight::gather(&settings, &input, args.record.as_deref()));
    crate::preflight::print(&report, args.json);
    Ok(if report.problems.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
