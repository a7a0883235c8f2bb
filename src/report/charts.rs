//! The report's charts: manipulations per goal (or per move of a build) with their mean, the
//! reward and distance-to-goal traces over the manipulations, and the instrument time they took.
//! Long traces are drawn as bins (the band from the lowest to the highest value, the line through
//! the means) so a night of 100 000 manipulations stays a small file.

use super::run_data::RunData;
use crate::figure::axes::{Plot, Span};
use crate::figure::canvas::{Anchor, Canvas, Paint, Rgb};

/// A chart's size, px.
pub const SIZE: (f64, f64) = (640.0, 300.0);
/// Most points drawn one by one; beyond, bins.
const MAX_POINTS: usize = 1500;
const BLUE: Rgb = Rgb(31, 95, 168);
const RED: Rgb = Rgb(192, 57, 43);
const GREEN: Rgb = Rgb(0, 150, 60);
const ORANGE: Rgb = Rgb(230, 126, 34);

/// The plotting box of a chart of [`SIZE`] over the given ranges.
fn plot(x: Span, y: Span) -> Plot {
    Plot {
        left: 64.0,
        top: 30.0,
        width: SIZE.0 - 84.0,
        height: SIZE.1 - 80.0,
        x,
        y,
        whole_x: false,
    }
}

/// One bar of the per-goal chart: its count and whether it reached its goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bar {
    /// Manipulations.
    pub manipulations: f64,
    /// Reached its goal or site.
    pub reached: bool,
}

/// Manipulations per goal reached (a run) or per move (a build: every move, those that did not
/// reach their site in red).
pub fn bars(d: &RunData) -> Vec<Bar> {
    let moves = d.build.as_ref().and_then(|b| b["moves"].as_array().cloned());
    match moves {
        Some(moves) => moves
            .iter()
            .map(|m| Bar {
                manipulations: m["manipulations"].as_f64().unwrap_or(0.0),
                reached: m["reached"].as_bool().unwrap_or(false),
            })
            .collect(),
        None => d
            .reached
            .iter()
            .map(|r| Bar {
                manipulations: r.manipulations as f64,
                reached: true,
            })
            .collect(),
    }
}

/// The mean of the bars that reached their goal.
pub fn mean_reached(bars: &[Bar]) -> Option<f64> {
    let r: Vec<f64> = bars.iter().filter(|b| b.reached).map(|b| b.manipulations).collect();
    (!r.is_empty()).then(|| r.iter().sum::<f64>() / r.len() as f64)
}

/// Manipulations per goal against goal number, with the mean.
pub fn per_goal(c: &mut dyn Canvas, bars: &[Bar], build: bool) {
    let (what, x_title) = if build {
        ("manipulations per move", "move")
    } else {
        ("manipulations per goal", "goal")
    };
    let x = Span {
        lo: 0.5,
        hi: bars.len().max(1) as f64 + 0.5,
    };
    let y = if bars.is_empty() {
        Span { lo: 0.0, hi: 10.0 }
    } else {
        Span::of(bars.iter().map(|b| b.manipulations), Some(0.0))
    };
    let p = Plot { whole_x: true, ..plot(x, y) };
    p.draw_axes(c, x_title, what, true);
    if bars.is_empty() {
        let none = if build { "no move yet" } else { "no goal reached yet" };
        c.text((p.left + p.width / 2.0, p.top + p.height / 2.0), 14.0, Anchor::Middle, Rgb::GREY, none);
    }
    let w = (p.width / x.hi / 1.6).clamp(1.0, 24.0);
    c.begin_group("bars");
    for (i, b) in bars.iter().enumerate() {
        let (px, top) = (p.px(i as f64 + 1.0), p.py(b.manipulations));
        let colour = if b.reached { BLUE } else { RED };
        c.rect(
            px - w / 2.0,
            top,
            w,
            p.py(0.0) - top,
            &Paint::fill(colour).class(if b.reached { "reached" } else { "not-reached" }),
        );
    }
    c.end_group();
    if let Some(m) = mean_reached(bars) {
        let py = p.py(m);
        c.line((p.left, py), (p.left + p.width, py), &Paint::stroke(Rgb(230, 126, 34), 2.0).class("mean"));
        c.text((p.left + p.width - 4.0, py - 5.0), 11.0, Anchor::End, Rgb::BLACK, &format!("mean {m:.1}"));
    }
}

