//! The learning-curve protocol of one seed (paper sections 2.2–3.1, Fig 12): train along the
//! square, and every `every` new distinct actions freeze the agent and time `runs` greedy squares.

use super::imaging::{Imager, SquareTime};
use super::world::{Square, World, goal_vec};
use crate::config::input::Input;
use crate::learn::Agent;
use crate::sim::ResponseModel;
use crate::sim::rng::{Purpose, stream};
use rand::Rng;
use std::time::Instant;

/// What the protocol does; the defaults are the paper's.
#[derive(Debug, Clone, PartialEq)]
pub struct Protocol {
    /// Side of the square, nm.
    pub side_nm: f64,
    /// Validate every this many new distinct actions.
    pub every: usize,
    /// Stop after this many new distinct actions.
    pub max_actions: usize,
    /// Validation runs per point.
    pub runs: usize,
    /// A validation run stops after this many manipulations and counts as this many.
    pub cap: usize,
    /// With an imager, the instrument time of the squares at the first-phase and last points
    /// (`bench/imaging.rs`); none: manipulations only.
    pub imaging: Option<Imager>,
}

impl Default for Protocol {
    fn default() -> Self {
        Self {
            side_nm: 10.0,
            every: 100,
            max_actions: 4000,
            runs: 10,
            cap: 1000,
            imaging: None,
        }
    }
}

impl Protocol {
    /// The validation points: 0, every, 2·every, …, max_actions.
    pub fn points(&self) -> Vec<usize> {
        (0..=self.max_actions / self.every).map(|k| k * self.every).collect()
    }
}

/// One validation point: the manipulations each run needed (capped runs at the cap).
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// New distinct actions learned before this point.
    pub new_actions: usize,
    /// Manipulations per run.
    pub runs: Vec<usize>,
    /// Training manipulations made before this point.
    pub trained: usize,
    /// Distinct actions the agent had tried at this point: `new_actions`, or fewer when the
    /// training cap stopped it first (the point was not reached).
    pub distinct: usize,
    /// The instrument time of its squares, at the first-phase and last points with an imager.
    pub instrument: Option<SquareTime>,
}

/// The learning curve of one seed and what its training cost.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedCurve {
    /// The seed.
    pub seed: u64,
    /// One entry per validation point.
    pub points: Vec<Point>,
    /// Training manipulations made.
    pub train_manipulations: usize,
    /// Seconds spent in the training loop (choice, simulator, learning).
    pub train_s: f64,
    /// Seconds spent in `Agent::learn` alone.
    pub learn_s: f64,
    /// Seconds spent validating.
    pub validate_s: f64,
    /// Tip changes the agent suspected during training (the world never changes here: every
    /// one is a false alarm).
    pub alarms: usize,
}

/// Training towards a point stops after this many manipulations per new distinct action of the
/// point (100 × 400 before the point at 400), even short of its count: an agent that rules actions
/// out may never try them all. The point is then validated where training stopped, and records
/// its training manipulations and the distinct actions really tried ([`Point::distinct`]).
pub const MAX_TRAIN_PER_ACTION: usize = 100;

impl Point {
    /// Whether training got to the point's count of new distinct actions.
    pub fn reached(&self) -> bool {
        self.distinct >= self.new_actions
    }
}

/// Greedy action of a frozen agent with ties broken by `rng`, leaving the agent untouched.
pub fn greedy_with(agent: &Agent, s: usize, g: (f64, f64), rng: &mut impl Rng, ties: &mut Vec<usize>) -> usize {
    agent.act_frozen(s, g, rng, ties)
}

/// Runs the validation point of a frozen agent: run k uses the stream Validation(k) of the seed,
/// the same at every point, so that points differ by the agent only.
pub fn validate(agent: &Agent, world: &World, square: &Square, p: &Protocol, seed: u64) -> Vec<usize> {
    let mut ties = Vec::new();
    (0..p.runs)
        .map(|k| {
            let mut rng = stream(seed, Purpose::Validation(k as u32));
            world.run_square(square, p.cap, &mut rng, |g, rng| {
                greedy_with(agent, agent.state_of(g.0, g.1), g, rng, &mut ties)
            })
        })
        .collect()
}

