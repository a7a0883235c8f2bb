//! A fake session for tests and demos: publishes a hand-made snapshot, applies commands to it,
//! acknowledges them and emits the matching events. It records every command it received.

use crate::config::input::Mode;
use crate::config::mask_file::Verdict;
use crate::geom::Pose;
use crate::image::ScanFrame;
use crate::session::snapshot::{ActionView, Counters, MaskCell, MaskView, MoietyView, StateView};
use crate::session::{Command, Event, Request, RunStatus, SessionHandle, Snapshot};
use std::sync::{Arc, Mutex};
use tokio::sync::{mpsc, watch};

/// The fake's side: what it received, and its task.
#[derive(Debug)]
pub struct FakeSession {
    /// Every command received, in order.
    pub received: Arc<Mutex<Vec<Command>>>,
    /// The task (ends when the handle's command sender is dropped).
    pub task: tokio::task::JoinHandle<()>,
}

/// Starts a fake session publishing `snapshot`; returns the UI's handle and the fake.
pub fn spawn(snapshot: Snapshot) -> (SessionHandle, FakeSession) {
    let (cmd_tx, cmd_rx) = mpsc::channel(32);
    let (snap_tx, snap_rx) = watch::channel(Arc::new(snapshot));
    let (ev_tx, ev_rx) = mpsc::channel(64);
    let received = Arc::new(Mutex::new(Vec::new()));
    let task = tokio::spawn(serve(cmd_rx, snap_tx, ev_tx, received.clone()));
    (
        SessionHandle {
            commands: cmd_tx,
            snapshots: snap_rx,
            events: ev_rx,
        },
        FakeSession { received, task },
    )
}

async fn serve(
    mut rx: mpsc::Receiver<Request>,
    snaps: watch::Sender<Arc<Snapshot>>,
    events: mpsc::Sender<Event>,
    received: Arc<Mutex<Vec<Command>>>,
) {
    while let Some(req) = rx.recv().await {
        received.lock().expect("fake session log").push(req.command.clone());
        let mut s = (**snaps.borrow()).clone();
        let result = apply(&mut s, &req.command);
        if let Ok(Some(ev)) = &result {
            let _ = events.send(ev.clone()).await;
        }
        snaps.send_replace(Arc::new(s));
        let _ = req.ack.send(result.map(|_| ()));
    }
}

/// Applies a command to the snapshot like the real session would; returns its event.
fn apply(s: &mut Snapshot, c: &Command) -> Result<Option<Event>, String> {
    if s.status.is_final() {
        return Err("the run has ended".into());
    }
    let (active, n, tip) = (s.active, s.moieties.len(), s.tip_nm);
    let m = s.moieties.get_mut(active).ok_or("no moiety")?;
    Ok(Some(match c {
        Command::Pause => {
            s.status = RunStatus::Paused;
            Event::Paused
        }
        Command::Resume => {
            s.status = RunStatus::Running;
            Event::Resumed
        }
        Command::Abort => {
            s.status = RunStatus::Aborted;
            Event::Aborted
        }
        Command::AddGoal(p) => {
            m.goals.push(*p);
            Event::Info(format!("goal {} at ({:.2}, {:.2}) nm", m.goals.len(), p.0, p.1))
        }
        Command::DeleteLastGoal if m.goals.len() > m.goal_index => {
            m.goals.pop();
            Event::Info("last goal deleted".into())
        }
        Command::DeleteLastGoal => return Err("no goal left to delete".into()),
        Command::MoveGoal { index, to_nm } => {
            *m.goals.get_mut(*index).ok_or("no such goal")? = *to_nm;
            return Ok(None);
        }
        Command::SelectMoiety(i) if *i < n => {
            s.active = *i;
            Event::Info(format!("moiety {i} selected"))
        }
        Command::SelectMoiety(_) => return Err("no such moiety".into()),
        Command::AddMoiety(p) => {
            let mut new = m.clone();
            (new.pose.x, new.pose.y) = *p;
            new.goals.clear();
            new.goal_index = 0;
            s.moieties.push(new);
            s.active = s.moieties.len() - 1;
            Event::Info(format!("moiety {} added", s.active))
        }
        Command::GoalFromTip => {
            m.goals.push(tip.ok_or("tip position unknown")?);
            Event::Info("goal from the tip position".into())
        }
        Command::MoietyFromTip => {
            let (x, y) = tip.ok_or("tip position unknown")?;
            (m.pose.x, m.pose.y) = (x, y);
            return Ok(None);
        }
        Command::MeasureMask => Event::Info("ASM: measured (fake)".into()),
        Command::SetMode(mode) => {
            s.mode = *mode;
            Event::ModeSwitched(*mode)
        }
        Command::SetEpsilon(e) => {
            s.epsilon = *e;
            Event::Info(format!("ε = {e:.2}"))
        }
        Command::TipChanged => {
            s.counters.tip_changes += 1;
            s.counters.last_tip_change_n = Some(s.counters.manipulations);
            Event::TipChangeMarked { n: s.counters.manipulations }
        }
        Command::SkipBlock | Command::Replan => {
            let b = s.build.as_mut().ok_or("only while a structure is built (mamstm build)")?;
            if *c == Command::SkipBlock {
                b.skipped.push((m.pose.x, m.pose.y));
            }
            b.plans += 1;
            Event::Info(format!("{} (fake)", c.name()))
        }
    }))
}

