//! Benchmarks: the learning curve of the paper's Fig 12 and the micro-benchmark of one update.

pub mod micro;

use clap::Args;

/// `mamstm bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Input and config files.
    #[command(flatten)]
    pub common: crate::cli::Common,
    /// Time one virtual-goal update at the configured size instead of the learning curve.
    #[arg(long)]
    pub micro: bool,
    /// Seed of the first run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Runs the selected benchmark.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    let (input, _) = crate::cli::load(&args.common)?;
    if args.micro {
        let r = micro::measure(&input, args.seed, 300);
        println!("{r}");
        return Ok(());
    }
    anyhow::bail!("the learning-curve benchmark is not built yet")
}
