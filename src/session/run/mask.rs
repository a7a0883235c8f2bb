//! The Action Space Mask sweep run from inside a session (the TUI's `A` key): the routine of
//! `crate::asm` driven with hooks that fill the ASM table as pairs are measured, answer Abort, and
//! after a pick-up wait for the user to re-prepare the moiety and resume (or let an injected
//! [`Redeposit`] put it back, as the simulator does).

use super::*;
use crate::asm::hooks::{Pickup, PickupAction, Progress};
use crate::asm::{DragRecord, MaskHooks};
use crate::config::mask_file::PairRecord;
use crate::instrument::recovery::Redeposit;
use std::ops::ControlFlow;

impl<I: Instrument, O: Observer> Session<I, O> {
    /// Runs the ASM sweep around the active moiety, writes mask.json, and finds the moiety again.
    pub(super) async fn measure_mask(&mut self) -> Result<(), String> {
        use crate::asm::{MaskPlan, measure_mask, output};
        let pose = self.moieties[self.active].pose;
        let mut plan = MaskPlan::from_input(&self.cfg.input, &self.cfg.settings, 5.0);
        plan.start_nm = Some((pose.x, pose.y));
        let before = self.status.clone();
        let redeposit = self.cfg.redeposit.clone().map(|h| (h, self.active));
        let mut hooks = SessionHooks {
            snap: &mut self.snap,
            snapshots: &self.snapshots,
            commands: &mut self.commands,
            deferred: &mut self.deferred,
            events: &self.events,
            redeposit,
            moiety: self.active,
            drags: Vec::new(),
            aborted: false,
        };
        let result = measure_mask(&mut self.inst, &plan, &mut hooks).await;
        let (drags, aborted) = (std::mem::take(&mut hooks.drags), hooks.aborted);
        self.status = before;
        self.abort_requested |= aborted;
        let doc = match &result {
            Ok(d) => d,
            Err(e) => e.partial().ok_or_else(|| format!("mask: {e}"))?,
        };
        let dir = match &self.cfg.run_dir {
            Some(run) => run.join("mask"),
            None => crate::asm::output::new_mask_dir(std::path::Path::new(&self.cfg.settings.journal.runs_dir)).map_err(|e| e.to_string())?,
        };
        output::write_all(&dir, doc, &drags).map_err(|e| format!("{}: {e}", dir.display()))?;
        let moved = doc.pairs.iter().filter(|p| p.verdict == crate::config::mask_file::Verdict::Moved).count();
        let msg = format!(
            "ASM: {moved} of {} pairs moved; wrote {}/mask.json — point input.json's \"mask\" to it for the next run",
            doc.pairs.len(),
            dir.display()
        );
        self.emit(Event::Info(msg)).await;
        // The sweep shuttled the moiety: look for it where the last drag left it.
        let last = drags.iter().rev().find_map(|d| d.to_nm).unwrap_or((pose.x, pose.y));
        match self.find(last).await.map_err(|e| e.to_string())? {
            Some((p, c)) => {
                let m = &mut self.moieties[self.active];
                (m.pose, m.confidence) = (p, c);
            }
            None => self.status = RunStatus::WaitingForUser("ASM done; the moiety was not found again: point at it (R) and resume".into()),
        }
        result.map(|_| ()).map_err(|e| format!("mask: {e}"))
    }
}

/// The (v, z) grid for the ASM table: the verdicts of a measured mask file when input.json's
/// `mask` points to one, else the mask's pairs allowed and the rest excluded.
pub fn mask_view(input: &Input, mode: Mode) -> MaskView {
    let a = input.actions_for(mode);
    let measured = measured_verdicts(input, mode);
    let cells = (0..a.z.len)
        .map(|zi| {
            (0..a.v.len)
                .map(|vi| {
                    let p = crate::learn::space::VzPair { v: vi, z: zi };
                    let verdict = measured
                        .iter()
                        .find(|(v, z, _)| a.v.index_of(*v) == Some(vi) && a.z.index_of(*z) == Some(zi));
                    match verdict {
                        Some((_, _, v)) => MaskCell::Measured(*v),
                        None if a.mask.allows(p) => MaskCell::Allowed,
                        None => MaskCell::Excluded,
                    }
                })
                .collect()
        })
        .collect();
    MaskView {
        mode,
        v_mv: a.v.values(),
        z_nm: a.z.values(),
        cells,
    }
}

