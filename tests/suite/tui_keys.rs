//! Key tests: the real loop over a fake session, driven by synthetic key presses.

use crate::tui_common::{ch, drive, drive_paced, key};
use mamstm::config::input::Mode;
use mamstm::session::{Command, RunStatus};
use mamstm::ui::ExitReason;
use mamstm::ui::fake::demo_snapshot;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use std::time::Duration;

const SMALL: (u16, u16) = (80, 24);

#[tokio::test]
async fn pause_shows_paused_and_resume_follows() {
    let d = drive(demo_snapshot(), SMALL, vec![ch('p')]).await;
    assert_eq!(d.received, vec![Command::Pause]);
    assert!(d.screen.contains("status paused"), "{}", d.screen);
    assert!(d.screen.contains("p resume"), "status bar offers resume:\n{}", d.screen);
    let d = drive(demo_snapshot(), SMALL, vec![ch('p'), ch('p')]).await;
    assert_eq!(d.received, vec![Command::Pause, Command::Resume]);
    assert!(d.screen.contains("status running"), "{}", d.screen);
}

#[tokio::test]
async fn key_releases_and_repeats_are_ignored() {
    let mut release = ch('p');
    release.kind = KeyEventKind::Release;
    let mut repeat = ch('m');
    repeat.kind = KeyEventKind::Repeat;
    let d = drive(demo_snapshot(), SMALL, vec![release, repeat]).await;
    assert!(d.received.is_empty(), "{:?}", d.received);
}

#[tokio::test]
async fn goal_edit_adds_and_deletes_goals_in_the_session() {
    // Cursor starts on the current goal (3, 1); step at this zoom: see the title.
    let keys = vec![
        ch('g'),
        key(KeyCode::Right),
        ch('k'),
        KeyEvent::new(KeyCode::Left, KeyModifiers::SHIFT),
        key(KeyCode::Enter),
        ch('d'),
        key(KeyCode::Backspace),
        key(KeyCode::Esc),
    ];
    let d = drive(demo_snapshot(), SMALL, keys).await;
    let [Command::AddGoal((x, y)), Command::DeleteLastGoal, Command::DeleteLastGoal] = d.received.as_slice() else {
        panic!("{:?}", d.received)
    };
    // One coarse right, one coarse up, one fine left from (3, 1): x > 3, y > 1.
    assert!(*x > 3.0 && *y > 1.0 && *x - 3.0 < *y - 1.0, "goal at ({x}, {y})");
    // The fake applied add, delete, delete: goals 1 and 2 of 3 remain... down to the current one.
    assert!(d.screen.contains("goal 2 of 2"), "{}", d.screen);
    assert!(!d.screen.contains("Goal edit"), "Esc leaves goal edit:\n{}", d.screen);
}

#[tokio::test]
async fn refused_command_is_reported() {
    let mut s = demo_snapshot();
    s.moieties[0].goals.truncate(1);
    s.moieties[0].goal_index = 1;
    let d = drive(s, SMALL, vec![ch('d')]).await;
    assert_eq!(d.received, vec![Command::DeleteLastGoal]);
    assert!(d.screen.contains("no goal left to delete"), "{}", d.screen);
}

#[tokio::test]
async fn mode_switch_reaches_the_session() {
    let d = drive(demo_snapshot(), SMALL, vec![ch('m')]).await;
    assert_eq!(d.received, vec![Command::SetMode(Mode::Lateral)]);
    assert!(d.screen.contains("mode lateral"), "{}", d.screen);
}

#[tokio::test]
async fn epsilon_steps_and_clamps() {
    let d = drive(demo_snapshot(), SMALL, vec![ch('e'), ch('e'), ch('E')]).await;
    let eps: Vec<f64> = d
        .received
        .iter()
        .map(|c| if let Command::SetEpsilon(e) = c { *e } else { panic!("{c:?}") })
        .collect();
    assert!(
        (eps[0] - 0.25).abs() < 1e-9 && (eps[1] - 0.20).abs() < 1e-9 && (eps[2] - 0.25).abs() < 1e-9,
        "{eps:?}"
    );
    assert!(d.screen.contains("ε 0.25"), "{}", d.screen);
    let mut s = demo_snapshot();
    s.epsilon = 0.98;
    let d = drive(s, SMALL, vec![ch('E')]).await;
    assert_eq!(d.received, vec![Command::SetEpsilon(1.0)]);
}

