//! Why the paper's agent plateaus (figures for docs/bench.md; `#[ignore]`: run with
//! `cargo test --release --test bench_plateau -- --ignored --nocapture`).
//!
//! In vertical mode one manipulation with action a updates Q(s, a) in every state, so after n_a
//! tries Q(s, a) ≈ α Σ targets ≈ n_a · α · (mean target) while n_a · α ≪ 1. The greedy choice then
//! ranks actions by how often they were tried as much as by how good they are. This measures it:
//! the rank correlation of Q(s, ·) with the try counts and with the true quality of the actions
//! (the expected distance after the action, from the response model), at the start state of the
//! square, for α = 0.001 (the paper's) and α = 1.

use mamstm::bench::world::{Square, World, goal_vec};
use mamstm::config::input::{Input, Mode};
use mamstm::learn::Agent;
use mamstm::sim::ResponseModel;
use mamstm::sim::rng::{Purpose, stream};

/// Spearman rank correlation (ties in rank order of appearance; enough for a figure).
fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let rank = |v: &[f64]| {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
        let mut r = vec![0.0; v.len()];
        for (k, &i) in idx.iter().enumerate() {
            r[i] = k as f64;
        }
        r
    };
    let (ra, rb) = (rank(a), rank(b));
    let n = a.len() as f64;
    let m = (n - 1.0) / 2.0;
    let cov: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - m) * (y - m)).sum();
    let var: f64 = ra.iter().map(|x| (x - m) * (x - m)).sum();
    cov / var
}

/// What one diagnosis measured at the start state.
struct Diagnosis {
    corr_tries: f64,
    greedy_tries: u32,
    greedy_ed: f64,
    best_tries: u32,
    best_ed: f64,
}

fn diagnose(alpha: f64, seed: u64) -> Diagnosis {
    let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/input.json"));
    let mut file = Input::load(path).unwrap().raw;
    file.q_learning.alpha = alpha;
    let input = file.validate(std::path::Path::new(".")).unwrap();
    let model = ResponseModel::new(input.raw.simulation.clone(), input.raw.moiety.isotropic);
    let world = World::new(&input, &model);
    let square = Square::new(10.0, input.raw.goal.radius_nm);
    let mut agent = Agent::new(&input, Mode::Vertical, seed);
    let mut rng = stream(seed, Purpose::Simulator);
    let (mut pose, mut goal) = (square.start_pose(), 0);
    let mut tries = vec![0u32; input.actions.len()];
    while agent.distinct_actions() < 4000 {
        let g = goal_vec(&pose, square.goals[goal]);
        let s = agent.state_of(g.0, g.1);
        let a = agent.choose(s).action;
        let after = world.manipulate(pose, a, square.goals[goal], &mut rng);
        agent.learn(&World::transition(&pose, &after, s, a, g)).unwrap();
        tries[a] += 1;
        pose = after;
        if square.reached(&pose, square.goals[goal]) {
            goal = (goal + 1) % 4;
        }
    }
    // The start state: the first goal 10 nm straight ahead.
    let g = (10.0, 0.0);
    let s = agent.state_of(g.0, g.1);
    let expected = |a: usize| {
        let act = input.actions.action(a);
        let p = model.p_move(act.x_nm, act.y_nm);
        let mu = model.mean_shift(act.v_mv, act.z_nm, act.x_nm, act.y_nm);
        (1.0 - p) * 10.0 + p * (g.0 - mu.0).hypot(g.1 - mu.1)
    };
    let tried: Vec<usize> = (0..tries.len()).filter(|&a| tries[a] > 0).collect();
    let q: Vec<f64> = tried.iter().map(|&a| agent.q.get(s, a) as f64).collect();
    let n: Vec<f64> = tried.iter().map(|&a| tries[a] as f64).collect();
    let quality: Vec<f64> = tried.iter().map(|&a| -expected(a)).collect();
    let greedy = (0..tries.len()).max_by(|&a, &b| agent.q.get(s, a).total_cmp(&agent.q.get(s, b))).unwrap();
    let best = *tried.iter().min_by(|&&a, &&b| expected(a).total_cmp(&expected(b))).unwrap();
    let mean_n = n.iter().sum::<f64>() / n.len() as f64;
    eprintln!(
        "alpha {alpha}, seed {seed}: {} manipulations, {} actions tried (mean {mean_n:.1} tries); at d = 10 nm ahead: \
         rank corr(Q, tries) = {:.2}, rank corr(Q, quality) = {:.2}; greedy action: {} tries, E d' = {:.2} nm; \
         best tried action: {} tries, E d' = {:.2} nm",
        n.iter().sum::<f64>(),
        tried.len(),
        spearman(&q, &n),
        spearman(&q, &quality),
        tries[greedy],
        expected(greedy),
        tries[best],
        expected(best)
    );
    assert!(tried.len() >= 4000);
    Diagnosis {
        corr_tries: spearman(&q, &n),
        greedy_tries: tries[greedy],
        greedy_ed: expected(greedy),
        best_tries: tries[best],
        best_ed: expected(best),
    }
}

#[test]
#[ignore = "a measurement for docs/bench.md (about 10 s per line)"]
fn why_the_paper_agent_plateaus() {
    for seed in [1, 2] {
        // docs/bench.md's claim: with the paper's α, Q ranks by tries; the greedy action is
        // tried thousands of times although a better one was tried and left.
        let paper = diagnose(0.001, seed);
        assert!(paper.corr_tries > 0.3, "seed {seed}: rank corr(Q, tries) {:.2}", paper.corr_tries);
        assert!(
            paper.greedy_tries > 100 * paper.best_tries.max(1) && paper.greedy_ed > paper.best_ed + 0.2,
            "seed {seed}: greedy {} tries, E d' {:.2} nm; best tried {} tries, E d' {:.2} nm",
            paper.greedy_tries,
            paper.greedy_ed,
            paper.best_tries,
            paper.best_ed
        );
        // With α = 1 the values forget the count.
        let one = diagnose(1.0, seed);
        assert!(one.corr_tries < 0.2, "seed {seed}, α = 1: rank corr(Q, tries) {:.2}", one.corr_tries);
    }
}
