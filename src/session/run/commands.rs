//! Commands into the loop: pause, resume, abort, goals, moieties, mode and ε, each applied and
//! acknowledged; and moving on past reached goals.

use super::*;

impl<I: Instrument, O: Observer> Session<I, O> {
    /// Applies queued commands; while paused or waiting, blocks for them.
    pub(super) async fn handle_commands(&mut self) -> Option<Outcome> {
        loop {
            while let Some(r) = self.deferred.pop_front() {
                if let Some(o) = self.apply(r).await {
                    return Some(o);
                }
            }
            while let Ok(r) = self.commands.try_recv() {
                if let Some(o) = self.apply(r).await {
                    return Some(o);
                }
            }
            if self.idle && self.moieties.iter().any(|m| m.goal_index < m.goals.len()) {
                // A goal was added while every other was reached: go on with it.
                self.idle = false;
                if matches!(self.status, RunStatus::WaitingForUser(_)) {
                    self.status = RunStatus::Running;
                    self.emit(Event::Resumed).await;
                }
            }
            if !matches!(self.status, RunStatus::Paused | RunStatus::WaitingForUser(_)) {
                return None;
            }
            if let (RunStatus::WaitingForUser(why), false) = (&self.status, self.cfg.interactive) {
                return Some(Outcome::Failed(format!("stopped: {why} (no user to wait for)")));
            }
            self.publish();
            match self.commands.recv().await {
                Some(r) => {
                    if let Some(o) = self.apply(r).await {
                        return Some(o);
                    }
                }
                // Every front-end is gone while paused: nobody can resume; stop safely.
                None => return Some(Outcome::Aborted),
            }
        }
    }

    /// Applies one command and acknowledges it.
    pub(super) async fn apply(&mut self, r: Request) -> Option<Outcome> {
        let edits_goals = matches!(
            r.command,
            Command::AddGoal(_) | Command::DeleteLastGoal | Command::MoveGoal { .. } | Command::GoalFromTip | Command::AddMoiety(_)
        );
        // Placing an unlocated moiety records where it is, a fact of the surface: kept even when
        // it cannot be saved (a resume locates the moiety again).
        let placing = matches!(r.command, Command::AddMoiety(_)) && self.unplaced.is_some();
        let before = edits_goals.then(|| (self.moieties.clone(), self.active));
        let mut result = self.apply_inner(&r.command).await;
        if let (Some((moieties, active)), true) = (before, result.is_ok())
            && let Err(e) = self.save_goals()
        {
            if placing {
                self.emit(Event::Warning(format!(
                    "the moiety's position could not be saved ({e}); a resume locates it again"
                )))
                .await;
            } else {
                // Never acknowledge what is not durable: the edit is undone, and said so.
                (self.moieties, self.active) = (moieties, active);
                let why = format!("goal edit undone: the goals could not be saved ({e}); the run goes on with the goals it had");
                self.emit(Event::Warning(why.clone())).await;
                result = Err(why);
            }
        }
        let abort = (matches!(r.command, Command::Abort) && result.is_ok()) || self.abort_requested;
        // Publish first: a front-end that sees the acknowledgement also sees its effect.
        self.publish();
        let _ = r.ack.send(result);
        abort.then_some(Outcome::Aborted)
    }

    /// Writes every moiety's position and goals to the run's plan (plan.json), durably.
    fn save_goals(&mut self) -> Result<(), String> {
        let plans: Vec<MoietyPlan> = self
            .moieties
            .iter()
            .map(|m| MoietyPlan {
                position_nm: (m.pose.x, m.pose.y),
                goals: m.goals.clone(),
            })
            .collect();
        self.observer.goals(&plans, self.cfg.cyclic)
    }

