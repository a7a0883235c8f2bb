//! A director steers a session move by move (`mamstm build`): whenever the goals of the current
//! move are done, or the move failed, the session images an overview, detects every adsorbate
//! and asks the director for the next goal list. The agent and its Q-tables stay in the session,
//! so learning carries over from move to move.

use super::build_view::{BuildView, Interrupt};
use super::plan::MoietyPlan;
use crate::geom::keep_out::KeepOut;
use crate::image::ScanFrame;
use crate::vision::Detection;

/// How the last move ended.
#[derive(Debug, Clone, PartialEq)]
pub struct MoveResult {
    /// Every goal of the move was reached.
    pub reached: bool,
    /// Why it ended (for logs): "reached", "lost", "picked up by the tip", "budget", …
    pub why: String,
    /// Manipulations the move took.
    pub manipulations: u32,
    /// Where the block was last seen, lab nm (None when lost).
    pub last_nm: Option<(f64, f64)>,
}

/// What to do next.
#[derive(Debug, Clone, PartialEq)]
pub enum Directive {
    /// Move one block through its goals (waypoints, then its site).
    Move {
        /// The block and its goals.
        plan: MoietyPlan,
        /// The block's species (index into the session's species; 0 unless a mixed build).
        species: usize,
        /// Lines worth logging (the plan, what changed since the last overview).
        notes: Vec<String>,
    },
    /// Nothing more to do (or nothing more that can be done).
    Done {
        /// Why: complete, or what stopped it.
        why: String,
        /// Lines worth logging first.
        notes: Vec<String>,
        /// Whether the work is complete (false: it stopped short; the last event says so).
        complete: bool,
    },
}

/// How a director's note that is a warning starts (the session makes it a warning event, kept
/// in the TUI's status line until acknowledged): a skipped block that walls a site in.
pub const WARNING: &str = "build: the skipped block at";

/// The session's view of a build (implemented in `crate::assembly`).
pub trait Director: Send {
    /// The overview frame to image before each decision.
    fn overview(&self) -> ScanFrame;
    /// The next move, from what the overview shows (every adsorbate with its species index) and
    /// how the last move ended.
    fn next(&mut self, seen: &[(Detection, usize)], last: Option<&MoveResult>) -> Directive;
    /// Most manipulations one move may take before it counts as failed.
    fn budget(&self) -> u32;
    /// The moving block is looked for only this close to where it is expected, nm: with other
    /// blocks about, the nearest feature in a whole frame may be a neighbour (after a lateral
    /// drag carried the block away, the feature nearest its old spot is another block).
    fn track_radius(&self) -> f64 {
        f64::INFINITY
    }
    /// Why the moving block, now at `at` (lab nm), must stop and the rest be planned again: it
    /// strayed off its route into another moiety's clearance (None: go on).
    fn strayed(&self, at: (f64, f64)) -> Option<String> {
        let _ = at;
        None
    }
    /// What the tip must keep away from during the move under way: every other moiety and
    /// filled site with its keep-out radius (`session/run/keep_out.rs` masks the actions that
    /// would touch one).
    fn keep_out(&self) -> Vec<KeepOut> {
        Vec::new()
    }
    /// The plan for front-ends (sites, links, route, progress).
    fn view(&self) -> Option<BuildView> {
        None
    }
    /// The user ended the move under way (`last`, its block now at `last.last_nm`); the next
    /// `next` plans again. Returns a line for the log.
    fn interrupt(&mut self, what: Interrupt, last: &MoveResult) -> String {
        let _ = last;
        what.why().to_string()
    }
    /// The session stopped mid-move (manipulation limit, abort) with the moving block tracked to
    /// `last.last_nm`: the report should say where it is, not where the last overview saw it.
    fn stopped(&mut self, last: &MoveResult) {
        let _ = last;
    }
    /// Writes what the director's journal still holds back (a full disk): Err with why while
    /// anything is left, so the session waits before it moves on.
    fn flush_journal(&mut self) -> Result<(), String> {
        Ok(())
    }
}
