//! The reference implementation of the virtual-goal update: a plain state-major table, the exact
//! f64 binning, and a brute-force row maximum. Obviously correct and slow; the fast [`Agent`]
//! must give the same Q values.
//!
//! [`Agent`]: super::Agent

use super::agent::Params;
use super::reward::Reward;
use super::space::{ActionSpace, StateSpace};
use super::transition::{Motion, Transition};
use crate::config::input::Mode;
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

    /// One update, virtual goals on: every non-terminal state, targets from the old table.
    pub fn learn(&mut self, t: &Transition) {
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
        for (i, target) in writes {
            let q = self.q[i];
            self.q[i] = q + self.params.alpha * (target - q);
        }
    }
}
