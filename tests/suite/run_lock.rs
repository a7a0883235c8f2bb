//! One process per run (issue 12.1), through the binary: simultaneous resumes of one run (one
//! wins, the others are refused naming the holder, the journal stays parseable and resumable), a
//! binary copied under another name, and a status.json naming a live process that holds no lock.
use crate::spawn_common::{POLL, Retry, poll_for};

use crate::journal_common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// Three manipulations on the simulator in `dir` (small input); returns the run directory.
fn short_run(dir: &Path) -> PathBuf {
    small_input(dir);
    let o = mamstm(dir, &["run", "--headless", "--fast", "--max-steps", "3", "--runs-dir", "runs"]);
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    only_run(&dir.join("runs"))
}

/// A child process, killed when dropped: a failing assertion leaves no process behind.
struct Proc(Option<Child>);

impl Proc {
    fn child(&mut self) -> &mut Child {
        self.0.as_mut().unwrap()
    }
    fn id(&self) -> u32 {
        self.0.as_ref().unwrap().id()
    }
    fn take(mut self) -> Child {
        self.0.take().unwrap()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A resume that keeps running for a long while (simulated instrument timing in real time).
fn slow_resume(exe: &Path, dir: &Path, run: &Path) -> Proc {
    let child = std::process::Command::new(exe)
        .current_dir(dir)
        .args(["run", "--headless", "--realtime", "--max-steps", "500", "--resume"])
        .arg(run)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn_retry()
        .unwrap();
    Proc(Some(child))
}

/// The pid in the run's holder line, once it names one of `pids`.
fn wait_for_holder(run: &Path, pids: &[u32]) -> u32 {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(h) = mamstm::session::journal::lock::read_holder(run)
            && pids.contains(&h.pid)
        {
            return h.pid;
        }
        assert!(Instant::now() < deadline, "no holder line naming {pids:?} in {}", run.display());
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The state `mamstm runs` lists for the only run.
fn listed_state(dir: &Path) -> String {
    let o = mamstm(dir, &["runs", "--runs-dir", "runs"]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let line = text.lines().nth(1).unwrap_or_else(|| panic!("no run listed: {text}"));
    line.split_whitespace().nth(1).unwrap().to_string()
}

/// Moves the processes of `all` that have ended, with their output, to `ended`.
fn reap_ended(all: &mut Vec<Proc>, ended: &mut Vec<std::process::Output>) {
    let mut i = 0;
    while i < all.len() {
        if all[i].child().try_wait().unwrap().is_some() {
            ended.push(all.remove(i).take().wait_with_output().unwrap());
        } else {
            i += 1;
        }
    }
}

fn kill(mut p: Proc) {
    let c = p.child();
    c.kill().unwrap();
    c.wait().unwrap();
}

#[test]
fn simultaneous_resumes_one_wins_the_others_are_refused() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    let exe = Path::new(env!("CARGO_BIN_EXE_mamstm"));
    let mut all: Vec<Proc> = (0..3).map(|_| slow_resume(exe, t.path(), &run)).collect();
    // Two of the three end quickly, refused; the winner keeps running (all killed on a failure).
    let mut refused = Vec::new();
    let two = poll_for(Duration::from_secs(60), POLL, || {
        reap_ended(&mut all, &mut refused);
        (refused.len() >= 2).then_some(())
    });
    assert!(two.is_some(), "expected two refusals within 60 s, got {}", refused.len());
    let winner = all.pop().unwrap();
    assert_eq!(wait_for_holder(&run, &[winner.id()]), winner.id());
    for o in &refused {
        assert_eq!(o.status.code(), Some(1), "{}", err(o));
        let e = err(o);
        let want = format!("in use by another mamstm process (pid {} on host ", winner.id());
        assert!(e.contains(&want), "refusal does not name the holder: {e}");
        assert_eq!(e.lines().count(), 1, "one line: {e}");
    }
    assert_eq!(listed_state(t.path()), "running");
    // The winner dies as hard as a process can; the lock goes with it.
    kill(winner);
    assert_eq!(listed_state(t.path()), "crashed");
    let recs = records(&run);
    assert_consecutive(&recs);
    let o = mamstm(
        t.path(),
        &["run", "--headless", "--fast", "--max-steps", "1", "--resume", run.to_str().unwrap()],
    );
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    let after = records(&run);
    assert_consecutive(&after);
    assert_eq!(after.len(), recs.len() + 1);
}

#[test]
fn a_binary_under_another_name_is_refused_too() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    let other = t.path().join(format!("stm-helper{}", std::env::consts::EXE_SUFFIX));
    std::fs::copy(env!("CARGO_BIN_EXE_mamstm"), &other).unwrap();
    // Under wine the copy needs the test-scaffolding DLL beside it too (docs/windows.md).
    let stub = Path::new(env!("CARGO_BIN_EXE_mamstm")).with_file_name("bcryptprimitives.dll");
    if cfg!(windows) && stub.exists() {
        std::fs::copy(&stub, t.path().join("bcryptprimitives.dll")).unwrap();
    }
    let holder = slow_resume(&other, t.path(), &run);
    wait_for_holder(&run, &[holder.id()]);
    let o = mamstm(
        t.path(),
        &["run", "--headless", "--fast", "--max-steps", "1", "--resume", run.to_str().unwrap()],
    );
    let before = records(&run).len();
    assert_eq!(o.status.code(), Some(1), "{}", err(&o));
    assert!(err(&o).contains(&format!("(pid {} on host ", holder.id())), "{}", err(&o));
    assert_eq!(listed_state(t.path()), "running");
    kill(holder);
    assert_eq!(listed_state(t.path()), "crashed");
    assert!(records(&run).len() >= before);
    assert_consecutive(&records(&run));
}

#[test]
fn a_live_pid_without_the_lock_is_a_crashed_run() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    // A live mamstm process of another run (a reused pid) is named in status.json.
    let mut live = Proc(Some(
        bin()
            .args(["sim-server", "--port", "0", "--ports", "1"])
            .stdout(Stdio::piped())
            .spawn_retry()
            .unwrap(),
    ));
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(live.child().stdout.take().unwrap()), &mut line).unwrap();
    let p = run.join("status.json");
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    v["state"] = "running".into();
    v["pid"] = live.id().into();
    std::fs::write(&p, v.to_string()).unwrap();
    assert_eq!(listed_state(t.path()), "crashed");
    let o = mamstm(
        t.path(),
        &["run", "--headless", "--fast", "--max-steps", "1", "--resume", run.to_str().unwrap()],
    );
    kill(live);
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    assert_eq!(records(&run).len(), 4);
}
