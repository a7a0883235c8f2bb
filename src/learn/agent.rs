//! The ε-greedy tabular Q-learning agent with virtual goals (paper sections 1.2–1.3).
//!
//! Bellman update (eq. 1): Q(s,a) ← Q(s,a) + α [r + γ max_a' Q(s',a') − Q(s,a)], with the target r
//! alone when the goal is reached (d_{t+1} < radius). ε-greedy (eq. 2): a random action with
//! probability ε, otherwise a greedy one, ties broken uniformly at random.
//!
//! The real manipulation always updates Q(s, a) with the real goal vector and the real reward.
//! Virtual goals come on top: one manipulation moved the moiety by Δ (its frame) and turned it by
//! Δθ. For every state s, take the goal vector g of s's bin centre, g' = R(−Δθ)(g − Δ),
//! s' = bin(g'), and update Q(s, a) as if s had been the real state. In lateral mode the same drag,
//! seen from the virtual goal g_s, is the action a'_s = E − g_s with E = g_real + (x, y) the end
//! point, snapped to the grid. All targets (the real one too) come from the table as it was before
//! the update; the real sample is written last, so it is never replaced by its bin-centre copy.

use super::change::{Alarm, Cusum};
use super::effects::{Effects, WINDOW};
use super::landing::Landings;
use super::polar::{Candidate, PolarBinner};
use super::qfile::{TableHeader, fnv1a};
use super::qtable::QTable;
use super::reward::Reward;
use super::transition::{LearnError, Motion, Transition};
use crate::config::agent_kind::AgentKind;
use crate::config::input::{Input, Mode};
use crate::config::space::{ActionSpace, StateSpace};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// States per chunk of the geometry loops (their scratch stays in L1).
const CHUNK: usize = 256;

/// How many states ahead pass 2 prefetches its Q-table line.
const PREFETCH: usize = 32;

/// Learning parameters (ε may change during a run: [`Agent::set_epsilon`]).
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
    /// Q writes made: the real one plus the virtual goals'.
    pub updated: usize,
    /// The model agent suspects a tip change from this effect on (`learn/change.rs`).
    pub alarm: Option<Alarm>,
}

/// Pass 1 of the sweep: each active state's target r + γ max Q(s', ·), or r when the goal is
/// reached, all from the table before the update.
struct Targets<'a> {
    m: &'a Motion,
    reward: &'a Reward,
    binner: &'a PolarBinner,
    states: &'a StateSpace,
    row_max: &'a [f32],
    gamma: f32,
    radius: f32,
}

/// One chunk's intermediate values (they stay in L1).
struct Chunk {
    nx: [f32; CHUNK],
    ny: [f32; CHUNK],
    dn: [f32; CHUNK],
    t: [f32; CHUNK],
    cand: [Candidate; CHUNK],
}

