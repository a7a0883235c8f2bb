//! Least-squares fit of the two-lobe moiety model (Levenberg–Marquardt, numeric Jacobian).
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
}

const NP: usize = 9;

/// The model for parameters `q`, as a function of the frame point (the axis's sine and cosine
/// taken once).
fn model(q: &[f64; NP]) -> impl Fn(f64, f64) -> f64 + use<> {
    let [cx, cy, th, d, sl, sw, a1, a2, b] = *q;
    let (s, c) = th.sin_cos();
    move |x, y| {
        let (dx, dy) = (x - cx, y - cy);
        let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
        let g = |uu: f64| (-0.5 * ((uu / sl).powi(2) + (v / sw).powi(2))).exp();
        b + a1 * g(u - d) + a2 * g(u + d)
    }
}

/// Fits from an initial guess (centre, axis angle, half separation, σ along, σ across, amplitude).
pub fn fit_lobes(data: &Samples, centre: (f64, f64), theta: f64, sep: f64, sl: f64, sw: f64, amp: f64) -> Option<Lobes> {
    let q = [centre.0, centre.1, theta, sep, sl, sw, amp, amp, 0.0];
    let (q, rss) = super::lm::minimise(q, data, model, 60);
    lobes(q, super::lm::r_squared(data, rss))
}

/// Normalises the fit: positive separation, the brighter lobe along +θ.
fn lobes(q: [f64; NP], r2: f64) -> Option<Lobes> {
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
    })
}
