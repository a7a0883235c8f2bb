//! A finished bench: the curves, the oracle's runs, timings, and the summary figures.

use super::imaging::SquareTime;
use super::protocol::{FIRST_PHASE, Protocol, SeedCurve};
use super::stats::{self, Row, RunStats};
use super::yardstick::{self, Figures as YardstickFigures, SeedRuns};

/// The paper's reported relative improvements (section 3.1): +59 %, then another +38 %.
pub const PAPER_FIRST: f64 = 0.59;
/// See [`PAPER_FIRST`].
pub const PAPER_SECOND: f64 = 0.38;

/// Everything a bench produced.
#[derive(Debug, Clone)]
pub struct Report {
    /// The protocol that ran.
    pub protocol: Protocol,
    /// One curve per seed, in seed order.
    pub curves: Vec<SeedCurve>,
    /// The one-step oracle's validation runs on every seed's streams, if it ran.
    pub oracle: Option<Vec<SeedRuns>>,
    /// The optimal policy's, if it was solved (not in lateral mode).
    pub optimal: Option<Vec<SeedRuns>>,
    /// What the optimal policy's values expect for a square (optimal.rs).
    pub optimal_expected: Option<f64>,
    /// Wall time of the whole bench, s.
    pub wall_s: f64,
    /// Threads used for the seeds.
    pub threads: usize,
}

/// One figure of the summary: a point's mean with its capped runs beside it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Figure {
    /// New distinct actions at this point (the protocol's count).
    pub new_actions: usize,
    /// Distinct actions really tried there, mean over the seeds.
    pub distinct: f64,
    /// Seeds whose training got to `new_actions` (the others stopped at the training cap).
    pub reached: usize,
    /// Mean manipulations per square over all runs (capped runs at the cap).
    pub mean: f64,
    /// Capped runs.
    pub capped: usize,
    /// Runs.
    pub runs: usize,
}

/// summary.json.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Seeds run.
    pub seeds: usize,
    /// Validation runs per point and seed.
    pub runs_per_point: usize,
    /// Manipulation cap of a validation run.
    pub cap: usize,
    /// M₀: the untrained agent.
    pub m0: Figure,
    /// M at 400 new actions (or the last point before).
    pub m_first: Figure,
    /// M at the last point (4000 new actions by default).
    pub m_last: Figure,
    /// (M₀ − M_first) / M₀.
    pub improvement_first: f64,
    /// (M_first − M_last) / M₀.
    pub improvement_second: f64,
    /// The paper's two figures, for comparison.
    pub paper_first: f64,
    /// See `paper_first`.
    pub paper_second: f64,
    /// The one-step oracle yardstick, when it ran.
    pub oracle: Option<YardstickFigures>,
    /// The optimal yardstick (value iteration), when it ran.
    pub optimal: Option<YardstickFigures>,
    /// What the optimal policy's values expect for a square, the moiety unturned at each corner.
    pub optimal_expected: Option<f64>,
    /// Wall time of the bench, s.
    pub wall_s: f64,
    /// Threads used.
    pub threads: usize,
    /// Training manipulations over all seeds.
    pub train_manipulations: usize,
    /// Tip changes the agent suspected in training over all seeds: false alarms (the world
    /// never changes in this protocol; the paper's agent has no test and raises none).
    pub false_alarms: usize,
    /// Training manipulations per second of one thread (choice, simulator and update).
    pub manipulations_per_s: f64,
    /// Mean µs per learning update (virtual-goal sweep) over all seeds.
    pub us_per_update: f64,
    /// Seconds of validation over all seeds.
    pub validate_s: f64,
    /// Instrument time per square at the first-phase point, mean over the seeds (with an imager:
    /// `mamstm bench` always has one; bench/imaging.rs).
    pub instrument_first: Option<SquareTime>,
    /// The same at the last point.
    pub instrument_last: Option<SquareTime>,
}

fn figure(r: &Row) -> Figure {
    Figure {
        new_actions: r.new_actions,
        distinct: r.distinct,
        reached: r.reached,
        mean: r.all.mean,
        capped: r.all.capped,
        runs: r.all.runs,
    }
}

impl Report {
    /// The rows of curve.csv.
    pub fn rows(&self) -> Vec<Row> {
        stats::aggregate(&self.curves, self.protocol.cap)
    }

    /// The oracle's statistics over every seed, if it ran.
    pub fn oracle_stats(&self) -> Option<RunStats> {
        self.oracle.as_ref().map(|o| yardstick::stats(o, self.protocol.cap).0)
    }

    /// The optimal policy's statistics over every seed, if it ran.
    pub fn optimal_stats(&self) -> Option<RunStats> {
        self.optimal.as_ref().map(|o| yardstick::stats(o, self.protocol.cap).0)
    }

    /// The yardsticks' means for the plots.
    pub fn yardsticks(&self) -> super::svg::Yardsticks {
        super::svg::Yardsticks {
            oracle: self.oracle_stats().map(|o| o.mean),
            optimal: self.optimal_stats().map(|o| o.mean),
        }
    }

