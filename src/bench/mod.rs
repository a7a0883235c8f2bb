//! Benchmarks: the learning curve of the paper's Fig 12 with the instrument time of its squares,
//! and the micro-benchmark of one update.

pub mod agent_curve;
pub mod compare;
pub mod imaging;
pub mod micro;
pub mod optimal;
pub mod oracle;
pub mod output;
pub mod pool;
pub mod progress;
pub mod protocol;
pub mod report;
pub mod stats;
pub mod svg;
pub mod svg_compare;
pub mod svg_tip;
pub mod tip_change;
pub mod tip_output;
pub mod world;
pub mod yardstick;

use crate::config::input::Input;
use crate::sim::ResponseModel;
use protocol::Protocol;
use report::Report;
use std::time::Instant;

/// What a learning-curve bench runs.
#[derive(Debug, Clone)]
pub struct Config {
    /// The protocol of each seed.
    pub protocol: Protocol,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// Threads for the seeds.
    pub threads: usize,
    /// Whether the one-step oracle runs (on every seed's validation streams).
    pub oracle: bool,
    /// Whether the optimal policy is solved and runs (on every seed's validation streams).
    pub optimal: bool,
    /// No progress bar.
    pub quiet: bool,
}

/// Most validation runs per point.
const MAX_RUNS: usize = 1000;
/// Most manipulations of one validation run (100 × the paper's cap).
const MAX_CAP: usize = 100_000;
/// Largest validation interval, new distinct actions (beyond any action space's size).
const MAX_EVERY: usize = 1_000_000;

/// Checks that the protocol can finish on this input.
pub fn check(input: &Input, p: &Protocol) -> anyhow::Result<()> {
    // Upper bounds too: --runs 4294967295 aborted allocating 32 GiB, --cap 2^64-1 ran on for ever.
    let bounded = |flag: &str, v: usize, most: usize| {
        anyhow::ensure!((1..=most).contains(&v), "{flag} {v}: allowed: 1 … {most}");
        Ok(())
    };
    bounded("--every", p.every, MAX_EVERY)?;
    bounded("--runs", p.runs, MAX_RUNS)?;
    bounded("--cap", p.cap, MAX_CAP)?;
    anyhow::ensure!(
        p.side_nm.is_finite() && (0.5..=100.0).contains(&p.side_nm),
        "--side {}: allowed: 0.5 … 100 nm",
        crate::util::short_num(p.side_nm)
    );
    let most = input.actions_for(input.raw.mode).len();
    anyhow::ensure!(
        (1..=most).contains(&p.max_actions),
        "--max-actions {}: allowed: 1 … {most} (|A| in {} mode)",
        p.max_actions,
        input.raw.mode.name()
    );
    Ok(())
}

/// Runs the learning-curve bench (vertical mode, as in the paper).
pub fn bench(input: &Input, cfg: &Config) -> anyhow::Result<Report> {
    check(input, &cfg.protocol)?;
    anyhow::ensure!(!cfg.seeds.is_empty(), "at least one seed");
    let model = ResponseModel::new(input.raw.simulation.clone(), input.raw.moiety.isotropic);
    let p = &cfg.protocol;
    let units = cfg.seeds.len() * p.points().len() + cfg.oracle as usize + cfg.optimal as usize;
    let bar = progress::Progress::new(units, cfg.quiet);
    let t0 = Instant::now();
    let curves = pool::run_seeds(input, &model, p, &cfg.seeds, cfg.threads, &|| bar.tick());
    let oracle = cfg.oracle.then(|| {
        let runs = yardstick::oracle_runs(input, &model, p, &cfg.seeds, cfg.threads);
        bar.tick();
        runs
    });
    let optimal = cfg.optimal.then(|| {
        let solved = yardstick::optimal_runs(input, &model, p, &cfg.seeds, cfg.threads);
        bar.tick();
        solved
    });
    let optimal = optimal.flatten();
    let wall_s = t0.elapsed().as_secs_f64();
    bar.finish(&format!(
        "bench: {} seed(s) × {} points in {wall_s:.2} s",
        cfg.seeds.len(),
        p.points().len()
    ));
    Ok(Report {
        protocol: p.clone(),
        curves,
        oracle,
        optimal_expected: optimal.as_ref().map(|(o, _)| o.expected_square(p.side_nm)),
        optimal: optimal.map(|(_, runs)| runs),
        wall_s,
        threads: cfg.threads.min(cfg.seeds.len()),
    })
}
