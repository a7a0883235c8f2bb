//! A session steered by a director (a build): after each move an overview, detection of every
//! adsorbate, and the director's next goal list; the agent carries over from move to move.

use super::super::build_view::Interrupt;
use super::super::director::{Directive, MoveResult};
use super::{Instrument, Moiety, Observer, Outcome, Session};
use crate::geom::Pose;
use crate::image::{ScanImage, ScanPurpose};
use crate::session::Event;
use crate::vision::detect_all;
use crate::vision::species::{SpeciesProfile, detect_species};
use std::collections::VecDeque;

/// Moves in a row whose block is not found where the overview showed it before the build stops.
const MAX_UNFOUND: usize = 50;

/// A director's note as an event: a warning (kept in the TUI's status line until acknowledged)
/// when it says so, otherwise information.
fn note(n: String) -> Event {
    if n.starts_with(super::super::director::WARNING) {
        Event::Warning(n)
    } else {
        Event::Info(n)
    }
}

impl<I: Instrument, O: Observer> Session<I, O> {
    /// After the goals are updated: a finished, over-budget or interrupted move asks the director.
    pub(super) async fn directed_check(&mut self) -> Option<Outcome> {
        let budget = self.director.as_ref()?.budget();
        if let Some(what) = self.interrupt.take() {
            let r = self.result(false, what.why().into());
            let line = self.director.as_mut()?.interrupt(what, &r);
            self.emit(Event::Info(line)).await;
            return self.next_move(None).await;
        }
        let m = self.moieties.first()?;
        if m.goal_index >= m.goals.len() {
            let r = self.result(true, "reached".into());
            return self.next_move(Some(r)).await;
        }
        if let Some(why) = self.director.as_ref()?.strayed((m.pose.x, m.pose.y)) {
            let r = self.result(false, why);
            return self.next_move(Some(r)).await;
        }
        if self.move_steps >= budget {
            let r = self.result(false, format!("not there after {budget} manipulations"));
            return self.next_move(Some(r)).await;
        }
        None
    }

    /// A directed move failed (lost, picked up): ask the director what next.
    pub(super) async fn move_failed(&mut self, why: String) -> Option<Outcome> {
        let _ = self.inst.safe_state().await;
        let mut r = self.result(false, why);
        r.last_nm = None;
        self.next_move(Some(r)).await
    }

    /// A skip or re-plan asked by the user, taken before the next manipulation.
    pub(super) fn ask_interrupt(&mut self, what: Interrupt) -> Result<(), String> {
        if self.director.is_none() {
            return Err("only while a structure is built (mamstm build)".into());
        }
        if self.moieties.is_empty() {
            return Err("no block is being moved yet".into());
        }
        // A skip and a re-plan queued together: the skip (it re-plans too) — neither is dropped.
        self.interrupt = Some(match (self.interrupt, what) {
            (Some(Interrupt::Skip), _) => Interrupt::Skip,
            _ => what,
        });
        Ok(())
    }

    pub(super) fn result(&self, reached: bool, why: String) -> MoveResult {
        MoveResult {
            reached,
            why,
            manipulations: self.move_steps,
            last_nm: self.moieties.first().map(|m| (m.pose.x, m.pose.y)),
        }
    }

