//! Rewards: recent rewards with a moving mean, manipulations per goal (the learning curve),
//! and a one-line strip for the compact layout.

use crate::ui::app::App;
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Color;
use ratatui::symbols;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Sparkline};

/// Window of the moving mean, manipulations.
const MEAN_WINDOW: usize = 20;

/// Moving mean over a trailing window (shorter at the start).
pub fn moving_mean(xs: &[f32], window: usize) -> Vec<f64> {
    let mut sum = 0.0f64;
    xs.iter()
        .enumerate()
        .map(|(i, &x)| {
            sum += f64::from(x);
            if i >= window {
                sum -= f64::from(xs[i - window]);
            }
            sum / (i + 1).min(window) as f64
        })
        .collect()
}

fn range(ys: impl Iterator<Item = f64>) -> [f64; 2] {
    let (lo, hi) = ys.fold((f64::MAX, f64::MIN), |(lo, hi), y| (lo.min(y), hi.max(y)));
    if lo > hi {
        [0.0, 1.0]
    } else if hi - lo < 1e-9 {
        [lo - 0.5, hi + 0.5]
    } else {
        [lo, hi]
    }
}

fn axis_labels(r: [f64; 2], prec: usize) -> Vec<Line<'static>> {
    vec![Line::from(format!("{:.*}", prec, r[0])), Line::from(format!("{:.*}", prec, r[1]))]
}

/// Draws the reward chart.
pub fn draw_rewards(f: &mut Frame, area: Rect, app: &App) {
    let r = &app.snapshot.rewards;
    let pts: Vec<(f64, f64)> = r.iter().enumerate().map(|(i, &y)| (i as f64, f64::from(y))).collect();
    let mean: Vec<(f64, f64)> = moving_mean(r, MEAN_WINDOW).into_iter().enumerate().map(|(i, y)| (i as f64, y)).collect();
    let yr = range(pts.iter().map(|p| p.1));
    let xr = [0.0, (pts.len().max(2) - 1) as f64];
    let t = &app.theme;
    let data = vec![
        Dataset::default()
            .name("reward")
            .marker(symbols::Marker::Braille)
            .graph_type(GraphType::Scatter)
            .style(t.fg(Color::Cyan))
            .data(&pts),
        Dataset::default()
            .name(format!("mean of {MEAN_WINDOW}"))
            .marker(symbols::Marker::Braille)
            .graph_type(GraphType::Line)
            .style(t.fg(Color::Yellow))
            .data(&mean),
    ];
    let title = format!(" Rewards (last {}) ", r.len());
    let chart = Chart::new(data)
        .block(Block::bordered().title(title).border_style(t.label()))
        .x_axis(Axis::default().bounds(xr).labels(axis_labels(xr, 0)).style(t.label()))
        .y_axis(Axis::default().bounds(yr).labels(axis_labels(yr, 2)).style(t.label()));
    f.render_widget(chart, area);
}

/// Draws manipulations per goal reached.
pub fn draw_per_goal(f: &mut Frame, area: Rect, app: &App) {
    let m = &app.snapshot.manipulations_per_goal;
    let pts: Vec<(f64, f64)> = m.iter().enumerate().map(|(i, &n)| ((i + 1) as f64, f64::from(n))).collect();
    let yr = [0.0, range(pts.iter().map(|p| p.1))[1].max(1.0)];
    let xr = [1.0, (pts.len().max(2)) as f64];
    let t = &app.theme;
    let data = vec![
        Dataset::default()
            .marker(symbols::Marker::Braille)
            .graph_type(GraphType::Line)
            .style(t.fg(Color::Green))
            .data(&pts),
    ];
    let chart = Chart::new(data)
        .block(Block::bordered().title(" Manipulations per goal ").border_style(t.label()))
        .x_axis(Axis::default().title("goal").bounds(xr).labels(axis_labels(xr, 0)).style(t.label()))
        .y_axis(Axis::default().bounds(yr).labels(axis_labels(yr, 0)).style(t.label()));
    f.render_widget(chart, area);
}

/// Draws the compact strip: a sparkline of recent rewards and the last few goal counts.
pub fn draw_strip(f: &mut Frame, area: Rect, app: &App) {
    let s = &app.snapshot;
    let mean = moving_mean(&s.rewards, MEAN_WINDOW).last().copied();
    let per_goal: Vec<String> = s.manipulations_per_goal.iter().rev().take(6).rev().map(u32::to_string).collect();
    let title = Line::from(vec![
        Span::styled(" Rewards ", app.theme.label()),
        Span::raw(format!("mean {} ", mean.map_or("-".into(), |m| format!("{m:+.2}")))),
        Span::styled("· manipulations per goal, latest last ", app.theme.label()),
        Span::raw(format!("{} ", if per_goal.is_empty() { "-".into() } else { per_goal.join(" ") })),
    ]);
    let width = area.width.saturating_sub(2) as usize;
    let tail = &s.rewards[s.rewards.len().saturating_sub(width)..];
    let [lo, hi] = range(tail.iter().map(|&r| f64::from(r)));
    // Sparklines take non-negative integers: rescale to 0…100.
    let bars: Vec<u64> = tail.iter().map(|&r| ((f64::from(r) - lo) / (hi - lo) * 100.0).round() as u64).collect();
    let spark = Sparkline::default()
        .block(Block::bordered().title(title).border_style(app.theme.label()))
        .data(&bars)
        .max(100)
        .style(app.theme.fg(Color::Cyan));
    f.render_widget(spark, area);
}
