//! The terminal UI (ratatui + crossterm): watch and steer a running session from the keyboard.
//!
//! [`run_tui`] is the entry the CLI calls; [`run::run_loop`] is the loop itself, generic over
//! the backend so tests drive it with `TestBackend`. See docs/tui.md.

pub mod app;
pub mod attach;
pub mod events_log;
pub mod fake;
pub mod headless;
pub mod logging;
pub mod run;
pub mod scan_preview;
pub mod terminal;
pub mod theme;
pub mod view;
pub mod viewport;

pub use app::App;
pub use run::{ExitReason, Input, LoopOptions, run_loop};

use crate::config::settings::Settings;
use crate::session::SessionHandle;
use anyhow::Context;
use ratatui::Terminal;
use ratatui::backend::CrosstermBackend;
use tokio::sync::mpsc;

/// Runs the UI on the real terminal over `handle` until the user quits or the terminal goes;
/// the terminal is restored on every way out. After `ExitReason::Hangup` the session goes on.
pub async fn run_tui(handle: SessionHandle, settings: &Settings) -> anyhow::Result<ExitReason> {
    run_tui_with(handle, settings, None).await
}

/// [`run_tui`] over a session in this process (`link` None) or attached to another's (`q`
/// then detaches, and a hang-up or SIGTERM only ends this UI, never the run).
pub async fn run_tui_with(mut handle: SessionHandle, settings: &Settings, link: Option<crate::host::client::Link>) -> anyhow::Result<ExitReason> {
    let bindings = crate::keymap::Bindings::from_config(&settings.keys)?;
    let mut app = App::new(handle.snapshots.borrow_and_update().clone(), settings, bindings);
    let on_hangup = match link {
        Some(_) => crate::config::settings::OnHangup::Continue,
        None => settings.ui.on_hangup,
    };
    if let Some(l) = &link {
        app.push_log(format!("attached to run {}: q detaches, the run goes on", l.run));
    }
    app.link = link;
    let opts = LoopOptions {
        max_fps: settings.ui.max_fps,
        on_hangup,
    };
    let (tx, mut rx) = mpsc::channel(256);
    let signals = terminal::spawn_signals(tx.clone()).context("installing signal handlers")?;
    let guard = terminal::enter().context("preparing the terminal")?;
    let reader = terminal::InputReader::spawn(tx);
    let mut term = Terminal::new(CrosstermBackend::new(std::io::stdout()))?;
    let result = match term.clear() {
        Ok(()) => run_loop(&mut term, &mut app, &mut rx, &mut handle, opts).await,
        Err(e) => Err(e.into()),
    };
    let result = hangup_if_signalled(result, &mut rx).await;
    if matches!(result, Ok(ExitReason::Hangup)) {
        // Before `term` drops: its Drop writes to the terminal, which must no longer be the dead tty.
        terminal::restore();
        terminal::detach_from_tty();
    }
    drop(term);
    reader.stop();
    signals.abort();
    drop(guard);
    tracing::info!(target: "mamstm::ui", "ui ended: {result:?}");
    result
}

/// How long after the terminal fails (a write or a read) its SIGHUP may still be on its way.
const HANGUP_LAG: std::time::Duration = std::time::Duration::from_secs(2);

/// A terminal that goes away fails a draw or ends the input a moment before its SIGHUP is
/// handled: a failure (or the input's end) followed within [`HANGUP_LAG`] by the hang-up is the
/// hang-up, so `on_hangup` applies to it, not the failure's way out; a termination in that time
/// ends the wait at once as a termination.
async fn hangup_if_signalled(result: anyhow::Result<ExitReason>, rx: &mut mpsc::Receiver<run::Input>) -> anyhow::Result<ExitReason> {
    if !matches!(result, Err(_) | Ok(ExitReason::InputClosed)) {
        return result;
    }
    let signal = async {
        while let Some(input) = rx.recv().await {
            if matches!(input, run::Input::Hangup | run::Input::Terminate) {
                return Some(input);
            }
        }
        None
    };
    match tokio::time::timeout(HANGUP_LAG, signal).await {
        Ok(Some(run::Input::Hangup)) => {
            tracing::warn!(target: "mamstm::ui", "the terminal failed, then hung up: {result:?}");
            Ok(ExitReason::Hangup)
        }
        // A termination (Windows' console closing among them) ends the wait at once.
        Ok(Some(_)) => {
            tracing::warn!(target: "mamstm::ui", "the terminal failed, then a termination: {result:?}");
            Ok(ExitReason::Terminated)
        }
        _ => result,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rt() -> tokio::runtime::Runtime {
        tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap()
    }

    #[test]
    fn a_draw_failure_followed_by_a_hang_up_is_the_hang_up() {
        rt().block_on(async {
            let (tx, mut rx) = mpsc::channel(4);
            tx.send(run::Input::Term(crossterm::event::Event::FocusLost)).await.unwrap();
            tx.send(run::Input::Hangup).await.unwrap();
            let r = hangup_if_signalled(Err(anyhow::anyhow!("drawing the screen: EIO")), &mut rx).await;
            assert_eq!(r.unwrap(), ExitReason::Hangup);
            tx.send(run::Input::Hangup).await.unwrap();
            assert_eq!(
                hangup_if_signalled(Ok(ExitReason::InputClosed), &mut rx).await.unwrap(),
                ExitReason::Hangup
            );
            tx.send(run::Input::Terminate).await.unwrap();
            let r = hangup_if_signalled(Ok(ExitReason::InputClosed), &mut rx).await;
            assert_eq!(r.unwrap(), ExitReason::Terminated);
        });
    }

    #[test]
    fn without_a_hang_up_the_failure_stands() {
        rt().block_on(async {
            let (tx, mut rx) = mpsc::channel(4);
            drop(tx);
            let r = hangup_if_signalled(Err(anyhow::anyhow!("drawing the screen")), &mut rx).await;
            assert!(r.unwrap_err().to_string().contains("drawing"));
            let (_tx, mut rx) = mpsc::channel(4);
            let t = std::time::Instant::now();
            assert_eq!(
                hangup_if_signalled(Ok(ExitReason::InputClosed), &mut rx).await.unwrap(),
                ExitReason::InputClosed
            );
            assert!(t.elapsed() >= HANGUP_LAG, "it waited for a hang-up");
            assert_eq!(hangup_if_signalled(Ok(ExitReason::Quit), &mut rx).await.unwrap(), ExitReason::Quit);
        });
    }
}
