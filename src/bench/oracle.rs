//! The oracle yardstick: a one-step planner that knows the response model and, before each
//! manipulation, takes the action with the least expected distance to the goal afterwards.
//!
//! Structure used: p_move depends on the tip position alone, the mean shift on (v, z, x, y), and
//! a rotation turns the moiety about its centre, so it leaves the distance unchanged. Expected
//! distance of action a for goal vector g: (1 − p_move)·|g| + p_move·E|g − μ_a − σN|, the
//! expectation by Monte Carlo over the same `samples` noise draws for every action (common random
//! numbers, so that actions are compared on equal terms).
//!
//! Lateral mode: a drag with action a = (v, z, o) either picks the moiety up (put back, p_pick),
//! leaves it (1 − p_follow), or takes it along: released at the end E = g + o with scatter σ_r,
//! or dropped part-way at u·E (probability q, u uniform). With q_f = (1 − p_pick)·p_follow:
//! E d'(a) = (1 − q_f)·|g| + q_f·[(1 − q)·E|o + σ_r N| + q·E|(1 − u)·g − u·o|].

use super::protocol::Protocol;
use super::world::{Square, World};
use crate::config::input::Mode;
use crate::config::space::ActionSpace;
use crate::sim::ResponseModel;
use crate::sim::rng::{Purpose, stream};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Monte-Carlo samples per action and manipulation.
pub const SAMPLES: usize = 128;

/// The planner: per action its p_move and mean shift, precomputed once.
#[derive(Debug, Clone)]
pub struct Oracle {
    /// p_move per action.
    p: Vec<f64>,
    /// Mean shift (x, y) per action, moiety frame, nm.
    mu: Vec<(f64, f64)>,
    sigma: f64,
    samples: usize,
    /// Scratch: noise draws σN of the current manipulation.
    noise: Vec<(f64, f64)>,
    /// Lateral mode: per action the chance it takes the moiety along and its end offset o.
    lateral: Option<Lateral>,
}

/// What the lateral planner knows of each drag.
#[derive(Debug, Clone)]
struct Lateral {
    /// q_f per action: not picked up, and followed.
    follow: Vec<f64>,
    /// The drag end relative to the goal, moiety frame, nm.
    offset: Vec<(f64, f64)>,
    /// Chance a following moiety is dropped part-way.
    drop: f64,
    /// Scratch: the part-way fractions u of the current manipulation.
    u: Vec<f64>,
}

impl Oracle {
    /// The planner of the world's mode with `samples` Monte-Carlo samples per action.
    pub fn for_world(world: &World, samples: usize) -> Self {
        let mut o = Self::new(world.model, world.actions, samples);
        if world.mode == Mode::Lateral {
            let m = world.model;
            let acts = (0..world.actions.len()).map(|a| world.actions.action(a));
            let (follow, offset) = acts
                .map(|a| ((1.0 - m.p_pickup(a.z_nm)) * m.p_follow(a.v_mv, a.z_nm), (a.x_nm, a.y_nm)))
                .unzip();
            o.sigma = m.file.lateral.release_sigma_nm;
            o.lateral = Some(Lateral {
                follow,
                offset,
                drop: m.file.lateral.drop_probability,
                u: Vec::with_capacity(samples),
            });
        }
        o
    }

    /// The vertical planner for `model` over `actions` with `samples` Monte-Carlo samples per action.
    pub fn new(model: &ResponseModel, actions: &ActionSpace, samples: usize) -> Self {
        let (mut p, mut mu) = (Vec::new(), Vec::new());
        for a in 0..actions.len() {
            let act = actions.action(a);
            p.push(model.p_move(act.x_nm, act.y_nm));
            mu.push(model.mean_shift(act.v_mv, act.z_nm, act.x_nm, act.y_nm));
        }
        Self {
            p,
            mu,
            sigma: model.file.sigma_noise_nm,
            samples,
            noise: Vec::with_capacity(samples),
            lateral: None,
        }
    }

    /// Lateral: E d' of drag a for goal vector g at distance d (module doc).
    fn expected_drag(&self, l: &Lateral, a: usize, g: (f64, f64), d: f64) -> f64 {
        let (ox, oy) = l.offset[a];
        let n = self.samples as f64;
        let released: f64 = self.noise.iter().map(|&(nx, ny)| (ox + nx).hypot(oy + ny)).sum::<f64>() / n;
        let dropped: f64 =
            l.u.iter()
                .map(|&u| ((1.0 - u) * g.0 - u * ox).hypot((1.0 - u) * g.1 - u * oy))
                .sum::<f64>()
                / n;
        let qf = l.follow[a];
        (1.0 - qf) * d + qf * ((1.0 - l.drop) * released + l.drop * dropped)
    }

    /// Expected distance to the goal after action a, for goal vector g (moiety frame).
    fn expected(&self, a: usize, g: (f64, f64), d: f64) -> f64 {
        let (cx, cy) = (g.0 - self.mu[a].0, g.1 - self.mu[a].1);
        let moved: f64 = self.noise.iter().map(|&(nx, ny)| (cx - nx).hypot(cy - ny)).sum::<f64>() / self.samples as f64;
        (1.0 - self.p[a]) * d + self.p[a] * moved
    }

    /// The action with the least expected distance (the first on ties), drawing fresh noise.
    pub fn choose(&mut self, g: (f64, f64), rng: &mut impl Rng) -> usize {
        self.noise.clear();
        for _ in 0..self.samples {
            let (nx, ny): (f64, f64) = (StandardNormal.sample(rng), StandardNormal.sample(rng));
            self.noise.push((self.sigma * nx, self.sigma * ny));
        }
        let d = g.0.hypot(g.1);
        let mut best = (f64::INFINITY, 0);
        let lateral = self.lateral.take();
        if let Some(mut l) = lateral {
            l.u.clear();
            l.u.extend((0..self.samples).map(|_| rng.random::<f64>()));
            for a in 0..l.follow.len() {
                let e = self.expected_drag(&l, a, g, d);
                if e < best.0 {
                    best = (e, a);
                }
            }
            self.lateral = Some(l);
            return best.1;
        }
        for a in 0..self.p.len() {
            let e = self.expected(a, g, d);
            if e < best.0 {
                best = (e, a);
            }
        }
        best.1
    }
}

/// The oracle's validation runs: the same runs, streams and cap as a learned point of `seed`;
/// the Monte-Carlo draws come from the seed's Oracle stream so the simulator draws stay the same.
pub fn validate(world: &World, square: &Square, p: &Protocol, seed: u64) -> Vec<usize> {
    let mut oracle = Oracle::for_world(world, SAMPLES);
    let mut mc = stream(seed, Purpose::Oracle);
    (0..p.runs)
        .map(|k| {
            let mut rng = stream(seed, Purpose::Validation(k as u32));
            world.run_square(square, p.cap, &mut rng, |g, _| oracle.choose(g, &mut mc))
        })
        .collect()
}
