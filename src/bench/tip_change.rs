//! `bench --protocol tip-change` (issue 24): train on the world before input.json's first
//! `simulation.tip_changes` entry until it is due, change the tip, and validate every [`EVERY`]
//! manipulations in the changed world. The figure is how soon learned / oracle is back to where
//! it was before the change.

use super::oracle;
use super::pool;
use super::protocol::{Protocol, Trainer, validate};
use super::stats::{RunStats, mean_std};
use super::world::{Square, World};
use super::yardstick::{self, SeedRuns};
use crate::config::input::Input;
use crate::learn::Agent;
use crate::sim::ResponseModel;
use serde::Serialize;

/// Validate every this many manipulations after the change.
pub const EVERY: usize = 50;
/// Manipulations after the change the protocol runs by default.
pub const HORIZON: usize = 1500;
/// Recovered: learned / oracle within this factor of its level before the change.
pub const RECOVERED: f64 = 1.1;

/// One seed's run through the change.
#[derive(Debug, Clone)]
pub struct TipSeed {
    /// The seed.
    pub seed: u64,
    /// Validation runs just before the change, in the old world.
    pub before: Vec<usize>,
    /// The oracle's runs in the old world, on this seed's streams.
    pub oracle_before: Vec<usize>,
    /// The oracle's runs in the new world.
    pub oracle_after: Vec<usize>,
    /// (manipulations since the change, validation runs) every [`EVERY`].
    pub after: Vec<(usize, Vec<usize>)>,
    /// The agent's alarms as manipulations of the run (training manipulations).
    pub alarms: Vec<u64>,
}

/// The manipulations before the first change.
pub fn change_after(model: &ResponseModel) -> anyhow::Result<u64> {
    model.file.tip_changes.first().map(|c| c.after).ok_or_else(|| {
        anyhow::anyhow!("simulation.tip_changes: empty: --protocol tip-change needs at least one change (docs/environments/tip-change.json has one)")
    })
}

/// Runs one seed: train to the change, then validate every `every` manipulations to `horizon`.
pub fn run_seed(input: &Input, model: &ResponseModel, p: &Protocol, horizon: usize, seed: u64) -> TipSeed {
    let n_before = model.file.tip_changes.first().map_or(0, |c| c.after) as usize;
    let changed = model.after(n_before as u64);
    let (old, new) = (World::new(input, model), World::new(input, &changed));
    let square = Square::new(p.side_nm, input.raw.goal.radius_nm);
    let mut tr = Trainer::new(Agent::new(input, old.mode, seed), &square, seed);
    if tr.agent.kind() == crate::config::agent_kind::AgentKind::Paper {
        tr.agent.q.prefault();
    }
    while tr.manipulations < n_before {
        tr.step(&old, &square);
    }
    let before = validate(&tr.agent, &old, &square, p, seed);
    let mut after = Vec::new();
    for k in 0..=horizon / EVERY {
        after.push((k * EVERY, validate(&tr.agent, &new, &square, p, seed)));
        if k < horizon / EVERY {
            for _ in 0..EVERY {
                tr.step(&new, &square);
            }
        }
    }
    // An alarm's `at` counts the agent's effects: here, this run's training manipulations.
    TipSeed {
        seed,
        before,
        oracle_before: oracle::validate(&old, &square, p, seed),
        oracle_after: oracle::validate(&new, &square, p, seed),
        after,
        alarms: tr.agent.alarms().iter().map(|a| a.at).collect(),
    }
}

/// summary.json's `tip_change`: means over every run of every seed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TipFigures {
    /// M just before the change, old world.
    pub before: f64,
    /// The oracle's M in the old world.
    pub oracle_before: f64,
    /// The oracle's M in the new world.
    pub oracle_after: f64,
    /// [manipulations since the change, M] every [`EVERY`].
    pub after: Vec<(usize, f64)>,
    /// The first point where learned / oracle is within 10 % of its level before the change
    /// (None: not within the horizon).
    pub recovered_after: Option<usize>,
    /// The same against the optimal policy of each world (None: not solved, lateral mode or
    /// `--no-optimal`).
    pub optimal: Option<OptimalFigures>,
}

/// The tip-change figures against the optimal policy (value iteration, optimal.rs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OptimalFigures {
    /// Its M in the old world, over every seed's streams.
    pub before: f64,
    /// Its M in the new world.
    pub after: f64,
    /// The first point where learned / optimal is within 10 % of its level before the change.
    pub recovered_after: Option<usize>,
}

/// The optimal policy's runs in both worlds, on every seed's streams (seed order).
#[derive(Debug, Clone, PartialEq)]
pub struct OptimalRuns {
    /// In the world before the change.
    pub before: Vec<SeedRuns>,
    /// In the world after it.
    pub after: Vec<SeedRuns>,
}

/// Solves both worlds and runs their optimal policies on every seed's streams (they do not
/// depend on the agent: one solve serves every agent); None in lateral mode.
pub fn optimal_runs(input: &Input, p: &Protocol, seeds: &[u64], threads: usize) -> anyhow::Result<Option<OptimalRuns>> {
    let model = ResponseModel::new(input.raw.simulation.clone(), input.raw.moiety.isotropic);
    let changed = model.after(change_after(&model)?);
    let runs = |m: &ResponseModel| yardstick::optimal_runs(input, m, p, seeds, threads).map(|(_, r)| r);
    Ok(runs(&model).zip(runs(&changed)).map(|(before, after)| OptimalRuns { before, after }))
}

