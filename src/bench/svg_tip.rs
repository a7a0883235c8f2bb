//! tip_change.svg: M against manipulations since the tip change, one line per agent with its
//! band (± 1 s.d. over seeds), the new world's yardsticks and the cap; drawn by svg.rs's `document`.

use super::svg::{Legend, Series, Yardsticks, document, seeds_text};
use super::tip_change::TipSummary;

/// One colour per agent, in order (as compare.svg).
const COLOURS: [&str; 4] = ["#1f5fa8", "#1e8449", "#8e44ad", "#d35400"];

/// The plot of each agent's summary (all from the same seeds and world).
pub fn plot(agents: &[&TipSummary]) -> String {
    let series: Vec<Series> = agents
        .iter()
        .enumerate()
        .map(|(k, s)| Series {
            pts: s
                .tip_change
                .after
                .iter()
                .zip(&s.std_seeds)
                .map(|((n, m), sd)| (*n as f64, *m, *sd))
                .collect(),
            colour: COLOURS[k % COLOURS.len()],
            opacity: 0.18,
            dots: true,
        })
        .collect();
    let items = agents
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let col = COLOURS[k % COLOURS.len()];
            let rec = s
                .tip_change
                .recovered_after
                .map_or("not recovered".into(), |n| format!("recovered after {n}"));
            (
                format!(r#"<line x1="0" y1="0" x2="24" y2="0" stroke="{col}" stroke-width="2"/>"#),
                format!("{} agent, {} (before: {:.1}; {rec})", s.agent, seeds_text(s.seeds), s.tip_change.before),
            )
        })
        .collect();
    let oracle = agents.first().map(|s| s.tip_change.oracle_after);
    let optimal = agents.first().and_then(|s| s.tip_change.optimal).map(|o| o.after);
    let cap = agents.first().map_or(1000, |s| s.cap);
    document(
        &series,
        &Yardsticks { oracle, optimal },
        cap,
        "manipulations since the tip change",
        Legend { items, width: 430.0 },
    )
}
