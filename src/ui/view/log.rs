//! The events log, newest line last; long lines wrap (a build's stop reason names its obstacle
//! at the end).

use crate::ui::app::App;
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::Line;
use ratatui::widgets::{Block, Paragraph};

/// Draws as many of the newest lines as fit, each wrapped to the panel's width.
pub fn draw(f: &mut Frame, area: Rect, app: &App) {
    let rows = area.height.saturating_sub(2) as usize;
    let width = area.width.saturating_sub(2).max(4) as usize;
    // Newest first, then cut to the rows there are and turned the right way up.
    let mut shown: Vec<String> = Vec::new();
    for l in app.log.iter().rev() {
        if shown.len() >= rows {
            break;
        }
        shown.extend(wrap(l, width).into_iter().rev());
    }
    shown.truncate(rows);
    shown.reverse();
    let title = format!(" Events ({}) ", app.log.len());
    let lines: Vec<Line> = shown.into_iter().map(Line::raw).collect();
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(title).border_style(app.theme.label())),
        area,
    );
}

/// `line` cut into rows of `width` characters, continuation rows indented by two.
fn wrap(line: &str, width: usize) -> Vec<String> {
    let chars: Vec<char> = line.chars().collect();
    if chars.len() <= width {
        return vec![line.to_string()];
    }
    let mut out = vec![chars[..width].iter().collect::<String>()];
    for c in chars[width..].chunks(width - 2) {
        out.push(format!("  {}", c.iter().collect::<String>()));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::wrap;

    #[test]
    fn long_lines_wrap_with_an_indent_and_lose_nothing() {
        assert_eq!(wrap("short", 10), ["short"]);
        let w = wrap("abcdefghijklmnop", 6);
        assert_eq!(w, ["abcdef", "  ghij", "  klmn", "  op"]);
        let back: String = w.iter().map(|r| r.trim_start()).collect();
        assert_eq!(back, "abcdefghijklmnop");
    }
}
