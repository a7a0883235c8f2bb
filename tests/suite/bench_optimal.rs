//! The optimal yardstick (issue 24 §3): value iteration converges, its policy needs no more pulses
//! than the one-step oracle on the same streams and far fewer where greedy steps are a poor plan,
//! what its values expect is what the simulator gives, and lateral mode has none.

use mamstm::bench::optimal::{Optimal, TOLERANCE};
use mamstm::bench::oracle;
use mamstm::bench::protocol::Protocol;
use mamstm::bench::world::{Square, World};
use mamstm::config::input::{Input, InputFile, MaskFile, Mode};
use mamstm::sim::ResponseModel;
use std::path::Path;

/// The paper's world with 4 (v, z) pairs × 121 tip positions, and `noise` × its pulse noise.
fn small(noise: f64) -> Input {
    let mut f = InputFile {
        mask: MaskFile::Pairs(vec![[-800.0, 0.5], [-600.0, 0.3], [600.0, 0.3], [800.0, 0.5]]),
        ..InputFile::default()
    };
    f.simulation.sigma_noise_nm *= noise;
    f.validate(Path::new(".")).unwrap()
}

/// A square of `side` nm, `runs` validation runs, cap 1000.
fn protocol(side: f64, runs: usize) -> Protocol {
    Protocol {
        side_nm: side,
        runs,
        ..Protocol::default()
    }
}

fn mean(v: &[usize]) -> f64 {
    v.iter().sum::<usize>() as f64 / v.len() as f64
}

/// (optimal runs, oracle runs, what the values expect) on `input` for a square of `side`.
fn both(input: &Input, side: f64, runs: usize) -> (Vec<usize>, Vec<usize>, f64) {
    let model = ResponseModel::new(input.raw.simulation.clone(), input.raw.moiety.isotropic);
    let world = World::new(input, &model);
    let p = protocol(side, runs);
    let square = Square::new(side, input.raw.goal.radius_nm);
    let opt = Optimal::solve(&world, side, square.radius_nm, 2).expect("vertical mode");
    assert!(
        opt.residual <= TOLERANCE,
        "not converged: residual {} after {} sweeps",
        opt.residual,
        opt.sweeps
    );
    (
        opt.validate(&world, &square, &p, 1),
        oracle::validate(&world, &square, &p, 1),
        opt.expected_square(side),
    )
}

#[test]
fn the_optimal_policy_needs_no_more_than_the_one_step_oracle() {
    let (opt, orc, expected) = both(&small(1.0), 3.0, 300);
    let (m_opt, m_orc) = (mean(&opt), mean(&orc));
    // The oracle is near-optimal in the paper's world; the paired streams keep the noise small.
    assert!(m_opt <= m_orc * 1.01, "optimal {m_opt} against oracle {m_orc}");
    assert!(
        (expected - m_opt).abs() < 0.1 * m_opt,
        "the values expect {expected}, the simulator gives {m_opt}"
    );
}

#[test]
fn where_greedy_steps_are_a_poor_plan_the_optimal_policy_is_far_better() {
    let (opt, orc, expected) = both(&small(2.0), 3.0, 100);
    let (m_opt, m_orc) = (mean(&opt), mean(&orc));
    assert!(m_opt < 0.9 * m_orc, "twice the noise: optimal {m_opt} against oracle {m_orc}");
    assert!(
        (expected - m_opt).abs() < 0.1 * m_opt,
        "the values expect {expected}, the simulator gives {m_opt}"
    );
}

#[test]
fn lateral_mode_has_no_optimal_yardstick() {
    let mut input = Input::paper();
    input.raw.mode = Mode::Lateral;
    let model = ResponseModel::new(input.raw.simulation.clone(), false);
    assert!(Optimal::solve(&World::new(&input, &model), 3.0, 0.3, 1).is_none());
}
