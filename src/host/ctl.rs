//! `mamstm ctl RUN <command>`: one command to a live run for scripts; prints the session's
//! acknowledgement, exit 0 when accepted and 1 with the reason otherwise (2: bad usage).

use crate::config::input::Mode;
use crate::session::{Command, Snapshot};

/// What `ctl` was asked.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// A session command.
    Command(Command),
    /// Print the run's state.
    Status,
}

const USAGE: &str = "pause, resume, abort, mode vertical|lateral, epsilon X (0 … 1), goal add X Y (nm), goal delete, moiety X Y (nm), skip, replan (a build), tip-changed, status";

fn number(word: Option<&String>, what: &str) -> Result<f64, String> {
    let w = word.ok_or_else(|| format!("{what}: a number is missing"))?;
    w.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format!("{what}: {w:?} is not a number"))
}

/// Parses the words after the run into a request.
pub fn parse(words: &[String]) -> Result<Request, String> {
    let w: Vec<&str> = words.iter().map(String::as_str).collect();
    let c = match w.as_slice() {
        ["pause"] => Command::Pause,
        ["resume"] => Command::Resume,
        ["abort"] => Command::Abort,
        ["status"] => return Ok(Request::Status),
        ["mode", "vertical"] => Command::SetMode(Mode::Vertical),
        ["mode", "lateral"] => Command::SetMode(Mode::Lateral),
        ["mode", other] => return Err(format!("mode {other:?}: allowed vertical, lateral")),
        ["epsilon", _] => {
            let e = number(words.get(1), "epsilon")?;
            if !(0.0..=1.0).contains(&e) {
                return Err(format!("epsilon = {}: allowed 0 … 1", crate::util::short_num(e)));
            }
            // -0 is 0 (it would show as ε -0.00).
            Command::SetEpsilon(e + 0.0)
        }
        ["goal", "add", _, _] => Command::AddGoal((number(words.get(2), "goal add x")?, number(words.get(3), "goal add y")?)),
        ["goal", "delete"] => Command::DeleteLastGoal,
        ["moiety", _, _] => Command::AddMoiety((number(words.get(1), "moiety x")?, number(words.get(2), "moiety y")?)),
        ["skip"] => Command::SkipBlock,
        ["replan"] => Command::Replan,
        ["tip-changed"] => Command::TipChanged,
        // A known command with its value missing or extra words: say what it takes.
        ["mode", ..] => return Err("mode takes one value: mode vertical | mode lateral".into()),
        ["epsilon", ..] => return Err("epsilon takes one value: epsilon X (0 … 1)".into()),
        ["goal", ..] => return Err("goal takes: goal add X Y (nm) | goal delete".into()),
        ["moiety", ..] => return Err("moiety takes two values: moiety X Y (nm, the adsorbate to move)".into()),
        _ => return Err(format!("unknown command {:?}: use {USAGE}", words.join(" "))),
    };
    Ok(Request::Command(c))
}

/// The state of a run whose process is gone, from its directory: how it ended, its counts, and
/// how to go on when it can be resumed.
pub fn final_status(dir: &std::path::Path) -> Option<String> {
    let s = crate::runs::summarize(dir)?;
    if s.state == "running" {
        return None;
    }
    let mut line = format!(
        "run {}: {} (its process has ended), {} manipulations, {} goals reached, instrument time {}, last activity {}",
        s.id,
        s.state,
        s.manipulations,
        s.goals_reached,
        s.instrument.describe(),
        crate::session::journal::layout::utc_human(s.last_activity_s)
    );
    if matches!(s.state.as_str(), "crashed" | "aborted" | "step_limit" | "failed") {
        line.push_str(&format!("; continue with `{}`", crate::session::journal::layout::resume_command(dir)));
    }
    Some(line)
}

