//! Detach and attach end to end through the binary on the simulator: a detached run outlives
//! its clients, is paused and resumed from outside, survives a frozen client, reports its own
//! crash, and answers protocol errors without stopping.
#![cfg(unix)]
use crate::spawn_common::Retry;

use crate::attach_common;

use attach_common::{Run, bin, snapshot_status};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// `mamstm attach <id> --json` as a child, its lines on a channel.
struct Attached {
    child: Child,
    lines: mpsc::Receiver<String>,
}

impl Attached {
    /// Attaches to `run`, or (`named` false) to the only live run.
    fn start(run: &Run, named: bool) -> Attached {
        let mut args = vec!["attach", "--json", "--runs-dir", "runs"];
        if named {
            args.insert(1, &run.id);
        }
        let mut child = bin()
            .current_dir(run.dir.path())
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn_retry()
            .unwrap();
        let out = child.stdout.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    return;
                }
            }
        });
        Attached { child, lines }
    }

    /// The next line as JSON, within 15 s.
    fn next(&self) -> Value {
        let l = self.lines.recv_timeout(Duration::from_secs(15)).expect("a line from attach --json");
        serde_json::from_str(&l).unwrap_or_else(|e| panic!("{e}: {l}"))
    }

    fn until(&self, what: &str, want: impl Fn(&Value) -> bool) -> Value {
        let until = Instant::now() + Duration::from_secs(20);
        loop {
            assert!(Instant::now() < until, "no {what} from attach --json");
            let v = self.next();
            if want(&v) {
                return v;
            }
        }
    }
}

impl Drop for Attached {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn ok(out: &std::process::Output, what: &str) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{what}: {:?}\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

#[test]
fn detached_run_outlives_a_killed_client_paused_with_every_record() {
    let run = Run::detach(&["--fast", "--laps", "0"]);
    run.wait_journalled(3, 30);
    let a = Attached::start(&run, true);
    let first = a.next();
    assert!(first["snapshot"]["counters"]["manipulations"].as_u64().is_some(), "{first}");
    assert!(ok(&run.ctl("pause"), "ctl pause").contains("pause: accepted"));
    a.until("the paused event", |v| v["event"] == "paused");
    // kill -9 the client: the run must not notice.
    let mut a = a;
    // SAFETY: signalling our own child.
    unsafe { libc::kill(a.child.id() as i32, libc::SIGKILL) };
    let _ = a.child.wait();
    let n = run.journalled();
    std::thread::sleep(Duration::from_millis(800));
    assert_eq!(run.journalled(), n, "a paused run made manipulations");
    assert!(run.host_alive(), "the host died with its client");

    // Without RUN: the only live run.
    let b = Attached::start(&run, false);
    let snap = b.next();
    assert!(snapshot_status(&snap, "paused"), "{snap}");
    assert_eq!(snap["snapshot"]["counters"]["manipulations"].as_u64(), Some(n), "{snap}");
    // The replay of recent events comes first: the pause is among them.
    b.until("the replayed pause", |v| v["event"] == "paused");
    assert!(ok(&run.ctl("resume"), "ctl resume").contains("resume: accepted"));
    let step = b.until("a step after the resume", |v| v["step"]["n"].as_u64().is_some_and(|k| k > n));
    assert!(step["step"]["n"].as_u64().unwrap() > n);
    assert!(ok(&run.ctl("abort"), "ctl abort").contains("abort: accepted"));
    run.wait_host_gone(15);
    let text = std::fs::read_to_string(run.path().join("journal.jsonl")).unwrap();
    let ns: Vec<u64> = text
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["n"].as_u64().unwrap())
        .collect();
    assert!(ns.len() as u64 > n, "{} records", ns.len());
    assert!(ns.iter().enumerate().all(|(i, &k)| k == i as u64 + 1), "records 1, 2, 3 … kept");
}

