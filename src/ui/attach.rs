//! `mamstm attach [RUN]`: the TUI of `mamstm run` driving a run hosted by another process, or
//! (`--json`) its stream as the headless JSON lines, starting with the current snapshot.

use crate::host::client::{LinkState, Remote};
use crate::host::locate::{live, open, resolve};
use crate::host::protocol::{HostMsg, encode};
use crate::ui::headless::{Format, print_event, print_step};
use anyhow::{Context, bail};
use std::io::{BufRead, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Picks the run: the one named, the only live one, or one chosen from a list at the terminal.
fn choose(run: Option<&str>, json: bool, runs_dir: &Path) -> anyhow::Result<PathBuf> {
    if let Some(r) = run {
        return resolve(runs_dir, r).map_err(anyhow::Error::msg);
    }
    let live = live(runs_dir);
    match live.as_slice() {
        [] => bail!(
            "no live run in {} to attach to (see `mamstm runs`; start one with `mamstm run --detach`)",
            runs_dir.display()
        ),
        [one] => Ok(runs_dir.join(&one.id)),
        many if !json && std::io::stdin().is_terminal() => {
            for (i, r) in many.iter().enumerate() {
                println!("{:>3}  {}  {} manipulations, {} goals", i + 1, r.id, r.manipulations, r.goals_reached);
            }
            print!("attach to which run (1 … {})? ", many.len());
            std::io::stdout().flush()?;
            let mut line = String::new();
            std::io::stdin().lock().read_line(&mut line)?;
            let k: usize = line.trim().parse().unwrap_or(0);
            let r = many
                .get(k.wrapping_sub(1))
                .with_context(|| format!("{:?}: allowed 1 … {}", line.trim(), many.len()))?;
            Ok(runs_dir.join(&r.id))
        }
        many => bail!(
            "{} live runs; name one: {}",
            many.len(),
            many.iter().map(|r| r.id.as_str()).collect::<Vec<_>>().join(", ")
        ),
    }
}

/// Runs `mamstm attach`: the run `run` names (default: the only live one, or one chosen at the
/// terminal) in the TUI with `settings`' keys, or its stream as JSON lines.
pub fn run(run: Option<&str>, json: bool, runs_dir: &Path, settings: &crate::config::settings::Settings) -> anyhow::Result<ExitCode> {
    let dir = choose(run, json, runs_dir)?;
    if !json && !std::io::stdout().is_terminal() {
        bail!("stdout is not a terminal: the TUI needs one. Use `mamstm attach RUN --json` for JSON lines");
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("tokio runtime")?;
    rt.block_on(async {
        let remote = open(&dir, true).await.map_err(anyhow::Error::msg)?;
        if json {
            return Ok(follow_json(remote).await);
        }
        let log = runs_dir.join("mamstm.log");
        crate::ui::logging::init_file_log(&log).with_context(|| format!("log file {}", log.display()))?;
        let link = remote.link.clone();
        let last = remote.handle.snapshots.clone();
        let reason = crate::ui::run_tui_with(remote.handle, settings, Some(link.clone())).await?;
        tracing::info!(target: "mamstm::ui", "attach ended: {reason:?}, link {:?}", link.state());
        Ok(match link.state() {
            LinkState::Connected => {
                // A paused run does not "go on": it waits for a resume.
                let how = match last.borrow().status {
                    crate::session::RunStatus::Paused => "it stays paused",
                    crate::session::RunStatus::WaitingForUser(_) => "it waits for the user",
                    _ => "it goes on",
                };
                println!("detached from run {}; {how} (`mamstm attach {}` to come back)", link.run, link.run);
                ExitCode::SUCCESS
            }
            LinkState::Ended => ExitCode::SUCCESS,
            LinkState::Lost(why) => {
                eprintln!("error: connection to run {} lost: {why}", link.run);
                ExitCode::FAILURE
            }
        })
    })
}

/// The end of `attach --json` when stdout fails: the reader went away (`attach --json | head`:
/// nothing left to follow for, exit 0), or it cannot be written (a full disk: exit 1, said).
fn output_failed(e: &std::io::Error) -> ExitCode {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        return ExitCode::SUCCESS;
    }
    eprintln!("error: cannot write to stdout: {e}");
    ExitCode::FAILURE
}

/// Prints the run's stream as JSON lines until it ends; exit 0 when the run ended, 1 when the
/// connection was lost. Ctrl-C only stops the printing.
async fn follow_json(mut r: Remote) -> ExitCode {
    let mut out = std::io::stdout().lock();
    let first = r.handle.snapshots.borrow_and_update().clone();
    let _ = out.write_all(encode(&HostMsg::Snapshot(Box::new((*first).clone()))).as_bytes());
    let mut stop = std::pin::pin!(crate::signals::termination());
    let (mut steps_open, mut events_open) = (true, true);
    while steps_open || events_open {
        tokio::select! {
            biased;
            _ = &mut stop => break,
            s = r.steps.recv(), if steps_open => match s {
                Some(s) => if let Err(e) = print_step(&mut out, &s, Format::Json) { return output_failed(&e) },
                None => steps_open = false,
            },
            e = r.handle.events.recv(), if events_open => match e {
                Some(e) => if let Err(e) = print_event(&mut out, &e, Format::Json) { return output_failed(&e) },
                None => events_open = false,
            },
        }
        if let Err(e) = out.flush() {
            return output_failed(&e);
        }
    }
    let _ = out.flush();
    match r.link.state() {
        LinkState::Lost(why) => {
            eprintln!("error: connection to run {} lost: {why}", r.link.run);
            ExitCode::FAILURE
        }
        _ => ExitCode::SUCCESS,
    }
}
