//! The one owner of UI state: the latest snapshot, the events log, the page, the map view,
//! goal editing and pending questions. Keys turn into state changes and session commands.

use crate::config::settings::{Marker, Settings};
use crate::keymap::{Action, Bindings};
use crate::session::{Command, Event, RunStatus, Snapshot};
use crate::ui::events_log::{EventsLog, LogKind};
use crate::ui::scan_preview::ScanPreview;
use crate::ui::theme::Theme;
pub use crate::ui::viewport::{Focus, MapView};
use ratatui::crossterm::event::{KeyEvent, KeyEventKind};
use std::sync::Arc;

/// Lines one PageUp / PageDown scrolls the events log.
const LOG_PAGE: usize = 10;
/// ε step of `e` / `E`.
const EPSILON_STEP: f64 = 0.05;
/// Zoom factor of one `+` / `-`.
const ZOOM_STEP: f64 = 1.25;
/// Zoom range: ×0.01 of the fitted view (far beyond the surface) to ×10 000 (pm); unbounded,
/// a held key made the cursor step 0 or infinite.
const ZOOM_RANGE: (f64, f64) = (0.01, 1e4);

/// A page of the compact layout (the full layout shows all at once).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Page {
    /// Map, state, action and a reward strip.
    #[default]
    Main,
    /// The ASM table.
    Asm,
    /// Reward chart and learning curve.
    Rewards,
    /// Events log.
    Log,
}

/// Where the last scan is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ScanPane {
    /// Beside the map where the map's area is wide enough (at least [`SCAN_BESIDE_MIN_W`]).
    #[default]
    Beside,
    /// In the map's place.
    Instead,
    /// Not drawn.
    Off,
}

/// Narrowest map area that takes the scan beside the map.
pub const SCAN_BESIDE_MIN_W: u16 = 80;

impl ScanPane {
    /// What the choice does, for the status line.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Beside => "last scan: beside the map where the map has 80 columns (a 120-column terminal), else the map alone",
            Self::Instead => "last scan: in the map's place",
            Self::Off => "last scan: not shown",
        }
    }

    /// The next choice of the `scan_view` key.
    pub fn next(self) -> Self {
        match self {
            Self::Beside => Self::Instead,
            Self::Instead => Self::Off,
            Self::Off => Self::Beside,
        }
    }
}

impl Page {
    /// All pages in tab order.
    pub const ALL: [Page; 4] = [Page::Main, Page::Asm, Page::Rewards, Page::Log];

    /// Tab title.
    pub fn title(self) -> &'static str {
        match self {
            Page::Main => "Main",
            Page::Asm => "ASM",
            Page::Rewards => "Rewards",
            Page::Log => "Log",
        }
    }

    fn index(self) -> usize {
        Self::ALL.iter().position(|p| *p == self).unwrap_or(0)
    }

    fn offset(self, by: isize) -> Self {
        let n = Self::ALL.len() as isize;
        Self::ALL[(self.index() as isize + by).rem_euclid(n) as usize]
    }
}

/// A question waiting for `y`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Question {
    /// Abort the run?
    Abort,
    /// Quit (and abort the running session)?
    Quit,
    /// Take the tip position as the moiety's (the session then manipulates where it says)?
    MoietyFromTip,
}

impl Question {
    /// The question as asked.
    pub fn text(self) -> &'static str {
        match self {
            Question::Abort => "Abort the run? The instrument goes to the safe state.",
            Question::Quit => "Quit? The run is aborted and the instrument goes to the safe state.",
            Question::MoietyFromTip => "Take the tip position as the moiety's? The next manipulations act there.",
        }
    }
}

/// What the loop should do after a key.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Outcome {
    /// Commands for the session, in order.
    pub commands: Vec<Command>,
    /// Leave the UI (after the session reached a final state, if it was asked to abort).
    pub quit: bool,
}