/// One line about a run's state.
pub fn status_line(run: &str, s: &Snapshot) -> String {
    let mut line = format!(
        "run {run}: {}, mode {}, ε {:.2}, {} manipulations, {} goals reached",
        s.status.label(),
        s.mode.name(),
        s.epsilon,
        s.counters.manipulations,
        s.counters.goals_reached
    );
    if let Some(m) = s.moieties.get(s.active) {
        line.push_str(&format!(", moiety {} at ({:.2}, {:.2}) nm", s.active, m.pose.x, m.pose.y));
        match m.goals.get(m.goal_index) {
            Some(g) => line.push_str(&format!(", goal {}/{} at ({:.2}, {:.2}) nm", m.goal_index + 1, m.goals.len(), g.0, g.1)),
            None => line.push_str(", no goal pending"),
        }
    }
    if let Some(b) = &s.build {
        line.push_str(&format!(", build: {} filled, plan {}", b.progress(), b.plans));
    }
    if let (n @ 1.., Some(at)) = (s.counters.tip_changes, s.counters.last_tip_change_n) {
        line.push_str(&format!(", tip changes {n} (last at manipulation {at})"));
    }
    line.push_str(&format!(", instrument time {}", s.instrument_time.describe()));
    if let crate::session::RunStatus::WaitingForUser(why) | crate::session::RunStatus::Failed(why) = &s.status {
        line.push_str(&format!(" ({why})"));
    }
    line
}

/// How long `ctl` waits for a command's answer: the session takes commands between
/// manipulations, and one manipulation with its scans can take a minute on a real instrument.
pub const ACK: std::time::Duration = std::time::Duration::from_secs(180);

#[cfg(test)]
mod tests {
    use super::*;

    fn words(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn parses_every_command() {
        assert_eq!(parse(&words("pause")), Ok(Request::Command(Command::Pause)));
        assert_eq!(parse(&words("status")), Ok(Request::Status));
        assert_eq!(parse(&words("mode lateral")), Ok(Request::Command(Command::SetMode(Mode::Lateral))));
        assert_eq!(parse(&words("epsilon 0.25")), Ok(Request::Command(Command::SetEpsilon(0.25))));
        let Ok(Request::Command(Command::SetEpsilon(z))) = parse(&words("epsilon -0")) else {
            panic!("-0 parses")
        };
        assert!(z == 0.0 && z.is_sign_positive(), "epsilon -0 is 0, not {z:?}");
        assert_eq!(parse(&words("goal add 1.5 -2")), Ok(Request::Command(Command::AddGoal((1.5, -2.0)))));
        assert_eq!(parse(&words("goal delete")), Ok(Request::Command(Command::DeleteLastGoal)));
        assert_eq!(parse(&words("moiety 2 -1.5")), Ok(Request::Command(Command::AddMoiety((2.0, -1.5)))));
        assert!(parse(&words("moiety 2")).unwrap_err().contains("moiety X Y"));
        assert_eq!(parse(&words("tip-changed")), Ok(Request::Command(Command::TipChanged)));
        assert!(
            parse(&words("tip-changed now")).unwrap_err().contains("tip-changed"),
            "the usage names it"
        );
    }

    #[test]
    fn bad_words_name_the_allowed_ones() {
        assert!(parse(&words("epsilon 2")).unwrap_err().contains("allowed 0 … 1"));
        assert!(
            parse(&words("epsilon 1e308")).unwrap_err().starts_with("epsilon = 1e308: allowed"),
            "said short"
        );
        assert!(parse(&words("epsilon NaN")).unwrap_err().contains("not a number"));
        assert!(parse(&words("mode diagonal")).unwrap_err().contains("vertical, lateral"));
        assert!(parse(&words("goal add 1")).unwrap_err().contains("goal add X Y"));
        assert!(parse(&words("jump")).unwrap_err().contains("pause, resume"));
        // Issue 30 §5: a known command without its value is not "unknown".
        assert!(parse(&words("mode")).unwrap_err().contains("mode vertical | mode lateral"));
        assert!(parse(&words("epsilon")).unwrap_err().contains("epsilon X (0 … 1)"));
        assert!(parse(&words("goal")).unwrap_err().contains("goal add X Y"));
    }
}
