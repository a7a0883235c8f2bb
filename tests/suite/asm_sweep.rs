//! The Action Space Mask routine end to end on the simulator: scans, detection, drags, verdicts,
//! the written files, the safety envelope and the stop at a pick-up on a non-simulator.
use crate::spawn_common::Retry;

use mamstm::asm::{AsmError, Headless, MaskHooks, MaskPlan, Pickup, PickupAction, Progress, measure_mask, output, rig::simulated};
use mamstm::config::input::Input;
use mamstm::config::mask_file::{MaskFileDoc, Verdict, moved_pairs};
use mamstm::config::settings::Settings;
use mamstm::instrument::safety::Guarded;
use mamstm::instrument::sim::{SimCall, SimHandle, SimInstrument};
use mamstm::session::snapshot::MaskCell;
use std::ops::ControlFlow;
use std::time::Instant;

/// The paper's input with the simulator's part-way drops switched off (so a pair's verdict is
/// decided by the (v, z) regions alone) unless `drops`.
fn input(drops: bool) -> Input {
    let mut input = Input::paper();
    if !drops {
        input.raw.simulation.lateral.drop_probability = 0.0;
    }
    input
}

fn setup(input: &Input, settings: &Settings, seed: u64) -> (Guarded<SimInstrument>, SimHandle, MaskPlan) {
    let mut plan = MaskPlan::from_input(input, settings, 5.0);
    let (inst, handle) = simulated(input, settings, &mut plan, seed);
    (inst, handle, plan)
}

fn run(inst: &mut Guarded<SimInstrument>, plan: &MaskPlan, hooks: &mut impl MaskHooks) -> Result<MaskFileDoc, AsmError> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_time().build().unwrap();
    rt.block_on(measure_mask(inst, plan, hooks))
}

fn sim_hooks(handle: &SimHandle) -> Headless {
    Headless {
        redeposit: Some((std::sync::Arc::new(handle.clone()), 0)),
        ..Headless::default()
    }
}

fn verdict(doc: &MaskFileDoc, v: f64, z: f64) -> Verdict {
    doc.pairs
        .iter()
        .find(|p| p.v_mV == v && (p.z_nm - z).abs() < 1e-9)
        .unwrap_or_else(|| panic!("no pair ({v}, {z})"))
        .verdict
}

/// The full default sweep (17 × 11 pairs), timed.
fn full_sweep(seed: u64) -> (MaskFileDoc, Headless, SimHandle, f64) {
    let (input, settings) = (input(false), Settings::default());
    let (mut inst, handle, plan) = setup(&input, &settings, seed);
    let mut hooks = sim_hooks(&handle);
    let t0 = Instant::now();
    let doc = run(&mut inst, &plan, &mut hooks).expect("sweep");
    (doc, hooks, handle, t0.elapsed().as_secs_f64())
}

#[test]
fn full_sweep_matches_the_model_regions() {
    for seed in [1, 2] {
        let (doc, hooks, handle, wall_s) = full_sweep(seed);
        eprintln!(
            "seed {seed}: full sweep {} pairs, {} drags, {wall_s:.2} s wall, {:.0} s simulated\n{}",
            doc.pairs.len(),
            hooks.drags.len(),
            handle.world().clock_s,
            output::table(&doc)
        );
        assert_eq!(doc.pairs.len(), 17 * 11);
        assert!(doc.stopped.is_none(), "{:?}", doc.stopped);
        for p in &doc.pairs {
            // The model moves the moiety above |v| = 700 − 1000·z mV (width 20 mV) and picks it
            // up from z ≈ 0.43 nm: judge only pairs three widths or more from a boundary.
            let excess = p.v_mV.abs() - (700.0 - 1000.0 * p.z_nm);
            let want = if p.z_nm >= 0.5 - 1e-9 {
                assert!(matches!(p.verdict, Verdict::PickedUp | Verdict::NotMeasured), "{p:?}");
                continue;
            } else if p.z_nm > 0.36 || excess.abs() < 60.0 {
                continue;
            } else if excess > 0.0 {
                Verdict::Moved
            } else {
                Verdict::Unchanged
            };
            assert_eq!(p.verdict, want, "seed {seed}: {p:?}");
        }
        assert_eq!(verdict(&doc, 800.0, 0.2), Verdict::Moved);
        assert_eq!(verdict(&doc, -800.0, 0.2), Verdict::Moved);
        assert_eq!(verdict(&doc, 100.0, 0.1), Verdict::Unchanged);
    }
}

