//! curve.svg, written by hand: the learning curve on a log axis with its error band, the oracle
//! line, the cap and a legend. Plain SVG text with a generic font family: no font files, no
//! system libraries, no extra crates. The drawing (`document` and its parts) is shared with the
//! comparison plot (svg_compare.rs).

use super::stats::Row;
use std::fmt::Write as _;

const W: f64 = 720.0;
const H: f64 = 460.0;
const LEFT: f64 = 78.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 20.0;
const BOTTOM: f64 = 58.0;
const BLUE: &str = "#1f5fa8";
const RED: &str = "#c0392b";

/// (x, mean, band half-width) of one point of a curve.
pub(super) type Pt = (f64, f64, f64);

/// One curve to draw: its points, colour, band opacity, and whether each point gets a dot.
pub(super) struct Series {
    /// The points, in x order.
    pub(super) pts: Vec<Pt>,
    /// Line, dot and band colour.
    pub(super) colour: &'static str,
    /// The band's fill opacity.
    pub(super) opacity: f64,
    /// A dot at each point.
    pub(super) dots: bool,
}

/// A legend: (mark, text) items before the oracle's, and its width, px.
pub(super) struct Legend {
    /// (SVG mark drawn at the origin, text) per item.
    pub(super) items: Vec<(String, String)>,
    /// Width, px.
    pub(super) width: f64,
}

/// The yardsticks' levels drawn across a plot, when they ran.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Yardsticks {
    /// The one-step oracle's mean per square.
    pub oracle: Option<f64>,
    /// The optimal policy's mean per square.
    pub optimal: Option<f64>,
}

impl Yardsticks {
    /// The levels that ran.
    fn levels(&self) -> impl Iterator<Item = f64> + Clone {
        self.oracle.into_iter().chain(self.optimal)
    }
}

/// Near-black: the optimal policy's line (the agents' colours are blue, green, purple, orange).
const INK: &str = "#222";

/// Maps data to pixels: linear x, log10 y.
struct Axes {
    x_max: f64,
    y_lo: f64,
    y_hi: f64,
}

impl Axes {
    /// The axes that hold every point with its band, the oracle and the cap (a margin of 1.3 on
    /// the log axis; y from 1 when nothing is positive).
    fn fit<'a>(pts: impl Iterator<Item = &'a Pt> + Clone, marks: &Yardsticks, cap: usize) -> Self {
        let low = pts
            .clone()
            .flat_map(|p| [p.1 - p.2, p.1])
            .chain(marks.levels())
            .filter(|v| *v > 0.0)
            .fold(f64::INFINITY, f64::min);
        let high = pts.clone().map(|p| p.1 + p.2).fold(cap as f64, f64::max);
        Self {
            x_max: pts.map(|p| p.0).fold(1.0, f64::max),
            y_lo: if low.is_finite() { low / 1.3 } else { 1.0 },
            y_hi: high * 1.3,
        }
    }

    /// The pixel column of `x`.
    fn px(&self, x: f64) -> f64 {
        LEFT + (W - LEFT - RIGHT) * x / self.x_max
    }

    /// The pixel row of `y`; values below the range (0 and less too) at its bottom.
    fn py(&self, y: f64) -> f64 {
        let t = (y.max(self.y_lo).log10() - self.y_lo.log10()) / (self.y_hi.log10() - self.y_lo.log10());
        H - BOTTOM - (H - TOP - BOTTOM) * t
    }

    /// 1-2-5 ticks inside the y range.
    fn y_ticks(&self) -> Vec<f64> {
        let (lo, hi) = (self.y_lo.log10().floor() as i32, self.y_hi.log10().ceil() as i32);
        (lo..=hi)
            .flat_map(|e| [1.0, 2.0, 5.0].map(|m| m * 10f64.powi(e)))
            .filter(|v| (self.y_lo..=self.y_hi).contains(v))
            .collect()
    }

    /// A round x step giving at most ten intervals.
    fn x_step(&self) -> f64 {
        let raw = self.x_max / 10.0;
        let mag = 10f64.powf(raw.log10().floor());
        [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(mag * 10.0)
    }
}

/// The plot as an SVG document.
pub fn plot(rows: &[Row], marks: &Yardsticks, cap: usize) -> String {
    let curve = Series {
        pts: rows.iter().map(|r| (r.new_actions as f64, r.all.mean, r.band())).collect(),
        colour: BLUE,
        opacity: 0.2,
        dots: true,
    };
    document(&[curve], marks, cap, "new distinct actions learned", legend(rows))
}

