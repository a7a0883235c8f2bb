//! `input.json`: learning and space parameters with the paper's benchmark values as defaults
//! (Ramsauer et al. 2024, Tables 1–3). Parsing is strict (unknown keys are errors); validation
//! turns the raw file into [`Input`] (config/validate.rs), whose grids are known to be consistent.

use super::error::ConfigError;
use super::parse::{parse_json, read_file};
use crate::config::space::{ActionSpace, StateSpace};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The state space (d, φ), paper section 1.1.1.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
#[allow(non_snake_case)]
pub struct StateSpaceFile {
    /// Smallest distance moiety → goal, nm.
    pub d_min_nm: f64,
    /// Largest distance; farther goals fall in the last bin, nm.
    pub d_max_nm: f64,
    /// Distance bin width, nm.
    pub d_step_nm: f64,
    /// Start of the angle range (included), degrees.
    pub phi_min_deg: f64,
    /// End of the angle range (excluded), degrees.
    pub phi_max_deg: f64,
    /// Angle bin width, degrees.
    pub phi_step_deg: f64,
}

impl Default for StateSpaceFile {
    fn default() -> Self {
        Self {
            d_min_nm: 0.0,
            d_max_nm: 5.0,
            d_step_nm: 0.2,
            phi_min_deg: -180.0,
            phi_max_deg: 180.0,
            phi_step_deg: 1.0,
        }
    }
}

/// The action space (v, z, y, x), paper section 1.1.2.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
#[allow(non_snake_case)]
pub struct ActionSpaceFile {
    /// Lowest bias, mV.
    pub v_min_mV: f64,
    /// Highest bias, mV.
    pub v_max_mV: f64,
    /// Bias step, mV.
    pub v_step_mV: f64,
    /// Smallest approach from imaging height, nm.
    pub z_min_nm: f64,
    /// Largest approach, nm.
    pub z_max_nm: f64,
    /// Approach step, nm.
    pub z_step_nm: f64,
    /// Tip x in the moiety frame, lowest, nm.
    pub x_min_nm: f64,
    /// Tip x, highest, nm.
    pub x_max_nm: f64,
    /// Tip x step, nm.
    pub x_step_nm: f64,
    /// Tip y in the moiety frame, lowest, nm.
    pub y_min_nm: f64,
    /// Tip y, highest, nm.
    pub y_max_nm: f64,
    /// Tip y step, nm.
    pub y_step_nm: f64,
}

impl Default for ActionSpaceFile {
    fn default() -> Self {
        Self {
            v_min_mV: -800.0,
            v_max_mV: 800.0,
            v_step_mV: 100.0,
            z_min_nm: 0.0,
            z_max_nm: 0.5,
            z_step_nm: 0.05,
            x_min_nm: -1.25,
            x_max_nm: 1.25,
            x_step_nm: 0.25,
            y_min_nm: -1.25,
            y_max_nm: 1.25,
            y_step_nm: 0.25,
        }
    }
}

/// Which (v, z) pairs may be used: a list of `[v_mV, z_nm]`, `"all"`, or a path to `mask.json`;
/// or one of these per mode, `{"vertical": …, "lateral": …}`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum MaskFile {
    /// Explicit pairs `[v_mV, z_nm]`.
    Pairs(Vec<[f64; 2]>),
    /// `"all"` or a path to a mask file written by `mamstm mask`.
    Path(String),
    /// One mask per mode.
    PerMode(PerModeMask),
}

/// `{"vertical": …, "lateral": …}`: the pairs that work differ between the modes (a lateral drag
/// at a large approach picks the moiety up; the ASM sweep measures the lateral ones).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PerModeMask {
    /// The mask of vertical manipulation.
    pub vertical: Box<MaskFile>,
    /// The mask of lateral manipulation.
    pub lateral: Box<MaskFile>,
}

impl MaskFile {
    /// The mask of one mode.
    pub fn of(&self, mode: Mode) -> &MaskFile {
        match (self, mode) {
            (MaskFile::PerMode(m), Mode::Vertical) => &m.vertical,
            (MaskFile::PerMode(m), Mode::Lateral) => &m.lateral,
            (one, _) => one,
        }
    }

    /// The input.json key a mode's mask sits under.
    pub fn key(&self, mode: Mode) -> String {
        match self {
            MaskFile::PerMode(_) => format!("mask.{}", mode.name()),
            _ => "mask".into(),
        }
    }
}

/// The paper's benchmark mask: it assumes the valid pairs known and states |A| = 4235 = 35 × 121.
/// The 35 pairs are our assumption (the paper does not list them).
pub fn benchmark_mask() -> Vec<[f64; 2]> {
    let vs = [-800.0, -700.0, -600.0, 500.0, 600.0, 700.0, 800.0];
    let zs = [0.1, 0.2, 0.3, 0.4, 0.5];
    vs.iter().flat_map(|&v| zs.iter().map(move |&z| [v, z])).collect()
}

