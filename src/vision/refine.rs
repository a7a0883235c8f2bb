//! Sub-pixel position of a round adsorbate: a round Gaussian plus offset fitted in a window of
//! about its expected size, with the fitted neighbours subtracted first (deblending), so a
//! touching neighbour's tail does not pull the centre towards it.

use super::lm::{Samples, minimise, r_squared};

/// A fitted round adsorbate (frame nm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Round {
    /// Centre, frame nm.
    pub centre: (f64, f64),
    /// Gaussian σ, nm.
    pub sigma: f64,
    /// Amplitude above the local offset.
    pub amp: f64,
    /// Fraction of the window's variance the model explains.
    pub r2: f64,
}

impl Round {
    /// The fitted Gaussian (without offset) at a frame point.
    pub fn at(&self, x: f64, y: f64) -> f64 {
        let r2 = (x - self.centre.0).powi(2) + (y - self.centre.1).powi(2);
        self.amp * (-0.5 * r2 / (self.sigma * self.sigma)).exp()
    }
}

/// The round model with its parameters: centre, σ, amplitude, offset.
struct RoundModel([f64; 5]);

/// The round model for parameters `q`.
fn model(q: &[f64; 5]) -> RoundModel {
    RoundModel(*q)
}

impl super::lm::Model<5> for RoundModel {
    fn value(&self, x: f64, y: f64) -> f64 {
        let [cx, cy, s, a, b] = self.0;
        b + a * (-0.5 * ((x - cx).powi(2) + (y - cy).powi(2)) / (s * s)).exp()
    }

    fn with_gradient(&self, x: f64, y: f64) -> (f64, [f64; 5]) {
        let [cx, cy, s, a, b] = self.0;
        let (dx, dy) = (x - cx, y - cy);
        let r2 = dx * dx + dy * dy;
        let g = (-0.5 * r2 / (s * s)).exp();
        let t = a * g / (s * s);
        (b + a * g, [t * dx, t * dy, t * r2 / s, g, 1.0])
    }
}

/// Fits from `start` with σ₀ and amplitude₀; `None` unless the fit stays plausible: positive
/// amplitude, σ within [σ₀/4, 4σ₀], centre within `max_shift` of the start.
pub fn fit_round(data: &Samples, start: (f64, f64), sigma0: f64, amp0: f64, max_shift: f64) -> Option<Round> {
    if data.len() < 6 {
        return None;
    }
    let (q, rss) = minimise([start.0, start.1, sigma0, amp0, 0.0], data, model, 40);
    let [cx, cy, s, a, _] = q;
    let s = s.abs();
    let ok = q.iter().all(|v| v.is_finite()) && a > 0.0 && s > 0.25 * sigma0 && s < 4.0 * sigma0 && (cx - start.0).hypot(cy - start.1) <= max_shift;
    ok.then(|| Round {
        centre: (cx, cy),
        sigma: s,
        amp: a,
        r2: r_squared(data, rss),
    })
}

#[cfg(test)]
mod tests {
    use super::super::lm::assert_gradient;
    use super::*;

    /// The analytic gradient is the model's: central differences agree around the adsorbate.
    #[test]
    fn gradient_matches_central_differences() {
        for q in [[1.0, 1.0, 0.17, 1.0, 0.1], [0.8, 1.3, 0.3, 0.4, -0.2], [1.0, 1.0, -0.2, 2.0, 0.0]] {
            assert_gradient(&q, model, (0..49).map(|k| (0.5 + 0.15 * (k % 7) as f64, 0.5 + 0.15 * (k / 7) as f64)));
        }
    }

    #[test]
    fn recovers_a_gaussian_beside_a_neighbour_once_the_neighbour_is_subtracted() {
        let truth = Round {
            centre: (1.0, 1.0),
            sigma: 0.17,
            amp: 1.0,
            r2: 1.0,
        };
        let other = Round {
            centre: (1.0 + 0.9, 1.0),
            ..truth
        };
        let grid = |f: &dyn Fn(f64, f64) -> f64| -> Vec<(f64, f64, f64)> {
            (0..40 * 40)
                .map(|i| (0.6 + 0.02 * (i % 40) as f64, 0.6 + 0.02 * (i / 40) as f64))
                .map(|(x, y)| (x, y, f(x, y)))
                .collect()
        };
        let blended = grid(&|x, y| truth.at(x, y) + other.at(x, y));
        let alone = fit_round(&blended, (1.02, 0.99), 0.17, 1.0, 0.3).unwrap();
        let cleaned = grid(&|x, y| truth.at(x, y));
        let deblended = fit_round(&cleaned, (1.02, 0.99), 0.17, 1.0, 0.3).unwrap();
        let err = |r: Round| (r.centre.0 - 1.0).hypot(r.centre.1 - 1.0);
        assert!(err(deblended) < 1e-4, "{deblended:?}");
        assert!(err(alone) > err(deblended), "the neighbour biases the lone fit: {alone:?}");
    }
}
