//! Statistics of the learning curve: per point over runs and seeds, and the paper's figures.

use super::protocol::SeedCurve;

/// Mean, spread and capped count of a set of runs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RunStats {
    /// Mean manipulations per square (capped runs at the cap).
    pub mean: f64,
    /// Sample standard deviation over the runs (0 for one run).
    pub std: f64,
    /// Fewest manipulations.
    pub min: usize,
    /// Most manipulations.
    pub max: usize,
    /// Runs that hit the cap.
    pub capped: usize,
    /// Runs.
    pub runs: usize,
}

/// Mean and sample standard deviation (0 for fewer than two values).
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (mean, 0.0);
    }
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

impl RunStats {
    /// The statistics of `runs` for a cap of `cap`.
    pub fn of(runs: &[usize], cap: usize) -> Self {
        let f: Vec<f64> = runs.iter().map(|&r| r as f64).collect();
        let (mean, std) = mean_std(&f);
        Self {
            mean,
            std,
            min: runs.iter().copied().min().unwrap_or(0),
            max: runs.iter().copied().max().unwrap_or(0),
            capped: runs.iter().filter(|&&r| r >= cap).count(),
            runs: runs.len(),
        }
    }
}

/// One row of curve.csv: a point over all runs of all seeds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Row {
    /// New distinct actions learned.
    pub new_actions: usize,
    /// Over all runs of all seeds.
    pub all: RunStats,
    /// Seeds.
    pub seeds: usize,
    /// Standard deviation of the per-seed means (0 for one seed): the error band over seeds.
    pub std_seeds: f64,
    /// Distinct actions really tried at this point, mean over the seeds.
    pub distinct: f64,
    /// Seeds whose training got to `new_actions` (the others stopped at the training cap).
    pub reached: usize,
}

impl Row {
    /// The half-width of the plotted error band: over seeds when there are several, else over runs.
    pub fn band(&self) -> f64 {
        if self.seeds > 1 { self.std_seeds } else { self.all.std }
    }
}

/// The curve over seeds; every seed must have the same points.
pub fn aggregate(curves: &[SeedCurve], cap: usize) -> Vec<Row> {
    let Some(first) = curves.first() else {
        return Vec::new();
    };
    (0..first.points.len())
        .map(|i| {
            let all: Vec<usize> = curves.iter().flat_map(|c| c.points[i].runs.iter().copied()).collect();
            let means: Vec<f64> = curves.iter().map(|c| RunStats::of(&c.points[i].runs, cap).mean).collect();
            Row {
                new_actions: first.points[i].new_actions,
                all: RunStats::of(&all, cap),
                seeds: curves.len(),
                std_seeds: mean_std(&means).1,
                distinct: curves.iter().map(|c| c.points[i].distinct as f64).sum::<f64>() / curves.len() as f64,
                reached: curves.iter().filter(|c| c.points[i].reached()).count(),
            }
        })
        .collect()
}

/// The row at `new_actions`, or the last one before it when the curve stops earlier.
pub fn at(rows: &[Row], new_actions: usize) -> Option<&Row> {
    rows.iter().rev().find(|r| r.new_actions <= new_actions)
}

/// The paper's "relative performance" in our definition: (a − b) / m0.
pub fn relative(m0: f64, a: f64, b: f64) -> f64 {
    (a - b) / m0
}
