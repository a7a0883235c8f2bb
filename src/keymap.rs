//! Key bindings: the actions a key can trigger, their defaults, parsing of `[keys]` and
//! duplicate detection. The status bar and the help overlay are generated from these.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use std::collections::{BTreeMap, HashMap};
use std::fmt;

/// Something the user can ask for with a key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Action {
    /// Pause or resume the session.
    Pause,
    /// Switch vertical ↔ lateral.
    Mode,
    /// Enter goal-edit mode.
    GoalEdit,
    /// Cursor (or view) left.
    Left,
    /// Cursor (or view) right.
    Right,
    /// Cursor (or view) up.
    Up,
    /// Cursor (or view) down.
    Down,
    /// Fine step left.
    FineLeft,
    /// Fine step right.
    FineRight,
    /// Fine step up.
    FineUp,
    /// Fine step down.
    FineDown,
    /// Add a goal at the cursor.
    AddGoal,
    /// Delete the active moiety's last goal.
    DeleteGoal,
    /// Leave goal-edit mode, close the help or a question.
    Leave,
    /// Select the moiety under the cursor, or the next one.
    SelectMoiety,
    /// Read the instrument's tip position as a new goal.
    GoalFromTip,
    /// Read the instrument's tip position as the active moiety's position.
    MoietyFromTip,
    /// Lower ε by 0.05.
    EpsilonDown,
    /// Raise ε by 0.05.
    EpsilonUp,
    /// Measure the Action Space Mask around the active moiety.
    MeasureMask,
    /// A build: skip the moving block (left where it is, avoided), go on with the next.
    SkipBlock,
    /// A build: stop the move under way, image and plan again.
    Replan,
    /// The tip has changed: the agents learn again how often each action moves the moiety.
    TipChanged,
    /// Abort the run (asks first).
    Abort,
    /// Answer yes to a question.
    Confirm,
    /// Quit (asks first while a run is going on).
    Quit,
    /// Show or hide the help.
    Help,
    /// Zoom the map in.
    ZoomIn,
    /// Zoom the map out.
    ZoomOut,
    /// Centre the map on the active moiety (again: fit everything).
    Centre,
    /// Next page.
    NextPage,
    /// Previous page.
    PrevPage,
    /// Page 1: main.
    Page1,
    /// Page 2: ASM table.
    Page2,
    /// Page 3: rewards.
    Page3,
    /// Page 4: events log.
    Page4,
    /// Events log: older lines.
    LogOlder,
    /// Events log: newer lines.
    LogNewer,
    /// Events log: back to the newest (and follow it).
    LogNewest,
    /// Events log: all lines, no manipulations, manipulations only.
    LogFilter,
    /// The last scan: beside the map, instead of it, or not shown.
    ScanView,
}

/// Every action, in help order, with its config name, default keys and description.
pub const ACTIONS: &[(Action, &str, &str, &str)] = &[
    (Action::Pause, "pause", "p", "pause / resume"),
    (Action::Mode, "mode", "m", "vertical ↔ lateral"),
    (Action::GoalEdit, "goal_edit", "g", "goal edit: map cursor"),
    (Action::Left, "left", "Left h", "cursor left / pan map"),
    (Action::Right, "right", "Right l", "cursor right"),
    (Action::Up, "up", "Up k", "cursor up"),
    (Action::Down, "down", "Down j", "cursor down"),
    (Action::FineLeft, "fine_left", "Shift-Left H", "cursor left, fine step"),
    (Action::FineRight, "fine_right", "Shift-Right L", "cursor right, fine step"),
    (Action::FineUp, "fine_up", "Shift-Up K", "cursor up, fine step"),
    (Action::FineDown, "fine_down", "Shift-Down J", "cursor down, fine step"),
    (Action::AddGoal, "add_goal", "Enter", "add a goal at the cursor"),
    (Action::DeleteGoal, "delete_goal", "d Backspace", "delete the last goal"),
    (Action::Leave, "leave", "Esc", "leave goal edit / close"),
    (Action::SelectMoiety, "select_moiety", "s", "select moiety (cursor)"),
    (Action::GoalFromTip, "goal_from_tip", "r", "tip position as new goal"),
    (Action::MoietyFromTip, "moiety_from_tip", "R", "tip position → moiety"),
    (Action::EpsilonDown, "epsilon_down", "e", "lower ε by 0.05"),
    (Action::EpsilonUp, "epsilon_up", "E", "raise ε by 0.05"),
    (Action::MeasureMask, "measure_mask", "A", "measure the ASM (page 2)"),
    (Action::SkipBlock, "skip_block", "n", "build: skip this block"),
    (Action::Replan, "replan", "b", "build: re-plan now"),
    (Action::TipChanged, "tip_changed", "T", "the tip changed: relearn"),
    (Action::Abort, "abort", "x Ctrl-c", "abort, safe state (asks)"),
    (Action::Confirm, "confirm", "y", "yes (to a question)"),
    (Action::Quit, "quit", "q", "quit (asks if running)"),
    (Action::Help, "help", "?", "this help"),
    (Action::ZoomIn, "zoom_in", "+ =", "zoom in"),
    (Action::ZoomOut, "zoom_out", "-", "zoom out"),
    (Action::Centre, "centre", "c", "centre moiety / fit all"),
    (Action::NextPage, "next_page", "Tab", "next page"),
    (Action::PrevPage, "prev_page", "BackTab", "previous page"),
    (Action::Page1, "page_main", "1", "page: main"),
    (Action::Page2, "page_asm", "2", "page: ASM table"),
    (Action::Page3, "page_rewards", "3", "page: rewards"),
    (Action::Page4, "page_log", "4", "page: events log"),
    (Action::LogOlder, "log_older", "PageUp", "log: scroll back"),
    (Action::LogNewer, "log_newer", "PageDown", "log: scroll forward"),
    (Action::LogNewest, "log_newest", "End", "log: newest, follow"),
    (Action::LogFilter, "log_filter", "f", "log: filter lines"),
    (Action::ScanView, "scan_view", "i", "scan: beside/instead/off"),
];

