//! The events log: the lines the filter shows, scrolled back or following the newest, each
//! wrapped at spaces to the panel's width (a build's stop reason names its obstacle at the end).

use crate::ui::app::App;
use crate::ui::events_log::wrap;
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::Line;
use ratatui::widgets::{Block, Paragraph};

/// Draws as many lines as fit, ending `app.log.scroll` lines before the newest.
pub fn draw(f: &mut Frame, area: Rect, app: &App) {
    let rows = area.height.saturating_sub(2) as usize;
    let width = area.width.saturating_sub(2).max(4) as usize;
    // From the bottom line of the view upwards, then cut to the rows there are and turned the
    // right way up.
    let mut shown: Vec<String> = Vec::new();
    for l in app.log.shown().rev().skip(app.log.scroll) {
        if shown.len() >= rows {
            break;
        }
        shown.extend(wrap(&l.text, width).into_iter().rev());
    }
    shown.truncate(rows);
    shown.reverse();
    let back = if app.log.scroll > 0 {
        format!(
            " · {} back ({} newest)",
            app.log.scroll,
            app.bindings.label(crate::keymap::Action::LogNewest)
        )
    } else {
        String::new()
    };
    let title = format!(
        " Events ({}) · {} ({}){back} ",
        app.log.len(),
        app.log.filter.name(),
        app.bindings.label(crate::keymap::Action::LogFilter)
    );
    let lines: Vec<Line> = shown.into_iter().map(Line::raw).collect();
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(title).border_style(app.theme.label())),
        area,
    );
}
