//! One manipulation: choose an action, run it on the instrument (cancellable by Abort), observe,
//! reward, learn, record.

use super::*;
use crate::learn::landing::CAPTURE_SHARE;

/// Why a build's move ends when every allowed action would touch a neighbour.
pub const KEPT_OUT: &str = "every action would touch a neighbour here (keep-out)";

impl<I: Instrument, O: Observer> Session<I, O> {
    /// One manipulation of the active moiety towards its current goal.
    pub(super) async fn manipulate(&mut self, refused: &mut Vec<usize>) -> Result<Attempt, Outcome> {
        let iso = self.cfg.input.raw.moiety.isotropic;
        let (mi, mode, eps) = (self.active, self.mode, self.epsilon);
        let m = &self.moieties[mi];
        let (before, goal, gi) = (m.pose, m.goals[m.goal_index], m.goal_index);
        let frame = agent_frame(before, iso);
        let g = goal_vector(frame, goal);
        let (d, phi) = polar(g);
        let touching = self.touching(frame, before, goal, mode);
        let avoid: Vec<usize> = refused.iter().chain(&touching).copied().collect();
        let agent = self.agent_mut_for(mode);
        let s = agent.state_of(g.0, g.1);
        let Some(choice) = agent.choose_at(s, g, &avoid) else {
            if !touching.is_empty() {
                // Walled in by its neighbours: the director plans again (another order, another
                // approach) rather than the user being asked.
                return Ok(Attempt::Failed(KEPT_OUT.into()));
            }
            self.status = RunStatus::WaitingForUser("every action is refused by the safety envelope here".into());
            return Ok(Attempt::Stop);
        };
        let act = agent.actions.action(choice.action);
        let (db, pb) = agent.states.split(s);
        self.snap.state = Some(StateView {
            d_nm: d,
            phi_deg: phi,
            index: s,
            d_bin: db,
            phi_bin: pb,
        });
        self.snap.action = Some(ActionView {
            index: choice.action,
            v_mv: act.v_mv,
            z_nm: act.z_nm,
            x_nm: act.x_nm,
            y_nm: act.y_nm,
            explore: choice.explore,
            q: choice.q,
        });
        let result = match mode {
            Mode::Vertical => {
                let tip = tip_position(frame, act.x_nm, act.y_nm);
                let v = &self.cfg.input.raw.vertical;
                let p = PulseSpec {
                    approach_nm: act.z_nm,
                    bias_mv: act.v_mv,
                    duration_s: v.t_max_s,
                    i_max_pa: v.i_max_pA,
                };
                self.snap.tip_nm = Some(tip);
                self.snap.drag_nm = None;
                match self.inst.check_pulse(tip, &p) {
                    Err(e) => Err(e),
                    Ok(()) => self.cancellable(Op::Pulse(tip, p)).await,
                }
            }
            Mode::Lateral => {
                let mo = &self.cfg.input.raw.moiety;
                let offset = mo.length_nm.max(mo.width_nm) * self.cfg.input.raw.lateral.offset_factor;
                let (start, end) = drag_path(frame, goal, act.x_nm, act.y_nm, offset);
                let dspec = DragSpec {
                    approach_nm: act.z_nm,
                    bias_mv: act.v_mv,
                    start_nm: start,
                    end_nm: end,
                    speed_nm_s: self.cfg.input.raw.lateral.speed_nm_s,
                };
                self.snap.tip_nm = Some(end);
                self.snap.drag_nm = Some((start, end));
                match self.inst.check_drag(&dspec) {
                    Err(e) => Err(e),
                    Ok(()) => self.cancellable(Op::Drag(dspec)).await,
                }
            }
        };
        match result {
            Ok(true) => {}
            Ok(false) => return Err(Outcome::Aborted),
            Err(InstrumentError::OutOfLimits(why)) => {
                refused.push(choice.action);
                self.snap.counters.refusals += 1;
                self.emit(Event::SafetyRefusal(why)).await;
                return Ok(Attempt::Refused);
            }
            Err(e) => return Err(self.instrument_failed(e).await),
        }
        self.imaging_outcome = true;
        let predicted = self.predicted(frame, before, g, choice.action, mode);
        let mut found = self.find_after(before, predicted).await;
        if let Ok(None) = found {
            found = self.redeposit(mi, before).await;
        }
        self.imaging_outcome = false;
        let after = match found {
            Ok(Some((pose, c))) => {
                self.moieties[mi].confidence = c;
                pose
            }
            Ok(None) => return self.missing(mi, before).await,
            Err(e) => return Err(self.instrument_failed(e).await),
        };
        let (disp, rot) = motion(before, after, iso);
        let t = Transition {
            state: s,
            action: choice.action,
            goal_vec_nm: g,
            disp_nm: disp,
            rot_deg: rot,
        };
        let agent = self.agent_mut_for(mode);
        agent.landings.record(&act, g, disp);
        let learned = match agent.learn(&t) {
            Ok(l) => l,
            Err(e) => {
                // A detection glitch must not poison the table: stop and let the user look.
                self.status = RunStatus::WaitingForUser(format!("moiety {mi}: {e}: re-image, then resume"));
                self.emit(Event::Error(format!("learning: {e}"))).await;
                return Ok(Attempt::Stop);
            }
        };
        if let Some(alarm) = learned.alarm {
            let (n, species) = (self.snap.counters.manipulations + 1, self.species);
            self.count_tip_change_at(n);
            let since = alarm.at - alarm.since;
            self.emit(Event::TipChangeSuspected { n, since, mode, species }).await;
        }
        let d_after = t.d_after();
        let seen = |p: Pose, c: f64| Seen {
            x_nm: p.x,
            y_nm: p.y,
            theta_deg: p.theta_deg,
            confidence: c,
        };
        let rec = StepRecord {
            schema: STEP_SCHEMA,
            n: self.snap.counters.manipulations + 1,
            time_s: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs_f64())
                .unwrap_or(0.0),
            moiety: mi,
            goal_index: gi,
            goal_nm: goal,
            mode: mode.name().into(),
            d_nm: d,
            phi_deg: phi,
            state: s,
            action: choice.action,
            action_values: (act.v_mv, act.z_nm, act.x_nm, act.y_nm),
            explore: choice.explore,
            epsilon: eps,
            before: seen(before, self.snap.confidence.unwrap_or(0.0)),
            after: seen(after, self.moieties[mi].confidence),
            goal_vec_nm: g,
            disp_nm: disp,
            rot_deg: rot,
            d_after_nm: d_after,
            reward: learned.reward,
            q_before: learned.q_before,
            q_after: learned.q_after,
            species: self.species,
            instrument_s: 0.0,
            imaging_s: 0.0,
            scans: Vec::new(),
        };
        let m = &mut self.moieties[mi];
        m.pose = after;
        m.since_goal += 1;
        m.path.push_back((after.x, after.y));
        if m.path.len() > PATH_KEPT {
            m.path.pop_front();
        }
        Ok(Attempt::Done(Box::new(rec)))
    }

    /// Finds the moiety after a manipulation: where it was predicted (where it was, unless the
    /// local strategy predicts), then (after a drag) at the drag's end,
    /// then along the drag's path, where a moiety the tip dropped midway lies.
    async fn find_after(&mut self, before: Pose, predicted: (f64, f64)) -> Result<Option<(Pose, f64)>, InstrumentError> {
        if let Some(found) = self.find_around(predicted, (before.x, before.y)).await? {
            return Ok(Some(found));
        }
        let Some((_, end)) = self.snap.drag_nm else { return Ok(None) };
        if let Some(found) = self.find(end).await? {
            return Ok(Some(found));
        }
        let found = self.find_on_path((before.x, before.y), end).await?;
        if let Some((pose, _)) = found {
            let at_nm = (pose.x, pose.y);
            self.emit(Event::FoundOnPath { moiety: self.active, at_nm }).await;
        }
        Ok(found)
    }

    /// Where the moiety is expected after the action: with `strategy = "local"`, where the
    /// past manipulations with the most similar parameters left it (`learn/landing.rs`; where it
    /// was until there are some); otherwise where it was.
    fn predicted(&mut self, frame: Pose, before: Pose, g: (f64, f64), action: usize, mode: Mode) -> (f64, f64) {
        let at = (before.x, before.y);
        if self.cfg.settings.imaging.strategy != crate::config::settings::Strategy::Local {
            return at;
        }
        let half = self.local_acceptance_nm() * CAPTURE_SHARE;
        let agent = self.agent_mut_for(mode);
        let act = agent.actions.action(action);
        let d = agent.landings.predict(&act, g, frame.theta_deg, half);
        (at.0 + d.0, at.1 + d.1)
    }

    /// After a pick-up (or a loss) on an instrument that can put the moiety back (the simulator):
    /// puts it where it was and finds it there. The manipulation then counts and is learnt from
    /// as one that did not move the moiety, so the agent learns to avoid it.
    async fn redeposit(&mut self, mi: usize, before: Pose) -> Result<Option<(Pose, f64)>, InstrumentError> {
        let Some(r) = self.cfg.redeposit.clone() else { return Ok(None) };
        if self.director.is_some() {
            // A build's block is not the instrument's moiety `mi`: only one on the tip goes back.
            if !r.redeposit_lifted(before) {
                return Ok(None);
            }
        } else {
            r.redeposit(mi, before);
        }
        self.emit(Event::Redeposited {
            moiety: mi,
            at_nm: (before.x, before.y),
        })
        .await;
        self.find((before.x, before.y)).await
    }

    /// The moiety was not found again: picked up by the tip (the tip was near it) or lost; the
    /// run waits for the user (TUI) or stops in the safe state (headless).
    async fn missing(&mut self, mi: usize, before: Pose) -> Result<Attempt, Outcome> {
        let tip = self.snap.tip_nm.unwrap_or((before.x, before.y));
        let near = (tip.0 - before.x).hypot(tip.1 - before.y) < 3.0;
        if self.director.is_some() {
            // A build re-plans around a lost block instead of waiting for the user.
            return Ok(Attempt::Failed(if near { "picked up by the tip" } else { "lost" }.into()));
        }
        if near {
            self.wait_for_user(mi, "picked up by the tip", Event::PickedUp { moiety: mi }).await
        } else {
            self.wait_for_user(mi, "lost", Event::MoietyLost { moiety: mi }).await
        }
    }

    async fn wait_for_user(&mut self, mi: usize, why: &str, ev: Event) -> Result<Attempt, Outcome> {
        self.status = RunStatus::WaitingForUser(format!("moiety {mi} {why}: re-prepare, then resume"));
        self.emit(ev).await;
        Ok(Attempt::Stop)
    }

    /// Runs an instrument operation; an Abort arriving meanwhile drops it (even mid-drag) and
    /// reaches the safe state at once. Other commands wait until it is done. Ok(false) = aborted.
    pub(super) async fn cancellable(&mut self, op: Op) -> Result<bool, InstrumentError> {
        let inst = &mut self.inst;
        let mut fut = Box::pin(async move {
            match op {
                Op::Pulse(tip, p) => {
                    inst.move_tip(tip, 10.0).await?;
                    inst.pulse(p).await.map(|_| ())
                }
                Op::Drag(d) => inst.drag(d).await.map(|_| ()),
            }
        });
        loop {
            tokio::select! {
                r = &mut fut => return r.map(|_| true),
                req = self.commands.recv() => match req {
                    Some(r) if r.command == Command::Abort => {
                        let _ = r.ack.send(Ok(()));
                        break;
                    }
                    Some(r) => self.deferred.push_back(r),
                    None => std::future::pending::<()>().await,
                },
            }
        }
        drop(fut);
        self.inst.safe_state().await?;
        Ok(false)
    }

    pub(super) async fn record(&mut self, mut rec: StepRecord) -> Result<(), String> {
        // Everything the instrument spent since the previous record is this record's.
        let t = self.inst.take_time();
        (rec.instrument_s, rec.imaging_s, rec.scans) = (t.instrument_s, t.imaging_s, t.scans);
        self.snap.counters.manipulations = rec.n;
        self.snap.last_reward = Some(rec.reward);
        let (lx, ly) = (rec.after.x_nm - rec.before.x_nm, rec.after.y_nm - rec.before.y_nm);
        self.snap.last_displacement_nm = Some((lx, ly));
        self.snap.rewards.push(rec.reward);
        if self.snap.rewards.len() > REWARDS_KEPT {
            self.snap.rewards.remove(0);
        }
        self.snap.confidence = Some(rec.after.confidence);
        let agent = self.agents[self.mode as usize].as_ref().expect("the agent acted");
        let r = self.observer.step(&rec, agent);
        self.emit(Event::StepDone {
            n: rec.n,
            reward: rec.reward,
            d_after_nm: rec.d_after_nm,
        })
        .await;
        self.publish();
        r
    }
}

/// An instrument operation of one manipulation.
pub(super) enum Op {
    /// Tip to a position, then a pulse.
    Pulse((f64, f64), PulseSpec),
    /// A drag.
    Drag(DragSpec),
}
