//! Helpers of the attach tests: detached runs on the simulator (killed at the end whatever
//! happens), `ctl`, and a raw protocol client over the run's Unix socket.
#![allow(dead_code)]
#![cfg(unix)]
use crate::spawn_common::Retry;

use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// The mamstm binary.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mamstm"))
}

/// The repository's input.json.
pub fn input() -> String {
    format!("{}/input.json", env!("CARGO_MANIFEST_DIR"))
}

/// The repository's config.
pub fn config() -> String {
    format!("{}/config/mamstm.toml", env!("CARGO_MANIFEST_DIR"))
}

/// A detached run; dropping it kills its host if still alive.
pub struct Run {
    /// The temporary directory (working directory of every command).
    pub dir: tempfile::TempDir,
    /// The run's id.
    pub id: String,
    /// The host's pid.
    pub pid: i32,
}

impl Run {
    /// `mamstm run --detach` with extra arguments (config, `--fast` …) in a fresh directory.
    pub fn detach(extra: &[&str]) -> Run {
        let dir = tempfile::tempdir().unwrap();
        Self::detach_in(dir, extra)
    }

    /// The same in a given directory.
    pub fn detach_in(dir: tempfile::TempDir, extra: &[&str]) -> Run {
        let mut args = vec!["run", "--detach", "--input"];
        let inp = input();
        args.push(&inp);
        let has_config = extra.contains(&"--config");
        let cfg = config();
        if !has_config {
            args.extend(["--config", &cfg]);
        }
        args.extend(["--runs-dir", "runs"]);
        args.extend_from_slice(extra);
        Self::started(dir, &args)
    }

    /// `mamstm <args>` (a `run --detach` or `build … --detach`) in `dir`: the run it started.
    pub fn started(dir: tempfile::TempDir, args: &[&str]) -> Run {
        let out = bin().current_dir(dir.path()).args(args).output_retry().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "{} --detach failed: {}\n{stdout}",
            args[0],
            String::from_utf8_lossy(&out.stderr)
        );
        let id = stdout
            .lines()
            .find_map(|l| l.strip_prefix("attach with: mamstm attach "))
            .and_then(|rest| rest.split_whitespace().next())
            .unwrap_or_else(|| panic!("no attach hint in {stdout:?}"))
            .to_string();
        if args.contains(&"--runs-dir") {
            assert!(stdout.contains(" --runs-dir runs"), "the hint says where the run is: {stdout}");
        }
        let pid = stdout
            .split("(pid ")
            .nth(1)
            .and_then(|s| s.split(')').next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("no pid in {stdout:?}"));
        Run { dir, id, pid }
    }

    /// The run directory.
    pub fn path(&self) -> PathBuf {
        self.dir.path().join("runs").join(&self.id)
    }

    /// `mamstm <args>` in the run's working directory, `--runs-dir runs` appended.
    pub fn mamstm(&self, args: &[&str]) -> Output {
        bin()
            .current_dir(self.dir.path())
            .args(args)
            .args(["--runs-dir", "runs"])
            .output_retry()
            .unwrap()
    }

    /// `mamstm ctl <id> <words>`.
    pub fn ctl(&self, words: &str) -> Output {
        let mut args = vec!["ctl", self.id.as_str()];
        args.extend(words.split_whitespace());
        self.mamstm(&args)
    }

    /// Manipulations journalled so far (the last complete record's n).
    pub fn journalled(&self) -> u64 {
        let text = std::fs::read_to_string(self.path().join("journal.jsonl")).unwrap_or_default();
        text.lines()
            .rev()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .find_map(|v| v["n"].as_u64())
            .unwrap_or(0)
    }

    /// Waits until at least `n` manipulations are journalled.
    pub fn wait_journalled(&self, n: u64, secs: u64) -> u64 {
        let until = Instant::now() + Duration::from_secs(secs);
        loop {
            let k = self.journalled();
            if k >= n {
                return k;
            }
            assert!(Instant::now() < until, "only {k} of {n} manipulations after {secs} s");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Whether the host process is still there.
    pub fn host_alive(&self) -> bool {
        // A zombie (exited, not yet reaped by init) counts as gone.
        std::fs::read_to_string(format!("/proc/{}/stat", self.pid)).is_ok_and(|s| !s.contains(") Z "))
    }

    /// Waits for the host to exit.
    pub fn wait_host_gone(&self, secs: u64) {
        let until = Instant::now() + Duration::from_secs(secs);
        while self.host_alive() {
            assert!(Instant::now() < until, "the host {} still runs after {secs} s", self.pid);
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// A raw protocol client.
    pub fn client(&self) -> Client {
        Client::connect(&self.path().join("control.sock"))
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        if self.host_alive() {
            // SAFETY: signalling the host this test started.
            unsafe { libc::kill(self.pid, libc::SIGKILL) };
        }
    }
}

/// A protocol client over the socket, reading with a timeout.
pub struct Client {
    /// The connection.
    pub stream: UnixStream,
    reader: BufReader<UnixStream>,
}

impl Client {
    /// Connects (no greeting yet).
    pub fn connect(path: &Path) -> Client {
        let stream = UnixStream::connect(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        stream.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        let reader = BufReader::new(stream.try_clone().unwrap());
        Client { stream, reader }
    }

    /// Sends one line.
    pub fn send(&mut self, line: &str) {
        self.stream.write_all(line.as_bytes()).unwrap();
        self.stream.write_all(b"\n").unwrap();
    }

    /// The next line as JSON (None at the end of the stream).
    pub fn next(&mut self) -> Option<Value> {
        let mut line = String::new();
        match self.reader.read_line(&mut line) {
            Ok(0) => None,
            Ok(_) => Some(serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line:?}"))),
            Err(e) => panic!("reading from the host: {e}"),
        }
    }

    /// Greets with protocol 1 and returns the host's hello.
    pub fn hello(&mut self, watch: bool) -> Value {
        self.send(&format!("{{\"hello\":{{\"protocol\":1,\"watch\":{watch}}}}}"));
        let h = self.next().expect("a greeting");
        assert!(h.get("hello").is_some(), "{h}");
        h
    }

    /// Reads until a line satisfies `want`; returns it.
    pub fn until(&mut self, what: &str, want: impl Fn(&Value) -> bool) -> Value {
        loop {
            match self.next() {
                Some(v) if want(&v) => return v,
                Some(_) => {}
                None => panic!("the stream ended before {what}"),
            }
        }
    }
}

/// Whether a line is a snapshot with this status.
pub fn snapshot_status(v: &Value, status: &str) -> bool {
    v["snapshot"]["status"].as_str() == Some(status)
}
