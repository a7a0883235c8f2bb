//! One detection pass: prepare, threshold, split at blobs, measure, drop a double tip's ghosts.

use super::found::{Detection, Report, Shape};
use super::params::DetectParams;
use super::{blobs, ghost, measure, prepare, segment, split};
use crate::image::ScanImage;

/// All features in the image.
pub fn detect_all(img: &ScanImage, p: &DetectParams) -> Vec<Detection> {
    detect(img, p, Shape::Auto).detections
}

/// The moiety nearest `expected` (lab nm) within `search_radius_nm`, with orientation read when !isotropic.
pub fn find_moiety(img: &ScanImage, expected: (f64, f64), search_radius_nm: f64, isotropic: bool, p: &DetectParams) -> Option<Detection> {
    find_moiety_apart(img, expected, search_radius_nm, isotropic, p, &[])
}

/// A detection this close to a known neighbour is that neighbour, nm: two moieties cannot
/// overlap, so the moving one is never there.
pub const NEIGHBOUR_NM: f64 = 0.5;

/// [`find_moiety`] that passes over the detections within [`NEIGHBOUR_NM`] of `neighbours`
/// (lab nm: the other blocks of a build), so the nearest feature is not taken for the moving
/// block when it is a neighbour.
pub fn find_moiety_apart(
    img: &ScanImage,
    expected: (f64, f64),
    search_radius_nm: f64,
    isotropic: bool,
    p: &DetectParams,
    neighbours: &[(f64, f64)],
) -> Option<Detection> {
    let shape = if isotropic { Shape::Round } else { Shape::Elongated };
    let dist = |d: &Detection| (d.x_nm - expected.0).hypot(d.y_nm - expected.1);
    let free = |d: &Detection| neighbours.iter().all(|n| (d.x_nm - n.0).hypot(d.y_nm - n.1) >= NEIGHBOUR_NM);
    detect(img, p, shape)
        .detections
        .into_iter()
        .filter(|d| dist(d) <= search_radius_nm && free(d))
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
    let regions = if p.cut_pairs {
        split::cut_pairs(regions, &prep.s, nx, prep.pix, e)
    } else {
        regions
    };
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
