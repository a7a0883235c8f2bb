//! Measuring a region: filters (size, peak, single-line glitches), position (weighted centroid,
//! then a round-Gaussian fit with neighbours subtracted, or the two-lobe fit for an oriented
//! molecule), apparent height, size, orientation and confidence.

use super::fit::Lobes;
use super::found::{Detection, Shape};
use super::params::DetectParams;
use super::prepare::Prepared;
use super::refine::{Round, fit_round};
use super::split::Region;
use super::{fit, pair_fit, segment, split};
use crate::geom::wrap_deg;
use crate::image::ScanImage;

/// The peak SNR at which the confidence's signal term reaches 1 − 1/e.
const SNR_SCALE: f64 = 16.0;

/// A feature found by the matched filter alone must fit a Gaussian of at least this fraction of the expected σ.
const MIN_SIGMA_RATIO: f64 = 0.5;

/// A measured region before deblending.
struct Found {
    det: Detection,
    /// The centroid, the start of every round fit.
    start: (f64, f64),
    /// Round fit, for round features.
    round: Option<Round>,
    /// Signal-to-noise factor of the confidence.
    snr_term: f64,
    /// Two-lobe fit (or the guess it started from, when it failed), for oriented features.
    lobes: Option<Lobes>,
    /// The region measured.
    region: usize,
}

/// Measures every region; round features are fitted twice, the second time with the fitted
/// neighbours subtracted.
pub fn measure_all(img: &ScanImage, prep: &Prepared, regions: &[Region], p: &DetectParams, shape: Shape) -> Vec<Detection> {
    let mut found: Vec<Found> = regions.iter().enumerate().filter_map(|(k, r)| measure(prep, k, r, p, shape)).collect();
    if p.cut_pairs {
        refit_pairs(prep, regions, &mut found);
    }
    let fits: Vec<Option<Round>> = found.iter().map(|f| f.round).collect();
    for (k, f) in found.iter_mut().enumerate() {
        if f.round.is_some() {
            let others: Vec<Round> = fits.iter().enumerate().filter(|(j, _)| *j != k).filter_map(|(_, r)| *r).collect();
            f.round = round_fit(prep, f.start, p, &others).or(f.round);
        }
    }
    found.into_iter().map(|f| finish(img, f, p)).collect()
}

fn finish(img: &ScanImage, mut f: Found, p: &DetectParams) -> Detection {
    let d = &mut f.det;
    if let Some(r) = f.round {
        (d.frame_x_nm, d.frame_y_nm) = r.centre;
        let sigma0 = p.expected.width_nm / 3.5;
        let size_fit = if p.expected.isotropic {
            (-(r.sigma / sigma0).ln().powi(2) / (2.0 * 0.5f64.powi(2))).exp()
        } else {
            1.0
        };
        d.confidence = f.snr_term * (0.5 + 0.5 * r.r2) * size_fit;
    }
    if d.edge {
        d.confidence *= 0.5;
    }
    (d.x_nm, d.y_nm) = img.frame.to_lab(d.frame_x_nm, d.frame_y_nm);
    d.orientation_deg = d.orientation_deg.map(|t| wrap_deg(t + img.frame.angle_deg));
    f.det
}

