//! The Action Space Mask routine (paper section 1.4, Fig 10): shuttle one moiety back and forth
//! between two fixed points with lateral drags at every (v, z) pair of the action grid, image and
//! detect after each, and keep the pairs that move it without picking it up. docs/asm.md.

pub mod geometry;
pub mod hooks;
pub mod order;
pub mod output;
pub mod rig;
pub mod tally;
pub mod track;

pub use hooks::{DragRecord, Headless, MaskHooks, Pickup, PickupAction, Progress};

use crate::config::envelope::SafetySettings;
use crate::config::input::Input;
use crate::config::mask_file::{MaskFileDoc, PairRecord, Verdict};
use crate::config::settings::Settings;
use crate::instrument::safety::Guarded;
use crate::instrument::{DragSpec, Instrument, InstrumentError};
use crate::vision::DetectParams;
use geometry::{FixedPoints, Xy, dist, drag_direction_deg, drag_path};
use tally::{Counts, DragOutcome, classify};
use track::{Look, Sighting};

/// The least displacement that counts as "moved" (d_lat × moved fraction), nm: ten times the
/// detector's position error, so that noise never passes for a move.
pub const MIN_MOVED_NM: f64 = 0.3;
/// Most drags per (v, z) pair (`--repeats`).
pub const MAX_REPEATS: u32 = 100;

/// Everything the sweep needs to know.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskPlan {
    /// Biases of the grid, mV.
    pub v_mv: Vec<f64>,
    /// Approaches of the grid, nm.
    pub z_nm: Vec<f64>,
    /// Drag length d_lat, nm.
    pub d_lat_nm: f64,
    /// A drag "moved" the moiety when it went at least this fraction of d_lat.
    pub moved_fraction: f64,
    /// Drags per pair.
    pub repeats: u32,
    /// Tip speed of a drag, nm/s.
    pub speed_nm_s: f64,
    /// How far behind the moiety a drag starts, nm.
    pub lat_offset_nm: f64,
    /// max(length, width) of the moiety, nm.
    pub moiety_nm: f64,
    /// Round moiety (no orientation): drags run along `axis_deg`.
    pub isotropic: bool,
    /// The drag axis of an isotropic moiety, degrees from lab x.
    pub axis_deg: f64,
    /// Where to look for the moiety first, lab nm (`None`: at the tip).
    pub start_nm: Option<Xy>,
    /// Side of the first scan, nm.
    pub first_frame_nm: f64,
    /// Pixel size of every scan, nm.
    pub pixel_nm: f64,
    /// Detector settings.
    pub detect: DetectParams,
}

impl MaskPlan {
    /// The plan for input.json's (v, z) grid, moiety and lateral settings.
    pub fn from_input(input: &Input, settings: &Settings, d_lat_nm: f64) -> Self {
        let (a, m, lat) = (&input.actions, &input.raw.moiety, &input.raw.lateral);
        let moiety_nm = m.length_nm.max(m.width_nm);
        let sim = &settings.imaging;
        Self {
            v_mv: a.v.values(),
            z_nm: a.z.values(),
            d_lat_nm,
            moved_fraction: 0.5,
            repeats: 1,
            speed_nm_s: lat.speed_nm_s,
            lat_offset_nm: moiety_nm * lat.offset_factor,
            moiety_nm,
            isotropic: m.isotropic,
            axis_deg: 0.0,
            start_nm: None,
            first_frame_nm: sim.frame_nm.max(4.0 * moiety_nm),
            pixel_nm: sim.frame_nm / sim.pixels as f64,
            detect: DetectParams::for_input(m),
        }
    }

