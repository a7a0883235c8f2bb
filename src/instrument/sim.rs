//! The simulated instrument: a surface with moieties that respond to pulses and drags by the
//! simulator's response models, rendered scans, optional drift and realistic timing. It records
//! the command stream so tests can assert what reached the "microscope".

use super::{Capabilities, Channel, DragSpec, Imaging, Instrument, InstrumentResult, PulseSpec, Trace};
use crate::config::settings::SimSettings;
use crate::geom::Pose;
use crate::geom::frames::agent_frame;
use crate::image::{ScanFrame, ScanImage};
use crate::sim::contact::{self, Footprint};
use crate::sim::model::{LateralOutcome, ResponseModel};
use crate::sim::render::{self, Noise, RenderMoiety};
use crate::sim::rng::{Purpose, stream};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::sync::{Arc, Mutex, MutexGuard};

/// One moiety on the simulated surface.
#[derive(Debug, Clone, PartialEq)]
pub struct SimMoiety {
    /// Pose in surface coordinates (nm, deg).
    pub pose: Pose,
    /// Length, nm.
    pub length_nm: f64,
    /// Width, nm.
    pub width_nm: f64,
    /// Round (adatom): no orientation.
    pub isotropic: bool,
    /// False once picked up onto the tip.
    pub on_surface: bool,
    /// Its species: the index of the response model pulses and drags on it use.
    pub species: usize,
}

/// One call that reached the simulated instrument.
#[derive(Debug, Clone, PartialEq)]
pub enum SimCall {
    /// Scan frame set.
    SetFrame(ScanFrame),
    /// A scan.
    Scan(Channel),
    /// Imaging conditions set.
    SetImaging(Imaging),
    /// Tip moved with feedback on.
    MoveTip((f64, f64)),
    /// Feedback switched off.
    FeedbackOff,
    /// Tip approached below imaging height, nm.
    Approach(f64),
    /// Bias pulse.
    Pulse(PulseSpec),
    /// Drag started.
    Drag(DragSpec),
    /// A drag ran to its end.
    DragDone,
    /// Tip back at imaging height.
    Retract,
    /// Feedback switched on.
    FeedbackOn,
    /// Tip withdrawn.
    Withdraw,
    /// Safe state reached.
    SafeState,
    /// The simulated tip changed after this many manipulations (`simulation.tip_changes`).
    TipChange(u64),
}

/// The simulated world (shared with [`SimHandle`]).
#[derive(Debug, Clone)]
pub struct World {
    /// Moieties.
    pub moieties: Vec<SimMoiety>,
    /// Fixed reference adsorbates, surface nm.
    pub references: Vec<(f64, f64)>,
    /// Tip position, instrument nm.
    pub tip: (f64, f64),
    /// Z feedback on.
    pub feedback: bool,
    /// Approach below imaging height, nm.
    pub approach_nm: f64,
    /// Imaging conditions.
    pub imaging: Imaging,
    /// Current scan frame.
    pub frame: ScanFrame,
    /// Simulated time, s.
    pub clock_s: f64,
    /// Drift of the surface relative to instrument coordinates, nm/s.
    pub drift_nm_s: (f64, f64),
    /// Every call, in order.
    pub log: Vec<SimCall>,
}

impl World {
    /// Drift offset now: a surface point p appears at p + offset in instrument coordinates.
    pub fn drift_offset(&self) -> (f64, f64) {
        (self.drift_nm_s.0 * self.clock_s, self.drift_nm_s.1 * self.clock_s)
    }

    /// An instrument position in surface coordinates.
    pub fn to_surface(&self, p: (f64, f64)) -> (f64, f64) {
        let o = self.drift_offset();
        (p.0 - o.0, p.1 - o.1)
    }

    /// A moiety's pose in instrument coordinates.
    pub fn apparent(&self, m: &SimMoiety) -> Pose {
        let o = self.drift_offset();
        Pose {
            x: m.pose.x + o.0,
            y: m.pose.y + o.1,
            ..m.pose
        }
    }

    /// Whether the instrument is in the safe state (feedback on, at imaging height).
    pub fn is_safe(&self) -> bool {
        self.feedback && self.approach_nm == 0.0
    }
}