/// The whole UI state.
#[derive(Debug)]
pub struct App {
    /// Latest snapshot.
    pub snapshot: Arc<Snapshot>,
    /// Events log with its filter, scroll and unacknowledged notice.
    pub log: EventsLog,
    /// Key bindings.
    pub bindings: Bindings,
    /// Current page (compact layout).
    pub page: Page,
    /// Where the last scan is drawn.
    pub scan_pane: ScanPane,
    /// The last scan, levelled once per new image.
    pub scan: Option<ScanPreview>,
    /// Map view.
    pub view: MapView,
    /// The goal-edit cursor (lab nm), when editing.
    pub cursor: Option<(f64, f64)>,
    /// Open question.
    pub question: Option<Question>,
    /// Help overlay shown.
    pub help: bool,
    /// Canvas marker.
    pub marker: Marker,
    /// Colours (or none, under NO_COLOR).
    pub theme: Theme,
    /// One-line feedback (last refusal, hint).
    pub message: Option<String>,
    /// Abort was sent; waiting for the safe state.
    pub abort_sent: bool,
    /// The run was paused when the open question was asked: "no" resumes it.
    pub paused_for_question: bool,
    /// ε asked for and not yet in a snapshot.
    pending_epsilon: Option<f64>,
    /// Set when this UI is attached to a run hosted by another process (`mamstm attach`):
    /// quitting then detaches and leaves the run going.
    pub link: Option<crate::host::client::Link>,
}

impl App {
    /// A fresh UI over a session's first snapshot.
    pub fn new(snapshot: Arc<Snapshot>, settings: &Settings, bindings: Bindings) -> Self {
        let fitted = crate::ui::viewport::refit(&snapshot, None);
        let scan = ScanPreview::update(None, snapshot.image.as_ref());
        Self {
            snapshot,
            log: EventsLog::default(),
            bindings,
            page: Page::Main,
            scan_pane: ScanPane::Beside,
            scan,
            view: MapView {
                fitted: Some(fitted),
                ..MapView::default()
            },
            cursor: None,
            question: None,
            help: false,
            marker: settings.ui.marker,
            theme: Theme::from_env(),
            message: None,
            abort_sent: false,
            paused_for_question: false,
            pending_epsilon: None,
            link: None,
        }
    }

    /// Takes a new snapshot.
    pub fn set_snapshot(&mut self, snapshot: Arc<Snapshot>) {
        if self.pending_epsilon.is_some_and(|e| (e - snapshot.epsilon).abs() < 1e-9) {
            self.pending_epsilon = None;
        }
        // A plan later, "skip block: at the next step" has happened: do not leave it standing.
        let replanned = snapshot.build.as_ref().map(|b| b.plans) != self.snapshot.build.as_ref().map(|b| b.plans);
        if replanned && self.message.as_deref().is_some_and(|m| m.ends_with(": at the next step")) {
            self.message = None;
        }
        // The run ended by itself while a question was open: nothing is left to confirm.
        if snapshot.status.is_final() {
            self.question = None;
            self.paused_for_question = false;
            // "aborting: reaching the safe state…" has happened: the status line says how it ended.
            if self.message.as_deref().is_some_and(|m| m.contains("aborting")) {
                self.message = None;
            }
        }
        self.view.fitted = Some(crate::ui::viewport::refit(&snapshot, self.view.fitted));
        self.scan = ScanPreview::update(self.scan.take(), snapshot.image.as_ref());
        self.snapshot = snapshot;
    }

    /// Appends an event to the log.
    pub fn push_event(&mut self, event: &Event) {
        tracing::info!(target: "mamstm::ui", "{}", event.describe());
        self.log.push_event(event);
    }

    /// Appends a line of the UI's own to the log.
    pub fn push_log(&mut self, line: String) {
        tracing::info!(target: "mamstm::ui", "{line}");
        self.log.push(line, LogKind::Other);
    }

    /// Whether the session still runs (quitting must ask first).
    pub fn session_running(&self) -> bool {
        !self.snapshot.status.is_final()
    }

