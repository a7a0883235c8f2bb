//! The tip-change bench's files (summary.json, tip_change.csv, tip_change.svg) and its lines
//! for the terminal.

use super::tip_change::TipSummary;

/// tip_change.csv: one row per point, over every run of every seed.
pub fn csv(s: &TipSummary) -> String {
    let mut out = String::from("manipulations_since_change,mean,std_seeds,oracle_after,optimal_after\n");
    let optimal = s.tip_change.optimal.map_or(String::new(), |o| format!("{:.4}", o.after));
    for ((n, m), sd) in s.tip_change.after.iter().zip(&s.std_seeds) {
        out += &format!("{n},{m:.4},{sd:.4},{:.4},{optimal}\n", s.tip_change.oracle_after);
    }
    out
}

/// Writes summary.json, tip_change.csv and tip_change.svg of one agent into `dir`; with several
/// agents, summary.json lists them all and the csv has an agent column.
pub fn write_all(dir: &std::path::Path, agents: &[&TipSummary]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    let (summary, table) = match agents {
        [one] => (serde_json::to_string_pretty(one)?, csv(one)),
        many => {
            let rows: String = many
                .iter()
                .map(|s| csv(s).lines().skip(1).map(|l| format!("{},{l}\n", s.agent)).collect::<String>())
                .collect();
            (
                serde_json::to_string_pretty(many)?,
                format!("agent,{}", csv(many[0]).lines().next().unwrap_or("")) + "\n" + &rows,
            )
        }
    };
    let files = [
        ("summary.json", summary + "\n"),
        ("tip_change.csv", table),
        ("tip_change.svg", super::svg_tip::plot(agents)),
    ];
    for (name, text) in files {
        crate::util::atomic_write(&dir.join(name), text.as_bytes())?;
    }
    Ok(())
}

/// The figures in a few lines for the terminal.
pub fn describe(s: &TipSummary) -> String {
    let t = &s.tip_change;
    let first = t.after.first().map_or(f64::NAN, |p| p.1);
    let rec = t
        .recovered_after
        .map_or(format!("not within {} manipulations", t.after.last().map_or(0, |p| p.0)), |n| {
            format!("{n} manipulations")
        });
    let detected: Vec<String> = s
        .detection
        .detected_after
        .iter()
        .map(|d| d.map_or("-".into(), |n| n.to_string()))
        .collect();
    let optimal = t.optimal.map_or(String::new(), |o| {
        let rec = o.recovered_after.map_or("not within the horizon".into(), |n| format!("after {n}"));
        format!(
            "\n  optimal policy: {:.1} before, {:.1} after; recovered (learned/optimal within 10 %) {rec}",
            o.before, o.after
        )
    });
    format!(
        "{} agent, {} seed(s), tip change after {}: M {:.1} before (oracle {:.1}), {first:.1} just after (oracle {:.1}); recovered (learned/oracle within 10 %) after {rec}{optimal}\n  alarms: {} false in {} manipulations before; first after the change at [{}]",
        s.agent,
        s.seeds,
        s.change_after,
        t.before,
        t.oracle_before,
        t.oracle_after,
        s.detection.false_alarms,
        s.detection.manipulations_before,
        detected.join(", ")
    )
}
