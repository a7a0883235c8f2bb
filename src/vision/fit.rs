//! Least-squares fit of the two-lobe moiety model (Levenberg–Marquardt, analytic Jacobian).
//!
//! Model: `b + a1·G(p − c − d·u) + a2·G(p − c + d·u)`, G an elliptic Gaussian (σ along, σ across)
//! aligned with `u = (cos θ, sin θ)`. The molecule centre is the midpoint `c` between the lobes,
//! so the asymmetric brightness does not bias the position.

pub use super::lm::Samples;

/// Fitted two-lobe parameters (frame nm, radians).
#[derive(Debug, Clone, Copy)]
pub struct Lobes {
    /// Midpoint between the lobes, frame nm.
    pub centre: (f64, f64),
    /// Direction from the centre to the brighter lobe, radians CCW from frame x.
    pub theta: f64,
    /// Half the lobe separation, nm.
    pub half_sep: f64,
    /// Brighter and dimmer lobe amplitudes.
    pub amps: (f64, f64),
    /// Fraction of the samples' variance the model explains.
    pub r2: f64,
    /// The fitted parameters as the model holds them (centre x, y, θ, half separation, σ
    /// along, σ across, the two amplitudes, background): the start of a joint fit.
    pub params: [f64; NP],
}

/// Parameters of the two-lobe model.
pub const NP: usize = 9;

/// The two-lobe model with its parameters, the axis's sine and cosine taken once.
pub struct TwoLobes {
    q: [f64; NP],
    sin: f64,
    cos: f64,
}

/// The model for parameters `q`.
pub fn model(q: &[f64; NP]) -> TwoLobes {
    let (sin, cos) = q[2].sin_cos();
    TwoLobes { q: *q, sin, cos }
}

impl TwoLobes {
    /// The point in the molecule's frame: (along the axis, across it) from the centre.
    fn uv(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.q[0], y - self.q[1]);
        (self.cos * dx + self.sin * dy, -self.sin * dx + self.cos * dy)
    }

    /// The elliptic Gaussian at `uu` along and `v` across.
    fn g(&self, uu: f64, v: f64) -> f64 {
        let (sl, sw) = (self.q[4], self.q[5]);
        (-0.5 * ((uu / sl).powi(2) + (v / sw).powi(2))).exp()
    }
}

impl super::lm::Model<NP> for TwoLobes {
    fn value(&self, x: f64, y: f64) -> f64 {
        let [.., d, _, _, a1, a2, b] = self.q;
        let (u, v) = self.uv(x, y);
        b + a1 * self.g(u - d, v) + a2 * self.g(u + d, v)
    }

    fn with_gradient(&self, x: f64, y: f64) -> (f64, [f64; NP]) {
        let [.., d, sl, sw, a1, a2, b] = self.q;
        let (s, c) = (self.sin, self.cos);
        let (u, v) = self.uv(x, y);
        let (g1, g2) = (self.g(u - d, v), self.g(u + d, v));
        let mut j = [0.0; NP];
        // Each lobe's term a·G(uu, v): its derivatives along (uu) and across (v), then the
        // chain rule through uu = u ∓ d, u = c·dx + s·dy, v = −s·dx + c·dy.
        for (a, g, uu, sign) in [(a1, g1, u - d, -1.0), (a2, g2, u + d, 1.0)] {
            let t = a * g;
            let (du, dv) = (-t * uu / (sl * sl), -t * v / (sw * sw));
            j[0] += -c * du + s * dv;
            j[1] += -s * du - c * dv;
            j[2] += v * du - u * dv;
            j[3] += sign * du;
            j[4] += t * uu * uu / (sl * sl * sl);
            j[5] += t * v * v / (sw * sw * sw);
        }
        (j[6], j[7], j[8]) = (g1, g2, 1.0);
        (b + a1 * g1 + a2 * g2, j)
    }
}

/// Fits from an initial guess (centre, axis angle, half separation, σ along, σ across, amplitude).
pub fn fit_lobes(data: &Samples, centre: (f64, f64), theta: f64, sep: f64, sl: f64, sw: f64, amp: f64) -> Option<Lobes> {
    let q = [centre.0, centre.1, theta, sep, sl, sw, amp, amp, 0.0];
    let (q, rss) = super::lm::minimise(q, data, model, 60);
    lobes(q, super::lm::r_squared(data, rss))
}

/// Normalises the fit: positive separation, the brighter lobe along +θ.
pub fn lobes(q: [f64; NP], r2: f64) -> Option<Lobes> {
    let [cx, cy, mut th, mut d, _, _, mut a1, mut a2, _] = q;
    if !q.iter().all(|v| v.is_finite()) {
        return None;
    }
    if d < 0.0 {
        d = -d;
        std::mem::swap(&mut a1, &mut a2);
    }
    if a2 > a1 {
        th += std::f64::consts::PI;
        std::mem::swap(&mut a1, &mut a2);
    }
    Some(Lobes {
        centre: (cx, cy),
        theta: th,
        half_sep: d,
        amps: (a1, a2),
        r2,
        params: q,
    })
}

#[cfg(test)]
mod tests {
    use super::super::lm::{Model, assert_gradient};
    use super::*;

    /// The analytic gradient is the model's: central differences agree at points all around
    /// molecules of several shapes and angles.
    #[test]
    fn gradient_matches_central_differences() {
        for (i, th) in [0.0, 0.7, -2.4, 3.1].into_iter().enumerate() {
            let q = [1.0, 1.2, th, 0.3 + 0.1 * i as f64, 0.25, 0.18, 1.0, 0.6 + 0.1 * i as f64, 0.05];
            assert_gradient(&q, model, (0..49).map(|k| (0.4 + 0.2 * (k % 7) as f64, 0.6 + 0.2 * (k / 7) as f64)));
        }
    }

    /// A noiseless two-lobe molecule is recovered from a guess off in every parameter.
    #[test]
    fn recovers_a_noiseless_molecule() {
        let truth = [1.0, 1.0, 0.6, 0.35, 0.22, 0.16, 1.0, 0.7, 0.02];
        let data: Vec<(f64, f64, f64)> = (0..50 * 50)
            .map(|i| (0.02 + 0.04 * (i % 50) as f64, 0.02 + 0.04 * (i / 50) as f64))
            .map(|(x, y)| (x, y, model(&truth).value(x, y)))
            .collect();
        let l = fit_lobes(&data, (1.05, 0.96), 0.5, 0.3, 0.25, 0.2, 0.8).unwrap();
        assert!((l.centre.0 - 1.0).hypot(l.centre.1 - 1.0) < 1e-6, "{l:?}");
        assert!((l.theta - 0.6).abs() < 1e-6 && (l.half_sep - 0.35).abs() < 1e-6, "{l:?}");
        assert!(
            (l.amps.0 - 1.0).abs() < 1e-6 && (l.amps.1 - 0.7).abs() < 1e-6 && l.r2 > 0.999_999,
            "{l:?}"
        );
    }
}
