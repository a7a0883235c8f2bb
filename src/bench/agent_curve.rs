//! One agent's learning curve as the comparison and its plot take it.

use super::report::Summary;
use super::stats::Row;
use crate::config::agent_kind::AgentKind;

/// One agent's curve with its training manipulations per point.
#[derive(Debug, Clone)]
pub struct AgentCurve {
    /// The agent.
    pub agent: AgentKind,
    /// curve.csv's rows.
    pub rows: Vec<Row>,
    /// Mean training manipulations (over seeds) before each point.
    pub trained: Vec<f64>,
    /// Per seed, per point: (training manipulations before it, mean M of its runs).
    pub by_seed: Vec<Vec<(usize, f64)>>,
    /// The agent's own summary.
    pub summary: Summary,
}
