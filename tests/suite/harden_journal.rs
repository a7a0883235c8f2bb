//! Hostile run directories (issue 12 items 2, 5, 8): paths read from a run directory stay inside
//! it and nothing outside is deleted; a journal shorter than its checkpoint is refused with the
//! numbers; a headless run on a full disk says what really happens and leaves status.json true.

use crate::journal_common::*;
use mamstm::config::input::Input;
use mamstm::config::settings::Settings;
use mamstm::instrument::safety::Guarded;
use mamstm::session::journal::Journal;
use mamstm::session::journal::lines::Sink;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Three manipulations on the simulator in `dir` (small input); the run directory.
fn short_run(dir: &Path) -> PathBuf {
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

fn checkpoint(run: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(run.join("checkpoint.json")).unwrap()).unwrap()
}

fn set_checkpoint(run: &Path, v: &serde_json::Value) {
    std::fs::write(run.join("checkpoint.json"), serde_json::to_vec_pretty(v).unwrap()).unwrap();
}

// ---------------------------------------------------------------------------------------------
// item 2: paths confined to the run directory

#[test]
fn a_checkpoint_table_outside_the_run_directory_is_neither_loaded_nor_deleted() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    let mut cp = checkpoint(&run);
    let own = run.join(cp["tables"][0]["file"].as_str().unwrap());
    // A valid table outside the run directory: before the fix it was loaded, and deleted as
    // "the previous table" at the next checkpoint.
    let victim = t.path().join("victim.bin");
    std::fs::copy(&own, &victim).unwrap();
    let before = std::fs::read(&victim).unwrap();
    for name in ["../../victim.bin".to_string(), victim.display().to_string()] {
        cp["tables"][0]["file"] = name.clone().into();
        set_checkpoint(&run, &cp);
        let o = resume(t.path(), &run, &["--max-steps", "2"]);
        let e = err(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {e}");
        assert!(
            e.contains("checkpoint.json: tables[0].file") && e.contains("not a plain file name inside the run directory"),
            "{e}"
        );
        assert_eq!(std::fs::read(&victim).unwrap(), before, "{name}: the file outside was touched");
    }
    assert_eq!(records(&run).len(), 3, "the journal was touched");
}

#[test]
fn a_checkpoint_entry_naming_no_file_is_one_clear_error() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    let mut cp = checkpoint(&run);
    let file = cp["tables"][0].as_object_mut().unwrap().remove("file").unwrap();
    set_checkpoint(&run, &cp);
    let o = resume(t.path(), &run, &["--max-steps", "2"]);
    let e = err(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("checkpoint.json: tables[0].file: missing: allowed: q-vertical-<n>.bin"), "{e}");
    // The paper agent's entry with only a statistics file: it would lose what the table held.
    let effects = file.as_str().unwrap().replacen("q-", "e-", 1);
    std::fs::write(run.join(&effects), b"").unwrap();
    cp["tables"][0]["effects"] = effects.into();
    set_checkpoint(&run, &cp);
    let o = resume(t.path(), &run, &["--max-steps", "2"]);
    let e = err(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("the run's agent is \"paper\" but its checkpoint names no table"), "{e}");
    assert_eq!(records(&run).len(), 3, "the journal was touched");
}

#[cfg(unix)]
#[test]
fn a_checkpoint_table_that_is_a_symbolic_link_is_refused() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    let mut cp = checkpoint(&run);
    let own = run.join(cp["tables"][0]["file"].as_str().unwrap());
    let victim = t.path().join("victim.bin");
    std::fs::rename(&own, &victim).unwrap();
    std::os::unix::fs::symlink(&victim, run.join("q-vertical-000000007.bin")).unwrap();
    cp["tables"][0]["file"] = "q-vertical-000000007.bin".into();
    set_checkpoint(&run, &cp);
    let o = resume(t.path(), &run, &["--max-steps", "2"]);
    assert_eq!(o.status.code(), Some(1), "{}", err(&o));
    assert!(err(&o).contains("symbolic link"), "{}", err(&o));
    assert!(victim.exists());
}