    /// Handles one key event (presses only; repeats and releases are ignored).
    pub fn on_key(&mut self, ev: &KeyEvent) -> Outcome {
        if ev.kind != KeyEventKind::Press {
            return Outcome::default();
        }
        let action = self.bindings.action(ev);
        if let Some(q) = self.question.take() {
            return self.answer(q, action == Some(Action::Confirm));
        }
        if self.help {
            self.help = false;
            return Outcome::default();
        }
        match action {
            Some(a) => self.act(a),
            None => Outcome::default(),
        }
    }

    fn answer(&mut self, q: Question, yes: bool) -> Outcome {
        let resume = std::mem::take(&mut self.paused_for_question).then_some(Command::Resume);
        if !yes {
            self.message = Some("cancelled".into());
            return Outcome {
                commands: resume.into_iter().collect(),
                quit: false,
            };
        }
        if q == Question::MoietyFromTip {
            return Outcome {
                commands: std::iter::once(Command::MoietyFromTip).chain(resume).collect(),
                quit: false,
            };
        }
        let abort = self.session_running() && !self.abort_sent;
        if abort {
            self.abort_sent = true;
            self.message = Some("aborting: reaching the safe state…".into());
        }
        Outcome {
            commands: if abort { vec![Command::Abort] } else { vec![] },
            quit: q == Question::Quit,
        }
    }

    fn act(&mut self, a: Action) -> Outcome {
        self.message = None;
        if self.abort_sent && self.session_running() && steers(a) {
            self.message = Some(format!("{}: aborting, reaching the safe state…", a.name()));
            return Outcome::default();
        }
        if self.snapshot.build.is_some() && plans_the_moves(a) {
            self.message = Some(format!(
                "{}: not in a build (its plan chooses the blocks and goals; n skips a block, b re-plans)",
                a.name()
            ));
            return Outcome::default();
        }
        let cmd = |c: Command| Outcome {
            commands: vec![c],
            quit: false,
        };
        match a {
            Action::Pause => return self.pause_toggle(),
            Action::Mode => return cmd(Command::SetMode(self.snapshot.mode.other())),
            Action::GoalEdit => self.enter_goal_edit(),
            Action::Left | Action::Right | Action::Up | Action::Down => self.step(a, false),
            Action::FineLeft | Action::FineRight | Action::FineUp | Action::FineDown => self.step(a, true),
            Action::AddGoal => return self.add_goal(),
            Action::DeleteGoal => return cmd(Command::DeleteLastGoal),
            // Esc also acknowledges the notice held in the status line.
            Action::Leave => {
                self.cursor = None;
                self.log.notice = None;
            }
            Action::SelectMoiety => return self.select_moiety(),
            Action::GoalFromTip => return cmd(Command::GoalFromTip),
            // It moves where the session manipulates: ask first.
            Action::MoietyFromTip => return self.ask(Question::MoietyFromTip),
            Action::EpsilonDown => return self.epsilon(-EPSILON_STEP),
            Action::EpsilonUp => return self.epsilon(EPSILON_STEP),
            Action::MeasureMask => {
                self.page = Page::Asm;
                return Outcome {
                    commands: vec![Command::MeasureMask],
                    quit: false,
                };
            }
            Action::SkipBlock => return self.build_command(Command::SkipBlock),
            Action::Replan => return self.build_command(Command::Replan),
            Action::TipChanged => return cmd(Command::TipChanged),
            Action::Abort => return self.ask(Question::Abort),
            Action::Confirm => {}
            Action::Quit => return self.quit(),
            Action::Help => self.help = true,
            Action::ZoomIn => self.view.zoom = (self.view.zoom * ZOOM_STEP).min(ZOOM_RANGE.1),
            Action::ZoomOut => self.view.zoom = (self.view.zoom / ZOOM_STEP).max(ZOOM_RANGE.0),
            Action::Centre => self.centre(),
            Action::NextPage => self.page = self.page.offset(1),
            Action::PrevPage => self.page = self.page.offset(-1),
            Action::Page1 => self.page = Page::Main,
            Action::Page2 => self.page = Page::Asm,
            Action::Page3 => self.page = Page::Rewards,
            Action::Page4 => self.page = Page::Log,
            Action::LogOlder => self.log.older(LOG_PAGE),
            Action::LogNewer => self.log.newer(LOG_PAGE),
            Action::LogNewest => self.log.newer(usize::MAX),
            Action::LogFilter => self.log.cycle_filter(),
            Action::ScanView => {
                self.scan_pane = self.scan_pane.next();
                self.message = Some(self.scan_pane.describe().into());
            }
        }
        Outcome::default()
    }

