//! Two clients on one detached run driving a separate `mamstm sim-server` over the Nanonis
//! protocol: a goal added by one shows in the other's snapshot, and an abort from `ctl` ends
//! in the safe state, checked on the command stream the server recorded.
#![cfg(unix)]
use crate::sim_server_common;
use sim_server_common::Server;

use crate::attach_common::Run;
use sim_server_common::recorded_commands as commands;
use std::path::Path;

/// A sim-server on two consecutive free ports; returns it with the first port.
fn server(record: &Path) -> (Server, u16) {
    sim_server_common::start(env!("CARGO_BIN_EXE_mamstm"), &[], record, 31000)
}

/// Recorded command names and ZCtrl.OnOffSet values, in order.
#[test]
fn two_clients_share_a_goal_and_ctl_abort_reaches_the_safe_state() {
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("record.jsonl");
    let (_server, port) = server(&record);
    let cfg = dir.path().join("mamstm.toml");
    std::fs::write(
        &cfg,
        format!(
            "[instrument]\nkind = \"nanonis\"\n[instrument.nanonis]\nport = {port}\ncontrol_port = {}\nmove_speed_nm_s = 500.0\n",
            port + 1
        ),
    )
    .unwrap();
    let cfg = cfg.display().to_string();
    // The demonstration square's goals: on a real instrument they come from a file.
    std::fs::write(
        dir.path().join("square.toml"),
        "goals_nm = [[10.0, 0.0], [10.0, 10.0], [0.0, 10.0], [0.0, 0.0]]\n",
    )
    .unwrap();
    let run = Run::detach_in(dir, &["--config", &cfg, "--goals", "square.toml", "--laps", "0", "--fast"]);
    run.wait_journalled(2, 60);

    let mut one = run.client();
    one.hello(true);
    let mut two = run.client();
    two.hello(true);
    one.send(r#"{"command":{"id":1,"command":{"add_goal":[2.5,3.5]}}}"#);
    let ack = one.until("the ack", |v| v.get("ack").is_some());
    assert!(ack["ack"]["result"].get("Ok").is_some(), "{ack}");
    let has_goal = |v: &serde_json::Value| {
        v["snapshot"]["moieties"][0]["goals"]
            .as_array()
            .is_some_and(|g| g.iter().any(|p| p[0] == 2.5 && p[1] == 3.5))
    };
    two.until("the other client's goal in a snapshot", has_goal);

    let out = run.ctl("abort");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    two.until("the aborted snapshot", |v| v["snapshot"]["status"] == "aborted");
    run.wait_host_gone(20);
    let cmds = commands(&record);
    let last_off = cmds.iter().rposition(|(n, on)| n == "ZCtrl.OnOffSet" && *on == Some(0));
    let last_on = cmds.iter().rposition(|(n, on)| n == "ZCtrl.OnOffSet" && *on == Some(1));
    assert!(last_on > last_off, "feedback is not back on at the end ({} commands)", cmds.len());
    let last_pulse = cmds.iter().rposition(|(n, _)| n == "Bias.Pulse");
    assert!(last_pulse.is_some() && last_on > last_pulse, "no feedback-on after the last pulse");
}
