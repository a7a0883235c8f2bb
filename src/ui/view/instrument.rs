//! The instrument line: what the microscope is doing, in its own units — imaging bias and
//! setpoint, the tip, the scan frame, the pulse or drag, and the pace of the run.

use crate::config::input::Mode;
use crate::ui::app::App;
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

/// The items of the line, most important first: each a label and a value.
pub fn items(app: &App) -> Vec<(&'static str, String)> {
    let s = &app.snapshot;
    let mut out = Vec::new();
    if let Some((bias, setpoint)) = s.instrument.as_ref().and_then(|i| i.imaging) {
        out.push(("bias", format!("{bias:.0} mV")));
        out.push(("setpoint", format!("{setpoint:.0} pA")));
    }
    if let Some((x, y)) = s.tip_nm {
        out.push(("tip", format!("({x:.2}, {y:.2}) nm")));
    }
    if let Some(f) = &s.frame {
        let size = if (f.size_nm.0 - f.size_nm.1).abs() < 1e-9 {
            format!("{:.1}", f.size_nm.0)
        } else {
            format!("{:.1}×{:.1}", f.size_nm.0, f.size_nm.1)
        };
        out.push(("frame", format!("{size} nm at ({:.1}, {:.1})", f.centre_nm.0, f.centre_nm.1)));
    }
    if let Some(i) = &s.instrument {
        match s.mode {
            Mode::Vertical => out.push(("pulse", format!("≤ {:.0} ms", i.pulse_s * 1e3))),
            Mode::Lateral => out.push(("drag", format!("{:.1} nm/s", i.drag_nm_s))),
        }
    }
    if let Some(t) = s.last_step_s {
        out.push(("last", format!("{t:.1} s")));
    }
    if s.elapsed_s > 0.0 && s.counters.manipulations > 0 {
        out.push(("rate", format!("{:.0}/h", s.counters.manipulations as f64 * 3600.0 / s.elapsed_s)));
    }
    if let Some(i) = &s.instrument {
        out.push(("on", i.name.clone()));
    }
    out
}

/// Draws the items that fit in the width, in order; one that does not fit is left out and the
/// next ones are tried.
pub fn draw(f: &mut Frame, area: Rect, app: &App) {
    let width = usize::from(area.width);
    let mut spans = vec![Span::raw(" ")];
    let mut used = 1;
    for (label, value) in items(app) {
        let w = label.chars().count() + 1 + value.chars().count() + 2;
        if used + w > width {
            continue;
        }
        spans.push(Span::styled(format!("{label} "), app.theme.label()));
        spans.push(Span::styled(format!("{value}  "), app.theme.strong()));
        used += w;
    }
    f.render_widget(Paragraph::new(Line::from(spans)), area);
}
