//! The overview a build images: a square frame around the structure, inside the safety area.

use crate::config::settings::Settings;
use crate::image::ScanFrame;

/// Margin of the overview around the structure, nm: room for the blocks and their detours.
const OVERVIEW_MARGIN_NM: f64 = 6.0;
/// Largest overview, pixels per side.
const MAX_OVERVIEW_PX: usize = 1024;

/// The overview frame around the structure, inside the safety area, at the pixel size of the
/// per-manipulation frames (so detection sees blocks the same way).
pub fn overview_frame(sites: &[(f64, f64)], settings: &Settings) -> ScanFrame {
    let [x0, y0, x1, y1] = settings.safety.area_nm;
    let (mut lo, mut hi) = ((f64::MAX, f64::MAX), (f64::MIN, f64::MIN));
    for s in sites {
        (lo.0, lo.1, hi.0, hi.1) = (lo.0.min(s.0), lo.1.min(s.1), hi.0.max(s.0), hi.1.max(s.1));
    }
    let side = ((hi.0 - lo.0).max(hi.1 - lo.1) + 2.0 * OVERVIEW_MARGIN_NM).min(x1 - x0).min(y1 - y0);
    let h = side / 2.0;
    let c = (((lo.0 + hi.0) / 2.0).clamp(x0 + h, x1 - h), ((lo.1 + hi.1) / 2.0).clamp(y0 + h, y1 - h));
    let im = &settings.imaging;
    let px_nm = im.frame_nm / im.pixels as f64;
    let pixels = ((side / px_nm).ceil() as usize).clamp(64, MAX_OVERVIEW_PX);
    ScanFrame::square(c, side, pixels)
}

/// [x0, y0, x1, y1] of a frame, shrunk by `inset` nm.
pub fn inner(f: &ScanFrame, inset: f64) -> [f64; 4] {
    let (cx, cy) = f.centre_nm;
    let h = f.size_nm.0.min(f.size_nm.1) / 2.0 - inset;
    [cx - h, cy - h, cx + h, cy + h]
}
