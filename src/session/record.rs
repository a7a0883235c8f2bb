//! The step record: one per manipulation, everything needed to replay the learning.

pub use crate::instrument::ledger::ScanCharge;
use serde::{Deserialize, Serialize};

/// Schema version of step records.
pub const STEP_SCHEMA: u32 = 1;

/// One detection in a record.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Seen {
    /// x, lab nm.
    pub x_nm: f64,
    /// y, lab nm.
    pub y_nm: f64,
    /// Orientation, deg (0 for isotropic moieties).
    pub theta_deg: f64,
    /// Detection confidence.
    pub confidence: f64,
}

/// One manipulation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Schema version.
    pub schema: u32,
    /// Manipulation number in the run (1-based).
    pub n: u64,
    /// UTC time, seconds since the Unix epoch.
    pub time_s: f64,
    /// Moiety index.
    pub moiety: usize,
    /// Goal index in its trajectory.
    pub goal_index: usize,
    /// Goal, lab nm.
    pub goal_nm: (f64, f64),
    /// `vertical` or `lateral`.
    pub mode: String,
    /// Real distance before, nm.
    pub d_nm: f64,
    /// Real angle before, deg.
    pub phi_deg: f64,
    /// State index.
    pub state: usize,
    /// Action index.
    pub action: usize,
    /// Action (v mV, z nm, x nm, y nm).
    pub action_values: (f64, f64, f64, f64),
    /// Random choice.
    pub explore: bool,
    /// ε in force.
    pub epsilon: f64,
    /// Detection before.
    pub before: Seen,
    /// Detection after.
    pub after: Seen,
    /// Goal vector before, moiety frame, nm.
    pub goal_vec_nm: (f64, f64),
    /// Displacement in the moiety frame at t, nm.
    pub disp_nm: (f64, f64),
    /// Rotation, deg.
    pub rot_deg: f64,
    /// Real distance after, nm.
    pub d_after_nm: f64,
    /// Reward.
    pub reward: f32,
    /// Q(s, a) before the update.
    pub q_before: f32,
    /// Q(s, a) after.
    pub q_after: f32,
    /// Species of the moiety in a mixed build (index into the structure's species; the agent
    /// that learnt it is this species' agent for `mode`). Absent, i.e. 0, otherwise.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub species: usize,
    /// Instrument time since the previous record, s: this manipulation, the scans that found the
    /// moiety again, and whatever came before it (the first locate, a build's overview). 0 in
    /// records written before it was kept.
    #[serde(default)]
    pub instrument_s: f64,
    /// Of it, imaging (frames set and scanned), s.
    #[serde(default)]
    pub imaging_s: f64,
    /// The scans of that time (frame, pixels, s), in order.
    #[serde(default)]
    pub scans: Vec<ScanCharge>,
}

/// Leaves a zero species out of the record (single-species runs keep their format).
fn is_zero(k: &usize) -> bool {
    *k == 0
}
