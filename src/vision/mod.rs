//! Moiety detection in STM height maps, in physical units: levelling on the background, binning
//! to a working pixel set by the expected adsorbate size, thresholded regions split at
//! scale-normalised LoG blobs, and per feature position, apparent height, size, confidence and
//! (for anisotropic moieties) head-to-tail orientation. Method: docs/detection.md.

pub mod bench_cli;
pub mod benchmark;
pub mod blobs;
pub mod cli;
pub mod fit;
pub mod ghost;
pub mod level;
pub mod lm;
pub mod measure;
pub mod png_out;
pub mod prepare;
pub mod refine;
pub mod scenes;
pub mod score;
pub mod segment;
pub mod significance;
pub mod species;
pub mod split;
pub mod streak;

use crate::image::ScanImage;

/// Whether adsorbates appear above or below the background.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
pub enum Polarity {
    /// Decided per image from which tail of the height distribution is heavier.
    Auto,
    /// Protrusions.
    Bump,
    /// Depressions (e.g. an inverted Z channel).
    Depression,
}

/// The adsorbate the detector looks for: input.json's `moiety` (apparent size, nm).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Expected {
    /// Apparent extent along the molecule's axis, nm (= width for a round one).
    pub length_nm: f64,
    /// Apparent extent across it (diameter of a round adsorbate), nm.
    pub width_nm: f64,
    /// Round (an adatom): never an orientation, touching neighbours always split.
    pub isotropic: bool,
}

/// Detector settings.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectParams {
    /// Adsorbate polarity.
    pub polarity: Polarity,
    /// The expected adsorbate; sets the working pixel, blob scale and splitting rule.
    pub expected: Expected,
    /// Smallest accepted feature (equivalent diameter at the threshold), nm.
    pub min_size_nm: f64,
    /// Largest accepted feature, nm.
    pub max_size_nm: f64,
    /// Segmentation threshold above the levelled background, in noise σ (MAD estimate).
    pub threshold_sigma: f64,
    /// Expected number of pure-noise features accepted per scan: a feature's matched-filter peak
    /// must reach z = Φ⁻¹(1 − p / N) of that filter's noise σ, N the working pixels (`significance.rs`).
    pub false_alarms: f64,
    /// Alternatively a feature is accepted when its smoothed peak reaches this many σ: the
    /// shape-agnostic test for adsorbates the expected Gaussian does not match (a bright and
    /// dark pair, for one), which the matched filter averages away.
    pub min_peak_sigma: f64,
    /// Below this ratio of principal-axis lengths a feature counts as round (no orientation).
    pub min_elongation: f64,
    /// Gaussian smoothing (σ, nm) of the image used for segmentation; measurement uses the unsmoothed one.
    pub smooth_nm: f64,
}

impl Default for DetectParams {
    fn default() -> Self {
        let m = crate::config::input::MoietyFile::default();
        Self::for_moiety(m.length_nm, m.width_nm, m.isotropic)
    }
}

impl DetectParams {
    /// The settings for an expected moiety of `length_nm` × `width_nm` (input.json `moiety`):
    /// sizes accepted from 0.3 × its width to 5 nm (or 3.3 × its length when larger).
    pub fn for_moiety(length_nm: f64, width_nm: f64, isotropic: bool) -> Self {
        let (w, l) = (width_nm.min(length_nm), width_nm.max(length_nm));
        let l = if isotropic { w } else { l };
        Self {
            polarity: Polarity::Auto,
            expected: Expected {
                length_nm: l,
                width_nm: w,
                isotropic,
            },
            min_size_nm: 0.3 * w,
            max_size_nm: (3.3 * l).max(5.0),
            threshold_sigma: 4.0,
            false_alarms: 0.01,
            min_peak_sigma: 8.0,
            min_elongation: 1.2,
            smooth_nm: 0.1_f64.min(w / 6.0),
        }
    }

    /// The settings for input.json's moiety.
    pub fn for_input(m: &crate::config::input::MoietyFile) -> Self {
        Self::for_moiety(m.length_nm, m.width_nm, m.isotropic)
    }
}

/// One detected feature.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Detection {
    /// Position, lab frame, nm.
    pub x_nm: f64,
    /// Position, lab frame, nm.
    pub y_nm: f64,
    /// Position from the frame's lower-left corner along the frame's x, nm.
    pub frame_x_nm: f64,
    /// Position from the frame's lower-left corner along the frame's y, nm.
    pub frame_y_nm: f64,
    /// Apparent height above the levelled background, image units (negative for depressions).
    pub height: f64,
    /// Equivalent diameter of the thresholded region, nm.
    pub size_nm: f64,
    /// Head direction, degrees CCW from lab x in [−180, 180); `None` for round features.
    pub orientation_deg: Option<f64>,
    /// Cut by the frame border.
    pub edge: bool,
    /// In [0, 1]: peak signal-to-noise times how well the expected shape fits, halved at the edge.
    pub confidence: f64,
}

