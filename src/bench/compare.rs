//! `bench --agent A --agent B`: every agent on the same seeds (the same simulator and validation
//! streams), one directory of today's outputs per agent, and side by side: compare.csv,
//! compare.json, compare.svg (M against new distinct actions) and compare_trained.svg (M against
//! training manipulations: an agent that rules actions out may try fewer distinct ones).

use super::agent_curve::AgentCurve;
use super::report::{Report, Summary};
use super::stats;
use super::yardstick::Figures as YardstickFigures;
use super::{Config, bench, output, svg_compare};
use crate::config::agent_kind::AgentKind;
use crate::config::input::Input;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// Where an agent first reaches the first agent's final level.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Reach {
    /// New distinct actions at that point.
    pub new_actions: usize,
    /// Mean training manipulations before it.
    pub trained: f64,
    /// The first agent's training manipulations where *it* first reached that level, over these
    /// (not its last point's: it may have got there sooner).
    pub factor: f64,
}

/// Every agent's M after the same number of training manipulations.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Budget {
    /// Training manipulations.
    pub trained: usize,
    /// Per agent, in the order given.
    pub agents: Vec<AtBudget>,
}

/// One agent's M at a training budget.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AtBudget {
    /// The agent's name.
    pub agent: &'static str,
    /// Mean over the seeds of M at each seed's last point trained within the budget.
    pub mean: f64,
    /// The first agent's mean over this one's.
    pub factor: f64,
}

/// One agent in compare.json.
#[derive(Debug, Clone, Serialize)]
pub struct AgentFigures {
    /// The agent's name.
    pub agent: &'static str,
    /// Its summary.json.
    pub summary: Summary,
    /// Mean training manipulations before its last point.
    pub trained_last: f64,
    /// The first validation point whose mean is at or below the first agent's last mean (None:
    /// never within the protocol).
    pub reaches_first_agents_last: Option<Reach>,
}

/// compare.json.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// Seeds every agent ran.
    pub seeds: Vec<u64>,
    /// The oracle's mean per square over every seed, if it ran.
    pub oracle_mean: Option<f64>,
    /// The optimal policy's mean per square over every seed, if it ran.
    pub optimal_mean: Option<f64>,
    /// One entry per agent, in the order given.
    pub agents: Vec<AgentFigures>,
    /// M at equal training budgets: a 1-2-5 ladder up to the least-trained agent's final count.
    pub equal_budgets: Vec<Budget>,
}

/// The curve of one agent's report.
pub fn curve_of(agent: AgentKind, r: &Report) -> AgentCurve {
    let n = r.curves.first().map_or(0, |c| c.points.len());
    let trained = (0..n)
        .map(|i| r.curves.iter().map(|c| c.points[i].trained as f64).sum::<f64>() / r.curves.len() as f64)
        .collect();
    let cap = r.protocol.cap;
    let by_seed = r
        .curves
        .iter()
        .map(|c| c.points.iter().map(|p| (p.trained, stats::RunStats::of(&p.runs, cap).mean)).collect())
        .collect();
    AgentCurve {
        agent,
        rows: r.rows(),
        trained,
        by_seed,
        summary: r.summary(),
    }
}

/// An agent's mean M over its seeds after `budget` training manipulations: each seed's last point
/// trained within it.
pub fn at_budget(c: &AgentCurve, budget: usize) -> f64 {
    let m: Vec<f64> = c
        .by_seed
        .iter()
        .filter_map(|pts| pts.iter().rev().find(|(t, _)| *t <= budget).map(|p| p.1))
        .collect();
    m.iter().sum::<f64>() / m.len().max(1) as f64
}

/// The budgets: 100, 200, 500, 1000, … below the least-trained agent's final count (over its
/// seeds' least), and that count.
pub fn budgets(curves: &[AgentCurve]) -> Vec<usize> {
    let most = curves
        .iter()
        .map(|c| c.by_seed.iter().filter_map(|pts| pts.last().map(|p| p.0)).min().unwrap_or(0))
        .min()
        .unwrap_or(0);
    let mut out: Vec<usize> = (2..12)
        .flat_map(|e| [1, 2, 5].map(|m| m * 10usize.pow(e)))
        .take_while(|&b| b < most)
        .collect();
    if most > 0 {
        out.push(most);
    }
    out
}

/// The first agent's M at each budget over every agent's.
fn equal_budgets(curves: &[AgentCurve]) -> Vec<Budget> {
    budgets(curves)
        .into_iter()
        .map(|b| {
            let base = at_budget(&curves[0], b);
            Budget {
                trained: b,
                agents: curves
                    .iter()
                    .map(|c| {
                        let mean = at_budget(c, b);
                        AtBudget {
                            agent: c.agent.name(),
                            mean,
                            factor: base / mean,
                        }
                    })
                    .collect(),
            }
        })
        .collect()
}

