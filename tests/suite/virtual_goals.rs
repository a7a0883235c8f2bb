//! The fast virtual-goal agent against the plain reference loop: same Q values.

use mamstm::config::input::{Input, InputFile, MaskFile, Mode};
use mamstm::learn::agent::Params;
use mamstm::learn::naive::NaiveLearner;
use mamstm::learn::{Agent, Transition};
use rand::{Rng, SeedableRng};
use std::path::Path;

/// A small space: 11 × 36 states, 2 pairs × 25 positions.
fn small() -> Input {
    let mut f = InputFile::default();
    f.state_space.d_max_nm = 2.0;
    f.state_space.phi_step_deg = 10.0;
    f.action_space.x_min_nm = -1.0;
    f.action_space.x_max_nm = 1.0;
    f.action_space.x_step_nm = 0.5;
    f.action_space.y_min_nm = -1.0;
    f.action_space.y_max_nm = 1.0;
    f.action_space.y_step_nm = 0.5;
    f.mask = MaskFile::Pairs(vec![[-800.0, 0.2], [600.0, 0.3]]);
    f.q_learning.alpha = 0.3; // large α so that values and maxima move a lot
    f.validate(Path::new(".")).unwrap()
}

fn compare(input: &Input, mode: Mode, updates: usize, seed: u64) {
    let mut fast = Agent::new(input, mode, seed);
    let p = fast.params();
    let params = Params { ..p };
    let mut naive = NaiveLearner::new(input.states.clone(), input.actions.clone(), params, fast.reward(), mode);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let n_a = input.actions.len();
    for k in 0..updates {
        let s = rng.random_range(0..input.states.len());
        // Mix greedy and random actions so that maxima are both raised and lowered.
        let a = if k % 3 == 0 { fast.greedy(s) } else { rng.random_range(0..n_a) };
        let (d, phi) = input.states.centre(s);
        let (d, phi) = (d + rng.random_range(-0.09..0.09f64).max(-d), phi + rng.random_range(-0.4..0.4));
        let t = Transition {
            state: s,
            action: a,
            goal_vec_nm: (d * phi.to_radians().cos(), d * phi.to_radians().sin()),
            disp_nm: (rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5)),
            rot_deg: [0.0, 60.0, -60.0][rng.random_range(0..3)],
        };
        fast.learn(&t).unwrap();
        naive.learn(&t);
    }
    let got = fast.q.to_state_major();
    assert_eq!(got.len(), naive.q.len());
    let mut nonzero = 0;
    for (i, (a, b)) in got.iter().zip(&naive.q).enumerate() {
        assert_eq!(a.to_bits(), b.to_bits(), "Q[{}][{}] fast {a} naive {b}", i / n_a, i % n_a);
        nonzero += (*a != 0.0) as usize;
    }
    assert!(nonzero > 100, "the comparison must cover many updated values ({nonzero})");
    // Row maxima must equal a brute-force scan.
    for s in 0..input.states.len() {
        let brute = (0..n_a).map(|a| fast.q.get(s, a)).fold(f32::NEG_INFINITY, f32::max);
        assert_eq!(fast.q.row_max(s), brute, "row max of state {s}");
    }
}

#[test]
fn fast_equals_naive_on_a_small_space_vertical() {
    compare(&small(), Mode::Vertical, 400, 1);
}

#[test]
fn fast_equals_naive_on_a_small_space_lateral() {
    compare(&small(), Mode::Lateral, 400, 2);
}

#[test]
fn fast_equals_naive_at_paper_size() {
    compare(&Input::paper(), Mode::Vertical, 200, 3);
}

#[test]
fn fast_equals_naive_at_paper_size_lateral() {
    compare(&Input::paper(), Mode::Lateral, 60, 4);
}
