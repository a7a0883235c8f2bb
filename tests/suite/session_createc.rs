//! The whole session through the CreaTec driver: the session drives `CreatecInstrument`, which
//! talks to the fake STMAFM (both API generations), backed by the simulator.

use mamstm::config::createc::{CreatecApi, CreatecSettings};
use mamstm::config::input::{InputFile, MaskFile, Mode};
use mamstm::config::settings::Settings;
use mamstm::instrument::createc::CreatecInstrument;
use mamstm::instrument::createc::fake::FakeStmafm;
use mamstm::instrument::createc::replay::Replay;
use mamstm::instrument::createc::transport::Recorder;
use mamstm::instrument::safety::Guarded;
use mamstm::session::run::{MoietyPlan, NoObserver, Outcome, SessionConfig, spawn};
use mamstm::session::simulated::sim_instrument;
use std::path::Path;
use std::time::Duration;

fn setup(mode: Mode, goals: &[(f64, f64)]) -> (mamstm::config::input::Input, Settings, SessionConfig) {
    let mut file = InputFile::default();
    if mode == Mode::Lateral {
        // Without the pick-up region (what `mamstm mask` measures): the simulated moiety jumps
        // onto the tip beyond z ≈ 0.43 nm.
        file.mask = MaskFile::Pairs(
            [-800.0, -700.0, 700.0, 800.0]
                .iter()
                .flat_map(|&v| [0.1, 0.2, 0.3].map(|z| [v, z]))
                .collect(),
        );
    }
    let mut input = file.validate(Path::new(".")).unwrap();
    input.raw.mode = mode;
    let settings = Settings::default();
    let cfg = SessionConfig {
        moieties: vec![MoietyPlan {
            position_nm: (0.0, 0.0),
            goals: goals.to_vec(),
        }],
        max_steps: Some(400),
        seed: 5,
        ..SessionConfig::new(input.clone(), settings.clone())
    };
    (input, settings, cfg)
}

fn createc(api: CreatecApi) -> CreatecSettings {
    CreatecSettings {
        api,
        poll_ms: 10,
        // The legacy API cannot write the pulse length, drag speed and drag feedback.
        accept_stmafm_settings: api == CreatecApi::Legacy,
        ..Default::default()
    }
}

