//! A species of a mixed build that is not being moved: what the session holds for it meanwhile.

use crate::config::input::{Input, Mode};
use crate::learn::Agent;
use crate::vision::DetectParams;

/// A species that is not being moved: what the session holds for it meanwhile.
pub(super) struct Parked {
    /// Its input.json.
    pub(super) input: Input,
    /// Its detection setting.
    pub(super) detect: DetectParams,
    /// Its agent per mode (created on first use).
    pub(super) agents: [Option<Agent>; 2],
    /// Its mode.
    pub(super) mode: Mode,
    /// Its ε.
    pub(super) epsilon: f64,
}

impl Parked {
    /// A species not moved yet: its input's mode and ε, no agent (created on first use).
    pub(super) fn of(input: Input) -> Self {
        Self {
            detect: DetectParams::for_input(&input.raw.moiety),
            mode: input.raw.mode,
            epsilon: input.raw.q_learning.epsilon,
            input,
            agents: [None, None],
        }
    }
}

/// Every agent of every species (the journal checkpoints them all at the end): the ones of the
/// species being moved, then the parked ones.
pub(super) fn all_agents<'a>(agents: &'a [Option<Agent>; 2], parked: &'a [Option<Parked>]) -> Vec<&'a Agent> {
    let parked = parked.iter().flatten().flat_map(|p| p.agents.iter().flatten());
    agents.iter().flatten().chain(parked).collect()
}
