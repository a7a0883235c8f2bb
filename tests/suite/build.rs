//! `mamstm build` end to end on the simulator, through images and detection: a ring of 8 reaches
//! every site within the goal radius (every example structure: build_examples.rs); a block knocked off
//! mid-build is re-planned and the build still finishes; the same in lateral mode; bad input
//! gives one clear error line.
use crate::build_common;
use crate::spawn_common::Retry;

use mamstm::config::input::Input;
use mamstm::instrument::safety::Guarded;
use mamstm::instrument::sim::SimHandle;
use mamstm::learn::Agent;
use mamstm::session::Event;
use mamstm::session::record::StepRecord;
use mamstm::session::run::{Observer, Outcome, spawn_directed};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::Duration;

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Runs `mamstm build` headless in `dir`; (exit code, stdout, stderr).
fn build(dir: &Path, args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir)
        .stdin(std::process::Stdio::null())
        .arg("build")
        .args(args)
        .args(["--headless", "--fast", "--runs-dir", "runs"])
        .output_retry()
        .expect("run mamstm");
    (
        out.status.code(),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

/// The `{"build": …}` object of the last stdout line.
fn report(stdout: &str) -> Value {
    let last = stdout.lines().last().expect("a last line");
    let v: Value = serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {last}"));
    v["build"].clone()
}

/// Every site within the goal radius, and the run directory has the structure, plans and SVG.
fn assert_complete(dir: &Path, stdout: &str, n_sites: usize) -> Value {
    let b = report(stdout);
    let sites = b["sites"].as_array().unwrap();
    assert_eq!(sites.len(), n_sites);
    for s in sites {
        let e = s["error_nm"].as_f64().unwrap();
        assert!(e < 0.3, "site {} error {e} nm", s["site_nm"]);
    }
    assert_eq!(b["complete"], true);
    assert!(b["manipulations"].as_u64().unwrap() >= n_sites as u64);
    let run = crate::journal_common::only_run(&dir.join("runs"));
    let journal = std::fs::read_to_string(run.join("build.jsonl")).unwrap();
    let lines: Vec<Value> = journal.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert!(lines[0].get("structure").is_some());
    assert!(lines.iter().filter(|l| l.get("plan").is_some()).count() > n_sites);
    let svg = std::fs::read_to_string(run.join("build.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    assert_eq!(doc.descendants().filter(|n| n.attribute("class") == Some("site")).count(), n_sites);
    assert!(run.join("structure.toml").exists());
    let html = crate::report_html::check_report(&run);
    assert!(
        html.contains("Build complete") && html.contains("overview after manipulation"),
        "the build's report"
    );
    b
}

#[test]
fn a_ring_of_eight_is_built() {
    let dir = tempfile::tempdir().unwrap();
    let ring = repo("docs/structures/ring.toml");
    let input = repo("input.json");
    let (code, out, err) = build(dir.path(), &[ring.to_str().unwrap(), "--input", input.to_str().unwrap(), "--json"]);
    assert_eq!(code, Some(0), "{err}\n{out}");
    let b = assert_complete(dir.path(), &out, 8);
    assert!(
        b["manipulations_per_move"].as_array().unwrap().len() >= 8,
        "one entry per move that reached its site"
    );
    assert!(out.contains("build: plan 1: 0 of 8 sites filled"), "progress lines: {out}");
}

#[test]
fn the_least_clearance_depends_on_the_mode() {
    // 1.5 nm: above the default moiety's keep-out radius (1.25 nm), below where a drag starts
    // behind it (1.25 × 1.5 = 1.875 nm).
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("tight.toml");
    std::fs::write(&s, "clearance_nm = 1.5\nsites_nm = [[0, 0], [5, 0]]\n").unwrap();
    let vertical = repo("input.json");
    let (code, out, err) = build(
        dir.path(),
        &[s.to_str().unwrap(), "--input", vertical.to_str().unwrap(), "--max-steps", "0"],
    );
    assert_eq!(code, Some(3), "a dry run, not refused: {err}\n{out}");
    let lateral = repo("docs/environments/lateral.json");
    let (code, _, err) = build(dir.path(), &[s.to_str().unwrap(), "--input", lateral.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("tight.toml: clearance_nm = 1.5: allowed: at least 1.88 nm for lateral mode") && err.contains("offset_factor"),
        "{err}"
    );
}

#[test]
fn bad_input_is_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let input = repo("input.json");
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "sites_nm = [[0, 0], [1, 0]]\n").unwrap();
    let (code, out, err) = build(dir.path(), &[bad.to_str().unwrap(), "--input", input.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{out}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("bad.toml: sites_nm[1]") && err.contains("clearance_nm"), "{err}");
    std::fs::write(&bad, "sites_nm = [[0, 0], [30, 0]]\n").unwrap();
    let (code, _, err) = build(dir.path(), &[bad.to_str().unwrap(), "--input", input.to_str().unwrap()]);
    assert_eq!(code, Some(1));
    assert!(err.contains("sites_nm[1]") && err.contains("safety.area_nm"), "{err}");
    let ring = repo("docs/structures/ring.toml");
    let (code, _, err) = build(
        dir.path(),
        &[ring.to_str().unwrap(), "--input", input.to_str().unwrap(), "--scatter", "400"],
    );
    assert_eq!(code, Some(1));
    assert!(err.contains("--scatter 400") && err.lines().count() == 1, "{err}");
    // A site the tip cannot reach around without leaving the area (±20 nm, 1.25 nm offsets).
    std::fs::write(&bad, "sites_nm = [[19.5, 0]]\n").unwrap();
    let (code, _, err) = build(dir.path(), &[bad.to_str().unwrap(), "--input", input.to_str().unwrap()]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("bad.toml: sites_nm[0]") && err.contains("1.25 nm inside safety.area_nm"),
        "{err}"
    );
    // --svg is overwritten at the end: checked first, never the journal or an input.
    let args = |svg: &str| {
        vec![
            ring.to_str().unwrap().to_string(),
            "--input".into(),
            input.to_str().unwrap().into(),
            "--svg".into(),
            svg.into(),
        ]
    };
    for (svg, want) in [
        ("journal.jsonl", "allowed: a file name ending in .svg"),
        ("no/such/dir/x.svg", "does not exist"),
    ] {
        let a = args(svg);
        let (code, out, err) = build(dir.path(), &a.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(code, Some(1), "{svg}: {out}");
        assert!(err.contains(want) && err.lines().count() == 1, "{svg}: {err}");
        assert!(!err.contains("run "), "refused before a run directory is made: {err}");
    }
}

#[test]
fn an_impossible_order_is_reported_with_its_obstacle_not_looped_on() {
    // A tight ring (gaps 3.06 nm < 2 × clearance) filled first, then its centre: walled in. With
    // the order fixed, the build stops at the first move without a safe route (the centre, or a
    // ring site whose corridor a block waiting for a later site blocks) and names the obstacle.
    let dir = tempfile::tempdir().unwrap();
    let mut sites: Vec<String> = (0..8)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 8.0;
            format!("[{:.3}, {:.3}]", 4.0 * a.cos(), 4.0 * a.sin())
        })
        .collect();
    sites.push("[0.0, 0.0]".into());
    let file = dir.path().join("walled.toml");
    std::fs::write(
        &file,
        format!(
            "clearance_nm = 3.0\norder = [0, 1, 2, 3, 4, 5, 6, 7, 8]\nsites_nm = [{}]\n",
            sites.join(", ")
        ),
    )
    .unwrap();
    let input = repo("input.json");
    // Seed 4: no pulse knocks a block into the ring on the way (with some seeds one wanders inside
    // and the centre becomes reachable; the plan-level tests cover the logic without the physics).
    let args = [file.to_str().unwrap(), "--input", input.to_str().unwrap(), "--json", "--seed", "4"];
    let (code, out, err) = build(dir.path(), &args);
    assert_eq!(code, Some(3), "{err}\n{out}");
    let b = report(&out);
    let why = b["stopped"].as_str().unwrap();
    assert!(why.starts_with("no safe plan: site ") && why.contains("obstacle: the "), "{why}");
    assert_eq!(b["sites"][8]["filled"], false, "the walled-in centre stays open");
    let moves = b["moves"].as_array().unwrap().len() as u64;
    assert!(b["plans"].as_u64().unwrap() <= moves + 1, "one plan per move, then the stop: {b}");
    // The run's state says it stopped short, with the reason; the last event too.
    let run = err.lines().find_map(|l| l.strip_prefix("run directory: ")).expect("run dir on stderr");
    let status: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join(run).join("status.json")).unwrap()).unwrap();
    assert_eq!(status["state"], "stopped_short", "{status}");
    assert!(status["message"].as_str().unwrap().contains("no safe plan"), "{status}");
    assert!(out.contains("build stopped short: instrument in the safe state"), "{out}");
}