fn measure(prep: &Prepared, index: usize, region: &Region, p: &DetectParams, shape: Shape) -> Option<Found> {
    let comp = &region.pixels;
    let (nx, ny) = (prep.nx, prep.ny);
    let (px, py) = prep.pix;
    let size_nm = 2.0 * (comp.len() as f64 * px * py / std::f64::consts::PI).sqrt();
    let peak = comp.iter().map(|&i| prep.s[i]).fold(f64::MIN, f64::max);
    let mf_peak = comp.iter().map(|&i| prep.mf[i]).fold(f64::MIN, f64::max);
    if size_nm < p.min_size_nm || size_nm > p.max_size_nm || (mf_peak < prep.mf_floor && peak < p.min_peak_sigma * prep.sigma) {
        return None;
    }
    let m = Moments::of(comp.iter().map(|&i| (prep.centre(i), prep.v[i].max(0.0))));
    // A single bright scan line (tip glitch, turnaround row) is narrower than any adsorbate.
    // A pixel is a square, not a point: its own variance a²/12 counts, or an adsorbate two
    // coarse pixels across would have no width at all.
    let own = px.max(py).powi(2) / 12.0;
    if (m.axes().1 + own).sqrt() < p.min_size_nm / 6.0 {
        return None;
    }
    let elongated = match shape {
        Shape::Round => false,
        Shape::Elongated => true,
        Shape::Auto => !p.expected.isotropic && m.elongation() >= p.min_elongation,
    };
    let snr = peak / prep.sigma;
    let snr_term = 1.0 - (-snr / SNR_SCALE).exp();
    let lone = round_fit(prep, m.centre, p, &[]);
    // Found by the matched filter alone, a feature must be what that filter assumes: a round
    // fit of at least half the expected σ. Else it is a point defect, a standing-wave maximum
    // or an edge glitch, significant but not the adsorbate looked for.
    // Only where the working pixel resolves the width (σ₀ ≥ 2 pixels): on coarser pixels a
    // true atom's fitted width is too noisy to test.
    let sigma0 = p.expected.width_nm / 3.5;
    let resolved = sigma0 >= 2.0 * px.max(py);
    let template = !resolved || lone.is_some_and(|r| r.sigma >= MIN_SIGMA_RATIO * sigma0);
    if peak < p.min_peak_sigma * prep.sigma && !template {
        return None;
    }
    let (centre, theta, r2, round, lobes) = if elongated {
        let (c, t, r2, l) = orient(prep, comp, &m, peak);
        (c, t, r2, None, l)
    } else {
        (m.centre, None, 1.0, lone, None)
    };
    Some(Found {
        det: Detection {
            x_nm: 0.0,
            y_nm: 0.0,
            frame_x_nm: centre.0,
            frame_y_nm: centre.1,
            height: prep.sign * peak,
            size_nm,
            orientation_deg: theta.map(f64::to_degrees),
            edge: segment::touches_border(comp, nx, ny),
            confidence: snr_term * (0.5 + 0.5 * r2),
        },
        start: m.centre,
        round,
        snr_term,
        lobes,
        region: index,
    })
}