#[test]
fn a_run_with_a_mask_file_resumes_from_what_the_run_directory_holds() {
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&input).unwrap()).unwrap();
    let pairs: Vec<serde_json::Value> = v["mask"]["vertical"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| serde_json::json!({"v_mV": p[0], "z_nm": p[1], "moved": 2, "unchanged": 0, "picked_up": 0, "verdict": "moved"}))
        .collect();
    let doc = serde_json::json!({"schema": "mamstm.mask/1", "d_lat_nm": 1.0, "repeats": 2, "moved_fraction": 0.5, "pairs": pairs});
    std::fs::create_dir(t.path().join("masks")).unwrap();
    std::fs::write(t.path().join("masks/m.json"), doc.to_string()).unwrap();
    v["mask"] = "masks/m.json".into();
    std::fs::write(&input, v.to_string()).unwrap();
    let o = mamstm(t.path(), &["run", "--headless", "--fast", "--max-steps", "2", "--runs-dir", "runs"]);
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    let run = only_run(&t.path().join("runs"));
    // The run's input.json holds the mask as the pairs it resolved to.
    let stored: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("input.json")).unwrap()).unwrap();
    assert_eq!(stored["mask"].as_array().map(Vec::len), Some(pairs.len()), "{}", stored["mask"]);
    // The original moves away: the resume needs nothing outside the run directory (before, it
    // looked for runs/<id>/masks/m.json, outside what the run holds).
    std::fs::rename(t.path().join("masks"), t.path().join("elsewhere")).unwrap();
    std::fs::remove_file(&input).unwrap();
    let o = resume(t.path(), &run, &["--max-steps", "1"]);
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    assert_eq!(records(&run).len(), 3);
    // A stored input naming a mask file (a run from before, without its copy input-mask.json)
    // is not followed out of the directory.
    let mut stored = stored;
    stored["mask"] = "masks/m.json".into();
    std::fs::write(run.join("input.json"), stored.to_string()).unwrap();
    let o = resume(t.path(), &run, &["--max-steps", "1"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(err(&o).contains("names a file outside the run directory"), "{}", err(&o));
}

// ---------------------------------------------------------------------------------------------
// item 5: a journal shorter than its checkpoint

fn assert_short_journal_refused(o: &std::process::Output, records: u64, through: u64) {
    let e = err(o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.contains(&format!("journal.jsonl holds {records} records")) && e.contains(&format!("covers records up to {through}")),
        "{e}"
    );
}

#[test]
fn an_emptied_deleted_or_cut_journal_is_refused_with_the_numbers() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    assert_eq!(checkpoint(&run)["tables"][0]["through_n"], 3);
    let journal = run.join("journal.jsonl");
    let full = std::fs::read_to_string(&journal).unwrap();
    // Cut below through_n.
    let two: String = full.lines().take(2).map(|l| format!("{l}\n")).collect();
    std::fs::write(&journal, &two).unwrap();
    assert_short_journal_refused(&resume(t.path(), &run, &["--max-steps", "1"]), 2, 3);
    // Emptied.
    std::fs::write(&journal, "").unwrap();
    assert_short_journal_refused(&resume(t.path(), &run, &["--max-steps", "1"]), 0, 3);
    // Deleted.
    std::fs::remove_file(&journal).unwrap();
    assert_short_journal_refused(&resume(t.path(), &run, &["--max-steps", "1"]), 0, 3);
    // Nothing was appended by the refused resumes; restored, the run goes on.
    std::fs::write(&journal, &full).unwrap();
    let o = resume(t.path(), &run, &["--max-steps", "1"]);
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    assert_consecutive(&records(&run));
    assert_eq!(records(&run).len(), 4);
}

