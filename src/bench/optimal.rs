//! The optimal yardstick (issue 24 §3): value iteration on the known response model over the
//! state space of the agents — the goal vector in the moiety's frame, which is (d, φ) — with the
//! same action set, solved once per bench and then run as a policy on every seed's streams.
//!
//! The one-step oracle (oracle.rs) is greedy on expected distance, the model agent's own
//! criterion, so it is not a lower bound. This one minimises the expected number of pulses to the
//! goal. With V(g) the expected pulses from goal vector g (0 inside the goal radius) and W = V
//! blurred by the pulse noise σ (E V(g − μ − σN) = W(g − μ): the noise is isotropic), a pulse with
//! move chance p, turn chance r (by δ, independent of the move) and mean shift μ gives
//!
//!   Q(g, a) = [1 + p(1 − r)·W(g − μ) + (1 − p)r·V(R₋δ g) + p·r·W(R₋δ(g − μ))] / [1 − (1 − p)(1 − r)],
//!
//! the self-loop of a pulse that does nothing solved exactly. V is held on a Cartesian raster of
//! the goal vector (bilinear between nodes) so that the noise is one separable blur per sweep;
//! modified policy iteration (a full minimum over the actions, then cheap sweeps with the policy
//! held) converges in tens of full sweeps. Vertical mode only: lateral drags are not modelled here.
//!
//! It is optimal up to the raster (0.1 nm against σ = 0.17 nm) and per leg: each corner's value
//! ignores where in the goal disc the next leg starts. Its runs are simulated like every other
//! yardstick's, so the figure is what the policy really needs, not what the raster predicts.

use super::protocol::Protocol;
use super::world::{Square, World};
use crate::config::input::Mode;
use crate::sim::rng::{Purpose, stream};

/// Raster step of the goal vector, nm.
pub const STEP_NM: f64 = 0.1;
/// The raster reaches this far beyond the square's side on every side, nm.
pub const MARGIN_NM: f64 = 2.5;
/// Converged when a full sweep changes no value by more than this many pulses.
pub const TOLERANCE: f64 = 1e-3;
/// Sweeps with the policy held after each full one.
const HELD_SWEEPS: usize = 20;
/// Most full sweeps.
const MAX_SWEEPS: usize = 100;
/// Actions that change nothing this often are never worth a pulse.
const MIN_CHANGE: f64 = 1e-9;

/// What one pulse does, as the value iteration needs it.
#[derive(Debug, Clone, Copy)]
struct Outcome {
    /// Chance the moiety moves.
    p: f64,
    /// Chance it turns (by δ, independently of moving).
    r: f64,
    /// Mean shift of a move, moiety frame, nm.
    mu: (f64, f64),
    /// Which of [`Fields::turned`] a turn gives (none: it never turns).
    turn: Option<usize>,
    /// 1 / (1 − chance that nothing happens); infinite when nothing ever happens.
    scale: f64,
}

/// The raster of goal vectors: nodes at −half + i·step, i = 0 … n − 1, on both axes.
#[derive(Debug, Clone, Copy)]
struct Raster {
    n: usize,
    half: f64,
    step: f64,
}

/// A shift of the raster by −μ: whole nodes and the bilinear fractions, the same at every node.
#[derive(Debug, Clone, Copy)]
struct Shift {
    di: isize,
    dj: isize,
    tx: f64,
    ty: f64,
}

impl Raster {
    /// The goal vector of node `c`.
    fn node(&self, c: usize) -> (f64, f64) {
        let at = |i: usize| -self.half + i as f64 * self.step;
        (at(c % self.n), at(c / self.n))
    }

    /// `field` at `g`, bilinear between nodes; outside the raster, the nearest edge.
    fn at(&self, field: &[f64], g: (f64, f64)) -> f64 {
        let last = (self.n - 1) as f64;
        let fx = ((g.0 + self.half) / self.step).clamp(0.0, last);
        let fy = ((g.1 + self.half) / self.step).clamp(0.0, last);
        let (i, j) = ((fx as usize).min(self.n - 2), (fy as usize).min(self.n - 2));
        self.mix(field, j * self.n + i, fx - i as f64, fy - j as f64)
    }

    /// The bilinear mix of the four nodes from `k` up and right.
    fn mix(&self, field: &[f64], k: usize, tx: f64, ty: f64) -> f64 {
        let (a, b, c, d) = (field[k], field[k + 1], field[k + self.n], field[k + self.n + 1]);
        (1.0 - ty) * ((1.0 - tx) * a + tx * b) + ty * ((1.0 - tx) * c + tx * d)
    }

    /// The shift that reads every node's g − μ.
    fn shift(&self, mu: (f64, f64)) -> Shift {
        let (fx, fy) = (-mu.0 / self.step, -mu.1 / self.step);
        Shift {
            di: fx.floor() as isize,
            dj: fy.floor() as isize,
            tx: fx - fx.floor(),
            ty: fy - fy.floor(),
        }
    }

