//! Where the map looks: its focus and zoom, and the lab-nm bounds, centre and cursor step that
//! follow from them and the snapshot (no drawing here; the app and the map view both use it).

use crate::session::Snapshot;

/// What the map is centred on.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Focus {
    /// Everything known fits.
    #[default]
    Fit,
    /// Follows the active moiety.
    Moiety,
    /// A fixed point (after panning), lab nm.
    Point(f64, f64),
}

/// The map's view: focus and zoom.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapView {
    /// What is centred.
    pub focus: Focus,
    /// Magnification relative to the focus's natural span (1 = natural).
    pub zoom: f64,
    /// The fitted extent in use (centre, half-span; nm): kept while everything still fits, so the
    /// map does not rescale with every step of the moiety or every goal edited (see [`refit`]).
    pub fitted: Option<Fitted>,
}

impl Default for MapView {
    fn default() -> Self {
        Self {
            focus: Focus::Fit,
            zoom: 1.0,
            fitted: None,
        }
    }
}

/// A fitted extent: centre and half-span, nm.
pub type Fitted = ((f64, f64), f64);

/// The extent is kept until it is this many times larger than what the content needs.
const REFIT_SHRINK: f64 = 2.0;

/// Half-span around one moiety when following it, nm.
const MOIETY_HALF_SPAN_NM: f64 = 4.0;
/// Margin around everything when fitting, nm.
const FIT_MARGIN_NM: f64 = 1.5;

/// Axis-aligned bounds of the view, nm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// x range.
    pub x: [f64; 2],
    /// y range.
    pub y: [f64; 2],
}

/// Every point worth seeing when fitting the view.
fn content_points(s: &Snapshot) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = s
        .moieties
        .iter()
        .flat_map(|m| std::iter::once((m.pose.x, m.pose.y)).chain(m.goals.iter().copied()))
        .collect();
    pts.extend(s.adsorbates.iter().copied());
    pts.extend(s.tip_nm);
    if let Some(b) = &s.build {
        pts.extend(b.sites.iter().map(|x| x.at_nm).chain(b.links.iter().map(|l| l.0)));
    }
    if let Some(f) = &s.frame {
        pts.extend(frame_corners(f));
    }
    pts
}

/// The extent to fit after a new snapshot: `prev` while every point still lies inside it (a
/// margin of half of [`FIT_MARGIN_NM`] to spare) and it is not [`REFIT_SHRINK`] times too large;
/// otherwise the content's own extent with its half-span rounded up to a round value, so the
/// next few steps fit in it too.
pub fn refit(s: &Snapshot, prev: Option<Fitted>) -> Fitted {
    let (centre, need) = fit(s);
    if let Some(((cx, cy), half)) = prev {
        let inside = |p: &(f64, f64)| (p.0 - cx).abs().max((p.1 - cy).abs()) <= half - FIT_MARGIN_NM / 2.0;
        if half <= need * REFIT_SHRINK && content_points(s).iter().all(inside) {
            return ((cx, cy), half);
        }
    }
    (centre, round_up(need))
}

/// The smallest round value (1, 1.25, 1.5, 2, 2.5, 3, 4, 5, 6 or 8 × 10ⁿ) not below `x`: at
/// most a quarter more than `x`.
fn round_up(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(x.log10().floor());
    [1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0]
        .iter()
        .map(|m| p * m)
        .find(|v| *v >= x * (1.0 - 1e-12))
        .unwrap_or(x)
}

fn fit(s: &Snapshot) -> ((f64, f64), f64) {
    let pts = content_points(s);
    if pts.is_empty() {
        return ((0.0, 0.0), MOIETY_HALF_SPAN_NM);
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for (x, y) in pts {
        (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
    }
    let half = ((x1 - x0).max(y1 - y0) / 2.0 + FIT_MARGIN_NM).max(2.0);
    (((x0 + x1) / 2.0, (y0 + y1) / 2.0), half)
}

/// The centre of the view and its smaller half-span (zoom applied), nm.
fn centre_and_span(s: &Snapshot, view: MapView) -> ((f64, f64), f64) {
    let ((fx, fy), fit_half) = view.fitted.unwrap_or_else(|| fit(s));
    let (centre, half) = match view.focus {
        Focus::Fit => ((fx, fy), fit_half),
        Focus::Moiety => (s.moieties.get(s.active).map_or((fx, fy), |m| (m.pose.x, m.pose.y)), MOIETY_HALF_SPAN_NM),
        Focus::Point(x, y) => ((x, y), fit_half),
    };
    (centre, half / view.zoom)
}

/// The point the view is centred on, nm.
pub fn centre_of(s: &Snapshot, view: MapView) -> (f64, f64) {
    centre_and_span(s, view).0
}

/// The coarse cursor step for the current zoom: a round tenth of the half-span, nm.
pub fn cursor_step(s: &Snapshot, view: MapView) -> f64 {
    nice(centre_and_span(s, view).1 / 10.0)
}

/// The view bounds for an area of `cols` × `rows` cells (cells are about twice as tall as wide).
pub fn bounds(s: &Snapshot, view: MapView, cols: u16, rows: u16) -> Bounds {
    let ((cx, cy), half) = centre_and_span(s, view);
    let (w, h) = (f64::from(cols.max(1)), 2.0 * f64::from(rows.max(1)));
    let (hx, hy) = (half * (w / h).max(1.0), half * (h / w).max(1.0));
    Bounds {
        x: [cx - hx, cx + hx],
        y: [cy - hy, cy + hy],
    }
}

pub use crate::geom::nice;

/// The four corners of a scan frame, lab nm.
pub fn frame_corners(f: &crate::image::ScanFrame) -> [(f64, f64); 4] {
    let (hw, hh) = (f.size_nm.0 / 2.0, f.size_nm.1 / 2.0);
    [(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)].map(|v| {
        let (x, y) = crate::geom::rotate(v, f.angle_deg);
        (f.centre_nm.0 + x, f.centre_nm.1 + y)
    })
}