#[test]
fn a_checkpoint_beyond_the_journal_is_refused() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    let mut cp = checkpoint(&run);
    cp["tables"][0]["through_n"] = 999.into();
    set_checkpoint(&run, &cp);
    assert_short_journal_refused(&resume(t.path(), &run, &["--max-steps", "1"]), 3, 999);
    assert_eq!(records(&run).len(), 3);
}

// ---------------------------------------------------------------------------------------------
// item 8: headless on a full disk

/// The session config of `mamstm run <args>` on the small input in `dir`, with `settings`.
fn headless_config(dir: &Path, settings: &Settings, args: &[&str]) -> (Input, mamstm::session::setup::SessionConfig) {
    let input = Input::load(&small_input(dir)).unwrap();
    let argv = [&["mamstm", "run"][..], args].concat();
    let Some(mamstm::commands::Command::Run(args)) = <mamstm::commands::Cli as clap::Parser>::parse_from(argv).command else {
        panic!("run parses")
    };
    let cfg = mamstm::commands::run::session_config(&args, &input, settings, false).unwrap();
    (input, cfg)
}

/// Runs a session on the simulator with `journal` until it ends (at most 60 s); its outcome.
async fn run_journalled(
    input: &Input,
    settings: &Settings,
    cfg: mamstm::session::setup::SessionConfig,
    journal: Journal,
) -> mamstm::session::setup::Outcome {
    run_journalled_events(input, settings, cfg, journal).await.0
}

/// [`run_journalled`], with the session's events as their text (the errors of its end among them).
async fn run_journalled_events(
    input: &Input,
    settings: &Settings,
    cfg: mamstm::session::setup::SessionConfig,
    journal: Journal,
) -> (mamstm::session::setup::Outcome, Vec<String>) {
    let inst = mamstm::session::simulated::sim_instrument(input, settings, &cfg.moieties, 1, false);
    let (mut h, task) = mamstm::session::run::spawn(Guarded::new(inst, settings.safety.clone(), Duration::from_secs(5)), cfg, journal);
    let outcome = tokio::time::timeout(Duration::from_secs(60), task).await.expect("the run ends").unwrap();
    let mut events = Vec::new();
    while let Ok(e) = h.events.try_recv() {
        events.push(e.describe());
    }
    (outcome, events)
}

/// A journal file whose disk is full from the `ok`-th append on.
struct FullAfter {
    file: std::fs::File,
    ok: usize,
}

impl Sink for FullAfter {
    fn append(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        if self.ok == 0 {
            // Portable: raw error 28 is ENOSPC on Unix but "out of paper" on Windows.
            return Err(std::io::Error::new(std::io::ErrorKind::StorageFull, "No space left on device"));
        }
        self.ok -= 1;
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

// Through the session rather than the binary: a full disk cannot be made on demand here; the
// journal's writer is replaced by one that fails like a full disk.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn headless_on_a_full_disk_says_the_record_is_lost_and_status_is_failed() {
    let t = tempfile::tempdir().unwrap();
    let settings = Settings::default();
    let (input, cfg) = headless_config(t.path(), &settings, &["--headless", "--fast"]);
    assert!(!cfg.interactive);
    let mut journal = Journal::create(&t.path().join("runs"), &cfg).unwrap();
    let path = journal.dir().file("journal.jsonl");
    let file = mamstm::session::journal::lines::open_append(&path).unwrap();
    journal.inject_step_sink(Box::new(FullAfter { file, ok: 2 }), 0);
    let run = journal.dir().path.clone();
    let outcome = run_journalled(&input, &settings, cfg, journal).await;
    let text = format!("{outcome:?}");
    assert!(text.contains("No space left") && text.contains("record 3 is lost"), "{text}");
    assert!(text.contains("--resume") && !text.contains("written after Resume"), "{text}");
    assert_eq!(status_state(&run), "failed");
    assert_eq!(records(&run).len(), 2);
    // The table was not checkpointed with the lost record's learning in it.
    let cp: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("checkpoint.json")).unwrap_or_default()).unwrap_or_default();
    assert!(
        cp["tables"]
            .as_array()
            .is_none_or(|t| t.iter().all(|x| x["through_n"].as_u64() <= Some(2))),
        "{cp}"
    );
}

