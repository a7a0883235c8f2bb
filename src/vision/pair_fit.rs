//! Two touching molecules fitted at once: the sum of two two-lobe models over one background
//! (Levenberg–Marquardt, 17 parameters). Fitted one at a time, each molecule's fit takes in the
//! other's near lobe and its centre is pulled towards it by up to half a lobe separation.

use super::fit::{Lobes, NP, TwoLobes, lobes, model};
use super::lm::{Model, Samples, minimise, r_squared};

/// Parameters: molecule A's first eight (background excluded), B's eight, the background.
const NQ: usize = 2 * (NP - 1) + 1;

/// The pair model: both molecules without their background, and the shared one.
struct Pair {
    a: TwoLobes,
    b: TwoLobes,
    background: f64,
}

/// One molecule's parameters out of the pair's, with a zero background.
fn one(q: &[f64; NQ], k: usize) -> [f64; NP] {
    let mut m = [0.0; NP];
    m[..NP - 1].copy_from_slice(&q[k * (NP - 1)..(k + 1) * (NP - 1)]);
    m
}

fn pair(q: &[f64; NQ]) -> Pair {
    Pair {
        a: model(&one(q, 0)),
        b: model(&one(q, 1)),
        background: q[NQ - 1],
    }
}

impl Model<NQ> for Pair {
    fn value(&self, x: f64, y: f64) -> f64 {
        self.a.value(x, y) + self.b.value(x, y) + self.background
    }

    fn with_gradient(&self, x: f64, y: f64) -> (f64, [f64; NQ]) {
        let (va, ja) = self.a.with_gradient(x, y);
        let (vb, jb) = self.b.with_gradient(x, y);
        let mut j = [0.0; NQ];
        j[..NP - 1].copy_from_slice(&ja[..NP - 1]);
        j[NP - 1..2 * (NP - 1)].copy_from_slice(&jb[..NP - 1]);
        j[NQ - 1] = 1.0;
        (va + vb + self.background, j)
    }
}

/// Both molecules refitted together from their separate fits; `None` when a parameter ends
/// non-finite.
/// Each result's `r2` is the pair's.
pub fn fit_pair(data: &Samples, a: &Lobes, b: &Lobes) -> Option<(Lobes, Lobes)> {
    let mut q = [0.0; NQ];
    q[..NP - 1].copy_from_slice(&a.params[..NP - 1]);
    q[NP - 1..2 * (NP - 1)].copy_from_slice(&b.params[..NP - 1]);
    q[NQ - 1] = 0.5 * (a.params[NP - 1] + b.params[NP - 1]);
    let (q, rss) = minimise(q, data, pair, 60);
    let r2 = r_squared(data, rss);
    Some((lobes(one(&q, 0), r2)?, lobes(one(&q, 1), r2)?))
}

#[cfg(test)]
mod tests {
    use super::super::lm::assert_gradient;
    use super::*;

    #[test]
    fn gradient_matches_central_differences() {
        let q = [0.6, 0.9, 0.4, 0.35, 0.25, 0.28, 1.0, 0.6, 1.5, 1.1, -2.0, 0.3, 0.22, 0.3, 0.9, 0.7, 0.05];
        assert_gradient(&q, pair, (0..81).map(|k| (0.2 * (k % 9) as f64, 0.2 * (k / 9) as f64)));
    }

    /// Two noiseless molecules 1 nm apart side by side are recovered from the separate fits'
    /// biased guesses, which a one-molecule fit would keep.
    #[test]
    fn recovers_two_touching_molecules() {
        let truth = [
            1.0, 1.0, 0.0, 0.375, 0.25, 0.286, 0.18, 0.11, 1.0, 2.0, 0.0, 0.375, 0.25, 0.286, 0.18, 0.11, 0.0,
        ];
        let data: Vec<(f64, f64, f64)> = (0..60 * 60)
            .map(|i| (-0.5 + 0.05 * (i % 60) as f64, 0.05 * (i / 60) as f64))
            .map(|(x, y)| (x, y, pair(&truth).value(x, y)))
            .collect();
        let guess = |y: f64, th: f64| Lobes {
            centre: (1.1, y),
            theta: th,
            half_sep: 0.3,
            amps: (0.15, 0.1),
            r2: 0.9,
            params: [1.1, y, th, 0.3, 0.3, 0.3, 0.15, 0.1, 0.01],
        };
        let (a, b) = fit_pair(&data, &guess(1.2, 0.2), &guess(1.8, -0.2)).unwrap();
        for (l, y) in [(a, 1.0), (b, 2.0)] {
            assert!((l.centre.0 - 1.0).hypot(l.centre.1 - y) < 1e-6, "{l:?}");
            assert!(l.theta.abs() < 1e-6 && (l.half_sep - 0.375).abs() < 1e-6, "{l:?}");
        }
        assert!(a.r2 > 0.999_999);
    }
}
