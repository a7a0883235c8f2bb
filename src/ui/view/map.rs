//! The surface map: moieties, goals with radius circles and trajectory, the moiety's path,
//! tip and drag, scan frame, scale bar, and the goal-edit cursor; in world units (nm).

use super::map_labels::MapLabels;
use crate::config::input::MoietyFile;
use crate::config::settings::Marker;
use crate::ui::app::App;
use crate::ui::viewport::{Bounds, Focus, bounds, cursor_step, frame_corners, nice};
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Color;
use ratatui::symbols;
use ratatui::text::Line as TextLine;
use ratatui::widgets::Block;
use ratatui::widgets::canvas::{Canvas, Circle, Context, Line, Points};

fn marker(m: Marker) -> symbols::Marker {
    match m {
        Marker::Braille => symbols::Marker::Braille,
        Marker::HalfBlock => symbols::Marker::HalfBlock,
        Marker::Dot => symbols::Marker::Dot,
    }
}

fn title(app: &App) -> String {
    let focus = match app.view.focus {
        Focus::Fit => "fit",
        Focus::Moiety => "moiety",
        Focus::Point(..) => "panned",
    };
    match app.cursor {
        Some((x, y)) => format!(
            " Goal edit: cursor ({x:.2}, {y:.2}) nm, step {} nm ",
            cursor_step(&app.snapshot, app.view)
        ),
        None => match &app.snapshot.build {
            Some(b) => {
                let moving = b
                    .moving_species
                    .and_then(|k| b.species_name(k))
                    .map(|n| format!(" · moving {n}"))
                    .unwrap_or_default();
                let plan = match b.plans {
                    0 => "planning".to_string(),
                    n => format!("plan {n}"),
                };
                format!(" Build: {} filled · {plan}{moving} · {focus} · zoom ×{:.2} ", b.progress(), app.view.zoom)
            }
            None => format!(" Surface (nm) · {focus} · zoom ×{:.2} ", app.view.zoom),
        },
    }
}

/// Draws the map into `area`.
pub fn draw(f: &mut Frame, area: Rect, app: &App) {
    let block = Block::bordered().title(title(app)).border_style(app.theme.label());
    let inner = block.inner(area);
    let b = bounds(&app.snapshot, app.view, inner.width, inner.height);
    let canvas = Canvas::default()
        .block(block)
        .marker(marker(app.marker))
        .x_bounds(b.x)
        .y_bounds(b.y)
        .paint(|ctx| paint(ctx, app, b, inner.width, inner.height));
    f.render_widget(canvas, area);
}

fn paint(ctx: &mut Context, app: &App, b: Bounds, cols: u16, rows: u16) {
    let s = &app.snapshot;
    let t = &app.theme;
    let half = (b.x[1] - b.x[0]).min(b.y[1] - b.y[0]) / 2.0;
    // Text lands in row ⌊(top − y)·(rows − 1)/span⌋ (ratatui's canvas): one row is span/(rows − 1).
    let row_h = (b.y[1] - b.y[0]) / f64::from(rows.saturating_sub(1).max(1));
    // Every text through one placer, most important first: nothing is printed over anything.
    let mut labels = MapLabels::new(b, cols, rows);
    paint_scale_bar(ctx, app, b, row_h, &mut labels);
    paint_axes(ctx, app, b, row_h, &mut labels);
    if let Some(fr) = &s.frame {
        let c = frame_corners(fr);
        for i in 0..4 {
            let (a, z) = (c[i], c[(i + 1) % 4]);
            ctx.draw(&Line::new(a.0, a.1, z.0, z.1, t.paint(Color::DarkGray)));
        }
    }
    ctx.draw(&Points {
        coords: &s.adsorbates,
        color: t.paint(Color::Gray),
    });
    super::plan::paint(ctx, app, half, &mut labels);
    paint_tip(ctx, app, &mut labels);
    ctx.layer();
    for (i, m) in s.moieties.iter().enumerate() {
        paint_goals(ctx, app, i, &mut labels);
        for w in m.path.windows(2) {
            ctx.draw(&Line::new(w[0].0, w[0].1, w[1].0, w[1].1, t.paint(Color::Cyan)));
        }
    }
    ctx.layer();
    for (i, m) in s.moieties.iter().enumerate() {
        let active = i == s.active;
        let color = t.paint(if active { Color::LightYellow } else { Color::White });
        let r = if active { half * 0.04 } else { half * 0.03 };
        match &s.moiety {
            Some(f) => paint_footprint(ctx, (m.pose.x, m.pose.y), m.pose.theta_deg, f, r, color),
            None => ctx.draw(&Circle {
                x: m.pose.x,
                y: m.pose.y,
                radius: r,
                color,
            }),
        }
        if active {
            paint_arrow(ctx, (m.pose.x, m.pose.y), m.pose.theta_deg, half * 0.15, color);
        } else {
            labels.beside(ctx, m.pose.x, m.pose.y, TextLine::styled(format!("m{i}"), t.label()));
        }
    }
    paint_cursor(ctx, app, half);
}

