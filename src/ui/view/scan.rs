//! The last scan as an image: levelled greyscale in half-blocks (two pixels a cell, so pixels
//! are square where a cell is twice as tall as wide), in the frame's own orientation, with the
//! moieties, the current goal and the tip marked; shades `░▒▓█` under NO_COLOR.

use crate::image::ScanFrame;
use crate::ui::app::App;
use crate::ui::scan_preview::ScanPreview;
use ratatui::Frame;
use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::widgets::{Block, Paragraph, Wrap};

/// Columns the scan wants beside a map `rows` tall: a square frame at its full height, borders
/// included.
pub fn wanted_width(app: &App, rows: u16) -> u16 {
    let aspect = app
        .scan
        .as_ref()
        .map_or(1.0, |p| p.image.frame.size_nm.0 / p.image.frame.size_nm.1.max(1e-9));
    let inner = f64::from(rows.saturating_sub(2)) * 2.0 * aspect;
    (inner.round().clamp(8.0, 400.0) as u16).saturating_add(2)
}

/// Draws the last scan into `area`.
pub fn draw(f: &mut Frame, area: Rect, app: &App) {
    let Some(p) = &app.scan else {
        let why = if app.link.is_some() {
            "Scans are not sent to an attached terminal: they are in the run directory (images/*.gsf, unless [journal] save_images = false)."
        } else {
            "No scan yet."
        };
        let block = Block::bordered().title(" Scan ").border_style(app.theme.label());
        f.render_widget(Paragraph::new(why).wrap(Wrap { trim: true }).block(block), area);
        return;
    };
    let block = Block::bordered()
        .title(title(p))
        .title_bottom(" ● moiety  + goal  × tip ")
        .border_style(app.theme.label());
    let inner = block.inner(area);
    f.render_widget(block, area);
    let Some(fit) = Fit::new(&p.image.frame, inner) else { return };
    paint_pixels(f.buffer_mut(), p, &fit, app.theme.color);
    paint_marks(f.buffer_mut(), app, &p.image.frame, &fit);
}

fn title(p: &ScanPreview) -> String {
    let fr = &p.image.frame;
    let turned = if fr.angle_deg.abs() > 1e-9 {
        format!(" · turned {:.0}°", fr.angle_deg)
    } else {
        String::new()
    };
    format!(
        " Scan {} ({}) · {:.1}×{:.1} nm · {}×{} px{turned} ",
        p.image.channel, p.image.unit, fr.size_nm.0, fr.size_nm.1, fr.pixels.0, fr.pixels.1
    )
}

/// Where the frame lands in the area: its top-left cell, its size in cells and half-cell rows,
/// and nm per half-block pixel.
struct Fit {
    x0: u16,
    y0: u16,
    cols: u16,
    sub_rows: u16,
    nm: f64,
}

impl Fit {
    /// The largest square-pixel fit of the frame into `area`, centred; None when nothing fits.
    fn new(frame: &ScanFrame, area: Rect) -> Option<Self> {
        let (w, h) = frame.size_nm;
        if area.width == 0 || area.height == 0 || !(w > 0.0 && h > 0.0) {
            return None;
        }
        let nm = (w / f64::from(area.width)).max(h / (2.0 * f64::from(area.height)));
        let cols = ((w / nm).round() as u16).clamp(1, area.width);
        let sub_rows = ((h / nm).round() as u16).clamp(1, area.height * 2);
        Some(Self {
            x0: area.x + (area.width - cols) / 2,
            y0: area.y + (area.height - sub_rows.div_ceil(2)) / 2,
            cols,
            sub_rows,
            nm,
        })
    }

    /// The frame rectangle (nm from the lower-left corner) under half-block pixel (col, sub).
    fn rect(&self, frame: &ScanFrame, col: u16, sub: u16) -> ((f64, f64), (f64, f64)) {
        let x = f64::from(col) * self.nm;
        let top = frame.size_nm.1 - f64::from(sub) * self.nm;
        ((x, x + self.nm), (top - self.nm, top))
    }