#[tokio::test]
async fn select_cycles_moieties() {
    let d = drive(demo_snapshot(), SMALL, vec![ch('s')]).await;
    assert_eq!(d.received, vec![Command::SelectMoiety(1)]);
    assert!(d.screen.contains("moiety 1 (2 in all)"), "{}", d.screen);
}

#[tokio::test]
async fn abort_asks_then_sends_abort_and_shows_the_safe_state() {
    // Issue 30 §5: the run pauses while the question is open (nothing moves while the user decides).
    let d = drive(demo_snapshot(), SMALL, vec![ch('x')]).await;
    assert_eq!(d.received, vec![Command::Pause], "only a pause before the confirmation");
    assert!(d.screen.contains("Abort the run?"), "{}", d.screen);
    let d = drive(demo_snapshot(), SMALL, vec![ch('x'), ch('n')]).await;
    assert_eq!(d.received, vec![Command::Pause, Command::Resume], "any other key cancels and resumes");
    let d = drive(demo_snapshot(), SMALL, vec![ch('x'), ch('y')]).await;
    assert_eq!(d.received, vec![Command::Pause, Command::Abort]);
    assert!(d.screen.contains("aborted: instrument in the safe state"), "{}", d.screen);
    assert!(
        !d.screen.contains("aborting"),
        "issue 28 §21: 'aborting' left standing after the abort\n{}",
        d.screen
    );
    assert_eq!(d.reason, ExitReason::InputClosed, "the UI stays after an abort");
    // Paused by the user before: the question leaves it paused.
    let d = drive(demo_snapshot(), SMALL, vec![ch('p'), ch('x'), ch('n')]).await;
    assert_eq!(d.received, vec![Command::Pause], "{:?}", d.received);
}

/// Issue 30 §2: `R` moves where the session manipulates, so it asks first.
#[tokio::test]
async fn moiety_from_tip_asks_before_it_is_sent() {
    let d = drive(demo_snapshot(), SMALL, vec![ch('R')]).await;
    assert_eq!(d.received, vec![Command::Pause], "nothing but a pause before the confirmation");
    assert!(d.screen.contains("Take the tip position as the moiety's?"), "{}", d.screen);
    let d = drive(demo_snapshot(), SMALL, vec![ch('R'), ch('n')]).await;
    assert_eq!(d.received, vec![Command::Pause, Command::Resume], "any other key cancels");
    let d = drive(demo_snapshot(), SMALL, vec![ch('R'), ch('y')]).await;
    assert_eq!(d.received, vec![Command::Pause, Command::MoietyFromTip, Command::Resume]);
}

#[tokio::test]
async fn quit_while_running_confirms_and_aborts() {
    let d = drive(demo_snapshot(), SMALL, vec![ch('q'), ch('y')]).await;
    assert_eq!(d.received, vec![Command::Pause, Command::Abort]);
    assert_eq!(d.reason, ExitReason::Quit);
    let mut s = demo_snapshot();
    s.status = RunStatus::Finished;
    let d = drive(s, SMALL, vec![ch('q')]).await;
    assert_eq!((d.received.len(), d.reason), (0, ExitReason::Quit), "a finished run quits at once");
}

#[tokio::test]
async fn finished_run_still_accepts_keys() {
    let mut s = demo_snapshot();
    s.status = RunStatus::Finished;
    let d = drive(s, SMALL, vec![ch('2'), ch('p')]).await;
    assert!(d.screen.contains("Action space mask"), "page 2 shown:\n{}", d.screen);
    assert!(d.screen.contains("the run has ended (finished)"), "{}", d.screen);
    assert!(d.received.is_empty());
}

#[tokio::test]
async fn tab_cycles_pages_and_help_opens() {
    let d = drive(demo_snapshot(), SMALL, vec![key(KeyCode::Tab), key(KeyCode::Tab)]).await;
    assert!(d.screen.contains("Manipulations per goal"), "page 3:\n{}", d.screen);
    let d = drive(demo_snapshot(), SMALL, vec![ch('?')]).await;
    assert!(d.screen.contains("Keys (any key closes)"), "{}", d.screen);
}

