//! A progress bar on stderr, drawn only when stderr is a terminal.

use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Counts finished units of work and redraws one line.
#[derive(Debug)]
pub struct Progress {
    total: usize,
    done: AtomicUsize,
    start: Instant,
    tty: bool,
    draw: Mutex<()>,
}

/// Width of the bar in characters.
const WIDTH: usize = 30;

impl Progress {
    /// A bar for `total` units; silent when stderr is not a terminal or `quiet` is set.
    pub fn new(total: usize, quiet: bool) -> Self {
        Self {
            total: total.max(1),
            done: AtomicUsize::new(0),
            start: Instant::now(),
            tty: !quiet && std::io::stderr().is_terminal(),
            draw: Mutex::new(()),
        }
    }

    /// One unit is done.
    pub fn tick(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        if !self.tty {
            return;
        }
        let _guard = self.draw.lock().unwrap_or_else(|e| e.into_inner());
        let filled = WIDTH * done.min(self.total) / self.total;
        let bar = format!("{}{}", "#".repeat(filled), "-".repeat(WIDTH - filled));
        let t = self.start.elapsed().as_secs_f64();
        let mut err = std::io::stderr().lock();
        let _ = write!(err, "\rbench [{bar}] {done}/{} {t:.1} s", self.total);
        let _ = err.flush();
    }

    /// Clears the bar (on a terminal) and prints the final line.
    pub fn finish(&self, line: &str) {
        if self.tty {
            eprint!("\r\x1b[K");
        }
        eprintln!("{line}");
    }

    /// Seconds since the bar was made.
    pub fn elapsed_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }
}
