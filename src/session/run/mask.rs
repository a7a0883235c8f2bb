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
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use tokio::sync::Notify;

impl<I: Instrument, O: Observer> Session<I, O> {
    /// Runs the ASM sweep around the active moiety, writes mask.json, and finds the moiety again.
    /// An Abort stops the sweep at once, mid-drag or mid-scan, as during a manipulation.
    pub(super) async fn measure_mask(&mut self) -> Result<(), String> {
        use crate::asm::{MaskPlan, measure_mask_until, output};
        let pose = self.moieties[self.active].pose;
        let mut plan = MaskPlan::from_input(&self.cfg.input, &self.cfg.settings, 5.0);
        plan.start_nm = Some((pose.x, pose.y));
        let before = self.status.clone();
        let (inbox, arrived) = (Mutex::new(VecDeque::new()), Notify::new());
        let mut hooks = SessionHooks {
            snap: &mut self.snap,
            snapshots: &self.snapshots,
            inbox: &inbox,
            arrived: &arrived,
            deferred: &mut self.deferred,
            events: &self.events,
            redeposit: self.cfg.redeposit.clone().map(|h| (h, self.active)),
            moiety: self.active,
            drags: Vec::new(),
        };
        let aborted = AtomicBool::new(false);
        let stop = abort_from(&mut self.commands, &inbox, &arrived, &aborted);
        let result = measure_mask_until(&mut self.inst, &plan, &mut hooks, stop).await;
        let drags = std::mem::take(&mut hooks.drags);
        // Commands that came after the sweep's last look at its inbox wait with the others.
        self.deferred.extend(inbox.lock().unwrap_or_else(|e| e.into_inner()).drain(..));
        self.status = before;
        self.abort_requested |= aborted.into_inner();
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
        if self.abort_requested {
            // The session ends in its safe state; nothing more goes to the instrument.
            return result.map(|_| ()).map_err(|e| format!("mask: {e}"));
        }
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

/// Reads the session's commands while the sweep runs: completes at the first Abort (acknowledged at
/// once, `aborted` set); every other command goes to the sweep's inbox.
async fn abort_from(commands: &mut mpsc::Receiver<Request>, inbox: &Mutex<VecDeque<Request>>, arrived: &Notify, aborted: &AtomicBool) -> String {
    loop {
        match commands.recv().await {
            Some(r) if r.command == Command::Abort => {
                let _ = r.ack.send(Ok(()));
                aborted.store(true, Ordering::Relaxed);
                return "aborted by the user".into();
            }
            Some(r) => {
                inbox.lock().unwrap_or_else(|e| e.into_inner()).push_back(r);
                arrived.notify_one();
            }
            // No front-end left to send one: the sweep runs to its end.
            None => std::future::pending::<()>().await,
        }
    }
}

/// Hooks that publish the sweep through the session's channels.
pub(super) struct SessionHooks<'a> {
    /// The snapshot being published.
    pub snap: &'a mut Snapshot,
    /// Where snapshots go.
    pub snapshots: &'a watch::Sender<Arc<Snapshot>>,
    /// Commands other than Abort, as they arrive (Abort itself ends the sweep: [`abort_from`]).
    pub inbox: &'a Mutex<VecDeque<Request>>,
    /// Told when a command reaches the inbox.
    pub arrived: &'a Notify,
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
}

impl SessionHooks<'_> {
    fn publish(&mut self) {
        let _ = self.snapshots.send(Arc::new(self.snap.clone()));
    }

    /// The next command in the inbox, if any.
    fn next(&self) -> Option<Request> {
        self.inbox.lock().unwrap_or_else(|e| e.into_inner()).pop_front()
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
        while let Some(r) = self.next() {
            self.deferred.push_back(r);
        }
        ControlFlow::Continue(())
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
            // Until Resume; an Abort ends the whole sweep from outside (abort_from).
            loop {
                match self.next() {
                    Some(r) if r.command == Command::Resume => {
                        let _ = r.ack.send(Ok(()));
                        return PickupAction::Resume;
                    }
                    Some(r) => self.deferred.push_back(r),
                    None => self.arrived.notified().await,
                }
            }
        }
    }
}