    /// `field` at node (i, j)'s g − μ: one bilinear mix inside the raster, [`Raster::at`] at its edge.
    fn shifted(&self, field: &[f64], s: Shift, i: usize, j: usize, mu: (f64, f64)) -> f64 {
        let (ii, jj) = (i as isize + s.di, j as isize + s.dj);
        let inside = |k: isize| k >= 0 && k < self.n as isize - 1;
        if inside(ii) && inside(jj) {
            self.mix(field, jj as usize * self.n + ii as usize, s.tx, s.ty)
        } else {
            let g = self.node(j * self.n + i);
            self.at(field, (g.0 - mu.0, g.1 - mu.1))
        }
    }

    /// `field` blurred by an isotropic Gaussian of `sigma` nm (separable, edges held).
    fn blur(&self, field: &[f64], sigma: f64) -> Vec<f64> {
        let reach = (4.0 * sigma / self.step).ceil() as isize;
        let w: Vec<f64> = (-reach..=reach)
            .map(|k| (-(k as f64 * self.step).powi(2) / (2.0 * sigma * sigma)).exp())
            .collect();
        let total: f64 = w.iter().sum();
        let n = self.n as isize;
        let pass = |src: &[f64], along_x: bool| -> Vec<f64> {
            (0..src.len())
                .map(|c| {
                    let (i, j) = ((c % self.n) as isize, (c / self.n) as isize);
                    let mut s = 0.0;
                    for (k, wk) in (-reach..=reach).zip(&w) {
                        let (ii, jj) = if along_x {
                            ((i + k).clamp(0, n - 1), j)
                        } else {
                            (i, (j + k).clamp(0, n - 1))
                        };
                        s += wk * src[(jj * n + ii) as usize];
                    }
                    s / total
                })
                .collect()
        };
        pass(&pass(field, true), false)
    }

    /// `field` seen from a frame turned by (cos, sin): its value at R·g for every node g.
    fn turned(&self, field: &[f64], cs: (f64, f64)) -> Vec<f64> {
        (0..field.len()).map(|c| self.at(field, rotate(self.node(c), cs))).collect()
    }
}

/// What a sweep reads: V, W (V blurred by the noise), and V and W from each turned frame.
#[derive(Debug, Clone, Default)]
struct Fields {
    v: Vec<f64>,
    w: Vec<f64>,
    /// Per turn δ: (V(R₋δ g), W(R₋δ g)) on the nodes.
    turned: Vec<(Vec<f64>, Vec<f64>)>,
}

/// The solved values and the policy they give.
#[derive(Debug, Clone)]
pub struct Optimal {
    raster: Raster,
    radius: f64,
    sigma: f64,
    outcomes: Vec<Outcome>,
    /// cos and sin of each turn −δ the actions can give.
    turns: Vec<(f64, f64)>,
    /// Nodes inside the goal radius.
    goal: Vec<bool>,
    fields: Fields,
    /// Full sweeps made.
    pub sweeps: usize,
    /// The largest change of the last sweep, pulses.
    pub residual: f64,
}

fn rotate(g: (f64, f64), (c, s): (f64, f64)) -> (f64, f64) {
    (c * g.0 - s * g.1, s * g.0 + c * g.1)
}

impl Optimal {
    /// Solves the world of a square of `side_nm` with goal radius `radius_nm` on `threads` threads;
    /// none in lateral mode.
    pub fn solve(world: &World, side_nm: f64, radius_nm: f64, threads: usize) -> Option<Self> {
        if world.mode != Mode::Vertical {
            return None;
        }
        let half = ((side_nm + MARGIN_NM) / STEP_NM).ceil() * STEP_NM;
        let raster = Raster {
            n: (2.0 * half / STEP_NM).round() as usize + 1,
            half,
            step: STEP_NM,
        };
        let (outcomes, turns) = outcomes(world);
        let nodes = raster.n * raster.n;
        let goal: Vec<bool> = (0..nodes)
            .map(|c| {
                let g = raster.node(c);
                g.0.hypot(g.1) < radius_nm
            })
            .collect();
        let v = (0..nodes).map(|c| if goal[c] { 0.0 } else { guess(raster.node(c)) }).collect();
        let mut o = Self {
            raster,
            radius: radius_nm,
            sigma: world.model.file.sigma_noise_nm,
            outcomes,
            turns,
            goal,
            fields: Fields { v, ..Fields::default() },
            sweeps: 0,
            residual: f64::INFINITY,
        };
        o.iterate(threads.max(1));
        Some(o)
    }

