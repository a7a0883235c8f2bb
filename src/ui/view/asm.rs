//! The Action Space Mask table: the (v, z) grid, each cell coloured by its verdict, with a legend.

use crate::ui::app::App;
use crate::ui::theme::{MASK_LEGEND, mask_glyph};
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Modifier;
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

/// Rows the table wants, borders included: header, one row per z, the last-chosen line and a
/// legend of two lines.
pub fn wanted_height(app: &App) -> u16 {
    (2 + 1 + app.snapshot.mask.z_nm.len() + 1 + 2) as u16
}

/// A header line with a v label every k-th column, k as small as the widest label allows, one of
/// them on 0 mV (the eye finds the sign change there).
fn header(v: &[f64], cols: usize) -> String {
    let mut line: Vec<char> = format!("{:>w$}", "z\\v mV ", w = LABEL_W).chars().collect();
    line.resize(LABEL_W + cols * CELL_W, ' ');
    let widest = v.iter().take(cols).map(|x| format!("{x:.0}").chars().count()).max().unwrap_or(1);
    let k = (widest + 1).div_ceil(CELL_W).max(1);
    let zero = v.iter().position(|x| x.abs() < 1e-9).unwrap_or(0);
    for (i, val) in v.iter().enumerate().take(cols).filter(|(i, _)| i % k == zero % k) {
        let at = LABEL_W + i * CELL_W;
        let label: Vec<char> = format!("{val:.0}").chars().collect();
        if at + label.len() <= line.len() {
            line[at..at + label.len()].copy_from_slice(&label);
        }
    }
    line.into_iter().collect()
}

/// Draws the table into `area`: the current mode's mask, the last (v, z) chosen in reverse video.
pub fn draw(f: &mut Frame, area: Rect, app: &App) {
    let m = &app.snapshot.mask;
    let t = &app.theme;
    let inner_w = area.width.saturating_sub(2) as usize;
    let cols = m.v_mv.len().min(inner_w.saturating_sub(LABEL_W) / CELL_W);
    // The last action's pair, when it was chosen in the mode this mask is for.
    let last = app
        .snapshot
        .action
        .as_ref()
        .filter(|_| app.snapshot.mode == m.mode)
        .map(|a| (a.v_mv, a.z_nm));
    let is_last = |v: f64, z: f64| last.is_some_and(|(lv, lz)| (lv - v).abs() < 1e-6 && (lz - z).abs() < 1e-6);
    let mut lines = vec![];
    if m.v_mv.is_empty() || m.z_nm.is_empty() {
        lines.push(Line::styled("no action space mask", t.label()));
    } else {
        lines.push(Line::styled(header(&m.v_mv, cols), t.label()));
        for (z, row) in m.z_nm.iter().zip(&m.cells) {
            let mut spans = vec![Span::styled(format!("{z:>5.2}  "), t.label())];
            spans.extend(row.iter().zip(&m.v_mv).take(cols).map(|(&c, &v)| {
                let style = t.mask_cell(c);
                let style = if is_last(v, *z) { style.add_modifier(Modifier::REVERSED) } else { style };
                Span::styled(format!("{} ", mask_glyph(c)), style)
            }));
            if cols < m.v_mv.len() {
                spans.push(Span::styled("…", t.label()));
            }
            lines.push(Line::from(spans));
        }
    }
    lines.push(match last {
        Some((v, z)) => Line::styled(format!("last chosen (reversed): v {v:.0} mV, z {z:.2} nm"), t.label()),
        None => Line::styled("no (v, z) chosen in this mode yet", t.label()),
    });
    lines.extend(legend(app, inner_w));
    let title = format!(" Action space mask, {} ({} v × {} z) ", m.mode.name(), m.v_mv.len(), m.z_nm.len());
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
