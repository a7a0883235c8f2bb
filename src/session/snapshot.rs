//! The session's state as an immutable snapshot for front-ends (published on a `watch` channel).

use crate::config::input::Mode;
pub use crate::config::mask_file::{MaskCell, MaskView};
use crate::geom::Pose;
use crate::image::{ScanFrame, ScanImage};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Where the run stands.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Preparing (first scan).
    #[default]
    Starting,
    /// Manipulating.
    Running,
    /// Paused by the user.
    Paused,
    /// Stopped for the user to act (moiety lost, picked up, disk full…).
    WaitingForUser(String),
    /// Measuring the Action Space Mask (an ASM sweep: the run's manipulations wait for it).
    Measuring(String),
    /// Aborted; the instrument is in the safe state.
    Aborted,
    /// Every goal reached; the instrument is in the safe state.
    Finished,
    /// Stopped by an error; the instrument is in the safe state if it could be reached.
    Failed(String),
}

impl RunStatus {
    /// One word for the UI.
    pub fn label(&self) -> &'static str {
        match self {
            RunStatus::Starting => "starting",
            RunStatus::Running => "running",
            RunStatus::Paused => "paused",
            RunStatus::WaitingForUser(_) => "waiting for the user",
            RunStatus::Measuring(_) => "measuring the mask",
            RunStatus::Aborted => "aborted",
            RunStatus::Finished => "finished",
            RunStatus::Failed(_) => "failed",
        }
    }

    /// Whether the session has ended.
    pub fn is_final(&self) -> bool {
        matches!(self, RunStatus::Aborted | RunStatus::Finished | RunStatus::Failed(_))
    }
}

/// One moiety as the session knows it (from detection).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MoietyView {
    /// Last detected pose (lab nm, deg).
    pub pose: Pose,
    /// Positions after each manipulation (lab nm), bounded.
    pub path: Vec<(f64, f64)>,
    /// Its trajectory of goals (lab nm).
    pub goals: Vec<(f64, f64)>,
    /// Index of the current goal (== goals.len() when all reached).
    pub goal_index: usize,
    /// Goals reached so far.
    pub reached: usize,
}

/// The state (d, φ) and its bin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StateView {
    /// Distance to the goal, nm.
    pub d_nm: f64,
    /// Angle between orientation and goal direction, deg.
    pub phi_deg: f64,
    /// Flat state index.
    pub index: usize,
    /// Distance bin.
    pub d_bin: usize,
    /// Angle bin.
    pub phi_bin: usize,
}

/// The chosen action.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ActionView {
    /// Action index.
    pub index: usize,
    /// Bias, mV.
    pub v_mv: f64,
    /// Approach, nm.
    pub z_nm: f64,
    /// x, nm (moiety frame).
    pub x_nm: f64,
    /// y, nm.
    pub y_nm: f64,
    /// Random (true) or greedy.
    pub explore: bool,
    /// Its Q value when chosen.
    pub q: f32,
}

/// Counters.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Counters {
    /// Manipulations done in this run.
    pub manipulations: u64,
    /// Goals reached.
    pub goals_reached: u64,
    /// Distinct actions learned (tried) in the current mode.
    pub distinct_actions: usize,
    /// |A| in the current mode.
    pub n_actions: usize,
    /// Actions refused by the safety envelope.
    pub refusals: u64,
    /// Tip changes suspected by the agents or marked by the user.
    #[serde(default)]
    pub tip_changes: u64,
    /// The manipulation count at the last of them.
    #[serde(default)]
    pub last_tip_change_n: Option<u64>,
}

/// Everything a front-end shows.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Snapshot {
    /// Run status.
    pub status: RunStatus,
    /// Mode of the next manipulation.
    pub mode: Mode,
    /// ε in force.
    pub epsilon: f64,
    /// Goal radius, nm.
    pub radius_nm: f64,
    /// All moieties being moved.
    pub moieties: Vec<MoietyView>,
    /// Index of the active moiety.
    pub active: usize,
    /// Other adsorbates known (overview scan), lab nm.
    pub adsorbates: Vec<(f64, f64)>,
    /// Current state.
    pub state: Option<StateView>,
    /// Last chosen action.
    pub action: Option<ActionView>,
    /// Reward of the last manipulation.
    pub last_reward: Option<f32>,
    /// Displacement of the last manipulation (lab nm).
    pub last_displacement_nm: Option<(f64, f64)>,
    /// Recent rewards, oldest first (bounded).
    pub rewards: Vec<f32>,
    /// Manipulations needed for each goal reached, in order.
    pub manipulations_per_goal: Vec<u32>,
    /// Counters.
    pub counters: Counters,
    /// Tip position after the last manipulation (lab nm).
    pub tip_nm: Option<(f64, f64)>,
    /// Drag path of the last lateral manipulation (start, end; lab nm).
    pub drag_nm: Option<((f64, f64), (f64, f64))>,
    /// Last scan frame.
    pub frame: Option<ScanFrame>,
    /// Last scan image, drawn by the TUI's scan pane (not sent to attached front-ends: too large
    /// for every snapshot; the run directory keeps every scan, `[journal] save_images`).
    #[serde(skip)]
    pub image: Option<Arc<ScanImage>>,
    /// Detection confidence of the active moiety's last detection.
    pub confidence: Option<f64>,
    /// The ASM table.
    pub mask: MaskView,
    /// Seconds since the session started.
    pub elapsed_s: f64,
    /// Where the run's files go, if journalled.
    pub run_dir: Option<String>,
    /// The plan of a build (None outside `mamstm build`).
    #[serde(default)]
    pub build: Option<super::build_view::BuildView>,
    /// The learning agent (the paper's has Q values to show, ours has none).
    #[serde(default)]
    pub agent: crate::config::agent_kind::AgentKind,
    /// The instrument and how it is driven.
    #[serde(default)]
    pub instrument: Option<InstrumentView>,
    /// How long the last manipulation took, choice to learning (scans included), s.
    #[serde(default)]
    pub last_step_s: Option<f64>,
    /// The moiety's size and shape (input.json's `moiety`; the moving block's species in a
    /// build): the map draws each moiety as this footprint.
    #[serde(default)]
    pub moiety: Option<crate::config::input::MoietyFile>,
    /// Instrument time of this session so far (simulated on the simulator, measured otherwise).
    #[serde(default)]
    pub instrument_time: crate::instrument::ledger::InstrumentTime,
    /// Of it, the time after the last record (in no journal record); set when the session ends.
    #[serde(default)]
    pub unrecorded: crate::instrument::ledger::InstrumentTime,
}

/// The instrument line of a front-end.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct InstrumentView {
    /// Kind and address.
    pub name: String,
    /// Imaging bias, mV, and current setpoint, pA, as read at the start (None: not read).
    pub imaging: Option<(f64, f64)>,
    /// Longest pulse of a vertical manipulation, s.
    pub pulse_s: f64,
    /// Drag speed of a lateral manipulation, nm/s.
    pub drag_nm_s: f64,
}
