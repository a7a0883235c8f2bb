//! `mamstm bench` from the binary: same seed → identical curve.csv; the files exist and parse.
use crate::spawn_common::Retry;

use mamstm::config::input::{InputFile, MaskFile};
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

/// Runs a small bench of `seeds` seeds from `seed` into `dir/out`; returns stdout.
fn bench(dir: &Path, seed: u64, seeds: usize, extra: &[&str]) -> String {
    let input = write_input(dir);
    let out = Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir)
        .args(["bench", "--input"])
        .arg(&input)
        .args(["--out", "out", "--side", "4", "--max-actions", "300", "--every", "100"])
        .args(["--runs", "4", "--cap", "300", "--threads", "2"])
        .args(["--seed", &seed.to_string(), "--seeds", &seeds.to_string()])
        .args(extra)
        .output_retry()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // stderr is not a terminal here: only the final line.
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("bench: "), "{err}");
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn same_seed_gives_identical_curve_and_runs() {
    let (a, b, c) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    bench(a.path(), 9, 2, &[]);
    bench(b.path(), 9, 2, &[]);
    bench(c.path(), 10, 2, &[]);
    let read = |d: &Path, f: &str| std::fs::read(d.join("out").join(f)).unwrap();
    for f in ["curve.csv", "runs.csv"] {
        assert_eq!(read(a.path(), f), read(b.path(), f), "{f}");
    }
    assert_ne!(read(a.path(), "runs.csv"), read(c.path(), "runs.csv"));
}

#[test]
fn outputs_exist_and_parse() {
    let dir = tempfile::tempdir().unwrap();
    let stdout = bench(dir.path(), 2, 3, &[]);
    assert!(stdout.contains("M0 = ") && stdout.contains("oracle: "), "{stdout}");
    let out = dir.path().join("out");

    let csv = std::fs::read_to_string(out.join("curve.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..6], &["new_actions", "mean", "std", "min", "max", "capped"]);
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.iter().map(|r| r[0]).collect::<Vec<_>>(), [0.0, 100.0, 200.0, 300.0]);
    for r in &rows {
        assert_eq!(r.len(), header.len());
        assert!(r[3] <= r[1] && r[1] <= r[4], "min <= mean <= max: {r:?}");
        assert!(r[5] <= r[6], "capped <= runs");
        assert_eq!((r[6], r[7]), (12.0, 3.0));
    }

    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "m0",
        "m_first",
        "m_last",
        "improvement_first",
        "improvement_second",
        "oracle",
        "wall_s",
        "manipulations_per_s",
        "us_per_update",
    ] {
        assert!(!s[key].is_null(), "summary.json lacks {key}");
    }
    assert_eq!(s["m_last"]["new_actions"], 300);
    assert!(s["oracle"]["ratio_last"].as_f64().unwrap() > 0.0);
    assert!((s["m0"]["mean"].as_f64().unwrap() - rows[0][1]).abs() < 1e-3);

    let svg = std::fs::read_to_string(out.join("curve.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).expect("well-formed SVG");
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "svg");
    let has = |tag: &str, class: Option<&str>| {
        root.descendants()
            .any(|n| n.tag_name().name() == tag && class.is_none_or(|c| n.attribute("class") == Some(c)))
    };
    assert!(has("polyline", Some("mean")));
    assert!(has("polygon", Some("band")));
    assert!(has("g", Some("legend")));
    let texts: Vec<&str> = root.descendants().filter_map(|n| n.text()).collect();
    assert!(texts.iter().any(|t| t.contains("new distinct actions")));
    assert!(texts.iter().any(|t| t.contains("manipulations per square")));
    assert!(texts.iter().any(|t| t.contains("oracle")));
}

#[test]
fn rejects_more_new_actions_than_the_space_has() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_input(dir.path());
    let out = Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir.path())
        .args(["bench", "--input"])
        .arg(&input)
        .args(["--max-actions", "5000", "--no-oracle"])
        .output_retry()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--max-actions 5000: allowed: 1 … 484"));
}

