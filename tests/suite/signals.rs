//! SIGINT, SIGTERM and SIGHUP abort a headless run safely: checked from outside, on the command
//! stream a separate `mamstm sim-server` process recorded (the "microscope" outlives the run).
#![cfg(unix)]
use crate::sim_server_common;
use crate::spawn_common::Retry;
use sim_server_common::Server;

use std::io::{BufRead, BufReader};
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
fn commands(record: &Path) -> Vec<(String, Option<u64>)> {
    std::fs::read_to_string(record)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .map(|v| (v["name"].as_str().unwrap_or("").to_string(), v["command"]["on"].as_u64()))
        .collect()
}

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
    let mut lines = BufReader::new(run.stdout.take().unwrap()).lines();
    let mut steps = 0;
    while steps < 3 {
        let Some(Ok(line)) = lines.next() else {
            let out = run.wait_with_output().unwrap();
            panic!("{name}: the run ended early: {}", String::from_utf8_lossy(&out.stderr));
        };
        steps += line.starts_with('#') as usize;
    }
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