/// summary.json's `detection`: the agent's alarms.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Detection {
    /// Alarms before the change, all seeds (false alarms).
    pub false_alarms: usize,
    /// Training manipulations before the change, all seeds.
    pub manipulations_before: usize,
    /// Per seed: manipulations after the change of its first alarm after it (None: none).
    pub detected_after: Vec<Option<u64>>,
}

/// summary.json of the tip-change protocol.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TipSummary {
    /// "tip-change".
    pub protocol: &'static str,
    /// The agent.
    pub agent: &'static str,
    /// Seeds run.
    pub seeds: usize,
    /// Validation runs per point and seed.
    pub runs_per_point: usize,
    /// Manipulation cap of a validation run.
    pub cap: usize,
    /// Training manipulations before the change.
    pub change_after: u64,
    /// The figures.
    pub tip_change: TipFigures,
    /// Per seed (seed order): the manipulations after the change at which that seed's
    /// learned / oracle is back within 10 % (None: not within the horizon).
    pub recovered_after_per_seed: Vec<Option<usize>>,
    /// Spread over seeds of M at each point (s.d. of the seed means).
    pub std_seeds: Vec<f64>,
    /// The alarms.
    pub detection: Detection,
}

/// Mean of all runs of all seeds from `pick`.
fn mean_runs<'a>(seeds: &'a [TipSeed], cap: usize, pick: impl Fn(&'a TipSeed) -> &'a [usize]) -> f64 {
    let all: Vec<usize> = seeds.iter().flat_map(|s| pick(s).iter().copied()).collect();
    RunStats::of(&all, cap).mean
}

/// The first point of `after` within [`RECOVERED`] of the ratio before.
fn recovered(after: &[(usize, f64)], before: f64, oracle_before: f64, oracle_after: f64) -> Option<usize> {
    let level = before / oracle_before;
    after.iter().find(|(_, m)| m / oracle_after <= RECOVERED * level).map(|(n, _)| *n)
}

/// The summary of a finished tip-change bench.
pub fn summarise(agent: &'static str, seeds: &[TipSeed], p: &Protocol, change_after: u64, optimal: Option<&OptimalRuns>) -> TipSummary {
    let cap = p.cap;
    let points = seeds.first().map_or(0, |s| s.after.len());
    let (before, ob, oa) = (
        mean_runs(seeds, cap, |s| &s.before),
        mean_runs(seeds, cap, |s| &s.oracle_before),
        mean_runs(seeds, cap, |s| &s.oracle_after),
    );
    let after: Vec<(usize, f64)> = (0..points)
        .map(|k| (seeds[0].after[k].0, mean_runs(seeds, cap, |s| &s.after[k].1)))
        .collect();
    let std_seeds = (0..points)
        .map(|k| mean_std(&seeds.iter().map(|s| RunStats::of(&s.after[k].1, cap).mean).collect::<Vec<_>>()).1)
        .collect();
    let per_seed = seeds
        .iter()
        .map(|s| {
            let m = |r: &[usize]| RunStats::of(r, cap).mean;
            let curve: Vec<(usize, f64)> = s.after.iter().map(|(n, r)| (*n, m(r))).collect();
            recovered(&curve, m(&s.before), m(&s.oracle_before), m(&s.oracle_after))
        })
        .collect();
    let detection = Detection {
        false_alarms: seeds.iter().map(|s| s.alarms.iter().filter(|&&a| a <= change_after).count()).sum(),
        manipulations_before: seeds.len() * change_after as usize,
        detected_after: seeds
            .iter()
            .map(|s| s.alarms.iter().find(|&&a| a > change_after).map(|a| a - change_after))
            .collect(),
    };
    let optimal = optimal.map(|o| {
        let (ob, oa) = (yardstick::stats(&o.before, cap).0.mean, yardstick::stats(&o.after, cap).0.mean);
        OptimalFigures {
            before: ob,
            after: oa,
            recovered_after: recovered(&after, before, ob, oa),
        }
    });
    TipSummary {
        protocol: "tip-change",
        agent,
        seeds: seeds.len(),
        runs_per_point: p.runs,
        cap,
        change_after,
        tip_change: TipFigures {
            recovered_after: recovered(&after, before, ob, oa),
            before,
            oracle_before: ob,
            oracle_after: oa,
            after,
            optimal,
        },
        recovered_after_per_seed: per_seed,
        std_seeds,
        detection,
    }
}

/// Checks the flags and input.json's tip change before anything runs (one line naming the flag).
pub fn check(input: &Input, p: &Protocol, horizon: usize) -> anyhow::Result<()> {
    // The paper protocol's --max-actions / --every do not apply here.
    super::check(
        input,
        &Protocol {
            max_actions: 1,
            every: 1,
            ..p.clone()
        },
    )?;
    change_after(&ResponseModel::new(input.raw.simulation.clone(), input.raw.moiety.isotropic))?;
    anyhow::ensure!(
        (EVERY..=100_000).contains(&horizon),
        "--horizon {horizon}: allowed: {EVERY} … 100000 manipulations after the change"
    );
    Ok(())
}

/// Runs the protocol on every seed (at most `threads` at once) and summarises it, against the
/// optimal policies' runs too when given.
pub fn bench(
    input: &Input,
    p: &Protocol,
    horizon: usize,
    seeds: &[u64],
    threads: usize,
    optimal: Option<&OptimalRuns>,
) -> anyhow::Result<(TipSummary, Vec<TipSeed>)> {
    check(input, p, horizon)?;
    let model = ResponseModel::new(input.raw.simulation.clone(), input.raw.moiety.isotropic);
    let change = change_after(&model)?;
    let runs = pool::map_seeds(seeds, threads, |seed| run_seed(input, &model, p, horizon, seed));
    Ok((summarise(input.raw.agent.name(), &runs, p, change, optimal), runs))
}
