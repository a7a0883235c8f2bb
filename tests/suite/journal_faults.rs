//! Journal faults: an unwritable run directory, a disk that fills mid-run, torn and malformed
//! journal lines, resume with a changed space, resume after a clean end or an abort.
#[cfg(unix)]
use crate::spawn_common::Retry;

use crate::journal_common::*;
use mamstm::config::input::Input;
use mamstm::config::settings::Settings;
use mamstm::instrument::safety::Guarded;
use mamstm::session::journal::Journal;
use mamstm::session::journal::lines::Sink;
use mamstm::session::{Command, Event, RunStatus};
use std::io::Write;
use std::path::Path;
use std::time::Duration;

/// Three manipulations on the simulator in `dir` (small input), returns the run directory.
fn short_run(dir: &Path) -> std::path::PathBuf {
    small_input(dir);
    let o = mamstm(dir, &["run", "--headless", "--fast", "--max-steps", "3", "--runs-dir", "runs"]);
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    only_run(&dir.join("runs"))
}

fn resume(dir: &Path, run: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["run", "--headless", "--fast", "--resume", run.to_str().unwrap()];
    args.extend_from_slice(extra);
    mamstm(dir, &args)
}

#[test]
fn unwritable_run_directory_is_an_error_before_the_instrument() {
    let t = tempfile::tempdir().unwrap();
    small_input(t.path());
    std::fs::write(t.path().join("plain-file"), b"").unwrap();
    // Nothing listens on port 9: reaching the instrument would fail with another message.
    let cfg = config(
        t.path(),
        "[instrument]\nkind = \"nanonis\"\n[instrument.nanonis]\nport = 9\ncontrol_port = 10\n",
    );
    std::fs::write(t.path().join("goals.toml"), "goals_nm = [[1.0, 0.0]]\n").unwrap();
    let o = mamstm(
        t.path(),
        &[
            "run",
            "--headless",
            "--fast",
            "--config",
            cfg.to_str().unwrap(),
            "--goals",
            "goals.toml",
            "--runs-dir",
            "plain-file/runs",
        ],
    );
    let e = err(&o);
    assert_eq!(o.status.code(), Some(1));
    assert!(e.contains("run directory") && e.contains("not writable"), "{e}");
    assert!(!e.contains("connect"), "the instrument was touched: {e}");
}

// Unix only: there is no /dev/full on Windows.
#[cfg(unix)]
#[test]
fn dev_full_is_a_clear_storage_full_error() {
    // A device is no journal file (LineLog::open refuses it): the sink is opened by hand.
    let full = Path::new("/dev/full");
    assert!(mamstm::session::journal::lines::LineLog::open(full).is_err(), "a device as a journal");
    let f = std::fs::OpenOptions::new().append(true).open(full).unwrap();
    let mut log = mamstm::session::journal::lines::LineLog::with_sink(full, Box::new(f), 0);
    let e = log.append("{\"schema\":1}").unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::StorageFull, "{e}");
}

/// The system's "disk full": ENOSPC (28) on Unix, ERROR_DISK_FULL (112) on Windows.
fn disk_full() -> std::io::Error {
    std::io::Error::from_raw_os_error(if cfg!(windows) { 112 } else { 28 })
}

/// A journal file whose disk fills once: the failing append writes half its bytes first.
struct FillsOnce {
    file: std::fs::File,
    ok_left: usize,
    failed: bool,
}