/// Everything one detection pass found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Report {
    /// The features.
    pub detections: Vec<Detection>,
    /// Scan lines where a streak (tip change) was found and repaired.
    pub streak_rows: Vec<usize>,
    /// Features were bumps (+1) or depressions (−1).
    pub sign: f64,
    /// A double tip: its ghosts were dropped from `detections`.
    pub ghost: Option<ghost::Ghost>,
}

/// How to read a feature's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// Orientation only when elongated enough (and the moiety is anisotropic).
    Auto,
    /// Never an orientation.
    Round,
    /// Always fit the two-lobe model.
    Elongated,
}

/// All features in the image.
pub fn detect_all(img: &ScanImage, p: &DetectParams) -> Vec<Detection> {
    detect(img, p, Shape::Auto).detections
}

/// The moiety nearest `expected` (lab nm) within `search_radius_nm`, with orientation read when !isotropic.
pub fn find_moiety(img: &ScanImage, expected: (f64, f64), search_radius_nm: f64, isotropic: bool, p: &DetectParams) -> Option<Detection> {
    let shape = if isotropic { Shape::Round } else { Shape::Elongated };
    let dist = |d: &Detection| (d.x_nm - expected.0).hypot(d.y_nm - expected.1);
    detect(img, p, shape)
        .detections
        .into_iter()
        .filter(|d| dist(d) <= search_radius_nm)
        .min_by(|a, b| dist(a).total_cmp(&dist(b)))
}

/// One detection pass: prepare, threshold, split at blobs, measure.
pub fn detect(img: &ScanImage, p: &DetectParams, shape: Shape) -> Report {
    let Some(prep) = prepare::prepare(img, p) else {
        return Report::default();
    };
    let (nx, ny) = (prep.nx, prep.ny);
    let thr = p.threshold_sigma * prep.sigma;
    let mut mask: Vec<bool> = prep.s.iter().map(|&x| x > thr).collect();
    add_faint(&mut mask, &prep.mf, prep.mf_floor, nx, ny);
    let background: Vec<bool> = mask.iter().map(|m| !m).collect();
    let e = &p.expected;
    let seeds = blobs::seeds(&prep.v, (nx, ny), prep.pix, e.width_nm / 3.5, &mask, &background, 0.6 * e.width_nm);
    let mut comps = segment::components(&mask, nx, ny);
    let mut owner = vec![usize::MAX; nx * ny];
    for (k, c) in comps.iter().enumerate() {
        c.iter().for_each(|&i| owner[i] = k);
    }
    let mut by_comp = vec![Vec::new(); comps.len()];
    for sd in seeds {
        by_comp[owner[sd.index]].push(sd);
    }
    split::join_lobes(&mut comps, &mut by_comp, &prep.s, nx, prep.pix, e);
    let regions: Vec<split::Region> = comps
        .into_iter()
        .zip(&by_comp)
        .flat_map(|(c, s)| split::split(c, s, &prep.s, nx, ny, prep.pix, e))
        .collect();
    let mut detections = measure::measure_all(img, &prep, &regions, p, shape);
    let ghost = ghost::reject(&mut detections, e);
    Report {
        detections,
        streak_rows: prep.streak_rows.clone(),
        sign: prep.sign,
        ghost,
    }
}

/// Adds to `mask` the regions where the matched filter passes the false-alarm `floor` but that
/// touch no region of the mask: faint adsorbates whose smoothed peak stays below the
/// segmentation threshold although the matched filter finds them significant. Regions the
/// mask already has keep their extent, so splitting and sizes are those of the threshold.
fn add_faint(mask: &mut [bool], mf: &[f64], floor: f64, nx: usize, ny: usize) {
    let strong: Vec<bool> = mf.iter().map(|&x| x >= floor).collect();
    for comp in segment::components(&strong, nx, ny) {
        if comp.iter().all(|&i| !mask[i]) {
            comp.iter().for_each(|&i| mask[i] = true);
        }
    }
}

pub use crate::geom::wrap_deg;
pub use species::{SpeciesProfile, check_distinguishable, detect_species};

#[cfg(test)]
mod species_tests;
#[cfg(test)]
mod tests;
