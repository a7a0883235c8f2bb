//! The Action Space Mask table: the (v, z) grid, each cell coloured by its verdict, with a legend.

use crate::ui::app::App;
use crate::ui::theme::{MASK_LEGEND, mask_glyph};
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph};

/// Width of the z label column.
const LABEL_W: usize = 7;
/// Width of one cell.
const CELL_W: usize = 2;

/// Columns the table wants for its grid, borders included.
pub fn wanted_width(app: &App) -> u16 {
    let w = LABEL_W + CELL_W * app.snapshot.mask.v_mv.len() + 2;
    w.clamp(40, 120) as u16
}

/// A header line with v labels placed where they fit.
fn header(v: &[f64], cols: usize) -> String {
    let mut line: Vec<char> = format!("{:>w$}", "z\\v mV ", w = LABEL_W).chars().collect();
    line.resize(LABEL_W + cols * CELL_W, ' ');
    let mut free_from = LABEL_W;
    for (i, val) in v.iter().take(cols).enumerate() {
        let at = LABEL_W + i * CELL_W;
        let label: Vec<char> = format!("{val:.0}").chars().collect();
        if at >= free_from && at + label.len() <= line.len() {
            line[at..at + label.len()].copy_from_slice(&label);
            free_from = at + label.len() + 1;
        }
    }
    line.into_iter().collect()
}

/// Draws the table into `area`.
pub fn draw(f: &mut Frame, area: Rect, app: &App) {
    let m = &app.snapshot.mask;
    let t = &app.theme;
    let inner_w = area.width.saturating_sub(2) as usize;
    let cols = m.v_mv.len().min(inner_w.saturating_sub(LABEL_W) / CELL_W);
    let mut lines = vec![];
    if m.v_mv.is_empty() || m.z_nm.is_empty() {
        lines.push(Line::styled("no action space mask", t.label()));
    } else {
        lines.push(Line::styled(header(&m.v_mv, cols), t.label()));
        for (z, row) in m.z_nm.iter().zip(&m.cells) {
            let mut spans = vec![Span::styled(format!("{z:>5.2}  "), t.label())];
            spans.extend(
                row.iter()
                    .take(cols)
                    .map(|&c| Span::styled(format!("{} ", mask_glyph(c)), t.mask_cell(c))),
            );
            if cols < m.v_mv.len() {
                spans.push(Span::styled("…", t.label()));
            }
            lines.push(Line::from(spans));
        }
    }
    lines.push(Line::raw(""));
    lines.extend(legend(app, inner_w));
    let title = format!(" Action space mask ({} v × {} z) ", m.v_mv.len(), m.z_nm.len());
    f.render_widget(Paragraph::new(lines).block(Block::bordered().title(title).border_style(t.label())), area);
}

/// The legend, wrapped to `width`.
fn legend(app: &App, width: usize) -> Vec<Line<'static>> {
    let mut lines = vec![];
    let mut cur: Vec<Span<'static>> = vec![];
    let mut used = 0;
    for (cell, name) in MASK_LEGEND {
        let w = name.chars().count() + 4;
        if used + w > width && !cur.is_empty() {
            lines.push(Line::from(std::mem::take(&mut cur)));
            used = 0;
        }
        cur.push(Span::styled(format!("{} ", mask_glyph(cell)), app.theme.mask_cell(cell)));
        cur.push(Span::raw(format!("{name}  ")));
        used += w;
    }
    lines.push(Line::from(cur));
    lines
}