async fn run(mode: Mode, api: CreatecApi, goals: Vec<(f64, f64)>) {
    let (input, settings, cfg) = setup(mode, &goals);
    let s = createc(api);
    let fake = FakeStmafm::new(sim_instrument(&input, &settings, &cfg.moieties, 11, false), s.kappa_per_nm);
    let h = fake.handle();
    let inst = CreatecInstrument::connect(fake, &s).await.unwrap();
    let (mut handle, task) = spawn(Guarded::new(inst, settings.safety.clone(), Duration::from_secs(5)), cfg, NoObserver);
    let snap = handle.wait_final().await;
    let outcome = task.await.unwrap();
    assert_eq!(outcome, Outcome::Finished, "{mode:?} {api:?}: {:?}", snap.status);
    assert_eq!(snap.counters.goals_reached as usize, goals.len());
    // STMAFM manipulates at pixels of the current frame: after the local strategy's 3 nm frame a
    // tip position 2 nm away was outside it and refused, until the driver gave such a
    // manipulation a frame of its own.
    assert_eq!(snap.counters.refusals, 0, "{mode:?} {api:?}: refused manipulations");
    let truth = h.world.world().moieties[0].pose;
    let last = goals.last().unwrap();
    let err = (truth.x - last.0).hypot(truth.y - last.1);
    assert!(err < input.raw.goal.radius_nm + 0.05, "simulated moiety {err:.3} nm from the last goal");
    let calls = h.calls();
    let count = |c: &str| calls.iter().filter(|x| x.as_str() == c).count();
    let (pulse, scan) = match api {
        CreatecApi::Getp => ("setp TIP-FORM.CMD.START", "setp STMAFM.BTN.START"),
        CreatecApi::Legacy => ("btn_tipform", "scanstart"),
    };
    let n = snap.counters.manipulations as usize;
    match mode {
        Mode::Vertical => assert!(count(pulse) == n && count("latmanip") == 0, "{pulse}: {}", count(pulse)),
        Mode::Lateral => assert!(count(pulse) == 0 && count("latmanip") == n, "latmanip: {}", count("latmanip")),
    }
    assert!(count(scan) > n, "one scan per manipulation at least: {}", count(scan));
    assert!(h.world.world().feedback, "feedback on at the end");
    eprintln!("{mode:?} {api:?}: {n} manipulations, {} STMAFM calls", calls.len());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn vertical_session_through_createc_getp_reaches_its_goals() {
    run(Mode::Vertical, CreatecApi::Getp, vec![(1.5, 0.0), (1.5, 1.5)]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lateral_session_through_createc_getp_reaches_its_goals() {
    run(Mode::Lateral, CreatecApi::Getp, vec![(2.0, 0.0), (2.0, 2.0)]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn vertical_session_through_createc_legacy_reaches_its_goals() {
    run(Mode::Vertical, CreatecApi::Legacy, vec![(1.5, 0.0), (1.5, 1.5)]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lateral_session_through_createc_legacy_reaches_its_goals() {
    run(Mode::Lateral, CreatecApi::Legacy, vec![(2.0, 0.0), (2.0, 2.0)]).await;
}

/// Records a lateral session over the fake, then replays the transcript strictly: the same
/// session (same seed) must make exactly the recorded calls and end the same way.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_recorded_session_replays_call_for_call() {
    let goals = vec![(2.0, 0.0)];
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("stmafm.jsonl");
    let s = createc(CreatecApi::Getp);
    let recorded = {
        let (input, settings, cfg) = setup(Mode::Lateral, &goals);
        let fake = FakeStmafm::new(sim_instrument(&input, &settings, &cfg.moieties, 11, false), s.kappa_per_nm);
        let inst = CreatecInstrument::connect(Recorder::create(fake, &path).unwrap(), &s).await.unwrap();
        let (mut handle, task) = spawn(Guarded::new(inst, settings.safety.clone(), Duration::from_secs(5)), cfg, NoObserver);
        let snap = handle.wait_final().await;
        assert_eq!(task.await.unwrap(), Outcome::Finished);
        snap.counters
    };
    assert!(
        Recorder::create(
            FakeStmafm::new(sim_instrument(&setup(Mode::Lateral, &goals).0, &Settings::default(), &[], 1, false), 10.0),
            &path
        )
        .is_err(),
        "an existing transcript is never overwritten"
    );
    let (_, settings, cfg) = setup(Mode::Lateral, &goals);
    let replay = Replay::load(&path).unwrap();
    let total = replay.remaining();
    let inst = CreatecInstrument::connect(replay, &s).await.unwrap();
    let (mut handle, task) = spawn(Guarded::new(inst, settings.safety.clone(), Duration::from_secs(5)), cfg, NoObserver);
    let snap = handle.wait_final().await;
    assert_eq!(task.await.unwrap(), Outcome::Finished, "{:?}", snap.status);
    assert_eq!(snap.counters.manipulations, recorded.manipulations);
    assert_eq!(snap.counters.goals_reached, recorded.goals_reached);
    assert!(total > 50, "a session is many calls: {total}");
}

/// The Action Space Mask sweep (paper section 1.4) through the CreaTec driver: its verdicts are
/// the simulator's model regions, so (v, z) reach the moiety through the latman setpoint mapping.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_mask_sweep_runs_through_the_createc_driver() {
    use mamstm::asm::{Headless, MaskPlan, measure_mask, rig::simulated};
    use mamstm::config::mask_file::Verdict;
    use mamstm::instrument::sim::SimInstrument;
    use mamstm::sim::model::ResponseModel;
    let mut input = mamstm::config::input::Input::paper();
    input.raw.simulation.lateral.drop_probability = 0.0;
    let settings = Settings::default();
    let mut plan = MaskPlan::from_input(&input, &settings, 5.0);
    // The simulator's own set-up places the moiety; the same world goes behind the fake STMAFM.
    let (_, placed) = simulated(&input, &settings, &mut plan, 1);
    let moieties = placed.world().moieties.clone();
    let model = ResponseModel::new(input.raw.simulation.clone(), input.raw.moiety.isotropic);
    let sim = SimInstrument::new(settings.instrument.sim.clone(), model, moieties, 1);
    let s = CreatecSettings {
        // The grid reaches z = 0.5 nm: with κ = 6 /nm that is 50 pA · exp(6) ≈ 20 nA, inside
        // safety.max_drag_current_pA (κ = 10 /nm would need 1.1 µA, which the envelope refuses).
        kappa_per_nm: 6.0,
        ..createc(CreatecApi::Getp)
    };
    let fake = FakeStmafm::new(sim, s.kappa_per_nm);
    let h = fake.handle();
    let inst = CreatecInstrument::connect(fake, &s).await.unwrap();
    let mut inst = Guarded::new(inst, settings.safety.clone(), Duration::from_secs(5));
    let mut hooks = Headless {
        redeposit: Some((std::sync::Arc::new(h.world.clone()), 0)),
        ..Headless::default()
    };
    let doc = measure_mask(&mut inst, &plan, &mut hooks).await.expect("sweep");
    assert_eq!(doc.pairs.len(), 17 * 11);
    assert!(doc.stopped.is_none(), "{:?}", doc.stopped);
    let mut judged = 0;
    for p in &doc.pairs {
        // As tests/asm_sweep.rs: the model moves the moiety above |v| = 700 − 1000·z mV and picks
        // it up from z ≈ 0.43 nm; pairs near a boundary are not judged.
        let excess = p.v_mV.abs() - (700.0 - 1000.0 * p.z_nm);
        if p.z_nm >= 0.5 - 1e-9 {
            assert!(matches!(p.verdict, Verdict::PickedUp | Verdict::NotMeasured), "{p:?}");
        } else if p.z_nm <= 0.36 && excess.abs() >= 60.0 {
            let want = if excess > 0.0 { Verdict::Moved } else { Verdict::Unchanged };
            assert_eq!(p.verdict, want, "{p:?}");
            judged += 1;
        }
    }
    assert!(judged > 50, "{judged} pairs judged");
    let drags = h.calls().iter().filter(|c| c.as_str() == "latmanip").count();
    assert_eq!(drags, hooks.drags.len(), "every drag of the sweep was a latmanip");
    assert!(h.world.world().feedback, "feedback on at the end");
    eprintln!(
        "mask sweep through CreaTec: {} pairs, {drags} drags, {} STMAFM calls",
        doc.pairs.len(),
        h.calls().len()
    );
}