impl Sink for FillsOnce {
    fn append(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        if self.ok_left == 0 && !self.failed {
            self.failed = true;
            self.file.write_all(&bytes[..bytes.len() / 2])?;
            return Err(disk_full());
        }
        self.ok_left = self.ok_left.saturating_sub(1);
        self.file.write_all(bytes)?;
        self.file.sync_data()
    }
    fn size(&mut self) -> std::io::Result<u64> {
        Ok(self.file.metadata()?.len())
    }
    fn truncate(&mut self, len: u64) -> std::io::Result<()> {
        self.file.set_len(len)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn disk_full_mid_run_pauses_safely_and_keeps_every_record() {
    let t = tempfile::tempdir().unwrap();
    let input = Input::load(&small_input(t.path())).unwrap();
    let settings = Settings::default();
    let Some(mamstm::commands::Command::Run(args)) =
        <mamstm::commands::Cli as clap::Parser>::parse_from(["mamstm", "run", "--headless", "--fast"]).command
    else {
        panic!("run parses")
    };
    let mut cfg = mamstm::commands::run::session_config(&args, &input, &settings, false).unwrap();
    // A user who can free space and resume (the TUI); headless runs stop instead (see below).
    cfg.interactive = true;
    let mut journal = Journal::create(&t.path().join("runs"), &cfg).unwrap();
    let path = journal.dir().file("journal.jsonl");
    let file = mamstm::session::journal::lines::open_append(&path).unwrap();
    journal.inject_step_sink(
        Box::new(FillsOnce {
            file,
            ok_left: 3,
            failed: false,
        }),
        0,
    );
    let run = journal.dir().path.clone();
    let inst = mamstm::session::simulated::sim_instrument(&input, &settings, &cfg.moieties, 1, false);
    let (mut h, task) = mamstm::session::run::spawn(Guarded::new(inst, settings.safety.clone(), Duration::from_secs(5)), cfg, journal);
    let commander = h.commander();
    let err_event = loop {
        match tokio::time::timeout(Duration::from_secs(20), h.events.recv()).await.unwrap().unwrap() {
            Event::Error(e) => break e,
            _ => continue,
        }
    };
    assert!(
        err_event.contains(&disk_full().to_string()) && err_event.contains("paused in the safe state"),
        "{err_event}"
    );
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert!(
        matches!(h.snapshots.borrow().status, RunStatus::WaitingForUser(_)),
        "{:?}",
        h.snapshots.borrow().status
    );
    // While paused: the three records are intact and the half-written fourth was cut.
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.ends_with('\n'));
    assert_eq!(records(&run).len(), 3);
    assert_consecutive(&records(&run));
    // Space freed: resume; the kept record is written before the next one.
    commander.send(Command::Resume).await.unwrap();
    tokio::time::timeout(Duration::from_secs(30), async {
        while records(&run).len() < 6 {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await
    .expect("no progress in 30 s after Resume");
    commander.send(Command::Abort).await.unwrap();
    task.await.unwrap();
    let recs = records(&run);
    assert!(recs.len() >= 6);
    assert_consecutive(&recs);
    assert_eq!(status_state(&run), "aborted");
}

#[test]
fn changed_space_is_refused_naming_the_change() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    let p = t.path().join("input.json");
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    v["state_space"]["phi_step_deg"] = 20.0.into();
    v["mask"]["vertical"].as_array_mut().unwrap().pop();
    std::fs::write(&p, v.to_string()).unwrap();
    let o = resume(t.path(), &run, &["--max-steps", "1"]);
    let e = err(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains("refusing to resume") && e.contains("state_space.phi_step_deg: 10.0 → 20.0"),
        "{e}"
    );
    assert!(e.contains("mask.vertical: 35 → 34 entries"), "{e}");
    assert_eq!(records(&run).len(), 3, "the journal was touched");
}

// Unix only: the abort is a SIGTERM sent with kill(1) (Windows' equivalents: tests/windows_exe.rs).
#[cfg(unix)]
#[test]
fn resume_after_step_limit_finish_and_abort_continues_counting() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    assert_eq!(status_state(&run), "step_limit");
    let o = resume(t.path(), &run, &["--laps", "2"]);
    assert!(err(&o).contains("--laps cannot be combined with --resume"), "{}", err(&o));
    let o = resume(t.path(), &run, &["--max-steps", "2"]);
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    assert_eq!(records(&run).len(), 5);
    // Abort by SIGTERM mid-run, then resume again.
    let mut child = bin()
        .current_dir(t.path())
        .args(["run", "--headless", "--fast", "--resume", run.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .spawn_retry()
        .unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while records(&run).len() < 8 {
        if std::time::Instant::now() > deadline {
            child.kill().unwrap();
            panic!("no progress in 30 s");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert_eq!(child.wait().unwrap().code(), Some(130));
    assert_eq!(status_state(&run), "aborted");
    let n = records(&run).len();
    let o = resume(t.path(), &run, &["--max-steps", "1"]);
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    let recs = records(&run);
    assert_eq!(recs.len(), n + 1);
    assert_consecutive(&recs);
    let listed = String::from_utf8_lossy(&mamstm(t.path(), &["runs", "--runs-dir", "runs"]).stdout).into_owned();
    assert!(listed.contains("step_limit") && listed.contains(&format!(" {} ", n + 1)), "{listed}");
}

#[test]
fn resume_after_all_goals_reached_finishes_at_once() {
    let t = tempfile::tempdir().unwrap();
    small_input(t.path());
    // One goal within reach of the start.
    std::fs::write(t.path().join("goals.toml"), "goals_nm = [[0.8, 0.0]]\n").unwrap();
    let o = mamstm(t.path(), &["run", "--headless", "--fast", "--goals", "goals.toml", "--runs-dir", "runs"]);
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
    let run = only_run(&t.path().join("runs"));
    assert_eq!(status_state(&run), "finished");
    let n = records(&run).len();
    let o = resume(t.path(), &run, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
    assert_eq!(records(&run).len(), n);
    assert_eq!(status_state(&run), "finished");
    assert!(err(&o).contains("1 goals reached"), "{}", err(&o));
}

#[test]
fn torn_last_line_is_reported_and_dropped() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    let mut f = std::fs::OpenOptions::new().append(true).open(run.join("journal.jsonl")).unwrap();
    f.write_all(br#"{"schema":1,"n":4,"time_s":17"#).unwrap();
    let o = resume(t.path(), &run, &["--max-steps", "1"]);
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    assert!(err(&o).contains("dropped a torn last line"), "{}", err(&o));
    let recs = records(&run);
    assert_eq!(recs.len(), 4);
    assert_consecutive(&recs);
}

#[test]
fn malformed_line_is_an_error_naming_it() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    let p = run.join("journal.jsonl");
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[1] = "{\"schema\":1,\"n\":2,\"oops\"";
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    let o = resume(t.path(), &run, &["--max-steps", "1"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(err(&o).contains("journal.jsonl line 2"), "{}", err(&o));
}

#[test]
fn unreachable_instrument_marks_the_run_failed() {
    let t = tempfile::tempdir().unwrap();
    small_input(t.path());
    let cfg = config(
        t.path(),
        "[instrument]\nkind = \"nanonis\"\ntimeout_ms = 500\n[instrument.nanonis]\nport = 9\ncontrol_port = 10\n",
    );
    std::fs::write(t.path().join("goals.toml"), "goals_nm = [[1.0, 0.0]]\n").unwrap();
    let o = mamstm(
        t.path(),
        &[
            "run",
            "--headless",
            "--fast",
            "--goals",
            "goals.toml",
            "--config",
            cfg.to_str().unwrap(),
            "--runs-dir",
            "runs",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(err(&o).contains("cannot connect"), "{}", err(&o));
    let run = only_run(&t.path().join("runs"));
    assert_eq!(status_state(&run), "failed");
    assert!(std::fs::read_to_string(run.join("events.jsonl")).unwrap().contains("cannot connect"));
}

#[test]
fn resume_drops_unreferenced_tables_and_applies_a_late_mode_switch() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    // As if a kill came between writing a table and pointing checkpoint.json at it.
    std::fs::write(run.join("q-vertical-000000099.bin"), b"stale").unwrap();
    let o = resume(t.path(), &run, &["--max-steps", "1"]);
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    assert!(!run.join("q-vertical-000000099.bin").exists());
    assert!(run.join("q-vertical-000000004.bin").exists());
    // A switch to lateral after the last record applies to the next manipulation.
    let mut f = std::fs::OpenOptions::new().append(true).open(run.join("events.jsonl")).unwrap();
    writeln!(
        f,
        r#"{{"schema":1,"time_s":1.0,"after_n":4,"kind":"mode_switched","mode":"lateral","text":"mode: lateral"}}"#
    )
    .unwrap();
    let d = mamstm::session::journal::layout::RunDir::open(&run).unwrap();
    let input = Input::load(&run.join("input.json")).unwrap();
    let plan = mamstm::session::journal::plan::read(&d).unwrap();
    let st = mamstm::session::resume::load(&d, &input, &plan).unwrap();
    assert_eq!(st.mode, mamstm::config::input::Mode::Lateral);
    assert_eq!((st.manipulations, st.replayed, st.mismatches), (4, 0, 0));
}
