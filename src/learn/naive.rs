//! The reference implementation of the update: a plain state-major table, the exact f64 binning,
//! and a brute-force row maximum. Obviously correct and slow; the fast [`Agent`] must give the
//! same Q values. Like the agent, the real sample is learnt with the real goal and reward, the
//! virtual goals (bin centres) on top of it, all targets from the table before the update.
//!
//! [`Agent`]: super::Agent

use super::agent::Params;
use super::reward::Reward;
use super::transition::{Motion, Transition};
use crate::config::input::Mode;
use crate::config::space::{ActionSpace, StateSpace};
use std::collections::HashMap;

/// A plain Q-table learner.
#[derive(Debug, Clone)]
pub struct NaiveLearner {
    states: StateSpace,
    actions: ActionSpace,
    params: Params,
    reward: Reward,
    mode: Mode,
    /// Q[s · |A| + a].
    pub q: Vec<f32>,
}

impl NaiveLearner {
    /// An all-zero learner.
    pub fn new(states: StateSpace, actions: ActionSpace, params: Params, reward: Reward, mode: Mode) -> Self {
        let q = vec![0.0; states.len() * actions.len()];
        Self {
            states,
            actions,
            params,
            reward,
            mode,
            q,
        }
    }

    fn row_max(&self, s: usize) -> f32 {
        let n = self.actions.len();
        self.q[s * n..(s + 1) * n].iter().copied().fold(f32::NEG_INFINITY, f32::max)
    }

    /// One update: every non-terminal state's virtual goal (with `virtual_goals`), then the
    /// real transition, all targets from the old table.
    pub fn learn(&mut self, t: &Transition) {
        let (real, real_target) = (t.state * self.actions.len() + t.action, self.real_target(t));
        let q_real = self.q[real];
        let writes = if self.params.virtual_goals {
            self.virtual_targets(t)
        } else {
            Vec::new()
        };
        for (i, target) in writes {
            let q = self.q[i];
            self.q[i] = q + self.params.alpha * (target - q);
        }
        // The real sample replaces a virtual write of the same entry.
        self.q[real] = q_real + self.params.alpha * (real_target - q_real);
    }

    /// r + γ max Q(s', ·) of the real transition (r alone when the goal is reached).
    fn real_target(&self, t: &Transition) -> f32 {
        let (d, d_next) = (t.d_before() as f32, t.d_after() as f32);
        let r = self.reward.value(d, d_next);
        if d_next < self.params.radius_nm {
            return r;
        }
        let (x, y) = t.goal_vec_after();
        r + self.params.gamma * self.row_max(self.states.bin_vec(x as f32, y as f32))
    }

    /// (index, target) of every virtual goal's write.
    fn virtual_targets(&self, t: &Transition) -> Vec<(usize, f32)> {
        let m = Motion::of(t);
        let n = self.actions.len();
        let mut max_cache: HashMap<usize, f32> = HashMap::new();
        let mut writes = Vec::new();
        for s in 0..self.states.len() {
            let (d, _) = self.states.centre(s);
            if (d as f32) < self.params.radius_nm {
                continue;
            }
            let (gx, gy) = self.states.centre_vec(s);
            let a = match self.mode {
                Mode::Vertical => Some(t.action),
                Mode::Lateral => {
                    let act = self.actions.action(t.action);
                    let pair = t.action / self.actions.n_pos();
                    let ex = (t.goal_vec_nm.0 + act.x_nm) as f32;
                    let ey = (t.goal_vec_nm.1 + act.y_nm) as f32;
                    self.actions.snap(pair, (ex - gx) as f64, (ey - gy) as f64)
                }
            };
            let Some(a) = a else { continue };
            let (nx, ny) = m.apply(gx, gy);
            let d_next = (nx * nx + ny * ny).sqrt();
            let r = self.reward.value(d as f32, d_next);
            let target = if d_next < self.params.radius_nm {
                r
            } else {
                let s2 = self.states.bin_vec(nx, ny);
                let mx = *max_cache.entry(s2).or_insert_with(|| self.row_max(s2));
                r + self.params.gamma * mx
            };
            writes.push((s * n + a, target));
        }
        writes
    }
}
