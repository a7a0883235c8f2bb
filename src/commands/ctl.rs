//! `mamstm ctl RUN <command>`: one command to a live run for scripts (host/ctl.rs parses it).

use super::files::RunsDir;
use crate::host::ctl::{ACK, Request, final_status, parse, status_line};
use crate::host::locate::{open, resolve};
use clap::Args;
use std::process::ExitCode;

/// `mamstm ctl`.
#[derive(Debug, Clone, Args)]
pub struct CtlArgs {
    /// The run: its directory, its name under runs_dir, or a unique part of the name.
    pub run: String,
    /// pause | resume | abort | mode vertical|lateral | epsilon X | goal add X Y | goal delete | moiety X Y | skip | replan | tip-changed | status
    #[arg(required = true, num_args = 1.., allow_negative_numbers = true)]
    pub command: Vec<String>,
    /// Where runs are.
    #[command(flatten)]
    pub runs: RunsDir,
}

/// Runs `mamstm ctl`.
pub fn run(args: &CtlArgs) -> anyhow::Result<ExitCode> {
    let req = match parse(&args.command) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let dir = resolve(&args.runs.dir()?, &args.run).map_err(anyhow::Error::msg)?;
    if req == Request::Status
        && !crate::host::transport::attachable(&dir)
        && let Some(line) = final_status(&dir)
    {
        // Nothing serves the run any more: its directory still says how it ended.
        println!("{}", crate::util::printable(&line));
        return Ok(ExitCode::SUCCESS);
    }
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(async {
        let remote = open(&dir, req == Request::Status).await.map_err(anyhow::Error::msg)?;
        let run = remote.link.run.clone();
        let command = match req {
            Request::Status => {
                println!("{}", crate::util::printable(&status_line(&run, &remote.handle.snapshots.borrow())));
                return Ok(ExitCode::SUCCESS);
            }
            Request::Command(c) => c,
        };
        let name = command.name();
        match tokio::time::timeout(ACK, remote.handle.commander().send(command)).await {
            Ok(Ok(())) => {
                println!("{name}: accepted by run {run}");
                Ok(ExitCode::SUCCESS)
            }
            Ok(Err(why)) => {
                eprintln!("{name}: refused by run {run}: {why}");
                Ok(ExitCode::FAILURE)
            }
            Err(_) => {
                eprintln!(
                    "{name}: no answer from run {run} within {} s; it may still apply it (`mamstm ctl {run} status`)",
                    ACK.as_secs()
                );
                Ok(ExitCode::FAILURE)
            }
        }
    })
}
