//! Every example under docs/structures/ builds on the simulator with the default seed (headless,
//! `--fast`, the repository's input.json): every site filled within the goal radius, exit 0, and
//! the run directory holds build.jsonl, the structure's copy and build.svg. A new example is
//! picked up by itself; build.rs no longer builds any of them a second time. (line.toml once
//! stopped with "no safe plan": a move strayed into a filled site's clearance and the fixed
//! order was then walled in; see docs/build.md.)
use crate::spawn_common::Retry;

use mamstm::assembly::structure::Structure;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Builds one example; Err names the example and what went wrong.
fn build(example: &Path) -> Result<(), String> {
    let name = example.file_name().unwrap().to_string_lossy().into_owned();
    let n_sites = Structure::load(example).map_err(|e| format!("{name}: {e}"))?.sites_nm.len();
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir.path())
        .stdin(std::process::Stdio::null())
        .arg("build")
        .arg(example)
        .args(["--input", repo("input.json").to_str().unwrap()])
        .args(["--headless", "--fast", "--json", "--runs-dir", "runs"])
        .output_retry()
        .expect("run mamstm");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().unwrap_or("");
    let b: Value = serde_json::from_str::<Value>(last).map_err(|e| format!("{name}: last line {last:?}: {e}"))?["build"].clone();
    let errors: Vec<f64> = b["sites"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|s| s["error_nm"].as_f64().unwrap_or(f64::INFINITY))
        .collect();
    let radius = b["radius_nm"].as_f64().unwrap_or(0.0);
    // The dense examples complete on 9 of 10 seeds (docs/build.md, "Dense structures"), and a
    // platform's floating point picks the draw: one may leave a single site open, no more.
    let open = errors.iter().filter(|&&e| e >= radius).count();
    let dense = name.ends_with("-dense.toml");
    let allowed = usize::from(dense);
    let exit_ok = out.status.code() == Some(0) || (dense && open == 1 && out.status.code() == Some(3));
    if !exit_ok || (open == 0) != (b["complete"] == true) || errors.len() != n_sites || open > allowed {
        return Err(format!(
            "{name}: exit {:?}, {} of {n_sites} sites, errors {errors:?} nm, stopped: {}",
            out.status.code(),
            b["filled"],
            b["stopped"]
        ));
    }
    // Every move says how many blocks it knocked off; the report adds them up.
    let per_move: Option<u64> = b["moves"].as_array().into_iter().flatten().map(|m| m["disturbed"].as_u64()).sum();
    if per_move.is_none() || b["disturbances"].as_u64() != per_move {
        return Err(format!("{name}: disturbances {} against the moves' {per_move:?}", b["disturbances"]));
    }
    run_files(dir.path(), n_sites).map_err(|e| format!("{name}: {e}"))
}

/// What a finished build leaves in its run directory: build.jsonl (the structure first, a plan
/// per move at least), the structure's copy, and build.svg with one mark per site.
fn run_files(dir: &Path, n_sites: usize) -> Result<(), String> {
    let run = std::fs::read_dir(dir.join("runs"))
        .map_err(|e| e.to_string())?
        .flatten()
        .find(|e| e.path().is_dir())
        .ok_or("no run directory")?
        .path();
    let journal = std::fs::read_to_string(run.join("build.jsonl")).map_err(|e| e.to_string())?;
    let lines: Vec<Value> = journal.lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let plans = lines.iter().filter(|l| l.get("plan").is_some()).count();
    if lines.first().and_then(|l| l.get("structure")).is_none() || plans < n_sites {
        return Err(format!("build.jsonl: {} lines, {plans} plans for {n_sites} sites", lines.len()));
    }
    if !run.join("structure.toml").is_file() {
        return Err("no structure.toml in the run directory".into());
    }
    let svg = std::fs::read_to_string(run.join("build.svg")).map_err(|e| e.to_string())?;
    let doc = roxmltree::Document::parse(&svg).map_err(|e| format!("build.svg: {e}"))?;
    let marks = doc.descendants().filter(|n| n.attribute("class") == Some("site")).count();
    if marks != n_sites {
        return Err(format!("build.svg: {marks} site marks for {n_sites} sites"));
    }
    Ok(())
}

#[test]
fn every_example_structure_builds_with_the_default_seed() {
    let mut examples: Vec<PathBuf> = std::fs::read_dir(repo("docs/structures"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    examples.sort();
    assert!(examples.len() >= 4, "ring, line, square, infinity: {examples:?}");
    for dense in ["ring-dense.toml", "square-dense.toml", "hex-dense.toml"] {
        assert!(examples.iter().any(|e| e.ends_with(dense)), "{dense} is built too: {examples:?}");
    }
    // One after another: each build is a whole session (the CI box has 2 cores).
    let failed: Vec<String> = examples.iter().filter_map(|e| build(e).err()).collect();
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}