/// Collects the session's info lines; knocks a placed block off its site after the third
/// site is reached (the simulator's stand-in for a tip crash or a stray pulse).
struct Knock {
    sim: SimHandle,
    sites: Vec<(f64, f64)>,
    reached: usize,
    lines: Arc<Mutex<Vec<String>>>,
}

impl Observer for Knock {
    fn step(&mut self, _: &StepRecord, _: &Agent) -> Result<(), String> {
        Ok(())
    }
    fn event(&mut self, e: &Event) -> Result<(), String> {
        let Event::Info(line) = e else { return Ok(()) };
        self.lines.lock().unwrap().push(line.clone());
        if line.contains("reached in") {
            self.reached += 1;
            if self.reached == 3 {
                let mut w = self.sim.world();
                let on_site = |p: &mamstm::geom::Pose| self.sites.iter().any(|s| (s.0 - p.x).hypot(s.1 - p.y) < 0.3);
                let m = w.moieties.iter_mut().find(|m| on_site(&m.pose)).expect("a placed block");
                let r = m.pose.x.hypot(m.pose.y);
                (m.pose.x, m.pose.y) = (m.pose.x * (r + 3.5) / r, m.pose.y * (r + 3.5) / r);
            }
        }
        Ok(())
    }
    fn finish(&mut self, _: &[&Agent], _: &Outcome) -> Result<(), String> {
        Ok(())
    }
}

