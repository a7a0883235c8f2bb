//! Steering a build on the session's command channel: `SkipBlock` leaves the moving block where
//! it is (an obstacle from then on) and goes on with the next, `Replan` stops the move and plans
//! again; the plan travels in the snapshot (`Snapshot::build`). Both are refused outside a build.
use crate::build_common;

use mamstm::assembly::report::BuildReport;
use mamstm::config::input::Input;
use mamstm::config::settings::Settings;
use mamstm::instrument::safety::Guarded;
use mamstm::session::build_view::BuildView;
use mamstm::session::run::{MoietyPlan, NoObserver, Outcome, SessionConfig, spawn_directed};
use mamstm::session::{Command, Event, SessionHandle};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A simulated ring build on the library API: the session's handle, its task and the report.
fn ring_build(seed: u64) -> (SessionHandle, tokio::task::JoinHandle<Outcome>, Arc<Mutex<BuildReport>>) {
    let input = Input::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("input.json")).unwrap();
    // Two spare blocks: one skipped still leaves one for every site.
    let b = build_common::setup(input, "docs/structures/ring.toml", seed, 2);
    let inst = Guarded::new(b.inst, b.settings.safety.clone(), Duration::from_secs(5));
    let (handle, task) = spawn_directed(inst, b.cfg, NoObserver, Some(Box::new(b.director)));
    (handle, task, b.report)
}

/// Waits for an info line containing `what`; returns every line seen.
async fn until_info(h: &mut SessionHandle, what: &str, seen: &mut Vec<String>) {
    let t = tokio::time::timeout(Duration::from_secs(120), async {
        while let Some(e) = h.events.recv().await {
            if let Event::Info(l) = e {
                let hit = l.contains(what);
                seen.push(l);
                if hit {
                    return;
                }
            }
        }
        panic!("the session ended before {what:?}: {seen:#?}");
    });
    t.await.unwrap_or_else(|_| panic!("no {what:?} within 120 s: {seen:#?}"));
}

