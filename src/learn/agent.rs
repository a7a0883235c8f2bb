//! The ε-greedy tabular Q-learning agent with virtual goals (paper sections 1.2–1.3).
//!
//! Bellman update (eq. 1): Q(s,a) ← Q(s,a) + α [r + γ max_a' Q(s',a') − Q(s,a)], with the target r
//! alone when the goal is reached (d_{t+1} < radius). ε-greedy (eq. 2): a random action with
//! probability ε, otherwise a greedy one, ties broken uniformly at random.
//!
//! Virtual goals: one manipulation moved the moiety by Δ (its frame) and turned it by Δθ. For every
//! state s, take the goal vector g of s's bin centre, g' = R(−Δθ)(g − Δ), s' = bin(g'), and update
//! Q(s, a) as if s had been the real state. All targets of a sweep come from the table as it was
//! before the sweep. In lateral mode the same drag, seen from the virtual goal g_s, is the action
//! a'_s = E − g_s with E = g_real + (x, y) the end point, snapped to the grid.

use super::polar::PolarBinner;
use super::qtable::{QTable, TableHeader, fnv1a};
use super::reward::Reward;
use super::space::{ActionSpace, StateSpace};
use super::transition::{Motion, Transition};
use crate::config::input::{Input, Mode};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Learning parameters that may change during a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Exploration probability ε.
    pub epsilon: f64,
    /// Learning rate α.
    pub alpha: f32,
    /// Discount γ.
    pub gamma: f32,
    /// Replay against all goals.
    pub virtual_goals: bool,
    /// Goal radius, nm.
    pub radius_nm: f32,
}

/// An action chosen by the policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Choice {
    /// Action index.
    pub action: usize,
    /// True when drawn at random (exploration), false when greedy.
    pub explore: bool,
    /// Q(s, a) of the chosen action when chosen.
    pub q: f32,
}

/// What one learning step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Learned {
    /// Reward of the real transition.
    pub reward: f32,
    /// Q(s, a) before the update.
    pub q_before: f32,
    /// Q(s, a) after.
    pub q_after: f32,
    /// Number of Q entries updated.
    pub updated: usize,
}

/// Precomputed per-state geometry of the sweep.
#[derive(Debug, Clone)]
struct Sweep {
    /// Non-terminal states (bin centre outside the goal radius).
    active: Vec<u32>,
    gx: Vec<f32>,
    gy: Vec<f32>,
    d: Vec<f32>,
    /// Scratch: target per active state.
    target: Vec<f32>,
    /// Scratch: action per active state (u32::MAX = skip).
    act: Vec<u32>,
}

/// The agent: spaces, Q-table, policy and learning.
#[derive(Debug, Clone)]
pub struct Agent {
    /// State space.
    pub states: StateSpace,
    /// Action space after the mask.
    pub actions: ActionSpace,
    /// The Q-table.
    pub q: QTable,
    /// Current parameters.
    pub params: Params,
    /// The mode this agent learns.
    pub mode: Mode,
    reward: Reward,
    binner: PolarBinner,
    sweep: Sweep,
    rng: ChaCha8Rng,
    tried: Vec<bool>,
    n_tried: usize,
    ties: Vec<usize>,
}

impl Agent {
    /// A fresh agent (all-zero table) for `mode`, seeded for reproducible draws.
    pub fn new(input: &Input, mode: Mode, seed: u64) -> Self {
        let q = &input.raw.q_learning;
        let params = Params {
            epsilon: q.epsilon,
            alpha: q.alpha as f32,
            gamma: q.gamma as f32,
            virtual_goals: q.virtual_goals,
            radius_nm: input.raw.goal.radius_nm as f32,
        };
        let states = input.states.clone();
        let actions = input.actions.clone();
        let sweep = Sweep::new(&states, params.radius_nm);
        Self {
            q: QTable::zeros(states.len(), actions.mask.pairs.len(), actions.n_pos()),
            binner: PolarBinner::new(&states),
            reward: Reward::new(input, mode),
            tried: vec![false; actions.len()],
            n_tried: 0,
            ties: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            states,
            actions,
            params,
            mode,
            sweep,
        }
    }

    /// Distinct actions tried so far (the paper's "learning progress").
    pub fn distinct_actions(&self) -> usize {
        self.n_tried
    }

    /// Marks an action as tried (restores progress on resume).
    pub fn mark_tried(&mut self, a: usize) {
        if !self.tried[a] {
            self.tried[a] = true;
            self.n_tried += 1;
        }
    }

    /// The reward function of this agent's mode.
    pub fn reward(&self) -> Reward {
        self.reward
    }

    /// ε-greedy choice in state s.
    pub fn choose(&mut self, s: usize) -> Choice {
        let explore = self.rng.random::<f64>() < self.params.epsilon;
        let action = if explore { self.rng.random_range(0..self.actions.len()) } else { self.greedy(s) };
        Choice { action, explore, q: self.q.get(s, action) }
    }

    /// ε-greedy choice that avoids the actions in `refused` (safety refusals); `None` when every
    /// action is refused.
    pub fn choose_avoiding(&mut self, s: usize, refused: &[usize]) -> Option<Choice> {
        if refused.len() >= self.actions.len() {
            return None;
        }
        for _ in 0..64 {
            let c = self.choose(s);
            if !refused.contains(&c.action) {
                return Some(c);
            }
        }
        let allowed: Vec<usize> = (0..self.actions.len()).filter(|a| !refused.contains(a)).collect();
        let action = allowed[self.rng.random_range(0..allowed.len())];
        Some(Choice { action, explore: true, q: self.q.get(s, action) })
    }

