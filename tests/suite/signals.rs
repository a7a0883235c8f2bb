//! SIGINT, SIGTERM and SIGHUP abort a headless run safely: checked from outside, on the command
//! stream a separate `mamstm sim-server` process recorded (the "microscope" outlives the run).
#![cfg(unix)]
use crate::sim_server_common;
use crate::spawn_common::Retry;
use sim_server_common::Server;

use crate::sim_server_common::recorded_commands as commands;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_mamstm");

/// Starts a sim-server on two consecutive free ports; returns it with the first port.
fn server(record: &Path, slot: u16) -> (Server, u16) {
    sim_server_common::start(BIN, &[], record, 20000 + slot * 1700)
}

fn nanonis_config(dir: &Path, port: u16) -> PathBuf {
    let path = dir.join("mamstm.toml");
    let text = format!(
        "[instrument]\nkind = \"nanonis\"\n[instrument.nanonis]\nport = {port}\ncontrol_port = {}\nmove_speed_nm_s = 500.0\n",
        port + 1
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// The recorded commands' names and ZCtrl.OnOffSet values, in order.
fn abort_with(signal: i32, name: &str, slot: u16) {
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("record.jsonl");
    let (_server, port) = server(&record, slot);
    let config = nanonis_config(dir.path(), port);
    std::fs::write(
        dir.path().join("square.toml"),
        "goals_nm = [[10.0, 0.0], [10.0, 10.0], [0.0, 10.0], [0.0, 0.0]]\n",
    )
    .unwrap();
    let root = env!("CARGO_MANIFEST_DIR");
    let mut run = Command::new(BIN)
        .args([
            "run",
            "--headless",
            "--goals",
            "square.toml",
            "--laps",
            "0",
            "--input",
            &format!("{root}/input.json"),
            "--config",
        ])
        .arg(&config)
        .current_dir(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn_retry()
        .unwrap();
    let (_, lines) = crate::spawn_common::after_steps(&mut run, 3, name);
    // SAFETY: sending a signal to our own child process.
    assert_eq!(unsafe { libc::kill(run.id() as i32, signal) }, 0);
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = run.wait().unwrap();
    assert_eq!(
        status.code(),
        Some(130),
        "{name}: exit status {status:?}; output after the signal:\n{}",
        rest.join("\n")
    );
    assert!(rest.iter().any(|l| l.contains(&format!("{name}: aborting"))), "{name}: {rest:?}");
    let cmds = commands(&record);
    let last_off = cmds.iter().rposition(|(n, on)| n == "ZCtrl.OnOffSet" && *on == Some(0));
    let last_on = cmds.iter().rposition(|(n, on)| n == "ZCtrl.OnOffSet" && *on == Some(1));
    assert!(
        last_on > last_off,
        "{name}: feedback is not back on at the end ({} commands recorded)",
        cmds.len()
    );
    let last_pulse = cmds.iter().rposition(|(n, _)| n == "Bias.Pulse");
    assert!(last_on > last_pulse, "{name}: no feedback-on after the last pulse");
}

#[test]
fn sigint_aborts_into_the_safe_state() {
    abort_with(libc::SIGINT, "interrupt", 0);
}

#[test]
fn sigterm_aborts_into_the_safe_state() {
    abort_with(libc::SIGTERM, "SIGTERM", 1);
}

#[test]
fn sighup_aborts_a_headless_run_into_the_safe_state() {
    abort_with(libc::SIGHUP, "SIGHUP", 2);
}

/// Starts `c` with the three signals at their default action, as a shell starts a foreground
/// command: a test run from a background job inherits SIGINT ignored, and a SIGINT sent before
/// mamstm takes it was then discarded (the run went on to its end, exit 0).
fn default_signals(c: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: between fork and exec only async-signal-safe calls: signal(2) is one.
    unsafe {
        c.pre_exec(|| {
            for s in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
                libc::signal(s, libc::SIG_DFL);
            }
            Ok(())
        });
    }
}

/// Issue 28 §18: a signal in the first tens of milliseconds took the default action and left a
/// half-made run directory (only run.lock, or status.json still "running", or none `runs` could
/// list). Now each try either dies before its run directory exists, or makes the whole directory
/// and ends it aborted, exit 130.
#[test]
fn a_signal_during_start_up_never_leaves_a_half_made_run_directory() {
    use std::os::unix::process::ExitStatusExt;
    let t = tempfile::tempdir().unwrap();
    let input = crate::journal_common::small_input(t.path());
    let ring = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/structures/ring.toml");
    let (mut made, mut before) = (0, 0);
    for k in 0..24u64 {
        let runs = format!("runs-{k}");
        let mut c = Command::new(BIN);
        c.current_dir(t.path()).stdout(Stdio::null()).stderr(Stdio::null()).stdin(Stdio::null());
        if k % 3 == 2 {
            c.args(["build", ring]);
        } else {
            c.arg("run");
        }
        c.args(["--headless", "--fast", "--runs-dir", &runs, "--input"]).arg(&input);
        default_signals(&mut c);
        let mut child = c.spawn_retry().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(8 * (k / 3)));
        let signal = [libc::SIGTERM, libc::SIGHUP, libc::SIGINT][k as usize % 3];
        // SAFETY: a signal to the child this test started.
        unsafe { libc::kill(child.id() as i32, signal) };
        let status = child.wait().unwrap();
        let dirs: Vec<PathBuf> = std::fs::read_dir(t.path().join(&runs))
            .map(|d| d.flatten().map(|e| e.path()).filter(|p| p.is_dir()).collect())
            .unwrap_or_default();
        if status.signal().is_some() {
            assert!(dirs.is_empty(), "try {k}: killed by {status}, yet left {dirs:?}");
            before += 1;
            continue;
        }
        assert_eq!(status.code(), Some(130), "try {k} (signal {signal})");
        assert_eq!(dirs.len(), 1, "try {k}: {dirs:?}");
        let st: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dirs[0].join("status.json")).unwrap()).unwrap();
        assert_eq!(st["state"], "aborted", "try {k}: {st}");
        let listed = Command::new(BIN)
            .current_dir(t.path())
            .args(["runs", "--runs-dir", &runs])
            .output()
            .unwrap();
        let listed = String::from_utf8_lossy(&listed.stdout);
        assert!(listed.contains("aborted") && !listed.contains("crashed"), "try {k}: {listed}");
        made += 1;
    }
    eprintln!("24 signals during start-up: {before} before main took them, {made} aborted runs");
    assert!(made > 0, "no try reached its run directory");
}

