//! The whole stack over the real protocol: the session drives the Nanonis TCP driver, which
//! talks over loopback to `mamstm sim-server`'s in-process server, backed by the simulator.

use mamstm::config::input::{InputFile, MaskFile, Mode};
use mamstm::config::settings::Settings;
use mamstm::instrument::nanonis::NanonisInstrument;
use mamstm::instrument::nanonis::commands::Command as Nc;
use mamstm::instrument::nanonis::dialect::{Dialect, SignalGen, TipRecLayout};
use mamstm::instrument::nanonis::server::SimServer;
use mamstm::instrument::safety::Guarded;
use mamstm::session::run::{MoietyPlan, NoObserver, Outcome, SessionConfig, spawn};
use mamstm::session::simulated::sim_instrument;
use std::time::Duration;

async fn run(mode: Mode, goals: Vec<(f64, f64)>, dialect: Dialect) -> Vec<mamstm::instrument::nanonis::server::Recorded> {
    let mut file = InputFile::default();
    if mode == Mode::Lateral {
        // Lateral mode needs a mask without the pick-up region (what `mamstm mask` measures):
        // the simulated moiety jumps onto the tip beyond z ≈ 0.43 nm.
        file.mask = MaskFile::Pairs(
            [-800.0, -700.0, 700.0, 800.0]
                .iter()
                .flat_map(|&v| [0.1, 0.2, 0.3].map(|z| [v, z]))
                .collect(),
        );
    }
    let mut input = file.validate(std::path::Path::new(".")).unwrap();
    input.raw.mode = mode;
    // The server simulates the controller's timing (moves at their speed, pulses their width):
    // short pulses and fast moves keep the test quick.
    input.raw.vertical.t_max_s = 0.005;
    input.raw.lateral.speed_nm_s = 10.0;
    let mut settings = Settings::default();
    settings.instrument.nanonis.move_speed_nm_s = 500.0;
    settings.safety.max_drag_speed_nm_s = 10.0;
    let plans = vec![MoietyPlan {
        position_nm: (0.0, 0.0),
        goals: goals.clone(),
    }];
    let sim = sim_instrument(&input, &settings, &plans, 11, false);
    let server = SimServer::start("127.0.0.1".parse().unwrap(), &[0, 0], sim, dialect, None).await.unwrap();
    let h = server.handle();
    let n = server.nanonis_settings();
    let timeout = Duration::from_secs(5);
    let inst = NanonisInstrument::connect(&n, timeout).await.unwrap();
    let cfg = SessionConfig {
        moieties: plans,
        max_steps: Some(400),
        seed: 5,
        ..SessionConfig::new(input.clone(), settings.clone())
    };
    let (mut handle, task) = spawn(Guarded::new(inst, settings.safety.clone(), timeout), cfg, NoObserver);
    let t0 = std::time::Instant::now();
    let snap = handle.wait_final().await;
    eprintln!("{mode:?}: {:?}", t0.elapsed());
    let outcome = task.await.unwrap();
    assert_eq!(outcome, Outcome::Finished, "{:?}", snap.status);
    assert_eq!(snap.counters.goals_reached as usize, goals.len());
    let truth = h.world().world().moieties[0].pose;
    let last = goals.last().unwrap();
    let err = (truth.x - last.0).hypot(truth.y - last.1);
    assert!(err < input.raw.goal.radius_nm + 0.05, "simulated moiety {err:.3} nm from the last goal");
    let recs = h.records();
    let drags = recs.iter().filter(|r| matches!(r.command, Some(Nc::FolMeXYPosSet { .. }))).count();
    let pulses = recs.iter().filter(|r| matches!(r.command, Some(Nc::BiasPulse { .. }))).count();
    match mode {
        Mode::Vertical => assert!(pulses >= snap.counters.manipulations as usize, "pulses {pulses}"),
        Mode::Lateral => assert!(pulses == 0 && drags > 0, "pulses {pulses}, moves {drags}"),
    }
    assert!(h.world().world().feedback, "feedback on at the end");
    eprintln!(
        "{mode:?}: {} manipulations over TCP, {} commands",
        snap.counters.manipulations,
        recs.len()
    );
    recs
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn vertical_session_over_tcp_reaches_its_goals() {
    run(Mode::Vertical, vec![(1.5, 0.0), (1.5, 1.5)], Dialect::of(SignalGen::Slots)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lateral_session_over_tcp_reaches_its_goals() {
    run(Mode::Lateral, vec![(2.0, 0.0), (2.0, 2.0)], Dialect::of(SignalGen::Slots)).await;
}

/// Issue 23: the shipped settings against a newer controller (real-time indexes, Z at 30 and the
/// current at 3, InSlotsGet refused) with continuous scan on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn vertical_session_rt_generation_with_continuous_scan_on() {
    let mut d = Dialect::of(SignalGen::Rt);
    d.continuous = true;
    let recs = run(Mode::Vertical, vec![(1.5, 0.0), (1.5, 1.5)], d).await;
    let off = recs
        .iter()
        .position(|r| matches!(r.command, Some(Nc::ScanPropsSet { continuous: 2, .. })));
    let first_scan = recs.iter().position(|r| matches!(r.command, Some(Nc::ScanAction { action: 0, .. })));
    assert!(off.is_some() && off < first_scan, "continuous scan switched off before the first frame");
    let grabs: Vec<u32> = recs
        .iter()
        .filter_map(|r| match r.command {
            Some(Nc::ScanFrameDataGrab { channel, .. }) => Some(channel),
            _ => None,
        })
        .collect();
    assert!(
        !grabs.is_empty() && grabs.iter().all(|c| *c == 30 || *c == 3),
        "grabs by real-time index: {grabs:?}"
    );
}

/// Lateral over a controller whose TipRec rows are samples, in the rt generation.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lateral_session_rt_generation_tiprec_rows_samples() {
    let mut d = Dialect::of(SignalGen::Rt);
    d.tiprec = TipRecLayout::RowsSamples;
    run(Mode::Lateral, vec![(2.0, 0.0), (2.0, 2.0)], d).await;
}
