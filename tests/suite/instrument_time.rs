//! Instrument time (issue 26): the simulator charges each operation its time, the same whether
//! it waits it out or not; a build's journal records, status.json and build-report.json add up,
//! and every scan the instrument made is counted once.
use mamstm::config::settings::SimSettings;
use mamstm::image::ScanFrame;
use mamstm::instrument::safety::Guarded;
use mamstm::instrument::sim::SimInstrument;
use mamstm::instrument::{Channel, DragSpec, Instrument, PulseSpec};
use mamstm::sim::ResponseModel;
use serde_json::Value;
use std::path::Path;
use std::time::Duration;

/// A frame, a scan, a move, a pulse and a drag on the simulator at `time_scale`; the ledger's
/// totals and the simulator's clock.
async fn operations(time_scale: f64) -> (mamstm::instrument::ledger::InstrumentTime, f64, usize) {
    let mut sim = SimInstrument::new(SimSettings::default(), ResponseModel::new(Default::default(), false), vec![], 1);
    sim.set_time_scale(time_scale);
    let h = sim.handle();
    let mut g = Guarded::new(sim, Default::default(), Duration::from_secs(5));
    g.set_frame(ScanFrame::square((0.0, 0.0), 6.0, 64)).await.unwrap();
    g.scan(Channel::Topography).await.unwrap();
    g.move_tip((2.0, 0.0), 10.0).await.unwrap();
    let p = PulseSpec {
        approach_nm: 0.1,
        bias_mv: 500.0,
        duration_s: 0.1,
        i_max_pa: 1000.0,
    };
    g.pulse(p).await.unwrap();
    let d = DragSpec {
        approach_nm: 0.1,
        bias_mv: 20.0,
        start_nm: (2.0, 2.0),
        end_nm: (4.0, 2.0),
        speed_nm_s: 2.0,
    };
    g.drag(d).await.unwrap();
    let tally = g.take_time();
    let clock = h.world().clock_s;
    assert!((tally.instrument_s - g.instrument_time().instrument_s).abs() < 1e-9);
    (g.instrument_time(), clock, tally.scans.len())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_simulator_charges_each_operation_the_same_fast_or_waiting() {
    let (fast, clock, scans) = operations(0.0).await;
    // 64 lines of 6 nm at 30 nm/s, forward and back (25.6 s), after 0.5 s of settling.
    assert!((fast.imaging_s - 26.1).abs() < 1e-9, "{fast:?}");
    assert_eq!((fast.scans, fast.pixels, scans), (1, 64 * 64, 1));
    // Move 2 nm at 10 nm/s; pulse 0.1 s + 2 × 0.2 s; drag: 2 nm to its start at 20 nm/s, 2 nm
    // at 2 nm/s, 2 × 0.2 s.
    let rest = 0.2 + (0.1 + 0.4) + (0.1 + 1.0 + 0.4);
    assert!((fast.instrument_s - fast.imaging_s - rest).abs() < 1e-3, "{fast:?}");
    assert!((fast.instrument_s - clock).abs() < 1e-9, "the ledger is the simulator's clock");
    // Waiting it out (scaled down: 28 s of instrument time in 3 ms) charges the same.
    let (waited, _, _) = operations(1e-4).await;
    assert!((waited.instrument_s - fast.instrument_s).abs() < 1e-9, "{waited:?} vs {fast:?}");
    assert_eq!(waited.scans, fast.scans);
}

/// A short build (the ring, 40 manipulations) with `config`; its run directory.
fn short_build(dir: &Path, config: &str) -> (Value, std::path::PathBuf) {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg = dir.join("mamstm.toml");
    std::fs::write(&cfg, config).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir)
        .stdin(std::process::Stdio::null())
        .arg("build")
        .arg(repo.join("docs/structures/ring.toml"))
        .args(["--headless", "--fast", "--json", "--max-steps", "40", "--runs-dir", "runs", "--config"])
        .arg(&cfg)
        .arg("--input")
        .arg(repo.join("input.json"))
        .output()
        .expect("run mamstm");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout
        .lines()
        .last()
        .unwrap_or_else(|| panic!("no output: {}", String::from_utf8_lossy(&out.stderr)));
    let v: Value = serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {last}"));
    let run = crate::journal_common::only_run(&dir.join("runs"));
    (v["build"].clone(), run)
}

