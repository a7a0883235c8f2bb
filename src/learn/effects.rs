//! The statistics of our model-based agent (`agent = "model"`, docs/agents.md): what each action
//! did, as (Δx, Δy, Δθ) in the moiety's frame. The effect of an action does not depend on the goal
//! (that is what makes the paper's virtual goals valid), so one table of effects serves every goal.
//!
//! Prediction for goal vector g: the expected distance after the action,
//! E d'(a) = (k₀·|g| + Σᵢ |g − Δᵢ|) / (k₀ + n), over the action's last `window` effects, shrunk
//! towards "nothing happens" by k₀ = [`PRIOR`] pseudo-observations: one lucky pulse does not outrank
//! an action that moved the moiety the same way ten times (the winner's curse of plain means).
//! Exploitation takes the least E d' − BONUS/√n (optimism for the rarely tried); exploration (probability ε) tries an action never tried, and
//! once every action is tried, one not ruled out (tried ≥ [`RULE_OUT_AFTER`] times, never moved);
//! for a while after a tip change it draws the move rates instead ([`Effects::explore_sampled`]).
//!
//! Lateral mode is the exception: a drag ends at the goal plus the action's (x, y), so where the
//! moiety lands depends on the goal. There an effect is held relative to the goal it was aimed at
//! ([`Effects::goal_relative`]): (landing − goal, 1) when the moiety moved, (0, 0, 0) when it did
//! not, and the distance it predicts for goal g is |landing − goal| or |g| accordingly.

use super::pooled::Pooled;
use super::relearn::Relearn;
use crate::config::space::ActionSpace;
use rand::Rng;

/// Effects kept per action: a sliding window, so a tip that changes is followed (non-stationarity).
pub const WINDOW: usize = 32;
/// Pseudo-observations of "no effect" every prediction is shrunk towards.
pub const PRIOR: f32 = 1.0;
/// A displacement below this (and no rotation) counts as "did not move", nm.
pub const MOVED_NM: f32 = 0.05;
/// Optimism of training choices, nm: BONUS / √n comes off the E d' of an action with n effects
/// held, so a promising action seen once is tried again before it is trusted (validation and
/// frozen choices use no bonus).
pub const BONUS: f32 = 0.6;
/// Weight of an effect from before the last tip change in a prediction: a hint of what the
/// action did, soon outweighed by what it does now.
pub const OLD_WEIGHT: f32 = 0.1;
/// Tries after which an action that never moved the moiety is ruled out of exploration.
pub const RULE_OUT_AFTER: usize = 4;

/// Per-action effect statistics.
#[derive(Debug, Clone)]
pub struct Effects {
    pub(crate) window: usize,
    /// `a * window + k`: (Δx nm, Δy nm, Δθ deg).
    pub(crate) samples: Vec<[f32; 3]>,
    /// Effects held per action (≤ window).
    pub(crate) held: Vec<u16>,
    /// Next ring slot per action.
    pub(crate) next: Vec<u16>,
    /// Effects observed per action, ever.
    pub(crate) total: Vec<u32>,
    /// Lateral mode: effects are landings relative to the goal (module doc); not in the file, it
    /// follows from the agent's mode.
    pub(crate) goal_relative: bool,
    /// `a * window + k`: `clock` when the effect was observed (not in the file: a loaded effect
    /// counts as observed at 0).
    stamps: Vec<u32>,
    /// Effects observed since these statistics were made or loaded, plus one.
    clock: u32,
    /// Effects observed before this clock value are from an older tip (`agent/tip.rs`): they
    /// count [`OLD_WEIGHT`] in predictions, and not in the rule-out or the change test.
    changed_at: u32,
    /// Lateral mode: the counts pooled per (v, z) pair and the releases (pooled.rs), which make
    /// the predictions; derived from the held effects, so not in the file.
    pooled: Option<Pooled>,
    /// Vertical mode: move counts per tip position since the last tip change (relearn.rs);
    /// derived from the held effects, so not in the file.
    relearn: Option<Relearn>,
    /// Whether a tip change has been seen (or a loaded file holds effects from before one): the
    /// predictions then relearn move rates (relearn.rs).
    after_change: bool,
}

/// Equal statistics: the same effects held (when each was observed is not compared: a file
/// keeps only which are from before the last tip change).
impl PartialEq for Effects {
    fn eq(&self, o: &Self) -> bool {
        (self.window, &self.samples, &self.held, &self.next, &self.total, self.goal_relative)
            == (o.window, &o.samples, &o.held, &o.next, &o.total, o.goal_relative)
    }
}