impl Action {
    /// The name used in `[keys]`.
    pub fn name(self) -> &'static str {
        ACTIONS.iter().find(|a| a.0 == self).map_or("?", |a| a.1)
    }

    /// What it does, for the help.
    pub fn description(self) -> &'static str {
        ACTIONS.iter().find(|a| a.0 == self).map_or("?", |a| a.3)
    }

    fn from_name(name: &str) -> Option<Self> {
        ACTIONS.iter().find(|a| a.1 == name).map(|a| a.0)
    }
}

/// One key with its modifiers, as written in the config (`p`, `E`, `Ctrl-c`, `Shift-Up`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Key {
    /// The key.
    pub code: KeyCode,
    /// Ctrl / Alt / Shift (Shift is dropped for characters: the case carries it).
    pub mods: KeyModifiers,
}

impl Key {
    /// The key of a terminal event, normalised like parsed keys.
    pub fn from_event(ev: &KeyEvent) -> Self {
        Self::normalised(ev.code, ev.modifiers)
    }

    fn normalised(code: KeyCode, mods: KeyModifiers) -> Self {
        let keep = KeyModifiers::CONTROL | KeyModifiers::ALT | KeyModifiers::SHIFT;
        let mut mods = mods & keep;
        // Terminals disagree on whether 'E' carries SHIFT and BackTab carries SHIFT.
        if matches!(code, KeyCode::Char(_) | KeyCode::BackTab) {
            mods.remove(KeyModifiers::SHIFT);
        }
        Self { code, mods }
    }

    /// Parses one key; the error says what is accepted.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut mods = KeyModifiers::NONE;
        let mut rest = text;
        while let Some((prefix, tail)) = rest.split_once('-').filter(|(p, t)| !p.is_empty() && !t.is_empty()) {
            mods |= match prefix.to_ascii_lowercase().as_str() {
                "ctrl" => KeyModifiers::CONTROL,
                "alt" => KeyModifiers::ALT,
                "shift" => KeyModifiers::SHIFT,
                _ => break,
            };
            rest = tail;
        }
        let code = parse_code(rest).ok_or_else(|| {
            format!("`{text}` is not a key (a character, F1…F12, Enter, Esc, Tab, BackTab, Backspace, Space, Up, Down, Left, Right, Home, End, PageUp, PageDown, Delete, Insert; prefixes Ctrl-, Alt-, Shift-)")
        })?;
        Ok(Self::normalised(code, mods))
    }
}

const NAMED: &[(&str, KeyCode)] = &[
    ("Enter", KeyCode::Enter),
    ("Esc", KeyCode::Esc),
    ("Tab", KeyCode::Tab),
    ("BackTab", KeyCode::BackTab),
    ("Backspace", KeyCode::Backspace),
    ("Space", KeyCode::Char(' ')),
    ("Up", KeyCode::Up),
    ("Down", KeyCode::Down),
    ("Left", KeyCode::Left),
    ("Right", KeyCode::Right),
    ("Home", KeyCode::Home),
    ("End", KeyCode::End),
    ("PageUp", KeyCode::PageUp),
    ("PageDown", KeyCode::PageDown),
    ("Delete", KeyCode::Delete),
    ("Insert", KeyCode::Insert),
];

