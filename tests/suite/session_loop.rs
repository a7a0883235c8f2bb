//! The session loop on the simulated instrument, end to end through rendered images and the
//! detector: goals, commands, aborts, safety refusals, lost moieties, panics.
use crate::spawn_common::Retry;

use mamstm::config::input::{Input, Mode};
use mamstm::config::settings::Settings;
use mamstm::instrument::safety::Guarded;
use mamstm::instrument::sim::{SimCall, SimHandle, SimInstrument};
use mamstm::learn::Agent;
use mamstm::session::record::StepRecord;
use mamstm::session::run::{MoietyPlan, NoObserver, Observer, Outcome, SessionConfig, spawn};
use mamstm::session::simulated::sim_instrument;
use mamstm::session::{Command, Event, RunStatus, SessionHandle};
use std::time::{Duration, Instant};

fn config(goals: Vec<(f64, f64)>) -> SessionConfig {
    SessionConfig {
        moieties: vec![MoietyPlan {
            position_nm: (0.0, 0.0),
            goals,
        }],
        max_steps: Some(3000),
        seed: 7,
        lost_tries: 1,
        interactive: true,
        ..SessionConfig::new(Input::paper(), Settings::default())
    }
}

fn instrument(cfg: &SessionConfig) -> (Guarded<SimInstrument>, SimHandle) {
    let inst = sim_instrument(&cfg.input, &cfg.settings, &cfg.moieties, cfg.seed, false);
    let h = inst.handle();
    (Guarded::new(inst, cfg.settings.safety.clone(), Duration::from_secs(5)), h)
}

fn pulses(h: &SimHandle) -> usize {
    h.log().iter().filter(|c| matches!(c, SimCall::Pulse(_))).count()
}

