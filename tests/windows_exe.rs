//! The cross-built `mamstm.exe` under wine, driven from Linux (issue 13, "Done when"): `check`,
//! `bench --quick`, `run --headless` to all goals, `detect` on a real scan, a headless run against
//! `mamstm.exe sim-server` in another process over loopback, and an interrupt (wine turns SIGINT
//! into a console Ctrl-C) that ends in the safe state with exit 130 and the journal intact.
//!
//! Needs wine and the exe: `.ci/run` builds it and runs these with
//! `MAMSTM_WINDOWS_EXE=… cargo test --release --test windows_exe -- --ignored`; they are ignored
//! in the plain `cargo test --release`, and fail (not skip) when asked for without the exe.
#![cfg(unix)]

#[path = "suite/journal_common/mod.rs"]
mod journal_common;
#[path = "suite/sim_server_common/mod.rs"]
mod sim_server_common;
#[path = "suite/spawn_common/mod.rs"]
mod spawn_common;

use journal_common::{assert_consecutive, records, small_input, status_state};
use sim_server_common::recorded_commands as commands;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The Windows executable named by MAMSTM_WINDOWS_EXE (required when these tests run).
fn exe() -> PathBuf {
    let p = std::env::var_os("MAMSTM_WINDOWS_EXE").expect("MAMSTM_WINDOWS_EXE must name the cross-built mamstm.exe");
    let p = PathBuf::from(p);
    assert!(p.is_file(), "{} is not a file", p.display());
    p
}

/// A Unix path as wine's Windows programs see it: drive Z: is `/`, with backslashes.
fn win(p: &Path) -> String {
    format!("Z:{}", p.display()).replace('/', "\\")
}

/// `wine mamstm.exe args…` in `dir`.
fn wine(dir: &Path) -> Command {
    let mut c = Command::new("wine");
    c.arg(exe()).current_dir(dir).env("WINEDEBUG", "-all");
    c
}

