//! Commands into a running session; each is acknowledged with a result.

use crate::config::input::Mode;
use serde::{Deserialize, Serialize};
use tokio::sync::oneshot;

/// What a front-end can ask of the session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Command {
    /// Finish the manipulation in flight, then wait.
    Pause,
    /// Continue after a pause or a wait for the user.
    Resume,
    /// Stop now (even mid-drag) and reach the safe state.
    Abort,
    /// Append a goal (lab nm) to the active moiety's trajectory.
    AddGoal((f64, f64)),
    /// Remove the active moiety's last goal.
    DeleteLastGoal,
    /// Move goal `index` of the active moiety to a new position (lab nm).
    MoveGoal {
        /// Goal index.
        index: usize,
        /// New position, lab nm.
        to_nm: (f64, f64),
    },
    /// Make moiety `index` the one moved next.
    SelectMoiety(usize),
    /// Take the adsorbate near this position (lab nm; e.g. from the overview) as a new moiety to
    /// move: it is imaged and detected there, becomes the active one, and gets the goals added next.
    AddMoiety((f64, f64)),
    /// Read the instrument's tip position as a new goal (the paper's "Read Position").
    GoalFromTip,
    /// Read the instrument's tip position as the active moiety's position.
    MoietyFromTip,
    /// Use this mode from the next manipulation on (each mode keeps its own Q-table).
    SetMode(Mode),
    /// Set the exploration probability ε (0 … 1).
    SetEpsilon(f64),
    /// Measure the Action Space Mask around the active moiety (paper section 1.4); the run
    /// waits meanwhile and the ASM table fills; mask.json is written for the next run.
    MeasureMask,
    /// A build: leave the moving block where it is (avoided from now on), go on with the next.
    SkipBlock,
    /// A build: stop the move under way, image the overview and plan again.
    Replan,
    /// The tip has changed (after a tip-forming pulse, say): the agents learn again how often
    /// each action moves the moiety.
    TipChanged,
}

impl Command {
    /// A short name for logs and events.
    pub fn name(&self) -> &'static str {
        match self {
            Command::Pause => "pause",
            Command::Resume => "resume",
            Command::Abort => "abort",
            Command::AddGoal(_) => "add goal",
            Command::DeleteLastGoal => "delete last goal",
            Command::MoveGoal { .. } => "move goal",
            Command::SelectMoiety(_) => "select moiety",
            Command::AddMoiety(_) => "add moiety",
            Command::GoalFromTip => "goal from tip",
            Command::MoietyFromTip => "moiety from tip",
            Command::SetMode(_) => "set mode",
            Command::SetEpsilon(_) => "set epsilon",
            Command::MeasureMask => "measure mask",
            Command::SkipBlock => "skip block",
            Command::Replan => "re-plan",
            Command::TipChanged => "tip changed",
        }
    }
}

/// A command with its acknowledgement channel.
#[derive(Debug)]
pub struct Request {
    /// The command.
    pub command: Command,
    /// Receives Ok once applied, or why it was not.
    pub ack: oneshot::Sender<Result<(), String>>,
}
