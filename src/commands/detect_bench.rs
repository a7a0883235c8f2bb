//! `mamstm detect-bench`: the detection benchmark's table (docs/detection.md) on the terminal,
//! or as JSON for scripts.

use crate::vision::benchmark::{HEADER, Row, table};

/// `mamstm detect-bench`.
#[derive(Debug, clap::Args)]
pub struct DetectBenchArgs {
    /// Only the CI subset (a few seeded conditions, one scene each) instead of the full table.
    #[arg(long)]
    pub quick: bool,
    /// One JSON object {rows: [...], targets_met} instead of the markdown table.
    #[arg(long)]
    pub json: bool,
    /// Seed of the first scene of every condition.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Runs the subcommand: prints the table and whether the rows the targets apply to meet them.
pub fn run(args: &DetectBenchArgs) -> anyhow::Result<()> {
    let rows = table(args.quick, args.seed);
    let missed: Vec<&Row> = rows.iter().filter(|r| r.meets_targets() == Some(false)).collect();
    if args.json {
        let v = serde_json::json!({
            "rows": rows.iter().map(Row::json).collect::<Vec<_>>(),
            "targets_met": missed.is_empty(),
        });
        println!("{}", serde_json::to_string(&v)?);
        return Ok(());
    }
    println!("{HEADER}");
    rows.iter().for_each(|r| println!("{}", r.markdown()));
    println!();
    let applied = rows.iter().filter(|r| r.meets_targets().is_some()).count();
    println!(
        "targets (atoms, SNR >= 5, spacing >= 1.5 d: F1 >= 0.98, RMSE <= 0.03 nm, no merged pair from 2 d): {} of {applied} rows met",
        applied - missed.len()
    );
    for r in missed {
        println!("missed: {}", r.markdown());
    }
    for r in rows.iter().filter(|r| r.meets_targets().is_some() && !r.rmse_attainable()) {
        println!("RMSE target not applied (Cramér–Rao bound above 0.03 nm): {}", r.markdown());
    }
    Ok(())
}
