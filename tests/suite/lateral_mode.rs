//! Lateral mode out of the box (issue 19): the default input.json switched to lateral reaches its
//! goals, a moiety dropped mid-drag is found on the path, a picked-up moiety is put back by the
//! simulator and the run goes on, and a mask not measured for lateral manipulation is warned of.
use crate::spawn_common::Retry;

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_mamstm")
}

/// The repository's input.json with `edit` applied, written into `dir`.
fn input(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/input.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["mode"] = "lateral".into();
    edit(&mut v);
    let p = dir.join("input.json");
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    p
}

/// `mamstm run --headless --fast` in `dir` with the repository's config: (exit code, stdout).
fn run(dir: &Path, input: &Path, extra: &[&str]) -> (Option<i32>, String, String) {
    run_with(dir, input, Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/mamstm.toml")), extra)
}

/// The same with another config file.
fn run_with(dir: &Path, input: &Path, config: &Path, extra: &[&str]) -> (Option<i32>, String, String) {
    let o = Command::new(bin())
        .current_dir(dir)
        .args(["run", "--headless", "--fast", "--runs-dir", "runs", "--config"])
        .arg(config)
        .arg("--input")
        .arg(input)
        .args(extra)
        .output_retry()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Every line of the run's events.jsonl.
fn events(dir: &Path) -> Vec<serde_json::Value> {
    let runs: Vec<PathBuf> = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    std::fs::read_to_string(runs[0].join("events.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn default_input_in_lateral_mode_reaches_every_goal_on_nine_of_ten_seeds() {
    let seeds: Vec<u64> = (1..=10).collect();
    let results: Vec<(u64, Option<i32>, String)> = std::thread::scope(|s| {
        let handles: Vec<_> = seeds
            .chunks(5)
            .map(|chunk| {
                s.spawn(move || {
                    chunk
                        .iter()
                        .map(|&seed| {
                            let t = tempfile::tempdir().unwrap();
                            let p = input(t.path(), |_| {});
                            let (code, out, err) = run(t.path(), &p, &["--max-steps", "400", "--seed", &seed.to_string()]);
                            (seed, code, format!("{}\n{err}", out.lines().last().unwrap_or_default()))
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    let ok = results.iter().filter(|r| r.1 == Some(0)).count();
    for r in &results {
        eprintln!("seed {}: exit {:?}: {}", r.0, r.1, r.2.trim());
    }
    assert!(ok >= 9, "all goals reached within 400 manipulations on {ok} of 10 seeds: {results:#?}");
}

#[test]
fn a_moiety_dropped_mid_drag_is_found_on_the_path() {
    let t = tempfile::tempdir().unwrap();
    // Every drag that moves the moiety drops it somewhere along the way.
    let p = input(t.path(), |v| v["simulation"]["lateral"]["drop_probability"] = 1.0.into());
    // Small frames: even the largest re-imaging frame around the start or the end of a 10 nm drag
    // (3 × 3 nm) leaves the middle of the path unseen, so only the path search finds it there.
    let repo_config = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/mamstm.toml")).unwrap();
    let config = t.path().join("mamstm.toml");
    std::fs::write(&config, repo_config.replace("frame_nm = 6.0", "frame_nm = 3.0")).unwrap();
    let (code, out, err) = run_with(t.path(), &p, &config, &["--max-steps", "40", "--seed", "2"]);
    assert!(matches!(code, Some(0 | 3)), "the run stopped early ({code:?}):\n{out}\n{err}");
    let found: Vec<serde_json::Value> = events(t.path()).into_iter().filter(|e| e["kind"] == "found_on_path").collect();
    assert!(!found.is_empty(), "no moiety found on a drag path:\n{out}");
    // The journal says where: a point in nm, and the text names it.
    let at = found[0]["at_nm"].as_array().unwrap();
    assert!(at.len() == 2 && at.iter().all(|x| x.as_f64().is_some_and(f64::is_finite)), "{found:?}");
    assert!(out.contains("found on the path"), "{out}");
}

#[test]
fn a_picked_up_moiety_is_put_back_by_the_simulator_and_the_run_goes_on() {
    let t = tempfile::tempdir().unwrap();
    // Every lateral approach of the built-in mask picks the moiety up on this surface.
    let p = input(t.path(), |v| v["simulation"]["lateral"]["z_pickup_nm"] = 0.02.into());
    let (code, out, err) = run(t.path(), &p, &["--max-steps", "12", "--seed", "1"]);
    assert_eq!(code, Some(3), "expected the step limit, not a stop for the user:\n{out}\n{err}");
    let ev = events(t.path());
    let put_back = ev.iter().filter(|e| e["kind"] == "redeposited").count();
    assert!(put_back >= 6, "{put_back} re-depositions in 12 manipulations:\n{out}");
    assert!(!ev.iter().any(|e| e["kind"] == "picked_up" || e["kind"] == "moiety_lost"), "{ev:?}");
}

#[test]
fn lateral_mode_with_an_unmeasured_mask_is_warned_of() {
    let t = tempfile::tempdir().unwrap();
    let p = input(t.path(), |v| v["mask"] = serde_json::json!([[700, 0.1], [800, 0.2]]));
    let (_, out, err) = run(t.path(), &p, &["--max-steps", "2", "--seed", "1"]);
    assert!(
        out.contains("warning: lateral mode with a mask not measured for lateral manipulation"),
        "{out}\n{err}"
    );
    assert!(out.contains("mamstm mask"), "{out}");
    // The built-in lateral mask (measured on the simulator) draws no such warning.
    let t2 = tempfile::tempdir().unwrap();
    let p2 = input(t2.path(), |_| {});
    let (_, out2, _) = run(t2.path(), &p2, &["--max-steps", "2", "--seed", "1"]);
    assert!(!out2.contains("not measured for lateral"), "{out2}");
}

#[test]
fn the_shipped_lateral_mask_is_what_the_sweep_measures() {
    // Regenerate with: mamstm mask --seed 1 --out DIR && cp DIR/mask.json config/masks/sim_lateral.json
    let t = tempfile::tempdir().unwrap();
    let o = Command::new(bin())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["mask", "--seed", "1", "--out"])
        .arg(t.path())
        .output_retry()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let measured = mamstm::config::mask_file::moved_pairs(&t.path().join("mask.json")).unwrap();
    let shipped = mamstm::config::mask_file::moved_pairs_in(mamstm::config::mask_file::SIM_LATERAL_JSON).unwrap();
    assert!(shipped.len() > 20, "{shipped:?}");
    assert_eq!(measured, shipped, "config/masks/sim_lateral.json is stale: regenerate it");
}
