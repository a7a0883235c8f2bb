//! After a tip change, vertical mode (issue 24, docs/agents.md "Tip changes"): keep what an
//! action's moves did, relearn *whether* it moves — pooled over its tip position. A new tip
//! changes where a pulse must sit to move the moiety far more than how far a pulse that moves it
//! goes, so the agent keeps every held displacement of an action at full weight and estimates its
//! move rate afresh, from its own effects since the change shrunk towards the rate of every action
//! at the same tip position (x, y) since the change:
//!
//!   p̂_a = (m_a + K·p_pos) / (n_a + K),  p_pos = (m_pos + p_old,a) / (n_pos + 1),
//!
//! m / n moved / tried since the change, K = [`SHRINK`], p_old,a the action's held rate from
//! before (the hint). Before any change nothing here is used: the first phase is unchanged.

use crate::config::space::ActionSpace;

/// Pseudo-tries of the tip position's rate in an action's rate.
pub const SHRINK: f32 = 6.0;

/// Counts since the last tip change per tip position.
#[derive(Debug, Clone)]
pub struct Relearn {
    /// Per action: its tip position.
    pos_of: Vec<u32>,
    /// Per position: effects since the change.
    tried: Vec<f32>,
    /// Per position: of them, moves.
    moved: Vec<f32>,
}

impl Relearn {
    /// Empty counts for the actions of `space`.
    pub fn new(space: &ActionSpace) -> Self {
        let n = space.n_pos();
        Self {
            pos_of: (0..space.len()).map(|a| (a % n) as u32).collect(),
            tried: vec![0.0; n],
            moved: vec![0.0; n],
        }
    }

    /// Whether these counts are for `n` actions.
    pub fn fits(&self, n: usize) -> bool {
        self.pos_of.len() == n
    }

    /// Forgets every count (at a tip change, before the fresh effects are counted again).
    pub fn clear(&mut self) {
        self.tried.iter_mut().for_each(|x| *x = 0.0);
        self.moved.iter_mut().for_each(|x| *x = 0.0);
    }

    /// Counts (`sign` = 1) or takes back (−1) an effect of action a since the change.
    pub fn count(&mut self, a: usize, moved: bool, sign: f32) {
        let p = self.pos_of[a] as usize;
        self.tried[p] = (self.tried[p] + sign).max(0.0);
        if moved {
            self.moved[p] = (self.moved[p] + sign).max(0.0);
        }
    }

    /// p̂ of action a from its own counts since the change and its rate before (module doc).
    pub fn rate(&self, a: usize, own: (f32, f32), old_rate: f32) -> f32 {
        let p = self.pos_of[a] as usize;
        let pos = (self.moved[p] + old_rate) / (self.tried[p] + 1.0);
        (own.0 + SHRINK * pos) / (own.1 + SHRINK)
    }
}

#[cfg(test)]
mod tests {
    use crate::config::input::{Input, Mode};
    use crate::learn::effects::Effects;

    #[test]
    fn after_a_change_a_tip_position_that_stopped_moving_drags_down_every_action_there() {
        let space = Input::paper().actions_for(Mode::Vertical).clone();
        let mut fx = Effects::new(space.len(), 8).by_position(&space);
        let n = space.n_pos();
        // Actions 0 and n + 0 share tip position 0; they and action 1 (position 1) moved the
        // moiety 1 nm along x, 6 times each.
        for _ in 0..6 {
            fx.observe(0, 1.0, 0.0, 0.0);
            fx.observe(n, 1.0, 0.0, 0.0);
            fx.observe(1, 1.0, 0.0, 0.0);
        }
        let before = fx.predict(n, 3.0, 0.0);
        fx.tip_changed_at(fx.clock());
        // Since the change, action 0 at the same position never moves it.
        for _ in 0..6 {
            fx.observe(0, 0.0, 0.0, 0.0);
        }
        let after = fx.predict(n, 3.0, 0.0);
        // Close to "nothing happens" (3 nm): p̂ = 6 · (0.93 / 7) / 6 ≈ 0.13.
        assert!(after > 2.85 && before < 2.2, "action {n} untried since the change: {before} → {after}");
        // Another position, untried since the change, keeps its old rate.
        assert!(fx.predict(1, 3.0, 0.0) < 2.25, "{}", fx.predict(1, 3.0, 0.0));
    }

    #[test]
    fn before_any_change_predictions_are_the_plain_ones() {
        let space = Input::paper().actions_for(Mode::Vertical).clone();
        let mut a = Effects::new(space.len(), 8).by_position(&space);
        let mut b = Effects::new(space.len(), 8);
        for (k, d) in [(0, 1.0), (0, 0.0), (5, 0.7)] {
            a.observe(k, d, 0.0, 0.0);
            b.observe(k, d, 0.0, 0.0);
        }
        for k in [0, 5, 9] {
            assert_eq!(a.predict(k, 2.0, 1.0), b.predict(k, 2.0, 1.0));
        }
    }
}
