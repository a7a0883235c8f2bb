//! Mixed species (the paper's Fig 1: Ag adatoms and H₂Pc molecules), end to end on the
//! simulator through images and detection: each species on its own sites (checked against the
//! simulator's ground truth, not the build's own report), each with its own agent, mask and mode
//! (vertical, lateral, or one of each), a resume that gives every species its table back, and
//! one clear line for inputs that cannot make a mixed build.
use crate::build_common;
use crate::spawn_common::Retry;

use mamstm::instrument::safety::Guarded;
use mamstm::session::run::{NoObserver, Outcome, spawn_directed};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Runs `mamstm build` headless with JSON lines in `dir`; (exit code, stdout, stderr).
fn build(dir: &Path, args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir)
        .stdin(std::process::Stdio::null())
        .arg("build")
        .args(args)
        .args(["--headless", "--fast", "--json", "--runs-dir", "runs", "--input"])
        .arg(repo("input.json"))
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
    serde_json::from_str::<Value>(last).unwrap_or_else(|e| panic!("{e}: {last}"))["build"].clone()
}

/// The one run directory under `dir/runs`.
fn run_dir(dir: &Path) -> PathBuf {
    std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .flatten()
        .find(|e| e.path().is_dir())
        .unwrap()
        .path()
}

/// fig1.toml beside copies of its species' inputs, each species in the mode given.
fn fig1_with_modes(dir: &Path, ag: &str, h2pc: &str) -> PathBuf {
    for (src, name, mode) in [("docs/structures/adatom.json", "ag.json", ag), ("input.json", "h2pc.json", h2pc)] {
        let mut v: Value = serde_json::from_str(&std::fs::read_to_string(repo(src)).unwrap()).unwrap();
        v["mode"] = mode.into();
        std::fs::write(dir.join(name), v.to_string()).unwrap();
    }
    let s = std::fs::read_to_string(repo("docs/structures/fig1.toml")).unwrap();
    let s = s.replace("Ag = \"adatom.json\"", "Ag = \"ag.json\"\nH2Pc = \"h2pc.json\"");
    assert!(s.contains("h2pc.json"));
    let p = dir.join("fig1-modes.toml");
    std::fs::write(&p, s).unwrap();
    p
}

/// Every site filled within the goal radius, and the JSON names each site's species.
fn assert_complete_mixed(b: &Value) {
    let sites = b["sites"].as_array().unwrap();
    assert_eq!(sites.len(), 11);
    for s in sites {
        assert!(s["error_nm"].as_f64().unwrap() < 0.3, "{s}");
        assert!(s["species"] == "Ag" || s["species"] == "H2Pc", "{s}");
    }
    assert_eq!(b["complete"], true, "{b}");
}

#[test]
fn each_species_ends_on_its_own_sites_in_the_simulators_ground_truth() {
    let b = build_common::setup_mixed("docs/structures/fig1.toml", 1);
    let site_species = mamstm::assembly::Structure::load(&repo("docs/structures/fig1.toml"))
        .unwrap()
        .site_species;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let outcome = rt.block_on(async {
        let inst = Guarded::new(b.inst, b.settings.safety.clone(), Duration::from_secs(5));
        let (_h, task) = spawn_directed(inst, b.cfg, NoObserver, Some(Box::new(b.director)));
        task.await.unwrap()
    });
    assert_eq!(outcome, Outcome::Finished);
    let r = b.report.lock().unwrap().clone();
    assert!(r.complete, "{}", r.text());
    // Ground truth: the simulated moiety on each site is of the site's species.
    let w = b.sim.world();
    for (i, s) in b.sites.iter().enumerate() {
        let on = w
            .moieties
            .iter()
            .filter(|m| m.on_surface)
            .min_by(|a, c| (a.pose.x - s.0).hypot(a.pose.y - s.1).total_cmp(&(c.pose.x - s.0).hypot(c.pose.y - s.1)))
            .unwrap();
        let d = (on.pose.x - s.0).hypot(on.pose.y - s.1);
        assert!(d < 0.3, "site {i}: nearest moiety {d:.2} nm away");
        assert_eq!(on.species, site_species[i], "site {i} holds a block of the wrong species");
        let geometry = if on.species == 0 { (0.7, true) } else { (1.5, false) };
        assert_eq!((on.length_nm, on.isotropic), geometry, "species {}: its own geometry", on.species);
    }
}

