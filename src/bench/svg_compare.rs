//! compare.svg: several agents' learning curves in one plot, each with its band (± 1 s.d. over
//! seeds, or over runs for one seed), the oracle and the cap; x is new distinct actions or
//! training manipulations. Same hand-written SVG as curve.svg (svg.rs).

use super::agent_curve::AgentCurve;
use super::svg::{Axes, BOTTOM, H, LEFT, RED, RIGHT, TOP, W, grid_and_ticks, hline};
use std::fmt::Write as _;

/// One colour per agent, in order.
const COLOURS: [&str; 4] = ["#1f5fa8", "#1e8449", "#8e44ad", "#d35400"];

/// (x, mean, band half-width) of each point of a curve.
fn points(c: &AgentCurve, trained: bool) -> Vec<(f64, f64, f64)> {
    c.rows
        .iter()
        .zip(&c.trained)
        .map(|(r, &t)| (if trained { t } else { r.new_actions as f64 }, r.all.mean, r.band()))
        .collect()
}

/// The plot as an SVG document (`trained`: x is training manipulations).
pub fn plot(curves: &[AgentCurve], oracle: Option<f64>, cap: usize, trained: bool) -> String {
    let series: Vec<Vec<(f64, f64, f64)>> = curves.iter().map(|c| points(c, trained)).collect();
    let all = series.iter().flatten();
    let low = all
        .clone()
        .flat_map(|p| [p.1 - p.2, p.1])
        .chain(oracle)
        .filter(|v| *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let high = all.clone().map(|p| p.1 + p.2).fold(cap as f64, f64::max);
    let ax = Axes {
        x_max: all.map(|p| p.0).fold(1.0, f64::max),
        y_lo: if low.is_finite() { low / 1.3 } else { 1.0 },
        y_hi: high * 1.3,
    };
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<?xml version="1.0" encoding="UTF-8"?>
<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="Helvetica, Arial, sans-serif" font-size="13">
<rect width="{W}" height="{H}" fill="white"/>"#
    );
    grid_and_ticks(&mut s, &ax);
    for (k, pts) in series.iter().enumerate() {
        band(&mut s, &ax, pts, COLOURS[k % COLOURS.len()]);
    }
    hline(
        &mut s,
        &ax,
        cap as f64,
        "#888",
        "2 3",
        &format!("cap {cap}: runs that hit it count as {cap}"),
    );
    if let Some(o) = oracle {
        hline(&mut s, &ax, o, RED, "7 4", "");
    }
    for (k, pts) in series.iter().enumerate() {
        line(&mut s, &ax, pts, COLOURS[k % COLOURS.len()]);
    }
    frame(
        &mut s,
        if trained {
            "training manipulations"
        } else {
            "new distinct actions learned"
        },
    );
    legend(&mut s, curves, oracle, ax.py(cap as f64) + 26.0);
    s += "</svg>\n";
    s
}

fn band(s: &mut String, ax: &Axes, pts: &[(f64, f64, f64)], colour: &str) {
    let upper = pts.iter().map(|p| (ax.px(p.0), ax.py(p.1 + p.2)));
    let lower = pts.iter().rev().map(|p| (ax.px(p.0), ax.py(p.1 - p.2)));
    let xy: Vec<String> = upper.chain(lower).map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
    let _ = writeln!(
        s,
        r#"<polygon class="band" points="{}" fill="{colour}" fill-opacity="0.18" stroke="none"/>"#,
        xy.join(" ")
    );
}

fn line(s: &mut String, ax: &Axes, pts: &[(f64, f64, f64)], colour: &str) {
    let xy: Vec<String> = pts.iter().map(|p| format!("{:.1},{:.1}", ax.px(p.0), ax.py(p.1))).collect();
    let _ = writeln!(
        s,
        r#"<polyline class="mean" points="{}" fill="none" stroke="{colour}" stroke-width="2"/>"#,
        xy.join(" ")
    );
}

fn frame(s: &mut String, x_label: &str) {
    let (pw, ph) = (W - LEFT - RIGHT, H - TOP - BOTTOM);
    let (cx, cy) = (LEFT + pw / 2.0, TOP + ph / 2.0);
    let _ = writeln!(
        s,
        r#"<rect x="{LEFT}" y="{TOP}" width="{pw}" height="{ph}" fill="none" stroke="black"/>
<text x="{cx}" y="{:.1}" text-anchor="middle">{x_label}</text>
<text x="20" y="{cy}" text-anchor="middle" transform="rotate(-90 20 {cy})">manipulations per square (log scale)</text>"#,
        H - 16.0
    );
}

fn legend(s: &mut String, curves: &[AgentCurve], oracle: Option<f64>, y0: f64) {
    let seeds = curves.first().and_then(|c| c.rows.first()).map_or(0, |r| r.seeds);
    let spread = if seeds > 1 { "± 1 s.d. over seeds" } else { "± 1 s.d. over runs" };
    let items: Vec<(String, String)> = curves
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let col = COLOURS[k % COLOURS.len()];
            (
                format!(r#"<rect x="0" y="-6" width="24" height="12" fill="{col}" fill-opacity="0.18"/><line x1="0" y1="0" x2="24" y2="0" stroke="{col}" stroke-width="2"/>"#),
                format!("{} agent, mean over {seeds} seed{} ({spread})", c.agent.name(), if seeds == 1 { "" } else { "s" }),
            )
        })
        .collect();
    super::svg::legend_box(s, items, oracle, y0, 360.0);
}

#[cfg(test)]
mod tests {
    use super::super::compare::curve_of;
    use super::super::svg::tests::report;
    use super::plot;
    use crate::config::agent_kind::AgentKind;

    #[test]
    fn compare_svg_is_unchanged() {
        let (a, b) = (report(3, 1.0), report(3, 0.4));
        let curves = [curve_of(AgentKind::Paper, &a), curve_of(AgentKind::Model, &b)];
        let oracle = a.oracle_stats().map(|o| o.mean);
        for (name, trained, oracle) in [("new_actions_oracle", false, oracle), ("trained", true, None)] {
            let svg = plot(&curves, oracle, a.protocol.cap, trained);
            assert!(svg.ends_with("</svg>\n"), "{svg}");
            insta::assert_snapshot!(name, svg);
        }
        insta::assert_snapshot!("empty", plot(&[], None, 300, false));
    }
}