/// A trace of `ys` over `xs` in `colour` with the axis titles.
pub fn trace(c: &mut dyn Canvas, xs: &[f64], ys: &[f64], colour: Rgb, titles: (&str, &str)) {
    let x = Span::of(xs.iter().copied(), None);
    let y = Span::of(ys.iter().copied(), Some(0.0));
    let p = plot(x, y);
    p.draw_axes(c, titles.0, titles.1, true);
    c.begin_group("trace");
    if xs.len() <= MAX_POINTS {
        let pts: Vec<(f64, f64)> = xs.iter().zip(ys).map(|(&x, &y)| (p.px(x), p.py(y))).collect();
        c.polyline(&pts, &Paint::stroke(colour, 1.2));
    } else {
        let bins = binned(xs, ys, MAX_POINTS / 2);
        let mut band: Vec<(f64, f64)> = bins.iter().map(|b| (p.px(b.0), p.py(b.3))).collect();
        band.extend(bins.iter().rev().map(|b| (p.px(b.0), p.py(b.2))));
        c.polygon(&band, &Paint::fill(colour).opacity(0.25));
        let means: Vec<(f64, f64)> = bins.iter().map(|b| (p.px(b.0), p.py(b.1))).collect();
        c.polyline(&means, &Paint::stroke(colour, 1.2));
    }
    c.end_group();
    if ys.iter().any(|v| *v < 0.0) {
        c.line((p.left, p.py(0.0)), (p.left + p.width, p.py(0.0)), &Paint::stroke(Rgb::GREY, 1.0));
    }
}

/// `n` bins of equal count: (mean x, mean y, min y, max y) each.
fn binned(xs: &[f64], ys: &[f64], n: usize) -> Vec<(f64, f64, f64, f64)> {
    let size = xs.len().div_ceil(n.max(1)).max(1);
    xs.chunks(size)
        .zip(ys.chunks(size))
        .map(|(x, y)| {
            let k = x.len() as f64;
            let (lo, hi) = y.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
            (x.iter().sum::<f64>() / k, y.iter().sum::<f64>() / k, lo, hi)
        })
        .collect()
}

/// The reward trace.
pub fn rewards(c: &mut dyn Canvas, d: &RunData) {
    let xs: Vec<f64> = d.steps.iter().map(|s| s.n as f64).collect();
    let ys: Vec<f64> = d.steps.iter().map(|s| s.reward).collect();
    trace(c, &xs, &ys, GREEN, ("manipulation", "reward"));
}

/// The distance-to-goal trace.
pub fn distances(c: &mut dyn Canvas, d: &RunData) {
    let xs: Vec<f64> = d.steps.iter().map(|s| s.n as f64).collect();
    let ys: Vec<f64> = d.steps.iter().map(|s| s.d_after_nm).collect();
    trace(c, &xs, &ys, BLUE, ("manipulation", "distance to goal (nm)"));
}

/// Whether the journal has instrument time to show (records from before it was kept have none).
pub fn has_instrument_time(d: &RunData) -> bool {
    d.steps.iter().any(|s| seconds(s.instrument_s) > 0.0)
}

/// Longest instrument time one record may carry, s (a year: beyond it the record is damaged).
const MAX_RECORD_S: f64 = 3.2e7;

/// A record's time as drawn and summed: a negative, non-finite or impossibly long one counts as 0.
pub fn seconds(v: f64) -> f64 {
    if (0.0..=MAX_RECORD_S).contains(&v) { v } else { 0.0 }
}