#[tokio::test]
async fn select_under_the_cursor_takes_an_overview_adsorbate_as_a_new_moiety() {
    let mut s = demo_snapshot();
    // An adsorbate where goal edit puts the cursor (on the current goal).
    let at = s.moieties[s.active].goals[s.moieties[s.active].goal_index];
    s.adsorbates = vec![at];
    let d = drive(s, SMALL, vec![ch('g'), ch('s')]).await;
    assert_eq!(d.received, vec![Command::AddMoiety(at)]);
}

/// What a Windows console reports for one key stroke: the press, then the release (crossterm
/// reads `KEY_EVENT_RECORD`s, key-down and key-up); upper-case letters carry SHIFT there.
fn windows_stroke(code: KeyCode, mods: KeyModifiers) -> [KeyEvent; 2] {
    let press = KeyEvent::new_with_kind(code, mods, KeyEventKind::Press);
    [press, KeyEvent::new_with_kind(code, mods, KeyEventKind::Release)]
}

#[tokio::test]
async fn windows_press_release_pairs_act_once_per_stroke() {
    let strokes = [
        (KeyCode::Char('g'), KeyModifiers::NONE),
        (KeyCode::Right, KeyModifiers::NONE),
        (KeyCode::Left, KeyModifiers::SHIFT),
        (KeyCode::Enter, KeyModifiers::NONE),
        (KeyCode::Esc, KeyModifiers::NONE),
        (KeyCode::Char('E'), KeyModifiers::SHIFT),
        (KeyCode::Char('p'), KeyModifiers::NONE),
    ];
    let presses: Vec<KeyEvent> = strokes.iter().map(|&(c, m)| KeyEvent::new(c, m)).collect();
    let windows: Vec<KeyEvent> = strokes.iter().flat_map(|&(c, m)| windows_stroke(c, m)).collect();
    let unix = drive(demo_snapshot(), SMALL, presses).await;
    let win = drive(demo_snapshot(), SMALL, windows).await;
    assert_eq!(win.received, unix.received);
    // add goal, ε up, pause: each once, although every key also arrived as a release.
    let [Command::AddGoal(_), Command::SetEpsilon(_), Command::Pause] = win.received.as_slice() else {
        panic!("{:?}", win.received)
    };
    assert!(win.screen.contains("status paused"), "{}", win.screen);
}

#[tokio::test]
async fn holding_zoom_stays_within_bounds_and_the_cursor_still_moves() {
    // Zoom was unbounded: held `+` went on to ×1e49 and beyond (cursor step 0: the cursor could
    // not move), held `-` towards ×0 (step inf: a goal at infinity).
    for (key_char, ok) in [('+', (|z: f64| z <= 1e4) as fn(f64) -> bool), ('-', |z: f64| z >= 0.01)] {
        let mut keys = vec![ch(key_char); 100];
        keys.extend([ch('g'), key(KeyCode::Enter), key(KeyCode::Right), key(KeyCode::Enter)]);
        // A held key repeats every few ms; the goal keys at the end send commands of their own.
        let d = drive_paced(demo_snapshot(), SMALL, keys, Duration::from_millis(2)).await;
        let [Command::AddGoal(a), Command::AddGoal(b)] = d.received.as_slice() else {
            panic!("{key_char}: {:?}", d.received)
        };
        assert!(b.0.is_finite() && b.0 > a.0 && b.1 == a.1, "{key_char}: {a:?} → {b:?}");
        let d = drive_paced(demo_snapshot(), SMALL, vec![ch(key_char); 100], Duration::from_millis(2)).await;
        let at = d.screen.find("zoom ×").map(|i| i + "zoom ×".len()).expect("zoom in the title");
        let digits: String = d.screen[at..].chars().take_while(|c| c.is_ascii_digit() || *c == '.').collect();
        let zoom: f64 = digits.parse().unwrap_or_else(|_| panic!("zoom {digits:?}"));
        assert!(ok(zoom), "{key_char}: zoom ×{zoom}");
    }
}