    pub(super) async fn apply_inner(&mut self, c: &Command) -> Result<(), String> {
        if self.director.is_some() && plans_the_moves(c) {
            return Err("not in a build: its plan chooses the blocks and goals (n skips a block, b re-plans)".into());
        }
        match c {
            Command::Pause => {
                if self.status == RunStatus::Running {
                    self.status = RunStatus::Paused;
                    self.emit(Event::Paused).await;
                }
            }
            Command::Resume if self.unplaced.is_some() => {
                return Err("the moiety is not located yet: pick it on the map, take the tip position, or `moiety X Y`".into());
            }
            Command::Resume => {
                if matches!(self.status, RunStatus::Paused | RunStatus::WaitingForUser(_)) {
                    self.status = RunStatus::Running;
                    self.emit(Event::Resumed).await;
                }
            }
            Command::Abort => {}
            Command::AddGoal(p) => {
                self.check_point(*p, "goal")?;
                self.moieties[self.active].goals.push(*p);
                self.journal_goal_edit(format!(
                    "goal {} added at ({:.3}, {:.3}) nm",
                    self.moieties[self.active].goals.len(),
                    p.0,
                    p.1
                ))
                .await;
            }
            Command::DeleteLastGoal => {
                let m = &mut self.moieties[self.active];
                if m.goals.len() <= m.goal_index {
                    return Err("no pending goal to delete".into());
                }
                let (n, g) = (m.goals.len(), m.goals.pop().unwrap_or_default());
                self.journal_goal_edit(format!("goal {n} at ({:.3}, {:.3}) nm deleted", g.0, g.1)).await;
            }
            Command::MoveGoal { index, to_nm } => {
                self.check_point(*to_nm, "goal")?;
                let m = &mut self.moieties[self.active];
                let n = m.goals.len();
                let g = m
                    .goals
                    .get_mut(*index)
                    .ok_or_else(|| format!("goal {index} does not exist (0 … {})", n.saturating_sub(1)))?;
                let from = *g;
                *g = *to_nm;
                let what = format!(
                    "goal {} moved from ({:.3}, {:.3}) to ({:.3}, {:.3}) nm",
                    index + 1,
                    from.0,
                    from.1,
                    to_nm.0,
                    to_nm.1
                );
                self.journal_goal_edit(what).await;
            }
            Command::SelectMoiety(i) => {
                if *i >= self.moieties.len() {
                    return Err(format!("moiety {i} does not exist (0 … {})", self.moieties.len() - 1));
                }
                self.active = *i;
            }
            Command::AddMoiety(p) if self.unplaced.is_some() => {
                self.check_point(*p, "moiety")?;
                self.place_near(*p).await?;
            }
            Command::AddMoiety(p) => {
                self.check_point(*p, "moiety")?;
                let (pose, confidence) = self.pick(*p, None).await?;
                let what = format!("moiety {} added: the adsorbate at ({:.3}, {:.3}) nm", self.moieties.len(), pose.x, pose.y);
                self.emit(Event::Info(format!("user: {what}"))).await;
                let path = VecDeque::from([(pose.x, pose.y)]);
                self.moieties.push(Moiety {
                    pose,
                    confidence,
                    goals: vec![],
                    goal_index: 0,
                    reached: 0,
                    path,
                    since_goal: 0,
                });
                self.active = self.moieties.len() - 1;
            }
            Command::GoalFromTip => {
                let p = self.inst.tip_position().await.map_err(|e| e.to_string())?;
                self.check_point(p, "goal")?;
                self.moieties[self.active].goals.push(p);
                let n = self.moieties[self.active].goals.len();
                self.journal_goal_edit(format!("goal {n} added at the tip position ({:.3}, {:.3}) nm", p.0, p.1))
                    .await;
            }
            Command::MoietyFromTip => {
                let p = self.inst.tip_position().await.map_err(|e| e.to_string())?;
                self.check_point(p, "moiety")?;
                let (active, m) = (self.active, &mut self.moieties[self.active]);
                let from = (m.pose.x, m.pose.y);
                (m.pose.x, m.pose.y) = p;
                let what = format!(
                    "moiety {active} set to the tip position ({:.3}, {:.3}) nm (was ({:.3}, {:.3}) nm)",
                    p.0, p.1, from.0, from.1
                );
                self.journal_goal_edit(what).await;
                if self.unplaced.is_some() {
                    self.placed().await;
                }
            }
            Command::SetMode(m) => {
                if *m != self.mode {
                    self.mode = *m;
                    self.emit(Event::ModeSwitched(*m)).await;
                    self.warn_lateral_mask().await;
                }
            }
            Command::MeasureMask => self.measure_mask().await?,
            Command::SkipBlock => self.ask_interrupt(super::super::build_view::Interrupt::Skip)?,
            Command::Replan => self.ask_interrupt(super::super::build_view::Interrupt::Replan)?,
            Command::TipChanged => {
                for a in self.agents.iter_mut().flatten() {
                    a.mark_tip_change();
                }
                let n = self.snap.counters.manipulations;
                self.count_tip_change();
                self.emit(Event::TipChangeMarked { n }).await;
            }
            Command::SetEpsilon(e) => {
                if !(0.0..=1.0).contains(e) {
                    return Err(format!("epsilon = {e}: allowed 0 … 1"));
                }
                // -0 (a client's) is 0.
                let e = *e + 0.0;
                self.epsilon = e;
                for a in self.agents.iter_mut().flatten() {
                    a.set_epsilon(e);
                }
            }
        }
        Ok(())
    }