#[test]
fn with_drops_and_three_repeats_the_majority_still_finds_the_regions() {
    let (input, settings) = (input(true), Settings::default());
    let (mut inst, handle, mut plan) = setup(&input, &settings, 3);
    plan.repeats = 3;
    plan.v_mv = vec![-800.0, -100.0, 100.0, 800.0];
    plan.z_nm = vec![0.1, 0.2, 0.5];
    let doc = run(&mut inst, &plan, &mut sim_hooks(&handle)).expect("sweep");
    for v in [-800.0, 800.0] {
        assert_eq!(verdict(&doc, v, 0.2), Verdict::Moved, "{v}");
        assert!(matches!(verdict(&doc, v, 0.5), Verdict::PickedUp));
    }
    for v in [-100.0, 100.0] {
        assert_eq!(verdict(&doc, v, 0.1), Verdict::Unchanged, "{v}");
    }
    let p = doc.pairs.iter().find(|p| p.v_mV == 800.0 && p.z_nm == 0.2);
    assert_eq!(p.map(|p| p.moved + p.unchanged), Some(3));
}

#[test]
fn sweep_runs_gentle_to_harsh_and_skips_harsher_approaches_after_a_pickup() {
    let (doc, hooks, _, _) = full_sweep(4);
    let order: Vec<(f64, f64)> = hooks.drags.iter().map(|d| (d.drag.bias_mv, d.drag.approach_nm)).collect();
    for w in order.windows(2) {
        let ((v0, z0), (v1, z1)) = (w[0], w[1]);
        assert!(v0.abs() <= v1.abs(), "{w:?}");
        assert!(v0 != v1 || z0 <= z1, "{w:?}");
    }
    let mut vs: Vec<f64> = doc.pairs.iter().map(|p| p.v_mV).collect();
    vs.dedup();
    for v in vs {
        let mut row: Vec<_> = doc.pairs.iter().filter(|p| p.v_mV == v).collect();
        row.sort_by(|a, b| a.z_nm.total_cmp(&b.z_nm));
        let first_pick = row.iter().position(|p| p.verdict == Verdict::PickedUp);
        let k = first_pick.expect("every bias ends in a pick-up at z = 0.5 at the latest");
        assert!(row[..k].iter().all(|p| p.verdict != Verdict::NotMeasured));
        assert!(row[k + 1..].iter().all(|p| p.verdict == Verdict::NotMeasured));
        assert!(row[k + 1..].iter().all(|p| p.moved + p.unchanged + p.picked_up == 0));
    }
}

#[test]
fn written_mask_loads_through_moved_pairs_and_input_json() {
    let (doc, hooks, _, _) = full_sweep(5);
    let dir = tempfile::tempdir().unwrap();
    output::write_all(dir.path(), &doc, &hooks.drags).unwrap();
    let mask = dir.path().join("mask.json");
    let moved = doc.pairs.iter().filter(|p| p.verdict == Verdict::Moved).count();
    assert!(moved > 20, "{moved}");
    assert_eq!(moved_pairs(&mask).unwrap().len(), moved);
    let csv = std::fs::read_to_string(dir.path().join("mask.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + doc.pairs.len());
    let drags = std::fs::read_to_string(dir.path().join("drags.csv")).unwrap();
    assert_eq!(drags.lines().count(), 1 + hooks.drags.len());

    let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string("input.json").unwrap()).unwrap();
    json["mask"] = serde_json::Value::String(mask.display().to_string());
    let input_path = dir.path().join("input.json");
    std::fs::write(&input_path, json.to_string()).unwrap();
    let input = Input::load(&input_path).expect("input.json with the measured mask");
    assert_eq!(input.actions.mask.pairs.len(), moved);
    assert_eq!(input.actions.len(), moved * 121);
}

#[test]
fn every_drag_stays_inside_the_safety_envelope_and_ends_safe() {
    let input = input(false);
    let mut settings = Settings::default();
    settings.safety.max_bias_mV = 800.0;
    settings.safety.max_approach_nm = 0.5;
    settings.safety.max_drag_speed_nm_s = 2.0;
    settings.safety.area_nm = [-7.0, -7.0, 7.0, 7.0];
    let (mut inst, handle, plan) = setup(&input, &settings, 6);
    let mut hooks = sim_hooks(&handle);
    run(&mut inst, &plan, &mut hooks).expect("sweep");
    let s = &settings.safety;
    let [x0, y0, x1, y1] = s.area_nm;
    let inside = |p: (f64, f64)| p.0 >= x0 && p.0 <= x1 && p.1 >= y0 && p.1 <= y1;
    let log = handle.log();
    let mut drags = 0;
    for call in &log {
        match call {
            SimCall::Drag(d) => {
                drags += 1;
                assert!(d.bias_mv.abs() <= s.max_bias_mV, "{d:?}");
                assert!((0.0..=s.max_approach_nm).contains(&d.approach_nm), "{d:?}");
                assert!(d.speed_nm_s > 0.0 && d.speed_nm_s <= s.max_drag_speed_nm_s);
                assert!(inside(d.start_nm) && inside(d.end_nm), "{d:?}");
            }
            SimCall::SetFrame(f) => {
                let (w, h) = f.size_nm;
                for c in [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)] {
                    assert!(inside(f.to_lab(c.0, c.1)), "{f:?}");
                }
            }
            _ => {}
        }
    }
    assert_eq!(drags, hooks.drags.len());
    assert!(drags >= 17 * 9, "{drags}");
    assert!(handle.world().is_safe());
    assert_eq!(log.last(), Some(&SimCall::SafeState));
}