impl Effects {
    /// Empty statistics for `n_actions` actions keeping `window` effects each (1 … 65535).
    pub fn new(n_actions: usize, window: usize) -> Self {
        let window = window.clamp(1, u16::MAX as usize);
        Self {
            window,
            samples: vec![[0.0; 3]; n_actions * window],
            held: vec![0; n_actions],
            next: vec![0; n_actions],
            total: vec![0; n_actions],
            goal_relative: false,
            stamps: vec![0; n_actions * window],
            clock: 1,
            changed_at: 0,
            pooled: None,
            relearn: None,
            after_change: false,
        }
    }

    /// The tip changed at `since` (a clock value): the effects before count [`OLD_WEIGHT`] from
    /// now on.
    pub fn tip_changed_at(&mut self, since: u32) {
        self.changed_at = since.min(self.clock);
        self.after_change = true;
        self.rebuild_pooled();
        self.rebuild_relearn();
    }

    /// The same statistics relearning move rates per tip position after a tip change (vertical
    /// mode, relearn.rs) for the actions of `space`.
    pub fn by_position(mut self, space: &ActionSpace) -> Self {
        let r = Relearn::new(space);
        self.relearn = r.fits(self.len()).then_some(r);
        self.rebuild_relearn();
        self
    }

    /// Counts the held effects since the last tip change into the per-position counts afresh.
    fn rebuild_relearn(&mut self) {
        let Some(mut r) = self.relearn.take() else { return };
        r.clear();
        self.each_held(|a, e, stamp| {
            if stamp >= self.changed_at {
                r.count(a, self.shifted(e), 1.0);
            }
        });
        self.relearn = Some(r);
    }

    /// `f(action, effect, clock when seen)` for every held effect.
    fn each_held(&self, mut f: impl FnMut(usize, &[f32; 3], u32)) {
        let w = self.window;
        for a in 0..self.len() {
            for k in 0..self.held[a] as usize {
                f(a, &self.samples[a * w + k], self.stamps[a * w + k]);
            }
        }
    }

    /// The same statistics predicting from counts pooled per (v, z) pair and from every release
    /// (lateral mode, pooled.rs) for the actions of `space`.
    pub fn pooled_by(mut self, space: &ActionSpace) -> Self {
        let pooled = Pooled::new(space);
        self.pooled = pooled.fits(self.len()).then_some(pooled);
        self.rebuild_pooled();
        self
    }

    /// The weight of an effect seen at `stamp` in predictions.
    fn weight(&self, stamp: u32) -> f32 {
        if stamp >= self.changed_at { 1.0 } else { OLD_WEIGHT }
    }

    /// Counts every held effect into the pooled statistics afresh.
    fn rebuild_pooled(&mut self) {
        let Some(mut pl) = self.pooled.take() else { return };
        pl.clear();
        self.each_held(|a, e, stamp| pl.add(a, e, self.weight(stamp), stamp, true));
        self.pooled = Some(pl);
    }

    /// How many of action a's held effects came after the last tip change (the newest ones).
    pub fn fresh(&self, a: usize) -> u16 {
        let w = self.window;
        (0..self.held[a] as usize).filter(|&k| self.stamps[a * w + k] >= self.changed_at).count() as u16
    }

    /// Marks the newest `fresh[a]` held effects of each action as after a tip change and the rest
    /// as before it (a file's counts: [`Effects::fresh`]).
    pub(crate) fn set_fresh(&mut self, fresh: &[u16]) {
        let w = self.window;
        // Old effects at stamp 1, fresh ones from 2 on, the clock after them.
        let base = 2u32;
        let mut latest = base;
        for (a, &f) in fresh.iter().enumerate().take(self.len()) {
            let held = self.held[a] as usize;
            let f = (f as usize).min(held);
            for age in 0..held {
                // The slot `age + 1` places before `next` is the `age`th newest effect.
                let slot = (self.next[a] as usize + w - 1 - age) % w;
                let stamp = if age < f { base + (f - 1 - age) as u32 } else { 1 };
                self.stamps[a * w + slot] = stamp;
                latest = latest.max(stamp + 1);
            }
        }
        self.changed_at = base;
        self.clock = latest;
        self.after_change = (0..self.len()).any(|a| fresh.get(a).is_some_and(|&f| (f as usize) < self.held[a] as usize));
        self.rebuild_pooled();
        self.rebuild_relearn();
    }

    /// The clock: effects observed since these statistics were made or loaded, plus one.
    pub fn clock(&self) -> u32 {
        self.clock
    }

