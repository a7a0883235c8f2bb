//! The model agent after a tip change (issue 24): the test over its effects
//! (`learn/change.rs`), and what it does when a change is suspected or marked by the operator:
//! the effects from before count [`crate::learn::effects::OLD_WEIGHT`] each from then on (a hint
//! of what each action did, soon outweighed by what it does now), the actions it ruled out are
//! open again, for a while it explores more, and for longer its exploration draws the move
//! rates (Thompson sampling, `Effects::explore_sampled`).

use super::Agent;
use crate::learn::change::Alarm;

/// Exploration probability for a while after a change.
pub const EPSILON_AFTER: f64 = 0.5;
/// Effects for which exploration stays at [`EPSILON_AFTER`].
pub const EXPLORE_FOR: u64 = 100;
/// Effects for which exploration draws the move rates (Thompson sampling) after a change; then
/// it is the plain rule again, untried actions first (a false alarm must not stop the agent
/// trying new actions for good).
pub const SAMPLE_FOR: u64 = 1000;

impl Agent {
    /// Takes the score of the effect just observed; on an alarm, adapts (module doc).
    pub(super) fn notice(&mut self, score: Option<f32>) -> Option<Alarm> {
        let alarm = self.change.step(score)?;
        // Effects and test count the same observations: the `back` last ones came after `since`.
        let back = self.change.clock() - alarm.since;
        self.adapt(back);
        self.alarms.push(alarm);
        Some(alarm)
    }

    /// The operator says the tip changed (a tip-forming pulse, say): what the agent knows is
    /// from the old tip. Returns the change as recorded.
    pub fn mark_tip_change(&mut self) -> Alarm {
        let now = self.change.clock();
        self.change.restart();
        self.adapt(0);
        let alarm = Alarm {
            at: now,
            since: now,
            level: 0.0,
        };
        self.alarms.push(alarm);
        alarm
    }

    /// Down-weights the effects older than the last `recent` ones observed and raises
    /// exploration; the paper's agent has no effects to down-weight (its Q-table learns on).
    fn adapt(&mut self, recent: u64) {
        let now = self.change.clock();
        let Some(fx) = self.effects.as_mut() else { return };
        let since = (fx.clock() as u64).saturating_sub(recent) as u32;
        fx.tip_changed_at(since);
        self.explore_until = now + EXPLORE_FOR;
        self.sample_until = now + SAMPLE_FOR;
    }

    /// The changes suspected or marked so far.
    pub fn alarms(&self) -> &[Alarm] {
        &self.alarms
    }

    /// Whether exploration is raised after a change (for [`EXPLORE_FOR`] effects).
    pub(super) fn relearning(&self) -> bool {
        self.change.clock() < self.explore_until
    }

    /// Whether exploration draws the move rates (for [`SAMPLE_FOR`] effects after a change).
    pub(super) fn sampling(&self) -> bool {
        self.change.clock() < self.sample_until
    }

    /// ε now: raised for a while after a change.
    pub(super) fn epsilon_now(&self) -> f64 {
        if self.relearning() {
            self.params.epsilon.max(EPSILON_AFTER)
        } else {
            self.params.epsilon
        }
    }
}