/// A handle on the simulated world that outlives moving the instrument into a session.
#[derive(Debug, Clone)]
pub struct SimHandle(Arc<Mutex<World>>);

impl SimHandle {
    /// Locks the world (poisoning is ignored: the world stays readable after a panic).
    pub fn world(&self) -> MutexGuard<'_, World> {
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The recorded calls.
    pub fn log(&self) -> Vec<SimCall> {
        self.world().log.clone()
    }

    /// Puts a picked-up moiety back on the surface (the simulator's stand-in for re-preparing).
    pub fn redeposit(&self, index: usize, pose: Pose) {
        let mut w = self.world();
        if let Some(m) = w.moieties.get_mut(index) {
            m.pose = pose;
            m.on_surface = true;
        }
    }

    /// Puts the picked-up moiety last seen nearest `pose` back there; false when none is off
    /// the surface.
    pub fn redeposit_lifted(&self, pose: Pose) -> bool {
        let mut w = self.world();
        let d = |m: &SimMoiety| (m.pose.x - pose.x).hypot(m.pose.y - pose.y);
        let lifted = w.moieties.iter_mut().filter(|m| !m.on_surface).min_by(|a, b| d(a).total_cmp(&d(b)));
        let Some(m) = lifted else { return false };
        (m.pose, m.on_surface) = (pose, true);
        true
    }
}

/// The simulated instrument.
#[derive(Debug)]
pub struct SimInstrument {
    world: Arc<Mutex<World>>,
    /// One response model per species (index = `SimMoiety::species`).
    models: Vec<ResponseModel>,
    settings: SimSettings,
    rng: ChaCha8Rng,
    image_rng: ChaCha8Rng,
    /// Realtime factor: 0 = no waiting, 1 = real instrument timing.
    time_scale: f64,
    /// Pulses and drags made (input.json `simulation.tip_changes` count them).
    manipulations: u64,
}

impl SimInstrument {
    /// A surface with the given moieties, seeded, all responding by `model`.
    pub fn new(settings: SimSettings, model: ResponseModel, moieties: Vec<SimMoiety>, seed: u64) -> Self {
        Self::with_species(settings, vec![model], moieties, seed)
    }

    /// A surface with moieties of several species, each responding by `models[m.species]`
    /// (a species without a model, or an empty list, responds by the first or the default).
    pub fn with_species(settings: SimSettings, mut models: Vec<ResponseModel>, moieties: Vec<SimMoiety>, seed: u64) -> Self {
        if models.is_empty() {
            models.push(ResponseModel::new(Default::default(), false));
        }
        let world = World {
            moieties,
            references: settings.references_nm.iter().map(|p| (p[0], p[1])).collect(),
            tip: (0.0, 0.0),
            feedback: true,
            approach_nm: 0.0,
            imaging: Imaging::default(),
            frame: {
                let d = crate::config::settings::ImagingSettings::default();
                ScanFrame::square((0.0, 0.0), d.frame_nm, d.pixels)
            },
            clock_s: 0.0,
            drift_nm_s: (settings.drift_nm_per_min[0] / 60.0, settings.drift_nm_per_min[1] / 60.0),
            log: Vec::new(),
        };
        let time_scale = if settings.realtime { 1.0 } else { 0.0 };
        Self {
            world: Arc::new(Mutex::new(world)),
            models,
            settings,
            rng: stream(seed, Purpose::Simulator),
            image_rng: stream(seed, Purpose::Imaging),
            time_scale,
            manipulations: 0,
        }
    }

    /// Sets the realtime factor (0 = instant, 1 = real timing).
    pub fn set_time_scale(&mut self, s: f64) {
        self.time_scale = s.max(0.0);
    }

    /// Counts one manipulation and puts in the tip changes due before it (the agent is not told:
    /// it has to notice).
    fn next_manipulation(&mut self) {
        let done = self.manipulations;
        self.manipulations += 1;
        let mut changed = false;
        for m in &mut self.models {
            changed |= m.advance(done);
        }
        if changed {
            tracing::info!("simulator: the tip changed after {done} manipulations (simulation.tip_changes)");
            self.world().log.push(SimCall::TipChange(done));
        }
    }