/// Tick labels in nm: x along the bottom row, y down the left column above the scale bar, at a
/// round step of about a quarter of the view.
fn paint_axes(ctx: &mut Context, app: &App, b: Bounds, row_h: f64, labels: &mut MapLabels) {
    let style = app.theme.label();
    let label = |v: f64, step: f64| {
        let digits = if step >= 1.0 { 0 } else { (-step.log10().floor()) as usize };
        // `+ 0.0` turns −0 into 0: no "-0" tick.
        format!("{:.digits$}", v + 0.0)
    };
    let step = nice((b.x[1] - b.x[0]) / 4.0);
    let mut x = (b.x[0] / step).ceil() * step;
    while x < b.x[1] - step * 0.5 {
        labels.fixed(ctx, x, b.y[0], TextLine::styled(format!("┴{}", label(x, step)), style));
        x += step;
    }
    let step = nice((b.y[1] - b.y[0]) / 4.0);
    let mut y = (b.y[0] / step).ceil() * step;
    // Above the scale bar and its label (rows 1 and 2 from the bottom).
    let lowest = b.y[0] + 3.5 * row_h;
    while y < b.y[1] - row_h {
        if y >= lowest {
            labels.fixed(ctx, b.x[0], y, TextLine::styled(format!("├{}", label(y, step)), style));
        }
        y += step;
    }
}

fn paint_goals(ctx: &mut Context, app: &App, i: usize, labels: &mut MapLabels) {
    let s = &app.snapshot;
    let t = &app.theme;
    let m = &s.moieties[i];
    let active = i == s.active;
    if let Some(g) = m.goals.get(m.goal_index) {
        ctx.draw(&Line::new(
            m.pose.x,
            m.pose.y,
            g.0,
            g.1,
            t.paint(if active { Color::Yellow } else { Color::Gray }),
        ));
    }
    for (k, g) in m.goals.iter().enumerate() {
        let color = t.paint(match k {
            k if k < m.goal_index => Color::DarkGray,
            k if k == m.goal_index && active => Color::Yellow,
            _ => Color::White,
        });
        if let Some(n) = m.goals.get(k + 1) {
            ctx.draw(&Line::new(g.0, g.1, n.0, n.1, t.paint(Color::DarkGray)));
        }
        ctx.draw(&Circle {
            x: g.0,
            y: g.1,
            radius: s.radius_nm.max(1e-3),
            color,
        });
        // In a build the plan numbers the sites; goal numbers would cover them.
        if s.build.is_none() {
            let label = if active { format!("{}", k + 1) } else { format!("{i}.{}", k + 1) };
            labels.near(ctx, g.0, g.1, TextLine::styled(label, t.fg(color)));
        }
    }
}

