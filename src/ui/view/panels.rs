//! The state panel (d, φ, bin, goal, mode, ε, counters, status) and the chosen-action panel.

use crate::session::RunStatus;
use crate::ui::app::App;
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph, Wrap};

/// Rows the state panel needs, borders included.
pub const STATE_HEIGHT: u16 = 10;
/// Rows the action panel needs, borders included.
pub const ACTION_HEIGHT: u16 = 7;

fn kv<'a>(app: &App, pairs: &[(&'a str, String)]) -> Line<'a> {
    let mut spans = Vec::new();
    for (i, (k, v)) in pairs.iter().enumerate() {
        if i > 0 {
            spans.push(Span::raw("  "));
        }
        spans.push(Span::styled(format!("{k} "), app.theme.label()));
        spans.push(Span::styled(v.clone(), app.theme.strong()));
    }
    Line::from(spans)
}

/// `hh:mm:ss`.
pub fn hms(seconds: f64) -> String {
    let s = seconds.max(0.0) as u64;
    format!("{:02}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// The run status as words and a style.
pub fn status_text(app: &App) -> (String, Style) {
    let t = &app.theme;
    match &app.snapshot.status {
        RunStatus::Running => ("running".into(), t.fg(Color::Green)),
        RunStatus::Starting => ("starting".into(), t.fg(Color::Green)),
        RunStatus::Paused => ("paused".into(), t.fg(Color::Yellow).add_modifier(ratatui::style::Modifier::BOLD)),
        RunStatus::WaitingForUser(why) => (format!("waiting for the user: {why}"), t.alert()),
        RunStatus::Measuring(what) => (what.clone(), t.fg(Color::Cyan)),
        RunStatus::Aborted => ("aborted: instrument in the safe state".into(), t.alert()),
        RunStatus::Finished if app.snapshot.build.as_ref().is_some_and(|b| b.filled() < b.sites.len()) => {
            ("build stopped short: instrument in the safe state".into(), t.fg(Color::Yellow))
        }
        RunStatus::Finished => ("finished: instrument in the safe state".into(), t.fg(Color::Green)),
        RunStatus::Failed(e) => (format!("failed: {e}"), t.alert()),
    }
}

fn goal_text(app: &App) -> String {
    let s = &app.snapshot;
    match s.moieties.get(s.active) {
        Some(m) if m.goals.is_empty() => "none".into(),
        Some(m) if m.goal_index >= m.goals.len() => format!("all {} reached", m.goals.len()),
        Some(m) => format!("{} of {}", m.goal_index + 1, m.goals.len()),
        None => "-".into(),
    }
}

/// Draws the state panel.
pub fn draw_state(f: &mut Frame, area: Rect, app: &App) {
    let s = &app.snapshot;
    let c = &s.counters;
    let (d, phi) = match &s.state {
        Some(st) => (format!("{:.3} nm", st.d_nm), format!("{:+.1}°", st.phi_deg)),
        None => ("-".into(), "-".into()),
    };
    let (status, style) = status_text(app);
    let lines = vec![
        // The moiety's distance to its goal and the goal's bearing in its frame (the state).
        kv(app, &[("to goal", d), ("φ", phi)]),
        kv(
            app,
            &[
                match &s.build {
                    // A build moves one block at a time: say where it goes, not a moiety index.
                    Some(b) => ("block", block_text(b)),
                    None => ("moiety", format!("{} ({} in all)", s.active, s.moieties.len())),
                },
                ("goal", goal_text(app)),
            ],
        ),
        kv(app, &[("mode", s.mode.name().into()), ("ε", format!("{:.2}", s.epsilon))]),
        kv(
            app,
            &[("manipulations", c.manipulations.to_string()), ("refused", c.refusals.to_string())],
        ),
        kv(app, &[("tried", format!("{} of {} actions", c.distinct_actions, c.n_actions))]),
        kv(app, &[("goals reached", c.goals_reached.to_string()), ("elapsed", hms(s.elapsed_s))]),
        // Instrument time (simulated on the simulator), and the share of it spent imaging.
        kv(app, &instrument_time(&s.instrument_time)),
        Line::from(vec![Span::styled("status ", app.theme.label()), Span::styled(status, style)]),
    ];
    // The status may be long (a wait says why): it wraps onto the spare rows instead of being cut.
    let p = Paragraph::new(lines)
        .wrap(Wrap { trim: false })
        .block(Block::bordered().title(" State ").border_style(app.theme.label()));
    f.render_widget(p, area);
}

/// `instrument 1.04 h  imaging 88 %`.
fn instrument_time(t: &crate::instrument::ledger::InstrumentTime) -> [(&'static str, String); 2] {
    let share = if t.instrument_s > 0.0 {
        format!("{:.0} %", 100.0 * t.imaging_s / t.instrument_s)
    } else {
        "-".into()
    };
    [("instrument", crate::instrument::ledger::duration(t.instrument_s)), ("imaging", share)]
}

/// The block under way in a build: `→ site 3 (Ag)`, or `-` between moves.
fn block_text(b: &crate::session::build_view::BuildView) -> String {
    match b.current_site {
        Some(k) => {
            let species = b
                .moving_species
                .and_then(|m| b.species_name(m))
                .map(|n| format!(" ({n})"))
                .unwrap_or_default();
            format!("→ site {k}{species}")
        }
        None => "-".into(),
    }
}

/// Draws the chosen-action panel.
pub fn draw_action(f: &mut Frame, area: Rect, app: &App) {
    let s = &app.snapshot;
    let mut lines = match &s.action {
        Some(a) => vec![
            kv(app, &[("v", format!("{:.0} mV", a.v_mv)), ("z", format!("{:.3} nm", a.z_nm))]),
            kv(app, &[("x", format!("{:+.2} nm", a.x_nm)), ("y", format!("{:+.2} nm", a.y_nm))]),
            match s.agent {
                // The paper's agent chose by Q(s, a); the model agent has no Q to show.
                crate::config::agent_kind::AgentKind::Paper => kv(
                    app,
                    &[
                        ("choice", if a.explore { "explore".into() } else { "exploit".into() }),
                        ("Q", format!("{:+.3}", a.q)),
                    ],
                ),
                crate::config::agent_kind::AgentKind::Model => kv(
                    app,
                    &[(
                        "choice",
                        if a.explore {
                            "explore".into()
                        } else {
                            "least predicted distance".into()
                        },
                    )],
                ),
            },
        ],
        None => vec![Line::styled("no action yet", app.theme.label())],
    };
    let reward = s.last_reward.map_or("-".into(), |r| format!("{r:+.3}"));
    let moved = s
        .last_displacement_nm
        .map_or("-".into(), |(dx, dy)| format!("({dx:+.2}, {dy:+.2}) nm, |Δ| {:.2}", dx.hypot(dy)));
    lines.push(kv(app, &[("reward", reward)]));
    lines.push(kv(app, &[("moved", moved)]));
    let p = Paragraph::new(lines).block(Block::bordered().title(" Chosen action ").border_style(app.theme.label()));
    f.render_widget(p, area);
}
