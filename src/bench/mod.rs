//! Benchmarks: the learning curve of the paper's Fig 12 and the micro-benchmark of one update.

pub mod agent_curve;
pub mod compare;
pub mod micro;
pub mod oracle;
pub mod output;
pub mod pool;
pub mod progress;
pub mod protocol;
pub mod report;
pub mod stats;
pub mod svg;
pub mod svg_compare;
pub mod world;

use crate::config::input::Input;
use crate::sim::ResponseModel;
use clap::Args;
use protocol::Protocol;
use report::Report;
use std::path::PathBuf;
use std::time::Instant;

/// `mamstm bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Input and config files.
    #[command(flatten)]
    pub common: crate::config::Common,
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
    /// Run the oracle yardstick (the default).
    #[arg(long, overrides_with = "no_oracle")]
    pub oracle: bool,
    /// Skip the oracle yardstick.
    #[arg(long)]
    pub no_oracle: bool,
    /// The agent, paper or model (default: input.json's `agent`); given twice, both run on the
    /// same seeds and compare.{csv,json,svg} sit beside one directory per agent.
    #[arg(long = "agent", value_enum, hide_possible_values = true)]
    pub agents: Vec<crate::config::agent_kind::AgentKind>,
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
        }
    }
}

/// What a learning-curve bench runs.
#[derive(Debug, Clone)]
pub struct Config {
    /// The protocol of each seed.
    pub protocol: Protocol,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// Threads for the seeds.
    pub threads: usize,
    /// Whether the oracle runs (on the first seed's validation streams).
    pub oracle: bool,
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
    let units = cfg.seeds.len() * p.points().len() + cfg.oracle as usize;
    let bar = progress::Progress::new(units, cfg.quiet);
    let t0 = Instant::now();
    // The oracle runs beside the seeds: with fewer seeds than cores it uses an idle core.
    let (curves, oracle) = std::thread::scope(|sc| {
        let oracle = cfg.oracle.then(|| {
            sc.spawn(|| {
                let runs = run_oracle(input, &model, p, cfg.seeds[0]);
                bar.tick();
                runs
            })
        });
        let curves = pool::run_seeds(input, &model, p, &cfg.seeds, cfg.threads, &|| bar.tick());
        let oracle = oracle.map(|h| h.join().expect("the oracle thread ran"));
        (curves, oracle)
    });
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
        wall_s,
        threads: cfg.threads.min(cfg.seeds.len()),
    })
}

/// The oracle's validation runs on the streams of `seed`.
fn run_oracle(input: &Input, model: &ResponseModel, p: &Protocol, seed: u64) -> Vec<usize> {
    let world = world::World::new(input, model);
    let square = world::Square::new(p.side_nm, input.raw.goal.radius_nm);
    oracle::validate(&world, &square, p, seed)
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
    let (mut input, _) = crate::config::load(&args.common)?;
    if let [one] = args.agents[..] {
        input.raw.agent = one;
    }
    if args.micro {
        let r = micro::measure(&input, args.seed, 300);
        println!("{r}");
        return Ok(());
    }
    let cfg = Config {
        protocol: args.protocol(),
        seeds: seed_list(args.seed, args.seeds)?,
        // At most one Q-table per core: more threads would only add memory.
        threads: threads(args.threads)?,
        oracle: !args.no_oracle,
        quiet: false,
    };
    if args.agents.len() > 1 {
        return compare::run(&input, &cfg, &args.agents, &args.out);
    }
    let report = bench(&input, &cfg)?;
    output::write_all(&args.out, &report)?;
    println!("{}", report::describe(&report.summary()));
    println!("wrote {}/{{curve.csv, runs.csv, summary.json, curve.svg}}", args.out.display());
    Ok(())
}