/// The journal's instrument time and imaging time in all, s (imaging never above the total).
pub fn instrument_totals(d: &RunData) -> (f64, f64) {
    d.steps.iter().fold((0.0, 0.0), |(t, i), s| {
        let (total, imaging) = (seconds(s.instrument_s), seconds(s.imaging_s));
        (t + total.max(imaging), i + imaging)
    })
}

/// Instrument time summed over the manipulations, h: imaging (orange) under the rest (blue),
/// stacked, so the top edge is the total.
pub fn instrument_time(c: &mut dyn Canvas, d: &RunData) {
    let (mut imaging, mut total) = (0.0, 0.0);
    let mut pts: Vec<(f64, f64, f64)> = vec![(d.steps.first().map_or(0.0, |s| s.n as f64 - 1.0), 0.0, 0.0)];
    for s in &d.steps {
        let im = seconds(s.imaging_s);
        imaging += im / 3600.0;
        total += seconds(s.instrument_s).max(im) / 3600.0;
        pts.push((s.n as f64, imaging, total));
    }
    // Cumulative sums only grow: every k-th point (and the last) draws the same curve.
    let k = pts.len().div_ceil(MAX_POINTS).max(1);
    let last = *pts.last().unwrap_or(&(0.0, 0.0, 0.0));
    let mut pts: Vec<_> = pts.into_iter().step_by(k).collect();
    if pts.last() != Some(&last) {
        pts.push(last);
    }
    let p = plot(Span::of(pts.iter().map(|q| q.0), None), Span::of(pts.iter().map(|q| q.2), Some(0.0)));
    p.draw_axes(c, "manipulation", "instrument time (h)", true);
    let area = |lo: &dyn Fn(&(f64, f64, f64)) -> f64, hi: &dyn Fn(&(f64, f64, f64)) -> f64| -> Vec<(f64, f64)> {
        let mut a: Vec<(f64, f64)> = pts.iter().map(|q| (p.px(q.0), p.py(hi(q)))).collect();
        a.extend(pts.iter().rev().map(|q| (p.px(q.0), p.py(lo(q)))));
        a
    };
    c.begin_group("time");
    c.polygon(&area(&|_| 0.0, &|q| q.1), &Paint::fill(ORANGE).opacity(0.8).class("imaging"));
    c.polygon(&area(&|q| q.1, &|q| q.2), &Paint::fill(BLUE).opacity(0.6).class("other"));
    c.end_group();
    let (x, y) = (p.left + 8.0, p.top + 14.0);
    let share = if last.2 > 0.0 { 100.0 * last.1 / last.2 } else { 0.0 };
    for (i, (colour, label)) in [
        (ORANGE, format!("imaging ({share:.0} %)")),
        (BLUE, "manipulation, moves, waits".to_string()),
    ]
    .iter()
    .enumerate()
    {
        let yy = y + 16.0 * i as f64;
        c.rect(x, yy - 9.0, 10.0, 10.0, &Paint::fill(*colour));
        c.text((x + 15.0, yy), 11.0, Anchor::Start, Rgb::BLACK, label);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_keep_the_extremes_and_the_mean() {
        let xs: Vec<f64> = (0..10).map(f64::from).collect();
        let ys = [1.0, 5.0, 3.0, 3.0, 0.0, 4.0, 2.0, 2.0, 2.0, 8.0];
        let b = binned(&xs, &ys, 2);
        assert_eq!(b, [(2.0, 2.4, 0.0, 5.0), (7.0, 3.6, 2.0, 8.0)]);
        let bars = [
            Bar {
                manipulations: 10.0,
                reached: true,
            },
            Bar {
                manipulations: 99.0,
                reached: false,
            },
            Bar {
                manipulations: 20.0,
                reached: true,
            },
        ];
        assert_eq!(mean_reached(&bars), Some(15.0), "only moves that reached count");
        assert_eq!(mean_reached(&bars[1..2]), None);
    }
}
