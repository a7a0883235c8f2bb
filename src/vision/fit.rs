//! Least-squares fit of the two-lobe moiety model (Levenberg–Marquardt, numeric Jacobian).
//!
//! Model: `b + a1·G(p − c − d·u) + a2·G(p − c + d·u)`, G an elliptic Gaussian (σ along, σ across)
//! aligned with `u = (cos θ, sin θ)`. The molecule centre is the midpoint `c` between the lobes,
//! so the asymmetric brightness does not bias the position.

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
}

/// Pixel samples: frame coordinates (nm) and value.
pub type Samples = [(f64, f64, f64)];

const NP: usize = 9;

fn model(q: &[f64; NP], x: f64, y: f64) -> f64 {
    let [cx, cy, th, d, sl, sw, a1, a2, b] = *q;
    let (s, c) = th.sin_cos();
    let (dx, dy) = (x - cx, y - cy);
    let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
    let g = |uu: f64| (-0.5 * ((uu / sl).powi(2) + (v / sw).powi(2))).exp();
    b + a1 * g(u - d) + a2 * g(u + d)
}

fn cost(q: &[f64; NP], data: &Samples) -> f64 {
    data.iter().map(|&(x, y, z)| (model(q, x, y) - z).powi(2)).sum()
}

/// Fits from an initial guess (centre, axis angle, half separation, σ along, σ across, amplitude).
pub fn fit_lobes(data: &Samples, centre: (f64, f64), theta: f64, sep: f64, sl: f64, sw: f64, amp: f64) -> Option<Lobes> {
    let mut q = [centre.0, centre.1, theta, sep, sl, sw, amp, amp, 0.0];
    let mut c0 = cost(&q, data);
    let mut lambda = 1e-3;
    for _ in 0..60 {
        let (jtj, jtr) = normal_equations(&q, data);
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
        let c1 = cost(&trial, data);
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
    lobes(q)
}

/// Normalises the fit: positive separation, the brighter lobe along +θ.
fn lobes(q: [f64; NP]) -> Option<Lobes> {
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
    })
}

#[allow(clippy::needless_range_loop)] // index loops read as the matrix algebra they are
fn normal_equations(q: &[f64; NP], data: &Samples) -> ([[f64; NP]; NP], [f64; NP]) {
    let mut jtj = [[0.0; NP]; NP];
    let mut jtr = [0.0; NP];
    let h: [f64; NP] = std::array::from_fn(|k| 1e-6 * q[k].abs().max(1e-2));
    for &(x, y, z) in data {
        let m = model(q, x, y);
        let j: [f64; NP] = std::array::from_fn(|k| {
            let mut p = *q;
            p[k] += h[k];
            (model(&p, x, y) - m) / h[k]
        });
        for a in 0..NP {
            jtr[a] += j[a] * (m - z);
            for b in a..NP {
                jtj[a][b] += j[a] * j[b];
            }
        }
    }
    for a in 0..NP {
        for b in 0..a {
            jtj[a][b] = jtj[b][a];
        }
    }
    (jtj, jtr)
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