    /// A handle on the world for inspection and simulator-only actions.
    pub fn handle(&self) -> SimHandle {
        SimHandle(self.world.clone())
    }

    fn world(&self) -> MutexGuard<'_, World> {
        self.world.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn record(&self, c: SimCall) {
        self.world().log.push(c);
    }

    /// Lets simulated time pass (and real time, scaled), in small sleeps so a drop is immediate.
    async fn pass(&self, secs: f64) {
        self.world().clock_s += secs;
        let mut left = secs * self.time_scale;
        while left > 0.0 {
            let step = left.min(0.02);
            tokio::time::sleep(crate::util::secs(step)).await;
            left -= step;
        }
    }

    /// Index of the on-surface moiety nearest a surface point within `reach` nm.
    fn nearest(&self, w: &World, p: (f64, f64), reach: f64) -> Option<usize> {
        w.moieties
            .iter()
            .enumerate()
            .filter(|(_, m)| m.on_surface)
            .map(|(i, m)| (i, (m.pose.x - p.0).hypot(m.pose.y - p.1)))
            .filter(|&(_, d)| d <= reach)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    }

    fn render_now(&mut self) -> ScanImage {
        let (frame, moieties, refs) = {
            let w = self.world();
            let ms: Vec<RenderMoiety> = w
                .moieties
                .iter()
                .filter(|m| m.on_surface)
                .map(|m| RenderMoiety {
                    pose: w.apparent(m),
                    length_nm: m.length_nm,
                    width_nm: m.width_nm,
                    isotropic: m.isotropic,
                })
                .collect();
            let o = w.drift_offset();
            let refs: Vec<(f64, f64)> = w.references.iter().map(|r| (r.0 + o.0, r.1 + o.1)).collect();
            (w.frame, ms, refs)
        };
        let noise = Noise {
            white_pm: self.settings.noise_pm,
            line_pm: self.settings.line_noise_pm,
            tilt_pm_per_nm: self.settings.tilt_pm_per_nm,
        };
        render::render(&frame, &moieties, &refs, &noise, &mut self.image_rng)
    }

    fn current_trace(&mut self, base_pa: f64, duration_s: f64, jump_at: Option<f64>, i_max: f64) -> Trace {
        let n = 50;
        let mut tr = Trace::default();
        for k in 0..n {
            let t = duration_s * k as f64 / (n - 1) as f64;
            let step = if jump_at.is_some_and(|j| t >= j) { 0.6 } else { 1.0 };
            let i = base_pa * step * (1.0 + 0.02 * self.rng.random::<f64>());
            tr.t_s.push(t as f32);
            tr.current_pa.push(i as f32);
            if i.abs() > i_max {
                tr.stopped_early = true;
                break;
            }
        }
        tr
    }
}

