//! Goals edited during a run (the TUI's goal editing) are journalled: a resume continues with them.

use crate::journal_common::{mamstm, small_input};
use mamstm::config::input::Input;
use mamstm::config::settings::Settings;
use mamstm::instrument::safety::Guarded;
use mamstm::session::Command;
use mamstm::session::journal::Journal;
use mamstm::session::run::{Outcome, spawn};
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn edited_goals_are_in_the_plan_a_resume_uses() {
    let t = tempfile::tempdir().unwrap();
    let input_path = small_input(t.path());
    let input = Input::load(&input_path).unwrap();
    let settings = Settings::default();
    let Some(mamstm::commands::Command::Run(args)) =
        <mamstm::commands::Cli as clap::Parser>::parse_from(["mamstm", "run", "--headless", "--fast"]).command
    else {
        panic!("run parses")
    };
    let mut cfg = mamstm::commands::run::session_config(&args, &input, &settings, false).unwrap();
    cfg.min_interval = Duration::from_millis(5);
    let journal = Journal::create(&t.path().join("runs"), &cfg).unwrap();
    let run = journal.dir().path.clone();
    let inst = mamstm::session::simulated::sim_instrument(&input, &settings, &cfg.moieties, 1, false);
    let (handle, task) = spawn(Guarded::new(inst, settings.safety.clone(), Duration::from_secs(5)), cfg, journal);
    let c = handle.commander();
    c.send(Command::AddGoal((-3.0, 2.0))).await.unwrap();
    c.send(Command::MoveGoal { index: 0, to_nm: (9.5, 0.5) }).await.unwrap();
    c.send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
    let plan: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("plan.json")).unwrap()).unwrap();
    let goals = plan["moieties"][0]["goals"].as_array().unwrap().clone();
    assert_eq!(goals.len(), 5, "{goals:?}");
    assert_eq!(goals[0], serde_json::json!([9.5, 0.5]));
    assert_eq!(goals[4], serde_json::json!([-3.0, 2.0]));
    // The resumed run is driven by those goals (the binary prints the goal numbers it works on).
    let out = mamstm(
        t.path(),
        &[
            "run",
            "--headless",
            "--fast",
            "--max-steps",
            "3",
            "--resume",
            run.to_str().unwrap(),
            "--input",
            input_path.to_str().unwrap(),
        ],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.code() == Some(3) || out.status.success(),
        "{}\n{}",
        text,
        String::from_utf8_lossy(&out.stderr)
    );
    let first = text.lines().find(|l| l.starts_with('#')).unwrap_or_default();
    // d before the first resumed manipulation: from near the origin to the moved goal (9.5, 0.5).
    let d: f64 = first
        .split("d ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(-1.0);
    assert!((d - 9.5).abs() < 1.0, "first resumed line: {first}");
}
