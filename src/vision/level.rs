//! Background removal: least-squares plane, per-line median offsets (STM line noise), and the
//! column profile that every line shares (turnaround creep).

/// Median of the values (NaN-free); 0 when empty.
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// Noise σ from the median absolute deviation of the pixels not excluded.
pub fn robust_sigma(v: &[f64], exclude: Option<&[bool]>) -> f64 {
    let kept: Vec<f64> = included(v, exclude).collect();
    let m = median(kept.clone());
    1.4826 * median(kept.into_iter().map(|x| (x - m).abs()).collect())
}

fn included<'a>(v: &'a [f64], exclude: Option<&'a [bool]>) -> impl Iterator<Item = f64> + 'a {
    v.iter().enumerate().filter(move |(i, _)| exclude.is_none_or(|e| !e[*i])).map(|(_, &x)| x)
}

/// Subtracts a plane, each row's median, then each column's median (frames of 128 lines or
/// more), all fitted on the pixels not excluded.
pub fn level(z: &[f64], nx: usize, ny: usize, exclude: Option<&[bool]>) -> Vec<f64> {
    let keep = |i: usize| exclude.is_none_or(|e| !e[i]);
    let [a, b, c] = fit_plane(z, nx, &keep);
    let mut out: Vec<f64> = z
        .iter()
        .enumerate()
        .map(|(i, &v)| v - a - b * (i % nx) as f64 - c * (i / nx) as f64)
        .collect();
    for r in 0..ny {
        let row = r * nx..(r + 1) * nx;
        let offset = median(row.clone().filter(|&i| keep(i)).map(|i| out[i]).collect());
        out[row].iter_mut().for_each(|v| *v -= offset);
    }
    if ny >= MIN_ROWS_FOR_COLUMNS {
        for c in 0..nx {
            let offset = median((0..ny).map(|r| r * nx + c).filter(|&i| keep(i)).map(|i| out[i]).collect());
            (0..ny).for_each(|r| out[r * nx + c] -= offset);
        }
    }
    out
}

/// With at least this many lines (so that a column has background enough), each column's median is removed too: the turnaround creep at
/// the start of every line is the same on every line, adsorbates are not.
const MIN_ROWS_FOR_COLUMNS: usize = 128;

/// Least-squares `z = a + b·col + c·row` over the kept pixels.
fn fit_plane(z: &[f64], nx: usize, keep: &impl Fn(usize) -> bool) -> [f64; 3] {
    let mut m = [[0.0f64; 3]; 3];
    let mut rhs = [0.0f64; 3];
    for (i, &v) in z.iter().enumerate().filter(|(i, _)| keep(*i)) {
        let basis = [1.0, (i % nx) as f64, (i / nx) as f64];
        for j in 0..3 {
            rhs[j] += basis[j] * v;
            for k in 0..3 {
                m[j][k] += basis[j] * basis[k];
            }
        }
    }
    super::lm::solve(&mut m.iter().map(|r| r.to_vec()).collect::<Vec<_>>(), &rhs).map_or([0.0; 3], |s| [s[0], s[1], s[2]])
}

/// Separable Gaussian blur with σ in pixels (x, y); edges use the nearest pixel.
pub fn smooth(v: &[f64], nx: usize, ny: usize, sigma_px: (f64, f64)) -> Vec<f64> {
    let rows = match kernel(sigma_px.0) {
        Some(k) => blur_rows(v, nx, &k),
        None => v.to_vec(),
    };
    match kernel(sigma_px.1) {
        Some(k) => blur_columns(&rows, nx, ny, &k),
        None => rows,
    }
}

/// A Gaussian kernel to ±3σ, not yet normalised, and its sum; None below σ = 0.3 px (no blur).
fn kernel(sigma: f64) -> Option<(Vec<f64>, f64)> {
    if sigma < 0.3 {
        return None;
    }
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f64> = (-r..=r).map(|d| (-0.5 * (d as f64 / sigma).powi(2)).exp()).collect();
    let norm = k.iter().sum();
    Some((k, norm))
}

