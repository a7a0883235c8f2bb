//! Non-stationarity (issue 16): the response model changes mid-run (the fixed points move, as a
//! tip change would do) and each agent goes on learning. Figures for docs/agents.md (about 20 s
//! in release): `cargo test --release --test agent_drift -- --nocapture` prints them.
//!
//! Each seed trains `BEFORE` manipulations on the default model, then `AFTER` on the moved one,
//! validating (10 greedy squares, frozen agent, the bench's streams) every `EVERY` manipulations
//! after the change; a fresh agent trained on the moved model alone is the reference.

use mamstm::bench::protocol::{Protocol, validate};
use mamstm::bench::world::{Square, World, goal_vec};
use mamstm::config::agent_kind::AgentKind;
use mamstm::config::input::{Input, Mode};
use mamstm::learn::Agent;
use mamstm::sim::ResponseModel;
use mamstm::sim::rng::{Purpose, stream};
use rand_chacha::ChaCha8Rng;

const BEFORE: usize = 6000;
const AFTER: usize = 6000;
const EVERY: usize = 1000;
const SEEDS: u64 = 5;

/// One agent going round the square on a world.
struct Trainee {
    agent: Agent,
    pose: mamstm::geom::Pose,
    goal: usize,
    rng: ChaCha8Rng,
}

impl Trainee {
    fn new(input: &Input, seed: u64) -> Self {
        Self {
            agent: Agent::new(input, Mode::Vertical, seed),
            pose: Square::new(10.0, 0.3).start_pose(),
            goal: 0,
            rng: stream(seed, Purpose::Simulator),
        }
    }

    fn train(&mut self, world: &World, square: &Square, n: usize) {
        for _ in 0..n {
            let g = goal_vec(&self.pose, square.goals[self.goal]);
            let s = self.agent.state_of(g.0, g.1);
            let a = self.agent.choose_at(s, g, &[]).unwrap().action;
            let after = world.manipulate(self.pose, a, square.goals[self.goal], &mut self.rng);
            self.agent.learn(&World::transition(&self.pose, &after, s, a, g)).unwrap();
            self.pose = after;
            if square.reached(&self.pose, square.goals[self.goal]) {
                self.goal = (self.goal + 1) % square.goals.len();
            }
        }
    }
}

fn input_with(agent: AgentKind, file: &str) -> Input {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
    let mut input = Input::load(&path).unwrap();
    input.raw.agent = agent;
    input
}

fn mean(v: &[usize]) -> f64 {
    v.iter().sum::<usize>() as f64 / v.len() as f64
}

#[test]
fn agents_recover_when_the_fixed_points_move() {
    let p = Protocol::default();
    let square = Square::new(p.side_nm, 0.3);
    for kind in AgentKind::ALL {
        let a = input_with(kind, "input.json");
        let b = input_with(kind, "docs/environments/fixed-points-moved.json");
        let [ma, mb] = [&a, &b].map(|i| ResponseModel::new(i.raw.simulation.clone(), i.raw.moiety.isotropic));
        let world = |m| World::new(&a, m);
        let (wa, wb) = (world(&ma), world(&mb));
        let points = AFTER / EVERY + 1;
        let (mut shifted, mut fresh, mut before) = (vec![0.0; points], vec![0.0; points], 0.0);
        for seed in 1..=SEEDS {
            let mut t = Trainee::new(&a, seed);
            t.train(&wa, &square, BEFORE);
            before += mean(&validate(&t.agent, &wa, &square, &p, seed)) / SEEDS as f64;
            let mut f = Trainee::new(&b, seed);
            for k in 0..points {
                shifted[k] += mean(&validate(&t.agent, &wb, &square, &p, seed)) / SEEDS as f64;
                fresh[k] += mean(&validate(&f.agent, &wb, &square, &p, seed)) / SEEDS as f64;
                t.train(&wb, &square, EVERY);
                f.train(&wb, &square, EVERY);
            }
        }
        println!("{kind}: M on the old model after {BEFORE} manipulations: {before:.1}");
        println!("{kind}: manipulations after the change | M (agent that learnt the old model) | M (fresh agent)");
        for k in 0..points {
            println!("{kind}: {:>6} | {:>7.1} | {:>7.1}", k * EVERY, shifted[k], fresh[k]);
        }
        // What the figures stand on (docs/agents.md, measured: paper 142.6 → 155.5 → 145.0,
        // model 48.6 → 74.0 → 46.9): the change costs the agent that learnt the old model, and it
        // goes on learning on the new one. Either failing makes the table meaningless.
        assert!(
            shifted[0] > before,
            "{kind}: the moved fixed points cost nothing ({before:.1} → {:.1})",
            shifted[0]
        );
        assert!(
            shifted[points - 1] < shifted[0],
            "{kind}: no recovery after {AFTER} manipulations ({:.1} → {:.1})",
            shifted[0],
            shifted[points - 1]
        );
    }
}
