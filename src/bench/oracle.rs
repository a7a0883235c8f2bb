//! The oracle yardstick: a one-step planner that knows the response model and, before each
//! manipulation, takes the action with the least expected distance to the goal afterwards.
//!
//! Structure used: p_move depends on the tip position alone, the mean shift on (v, z, x, y), and
//! a rotation turns the moiety about its centre, so it leaves the distance unchanged. Expected
//! distance of action a for goal vector g: (1 − p_move)·|g| + p_move·E|g − μ_a − σN|, the
//! expectation by Monte Carlo over the same `samples` noise draws for every action (common random
//! numbers, so that actions are compared on equal terms).

use super::protocol::Protocol;
use super::world::{Square, World};
use crate::learn::space::ActionSpace;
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
}

impl Oracle {
    /// The planner for `model` over `actions` with `samples` Monte-Carlo samples per action.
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
        }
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
    let mut oracle = Oracle::new(world.model, world.actions, SAMPLES);
    let mut mc = stream(seed, Purpose::Oracle);
    (0..p.runs)
        .map(|k| {
            let mut rng = stream(seed, Purpose::Validation(k as u32));
            world.run_square(square, p.cap, &mut rng, |g, _| oracle.choose(g, &mut mc))
        })
        .collect()
}