/// summary.json's instrument time per square (issue 26): with `fixed` one 6 nm frame of 64 lines
/// (26.1 s, plus the frame's move) per manipulation and 0.5 s of pulse and feedback (plus the
/// tip's move); with the default `local` at least 3× less imaging for the same squares.
#[test]
fn instrument_time_per_square_adds_up() {
    let figures = |config: &str| {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("mamstm.toml"), config).unwrap();
        let stdout = bench(dir.path(), 3, 1, &["--config", "mamstm.toml", "--no-oracle"]);
        assert!(stdout.contains("instrument time per square at 300"), "{stdout}");
        let text = std::fs::read_to_string(dir.path().join("out/summary.json")).unwrap();
        let s: serde_json::Value = serde_json::from_str(&text).unwrap();
        let t = s["instrument_last"].clone();
        assert_eq!(t["manipulations"], s["m_last"]["mean"], "{t}");
        let f = |k: &str| t[k].as_f64().unwrap_or_else(|| panic!("{k} in {t}"));
        (f("instrument_s"), f("imaging_s"), f("scans"), f("manipulations"), t["strategy"].clone())
    };
    let (inst, img, scans, n, strategy) = figures("[imaging]\nstrategy = \"fixed\"\n");
    assert_eq!((strategy.as_str(), scans), (Some("fixed"), n));
    assert!(img >= 26.1 * n && img <= 26.3 * n, "{img} s of imaging for {n} manipulations");
    assert!(inst - img >= 0.5 * n && inst - img <= 0.7 * n, "{} s besides imaging for {n}", inst - img);
    let (inst_l, img_l, scans_l, n_l, strategy) = figures("");
    assert_eq!((strategy.as_str(), n_l), (Some("local"), n), "the same squares");
    assert!(scans_l >= n && inst_l > img_l, "{scans_l} scans, {inst_l} s");
    assert!(img_l * 3.0 <= img, "local {img_l} s against fixed {img} s of imaging");
}

/// `bench --protocol tip-change`: summary.json's `tip_change` fields, the plot, and a clear
/// error for an input without a change.
#[test]
fn the_tip_change_protocol_writes_its_figures() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_input(dir.path());
    let run = |input: &Path, out: &str| {
        Command::new(env!("CARGO_BIN_EXE_mamstm"))
            .current_dir(dir.path())
            .args([
                "bench",
                "--protocol",
                "tip-change",
                "--horizon",
                "100",
                "--agent",
                "model",
                "--agent",
                "paper",
                "--input",
            ])
            .arg(input)
            .args([
                "--out",
                out,
                "--side",
                "4",
                "--runs",
                "3",
                "--cap",
                "200",
                "--seeds",
                "2",
                "--threads",
                "2",
            ])
            .output_retry()
            .unwrap()
    };
    let out = run(&input, "none");
    assert!(!out.status.success(), "an input without a change is refused");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("simulation.tip_changes") && err.lines().count() == 1, "{err}");
    let mut f: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&input).unwrap()).unwrap();
    f["simulation"]["tip_changes"] = serde_json::json!([{"after": 400, "fixed_points_nm": [[0.0, 0.75], [-0.75, -0.25]], "sigma_noise_nm": 0.25}]);
    let changed = dir.path().join("changed.json");
    std::fs::write(&changed, f.to_string()).unwrap();
    let out = run(&changed, "tc");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for agent in ["model", "paper"] {
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("tc").join(agent).join("summary.json")).unwrap()).unwrap();
        assert_eq!(
            (s["protocol"].as_str(), s["agent"].as_str(), s["change_after"].as_u64()),
            (Some("tip-change"), Some(agent), Some(400))
        );
        let t = &s["tip_change"];
        let after = t["after"].as_array().unwrap();
        assert_eq!(after.len(), 3, "0, 50, 100 manipulations after: {t}");
        assert_eq!(after[2][0].as_u64(), Some(100));
        for k in ["before", "oracle_before", "oracle_after"] {
            assert!(t[k].as_f64().is_some_and(|v| v > 0.0 && v <= 200.0), "{k}: {t}");
        }
        assert!(t.get("recovered_after").is_some(), "{t}");
        // The optimal policy of each world, the same for both agents (one solve serves both).
        for k in ["before", "after"] {
            assert!(t["optimal"][k].as_f64().is_some_and(|v| v > 0.0 && v <= 200.0), "optimal {k}: {t}");
        }
        assert!(t["optimal"].get("recovered_after").is_some(), "{t}");
        assert_eq!(s["detection"]["detected_after"].as_array().map(|a| a.len()), Some(2));
    }
    let svg = std::fs::read_to_string(dir.path().join("tc/tip_change.svg")).unwrap();
    assert!(svg.contains("model agent") && svg.contains("paper agent") && svg.ends_with("</svg>\n"));
    assert!(svg.contains("optimal policy"), "the new world's optimal policy is drawn");
    let both: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("tc/summary.json")).unwrap()).unwrap();
    assert_eq!(both.as_array().map(|a| a.len()), Some(2));
}