impl Default for MaskFile {
    fn default() -> Self {
        MaskFile::Pairs(benchmark_mask())
    }
}

/// Q-learning parameters, paper section 1.2.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct QLearningFile {
    /// Exploration probability ε of the ε-greedy policy (eq. 2).
    pub epsilon: f64,
    /// Learning rate α of the Bellman update (eq. 1).
    pub alpha: f64,
    /// Discount factor γ (eq. 1).
    pub gamma: f64,
    /// Replay each manipulation against every possible goal (paper section 1.3).
    pub virtual_goals: bool,
    /// Value every Q(s, a) starts from (ours; the paper starts from 0).
    pub q_init: f64,
    /// Seed of every random draw of the agent and simulator.
    pub seed: u64,
}

impl Default for QLearningFile {
    fn default() -> Self {
        Self {
            epsilon: 0.30,
            alpha: 0.001,
            gamma: 0.50,
            virtual_goals: true,
            q_init: 0.0,
            seed: 1,
        }
    }
}

/// Goal parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GoalFile {
    /// A goal counts as reached when the moiety is closer than this, nm.
    pub radius_nm: f64,
}

impl Default for GoalFile {
    fn default() -> Self {
        Self { radius_nm: 0.3 }
    }
}

/// Manipulation mode.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Hash, Default)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Tip at (x, y), approach z, bias pulse v.
    #[default]
    Vertical,
    /// Feedback off, approach z, drag through the moiety to goal + (x, y).
    Lateral,
}

impl Mode {
    /// Lower-case name as in input.json.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Vertical => "vertical",
            Mode::Lateral => "lateral",
        }
    }

    /// The other mode.
    pub fn other(self) -> Self {
        match self {
            Mode::Vertical => Mode::Lateral,
            Mode::Lateral => Mode::Vertical,
        }
    }
}

/// Vertical (pulse) manipulation parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
#[allow(non_snake_case)]
pub struct VerticalFile {
    /// Pulse duration, s.
    pub t_max_s: f64,
    /// The pulse stops early when the current exceeds this, pA.
    pub i_max_pA: f64,
}

impl Default for VerticalFile {
    fn default() -> Self {
        Self {
            t_max_s: 0.1,
            i_max_pA: 500.0,
        }
    }
}

/// Lateral (drag) manipulation parameters.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LateralFile {
    /// Drag speed, nm/s.
    pub speed_nm_s: f64,
    /// The drag starts max(length, width) × this behind the moiety centre.
    pub offset_factor: f64,
}

impl Default for LateralFile {
    fn default() -> Self {
        Self {
            speed_nm_s: 2.0,
            offset_factor: 1.25,
        }
    }
}

/// The moiety's size and symmetry.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MoietyFile {
    /// Length along its orientation, nm.
    pub length_nm: f64,
    /// Width across it, nm.
    pub width_nm: f64,
    /// No readable orientation (adatom): φ is measured from the lab x axis.
    pub isotropic: bool,
    /// No tip action of a build comes closer to this species than this, nm (None: half its
    /// larger size plus [`TIP_REACH_NM`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub keep_out_nm: Option<f64>,
}

/// How far beyond a moiety's edge a tip action still acts on it, nm: the tunnelling current
/// and the field concentrate within about this of the apex.
pub const TIP_REACH_NM: f64 = 0.5;

impl MoietyFile {
    /// The keep-out radius around this species, nm: given, or half its larger size plus the
    /// tip's reach.
    pub fn keep_out(&self) -> f64 {
        self.keep_out_nm.unwrap_or(self.length_nm.max(self.width_nm) / 2.0 + TIP_REACH_NM)
    }
}

impl Default for MoietyFile {
    fn default() -> Self {
        Self {
            length_nm: 1.5,
            width_nm: 1.0,
            isotropic: false,
            keep_out_nm: None,
        }
    }
}

/// Reward shape parameters (our definitions, docs/method.md).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RewardFile {
    /// Steepness of the vertical movement term tanh(k_move · Δd / a_max).
    pub k_move: f64,
    /// The precision term is positive within c_prec · a_max of the goal.
    pub c_prec: f64,
    /// Lateral linear penalty at d = a_max.
    pub lateral_penalty: f64,
}

impl Default for RewardFile {
    fn default() -> Self {
        Self {
            k_move: 1.0,
            c_prec: 1.0,
            lateral_penalty: 0.25,
        }
    }
}