/// The plan in the first snapshot that satisfies `want` (the session publishes it once the
/// block of the move is found, after the plan's info line).
async fn plan_where(h: &mut SessionHandle, want: impl Fn(&BuildView) -> bool) -> BuildView {
    let wait = h.snapshots.wait_for(|s| s.build.as_ref().is_some_and(&want));
    let s = tokio::time::timeout(Duration::from_secs(60), wait)
        .await
        .expect("in time")
        .expect("session alive");
    s.build.clone().unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn skip_and_replan_steer_the_build_and_it_still_finishes() {
    let (mut h, task, report) = ring_build(4);
    let cmd = h.commander();
    let mut seen = Vec::new();
    until_info(&mut h, "plan 1:", &mut seen).await;
    let plan = plan_where(&mut h, |b| b.plans == 1).await;
    assert_eq!(plan.sites.len(), 8);
    assert!(plan.route.len() >= 2 && plan.current_site.is_some(), "{plan:?}");
    assert_eq!(plan.links.len(), 8, "one planned move per open site: {plan:?}");
    assert_eq!(plan.route[0], plan.links[0].0, "the route starts at the first planned block");
    cmd.send(Command::SkipBlock).await.unwrap();
    until_info(&mut h, "skipped by the user", &mut seen).await;
    until_info(&mut h, "plan 2:", &mut seen).await;
    assert_eq!(plan_where(&mut h, |b| b.plans >= 2).await.skipped.len(), 1);
    cmd.send(Command::Replan).await.unwrap();
    until_info(&mut h, "re-plan asked by the user", &mut seen).await;
    until_info(&mut h, "build: plan", &mut seen).await;
    let outcome = task.await.unwrap();
    let r = report.lock().unwrap().clone();
    assert_eq!(r.skipped_nm.len(), 1, "{}", r.text());
    let whys: Vec<&str> = r.moves.iter().map(|m| m.why.as_str()).collect();
    assert_eq!(whys[0], "skipped by the user", "{whys:?}");
    assert!(whys[1..].contains(&"re-plan asked by the user"), "{whys:?}");
    let last = h.snapshots.borrow().build.clone().unwrap();
    assert!(last.route.is_empty() && last.current_site.is_none(), "nothing under way at the end");
    // Where the skipped block stays depends on when the skip arrives (the session takes it before
    // its next manipulation, a race with this thread). Left within the clearance of a site, it
    // makes that site unreachable: the build must then say so and name it, not loop.
    // The session ends normally either way: the build is over, complete or stopped short.
    assert_eq!(outcome, Outcome::Finished, "{seen:#?}");
    if r.complete {
        assert_eq!(last.progress(), "8 of 8 sites");
    } else {
        let why = r.stopped.clone().unwrap_or_default();
        assert!(why.contains("no safe plan") && why.contains("the skipped block"), "{}", r.text());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn skip_and_replan_are_refused_outside_a_build() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let input = Input::load(&repo.join("input.json")).unwrap();
    let settings = Settings::default();
    let plans = vec![MoietyPlan {
        position_nm: (0.0, 0.0),
        goals: vec![(30.0, 0.0)],
    }];
    let inst = mamstm::session::simulated::sim_instrument(&input, &settings, &plans, 1, false);
    let cfg = SessionConfig {
        moieties: plans,
        max_steps: Some(50),
        min_interval: Duration::from_millis(20),
        seed: 1,
        ..SessionConfig::new(input, settings.clone())
    };
    let inst = Guarded::new(inst, settings.safety.clone(), Duration::from_secs(5));
    let (h, task) = spawn_directed(inst, cfg, NoObserver, None);
    let cmd = h.commander();
    let e = cmd.send(Command::SkipBlock).await.unwrap_err();
    assert_eq!(e, "only while a structure is built (mamstm build)");
    let e = cmd.send(Command::Replan).await.unwrap_err();
    assert!(e.contains("only while a structure is built"), "{e}");
    assert!(h.snapshots.borrow().build.is_none());
    cmd.send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn goal_and_mask_commands_are_refused_in_a_build_and_a_queued_skip_wins_over_a_replan() {
    let (mut h, task, report) = ring_build(6);
    let cmd = h.commander();
    let mut seen = Vec::new();
    until_info(&mut h, "plan 1:", &mut seen).await;
    plan_where(&mut h, |b| b.plans == 1).await;
    cmd.send(Command::Pause).await.unwrap();
    // The plan chooses the blocks and goals: nothing may edit them, and the ASM sweep (drags
    // back and forth over the blocks) must not run over a structure.
    for c in [
        Command::AddGoal((1.0, 1.0)),
        Command::DeleteLastGoal,
        Command::MoveGoal { index: 0, to_nm: (1.0, 1.0) },
        Command::SelectMoiety(0),
        Command::AddMoiety((1.0, 1.0)),
        Command::GoalFromTip,
        Command::MoietyFromTip,
        Command::MeasureMask,
    ] {
        let e = cmd.send(c.clone()).await.unwrap_err();
        assert!(e.starts_with("not in a build"), "{c:?}: {e}");
    }
    // Skip then re-plan while paused: the skip is kept (it re-plans too), not replaced.
    cmd.send(Command::SkipBlock).await.unwrap();
    cmd.send(Command::Replan).await.unwrap();
    cmd.send(Command::Resume).await.unwrap();
    until_info(&mut h, "skipped by the user", &mut seen).await;
    until_info(&mut h, "build: plan", &mut seen).await;
    cmd.send(Command::Abort).await.unwrap();
    assert_eq!(task.await.unwrap(), Outcome::Aborted);
    let r = report.lock().unwrap().clone();
    let whys: Vec<&str> = r.moves.iter().map(|m| m.why.as_str()).collect();
    assert_eq!(whys.first(), Some(&"skipped by the user"), "{whys:?}");
    assert!(!whys.contains(&"re-plan asked by the user"), "{whys:?}");
    assert_eq!(r.skipped_nm.len(), 1, "{}", r.text());
}