impl Instrument for SimInstrument {
    fn describe(&self) -> String {
        let w = self.world();
        format!(
            "simulated instrument ({} moieties, {} nm surface)",
            w.moieties.len(),
            self.settings.surface_nm
        )
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            pulse_current_limit: true,
            current_channel: true,
        }
    }

    fn clock_s(&self) -> Option<f64> {
        Some(self.world().clock_s)
    }

    async fn set_frame(&mut self, frame: ScanFrame) -> InstrumentResult<()> {
        let t = self.settings.timing;
        // The frame's offset moves at the move speed, then the piezo settles.
        let moved = {
            let mut w = self.world();
            let d = crate::geom::dist(w.frame.centre_nm, frame.centre_nm);
            w.frame = frame;
            w.log.push(SimCall::SetFrame(frame));
            d
        };
        self.pass(moved / t.move_speed_nm_s + t.frame_settle_s).await;
        Ok(())
    }

    async fn scan(&mut self, channel: Channel) -> InstrumentResult<ScanImage> {
        self.record(SimCall::Scan(channel));
        let f = self.world().frame;
        let line = self.settings.timing.line_s(f.size_nm.0, f.pixels.0, self.settings.line_time_s);
        self.pass(f.pixels.1 as f64 * line).await;
        let mut img = self.render_now();
        if channel == Channel::Current {
            let sp = self.world().imaging.setpoint_pa;
            img.data.iter_mut().for_each(|h| *h = (sp * (2.0 * *h as f64).exp()) as f32);
            img.channel = "Current".into();
            img.unit = "pA".into();
        }
        Ok(img)
    }

    async fn imaging(&mut self) -> InstrumentResult<Imaging> {
        Ok(self.world().imaging)
    }

    async fn set_imaging(&mut self, imaging: Imaging) -> InstrumentResult<()> {
        let mut w = self.world();
        w.imaging = imaging;
        w.log.push(SimCall::SetImaging(imaging));
        Ok(())
    }

    async fn move_tip(&mut self, to_nm: (f64, f64), speed_nm_s: f64) -> InstrumentResult<()> {
        let dist = {
            let mut w = self.world();
            let d = (to_nm.0 - w.tip.0).hypot(to_nm.1 - w.tip.1);
            w.tip = to_nm;
            w.log.push(SimCall::MoveTip(to_nm));
            d
        };
        self.pass(dist / speed_nm_s.max(1e-6)).await;
        Ok(())
    }

    async fn tip_position(&mut self) -> InstrumentResult<(f64, f64)> {
        Ok(self.world().tip)
    }

    async fn pulse(&mut self, p: PulseSpec) -> InstrumentResult<Trace> {
        self.next_manipulation();
        {
            let mut w = self.world();
            w.feedback = false;
            w.log.push(SimCall::FeedbackOff);
            w.approach_nm = p.approach_nm;
            w.log.push(SimCall::Approach(p.approach_nm));
            w.log.push(SimCall::Pulse(p));
        }
        self.pass(self.settings.timing.feedback_settle_s).await;
        let (moved, base) = {
            let w = self.world().clone();
            let tip_s = w.to_surface(w.tip);
            let base = w.imaging.setpoint_pa * (2.0 * p.approach_nm).exp() * (p.bias_mv.abs() / w.imaging.bias_mv.abs().max(1.0)).sqrt();
            let moved = match self.nearest(&w, tip_s, 3.0) {
                Some(i) => {
                    let m = &w.moieties[i];
                    // An isotropic moiety's frame is the lab frame, as the agent's (geom::frames).
                    let frame = agent_frame(m.pose, m.isotropic);
                    let (ax, ay) = frame.to_frame((tip_s.0 - m.pose.x, tip_s.1 - m.pose.y));
                    let mut new = model_for(&self.models, m).pulse(frame, p.bias_mv, p.approach_nm, ax, ay, &mut self.rng);
                    if m.isotropic {
                        new.theta_deg = m.pose.theta_deg;
                    }
                    let new = stop_at_contact(&w.moieties, i, new);
                    let moved = new != m.pose;
                    self.world().moieties[i].pose = new;
                    moved
                }
                None => false,
            };
            (moved, base)
        };
        let jump = moved.then(|| p.duration_s * self.rng.random::<f64>());
        let tr = self.current_trace(base, p.duration_s, jump, p.i_max_pa);
        self.pass(tr.t_s.last().copied().unwrap_or(0.0) as f64 + self.settings.timing.feedback_settle_s)
            .await;
        let mut w = self.world();
        w.approach_nm = 0.0;
        w.log.push(SimCall::Retract);
        w.feedback = true;
        w.log.push(SimCall::FeedbackOn);
        Ok(tr)
    }

    async fn drag(&mut self, d: DragSpec) -> InstrumentResult<Trace> {
        self.next_manipulation();
        let t = self.settings.timing;
        let to_start = crate::geom::dist(self.world().tip, d.start_nm);
        self.pass(to_start / t.move_speed_nm_s + t.feedback_settle_s).await;
        {
            let mut w = self.world();
            w.log.push(SimCall::Drag(d));
            w.tip = d.start_nm;
            w.feedback = false;
            w.log.push(SimCall::FeedbackOff);
            w.approach_nm = d.approach_nm;
            w.log.push(SimCall::Approach(d.approach_nm));
        }
        // Move in steps so that an abort (drop) leaves the tip part-way, as on a real instrument.
        let steps = 20;
        let dt = d.length_nm() / d.speed_nm_s / steps as f64;
        let mut tr = Trace::default();
        for k in 1..=steps {
            self.pass(dt).await;
            let f = k as f64 / steps as f64;
            let mut w = self.world();
            w.tip = (
                d.start_nm.0 + f * (d.end_nm.0 - d.start_nm.0),
                d.start_nm.1 + f * (d.end_nm.1 - d.start_nm.1),
            );
            tr.t_s.push((dt * k as f64) as f32);
            tr.current_pa.push((w.imaging.setpoint_pa * (2.0 * d.approach_nm).exp()) as f32);
            tr.z_nm.push(-d.approach_nm as f32);
        }
        let w = self.world().clone();
        let (s, e) = (w.to_surface(d.start_nm), w.to_surface(d.end_nm));
        let mid = ((s.0 + e.0) / 2.0, (s.1 + e.1) / 2.0);
        let hit = self
            .nearest(&w, mid, d.length_nm() / 2.0 + 0.5)
            .filter(|&i| on_path(&w.moieties[i].pose, s, e, 0.6));
        if let Some(i) = hit {
            let (pose, outcome) = model_for(&self.models, &w.moieties[i]).drag(w.moieties[i].pose, d.bias_mv, d.approach_nm, e, &mut self.rng);
            let pose = stop_at_contact(&w.moieties, i, pose);
            let mut wm = self.world();
            wm.moieties[i].pose = pose;
            if outcome == LateralOutcome::PickedUp {
                wm.moieties[i].on_surface = false;
            }
        }
        self.pass(t.feedback_settle_s).await;
        let mut w = self.world();
        w.log.push(SimCall::DragDone);
        w.approach_nm = 0.0;
        w.log.push(SimCall::Retract);
        w.feedback = true;
        w.log.push(SimCall::FeedbackOn);
        Ok(tr)
    }

    async fn withdraw(&mut self) -> InstrumentResult<()> {
        let mut w = self.world();
        w.approach_nm = 0.0;
        w.feedback = true;
        w.log.push(SimCall::Withdraw);
        Ok(())
    }

    async fn safe_state(&mut self) -> InstrumentResult<()> {
        let mut w = self.world();
        if !w.feedback {
            w.feedback = true;
            w.log.push(SimCall::FeedbackOn);
        }
        w.approach_nm = 0.0;
        w.log.push(SimCall::SafeState);
        Ok(())
    }
}

