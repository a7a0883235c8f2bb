//! The events log's state: the lines kept, which kinds are shown, how far the view is scrolled
//! back, and the important message that stays in the status line until acknowledged.

use crate::session::Event;
use std::collections::VecDeque;

/// Lines kept (the oldest go first).
pub const CAPACITY: usize = 500;

/// What a line is about: the per-manipulation lines flood the log, so they can be hidden.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogKind {
    /// One manipulation done.
    Manipulation,
    /// Everything else (goals, waits, warnings, edits, files written).
    Other,
}

/// One line of the log.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    /// The text.
    pub text: String,
    /// What it is about.
    pub kind: LogKind,
}

/// Which lines are shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LogFilter {
    /// Every line.
    #[default]
    All,
    /// Everything but the per-manipulation lines.
    Others,
    /// The per-manipulation lines only.
    Manipulations,
}

impl LogFilter {
    /// The next filter of the cycle.
    pub fn next(self) -> Self {
        match self {
            LogFilter::All => LogFilter::Others,
            LogFilter::Others => LogFilter::Manipulations,
            LogFilter::Manipulations => LogFilter::All,
        }
    }

    /// Its name for the panel's title.
    pub fn name(self) -> &'static str {
        match self {
            LogFilter::All => "all",
            LogFilter::Others => "no manipulations",
            LogFilter::Manipulations => "manipulations",
        }
    }

    fn shows(self, kind: LogKind) -> bool {
        match self {
            LogFilter::All => true,
            LogFilter::Others => kind == LogKind::Other,
            LogFilter::Manipulations => kind == LogKind::Manipulation,
        }
    }
}

/// The log with its view.
#[derive(Debug, Default)]
pub struct EventsLog {
    lines: VecDeque<LogLine>,
    /// Which lines are shown.
    pub filter: LogFilter,
    /// Shown lines between the newest and the bottom of the view (0: following the newest).
    pub scroll: usize,
    /// An important message not yet acknowledged (also in the status line).
    pub notice: Option<String>,
}

impl EventsLog {
    /// Appends a line; a view scrolled back stays on the lines it shows.
    pub fn push(&mut self, text: String, kind: LogKind) {
        if self.lines.len() == CAPACITY {
            self.lines.pop_front();
        }
        if self.scroll > 0 && self.filter.shows(kind) {
            self.scroll += 1;
        }
        self.lines.push_back(LogLine { text, kind });
        self.scroll = self.scroll.min(self.shown_len().saturating_sub(1));
    }

    /// Appends an event: its kind, and whether it must stay in the status line.
    pub fn push_event(&mut self, e: &Event) {
        let text = e.describe();
        if important(e) {
            self.notice = Some(text.clone());
        }
        let kind = if matches!(e, Event::StepDone { .. }) {
            LogKind::Manipulation
        } else {
            LogKind::Other
        };
        self.push(text, kind);
    }

    /// Every line kept, oldest first.
    pub fn len(&self) -> usize {
        self.lines.len()
    }

    /// Whether nothing was logged yet.
    pub fn is_empty(&self) -> bool {
        self.lines.is_empty()
    }

    /// The lines the filter shows, oldest first.
    pub fn shown(&self) -> impl DoubleEndedIterator<Item = &LogLine> {
        self.lines.iter().filter(|l| self.filter.shows(l.kind))
    }

    fn shown_len(&self) -> usize {
        self.shown().count()
    }

    /// Scrolls towards older lines by `n` (at most to the oldest).
    pub fn older(&mut self, n: usize) {
        self.scroll = (self.scroll + n).min(self.shown_len().saturating_sub(1));
    }

    /// Scrolls towards newer lines by `n`; at 0 the view follows the newest again.
    pub fn newer(&mut self, n: usize) {
        self.scroll = self.scroll.saturating_sub(n);
    }

    /// Shows the next kinds of lines, from the newest.
    pub fn cycle_filter(&mut self) {
        self.filter = self.filter.next();
        self.scroll = 0;
    }
}

