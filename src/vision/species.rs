//! Telling species apart in one image (mixed builds: adatoms and molecules): one detection pass
//! with the largest species' parameters finds every adsorbate once, a detection no species
//! explains (an adatom joined to a molecule) is split, each is classified by its apparent length
//! and width (the 20 %-of-peak contour) against each species' moiety, and measured again with
//! its own species' parameters. Method and figures: docs/detection.md "Species".

use super::found::Detection;
use super::params::DetectParams;
use super::pipeline::detect_all;
use super::prepare::{Prepared, prepare};
use crate::config::input::MoietyFile;
use crate::image::ScanImage;

/// What one species looks like in an image: input.json's `moiety`, named.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeciesProfile {
    /// The species' name (for messages).
    pub name: String,
    /// Apparent extent along the axis, nm.
    pub length_nm: f64,
    /// Apparent extent across it, nm.
    pub width_nm: f64,
    /// Round (an adatom): no orientation.
    pub isotropic: bool,
}

/// Two species closer than this in log size, √(ln²(L₁/L₂) + ln²(W₁/W₂)), are refused: at the
/// default noise the measured log size scatters by ≤ 0.03 and is biased by +0.01 … +0.12 (the
/// same sign for every species), so the midpoint of two species 0.3 apart stays ≥ 1 bias
/// spread plus 3 scatter widths from either (measured: docs/detection.md "Species").
pub const MIN_SEPARATION: f64 = 0.3;

/// The contour (fraction of the peak) the apparent size refers to (docs/detection.md).
const CONTOUR: f64 = 0.2;

impl SpeciesProfile {
    /// The profile of the species `name` whose input.json has moiety `m`.
    pub fn of(name: &str, m: &MoietyFile) -> Self {
        Self {
            name: name.to_string(),
            length_nm: m.length_nm,
            width_nm: m.width_nm,
            isotropic: m.isotropic,
        }
    }

    /// (length, width) as seen in an image: length ≥ width, a round one's both its width.
    pub fn axes(&self) -> (f64, f64) {
        let (w, l) = (self.width_nm.min(self.length_nm), self.width_nm.max(self.length_nm));
        if self.isotropic { (w, w) } else { (l, w) }
    }

    /// The detector settings of this species alone.
    pub fn params(&self) -> DetectParams {
        DetectParams::for_moiety(self.length_nm, self.width_nm, self.isotropic)
    }

    /// Distance in log size to a measured (length, width), or to another profile's axes.
    pub fn distance(&self, (l, w): (f64, f64)) -> f64 {
        let (pl, pw) = self.axes();
        (l / pl).ln().hypot((w / pw).ln())
    }

    fn describe(&self) -> String {
        let (l, w) = self.axes();
        let shape = if self.isotropic { "round" } else { "oriented" };
        format!("`{}` ({l:.2} × {w:.2} nm, {shape})", self.name)
    }
}

/// Refuses species that detection cannot tell apart: one line naming both and what is needed.
pub fn check_distinguishable(profiles: &[SpeciesProfile]) -> Result<(), String> {
    for (i, a) in profiles.iter().enumerate() {
        for b in &profiles[i + 1..] {
            let d = a.distance(b.axes());
            if d.is_nan() || d < MIN_SEPARATION {
                return Err(format!(
                    "species {} and {} look alike to detection (log-size distance {d:.2}): their moiety length_nm or width_nm must differ by at least {:.0} % (distance ≥ {MIN_SEPARATION})",
                    a.describe(),
                    b.describe(),
                    100.0 * (MIN_SEPARATION.exp() - 1.0)
                ));
            }
        }
    }
    Ok(())
}

/// Every adsorbate in the image, each with the index of its species in `profiles`. One
/// profile: exactly `detect_all` with its parameters, all labelled 0.
pub fn detect_species(img: &ScanImage, profiles: &[SpeciesProfile]) -> Vec<(Detection, usize)> {
    match profiles {
        [] => Vec::new(),
        [one] => detect_all(img, &one.params()).into_iter().map(|d| (d, 0)).collect(),
        _ => detect_mixed(img, profiles),
    }
}