/// The two regions of one split component (`Region::pair`) refitted as one pair of molecules
/// on their joined pixels grown by 3: apart, each fit takes in the other's near lobe. Started
/// from the two regions' own fits and again from a 2-means cut of the joined pixels (the
/// watershed's cut can leave one molecule's lobe with the other); the better fit is taken,
/// unless it moves a centre farther than its start allows.
fn refit_pairs(prep: &Prepared, regions: &[Region], found: &mut [Found]) {
    let nx = prep.nx;
    for k in 0..found.len() {
        let Some(id) = regions[found[k].region].pair else { continue };
        let Some(j) = (k + 1..found.len()).find(|&j| regions[found[j].region].pair == Some(id)) else {
            continue;
        };
        let pixels = |f: &Found| &regions[f.region].pixels;
        let joined: Vec<usize> = pixels(&found[k]).iter().chain(pixels(&found[j])).copied().collect();
        let samples = samples_around(prep, &joined);
        let start = |f: usize| found[f].lobes.or_else(|| start_of(prep, pixels(&found[f])));
        let (Some(a), Some(b)) = (start(k), start(j)) else { continue };
        let own = [a, b];
        let mut starts = vec![own];
        if let Some((a, b)) = split::bisect(&joined, &prep.s, nx, prep.pix)
            && let (Some(a), Some(b)) = (start_of(prep, &a), start_of(prep, &b))
        {
            starts.push([a, b]);
        }
        let near = |f: &Lobes, o: &Lobes| (f.centre.0 - o.centre.0).hypot(f.centre.1 - o.centre.1) < 2.0 * o.half_sep.max(0.1) + 0.1;
        let best = starts
            .iter()
            .filter_map(|[a, b]| {
                let (fa, fb) = pair_fit::fit_pair(&samples, a, b)?;
                (near(&fa, a) && near(&fb, b) && fa.amps.0 > 0.0 && fb.amps.0 > 0.0).then_some((fa, fb))
            })
            .max_by(|x, y| x.0.r2.total_cmp(&y.0.r2));
        let Some((fa, fb)) = best else { continue };
        // The 2-means start may have swapped the two: the results go to the regions so that
        // both move least from their own starts.
        let d = |l: &Lobes, o: &Lobes| (l.centre.0 - o.centre.0).hypot(l.centre.1 - o.centre.1);
        let (fa, fb) = if d(&fa, &own[0]) + d(&fb, &own[1]) <= d(&fb, &own[0]) + d(&fa, &own[1]) {
            (fa, fb)
        } else {
            (fb, fa)
        };
        for (f, l) in [(k, fa), (j, fb)] {
            let d = &mut found[f].det;
            (d.frame_x_nm, d.frame_y_nm) = l.centre;
            d.orientation_deg = Some(l.theta.to_degrees());
            d.confidence = found[f].snr_term * (0.5 + 0.5 * l.r2);
            found[f].lobes = Some(l);
            found[f].round = None;
        }
    }
}

/// The two-lobe start of a region from its moments (the one `orient` fits from).
fn start_of(prep: &Prepared, pixels: &[usize]) -> Option<Lobes> {
    let m = Moments::of(pixels.iter().map(|&i| (prep.centre(i), prep.v[i].max(0.0))));
    let peak = pixels.iter().map(|&i| prep.v[i]).fold(0.0, f64::max);
    let (l1, l2, axis) = m.axes();
    let guess = [m.centre.0, m.centre.1, axis, 0.7 * l1.sqrt(), 0.6 * l1.sqrt(), l2.sqrt(), peak, peak, 0.0];
    fit::lobes(guess, 0.0)
}

/// A round Gaussian fitted within 0.75 × the expected width of `start`, the `others` subtracted.
fn round_fit(prep: &Prepared, start: (f64, f64), p: &DetectParams, others: &[Round]) -> Option<Round> {
    let w = p.expected.width_nm;
    let radius = 0.75 * w;
    let near: Vec<&Round> = others
        .iter()
        .filter(|o| (o.centre.0 - start.0).hypot(o.centre.1 - start.1) < radius + 4.0 * o.sigma)
        .collect();
    let samples: Vec<(f64, f64, f64)> = window(prep, start, radius)
        .map(|i| {
            let (x, y) = prep.centre(i);
            (x, y, prep.v[i] - near.iter().map(|o| o.at(x, y)).sum::<f64>())
        })
        .collect();
    let amp = samples.iter().map(|s| s.2).fold(0.0, f64::max);
    fit_round(&samples, start, w / 3.5, amp, 0.5 * w)
}

/// Working pixels within `radius` (nm) of a frame point.
fn window(prep: &Prepared, c: (f64, f64), radius: f64) -> impl Iterator<Item = usize> + '_ {
    let lo = |v: f64, p: f64| ((v - radius) / p).floor().max(0.0) as usize;
    let hi = |v: f64, p: f64, n: usize| (((v + radius) / p).ceil().max(0.0) as usize).min(n);
    let (c0, c1) = (lo(c.0, prep.pix.0), hi(c.0, prep.pix.0, prep.nx));
    let (r0, r1) = (lo(c.1, prep.pix.1), hi(c.1, prep.pix.1, prep.ny));
    (r0..r1.max(r0))
        .flat_map(move |r| (c0..c1.max(c0)).map(move |col| r * prep.nx + col))
        .filter(move |&i| {
            let (x, y) = prep.centre(i);
            (x - c.0).hypot(y - c.1) <= radius
        })
}

