//! The image the detector works on: NaN filled, levelled on the background (plane + per-line
//! offsets, iterated once without the adsorbates), binned to a working pixel of about 1/8 of the
//! expected adsorbate width (so a fine and a coarse scan of the same surface look alike),
//! streaks repaired, polarity decided, noise measured.

use super::params::{DetectParams, Polarity};
use super::{level, segment, significance, streak};
use crate::image::ScanImage;

/// Working pixels per expected adsorbate width.
const PIXELS_PER_WIDTH: f64 = 8.0;

/// The levelled, binned image with features positive, and its noise.
pub struct Prepared {
    /// Working columns.
    pub nx: usize,
    /// Working rows.
    pub ny: usize,
    /// Working pixel size (x, y), nm.
    pub pix: (f64, f64),
    /// Scan pixels per working pixel (x, y).
    pub bin: (usize, usize),
    /// Levelled, features positive.
    pub v: Vec<f64>,
    /// `v` smoothed (σ = `smooth_nm`), for segmentation.
    pub s: Vec<f64>,
    /// Noise σ of `s` on the background.
    pub sigma: f64,
    /// `v` correlated with the expected adsorbate's Gaussian (σ = W/3.5): the matched filter.
    pub mf: Vec<f64>,
    /// Noise σ of `mf` away from the features and their filtered skirts.
    pub mf_sigma: f64,
    /// The detection criterion on `mf`: z σ for the false-alarm rate, or the deepest excursion
    /// of `mf` below the background where that is deeper (non-Gaussian noise; `significance.rs`).
    pub mf_floor: f64,

    /// +1 for bumps, −1 for depressions.
    pub sign: f64,
    /// Scan lines (rows of the scan) where a streak was repaired.
    pub streak_rows: Vec<usize>,
}

impl Prepared {
    /// Frame coordinates (nm from the lower-left corner) of working pixel `i`'s centre.
    pub fn centre(&self, i: usize) -> (f64, f64) {
        (((i % self.nx) as f64 + 0.5) * self.pix.0, ((i / self.nx) as f64 + 0.5) * self.pix.1)
    }

    /// The working pixel holding a frame point, if inside.
    pub fn index(&self, x: f64, y: f64) -> Option<usize> {
        let (c, r) = ((x / self.pix.0).floor(), (y / self.pix.1).floor());
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.nx && (r as usize) < self.ny).then(|| r as usize * self.nx + c as usize)
    }
}

/// Least peak-to-peak height of a levelled scan that can hold an adsorbate, nm (0.1 pm: far
/// below any STM's Z noise, far above float rounding).
pub const MIN_CONTRAST_NM: f64 = 1e-4;
/// Least noise the thresholds assume, nm (0.01 pm): a noiseless scan's σ is not zero.
const MIN_SIGMA_NM: f64 = 1e-5;

/// Peak-to-peak of the finite values.
fn contrast(v: &[f64]) -> f64 {
    let (lo, hi) = v
        .iter()
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| (lo.min(x), hi.max(x)));
    if hi >= lo { hi - lo } else { 0.0 }
}

/// Prepares `img`; `None` when it is too small or too flat to hold a feature.
pub fn prepare(img: &ScanImage, p: &DetectParams) -> Option<Prepared> {
    let (nx, ny) = (img.width(), img.height());
    if nx < 3 || ny < 3 || img.data.len() != nx * ny {
        return None;
    }
    let finite: Vec<f64> = img.data.iter().map(|&x| x as f64).filter(|x| x.is_finite()).collect();
    let fill = level::median(finite);
    let z: Vec<f64> = img.data.iter().map(|&x| if x.is_finite() { x as f64 } else { fill }).collect();
    let (px, py) = img.frame.pixel_nm();
    let target = p.expected.width_nm / PIXELS_PER_WIDTH;
    let bin = (
        ((target / px).floor() as usize).clamp(1, nx / 3),
        ((target / py).floor() as usize).clamp(1, ny / 3),
    );
    let (bx, by) = (nx / bin.0, ny / bin.1);
    let pix = (px * bin.0 as f64, py * bin.1 as f64);
    let blur = |v: &[f64]| level::smooth(v, bx, by, (p.smooth_nm / pix.0, p.smooth_nm / pix.1));
    let first = blur(&binned(&level::level(&z, nx, ny, None), nx, bin, (bx, by)));
    if contrast(&first) < MIN_CONTRAST_NM {
        // A flat (saturated, clipped, synthetic) scan has no adsorbates: its float rounding
        // would otherwise be "significant" against a noise of zero.
        return None;
    }
    let (sign, features) = polarity_and_mask(&first, None, p);
    let grow = ((0.3 * p.expected.width_nm / pix.0.min(pix.1)).round() as usize).max(1);
    let grown = segment::dilate(&features, bx, by, grow);
    let exclude: Vec<bool> = (0..nx * ny).map(|i| grown[full_to_bin(i, nx, bin, bx, by)]).collect();
    let mut second = binned(&level::level(&z, nx, ny, Some(&exclude)), nx, bin, (bx, by));
    let raw_sigma = level::robust_sigma(&second, Some(&grown));
    let min_run = ((2.0 * p.expected.length_nm.max(p.expected.width_nm) / pix.0).ceil() as usize).max(8);
    let streak_bins = streak::repair(&mut second, bx, by, raw_sigma, min_run);
    streak::repair_columns(&mut second, bx, by, raw_sigma, min_run);
    let streak_rows = streak_bins.iter().flat_map(|&r| r * bin.1..(r + 1) * bin.1).collect();
    let smoothed = blur(&second);
    let sigma = level::robust_sigma(&smoothed, Some(&grown))
        .max(1e-12 * fill.abs().max(1e-30))
        .max(MIN_SIGMA_NM);
    let sign = if p.polarity == Polarity::Auto {
        polarity_and_mask(&smoothed, Some(&grown), p).0
    } else {
        sign
    };
    let v: Vec<f64> = second.iter().map(|x| sign * x).collect();
    let (mf, mf_sigma, deepest) = matched_filter(&v, (bx, by), pix, &grown, p);
    let mf_sigma = mf_sigma.max(1e-12 * fill.abs().max(1e-30)).max(MIN_SIGMA_NM);
    let z = significance::threshold_z(p.false_alarms, bx * by);
    let mf_floor = (z * mf_sigma).max(deepest);

    Some(Prepared {
        nx: bx,
        ny: by,
        pix,
        bin,
        v,
        s: smoothed.iter().map(|x| sign * x).collect(),
        sigma,
        mf,
        mf_sigma,
        mf_floor,
        sign,
        streak_rows,
    })
}

