//! The events log, newest line last.

use crate::ui::app::App;
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::Line;
use ratatui::widgets::{Block, Paragraph};

/// Draws as many of the newest lines as fit.
pub fn draw(f: &mut Frame, area: Rect, app: &App) {
    let rows = area.height.saturating_sub(2) as usize;
    let skip = app.log.len().saturating_sub(rows);
    let lines: Vec<Line> = app.log.iter().skip(skip).map(|l| Line::raw(l.as_str())).collect();
    let title = format!(" Events ({}) ", app.log.len());
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(title).border_style(app.theme.label())),
        area,
    );
}
