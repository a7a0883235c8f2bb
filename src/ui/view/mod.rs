//! Drawing: picks a layout for the terminal size and renders every panel from the [`App`].
//!
//! Full layout (≥ 160×48): everything at once. Compact (≥ 80×24): page tabs, main page with
//! map, state, action and a reward strip; ASM, rewards and log on their own pages. Both end with
//! the instrument line and the status bar.
//! Smaller: a notice saying how much room is needed.

pub mod asm;
pub mod chrome;
pub mod instrument;
pub mod log;
pub mod map;
pub mod map_labels;
pub mod panels;
pub mod plan;
pub mod rewards;
pub mod scan;

use crate::ui::app::{App, Page, SCAN_BESIDE_MIN_W, ScanPane};
use panels::{ACTION_HEIGHT, STATE_HEIGHT};
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};

/// Smallest terminal drawn (the compact layout is designed for it).
pub const MIN_SIZE: (u16, u16) = (80, 24);
/// Smallest terminal for the full layout.
pub const FULL_SIZE: (u16, u16) = (160, 48);
/// Width of the side column (state and action).
const SIDE_W: u16 = 46;

/// Draws the whole screen.
pub fn draw(f: &mut Frame, app: &App) {
    let area = f.area();
    if area.width < MIN_SIZE.0 || area.height < MIN_SIZE.1 {
        return chrome::draw_too_small(f, area, app, MIN_SIZE);
    }
    let [body, line, bar] = Layout::vertical([Constraint::Fill(1), Constraint::Length(1), Constraint::Length(1)]).areas(area);
    if area.width >= FULL_SIZE.0 && area.height >= FULL_SIZE.1 {
        draw_full(f, body, app);
    } else {
        draw_compact(f, body, app);
    }
    instrument::draw(f, line, app);
    chrome::draw_status_bar(f, bar, app);
    if app.help {
        chrome::draw_help(f, area, app);
    }
    if let Some(q) = app.question {
        chrome::draw_question(f, area, app, q);
    }
}

/// The map, the last scan, or both side by side, as the scan pane says.
fn surface(f: &mut Frame, area: Rect, app: &App) {
    match app.scan_pane {
        ScanPane::Instead => scan::draw(f, area, app),
        ScanPane::Beside if app.scan.is_some() && area.width >= SCAN_BESIDE_MIN_W => {
            let w = scan::wanted_width(app, area.height).min(area.width / 2);
            let [m, s] = Layout::horizontal([Constraint::Fill(1), Constraint::Length(w)]).areas(area);
            map::draw(f, m, app);
            scan::draw(f, s, app);
        }
        _ => map::draw(f, area, app),
    }
}

fn side(f: &mut Frame, area: Rect, app: &App, rest: impl FnOnce(&mut Frame, Rect)) {
    let [s, a, r] = Layout::vertical([Constraint::Length(STATE_HEIGHT), Constraint::Length(ACTION_HEIGHT), Constraint::Fill(1)]).areas(area);
    panels::draw_state(f, s, app);
    panels::draw_action(f, a, app);
    if r.height > 2 {
        rest(f, r);
    }
}

fn draw_full(f: &mut Frame, area: Rect, app: &App) {
    // The bottom row is as tall as the ASM table with its legend (at least 16).
    let bottom_h = asm::wanted_height(app).clamp(16, 24);
    let [top, bottom] = Layout::vertical([Constraint::Fill(1), Constraint::Length(bottom_h)]).areas(area);
    let [map_area, side_area] = Layout::horizontal([Constraint::Fill(1), Constraint::Length(SIDE_W)]).areas(top);
    surface(f, map_area, app);
    side(f, side_area, app, |f, r| rewards::draw_per_goal(f, r, app));
    let [asm_area, rew, log_area] =
        Layout::horizontal([Constraint::Length(asm::wanted_width(app)), Constraint::Fill(1), Constraint::Fill(1)]).areas(bottom);
    asm::draw(f, asm_area, app);
    rewards::draw_rewards(f, rew, app);
    log::draw(f, log_area, app);
}

fn draw_compact(f: &mut Frame, area: Rect, app: &App) {
    let [tabs, page] = Layout::vertical([Constraint::Length(1), Constraint::Fill(1)]).areas(area);
    chrome::draw_tabs(f, tabs, app);
    match app.page {
        Page::Main => {
            let [top, strip] = Layout::vertical([Constraint::Fill(1), Constraint::Length(3)]).areas(page);
            let [map_area, side_area] = Layout::horizontal([Constraint::Fill(1), Constraint::Length(SIDE_W - 6)]).areas(top);
            surface(f, map_area, app);
            side(f, side_area, app, |f, r| log::draw(f, r, app));
            rewards::draw_strip(f, strip, app);
        }
        Page::Asm => asm::draw(f, page, app),
        Page::Rewards => {
            let [a, b] = Layout::vertical([Constraint::Fill(3), Constraint::Fill(2)]).areas(page);
            rewards::draw_rewards(f, a, app);
            rewards::draw_per_goal(f, b, app);
        }
        Page::Log => log::draw(f, page, app),
    }
}