/// Several species: find with the largest, split what no species explains, classify by
/// apparent size, re-measure per species.
fn detect_mixed(img: &ScanImage, profiles: &[SpeciesProfile]) -> Vec<(Detection, usize)> {
    let fine = (0..profiles.len())
        .min_by(|&a, &b| profiles[a].axes().1.total_cmp(&profiles[b].axes().1))
        .expect("several profiles");
    let Some(sizer) = Sizer::new(img, profiles, fine) else {
        return Vec::new();
    };
    // Joined adsorbates are split here, by species, not by the one-species pair cut.
    let params = |p: &SpeciesProfile| DetectParams {
        cut_pairs: false,
        ..p.params()
    };
    let own: Vec<Vec<Detection>> = profiles.iter().map(|p| detect_all(img, &params(p))).collect();
    let mut items: Vec<(Detection, bool)> = own[finder(profiles)].iter().map(|d| (d.clone(), false)).collect();
    // Features finer than any species (lobes, an adatom on a molecule's flank): what a joined
    // detection is split into.
    let w = 0.6 * profiles[fine].axes().1;
    let parts = detect_all(img, &DetectParams::for_moiety(w, w, true));
    let big = finder(profiles);
    let mut labels = vec![big; items.len()];
    let mut k = 0;
    while k < items.len() {
        let seats = seats(img, &items, &labels, profiles);
        // Suspect: no species fits it (split when both parts fit one), or, as found, the finest
        // species' pass saw two there (split when both parts fit better than the whole).
        let misfit = sizer.misfit(profiles, &seats, k).unwrap_or(0.0);
        let bound = if misfit > MIN_SEPARATION {
            Some(MIN_SEPARATION)
        } else {
            (!items[k].1 && in_cell(&seats, k, &own[fine], sizer.reach).len() >= 2).then_some(misfit)
        };
        if let Some(bound) = bound
            && let Some((rest, part)) = split_off(img, &sizer, (&items, &labels), k, (&parts, fine), profiles, bound)
        {
            items[k] = (rest, true);
            items.push((part, true));
            labels.push(fine);
        } else {
            k += 1;
        }
    }
    // Each pixel goes to the adsorbate whose expected shape is highest there, so the
    // labels set the shapes: twice, from the largest species' shape for all.
    for _ in 0..2 {
        let seats = seats(img, &items, &labels, profiles);
        labels = (0..items.len())
            .map(|k| sizer.apparent(&seats, k).map_or(big, |a| nearest(profiles, a)))
            .collect();
    }
    (0..items.len())
        .map(|k| {
            let label = labels[k];
            let (d, split) = items[k].clone();
            let d = if split { d } else { remeasure(d, &profiles[label], &own[label]) };
            (round_if(d, &profiles[label]), label)
        })
        .collect()
}

fn seats(img: &ScanImage, items: &[(Detection, bool)], labels: &[usize], profiles: &[SpeciesProfile]) -> Vec<Seat> {
    let angle = img.frame.angle_deg;
    items.iter().zip(labels).map(|((d, _), &k)| Seat::of(d, &profiles[k], angle)).collect()
}

/// Where an adsorbate is and how it is expected to look, to share pixels among neighbours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seat {
    /// Centre, frame nm.
    pub centre: (f64, f64),
    /// Peak height (magnitude), image units.
    pub height: f64,
    /// The Gaussian σ of its species along and across its axis, (L / 3.5, W / 3.5), nm.
    pub sigma: (f64, f64),
    /// Its axis in the frame, radians (0 for a round one).
    pub axis: f64,
}

impl Seat {
    /// The seat of detection `d` taken as species `p`, in a frame rotated by `frame_angle_deg`.
    pub fn of(d: &Detection, p: &SpeciesProfile, frame_angle_deg: f64) -> Self {
        let (l, w) = p.axes();
        let axis = match d.orientation_deg {
            Some(o) if !p.isotropic => (o - frame_angle_deg).to_radians(),
            _ => 0.0,
        };
        let sigma = if p.isotropic || d.orientation_deg.is_none() {
            ((l * w).sqrt() / 3.5, (l * w).sqrt() / 3.5)
        } else {
            (l / 3.5, w / 3.5)
        };
        Self {
            centre: (d.frame_x_nm, d.frame_y_nm),
            height: d.height.abs().max(1e-300),
            sigma,
            axis,
        }
    }

    /// ln of its expected height at a frame point.
    fn weight(&self, x: f64, y: f64) -> f64 {
        let (dx, dy) = (x - self.centre.0, y - self.centre.1);
        let (s, c) = self.axis.sin_cos();
        let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
        self.height.ln() - 0.5 * ((u / self.sigma.0).powi(2) + (v / self.sigma.1).powi(2))
    }
}