/// A disk that takes `delay` for every fsync'd append, noting when each one ran.
struct SlowDisk {
    file: std::fs::File,
    delay: Duration,
    windows: std::sync::Arc<std::sync::Mutex<Vec<(std::time::Instant, std::time::Instant)>>>,
}

impl Sink for SlowDisk {
    fn append(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        let t0 = std::time::Instant::now();
        std::thread::sleep(self.delay);
        self.file.write_all(bytes)?;
        self.file.sync_data()?;
        self.windows.lock().unwrap().push((t0, std::time::Instant::now()));
        Ok(())
    }
    fn size(&mut self) -> std::io::Result<u64> {
        Ok(self.file.metadata()?.len())
    }
    fn truncate(&mut self, len: u64) -> std::io::Result<()> {
        self.file.set_len(len)
    }
}

// Issue 28 §20: on a runtime of one worker, a journal record that takes 250 ms to sync must not
// stop the other tasks (the control endpoint, the front-end's feed): a ticker beside the session
// ticks through every slow write. Before, the fsync ran on the worker and the ticker stood still.
#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn a_slow_journal_write_leaves_the_runtime_to_the_other_tasks() {
    let t = tempfile::tempdir().unwrap();
    let settings = Settings::default();
    let (input, cfg) = headless_config(t.path(), &settings, &["--headless", "--fast", "--max-steps", "3"]);
    let mut journal = Journal::create(&t.path().join("runs"), &cfg).unwrap();
    let file = mamstm::session::journal::lines::open_append(&journal.dir().file("journal.jsonl")).unwrap();
    let windows = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let delay = Duration::from_millis(250);
    journal.inject_step_sink(
        Box::new(SlowDisk {
            file,
            delay,
            windows: windows.clone(),
        }),
        0,
    );
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let ticker = {
        let done = done.clone();
        tokio::spawn(async move {
            let mut ticks = Vec::new();
            while !done.load(std::sync::atomic::Ordering::Relaxed) {
                tokio::time::sleep(Duration::from_millis(10)).await;
                ticks.push(std::time::Instant::now());
            }
            ticks
        })
    };
    let outcome = run_journalled(&input, &settings, cfg, journal).await;
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    let ticks = ticker.await.unwrap();
    let windows = windows.lock().unwrap().clone();
    assert_eq!(windows.len(), 3, "{outcome:?}: three records, each through the slow disk");
    for (i, (a, b)) in windows.iter().enumerate() {
        let inside = ticks.iter().filter(|t| *t > a && *t < b).count();
        // 250 ms at 10 ms a tick: ~20 on an idle machine; a held worker gives 0.
        assert!(inside >= 3, "record {}: the ticker ticked {inside} times during its 250 ms write", i + 1);
    }
}

// Issue 28: a checkpoint that could not be written named the run directory, not the file.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_checkpoint_that_cannot_be_written_names_its_file() {
    let t = tempfile::tempdir().unwrap();
    let mut settings = Settings::default();
    settings.journal.checkpoint_every = 2;
    let (input, cfg) = headless_config(t.path(), &settings, &["--headless", "--fast", "--max-steps", "6"]);
    let journal = Journal::create(&t.path().join("runs"), &cfg).unwrap();
    // A directory where checkpoint.json goes: the rename onto it fails.
    let blocker = journal.dir().file("checkpoint.json");
    std::fs::create_dir_all(blocker.join("inside")).unwrap();
    // Where it is said depends on when the writer fails: in the run (it fails), or at its end (an
    // error event; on Windows the rename is retried for 2 s first).
    let (outcome, events) = run_journalled_events(&input, &settings, cfg, journal).await;
    let text = format!("{outcome:?}\n{}", events.join("\n"));
    assert!(text.contains("checkpoint: ") && text.contains(&blocker.display().to_string()), "{text}");
}
