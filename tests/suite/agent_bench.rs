//! `bench --agent`: the paper's agent is the default and unchanged by the switch; a comparison
//! runs both agents on the same seeds and writes the side-by-side files; the model agent beats
//! the paper's at a small budget (fixed seeds: exact, not flaky).

use crate::spawn_common::Retry;

use mamstm::bench::protocol::Protocol;
use mamstm::bench::{Config, bench};
use mamstm::config::agent_kind::AgentKind;
use mamstm::config::input::{Input, InputFile, MaskFile};
use std::path::{Path, PathBuf};
use std::process::Command;

/// A small input.json (26 × 36 states, 4 pairs × 121 positions) in `dir`.
fn write_input(dir: &Path) -> PathBuf {
    let mut f = InputFile::default();
    f.state_space.phi_step_deg = 10.0;
    f.mask = MaskFile::Pairs(vec![[-800.0, 0.5], [-600.0, 0.3], [600.0, 0.3], [800.0, 0.5]]);
    let path = dir.join("input.json");
    std::fs::write(&path, serde_json::to_string_pretty(&f).unwrap()).unwrap();
    path
}

/// A small bench into `dir/<out>` with extra flags; (status ok, stdout, stderr).
fn bench_cli(dir: &Path, out: &str, extra: &[&str]) -> (bool, String, String) {
    let input = write_input(dir);
    let o = Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir)
        .args(["bench", "--input"])
        .arg(&input)
        .args(["--out", out, "--side", "4", "--max-actions", "300", "--every", "100"])
        .args(["--runs", "4", "--cap", "300", "--threads", "1", "--seed", "3", "--seeds", "2"])
        .args(extra)
        .output_retry()
        .unwrap();
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (o.status.success(), text(&o.stdout), text(&o.stderr))
}

#[test]
fn compare_runs_both_agents_and_leaves_the_paper_agent_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let (ok, single, err) = bench_cli(dir.path(), "single", &[]);
    assert!(ok, "{err}");
    let (ok, flagged, err) = bench_cli(dir.path(), "flagged", &["--agent", "paper"]);
    assert!(ok, "{err}");
    let (ok, table, err) = bench_cli(dir.path(), "cmp", &["--agent", "paper", "--agent", "model"]);
    assert!(ok, "{err}");
    let read = |p: &str| std::fs::read_to_string(dir.path().join(p)).unwrap();
    // The default is the paper's agent, and a comparison runs it exactly as a bench alone does.
    for f in ["curve.csv", "runs.csv"] {
        assert_eq!(read(&format!("single/{f}")), read(&format!("flagged/{f}")), "{f}");
        assert_eq!(read(&format!("single/{f}")), read(&format!("cmp/paper/{f}")), "{f}");
    }
    assert!(single.contains("M0 = ") && flagged.contains("M0 = "));
    let summary: serde_json::Value = serde_json::from_str(&read("single/summary.json")).unwrap();
    for k in ["m_first", "m_last", "oracle", "improvement_first"] {
        assert!(!summary[k].is_null(), "{k}");
    }
    // The side-by-side outputs.
    for a in ["paper", "model"] {
        assert!(table.lines().next().unwrap().contains(a), "{table}");
    }
    assert!(
        table.contains("learned / oracle at 300") && table.contains("manipulations to reach paper's M300"),
        "{table}"
    );
    let csv = read("cmp/compare.csv");
    assert_eq!(csv.lines().filter(|l| l.starts_with("paper,")).count(), 4, "{csv}");
    assert_eq!(csv.lines().filter(|l| l.starts_with("model,")).count(), 4, "{csv}");
    let cmp: serde_json::Value = serde_json::from_str(&read("cmp/compare.json")).unwrap();
    assert_eq!(cmp["seeds"], serde_json::json!([3, 4]));
    assert_eq!(cmp["agents"][1]["agent"], "model");
    assert!(cmp["agents"][1]["summary"]["m_last"]["mean"].as_f64().unwrap() > 0.0);
    for svg in ["cmp/compare.svg", "cmp/compare_trained.svg"] {
        let doc = read(svg);
        roxmltree::Document::parse(&doc).unwrap();
        assert_eq!(doc.matches(r#"class="mean""#).count(), 2, "{svg}");
        assert_eq!(doc.matches(r#"class="band""#).count(), 2, "{svg}");
    }
    assert!(read("cmp/compare_trained.svg").contains("training manipulations"));
}

#[test]
fn a_repeated_or_unknown_agent_is_one_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let (ok, _, err) = bench_cli(dir.path(), "x", &["--agent", "model", "--agent", "model"]);
    assert!(!ok);
    assert!(err.contains("--agent model given twice"), "{err}");
    let (ok, _, err) = bench_cli(dir.path(), "x", &["--agent", "oracle"]);
    assert!(!ok);
    assert!(err.contains("paper") && err.contains("model"), "{err}");
}

/// A small-budget protocol (6 nm square, 400 new actions, 4 runs per point) on `seeds`.
fn small_budget(seeds: Vec<u64>, oracle: bool) -> Config {
    Config {
        protocol: Protocol {
            side_nm: 6.0,
            every: 200,
            max_actions: 400,
            runs: 4,
            cap: 400,
            imaging: None,
        },
        seeds,
        threads: 1,
        oracle,
        optimal: oracle,
        quiet: true,
    }
}

#[test]
fn the_model_agent_beats_the_paper_agent_at_a_small_budget() {
    let mut input = Input::paper();
    let cfg = small_budget(vec![1, 2], false);
    let mean_last = |input: &Input| bench(input, &cfg).unwrap().summary().m_last.mean;
    let paper = mean_last(&input);
    input.raw.agent = AgentKind::Model;
    let model = mean_last(&input);
    assert!(
        model < 0.7 * paper,
        "model {model} vs paper {paper} manipulations per square at 400 new actions"
    );
}

#[test]
fn the_lateral_environment_benches_both_agents_against_its_oracle() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/environments/lateral.json");
    let mut input = Input::load(&path).unwrap();
    assert_eq!(input.raw.mode, mamstm::config::input::Mode::Lateral);
    let cfg = small_budget(vec![1], true);
    let paper = bench(&input, &cfg).unwrap().summary();
    input.raw.agent = AgentKind::Model;
    let model = bench(&input, &cfg).unwrap().summary();
    let oracle = model.oracle.as_ref().expect("the oracle ran").stats.mean;
    assert!(model.optimal.is_none(), "no optimal yardstick for drags");
    // A drag can take the moiety to the goal in one go: a handful of drags per square.
    assert!(oracle < 12.0, "lateral oracle {oracle} manipulations per square");
    assert!(
        model.m_last.mean < 0.7 * paper.m_last.mean,
        "lateral: model {} vs paper {} manipulations per square",
        model.m_last.mean,
        paper.m_last.mean
    );
}