fn parse_code(s: &str) -> Option<KeyCode> {
    let mut chars = s.chars();
    if let (Some(c), None) = (chars.next(), chars.next()) {
        return (!c.is_whitespace() && !c.is_control()).then_some(KeyCode::Char(c));
    }
    if let Some(n) = s
        .strip_prefix(['F', 'f'])
        .and_then(|n| n.parse::<u8>().ok())
        .filter(|n| (1..=12).contains(n))
    {
        return Some(KeyCode::F(n));
    }
    NAMED.iter().find(|(name, _)| name.eq_ignore_ascii_case(s)).map(|(_, c)| *c)
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (m, name) in [
            (KeyModifiers::CONTROL, "Ctrl-"),
            (KeyModifiers::ALT, "Alt-"),
            (KeyModifiers::SHIFT, "Shift-"),
        ] {
            if self.mods.contains(m) {
                f.write_str(name)?;
            }
        }
        match self.code {
            KeyCode::Char(' ') => f.write_str("Space"),
            KeyCode::Char(c) => write!(f, "{c}"),
            KeyCode::F(n) => write!(f, "F{n}"),
            code => match NAMED.iter().find(|(_, c)| *c == code) {
                Some((name, _)) => f.write_str(name),
                None => write!(f, "{code:?}"),
            },
        }
    }
}

/// A problem in `[keys]`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// The action name is not known.
    #[error("keys.{0}: unknown action (known: {1})")]
    UnknownAction(String, String),
    /// The key does not parse.
    #[error("keys.{0}: {1}")]
    BadKey(String, String),
    /// Two actions share a key.
    #[error("keys: `{key}` is bound to both `{first}` and `{second}`")]
    Duplicate {
        /// The key.
        key: String,
        /// One action.
        first: &'static str,
        /// The other.
        second: &'static str,
    },
}

/// The bindings in force: key → action, and action → keys for help and status bar.
#[derive(Debug, Clone, PartialEq)]
pub struct Bindings {
    by_key: HashMap<Key, Action>,
    by_action: BTreeMap<Action, Vec<Key>>,
}

impl Default for Bindings {
    fn default() -> Self {
        Self::from_config(&BTreeMap::new()).expect("the default bindings are consistent")
    }
}

impl Bindings {
    /// The defaults overridden by `[keys]` (action name → whitespace-separated keys).
    pub fn from_config(keys: &BTreeMap<String, String>) -> Result<Self, KeyError> {
        if let Some(unknown) = keys.keys().find(|k| Action::from_name(k).is_none()) {
            let known: Vec<&str> = ACTIONS.iter().map(|a| a.1).collect();
            return Err(KeyError::UnknownAction(unknown.clone(), known.join(", ")));
        }
        let mut b = Self {
            by_key: HashMap::new(),
            by_action: BTreeMap::new(),
        };
        for &(action, name, default, _) in ACTIONS {
            let text = keys.get(name).map_or(default, String::as_str);
            for word in text.split_whitespace() {
                let key = Key::parse(word).map_err(|e| KeyError::BadKey(name.into(), e))?;
                b.bind(key, action)?;
            }
        }
        Ok(b)
    }

    fn bind(&mut self, key: Key, action: Action) -> Result<(), KeyError> {
        if let Some(&other) = self.by_key.get(&key) {
            return Err(KeyError::Duplicate {
                key: key.to_string(),
                first: other.name(),
                second: action.name(),
            });
        }
        self.by_key.insert(key, action);
        self.by_action.entry(action).or_default().push(key);
        Ok(())
    }

    /// The action of a key event, if bound.
    pub fn action(&self, ev: &KeyEvent) -> Option<Action> {
        self.by_key.get(&Key::from_event(ev)).copied()
    }

    /// The keys of an action (possibly none: unbound by the config).
    pub fn keys(&self, action: Action) -> &[Key] {
        self.by_action.get(&action).map_or(&[], Vec::as_slice)
    }

    /// The first key of an action as text, or `-` when unbound.
    pub fn label(&self, action: Action) -> String {
        self.keys(action).first().map_or_else(|| "-".into(), Key::to_string)
    }

    /// All keys of an action joined with `/`.
    pub fn labels(&self, action: Action) -> String {
        let all: Vec<String> = self.keys(action).iter().map(Key::to_string).collect();
        if all.is_empty() { "(unbound)".into() } else { all.join("/") }
    }
}
