//! The yardsticks' validation runs on every seed's streams — the one-step oracle (oracle.rs) and
//! the optimal policy (optimal.rs) — and their figures beside a learned curve.

use super::optimal::Optimal;
use super::oracle;
use super::pool;
use super::protocol::Protocol;
use super::stats::{RunStats, mean_std};
use super::world::{Square, World};
use crate::config::input::Input;
use crate::sim::ResponseModel;

/// One seed's validation runs of a yardstick.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedRuns {
    /// The seed whose validation streams ran.
    pub seed: u64,
    /// Manipulations per run (capped runs at the cap).
    pub runs: Vec<usize>,
}

/// A yardstick's figures in summary.json.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Figures {
    /// Its runs over every seed.
    pub stats: RunStats,
    /// Seeds it ran on.
    pub seeds: usize,
    /// Standard deviation of its per-seed means (0 for one seed).
    pub std_seeds: f64,
    /// Learned mean / its mean at the first-phase point.
    pub ratio_first: f64,
    /// Learned mean / its mean at the last point.
    pub ratio_last: f64,
}

/// The statistics over every seed's runs and the spread of the seed means.
pub fn stats(runs: &[SeedRuns], cap: usize) -> (RunStats, f64) {
    let all: Vec<usize> = runs.iter().flat_map(|s| s.runs.iter().copied()).collect();
    let means: Vec<f64> = runs.iter().map(|s| RunStats::of(&s.runs, cap).mean).collect();
    (RunStats::of(&all, cap), mean_std(&means).1)
}

/// The figures of `runs` against the learned means at the first-phase and last points.
pub fn figures(runs: &[SeedRuns], cap: usize, first: f64, last: f64) -> Figures {
    let (s, std_seeds) = stats(runs, cap);
    Figures {
        stats: s,
        seeds: runs.len(),
        std_seeds,
        ratio_first: first / s.mean,
        ratio_last: last / s.mean,
    }
}

/// The one-step oracle on every seed's streams.
pub fn oracle_runs(input: &Input, model: &ResponseModel, p: &Protocol, seeds: &[u64], threads: usize) -> Vec<SeedRuns> {
    let world = World::new(input, model);
    let square = Square::new(p.side_nm, input.raw.goal.radius_nm);
    pool::map_seeds(seeds, threads, |seed| SeedRuns {
        seed,
        runs: oracle::validate(&world, &square, p, seed),
    })
}

/// The optimal policy solved once and run on every seed's streams; none in lateral mode.
pub fn optimal_runs(input: &Input, model: &ResponseModel, p: &Protocol, seeds: &[u64], threads: usize) -> Option<(Optimal, Vec<SeedRuns>)> {
    let world = World::new(input, model);
    let square = Square::new(p.side_nm, input.raw.goal.radius_nm);
    let opt = Optimal::solve(&world, p.side_nm, square.radius_nm, threads)?;
    let runs = pool::map_seeds(seeds, threads, |seed| SeedRuns {
        seed,
        runs: opt.validate(&world, &square, p, seed),
    });
    Some((opt, runs))
}
