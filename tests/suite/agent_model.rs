//! The model agent in a run: `--agent model` is journalled in the run's input.json, checkpoints
//! carry its statistics (e-<mode>-<n>.bin), and a resume rebuilds exactly the state the journal
//! implies; a damaged statistics file is one error line naming it.

use crate::journal_common::*;
use mamstm::config::agent_kind::AgentKind;
use mamstm::config::input::{Input, Mode};
use mamstm::learn::Agent;
use std::path::Path;

/// A finished headless model-agent run of `steps` manipulations with a checkpoint every 16.
fn model_run(dir: &Path, steps: u32) -> std::path::PathBuf {
    small_input(dir);
    config(dir, "[journal]\ncheckpoint_every = 16\n");
    let steps = steps.to_string();
    let o = mamstm(
        dir,
        &[
            "run",
            "--headless",
            "--fast",
            "--agent",
            "model",
            "--max-steps",
            &steps,
            "--input",
            "input.json",
            "--config",
            "mamstm.toml",
            "--runs-dir",
            "runs",
        ],
    );
    assert!(matches!(o.status.code(), Some(0 | 3)), "{}", err(&o));
    only_run(&dir.join("runs"))
}

#[test]
fn the_agent_is_journalled_and_a_resume_restores_its_statistics() {
    let t = tempfile::tempdir().unwrap();
    let run = model_run(t.path(), 40);
    let stored: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("input.json")).unwrap()).unwrap();
    assert_eq!(stored["agent"], "model");
    let cp: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("checkpoint.json")).unwrap()).unwrap();
    let effects = cp["tables"][0]["effects"]
        .as_str()
        .expect("the checkpoint names the statistics")
        .to_string();
    assert!(run.join(&effects).is_file());
    // It keeps no Q-table: none in memory, none on disk, none named by the checkpoint.
    assert!(cp["tables"][0].get("file").is_none(), "{cp}");
    let q_files: Vec<_> = std::fs::read_dir(&run)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("q-"))
        .collect();
    assert!(q_files.is_empty(), "{q_files:?}");

    let r = mamstm::session::resume::prepare(&run, &t.path().join("input.json"), &t.path().join("mamstm.toml")).unwrap();
    let resumed = r.state.agents.iter().find(|a| a.mode == Mode::Vertical).unwrap();
    assert_eq!(resumed.kind(), AgentKind::Model);
    assert!(resumed.q.values().is_empty(), "no table allocated");
    // The same statistics, built from scratch from every journal record.
    let mut fresh = Agent::new(&r.input, Mode::Vertical, 1);
    let recs = mamstm::session::resume::read_records(&r.dir, &mut Vec::new()).unwrap();
    assert_eq!(recs.len(), 40);
    for rec in &recs {
        fresh.learn(&mamstm::session::resume::transition(rec)).unwrap();
    }
    assert_eq!(resumed.effects(), fresh.effects());
    assert_eq!(resumed.distinct_actions(), fresh.distinct_actions());
    assert!(fresh.effects().unwrap().tries(recs[0].action) >= 1);
}

/// A model agent's checkpoint from before it dropped its table names a table of zeros: it still
/// resumes (the table is not loaded), and `--load-q` for a model agent is one clear error.
#[test]
fn an_older_checkpoint_with_a_table_still_resumes() {
    let t = tempfile::tempdir().unwrap();
    let run = model_run(t.path(), 20);
    let cp_path = run.join("checkpoint.json");
    let mut cp: serde_json::Value = serde_json::from_slice(&std::fs::read(&cp_path).unwrap()).unwrap();
    let n = cp["tables"][0]["through_n"].as_u64().unwrap();
    let mut input = Input::load(&run.join("input.json")).unwrap();
    input.raw.agent = AgentKind::Paper;
    let zeros = Agent::new(&input, Mode::Vertical, 1);
    let file = format!("q-vertical-{n:09}.bin");
    zeros.save_table(&run.join(&file)).unwrap();
    cp["tables"][0]["file"] = serde_json::json!(file);
    std::fs::write(&cp_path, serde_json::to_vec(&cp).unwrap()).unwrap();
    let r = mamstm::session::resume::prepare(&run, &t.path().join("input.json"), &t.path().join("mamstm.toml")).unwrap();
    let resumed = r.state.agents.iter().find(|a| a.mode == Mode::Vertical).unwrap();
    assert_eq!(resumed.kind(), AgentKind::Model);
    assert!(resumed.q.values().is_empty());
    let mut model = Agent::new(&r.input, Mode::Vertical, 1);
    let e = model.load_table(&run.join(&file)).unwrap_err();
    assert!(e.contains("the model agent keeps none"), "{e}");
}

#[test]
fn a_damaged_statistics_file_is_one_clear_error() {
    let t = tempfile::tempdir().unwrap();
    let run = model_run(t.path(), 20);
    let cp: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("checkpoint.json")).unwrap()).unwrap();
    let file = run.join(cp["tables"][0]["effects"].as_str().unwrap());
    let mut bytes = std::fs::read(&file).unwrap();
    let k = bytes.len() - 40;
    bytes[k] ^= 0x40;
    std::fs::write(&file, &bytes).unwrap();
    let o = mamstm(
        t.path(),
        &[
            "run",
            "--headless",
            "--fast",
            "--resume",
            run.to_str().unwrap(),
            "--config",
            "mamstm.toml",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", err(&o));
    let e = err(&o);
    assert!(
        e.contains("checksum mismatch") && e.contains(file.file_name().unwrap().to_str().unwrap()),
        "{e}"
    );
    assert_eq!(e.trim().lines().count(), 1, "{e}");
}

#[test]
fn agent_flag_with_resume_is_refused_and_a_bad_name_lists_the_choices() {
    let t = tempfile::tempdir().unwrap();
    let run = model_run(t.path(), 5);
    let o = mamstm(t.path(), &["run", "--headless", "--resume", run.to_str().unwrap(), "--agent", "paper"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(err(&o).contains("--agent cannot be combined with --resume"), "{}", err(&o));
    let o = mamstm(
        t.path(),
        &["run", "--headless", "--agent", "model", "--load-q", "q.bin", "--runs-dir", "runs2"],
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(err(&o).contains("--load-q: the model agent does not use a Q-table"), "{}", err(&o));
    let o = mamstm(t.path(), &["run", "--headless", "--agent", "smart"]);
    assert_ne!(o.status.code(), Some(0));
    assert!(err(&o).contains("paper") && err(&o).contains("model"), "{}", err(&o));
}

#[test]
fn input_json_selects_the_agent() {
    let t = tempfile::tempdir().unwrap();
    let p = small_input(t.path());
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    v["agent"] = "model".into();
    std::fs::write(&p, v.to_string()).unwrap();
    assert_eq!(Agent::new(&Input::load(&p).unwrap(), Mode::Vertical, 1).kind(), AgentKind::Model);
    v["agent"] = "clever".into();
    std::fs::write(&p, v.to_string()).unwrap();
    let e = Input::load(&p).unwrap_err().to_string();
    assert!(e.contains("agent") && e.contains("paper"), "{e}");
}