    /// Refuses a plan that could not run to the end inside the envelope, before anything moves.
    pub fn check(&self, limits: &SafetySettings) -> Result<(), AsmError> {
        let bad = |m: String| Err(AsmError::Plan(m));
        // Both fixed points and every drag lie within d_lat of each other: beyond the area's
        // smaller side they cannot all be inside it.
        let [x0, y0, x1, y1] = limits.area_nm;
        let side = (x1 - x0).min(y1 - y0);
        if !(self.d_lat_nm.is_finite() && self.d_lat_nm > 0.0 && self.d_lat_nm < side) {
            return bad(format!(
                "d_lat = {} nm (--d-lat): allowed: > 0 and < {side} nm, the smaller side of safety.area_nm",
                self.d_lat_nm
            ));
        }
        if !(self.moved_fraction > 0.0 && self.moved_fraction <= 1.0) {
            return bad(format!("moved fraction {} must be in (0, 1]", self.moved_fraction));
        }
        if self.d_lat_nm * self.moved_fraction < MIN_MOVED_NM {
            return bad(format!(
                "d_lat × moved fraction = {} nm (--d-lat, --moved-fraction): allowed: ≥ {MIN_MOVED_NM} nm, so that \"moved\" is a displacement the detection resolves (its position error is ~0.03 nm), not noise",
                crate::util::short_num(self.d_lat_nm * self.moved_fraction)
            ));
        }
        if !(1..=MAX_REPEATS).contains(&self.repeats) {
            return bad(format!("--repeats {}: allowed: 1 … {MAX_REPEATS}", self.repeats));
        }
        if self.v_mv.is_empty() || self.z_nm.is_empty() {
            return bad("at least one repeat and one (v, z) pair are needed".into());
        }
        if let Some(v) = self.v_mv.iter().find(|v| v.abs() > limits.max_bias_mV) {
            return bad(format!("v = {v} mV exceeds safety.max_bias_mV = {}", limits.max_bias_mV));
        }
        if let Some(z) = self.z_nm.iter().find(|z| !(0.0..=limits.max_approach_nm).contains(*z)) {
            return bad(format!("z = {z} nm is outside 0 … safety.max_approach_nm = {}", limits.max_approach_nm));
        }
        if !(self.speed_nm_s > 0.0 && self.speed_nm_s <= limits.max_drag_speed_nm_s) {
            return bad(format!(
                "speed {} nm/s is outside (0, safety.max_drag_speed_nm_s = {}]",
                self.speed_nm_s, limits.max_drag_speed_nm_s
            ));
        }
        Ok(())
    }

    /// Number of (v, z) pairs.
    pub fn pairs(&self) -> usize {
        self.v_mv.len() * self.z_nm.len()
    }

    /// Extra room around the drag path in a tracking frame, nm.
    fn margin_nm(&self) -> f64 {
        self.moiety_nm + 1.0
    }

    fn look(&self, limits: &SafetySettings) -> Look {
        Look {
            pixel_nm: self.pixel_nm,
            isotropic: self.isotropic,
            detect: self.detect.clone(),
            area_nm: limits.area_nm,
        }
    }
}

/// Why the sweep could not go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Failure {
    /// An instrument call failed or was refused.
    #[error(transparent)]
    Instrument(#[from] InstrumentError),
    /// The first scan showed no moiety.
    #[error("no moiety found near ({:.2}, {:.2}) nm in the first scan", .0.0, .0.1)]
    NotFound(Xy),
    /// After a re-preparation no moiety was found at v_fix_start.
    #[error("no moiety found at v_fix_start ({:.2}, {:.2}) nm after re-preparation", .0.0, .0.1)]
    Lost(Xy),
}

/// The routine's error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AsmError {
    /// The plan is inconsistent or outside the safety envelope; nothing was sent.
    #[error("mask plan: {0}")]
    Plan(String),
    /// The sweep failed part-way; `partial` holds what was measured until then.
    #[error("mask sweep: {reason}")]
    Failed {
        /// What went wrong.
        reason: Failure,
        /// The pairs measured before it.
        partial: Box<MaskFileDoc>,
    },
}

impl AsmError {
    /// What was measured before the failure, if anything ran.
    pub fn partial(&self) -> Option<&MaskFileDoc> {
        match self {
            AsmError::Plan(_) => None,
            AsmError::Failed { partial, .. } => Some(partial),
        }
    }
}

/// Measures the mask through the safety envelope; the instrument is left in its safe state
/// whatever happens. A sweep stopped by a hook (or a headless pick-up) returns what it measured,
/// with `stopped` set.
pub async fn measure_mask<I: Instrument>(inst: &mut Guarded<I>, plan: &MaskPlan, hooks: &mut impl MaskHooks) -> Result<MaskFileDoc, AsmError> {
    measure_mask_until(inst, plan, hooks, std::future::pending()).await
}

