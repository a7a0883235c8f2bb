//! `mamstm bench`: the learning-curve benchmark of the paper's Fig 12 on the simulator, or the
//! micro-benchmark of one update (`--micro`).

use crate::bench::imaging::Imager;
use crate::bench::protocol::Protocol;
use crate::bench::{Config, bench, compare, micro, output, pool, report, tip_change as tip, tip_output};
use clap::Args;
use std::path::PathBuf;

/// `mamstm bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Input and config files.
    #[command(flatten)]
    pub common: super::files::Common,
    /// Time one virtual-goal update at the configured size instead of the learning curve.
    #[arg(long)]
    pub micro: bool,
    /// Seed of the first run; further seeds follow it (seed, seed + 1, …).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seeds to run, in parallel on the available cores.
    #[arg(long, default_value_t = 1)]
    pub seeds: usize,
    /// Threads for the seeds (default and at most: the available cores); each holds one Q-table.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Stop at 1000 new distinct actions.
    #[arg(long)]
    pub quick: bool,
    /// Stop after this many new distinct actions.
    #[arg(long, default_value_t = 4000)]
    pub max_actions: usize,
    /// Validate every this many new distinct actions.
    #[arg(long, default_value_t = 100)]
    pub every: usize,
    /// Validation runs per point.
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Manipulations after which a validation run stops (and counts as this many).
    #[arg(long, default_value_t = 1000)]
    pub cap: usize,
    /// Side of the square, nm.
    #[arg(long, default_value_t = 10.0)]
    pub side: f64,
    /// Output directory.
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// Run the yardsticks (the default).
    #[arg(long, overrides_with = "no_oracle")]
    pub oracle: bool,
    /// Skip the yardsticks (the one-step oracle and the optimal policy).
    #[arg(long)]
    pub no_oracle: bool,
    /// Skip the optimal policy's value iteration only (vertical mode solves it once per bench).
    #[arg(long)]
    pub no_optimal: bool,
    /// The agent, paper or model (default: input.json's `agent`); given twice, both run on the
    /// same seeds and compare.{csv,json,svg} sit beside one directory per agent.
    #[arg(long = "agent", value_enum, hide_possible_values = true)]
    pub agents: Vec<crate::config::agent_kind::AgentKind>,
    /// The protocol: paper (the learning curve of Fig 12) or tip-change (train until input.json's
    /// first `simulation.tip_changes` entry, change the tip, validate every 50 manipulations).
    #[arg(long, value_enum, default_value = "paper", hide_possible_values = true)]
    pub protocol: ProtocolKind,
    /// tip-change: manipulations after the change to follow.
    #[arg(long, default_value_t = crate::bench::tip_change::HORIZON)]
    pub horizon: usize,
}

/// `--protocol`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ProtocolKind {
    /// The paper's learning curve.
    Paper,
    /// Recovery after a tip change.
    TipChange,
}

impl BenchArgs {
    /// The protocol these options select.
    pub fn protocol(&self) -> Protocol {
        Protocol {
            side_nm: self.side,
            every: self.every,
            max_actions: if self.quick { self.max_actions.min(1000) } else { self.max_actions },
            runs: self.runs,
            cap: self.cap,
            imaging: None,
        }
    }
}

/// `--threads`: 1 … the cores (default: all of them).
fn threads(asked: Option<usize>) -> anyhow::Result<usize> {
    let cores = pool::cores();
    match asked {
        None => Ok(cores),
        Some(n) if (1..=cores).contains(&n) => Ok(n),
        Some(n) => anyhow::bail!("--threads {n}: allowed: 1 … {cores} (this machine's cores)"),
    }
}

/// Most seeds one bench runs (each is a whole learning curve, minutes at paper size).
const MAX_SEEDS: usize = 1000;

/// `seed, seed + 1, …` (`count` of them), refused when they would run past u64::MAX (they
/// wrapped to an empty range and the bench reported figures from no run).
fn seed_list(seed: u64, count: usize) -> anyhow::Result<Vec<u64>> {
    anyhow::ensure!((1..=MAX_SEEDS).contains(&count), "--seeds {count}: allowed: 1 … {MAX_SEEDS}");
    let last = seed.checked_add(count as u64 - 1);
    anyhow::ensure!(
        last.is_some(),
        "--seed {seed} with --seeds {count}: the seeds run from --seed to --seed + {}; allowed: --seed ≤ {}",
        count - 1,
        u64::MAX - (count as u64 - 1)
    );
    Ok((0..count as u64).map(|k| seed + k).collect())
}

/// Runs the selected benchmark.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    let (mut input, settings) = args.common.load()?;
    if let [one] = args.agents[..] {
        input.raw.agent = one;
    }
    if args.micro {
        let r = micro::measure(&input, args.seed, 300);
        println!("{r}");
        return Ok(());
    }
    let cfg = Config {
        protocol: Protocol {
            imaging: Some(Imager::new(&input, &settings.imaging, &settings.instrument.sim)),
            ..args.protocol()
        },
        seeds: seed_list(args.seed, args.seeds)?,
        // At most one Q-table per core: more threads would only add memory.
        threads: threads(args.threads)?,
        oracle: !args.no_oracle,
        optimal: !(args.no_oracle || args.no_optimal),
        quiet: false,
    };
    if args.protocol == ProtocolKind::TipChange {
        return tip_change(&input, &cfg, args);
    }
    if args.agents.len() > 1 {
        return compare::run(&input, &cfg, &args.agents, &args.out);
    }
    let report = bench(&input, &cfg)?;
    output::write_all(&args.out, &report)?;
    println!("{}", report::describe(&report.summary()));
    println!("wrote {}/{{curve.csv, runs.csv, summary.json, curve.svg}}", args.out.display());
    Ok(())
}

/// `--protocol tip-change`: each agent on the same seeds; with several, one directory each and
/// tip_change.svg with every agent beside them.
fn tip_change(input: &crate::config::input::Input, cfg: &Config, args: &BenchArgs) -> anyhow::Result<()> {
    let agents = if args.agents.is_empty() {
        vec![input.raw.agent]
    } else {
        args.agents.clone()
    };
    // Bad flags are refused before the optimal policies are solved (≈ 30 s).
    tip::check(input, &cfg.protocol, args.horizon)?;
    let optimal = match cfg.optimal {
        true => tip::optimal_runs(input, &cfg.protocol, &cfg.seeds, cfg.threads)?,
        false => None,
    };
    let mut summaries = Vec::new();
    for &agent in &agents {
        let mut input = input.clone();
        input.raw.agent = agent;
        let (summary, _) = tip::bench(&input, &cfg.protocol, args.horizon, &cfg.seeds, cfg.threads, optimal.as_ref())?;
        let dir = if agents.len() > 1 {
            args.out.join(agent.name())
        } else {
            args.out.clone()
        };
        tip_output::write_all(&dir, &[&summary])?;
        println!("{}", tip_output::describe(&summary));
        summaries.push(summary);
    }
    if agents.len() > 1 {
        tip_output::write_all(&args.out, &summaries.iter().collect::<Vec<_>>())?;
    }
    println!("wrote {}/{{tip_change.csv, summary.json, tip_change.svg}}", args.out.display());
    Ok(())
}
