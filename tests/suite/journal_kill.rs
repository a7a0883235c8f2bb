//! kill -9 at random moments of a run against `mamstm sim-server` (a separate process that
//! records every command): after each kill the journal parses, resumes, and holds one record per
//! completed manipulation (the one in flight may be lost).
use crate::spawn_common::{POLL, Retry, poll_for, wait_until};

use crate::sim_server_common;

use crate::journal_common::*;
use mamstm::config::input::Input;
use mamstm::session::journal::layout::RunDir;
use mamstm::session::journal::plan;
use rand::{Rng, SeedableRng};
use std::io::BufRead;
use std::net::TcpListener;
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// Kills, each followed by a resume.
const KILLS: usize = 30;

/// A port p with p + 1 free too (main and control connection).
fn free_ports() -> u16 {
    loop {
        let a = TcpListener::bind("127.0.0.1:0").unwrap();
        let p = a.local_addr().unwrap().port();
        if p < u16::MAX && TcpListener::bind(("127.0.0.1", p + 1)).is_ok() {
            return p;
        }
    }
}

/// Starts the sim-server and waits for its "listening" line.
fn sim_server(port: u16, record: &Path) -> Child {
    let mut c = bin()
        .args(["sim-server", "--port", &port.to_string(), "--ports", "2", "--record"])
        .arg(record)
        .stdout(Stdio::piped())
        .spawn_retry()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(c.stdout.take().unwrap()).read_line(&mut line).unwrap();
    assert!(line.contains("listening"), "sim-server said {line:?}");
    c
}

/// Pulses the server executed so far.
fn pulses(record: &Path) -> usize {
    std::fs::read_to_string(record)
        .unwrap_or_default()
        .lines()
        .filter(|l| l.contains("\"name\":\"Bias.Pulse\""))
        .count()
}

/// Waits until the server has read everything the killed client sent (the record stops growing).
fn settle(record: &Path) {
    let mut last = u64::MAX;
    loop {
        std::thread::sleep(Duration::from_millis(100));
        let n = std::fs::metadata(record).map_or(0, |m| m.len());
        if n == last {
            return;
        }
        last = n;
    }
}

/// Kill delays on Windows are this many times longer: under wine a resumed process takes ~4 times
/// as long to its first manipulation (0.6–1.3 s for a whole one-step resume on this machine).
const SLOWER: u64 = if cfg!(windows) { 4 } else { 1 };

