//! Where a manipulation will leave the moiety, predicted from what the session's past
//! manipulations with similar parameters did: the `local` imaging strategy scans a small frame
//! there (docs/simulator.md, "Instrument time"). Every agent keeps one, the paper's too: it needs
//! no effect statistics of the agent's own.
//!
//! Each manipulation is kept as its action and where it left the moiety, in the moiety's frame.
//! In lateral mode a landing nearer the drag's end than where it started is kept relative to that
//! end: a drag ends at the goal plus the action's (x, y), so the same action aimed at another goal
//! lands elsewhere. A prediction weighs the kept effects by how near their action is to the new
//! one on the action grid (a Gaussian of one grid step on each axis), then picks the frame centre
//! that holds the most weight inside the frame's acceptance square. The effects of one action
//! often form two clusters (it moved; it did not), and their mean would catch neither.

use crate::config::space::{Action, ActionSpace};
use std::collections::VecDeque;

/// The share of the local frame's acceptance square a prediction aims at: the rest is left for
/// the scatter the neighbours did not show.
pub const CAPTURE_SHARE: f64 = 0.8;

/// Effects kept: the most recent ones (a tip that changes is followed within a few thousand).
pub const KEPT: usize = 4096;

/// Actions farther than this from the new one, in grid steps, do not count.
const REACH_STEPS: f32 = 3.0;

/// Neighbours a prediction weighs at most (the heaviest).
const WEIGHED: usize = 256;

/// Heaviest neighbours whose coordinates place the frame's edges (bounds the cubic search).
const CANDIDATES: usize = 32;

/// One past manipulation.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Kept {
    /// The action in grid steps (v, z, x, y).
    at: [f32; 4],
    /// Where it left the moiety (moiety frame, nm): relative to the moiety, or to the drag's end.
    offset: (f32, f32),
    /// `offset` is relative to the drag's end point.
    from_end: bool,
}

/// The session's record of where its manipulations left the moiety.
#[derive(Debug, Clone, PartialEq)]
pub struct Landings {
    /// Grid steps of v (mV), z, x, y (nm).
    steps: [f32; 4],
    lateral: bool,
    kept: VecDeque<Kept>,
}

impl Landings {
    /// An empty record for an action space; `lateral` for drags (the end point matters).
    pub fn new(actions: &ActionSpace, lateral: bool) -> Self {
        let step = |s: f64| if s > 0.0 { s as f32 } else { 1.0 };
        Self {
            steps: [step(actions.v.step), step(actions.z.step), step(actions.x.step), step(actions.y.step)],
            lateral,
            kept: VecDeque::new(),
        }
    }

    /// Effects kept.
    pub fn len(&self) -> usize {
        self.kept.len()
    }

    /// True before the first manipulation.
    pub fn is_empty(&self) -> bool {
        self.kept.is_empty()
    }

    fn grid(&self, a: &Action) -> [f32; 4] {
        let v = [a.v_mv as f32, a.z_nm as f32, a.x_nm as f32, a.y_nm as f32];
        std::array::from_fn(|k| v[k] / self.steps[k])
    }

    /// The drag's end point relative to the moiety (moiety frame): goal + (x, y); none when vertical.
    fn end(&self, a: &Action, goal_vec_nm: (f64, f64)) -> Option<(f32, f32)> {
        self.lateral.then_some(((goal_vec_nm.0 + a.x_nm) as f32, (goal_vec_nm.1 + a.y_nm) as f32))
    }

    /// Keeps what action `a`, aimed at `goal_vec_nm`, did: the moiety moved by `disp_nm` (its
    /// frame before). Non-finite values are not kept.
    pub fn record(&mut self, a: &Action, goal_vec_nm: (f64, f64), disp_nm: (f64, f64)) {
        let d = (disp_nm.0 as f32, disp_nm.1 as f32);
        if !(d.0.is_finite() && d.1.is_finite()) {
            return;
        }
        let (offset, from_end) = match self.end(a, goal_vec_nm) {
            Some(e) if (d.0 - e.0).hypot(d.1 - e.1) < d.0.hypot(d.1) => ((d.0 - e.0, d.1 - e.1), true),
            _ => (d, false),
        };
        if self.kept.len() == KEPT {
            self.kept.pop_front();
        }
        self.kept.push_back(Kept {
            at: self.grid(a),
            offset,
            from_end,
        });
    }