/// A SIGTERM in the first 3 ms (96 tries) either ends the process before it takes signals or aborts the
/// run: it is never lost. (The early handler was installed before its action was in the table:
/// a signal in between was swallowed, and the run went on to its limit, exit 3 — 1 start in 15
/// at 1 ms.)
#[cfg(unix)]
#[test]
fn a_signal_in_the_first_milliseconds_is_never_lost() {
    use std::os::unix::process::ExitStatusExt;
    let t = tempfile::tempdir().unwrap();
    let input = crate::journal_common::small_input(t.path());
    let mut seen = std::collections::BTreeMap::new();
    for k in 0..96u64 {
        let mut c = Command::new(BIN);
        c.current_dir(t.path()).stdout(Stdio::null()).stderr(Stdio::null()).stdin(Stdio::null());
        c.args(["run", "--headless", "--fast", "--max-steps", "300", "--runs-dir", "runs", "--input"])
            .arg(&input);
        default_signals(&mut c);
        let mut child = c.spawn_retry().unwrap();
        std::thread::sleep(std::time::Duration::from_micros(125 * (k % 24)));
        // SAFETY: a signal to the child this test started.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let status = child.wait().unwrap();
        let how = status
            .signal()
            .map_or_else(|| format!("exit {:?}", status.code()), |s| format!("signal {s}"));
        assert!(
            status.signal() == Some(libc::SIGTERM) || status.code() == Some(130),
            "try {k} ({} µs): {how}: the SIGTERM was lost",
            125 * (k % 24)
        );
        *seen.entry(how).or_insert(0) += 1;
    }
    eprintln!("96 SIGTERMs at 0–2.9 ms: {seen:?}");
}