/// A detection that no species explains (two touching adsorbates the largest species' pass
/// joined) split in two: one feature finer than any species, and the rest of those in its
/// region; the split whose parts both match a species within `bound` (log size), best total
/// match first. The rest's centre is its features' mean, its orientation towards the
/// brightest.
fn split_off(
    img: &ScanImage,
    sizer: &Sizer,
    (items, labels): (&[(Detection, bool)], &[usize]),
    k: usize,
    (fine, fine_k): (&[Detection], usize),
    profiles: &[SpeciesProfile],
    bound: f64,
) -> Option<(Detection, Detection)> {
    let reach = sizer.reach;
    let seats = seats(img, items, labels, profiles);
    let parts = in_cell(&seats, k, fine, reach);
    if parts.len() < 2 {
        return None;
    }
    let mut best: Option<(f64, Detection, Detection)> = None;
    for (j, part) in parts.iter().enumerate() {
        let rest: Vec<&Detection> = parts.iter().enumerate().filter(|(i, _)| *i != j).map(|(_, d)| *d).collect();
        let joined = joined(img, &items[k].0, &rest);
        let mut trial = seats.clone();
        trial[k] = Seat::of(&joined, &profiles[labels[k]], img.frame.angle_deg);
        trial.push(Seat::of(part, &profiles[fine_k], img.frame.angle_deg));
        if let (Some(a), Some(b)) = (sizer.misfit(profiles, &trial, k), sizer.misfit(profiles, &trial, trial.len() - 1))
            && a.max(b) <= bound
            && best.as_ref().is_none_or(|x| a + b < x.0)
        {
            best = Some((a + b, joined, (*part).clone()));
        }
    }
    best.map(|(_, a, b)| (a, b))
}

/// The features within `reach` of seat `k` and nearer to it than to any other seat.
fn in_cell<'a>(seats: &[Seat], k: usize, features: &'a [Detection], reach: f64) -> Vec<&'a Detection> {
    let dist = |d: &Detection, c: (f64, f64)| (d.frame_x_nm - c.0).hypot(d.frame_y_nm - c.1);
    features
        .iter()
        .filter(|d| {
            let r = dist(d, seats[k].centre);
            r <= reach && seats.iter().all(|o| dist(d, o.centre) >= r)
        })
        .collect()
}

/// One adsorbate made of several features: centred on their mean, oriented towards the
/// brightest, as high as the highest.
fn joined(img: &ScanImage, template: &Detection, features: &[&Detection]) -> Detection {
    let n = features.len() as f64;
    let (x, y) = (
        features.iter().map(|d| d.frame_x_nm).sum::<f64>() / n,
        features.iter().map(|d| d.frame_y_nm).sum::<f64>() / n,
    );
    let top = features
        .iter()
        .max_by(|a, b| a.height.abs().total_cmp(&b.height.abs()))
        .expect("features");
    let lab = img.frame.to_lab(x, y);
    let (tx, ty) = (top.x_nm - lab.0, top.y_nm - lab.1);
    Detection {
        x_nm: lab.0,
        y_nm: lab.1,
        frame_x_nm: x,
        frame_y_nm: y,
        height: top.height,
        orientation_deg: (features.len() >= 2).then(|| ty.atan2(tx).to_degrees()),
        ..template.clone()
    }
}

/// The profile whose pass finds every adsorbate once: the longest (an oriented one on a tie),
/// so a multi-lobed molecule is joined, and a smaller round adatom is still above its size floor.
fn finder(profiles: &[SpeciesProfile]) -> usize {
    let key = |p: &SpeciesProfile| (p.axes().0 * p.axes().1, !p.isotropic);
    (0..profiles.len())
        .max_by(|&a, &b| {
            let (ka, kb) = (key(&profiles[a]), key(&profiles[b]));
            ka.0.total_cmp(&kb.0).then(ka.1.cmp(&kb.1)).then(b.cmp(&a))
        })
        .expect("several profiles")
}

/// The profile nearest a measured (length, width) in log size.
pub fn nearest(profiles: &[SpeciesProfile], measured: (f64, f64)) -> usize {
    (0..profiles.len())
        .min_by(|&a, &b| profiles[a].distance(measured).total_cmp(&profiles[b].distance(measured)))
        .expect("at least one profile")
}

/// The same adsorbate as its own species' pass measured it (position, orientation, confidence
/// with that species' model), if that pass found it within half its width; else as found.
fn remeasure(d: Detection, p: &SpeciesProfile, own: &[Detection]) -> Detection {
    let dist = |o: &Detection| (o.frame_x_nm - d.frame_x_nm).hypot(o.frame_y_nm - d.frame_y_nm);
    own.iter()
        .filter(|o| dist(o) <= 0.5 * p.axes().1)
        .min_by(|a, b| dist(a).total_cmp(&dist(b)))
        .cloned()
        .unwrap_or(d)
}

/// A round species has no orientation.
fn round_if(mut d: Detection, p: &SpeciesProfile) -> Detection {
    if p.isotropic {
        d.orientation_deg = None;
    }
    d
}

