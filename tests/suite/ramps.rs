//! Bias and setpoint go in steps on both instruments — imaging changes, drags, the safe state —
//! and every current a drag commands is within `safety.max_drag_current_pA` and the hard 100 nA
//! (issue 23 §10, §11). Checked on what reached the (simulated) controller.
use crate::spawn_common::Retry;

use mamstm::config::envelope::SafetySettings;
use mamstm::config::settings::Settings;
use mamstm::instrument::createc::transport::{Exchange, Value};
use mamstm::instrument::nanonis::NanonisInstrument;
use mamstm::instrument::nanonis::commands::Command;
use mamstm::instrument::nanonis::dialect::{Dialect, SignalGen};
use mamstm::instrument::nanonis::server::{Recorded, SimServer, default_sim};
use mamstm::instrument::safety::Guarded;
use mamstm::instrument::{DragSpec, Imaging, Instrument, InstrumentError};
use std::path::Path;
use std::time::Duration;

const STEP_MV: f64 = 20.0;
const RATIO: f64 = 1.26;

/// Every consecutive pair within the step (a small slack for f32 on the wire).
fn assert_stepped(what: &str, from: f64, values: &[f64], ok: impl Fn(f64, f64) -> bool) {
    assert!(!values.is_empty(), "{what}: nothing was set");
    let mut prev = from;
    for v in values {
        assert!(ok(prev, *v), "{what}: {prev} → {v} is one jump (all: {values:?})");
        prev = *v;
    }
}

fn bias_ok(a: f64, b: f64) -> bool {
    (a - b).abs() <= STEP_MV * 1.0001 + 1e-3
}

fn ratio_ok(a: f64, b: f64) -> bool {
    let r = (b / a).max(a / b);
    r <= RATIO * 1.0001
}

async fn nanonis() -> (SimServer, Guarded<NanonisInstrument>) {
    let srv = SimServer::start("127.0.0.1".parse().unwrap(), &[0, 0], default_sim(3), Dialect::of(SignalGen::Rt), None)
        .await
        .unwrap();
    let n = srv.nanonis_settings();
    let inst = NanonisInstrument::connect(&n, Duration::from_secs(2)).await.unwrap();
    let safety = SafetySettings {
        ramp_dwell_ms: 1,
        ..Default::default()
    };
    (srv, Guarded::new(inst, safety, Duration::from_secs(5)))
}

fn biases(recs: &[Recorded]) -> Vec<f64> {
    recs.iter()
        .filter_map(|r| match r.command {
            Some(Command::BiasSet { v }) => Some(v as f64 * 1e3),
            _ => None,
        })
        .collect()
}