    /// Greedy action in state s, ties broken uniformly at random.
    pub fn greedy(&mut self, s: usize) -> usize {
        let mut ties = std::mem::take(&mut self.ties);
        self.q.argmax_all(s, &mut ties);
        let a = ties[self.rng.random_range(0..ties.len())];
        self.ties = ties;
        a
    }

    /// Learns from one real manipulation.
    pub fn learn(&mut self, t: &Transition) -> Learned {
        self.mark_tried(t.action);
        let q_before = self.q.get(t.state, t.action);
        let reward = self.reward.value(t.d_before() as f32, t.d_after() as f32);
        let updated = if self.params.virtual_goals { self.sweep_virtual(t) } else { self.update_real(t, reward) };
        Learned { reward, q_before, q_after: self.q.get(t.state, t.action), updated }
    }

    /// Classic Q-learning: only the real state.
    fn update_real(&mut self, t: &Transition, reward: f32) -> usize {
        let d_next = t.d_after();
        let target = if (d_next as f32) < self.params.radius_nm {
            reward
        } else {
            let (x, y) = t.goal_vec_after();
            reward + self.params.gamma * self.q.row_max(self.binner.bin(x as f32, y as f32))
        };
        let q = self.q.get(t.state, t.action);
        self.q.set(t.state, t.action, q + self.params.alpha * (target - q));
        1
    }

    /// The virtual-goal sweep: targets first (from the table before), then the writes.
    fn sweep_virtual(&mut self, t: &Transition) -> usize {
        let m = Motion::of(t);
        let lateral = self.lateral_end(t);
        let (gamma, radius) = (self.params.gamma, self.params.radius_nm);
        let sw = &mut self.sweep;
        let row_max = self.q.row_maxima();
        for i in 0..sw.active.len() {
            let (gx, gy) = (sw.gx[i], sw.gy[i]);
            let (nx, ny) = m.apply(gx, gy);
            let d_next = (nx * nx + ny * ny).sqrt();
            let r = self.reward.value(sw.d[i], d_next);
            sw.target[i] = if d_next < radius { r } else { r + gamma * row_max[self.binner.bin(nx, ny)] };
            sw.act[i] = match lateral {
                None => t.action as u32,
                Some((pair, ex, ey)) => match self.actions.snap(pair, (ex - gx) as f64, (ey - gy) as f64) {
                    Some(a) => a as u32,
                    None => u32::MAX,
                },
            };
        }
        let alpha = self.params.alpha;
        let mut n = 0;
        for i in 0..sw.active.len() {
            let a = sw.act[i];
            if a == u32::MAX {
                continue;
            }
            let (s, a) = (sw.active[i] as usize, a as usize);
            let q = self.q.get(s, a);
            self.q.set(s, a, q + alpha * (sw.target[i] - q));
            n += 1;
        }
        n
    }

    /// Lateral mode: (pair, E_x, E_y), the drag's end point relative to the moiety (moiety frame).
    pub fn lateral_end(&self, t: &Transition) -> Option<(usize, f32, f32)> {
        (self.mode == Mode::Lateral).then(|| {
            let act = self.actions.action(t.action);
            let pair = t.action / self.actions.n_pos();
            (pair, (t.goal_vec_nm.0 + act.x_nm) as f32, (t.goal_vec_nm.1 + act.y_nm) as f32)
        })
    }

    /// The header a saved table of this agent carries.
    pub fn table_header(&self) -> TableHeader {
        table_header(&self.states, &self.actions, self.mode)
    }

    /// Replaces the Q-table by one loaded from a file made for the same space.
    pub fn load_table(&mut self, path: &std::path::Path) -> Result<(), String> {
        self.q = QTable::load(path, &self.table_header())?;
        Ok(())
    }

    /// Saves the Q-table atomically.
    pub fn save_table(&self, path: &std::path::Path) -> std::io::Result<()> {
        self.q.save(path, &self.table_header())
    }

    /// Bins a real goal vector (moiety frame, nm) into a state.
    pub fn state_of(&self, gx: f64, gy: f64) -> usize {
        self.binner.bin(gx as f32, gy as f32)
    }
}

/// The header describing a space and mask for a mode.
pub fn table_header(states: &StateSpace, actions: &ActionSpace, mode: Mode) -> TableHeader {
    let desc = format!("{} {}", states.describe(), actions.describe());
    let axes = vec![
        ("d".to_string(), states.d.describe()),
        ("phi".into(), states.phi.describe()),
        ("v".into(), actions.v.describe()),
        ("z".into(), actions.z.describe()),
        ("y".into(), actions.y.describe()),
        ("x".into(), actions.x.describe()),
        ("mask pairs".into(), actions.mask.pairs.len().to_string()),
    ];
    TableHeader {
        schema: "mamstm.qtable/1".into(),
        mode: mode.name().into(),
        n_states: states.len(),
        n_actions: actions.len(),
        n_pos: actions.n_pos(),
        axes,
        space_hash: fnv1a(desc.as_bytes()),
    }
}

impl Sweep {
    fn new(states: &StateSpace, radius: f32) -> Self {
        let mut sw = Sweep { active: vec![], gx: vec![], gy: vec![], d: vec![], target: vec![], act: vec![] };
        for s in 0..states.len() {
            let (d, _) = states.centre(s);
            if (d as f32) < radius {
                continue; // terminal: the goal is reached in this state
            }
            let (x, y) = states.centre_vec(s);
            sw.active.push(s as u32);
            sw.gx.push(x);
            sw.gy.push(y);
            sw.d.push(d as f32);
        }
        sw.target = vec![0.0; sw.active.len()];
        sw.act = vec![0; sw.active.len()];
        sw
    }
}