#[test]
fn a_lateral_mixed_build_finishes_with_one_lateral_agent_per_species() {
    let dir = tempfile::tempdir().unwrap();
    let s = fig1_with_modes(dir.path(), "lateral", "lateral");
    let (code, out, err) = build(dir.path(), &[s.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{err}\n{out}");
    assert_complete_mixed(&report(&out));
    let cp: Value = serde_json::from_slice(&std::fs::read(run_dir(dir.path()).join("checkpoint.json")).unwrap()).unwrap();
    let files: Vec<&str> = cp["tables"].as_array().unwrap().iter().map(|t| t["file"].as_str().unwrap()).collect();
    assert!(files.iter().any(|f| f.starts_with("q-lateral-")), "{files:?}");
    assert!(files.iter().any(|f| f.starts_with("q-s1-lateral-")), "{files:?}");
}

#[test]
fn one_mode_per_species_and_a_resume_gives_each_its_table_back() {
    let dir = tempfile::tempdir().unwrap();
    let s = fig1_with_modes(dir.path(), "vertical", "lateral");
    let (code, out, err) = build(dir.path(), &[s.to_str().unwrap(), "--max-steps", "120"]);
    assert_eq!(code, Some(3), "stopped at --max-steps: {err}\n{out}");
    let run = run_dir(dir.path());
    // The run keeps each species' input, masks as pairs, so the resume reads nothing outside it.
    assert!(run.join("input.json").is_file() && run.join("input-s1.json").is_file());
    std::fs::remove_file(dir.path().join("ag.json")).unwrap();
    std::fs::remove_file(dir.path().join("h2pc.json")).unwrap();
    let (code, out, err) = build(dir.path(), &["--resume", run.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{err}\n{out}");
    assert_complete_mixed(&report(&out));
    let text = std::fs::read_to_string(run.join("journal.jsonl")).unwrap();
    let recs: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let ns: Vec<u64> = recs.iter().map(|r| r["n"].as_u64().unwrap()).collect();
    assert_eq!(
        ns,
        (1..=recs.len() as u64).collect::<Vec<_>>(),
        "one journal, consecutive across the resume"
    );
    // Species 0 (Ag) pulses, species 1 (H2Pc) drags: each record's mode is its species'.
    for r in &recs {
        let species = r["species"].as_u64().unwrap_or(0);
        let want = if species == 0 { "vertical" } else { "lateral" };
        assert_eq!(r["mode"], want, "record {}", r["n"]);
    }
    assert!(
        recs.iter().any(|r| r["n"].as_u64() > Some(120) && r["species"] == 1),
        "H2Pc moved after the resume"
    );
    let events = std::fs::read_to_string(run.join("events.jsonl")).unwrap();
    assert!(!events.contains("disagree"), "replayed tables match the journal");
}

#[test]
fn inputs_that_cannot_make_a_mixed_build_are_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let fig1 = std::fs::read_to_string(repo("docs/structures/fig1.toml")).unwrap();
    let with = |name: &str, edit: &dyn Fn(&mut Value)| -> PathBuf {
        let mut v: Value = serde_json::from_str(&std::fs::read_to_string(repo("docs/structures/adatom.json")).unwrap()).unwrap();
        edit(&mut v);
        std::fs::write(d.join(format!("{name}.json")), v.to_string()).unwrap();
        let p = d.join(format!("{name}.toml"));
        std::fs::write(&p, fig1.replace("adatom.json", &format!("{name}.json"))).unwrap();
        p
    };
    let cases = [
        (
            with("radius", &|v| v["goal"]["radius_nm"] = 0.5.into()),
            "inputs.Ag: goal.radius_nm = 0.5: allowed: 0.3",
        ),
        (
            with("same", &|v| {
                v["moiety"] = serde_json::json!({"length_nm": 1.5, "width_nm": 1.0, "isotropic": false})
            }),
            "Ag",
        ),
    ];
    for (structure, want) in &cases {
        let (code, out, err) = build(d, &[structure.to_str().unwrap()]);
        assert_eq!(code, Some(1), "{out}");
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(lines.len(), 1, "one line: {err}");
        assert!(lines[0].contains(want), "{want:?} in {err}");
    }
    let (_, _, err) = build(d, &[cases[1].0.to_str().unwrap()]);
    assert!(err.contains("H2Pc") && err.contains("inputs"), "both species named: {err}");
    let q = d.join("q.bin");
    std::fs::write(&q, b"x").unwrap();
    let (code, _, err) = build(d, &[repo("docs/structures/fig1.toml").to_str().unwrap(), "--load-q", q.to_str().unwrap()]);
    assert_eq!(code, Some(1));
    assert!(err.contains("--load-q") && err.contains("one species"), "{err}");
}
