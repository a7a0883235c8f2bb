//! Where is the molecule on a real microscope (issue 30 §2)? A goals file without a start is
//! located in the controller's current frame: one adsorbate there is taken, several or none wait
//! for the user (or stop a headless run with the list); the demonstration square is refused on a
//! real instrument before a run directory exists. In process against an in-process sim-server,
//! and through the binary against a `mamstm sim-server` process.
use crate::sim_server_common;
use crate::spawn_common::Retry;

use mamstm::config::input::Input;
use mamstm::config::settings::Settings;
use mamstm::instrument::nanonis::dialect::Dialect;
use mamstm::instrument::nanonis::driver::NanonisInstrument;
use mamstm::instrument::nanonis::server::{SimServer, sim_with};
use mamstm::instrument::safety::Guarded;
use mamstm::session::run::{Locate, MoietyPlan, NoObserver, Outcome, SessionConfig, spawn};
use mamstm::session::{Command, Event, RunStatus, SessionHandle};
use std::path::Path;
use std::process::{Command as Process, Stdio};
use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_mamstm");

/// A session over Nanonis on a sim-server with molecules at `at`, goals `goals`, the start only
/// assumed (at the origin).
async fn start(at: &[(f64, f64)], goals: &[(f64, f64)], interactive: bool) -> (SimServer, SessionHandle, tokio::task::JoinHandle<Outcome>) {
    let server = SimServer::start("127.0.0.1".parse().unwrap(), &[0, 0], sim_with(5, at), Dialect::default(), None)
        .await
        .unwrap();
    let n = server.nanonis_settings();
    let timeout = Duration::from_secs(5);
    let inst = NanonisInstrument::connect(&n, timeout).await.unwrap();
    let settings = Settings::default();
    let cfg = SessionConfig {
        moieties: vec![MoietyPlan {
            position_nm: (0.0, 0.0),
            goals: goals.to_vec(),
        }],
        max_steps: Some(300),
        seed: 5,
        interactive,
        locate: Locate::InFrame,
        ..SessionConfig::new(Input::paper(), settings.clone())
    };
    let (handle, task) = spawn(Guarded::new(inst, settings.safety.clone(), timeout), cfg, NoObserver);
    (server, handle, task)
}

/// Waits (at most 20 s) for a snapshot that satisfies `ok`.
async fn until(h: &mut SessionHandle, ok: impl Fn(&mamstm::session::Snapshot) -> bool) -> std::sync::Arc<mamstm::session::Snapshot> {
    tokio::time::timeout(Duration::from_secs(20), async {
        loop {
            let s = h.snapshots.borrow_and_update().clone();
            if ok(&s) {
                return s;
            }
            h.snapshots.changed().await.unwrap();
        }
    })
    .await
    .unwrap_or_else(|_| panic!("timed out; last status {:?}", h.snapshots.borrow().status))
}

/// Every event until one matches `ok` (at most 20 s).
async fn event_until(h: &mut SessionHandle, ok: impl Fn(&Event) -> bool) -> Vec<Event> {
    let mut seen = vec![];
    let found = tokio::time::timeout(Duration::from_secs(20), async {
        while let Some(e) = h.events.recv().await {
            let hit = ok(&e);
            seen.push(e);
            if hit {
                return;
            }
        }
    })
    .await;
    assert!(found.is_ok(), "no such event in {seen:?}");
    seen
}

