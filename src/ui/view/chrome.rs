//! Status bar, page tabs, help overlay, questions and the "terminal too small" notice, all
//! generated from the key bindings in force.

use crate::keymap::{ACTIONS, Action};
use crate::ui::app::{App, Page, Question};
use crate::ui::view::panels::status_text;
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Clear, Paragraph, Tabs, Wrap};

fn hint(app: &App, spans: &mut Vec<Span<'static>>, action: Action, what: &str) {
    if app.bindings.keys(action).is_empty() {
        return;
    }
    spans.push(Span::styled(
        app.bindings.label(action),
        app.theme.fg(Color::Cyan).add_modifier(Modifier::BOLD),
    ));
    spans.push(Span::raw(format!(" {what}  ")));
}

/// The bottom line: run status, feedback and the most useful keys.
pub fn draw_status_bar(f: &mut Frame, area: Rect, app: &App) {
    let (status, style) = status_text(app);
    let mut spans = vec![
        Span::styled(format!(" {status} "), style.add_modifier(Modifier::REVERSED)),
        Span::raw(" "),
    ];
    if let Some(link) = &app.link {
        spans.push(attachment(app, link));
    }
    if let Some(m) = &app.message {
        spans.push(Span::styled(format!("{m}  "), app.theme.fg(Color::Yellow)));
    }
    if let Some(n) = &app.log.notice {
        // Stays until acknowledged: a warning or a file written must not scroll away unseen.
        let ack = app.bindings.label(Action::Leave);
        spans.push(Span::styled(format!("! {n} ({ack}: ok)  "), app.theme.alert()));
    }
    let pause = if matches!(app.snapshot.status, crate::session::RunStatus::Paused) {
        "resume"
    } else {
        "pause"
    };
    let quit = if app.link.is_some() { "detach" } else { "quit" };
    if app.question.is_some() {
        hint(app, &mut spans, Action::Confirm, "yes");
        spans.push(Span::raw("any other key: no  "));
        f.render_widget(Paragraph::new(Line::from(spans)), area);
        return;
    } else if app.snapshot.status.is_final() {
        // Nothing left to steer: only what still does something.
        hint(app, &mut spans, Action::Quit, quit);
    } else if app.cursor.is_some() {
        for (a, w) in [
            (Action::Left, "move"),
            (Action::AddGoal, "add"),
            (Action::DeleteGoal, "delete"),
            (Action::SelectMoiety, "select"),
            (Action::Leave, "leave"),
        ] {
            hint(app, &mut spans, a, w);
        }
    } else if app.snapshot.build.is_some() {
        for (a, w) in [
            (Action::Pause, pause),
            (Action::SkipBlock, "skip"),
            (Action::Replan, "re-plan"),
            (Action::Abort, "abort"),
            (Action::Quit, quit),
        ] {
            hint(app, &mut spans, a, w);
        }
    } else {
        for (a, w) in [
            (Action::Pause, pause),
            (Action::Mode, "mode"),
            (Action::GoalEdit, "goals"),
            (Action::EpsilonDown, "ε-"),
            (Action::EpsilonUp, "ε+"),
            (Action::Abort, "abort"),
            (Action::Quit, quit),
        ] {
            hint(app, &mut spans, a, w);
        }
    }
    hint(app, &mut spans, Action::Help, "help");
    f.render_widget(Paragraph::new(Line::from(spans)), area);
}

/// "attached <run>" (its short id), or the lost connection as such.
fn attachment(app: &App, link: &crate::host::client::Link) -> Span<'static> {
    use crate::host::client::LinkState;
    let short = link.run.rsplit('-').next().unwrap_or(&link.run).to_string();
    match link.state() {
        LinkState::Connected => Span::styled(format!("attached {short}  "), app.theme.fg(Color::Cyan)),
        LinkState::Ended => Span::styled(format!("run {short} ended  "), app.theme.fg(Color::Cyan)),
        LinkState::Lost(_) => Span::styled(format!(" CONNECTION LOST ({short}) "), app.theme.alert().add_modifier(Modifier::REVERSED)),
    }
}

/// The page tabs of the compact layout.
pub fn draw_tabs(f: &mut Frame, area: Rect, app: &App) {
    let keys = [Action::Page1, Action::Page2, Action::Page3, Action::Page4];
    let titles: Vec<String> = Page::ALL
        .iter()
        .zip(keys)
        .map(|(p, a)| format!("{} {}", app.bindings.label(a), p.title()))
        .collect();
    let selected = Page::ALL.iter().position(|p| *p == app.page).unwrap_or(0);
    let tabs = Tabs::new(titles)
        .select(selected)
        .highlight_style(app.theme.strong().add_modifier(Modifier::REVERSED))
        .style(app.theme.label());
    f.render_widget(tabs, area);
}

/// A rectangle of at most `w` × `h` centred in `area`.
pub fn centred(area: Rect, w: u16, h: u16) -> Rect {
    let (w, h) = (w.min(area.width), h.min(area.height));
    Rect {
        x: area.x + (area.width - w) / 2,
        y: area.y + (area.height - h) / 2,
        width: w,
        height: h,
    }
}