#[test]
fn a_plan_outside_the_envelope_sends_nothing() {
    let input = input(false);
    let mut settings = Settings::default();
    settings.safety.max_bias_mV = 500.0;
    let (mut inst, handle, plan) = setup(&input, &settings, 7);
    let err = run(&mut inst, &plan, &mut sim_hooks(&handle)).unwrap_err();
    assert!(matches!(err, AsmError::Plan(_)), "{err}");
    assert!(err.to_string().contains("max_bias_mV"), "{err}");
    assert!(handle.log().is_empty());
}

#[test]
fn a_pickup_off_the_simulator_stops_the_sweep_and_keeps_what_was_measured() {
    let (input, settings) = (input(false), Settings::default());
    let (mut inst, handle, plan) = setup(&input, &settings, 8);
    // No simulator handle: the hooks behave as on a real instrument.
    let mut hooks = Headless::default();
    let doc = run(&mut inst, &plan, &mut hooks).expect("a stopped sweep is not an error");
    let why = doc.stopped.as_deref().expect("stopped");
    assert!(why.contains("picked up"), "{why}");
    // The gentlest bias is 0 mV: its approaches run up to the pick-up, then nothing more.
    let measured: Vec<_> = doc.pairs.iter().filter(|p| p.verdict != Verdict::NotMeasured).collect();
    assert!(measured.iter().all(|p| p.v_mV == 0.0), "{measured:?}");
    assert_eq!(measured.last().map(|p| p.verdict), Some(Verdict::PickedUp));
    assert_eq!(measured.len(), hooks.drags.len());
    assert_eq!(doc.pairs.len(), 17 * 11);
    assert!(!handle.world().moieties[0].on_surface, "not re-deposited");
    assert!(handle.world().is_safe());
    let dir = tempfile::tempdir().unwrap();
    output::write_all(dir.path(), &doc, &hooks.drags).unwrap();
    let back: MaskFileDoc = serde_json::from_str(&std::fs::read_to_string(dir.path().join("mask.json")).unwrap()).unwrap();
    // Pairs and the reason survive the round trip (fixed points may differ in the last ulp).
    assert!(back.pairs == doc.pairs, "pairs differ after the round trip");
    assert_eq!(back.stopped, doc.stopped);
}

#[test]
fn mamstm_mask_writes_its_files_and_prints_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .args(["mask", "--input", "input.json", "--seed", "9", "--out"])
        .arg(dir.path())
        .output_retry()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("z_nm \\ v_mV"), "{stdout}");
    assert!(stdout.contains("|A| = "), "{stdout}");
    let n = moved_pairs(&dir.path().join("mask.json")).unwrap().len();
    assert!(stdout.contains(&format!("moved pairs: {n} of 187")), "{stdout}");
    assert!(dir.path().join("mask.csv").exists() && dir.path().join("drags.csv").exists());
}

/// Hooks that end the sweep after `stop_after` pairs, or claim a re-preparation that never
/// happened.
struct Scripted {
    stop_after: usize,
    pairs: usize,
}

