//! A lapped goal list whose goals are all reached without a manipulation (one goal, laps 0) must
//! neither spin nor ignore an abort: headless it ends, interactive it waits for new goals, and an
//! abort ends it at once (issue 30 §1). In-process sessions and the real binary.
#[cfg(unix)] // its process-spawning tests are Unix-only
use crate::spawn_common::{Retry, output_within};

use mamstm::config::input::Input;
use mamstm::config::settings::Settings;
use mamstm::instrument::safety::Guarded;
use mamstm::session::run::{MoietyPlan, Outcome, SessionConfig, spawn};
use mamstm::session::simulated::sim_instrument;
use mamstm::session::{Command, Event, RunStatus, SessionHandle};
use std::time::{Duration, Instant};

#[cfg(unix)]
const BIN: &str = env!("CARGO_BIN_EXE_mamstm");

fn config(goals: Vec<(f64, f64)>, interactive: bool) -> SessionConfig {
    SessionConfig {
        moieties: vec![MoietyPlan {
            position_nm: (0.0, 0.0),
            goals,
        }],
        cyclic: true,
        laps: 0,
        max_steps: Some(3000),
        seed: 7,
        lost_tries: 1,
        interactive,
        ..SessionConfig::new(Input::paper(), Settings::default())
    }
}

fn start(cfg: SessionConfig) -> (SessionHandle, tokio::task::JoinHandle<Outcome>) {
    let inst = sim_instrument(&cfg.input, &cfg.settings, &cfg.moieties, cfg.seed, false);
    let inst = Guarded::new(inst, cfg.settings.safety.clone(), Duration::from_secs(5));
    spawn(inst, cfg, mamstm::session::run::NoObserver)
}

