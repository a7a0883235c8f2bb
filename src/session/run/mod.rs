//! The session loop (paper Fig 11): image → detect → state → choose → check → manipulate →
//! re-image → detect → reward → learn, goal after goal, moiety after moiety.

use super::command::{Command, Request};
use super::event::Event;
use super::record::{STEP_SCHEMA, Seen, StepRecord};
use super::snapshot::{ActionView, MaskCell, MoietyView, RunStatus, Snapshot, StateView};
use super::{Commander, SessionHandle};
use crate::config::input::{Input, Mode};
use crate::geom::Pose;
use crate::geom::frames::{agent_frame, drag_path, goal_vector, motion, polar, tip_position};
use crate::image::{ScanFrame, ScanImage, ScanPurpose};
use crate::instrument::erased::AnyInstrument;
use crate::instrument::safety::Guarded;
use crate::instrument::{Channel, DragSpec, Instrument, InstrumentError, PulseSpec};
use crate::learn::{Agent, Transition};
use crate::vision::{DetectParams, find_moiety};
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Instant;
use tokio::sync::{mpsc, watch};

pub use super::observer::{NoObserver, Observer};
pub use super::plan::{MoietyPlan, ReferencePlan};
pub use super::setup::{Locate, Outcome, SessionConfig};
pub use mask_view::mask_view;

mod commands;
mod directed;
mod imaging;
mod keep_out;
mod locate;
mod manipulate;
mod mask;
mod mask_view;
mod parked;
mod publish;
mod species;

/// A moiety's live state in the loop.
#[derive(Debug, Clone)]
struct Moiety {
    pose: Pose,
    confidence: f64,
    goals: Vec<(f64, f64)>,
    goal_index: usize,
    reached: usize,
    path: VecDeque<(f64, f64)>,
    since_goal: u32,
}

/// The running session.
struct Session<I: Instrument, O: Observer> {
    inst: Guarded<I>,
    cfg: SessionConfig,
    observer: O,
    agents: [Option<Agent>; 2],
    mode: Mode,
    epsilon: f64,
    moieties: Vec<Moiety>,
    active: usize,
    status: RunStatus,
    snap: Snapshot,
    commands: mpsc::Receiver<Request>,
    deferred: VecDeque<Request>,
    snapshots: watch::Sender<Arc<Snapshot>>,
    events: mpsc::Sender<Event>,
    started: Instant,
    detect: DetectParams,
    /// Last known reference position (lab nm).
    reference: Option<(f64, f64)>,
    /// An Abort was taken by a long command (the ASM sweep): end the session.
    abort_requested: bool,
    /// Steers a build move by move (see `directed.rs`); None for a plain run.
    director: Option<Box<dyn super::director::Director>>,
    /// The director ended the work short of complete (a build with open sites left).
    stopped_short: bool,
    /// Manipulations of the current directed move.
    move_steps: u32,
    /// The user asked to skip the moving block or re-plan (taken before the next manipulation).
    interrupt: Option<super::build_view::Interrupt>,
    /// Every goal of a lapped list is reached and stays so: the loop waits for new goals.
    idle: bool,
    /// A moiety whose position is not known yet waits for the user to say where it is.
    unplaced: Option<usize>,
    /// The scans now taken image the outcome of a manipulation not yet recorded: they are kept
    /// under its number (the one after the count), not the one before.
    imaging_outcome: bool,
    /// The ASM view of the mode not shown now, per mode (kept across a switch).
    mask_views: [Option<crate::config::mask_file::MaskView>; 2],
    /// The species being moved (index into `parked`; 0 unless a mixed build).
    species: usize,
    /// The other species of a mixed build, each with its input, agents, mode and ε (`None` at
    /// the index of the species being moved); one `None` otherwise.
    parked: Vec<Option<parked::Parked>>,
}

/// The wait of an interactive lapped run whose goals are all reached without a manipulation.
const IDLE_WAIT: &str = "every goal is reached: add a goal to go on, or quit";
/// Capacity of the command and event channels.
const CHANNEL: usize = 64;
/// Rewards kept in snapshots.
const REWARDS_KEPT: usize = 500;
/// Path points kept per moiety.
const PATH_KEPT: usize = 2000;

