//! After a tip change, vertical mode (issue 24, docs/agents.md "Tip changes"): keep what an
//! action's moves did, relearn *whether* it moves — pooled over its tip position and that
//! position's neighbours. A new tip changes where a pulse must sit to move the moiety far more
//! than how far a pulse that moves it goes, so the agent keeps every held displacement of an
//! action at full weight and estimates its move rate afresh, in three shrunk levels:
//!
//!   p̂_a    = (m_a + K·p_pos) / (n_a + K)                      the action, since the change
//!   p_pos  = (m_pos + N·p_near) / (n_pos + N)                  its tip position
//!   p_near = (Σ_q w_q·m_q + p_old,a) / (Σ_q w_q·n_q + 1)       the neighbours q ≠ pos
//!
//! m / n shifted / tried since the change ("shifted": moved beyond the detection noise; a rotation
//! alone is not counted, it brings the moiety no closer and its rate need not change with the
//! tip), K = [`SHRINK`], N = [`NEAR`], w_q = exp(−r²/2h²) over
//! the positions q within 3h of it (h = [`KERNEL_NM`]: the rate to move a moiety varies smoothly
//! with where the tip sits, on the scale of the moiety), p_old,a the action's held rate from
//! before (the hint). Before any change nothing here is used: the first phase is unchanged.

use crate::config::grid::Grid;
use crate::config::space::ActionSpace;
use std::sync::Arc;

/// Pseudo-tries of the tip position's rate in an action's rate.
pub const SHRINK: f32 = 6.0;
/// Width of the Gaussian over which tip positions share their move counts, nm.
pub const KERNEL_NM: f64 = 0.25;
/// Pseudo-tries of the neighbours' rate in a tip position's rate.
pub const NEAR: f32 = 3.0;

/// Counts since the last tip change per tip position.
#[derive(Debug, Clone)]
pub struct Relearn {
    /// Per action: its tip position.
    pos_of: Vec<u32>,
    /// Per position: effects since the change.
    tried: Vec<f32>,
    /// Per position: of them, moves.
    moved: Vec<f32>,
    /// Per position: its neighbours within 3 [`KERNEL_NM`] and their weights (itself 1); the
    /// same for every copy of these counts, so shared.
    near: Arc<Vec<Vec<(u32, f32)>>>,
    /// Per position: tries since the change at the neighbours, weighted.
    near_tried: Vec<f32>,
    /// Per position: moves since the change at the neighbours, weighted.
    near_moved: Vec<f32>,
}

impl Relearn {
    /// Empty counts for the actions of `space`.
    pub fn new(space: &ActionSpace) -> Self {
        let n = space.n_pos();
        Self {
            pos_of: (0..space.len()).map(|a| (a % n) as u32).collect(),
            tried: vec![0.0; n],
            moved: vec![0.0; n],
            near: Arc::new(neighbours(space)),
            near_tried: vec![0.0; n],
            near_moved: vec![0.0; n],
        }
    }

    /// Whether these counts are for `n` actions.
    pub fn fits(&self, n: usize) -> bool {
        self.pos_of.len() == n
    }

    /// Forgets every count (at a tip change, before the fresh effects are counted again).
    pub fn clear(&mut self) {
        for v in [&mut self.tried, &mut self.moved, &mut self.near_tried, &mut self.near_moved] {
            v.iter_mut().for_each(|x| *x = 0.0);
        }
    }

    /// Counts (`sign` = 1) or takes back (−1) an effect of action a since the change.
    pub fn count(&mut self, a: usize, moved: bool, sign: f32) {
        let p = self.pos_of[a] as usize;
        let dt = (self.tried[p] + sign).max(0.0) - self.tried[p];
        self.tried[p] += dt;
        let dm = if moved { (self.moved[p] + sign).max(0.0) - self.moved[p] } else { 0.0 };
        self.moved[p] += dm;
        for &(q, w) in &self.near[p] {
            self.near_tried[q as usize] += w * dt;
            self.near_moved[q as usize] += w * dm;
        }
    }

    /// Action a's tip position (an index below [`Relearn::positions`]).
    pub fn position(&self, a: usize) -> usize {
        self.pos_of[a] as usize
    }

    /// Number of tip positions.
    pub fn positions(&self) -> usize {
        self.tried.len()
    }

    /// Weighted tries since the change around action a's tip position.
    pub fn tried_at(&self, a: usize) -> f32 {
        self.near_tried[self.pos_of[a] as usize]
    }

    /// p̂ of action a from its own counts since the change and its rate before (module doc).
    pub fn rate(&self, a: usize, own: (f32, f32), old_rate: f32) -> f32 {
        let p = self.pos_of[a] as usize;
        // The neighbours' rate (without the position's own counts) as the prior of the position's.
        let (nm, nt) = (
            (self.near_moved[p] - self.moved[p]).max(0.0),
            (self.near_tried[p] - self.tried[p]).max(0.0),
        );
        let around = (nm + old_rate) / (nt + 1.0);
        let pos = (self.moved[p] + NEAR * around) / (self.tried[p] + NEAR);
        (own.0 + SHRINK * pos) / (own.1 + SHRINK)
    }
}

