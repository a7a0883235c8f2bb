//! Double-tip ghosts: a second, blunter tip apex images every adsorbate a second time, fainter
//! and at one common offset. The offset is the displacement that most detections share
//! towards a fainter detection (a vote over all pairwise displacements, the peak of their
//! histogram); when enough detections agree, the fainter partners are ghosts and are dropped.

use super::found::{Detection, Ghost};
use super::params::Expected;

/// A ghost is at most this fraction of its adsorbate's height.
const MAX_RATIO: f64 = 0.7;
/// Ghost ratios of one tip agree within this factor.
const RATIO_SPREAD: f64 = 1.5;
/// At least this many adsorbates must show the same ghost.
const MIN_SUPPORT: usize = 3;

/// Finds a common ghost offset among `dets` and drops the ghosts; `None` (nothing dropped)
/// unless at least 3 and at least half of the remaining adsorbates show it.
pub fn reject(dets: &mut Vec<Detection>, e: &Expected) -> Option<Ghost> {
    let tol = 0.25 * e.width_nm;
    let pos = |d: &Detection| (d.frame_x_nm, d.frame_y_nm);
    let h: Vec<f64> = dets.iter().map(|d| d.height.abs()).collect();
    let mut best: Option<(Vec<(usize, usize)>, f64)> = None;
    for i in 0..dets.len() {
        for j in 0..dets.len() {
            if i == j || h[j] > MAX_RATIO * h[i] || dist(pos(&dets[i]), pos(&dets[j])) < 0.5 * e.width_nm {
                continue;
            }
            let delta = (dets[j].frame_x_nm - dets[i].frame_x_nm, dets[j].frame_y_nm - dets[i].frame_y_nm);
            let ratio = h[j] / h[i];
            let pairs = supporters(dets, &h, delta, ratio, tol);
            if best.as_ref().is_none_or(|b| pairs.len() > b.0.len()) {
                best = Some((pairs, ratio));
            }
        }
    }
    let (pairs, _) = best?;
    let ghosts: std::collections::BTreeSet<usize> = pairs.iter().map(|p| p.1).collect();
    let primaries = dets.len() - ghosts.len();
    if pairs.len() < MIN_SUPPORT || 2 * pairs.len() < primaries {
        return None;
    }
    let n = pairs.len() as f64;
    let offset = pairs.iter().fold((0.0, 0.0), |acc, &(i, j)| {
        (
            acc.0 + (dets[j].frame_x_nm - dets[i].frame_x_nm) / n,
            acc.1 + (dets[j].frame_y_nm - dets[i].frame_y_nm) / n,
        )
    });
    let ratio = pairs.iter().map(|&(i, j)| h[j] / h[i]).sum::<f64>() / n;
    let mut k = 0;
    dets.retain(|_| {
        k += 1;
        !ghosts.contains(&(k - 1))
    });
    Some(Ghost {
        offset_nm: offset,
        ratio,
        dropped: ghosts.len(),
    })
}

/// (adsorbate, ghost) pairs displaced by `delta` within `tol`, ratio within the spread of `ratio`.
fn supporters(dets: &[Detection], h: &[f64], delta: (f64, f64), ratio: f64, tol: f64) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (i, a) in dets.iter().enumerate() {
        let want = (a.frame_x_nm + delta.0, a.frame_y_nm + delta.1);
        let found = (0..dets.len())
            .filter(|&j| j != i && h[j] <= MAX_RATIO * h[i])
            .filter(|&j| {
                let r = h[j] / h[i];
                r <= ratio * RATIO_SPREAD && r >= ratio / RATIO_SPREAD
            })
            .map(|j| (dist(want, (dets[j].frame_x_nm, dets[j].frame_y_nm)), j))
            .filter(|(d, _)| *d <= tol)
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((_, j)) = found {
            out.push((i, j));
        }
    }
    out
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(x: f64, y: f64, height: f64) -> Detection {
        Detection {
            x_nm: x,
            y_nm: y,
            frame_x_nm: x,
            frame_y_nm: y,
            height,
            size_nm: 0.6,
            orientation_deg: None,
            edge: false,
            confidence: 1.0,
        }
    }

    const ATOMS: Expected = Expected {
        length_nm: 0.6,
        width_nm: 0.6,
        isotropic: true,
    };

    #[test]
    fn a_common_fainter_copy_is_dropped_and_a_lattice_of_equals_is_not() {
        let atoms = [(1.0, 1.0, 1.0), (4.0, 2.0, 0.9), (2.5, 5.0, 1.1), (6.0, 6.0, 1.0)];
        let mut dets: Vec<Detection> = atoms.iter().map(|&(x, y, h)| det(x, y, h)).collect();
        dets.extend(atoms.iter().map(|&(x, y, h)| det(x + 0.9, y - 0.6 + 0.02 * x, 0.4 * h)));
        let g = reject(&mut dets, &ATOMS).expect("a double tip");
        assert_eq!((g.dropped, dets.len()), (4, 4), "{g:?}");
        assert!((g.offset_nm.0 - 0.9).abs() < 0.05 && (g.ratio - 0.4).abs() < 0.01, "{g:?}");
        assert!(dets.iter().all(|d| d.height > 0.8));
        // A ring of equal atoms 1.3 nm apart: regular offsets, but nothing fainter.
        let mut ring: Vec<Detection> = (0..12)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 12.0;
                det(5.0 + 2.5 * a.cos(), 5.0 + 2.5 * a.sin(), 1.0 + 0.05 * (k % 3) as f64)
            })
            .collect();
        assert_eq!(reject(&mut ring, &ATOMS), None);
        assert_eq!(ring.len(), 12);
    }
}