/// Starts a session on its own task; returns the front-end's handle and the task.
pub fn spawn<I: Instrument + 'static, O: Observer + 'static>(
    inst: Guarded<I>,
    cfg: SessionConfig,
    observer: O,
) -> (SessionHandle, tokio::task::JoinHandle<Outcome>) {
    spawn_directed(inst, cfg, observer, None)
}

/// Starts a session whose moves a director chooses (a build), or a plain one when None.
pub fn spawn_directed<I: Instrument + 'static, O: Observer + 'static>(
    inst: Guarded<I>,
    cfg: SessionConfig,
    observer: O,
    director: Option<Box<dyn super::director::Director>>,
) -> (SessionHandle, tokio::task::JoinHandle<Outcome>) {
    start(inst.erased(), cfg, Box::new(observer), director)
}

/// [`spawn_directed`] on the erased instrument and observer: the session loop is compiled for
/// these two types only.
fn start(
    inst: Guarded<AnyInstrument>,
    cfg: SessionConfig,
    observer: Box<dyn Observer>,
    director: Option<Box<dyn super::director::Director>>,
) -> (SessionHandle, tokio::task::JoinHandle<Outcome>) {
    let (ctx, crx) = mpsc::channel(CHANNEL);
    let (etx, erx) = mpsc::channel(CHANNEL * 16);
    let (stx, srx) = watch::channel(Arc::new(Snapshot::default()));
    let mode = cfg.input.raw.mode;
    let epsilon = cfg.input.raw.q_learning.epsilon;
    let moieties = cfg
        .moieties
        .iter()
        .map(|m| Moiety {
            pose: Pose {
                x: m.position_nm.0,
                y: m.position_nm.1,
                theta_deg: 0.0,
            },
            confidence: 0.0,
            goals: expand_goals(&m.goals, if cfg.cyclic { 1 } else { cfg.laps.max(1) }),
            goal_index: 0,
            reached: 0,
            path: VecDeque::new(),
            since_goal: 0,
        })
        .collect();
    let s = Session {
        inst,
        observer,
        agents: [None, None],
        mode,
        epsilon,
        moieties,
        active: 0,
        status: RunStatus::Starting,
        snap: Snapshot::default(),
        commands: crx,
        deferred: VecDeque::new(),
        snapshots: stx,
        events: etx,
        started: Instant::now(),
        detect: DetectParams::for_input(&cfg.input.raw.moiety),
        reference: cfg.reference.map(|r| r.position_nm),
        abort_requested: false,
        director,
        stopped_short: false,
        move_steps: 0,
        interrupt: None,
        idle: false,
        unplaced: None,
        imaging_outcome: false,
        mask_views: [None, None],
        species: 0,
        parked: std::iter::once(None)
            .chain(cfg.species.iter().map(|i| Some(parked::Parked::of(i.clone()))))
            .collect(),
        cfg,
    };
    let task = tokio::spawn(s.run());
    (
        SessionHandle {
            commands: ctx,
            snapshots: srx,
            events: erx,
        },
        task,
    )
}

fn expand_goals(goals: &[(f64, f64)], laps: u32) -> Vec<(f64, f64)> {
    (0..laps).flat_map(|_| goals.iter().copied()).collect()
}

/// What a manipulation attempt came to.
enum Attempt {
    /// Done: learn from it.
    Done(Box<StepRecord>),
    /// The envelope refused the action; try another.
    Refused,
    /// The session must stop or wait; the status says why.
    Stop,
    /// A directed move failed (the block lost or picked up): ask the director.
    Failed(String),
}