/// Builds a structure on the library API with a knock mid-build; returns the report, the
/// info lines and the outcome.
fn knocked_build(input: Input, structure: &str, seed: u64) -> (mamstm::assembly::report::BuildReport, Vec<String>, Outcome) {
    let build_common::Setup {
        inst,
        sim,
        director,
        report,
        cfg,
        sites,
        settings,
    } = build_common::setup(input, structure, seed, 1);
    let lines = Arc::new(Mutex::new(Vec::new()));
    let knock = Knock {
        sim,
        sites: sites.clone(),
        reached: 0,
        lines: lines.clone(),
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let outcome = rt.block_on(async {
        let inst = Guarded::new(inst, settings.safety.clone(), Duration::from_secs(5));
        let (handle, task) = spawn_directed(inst, cfg, knock, Some(Box::new(director)));
        let outcome = task.await.unwrap();
        drop(handle);
        outcome
    });
    let r = report.lock().unwrap().clone();
    let lines = lines.lock().unwrap().clone();
    (r, lines, outcome)
}

#[test]
fn a_block_knocked_off_mid_build_is_replanned_and_the_build_finishes() {
    let input = Input::load(&repo("input.json")).unwrap();
    let (r, lines, outcome) = knocked_build(input, "docs/structures/ring.toml", 5);
    assert_eq!(outcome, Outcome::Finished, "{lines:#?}");
    assert!(lines.iter().any(|l| l.contains("no longer filled (block knocked off)")), "{lines:#?}");
    assert!(r.complete, "{}", r.text());
    assert!(r.sites.iter().all(|s| s.error_nm.unwrap() < 0.3));
    assert!(
        r.moves.iter().filter(|m| m.reached).count() >= 9,
        "the knocked block was moved back: {:?}",
        r.moves
    );
}

/// input.json in lateral mode with a mask measured by `mamstm mask` on the simulator (the
/// default mask has z = 0.5 nm pairs, above the simulated pick-up height: blocks end on the tip;
/// issue 19). Written into `dir`; returns its path.
fn lateral_input(dir: &Path) -> PathBuf {
    let out = Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir)
        .args(["mask", "--seed", "9", "--out", "mask", "--input"])
        .arg(repo("input.json"))
        .output_retry()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut json: Value = serde_json::from_str(&std::fs::read_to_string(repo("input.json")).unwrap()).unwrap();
    json["mode"] = "lateral".into();
    json["mask"] = dir.join("mask/mask.json").display().to_string().into();
    let p = dir.join("lateral.json");
    std::fs::write(&p, json.to_string()).unwrap();
    p
}

#[test]
fn lateral_a_ring_is_built() {
    let dir = tempfile::tempdir().unwrap();
    let input = lateral_input(dir.path());
    let ring = repo("docs/structures/ring.toml");
    let (code, out, err) = build(dir.path(), &[ring.to_str().unwrap(), "--input", input.to_str().unwrap(), "--json"]);
    assert_eq!(code, Some(0), "{err}\n{out}");
    assert_complete(dir.path(), &out, 8);
}

#[test]
fn lateral_a_block_knocked_off_is_replanned_and_the_build_finishes() {
    let dir = tempfile::tempdir().unwrap();
    let input = Input::load(&lateral_input(dir.path())).unwrap();
    let (r, lines, outcome) = knocked_build(input, "docs/structures/ring.toml", 5);
    assert_eq!(outcome, Outcome::Finished, "{lines:#?}");
    assert!(lines.iter().any(|l| l.contains("no longer filled (block knocked off)")), "{lines:#?}");
    assert!(r.complete, "{}", r.text());
}