/// Each tip position's neighbours within 3 [`KERNEL_NM`] with their Gaussian weights, found in
/// the window of grid indices that reach covers (not over every pair of positions).
fn neighbours(space: &ActionSpace) -> Vec<Vec<(u32, f32)>> {
    let (gx, gy) = (&space.x, &space.y);
    let reach = |g: &Grid| {
        if g.len > 1 && g.step > 0.0 {
            (3.0 * KERNEL_NM / g.step).floor() as usize
        } else {
            0
        }
    };
    let (rx, ry) = (reach(gx), reach(gy));
    let window = |i: usize, r: usize, len: usize| i.saturating_sub(r)..(i + r + 1).min(len);
    (0..space.n_pos())
        .map(|p| {
            let (xi, yi) = (p % gx.len, p / gx.len);
            let mut out = Vec::new();
            for qy in window(yi, ry, gy.len) {
                for qx in window(xi, rx, gx.len) {
                    let r2 = ((gx.value(xi) - gx.value(qx)).powi(2) + (gy.value(yi) - gy.value(qy)).powi(2)) / (KERNEL_NM * KERNEL_NM);
                    if r2 <= 9.0 {
                        out.push(((qy * gx.len + qx) as u32, (-0.5 * r2).exp() as f32));
                    }
                }
            }
            out
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use crate::config::input::{Input, Mode};
    use crate::learn::effects::Effects;

    #[test]
    fn after_a_change_a_tip_position_that_stopped_moving_drags_down_every_action_there_and_near() {
        let space = Input::paper().actions_for(Mode::Vertical).clone();
        let mut fx = Effects::new(space.len(), 8).by_position(&space);
        let n = space.n_pos();
        // Actions 0 and n + 0 share tip position 0 (a corner of the box); they, action 1 (the
        // next position, 0.25 nm away) and action n − 1 (the far corner) moved the moiety 1 nm
        // along x, 6 times each.
        for _ in 0..6 {
            for a in [0, n, 1, n - 1] {
                fx.observe(a, 1.0, 0.0, 0.0);
            }
        }
        let before = fx.predict(n, 3.0, 0.0);
        let near_before = fx.predict(1, 3.0, 0.0);
        fx.tip_changed_at(fx.clock());
        // Since the change, action 0 at position 0 never moves it.
        for _ in 0..6 {
            fx.observe(0, 0.0, 0.0, 0.0);
        }
        let after = fx.predict(n, 3.0, 0.0);
        // Close to "nothing happens" (3 nm): p̂ = (6·0 + 3·0.93)/(6 + 3) ≈ 0.3, then shrunk.
        assert!(after > 2.6 && before < 2.2, "action {n} untried since the change: {before} → {after}");
        // The neighbouring position, untried since the change, is pulled down with it
        // (w = e^−½ per try there) …
        let near_after = fx.predict(1, 3.0, 0.0);
        assert!(near_after > near_before + 0.3, "the neighbour: {near_before} → {near_after}");
        // … and a far one keeps its old rate.
        assert!(fx.predict(n - 1, 3.0, 0.0) < 2.25, "{}", fx.predict(n - 1, 3.0, 0.0));
    }

    #[test]
    fn the_neighbours_are_every_position_within_reach_and_only_those() {
        let space = Input::paper().actions_for(Mode::Vertical).clone();
        let near = super::neighbours(&space);
        let xy = |p: usize| (space.x.value(p % space.x.len), space.y.value(p / space.x.len));
        let n = space.n_pos();
        for (p, near_p) in near.iter().enumerate() {
            let mut want: Vec<u32> = (0..n)
                .filter(|&q| {
                    let ((a, b), (c, d)) = (xy(p), xy(q));
                    (a - c).hypot(b - d) <= 3.0 * super::KERNEL_NM + 1e-9
                })
                .map(|q| q as u32)
                .collect();
            let mut got: Vec<u32> = near_p.iter().map(|&(q, _)| q).collect();
            want.sort();
            got.sort();
            assert_eq!(got, want, "position {p}");
            assert!(near_p.iter().any(|&(q, w)| q as usize == p && w == 1.0), "itself at weight 1");
        }
        // The paper's 0.25 nm grid: a corner has 11 neighbours within 0.75 nm (itself included), an
        // inner position 29.
        assert_eq!((near[0].len(), near[60].len()), (11, 29));
    }

    #[test]
    fn before_any_change_predictions_are_the_plain_ones() {
        let space = Input::paper().actions_for(Mode::Vertical).clone();
        let mut a = Effects::new(space.len(), 8).by_position(&space);
        let mut b = Effects::new(space.len(), 8);
        for (k, d) in [(0, 1.0), (0, 0.0), (5, 0.7)] {
            a.observe(k, d, 0.0, 0.0);
            b.observe(k, d, 0.0, 0.0);
        }
        for k in [0, 5, 9] {
            assert_eq!(a.predict(k, 2.0, 1.0), b.predict(k, 2.0, 1.0));
        }
    }
}