impl Targets<'_> {
    /// Runs the loops with the widest vector unit the CPU has (same IEEE results on each: no FMA).
    fn run<const LATERAL: bool>(&self, gx: &[f32], gy: &[f32], d: &[f32], target: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.run_avx2::<LATERAL>(gx, gy, d, target) };
        }
        self.body::<LATERAL>(gx, gy, d, target)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2<const LATERAL: bool>(&self, gx: &[f32], gy: &[f32], d: &[f32], target: &mut [f32]) {
        self.body::<LATERAL>(gx, gy, d, target)
    }

    /// Chunk by chunk, in stages, each a loop with a short dependency chain (see
    /// [`PolarBinner::candidates`]); the branch-free stages vectorise.
    #[inline(always)]
    fn body<const LATERAL: bool>(&self, gx: &[f32], gy: &[f32], d: &[f32], target: &mut [f32]) {
        let mut c = Chunk {
            nx: [0.0; CHUNK],
            ny: [0.0; CHUNK],
            dn: [0.0; CHUNK],
            t: [0.0; CHUNK],
            cand: [Candidate::UNDECIDED; CHUNK],
        };
        let chunks = gx.chunks(CHUNK).zip(gy.chunks(CHUNK)).zip(d.chunks(CHUNK)).zip(target.chunks_mut(CHUNK));
        for (((gx, gy), d), target) in chunks {
            let k = gx.len();
            let (nx, ny, dn) = (&mut c.nx[..k], &mut c.ny[..k], &mut c.dn[..k]);
            self.motion(gx, gy, nx, ny, dn);
            self.rewards::<LATERAL>(d, dn, target);
            self.binner.candidates(nx, ny, dn, &mut c.t[..k], &mut c.cand[..k]);
            self.bootstrap(nx, ny, dn, &c.cand[..k], target);
        }
    }

    /// Each virtual goal after the motion, and its length.
    #[inline(always)]
    fn motion(&self, gx: &[f32], gy: &[f32], nx: &mut [f32], ny: &mut [f32], dn: &mut [f32]) {
        for ((((&gx, &gy), nx), ny), dn) in gx.iter().zip(gy).zip(nx).zip(ny).zip(dn) {
            (*nx, *ny) = self.m.apply(gx, gy);
            *dn = (*nx * *nx + *ny * *ny).sqrt();
        }
    }

    /// The reward of each virtual goal, from its distance before (`d`) and after (`dn`).
    #[inline(always)]
    fn rewards<const LATERAL: bool>(&self, d: &[f32], dn: &[f32], r: &mut [f32]) {
        for ((&d0, &dn), r) in d.iter().zip(dn).zip(r) {
            *r = if LATERAL {
                self.reward.lateral(dn)
            } else {
                self.reward.vertical(d0, dn)
            };
        }
    }

    /// target = r + γ max Q(s', ·) unless the goal is reached; the exact binning decides where
    /// the fast one abstained (a vector near a bin boundary).
    #[inline(always)]
    fn bootstrap(&self, nx: &[f32], ny: &[f32], dn: &[f32], cand: &[Candidate], target: &mut [f32]) {
        for ((((&x, &y), &dn), &c), t) in nx.iter().zip(ny).zip(dn).zip(cand).zip(target) {
            if dn < self.radius {
                continue;
            }
            let s2 = c.state().unwrap_or_else(|| self.states.bin_vec(x, y));
            *t += self.gamma * self.row_max[s2];
        }
    }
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
    /// Scratch: action per active state (None: the drag falls outside this state's action box).
    act: Vec<Option<u32>>,
    /// The first active state when the active states are consecutive (they are on a d grid that
    /// starts at 0: the terminal states are the first distance bins).
    contiguous_from: Option<usize>,
    /// The goal radius the active states were chosen with.
    radius: f32,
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
    /// The mode this agent learns.
    pub mode: Mode,
    /// The species whose moves it learns (a mixed build has one agent per species and mode; 0
    /// otherwise). Its checkpoint and journal records carry this index.
    pub species: usize,
    /// Private: the sweep's terminal states follow from the radius (see `set_params`).
    params: Params,
    reward: Reward,
    binner: PolarBinner,
    sweep: Sweep,
    rng: ChaCha8Rng,
    tried: Vec<bool>,
    n_tried: usize,
    ties: Vec<usize>,
    /// The model agent's effect statistics (None: the paper's agent; `agent/policy.rs`).
    effects: Option<Effects>,
    /// Where this agent's manipulations left the moiety (the `local` imaging strategy's
    /// prediction; kept by the session, not used for learning).
    pub landings: Landings,
    /// The tip-change test over the model agent's effects (`agent/tip.rs`).
    change: Cusum,
    /// Tip changes suspected or marked, in order.
    alarms: Vec<Alarm>,
    /// Effects observed (Cusum clock) until which exploration stays raised after a change.
    explore_until: u64,
    /// Effects observed (Cusum clock) until which exploration draws the move rates.
    sample_until: u64,
}