/// The help overlay listing every binding: one column when it fits, else two; descriptions that
/// do not fit their column wrap onto the next line instead of being cut.
pub fn draw_help(f: &mut Frame, area: Rect, app: &App) {
    let build = app.snapshot.build.is_some();
    let labels: Vec<(String, String)> = ACTIONS
        .iter()
        .map(|&(a, ..)| {
            let refused = build && crate::ui::app::plans_the_moves(a);
            let what = if refused {
                format!("{} (not in a build)", a.description())
            } else {
                a.description().to_string()
            };
            (app.bindings.labels(a), what)
        })
        .collect();
    let key_w = labels.iter().map(|(k, _)| k.chars().count()).max().unwrap_or(1) + 1;
    let one = help_lines(&labels, key_w, usize::from(area.width.min(72).saturating_sub(2)));
    let two = usize::from(area.height) < one.len() + 2;
    let (width, per_col) = if two {
        let w = area.width.min(158);
        (w, usize::from(w.saturating_sub(3) / 2))
    } else {
        (area.width.min(72), usize::from(area.width.min(72).saturating_sub(2)))
    };
    let items: Vec<Vec<String>> = labels.iter().map(|l| help_lines(std::slice::from_ref(l), key_w, per_col)).collect();
    let cols = if two { split_even(&items) } else { vec![items.concat()] };
    let rows = cols.iter().map(Vec::len).max().unwrap_or(0) as u16;
    let rect = centred(area, width, rows + 2);
    f.render_widget(Clear, rect);
    let block = Block::bordered().title(" Keys (any key closes) ").border_style(app.theme.fg(Color::Cyan));
    let inner = block.inner(rect);
    f.render_widget(block, rect);
    let areas: Vec<Rect> = if two {
        Layout::horizontal([Constraint::Fill(1); 2]).spacing(1).split(inner).to_vec()
    } else {
        vec![inner]
    };
    for (col, lines) in areas.iter().zip(&cols) {
        let text: Vec<Line> = lines
            .iter()
            .map(|l| {
                let (k, d) = l.split_at(l.char_indices().nth(key_w).map_or(l.len(), |(i, _)| i));
                Line::from(vec![Span::styled(k.to_string(), app.theme.fg(Color::Cyan)), Span::raw(d.to_string())])
            })
            .collect();
        f.render_widget(Paragraph::new(text), *col);
    }
}

/// Lines of `key  description`, the description word-wrapped to `width` columns in all.
fn help_lines(items: &[(String, String)], key_w: usize, width: usize) -> Vec<String> {
    let desc_w = width.saturating_sub(key_w).max(8);
    let mut out = Vec::new();
    for (key, desc) in items {
        let mut line = format!("{key:<key_w$}");
        let mut used = 0;
        for word in desc.split_whitespace() {
            let n = word.chars().count();
            if used > 0 && used + 1 + n > desc_w {
                out.push(std::mem::replace(&mut line, " ".repeat(key_w)));
                used = 0;
            }
            if used > 0 {
                line.push(' ');
                used += 1;
            }
            line.push_str(word);
            used += n;
        }
        out.push(line);
    }
    out
}

/// Splits items (each a few lines) into two columns of about equal height, in order.
fn split_even(items: &[Vec<String>]) -> Vec<Vec<String>> {
    let total: usize = items.iter().map(Vec::len).sum();
    let mut first = Vec::new();
    let mut k = 0;
    while k < items.len() && first.len() + items[k].len() <= total.div_ceil(2) {
        first.extend(items[k].iter().cloned());
        k += 1;
    }
    vec![first, items[k..].concat()]
}

/// The question waiting for a yes.
pub fn draw_question(f: &mut Frame, area: Rect, app: &App, q: Question) {
    let yes = app.bindings.label(Action::Confirm);
    let text = q.text();
    let rect = centred(area, 50, 6);
    f.render_widget(Clear, rect);
    let body = vec![
        Line::styled(text, app.theme.strong()),
        Line::raw(""),
        Line::raw(format!("{yes} = yes, any other key = no")),
    ];
    let p = Paragraph::new(body)
        .wrap(Wrap { trim: true })
        .block(Block::bordered().title(" Confirm ").border_style(app.theme.alert()));
    f.render_widget(p, rect);
}

/// Says how much room is needed instead of drawing a broken layout.
pub fn draw_too_small(f: &mut Frame, area: Rect, app: &App, need: (u16, u16)) {
    let (status, style) = status_text(app);
    let lines = vec![
        Line::raw(format!(
            "mamstm needs {}×{}; this terminal is {}×{}.",
            need.0, need.1, area.width, area.height
        )),
        Line::raw("Enlarge the window."),
        Line::styled(status, style),
    ];
    // A question waiting for its yes must not be hidden: a blind key would answer it.
    let mut lines = lines;
    if let Some(q) = app.question {
        let yes = app.bindings.label(Action::Confirm);
        lines.push(Line::styled(format!("{} {yes} = yes, any other key = no", q.text()), app.theme.alert()));
    }
    f.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), area);
}