#[test]
fn a_client_that_stops_reading_is_dropped_and_the_run_keeps_its_pace() {
    let run = Run::detach(&["--fast", "--laps", "0"]);
    run.wait_journalled(3, 30);
    let rate = |secs: f64| {
        let (a, t) = (run.journalled(), Instant::now());
        std::thread::sleep(Duration::from_secs_f64(secs));
        (run.journalled() - a) as f64 / t.elapsed().as_secs_f64()
    };
    let free = rate(3.0);
    let mut frozen = run.client();
    frozen.hello(true);
    // From here on the client reads nothing.
    let with = rate(3.0);
    let log = run.path().join("host.log");
    let until = Instant::now() + Duration::from_secs(40);
    while !std::fs::read_to_string(&log).unwrap_or_default().contains("dropped") {
        assert!(Instant::now() < until, "the frozen client was never dropped");
        std::thread::sleep(Duration::from_millis(100));
    }
    let after = rate(3.0);
    eprintln!("FIGURES step rate (manipulations/s): {free:.1} alone, {with:.1} with a frozen client attached, {after:.1} after it was dropped");
    assert!(after > 0.0 && with > 0.0, "the run stalled");
    // The dropped client's stream ends (after what was already buffered).
    let mut end = false;
    for _ in 0..100_000 {
        match frozen.next() {
            None => {
                end = true;
                break;
            }
            Some(v) if v.get("dropped").is_some() => {}
            Some(_) => {}
        }
    }
    assert!(end, "the dropped client's connection stayed open");
    // A stdout that cannot be written (a full disk) is an error, not a quiet exit 0 as a reader
    // that went away is.
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
    let o = bin()
        .current_dir(run.dir.path())
        .args(["attach", &run.id, "--json", "--runs-dir", "runs"])
        .stdout(full)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(1) && e.contains("cannot write to stdout"), "{:?}: {e}", o.status);
    assert!(ok(&run.ctl("abort"), "ctl abort").contains("accepted"));
    run.wait_host_gone(15);
    // Issue 28: host.log took a line per manipulation at INFO (2.7 MB a night); they are at debug.
    let log = std::fs::read_to_string(&log).unwrap();
    let n = run.journalled();
    let steps = log.lines().filter(|l| l.contains("manipulation ") && l.contains(": reward ")).count();
    assert!(n > 20 && steps == 0, "{steps} of {n} manipulations logged:\n{log}");
}