fn run(dir: &Path, args: &[&str]) -> Output {
    wine(dir).args(args).output().unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

#[test]
#[ignore = "needs wine and the cross-built mamstm.exe: .ci/run runs these"]
fn check_bench_detect_and_a_headless_run_under_wine() {
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    let o = run(t.path(), &["check", "--input", &win(&input)]);
    assert_eq!(o.status.code(), Some(0), "check: {}", text(&o.stderr));
    assert!(text(&o.stdout).contains("|A| vertical"), "{}", text(&o.stdout));

    let out = t.path().join("bench out");
    let o = run(t.path(), &["bench", "--quick", "--out", &win(&out)]);
    assert_eq!(o.status.code(), Some(0), "bench: {}{}", text(&o.stdout), text(&o.stderr));
    assert!(std::fs::read_dir(&out).unwrap().count() > 0, "bench wrote nothing into {}", out.display());

    let runs = t.path().join("runs dir");
    let o = run(t.path(), &["run", "--headless", "--fast", "--runs-dir", &win(&runs)]);
    assert_eq!(o.status.code(), Some(0), "run: {}", text(&o.stderr));
    let run_dir = journal_common::only_run(&runs);
    assert_consecutive(&records(&run_dir));
    assert_eq!(status_state(&run_dir), "finished");

    // detect: the same adsorbates as the Linux build finds in the same real scan.
    let scan = repo("tests/data/scans/createc_scan_molecular_30nm_pos.dat");
    let o = run(t.path(), &["detect", "--json", &win(&scan)]);
    assert_eq!(o.status.code(), Some(0), "detect: {}", text(&o.stderr));
    let native = Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .args(["detect", "--json"])
        .arg(&scan)
        .output()
        .unwrap();
    let (w, l): (serde_json::Value, serde_json::Value) = (
        serde_json::from_slice(&o.stdout).unwrap(),
        serde_json::from_slice(&native.stdout).unwrap(),
    );
    assert_same_detections(&w, &l);
}

/// Detections agree in number and position (to 1e-6 nm: libm may differ in the last bits).
fn assert_same_detections(w: &serde_json::Value, l: &serde_json::Value) {
    let list = |v: &serde_json::Value| -> Vec<(f64, f64)> {
        v["detections"]
            .as_array()
            .unwrap_or_else(|| panic!("no detections list: {v}"))
            .iter()
            .map(|a| (a["x_nm"].as_f64().unwrap(), a["y_nm"].as_f64().unwrap()))
            .collect()
    };
    let (a, b) = (list(w), list(l));
    assert!(!b.is_empty(), "the Linux build finds adsorbates in this scan");
    assert_eq!(a.len(), b.len(), "windows {a:?}\nlinux {b:?}");
    for (p, q) in a.iter().zip(&b) {
        assert!((p.0 - q.0).abs() < 1e-6 && (p.1 - q.1).abs() < 1e-6, "{p:?} vs {q:?}");
    }
}

/// `mamstm.exe sim-server` on two free ports in its own wine process, recording commands.
struct Server(Child, u16);

impl Server {
    fn start(dir: &Path, record: &Path) -> Self {
        let port = free_port_pair();
        let child = wine(dir)
            .args(["sim-server", "--port", &port.to_string(), "--ports", "2", "--record", &win(record)])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let deadline = Instant::now() + Duration::from_secs(60);
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(Instant::now() < deadline, "sim-server.exe did not start");
            std::thread::sleep(Duration::from_millis(50));
        }
        Self(child, port)
    }

    fn config(&self, dir: &Path) -> PathBuf {
        let p = dir.join("mamstm.toml");
        let toml = format!(
            "[instrument]\nkind = \"nanonis\"\ntimeout_ms = 5000\n[instrument.nanonis]\nhost = \"127.0.0.1\"\nport = {}\ncontrol_port = {}\nmove_speed_nm_s = 500.0\n",
            self.1,
            self.1 + 1
        );
        std::fs::write(&p, toml).unwrap();
        p
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port_pair() -> u16 {
    for k in 0..200u16 {
        let port = 30000 + ((std::process::id() as u16).wrapping_mul(13) % 20000) + k * 2;
        let free = |p| std::net::TcpListener::bind(("127.0.0.1", p)).is_ok();
        if free(port) && free(port + 1) {
            return port;
        }
    }
    panic!("no free port pair")
}

/// Recorded command names and ZCtrl.OnOffSet values.
#[test]
#[ignore = "needs wine and the cross-built mamstm.exe: .ci/run runs these"]
fn headless_run_against_sim_server_exe_over_loopback() {
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    let record = t.path().join("record.jsonl");
    let server = Server::start(t.path(), &record);
    let cfg = server.config(t.path());
    std::fs::write(t.path().join("goals.toml"), "goals_nm = [[0.8, 0.0]]\n").unwrap();
    let o = run(
        t.path(),
        &[
            "run",
            "--headless",
            "--fast",
            "--input",
            &win(&input),
            "--config",
            &win(&cfg),
            "--goals",
            "goals.toml",
            "--runs-dir",
            "runs",
        ],
    );
    // stdout holds the session's own lines (why it stopped), stderr the run directory.
    assert_eq!(o.status.code(), Some(0), "{}{}", text(&o.stderr), text(&o.stdout));
    let run_dir = journal_common::only_run(&t.path().join("runs"));
    let recs = records(&run_dir);
    assert_consecutive(&recs);
    let pulses = commands(&record).iter().filter(|(n, _)| n == "Bias.Pulse").count();
    assert_eq!(pulses, recs.len(), "one pulse on the server per journalled manipulation");
}

#[test]
#[ignore = "needs wine and the cross-built mamstm.exe: .ci/run runs these"]
fn interrupt_under_wine_ends_in_the_safe_state_with_exit_130() {
    let t = tempfile::tempdir().unwrap();
    let record = t.path().join("record.jsonl");
    let server = Server::start(t.path(), &record);
    let cfg = server.config(t.path());
    std::fs::write(
        t.path().join("square.toml"),
        "goals_nm = [[10.0, 0.0], [10.0, 10.0], [0.0, 10.0], [0.0, 0.0]]\n",
    )
    .unwrap();
    let mut child = wine(t.path())
        .args([
            "run",
            "--headless",
            "--goals",
            "square.toml",
            "--laps",
            "0",
            "--input",
            &win(&repo("input.json")),
            "--config",
            &win(&cfg),
        ])
        .args(["--runs-dir", "runs"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (_, lines) = spawn_common::after_steps(&mut child, 3, "mamstm.exe run");
    // SAFETY: a signal to our own child (wine's process for mamstm.exe).
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "exit {status:?}; after the interrupt:\n{}", rest.join("\n"));
    assert!(rest.iter().any(|l| l.contains("interrupt: aborting")), "{rest:?}");
    let cmds = commands(&record);
    let last_on = cmds.iter().rposition(|(n, on)| n == "ZCtrl.OnOffSet" && *on == Some(1));
    let last_off = cmds.iter().rposition(|(n, on)| n == "ZCtrl.OnOffSet" && *on == Some(0));
    let last_pulse = cmds.iter().rposition(|(n, _)| n == "Bias.Pulse");
    assert!(last_on > last_off && last_on > last_pulse, "feedback not back on at the end");
    let run_dir = journal_common::only_run(&t.path().join("runs"));
    let recs = records(&run_dir);
    assert!(recs.len() >= 3);
    assert_consecutive(&recs);
    assert_eq!(status_state(&run_dir), "aborted");
    drop(server);
}

#[test]
#[ignore = "needs wine and the cross-built mamstm.exe: .ci/run runs these"]
fn createc_without_stmafm_registered_exits_1_with_one_line_under_wine() {
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    let cfg = t.path().join("createc.toml");
    std::fs::write(&cfg, "[instrument]\nkind = \"createc\"\n").unwrap();
    let runs = t.path().join("runs");
    let o = run(
        t.path(),
        &[
            "run",
            "--headless",
            "--fast",
            "--input",
            &win(&input),
            "--config",
            &win(&cfg),
            "--runs-dir",
            &win(&runs),
        ],
    );
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("is not registered on this PC"), "{err}");
    assert_eq!(err.lines().filter(|l| l.starts_with("error:")).count(), 1, "{err}");
    assert!(!runs.exists(), "a run directory was made before the instrument was checked");
}