/// Moiety `i`'s new pose, stopped where it first touches another on-surface moiety on its way
/// (`sim::contact`: two adsorbates never overlap, the one that moves stops at the other).
fn stop_at_contact(all: &[SimMoiety], i: usize, new: Pose) -> Pose {
    let others: Vec<Footprint> = all
        .iter()
        .enumerate()
        .filter(|(j, o)| *j != i && o.on_surface)
        .map(|(_, o)| o.footprint())
        .collect();
    contact::stop_at_contact(&all[i].footprint(), new, &others)
}

impl SimMoiety {
    /// Its footprint on the surface.
    fn footprint(&self) -> Footprint {
        Footprint {
            pose: self.pose,
            length_nm: self.length_nm,
            width_nm: self.width_nm,
            isotropic: self.isotropic,
        }
    }
}

/// The response model of a moiety's species (the first when its species has none).
fn model_for<'a>(models: &'a [ResponseModel], m: &SimMoiety) -> &'a ResponseModel {
    models.get(m.species).unwrap_or(&models[0])
}

/// Whether a pose's centre lies within `tol` nm of the segment s–e.
fn on_path(p: &Pose, s: (f64, f64), e: (f64, f64), tol: f64) -> bool {
    let (vx, vy) = (e.0 - s.0, e.1 - s.1);
    let len2 = vx * vx + vy * vy;
    let t = if len2 > 0.0 {
        (((p.x - s.0) * vx + (p.y - s.1) * vy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (cx, cy) = (s.0 + t * vx, s.1 + t * vy);
    (p.x - cx).hypot(p.y - cy) <= tol
}