/// Waits until process `pid` holds the run's lock (its holder line names it).
fn wait_for_lock(run: &Path, pid: u32) {
    let deadline = Instant::now() + Duration::from_secs(120);
    while mamstm::session::journal::lock::read_holder(run).is_none_or(|h| h.pid != pid) {
        assert!(Instant::now() < deadline, "process {pid} never took the lock of {}", run.display());
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A sim-server (killed when the rig is dropped, or a panic unwinds), its config and the run being killed and resumed.
struct Rig {
    _server: sim_server_common::Server,
    record: std::path::PathBuf,
    cfg: String,
    run: std::path::PathBuf,
}

impl Rig {
    /// A fresh server and a run started on it with 3 manipulations (not killed).
    fn start(dir: &Path, k: usize) -> Rig {
        let port = free_ports();
        let record = dir.join(format!("server-{k}.jsonl"));
        let server = sim_server_common::Server(sim_server(port, &record));
        std::fs::write(
            dir.join("square.toml"),
            "goals_nm = [[10.0, 0.0], [10.0, 10.0], [0.0, 10.0], [0.0, 0.0]]\n",
        )
        .unwrap();
        let toml = format!(
            "[instrument]\nkind = \"nanonis\"\ntimeout_ms = 2000\n[instrument.nanonis]\nhost = \"127.0.0.1\"\nport = {port}\ncontrol_port = {}\n[journal]\ncheckpoint_every = 7\n",
            port + 1
        );
        let cfg = dir.join(format!("mamstm-{k}.toml"));
        std::fs::write(&cfg, toml).unwrap();
        let cfg = cfg.to_str().unwrap().to_string();
        let runs = format!("runs-{k}");
        let first = mamstm(
            dir,
            &[
                "run",
                "--headless",
                "--fast",
                "--goals",
                "square.toml",
                "--laps",
                "0",
                "--max-steps",
                "3",
                "--config",
                &cfg,
                "--runs-dir",
                &runs,
            ],
        );
        assert_eq!(first.status.code(), Some(3), "{}", err(&first));
        let run = only_run(&dir.join(runs));
        assert_eq!((records(&run).len(), pulses(&record)), (3, 3));
        Rig {
            _server: server,
            record,
            cfg,
            run,
        }
    }

    /// The simulated molecule left the frame (the session waits for the user): nothing more to learn here.
    fn lost(&self) -> bool {
        let text = std::fs::read_to_string(self.run.join("events.jsonl")).unwrap_or_default();
        text.contains("\"kind\":\"moiety_lost\"") || text.contains("\"kind\":\"picked_up\"")
    }

    fn resume(&self, dir: &Path, extra: &[&str]) -> Child {
        bin()
            .current_dir(dir)
            .args(["run", "--headless", "--fast", "--config", &self.cfg, "--resume"])
            .arg(&self.run)
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn_retry()
            .unwrap()
    }
}

#[test]
fn kill_nine_then_resume_loses_at_most_the_manipulation_in_flight() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path();
    small_input(dir);
    let input = Input::load(&dir.join("input.json")).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20240611);
    let (mut lost, mut total_new, mut rigs, mut interrupted) = (0, 0, 1, 0);
    let mut rig = Rig::start(dir, 0);
    let t0 = Instant::now();
    for k in 0..KILLS {
        if rig.lost() {
            // The simulated surface cannot be re-prepared: a fresh server and run go on.
            rig = Rig::start(dir, k + 1);
            rigs += 1;
        }
        let (p0, r0) = (pulses(&rig.record), records(&rig.run).len());
        let mut child = rig.resume(dir, &[]);
        // Timed from the run's first pulse, so that the kill lands mid-run however loaded the
        // machine is (a fixed delay from the start killed many resumes before their first move).
        wait_for_lock(&rig.run, child.id());
        let started = poll_for(Duration::from_secs(120), POLL, || {
            let exited = child.try_wait().unwrap().is_some();
            (exited || pulses(&rig.record) > p0 || rig.lost()).then_some(!exited)
        });
        std::thread::sleep(Duration::from_millis(rng.random_range(0..=400) * SLOWER));
        let running = started == Some(true) && child.try_wait().unwrap().is_none();
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        settle(&rig.record);
        let recs = records(&rig.run);
        assert_consecutive(&recs);
        let (p, r) = (pulses(&rig.record) - p0, recs.len() - r0);
        assert!(r <= p && r + 1 >= p, "kill {k}: {r} new records for {p} pulses");
        lost += p - r;
        total_new += r;
        interrupted += usize::from(running && p >= 1);
        // The journal must rebuild: checkpoint + replay, identical Q values.
        let d = RunDir::open(&rig.run).unwrap();
        let st = mamstm::session::resume::load(&d, &input, &plan::read(&d).unwrap()).unwrap();
        assert_eq!(st.manipulations as usize, recs.len());
        assert_eq!(st.mismatches, 0, "kill {k}: replay disagrees with the journal");
    }
    let runs_dir = rig.run.parent().unwrap().to_str().unwrap().to_string();
    let listed = mamstm(dir, &["runs", "--runs-dir", &runs_dir]);
    let out = String::from_utf8_lossy(&listed.stdout);
    assert!(out.contains("crashed"), "{out}");
    eprintln!(
        "{KILLS} kills on {rigs} runs in {:.1} s ({interrupted} of a run that had pulsed): {total_new} records journalled after kills, {lost} manipulations in flight lost",
        t0.elapsed().as_secs_f64()
    );
    assert!(
        interrupted >= KILLS / 2,
        "the kills should interrupt running manipulations: only {interrupted} of {KILLS} hit a run that had pulsed"
    );
    // A last resume (on a surface still usable) runs to its limit and continues the count.
    if rig.lost() {
        rig = Rig::start(dir, KILLS + 1);
    }
    let before = records(&rig.run).len();
    let mut last = rig.resume(dir, &["--max-steps", "4"]);
    let Some(status) = wait_until(&mut last, Duration::from_secs(60), "the last resume", POLL, || rig.lost()) else {
        last.kill().unwrap();
        last.wait().unwrap();
        panic!("the last resume did not finish: the molecule was lost");
    };
    assert_eq!(status.code(), Some(3));
    let recs = records(&rig.run);
    assert_eq!(recs.len(), before + 4);
    assert_consecutive(&recs);
    assert_eq!(status_state(&rig.run), "step_limit");
}
