//! Levenberg–Marquardt least squares with analytic Jacobians, for the small fixed-size models of
//! the detector (two-lobe molecule, round adsorbate), and the linear solver they share.

/// Pixel samples: frame coordinates (nm) and value.
pub type Samples = [(f64, f64, f64)];

/// A model with its parameters fixed, evaluated at frame points. What does not depend on the
/// point (a sine, a cosine) is worked out once, when the model is made.
pub trait Model<const N: usize> {
    /// The model's value at a frame point.
    fn value(&self, x: f64, y: f64) -> f64;
    /// The value and its derivative with respect to each parameter (analytic: a numeric
    /// Jacobian cost N + 1 evaluations a sample and was most of a session's detection time).
    fn with_gradient(&self, x: f64, y: f64) -> (f64, [f64; N]);
}

/// Sum of squared residuals of the model with parameters `q` over the samples.
pub fn cost<const N: usize, M: Model<N>>(q: &[f64; N], data: &Samples, model: &impl Fn(&[f64; N]) -> M) -> f64 {
    let at = model(q);
    data.iter().map(|&(x, y, z)| (at.value(x, y) - z).powi(2)).sum()
}

/// Minimises the squared residuals from `q` (at most `iters` steps); returns the parameters and
/// the final residual sum of squares. `model(q)` gives the model for parameters `q`.
pub fn minimise<const N: usize, M: Model<N>>(mut q: [f64; N], data: &Samples, model: impl Fn(&[f64; N]) -> M, iters: usize) -> ([f64; N], f64) {
    let mut c0 = cost(&q, data, &model);
    let mut lambda = 1e-3;
    for _ in 0..iters {
        let (jtj, jtr) = normal_equations(&model(&q), data);
        let mut a: Vec<Vec<f64>> = jtj.iter().map(|r| r.to_vec()).collect();
        for (k, row) in a.iter_mut().enumerate() {
            row[k] += lambda * jtj[k][k].max(1e-12);
        }
        let neg: Vec<f64> = jtr.iter().map(|v| -v).collect();
        let Some(step) = solve(&mut a, &neg) else {
            lambda *= 10.0;
            continue;
        };
        let mut trial = q;
        trial.iter_mut().zip(&step).for_each(|(p, s)| *p += s);
        let c1 = cost(&trial, data, &model);
        if c1.is_finite() && c1 < c0 {
            let small = (c0 - c1) < 1e-10 * c0.max(1e-30);
            q = trial;
            c0 = c1;
            lambda = (lambda / 3.0).max(1e-9);
            if small {
                break;
            }
        } else {
            lambda *= 4.0;
            if lambda > 1e8 {
                break;
            }
        }
    }
    (q, c0)
}

/// JᵀJ and Jᵀr of the model over the samples.
#[allow(clippy::needless_range_loop)] // index loops read as the matrix algebra they are
fn normal_equations<const N: usize>(at: &impl Model<N>, data: &Samples) -> ([[f64; N]; N], [f64; N]) {
    let mut jtj = [[0.0; N]; N];
    let mut jtr = [0.0; N];
    for &(x, y, z) in data {
        let (m, j) = at.with_gradient(x, y);
        for a in 0..N {
            jtr[a] += j[a] * (m - z);
            for b in a..N {
                jtj[a][b] += j[a] * j[b];
            }
        }
    }
    for a in 0..N {
        for b in 0..a {
            jtj[a][b] = jtj[b][a];
        }
    }
    (jtj, jtr)
}

/// Checks a model's analytic gradient against central differences at each point: panics
/// naming the parameter, the point and both values where they differ, or where `with_gradient`
/// gives another value than `value`.
#[cfg(test)]
pub fn assert_gradient<const N: usize, M: Model<N>>(q: &[f64; N], model: impl Fn(&[f64; N]) -> M, points: impl Iterator<Item = (f64, f64)>) {
    for (x, y) in points {
        let (m, g) = model(q).with_gradient(x, y);
        assert_eq!(m, model(q).value(x, y), "{q:?} at ({x}, {y})");
        for k in 0..N {
            let h = 1e-6 * q[k].abs().max(1e-2);
            let (mut lo, mut hi) = (*q, *q);
            lo[k] -= h;
            hi[k] += h;
            let n = (model(&hi).value(x, y) - model(&lo).value(x, y)) / (2.0 * h);
            assert!(
                (g[k] - n).abs() <= 1e-6 * (1.0 + n.abs()),
                "{q:?} at ({x}, {y}), parameter {k}: {} vs {n}",
                g[k]
            );
        }
    }
}

/// Solves `a·x = b` by Gaussian elimination with partial pivoting; `None` when singular.
#[allow(clippy::needless_range_loop)]
pub fn solve(a: &mut [Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    let mut x = b.to_vec();
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() < 1e-300 {
            return None;
        }
        a.swap(col, piv);
        x.swap(col, piv);
        for r in col + 1..n {
            let f = a[r][col] / a[col][col];
            for k in col..n {
                a[r][k] -= f * a[col][k];
            }
            x[r] -= f * x[col];
        }
    }
    for col in (0..n).rev() {
        let s: f64 = (col + 1..n).map(|k| a[col][k] * x[k]).sum();
        x[col] = (x[col] - s) / a[col][col];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Fraction of the samples' variance the fit explains (1 − RSS/TSS), clamped to [0, 1].
pub fn r_squared(data: &Samples, rss: f64) -> f64 {
    let n = data.len().max(1) as f64;
    let mean = data.iter().map(|s| s.2).sum::<f64>() / n;
    let tss: f64 = data.iter().map(|s| (s.2 - mean).powi(2)).sum();
    if tss <= 0.0 { 0.0 } else { (1.0 - rss / tss).clamp(0.0, 1.0) }
}