    /// Images the overview and asks the director until it gives a move whose block is found
    /// (Some(outcome) when the build is over).
    pub(super) async fn next_move(&mut self, mut last: Option<MoveResult>) -> Option<Outcome> {
        for _ in 0..MAX_UNFOUND {
            let img = match self.overview().await {
                Ok(i) => i,
                Err(e) => return Some(self.instrument_failed(e).await),
            };
            let seen = self.overview_detections(&img);
            let director = self.director.as_mut()?;
            let (plan, notes) = match director.next(&seen, last.as_ref()) {
                Directive::Done { why, notes, complete } => {
                    let flushed = director.flush_journal();
                    for n in notes {
                        self.emit(note(n)).await;
                    }
                    if let Err(e) = flushed {
                        self.emit(Event::Warning(format!("the build's last lines are not in its journal ({e})")))
                            .await;
                    }
                    self.stopped_short = !complete;
                    if !complete {
                        self.observer.stopped_short(&why);
                    }
                    self.emit(Event::Info(why)).await;
                    return Some(Outcome::Finished);
                }
                Directive::Move { plan, species, notes } => {
                    // The block's species brings its input, detection, agents, mode and ε.
                    self.switch_species(species);
                    (plan, notes)
                }
            };
            for n in notes {
                self.emit(note(n)).await;
            }
            if let Some(o) = self.wait_for_build_journal().await {
                return Some(o);
            }
            let p = plan.position_nm;
            self.moieties = vec![Moiety {
                pose: Pose {
                    x: p.0,
                    y: p.1,
                    theta_deg: 0.0,
                },
                confidence: 0.0,
                goals: plan.goals.clone(),
                goal_index: 0,
                reached: 0,
                path: VecDeque::new(),
                since_goal: 0,
            }];
            (self.active, self.move_steps) = (0, 0);
            if let Err(e) = self.observer.goals(std::slice::from_ref(&plan), false) {
                // A build resumes from build.jsonl, not plan.json: said, not fatal.
                self.emit(Event::Warning(format!("plan.json not updated for the next move ({e})"))).await;
            }
            match self.find(p).await {
                Ok(Some((pose, c))) => {
                    let m = &mut self.moieties[0];
                    (m.pose, m.confidence) = (pose, c);
                    m.path.push_back((pose.x, pose.y));
                    self.publish();
                    return None;
                }
                Ok(None) => last = Some(self.result(false, "not found where the overview showed it".into())),
                Err(e) => return Some(self.instrument_failed(e).await),
            }
            // Commands (an abort) are honoured between tries.
            if let Some(o) = self.handle_commands().await {
                return Some(o);
            }
        }
        // However many fails a block may take, a build whose overview keeps showing blocks that
        // are not there makes no manipulation and would never reach --max-steps.
        Some(Outcome::Failed(format!(
            "{MAX_UNFOUND} moves in a row found no block where the overview showed one: the overview and the detection disagree"
        )))
    }

    /// Before a move: the build's journal holds every plan so far, or the session waits in the
    /// safe state until the user has freed space and resumes (the lines are written then);
    /// headless, the build stops there, its journal whole lines only, so it resumes.
    async fn wait_for_build_journal(&mut self) -> Option<Outcome> {
        loop {
            let Err(e) = self.director.as_mut()?.flush_journal() else {
                return None;
            };
            let _ = self.inst.safe_state().await;
            let why = format!("build journal not saved ({e}): free disk space, then resume");
            self.emit(Event::Warning(why.clone())).await;
            self.status = crate::session::RunStatus::WaitingForUser(why);
            if let Some(o) = self.handle_commands().await {
                return Some(o);
            }
        }
    }

    /// Every adsorbate of an overview with its species: one species is what it always was;
    /// several are told apart by their moieties' size and shape.
    fn overview_detections(&self, img: &ScanImage) -> Vec<(crate::vision::Detection, usize)> {
        if self.parked.len() < 2 {
            return detect_all(img, &self.detect).into_iter().map(|d| (d, 0)).collect();
        }
        let profiles: Vec<SpeciesProfile> = self
            .all_inputs()
            .into_iter()
            .map(|(k, i)| SpeciesProfile::of(&format!("species {k}"), &i.raw.moiety))
            .collect();
        detect_species(img, &profiles)
    }

    /// Scans the director's overview frame.
    async fn overview(&mut self) -> Result<ScanImage, crate::instrument::InstrumentError> {
        let mut frame = self.director.as_ref().expect("directed").overview();
        let im = &self.cfg.settings.imaging;
        if im.strategy == crate::config::settings::Strategy::Local {
            // The blocks' positions need no finer pixels than overview_pixel_nm.
            let coarse = (frame.size_nm.0.max(frame.size_nm.1) / im.overview_pixel_nm).ceil() as usize;
            if coarse < frame.pixels.0.max(frame.pixels.1) {
                frame.pixels = (coarse.max(64), coarse.max(64));
            }
        }
        let img = self.scan_in(frame, ScanPurpose::Overview).await?;
        self.publish();
        Ok(img)
    }
}