/// The trainer: the agent and the moiety it moves continuously around the square.
pub(super) struct Trainer {
    /// The agent being trained.
    pub(super) agent: Agent,
    pose: crate::geom::Pose,
    goal: usize,
    rng: rand_chacha::ChaCha8Rng,
    /// Training manipulations made.
    pub(super) manipulations: usize,
    learn_s: f64,
}

impl Trainer {
    /// A trainer of `agent` from the square's start, on the seed's simulator stream.
    pub(super) fn new(agent: Agent, square: &Square, seed: u64) -> Self {
        Self {
            agent,
            pose: square.start_pose(),
            goal: 0,
            rng: stream(seed, Purpose::Simulator),
            manipulations: 0,
            learn_s: 0.0,
        }
    }

    /// One ε-greedy manipulation and its learning update; the next goal when this one is reached.
    pub(super) fn step(&mut self, world: &World, square: &Square) {
        let goal = square.goals[self.goal];
        let g = goal_vec(&self.pose, goal);
        let s = self.agent.state_of(g.0, g.1);
        // Nothing is refused on the simulator.
        let a = self.agent.choose_at(s, g, &[]).expect("a non-empty action space").action;
        let after = world.manipulate(self.pose, a, goal, &mut self.rng);
        let t = World::transition(&self.pose, &after, s, a, g);
        // Where the moiety went, as a session keeps it for the local imaging's frame.
        self.agent.landings.record(&self.agent.actions.action(a), g, t.disp_nm);
        let t0 = Instant::now();
        // Simulated transitions are finite and near the square: none is refused.
        let _ = self.agent.learn(&t);
        self.learn_s += t0.elapsed().as_secs_f64();
        self.pose = after;
        self.manipulations += 1;
        if square.reached(&self.pose, goal) {
            self.goal = (self.goal + 1) % square.goals.len();
        }
    }
}

/// The point of the paper's first phase.
pub const FIRST_PHASE: usize = 400;

/// The first-phase point (400 new actions, or the last point before it).
pub fn first_phase(p: &Protocol) -> usize {
    p.points().into_iter().filter(|&n| n <= FIRST_PHASE).max().unwrap_or(0)
}

/// Runs the whole protocol for one seed; `tick` is called after each validation point.
pub fn run_seed(input: &Input, model: &ResponseModel, p: &Protocol, seed: u64, tick: &(dyn Fn() + Sync)) -> SeedCurve {
    let world = World::new(input, model);
    let square = Square::new(p.side_nm, input.raw.goal.radius_nm);
    let mut agent = Agent::new(input, world.mode, seed);
    if agent.kind() == crate::config::agent_kind::AgentKind::Paper {
        agent.q.prefault();
    }
    let mut tr = Trainer::new(agent, &square, seed);
    let (mut train_s, mut validate_s) = (0.0, 0.0);
    let mut points = Vec::new();
    for target in p.points() {
        let t0 = Instant::now();
        let limit = MAX_TRAIN_PER_ACTION * target;
        while tr.agent.distinct_actions() < target && tr.manipulations < limit {
            tr.step(&world, &square);
        }
        let t1 = Instant::now();
        let runs = validate(&tr.agent, &world, &square, p, seed);
        let timed = target == p.points().last().copied().unwrap_or(0) || target == first_phase(p);
        let instrument = p
            .imaging
            .as_ref()
            .filter(|_| timed)
            .map(|im| im.squares(&tr.agent, &world, &square, p.runs, p.cap, seed));
        validate_s += t1.elapsed().as_secs_f64();
        train_s += (t1 - t0).as_secs_f64();
        points.push(Point {
            new_actions: target,
            runs,
            trained: tr.manipulations,
            distinct: tr.agent.distinct_actions(),
            instrument,
        });
        tick();
    }
    SeedCurve {
        seed,
        points,
        train_manipulations: tr.manipulations,
        train_s,
        learn_s: tr.learn_s,
        validate_s,
        alarms: tr.agent.alarms().len(),
    }
}
