//! curve.svg, written by hand: the learning curve on a log axis with its error band, the oracle
//! line, the cap and a legend. Plain SVG text with a generic font family: no font files, no
//! system libraries, no extra crates.

use super::stats::Row;
use std::fmt::Write as _;

pub(super) const W: f64 = 720.0;
pub(super) const H: f64 = 460.0;
pub(super) const LEFT: f64 = 78.0;
pub(super) const RIGHT: f64 = 20.0;
pub(super) const TOP: f64 = 20.0;
pub(super) const BOTTOM: f64 = 58.0;
const BLUE: &str = "#1f5fa8";
pub(super) const RED: &str = "#c0392b";

/// Maps data to pixels: linear x, log10 y.
pub(super) struct Axes {
    pub(super) x_max: f64,
    pub(super) y_lo: f64,
    pub(super) y_hi: f64,
}

impl Axes {
    pub(super) fn px(&self, x: f64) -> f64 {
        LEFT + (W - LEFT - RIGHT) * x / self.x_max
    }

    pub(super) fn py(&self, y: f64) -> f64 {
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

/// The axes that hold the curve, its band, the oracle and the cap.
fn axes(rows: &[Row], oracle: Option<f64>, cap: usize) -> Axes {
    let lows = rows.iter().map(|r| r.all.mean - r.band()).chain(oracle);
    let low = lows
        .chain(rows.iter().map(|r| r.all.mean))
        .filter(|v| *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let high = rows.iter().map(|r| r.all.mean + r.band()).fold(cap as f64, f64::max);
    Axes {
        x_max: rows.last().map_or(1, |r| r.new_actions.max(1)) as f64,
        y_lo: if low.is_finite() { low / 1.3 } else { 1.0 },
        y_hi: high * 1.3,
    }
}

/// The plot as an SVG document.
pub fn plot(rows: &[Row], oracle: Option<f64>, cap: usize) -> String {
    let ax = axes(rows, oracle, cap);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<?xml version="1.0" encoding="UTF-8"?>
<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="Helvetica, Arial, sans-serif" font-size="13">
<rect width="{W}" height="{H}" fill="white"/>"#
    );
    grid_and_ticks(&mut s, &ax);
    band(&mut s, &ax, rows);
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
    curve(&mut s, &ax, rows);
    frame_and_labels(&mut s);
    // Below the cap line, where the curve has left after the first points.
    legend(&mut s, rows, oracle, ax.py(cap as f64) + 26.0);
    s += "</svg>\n";
    s
}

pub(super) fn grid_and_ticks(s: &mut String, ax: &Axes) {
    let (x0, x1, y0, y1) = (LEFT, W - RIGHT, TOP, H - BOTTOM);
    for v in ax.y_ticks() {
        let y = ax.py(v);
        let _ = writeln!(
            s,
            r##"<line x1="{x0}" y1="{y:.1}" x2="{x1}" y2="{y:.1}" stroke="#e4e4e4"/><text x="{:.1}" y="{:.1}" text-anchor="end">{v}</text>"##,
            x0 - 6.0,
            y + 4.5
        );
    }
    let step = ax.x_step();
    let mut v = 0.0;
    while v <= ax.x_max + 1e-9 {
        let x = ax.px(v);
        let _ = writeln!(
            s,
            r##"<line x1="{x:.1}" y1="{y0}" x2="{x:.1}" y2="{y1}" stroke="#e4e4e4"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{v}</text>"##,
            y1 + 18.0
        );
        v += step;
    }
}

fn band(s: &mut String, ax: &Axes, rows: &[Row]) {
    let upper = rows.iter().map(|r| (ax.px(r.new_actions as f64), ax.py(r.all.mean + r.band())));
    let lower = rows.iter().rev().map(|r| (ax.px(r.new_actions as f64), ax.py(r.all.mean - r.band())));
    let pts: Vec<String> = upper.chain(lower).map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
    let _ = writeln!(
        s,
        r#"<polygon class="band" points="{}" fill="{BLUE}" fill-opacity="0.2" stroke="none"/>"#,
        pts.join(" ")
    );
}

fn curve(s: &mut String, ax: &Axes, rows: &[Row]) {
    let pts: Vec<String> = rows
        .iter()
        .map(|r| format!("{:.1},{:.1}", ax.px(r.new_actions as f64), ax.py(r.all.mean)))
        .collect();
    let _ = writeln!(
        s,
        r#"<polyline class="mean" points="{}" fill="none" stroke="{BLUE}" stroke-width="2"/>"#,
        pts.join(" ")
    );
    for p in &pts {
        let (x, y) = p.split_once(',').unwrap_or(("0", "0"));
        let _ = writeln!(s, r#"<circle cx="{x}" cy="{y}" r="2.5" fill="{BLUE}"/>"#);
    }
}

pub(super) fn hline(s: &mut String, ax: &Axes, v: f64, colour: &str, dash: &str, label: &str) {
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

fn frame_and_labels(s: &mut String) {
    let (pw, ph) = (W - LEFT - RIGHT, H - TOP - BOTTOM);
    let (cx, cy) = (LEFT + pw / 2.0, TOP + ph / 2.0);
    let _ = writeln!(
        s,
        r#"<rect x="{LEFT}" y="{TOP}" width="{pw}" height="{ph}" fill="none" stroke="black"/>
<text x="{cx}" y="{:.1}" text-anchor="middle">new distinct actions learned</text>
<text x="20" y="{cy}" text-anchor="middle" transform="rotate(-90 20 {cy})">manipulations per square (log scale)</text>"#,
        H - 16.0
    );
}

fn legend(s: &mut String, rows: &[Row], oracle: Option<f64>, y0: f64) {
    let (seeds, runs) = rows.first().map_or((0, 0), |r| (r.seeds, r.all.runs));
    let spread = if seeds > 1 { "± 1 s.d. over seeds" } else { "± 1 s.d. over runs" };
    let items = vec![
        (
            format!(r#"<line x1="0" y1="0" x2="24" y2="0" stroke="{BLUE}" stroke-width="2"/>"#),
            format!("learned agent, mean of {runs} runs ({seeds} seed{})", if seeds == 1 { "" } else { "s" }),
        ),
        (
            format!(r#"<rect x="0" y="-6" width="24" height="12" fill="{BLUE}" fill-opacity="0.2"/>"#),
            spread.to_string(),
        ),
    ];
    legend_box(s, items, oracle, y0, 330.0);
}

/// Draws a legend of (mark, text) items, the oracle's dashed line last when it ran, `width` px
/// wide at the plot's top right from `y0` (shared with the comparison plot).
pub(super) fn legend_box(s: &mut String, mut items: Vec<(String, String)>, oracle: Option<f64>, y0: f64, width: f64) {
    if let Some(o) = oracle {
        items.push((
            format!(r#"<line x1="0" y1="0" x2="24" y2="0" stroke="{RED}" stroke-width="1.5" stroke-dasharray="7 4"/>"#),
            format!("oracle planner (knows the model): {o:.1}"),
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
pub(super) mod tests {
    use super::super::protocol::{Point, Protocol, SeedCurve};
    use super::super::report::Report;
    use super::plot;

    /// A bench of `seeds` made-up but fixed seeds, `slow` scaling every run: runs at the cap, a
    /// band wider than the mean early on, an oracle.
    pub(in crate::bench) fn report(seeds: u64, slow: f64) -> Report {
        let protocol = Protocol {
            side_nm: 10.0,
            every: 50,
            max_actions: 250,
            runs: 4,
            cap: 300,
        };
        let curves = (0..seeds).map(|s| seed_curve(&protocol, s, slow)).collect();
        Report {
            protocol,
            curves,
            oracle: Some(vec![9, 12, 15, 11]),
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
        };
        SeedCurve {
            seed,
            points: p.points().into_iter().enumerate().map(|(k, n)| point(k, n)).collect(),
            train_manipulations: 1000,
            train_s: 1.0,
            learn_s: 0.5,
            validate_s: 0.25,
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
            let svg = plot(&r.rows(), o, r.protocol.cap);
            assert!(svg.ends_with("</svg>\n"), "{svg}");
            insta::assert_snapshot!(name, svg);
        }
        insta::assert_snapshot!("empty", plot(&[], None, 300));
    }
}