/// (v mV, z nm, verdict) of every pair in the mask file input.json points to, if any.
fn measured_verdicts(input: &Input, mode: Mode) -> Vec<(f64, f64, crate::config::mask_file::Verdict)> {
    let crate::config::input::MaskFile::Path(p) = input.raw.mask.of(mode) else {
        return vec![];
    };
    if p == "all" {
        return vec![];
    }
    let base = input.path.as_deref().and_then(|p| p.parent()).unwrap_or(std::path::Path::new("."));
    let Ok(text) = std::fs::read_to_string(base.join(p)) else {
        return vec![];
    };
    let Ok(doc) = serde_json::from_str::<crate::config::mask_file::MaskFileDoc>(&text) else {
        return vec![];
    };
    doc.pairs.iter().map(|r| (r.v_mV, r.z_nm, r.verdict)).collect()
}

/// Hooks that publish the sweep through the session's channels.
pub(super) struct SessionHooks<'a> {
    /// The snapshot being published.
    pub snap: &'a mut Snapshot,
    /// Where snapshots go.
    pub snapshots: &'a watch::Sender<Arc<Snapshot>>,
    /// Commands in: Abort stops the sweep, Resume answers a pick-up; others wait.
    pub commands: &'a mut mpsc::Receiver<Request>,
    /// Commands to apply after the sweep.
    pub deferred: &'a mut VecDeque<Request>,
    /// Events out.
    pub events: &'a mpsc::Sender<Event>,
    /// The simulator's world and the moiety's index there, to re-deposit after a pick-up.
    pub redeposit: Option<(Arc<dyn Redeposit>, usize)>,
    /// The session's index of the moiety being swept (reported with a pick-up).
    pub moiety: usize,
    /// Every drag (for drags.csv).
    pub drags: Vec<DragRecord>,
    /// An Abort arrived.
    pub aborted: bool,
}

impl SessionHooks<'_> {
    fn publish(&mut self) {
        let _ = self.snapshots.send(Arc::new(self.snap.clone()));
    }

    /// Takes queued commands: acknowledges Abort (and remembers it), defers the rest.
    fn drain(&mut self) {
        while let Ok(r) = self.commands.try_recv() {
            self.take(r);
        }
    }

    fn take(&mut self, r: Request) {
        if r.command == Command::Abort {
            self.aborted = true;
            let _ = r.ack.send(Ok(()));
        } else {
            self.deferred.push_back(r);
        }
    }
}

impl MaskHooks for SessionHooks<'_> {
    fn on_drag(&mut self, drag: &DragRecord) {
        self.drags.push(drag.clone());
    }

    fn on_pair(&mut self, p: &PairRecord, at: Progress) -> ControlFlow<()> {
        let m = &mut self.snap.mask;
        let vi = m.v_mv.iter().position(|&v| (v - p.v_mV).abs() < 1e-6);
        let zi = m.z_nm.iter().position(|&z| (z - p.z_nm).abs() < 1e-6);
        if let (Some(vi), Some(zi)) = (vi, zi) {
            m.cells[zi][vi] = MaskCell::Measured(p.verdict);
        }
        self.snap.status = RunStatus::Measuring(format!("measuring the Action Space Mask: {} of {} pairs", at.done, at.total));
        self.publish();
        self.drain();
        if self.aborted {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }

    fn on_pickup(&mut self, p: &Pickup) -> impl std::future::Future<Output = PickupAction> + Send {
        let (v, z, at) = (p.v_mv, p.z_nm, p.fixed.start);
        let theta = p.phi_deg;
        async move {
            if let Some((h, i)) = &self.redeposit {
                // The simulator's stand-in for re-preparing the tip and the moiety.
                h.redeposit(
                    *i,
                    Pose {
                        x: at.0,
                        y: at.1,
                        theta_deg: theta,
                    },
                );
                return PickupAction::Resume;
            }
            self.snap.status = RunStatus::WaitingForUser(format!(
                "ASM: moiety picked up at {v} mV, {z} nm — re-prepare it near ({:.2}, {:.2}) nm, then resume (or abort)",
                at.0, at.1
            ));
            let _ = self.events.try_send(Event::PickedUp { moiety: self.moiety });
            self.publish();
            while let Some(r) = self.commands.recv().await {
                match r.command {
                    Command::Resume => {
                        let _ = r.ack.send(Ok(()));
                        return PickupAction::Resume;
                    }
                    _ => {
                        self.take_now(r);
                        if self.aborted {
                            return PickupAction::Stop;
                        }
                    }
                }
            }
            PickupAction::Stop
        }
    }
}

impl SessionHooks<'_> {
    fn take_now(&mut self, r: Request) {
        self.take(r);
    }
}
