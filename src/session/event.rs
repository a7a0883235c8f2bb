//! Typed events out of the session (a bounded stream; front-ends only read).

use crate::config::input::Mode;
use serde::{Deserialize, Serialize};

/// Something that happened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Event {
    /// One manipulation done.
    StepDone {
        /// Manipulations so far.
        n: u64,
        /// Its reward.
        reward: f32,
        /// Distance to the goal after, nm.
        d_after_nm: f64,
    },
    /// A goal was reached.
    GoalReached {
        /// Moiety index.
        moiety: usize,
        /// Goal index.
        goal: usize,
        /// Manipulations it took.
        manipulations: u32,
    },
    /// The moiety was not found after re-imaging.
    MoietyLost {
        /// Moiety index.
        moiety: usize,
    },
    /// The moiety vanished right after a manipulation with the tip near it.
    PickedUp {
        /// Moiety index.
        moiety: usize,
    },
    /// A moiety dropped mid-drag was found again on the drag path.
    FoundOnPath {
        /// Moiety index.
        moiety: usize,
        /// Where it was found, lab nm.
        at_nm: (f64, f64),
    },
    /// The instrument put a picked-up moiety back by itself (the simulator), and the run goes on.
    Redeposited {
        /// Moiety index.
        moiety: usize,
        /// Where it was put, lab nm.
        at_nm: (f64, f64),
    },
    /// The model agent's effects stopped matching what its actions did before: the tip has
    /// probably changed; the agent learns again how often each action moves the moiety.
    TipChangeSuspected {
        /// Manipulations so far.
        n: u64,
        /// Manipulations of this agent since the change is estimated to have begun.
        since: u64,
        /// The agent's mode.
        mode: Mode,
        /// Its species index.
        species: usize,
    },
    /// The operator said the tip changed (key or `ctl tip-changed`).
    TipChangeMarked {
        /// Manipulations so far.
        n: u64,
    },
    /// Something the user should act on, while the run goes on.
    Warning(String),
    /// An action was refused by the safety envelope (not learnt from).
    SafetyRefusal(String),
    /// Mode switched (applies from the next manipulation).
    ModeSwitched(Mode),
    /// Paused.
    Paused,
    /// Resumed.
    Resumed,
    /// Aborted; safe state reached.
    Aborted,
    /// All goals reached.
    Finished,
    /// The instrument or journal failed.
    Error(String),
    /// Anything else worth a log line.
    Info(String),
}

impl Event {
    /// A one-line description for logs.
    pub fn describe(&self) -> String {
        match self {
            Event::StepDone { n, reward, d_after_nm } => format!("manipulation {n}: reward {reward:+.3}, d = {d_after_nm:.2} nm"),
            Event::GoalReached { moiety, goal, manipulations } => {
                format!("moiety {moiety} reached goal {} in {manipulations} manipulations", goal + 1)
            }
            Event::MoietyLost { moiety } => {
                format!("moiety {moiety} lost: not found after re-imaging; waiting for the user")
            }
            Event::PickedUp { moiety } => {
                format!("moiety {moiety} picked up by the tip; waiting for the user")
            }
            Event::FoundOnPath { moiety, at_nm } => {
                format!(
                    "moiety {moiety} dropped mid-drag, found on the path at ({:.2}, {:.2}) nm",
                    at_nm.0, at_nm.1
                )
            }
            Event::Redeposited { moiety, at_nm } => format!(
                "moiety {moiety} picked up by the tip; the simulator put it back at ({:.2}, {:.2}) nm",
                at_nm.0, at_nm.1
            ),
            Event::TipChangeSuspected { n, since, mode, species } => format!(
                "tip change suspected at manipulation {n} ({} agent{}): the last {since} manipulations did not do what they did before; learning again how often each action moves the moiety",
                mode.name(),
                if *species > 0 { format!(", species {species}") } else { String::new() }
            ),
            Event::TipChangeMarked { n } => {
                format!("tip change marked by the user after manipulation {n}: the agents learn again how often each action moves the moiety")
            }
            Event::Warning(w) => format!("warning: {w}"),
            Event::SafetyRefusal(r) => format!("refused: {r}"),
            Event::ModeSwitched(m) => format!("mode: {} from the next manipulation", m.name()),
            Event::Paused => "paused".into(),
            Event::Resumed => "resumed".into(),
            Event::Aborted => "aborted: instrument in the safe state".into(),
            Event::Finished => "all goals reached: instrument in the safe state".into(),
            Event::Error(e) => format!("error: {e}"),
            Event::Info(i) => i.clone(),
        }
    }
}
