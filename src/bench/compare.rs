//! `bench --agent A --agent B`: every agent on the same seeds (the same simulator and validation
//! streams), one directory of today's outputs per agent, and side by side: compare.csv,
//! compare.json, compare.svg (M against new distinct actions) and compare_trained.svg (M against
//! training manipulations: an agent that rules actions out may try fewer distinct ones).

use super::agent_curve::AgentCurve;
use super::report::{Report, Summary};
use super::stats;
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
    /// The first agent's training manipulations at its last point over these.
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
    /// The oracle's mean per square, if it ran.
    pub oracle_mean: Option<f64>,
    /// One entry per agent, in the order given.
    pub agents: Vec<AgentFigures>,
}

/// The curve of one agent's report.
pub fn curve_of(agent: AgentKind, r: &Report) -> AgentCurve {
    let n = r.curves.first().map_or(0, |c| c.points.len());
    let trained = (0..n)
        .map(|i| r.curves.iter().map(|c| c.points[i].trained as f64).sum::<f64>() / r.curves.len() as f64)
        .collect();
    AgentCurve {
        agent,
        rows: r.rows(),
        trained,
        summary: r.summary(),
    }
}

/// The figures of every agent against the first one's final level.
pub fn compare(curves: &[AgentCurve], seeds: &[u64], oracle_mean: Option<f64>) -> Comparison {
    let base = &curves[0];
    let (target, base_trained) = (base.summary.m_last.mean, *base.trained.last().unwrap_or(&0.0));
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
        agents,
    }
}

/// compare.csv: one row per agent and point.
pub fn csv(curves: &[AgentCurve]) -> String {
    let mut s = String::from("agent,new_actions,trained,mean,std,std_seeds,capped,runs\n");
    for c in curves {
        for (r, t) in c.rows.iter().zip(&c.trained) {
            let a = &r.all;
            let _ = writeln!(
                s,
                "{},{},{t:.1},{:.4},{:.4},{:.4},{},{}",
                c.agent.name(),
                r.new_actions,
                a.mean,
                a.std,
                r.std_seeds,
                a.capped,
                a.runs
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
        line(&format!("learned / oracle at {first}"), &|a, _| ratio(a, true));
        line(&format!("learned / oracle at {last}"), &|a, _| ratio(a, false));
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
    line("µs per learning update", &|a, _| format!("{:.1}", a.summary.us_per_update));
    line("µs per training manipulation (all of it)", &|a, _| {
        format!("{:.1}", 1e6 / a.summary.manipulations_per_s)
    });
    s
}

fn ratio(a: &AgentFigures, first: bool) -> String {
    a.summary
        .oracle
        .map_or("-".into(), |o| format!("{:.2}", if first { o.ratio_first } else { o.ratio_last }))
}

/// Runs every agent on the same seeds and writes every output into `out`.
pub fn run(input: &Input, cfg: &Config, agents: &[AgentKind], out: &Path) -> anyhow::Result<()> {
    if let Some(k) = agents.iter().enumerate().find(|(i, a)| agents[..*i].contains(a)) {
        anyhow::bail!("--agent {} given twice: allowed: each of paper, model once", k.1);
    }
    let mut curves = Vec::new();
    let mut oracle = None;
    for (k, &agent) in agents.iter().enumerate() {
        let mut input = input.clone();
        input.raw.agent = agent;
        let mut c = cfg.clone();
        // One oracle for all: it does not depend on the agent.
        c.oracle = cfg.oracle && k == 0;
        let mut r = bench(&input, &c)?;
        if k == 0 {
            oracle = r.oracle.clone();
        } else {
            r.oracle = oracle.clone();
        }
        output::write_all(&out.join(agent.name()), &r)?;
        curves.push(curve_of(agent, &r));
    }
    let oracle_mean = oracle.as_ref().map(|o| stats::RunStats::of(o, cfg.protocol.cap).mean);
    let cmp = compare(&curves, &cfg.seeds, oracle_mean);
    let files = [
        ("compare.csv", csv(&curves)),
        ("compare.json", serde_json::to_string_pretty(&cmp)? + "\n"),
        ("compare.svg", svg_compare::plot(&curves, oracle_mean, cfg.protocol.cap, false)),
        ("compare_trained.svg", svg_compare::plot(&curves, oracle_mean, cfg.protocol.cap, true)),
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