    /// W and the turned fields of the current V.
    fn refresh(&mut self) {
        let f = &mut self.fields;
        f.w = self.raster.blur(&f.v, self.sigma);
        f.turned = self
            .turns
            .iter()
            .map(|&cs| (self.raster.turned(&f.v, cs), self.raster.turned(&f.w, cs)))
            .collect();
    }

    /// Modified policy iteration until a sweep over every action changes less than
    /// [`TOLERANCE`]. Between full sweeps only the actions some node's policy uses are tried (a
    /// few hundred of thousands): a full sweep then checks that no other action has become better.
    fn iterate(&mut self, threads: usize) {
        let all: Vec<usize> = (0..self.outcomes.len()).filter(|&a| self.outcomes[a].scale.is_finite()).collect();
        let mut tried = all.clone();
        let mut policy = vec![0usize; self.goal.len()];
        while self.sweeps < MAX_SWEEPS {
            self.refresh();
            let best = self.sweep(&tried, threads);
            self.residual = best.iter().zip(&self.fields.v).map(|((v, _), old)| (v - old).abs()).fold(0.0, f64::max);
            for (c, &(v, a)) in best.iter().enumerate() {
                self.fields.v[c] = v;
                policy[c] = a;
            }
            self.sweeps += 1;
            let full = tried.len() == all.len();
            if full && self.residual <= TOLERANCE {
                break;
            }
            // A restricted sweep that has settled is checked by a full one.
            tried = if full || self.residual > TOLERANCE {
                used(&policy, self.outcomes.len())
            } else {
                all.clone()
            };
            for _ in 0..HELD_SWEEPS {
                self.refresh();
                let held = self.sweep_held(&policy, threads);
                self.fields.v = held;
            }
        }
        self.refresh();
    }

    /// Every node's least Q over `actions` and its action (the first on ties), the rows split
    /// over `threads`; actions outside, nodes inside, so that each action reads the raster in order.
    fn sweep(&self, actions: &[usize], threads: usize) -> Vec<(f64, usize)> {
        self.by_rows(threads, |j, row: &mut [(f64, usize)]| {
            row.iter_mut().for_each(|x| *x = (f64::INFINITY, 0));
            for &a in actions {
                let s = self.raster.shift(self.outcomes[a].mu);
                for (i, slot) in row.iter_mut().enumerate() {
                    let q = self.q_node(a, s, i, j);
                    if q < slot.0 {
                        *slot = (q, a);
                    }
                }
            }
            for (i, slot) in row.iter_mut().enumerate() {
                if self.goal[j * self.raster.n + i] {
                    *slot = (0.0, 0);
                }
            }
        })
    }

    /// Every node's Q under `policy`.
    fn sweep_held(&self, policy: &[usize], threads: usize) -> Vec<f64> {
        let n = self.raster.n;
        let q = self.by_rows(threads, |j, row: &mut [(f64, usize)]| {
            for (i, slot) in row.iter_mut().enumerate() {
                let (c, a) = (j * n + i, policy[j * n + i]);
                let q = if self.goal[c] {
                    0.0
                } else {
                    self.q_node(a, self.raster.shift(self.outcomes[a].mu), i, j)
                };
                *slot = (q, a);
            }
        });
        q.into_iter().map(|x| x.0).collect()
    }

    /// `fill(row index, row)` for every row of the raster, the rows split over `threads`.
    fn by_rows(&self, threads: usize, fill: impl Fn(usize, &mut [(f64, usize)]) + Sync) -> Vec<(f64, usize)> {
        let n = self.raster.n;
        let mut out = vec![(0.0, 0); n * n];
        let rows_each = n.div_ceil(threads);
        std::thread::scope(|sc| {
            for (k, block) in out.chunks_mut(rows_each * n).enumerate() {
                let fill = &fill;
                sc.spawn(move || {
                    for (r, row) in block.chunks_mut(n).enumerate() {
                        fill(k * rows_each + r, row);
                    }
                });
            }
        });
        out
    }

    /// Q of action `a` at node (i, j), shift `s` being the action's −μ (module doc).
    fn q_node(&self, a: usize, s: Shift, i: usize, j: usize) -> f64 {
        let o = &self.outcomes[a];
        let (f, r) = (&self.fields, &self.raster);
        let mut rest = o.p * (1.0 - o.r) * r.shifted(&f.w, s, i, j, o.mu);
        if let Some(t) = o.turn {
            let (tv, tw) = &f.turned[t];
            rest += (1.0 - o.p) * o.r * tv[j * r.n + i] + o.p * o.r * r.shifted(tw, s, i, j, o.mu);
        }
        (1.0 + rest) * o.scale
    }