    /// Skip or re-plan: sent in a build, explained elsewhere.
    fn build_command(&mut self, c: Command) -> Outcome {
        if self.snapshot.build.is_none() {
            self.message = Some(format!("{}: only while a structure is built (mamstm build)", c.name()));
            return Outcome::default();
        }
        self.message = Some(format!("{}: at the next step", c.name()));
        Outcome {
            commands: vec![c],
            quit: false,
        }
    }

    /// Opens a question; a running session pauses until it is answered (nothing moves while the
    /// user decides whether it should).
    fn ask(&mut self, q: Question) -> Outcome {
        if self.session_running() && !self.abort_sent {
            self.question = Some(q);
            if self.snapshot.status == crate::session::RunStatus::Running {
                self.paused_for_question = true;
                return Outcome {
                    commands: vec![Command::Pause],
                    quit: false,
                };
            }
        } else {
            let short = self.snapshot.build.as_ref().is_some_and(|b| b.filled() < b.sites.len());
            let how = match &self.snapshot.status {
                crate::session::RunStatus::Finished if short => "build stopped short",
                s => s.label(),
            };
            self.message = Some(format!("the run has ended ({how})"));
        }
        Outcome::default()
    }

    fn quit(&mut self) -> Outcome {
        if self.link.is_some() {
            // Attached: leaving detaches; the run goes on in its own process.
            return Outcome {
                commands: vec![],
                quit: true,
            };
        }
        if self.session_running() && !self.abort_sent {
            return self.ask(Question::Quit);
        }
        Outcome {
            commands: vec![],
            quit: true,
        }
    }

    fn pause_toggle(&mut self) -> Outcome {
        let c = match self.snapshot.status {
            RunStatus::Paused | RunStatus::WaitingForUser(_) => Command::Resume,
            RunStatus::Starting | RunStatus::Running | RunStatus::Measuring(_) => Command::Pause,
            _ => {
                self.message = Some(format!("the run has ended ({})", self.snapshot.status.label()));
                return Outcome::default();
            }
        };
        Outcome {
            commands: vec![c],
            quit: false,
        }
    }

    fn epsilon(&mut self, by: f64) -> Outcome {
        let base = self.pending_epsilon.unwrap_or(self.snapshot.epsilon);
        // Round to the step grid so repeated presses land on 0.05 multiples.
        let e = (((base + by) / EPSILON_STEP).round() * EPSILON_STEP).clamp(0.0, 1.0);
        self.pending_epsilon = Some(e);
        Outcome {
            commands: vec![Command::SetEpsilon(e)],
            quit: false,
        }
    }

    fn active_pos(&self) -> Option<(f64, f64)> {
        self.snapshot.moieties.get(self.snapshot.active).map(|m| (m.pose.x, m.pose.y))
    }

    fn enter_goal_edit(&mut self) {
        if self.cursor.is_none() {
            let m = self.snapshot.moieties.get(self.snapshot.active);
            let at = m
                .and_then(|m| m.goals.get(m.goal_index).or(m.goals.last()).copied())
                .or(self.active_pos());
            self.cursor = Some(at.unwrap_or((0.0, 0.0)));
        }
    }

    fn step(&mut self, a: Action, fine: bool) {
        let coarse = crate::ui::viewport::cursor_step(&self.snapshot, self.view);
        let s = if fine { coarse / 10.0 } else { coarse };
        let (dx, dy) = match a {
            Action::Left | Action::FineLeft => (-s, 0.0),
            Action::Right | Action::FineRight => (s, 0.0),
            Action::Up | Action::FineUp => (0.0, s),
            _ => (0.0, -s),
        };
        if let Some((x, y)) = self.cursor.as_mut().map(|c| (&mut c.0, &mut c.1)) {
            *x += dx;
            *y += dy;
        } else {
            self.pan(dx, dy);
        }
    }