    /// The summary figures.
    pub fn summary(&self) -> Summary {
        let rows = self.rows();
        let (r0, rl) = (&rows[0], &rows[rows.len() - 1]);
        let rf = stats::at(&rows, FIRST_PHASE).unwrap_or(r0);
        let m0 = r0.all.mean;
        let sum = |f: fn(&SeedCurve) -> f64| self.curves.iter().map(f).sum::<f64>();
        let manips = self.curves.iter().map(|c| c.train_manipulations).sum();
        Summary {
            seeds: self.curves.len(),
            runs_per_point: self.protocol.runs,
            cap: self.protocol.cap,
            m0: figure(r0),
            m_first: figure(rf),
            m_last: figure(rl),
            improvement_first: stats::relative(m0, m0, rf.all.mean),
            improvement_second: stats::relative(m0, rf.all.mean, rl.all.mean),
            paper_first: PAPER_FIRST,
            paper_second: PAPER_SECOND,
            oracle: self
                .oracle
                .as_ref()
                .map(|o| yardstick::figures(o, self.protocol.cap, rf.all.mean, rl.all.mean)),
            optimal: self
                .optimal
                .as_ref()
                .map(|o| yardstick::figures(o, self.protocol.cap, rf.all.mean, rl.all.mean)),
            optimal_expected: self.optimal_expected,
            wall_s: self.wall_s,
            threads: self.threads,
            train_manipulations: manips,
            false_alarms: self.curves.iter().map(|c| c.alarms).sum(),
            manipulations_per_s: manips as f64 / sum(|c| c.train_s),
            us_per_update: 1e6 * sum(|c| c.learn_s) / manips as f64,
            validate_s: sum(|c| c.validate_s),
            instrument_first: self.instrument_at(rf.new_actions),
            instrument_last: self.instrument_at(rl.new_actions),
        }
    }

    /// The seeds' instrument times at a point, averaged (none when a seed has none there).
    fn instrument_at(&self, new_actions: usize) -> Option<SquareTime> {
        let at: Option<Vec<SquareTime>> = self
            .curves
            .iter()
            .map(|c| c.points.iter().find(|p| p.new_actions == new_actions).and_then(|p| p.instrument))
            .collect();
        let at = at.filter(|v| !v.is_empty())?;
        let n = at.len() as f64;
        let mean = |f: fn(&SquareTime) -> f64| at.iter().map(f).sum::<f64>() / n;
        Some(SquareTime {
            strategy: at[0].strategy,
            instrument_s: mean(|t| t.instrument_s),
            imaging_s: mean(|t| t.imaging_s),
            scans: mean(|t| t.scans),
            manipulations: mean(|t| t.manipulations),
        })
    }
}

/// The summary as lines for the terminal.
pub fn describe(s: &Summary) -> String {
    let f = |x: &Figure| format!("{:.1} ({} of {} capped)", x.mean, x.capped, x.runs);
    let mut out = format!(
        "M0 = {}\nM{} = {}\nM{} = {}\nrelative improvement: {:+.1} % to {} new actions (paper +59 %), {:+.1} % more to {} (paper +38 %)\n",
        f(&s.m0),
        s.m_first.new_actions,
        f(&s.m_first),
        s.m_last.new_actions,
        f(&s.m_last),
        100.0 * s.improvement_first,
        s.m_first.new_actions,
        100.0 * s.improvement_second,
        s.m_last.new_actions,
    );
    for (name, y) in [("oracle", &s.oracle), ("optimal", &s.optimal)] {
        if let Some(o) = y {
            out += &format!(
                "{name}: {:.1} per square ({} of {} capped, {}, s.d. of seed means {:.1}); learned / {name} = {:.2} at {}, {:.2} at {}\n",
                o.stats.mean,
                o.stats.capped,
                o.stats.runs,
                super::svg::seeds_text(o.seeds),
                o.std_seeds,
                o.ratio_first,
                s.m_first.new_actions,
                o.ratio_last,
                s.m_last.new_actions
            );
        }
    }
    for (label, f) in [(s.m_first.new_actions, &s.m_first), (s.m_last.new_actions, &s.m_last)] {
        if f.reached < s.seeds {
            out += &format!(
                "point {label} not reached on {} of {} seeds: training stopped at its cap with {:.0} distinct actions (mean)\n",
                s.seeds - f.reached,
                s.seeds,
                f.distinct
            );
        }
    }
    for (label, t) in [(s.m_first.new_actions, &s.instrument_first), (s.m_last.new_actions, &s.instrument_last)] {
        if let Some(t) = t {
            out += &format!(
                "instrument time per square at {label} (imaging \"{}\"): {:.0} s ({:.2} h), of it imaging {:.0} s in {:.1} scans, for {:.1} manipulations\n",
                t.strategy.name(),
                t.instrument_s,
                t.instrument_s / 3600.0,
                t.imaging_s,
                t.scans,
                t.manipulations
            );
        }
    }
    out += &format!(
        "wall {:.2} s on {} threads; {} training manipulations ({} false alarms of a tip change), {:.0} per s per thread; {:.1} µs per update; validation {:.2} s",
        s.wall_s, s.threads, s.train_manipulations, s.false_alarms, s.manipulations_per_s, s.us_per_update, s.validate_s
    );
    out
}