impl<I: Instrument, O: Observer> Session<I, O> {
    async fn run(mut self) -> Outcome {
        // A panic in the loop must still leave the instrument safe: catch it, then go on below.
        let outcome = match (CatchUnwind {
            inner: Box::pin(self.main()),
        })
        .await
        {
            Ok(o) => o,
            Err(msg) => Outcome::Failed(format!("internal error (panic): {msg}")),
        };
        // A move cut short is a move of the build's report (and of its journal) like any other.
        let cut = match &outcome {
            Outcome::StepLimit => Some("interrupted: the manipulation limit".to_string()),
            Outcome::Aborted => Some("interrupted: aborted".to_string()),
            Outcome::Failed(e) => Some(format!("interrupted: {e}")),
            Outcome::Finished => None,
        };
        if let (Some(why), false) = (cut, self.moieties.is_empty()) {
            let last = self.result(false, why);
            if let Some(d) = self.director.as_mut() {
                d.stopped(&last);
            }
        }
        // Whatever happened, the instrument ends in the safe state.
        if let Err(e) = self.inst.safe_state().await {
            self.emit(Event::Error(format!("could not reach the safe state: {e}"))).await;
        }
        // The time after the last record is in no record: said apart, so that the records and it
        // add up to the session's total.
        let tail = self.inst.take_time();
        self.snap.unrecorded.add(&tail);
        self.observer.unrecorded(&tail);
        let agents = parked::all_agents(&self.agents, &self.parked);
        if let Err(e) = self.observer.finish(&agents, &outcome) {
            let _ = self.events.try_send(Event::Error(format!("journal: {e}")));
        }
        self.status = match &outcome {
            Outcome::Finished | Outcome::StepLimit => RunStatus::Finished,
            Outcome::Aborted => RunStatus::Aborted,
            Outcome::Failed(e) => RunStatus::Failed(e.clone()),
        };
        let final_event = match &outcome {
            // A build that stopped short ends its work too, but no goal list is complete.
            Outcome::Finished if self.stopped_short => Event::Info("build stopped short: instrument in the safe state".into()),
            Outcome::Finished => Event::Finished,
            Outcome::StepLimit => Event::Info("stopped at the manipulation limit: instrument in the safe state".into()),
            Outcome::Aborted => Event::Aborted,
            Outcome::Failed(e) => Event::Error(e.clone()),
        };
        self.emit(final_event).await;
        self.publish();
        // Answer commands that arrive after the end so front-ends never hang.
        self.commands.close();
        while let Ok(r) = self.commands.try_recv() {
            let _ = r.ack.send(Err("the session has ended".into()));
        }
        outcome
    }