/// The records' sums, status.json and build-report.json agree, and the scans counted are the
/// images the run kept (one file per scan).
fn check_accounting(build: &Value, run: &Path) -> (f64, f64, u64) {
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("no {k} in {v}"));
    let journal = std::fs::read_to_string(run.join("journal.jsonl")).unwrap();
    let recs: Vec<Value> = journal.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(recs.len() as u64, build["manipulations"].as_u64().unwrap());
    let (mut inst, mut img, mut scans) = (0.0, 0.0, 0u64);
    for r in &recs {
        let (i, m) = (f(r, "instrument_s"), f(r, "imaging_s"));
        let per_scan: f64 = r["scans"].as_array().unwrap().iter().map(|s| f(s, "s")).sum();
        assert!(m <= i + 1e-9 && m > 0.0, "a record's imaging is part of its time: {r}");
        assert!((per_scan - m).abs() < 1e-6, "its scans make its imaging time: {r}");
        (inst, img, scans) = (inst + i, img + m, scans + r["scans"].as_array().unwrap().len() as u64);
    }
    let status: Value = serde_json::from_str(&std::fs::read_to_string(run.join("status.json")).unwrap()).unwrap();
    let (recorded, rest) = (&status["instrument"], &status["unrecorded"]);
    assert!((f(recorded, "instrument_s") - inst).abs() < 1e-6 && (f(recorded, "imaging_s") - img).abs() < 1e-6);
    assert_eq!(recorded["scans"].as_u64().unwrap(), scans);
    let total_s = inst + f(rest, "instrument_s");
    let total_scans = scans + rest["scans"].as_u64().unwrap();
    assert!((f(build, "instrument_s") - total_s).abs() < 1e-6, "{build}");
    assert!((f(build, "imaging_s") - img - f(rest, "imaging_s")).abs() < 1e-6);
    assert!((f(build, "unrecorded_s") - f(rest, "instrument_s")).abs() < 1e-6);
    assert_eq!(build["scans"].as_u64().unwrap(), total_scans);
    let images = std::fs::read_dir(run.join("images")).unwrap().count() as u64;
    assert_eq!(images, total_scans, "one kept image per scan counted");
    (total_s, f(build, "imaging_s"), total_scans)
}

#[test]
fn a_build_s_records_status_and_report_add_up_with_either_strategy() {
    let mut per = Vec::new();
    for (name, config) in [("fixed", "[imaging]\nstrategy = \"fixed\"\n"), ("local (the default)", "")] {
        let t = tempfile::tempdir().unwrap();
        let (build, run) = short_build(t.path(), config);
        let (total, imaging, scans) = check_accounting(&build, &run);
        let n = build["manipulations"].as_f64().unwrap();
        eprintln!("ring, {name}: {n} manipulations, {total:.0} s instrument time, {imaging:.0} s imaging, {scans} scans");
        per.push(imaging / n);
    }
    assert!(per[1] < per[0], "the local strategy images less per manipulation: {per:?}");
}

/// `mamstm run` on the repository's input.json (the paper agent, the 10 nm square once) with
/// `config`, seed `seed`: (manipulations, imaging s, all goals reached).
fn square_run(dir: &Path, config: &str, seed: u32) -> (usize, f64, bool) {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = dir.join(format!("seed-{seed}-{}", config.len()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("mamstm.toml");
    std::fs::write(&cfg, config).unwrap();
    let runs = dir.join("runs");
    let (seed, input) = (seed.to_string(), repo.join("input.json"));
    let args = ["run", "--headless", "--fast", "--max-steps", "1000", "--seed", &seed, "--config"];
    let paths = [
        cfg.to_str().unwrap(),
        "--input",
        input.to_str().unwrap(),
        "--runs-dir",
        runs.to_str().unwrap(),
    ];
    let out = crate::journal_common::mamstm(&dir, &[&args[..], &paths[..]].concat());
    let stdout = String::from_utf8_lossy(&out.stdout);
    let run = crate::journal_common::only_run(&runs);
    let recs: Vec<Value> = std::fs::read_to_string(run.join("journal.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let imaging = recs.iter().map(|r| r["imaging_s"].as_f64().unwrap()).sum();
    (recs.len(), imaging, stdout.contains("all goals reached"))
}

/// Issue 26's target on three seeds (docs/build.md has ten): the local strategy, predicting where
/// the paper agent's manipulations leave the moiety, images at least 3× less per manipulation
/// than `fixed`, and every run still reaches every goal. Without the prediction it was 1.65×.
#[test]
fn the_local_strategy_images_three_times_less_for_the_paper_agent() {
    let t = tempfile::tempdir().unwrap();
    let (mut fixed, mut local) = ((0, 0.0), (0, 0.0));
    for seed in 1..=3 {
        let (n, img, done) = square_run(t.path(), "[imaging]\nstrategy = \"fixed\"\n", seed);
        assert!(done, "fixed, seed {seed}: not every goal reached");
        fixed = (fixed.0 + n, fixed.1 + img);
        let (n, img, done) = square_run(t.path(), "", seed);
        assert!(done, "local, seed {seed}: not every goal reached");
        local = (local.0 + n, local.1 + img);
    }
    let per = |(n, img): (usize, f64)| img / n as f64;
    eprintln!(
        "imaging per manipulation: fixed {:.2} s ({} manipulations), local {:.2} s ({})",
        per(fixed),
        fixed.0,
        per(local),
        local.0
    );
    assert!(per(fixed) >= 3.0 * per(local), "fixed {:.2} s vs local {:.2} s", per(fixed), per(local));
}