/// Waits until the snapshot satisfies `f`.
async fn until(handle: &mut SessionHandle, secs: u64, what: &str, f: impl Fn(&mamstm::session::Snapshot) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if f(&handle.snapshots.borrow_and_update()) {
            return;
        }
        let left = deadline.saturating_duration_since(Instant::now());
        assert!(
            !left.is_zero(),
            "timed out waiting for {what}; status {:?}",
            handle.snapshots.borrow().status
        );
        let _ = tokio::time::timeout(left, handle.snapshots.changed()).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_short_trajectory_reaches_every_goal_through_images() {
    let cfg = config(vec![(2.0, 0.0), (2.0, 2.0)]);
    let radius = cfg.input.raw.goal.radius_nm;
    let (inst, h) = instrument(&cfg);
    let (mut handle, task) = spawn(inst, cfg, NoObserver);
    let snap = handle.wait_final().await;
    assert_eq!(task.await.unwrap(), Outcome::Finished);
    assert_eq!(snap.counters.goals_reached, 2);
    // Ground truth, not the session's own belief: the simulated moiety is at the last goal.
    let m = h.world().moieties[0].pose;
    let err = (m.x - 2.0).hypot(m.y - 2.0);
    assert!(err < radius + 0.05, "moiety at ({:.3}, {:.3}), {err:.3} nm from the goal", m.x, m.y);
    assert!(h.world().is_safe());
    assert!(matches!(h.log().last(), Some(SimCall::SafeState)));
    let scans = h.log().iter().filter(|c| matches!(c, SimCall::Scan(_))).count();
    assert!(scans > pulses(&h), "every manipulation is followed by a scan");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pause_stops_after_the_manipulation_in_flight_and_resume_goes_on() {
    let mut cfg = config(vec![(8.0, 8.0)]);
    cfg.min_interval = Duration::from_millis(5);
    let (inst, h) = instrument(&cfg);
    let (mut handle, task) = spawn(inst, cfg, NoObserver);
    let c = handle.commander();
    until(&mut handle, 10, "a few manipulations", |s| s.counters.manipulations >= 3).await;
    c.send(Command::Pause).await.unwrap();
    until(&mut handle, 5, "paused", |s| s.status == RunStatus::Paused).await;
    let n = pulses(&h);
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(pulses(&h), n, "no pulse while paused");
    c.send(Command::Resume).await.unwrap();
    until(&mut handle, 10, "more manipulations", |s| s.counters.manipulations as usize > n + 2).await;
    c.send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
    assert!(h.world().is_safe());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn goals_can_be_added_moved_and_deleted() {
    let mut cfg = config(vec![(8.0, 8.0)]);
    cfg.min_interval = Duration::from_millis(5);
    let (inst, _h) = instrument(&cfg);
    let (mut handle, task) = spawn(inst, cfg, NoObserver);
    let c = handle.commander();
    c.send(Command::AddGoal((-5.0, 3.0))).await.unwrap();
    until(&mut handle, 5, "two goals", |s| s.moieties[0].goals.len() == 2).await;
    c.send(Command::MoveGoal {
        index: 1,
        to_nm: (-4.0, 3.0),
    })
    .await
    .unwrap();
    until(&mut handle, 5, "moved goal", |s| s.moieties[0].goals[1] == (-4.0, 3.0)).await;
    let e = c.send(Command::AddGoal((500.0, 0.0))).await.unwrap_err();
    assert!(e.contains("outside safety.area_nm"), "{e}");
    c.send(Command::DeleteLastGoal).await.unwrap();
    until(&mut handle, 5, "one goal", |s| s.moieties[0].goals.len() == 1).await;
    let e = c.send(Command::SetEpsilon(1.5)).await.unwrap_err();
    assert!(e.contains("0 … 1"), "{e}");
    c.send(Command::SetEpsilon(0.1)).await.unwrap();
    until(&mut handle, 5, "epsilon", |s| s.epsilon == 0.1).await;
    c.send(Command::TipChanged).await.unwrap();
    until(&mut handle, 5, "the tip change counted", |s| {
        s.counters.tip_changes == 1 && s.counters.last_tip_change_n.is_some()
    })
    .await;
    c.send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
}

/// An observer whose disk is full for plan.json: every save of the goals fails.
struct GoalsNotSaved;

impl Observer for GoalsNotSaved {
    fn goals(&mut self, _: &[MoietyPlan], _: bool) -> Result<(), String> {
        Err("plan.json: No space left on device".into())
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_goal_edit_that_cannot_be_saved_is_refused_and_undone() {
    // On a full disk `ctl RUN goal add 5 5` answered "accepted" and the goal was lost at resume.
    let mut cfg = config(vec![(8.0, 8.0)]);
    cfg.min_interval = Duration::from_millis(5);
    let (inst, _h) = instrument(&cfg);
    let (mut handle, task) = spawn(inst, cfg, GoalsNotSaved);
    let c = handle.commander();
    for cmd in [
        Command::AddGoal((5.0, 5.0)),
        Command::MoveGoal { index: 0, to_nm: (1.0, 1.0) },
        Command::DeleteLastGoal,
    ] {
        let e = c.send(cmd.clone()).await.unwrap_err();
        assert!(e.contains("goal edit undone") && e.contains("No space left"), "{cmd:?}: {e}");
        let s = handle.snapshots.borrow().clone();
        assert_eq!(s.moieties[0].goals, vec![(8.0, 8.0)], "{cmd:?}: the edit stayed");
    }
    c.send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
    let mut warned = false;
    while let Ok(ev) = handle.events.try_recv() {
        warned |= matches!(&ev, Event::Warning(w) if w.contains("goal edit undone"));
    }
    assert!(warned, "the undone edit is said as a warning");
}

/// One move of the block at the origin to (2, 0) nm, with a journal whose disk is full for
/// the first `full` flushes.
struct FullJournal {
    full: u32,
    moved: bool,
}

impl mamstm::session::director::Director for FullJournal {
    fn overview(&self) -> mamstm::image::ScanFrame {
        mamstm::image::ScanFrame::square((0.0, 0.0), 12.0, 96)
    }
    fn budget(&self) -> u32 {
        200
    }
    fn next(
        &mut self,
        _: &[(mamstm::vision::Detection, usize)],
        _: Option<&mamstm::session::director::MoveResult>,
    ) -> mamstm::session::director::Directive {
        use mamstm::session::director::Directive;
        if std::mem::replace(&mut self.moved, true) {
            return Directive::Done {
                why: "done".into(),
                notes: vec![],
                complete: true,
            };
        }
        Directive::Move {
            plan: MoietyPlan {
                position_nm: (0.0, 0.0),
                goals: vec![(2.0, 0.0)],
            },
            species: 0,
            notes: vec![],
        }
    }
    fn flush_journal(&mut self) -> Result<(), String> {
        if self.full == 0 {
            return Ok(());
        }
        self.full -= 1;
        Err("build.jsonl: No space left on device".into())
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_build_whose_journal_cannot_be_written_waits_and_goes_on_once_it_can() {
    // The director only logged its write errors: the build went on with its journal torn.
    let mut cfg = config(vec![]);
    cfg.min_interval = Duration::from_millis(5);
    let (inst, h) = instrument(&cfg);
    let director = FullJournal { full: 2, moved: false };
    let (mut handle, task) = mamstm::session::run::spawn_directed(inst, cfg, NoObserver, Some(Box::new(director)));
    let waiting = |s: &mamstm::session::Snapshot| matches!(&s.status, RunStatus::WaitingForUser(w) if w.contains("build journal not saved"));
    until(&mut handle, 20, "waiting for the journal", waiting).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(pulses(&h), 0, "no manipulation while the plan is not journalled");
    let c = handle.commander();
    c.send(Command::Resume).await.unwrap();
    // Still full once more: it waits again, then goes on.
    until(&mut handle, 20, "waiting again", waiting).await;
    c.send(Command::Resume).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Finished);
    assert!(pulses(&h) > 0);
    assert!(h.world().is_safe());

    // Headless: the build stops there (its journal is whole lines, so it resumes).
    let mut cfg = config(vec![]);
    cfg.interactive = false;
    let (inst, h) = instrument(&cfg);
    let (_handle, task) = mamstm::session::run::spawn_directed(inst, cfg, NoObserver, Some(Box::new(FullJournal { full: 1, moved: false })));
    match task.await.unwrap() {
        Outcome::Failed(e) => assert!(e.contains("build journal not saved"), "{e}"),
        o => panic!("{o:?}"),
    }
    assert_eq!(pulses(&h), 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn switching_mode_makes_the_next_manipulations_drags() {
    let mut cfg = config(vec![(8.0, 8.0)]);
    cfg.min_interval = Duration::from_millis(5);
    let (inst, h) = instrument(&cfg);
    let (mut handle, task) = spawn(inst, cfg, NoObserver);
    let c = handle.commander();
    until(&mut handle, 10, "a manipulation", |s| s.counters.manipulations >= 1).await;
    assert!(!h.log().iter().any(|c| matches!(c, SimCall::Drag(_))));
    c.send(Command::SetMode(Mode::Lateral)).await.unwrap();
    until(&mut handle, 5, "lateral", |s| s.mode == Mode::Lateral).await;
    let deadline = Instant::now() + Duration::from_secs(10);
    while !h.log().iter().any(|c| matches!(c, SimCall::Drag(_))) {
        assert!(Instant::now() < deadline, "no drag after the mode switch");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    c.send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
    assert!(h.world().is_safe());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn abort_mid_drag_reaches_the_safe_state_before_the_drag_ends() {
    let mut cfg = config(vec![(3.0, 0.0)]);
    cfg.input.raw.mode = Mode::Lateral;
    cfg.input.raw.lateral.speed_nm_s = 2.0;
    // Scans, moves and waits take no time (a realistic frame is 26 s): only the drag is slow.
    cfg.settings.instrument.sim.timing = mamstm::config::sim_timing::SimTiming::instant();
    let mut inst = sim_instrument(&cfg.input, &cfg.settings, &cfg.moieties, cfg.seed, false);
    let h = inst.handle();
    inst.set_time_scale(1.0); // drags take their real time (seconds)
    let guarded = Guarded::new(inst, cfg.settings.safety.clone(), Duration::from_secs(30));
    let (handle, task) = spawn(guarded, cfg, NoObserver);
    let c = handle.commander();
    let deadline = Instant::now() + Duration::from_secs(20);
    while !matches!(h.log().last(), Some(SimCall::Approach(_))) || !h.log().iter().any(|c| matches!(c, SimCall::Drag(_))) {
        assert!(Instant::now() < deadline, "no drag started");
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    tokio::time::sleep(Duration::from_millis(100)).await; // well inside the drag
    assert!(!h.world().is_safe(), "mid-drag: feedback off, tip approached");
    let t0 = Instant::now();
    c.send(Command::Abort).await.unwrap();
    // Ordered, not timed: the drag (3 nm at 2 nm/s) is cut short, the safe state follows it.
    while !h.world().is_safe() {
        assert!(t0.elapsed() < Duration::from_secs(10), "never reached the safe state");
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    let took = t0.elapsed();
    eprintln!("abort mid-drag → safe state in {took:?}");
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
    let log = h.log();
    let drag = log.iter().rposition(|c| matches!(c, SimCall::Drag(_))).unwrap();
    assert!(!log[drag..].contains(&SimCall::DragDone), "the drag was cut short");
    assert!(log[drag..].contains(&SimCall::SafeState));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn actions_outside_the_envelope_are_refused_and_never_sent() {
    let mut cfg = config(vec![(4.0, 0.0)]);
    // The tip may not go below y = -0.3 nm: many tip positions around the moiety are refused.
    cfg.settings.safety.area_nm = [-20.0, -0.3, 20.0, 20.0];
    cfg.max_steps = Some(40);
    let (inst, h) = instrument(&cfg);
    let (mut handle, task) = spawn(inst, cfg, NoObserver);
    let (mut refusals, mut lost) = (0, false);
    let outcome = loop {
        tokio::select! {
            e = handle.events.recv() => match e {
                Some(Event::SafetyRefusal(why)) => { assert!(why.contains("safety.area_nm"), "{why}"); refusals += 1; }
                // Near the area's edge the molecule may be lost from view; the session then waits
                // for a user: be that user and end the run (the check below still holds).
                Some(Event::PickedUp { .. } | Event::MoietyLost { .. }) => {
                    lost = true;
                    handle.commander().send(Command::Abort).await.unwrap();
                }
                Some(_) => {}
                None => break task.await.unwrap(),
            },
        }
    };
    let ended = matches!(outcome, Outcome::StepLimit | Outcome::Finished) || (lost && outcome == Outcome::Aborted);
    assert!(ended, "{outcome:?}");
    assert!(refusals > 0, "some actions must have been refused");
    for c in h.log() {
        if let SimCall::MoveTip(p) = c {
            assert!(p.1 >= -0.3, "a refused tip position reached the instrument: {p:?}");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_vanished_moiety_waits_for_the_user_in_the_safe_state() {
    let mut cfg = config(vec![(8.0, 8.0)]);
    cfg.min_interval = Duration::from_millis(20);
    let (inst, h) = instrument(&cfg);
    let (mut handle, task) = spawn(inst, cfg, NoObserver);
    until(&mut handle, 10, "a manipulation", |s| s.counters.manipulations >= 1).await;
    h.world().moieties[0].on_surface = false; // gone: as if picked up by the tip
    until(&mut handle, 10, "waiting", |s| matches!(s.status, RunStatus::WaitingForUser(_))).await;
    assert!(h.world().is_safe());
    let n = pulses(&h);
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(pulses(&h), n, "no manipulation while waiting");
    handle.commander().send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
}

/// An observer that panics at the second step.
struct Panicky(u32);

impl Observer for Panicky {
    fn step(&mut self, _: &StepRecord, _: &Agent) -> Result<(), String> {
        self.0 += 1;
        assert!(self.0 < 2, "injected failure");
        Ok(())
    }
    fn event(&mut self, _: &Event) -> Result<(), String> {
        Ok(())
    }
    fn finish(&mut self, _: &[&Agent], _: &Outcome) -> Result<(), String> {
        Ok(())
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panic_in_the_session_still_reaches_the_safe_state() {
    let cfg = config(vec![(8.0, 8.0)]);
    let (inst, h) = instrument(&cfg);
    let (_handle, task) = spawn(inst, cfg, Panicky(0));
    match task.await.unwrap() {
        Outcome::Failed(m) => assert!(m.contains("panic") && m.contains("injected failure"), "{m}"),
        o => panic!("expected a failure, got {o:?}"),
    }
    assert!(h.world().is_safe());
    assert!(matches!(h.log().last(), Some(SimCall::SafeState)));
}

/// Final distance (surface coordinates, ground truth) between the moiety and where the goal
/// was put on the surface, with thermal drift on, with or without a reference adsorbate.
async fn drift_error(anchored: bool) -> (f64, f64) {
    let mut cfg = config(vec![(3.0, 0.0)]);
    cfg.settings.instrument.sim.drift_nm_per_min = [1.5, 0.5];
    // The drift per manipulation this test was tuned for: 3.2 s a frame, no other waits.
    cfg.settings.instrument.sim.line_time_s = 0.05;
    cfg.settings.instrument.sim.timing = mamstm::config::sim_timing::SimTiming::instant();
    cfg.settings.instrument.sim.references_nm = vec![[-4.0, 4.0]];
    cfg.reference = anchored.then_some(mamstm::session::run::ReferencePlan {
        position_nm: (-4.0, 4.0),
        every: 1,
    });
    cfg.max_steps = Some(1500);
    let (inst, h) = instrument(&cfg);
    let (mut handle, task) = spawn(inst, cfg, NoObserver);
    handle.wait_final().await;
    assert_eq!(task.await.unwrap(), Outcome::Finished);
    let w = h.world();
    let p = w.moieties[0].pose; // surface coordinates
    let drift = w.drift_offset();
    ((p.x - 3.0).hypot(p.y), drift.0.hypot(drift.1))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn goals_anchored_to_a_reference_follow_the_drift() {
    let (anchored, drift) = drift_error(true).await;
    let (free, _) = drift_error(false).await;
    eprintln!("drift {drift:.2} nm: anchored goal missed by {anchored:.3} nm, unanchored by {free:.3} nm");
    assert!(drift > 1.0, "the test needs real drift ({drift:.2} nm)");
    assert!(anchored < 0.4, "anchored goal missed by {anchored:.3} nm");
    assert!(free > anchored + 0.5, "without the reference the goal drifts away ({free:.3} nm)");
}

#[test]
fn an_overview_scan_gives_the_building_blocks_for_the_map() {
    let scans = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/scans");
    assert!(scans.is_dir(), "the real scans are missing: expected {}", scans.display());
    let p = mamstm::vision::DetectParams::for_input(&mamstm::config::input::Input::paper().raw.moiety);
    let found = mamstm::vision::overview::overview_adsorbates(&scans.join("createc_scan_molecular_30nm_pos.dat"), &p).unwrap();
    assert_eq!(found.len(), 4, "{found:?}");
    let none = mamstm::vision::overview::overview_adsorbates(&scans.join("sxm_moire_10nm.sxm"), &p).unwrap();
    assert!(none.is_empty(), "{none:?}");
}

#[test]
fn the_asm_table_shows_a_measured_mask() {
    use mamstm::config::mask_file::Verdict;
    use mamstm::session::snapshot::MaskCell;
    let dir = tempfile::tempdir().unwrap();
    let root = env!("CARGO_MANIFEST_DIR");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .args([
            "mask",
            "--input",
            &format!("{root}/input.json"),
            "--config",
            &format!("{root}/config/mamstm.toml"),
            "--out",
        ])
        .arg(dir.path())
        .output_retry()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(format!("{root}/input.json")).unwrap()).unwrap();
    json["mask"] = serde_json::json!("mask.json");
    let input_path = dir.path().join("input.json");
    std::fs::write(&input_path, json.to_string()).unwrap();
    let input = Input::load(&input_path).unwrap();
    let view = mamstm::session::run::mask_view(&input, input.raw.mode);
    let cells: Vec<MaskCell> = view.cells.iter().flatten().copied().collect();
    assert_eq!(cells.len(), 17 * 11);
    for v in [Verdict::Moved, Verdict::Unchanged, Verdict::PickedUp] {
        assert!(cells.contains(&MaskCell::Measured(v)), "no {v:?} cell");
    }
    let moved = cells.iter().filter(|c| **c == MaskCell::Measured(Verdict::Moved)).count();
    assert_eq!(input.actions.len(), moved * 121, "the training uses the moved pairs only");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn several_moieties_are_moved_one_after_the_other_sharing_one_table() {
    let mut cfg = config(vec![(1.5, 0.0)]);
    cfg.moieties.push(MoietyPlan {
        position_nm: (-6.0, -6.0),
        goals: vec![(-6.0, -4.5)],
    });
    let (inst, h) = instrument(&cfg);
    assert_eq!(h.world().moieties.len(), 2);
    let (mut handle, task) = spawn(inst, cfg, NoObserver);
    let snap = handle.wait_final().await;
    assert_eq!(task.await.unwrap(), Outcome::Finished);
    assert_eq!(snap.counters.goals_reached, 2);
    let w = h.world();
    let (a, b) = (w.moieties[0].pose, w.moieties[1].pose);
    assert!((a.x - 1.5).hypot(a.y) < 0.35, "first at ({:.2}, {:.2})", a.x, a.y);
    assert!((b.x + 6.0).hypot(b.y + 4.5) < 0.35, "second at ({:.2}, {:.2})", b.x, b.y);
    assert_eq!(snap.moieties.iter().map(|m| m.reached).sum::<usize>(), 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn select_moiety_switches_the_one_moved_and_rejects_a_bad_index() {
    let mut cfg = config(vec![(8.0, 8.0)]);
    cfg.moieties.push(MoietyPlan {
        position_nm: (-6.0, -6.0),
        goals: vec![(-8.0, -8.0)],
    });
    cfg.min_interval = Duration::from_millis(5);
    let (inst, _h) = instrument(&cfg);
    let (mut handle, task) = spawn(inst, cfg, NoObserver);
    let c = handle.commander();
    c.send(Command::SelectMoiety(1)).await.unwrap();
    until(&mut handle, 5, "moiety 1 active", |s| s.active == 1).await;
    let e = c.send(Command::SelectMoiety(5)).await.unwrap_err();
    assert!(e.contains("does not exist"), "{e}");
    c.send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_adsorbate_can_be_taken_as_a_new_moiety_and_given_goals() {
    use mamstm::geom::Pose;
    use mamstm::instrument::sim::SimMoiety;
    let mut cfg = config(vec![(1.0, 0.0)]);
    cfg.min_interval = Duration::from_millis(5);
    cfg.max_steps = Some(4000);
    let (inst, h) = instrument(&cfg);
    // A second molecule on the surface that the plan does not know (as if from an overview).
    h.world().moieties.push(SimMoiety {
        pose: Pose {
            x: -6.0,
            y: -6.0,
            theta_deg: 30.0,
        },
        length_nm: 1.5,
        width_nm: 1.0,
        isotropic: false,
        on_surface: true,
        species: 0,
    });
    // And a third, 3 nm below it: a pick half-way between the two is a guess, refused.
    let mut third = h.world().moieties[1].clone();
    third.pose.y = -9.0;
    h.world().moieties.push(third);
    let (mut handle, task) = spawn(inst, cfg, NoObserver);
    let c = handle.commander();
    c.send(Command::Pause).await.unwrap();
    let e = c.send(Command::AddMoiety((12.0, -12.0))).await.unwrap_err();
    assert!(e.contains("no adsorbate within 2.0 nm of (12.00, -12.00) nm"), "{e}");
    let e = c.send(Command::AddMoiety((-6.0, -7.5))).await.unwrap_err();
    assert!(e.contains("about as near to the adsorbate at"), "{e}");
    let e = c.send(Command::AddMoiety((1.1, 0.1))).await.unwrap_err();
    assert!(e.contains("is moiety 0 already"), "the planned moiety is not added twice: {e}");
    c.send(Command::AddMoiety((-5.8, -6.1))).await.unwrap();
    let e = c.send(Command::AddMoiety((-6.1, -5.9))).await.unwrap_err();
    assert!(e.contains("is moiety 1 already"), "{e}");
    c.send(Command::AddGoal((-6.0, -4.5))).await.unwrap();
    until(&mut handle, 5, "new moiety active", |s| s.moieties.len() == 2 && s.active == 1).await;
    c.send(Command::Resume).await.unwrap();
    let snap = handle.wait_final().await;
    assert_eq!(task.await.unwrap(), Outcome::Finished);
    assert_eq!(snap.counters.goals_reached, 2);
    let b = h.world().moieties[1].pose;
    assert!((b.x + 6.0).hypot(b.y + 4.5) < 0.35, "new moiety at ({:.2}, {:.2})", b.x, b.y);
}

/// A paused session whose mask measurements go to a temporary runs directory; with `sim` the
/// session may re-deposit a picked-up moiety itself.
async fn paused_for_asm(sim: bool) -> (tempfile::TempDir, SimHandle, SessionHandle, tokio::task::JoinHandle<Outcome>) {
    let runs = tempfile::tempdir().unwrap();
    let mut cfg = config(vec![(8.0, 8.0)]);
    cfg.settings.journal.runs_dir = runs.path().display().to_string();
    let (inst, h) = instrument(&cfg);
    cfg.redeposit = sim.then(|| std::sync::Arc::new(h.clone()) as std::sync::Arc<dyn mamstm::instrument::recovery::Redeposit>);
    let (handle, task) = spawn(inst, cfg, NoObserver);
    handle.commander().send(Command::Pause).await.unwrap();
    (runs, h, handle, task)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_asm_sweep_runs_inside_the_session_and_fills_the_table() {
    use mamstm::config::mask_file::Verdict;
    use mamstm::session::snapshot::MaskCell;
    let (runs, h, mut handle, task) = paused_for_asm(true).await;
    let c = handle.commander();
    c.send(Command::MeasureMask).await.unwrap();
    let snap = handle.snapshots.borrow_and_update().clone();
    let cells: Vec<MaskCell> = snap.mask.cells.iter().flatten().copied().collect();
    for v in [Verdict::Moved, Verdict::Unchanged, Verdict::PickedUp] {
        assert!(cells.contains(&MaskCell::Measured(v)), "no {v:?} in the table");
    }
    assert_eq!(snap.status, RunStatus::Paused, "back to where it was, moiety found again");
    let dir = std::fs::read_dir(runs.path()).unwrap().next().unwrap().unwrap().path();
    assert!(mamstm::config::mask_file::moved_pairs(&dir.join("mask.json")).unwrap().len() > 10);
    let drags = h.log().iter().filter(|c| matches!(c, SimCall::Drag(_))).count();
    assert!(drags > 100, "{drags} drags");
    c.send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
    assert!(h.world().is_safe());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn abort_during_the_asm_sweep_ends_the_run_safely() {
    let (_runs, h, mut handle, task) = paused_for_asm(true).await;
    let c = handle.commander();
    c.try_send(Command::MeasureMask).unwrap();
    until(
        &mut handle,
        10,
        "sweep running",
        |s| matches!(&s.status, RunStatus::Measuring(w) if w.contains("Action Space Mask")),
    )
    .await;
    c.send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
    assert!(h.world().is_safe());
    let drags = h.log().iter().filter(|c| matches!(c, SimCall::Drag(_))).count();
    assert!(drags < 150, "the sweep stopped early ({drags} drags)");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn on_a_real_instrument_an_asm_pickup_waits_for_the_user_to_re_prepare() {
    // No simulator handle for the session: it must ask the user, as on a microscope.
    let (_runs, h, mut handle, task) = paused_for_asm(false).await;
    let c = handle.commander();
    c.try_send(Command::MeasureMask).unwrap();
    until(
        &mut handle,
        20,
        "pick-up question",
        |s| matches!(&s.status, RunStatus::WaitingForUser(w) if w.contains("re-prepare")),
    )
    .await;
    assert!(!h.world().moieties[0].on_surface, "the simulated moiety is on the tip");
    // The user re-prepares: a moiety back on the surface, then resume.
    let snap = handle.snapshots.borrow().clone();
    let p = snap.moieties[0].pose;
    h.redeposit(
        0,
        mamstm::geom::Pose {
            x: p.x,
            y: p.y,
            theta_deg: p.theta_deg,
        },
    );
    c.send(Command::Resume).await.unwrap();
    until(&mut handle, 30, "sweep done", |s| {
        s.status == RunStatus::Paused || matches!(&s.status, RunStatus::WaitingForUser(w) if w.contains("re-prepare"))
    })
    .await;
    c.send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
    assert!(h.world().is_safe());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn abort_mid_drag_of_the_asm_sweep_reaches_the_safe_state_before_the_drag_ends() {
    // Issue 28 §19: the abort used to wait for the pair under way (its drags and scans).
    let runs = tempfile::tempdir().unwrap();
    let mut cfg = config(vec![(8.0, 8.0)]);
    cfg.settings.journal.runs_dir = runs.path().display().to_string();
    cfg.input.raw.lateral.speed_nm_s = 0.05; // a sweep drag lasts tens of simulated seconds
    let mut inst = sim_instrument(&cfg.input, &cfg.settings, &cfg.moieties, cfg.seed, false);
    let h = inst.handle();
    inst.set_time_scale(0.05); // a twentieth of real time: scans well under a second, drags ~2 s
    cfg.redeposit = Some(std::sync::Arc::new(h.clone()) as std::sync::Arc<dyn mamstm::instrument::recovery::Redeposit>);
    let guarded = Guarded::new(inst, cfg.settings.safety.clone(), Duration::from_secs(30));
    let (handle, task) = spawn(guarded, cfg, NoObserver);
    let c = handle.commander();
    c.send(Command::Pause).await.unwrap();
    c.try_send(Command::MeasureMask).unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    while !h.log().iter().any(|c| matches!(c, SimCall::Drag(_))) {
        assert!(Instant::now() < deadline, "no sweep drag started");
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    tokio::time::sleep(Duration::from_millis(100)).await; // well inside the drag
    assert!(!h.world().is_safe(), "mid-drag: feedback off, tip approached");
    let t0 = Instant::now();
    c.send(Command::Abort).await.unwrap();
    while !h.world().is_safe() {
        assert!(t0.elapsed() < Duration::from_secs(10), "never reached the safe state");
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    eprintln!("abort mid-sweep-drag → safe state in {:?}", t0.elapsed());
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
    let log = h.log();
    let drag = log.iter().rposition(|c| matches!(c, SimCall::Drag(_))).unwrap();
    assert!(!log[drag..].contains(&SimCall::DragDone), "the drag was cut short: {:?}", &log[drag..]);
    assert!(log[drag..].contains(&SimCall::SafeState));
    assert!(
        !log[drag..].iter().any(|c| matches!(c, SimCall::Scan(_))),
        "no scan after the abort: {:?}",
        &log[drag..]
    );
    // What was measured is kept, and says why it stopped.
    let mask = std::fs::read_dir(runs.path())
        .unwrap()
        .flatten()
        .map(|e| e.path().join("mask.json"))
        .find(|p| p.exists());
    let text = std::fs::read_to_string(mask.expect("mask.json written")).unwrap();
    assert!(text.contains("aborted by the user"), "{text}");
}
