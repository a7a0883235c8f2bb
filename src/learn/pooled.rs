//! Lateral mode's pooled statistics for the model agent (docs/agents.md, "Lateral mode"). Whether a
//! drag takes the moiety along is a matter of the tip–moiety interaction, so of the drag's (v, z)
//! pair; where a moiety that follows is let go is a matter of where the drag ends, the action's
//! (x, y) relative to the goal. So each action's prediction borrows from every action with its
//! pair (how often they took the moiety along) and from every release seen (the scatter about the
//! drag's end):
//!
//!   E d'(a) = (1 − f_pair)·|g| + f_pair · mean over releases r of min(|o_a + r|, |g|),
//!
//! f_pair = moved / (k₀ + tried) over the pair's held effects, k₀ = `effects::PRIOR`. An untried
//! action of a tried pair is predicted too, so the agent does not need to try each of 121 drag
//! ends of each pair before it knows the best one. Effects from before the last tip change count
//! `OLD_WEIGHT`, as everywhere in the model agent. A release further than the goal (a moiety
//! dropped part-way) counts as "no closer than before".

use crate::config::space::ActionSpace;

/// Releases kept for the scatter: the newest.
pub const RELEASES: usize = 256;

/// The pooled counts and releases.
#[derive(Debug, Clone)]
pub struct Pooled {
    /// Per action: its (v, z) pair.
    pair_of: Vec<u32>,
    /// Per action: its drag end in `ends`.
    end_of: Vec<u32>,
    /// The distinct drag ends relative to the goal, moiety frame, nm.
    ends: Vec<(f32, f32)>,
    /// Per pair: weighted held effects.
    tried: Vec<f32>,
    /// Per pair: weighted held effects that moved the moiety.
    moved: Vec<f32>,
    /// The newest releases: (landing − drag end, nm; clock when seen).
    releases: Vec<([f32; 2], u32)>,
    /// Next slot of `releases` once it is full.
    next: usize,
}

impl Pooled {
    /// Empty statistics for the actions of `space`.
    pub fn new(space: &ActionSpace) -> Self {
        let per_pair = space.n_pos();
        let ends: Vec<(f32, f32)> = (0..per_pair)
            .map(|k| {
                let a = space.action(k);
                (a.x_nm as f32, a.y_nm as f32)
            })
            .collect();
        Self {
            pair_of: (0..space.len()).map(|a| (a / per_pair) as u32).collect(),
            end_of: (0..space.len()).map(|a| (a % per_pair) as u32).collect(),
            tried: vec![0.0; space.mask.pairs.len()],
            moved: vec![0.0; space.mask.pairs.len()],
            ends,
            releases: Vec::with_capacity(RELEASES),
            next: 0,
        }
    }

    /// Whether these statistics are for `n` actions.
    pub fn fits(&self, n: usize) -> bool {
        self.pair_of.len() == n
    }

    /// Forgets every count and release (before a rebuild).
    pub fn clear(&mut self) {
        self.tried.iter_mut().for_each(|x| *x = 0.0);
        self.moved.iter_mut().for_each(|x| *x = 0.0);
        self.releases.clear();
        self.next = 0;
    }

    /// Counts effect `e` (held form: landing − goal and 1 when it moved) of action a with weight
    /// `w`, seen at `clock`; `release`: also keep it as a release.
    pub fn add(&mut self, a: usize, e: &[f32; 3], w: f32, clock: u32, release: bool) {
        let p = self.pair_of[a] as usize;
        self.tried[p] += w;
        if e[2] != 0.0 {
            self.moved[p] += w;
            if release {
                let o = self.ends[self.end_of[a] as usize];
                self.keep_release([e[0] - o.0, e[1] - o.1], clock);
            }
        }
    }

    /// Takes back an effect counted by [`Pooled::add`] (it left the action's window).
    pub fn remove(&mut self, a: usize, e: &[f32; 3], w: f32) {
        let p = self.pair_of[a] as usize;
        self.tried[p] = (self.tried[p] - w).max(0.0);
        if e[2] != 0.0 {
            self.moved[p] = (self.moved[p] - w).max(0.0);
        }
    }

    fn keep_release(&mut self, r: [f32; 2], clock: u32) {
        if self.releases.len() < RELEASES {
            self.releases.push((r, clock));
        } else {
            self.releases[self.next] = (r, clock);
            self.next = (self.next + 1) % RELEASES;
        }
    }

    /// The allowed actions of tried pairs with the least E d' − bonus/√(pair's tries) for goal
    /// (gx, gy), when below |g|; ties in `ties`. Releases seen before clock `changed_at` weigh
    /// `old_weight`; `prior` is k₀.
    pub fn best(&self, gx: f32, gy: f32, bonus: f32, allow: &dyn Fn(usize) -> bool, ties: &mut Vec<usize>, weights: (u32, f32, f32)) -> Option<f32> {
        let (changed_at, old_weight, prior) = weights;
        let d0 = gx.hypot(gy);
        let near = self.release_terms(d0, changed_at, old_weight);
        let scored = (0..self.pair_of.len())
            .filter(|&a| self.tried[self.pair_of[a] as usize] > 0.0 && allow(a))
            .map(|a| {
                let p = self.pair_of[a] as usize;
                let f = self.moved[p] / (prior + self.tried[p]);
                (
                    a,
                    (1.0 - f) * d0 + f * near[self.end_of[a] as usize] - bonus / self.tried[p].max(1.0).sqrt(),
                )
            });
        super::least::least(scored, d0, ties)
    }

