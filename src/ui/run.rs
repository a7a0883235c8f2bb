//! The main loop, generic over the ratatui [`Backend`] so tests drive it with a `TestBackend`
//! and synthetic input: waits for input, snapshots, events or acks, and redraws only when
//! something changed, at most `max_fps` times a second.

use crate::config::settings::OnHangup;
use crate::session::{Command, Request, SessionHandle};
use crate::ui::app::App;
use crate::ui::view;
use anyhow::Context;
use ratatui::Terminal;
use ratatui::backend::{Backend, CrosstermBackend, TestBackend};
use ratatui::crossterm::event::Event as TermEvent;
use ratatui::crossterm::{QueueableCommand, terminal};
use std::io::{self, Write};
use std::time::Duration;
use tokio::sync::{mpsc, oneshot};
use tokio::time::{Instant, sleep_until};

/// How long quitting waits for an aborted session to reach the safe state.
const QUIT_WAIT: Duration = Duration::from_secs(15);

/// Input to the loop: terminal events and signals.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// A terminal event (key, resize, …).
    Term(TermEvent),
    /// The terminal hung up (SIGHUP).
    Hangup,
    /// Asked to terminate (SIGTERM, Ctrl-C outside raw mode).
    Terminate,
    /// The terminal can no longer be read.
    Closed,
}

/// Why the UI ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitReason {
    /// The user quit (after the session reached a final state, if it was running).
    Quit,
    /// The terminal hung up; with `on_hangup = "continue"` the session goes on headless.
    Hangup,
    /// Terminated by a signal; Abort was sent.
    Terminated,
    /// The input ended (terminal gone, or a test script ran out).
    InputClosed,
}

/// Loop settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopOptions {
    /// Frame-rate cap.
    pub max_fps: u32,
    /// What a hang-up does to the session.
    pub on_hangup: OnHangup,
}

