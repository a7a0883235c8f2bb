//! Which learning agent a run or bench uses (input.json `agent`, `--agent`).

use serde::{Deserialize, Serialize};

/// The learning agent.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Hash, Default)]
#[serde(rename_all = "lowercase")]
pub enum AgentKind {
    /// The paper's ε-greedy tabular Q-learning with virtual goals.
    #[default]
    Paper,
    /// Ours: per-action statistics of the observed effect (Δx, Δy, Δθ), goal-independent, and the
    /// action with the least predicted distance to the current goal (docs/agents.md).
    Model,
}

impl AgentKind {
    /// Every kind, in the order the docs list them.
    pub const ALL: [AgentKind; 2] = [AgentKind::Paper, AgentKind::Model];

    /// The name used in input.json, on the command line and in outputs.
    pub fn name(self) -> &'static str {
        match self {
            AgentKind::Paper => "paper",
            AgentKind::Model => "model",
        }
    }
}

impl std::fmt::Display for AgentKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