    /// The loop proper; returns how it ended.
    async fn main(&mut self) -> Outcome {
        // A resumed run knows where a moiety it has moved is; one never moved is located anew.
        let restored = |i: usize| self.cfg.resume.as_ref().is_some_and(|r| r.moieties.get(i).is_some_and(Option::is_some));
        let in_frame = self.cfg.locate == super::setup::Locate::InFrame && !restored(0);
        // resume: tables, goals, mode, ε and counters of the run being continued.
        if let Some(r) = self.cfg.resume.take() {
            self.restore(r);
        }
        // Start from a known state: a previous process may have died mid-manipulation (feedback
        // off, tip approached) and the controller keeps that state.
        if let Err(e) = self.inst.safe_state().await {
            return self.instrument_failed(e).await;
        }
        self.snap.instrument = Some(self.instrument_view().await);
        for k in &self.cfg.load_q.clone() {
            if let Err(e) = self.agent_mut_for(k.0).load_table(&k.1) {
                return Outcome::Failed(e);
            }
        }
        self.publish();
        self.warn_lateral_mask().await;
        if self.director.is_some()
            && let Some(o) = self.next_move(None).await
        {
            return o;
        }
        // A directed session has located its first block in next_move.
        let n = if self.director.is_none() { self.moieties.len() } else { 0 };
        for i in 0..n {
            self.active = i;
            let located = if i == 0 && in_frame {
                self.locate_in_frame(i).await
            } else {
                self.locate_initial(i).await
            };
            if let Some(o) = located {
                return o;
            }
        }
        self.active = 0;
        self.status = RunStatus::Running;
        self.publish();
        let mut n_steps = 0u64;
        let limit = self.cfg.max_steps.unwrap_or(u64::MAX).min(self.cfg.settings.safety.max_manipulations);
        let mut refused: Vec<usize> = Vec::new();
        loop {
            if let Some(o) = self.handle_commands().await {
                return o;
            }
            if !self.advance_goals().await && self.director.is_none() {
                if !(self.cfg.cyclic && self.cfg.interactive) {
                    return Outcome::Finished;
                }
                // "Until stopped" with nothing to move: wait for new goals (or an abort, a quit)
                // instead of lapping in place; handle_commands blocks until one comes.
                self.idle = true;
                self.status = RunStatus::WaitingForUser(IDLE_WAIT.into());
                let _ = self.inst.safe_state().await;
                continue;
            }
            if let Some(o) = self.directed_check().await {
                return o;
            }
            if n_steps >= limit {
                self.emit(Event::Info(format!("manipulation limit {limit} reached"))).await;
                return Outcome::StepLimit;
            }
            let t0 = Instant::now();
            match self.manipulate(&mut refused).await {
                Ok(Attempt::Done(rec)) => {
                    self.snap.last_step_s = Some(t0.elapsed().as_secs_f64());
                    n_steps += 1;
                    self.move_steps += 1;
                    refused.clear();
                    if let Some(r) = self.cfg.reference.filter(|r| r.every > 0 && n_steps.is_multiple_of(r.every as u64))
                        && let Err(e) = self.follow_reference(r).await
                    {
                        return self.instrument_failed(e).await;
                    }
                    if let Err(e) = self.record(*rec).await {
                        self.status = RunStatus::WaitingForUser(format!("journal: {e}"));
                        self.emit(Event::Error(format!("journal: {e}; paused in the safe state"))).await;
                        let _ = self.inst.safe_state().await;
                    }
                }
                Ok(Attempt::Refused) => {}
                Ok(Attempt::Failed(why)) => {
                    if let Some(o) = self.move_failed(why).await {
                        return o;
                    }
                }
                Ok(Attempt::Stop) => {
                    let _ = self.inst.safe_state().await;
                    self.publish();
                }
                Err(o) => return o,
            }
            if let Some(o) = self.pace().await {
                return o;
            }
        }
    }

    // resume: applies a resume state (see src/session/resume.rs).
    fn restore(&mut self, r: super::resume::ResumeState) {
        (self.mode, self.epsilon) = (r.mode, r.epsilon);
        for (s, &(mode, eps)) in r.species_modes.iter().enumerate() {
            self.restore_mode(s, mode, eps);
        }
        for mut a in r.agents {
            let eps = r.species_modes.get(a.species).map_or(r.epsilon, |m| m.1);
            a.set_epsilon(eps);
            self.restore_agent(a);
        }
        for (m, s) in self.moieties.iter_mut().zip(r.moieties) {
            if let Some(s) = s {
                (m.goal_index, m.reached, m.since_goal, m.pose) = (s.goal_index, s.reached, s.since_goal, s.pose);
            }
        }
        self.snap.counters.manipulations = r.manipulations;
        self.snap.counters.goals_reached = r.goals_reached as _;
    }

    /// What the instrument line shows: the instrument, its imaging conditions, the pulse and drag.
    async fn instrument_view(&mut self) -> super::snapshot::InstrumentView {
        let imaging = self.inst.imaging().await.ok().map(|i| (i.bias_mv, i.setpoint_pa));
        super::snapshot::InstrumentView {
            name: self.inst.describe(),
            imaging,
            pulse_s: self.cfg.input.raw.vertical.t_max_s,
            drag_nm_s: self.cfg.input.raw.lateral.speed_nm_s,
        }
    }

    /// In lateral mode with a mask no ASM sweep measured, says so (and how to measure one).
    async fn warn_lateral_mask(&mut self) {
        if self.mode != Mode::Lateral {
            return;
        }
        if let Some(w) = self.cfg.input.lateral_mask_warning() {
            self.emit(Event::Warning(w)).await;
        }
        let builtin = matches!(self.cfg.input.raw.mask.of(Mode::Lateral),
            crate::config::input::MaskFile::Path(p) if p == crate::config::mask_file::BUILTIN_SIM_LATERAL);
        if builtin && self.cfg.settings.instrument.kind != crate::config::settings::InstrumentKind::Sim {
            let w = "the lateral mask is the built-in one, measured on the simulator: measure your instrument's (A, or `mamstm mask --instrument`)";
            self.emit(Event::Warning(w.into())).await;
        }
    }

