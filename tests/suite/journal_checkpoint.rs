//! Checkpoints are written off the session's path: an abort during a paper-size checkpoint
//! reaches the safe state while the table is still being written (checked by event order: the
//! write is held on its thread until the session has made the instrument safe), and the run
//! still ends with a complete checkpoint.

use crate::journal_common::*;
use mamstm::config::input::Input;
use mamstm::config::settings::Settings;
use mamstm::instrument::safety::Guarded;
use mamstm::learn::Agent;
use mamstm::session::journal::Journal;
use mamstm::session::record::StepRecord;
use mamstm::session::run::{Observer, Outcome};
use mamstm::session::{Command, Event};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What happened, in order, across the session task and the checkpoint thread.
type Log = Arc<Mutex<Vec<&'static str>>>;

/// The journal, with the moment the session calls `finish` (after `safe_state()` returned) logged.
struct Probe {
    journal: Journal,
    log: Log,
    finish_tx: mpsc::Sender<Instant>,
}

impl Observer for Probe {
    fn step(&mut self, record: &StepRecord, agent: &Agent) -> Result<(), String> {
        self.journal.step(record, agent)
    }
    fn event(&mut self, event: &Event) -> Result<(), String> {
        self.journal.event(event)
    }
    fn finish(&mut self, agents: &[&Agent], outcome: &Outcome) -> Result<(), String> {
        self.log.lock().unwrap().push("safe state reached, finish called");
        let _ = self.finish_tx.send(Instant::now());
        self.journal.finish(agents, outcome)
    }
}

/// The next message, or a failure naming what did not happen.
fn wait<T>(rx: &mpsc::Receiver<T>, what: &str) -> T {
    tokio::task::block_in_place(|| rx.recv_timeout(Duration::from_secs(120))).unwrap_or_else(|_| panic!("{what} did not happen within 120 s"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn abort_during_a_paper_size_checkpoint_reaches_the_safe_state_first() {
    let t = tempfile::tempdir().unwrap();
    let input = Input::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/input.json"))).unwrap();
    assert_eq!(input.states.len() * input.actions.len(), 9360 * 4235, "paper size");
    let mut settings = Settings::default();
    settings.journal.checkpoint_every = 2;
    let Some(mamstm::commands::Command::Run(args)) =
        <mamstm::commands::Cli as clap::Parser>::parse_from(["mamstm", "run", "--headless", "--fast"]).command
    else {
        panic!("run parses")
    };
    let mut cfg = mamstm::commands::run::session_config(&args, &input, &settings, false).unwrap();
    cfg.settings = settings.clone();
    let mut journal = Journal::create(&t.path().join("runs"), &cfg).unwrap();
    let run = journal.dir().path.clone();
    let log: Log = Arc::default();
    // The first background write signals that it started, then waits until the test opens it.
    let (started_tx, started_rx) = mpsc::channel::<()>();
    let (open_tx, open_rx) = mpsc::channel::<()>();
    let (started_tx, open_rx) = (Mutex::new(started_tx), Mutex::new(open_rx));
    let gate_log = log.clone();
    journal.inject_checkpoint_gate(Arc::new(move || {
        gate_log.lock().unwrap().push("checkpoint write started");
        let _ = started_tx.lock().unwrap().send(());
        let _ = open_rx.lock().unwrap().recv();
        gate_log.lock().unwrap().push("checkpoint write released");
    }));
    let (finish_tx, finish_rx) = mpsc::channel();
    let probe = Probe {
        journal,
        log: log.clone(),
        finish_tx,
    };
    let inst = mamstm::session::simulated::sim_instrument(&input, &settings, &cfg.moieties, 1, false);
    let (h, task) = mamstm::session::run::spawn(Guarded::new(inst, settings.safety.clone(), Duration::from_secs(5)), cfg, probe);
    wait(&started_rx, "the first checkpoint");
    let sent = Instant::now();
    h.commander().send(Command::Abort).await.unwrap();
    // Before the fix the write ran inside the session's step: it would never get here.
    let safe_at = wait(&finish_rx, "the safe state");
    log.lock().unwrap().push("test opens the checkpoint write");
    open_tx.send(()).unwrap();
    let outcome = task.await.unwrap();
    assert!(matches!(outcome, Outcome::Aborted), "{outcome:?}");
    assert_eq!(
        *log.lock().unwrap(),
        [
            "checkpoint write started",
            "safe state reached, finish called",
            "test opens the checkpoint write",
            "checkpoint write released"
        ]
    );
    eprintln!(
        "abort → safe state with a paper-size checkpoint in flight: {:.1} ms",
        (safe_at - sent).as_secs_f64() * 1e3
    );
    // The held write and the final one both completed: checkpoint.json covers the last record.
    let recs = records(&run);
    let cp = mamstm::session::journal::checkpoint::read(&mamstm::session::journal::layout::RunDir { path: run.clone() }).unwrap();
    let vertical = cp.table("vertical").expect("a vertical table");
    assert_eq!(vertical.through_n, recs.last().unwrap()["n"].as_u64().unwrap());
    assert!(run.join(vertical.file.as_deref().expect("the paper agent's table")).exists());
    assert_eq!(status_state(&run), "aborted");
}