/// Centre, head direction (frame radians) and fit quality of an elongated feature from the
/// two-lobe fit; falls back to moments, with the head on the side of the brightest pixel.
/// Last the fit, or the moments' guess where it failed: a joint fit's start.
fn orient(prep: &Prepared, comp: &[usize], m: &Moments, peak: f64) -> ((f64, f64), Option<f64>, f64, Option<Lobes>) {
    let samples = samples_around(prep, comp);
    let (l1, l2, axis) = m.axes();
    let fitted = fit::fit_lobes(&samples, m.centre, axis, 0.7 * l1.sqrt(), 0.6 * l1.sqrt(), l2.sqrt(), peak);
    let moved = |c: (f64, f64)| (c.0 - m.centre.0).hypot(c.1 - m.centre.1);
    match fitted {
        Some(f) if moved(f.centre) < 2.0 * l1.sqrt() + 0.1 && f.amps.0 > 0.0 => (f.centre, Some(f.theta), f.r2, Some(f)),
        _ => {
            let &top = comp
                .iter()
                .max_by(|&&a, &&b| prep.v[a].total_cmp(&prep.v[b]))
                .expect("components are non-empty");
            let (tx, ty) = prep.centre(top);
            let ahead = (tx - m.centre.0) * axis.cos() + (ty - m.centre.1) * axis.sin() >= 0.0;
            (
                m.centre,
                Some(if ahead { axis } else { axis + std::f64::consts::PI }),
                0.0,
                start_of(prep, comp),
            )
        }
    }
}

/// The working pixels of a region grown by 3, as (x, y, value): what a two-lobe fit reads.
fn samples_around(prep: &Prepared, pixels: &[usize]) -> Vec<(f64, f64, f64)> {
    let (nx, ny) = (prep.nx, prep.ny);
    let grown = segment::dilate(&mask_of(pixels, nx * ny), nx, ny, 3);
    (0..nx * ny)
        .filter(|&i| grown[i])
        .map(|i| {
            let (x, y) = prep.centre(i);
            (x, y, prep.v[i])
        })
        .collect()
}

fn mask_of(comp: &[usize], n: usize) -> Vec<bool> {
    let mut mask = vec![false; n];
    comp.iter().for_each(|&i| mask[i] = true);
    mask
}

/// Weighted centroid and second central moments (nm²).
struct Moments {
    centre: (f64, f64),
    cov: [f64; 3],
}

impl Moments {
    fn of(points: impl Iterator<Item = ((f64, f64), f64)> + Clone) -> Self {
        let (mut w, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for ((x, y), v) in points.clone() {
            w += v;
            sx += v * x;
            sy += v * y;
        }
        let w = w.max(1e-300);
        let (cx, cy) = (sx / w, sy / w);
        let mut cov = [0.0; 3];
        for ((x, y), v) in points {
            cov[0] += v * (x - cx).powi(2);
            cov[1] += v * (x - cx) * (y - cy);
            cov[2] += v * (y - cy).powi(2);
        }
        Self {
            centre: (cx, cy),
            cov: cov.map(|c| c / w),
        }
    }

    /// Major and minor variances and the major-axis angle (radians).
    fn axes(&self) -> (f64, f64, f64) {
        let [a, b, c] = self.cov;
        let mean = 0.5 * (a + c);
        let r = (0.25 * (a - c).powi(2) + b * b).sqrt();
        ((mean + r).max(1e-12), (mean - r).max(1e-12), 0.5 * (2.0 * b).atan2(a - c))
    }

    /// Ratio of principal-axis lengths (≥ 1).
    fn elongation(&self) -> f64 {
        let (l1, l2, _) = self.axes();
        (l1 / l2).sqrt()
    }
}