    /// Per drag end: the weighted mean of min(|end + r|, d0) over the releases (d0 when none).
    fn release_terms(&self, d0: f32, changed_at: u32, old_weight: f32) -> Vec<f32> {
        let mut near = vec![d0; self.ends.len()];
        for (k, &(ox, oy)) in self.ends.iter().enumerate() {
            let (mut sum, mut weights) = (0.0f32, 0.0f32);
            for &([rx, ry], seen) in &self.releases {
                let w = if seen >= changed_at { 1.0 } else { old_weight };
                sum += w * (ox + rx).hypot(oy + ry).min(d0);
                weights += w;
            }
            if weights > 0.0 {
                near[k] = sum / weights;
            }
        }
        near
    }

    /// Bytes of memory held.
    pub fn bytes(&self) -> usize {
        self.pair_of.len() * 8 + self.tried.len() * 8 + self.releases.capacity() * 12 + self.ends.len() * 12
    }
}

#[cfg(test)]
mod tests {
    use crate::config::input::{Input, Mode};
    use crate::learn::effects::{Effects, OLD_WEIGHT};

    /// The paper's lateral actions (62 pairs × 121 drag ends) and empty pooled statistics.
    fn lateral() -> (crate::config::space::ActionSpace, Effects) {
        let space = Input::paper().actions_for(Mode::Lateral).clone();
        let fx = Effects::new(space.len(), 4).goal_relative(true).pooled_by(&space);
        (space, fx)
    }

    /// The action of `pair` whose drag ends at (x, y) from the goal.
    fn at(space: &crate::config::space::ActionSpace, pair: usize, x: f64, y: f64) -> usize {
        space.snap(pair, x, y).expect("on the grid")
    }

    #[test]
    fn an_untried_drag_end_of_a_pair_that_follows_is_predicted_and_the_best_end_wins() {
        let (space, mut fx) = lateral();
        let g = (4.0f32, 0.0f32);
        // Pair 3 takes the moiety along, always released 0.25 nm short of the drag end in x;
        // pair 5 never does.
        for (x, y) in [(0.5, 0.0), (-0.5, 0.5), (0.0, -0.75)] {
            let (lx, ly) = (x as f32 + g.0 - 0.25, y as f32 + g.1);
            fx.observe_for(at(&space, 3, x, y), g, lx, ly, 0.0);
            fx.observe_for(at(&space, 5, x, y), g, 0.0, 0.0, 0.0);
        }
        let mut ties = Vec::new();
        let best = fx.best(0.0, 6.0, 0.0, &|_| true, &mut ties).expect("a tried pair helps");
        // Never tried: pair 3 ending 0.25 nm past the goal, where its releases land on the goal.
        assert_eq!(ties, [at(&space, 3, 0.25, 0.0)]);
        // Three of three followed: f = 3 / (1 + 3); the release lands on the goal.
        assert!((best - 0.25 * 6.0).abs() < 1e-4, "{best}");
        assert!(
            fx.best(0.0, 6.0, 0.0, &|a| a / space.n_pos() == 5, &mut ties).is_none(),
            "pair 5 never helps"
        );
    }

    #[test]
    fn counts_that_leave_the_window_leave_the_pool_and_a_tip_change_reweighs_them() {
        let (space, mut fx) = lateral();
        let a = at(&space, 2, 0.0, 0.0);
        let g = (3.0f32, 0.0f32);
        // Four follows, then four stays: the window of 4 holds only the stays.
        for _ in 0..4 {
            fx.observe_for(a, g, 3.0, 0.0, 0.0);
        }
        for _ in 0..4 {
            fx.observe_for(a, g, 0.0, 0.0, 0.0);
        }
        let mut ties = Vec::new();
        assert!(fx.best(3.0, 0.0, 0.0, &|_| true, &mut ties).is_none(), "the follows left the window");
        // Rebuilt from the window at a tip change: the same (nothing follows).
        fx.tip_changed_at(fx.clock());
        assert!(fx.best(3.0, 0.0, 0.0, &|_| true, &mut ties).is_none());
        // Old effects weigh OLD_WEIGHT: one fresh follow against four old stays.
        fx.observe_for(a, g, 3.0, 0.0, 0.0);
        let best = fx.best(3.0, 0.0, 0.0, &|_| true, &mut ties).expect("it follows now");
        let f = 1.0 / (1.0 + 1.0 + 3.0 * OLD_WEIGHT);
        assert!((best - (1.0 - f) * 3.0).abs() < 1e-4, "{best} against {}", (1.0 - f) * 3.0);
    }
}