/// Goal-reached events drained from the stream so far.
fn goals_reached(handle: &mut SessionHandle) -> usize {
    std::iter::from_fn(|| handle.events.try_recv().ok())
        .filter(|e| matches!(e, Event::GoalReached { .. }))
        .count()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn headless_one_goal_lapped_ends_after_reaching_it_once() {
    let (mut handle, task) = start(config(vec![(1.5, 0.0)], false));
    let outcome = tokio::time::timeout(Duration::from_secs(60), task)
        .await
        .expect("the session ended")
        .unwrap();
    assert_eq!(outcome, Outcome::Finished);
    let snap = handle.snapshots.borrow().clone();
    assert_eq!(snap.counters.goals_reached, 1, "reached once, not lapped in place");
    assert_eq!(goals_reached(&mut handle), 1);
    assert!(snap.counters.manipulations > 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn interactive_one_goal_lapped_waits_for_goals_and_aborts_at_once() {
    let (mut handle, task) = start(config(vec![(1.5, 0.0)], true));
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let s = handle.snapshots.borrow_and_update().clone();
        if matches!(&s.status, RunStatus::WaitingForUser(w) if w.contains("every goal is reached")) {
            break;
        }
        assert!(!s.status.is_final() && Instant::now() < deadline, "status {:?}", s.status);
        let _ = tokio::time::timeout(Duration::from_secs(1), handle.snapshots.changed()).await;
    }
    let waited = handle.snapshots.borrow().counters;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let later = handle.snapshots.borrow().counters;
    assert_eq!(
        (later.goals_reached, later.manipulations),
        (waited.goals_reached, waited.manipulations),
        "idle while waiting"
    );
    assert_eq!(goals_reached(&mut handle), 1);

    // A new goal takes it on again.
    let c = handle.commander();
    c.send(Command::AddGoal((1.5, 1.5))).await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    while handle.snapshots.borrow().counters.goals_reached < 2 {
        assert!(Instant::now() < deadline, "the added goal was not taken on");
        let _ = tokio::time::timeout(Duration::from_secs(1), handle.snapshots.changed()).await;
    }
    let t = Instant::now();
    c.send(Command::Abort).await.unwrap();
    let outcome = tokio::time::timeout(Duration::from_secs(10), task)
        .await
        .expect("abort ended it")
        .unwrap();
    assert_eq!(outcome, Outcome::Aborted);
    eprintln!("abort to end: {:.3} s", t.elapsed().as_secs_f64());
}

/// Issue 30 §2: every goal edit and a moiety set from the tip are said in the event stream (and
/// so in events.jsonl), with the positions.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn goal_edits_and_moiety_from_tip_are_journalled_events() {
    let mut cfg = config(vec![(1.5, 0.0)], true);
    cfg.cyclic = false;
    let (mut handle, task) = start(cfg);
    let c = handle.commander();
    c.send(Command::Pause).await.unwrap();
    c.send(Command::AddGoal((2.0, 1.0))).await.unwrap();
    c.send(Command::MoveGoal { index: 1, to_nm: (2.5, 1.0) }).await.unwrap();
    c.send(Command::DeleteLastGoal).await.unwrap();
    c.send(Command::GoalFromTip).await.unwrap();
    c.send(Command::MoietyFromTip).await.unwrap();
    c.send(Command::Abort).await.unwrap();
    let _ = tokio::time::timeout(Duration::from_secs(10), task).await.expect("ended");
    let said: Vec<String> = std::iter::from_fn(|| handle.events.try_recv().ok())
        .filter_map(|e| match e {
            Event::Info(i) if i.starts_with("user: ") => Some(i),
            _ => None,
        })
        .collect();
    assert_eq!(said.len(), 5, "{said:?}");
    assert!(said[0].contains("goal 2 added at (2.000, 1.000) nm"), "{said:?}");
    assert!(said[1].contains("goal 2 moved from (2.000, 1.000) to (2.500, 1.000) nm"), "{said:?}");
    assert!(said[2].contains("goal 2 at (2.500, 1.000) nm deleted"), "{said:?}");
    assert!(said[3].contains("added at the tip position"), "{said:?}");
    assert!(
        said[4].contains("moiety 0 set to the tip position") && said[4].contains("was ("),
        "{said:?}"
    );
}

/// The reproduction on the binary: it must end by itself, small, with one goal reached;
/// and a SIGINT once it has started ends it with 130.
#[cfg(unix)]
#[test]
fn binary_one_goal_laps_0_ends_and_sigint_aborts() {
    let dir = tempfile::tempdir().unwrap();
    let root = env!("CARGO_MANIFEST_DIR");
    std::fs::write(dir.path().join("g1.toml"), "goals_nm = [[1.5, 0.0]]\n").unwrap();
    let run = |extra: &[&str]| {
        let mut c = std::process::Command::new(BIN);
        c.current_dir(dir.path())
            .args(["run", "--goals", "g1.toml", "--fast", "--headless", "--laps", "0", "--input"])
            .arg(format!("{root}/input.json"))
            .arg("--config")
            .arg(format!("{root}/config/mamstm.toml"))
            .args(extra)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped());
        c
    };
    let out = output_within(run(&[]), Duration::from_secs(120));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let reached = stdout.lines().filter(|l| l.contains("reached goal")).count();
    assert_eq!(reached, 1, "{stdout}");
    let events = run_file(dir.path(), "events.jsonl");
    assert!(events.len() < 200_000, "events.jsonl is {} bytes", events.len());

    // SIGINT after the first manipulation: 130, promptly.
    let mut child = run(&["--runs-dir", "runs2"]).spawn_retry().unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut lines = std::io::BufRead::lines(std::io::BufReader::new(stdout));
    assert!(lines.next().is_some(), "no output");
    let t = Instant::now();
    // SAFETY: signalling the child this test started.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = child.wait().unwrap();
    eprintln!("SIGINT to exit: {:.3} s", t.elapsed().as_secs_f64());
    assert!(
        status.code() == Some(130) || (status.code() == Some(0) && rest.iter().any(|l| l.contains("reached goal"))),
        "{status:?}\n{}",
        rest.join("\n")
    );
}

/// A file of the one run directory under `dir/runs`.
#[cfg(unix)]
fn run_file(dir: &std::path::Path, name: &str) -> Vec<u8> {
    let run = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .flatten()
        .find(|e| e.path().is_dir())
        .expect("a run directory");
    std::fs::read(run.path().join(name)).unwrap()
}