/// A build in progress: a ring of 6 sites of radius 3 nm, 2 filled, the moving block on its way
/// to site 2 round one waypoint, two more planned moves.
pub fn demo_build_snapshot() -> Snapshot {
    use crate::session::build_view::{BuildView, SiteView};
    let sites: Vec<SiteView> = (0..6)
        .map(|k| {
            let a = std::f64::consts::PI / 3.0 * f64::from(k);
            SiteView {
                at_nm: (3.0 * a.cos(), 3.0 * a.sin()),
                filled: k < 2,
                species: 0,
            }
        })
        .collect();
    let mut s = demo_snapshot();
    let site2 = sites[2].at_nm;
    let m = &mut s.moieties[0];
    (m.pose.x, m.pose.y) = (4.0, 4.5);
    (m.goals, m.goal_index, m.reached, m.path) = (vec![(1.0, 5.5), site2], 0, 0, vec![(5.0, 5.0), (4.5, 4.8), (4.0, 4.5)]);
    s.moieties.truncate(1);
    s.adsorbates = vec![(-6.0, -5.0), (6.0, -5.5), (-6.5, 5.0)];
    s.build = Some(BuildView {
        links: vec![((5.0, 5.0), 2), ((-6.0, -5.0), 4), ((6.0, -5.5), 5)],
        route: vec![(5.0, 5.0), (1.0, 5.5), site2],
        current_site: Some(2),
        skipped: vec![(-6.5, 5.0)],
        plans: 3,
        sites,
        species: vec![],
        moving_species: None,
    });
    s.frame = Some(ScanFrame::square((0.0, 0.0), 16.0, 128));
    s
}

/// [`demo_build_snapshot`] as a mixed build: even sites take Ag adatoms, odd ones H2Pc
/// molecules; the block under way is an adatom (to site 2).
pub fn demo_mixed_build_snapshot() -> Snapshot {
    let mut s = demo_build_snapshot();
    if let Some(b) = &mut s.build {
        for (k, site) in b.sites.iter_mut().enumerate() {
            site.species = k % 2;
        }
        b.species = vec!["Ag".into(), "H2Pc".into()];
        b.moving_species = Some(0);
    }
    s
}

