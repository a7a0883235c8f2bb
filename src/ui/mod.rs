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