    /// Where action `a` aimed at `goal_vec_nm` is expected to leave the moiety, relative to it in
    /// the lab frame (nm; the moiety frame turned by `theta_deg`): the centre of the lab square of
    /// half-side `half_nm` that holds the most weight of the past effects of similar actions;
    /// (0, 0) when none is near.
    pub fn predict(&self, a: &Action, goal_vec_nm: (f64, f64), theta_deg: f64, half_nm: f64) -> (f64, f64) {
        let (sin, cos) = (theta_deg.to_radians().sin() as f32, theta_deg.to_radians().cos() as f32);
        let mut points = self.neighbours(a, goal_vec_nm);
        for ((x, y), _) in &mut points {
            (*x, *y) = (cos * *x - sin * *y, sin * *x + cos * *y);
        }
        let c = best_centre(&points, half_nm as f32);
        (f64::from(c.0), f64::from(c.1))
    }

    /// The weighted points the near actions predict, heaviest first (the candidates' share).
    fn neighbours(&self, a: &Action, goal_vec_nm: (f64, f64)) -> Vec<((f32, f32), f32)> {
        let at = self.grid(a);
        let end = self.end(a, goal_vec_nm).unwrap_or((0.0, 0.0));
        let mut points = Vec::new();
        for k in &self.kept {
            let d2: f32 = (0..4).map(|i| (k.at[i] - at[i]).powi(2)).sum();
            if d2 > REACH_STEPS * REACH_STEPS {
                continue;
            }
            let p = if k.from_end {
                (end.0 + k.offset.0, end.1 + k.offset.1)
            } else {
                k.offset
            };
            points.push((p, (-d2 / 2.0).exp()));
        }
        points.sort_by(|x, y| y.1.total_cmp(&x.1));
        points.truncate(WEIGHED);
        points
    }
}

/// The centre of the square of half-side `h` holding the most weight, then moved to the middle
/// of the points it holds (they all stay inside). A best square can always be slid until its left
/// and lower edges touch points, so those placements, over the heaviest points, are tried.
fn best_centre(points: &[((f32, f32), f32)], h: f32) -> (f32, f32) {
    let Some(&(first, _)) = points.first() else { return (0.0, 0.0) };
    // A point on an edge placed by its own coordinate must count despite rounding.
    let hh = h + 1e-4;
    let inside = |c: (f32, f32), p: (f32, f32)| (p.0 - c.0).abs() <= hh && (p.1 - c.1).abs() <= hh;
    let held = |c: (f32, f32)| points.iter().filter(|(p, _)| inside(c, *p)).map(|(_, w)| w).sum::<f32>();
    let edges = &points[..points.len().min(CANDIDATES)];
    let mut best = (first, held(first));
    for &((left, _), _) in edges {
        for &((_, bottom), _) in edges {
            let c = (left + h, bottom + h);
            let w = held(c);
            if w > best.1 {
                best = (c, w);
            }
        }
    }
    let mut lo = (f32::INFINITY, f32::INFINITY);
    let mut hi = (f32::NEG_INFINITY, f32::NEG_INFINITY);
    for (p, _) in points.iter().filter(|(p, _)| inside(best.0, *p)) {
        lo = (lo.0.min(p.0), lo.1.min(p.1));
        hi = (hi.0.max(p.0), hi.1.max(p.1));
    }
    ((lo.0 + hi.0) / 2.0, (lo.1 + hi.1) / 2.0)
}

#[cfg(test)]
mod tests;
