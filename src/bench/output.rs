//! The bench's files: curve.csv, runs.csv, summary.json, curve.svg.

use super::report::Report;
use super::stats::Row;
use std::fmt::Write as _;
use std::path::Path;

/// Header of curve.csv.
pub const CURVE_HEADER: &str = "new_actions,mean,std,min,max,capped,runs,seeds,std_seeds,distinct,reached";

/// curve.csv: one row per point over all runs of all seeds (only seeded quantities: no timings,
/// so that the same seed gives the same bytes).
pub fn curve_csv(rows: &[Row]) -> String {
    let mut s = format!("{CURVE_HEADER}\n");
    for r in rows {
        let a = &r.all;
        let _ = writeln!(
            s,
            "{},{:.4},{:.4},{},{},{},{},{},{:.4},{:.1},{}",
            r.new_actions, a.mean, a.std, a.min, a.max, a.capped, a.runs, r.seeds, r.std_seeds, r.distinct, r.reached
        );
    }
    s
}

/// runs.csv: every validation run (seed, point, run, manipulations); a yardstick's runs with its
/// name, `oracle` or `optimal`, for the point.
pub fn runs_csv(report: &Report) -> String {
    let mut s = String::from("seed,new_actions,run,manipulations\n");
    for c in &report.curves {
        for p in &c.points {
            for (k, m) in p.runs.iter().enumerate() {
                let _ = writeln!(s, "{},{},{k},{m}", c.seed, p.new_actions);
            }
        }
    }
    for (name, y) in [("oracle", &report.oracle), ("optimal", &report.optimal)] {
        for seed in y.iter().flatten() {
            for (k, m) in seed.runs.iter().enumerate() {
                let _ = writeln!(s, "{},{name},{k},{m}", seed.seed);
            }
        }
    }
    s
}

/// Writes every file into `dir`, creating it.
pub fn write_all(dir: &Path, report: &Report) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    let rows = report.rows();
    let summary = report.summary();
    let svg = super::svg::plot(&rows, &report.yardsticks(), report.protocol.cap);
    let files = [
        ("curve.csv", curve_csv(&rows)),
        ("runs.csv", runs_csv(report)),
        ("summary.json", serde_json::to_string_pretty(&summary)? + "\n"),
        ("curve.svg", svg),
    ];
    for (name, text) in files {
        crate::util::atomic_write(&dir.join(name), text.as_bytes())?;
    }
    Ok(())
}