/// The learned curve's line and band, and what the band spans.
fn legend(rows: &[Row]) -> Legend {
    let (seeds, runs) = rows.first().map_or((0, 0), |r| (r.seeds, r.all.runs));
    let items = vec![
        (
            format!(r#"<line x1="0" y1="0" x2="24" y2="0" stroke="{BLUE}" stroke-width="2"/>"#),
            format!("learned agent, mean of {runs} runs ({})", seeds_text(seeds)),
        ),
        (
            format!(r#"<rect x="0" y="-6" width="24" height="12" fill="{BLUE}" fill-opacity="0.2"/>"#),
            spread(seeds).to_string(),
        ),
    ];
    Legend { items, width: 330.0 }
}

/// What the band spans for `seeds` seeds.
pub(super) fn spread(seeds: usize) -> &'static str {
    if seeds > 1 { "± 1 s.d. over seeds" } else { "± 1 s.d. over runs" }
}

/// "1 seed", "3 seeds".
pub(super) fn seeds_text(seeds: usize) -> String {
    format!("{seeds} seed{}", if seeds == 1 { "" } else { "s" })
}

/// A whole plot: every band under the cap and oracle lines, every curve over them, the frame
/// with `x_label`, and the legend.
pub(super) fn document(series: &[Series], marks: &Yardsticks, cap: usize, x_label: &str, legend: Legend) -> String {
    let ax = Axes::fit(series.iter().flat_map(|c| &c.pts), marks, cap);
    let mut s = header();
    grid_and_ticks(&mut s, &ax);
    for c in series {
        band(&mut s, &ax, c);
    }
    hline(
        &mut s,
        &ax,
        cap as f64,
        "#888",
        "2 3",
        &format!("cap {cap}: runs that hit it count as {cap}"),
    );
    if let Some(o) = marks.oracle {
        hline(&mut s, &ax, o, RED, "7 4", "");
    }
    if let Some(o) = marks.optimal {
        hline(&mut s, &ax, o, INK, "2 3", "");
    }
    for c in series {
        line(&mut s, &ax, c);
    }
    frame(&mut s, x_label);
    // Below the cap line, where the curves have left after the first points.
    legend_box(&mut s, legend, marks, ax.py(cap as f64) + 26.0);
    s += "</svg>\n";
    s
}

/// The XML declaration, the <svg> element and its white background.
fn header() -> String {
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="Helvetica, Arial, sans-serif" font-size="13">
<rect width="{W}" height="{H}" fill="white"/>
"#
    )
}

/// The grid lines with their tick labels: 1-2-5 on y, a round step on x.
fn grid_and_ticks(s: &mut String, ax: &Axes) {
    let (x0, x1, y0, y1) = (LEFT, W - RIGHT, TOP, H - BOTTOM);
    for v in ax.y_ticks() {
        let y = ax.py(v);
        let _ = writeln!(
            s,
            r##"<line x1="{x0}" y1="{y:.1}" x2="{x1}" y2="{y:.1}" stroke="#e4e4e4"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
            x0 - 6.0,
            y + 4.5,
            tick_label(v, 10f64.powf(v.log10().floor()))
        );
    }
    let step = ax.x_step();
    // Each tick is k × step, not a running sum: 0.1 added three times labels 0.30000000000000004.
    for k in 0..=((ax.x_max + 1e-9) / step).floor() as usize {
        let v = k as f64 * step;
        let x = ax.px(v);
        let _ = writeln!(
            s,
            r##"<line x1="{x:.1}" y1="{y0}" x2="{x:.1}" y2="{y1}" stroke="#e4e4e4"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
            y1 + 18.0,
            tick_label(v, step)
        );
    }
}

/// A tick value with as many decimals as its step has (none from a step of 1 up).
fn tick_label(v: f64, step: f64) -> String {
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    format!("{v:.decimals$}")
}

/// The band of mean ± half-width: along the top, back along the bottom.
fn band(s: &mut String, ax: &Axes, c: &Series) {
    let upper = c.pts.iter().map(|p| (ax.px(p.0), ax.py(p.1 + p.2)));
    let lower = c.pts.iter().rev().map(|p| (ax.px(p.0), ax.py(p.1 - p.2)));
    let xy: Vec<String> = upper.chain(lower).map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
    let _ = writeln!(
        s,
        r#"<polygon class="band" points="{}" fill="{}" fill-opacity="{}" stroke="none"/>"#,
        xy.join(" "),
        c.colour,
        c.opacity
    );
}

/// The line through the means, with a dot at each when the series asks for them.
fn line(s: &mut String, ax: &Axes, c: &Series) {
    let xy: Vec<(f64, f64)> = c.pts.iter().map(|p| (ax.px(p.0), ax.py(p.1))).collect();
    let points: Vec<String> = xy.iter().map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
    let _ = writeln!(
        s,
        r#"<polyline class="mean" points="{}" fill="none" stroke="{}" stroke-width="2"/>"#,
        points.join(" "),
        c.colour
    );
    for (x, y) in xy.iter().filter(|_| c.dots) {
        let _ = writeln!(s, r#"<circle cx="{x:.1}" cy="{y:.1}" r="2.5" fill="{}"/>"#, c.colour);
    }
}

/// A dashed line across the plot at `v`, labelled above its left end unless `label` is empty.
fn hline(s: &mut String, ax: &Axes, v: f64, colour: &str, dash: &str, label: &str) {
    let y = ax.py(v);
    let _ = writeln!(
        s,
        r#"<line x1="{LEFT}" y1="{y:.1}" x2="{}" y2="{y:.1}" stroke="{colour}" stroke-width="1.5" stroke-dasharray="{dash}"/>"#,
        W - RIGHT
    );
    if !label.is_empty() {
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" fill="{colour}" font-size="11">{label}</text>"#,
            LEFT + 6.0,
            y - 4.0
        );
    }
}