    /// An effect as it is held: as measured, or in lateral mode the landing relative to the goal.
    pub fn held_form(&self, g: (f32, f32), dx: f32, dy: f32, rot_deg: f32) -> [f32; 3] {
        match self.goal_relative {
            false => [dx, dy, rot_deg],
            true if dx.hypot(dy) < MOVED_NM => [0.0; 3],
            true => [dx - g.0, dy - g.1, 1.0],
        }
    }

    /// How surprising effect `e` (held form) of action a is against its held effects since the
    /// last change (`change::score`); None when too few are held.
    pub fn surprise(&self, a: usize, e: &[f32; 3]) -> Option<f32> {
        let w = self.window;
        if self.changed_at == 0 {
            // No tip change yet: every held effect counts, no copy needed (the learning path).
            return super::change::score(self.held(a), e, self.goal_relative);
        }
        let fresh: Vec<[f32; 3]> = (0..self.held[a] as usize)
            .filter(|&k| self.stamps[a * w + k] >= self.changed_at)
            .map(|k| self.samples[a * w + k])
            .collect();
        super::change::score(&fresh, e, self.goal_relative)
    }

    /// Whether a held effect shifted the moiety beyond the detection noise (a rotation alone
    /// does not: it brings the moiety no closer).
    fn shifted(&self, e: &[f32; 3]) -> bool {
        e[0].hypot(e[1]) >= super::change::STILL_NM
    }

    /// Whether a held effect is "still" (moved less than the detection noise).
    fn still(&self, e: &[f32; 3]) -> bool {
        super::change::still(e, self.goal_relative)
    }

    /// The same statistics, holding effects relative to the goal (lateral mode) or not.
    pub fn goal_relative(mut self, on: bool) -> Self {
        self.goal_relative = on;
        self
    }

    /// Records what action a did for goal vector g: its displacement (dx, dy) and rotation, or in
    /// lateral mode where it landed relative to the goal (module doc).
    pub fn observe_for(&mut self, a: usize, g: (f32, f32), dx: f32, dy: f32, rot_deg: f32) {
        let e = self.held_form(g, dx, dy, rot_deg);
        self.observe(a, e[0], e[1], e[2]);
    }

    /// Number of actions.
    pub fn len(&self) -> usize {
        self.held.len()
    }

    /// True when there are no actions.
    pub fn is_empty(&self) -> bool {
        self.held.is_empty()
    }

    /// Effects kept per action.
    pub fn window(&self) -> usize {
        self.window
    }

    /// Effects observed for action a, ever.
    pub fn tries(&self, a: usize) -> u32 {
        self.total[a]
    }

    /// The effects held for action a, oldest first not guaranteed.
    pub fn held(&self, a: usize) -> &[[f32; 3]] {
        let w = self.window;
        &self.samples[a * w..a * w + self.held[a] as usize]
    }

    /// Records one effect of action a (moiety frame at the time of the action).
    pub fn observe(&mut self, a: usize, dx: f32, dy: f32, rot_deg: f32) {
        let slot = self.next[a] as usize;
        let i = a * self.window + slot;
        let evicts = self.held[a] as usize == self.window;
        if let Some(mut pl) = self.pooled.take() {
            if evicts {
                pl.remove(a, &self.samples[i], self.weight(self.stamps[i]));
            }
            pl.add(a, &[dx, dy, rot_deg], 1.0, self.clock, true);
            self.pooled = Some(pl);
        }
        if let Some(mut r) = self.relearn.take() {
            if evicts && self.stamps[i] >= self.changed_at {
                r.count(a, self.shifted(&self.samples[i]), -1.0);
            }
            r.count(a, self.shifted(&[dx, dy, rot_deg]), 1.0);
            self.relearn = Some(r);
        }
        self.samples[i] = [dx, dy, rot_deg];
        self.stamps[i] = self.clock;
        self.clock = self.clock.saturating_add(1);
        self.next[a] = ((slot + 1) % self.window) as u16;
        self.held[a] = (self.held[a] as usize + 1).min(self.window) as u16;
        self.total[a] = self.total[a].saturating_add(1);
    }

    /// E d'(a) for goal vector (gx, gy), nm: the mean distance after the action's held effects,
    /// shrunk towards "nothing happens" by [`PRIOR`] pseudo-effects; effects from before the
    /// last tip change count [`OLD_WEIGHT`] each.
    pub fn predict(&self, a: usize, gx: f32, gy: f32) -> f32 {
        self.predict_with(a, gx, gy, None)
    }