    /// The agent of a mode (created on first use: each mode keeps its own Q-table).
    fn agent_mut_for(&mut self, mode: Mode) -> &mut Agent {
        let k = mode as usize;
        if self.agents[k].is_none() {
            // Species 0 keeps the seeds runs always had; every other (species, mode) its own.
            let seed = self.cfg.seed.wrapping_add((self.species * 2 + k) as u64);
            let mut a = Agent::new(&self.cfg.input, mode, seed);
            a.set_epsilon(self.epsilon);
            a.species = self.species;
            self.agents[k] = Some(a);
        }
        self.agents[k].as_mut().expect("just created")
    }

    /// Counts a tip change (suspected or marked) at the current manipulation count.
    fn count_tip_change(&mut self) {
        self.count_tip_change_at(self.snap.counters.manipulations);
    }

    /// Counts a tip change at manipulation `n`.
    fn count_tip_change_at(&mut self, n: u64) {
        let c = &mut self.snap.counters;
        c.tip_changes += 1;
        c.last_tip_change_n = Some(n);
    }

    async fn emit(&mut self, e: Event) {
        // One line a manipulation would grow host.log by megabytes a night: those at debug.
        if matches!(e, Event::StepDone { .. }) {
            tracing::debug!(target: "mamstm::session", "{}", e.describe());
        } else {
            tracing::info!(target: "mamstm::session", "{}", e.describe());
        }
        if let Err(err) = self.observer.event(&e) {
            tracing::error!("journal: {err}");
        }
        // A full event stream drops the newest rather than stalling the instrument.
        let _ = self.events.try_send(e);
    }

    /// Waits the configured interval between manipulations, applying commands meanwhile.
    async fn pace(&mut self) -> Option<Outcome> {
        if self.cfg.min_interval.is_zero() {
            // On the simulator nothing in a step waits: let the tasks it woke (the attach hub,
            // which tokio keeps in this worker's unstealable LIFO slot) run before the next one.
            tokio::task::yield_now().await;
            return None;
        }
        let deadline = tokio::time::Instant::now() + self.cfg.min_interval;
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(deadline) => return None,
                req = self.commands.recv() => match req {
                    Some(r) => {
                        if let Some(o) = self.apply(r).await {
                            return Some(o);
                        }
                    }
                    None => {
                        tokio::time::sleep_until(deadline).await;
                        return None;
                    }
                },
            }
        }
    }
}

/// Polls a future, turning a panic into an error (what `FutureExt::catch_unwind` does, without
/// the dependency).
struct CatchUnwind<F> {
    inner: std::pin::Pin<Box<F>>,
}

impl<F: std::future::Future> std::future::Future for CatchUnwind<F> {
    type Output = Result<F::Output, String>;

    fn poll(mut self: std::pin::Pin<&mut Self>, cx: &mut std::task::Context<'_>) -> std::task::Poll<Self::Output> {
        let inner = &mut self.inner;
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| inner.as_mut().poll(cx))) {
            Ok(std::task::Poll::Ready(v)) => std::task::Poll::Ready(Ok(v)),
            Ok(std::task::Poll::Pending) => std::task::Poll::Pending,
            Err(p) => {
                let msg = p
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned());
                std::task::Poll::Ready(Err(msg.unwrap_or_else(|| "unknown".into())))
            }
        }
    }
}

impl SessionHandle {
    /// Waits until the session publishes a final status.
    pub async fn wait_final(&mut self) -> Arc<Snapshot> {
        loop {
            let s = self.snapshots.borrow_and_update().clone();
            if s.status.is_final() {
                return s;
            }
            if self.snapshots.changed().await.is_err() {
                return self.snapshots.borrow().clone();
            }
        }
    }
}

/// Convenience for tests and front-ends: a commander from a handle.
pub fn commander(h: &SessionHandle) -> Commander {
    h.commander()
}