/// The raw input.json as written.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, default)]
pub struct InputFile {
    /// State space (d, φ).
    pub state_space: StateSpaceFile,
    /// Action space (v, z, y, x).
    pub action_space: ActionSpaceFile,
    /// Allowed (v, z) pairs.
    pub mask: MaskFile,
    /// Learning parameters.
    pub q_learning: QLearningFile,
    /// The learning agent: the paper's Q-learning or our model-based one.
    pub agent: super::agent_kind::AgentKind,
    /// Goal parameters.
    pub goal: GoalFile,
    /// Manipulation mode.
    pub mode: Mode,
    /// Vertical-mode parameters.
    pub vertical: VerticalFile,
    /// Lateral-mode parameters.
    pub lateral: LateralFile,
    /// Moiety size and symmetry.
    pub moiety: MoietyFile,
    /// Reward shape.
    pub reward: RewardFile,
    /// The simulated moiety's response model.
    pub simulation: crate::sim::model::SimulationFile,
}

/// A validated input.json.
#[derive(Debug, Clone)]
pub struct Input {
    /// The file as parsed (for copies into run directories).
    pub raw: InputFile,
    /// Where it came from.
    pub path: Option<PathBuf>,
    /// The state space.
    pub states: StateSpace,
    /// The action space of the configured mode, after its mask.
    pub actions: ActionSpace,
    /// The action space of each mode (`[vertical, lateral]`), after each one's mask.
    pub actions_by_mode: [ActionSpace; 2],
    /// Non-fatal remarks for `check`.
    pub warnings: Vec<String>,
    /// Per mode, where each mask pair was written: the mask file (None: input.json's `mask`)
    /// and, per pair of that mode's mask, its index in that list, so errors point at the pair.
    pub mask_origin: [MaskOrigin; 2],
}

/// Where a mode's mask pairs were written: the mask file (None: input.json) and each pair's index.
pub type MaskOrigin = (Option<PathBuf>, Vec<usize>);

/// The warning for lateral manipulation with a mask that no ASM sweep measured (explicit pairs
/// or "all"): large approaches pick the moiety up.
pub(super) fn lateral_mask_warning(mask: &MaskFile) -> Option<String> {
    let measured = matches!(mask.of(Mode::Lateral), MaskFile::Path(p) if p != "all");
    (!measured).then(|| {
        format!(
            "lateral mode with a mask not measured for lateral manipulation ({}): large approaches pick the moiety up; measure one with `A` in the TUI or `mamstm mask` and name its mask.json as input.json's mask.lateral",
            mask.key(Mode::Lateral)
        )
    })
}

impl Input {
    /// Reads and validates an input.json file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = read_file(path)?;
        let raw: InputFile = parse_json(&text).map_err(|e| e.in_file(path))?;
        let base = path.parent().unwrap_or(Path::new("."));
        let mut input = raw.validate(base).map_err(|e| e.in_file(path))?;
        input.path = Some(path.to_path_buf());
        Ok(input)
    }

    /// The paper's defaults, as shipped in input.json.
    pub fn paper() -> Self {
        InputFile::default().validate(Path::new(".")).expect("defaults are valid")
    }

    /// a_max = max(|x_min|, |x_max|, |y_min|, |y_max|): the reward's length scale.
    pub fn a_max_nm(&self) -> f64 {
        let a = &self.raw.action_space;
        [a.x_min_nm, a.x_max_nm, a.y_min_nm, a.y_max_nm]
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
    }

    /// The action space of a mode (each mode has its own mask).
    pub fn actions_for(&self, mode: Mode) -> &ActionSpace {
        &self.actions_by_mode[mode as usize]
    }

    /// Why lateral manipulation with this mask is a gamble, if it is (the mask was not measured
    /// for lateral manipulation by the ASM sweep).
    pub fn lateral_mask_warning(&self) -> Option<String> {
        lateral_mask_warning(&self.raw.mask)
    }

    /// The file as parsed, with every mask written out as the (v, z) pairs it resolved to: what a
    /// run directory keeps, so a resume reads the same space wherever the mask files are.
    pub fn resolved(&self) -> InputFile {
        let pairs = |m: Mode| -> Vec<[f64; 2]> {
            let a = self.actions_for(m);
            let (v, z) = (a.v.values(), a.z.values());
            a.mask.pairs.iter().map(|p| [v[p.v], z[p.z]]).collect()
        };
        let mut raw = self.raw.clone();
        let (vm, lm) = (pairs(Mode::Vertical), pairs(Mode::Lateral));
        raw.mask = if vm == lm {
            MaskFile::Pairs(vm)
        } else {
            MaskFile::PerMode(PerModeMask {
                vertical: Box::new(MaskFile::Pairs(vm)),
                lateral: Box::new(MaskFile::Pairs(lm)),
            })
        };
        raw
    }
}