/// Events that must not scroll away: what needs the user, what went wrong, files written.
fn important(e: &Event) -> bool {
    match e {
        Event::Warning(_) | Event::Error(_) | Event::MoietyLost { .. } | Event::PickedUp { .. } | Event::TipChangeSuspected { .. } => true,
        Event::Info(i) => i.contains("wrote ") || i.contains("not located"),
        _ => false,
    }
}

/// `line` cut into rows of at most `width` characters at spaces (a word longer than a row is
/// cut), continuation rows indented by two: a number is never split across rows.
pub fn wrap(line: &str, width: usize) -> Vec<String> {
    let width = width.max(4);
    if line.chars().count() <= width {
        return vec![line.to_string()];
    }
    let mut rows: Vec<String> = Vec::new();
    let (mut row, mut used, mut has_word) = (String::new(), 0usize, false);
    for word in line.split(' ').filter(|w| !w.is_empty()) {
        let mut chars: Vec<char> = word.chars().collect();
        let sep = usize::from(has_word);
        if used + sep + chars.len() > width && has_word {
            rows.push(std::mem::replace(&mut row, "  ".into()));
            (used, has_word) = (2, false);
        }
        if has_word {
            row.push(' ');
            used += 1;
        }
        // Only a word longer than a whole row is cut.
        while used + chars.len() > width {
            let k = width - used;
            row.extend(&chars[..k]);
            rows.push(std::mem::replace(&mut row, "  ".into()));
            used = 2;
            chars.drain(..k);
        }
        used += chars.len();
        row.extend(chars);
        has_word = true;
    }
    if has_word {
        rows.push(row);
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_wrap_at_spaces_never_inside_a_number_and_lose_nothing() {
        assert_eq!(wrap("short", 10), ["short"]);
        let line = "moiety 0 reached goal 3 in d = 3.14 nm after 12 manipulations";
        let rows = wrap(line, 16);
        assert!(rows.iter().all(|r| r.chars().count() <= 16), "{rows:?}");
        assert!(rows.iter().any(|r| r.contains("3.14")), "3.14 stays whole: {rows:?}");
        let back: Vec<&str> = rows.iter().flat_map(|r| r.split_whitespace()).collect();
        assert_eq!(back.join(" "), line);
        // A word longer than a row is the one thing cut.
        let rows = wrap("wrote /very/long/path/to/mask.json now", 12);
        assert!(rows.iter().all(|r| r.chars().count() <= 12), "{rows:?}");
        let back: String = rows.iter().map(|r| r.trim()).collect::<Vec<_>>().join("");
        assert_eq!(back.replace(' ', ""), "wrote/very/long/path/to/mask.jsonnow");
    }

    #[test]
    fn the_filter_hides_manipulations_and_a_scrolled_view_stays_put() {
        let mut log = EventsLog::default();
        for n in 1..=5 {
            log.push_event(&Event::StepDone {
                n,
                reward: 0.1,
                d_after_nm: 1.0,
            });
        }
        log.push_event(&Event::Info("wrote runs/x/mask/mask.json".into()));
        assert_eq!(log.notice.as_deref(), Some("wrote runs/x/mask/mask.json"), "a file written stays");
        log.cycle_filter();
        let shown: Vec<&str> = log.shown().map(|l| l.text.as_str()).collect();
        assert_eq!(shown, ["wrote runs/x/mask/mask.json"]);
        log.cycle_filter();
        assert_eq!(log.shown().count(), 5);
        log.older(2);
        let bottom = log.shown().rev().nth(log.scroll).unwrap().text.clone();
        log.push_event(&Event::StepDone {
            n: 6,
            reward: 0.1,
            d_after_nm: 1.0,
        });
        assert_eq!(log.shown().rev().nth(log.scroll).unwrap().text, bottom, "the view does not move");
        log.newer(10);
        assert_eq!(log.scroll, 0);
        log.older(100);
        assert_eq!(log.scroll, log.shown().count() - 1, "at most to the oldest");
    }
}