/// A deterministic snapshot with something in every panel (two moieties, goals, a mask).
pub fn demo_snapshot() -> Snapshot {
    let path: Vec<(f64, f64)> = (0..12)
        .map(|i| (-1.0 + 0.2 * f64::from(i), -2.0 + 0.1 * f64::from(i * i) / 4.0))
        .collect();
    let rewards: Vec<f32> = (0..150).map(|i| (i as f32 * 0.37).sin() * 0.6 + i as f32 / 150.0 - 0.5).collect();
    Snapshot {
        status: RunStatus::Running,
        mode: Mode::Vertical,
        epsilon: 0.3,
        radius_nm: 0.3,
        moieties: vec![
            MoietyView {
                pose: Pose {
                    x: 1.2,
                    y: -0.8,
                    theta_deg: 30.0,
                },
                path,
                goals: vec![(-1.0, -2.0), (3.0, 1.0), (4.5, 3.0)],
                goal_index: 1,
                reached: 1,
            },
            MoietyView {
                pose: Pose {
                    x: -3.0,
                    y: 2.0,
                    theta_deg: 120.0,
                },
                path: vec![],
                goals: vec![(-4.0, -1.0)],
                goal_index: 0,
                reached: 0,
            },
        ],
        active: 0,
        adsorbates: vec![(-5.0, 4.0), (5.5, -3.5), (0.0, 4.5)],
        state: Some(StateView {
            d_nm: 2.62,
            phi_deg: -12.5,
            index: 37,
            d_bin: 4,
            phi_bin: 5,
        }),
        action: Some(ActionView {
            index: 1234,
            v_mv: 650.0,
            z_nm: 0.15,
            x_nm: 0.2,
            y_nm: -0.1,
            explore: false,
            q: 0.412,
        }),
        last_reward: Some(0.35),
        last_displacement_nm: Some((0.21, 0.12)),
        rewards,
        manipulations_per_goal: vec![41, 33, 20, 14, 9, 8],
        counters: Counters {
            manipulations: 125,
            goals_reached: 6,
            distinct_actions: 87,
            n_actions: 2304,
            refusals: 1,
            tip_changes: 0,
            last_tip_change_n: None,
        },
        tip_nm: Some((1.4, -0.9)),
        drag_nm: Some(((0.8, -1.2), (1.4, -0.9))),
        frame: Some(ScanFrame::square((1.2, -0.8), 6.0, 64)),
        image: None,
        confidence: Some(0.93),
        mask: demo_mask(),
        elapsed_s: 754.0,
        run_dir: Some("runs/demo".into()),
        build: None,
        agent: Default::default(),
        instrument: Some(crate::session::snapshot::InstrumentView {
            name: "Nanonis at 127.0.0.1:6501 (control 6502)".into(),
            imaging: Some((100.0, 50.0)),
            pulse_s: 0.1,
            drag_nm_s: 2.0,
        }),
        last_step_s: Some(2.4),
        moiety: Some(crate::config::input::MoietyFile::default()),
        instrument_time: crate::instrument::ledger::InstrumentTime {
            instrument_s: 3754.0,
            imaging_s: 3310.0,
            scans: 131,
            pixels: 131 * 64 * 64,
        },
        unrecorded: Default::default(),
    }
}

fn demo_mask() -> MaskView {
    let v_mv: Vec<f64> = (0..19).map(|i| 100.0 + 50.0 * f64::from(i)).collect();
    let z_nm: Vec<f64> = (1..=8).map(|i| 0.05 * f64::from(i)).collect();
    let cells = (0..z_nm.len())
        .map(|zi| {
            (0..v_mv.len())
                .map(|vi| match vi + 2 * zi {
                    _ if vi == 0 => MaskCell::Excluded,
                    s if s < 8 => MaskCell::Measured(Verdict::Unchanged),
                    s if s < 22 => MaskCell::Measured(Verdict::Moved),
                    s if s < 24 => MaskCell::Measured(Verdict::PickedUp),
                    _ if vi % 4 == 0 => MaskCell::Allowed,
                    _ => MaskCell::Measured(Verdict::NotMeasured),
                })
                .collect()
        })
        .collect();
    MaskView {
        mode: Default::default(),
        v_mv,
        z_nm,
        cells,
    }
}