impl Agent {
    /// A fresh agent (all-zero table) for `mode`, seeded for reproducible draws; panics when the
    /// table cannot be allocated (start-up checks the memory limit first: see [`Agent::try_new`]).
    pub fn new(input: &Input, mode: Mode, seed: u64) -> Self {
        Self::try_new(input, mode, seed).unwrap_or_else(|e| panic!("{e}"))
    }

    /// A fresh agent, or an error naming the table's size when its memory cannot be allocated.
    pub fn try_new(input: &Input, mode: Mode, seed: u64) -> Result<Self, String> {
        let q = &input.raw.q_learning;
        let params = Params {
            epsilon: q.epsilon,
            alpha: q.alpha as f32,
            gamma: q.gamma as f32,
            virtual_goals: q.virtual_goals,
            radius_nm: input.raw.goal.radius_nm as f32,
        };
        let states = input.states.clone();
        let actions = input.actions_for(mode).clone();
        let sweep = Sweep::new(&states, params.radius_nm);
        Ok(Self {
            q: match q.q_init as f32 {
                // The model agent learns no values: it keeps no table (151 MiB at paper size).
                _ if input.raw.agent == AgentKind::Model => QTable::absent(states.len(), actions.mask.pairs.len(), actions.n_pos()),
                0.0 => QTable::try_zeros(states.len(), actions.mask.pairs.len(), actions.n_pos())?,
                init => QTable::filled(states.len(), actions.mask.pairs.len(), actions.n_pos(), |v| v.fill(init))?,
            },
            binner: PolarBinner::new(&states),
            reward: Reward::new(input, mode),
            tried: vec![false; actions.len()],
            n_tried: 0,
            ties: Vec::new(),
            landings: Landings::new(&actions, mode == Mode::Lateral),
            effects: (input.raw.agent == AgentKind::Model).then(|| model_effects(Effects::new(actions.len(), WINDOW), mode, &actions)),
            rng: ChaCha8Rng::seed_from_u64(seed),
            change: Cusum::default(),
            alarms: Vec::new(),
            explore_until: 0,
            sample_until: 0,
            states,
            actions,
            params,
            mode,
            species: 0,
            sweep,
        })
    }

    /// The learning parameters.
    pub fn params(&self) -> Params {
        self.params
    }

    /// Sets ε (the exploration probability) for the next choices.
    pub fn set_epsilon(&mut self, epsilon: f64) {
        self.params.epsilon = epsilon;
    }

    /// Replaces every parameter; a new goal radius rebuilds the sweep's terminal states.
    pub fn set_params(&mut self, params: Params) {
        if params.radius_nm != self.sweep.radius {
            self.sweep = Sweep::new(&self.states, params.radius_nm);
        }
        self.params = params;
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
        let action = if explore {
            self.rng.random_range(0..self.actions.len())
        } else {
            self.greedy(s)
        };
        Choice {
            action,
            explore,
            q: self.q.get(s, action),
        }
    }

    /// ε-greedy over the actions not in `refused` (safety refusals): with probability ε a
    /// uniformly random allowed action, else the best allowed one (ties at random). `None` when
    /// every action is refused. With nothing refused it is [`Agent::choose`], draw for draw.
    pub fn choose_avoiding(&mut self, s: usize, refused: &[usize]) -> Option<Choice> {
        if refused.is_empty() {
            return Some(self.choose(s));
        }
        let banned = banned(refused, self.actions.len());
        let allowed: Vec<usize> = (0..self.actions.len()).filter(|&a| !banned[a]).collect();
        if allowed.is_empty() {
            return None;
        }
        let explore = self.rng.random::<f64>() < self.params.epsilon;
        let action = if explore {
            allowed[self.rng.random_range(0..allowed.len())]
        } else {
            self.greedy_among(s, &allowed)
        };
        Some(Choice {
            action,
            explore,
            q: self.q.get(s, action),
        })
    }

