//! `mamstm preflight` through the binary against a separate `mamstm sim-server` process: both
//! signal generations pass, read-only (the server's record holds no command that changes
//! anything), and each injected fault fails with exit 1 naming the cause (issue 23 §13).
use crate::sim_server_common;
use crate::spawn_common::Retry;
use sim_server_common::Server;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_mamstm");

/// A sim-server with `extra` flags on two consecutive free ports; returns it with the first port.
fn server(extra: &[&str], record: &Path, slot: u16) -> (Server, u16) {
    sim_server_common::start(BIN, extra, record, 30000 + slot * 1700)
}

fn config(dir: &Path, port: u16, extra: &str) -> PathBuf {
    let path = dir.join(format!("mamstm-{port}.toml"));
    let text = format!(
        "[instrument]\nkind = \"nanonis\"\n[instrument.nanonis]\nport = {port}\ncontrol_port = {}\n{extra}",
        port + 1
    );
    std::fs::write(&path, text).unwrap();
    path
}

fn preflight(dir: &Path, cfg: &Path, json: bool) -> (Option<i32>, String) {
    let root = env!("CARGO_MANIFEST_DIR");
    let mut c = Command::new(BIN);
    c.current_dir(dir)
        .arg("preflight")
        .arg("--input")
        .arg(format!("{root}/input.json"))
        .arg("--config")
        .arg(cfg);
    if json {
        c.arg("--json");
    }
    let out = c.stdin(Stdio::null()).output_retry().unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.code(), text)
}

/// Commands that change nothing on a controller.
fn read_only(name: &str) -> bool {
    name.ends_with("Get") || name == "Signals.InSlotsGet"
}

#[test]
fn preflight_passes_read_only_in_both_generations() {
    let dir = tempfile::tempdir().unwrap();
    for (k, (generation, z, current)) in [("rt", "index 30", "index 3"), ("slots", "index 14", "index 0")].into_iter().enumerate() {
        let record = dir.path().join(format!("{generation}.jsonl"));
        let (srv, port) = server(&["--signals", generation, "--continuous"], &record, k as u16);
        let cfg = config(dir.path(), port, "");
        let (code, text) = preflight(dir.path(), &cfg, false);
        assert_eq!(code, Some(0), "{generation}: {text}");
        assert!(
            text.contains(&format!("Z: {z}")) && text.contains(&format!("current: {current}")),
            "{text}"
        );
        assert!(text.contains("continuous scan is on") && text.contains("preflight passed"), "{text}");
        let (code, json) = preflight(dir.path(), &cfg, true);
        assert_eq!(code, Some(0));
        let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap_or_else(|e| panic!("{e}: {json}"));
        assert!(
            v["problems"].as_array().unwrap().is_empty() && !v["facts"].as_array().unwrap().is_empty(),
            "{v}"
        );
        drop(srv);
        let names: Vec<String> = std::fs::read_to_string(&record)
            .unwrap()
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["name"]
                    .as_str()
                    .unwrap()
                    .to_string()
            })
            .collect();
        assert!(names.len() > 5, "{names:?}");
        let changes: Vec<&String> = names.iter().filter(|n| !read_only(n)).collect();
        assert!(changes.is_empty(), "{generation}: preflight sent {changes:?}");
    }
}

#[test]
fn preflight_fails_naming_the_cause_of_each_fault() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&[&str], &str, &str); 4] = [
        (&["--signals", "rt", "--fault", "error:Signals.NamesGet:names locked"], "", "names locked"),
        (&["--signals", "rt"], "z_signal = \"Height (m)\"\n", "z_signal"),
        (&["--signals", "rt"], "signals = \"slots\"\n", "no slot list"),
        (
            &["--signals", "slots", "--fault", "error:ZCtrl.SetpntGet:controller busy"],
            "",
            "controller busy",
        ),
    ];
    for (k, (flags, extra, cause)) in cases.into_iter().enumerate() {
        let record = dir.path().join(format!("fault{k}.jsonl"));
        let (_srv, port) = server(flags, &record, 10 + k as u16);
        let cfg = config(dir.path(), port, extra);
        let (code, text) = preflight(dir.path(), &cfg, false);
        assert_eq!(code, Some(1), "case {k}: {text}");
        assert!(text.contains(cause) && text.contains("preflight failed"), "case {k}: {text}");
    }
    // Nothing listening: one problem line, exit 1.
    let cfg = config(dir.path(), 1, "");
    let (code, text) = preflight(dir.path(), &cfg, false);
    assert_eq!(code, Some(1));
    assert!(text.contains("cannot open the controller"), "{text}");
}

/// A CreaTec rehearsal (`transport = "fake"`): preflight passes and its transcript holds reads only.
#[test]
fn preflight_reads_a_createc_stmafm_read_only() {
    let dir = tempfile::tempdir().unwrap();
    let root = env!("CARGO_MANIFEST_DIR");
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[instrument]\nkind = \"createc\"\n[instrument.createc]\ntransport = \"fake\"\npoll_ms = 10\n",
    )
    .unwrap();
    let run = |extra: &[&str]| {
        let out = Command::new(BIN)
            .current_dir(dir.path())
            .arg("preflight")
            .arg("--input")
            .arg(format!("{root}/input.json"))
            .arg("--config")
            .arg(&cfg)
            .args(extra)
            .stdin(Stdio::null())
            .output_retry()
            .unwrap();
        (
            out.status.code(),
            format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)),
        )
    };
    let (code, text) = run(&["--record", "t.jsonl"]);
    assert_eq!(code, Some(0), "{text}");
    assert!(
        text.contains("calibration") && text.contains("drag current") && text.contains("preflight passed"),
        "{text}"
    );
    let calls: Vec<serde_json::Value> = std::fs::read_to_string(dir.path().join("t.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(calls.len() > 5, "{calls:?}");
    let writes: Vec<&serde_json::Value> = calls
        .iter()
        .filter(|c| !matches!(c["name"].as_str(), Some("getp" | "getparam")))
        .collect();
    assert!(writes.is_empty(), "preflight sent {writes:?}");
    // A transcript is never overwritten.
    let (code, text) = run(&["--record", "t.jsonl"]);
    assert_eq!(code, Some(1));
    assert!(text.contains("exists"), "{text}");
}