/// The image prepared (with the finest species' parameters) for measuring apparent sizes.
pub struct Sizer {
    prep: Prepared,
    smooth_nm: f64,
    /// How far from its centre an adsorbate's region may reach: the longest species' length, nm.
    pub reach: f64,
}

impl Sizer {
    /// Prepares `img` with the parameters of `profiles[fine]`; `None` if too small.
    pub fn new(img: &ScanImage, profiles: &[SpeciesProfile], fine: usize) -> Option<Self> {
        let p = profiles[fine].params();
        Some(Self {
            prep: prepare(img, &p)?,
            smooth_nm: p.smooth_nm,
            reach: profiles.iter().map(|p| p.axes().0).fold(0.0, f64::max),
        })
    }

    /// Log-size distance of adsorbate `k` to the species nearest it.
    fn misfit(&self, profiles: &[SpeciesProfile], seats: &[Seat], k: usize) -> Option<f64> {
        self.apparent(seats, k).map(|a| profiles[nearest(profiles, a)].distance(a))
    }

    /// Apparent (length, width) of detection `k`, nm: 4 × the principal spreads of the region at
    /// or above 20 % of its peak that is connected to the peak, within `reach` of its centre and
    /// where its expected shape is higher than any neighbour's (a neighbour's skirt is not its own). For a
    /// Gaussian the 20 % contour is 3.6 σ across, the apparent size's definition; for a filled
    /// ellipse 4 × the spread is the axis length.
    pub fn apparent(&self, seats: &[Seat], k: usize) -> Option<(f64, f64)> {
        let (prep, reach) = (&self.prep, self.reach);
        let c = seats[k].centre;
        let mine = |i: usize| {
            let (x, y) = prep.centre(i);
            let own = seats[k].weight(x, y);
            (x - c.0).hypot(y - c.1) <= reach && seats.iter().all(|o| o.weight(x, y) <= own)
        };
        let top = peak_near(prep, c, 0.25 * reach)?;
        let floor = CONTOUR * prep.s[top];
        if floor <= 0.0 {
            return None;
        }
        let mut seen = vec![false; prep.nx * prep.ny];
        let (mut stack, mut pts) = (vec![top], Vec::new());
        seen[top] = true;
        while let Some(i) = stack.pop() {
            pts.push(prep.centre(i));
            for j in super::segment::neighbours(i, prep.nx, prep.ny, 1) {
                if !seen[j] && prep.s[j] >= floor && mine(j) {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        let (major, minor) = spreads(&pts, prep.pix);
        // The contour is drawn on the smoothed image: take the smoothing's share out, as for a
        // Gaussian (whose 20 % contour is 3.59 × √(σ² + σ_s²) across).
        let blur = (3.59 * self.smooth_nm).powi(2);
        let size = |s: f64| ((4.0 * s).powi(2) - blur).max(0.25 * (4.0 * s).powi(2)).sqrt();
        Some((size(major), size(minor)))
    }
}

/// The highest smoothed pixel within `radius` of a frame point.
fn peak_near(prep: &Prepared, c: (f64, f64), radius: f64) -> Option<usize> {
    let r = radius.max(prep.pix.0.max(prep.pix.1));
    let span = |v: f64, p: f64, n: usize| {
        let lo = ((v - r) / p).floor().max(0.0) as usize;
        (lo, (((v + r) / p).ceil().max(0.0) as usize).min(n))
    };
    let ((c0, c1), (r0, r1)) = (span(c.0, prep.pix.0, prep.nx), span(c.1, prep.pix.1, prep.ny));
    (r0..r1)
        .flat_map(|row| (c0..c1).map(move |col| row * prep.nx + col))
        .filter(|&i| {
            let (x, y) = prep.centre(i);
            (x - c.0).hypot(y - c.1) <= r
        })
        .max_by(|&a, &b| prep.s[a].total_cmp(&prep.s[b]))
}

/// Major and minor standard deviations of a set of pixel centres (each a square of `pix`).
fn spreads(pts: &[(f64, f64)], pix: (f64, f64)) -> (f64, f64) {
    let n = pts.len().max(1) as f64;
    let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
    let own = (pix.0 * pix.0 + pix.1 * pix.1) / 24.0;
    let (mut a, mut b, mut c) = (own, 0.0, own);
    for (x, y) in pts {
        a += (x - mx).powi(2) / n;
        b += (x - mx) * (y - my) / n;
        c += (y - my).powi(2) / n;
    }
    let (mean, r) = (0.5 * (a + c), (0.25 * (a - c).powi(2) + b * b).sqrt());
    ((mean + r).sqrt(), (mean - r).max(0.0).sqrt())
}