/// [`measure_mask`] that ends as soon as `stop` completes (an Abort): the drag or scan under way
/// is dropped where it is, the instrument goes to its safe state, and the pairs measured so far
/// are returned with `stopped` set to what `stop` says.
pub async fn measure_mask_until<I: Instrument>(
    inst: &mut Guarded<I>,
    plan: &MaskPlan,
    hooks: &mut impl MaskHooks,
    stop: impl Future<Output = String>,
) -> Result<MaskFileDoc, AsmError> {
    plan.check(inst.limits())?;
    let mut sweep = Sweep::new(plan, plan.look(inst.limits()));
    let ended = tokio::select! {
        r = sweep.run(inst, hooks) => Ended::Ran(r),
        why = stop => Ended::Stopped(why),
    };
    let result = match ended {
        Ended::Ran(r) => r,
        Ended::Stopped(why) => {
            sweep.stopped = Some(format!("{why} after {} of {} pairs", sweep.pairs.len(), plan.pairs()));
            Ok(())
        }
    };
    let safe = inst.safe_state().await;
    let doc = sweep.doc();
    match result.and(safe.map_err(Failure::from)) {
        Ok(()) => Ok(doc),
        Err(reason) => Err(AsmError::Failed {
            reason,
            partial: Box::new(doc),
        }),
    }
}

/// How the sweep's future ended: by itself, or cut by the caller's stop.
enum Ended {
    /// It ran to its end (or its failure).
    Ran(Result<(), Failure>),
    /// `stop` completed first; what it said.
    Stopped(String),
}

/// The state of one sweep.
struct Sweep<'p> {
    plan: &'p MaskPlan,
    look: Look,
    fixed: Option<FixedPoints>,
    /// Where the moiety was last seen.
    at: Option<Sighting>,
    pairs: Vec<PairRecord>,
    stopped: Option<String>,
}

impl<'p> Sweep<'p> {
    fn new(plan: &'p MaskPlan, look: Look) -> Self {
        Self {
            plan,
            look,
            fixed: None,
            at: None,
            pairs: Vec::new(),
            stopped: None,
        }
    }

    async fn run<I: Instrument>(&mut self, inst: &mut Guarded<I>, hooks: &mut impl MaskHooks) -> Result<(), Failure> {
        let first = self.first_sighting(inst).await?;
        let phi = first.phi_deg.unwrap_or(self.plan.axis_deg);
        self.fixed = Some(FixedPoints::new(first.pos, phi, self.plan.d_lat_nm));
        self.at = Some(first);
        for row in order::sweep_order(&self.plan.v_mv, &self.plan.z_nm) {
            let mut gone = false;
            for &z in &row.z_nm {
                let rec = if gone {
                    Counts::default().record(row.v_mv, z)
                } else {
                    self.measure_pair(inst, hooks, row.v_mv, z).await?
                };
                let picked = rec.verdict == Verdict::PickedUp;
                self.pairs.push(rec.clone());
                let progress = Progress {
                    done: self.pairs.len(),
                    total: self.plan.pairs(),
                };
                if hooks.on_pair(&rec, progress).is_break() {
                    self.stopped = Some(format!("stopped by the caller after v = {} mV, z = {z} nm", row.v_mv));
                    return Ok(());
                }
                if picked {
                    gone = true;
                    if !self.after_pickup(inst, hooks, row.v_mv, z).await? {
                        return Ok(());
                    }
                }
            }
        }
        Ok(())
    }

    /// The first scan: where the moiety is, and so the fixed points.
    async fn first_sighting<I: Instrument>(&self, inst: &mut Guarded<I>) -> Result<Sighting, Failure> {
        let at = match self.plan.start_nm {
            Some(p) => p,
            None => inst.tip_position().await?,
        };
        self.look_at(inst, at).await?.ok_or(Failure::NotFound(at))
    }

    /// One scan of the first-frame size around `at`, any moiety within it.
    async fn look_at<I: Instrument>(&self, inst: &mut Guarded<I>, at: Xy) -> Result<Option<Sighting>, Failure> {
        let side = self.plan.first_frame_nm;
        Ok(self.look.find(inst, at, side, &[(at, side / 2.0)]).await?)
    }

    /// `repeats` drags at (v, z), fewer if one picks the moiety up.
    async fn measure_pair<I: Instrument>(
        &mut self,
        inst: &mut Guarded<I>,
        hooks: &mut impl MaskHooks,
        v: f64,
        z: f64,
    ) -> Result<PairRecord, Failure> {
        let mut counts = Counts::default();
        for repeat in 0..self.plan.repeats {
            let rec = self.drag_once(inst, v, z, repeat).await?;
            hooks.on_drag(&rec);
            // An instrument that never waits (the simulator at full speed) would otherwise give a
            // caller's stop no chance to run before the whole sweep is done.
            tokio::task::yield_now().await;
            counts.add(rec.outcome);
            if rec.outcome == DragOutcome::PickedUp {
                break;
            }
        }
        Ok(counts.record(v, z))
    }