/// Backends that can bracket a frame in synchronized-update markers (no tearing over SSH).
pub trait SyncUpdate {
    /// Starts a synchronized update.
    fn begin_sync(&mut self) -> io::Result<()> {
        Ok(())
    }
    /// Ends it.
    fn end_sync(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl SyncUpdate for TestBackend {}

impl<W: Write> SyncUpdate for CrosstermBackend<W> {
    fn begin_sync(&mut self) -> io::Result<()> {
        self.queue(terminal::BeginSynchronizedUpdate).map(|_| ())
    }
    fn end_sync(&mut self) -> io::Result<()> {
        self.queue(terminal::EndSynchronizedUpdate)?;
        io::Write::flush(self)
    }
}

/// Draws one frame inside synchronized-update markers.
pub fn draw<B>(terminal: &mut Terminal<B>, app: &App) -> anyhow::Result<()>
where
    B: Backend + SyncUpdate,
    B::Error: Send + Sync + 'static,
{
    terminal.backend_mut().begin_sync()?;
    terminal.draw(|f| view::draw(f, app)).context("drawing the screen")?;
    terminal.backend_mut().end_sync()?;
    Ok(())
}

/// Acknowledgements coming back: command name and result.
type Ack = (&'static str, Result<(), String>);

/// Sends a command without blocking the UI; its acknowledgement comes back on `acks`.
fn send(session: &SessionHandle, app: &mut App, acks: &mpsc::UnboundedSender<Ack>, command: Command) {
    tracing::info!(target: "mamstm::ui", "command: {command:?}");
    let name = command.name();
    let (ack, rx) = oneshot::channel();
    let forward = move |rx: oneshot::Receiver<Result<(), String>>, acks: mpsc::UnboundedSender<Ack>| async move {
        let r = rx.await.unwrap_or_else(|_| Err("the session has ended".into()));
        let _ = acks.send((name, r));
    };
    match session.commands.try_send(Request { command, ack }) {
        Ok(()) => {
            tokio::spawn(forward(rx, acks.clone()));
        }
        Err(mpsc::error::TrySendError::Full(req)) => {
            // Rare back-pressure: queue behind the session without blocking the screen.
            let (tx, acks) = (session.commands.clone(), acks.clone());
            tokio::spawn(async move {
                if tx.send(req).await.is_ok() {
                    forward(rx, acks).await;
                }
            });
        }
        Err(mpsc::error::TrySendError::Closed(_)) => app.message = Some(format!("{name}: the session has ended")),
    }
}

/// The log line when the session's stream closes: for an attached UI, what became of the link.
fn ended_line(app: &App) -> String {
    use crate::host::client::LinkState;
    match app.link.as_ref().map(|l| (l.run.clone(), l.state())) {
        Some((run, LinkState::Lost(why))) => format!("connection to run {run} lost: {why}"),
        Some((run, _)) => format!("run {run} has ended; its host closed the connection"),
        None => "session ended".into(),
    }
}

/// Runs the UI until the user quits, the input ends or a signal arrives.
pub async fn run_loop<B>(
    terminal: &mut Terminal<B>,
    app: &mut App,
    inputs: &mut mpsc::Receiver<Input>,
    session: &mut SessionHandle,
    opts: LoopOptions,
) -> anyhow::Result<ExitReason>
where
    B: Backend + SyncUpdate,
    B::Error: Send + Sync + 'static,
{
    let gap = Duration::from_secs_f64(1.0 / f64::from(opts.max_fps.max(1)));
    let (ack_tx, mut ack_rx) = mpsc::unbounded_channel::<Ack>();
    let (mut snapshots_alive, mut events_alive) = (true, true);
    let mut last_draw: Option<Instant> = None;
    let mut dirty = true;
    let mut quit_by: Option<Instant> = None;
    loop {
        let due = last_draw.map_or_else(Instant::now, |t| t + gap);
        if dirty && Instant::now() >= due {
            draw(terminal, app)?;
            last_draw = Some(Instant::now());
            dirty = false;
        }
        if quit_by.is_some() && (!app.session_running() || !snapshots_alive) {
            return Ok(ExitReason::Quit);
        }
        tokio::select! {
            input = inputs.recv() => {
                let Some(input) = input else { return Ok(ExitReason::InputClosed) };
                match input {
                    Input::Term(TermEvent::Key(k)) => {
                        let out = app.on_key(&k);
                        for c in out.commands {
                            send(session, app, &ack_tx, c);
                        }
                        if out.quit {
                            if !app.abort_sent || !app.session_running() {
                                return Ok(ExitReason::Quit);
                            }
                            quit_by = Some(Instant::now() + QUIT_WAIT);
                        }
                        dirty = true;
                    }
                    Input::Term(TermEvent::Resize(..)) => dirty = true,
                    // Paste (bracketed: docs/tui.md), focus, mouse: not commands.
                    Input::Term(_) => {}
                    Input::Hangup => {
                        tracing::warn!(target: "mamstm::ui", "hang-up: {:?}", opts.on_hangup);
                        if opts.on_hangup == OnHangup::Abort {
                            send(session, app, &ack_tx, Command::Abort);
                        }
                        return Ok(ExitReason::Hangup);
                    }
                    Input::Terminate if app.link.is_some() => {
                        tracing::warn!(target: "mamstm::ui", "terminated: detaching; the run goes on");
                        return Ok(ExitReason::Terminated);
                    }
                    Input::Terminate => {
                        tracing::warn!(target: "mamstm::ui", "terminated: aborting the session");
                        send(session, app, &ack_tx, Command::Abort);
                        return Ok(ExitReason::Terminated);
                    }
                    Input::Closed => return Ok(ExitReason::InputClosed),
                }
            }
            changed = session.snapshots.changed(), if snapshots_alive => {
                match changed {
                    Ok(()) => app.set_snapshot(session.snapshots.borrow_and_update().clone()),
                    // The end is logged after the events already sent (the last goal reached).
                    Err(_) => {
                        snapshots_alive = false;
                        while let Ok(e) = session.events.try_recv() {
                            app.push_event(&e);
                        }
                        app.push_log(ended_line(app));
                    }
                }
                dirty = true;
            }
            event = session.events.recv(), if events_alive => {
                match event {
                    Some(e) => app.push_event(&e),
                    None => events_alive = false,
                }
                dirty = true;
            }
            Some((name, result)) = ack_rx.recv() => {
                if let Err(why) = result {
                    app.message = Some(format!("{name}: {why}"));
                    app.push_log(format!("{name} refused: {why}"));
                    dirty = true;
                }
            }
            _ = sleep_until(due), if dirty => {}
            _ = sleep_until(quit_by.unwrap_or_else(Instant::now)), if quit_by.is_some() => {
                tracing::warn!(target: "mamstm::ui", "quit: the session did not confirm the safe state in time");
                return Ok(ExitReason::Quit);
            }
        }
    }
}