    fn pan(&mut self, dx: f64, dy: f64) {
        let (x, y) = match self.view.focus {
            Focus::Point(x, y) => (x, y),
            _ => crate::ui::viewport::centre_of(&self.snapshot, self.view),
        };
        self.view.focus = Focus::Point(x + dx, y + dy);
    }

    fn add_goal(&mut self) -> Outcome {
        match self.cursor {
            Some(at) => Outcome {
                commands: vec![Command::AddGoal(at)],
                quit: false,
            },
            None => {
                self.message = Some(format!("press {} to place goals with the cursor", self.bindings.label(Action::GoalEdit)));
                Outcome::default()
            }
        }
    }

    fn select_moiety(&mut self) -> Outcome {
        let n = self.snapshot.moieties.len();
        if n == 0 {
            return Outcome::default();
        }
        if let Some(at) = self.cursor.and_then(|(cx, cy)| adsorbate_under(&self.snapshot, cx, cy)) {
            // An adsorbate (overview) nearer the cursor than any moiety: move that one next.
            return Outcome {
                commands: vec![Command::AddMoiety(at)],
                quit: false,
            };
        }
        let next = match self.cursor {
            Some((cx, cy)) => nearest(&self.snapshot, cx, cy),
            None => (self.snapshot.active + 1) % n,
        };
        Outcome {
            commands: vec![Command::SelectMoiety(next)],
            quit: false,
        }
    }

    fn centre(&mut self) {
        self.view = match self.view.focus {
            Focus::Moiety => MapView {
                focus: Focus::Fit,
                zoom: 1.0,
                fitted: Some(crate::ui::viewport::refit(&self.snapshot, None)),
            },
            _ => MapView {
                focus: Focus::Moiety,
                zoom: 1.0,
                fitted: self.view.fitted,
            },
        };
    }
}

/// Index of the moiety nearest a point.
/// The adsorbate nearest (x, y) when it is nearer than every moiety.
fn adsorbate_under(s: &Snapshot, x: f64, y: f64) -> Option<(f64, f64)> {
    let d = |p: (f64, f64)| (p.0 - x).hypot(p.1 - y);
    let best = s.adsorbates.iter().copied().min_by(|a, b| d(*a).total_cmp(&d(*b)))?;
    let moiety = s.moieties.iter().map(|m| d((m.pose.x, m.pose.y))).fold(f64::INFINITY, f64::min);
    (d(best) < moiety).then_some(best)
}

fn nearest(s: &Snapshot, x: f64, y: f64) -> usize {
    let d2 = |i: usize| {
        let p = &s.moieties[i].pose;
        (p.x - x).powi(2) + (p.y - y).powi(2)
    };
    (0..s.moieties.len()).min_by(|&a, &b| d2(a).total_cmp(&d2(b))).unwrap_or(0)
}

/// Keys that would change what is moved where, or move blocks themselves (the ASM sweep): a
/// build's plan decides that, so they are refused there (the session refuses the commands too).
pub(crate) fn plans_the_moves(a: Action) -> bool {
    matches!(
        a,
        Action::GoalEdit
            | Action::AddGoal
            | Action::DeleteGoal
            | Action::SelectMoiety
            | Action::GoalFromTip
            | Action::MoietyFromTip
            | Action::MeasureMask
    )
}

/// Keys that steer a running session (meaningless once an abort is on its way).
fn steers(a: Action) -> bool {
    plans_the_moves(a)
        || matches!(
            a,
            Action::Pause
                | Action::Mode
                | Action::EpsilonDown
                | Action::EpsilonUp
                | Action::SkipBlock
                | Action::Replan
                | Action::TipChanged
                | Action::Abort
        )
}
