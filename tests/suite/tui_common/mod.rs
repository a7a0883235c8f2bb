//! Helpers shared by the TUI tests: rendering an App into a TestBackend and driving the loop.
#![allow(dead_code)]

use mamstm::config::settings::{OnHangup, Settings};
use mamstm::keymap::Bindings;
use mamstm::session::{Command, Snapshot};
use mamstm::ui::theme::Theme;
use mamstm::ui::{App, ExitReason, Input, LoopOptions, fake, run_loop};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::buffer::Buffer;
use ratatui::crossterm::event::{Event, KeyCode, KeyEvent, KeyModifiers};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;

/// An app over the demo snapshot, with colours on regardless of NO_COLOR.
pub fn demo_app() -> App {
    let mut app = App::new(Arc::new(fake::demo_snapshot()), &Settings::default(), Bindings::default());
    app.theme = Theme::new(true);
    app
}

/// Renders one frame.
pub fn render(app: &App, w: u16, h: u16) -> Buffer {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    mamstm::ui::run::draw(&mut t, app).unwrap();
    t.backend().buffer().clone()
}

/// The buffer as text, one line per row, trailing blanks trimmed, elapsed time masked.
pub fn text(buf: &Buffer) -> String {
    let mut out = String::new();
    for y in 0..buf.area.height {
        let row: String = (0..buf.area.width).map(|x| buf[(x, y)].symbol()).collect();
        out.push_str(row.trim_end());
        out.push('\n');
    }
    mask_elapsed(&out)
}

/// Replaces `elapsed hh:mm:ss` with a fixed placeholder (the only wall-clock text).
pub fn mask_elapsed(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find("elapsed ") {
        let (head, tail) = rest.split_at(i + "elapsed ".len());
        out.push_str(head);
        let n = tail.char_indices().take_while(|(_, c)| c.is_ascii_digit() || *c == ':').count();
        out.push_str(if n > 0 { "hh:mm:ss" } else { "" });
        rest = &tail[n..];
    }
    out.push_str(rest);
    out
}

/// A key press.
pub fn key(code: KeyCode) -> KeyEvent {
    KeyEvent::new(code, KeyModifiers::NONE)
}

/// A character key press.
pub fn ch(c: char) -> KeyEvent {
    key(KeyCode::Char(c))
}

/// What a loop run left behind.
pub struct Driven {
    /// The last screen.
    pub screen: String,
    /// The buffer, for style checks.
    pub buffer: Buffer,
    /// Commands the fake session received.
    pub received: Vec<Command>,
    /// Why the loop ended.
    pub reason: ExitReason,
}

/// Runs the real loop over a fake session, feeding `keys` with pauses so the session answers
/// each one before the next; the input ends after the last key (unless the UI quit first).
pub async fn drive(snapshot: Snapshot, size: (u16, u16), keys: Vec<KeyEvent>) -> Driven {
    drive_paced(snapshot, size, keys, Duration::from_millis(40)).await
}

/// [`drive`] with `pause` between keys (a held key repeats faster than the session answers).
pub async fn drive_paced(snapshot: Snapshot, size: (u16, u16), keys: Vec<KeyEvent>, pause: Duration) -> Driven {
    let (mut handle, fake) = fake::spawn(snapshot);
    let mut app = App::new(handle.snapshots.borrow().clone(), &Settings::default(), Bindings::default());
    app.theme = Theme::new(true);
    let mut term = Terminal::new(TestBackend::new(size.0, size.1)).unwrap();
    let (tx, mut rx) = mpsc::channel(16);
    let feeder = tokio::spawn(async move {
        for k in keys {
            if tx.send(Input::Term(Event::Key(k))).await.is_err() {
                return;
            }
            tokio::time::sleep(pause).await;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    });
    let opts = LoopOptions {
        max_fps: 240,
        on_hangup: OnHangup::Continue,
    };
    let reason = run_loop(&mut term, &mut app, &mut rx, &mut handle, opts).await.unwrap();
    feeder.abort();
    let received = fake.received.lock().unwrap().clone();
    let buffer = term.backend().buffer().clone();
    Driven {
        screen: text(&buffer),
        buffer,
        received,
        reason,
    }
}
