//! A run's outcome in words and its key figures, for the report's first lines.

use super::charts::{Bar, mean_reached};
use super::run_data::RunData;

/// One sentence on how the run or build ended.
pub fn sentence(d: &RunData, bars: &[Bar]) -> String {
    let state = d.status.as_ref().map_or("state unknown".to_string(), |s| s.state.replace('_', " "));
    let n = d.steps.last().map_or(0, |s| s.n);
    let mean = mean_reached(bars).map(|m| {
        format!(
            " (mean {m:.1} per {})",
            if d.build.is_some() { "move that reached its site" } else { "goal" }
        )
    });
    let mut s = match &d.build {
        Some(b) => {
            let filled = b["filled"].as_u64().unwrap_or(0);
            let sites = b["sites"].as_array().map_or(0, Vec::len);
            let radius = b["radius_nm"].as_f64().unwrap_or(d.radius_nm);
            let how = if b["complete"].as_bool() == Some(true) {
                "complete".to_string()
            } else {
                format!(
                    "stopped short ({})",
                    b["stopped"].as_str().map_or("not finished".into(), crate::util::printable)
                )
            };
            format!(
                "Build {how}: {filled} of {sites} sites filled within {radius} nm; {n} manipulations in {} moves{}, {} plans.",
                bars.len(),
                mean.unwrap_or_default(),
                b["plans"].as_u64().unwrap_or(0)
            )
        }
        None => {
            let goals: usize = d.goals.iter().map(Vec::len).sum();
            format!(
                "Run {state}: {} of {goals} goals reached in {n} manipulations{}.",
                d.reached.len(),
                mean.unwrap_or_default()
            )
        }
    };
    if let Some(e) = &d.ending {
        s.push_str(&format!(" Last word of the session: “{e}”."));
    }
    s
}

/// (name, value) rows of the key figures.
pub fn figures(d: &RunData) -> Vec<(String, String)> {
    let mut rows = Vec::new();
    if let Some(st) = &d.status {
        rows.push(("state".into(), st.state.replace('_', " ")));
        rows.push(("started".into(), crate::utc::utc_human(st.started_s)));
        let wall = (st.last_activity_s - st.started_s).max(0.0);
        rows.push(("wall time".into(), format!("{wall:.1} s")));
        rows.push(("segments (start and resumes)".into(), st.segments.to_string()));
    }
    rows.push(("manipulations journalled".into(), d.steps.len().to_string()));
    if let Some(mode) = d.steps.last().map(|s| s.mode.clone()).filter(|m| !m.is_empty()) {
        rows.push(("mode (last manipulation)".into(), mode));
    }
    if super::charts::has_instrument_time(d) {
        let (total, imaging) = super::charts::instrument_totals(d);
        let share = if total > 0.0 { 100.0 * imaging / total } else { 0.0 };
        let t = crate::instrument::ledger::duration;
        rows.push((
            "instrument time (journal)".into(),
            format!("{}, of it imaging {} ({share:.0} %)", t(total), t(imaging)),
        ));
    }
    rows.push(("goal radius".into(), format!("{} nm", d.radius_nm)));
    if d.unreadable > 0 {
        rows.push(("lines that did not parse".into(), format!("{} (left out)", d.unreadable)));
    }
    rows.push(("images kept".into(), d.images.len().to_string()));
    rows
}
