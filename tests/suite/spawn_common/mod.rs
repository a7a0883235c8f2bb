//! Starting a child process from a test, robust to two transient start failures: wine's
//! CreateProcess now and then fails with ERROR_INTERNAL_ERROR (1359) although nothing is wrong
//! with the binary; and on Linux a binary a test has just copied fails with ETXTBSY (26) while
//! another test thread's fork still holds the copy's write descriptor (until its exec closes it).
//! Such a start is retried a few times; every other error, and whatever the started process does,
//! goes to the test unchanged.
#![allow(dead_code)]

use std::io;
use std::process::{Child, Command, ExitStatus, Output};
use std::time::Duration;

/// ERROR_INTERNAL_ERROR, the spurious CreateProcess failure seen under wine.
const TRANSIENT_START: i32 = 1359;
/// ETXTBSY: "Text file busy", a just-copied binary still open for writing in a forked child.
const TEXT_BUSY: i32 = 26;

/// How many times a start is tried before its error goes to the test.
const TRIES: u32 = 5;

/// `output`, `spawn` and `status` that retry a transiently failed process start.
pub trait Retry {
    /// `Command::output`, retrying a transient start failure.
    fn output_retry(&mut self) -> io::Result<Output>;
    /// `Command::spawn`, retrying a transient start failure.
    fn spawn_retry(&mut self) -> io::Result<Child>;
    /// `Command::status`, retrying a transient start failure.
    fn status_retry(&mut self) -> io::Result<ExitStatus>;
}

impl Retry for Command {
    fn output_retry(&mut self) -> io::Result<Output> {
        retry(|| self.output())
    }
    fn spawn_retry(&mut self) -> io::Result<Child> {
        retry(|| self.spawn())
    }
    fn status_retry(&mut self) -> io::Result<ExitStatus> {
        retry(|| self.status())
    }
}

/// Calls `start` until it succeeds, fails for another reason, or `TRIES` are used up.
fn retry<T>(mut start: impl FnMut() -> io::Result<T>) -> io::Result<T> {
    let mut tries = 1;
    loop {
        match start() {
            Err(e) if transient(&e) && tries < TRIES => {
                eprintln!("process start failed transiently ({e}); retrying");
                tries += 1;
                std::thread::sleep(Duration::from_millis(200 * u64::from(tries)));
            }
            other => return other,
        }
    }
}

/// Whether a start failure is one of the two transient ones.
fn transient(e: &io::Error) -> bool {
    let code = e.raw_os_error();
    (cfg!(windows) && code == Some(TRANSIENT_START)) || (cfg!(unix) && code == Some(TEXT_BUSY))
}
