//! The learning-curve bench through the library: learning helps, validation leaves training
//! alone, the oracle is a real yardstick, and the statistics are what curve.csv claims.

use mamstm::bench::protocol::{Protocol, run_seed};
use mamstm::bench::{Config, bench};
use mamstm::config::input::{Input, InputFile, MaskFile};
use mamstm::sim::ResponseModel;
use std::path::Path;

/// 26 × 36 states, 4 pairs × 121 positions: a Q-table of 1.8 MB.
fn small() -> Input {
    let mut f = InputFile::default();
    f.state_space.phi_step_deg = 10.0;
    f.mask = MaskFile::Pairs(vec![[-800.0, 0.5], [-600.0, 0.3], [600.0, 0.3], [800.0, 0.5]]);
    f.validate(Path::new(".")).unwrap()
}

fn protocol() -> Protocol {
    Protocol {
        side_nm: 4.0,
        every: 100,
        max_actions: 400,
        runs: 6,
        cap: 400,
        imaging: None,
    }
}

fn config(seeds: Vec<u64>, oracle: bool) -> Config {
    Config {
        protocol: protocol(),
        seeds,
        threads: 2,
        oracle,
        optimal: oracle,
        quiet: true,
    }
}

fn mean(v: &[usize]) -> f64 {
    v.iter().sum::<usize>() as f64 / v.len() as f64
}

#[test]
fn learned_agent_beats_untrained_and_oracle_beats_both() {
    let input = small();
    let report = bench(&input, &config(vec![3], true)).unwrap();
    let pts = &report.curves[0].points;
    let (m0, m_last) = (mean(&pts[0].runs), mean(&pts[pts.len() - 1].runs));
    assert!(m_last < 0.5 * m0, "learned {m_last} vs untrained {m0}");
    for (name, y) in [("oracle", &report.oracle), ("optimal", &report.optimal)] {
        let y = y.as_ref().unwrap();
        assert_eq!(y.iter().map(|s| s.seed).collect::<Vec<_>>(), [3], "{name} on every seed");
        let m = mean(&y[0].runs);
        assert!(m < m_last, "{name} {m} vs learned {m_last}");
        // A yardstick never needs the cap on this small square.
        assert!(y[0].runs.iter().all(|&m| m < 400), "{name}");
    }
}

#[test]
fn points_follow_the_protocol_and_training_is_counted() {
    let input = small();
    let model = ResponseModel::new(input.raw.simulation.clone(), false);
    let c = run_seed(&input, &model, &protocol(), 5, &|| {});
    let at: Vec<usize> = c.points.iter().map(|p| p.new_actions).collect();
    assert_eq!(at, vec![0, 100, 200, 300, 400]);
    assert!(c.points.iter().all(|p| p.runs.len() == 6));
    let mut runs = c.points.iter().flat_map(|p| &p.runs);
    assert!(runs.all(|&m| (1..=400).contains(&m)));
    // 400 distinct actions need at least 400 manipulations.
    assert!(c.train_manipulations >= 400);
    assert!(c.learn_s > 0.0 && c.learn_s <= c.train_s);
}

#[test]
fn seeds_in_parallel_equal_seeds_alone() {
    let input = small();
    let together = bench(&input, &config(vec![11, 12, 13], false)).unwrap();
    let alone = bench(&input, &config(vec![12], false)).unwrap();
    assert_eq!(together.curves[1].points, alone.curves[0].points);
    assert_ne!(together.curves[0].points, together.curves[1].points);
    let rows = together.rows();
    assert_eq!(rows[0].seeds, 3);
    assert_eq!(rows[0].all.runs, 18);
    let last = rows.last().unwrap();
    let all: Vec<usize> = together.curves.iter().flat_map(|c| c.points.last().unwrap().runs.clone()).collect();
    assert!((last.all.mean - mean(&all)).abs() < 1e-9);
    assert_eq!(last.all.max, *all.iter().max().unwrap());
    assert!(last.std_seeds > 0.0);
}

#[test]
fn summary_uses_our_definitions() {
    let input = small();
    let r = bench(&input, &config(vec![4], false)).unwrap();
    let s = r.summary();
    let (m0, mf, ml) = (s.m0.mean, s.m_first.mean, s.m_last.mean);
    assert_eq!((s.m0.new_actions, s.m_first.new_actions, s.m_last.new_actions), (0, 400, 400));
    assert!((s.improvement_first - (m0 - mf) / m0).abs() < 1e-12);
    assert!((s.improvement_second - (mf - ml) / m0).abs() < 1e-12);
    assert!(s.oracle.is_none());
    assert!(s.us_per_update > 0.0 && s.manipulations_per_s > 0.0);
}
