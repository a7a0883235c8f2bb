//! Shared helpers of the journal tests: a small input, run directories, counting records.
#![allow(dead_code)]
use crate::spawn_common::Retry;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The mamstm binary.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mamstm"))
}

/// The repository's input.json with a coarser state space (small tables, fast checkpoints).
pub fn small_input(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/input.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["state_space"]["d_step_nm"] = 0.5.into();
    v["state_space"]["phi_step_deg"] = 10.0.into();
    let p = dir.join("input.json");
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    p
}

/// Writes a config file with extra TOML and returns its path.
pub fn config(dir: &Path, toml: &str) -> PathBuf {
    let p = dir.join("mamstm.toml");
    std::fs::write(&p, toml).unwrap();
    p
}

/// Runs mamstm in `dir` with arguments.
pub fn mamstm(dir: &Path, args: &[&str]) -> Output {
    bin().current_dir(dir).args(args).output_retry().unwrap()
}

/// The only run directory under `runs`.
pub fn only_run(runs: &Path) -> PathBuf {
    let mut v: Vec<PathBuf> = std::fs::read_dir(runs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    assert_eq!(v.len(), 1, "expected one run directory in {}: {v:?}", runs.display());
    v.pop().unwrap()
}

/// Complete lines of the journal, parsed as JSON (panics on a malformed complete line).
pub fn records(run: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(run.join("journal.jsonl")).unwrap_or_default();
    let complete = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    complete.lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// Record numbers n of the journal are 1, 2, 3, … with no gap or repeat.
pub fn assert_consecutive(recs: &[serde_json::Value]) {
    for (i, r) in recs.iter().enumerate() {
        assert_eq!(r["n"].as_u64(), Some(i as u64 + 1), "record {i}: {r}");
        assert_eq!(r["schema"].as_u64(), Some(1));
    }
}

/// The state in status.json.
pub fn status_state(run: &Path) -> String {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("status.json")).unwrap()).unwrap();
    v["state"].as_str().unwrap().to_string()
}

/// stderr as text.
pub fn err(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The one error line of a failed command (asserts exit 1, a single line, no panic).
pub fn one_error_line(o: &Output) -> String {
    let e = err(o);
    assert_eq!(o.status.code(), Some(1), "stderr: {e}\nstdout: {}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(e.trim_end().lines().count(), 1, "one line: {e}");
    assert!(!e.contains("panicked"), "{e}");
    e
}