fn near(p: (f64, f64), q: (f64, f64)) -> bool {
    (p.0 - q.0).hypot(p.1 - q.1) < 0.3
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_one_adsorbate_in_the_frame_is_taken_and_said() {
    let at = (1.6, -1.2);
    let (_srv, mut h, task) = start(&[at], &[(1.6, 1.0)], false).await;
    let events = event_until(&mut h, |e| matches!(e, Event::Info(m) if m.contains("located at"))).await;
    let Some(Event::Info(msg)) = events.last() else { unreachable!() };
    assert!(msg.contains("moiety 0") && msg.contains("controller's frame"), "{msg}");
    let s = until(&mut h, |s| s.counters.manipulations >= 1).await;
    // The trail starts at the molecule, not at the assumed origin.
    let first = s.moieties[0].path.first().copied().unwrap();
    assert!(near(first, at), "trail starts at {first:?}, molecule at {at:?}");
    h.commander().send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn several_adsorbates_wait_for_the_users_pick() {
    let (a, b) = ((-1.5, 1.2), (1.5, -1.0));
    let (_srv, mut h, task) = start(&[a, b], &[(1.5, 1.0)], true).await;
    let s = until(&mut h, |s| matches!(s.status, RunStatus::WaitingForUser(_))).await;
    let RunStatus::WaitingForUser(why) = &s.status else { unreachable!() };
    assert!(why.contains("2 adsorbates") && why.contains("pick the moiety"), "{why}");
    // Both are on the map for the pick.
    assert!(
        s.adsorbates.iter().any(|p| near(*p, a)) && s.adsorbates.iter().any(|p| near(*p, b)),
        "{:?}",
        s.adsorbates
    );
    assert_eq!(s.counters.manipulations, 0);
    // Going on without a pick is refused: the position is not known.
    let err = h.commander().send(Command::Resume).await.unwrap_err();
    assert!(err.contains("not located"), "{err}");
    h.commander().send(Command::AddMoiety((b.0 + 0.2, b.1 - 0.1))).await.unwrap();
    let s = until(&mut h, |s| s.counters.manipulations >= 1).await;
    let first = s.moieties[0].path.first().copied().unwrap();
    assert!(near(first, b), "the picked molecule {b:?}, trail from {first:?}");
    assert_eq!(s.moieties.len(), 1, "the pick places the moiety, it adds none");
    assert!(!s.adsorbates.iter().any(|p| near(*p, b)), "the picked one is no longer a bystander");
    h.commander().send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn headless_stops_with_the_list_or_with_none_found() {
    let (_srv, _h, task) = start(&[(-1.5, 1.2), (1.5, -1.0)], &[(1.5, 1.0)], false).await;
    let Outcome::Failed(why) = task.await.unwrap() else {
        panic!("a headless run with two candidates must stop")
    };
    assert!(
        why.contains("(-1.5") && why.contains("(1.5") && why.contains("position_nm"),
        "the list and how to choose: {why}"
    );
    let (_srv, _h, task) = start(&[(30.0, 30.0)], &[(1.5, 1.0)], false).await;
    let Outcome::Failed(why) = task.await.unwrap() else {
        panic!("nothing in the frame must stop")
    };
    assert!(why.contains("no adsorbate found in the controller's frame"), "{why}");
}

fn write_config(dir: &Path, port: u16) -> std::path::PathBuf {
    let p = dir.join("mamstm.toml");
    let text = format!(
        "[instrument]\nkind = \"nanonis\"\n[instrument.nanonis]\nport = {port}\ncontrol_port = {}\n",
        port + 1
    );
    std::fs::write(&p, text).unwrap();
    p
}

fn run(dir: &Path, config: &Path, extra: &[&str]) -> (Option<i32>, String) {
    let out = Process::new(BIN)
        .current_dir(dir)
        .args([
            "run",
            "--headless",
            "--input",
            concat!(env!("CARGO_MANIFEST_DIR"), "/input.json"),
            "--config",
        ])
        .arg(config)
        .arg("--runs-dir")
        .arg(dir.join("runs"))
        .args(extra)
        .stdin(Stdio::null())
        .output_retry()
        .unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.code(), text)
}

#[test]
fn the_binary_refuses_the_demonstration_square_and_locates_a_goals_files_molecule() {
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("record.jsonl");
    let (_srv, port) = sim_server_common::start(BIN, &["--molecule", "1.6,-1.2", "--frame", "0,0,8"], &record, 36100);
    let config = write_config(dir.path(), port);
    let (code, text) = run(dir.path(), &config, &[]);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("demonstration square runs on the simulator only") && text.contains("--goals FILE"),
        "{text}"
    );
    assert!(!dir.path().join("runs").exists(), "a refused start leaves no run directory");
    let goals = dir.path().join("goals.toml");
    std::fs::write(&goals, "goals_nm = [[1.6, 1.0]]\n").unwrap();
    let (code, text) = run(dir.path(), &config, &["--goals", goals.to_str().unwrap(), "--max-steps", "3"]);
    assert_eq!(code, Some(3), "stopped at --max-steps: {text}");
    let run_dir = std::fs::read_dir(dir.path().join("runs")).unwrap().next().unwrap().unwrap().path();
    let events = std::fs::read_to_string(run_dir.join("events.jsonl")).unwrap();
    let located = events.lines().find(|l| l.contains("located at")).unwrap_or_else(|| panic!("{events}"));
    assert!(located.contains("(1.6") && located.contains("-1.2"), "{located}");
}
