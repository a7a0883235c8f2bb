//! `mamstm build` starts through the launcher `mamstm run` uses: `instrument.kind = createc`
//! is opened (or refused) exactly as for `run`, and `--detach` puts a build in the background
//! where `ctl` reaches it and it finishes on its own.
#[cfg(unix)]
use crate::attach_common;
use crate::spawn_common::Retry;

use std::path::{Path, PathBuf};
use std::process::Command;
#[cfg(unix)]
use std::time::{Duration, Instant};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn mamstm(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir)
        .stdin(std::process::Stdio::null())
        .args(args)
        .output_retry()
        .expect("run mamstm")
}

#[test]
fn createc_is_opened_for_a_build_as_for_a_run() {
    let t = tempfile::tempdir().unwrap();
    let cfg = t.path().join("createc.toml");
    std::fs::write(&cfg, "[instrument]\nkind = \"createc\"\n").unwrap();
    let (input, cfg) = (repo("input.json").display().to_string(), cfg.display().to_string());
    let ring = repo("docs/structures/ring.toml").display().to_string();
    let common = ["--headless", "--fast", "--input", &input, "--config", &cfg, "--runs-dir", "runs"];
    let b = mamstm(t.path(), &[&["build", ring.as_str()][..], &common].concat());
    let r = mamstm(t.path(), &[&["run"][..], &common].concat());
    let (be, re) = (String::from_utf8_lossy(&b.stderr), String::from_utf8_lossy(&r.stderr));
    assert_eq!(b.status.code(), Some(1), "{be}");
    assert_eq!(be.lines().count(), 1, "one line: {be}");
    assert!(!be.contains("not supported by build"), "build opens createc like run: {be}");
    assert_eq!(be, re, "the same instrument check for build and run");
    // Refused before anything is touched: no run directory.
    assert!(!t.path().join("runs").exists() || std::fs::read_dir(t.path().join("runs")).unwrap().next().is_none());
}

#[cfg(unix)]
#[test]
fn a_detached_build_answers_ctl_and_finishes_on_its_own() {
    let input = repo("input.json").display().to_string();
    let ring = repo("docs/structures/ring.toml").display().to_string();
    let args = ["build", &ring, "--detach", "--fast", "--input", &input, "--runs-dir", "runs"];
    let run = attach_common::Run::started(tempfile::tempdir().unwrap(), &args);
    let dir = run.path();
    let st = run.ctl("status");
    // The build may finish before ctl connects: then ctl says the run is not live.
    assert!(
        st.status.success() || dir.join("build-report.json").exists(),
        "ctl status: {}",
        String::from_utf8_lossy(&st.stderr)
    );
    let report = dir.join("build-report.json");
    let t0 = Instant::now();
    // The host writes the report, prints it to host.log and exits.
    while run.host_alive() && t0.elapsed() < Duration::from_secs(300) {
        std::thread::sleep(Duration::from_millis(200));
    }
    let text = std::fs::read_to_string(&report).unwrap_or_else(|e| panic!("{}: {e}", report.display()));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["build"]["sites"].as_array().unwrap().len(), 8, "{text}");
    assert!(v["build"]["complete"].as_bool().unwrap_or(false), "{text}");
    assert!(dir.join("build.jsonl").exists() && dir.join("build.svg").exists());
    let log = std::fs::read_to_string(dir.join("host.log")).unwrap();
    assert!(log.contains("sites filled"), "the report went to host.log: {log}");
}
