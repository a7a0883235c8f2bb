//! What a session is given besides the instrument, what it restores on a resume, and how it ends.

use super::plan::{MoietyPlan, ReferencePlan};
use crate::config::input::{Input, Mode};
use crate::config::settings::Settings;
use crate::geom::Pose;
use crate::learn::Agent;
use std::time::Duration;

/// Everything a session needs besides the instrument.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    /// The learning problem.
    pub input: Input,
    /// Instrument, safety, UI settings.
    pub settings: Settings,
    /// Moieties to move, one after the other, sharing one Q-table per mode.
    pub moieties: Vec<MoietyPlan>,
    /// Start again from the first goal when the last is reached (the demonstration's laps).
    pub cyclic: bool,
    /// Laps of the goal list (ignored when cyclic).
    pub laps: u32,
    /// Most manipulations (the safety limit applies too).
    pub max_steps: Option<u64>,
    /// Least time between manipulations.
    pub min_interval: Duration,
    /// Seed of the agent.
    pub seed: u64,
    /// Q-tables to start from, per mode.
    pub load_q: Vec<(Mode, std::path::PathBuf)>,
    /// Other adsorbates known from an overview (lab nm).
    pub adsorbates: Vec<(f64, f64)>,
    /// Re-imaging tries with a larger frame before a moiety counts as lost.
    pub lost_tries: u32,
    /// Goals move with this adsorbate (thermal drift between tip and surface).
    pub reference: Option<ReferencePlan>,
    /// Puts a picked-up moiety back by itself (the simulator; injected by the launcher), so the ASM
    /// goes on instead of asking the user.
    pub redeposit: Option<std::sync::Arc<dyn crate::instrument::recovery::Redeposit>>,
    /// The run's journal directory, if journalled (a measured ASM mask is written there).
    pub run_dir: Option<std::path::PathBuf>,
    /// Whether someone can answer a wait for the user (a TUI); without one (headless), a lost
    /// moiety or a full disk ends the run in the safe state instead of waiting forever.
    pub interactive: bool,
    // resume: the journalled state of a resumed run, applied before the first manipulation.
    /// State restored from a run directory (`mamstm run --resume`).
    pub resume: Option<ResumeState>,
    /// Species 1, 2, … of a mixed build, each with its own input (geometry, spaces, mask, mode);
    /// species 0 is `input`. Empty for every other session.
    pub species: Vec<Input>,
    /// How the first moiety is found before the first manipulation.
    pub locate: Locate,
}

/// How a session finds its first moiety before the first manipulation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Locate {
    /// Near its planned position (given by the user, or the simulator's own surface).
    #[default]
    AtPlan,
    /// Its position was only assumed: scan the controller's current frame, take the one
    /// adsorbate found there, or wait for the user to pick one (a real instrument).
    InFrame,
}

impl SessionConfig {
    /// A session of one lap with nothing to move yet and no pause between manipulations; the
    /// caller sets the moieties and whatever else differs.
    pub fn new(input: Input, settings: Settings) -> Self {
        let seed = input.raw.q_learning.seed;
        Self {
            input,
            settings,
            moieties: vec![],
            cyclic: false,
            laps: 1,
            max_steps: None,
            min_interval: Duration::ZERO,
            seed,
            load_q: vec![],
            adsorbates: vec![],
            lost_tries: 2,
            reference: None,
            redeposit: None,
            run_dir: None,
            interactive: false,
            resume: None,
            species: vec![],
            locate: Locate::AtPlan,
        }
    }
}

/// How a session ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Every goal reached.
    Finished,
    /// Aborted by the user or a signal.
    Aborted,
    /// Stopped at the manipulation limit.
    StepLimit,
    /// Stopped by an error.
    Failed(String),
}

/// Where a moiety was when the run stopped.
#[derive(Debug, Clone, PartialEq)]
pub struct MoietyResume {
    /// Current goal index.
    pub goal_index: usize,
    /// Goals reached.
    pub reached: usize,
    /// Manipulations since its last goal.
    pub since_goal: u32,
    /// Last detected pose.
    pub pose: Pose,
}

/// The session state to restore (applied at the start of the session loop).
#[derive(Clone)]
pub struct ResumeState {
    /// Agents with their tables and tried sets, one per mode used.
    pub agents: Vec<Agent>,
    /// Per moiety of the plan; None when it was never manipulated.
    pub moieties: Vec<Option<MoietyResume>>,
    /// Mode of the last record.
    pub mode: Mode,
    /// ε of the last record.
    pub epsilon: f64,
    /// A mixed build: per species, the mode and ε of its last record (or its input's); empty
    /// otherwise (then `mode` and `epsilon` apply).
    pub species_modes: Vec<(Mode, f64)>,
    /// Manipulations so far (the last record's n).
    pub manipulations: u64,
    /// Goals reached so far.
    pub goals_reached: u64,
    /// Last record n per agent slot (species × 2 + mode).
    pub last_n: Vec<u64>,
    /// Records replayed on top of the checkpoints.
    pub replayed: usize,
    /// Replayed records whose Q(s, a) after differs from the journal's.
    pub mismatches: usize,
    /// What the user should know (torn line dropped, …).
    pub notes: Vec<String>,
}

impl std::fmt::Debug for ResumeState {
    // The tables are large: show the counters only.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ResumeState")
            .field("manipulations", &self.manipulations)
            .field("goals_reached", &self.goals_reached)
            .field("replayed", &self.replayed)
            .field("notes", &self.notes)
            .finish_non_exhaustive()
    }
}