    /// The best of `allowed` in state s, ties broken uniformly at random.
    fn greedy_among(&mut self, s: usize, allowed: &[usize]) -> usize {
        let mut ties = std::mem::take(&mut self.ties);
        self.q.argmax_all(s, &mut ties);
        ties.retain(|a| allowed.binary_search(a).is_ok());
        if ties.is_empty() {
            // Every row maximum is refused: find the best allowed value.
            let best = allowed.iter().map(|&a| self.q.get(s, a)).fold(f32::NEG_INFINITY, f32::max);
            ties.extend(allowed.iter().copied().filter(|&a| self.q.get(s, a) == best));
        }
        let a = ties[self.rng.random_range(0..ties.len())];
        self.ties = ties;
        a
    }

    /// Greedy action in state s, ties broken uniformly at random.
    pub fn greedy(&mut self, s: usize) -> usize {
        let mut ties = std::mem::take(&mut self.ties);
        self.q.argmax_all(s, &mut ties);
        let a = ties[self.rng.random_range(0..ties.len())];
        self.ties = ties;
        a
    }

    /// Learns from one real manipulation: Q(s, a) with the real goal and reward, then (with
    /// virtual goals) every other goal. A non-finite or out-of-range transition is refused and
    /// leaves the agent untouched.
    pub fn learn(&mut self, t: &Transition) -> Result<Learned, LearnError> {
        t.check(self.states.len(), self.actions.len())?;
        self.mark_tried(t.action);
        if self.effects.is_some() {
            return Ok(self.learn_effects(t));
        }
        let q_before = self.q.get(t.state, t.action);
        let reward = self.reward.value(t.d_before() as f32, t.d_after() as f32);
        let target = self.real_target(t, reward);
        let virtual_writes = if self.params.virtual_goals { self.sweep_virtual(t) } else { 0 };
        let q_after = q_before + self.params.alpha * (target - q_before);
        self.q.set(t.state, t.action, q_after);
        Ok(Learned {
            reward,
            q_before,
            q_after,
            updated: virtual_writes + 1,
            alarm: None,
        })
    }

    /// The Bellman target of the real transition, r + γ max_a' Q(s', a') (r alone at the goal),
    /// from the table before this update.
    fn real_target(&self, t: &Transition, reward: f32) -> f32 {
        if (t.d_after() as f32) < self.params.radius_nm {
            return reward;
        }
        let (x, y) = t.goal_vec_after();
        reward + self.params.gamma * self.q.row_max(self.binner.bin(x as f32, y as f32))
    }

    /// The virtual-goal sweep: targets first (from the table before), then the writes.
    fn sweep_virtual(&mut self, t: &Transition) -> usize {
        let m = Motion::of(t);
        match self.mode {
            Mode::Vertical => self.sweep_targets::<false>(&m),
            Mode::Lateral => self.sweep_targets::<true>(&m),
        }
        self.sweep_actions(t);
        self.sweep_write()
    }

    /// Pass 1: every active state's target r + γ max Q(s', ·), or r when the goal is reached.
    fn sweep_targets<const LATERAL: bool>(&mut self, m: &Motion) {
        let sw = &mut self.sweep;
        let targets = Targets {
            m,
            reward: &self.reward,
            binner: &self.binner,
            states: &self.states,
            row_max: self.q.row_maxima(),
            gamma: self.params.gamma,
            radius: self.params.radius_nm,
        };
        targets.run::<LATERAL>(&sw.gx, &sw.gy, &sw.d, &mut sw.target);
    }

    /// The action each active state is updated for (lateral: the same drag seen from its goal).
    fn sweep_actions(&mut self, t: &Transition) {
        let end = self.lateral_end(t);
        let sw = &mut self.sweep;
        match end {
            None => sw.act.fill(Some(t.action as u32)),
            Some((pair, ex, ey)) => {
                for i in 0..sw.active.len() {
                    let a = self.actions.snap(pair, (ex - sw.gx[i]) as f64, (ey - sw.gy[i]) as f64);
                    sw.act[i] = a.map(|a| a as u32);
                }
            }
        }
    }

