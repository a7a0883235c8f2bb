//! Starting a child process from a test, robust to two transient start failures: wine's
//! CreateProcess now and then fails with ERROR_INTERNAL_ERROR (1359) although nothing is wrong
//! with the binary; and on Linux a binary a test has just copied fails with ETXTBSY (26) while
//! another test thread's fork still holds the copy's write descriptor (until its exec closes it).
//! Such a start is retried a few times; every other error, and whatever the started process does,
//! goes to the test unchanged. Also the one bounded wait for a started process (`wait_within`
//! and its variants): a hang detector that kills the child and fails, never a timing assertion.
#![allow(dead_code)]

use std::io;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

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

/// How often a wait looks at its child: soon enough for any limit, rarely enough to cost nothing.
pub const POLL: Duration = Duration::from_millis(20);

/// Calls `turn` every `every` until it gives a value; `None` once `limit` has passed without one.
pub fn poll_for<T>(limit: Duration, every: Duration, mut turn: impl FnMut() -> Option<T>) -> Option<T> {
    let t0 = Instant::now();
    loop {
        if let Some(v) = turn() {
            return Some(v);
        }
        if t0.elapsed() > limit {
            return None;
        }
        std::thread::sleep(every);
    }
}

/// Waits for `child` to end; past `limit` kills it and fails, naming `what` and the limit.
pub fn wait_within(child: &mut Child, limit: Duration, what: &str) -> ExitStatus {
    wait_until(child, limit, what, POLL, || false).expect("a wait that never stops early")
}

/// `wait_within` that also stops once `stop()` (asked every `every`, after the child) holds:
/// `Some(status)` if the child ended, `None` if `stop` did (the child still running).
pub fn wait_until(child: &mut Child, limit: Duration, what: &str, every: Duration, mut stop: impl FnMut() -> bool) -> Option<ExitStatus> {
    let ended = poll_for(limit, every, || match child.try_wait().unwrap() {
        Some(s) => Some(Some(s)),
        None => stop().then_some(None),
    });
    ended.unwrap_or_else(|| {
        // Killed before failing: a hung child must not outlive the test.
        let _ = child.kill();
        let _ = child.wait();
        panic!("{what}: still running after {limit:?}, killed (it hangs)");
    })
}

/// Runs `cmd` with its stdout and stderr captured, bounded like `wait_within` (named by its command line).
/// Both pipes are drained while it runs: a child that writes more than a pipe holds (64 KiB)
/// would otherwise block on its write and look hung.
pub fn output_within(mut cmd: Command, limit: Duration) -> Output {
    let what = command_line(&cmd);
    let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn_retry().unwrap();
    let drain = |pipe: Option<Box<dyn std::io::Read + Send>>| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_end(&mut bytes);
            }
            bytes
        })
    };
    let out = drain(child.stdout.take().map(|p| Box::new(p) as Box<dyn std::io::Read + Send>));
    let err = drain(child.stderr.take().map(|p| Box::new(p) as Box<dyn std::io::Read + Send>));
    let status = wait_within(&mut child, limit, &what);
    Output {
        status,
        stdout: out.join().unwrap(),
        stderr: err.join().unwrap(),
    }
}

/// `cmd`'s program (file name only) and arguments, to name it in a failure.
fn command_line(cmd: &Command) -> String {
    let program = Path::new(cmd.get_program()).file_name().unwrap_or(cmd.get_program());
    let words: Vec<_> = std::iter::once(program).chain(cmd.get_args()).map(|w| w.to_string_lossy()).collect();
    words.join(" ")
}

/// 1.3 MB of output, more than both pipes hold, is collected while the child runs.
#[cfg(unix)]
#[test]
fn a_child_that_writes_much_is_not_taken_for_hung() {
    let mut cmd = Command::new("sh");
    cmd.args(["-c", "head -c 1000000 /dev/zero; head -c 300000 /dev/zero >&2"]);
    let out = output_within(cmd, Duration::from_secs(60));
    assert!(out.status.success());
    assert_eq!((out.stdout.len(), out.stderr.len()), (1_000_000, 300_000));
}

/// The wait itself: `stop` ends it early; a child past its limit is killed, and the failure
/// names it and the limit.
#[cfg(unix)]
#[test]
fn a_child_past_its_limit_is_killed_and_named() {
    use std::panic::{AssertUnwindSafe, catch_unwind};
    let limit = Duration::from_millis(200);
    let mut cmd = Command::new("sleep");
    cmd.arg("30");
    let failed = catch_unwind(AssertUnwindSafe(|| output_within(cmd, limit))).expect_err("sleep 30 ended within 200 ms");
    let said = failed.downcast_ref::<String>().expect("a formatted message");
    assert!(said.contains("sleep 30") && said.contains("200ms"), "{said}");
    let mut child = Command::new("sleep").arg("30").spawn().unwrap();
    assert_eq!(wait_until(&mut child, limit, "sleep 30", POLL, || true), None);
    let hung = catch_unwind(AssertUnwindSafe(|| wait_within(&mut child, limit, "sleep 30")));
    assert!(hung.is_err(), "sleep 30 ended within 200 ms");
    assert!(child.try_wait().unwrap().is_some(), "the hung child was not killed");
}

/// Reads a headless run's stdout until `n` step lines (they start with `#`), failing with its
/// stderr when the run ends first (`what` names it); returns the lines read and the rest.
pub fn after_steps(child: &mut Child, n: usize, what: &str) -> (Vec<String>, std::io::Lines<std::io::BufReader<std::process::ChildStdout>>) {
    use std::io::{BufRead, Read};
    let mut lines = std::io::BufReader::new(child.stdout.take().expect("stdout piped")).lines();
    let (mut steps, mut seen) = (0, Vec::new());
    while steps < n {
        let Some(Ok(line)) = lines.next() else {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = e.read_to_string(&mut err);
            }
            let _ = child.wait();
            panic!("{what}: the run ended after {steps} of {n} steps: {err}\n{}", seen.join("\n"));
        };
        steps += usize::from(line.starts_with('#'));
        seen.push(line);
    }
    (seen, lines)
}
