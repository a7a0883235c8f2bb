//! Finding the moiety again after a manipulation with `[imaging] strategy = "local"`: which
//! frames to scan, in order, and what one detection in a frame means. The session scans them on
//! the instrument; the bench renders them to count their instrument time. Pure: no instrument.
//!
//! The order: a frame of `local_frame_nm` at `local_pixel_nm` where the moiety is expected; where
//! it touches that frame's edge, a second one around it; where it is not in the frame, one of
//! `frame_nm` at the same pixels between the expectation and where the moiety was. After that,
//! or for a confidence below `min_confidence`, the caller images the full frame.

use super::found::Detection;
use super::params::Expected;
use crate::config::imaging::ImagingSettings;
use crate::image::ScanFrame;

/// A frame to scan: a square of `side_nm` around `centre_nm` at `pixels` per side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ask {
    /// Centre, lab frame, nm.
    pub centre_nm: (f64, f64),
    /// Side, nm.
    pub side_nm: f64,
    /// Pixels per side.
    pub pixels: usize,
}

impl Ask {
    fn at(centre_nm: (f64, f64), side_nm: f64, pixel_nm: f64) -> Self {
        Self {
            centre_nm,
            side_nm,
            pixels: ((side_nm / pixel_nm).round() as usize).max(8),
        }
    }
}

/// What one frame showed of the moiety.
#[derive(Debug, Clone, PartialEq)]
pub enum Look {
    /// Inside the frame and confident.
    Found(Detection),
    /// Touching the frame's edge or within half the moiety's length of it, where it may be cut.
    Cut((f64, f64)),
    /// Inside, but less confident than `min_confidence`.
    Unsure((f64, f64)),
    /// Not in the frame.
    Missed,
}

/// Half the side of the square in which a detection in a frame of half-side `half_nm` counts:
/// the frame less half the moiety's length.
pub fn acceptance_nm(half_nm: f64, expected: &Expected) -> f64 {
    half_nm - 0.5 * expected.length_nm.max(expected.width_nm)
}

/// What detection `d` (the one nearest the expectation, if any) in `frame` means.
pub fn look(frame: &ScanFrame, d: Option<Detection>, expected: &Expected, min_confidence: f64) -> Look {
    let Some(d) = d else { return Look::Missed };
    let h = acceptance_nm(frame.size_nm.0 / 2.0, expected);
    let (cx, cy) = frame.centre_nm;
    if d.edge || (d.x_nm - cx).abs() > h || (d.y_nm - cy).abs() > h {
        return Look::Cut((d.x_nm, d.y_nm));
    }
    if d.confidence < min_confidence {
        return Look::Unsure((d.x_nm, d.y_nm));
    }
    Look::Found(d)
}

/// What to do after a look.
#[derive(Debug, Clone, PartialEq)]
pub enum Next {
    /// Scan this frame and look again.
    Scan(Ask),
    /// Found.
    Found(Detection),
    /// Give up on small frames: image the full frame around this point.
    Full((f64, f64)),
}

/// The local frames after one manipulation.
#[derive(Debug, Clone)]
pub struct LocalSearch {
    expected: (f64, f64),
    was: (f64, f64),
    local_nm: f64,
    full_nm: f64,
    pixel_nm: f64,
    looks: u8,
}

impl LocalSearch {
    /// For a moiety expected at `expected` that was at `was` before the manipulation.
    pub fn new(expected: (f64, f64), was: (f64, f64), im: &ImagingSettings) -> Self {
        Self {
            expected,
            was,
            local_nm: im.local_frame_nm,
            full_nm: im.frame_nm,
            pixel_nm: im.local_pixel_nm,
            looks: 0,
        }
    }

    /// The first frame: the local one where the moiety is expected.
    pub fn first(&self) -> Ask {
        Ask::at(self.expected, self.local_nm, self.pixel_nm)
    }

    /// After the look at the frame asked last: another frame, the moiety, or the full frame.
    pub fn next(&mut self, look: Look) -> Next {
        self.looks += 1;
        let first = self.looks == 1;
        match look {
            Look::Found(d) => Next::Found(d),
            Look::Unsure(at) => Next::Full(at),
            Look::Cut(at) if first => Next::Scan(Ask::at(at, self.local_nm, self.pixel_nm)),
            Look::Missed if first => {
                let between = ((self.expected.0 + self.was.0) / 2.0, (self.expected.1 + self.was.1) / 2.0);
                Next::Scan(Ask::at(between, self.full_nm, self.pixel_nm))
            }
            Look::Cut(at) => Next::Full(at),
            Look::Missed => Next::Full(self.expected),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(x: f64, y: f64, confidence: f64, edge: bool) -> Detection {
        Detection {
            x_nm: x,
            y_nm: y,
            frame_x_nm: 0.0,
            frame_y_nm: 0.0,
            height: 0.1,
            size_nm: 1.0,
            orientation_deg: Some(0.0),
            edge,
            confidence,
        }
    }

    fn expected() -> Expected {
        super::super::DetectParams::for_moiety(1.5, 1.0, false).expected
    }

    #[test]
    fn a_detection_counts_inside_the_acceptance_square_only() {
        let f = ScanFrame::square((10.0, 0.0), 3.0, 20);
        let e = expected();
        // Acceptance: 1.5 − 0.75 = 0.75 nm around the centre.
        assert!(matches!(look(&f, Some(det(10.7, -0.7, 0.9, false)), &e, 0.5), Look::Found(_)));
        assert_eq!(look(&f, Some(det(10.8, 0.0, 0.9, false)), &e, 0.5), Look::Cut((10.8, 0.0)));
        assert_eq!(look(&f, Some(det(10.0, 0.0, 0.9, true)), &e, 0.5), Look::Cut((10.0, 0.0)));
        assert_eq!(look(&f, Some(det(10.0, 0.0, 0.4, false)), &e, 0.5), Look::Unsure((10.0, 0.0)));
        assert_eq!(look(&f, None, &e, 0.5), Look::Missed);
    }

    #[test]
    fn the_frames_come_in_the_documented_order() {
        let im = ImagingSettings::default();
        let s = LocalSearch::new((2.0, 0.0), (0.0, 0.0), &im);
        let first = s.first();
        assert_eq!((first.centre_nm, first.side_nm, first.pixels), ((2.0, 0.0), 3.0, 20));
        // Cut: a second local frame around it, then the full frame.
        let mut cut = s.clone();
        let Next::Scan(second) = cut.next(Look::Cut((2.9, 0.1))) else {
            panic!("a second frame")
        };
        assert_eq!((second.centre_nm, second.side_nm, second.pixels), ((2.9, 0.1), 3.0, 20));
        assert_eq!(cut.next(Look::Cut((3.1, 0.1))), Next::Full((3.1, 0.1)));
        // Missed: the 6 nm frame at the local pixels between expectation and start, then full.
        let mut missed = s.clone();
        let Next::Scan(search) = missed.next(Look::Missed) else {
            panic!("a search frame")
        };
        assert_eq!((search.centre_nm, search.side_nm, search.pixels), ((1.0, 0.0), 6.0, 40));
        assert_eq!(missed.next(Look::Missed), Next::Full((2.0, 0.0)));
        // Unsure: the full frame at once; found: done.
        assert_eq!(s.clone().next(Look::Unsure((2.1, 0.0))), Next::Full((2.1, 0.0)));
        let d = det(2.0, 0.0, 0.9, false);
        assert_eq!(s.clone().next(Look::Found(d.clone())), Next::Found(d));
    }
}