    /// A user's edit of goals or of a moiety's position, in the event log and events.jsonl.
    async fn journal_goal_edit(&mut self, what: String) {
        self.emit(Event::Info(format!("user: {what}"))).await;
    }

    /// Refuses a goal or moiety position outside the safety area (or not finite), naming the area.
    pub(super) fn check_point(&self, p: (f64, f64), what: &str) -> Result<(), String> {
        let [x0, y0, x1, y1] = self.cfg.settings.safety.area_nm;
        if p.0.is_finite() && p.1.is_finite() && p.0 >= x0 && p.0 <= x1 && p.1 >= y0 && p.1 <= y1 {
            Ok(())
        } else {
            // 1e308 is not printed with its 309 digits.
            let nm = |v: f64| if v.abs() < 1e6 { format!("{v:.2}") } else { format!("{v:.3e}") };
            Err(format!(
                "{what} ({}, {}) nm is outside safety.area_nm {:?}",
                nm(p.0),
                nm(p.1),
                self.cfg.settings.safety.area_nm
            ))
        }
    }

    /// Moves past reached goals and finished moieties; false when nothing is left to do.
    ///
    /// A cyclic goal list whose every goal is reached without a manipulation (one goal, or goals
    /// within the goal radius of each other) would lap for ever without touching the instrument:
    /// a full lap of such reaches ends that moiety's list instead.
    pub(super) async fn advance_goals(&mut self) -> bool {
        // A plan without moieties (a run directory cut off before its first move) has nothing to do.
        if self.moieties.is_empty() {
            return false;
        }
        let radius = self.cfg.input.raw.goal.radius_nm;
        for _ in 0..=self.moieties.len() {
            let mut idle_reaches = 0usize;
            while self.moieties[self.active].goal_index < self.moieties[self.active].goals.len() {
                let m = &mut self.moieties[self.active];
                let g = m.goals[m.goal_index];
                if (g.0 - m.pose.x).hypot(g.1 - m.pose.y) >= radius {
                    return true;
                }
                let (moiety, goal, n) = (self.active, m.goal_index, m.since_goal);
                if n == 0 {
                    idle_reaches += 1;
                }
                if self.cfg.cyclic && idle_reaches >= m.goals.len() {
                    // A whole lap reached with nothing to do: stop lapping this list.
                    m.goal_index = m.goals.len();
                    let msg =
                        format!("moiety {moiety}: every goal is within the goal radius ({radius} nm) without a manipulation; its goal list is done");
                    self.emit(Event::Info(msg)).await;
                    break;
                }
                m.goal_index += 1;
                m.reached += 1;
                m.since_goal = 0;
                if self.cfg.cyclic && m.goal_index == m.goals.len() {
                    m.goal_index = 0;
                }
                self.snap.manipulations_per_goal.push(n);
                self.snap.counters.goals_reached += 1;
                self.emit(Event::GoalReached {
                    moiety,
                    goal,
                    manipulations: n,
                })
                .await;
            }
            if self.active + 1 < self.moieties.len() {
                self.active += 1;
            } else if let Some(i) = self.moieties.iter().position(|m| m.goal_index < m.goals.len()) {
                self.active = i;
            } else {
                return false;
            }
        }
        self.moieties.iter().any(|m| m.goal_index < m.goals.len())
    }
}

/// Commands that would change what is moved where, or move blocks themselves (the ASM sweep's
/// drags): in a build the director decides that, so they are refused.
fn plans_the_moves(c: &Command) -> bool {
    matches!(
        c,
        Command::AddGoal(_)
            | Command::DeleteLastGoal
            | Command::MoveGoal { .. }
            | Command::SelectMoiety(_)
            | Command::AddMoiety(_)
            | Command::GoalFromTip
            | Command::MoietyFromTip
            | Command::MeasureMask
    )
}