/// The matched filter of the expected adsorbate, its noise σ and its deepest excursion below the
/// background, both measured away from the features grown by the filter's reach (2 σ) when
/// enough background is left, else away from `grown`.
fn matched_filter(v: &[f64], (nx, ny): (usize, usize), pix: (f64, f64), grown: &[bool], p: &DetectParams) -> (Vec<f64>, f64, f64) {
    let s = p.expected.width_nm / 3.5;
    let mf = level::smooth(v, nx, ny, (s / pix.0, s / pix.1));
    let skirt = segment::dilate(grown, nx, ny, (2.0 * s / pix.0.min(pix.1)).ceil() as usize);
    let far = if skirt.iter().filter(|x| !**x).count() >= 50 { &skirt } else { grown };
    let sigma = level::robust_sigma(&mf, Some(far));
    // The filter's border ring sees the edge padding: no sample of the noise.
    let ring = (2.0 * s / pix.0.min(pix.1)).ceil() as usize + 1;
    let deepest = deepest_below(&mf, far, (nx, ny), ring);
    (mf, sigma, deepest)
}

/// The deepest excursion of `v` below zero away from `exclude` and from a border ring of
/// `ring` pixels: an empirical sample of the noise's extremes (features are positive, noise is
/// symmetric), so a threshold above it is not beaten by noise heavier-tailed than Gaussian.
fn deepest_below(v: &[f64], exclude: &[bool], (nx, ny): (usize, usize), ring: usize) -> f64 {
    let inner = |i: usize| (ring..nx.saturating_sub(ring)).contains(&(i % nx)) && (ring..ny.saturating_sub(ring)).contains(&(i / nx));
    (0..v.len()).filter(|&i| !exclude[i] && inner(i)).map(|i| -v[i]).fold(0.0, f64::max)
}

/// Working pixel of scan pixel `i` (the last partial bins fold into the last whole ones).
fn full_to_bin(i: usize, nx: usize, bin: (usize, usize), bx: usize, by: usize) -> usize {
    let (c, r) = ((i % nx) / bin.0, (i / nx) / bin.1);
    r.min(by - 1) * bx + c.min(bx - 1)
}

/// Block means over `bin` pixels; columns and rows beyond the last whole block are dropped.
fn binned(v: &[f64], nx: usize, bin: (usize, usize), (bx, by): (usize, usize)) -> Vec<f64> {
    if bin == (1, 1) {
        return v.to_vec();
    }
    let mut out = vec![0.0; bx * by];
    for r in 0..by * bin.1 {
        for c in 0..bx * bin.0 {
            out[(r / bin.1) * bx + c / bin.0] += v[r * nx + c];
        }
    }
    let n = (bin.0 * bin.1) as f64;
    out.iter_mut().for_each(|x| *x /= n);
    out
}

/// Sign that makes features positive, and the mask of pixels beyond the threshold on that side.
fn polarity_and_mask(v: &[f64], exclude: Option<&[bool]>, p: &DetectParams) -> (f64, Vec<bool>) {
    let sigma = level::robust_sigma(v, exclude);
    let thr = p.threshold_sigma * sigma;
    let sign = match p.polarity {
        Polarity::Bump => 1.0,
        Polarity::Depression => -1.0,
        Polarity::Auto => {
            let up: f64 = v.iter().map(|x| (x - thr).max(0.0)).sum();
            let down: f64 = v.iter().map(|x| (-x - thr).max(0.0)).sum();
            if down > up { -1.0 } else { 1.0 }
        }
    };
    (sign, v.iter().map(|x| sign * x > thr).collect())
}
