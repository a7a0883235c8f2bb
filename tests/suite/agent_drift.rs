//! Non-stationarity (issue 16): the response model changes mid-run (the fixed points move, as a
//! tip change would do) and each agent goes on learning. The quick test checks the claim on two
//! seeds; docs/agents.md's table is the ignored `the_drift_table` (about 35 s in release:
//! `cargo test --release --test suite -- --ignored --nocapture agent_drift::`).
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

/// M per square on the moved model: before the change (old model), then every `every` of `after`
/// manipulations for the agent that learnt the old model and (with `fresh`) a fresh one.
struct Drift {
    before: f64,
    shifted: Vec<f64>,
    fresh: Vec<f64>,
}

fn drift(kind: AgentKind, seeds: u64, before_n: usize, after: usize, every: usize, with_fresh: bool) -> Drift {
    let p = Protocol::default();
    let square = Square::new(p.side_nm, 0.3);
    let a = input_with(kind, "input.json");
    let b = input_with(kind, "docs/environments/fixed-points-moved.json");
    let [ma, mb] = [&a, &b].map(|i| ResponseModel::new(i.raw.simulation.clone(), i.raw.moiety.isotropic));
    let (wa, wb) = (World::new(&a, &ma), World::new(&a, &mb));
    let points = after / every + 1;
    let mut d = Drift {
        before: 0.0,
        shifted: vec![0.0; points],
        fresh: vec![0.0; points],
    };
    for seed in 1..=seeds {
        let mut t = Trainee::new(&a, seed);
        t.train(&wa, &square, before_n);
        d.before += mean(&validate(&t.agent, &wa, &square, &p, seed)) / seeds as f64;
        let mut f = Trainee::new(&b, seed);
        for k in 0..points {
            d.shifted[k] += mean(&validate(&t.agent, &wb, &square, &p, seed)) / seeds as f64;
            if with_fresh {
                d.fresh[k] += mean(&validate(&f.agent, &wb, &square, &p, seed)) / seeds as f64;
            }
            if k + 1 < points {
                t.train(&wb, &square, every);
                if with_fresh {
                    f.train(&wb, &square, every);
                }
            }
        }
    }
    d
}

/// What the figures stand on: the change costs the agent that learnt the old model, and it goes
/// on learning on the new one. Either failing makes the table in docs/agents.md meaningless.
fn assert_cost_and_recovery(kind: AgentKind, d: &Drift, after: usize) {
    let last = d.shifted.len() - 1;
    assert!(
        d.shifted[0] > d.before,
        "{kind}: the moved fixed points cost nothing ({:.1} → {:.1})",
        d.before,
        d.shifted[0]
    );
    assert!(
        d.shifted[last] < d.shifted[0],
        "{kind}: no recovery after {after} manipulations ({:.1} → {:.1})",
        d.shifted[0],
        d.shifted[last]
    );
}

/// The claim on two seeds and 3000 manipulations after the change, without the fresh agents (a
/// fifth of the table's cost; the table itself is the ignored test below).
#[test]
fn agents_recover_when_the_fixed_points_move() {
    for kind in AgentKind::ALL {
        let d = drift(kind, 2, BEFORE, 3000, 3000, false);
        println!("{kind}: before {:.1}, after the change {:?}", d.before, d.shifted);
        assert_cost_and_recovery(kind, &d, 3000);
    }
}

/// docs/agents.md's table (5 seeds, 6000 + 6000 manipulations, fresh agents beside): about 35 s.
#[test]
#[ignore = "prints docs/agents.md's drift table; run with --ignored --nocapture"]
fn the_drift_table() {
    for kind in AgentKind::ALL {
        let d = drift(kind, SEEDS, BEFORE, AFTER, EVERY, true);
        println!("{kind}: M on the old model after {BEFORE} manipulations: {:.1}", d.before);
        println!("{kind}: manipulations after the change | M (agent that learnt the old model) | M (fresh agent)");
        for k in 0..d.shifted.len() {
            println!("{kind}: {:>6} | {:>7.1} | {:>7.1}", k * EVERY, d.shifted[k], d.fresh[k]);
        }
        // Measured: paper 142.6 → 155.5 → 145.0, model 48.6 → 74.0 → 46.9.
        assert_cost_and_recovery(kind, &d, AFTER);
    }
}

/// Alarms of the model agent: training `before` on the default world, then `after` on the world
/// of docs/environments/tip-change.json's change; (alarms before, first alarm after the change).
fn alarms(seed: u64, before: usize, after: usize) -> (usize, Option<usize>) {
    let p = Protocol::default();
    let square = Square::new(p.side_nm, 0.3);
    let input = input_with(AgentKind::Model, "docs/environments/tip-change.json");
    let base = ResponseModel::new(input.raw.simulation.clone(), input.raw.moiety.isotropic);
    let changed = base.after(u64::MAX);
    assert_ne!(changed.file.fixed_points_nm, base.file.fixed_points_nm, "the environment changes the tip");
    let (old, new) = (World::new(&input, &base), World::new(&input, &changed));
    let mut t = Trainee::new(&input, seed);
    t.train(&old, &square, before);
    let false_alarms = t.agent.alarms().len();
    let mut first = None;
    for k in 1..=after {
        t.train(&new, &square, 1);
        if first.is_none() && t.agent.alarms().len() > false_alarms {
            first = Some(k);
        }
    }
    (false_alarms, first)
}

/// Issue 24 §2: the model agent notices the tip change from its own effects, within 300
/// manipulations on every seed, and raises no alarm in 6000 manipulations of a world that does
/// not change (measured on 10 seeds: alarms 11 … 154 manipulations after the change, none in
/// 60 000 before).
#[test]
fn the_model_agent_notices_a_tip_change_and_not_a_steady_tip() {
    for seed in 1..=3 {
        let (false_alarms, first) = alarms(seed, BEFORE, 300);
        assert_eq!(false_alarms, 0, "seed {seed}: alarms on a tip that did not change");
        assert!(first.is_some(), "seed {seed}: the change went unnoticed for 300 manipulations");
        println!("seed {seed}: noticed {} manipulations after the change", first.unwrap_or(0));
    }
}

/// Issue 24's recovery target, as the issue states it: `bench --protocol tip-change --agent
/// model --seeds 10` on docs/environments/tip-change.json recovers (learned / oracle back within
/// 10 % of its level before the change) within 300 manipulations. Followed to 300 only (about
/// 30 s in release on 2 cores). Measured 2026-12-25: 250 (M 55.1 at 250 against a bound of
/// 56.2), per seed 150 … 350; 200 on seeds 11–20 (docs/agents.md, "Tip changes").
#[test]
fn the_recovery_target() {
    let dir = tempfile::tempdir().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(root)
        .args(["bench", "--protocol", "tip-change", "--input", "docs/environments/tip-change.json"])
        .args(["--agent", "model", "--seeds", "10", "--no-optimal", "--horizon", "300", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.path().join("summary.json")).unwrap()).unwrap();
    let t = &summary["tip_change"];
    println!("before {}, after {}, recovered after {}", t["before"], t["after"], t["recovered_after"]);
    let n = t["recovered_after"].as_u64();
    assert!(n.is_some_and(|n| n <= 300), "recovered after {n:?} manipulations (target ≤ 300)");
}