fn setpoints(recs: &[Recorded]) -> Vec<f64> {
    recs.iter()
        .filter_map(|r| match r.command {
            Some(Command::ZCtrlSetpntSet { setpoint }) => Some(setpoint as f64 * 1e12),
            _ => None,
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nanonis_imaging_changes_and_drags_are_ramped_both_ways() {
    let (srv, mut g) = nanonis().await;
    let h = srv.handle();
    let before = g.imaging().await.unwrap();
    let n0 = h.records().len();
    g.set_imaging(Imaging {
        bias_mv: -600.0,
        setpoint_pa: 500.0,
    })
    .await
    .unwrap();
    let recs = h.records()[n0..].to_vec();
    let b = biases(&recs);
    assert_stepped("bias", before.bias_mv, &b, bias_ok);
    assert!((b.last().unwrap() + 600.0).abs() < 1e-3, "ends on the target: {b:?}");
    assert!(b.len() >= 35, "{} steps from {} to -600 mV", b.len(), before.bias_mv);
    assert_stepped("setpoint", before.setpoint_pa, &setpoints(&recs), ratio_ok);
    g.set_imaging(before).await.unwrap();

    // A drag: to its bias at constant height, and back, feedback off all the while.
    let n1 = h.records().len();
    g.move_tip((-1.0, 0.0), 10.0).await.unwrap();
    let d = DragSpec {
        approach_nm: 0.2,
        bias_mv: 700.0,
        start_nm: (-1.0, 0.0),
        end_nm: (-0.5, 0.0),
        speed_nm_s: 10.0,
    };
    g.drag(d).await.unwrap();
    let recs = h.records()[n1..].to_vec();
    let b = biases(&recs);
    assert_stepped("drag bias", before.bias_mv, &b, bias_ok);
    assert!(b.iter().any(|v| (*v - 700.0).abs() < 1e-3), "reached the drag bias: {b:?}");
    let off = recs.iter().position(|r| r.command == Some(Command::ZCtrlOnOffSet { on: 0 })).unwrap();
    let on = recs.iter().rposition(|r| r.command == Some(Command::ZCtrlOnOffSet { on: 1 })).unwrap();
    let sets: Vec<usize> = (0..recs.len())
        .filter(|&k| matches!(recs[k].command, Some(Command::BiasSet { .. })))
        .collect();
    assert!(sets.iter().all(|&k| off < k && k < on), "every bias step with feedback off");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nanonis_safe_state_after_an_abort_mid_drag_ramps_the_bias_back_before_feedback() {
    let (srv, mut g) = nanonis().await;
    let h = srv.handle();
    let im = g.imaging().await.unwrap();
    g.move_tip((-1.0, 0.0), 10.0).await.unwrap();
    let d = DragSpec {
        approach_nm: 0.2,
        bias_mv: -800.0,
        start_nm: (-1.0, 0.0),
        end_nm: (2.0, 0.0),
        speed_nm_s: 5.0,
    };
    let n0 = h.records().len();
    assert!(
        tokio::time::timeout(Duration::from_millis(400), g.drag(d)).await.is_err(),
        "the drag ended before the abort"
    );
    g.safe_state().await.unwrap();
    let recs = h.records()[n0..].to_vec();
    let b = biases(&recs);
    assert_stepped("bias after the abort", im.bias_mv, &b, bias_ok);
    assert!((b.last().unwrap() - im.bias_mv).abs() < 1e-3, "{b:?}");
    let last_set = recs.iter().rposition(|r| matches!(r.command, Some(Command::BiasSet { .. }))).unwrap();
    let on = recs.iter().rposition(|r| r.command == Some(Command::ZCtrlOnOffSet { on: 1 })).unwrap();
    assert!(last_set < on, "feedback comes on after the bias is back");
    assert!(h.world().world().feedback);
}

#[test]
fn ramp_and_drag_current_settings_are_bounded() {
    let check_text = |text: String| {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.toml");
        std::fs::write(&p, text).unwrap();
        Settings::load(&p, true).map(|_| ()).map_err(|e| e.to_string())
    };
    // The CreaTec drag cap had no upper bound (1e12 pA was accepted).
    let e = check_text("[instrument.createc]\nmax_latman_setpoint_pA = 1e12\n".into()).unwrap_err();
    assert!(e.contains("instrument.createc.max_latman_setpoint_pA") && e.contains("100000"), "{e}");
    let check = |extra: &str| {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.toml");
        std::fs::write(&p, format!("[safety]\n{extra}\n")).unwrap();
        Settings::load(&p, true).map(|_| ()).map_err(|e| e.to_string())
    };
    let e = check("max_drag_current_pA = 1e12").unwrap_err();
    assert!(e.contains("safety.max_drag_current_pA") && e.contains("100000"), "{e}");
    assert!(check("max_bias_step_mV = 0").unwrap_err().contains("1 … 1000 mV"));
    assert!(check("max_setpoint_ratio_per_step = 1.0").unwrap_err().contains("> 1 and <= 10"));
    assert!(check("ramp_dwell_ms = 5000").unwrap_err().contains("0 … 1000 ms"));
    check("max_drag_current_pA = 20000.0\nmax_bias_step_mV = 50\nramp_dwell_ms = 0").unwrap();
}

fn rehearse(dir: &Path, config: &str, input: &Path) -> std::process::Output {
    std::fs::write(dir.join("c.toml"), config).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let goals = root.join("tests/fixtures/goals/one_goal.toml");
    std::process::Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir)
        .stdin(std::process::Stdio::null())
        .args([
            "run",
            "--headless",
            "--fast",
            "--config",
            "c.toml",
            "--runs-dir",
            "runs",
            "--max-steps",
            "400",
            "--record",
            "stmafm.jsonl",
        ])
        .arg("--input")
        .arg(input)
        .arg("--goals")
        .arg(goals)
        .output_retry()
        .unwrap()
}

/// The values `setp` wrote to `key`, in order.
fn written(calls: &[Exchange], key: &str) -> Vec<f64> {
    calls
        .iter()
        .filter(|c| c.name == "setp" && c.args.first() == Some(&Value::Str(key.into())))
        .filter_map(|c| c.args.get(1).and_then(|v| v.as_f64()))
        .collect()
}

/// Issue 23's done-when: the transcript of a CreaTec rehearsal shows every bias and setpoint
/// change ramped and every lateral-manipulation setpoint within the drag-current limit and 100 nA.
#[test]
fn createc_rehearsal_transcript_shows_ramps_and_bounded_drag_currents() {
    let dir = tempfile::tempdir().unwrap();
    let config = "[instrument]\nkind = \"createc\"\n[instrument.createc]\ntransport = \"fake\"\npoll_ms = 10\n\
                  [safety]\nramp_dwell_ms = 0\nmax_drag_current_pA = 30000.0\n[imaging]\n";
    // Lateral mode: drags with their latman setpoints; a changed imaging bias at start.
    let input = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("input.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&input).unwrap();
    v["mode"] = "lateral".into();
    std::fs::write(dir.path().join("lateral.json"), v.to_string()).unwrap();
    let out = rehearse(dir.path(), config, &dir.path().join("lateral.json"));
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.path().join("stmafm.jsonl")).unwrap();
    let calls: Vec<Exchange> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let bias: Vec<f64> = written(&calls, "SCAN.BIASVOLTAGE.VOLT").iter().map(|v| v * 1e3).collect();
    if let Some(first) = bias.first() {
        assert_stepped("SCAN.BIASVOLTAGE", *first, &bias, bias_ok);
    }
    let sp: Vec<f64> = written(&calls, "SCAN.SETPOINT.AMPERE").iter().map(|v| v * 1e12).collect();
    if let Some(first) = sp.first() {
        assert_stepped("SCAN.SETPOINT", *first, &sp, ratio_ok);
    }
    let latman: Vec<f64> = written(&calls, "LATMAN.SETPOINT.AMPERE").iter().map(|v| v * 1e12).collect();
    // The configured 30 nA is below the hard 100 nA; every latman setpoint within it.
    assert!(!latman.is_empty() && latman.iter().all(|i| *i <= 30000.0), "latman setpoints {latman:?}");
    eprintln!(
        "rehearsal: {} calls, {} bias writes, {} latman setpoints",
        calls.len(),
        bias.len(),
        latman.len()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_drag_needing_more_current_than_the_envelope_allows_is_refused_before_anything_is_sent() {
    use mamstm::instrument::createc::CreatecInstrument;
    use mamstm::instrument::createc::fake::FakeStmafm;
    let input = mamstm::config::input::Input::paper();
    let plans = vec![mamstm::session::run::MoietyPlan {
        position_nm: (0.0, 0.0),
        goals: vec![(1.0, 0.0)],
    }];
    let sim = mamstm::session::simulated::sim_instrument(&input, &Settings::default(), &plans, 3, false);
    let fake = FakeStmafm::new(sim, 10.0);
    let inst = CreatecInstrument::connect(fake, &Default::default()).await.unwrap();
    let safety = SafetySettings {
        max_drag_current_pA: 1000.0,
        ..Default::default()
    };
    let mut g = Guarded::new(inst, safety, Duration::from_secs(5));
    let d = DragSpec {
        approach_nm: 0.3, // 50 pA · exp(6) ≈ 20 nA
        bias_mv: 100.0,
        start_nm: (-1.0, 0.0),
        end_nm: (0.0, 0.0),
        speed_nm_s: 5.0,
    };
    let e = g.drag(d).await.unwrap_err();
    assert!(
        matches!(&e, InstrumentError::OutOfLimits(m) if m.contains("safety.max_drag_current_pA = 1000")),
        "{e}"
    );
}

/// The transcript of one CreaTec instrument as a list of exchanges.
fn transcript(path: &Path) -> Vec<Exchange> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// The values a `setp` / `setparam` call wrote to `key`.
fn written_any(calls: &[Exchange], key: &str) -> Vec<f64> {
    calls
        .iter()
        .filter(|c| (c.name == "setp" || c.name == "setparam") && c.args.first() == Some(&Value::Str(key.into())))
        .filter_map(|c| c.args.get(1).and_then(|v| v.as_f64()))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn createc_imaging_changes_are_ramped_in_both_apis() {
    use mamstm::config::createc::{CreatecApi, CreatecSettings};
    use mamstm::instrument::createc::CreatecInstrument;
    use mamstm::instrument::createc::fake::FakeStmafm;
    use mamstm::instrument::createc::transport::Recorder;
    for (api, bias_key, bias_mv_per_unit, sp_key) in [
        (CreatecApi::Getp, "SCAN.BIASVOLTAGE.VOLT", 1e3, "SCAN.SETPOINT.AMPERE"),
        (CreatecApi::Legacy, "Biasvolt.[mV]", 1.0, "FBLogIset"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let input = mamstm::config::input::Input::paper();
        let plans = vec![mamstm::session::run::MoietyPlan {
            position_nm: (0.0, 0.0),
            goals: vec![(1.0, 0.0)],
        }];
        let sim = mamstm::session::simulated::sim_instrument(&input, &Settings::default(), &plans, 3, false);
        let path = dir.path().join("t.jsonl");
        let t = Recorder::create(FakeStmafm::new(sim, 10.0), &path).unwrap();
        let s = CreatecSettings {
            api,
            accept_stmafm_settings: true,
            ..Default::default()
        };
        let inst = CreatecInstrument::connect(t, &s).await.unwrap();
        let safety = SafetySettings {
            ramp_dwell_ms: 0,
            ..Default::default()
        };
        let mut g = Guarded::new(inst, safety, Duration::from_secs(5));
        let before = g.imaging().await.unwrap();
        g.set_imaging(Imaging {
            bias_mv: -500.0,
            setpoint_pa: 400.0,
        })
        .await
        .unwrap();
        g.set_imaging(before).await.unwrap();
        drop(g);
        let calls = transcript(&path);
        let b: Vec<f64> = written_any(&calls, bias_key).iter().map(|v| v * bias_mv_per_unit).collect();
        assert!(b.len() >= 2 * 30, "{api:?}: {} bias writes", b.len());
        assert_stepped(&format!("{api:?} bias"), before.bias_mv, &b, bias_ok);
        let sp = written_any(&calls, sp_key);
        assert!(sp.len() >= 2 * 9, "{api:?}: {} setpoint writes", sp.len());
        if api == CreatecApi::Getp {
            let pa: Vec<f64> = sp.iter().map(|a| a * 1e12).collect();
            assert_stepped("getp setpoint", before.setpoint_pa, &pa, ratio_ok);
        }
    }
}