    /// Q of action `a` at any goal vector `g`: the same terms as [`Optimal::q_node`], bilinear.
    fn q(&self, g: (f64, f64), a: usize) -> f64 {
        let o = &self.outcomes[a];
        let (f, r) = (&self.fields, &self.raster);
        let moved = (g.0 - o.mu.0, g.1 - o.mu.1);
        let mut rest = o.p * (1.0 - o.r) * r.at(&f.w, moved);
        if let Some(t) = o.turn {
            let (tv, tw) = &f.turned[t];
            rest += (1.0 - o.p) * o.r * r.at(tv, g) + o.p * o.r * r.at(tw, moved);
        }
        (1.0 + rest) * o.scale
    }

    /// The least Q at `g` over every action and its action (the first on ties).
    fn best(&self, g: (f64, f64)) -> (f64, usize) {
        let mut best = (f64::INFINITY, 0);
        for a in 0..self.outcomes.len() {
            let q = self.q(g, a);
            if q < best.0 {
                best = (q, a);
            }
        }
        best
    }

    /// The action of least expected pulses for goal vector `g` (moiety frame).
    pub fn choose(&self, g: (f64, f64)) -> usize {
        self.best(g).1
    }

    /// The expected pulses to the goal from `g`, as the raster holds them.
    pub fn value(&self, g: (f64, f64)) -> f64 {
        if g.0.hypot(g.1) < self.radius { 0.0 } else { self.best(g).0 }
    }

    /// What the values expect for the square: the four legs from each corner to the next, the
    /// moiety unturned at each corner.
    pub fn expected_square(&self, side_nm: f64) -> f64 {
        [(side_nm, 0.0), (0.0, side_nm), (-side_nm, 0.0), (0.0, -side_nm)]
            .iter()
            .map(|&g| self.value(g))
            .sum()
    }

    /// The policy's validation runs on the streams of `seed`, like a learned point's.
    pub fn validate(&self, world: &World, square: &Square, p: &Protocol, seed: u64) -> Vec<usize> {
        (0..p.runs)
            .map(|k| {
                let mut rng = stream(seed, Purpose::Validation(k as u32));
                world.run_square(square, p.cap, &mut rng, |g, _| self.choose(g))
            })
            .collect()
    }
}

/// The actions `policy` uses, in order.
fn used(policy: &[usize], actions: usize) -> Vec<usize> {
    let mut seen = vec![false; actions];
    for &a in policy {
        seen[a] = true;
    }
    (0..actions).filter(|&a| seen[a]).collect()
}

/// A first guess: one pulse per nm.
fn guess(g: (f64, f64)) -> f64 {
    g.0.hypot(g.1).max(1.0)
}

/// What each action of the world does, and the turns (cos, sin of −δ) they can give.
fn outcomes(world: &World) -> (Vec<Outcome>, Vec<(f64, f64)>) {
    let m = world.model;
    let mut turns: Vec<f64> = Vec::new();
    let outcomes = (0..world.actions.len())
        .map(|a| {
            let act = world.actions.action(a);
            let (p, r) = (m.p_move(act.x_nm, act.y_nm), m.p_rot(act.y_nm, act.z_nm));
            let delta = act.y_nm.signum() * m.file.rot_step_deg;
            let turn = (r > 0.0).then(|| {
                turns.iter().position(|&d| d == delta).unwrap_or_else(|| {
                    turns.push(delta);
                    turns.len() - 1
                })
            });
            let change = 1.0 - (1.0 - p) * (1.0 - r);
            Outcome {
                p,
                r,
                mu: m.mean_shift(act.v_mv, act.z_nm, act.x_nm, act.y_nm),
                turn,
                scale: if change > MIN_CHANGE { 1.0 / change } else { f64::INFINITY },
            }
        })
        .collect();
    let cs = turns.iter().map(|d| ((-d.to_radians()).cos(), (-d.to_radians()).sin())).collect();
    (outcomes, cs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_blur_keeps_a_constant_and_spreads_a_spike() {
        let r = Raster { n: 21, half: 1.0, step: 0.1 };
        let out = r.blur(&vec![3.0; 441], 0.17);
        assert!(out.iter().all(|v| (v - 3.0).abs() < 1e-12));
        let mut spike = vec![0.0; 441];
        spike[220] = 1.0;
        let out = r.blur(&spike, 0.17);
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-9, "mass kept");
        assert!(out[220] < 0.2 && out[221] > 0.0 && out[221] < out[220]);
    }

    #[test]
    fn bilinear_is_exact_on_a_plane_and_held_outside() {
        let r = Raster { n: 21, half: 1.0, step: 0.1 };
        let plane: Vec<f64> = (0..441)
            .map(|c| {
                let (x, y) = r.node(c);
                2.0 * x - y
            })
            .collect();
        assert!((r.at(&plane, (0.33, -0.47)) - (0.66 + 0.47)).abs() < 1e-12);
        assert!((r.at(&plane, (5.0, 0.0)) - 2.0).abs() < 1e-12, "the edge at x = 1");
    }
}
