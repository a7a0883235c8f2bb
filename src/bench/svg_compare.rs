//! compare.svg: several agents' learning curves in one plot, each with its band (± 1 s.d. over
//! seeds, or over runs for one seed), the yardsticks and the cap; x is new distinct actions or
//! training manipulations. Drawn by svg.rs's `document`, like curve.svg.

use super::agent_curve::AgentCurve;
use super::svg::{Legend, Pt, Series, Yardsticks, document, seeds_text, spread};

/// One colour per agent, in order.
const COLOURS: [&str; 4] = ["#1f5fa8", "#1e8449", "#8e44ad", "#d35400"];

/// The bands' fill opacity (a shade lighter than curve.svg's single band: they overlap).
const OPACITY: f64 = 0.18;

/// (x, mean, band half-width) of each point of a curve.
fn points(c: &AgentCurve, trained: bool) -> Vec<Pt> {
    c.rows
        .iter()
        .zip(&c.trained)
        .map(|(r, &t)| (if trained { t } else { r.new_actions as f64 }, r.all.mean, r.band()))
        .collect()
}

/// The plot as an SVG document (`trained`: x is training manipulations).
pub fn plot(curves: &[AgentCurve], marks: &Yardsticks, cap: usize, trained: bool) -> String {
    let series: Vec<Series> = curves
        .iter()
        .enumerate()
        .map(|(k, c)| Series {
            pts: points(c, trained),
            colour: colour(k),
            opacity: OPACITY,
            dots: false,
        })
        .collect();
    let x_label = if trained {
        "training manipulations"
    } else {
        "new distinct actions learned"
    };
    document(&series, marks, cap, x_label, legend(curves))
}

/// The colour of the `k`th agent.
fn colour(k: usize) -> &'static str {
    COLOURS[k % COLOURS.len()]
}

/// One item per agent: its band's shade under its line.
fn legend(curves: &[AgentCurve]) -> Legend {
    let seeds = curves.first().and_then(|c| c.rows.first()).map_or(0, |r| r.seeds);
    let items = curves
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let col = colour(k);
            (
                format!(r#"<rect x="0" y="-6" width="24" height="12" fill="{col}" fill-opacity="{OPACITY}"/><line x1="0" y1="0" x2="24" y2="0" stroke="{col}" stroke-width="2"/>"#),
                format!("{} agent, mean over {} ({})", c.agent.name(), seeds_text(seeds), spread(seeds)),
            )
        })
        .collect();
    Legend { items, width: 360.0 }
}

#[cfg(test)]
mod tests {
    use super::super::compare::curve_of;
    use super::super::svg::tests::report;
    use super::plot;
    use crate::bench::svg::Yardsticks;
    use crate::config::agent_kind::AgentKind;

    #[test]
    fn compare_svg_is_unchanged() {
        let (a, b) = (report(3, 1.0), report(3, 0.4));
        let curves = [curve_of(AgentKind::Paper, &a), curve_of(AgentKind::Model, &b)];
        let oracle = a.oracle_stats().map(|o| o.mean);
        for (name, trained, oracle) in [("new_actions_oracle", false, oracle), ("trained", true, None)] {
            let svg = plot(&curves, &Yardsticks { oracle, optimal: None }, a.protocol.cap, trained);
            assert!(svg.ends_with("</svg>\n"), "{svg}");
            insta::assert_snapshot!(name, svg);
        }
        insta::assert_snapshot!("empty", plot(&[], &Yardsticks::default(), 300, false));
    }
}