    /// The cell of a frame point (nm from the lower-left corner), if inside.
    fn cell(&self, frame: &ScanFrame, fx: f64, fy: f64) -> Option<(u16, u16)> {
        let col = (fx / self.nm).floor();
        let sub = ((frame.size_nm.1 - fy) / self.nm).floor();
        let inside = (0.0..f64::from(self.cols)).contains(&col) && (0.0..f64::from(self.sub_rows)).contains(&sub);
        inside.then(|| (self.x0 + col as u16, self.y0 + (sub as u16) / 2))
    }
}

/// Grey level (0–255) as one of the 24 greys of the 256-colour palette (232–255), which every
/// terminal that has 256 colours shows, true colour or not.
fn grey(g: u8) -> Color {
    Color::Indexed(232 + (u16::from(g) * 23 / 255) as u8)
}

fn paint_pixels(buf: &mut Buffer, p: &ScanPreview, fit: &Fit, color: bool) {
    let frame = &p.image.frame;
    for row in 0..fit.sub_rows.div_ceil(2) {
        for col in 0..fit.cols {
            let (x, y_top) = fit.rect(frame, col, 2 * row);
            let top = p.mean_grey(x, y_top);
            let bottom = if 2 * row + 1 < fit.sub_rows {
                Some(p.mean_grey(x, fit.rect(frame, col, 2 * row + 1).1))
            } else {
                None
            };
            let cell = &mut buf[(fit.x0 + col, fit.y0 + row)];
            if color {
                let bg = bottom.map_or(Color::Reset, grey);
                cell.set_symbol("▀").set_style(Style::new().fg(grey(top)).bg(bg));
            } else {
                let mean = (u16::from(top) + u16::from(bottom.unwrap_or(top))) / 2;
                cell.set_symbol([" ", "░", "▒", "▓", "█"][usize::from(mean * 5 / 256)]);
            }
        }
    }
}

/// The moieties (the active one `●`, others `o`), the active moiety's current goal `+` and the
/// tip `×`, at their places in the frame.
fn paint_marks(buf: &mut Buffer, app: &App, frame: &ScanFrame, fit: &Fit) {
    let s = &app.snapshot;
    let mut put = |at: (f64, f64), mark: &str, c: Color| {
        let (fx, fy) = frame.to_frame(at.0, at.1);
        if let Some(xy) = fit.cell(frame, fx, fy) {
            let style = if app.theme.color {
                Style::new().fg(c).bg(Color::Black)
            } else {
                Style::new()
            };
            buf[xy].set_symbol(mark).set_style(style);
        }
    };
    if let Some(g) = s.moieties.get(s.active).and_then(|m| m.goals.get(m.goal_index)) {
        put(*g, "+", Color::Yellow);
    }
    if let Some(t) = s.tip_nm {
        put(t, "×", Color::LightRed);
    }
    for (i, m) in s.moieties.iter().enumerate() {
        let (mark, c) = if i == s.active {
            ("●", Color::LightYellow)
        } else {
            ("o", Color::White)
        };
        put((m.pose.x, m.pose.y), mark, c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_frame_fills_the_height_with_square_pixels() {
        let f = ScanFrame::square((0.0, 0.0), 16.0, 128);
        let fit = Fit::new(&f, Rect::new(0, 0, 60, 20)).unwrap();
        assert_eq!((fit.cols, fit.sub_rows), (40, 40));
        assert_eq!(fit.x0, 10, "centred");
        // The top-left corner of the frame is the first cell, the lower-right the last.
        assert_eq!(fit.cell(&f, 0.1, 15.9), Some((10, 0)));
        assert_eq!(fit.cell(&f, 15.9, 0.1), Some((49, 19)));
        assert_eq!(fit.cell(&f, 16.5, 0.1), None);
    }
}