#[test]
fn a_killed_host_is_reported_crashed_and_the_resumed_run_is_attachable() {
    let mut run = Run::detach(&["--fast", "--laps", "0"]);
    let n = run.wait_journalled(3, 30);
    // SAFETY: signalling the host this test started.
    unsafe { libc::kill(run.pid, libc::SIGKILL) };
    run.wait_host_gone(10);
    let out = run.mamstm(&["attach", &run.id, "--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("crashed") && err.contains("--resume"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    let runs = ok(&run.mamstm(&["runs"]), "runs");
    assert!(runs.contains("crashed"), "{runs}");
    let out = run.mamstm(&["attach", "--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("no live run"), "{err}");

    let dir = format!("runs/{}", run.id);
    let cfg = attach_common::config();
    let out = bin()
        .current_dir(run.dir.path())
        .args(["run", "--detach", "--fast", "--config", &cfg, "--resume", &dir])
        .output_retry()
        .unwrap();
    let stdout = ok(&out, "run --detach --resume");
    run.pid = stdout
        .split("(pid ")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{stdout}"));
    let status = ok(&run.ctl("status"), "ctl status of the resumed run");
    assert!(status.contains("running") || status.contains("starting"), "{status}");
    let runs = ok(&run.mamstm(&["runs"]), "runs");
    assert!(runs.lines().any(|l| l.contains(&run.id) && l.ends_with("yes")), "{runs}");
    run.wait_journalled(n + 2, 30);
    assert!(ok(&run.ctl("abort"), "ctl abort").contains("accepted"));
    run.wait_host_gone(15);
}

#[test]
fn protocol_errors_get_one_line_answers_and_the_run_goes_on() {
    let run = Run::detach(&["--fast", "--laps", "0"]);
    run.wait_journalled(1, 30);
    let mut c = run.client();
    c.send("this is not json");
    let e = c.next().unwrap();
    assert!(e["error"].as_str().is_some_and(|s| s.contains("expected")), "{e}");
    c.send(r#"{"command":{"id":1,"command":"pause"}}"#);
    let e = c.next().unwrap();
    assert!(e["error"].as_str().is_some_and(|s| s.contains("hello first")), "{e}");
    c.send(r#"{"hello":{"protocol":999}}"#);
    let e = c.next().unwrap();
    let msg = e["error"].as_str().unwrap_or_default();
    assert!(
        msg.contains("protocol 999") && msg.contains("speaks protocol 1") && !msg.contains('\n'),
        "{e}"
    );
    assert!(c.next().is_none(), "a mismatched client is disconnected");

    let mut d = run.client();
    d.hello(false);
    for bad in ["{garbage", "[]", r#"{"command":{"id":2,"command":"jump"}}"#, r#"{"command":{"id":3}}"#] {
        d.send(bad);
        let e = d.next().unwrap();
        assert!(e.get("error").is_some(), "{bad}: {e}");
    }
    d.send(r#"{"command":{"id":5,"command":{"set_epsilon":0.5}}}"#);
    let ack = d.until("the ack", |v| v.get("ack").is_some());
    assert_eq!(ack["ack"]["id"], 5, "{ack}");
    assert!(ack["ack"]["result"].get("Ok").is_some(), "{ack}");
    d.send(r#"{"command":{"id":6,"command":{"set_epsilon":7.0}}}"#);
    let ack = d.until("the refusal", |v| v.get("ack").is_some());
    assert!(ack["ack"]["result"]["Err"].as_str().is_some_and(|s| s.contains("0 … 1")), "{ack}");
    let n = run.journalled();
    let status = ok(&run.ctl("status"), "ctl status");
    assert!(status.contains("running") && status.contains("ε 0.50"), "{status}");
    run.wait_journalled(n + 2, 30);
    let out = run.ctl("epsilon 2");
    assert_eq!(out.status.code(), Some(2), "bad usage");
    assert!(String::from_utf8_lossy(&out.stderr).contains("allowed 0 … 1"));
    assert!(ok(&run.ctl("abort"), "ctl abort").contains("accepted"));
    run.wait_host_gone(15);
    let out = run.ctl("pause");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("has ended (aborted)"), "{err}");
    // Its status is still there to read: how it ended and how to go on.
    let status = ok(&run.ctl("status"), "ctl status of an ended run");
    assert!(
        status.contains("aborted (its process has ended)") && status.contains("--resume"),
        "{status}"
    );
}

#[test]
fn a_detached_run_that_cannot_start_exits_1_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    // Nothing listens on this port: the background run cannot reach its instrument.
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let cfg = dir.path().join("mamstm.toml");
    std::fs::write(&cfg, format!("[instrument]\nkind = \"nanonis\"\n[instrument.nanonis]\nport = {port}\n")).unwrap();
    // A real instrument needs goals (the demonstration square is the simulator's).
    std::fs::write(dir.path().join("goals.toml"), "goals_nm = [[1.0, 0.0]]\n").unwrap();
    let out = bin()
        .current_dir(dir.path())
        .args([
            "run",
            "--detach",
            "--goals",
            "goals.toml",
            "--runs-dir",
            "runs",
            "--input",
            &attach_common::input(),
            "--config",
        ])
        .arg(&cfg)
        .output_retry()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("did not start") && err.contains("cannot connect to Nanonis"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
}

/// A `run --detach` whose parent dies before the host announces itself (killed, or the SSH link
/// dropped right after the command): the host's announcement hit a closed pipe and it aborted
/// the run after 0–1 manipulations (hostile pass, stop 27). The run goes on.
#[test]
fn a_detached_run_goes_on_when_its_parent_dies_before_the_announcement() {
    let t = tempfile::tempdir().unwrap();
    let (input, config) = (attach_common::input(), attach_common::config());
    let mut parent = bin()
        .current_dir(t.path())
        .args([
            "run",
            "--detach",
            "--fast",
            "--max-steps",
            "100000",
            "--input",
            &input,
            "--config",
            &config,
        ])
        .args(["--runs-dir", "runs"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn_retry()
        .unwrap();
    // The moment the host makes its run directory it has not announced yet.
    let until = Instant::now() + Duration::from_secs(60);
    let dir = loop {
        let found = std::fs::read_dir(t.path().join("runs"))
            .ok()
            .and_then(|d| d.flatten().map(|e| e.path()).find(|p| p.is_dir()));
        if let Some(d) = found {
            break d;
        }
        assert!(Instant::now() < until, "no run directory");
        std::thread::sleep(Duration::from_millis(1));
    };
    parent.kill().unwrap();
    parent.wait().unwrap();
    drop(parent.stdout.take()); // the pipe's last reader gone
    let holder = loop {
        if let Some(h) = mamstm::session::journal::lock::read_holder(&dir) {
            break h;
        }
        assert!(Instant::now() < until, "the host never took the lock");
        std::thread::sleep(Duration::from_millis(5));
    };
    let id = dir.file_name().unwrap().to_string_lossy().into_owned();
    let run = Run {
        dir: t,
        id,
        pid: holder.pid as i32,
    };
    run.wait_journalled(10, 60);
    let status = String::from_utf8_lossy(&run.ctl("status").stdout).into_owned();
    assert!(status.contains("running"), "{status}");
    assert_eq!(run.ctl("abort").status.code(), Some(0));
}