    /// [`Effects::predict`], after a tip change with the move rates drawn by `draws` (one
    /// standard normal per tip position: [`Effects::explore_sampled`]).
    fn predict_with(&self, a: usize, gx: f32, gy: f32, draws: Option<&[f32]>) -> f32 {
        if let Some(r) = self.relearn_now() {
            return self.predict_relearnt(r, a, gx, gy, draws);
        }
        let d0 = gx.hypot(gy);
        let w = self.window;
        let (mut weights, mut sum) = (PRIOR, PRIOR * d0);
        for (k, e) in self.held(a).iter().enumerate() {
            let new = self.stamps[a * w + k] >= self.changed_at;
            let weight = if new { 1.0 } else { OLD_WEIGHT };
            let dist = match self.goal_relative {
                true if e[2] != 0.0 => e[0].hypot(e[1]),
                true => d0,
                false => (gx - e[0]).hypot(gy - e[1]),
            };
            weights += weight;
            sum += weight * dist;
        }
        sum / weights
    }

    /// E d'(a) after a tip change (relearn.rs): (1 − p̂)·|g| + p̂·(the shrunk mean distance after
    /// the action's held shifts, old and new at full weight), p̂ its rate of shifts; with
    /// `draws`, p̂ is drawn. A rotation alone counts as no shift: it leaves the distance as it
    /// was, and counted as a move it mixed the rotation rate, which the new tip need not change,
    /// into the relearnt shift rate (in the simulator a pulse with y ≠ 0 turns the moiety with a
    /// chance of about 0.4 wherever the tip sits).
    fn predict_relearnt(&self, r: &Relearn, a: usize, gx: f32, gy: f32, draws: Option<&[f32]>) -> f32 {
        let d0 = gx.hypot(gy);
        let w = self.window;
        let (mut own, mut old) = ((0.0f32, 0.0f32), (0.0f32, 0.0f32));
        let (mut sum, mut moves) = (PRIOR * d0, PRIOR);
        for (k, e) in self.held(a).iter().enumerate() {
            let moved = self.shifted(e);
            let tally = if self.stamps[a * w + k] >= self.changed_at { &mut own } else { &mut old };
            tally.1 += 1.0;
            if moved {
                tally.0 += 1.0;
                sum += (gx - e[0]).hypot(gy - e[1]);
                moves += 1.0;
            }
        }
        let mut p = r.rate(a, own, (old.0 + 0.5) / (old.1 + 1.0));
        if let Some(z) = draws {
            // Thompson sampling: p̂ plus its standard error times the position's draw, from the
            // tries it rests on (around the position, weighted; the action's own; the hint).
            let n = r.tried_at(a) + own.1 + 1.0;
            p = (p + z[r.position(a)] * (p * (1.0 - p) / n).sqrt()).clamp(0.0, 1.0);
        }
        (1.0 - p) * d0 + p * sum / moves
    }

    /// Whether action a is ruled out of exploration: tried often enough and never moved beyond
    /// the detection noise (`change::STILL_NM`, `change::STILL_DEG`) since the last tip change.
    pub fn ruled_out(&self, a: usize) -> bool {
        let w = self.window;
        let fresh = || (0..self.held[a] as usize).filter(|&k| self.stamps[a * w + k] >= self.changed_at);
        fresh().count() >= RULE_OUT_AFTER && fresh().all(|k| self.still(&self.samples[a * w + k]))
    }

    /// The tried actions allowed by `allow` with the least E d' for (gx, gy), when it is below
    /// |g| (some tried action is predicted to help); ties in `ties`.
    pub fn best(&self, gx: f32, gy: f32, bonus: f32, allow: &dyn Fn(usize) -> bool, ties: &mut Vec<usize>) -> Option<f32> {
        self.best_with(gx, gy, bonus, allow, ties, None)
    }

    /// [`Effects::best`], with the move rates drawn after a tip change when `draws` is given.
    fn best_with(&self, gx: f32, gy: f32, bonus: f32, allow: &dyn Fn(usize) -> bool, ties: &mut Vec<usize>, draws: Option<&[f32]>) -> Option<f32> {
        if let Some(pl) = &self.pooled {
            return pl.best(gx, gy, bonus, allow, ties, (self.changed_at, OLD_WEIGHT, PRIOR));
        }
        let scored = (0..self.len())
            .filter(|&a| self.held[a] > 0 && allow(a))
            .map(|a| (a, self.predict_with(a, gx, gy, draws) - bonus / (self.held[a] as f32).sqrt()));
        super::least::least(scored, gx.hypot(gy), ties)
    }