/// The blur along x: each row padded with its edge pixels, then the kernel slid along it.
fn blur_rows(src: &[f64], nx: usize, (k, norm): &(Vec<f64>, f64)) -> Vec<f64> {
    let r = k.len() / 2;
    let mut out = Vec::with_capacity(src.len());
    let mut padded = Vec::with_capacity(nx + 2 * r);
    for row in src.chunks_exact(nx) {
        padded.clear();
        padded.extend(std::iter::repeat_n(row[0], r));
        padded.extend_from_slice(row);
        padded.extend(std::iter::repeat_n(row[nx - 1], r));
        out.extend(padded.windows(k.len()).map(|w| k.iter().zip(w).map(|(k, v)| k * v).sum::<f64>() / norm));
    }
    out
}

/// The blur along y, a whole row at a time (memory in order, where a column walk strides by a
/// row per pixel); every sum is taken in the same order as along x.
fn blur_columns(src: &[f64], nx: usize, ny: usize, (k, norm): &(Vec<f64>, f64)) -> Vec<f64> {
    let r = (k.len() / 2) as isize;
    let mut out = Vec::with_capacity(src.len());
    let mut acc = vec![0.0; nx];
    for i in 0..ny as isize {
        // -0.0, the start of f64's `sum`, so both passes give the same bits.
        acc.fill(-0.0);
        for (d, w) in (-r..=r).zip(k) {
            let j = (i + d).clamp(0, ny as isize - 1) as usize;
            for (a, v) in acc.iter_mut().zip(&src[j * nx..(j + 1) * nx]) {
                *a += w * v;
            }
        }
        out.extend(acc.iter().map(|a| a / norm));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn removes_plane_and_line_offsets() {
        let (nx, ny) = (20, 10);
        let z: Vec<f64> = (0..nx * ny)
            .map(|i| 1.0 + 0.3 * (i % nx) as f64 - 0.2 * (i / nx) as f64 + [0.5, -0.4][(i / nx) % 2])
            .collect();
        let out = level(&z, nx, ny, None);
        assert!(out.iter().all(|v| v.abs() < 1e-9), "{:?}", &out[..5]);
    }

    /// The blur written out pixel by pixel, as the definition: what `smooth` must equal, bit for bit.
    fn smooth_by_definition(v: &[f64], nx: usize, ny: usize, sigma_px: (f64, f64)) -> Vec<f64> {
        let pass = |src: &[f64], sigma: f64, along_x: bool| -> Vec<f64> {
            if sigma < 0.3 {
                return src.to_vec();
            }
            let r = (3.0 * sigma).ceil() as isize;
            let k: Vec<f64> = (-r..=r).map(|d| (-0.5 * (d as f64 / sigma).powi(2)).exp()).collect();
            let norm: f64 = k.iter().sum();
            let (n, m) = if along_x { (nx, ny) } else { (ny, nx) };
            let mut out = vec![0.0; src.len()];
            for line in 0..m {
                for i in 0..n {
                    let acc: f64 = (-r..=r)
                        .zip(&k)
                        .map(|(d, w)| {
                            let j = (i as isize + d).clamp(0, n as isize - 1) as usize;
                            w * src[if along_x { line * nx + j } else { j * nx + line }]
                        })
                        .sum();
                    out[if along_x { line * nx + i } else { i * nx + line }] = acc / norm;
                }
            }
            out
        };
        pass(&pass(v, sigma_px.0, true), sigma_px.1, false)
    }

    #[test]
    fn smoothing_equals_the_definition_bit_for_bit() {
        for (nx, ny) in [(1, 1), (1, 9), (9, 1), (17, 11), (40, 23)] {
            let v: Vec<f64> = (0..nx * ny).map(|i| ((i * 7919) % 101) as f64 * 0.013 - 0.4).collect();
            for sigma in [(0.1, 0.1), (0.5, 0.2), (1.3, 2.7), (6.0, 0.9), (20.0, 20.0)] {
                let want = smooth_by_definition(&v, nx, ny, sigma);
                let got = smooth(&v, nx, ny, sigma);
                assert!(want.iter().zip(&got).all(|(a, b)| a.to_bits() == b.to_bits()), "{nx}×{ny}, σ {sigma:?}");
            }
        }
    }
}