    /// Pass 2: Q(s, a) += α (target − Q(s, a)) for every active state; returns the writes.
    fn sweep_write(&mut self) -> usize {
        if let (Mode::Vertical, Some(first), Some(Some(a))) = (self.mode, self.sweep.contiguous_from, self.sweep.act.first().copied()) {
            let sw = &mut self.sweep;
            self.q.update_column(a as usize, first, &sw.target, self.params.alpha);
            return sw.active.len();
        }
        let sw = &self.sweep;
        let alpha = self.params.alpha;
        let mut n = 0;
        for i in 0..sw.active.len() {
            let Some(a) = sw.act[i] else { continue };
            if let (Some(&ahead), Some(Some(a_ahead))) = (sw.active.get(i + PREFETCH), sw.act.get(i + PREFETCH)) {
                self.q.prefetch(ahead as usize, *a_ahead as usize);
            }
            let (s, a) = (sw.active[i] as usize, a as usize);
            self.q.update(s, a, |q| q + alpha * (sw.target[i] - q));
            n += 1;
        }
        n
    }

    /// Lateral mode: (pair, E_x, E_y), the drag's end point relative to the moiety (moiety frame).
    fn lateral_end(&self, t: &Transition) -> Option<(usize, f32, f32)> {
        (self.mode == Mode::Lateral).then(|| {
            let act = self.actions.action(t.action);
            let pair = t.action / self.actions.n_pos();
            (pair, (t.goal_vec_nm.0 + act.x_nm) as f32, (t.goal_vec_nm.1 + act.y_nm) as f32)
        })
    }

    /// The agent's slot among a session's agents: species × 2 + mode (journal and checkpoints).
    pub fn slot(&self) -> usize {
        self.species * 2 + self.mode as usize
    }

    /// The header a saved table of this agent carries.
    pub fn table_header(&self) -> TableHeader {
        table_header(&self.states, &self.actions, self.mode)
    }

    /// Replaces the Q-table by one loaded from a file made for the same space (the paper's
    /// agent only: the model agent keeps no table).
    pub fn load_table(&mut self, path: &std::path::Path) -> Result<(), String> {
        if self.effects.is_some() {
            return Err(format!(
                "{}: a Q-table, but the model agent keeps none (agent = \"paper\" learns one)",
                path.display()
            ));
        }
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

/// The model agent's statistics for `mode` (goal-relative and pooled in lateral mode; relearning
/// move rates per tip position after a tip change in vertical mode).
pub(crate) fn model_effects(fx: Effects, mode: Mode, actions: &ActionSpace) -> Effects {
    match mode {
        Mode::Lateral => fx.goal_relative(true).pooled_by(actions),
        Mode::Vertical => fx.by_position(actions),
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
    /// The bin centres of the non-terminal states (outside `radius`) and scratch space.
    fn new(states: &StateSpace, radius: f32) -> Self {
        let mut sw = Sweep {
            active: vec![],
            gx: vec![],
            gy: vec![],
            d: vec![],
            target: vec![],
            act: vec![],
            contiguous_from: None,
            radius,
        };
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
        sw.act = vec![None; sw.active.len()];
        let first = sw.active.first().copied().unwrap_or(0) as usize;
        let consecutive = sw.active.iter().enumerate().all(|(k, &s)| s as usize == first + k);
        sw.contiguous_from = (consecutive && !sw.active.is_empty()).then_some(first);
        sw
    }
}

/// `refused` as one flag per action: a build's keep-out refuses hundreds at once.
fn banned(refused: &[usize], n: usize) -> Vec<bool> {
    let mut out = vec![false; n];
    for &a in refused.iter().filter(|&&a| a < n) {
        out[a] = true;
    }
    out
}

mod policy;
#[cfg(test)]
mod tests;
mod tip;