/// The plot's frame and its axis labels.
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

/// Draws the legend, the yardsticks' dashed lines last when they ran, at the plot's top right
/// from `y0`.
fn legend_box(s: &mut String, legend: Legend, marks: &Yardsticks, y0: f64) {
    let Legend { mut items, width } = legend;
    if let Some(o) = marks.oracle {
        items.push((
            format!(r#"<line x1="0" y1="0" x2="24" y2="0" stroke="{RED}" stroke-width="1.5" stroke-dasharray="7 4"/>"#),
            format!("oracle planner (knows the model): {o:.1}"),
        ));
    }
    if let Some(o) = marks.optimal {
        items.push((
            format!(r#"<line x1="0" y1="0" x2="24" y2="0" stroke="{INK}" stroke-width="1.5" stroke-dasharray="2 3"/>"#),
            format!("optimal policy (value iteration): {o:.1}"),
        ));
    }
    let x = W - RIGHT - width;
    let _ = writeln!(
        s,
        r##"<g class="legend"><rect x="{:.1}" y="{:.1}" width="{:.0}" height="{:.1}" fill="white" fill-opacity="0.9" stroke="#aaa"/>"##,
        x - 8.0,
        y0 - 12.0,
        width - 8.0,
        20.0 * items.len() as f64 + 6.0
    );
    for (k, (mark, text)) in items.iter().enumerate() {
        let y = y0 + 20.0 * k as f64;
        let _ = writeln!(
            s,
            r#"<g transform="translate({x:.1} {y:.1})">{mark}</g><text x="{:.1}" y="{:.1}">{text}</text>"#,
            x + 32.0,
            y + 4.5
        );
    }
    s.push_str("</g>\n");
}

#[cfg(test)]
/// Fixed bench inputs for the plots' snapshots (shared with svg_compare's).
pub(super) mod tests {
    use super::super::protocol::{Point, Protocol, SeedCurve};
    use super::super::report::Report;
    use super::{plot, tick_label};

    /// Tick labels are the round numbers they stand for, not float sums.
    #[test]
    fn tick_labels_are_round() {
        assert_eq!(tick_label(3.0 * 0.1, 0.1), "0.3");
        assert_eq!(tick_label(0.15, 0.05), "0.15");
        assert_eq!(tick_label(400.0, 100.0), "400");
        assert_eq!(tick_label(2.0, 1.0), "2");
        assert_eq!(tick_label(0.002, 0.001), "0.002");
    }

    /// A bench of `seeds` made-up but fixed seeds, `slow` scaling every run: runs at the cap, a
    /// band wider than the mean early on, an oracle.
    pub(in crate::bench) fn report(seeds: u64, slow: f64) -> Report {
        let protocol = Protocol {
            side_nm: 10.0,
            every: 50,
            max_actions: 250,
            runs: 4,
            cap: 300,
            imaging: None,
        };
        let curves = (0..seeds).map(|s| seed_curve(&protocol, s, slow)).collect();
        Report {
            protocol,
            curves,
            oracle: Some(vec![super::super::yardstick::SeedRuns {
                seed: 0,
                runs: vec![9, 12, 15, 11],
            }]),
            optimal: None,
            optimal_expected: None,
            wall_s: 3.0,
            threads: 2,
        }
    }

    /// One seed's curve of `report`.
    fn seed_curve(p: &Protocol, seed: u64, slow: f64) -> SeedCurve {
        let point = |k: usize, n: usize| Point {
            new_actions: n,
            runs: (0..p.runs as u64).map(|r| run(seed, k, r, slow).min(p.cap)).collect(),
            trained: n * 3 + seed as usize * 7,
            distinct: n,
            instrument: None,
        };
        SeedCurve {
            seed,
            points: p.points().into_iter().enumerate().map(|(k, n)| point(k, n)).collect(),
            train_manipulations: 1000,
            train_s: 1.0,
            learn_s: 0.5,
            validate_s: 0.25,
            alarms: 0,
        }
    }

    /// Manipulations of run `r` at point `k`: falling with `k`, spread by seed and run.
    fn run(seed: u64, k: usize, r: u64, slow: f64) -> usize {
        let spread = 1.0 + 0.6 * ((seed * 7 + r * 3 + k as u64) % 5) as f64;
        (slow * 250.0 / (1.0 + k as f64) * spread) as usize
    }

    #[test]
    fn curve_svg_is_unchanged() {
        for (name, seeds, oracle) in [("three_seeds_oracle", 3, true), ("one_seed", 1, false)] {
            let r = report(seeds, 1.0);
            let o = r.oracle_stats().map(|o| o.mean).filter(|_| oracle);
            let svg = plot(&r.rows(), &super::Yardsticks { oracle: o, optimal: None }, r.protocol.cap);
            assert!(svg.ends_with("</svg>\n"), "{svg}");
            insta::assert_snapshot!(name, svg);
        }
        insta::assert_snapshot!("empty", plot(&[], &super::Yardsticks::default(), 300));
    }
}
