//! The plan of a build on the map: sites (filled green, open white, the current one yellow),
//! a line from every planned block to its site, the route under way with its waypoints, and
//! skipped blocks; drawn under the moving block.

use crate::session::build_view::BuildView;
use crate::ui::app::App;
use ratatui::style::Color;
use ratatui::text::Line as TextLine;
use ratatui::widgets::canvas::{Circle, Context, Line};

/// Paints the snapshot's build plan, if any; `half` is the view's half-span, nm.
pub fn paint(ctx: &mut Context, app: &App, half: f64) {
    let Some(b) = &app.snapshot.build else { return };
    paint_links(ctx, app, b);
    paint_route(ctx, app, b, half);
    paint_sites(ctx, app, b);
    let red = app.theme.fg(Color::LightRed);
    for p in &b.skipped {
        ctx.print(p.0, p.1, TextLine::styled("✗", red));
    }
}

/// The mark of a planned block, by species (one species: always `□`).
const BLOCK_MARKS: [&str; 4] = ["□", "◇", "△", "▽"];

/// Block → site for every planned move after the one under way (its route is drawn instead).
fn paint_links(ctx: &mut Context, app: &App, b: &BuildView) {
    let c = app.theme.paint(Color::Blue);
    for (from, site) in b.links.iter().skip(usize::from(!b.route.is_empty())) {
        if let Some(s) = b.sites.get(*site) {
            ctx.draw(&Line::new(from.0, from.1, s.at_nm.0, s.at_nm.1, c));
            // A block goes to a site of its species: each species its own mark.
            let mark = BLOCK_MARKS[s.species % BLOCK_MARKS.len()];
            ctx.print(from.0, from.1, TextLine::styled(mark, app.theme.fg(Color::Blue)));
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

/// The sites, a circle of the goal radius each, numbered.
fn paint_sites(ctx: &mut Context, app: &App, b: &BuildView) {
    let r = app.snapshot.radius_nm.max(1e-3);
    for (i, s) in b.sites.iter().enumerate() {
        let colour = match (s.filled, b.current_site == Some(i)) {
            (true, _) => Color::LightGreen,
            (false, true) => Color::Yellow,
            (false, false) => Color::White,
        };
        let paint = app.theme.paint(colour);
        ctx.draw(&Circle {
            x: s.at_nm.0,
            y: s.at_nm.1,
            radius: r,
            color: paint,
        });
        let mark = if s.filled { "●" } else { "○" };
        // A mixed build names each site's species: `○3 Ag`.
        let label = match b.species_name(s.species) {
            Some(name) => format!("{mark}{i} {name}"),
            None => format!("{mark}{i}"),
        };
        ctx.print(s.at_nm.0, s.at_nm.1, TextLine::styled(label, app.theme.fg(colour)));
    }
}