/// The figures of every agent against the first one's final level.
pub fn compare(curves: &[AgentCurve], seeds: &[u64], oracle_mean: Option<f64>, optimal_mean: Option<f64>) -> Comparison {
    let base = &curves[0];
    let target = base.summary.m_last.mean;
    // Where the first agent itself first got to its final level.
    let base_trained = base
        .rows
        .iter()
        .zip(&base.trained)
        .find(|(r, _)| r.all.mean <= target)
        .map_or(0.0, |(_, &t)| t);
    let agents = curves
        .iter()
        .map(|c| {
            let hit = c.rows.iter().zip(&c.trained).find(|(r, _)| r.all.mean <= target);
            AgentFigures {
                agent: c.agent.name(),
                summary: c.summary.clone(),
                trained_last: *c.trained.last().unwrap_or(&0.0),
                reaches_first_agents_last: hit.map(|(r, &t)| Reach {
                    new_actions: r.new_actions,
                    trained: t,
                    factor: base_trained / t.max(1.0),
                }),
            }
        })
        .collect();
    Comparison {
        seeds: seeds.to_vec(),
        oracle_mean,
        optimal_mean,
        agents,
        equal_budgets: equal_budgets(curves),
    }
}

/// compare.csv: one row per agent and point.
pub fn csv(curves: &[AgentCurve]) -> String {
    let mut s = String::from("agent,new_actions,trained,mean,std,std_seeds,capped,runs,distinct,reached\n");
    for c in curves {
        for (r, t) in c.rows.iter().zip(&c.trained) {
            let a = &r.all;
            let _ = writeln!(
                s,
                "{},{},{t:.1},{:.4},{:.4},{:.4},{},{},{:.1},{}",
                c.agent.name(),
                r.new_actions,
                a.mean,
                a.std,
                r.std_seeds,
                a.capped,
                a.runs,
                r.distinct,
                r.reached
            );
        }
    }
    s
}

/// The side-by-side table for the terminal.
pub fn table(c: &Comparison, curves: &[AgentCurve]) -> String {
    let mut s = format!("{:<44}", "");
    for a in &c.agents {
        let _ = write!(s, "{:>12}", a.agent);
    }
    s.push('\n');
    let mut line = |label: &str, f: &dyn Fn(&AgentFigures, &AgentCurve) -> String| {
        let _ = write!(s, "{label:<44}");
        for (a, cv) in c.agents.iter().zip(curves) {
            let _ = write!(s, "{:>12}", f(a, cv));
        }
        s.push('\n');
    };
    let first = curves[0].summary.m_first.new_actions;
    line(&format!("M at {first} new actions"), &|a, _| format!("{:.1}", a.summary.m_first.mean));
    let last = curves[0].summary.m_last.new_actions;
    line(&format!("M at {last} new actions"), &|a, _| format!("{:.1}", a.summary.m_last.mean));
    if c.oracle_mean.is_some() {
        line(&format!("learned / oracle at {first}"), &|a, _| ratio(a.summary.oracle, true));
        line(&format!("learned / oracle at {last}"), &|a, _| ratio(a.summary.oracle, false));
    }
    if c.optimal_mean.is_some() {
        line(&format!("learned / optimal at {first}"), &|a, _| ratio(a.summary.optimal, true));
        line(&format!("learned / optimal at {last}"), &|a, _| ratio(a.summary.optimal, false));
    }
    line(&format!("training manipulations to {last} new actions"), &|a, _| {
        format!("{:.0}", a.trained_last)
    });
    line(&format!("manipulations to reach {}'s M{last}", c.agents[0].agent), &|a, _| {
        a.reaches_first_agents_last.map_or("never".into(), |r| format!("{:.0}", r.trained))
    });
    line("  factor (fewer manipulations)", &|a, _| {
        a.reaches_first_agents_last.map_or("-".into(), |r| format!("{:.1}×", r.factor))
    });
    for b in &c.equal_budgets {
        line(&format!("M after {} training manipulations", b.trained), &|a, _| {
            b.agents
                .iter()
                .find(|x| x.agent == a.agent)
                .map_or("-".into(), |x| format!("{:.1}", x.mean))
        });
    }
    line("µs per learning update", &|a, _| format!("{:.1}", a.summary.us_per_update));
    line("µs per training manipulation (all of it)", &|a, _| {
        format!("{:.1}", 1e6 / a.summary.manipulations_per_s)
    });
    s
}

fn ratio(y: Option<YardstickFigures>, first: bool) -> String {
    y.map_or("-".into(), |o| format!("{:.2}", if first { o.ratio_first } else { o.ratio_last }))
}