    /// One drag towards the farther fixed point, then a scan to see where the moiety went.
    async fn drag_once<I: Instrument>(&mut self, inst: &mut Guarded<I>, v: f64, z: f64, repeat: u32) -> Result<DragRecord, Failure> {
        let plan = self.plan;
        let (fixed, at) = (self.fixed.expect("fixed points"), self.at.expect("a sighting"));
        let phi = at.phi_deg.unwrap_or_else(|| axis_deg(&fixed));
        let dir = drag_direction_deg(at.pos, phi, plan.d_lat_nm, fixed.farther(at.pos));
        let (start, end) = drag_path(at.pos, dir, plan.d_lat_nm, plan.lat_offset_nm);
        let drag = DragSpec {
            approach_nm: z,
            bias_mv: v,
            start_nm: start,
            end_nm: end,
            speed_nm_s: plan.speed_nm_s,
        };
        inst.drag(drag).await?;
        let centre = ((at.pos.0 + end.0) / 2.0, (at.pos.1 + end.1) / 2.0);
        let side = plan.d_lat_nm + 2.0 * plan.margin_nm();
        // Likeliest first: moved to the end, stayed, anywhere in the frame.
        let guesses = [(end, plan.moiety_nm), (at.pos, plan.moiety_nm), (centre, side / 2.0)];
        let seen = self.look.find(inst, centre, side, &guesses).await?;
        let outcome = classify(seen.map(|s| dist(s.pos, at.pos)), plan.d_lat_nm, plan.moved_fraction);
        if let Some(s) = seen {
            self.at = Some(s);
        }
        Ok(DragRecord {
            drag,
            repeat,
            from_nm: at.pos,
            phi_deg: phi,
            to_nm: seen.map(|s| s.pos),
            outcome,
        })
    }

    /// Asks the hooks; on `Resume` finds the re-prepared moiety. Returns whether to go on.
    async fn after_pickup<I: Instrument>(&mut self, inst: &mut Guarded<I>, hooks: &mut impl MaskHooks, v: f64, z: f64) -> Result<bool, Failure> {
        let fixed = self.fixed.expect("fixed points");
        let phi_deg = self.at.and_then(|s| s.phi_deg).unwrap_or_else(|| axis_deg(&fixed));
        let pickup = Pickup {
            v_mv: v,
            z_nm: z,
            fixed,
            phi_deg,
        };
        if hooks.on_pickup(&pickup).await == PickupAction::Stop {
            self.stopped = Some(format!(
                "the moiety was picked up at v = {v} mV, z = {z} nm; the sweep stopped there (re-prepare and resume to measure the rest)"
            ));
            return Ok(false);
        }
        // Make sure the instrument is imaging again before looking (the tip may have been conditioned).
        inst.safe_state().await?;
        let s = self.look_at(inst, fixed.start).await?.ok_or(Failure::Lost(fixed.start))?;
        self.at = Some(s);
        Ok(true)
    }

    /// The mask file: measured pairs in order, then every pair not reached as not measured.
    fn doc(&self) -> MaskFileDoc {
        let mut pairs = self.pairs.clone();
        for row in order::sweep_order(&self.plan.v_mv, &self.plan.z_nm) {
            for &z in &row.z_nm {
                if !pairs.iter().any(|p| p.v_mV == row.v_mv && p.z_nm == z) {
                    pairs.push(Counts::default().record(row.v_mv, z));
                }
            }
        }
        MaskFileDoc {
            schema: "mamstm.mask/1".into(),
            d_lat_nm: self.plan.d_lat_nm,
            repeats: self.plan.repeats,
            moved_fraction: self.plan.moved_fraction,
            pairs,
            fixed_points_nm: self.fixed.map(|f| [[f.start.0, f.start.1], [f.end.0, f.end.1]]),
            stopped: self.stopped.clone(),
        }
    }
}

/// The direction start → end of the fixed points, degrees (the axis of an isotropic moiety).
fn axis_deg(f: &FixedPoints) -> f64 {
    (f.end.1 - f.start.1).atan2(f.end.0 - f.start.0).to_degrees()
}
