//! The agent switch (input.json `agent`): the paper's ε-greedy Q-learning or our model agent
//! (effects.rs). The session and the bench call these methods and never ask which agent it is.

use super::{Agent, Choice, Learned};
use crate::config::agent_kind::AgentKind;
use crate::learn::effects::Effects;
use crate::learn::effects_file;
use crate::learn::transition::Transition;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use std::path::Path;

impl Agent {
    /// Which agent this is.
    pub fn kind(&self) -> AgentKind {
        if self.effects.is_some() { AgentKind::Model } else { AgentKind::Paper }
    }

    /// The model agent's statistics (None for the paper's agent).
    pub fn effects(&self) -> Option<&Effects> {
        self.effects.as_ref()
    }

    /// The choice in state s with real goal vector g (moiety frame, nm), avoiding the actions in
    /// `refused`; None when every action is refused. The paper's agent ignores g and is
    /// [`Agent::choose_avoiding`] draw for draw.
    pub fn choose_at(&mut self, s: usize, g: (f64, f64), refused: &[usize]) -> Option<Choice> {
        let Some(fx) = self.effects.as_ref() else {
            return self.choose_avoiding(s, refused);
        };
        let banned = super::banned(refused, self.actions.len());
        let allow = |a: usize| !banned[a];
        let mut buf = std::mem::take(&mut self.ties);
        let explore = self.rng.random::<f64>() < self.epsilon_now();
        let (gx, gy) = (g.0 as f32, g.1 as f32);
        let action = if explore && self.sampling() && fx.samples_rates() {
            // For a while after a tip change exploration draws the move rates (agent/tip.rs).
            let draws: Vec<f32> = (0..self.actions.n_pos()).map(|_| StandardNormal.sample(&mut self.rng)).collect();
            fx.explore_sampled(gx, gy, &draws, &allow, &mut self.rng, &mut buf)
        } else if explore {
            fx.explore(&allow, &mut self.rng, &mut buf)
        } else {
            fx.greedy(gx, gy, crate::learn::effects::BONUS, &allow, &mut self.rng, &mut buf)
        };
        self.ties = buf;
        // The model agent keeps no Q-table: its choices carry Q = 0.
        action.map(|action| Choice { action, explore, q: 0.0 })
    }

    /// The greedy action of a frozen agent in state s with goal vector g, ties broken by `rng`;
    /// the agent is untouched (bench validation).
    pub fn act_frozen(&self, s: usize, g: (f64, f64), rng: &mut impl Rng, ties: &mut Vec<usize>) -> usize {
        match &self.effects {
            None => {
                self.q.argmax_all(s, ties);
                ties[rng.random_range(0..ties.len())]
            }
            Some(fx) => fx
                .greedy(g.0 as f32, g.1 as f32, 0.0, &|_| true, rng, ties)
                .expect("a non-empty action space"),
        }
    }

    /// The model agent's learning step: record the effect; the Q-table is not used.
    pub(super) fn learn_effects(&mut self, t: &Transition) -> Learned {
        let reward = self.reward.value(t.d_before() as f32, t.d_after() as f32);
        let fx = self.effects.as_mut().expect("called for the model agent");
        let g = (t.goal_vec_nm.0 as f32, t.goal_vec_nm.1 as f32);
        let e = fx.held_form(g, t.disp_nm.0 as f32, t.disp_nm.1 as f32, t.rot_deg as f32);
        let score = fx.surprise(t.action, &e);
        fx.observe(t.action, e[0], e[1], e[2]);
        Learned {
            reward,
            q_before: 0.0,
            q_after: 0.0,
            updated: 0,
            alarm: self.notice(score),
        }
    }

    /// The model agent's statistics file as bytes (None for the paper's agent).
    pub fn effects_bytes(&self) -> Option<Vec<u8>> {
        let h = self.table_header();
        self.effects.as_ref().map(|fx| effects_file::encode(fx, &h))
    }

    /// Replaces the model agent's statistics by a file's (an error for the paper's agent, or for
    /// a file made for another space, damaged or malformed).
    pub fn load_effects(&mut self, path: &Path) -> Result<(), String> {
        if self.effects.is_none() {
            return Err(format!(
                "{}: statistics of the model agent, but this agent is the paper's",
                path.display()
            ));
        }
        let fx = effects_file::load(path, &self.table_header())?;
        self.effects = Some(super::model_effects(fx, self.mode, &self.actions));
        Ok(())
    }

    /// Memory held by the agent's learning state, bytes (Q-table plus statistics).
    pub fn state_bytes(&self) -> usize {
        self.q.values().len() * 4 + self.effects.as_ref().map_or(0, Effects::bytes)
    }
}
