//! The plan of a build on the map, in the symbol language the build report's SVG speaks too
//! ([`crate::assembly::symbol`]): each species its shape, a site open (green once filled, yellow
//! the current one), a planned block filled with a line to its site, the route under way with
//! its waypoints, skipped blocks `✗`; a legend in the top row. Drawn under the moving block.

use super::map_labels::MapLabels;
use crate::assembly::symbol::{SKIPPED, shape};
use crate::session::build_view::BuildView;
use crate::ui::app::App;
use ratatui::style::Color;
use ratatui::text::{Line as TextLine, Span};
use ratatui::widgets::canvas::{Circle, Context, Line};

/// Paints the snapshot's build plan, if any; `half` is the view's half-span, nm.
pub fn paint(ctx: &mut Context, app: &App, half: f64, labels: &mut MapLabels) {
    let Some(b) = &app.snapshot.build else { return };
    paint_legend(ctx, app, b, labels);
    paint_route(ctx, app, b, half);
    paint_sites(ctx, app, b, labels);
    paint_links(ctx, app, b, labels);
    let red = app.theme.fg(Color::LightRed);
    for p in &b.skipped {
        labels.near(ctx, p.0, p.1, TextLine::styled(SKIPPED, red));
    }
    for (i, s) in b.sites.iter().enumerate() {
        let colour = site_colour(b, i);
        labels.beside(ctx, s.at_nm.0, s.at_nm.1, TextLine::styled(i.to_string(), app.theme.fg(colour)));
    }
}

/// The legend, top row: each species' site and block glyphs (with its name in a mixed build)
/// and the skipped mark.
fn paint_legend(ctx: &mut Context, app: &App, b: &BuildView, labels: &mut MapLabels) {
    let n = b.species.len().max(1);
    let mut spans = Vec::new();
    for k in 0..n {
        let sh = shape(k);
        let text = match b.species_name(k) {
            Some(name) => format!("{}{} {name}  ", sh.open(), sh.filled()),
            None => format!("{} site {} block  ", sh.open(), sh.filled()),
        };
        spans.push(Span::styled(text, app.theme.label()));
    }
    spans.push(Span::styled(format!("{SKIPPED} skipped"), app.theme.fg(Color::LightRed)));
    labels.top_left(ctx, TextLine::from(spans));
}

/// The colour of site i: filled green, the current one yellow, the rest white.
fn site_colour(b: &BuildView, i: usize) -> Color {
    match (b.sites[i].filled, b.current_site == Some(i)) {
        (true, _) => Color::LightGreen,
        (false, true) => Color::Yellow,
        (false, false) => Color::White,
    }
}

/// Block → site for every planned move after the one under way (its route is drawn instead),
/// the block in its species' filled glyph.
fn paint_links(ctx: &mut Context, app: &App, b: &BuildView, labels: &mut MapLabels) {
    let c = app.theme.paint(Color::Blue);
    for (from, site) in b.links.iter().skip(usize::from(!b.route.is_empty())) {
        if let Some(s) = b.sites.get(*site) {
            ctx.draw(&Line::new(from.0, from.1, s.at_nm.0, s.at_nm.1, c));
            labels.near(
                ctx,
                from.0,
                from.1,
                TextLine::styled(shape(s.species).filled(), app.theme.fg(Color::Blue)),
            );
        }
    }
}

/// The route of the move under way: segments through the waypoints, each waypoint marked.
fn paint_route(ctx: &mut Context, app: &App, b: &BuildView, half: f64) {
    let c = app.theme.paint(Color::Magenta);
    for w in b.route.windows(2) {
        ctx.draw(&Line::new(w[0].0, w[0].1, w[1].0, w[1].1, c));
    }
    let l = half * 0.02;
    let waypoints = b.route.len().saturating_sub(2);
    for p in b.route.iter().skip(1).take(waypoints) {
        ctx.draw(&Line::new(p.0 - l, p.1 - l, p.0 + l, p.1 + l, c));
        ctx.draw(&Line::new(p.0 - l, p.1 + l, p.0 + l, p.1 - l, c));
    }
}

/// The sites: a circle of the goal radius each, and its species' open glyph at its centre.
fn paint_sites(ctx: &mut Context, app: &App, b: &BuildView, labels: &mut MapLabels) {
    let r = app.snapshot.radius_nm.max(1e-3);
    for (i, s) in b.sites.iter().enumerate() {
        let colour = site_colour(b, i);
        ctx.draw(&Circle {
            x: s.at_nm.0,
            y: s.at_nm.1,
            radius: r,
            color: app.theme.paint(colour),
        });
        labels.fixed(ctx, s.at_nm.0, s.at_nm.1, TextLine::styled(shape(s.species).open(), app.theme.fg(colour)));
    }
}