/// Runs every agent on the same seeds and writes every output into `out`.
pub fn run(input: &Input, cfg: &Config, agents: &[AgentKind], out: &Path) -> anyhow::Result<()> {
    if let Some(k) = agents.iter().enumerate().find(|(i, a)| agents[..*i].contains(a)) {
        anyhow::bail!("--agent {} given twice: allowed: each of paper, model once", k.1);
    }
    let mut curves = Vec::new();
    let mut first: Option<super::report::Report> = None;
    for (k, &agent) in agents.iter().enumerate() {
        let mut input = input.clone();
        input.raw.agent = agent;
        let mut c = cfg.clone();
        // One run of the yardsticks for all: they do not depend on the agent.
        c.oracle = cfg.oracle && k == 0;
        c.optimal = cfg.optimal && k == 0;
        let mut r = bench(&input, &c)?;
        if let Some(f) = &first {
            r.oracle = f.oracle.clone();
            r.optimal = f.optimal.clone();
            r.optimal_expected = f.optimal_expected;
        }
        output::write_all(&out.join(agent.name()), &r)?;
        curves.push(curve_of(agent, &r));
        first.get_or_insert(r);
    }
    let marks = first.as_ref().map(|r| r.yardsticks()).unwrap_or_default();
    let cmp = compare(&curves, &cfg.seeds, marks.oracle, marks.optimal);
    let files = [
        ("compare.csv", csv(&curves)),
        ("compare.json", serde_json::to_string_pretty(&cmp)? + "\n"),
        ("compare.svg", svg_compare::plot(&curves, &marks, cfg.protocol.cap, false)),
        ("compare_trained.svg", svg_compare::plot(&curves, &marks, cfg.protocol.cap, true)),
    ];
    for (name, text) in files {
        crate::util::atomic_write(&out.join(name), text.as_bytes())?;
    }
    print!("{}", table(&cmp, &curves));
    let names: Vec<&str> = agents.iter().map(|a| a.name()).collect();
    println!(
        "wrote {0}/{{compare.csv, compare.json, compare.svg, compare_trained.svg}} and {0}/{{{1}}}/",
        out.display(),
        names.join(", ")
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::protocol::{Point, Protocol, SeedCurve};
    use super::super::report::Report;
    use super::*;

    /// One seed whose points (every 100 new actions) have these (training manipulations, runs).
    fn seed(seed: u64, pts: &[(usize, usize)]) -> SeedCurve {
        SeedCurve {
            seed,
            points: pts
                .iter()
                .enumerate()
                .map(|(k, &(trained, m))| Point {
                    new_actions: 100 * k,
                    runs: vec![m, m],
                    trained,
                    distinct: 100 * k,
                    instrument: None,
                })
                .collect(),
            train_manipulations: pts.last().map_or(0, |p| p.0),
            train_s: 1.0,
            learn_s: 0.5,
            validate_s: 0.1,
            alarms: 0,
        }
    }

    fn curve(agent: AgentKind, seeds: Vec<SeedCurve>) -> AgentCurve {
        let protocol = Protocol {
            every: 100,
            max_actions: 100 * (seeds[0].points.len() - 1),
            ..Protocol::default()
        };
        let r = Report {
            protocol,
            curves: seeds,
            oracle: None,
            optimal: None,
            optimal_expected: None,
            wall_s: 1.0,
            threads: 1,
        };
        curve_of(agent, &r)
    }

    /// The first agent is at its final level (100) from 1000 manipulations on; the second gets
    /// there after 250.
    fn two() -> Vec<AgentCurve> {
        let paper = curve(AgentKind::Paper, vec![seed(1, &[(0, 1000), (500, 200), (1000, 100), (5000, 100)])]);
        let model = curve(AgentKind::Model, vec![seed(1, &[(0, 1000), (250, 100), (600, 60), (2000, 50)])]);
        vec![paper, model]
    }

    #[test]
    fn the_factor_counts_where_the_first_agent_first_reached_its_level() {
        let c = compare(&two(), &[1], None, None);
        let r = c.agents[1].reaches_first_agents_last.expect("the model gets there");
        assert_eq!((r.new_actions, r.trained), (100, 250.0));
        // 1000 (where the paper agent first had 100), not 5000 (its last point).
        assert_eq!(r.factor, 4.0);
        assert_eq!(c.agents[0].reaches_first_agents_last.unwrap().factor, 1.0);
    }

    #[test]
    fn equal_budgets_stop_at_the_least_trained_agent_and_take_each_seeds_last_point_within() {
        let curves = two();
        assert_eq!(budgets(&curves), [100, 200, 500, 1000, 2000]);
        assert_eq!(at_budget(&curves[0], 499), 1000.0);
        assert_eq!(at_budget(&curves[0], 2000), 100.0);
        assert_eq!(at_budget(&curves[1], 2000), 50.0);
        let c = compare(&curves, &[1], None, None);
        let b = c.equal_budgets.iter().find(|b| b.trained == 500).unwrap();
        assert_eq!((b.agents[0].mean, b.agents[1].mean, b.agents[1].factor), (200.0, 100.0, 2.0));
    }
}