    /// The relearnt move rates when they make the predictions: vertical mode after a tip change.
    fn relearn_now(&self) -> Option<&Relearn> {
        self.relearn.as_ref().filter(|_| self.after_change && !self.goal_relative)
    }

    /// The actions exploration draws from: the untried allowed ones; when none is left, the
    /// allowed ones not ruled out; when none, every allowed one. (Also the draw when no tried
    /// action is predicted to help.)
    pub fn explore_set(&self, allow: &dyn Fn(usize) -> bool, out: &mut Vec<usize>) {
        out.clear();
        out.extend((0..self.len()).filter(|&a| self.total[a] == 0 && allow(a)));
        if out.is_empty() {
            out.extend((0..self.len()).filter(|&a| allow(a) && !self.ruled_out(a)));
        }
        if out.is_empty() {
            out.extend((0..self.len()).filter(|&a| allow(a)));
        }
    }

    /// The greedy action for (gx, gy), ties and "nothing helps" broken by `rng` (an exploration
    /// draw then); None when `allow` allows nothing.
    pub fn greedy(&self, gx: f32, gy: f32, bonus: f32, allow: &dyn Fn(usize) -> bool, rng: &mut impl Rng, buf: &mut Vec<usize>) -> Option<usize> {
        if self.best(gx, gy, bonus, allow, buf).is_none() {
            self.explore_set(allow, buf);
        }
        (!buf.is_empty()).then(|| buf[rng.random_range(0..buf.len())])
    }

    /// An exploration draw from [`Effects::explore_set`]; None when `allow` allows nothing.
    pub fn explore(&self, allow: &dyn Fn(usize) -> bool, rng: &mut impl Rng, buf: &mut Vec<usize>) -> Option<usize> {
        self.explore_set(allow, buf);
        (!buf.is_empty()).then(|| buf[rng.random_range(0..buf.len())])
    }

    /// Whether exploration can draw move rates ([`Effects::explore_sampled`]): vertical mode
    /// after a tip change.
    pub fn samples_rates(&self) -> bool {
        self.relearn_now().is_some()
    }

    /// An exploration draw after a tip change (Thompson sampling): the action with the least E d'
    /// for (gx, gy) when every tip position's move rate is drawn from what is known of it
    /// (`draws`: one standard normal per tip position, shared by its actions, as the rate is
    /// mostly the position's). Tries go where a rate could still make an action the best: to
    /// the promising positions little tried and to a lucky streak's, which a plain draw over the
    /// whole box reaches only by chance. Outside vertical mode after a change, or when no draw
    /// helps, as [`Effects::greedy`] without a bonus.
    pub fn explore_sampled(
        &self,
        gx: f32,
        gy: f32,
        draws: &[f32],
        allow: &dyn Fn(usize) -> bool,
        rng: &mut impl Rng,
        buf: &mut Vec<usize>,
    ) -> Option<usize> {
        let draws = (draws.len() == self.relearn_now().map_or(0, Relearn::positions)).then_some(draws);
        if self.best_with(gx, gy, 0.0, allow, buf, draws).is_none() {
            self.explore_set(allow, buf);
        }
        (!buf.is_empty()).then(|| buf[rng.random_range(0..buf.len())])
    }

    /// Bytes of memory held.
    pub fn bytes(&self) -> usize {
        self.samples.len() * 16 + self.held.len() * 12 + self.pooled.as_ref().map_or(0, Pooled::bytes)
    }

    /// Rebuilds statistics from their parts (the file reader), checking the sizes.
    pub(crate) fn from_parts(window: usize, samples: Vec<[f32; 3]>, held: Vec<u16>, next: Vec<u16>, total: Vec<u32>) -> Result<Self, String> {
        let n = held.len();
        if window == 0 || window > u16::MAX as usize || samples.len() != n * window || next.len() != n || total.len() != n {
            return Err(format!("inconsistent sizes (window {window}, {n} actions)"));
        }
        if let Some(a) = (0..n).find(|&a| held[a] as usize > window || next[a] as usize >= window || (held[a] as u32) > total[a]) {
            return Err(format!(
                "action {a}: held {} / next {} / total {} outside window {window}",
                held[a], next[a], total[a]
            ));
        }
        Ok(Self {
            window,
            stamps: vec![0; samples.len()],
            samples,
            held,
            next,
            total,
            goal_relative: false,
            clock: 1,
            changed_at: 0,
            pooled: None,
            relearn: None,
            after_change: false,
        })
    }
}

#[cfg(test)]
mod tests;
