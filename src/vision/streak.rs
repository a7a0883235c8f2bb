//! Streaks: short-lived tip changes that offset part of one or two scan lines. A line segment is
//! a streak when it differs from the lines around it by the same sign, by more than 3 σ, nearly
//! uniformly, over a run longer than any adsorbate; adsorbates are compact and vary along the
//! line, so they do not qualify. Streak pixels are replaced by the median of the lines around.

/// Finds and repairs streaks in `v` (row-major, `nx` columns); returns the repaired rows.
/// `min_run` is the shortest streak, in pixels.
pub fn repair(v: &mut [f64], nx: usize, ny: usize, sigma: f64, min_run: usize) -> Vec<usize> {
    if ny < 3 || sigma <= 0.0 {
        return Vec::new();
    }
    let mut rows = Vec::new();
    for r in 0..ny {
        let reference: Vec<f64> = (0..nx).map(|c| around(v, nx, ny, r, c)).collect();
        let diff: Vec<f64> = (0..nx).map(|c| v[r * nx + c] - reference[c]).collect();
        let runs = streak_runs(&diff, sigma, min_run);
        for run in &runs {
            for c in run.clone() {
                v[r * nx + c] = reference[c];
            }
        }
        if !runs.is_empty() {
            rows.push(r);
        }
    }
    rows
}

/// Repairs stripes along the slow axis (the turnaround columns at a frame's edges) the same way.
pub fn repair_columns(v: &mut [f64], nx: usize, ny: usize, sigma: f64, min_run: usize) -> Vec<usize> {
    let mut t: Vec<f64> = (0..nx * ny).map(|i| v[(i % ny) * nx + i / ny]).collect();
    let cols = repair(&mut t, ny, nx, sigma, min_run);
    for (i, x) in t.into_iter().enumerate() {
        v[(i % ny) * nx + i / ny] = x;
    }
    cols
}

/// Median of the pixels two lines below and above (those that exist). On the stack: it runs
/// once per pixel of every frame.
fn around(v: &[f64], nx: usize, ny: usize, r: usize, c: usize) -> f64 {
    let mut n = [0.0; 4];
    let mut m = 0;
    for k in [r.wrapping_sub(2), r.wrapping_sub(1), r + 1, r + 2] {
        if k < ny {
            n[m] = v[k * nx + c];
            m += 1;
        }
    }
    let n = &mut n[..m];
    n.sort_unstable_by(f64::total_cmp);
    if m % 2 == 1 { n[m / 2] } else { 0.5 * (n[m / 2 - 1] + n[m / 2]) }
}

/// Column ranges where `diff` is a streak: one sign beyond 3 σ (one-pixel gaps bridged), at
/// least `min_run` long, and fewer than 10 % of its pixels below 40 % of its median.
fn streak_runs(diff: &[f64], sigma: f64, min_run: usize) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    for sign in [1.0, -1.0] {
        let hot: Vec<bool> = diff.iter().map(|d| sign * d > 3.0 * sigma).collect();
        let mut c = 0;
        while c < hot.len() {
            if !hot[c] {
                c += 1;
                continue;
            }
            let start = c;
            while c < hot.len() && (hot[c] || (c + 1 < hot.len() && hot[c + 1])) {
                c += 1;
            }
            let run = start..c;
            if run.len() >= min_run.max(3) && uniform(&diff[run.clone()], sign) {
                out.push(run);
            }
        }
    }
    out
}

fn uniform(d: &[f64], sign: f64) -> bool {
    let mut a: Vec<f64> = d.iter().map(|x| sign * x).collect();
    a.sort_by(f64::total_cmp);
    let median = a[a.len() / 2];
    a.iter().filter(|&&x| x < 0.4 * median).count() * 10 < a.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_segment_is_repaired_and_a_compact_bump_is_not() {
        let (nx, ny) = (60, 20);
        let mut v = vec![0.0; nx * ny];
        for c in 10..50 {
            v[7 * nx + c] = 1.0;
        }
        for r in 12..16 {
            for c in 20..24 {
                v[r * nx + c] = 1.0;
            }
        }
        let rows = repair(&mut v, nx, ny, 0.05, 8);
        assert_eq!(rows, vec![7]);
        assert!(v[7 * nx..8 * nx].iter().all(|x| x.abs() < 1e-12));
        assert_eq!(v[13 * nx + 21], 1.0, "the bump is kept");
    }
}