impl MaskHooks for Scripted {
    fn on_pair(&mut self, _: &mamstm::config::mask_file::PairRecord, at: Progress) -> ControlFlow<()> {
        self.pairs = at.done;
        if at.done >= self.stop_after {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }

    async fn on_pickup(&mut self, _: &Pickup) -> PickupAction {
        PickupAction::Resume
    }
}

#[test]
fn a_hook_can_end_the_sweep_cleanly() {
    let (input, settings) = (input(false), Settings::default());
    let (mut inst, handle, plan) = setup(&input, &settings, 10);
    let mut hooks = Scripted { stop_after: 5, pairs: 0 };
    let doc = run(&mut inst, &plan, &mut hooks).expect("stopped cleanly");
    assert_eq!(hooks.pairs, 5);
    let measured = doc.pairs.iter().filter(|p| p.verdict != Verdict::NotMeasured).count();
    assert_eq!(measured, 5);
    assert!(doc.stopped.as_deref().unwrap_or("").contains("stopped by the caller"));
    assert!(handle.world().is_safe());
}

#[test]
fn resuming_without_a_moiety_fails_with_what_was_measured() {
    let (input, settings) = (input(false), Settings::default());
    let (mut inst, handle, plan) = setup(&input, &settings, 11);
    let mut hooks = Scripted {
        stop_after: usize::MAX,
        pairs: 0,
    };
    let err = run(&mut inst, &plan, &mut hooks).unwrap_err();
    assert!(err.to_string().contains("after re-preparation"), "{err}");
    let partial = err.partial().expect("partial doc");
    let picked = partial.pairs.iter().filter(|p| p.verdict == Verdict::PickedUp).count();
    assert_eq!(picked, 1);
    assert!(handle.world().is_safe());
}

#[test]
fn instrument_flag_with_an_unreachable_nanonis_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("mamstm.toml");
    // A port nothing listens on.
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    std::fs::write(
        &cfg,
        format!(
            "[instrument]\nkind = \"nanonis\"\ntimeout_ms = 500\n[instrument.nanonis]\nport = {port}\ncontrol_port = {}\n",
            port + 1
        ),
    )
    .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .args(["mask", "--instrument", "--input", "input.json", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(dir.path().join("run"))
        .output_retry()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("cannot connect to Nanonis"), "{stderr}");
    assert!(!dir.path().join("run").exists());
}

#[test]
fn instrument_flag_sweeps_over_the_nanonis_protocol() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_mamstm");
    let free = |p: u16| std::net::TcpListener::bind(("127.0.0.1", p)).is_ok();
    let port = (0..200u16)
        .map(|k| 52000 + (std::process::id() % 1000) as u16 * 2 + k * 7)
        .find(|&p| free(p) && free(p + 1))
        .expect("a free port pair");
    let mut server = std::process::Command::new(bin)
        .args(["sim-server", "--ports", "2", "--port", &port.to_string()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn_retry()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(std::time::Instant::now() < deadline, "sim-server did not start on {port}");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let cfg = dir.path().join("mamstm.toml");
    std::fs::write(
        &cfg,
        format!(
            "[instrument]\nkind = \"nanonis\"\n[instrument.nanonis]\nport = {port}\ncontrol_port = {}\nmove_speed_nm_s = 500.0\n",
            port + 1
        ),
    )
    .unwrap();
    // A small (v, z) grid without the pick-up region, dragged fast: six pairs.
    let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string("input.json").unwrap()).unwrap();
    json["action_space"]["v_step_mV"] = 800.0.into();
    json["action_space"]["z_min_nm"] = 0.1.into();
    json["action_space"]["z_max_nm"] = 0.3.into();
    json["action_space"]["z_step_nm"] = 0.2.into();
    json["mask"] = "all".into();
    json["lateral"]["speed_nm_s"] = 10.0.into();
    let input = dir.path().join("input.json");
    std::fs::write(&input, json.to_string()).unwrap();
    let out = std::process::Command::new(bin)
        .args(["mask", "--instrument", "--input"])
        .arg(&input)
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(dir.path().join("run"))
        .output_retry()
        .unwrap();
    let _ = server.kill();
    let _ = server.wait();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let pairs = mamstm::config::mask_file::moved_pairs(&dir.path().join("run/mask.json")).unwrap();
    assert!(pairs.contains(&[800.0, 0.1]) && pairs.contains(&[-800.0, 0.3]), "moved pairs {pairs:?}");
    assert!(!pairs.iter().any(|p| p[0] == 0.0), "0 mV never moves the moiety: {pairs:?}");
}

#[test]
fn the_tui_view_holds_every_verdict_in_grid_order() {
    let (doc, _, _, _) = full_sweep(12);
    let view = output::view(&doc);
    assert_eq!((view.v_mv.len(), view.z_nm.len()), (17, 11));
    assert_eq!(view.v_mv.first(), Some(&-800.0));
    let at = |v: f64, z: f64| {
        let (i, j) = (
            view.v_mv.iter().position(|&x| x == v).unwrap(),
            view.z_nm.iter().position(|&x| (x - z).abs() < 1e-9).unwrap(),
        );
        view.cells[j][i]
    };
    assert_eq!(at(800.0, 0.2), MaskCell::Measured(verdict(&doc, 800.0, 0.2)));
    assert_eq!(at(0.0, 0.5), MaskCell::Measured(Verdict::NotMeasured));
}