/// A moiety as its footprint: an ellipse of its length along its orientation and its width
/// across (a circle of its width when isotropic), never smaller than `min_r` so it stays
/// visible when the view is wide.
fn paint_footprint(ctx: &mut Context, at: (f64, f64), theta_deg: f64, f: &MoietyFile, min_r: f64, color: Color) {
    let (a, b) = if f.isotropic {
        (f.width_nm / 2.0, f.width_nm / 2.0)
    } else {
        (f.length_nm / 2.0, f.width_nm / 2.0)
    };
    let (a, b) = (a.max(min_r), b.max(min_r));
    let point = |k: usize| {
        let t = std::f64::consts::TAU * k as f64 / 24.0;
        let (x, y) = crate::geom::rotate((a * t.cos(), b * t.sin()), theta_deg);
        (at.0 + x, at.1 + y)
    };
    for k in 0..24 {
        let (p, q) = (point(k), point(k + 1));
        ctx.draw(&Line::new(p.0, p.1, q.0, q.1, color));
    }
}

fn paint_arrow(ctx: &mut Context, from: (f64, f64), theta_deg: f64, len: f64, color: Color) {
    let dir = crate::geom::unit;
    let (dx, dy) = dir(theta_deg);
    let tip = (from.0 + dx * len, from.1 + dy * len);
    ctx.draw(&Line::new(from.0, from.1, tip.0, tip.1, color));
    for side in [150.0, -150.0] {
        let (hx, hy) = dir(theta_deg + side);
        ctx.draw(&Line::new(tip.0, tip.1, tip.0 + hx * len * 0.35, tip.1 + hy * len * 0.35, color));
    }
}

/// The drag line, and the tip: `×` at its place (beside it when a site's glyph is there), and
/// `tip` beside the `×` where there is room.
fn paint_tip(ctx: &mut Context, app: &App, labels: &mut MapLabels) {
    let s = &app.snapshot;
    let red = app.theme.paint(Color::LightRed);
    if let Some((a, z)) = s.drag_nm {
        ctx.draw(&Line::new(a.0, a.1, z.0, z.1, red));
    }
    if let Some((x, y)) = s.tip_nm {
        let style = app.theme.fg(Color::LightRed);
        if let Some((x, y)) = labels.near(ctx, x, y, TextLine::styled("×", style)) {
            labels.beside(ctx, x, y, TextLine::styled("tip", style));
        }
    }
}

fn paint_cursor(ctx: &mut Context, app: &App, half: f64) {
    let Some((x, y)) = app.cursor else { return };
    let c = app.theme.paint(Color::Magenta);
    let l = half * 0.08;
    ctx.draw(&Line::new(x - l, y, x + l, y, c));
    ctx.draw(&Line::new(x, y - l, x, y + l, c));
    ctx.draw(&Circle {
        x,
        y,
        radius: app.snapshot.radius_nm.max(1e-3),
        color: c,
    });
}

/// The scale bar one row above the bottom (the x ticks' row), its label in the row just above it.
fn paint_scale_bar(ctx: &mut Context, app: &App, b: Bounds, row_h: f64, labels: &mut MapLabels) {
    let w = b.x[1] - b.x[0];
    let len = nice(w / 5.0);
    // Dots and text map to rows differently: at the same y the bar's dots fall one row below
    // the text (dots by the 4 × rows dot grid, text by the rows − 1 cell grid).
    let (x0, y0) = (b.x[0] + w * 0.04, b.y[0] + 1.5 * row_h);
    let c = app.theme.paint(Color::White);
    ctx.draw(&Line::new(x0, y0, x0 + len, y0, c));
    let label = if len < 1.0 {
        format!("{} pm", (len * 1000.0).round())
    } else {
        format!("{len} nm")
    };
    labels.fixed(ctx, x0, y0, TextLine::styled(label, app.theme.label()));
}
