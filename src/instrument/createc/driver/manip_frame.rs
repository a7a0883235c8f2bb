//! The frame STMAFM manipulates in. Tip-form pulses and `latmanip` drags act at image pixels of
//! the current frame, so a point outside it cannot be reached, and a coarse frame places the tip
//! coarsely (half a pixel: 0.075 nm in the local strategy's 3 nm, 20-pixel frame). Such a
//! manipulation gets a temporary frame: square, centred on its points, with pixels no coarser
//! than [`MANIP_PIXEL_NM`]; the previous frame is set back after it. No scan is made in it.

use super::{CreatecInstrument, units};
use crate::image::ScanFrame;
use crate::instrument::createc::transport::Transport;

/// The coarsest pixel a manipulation is placed on, nm (the default 6 nm, 64-pixel frame has
/// 0.094 nm, and needs no temporary frame).
pub const MANIP_PIXEL_NM: f64 = 0.1;

/// Most pixels per side of a temporary frame.
const MAX_PIXELS: usize = 1024;

impl<T: Transport> CreatecInstrument<T> {
    /// A frame holding `points` at pixels no coarser than [`MANIP_PIXEL_NM`], if the current one
    /// does not: centred on them, at least 2 nm wider than their span and as wide as the current
    /// frame.
    pub(super) fn manipulation_frame(&self, points: &[(f64, f64)]) -> Option<ScanFrame> {
        let inside = |&p: &(f64, f64)| units::in_frame(&self.frame, units::to_pixel(&self.frame, p));
        let (px, py) = self.frame.pixel_nm();
        if points.iter().all(inside) && px.max(py) <= MANIP_PIXEL_NM + 1e-9 {
            return None;
        }
        let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
        for p in points {
            (lo, hi) = ((lo.0.min(p.0), lo.1.min(p.1)), (hi.0.max(p.0), hi.1.max(p.1)));
        }
        let span = (hi.0 - lo.0).max(hi.1 - lo.1) + 2.0;
        let side = span.max(self.frame.size_nm.0).max(self.frame.size_nm.1);
        let fine = (side / MANIP_PIXEL_NM).ceil() as usize;
        let pixels = fine.max(self.frame.pixels.0).max(self.frame.pixels.1).min(MAX_PIXELS);
        Some(ScanFrame {
            centre_nm: ((lo.0 + hi.0) / 2.0, (lo.1 + hi.1) / 2.0),
            size_nm: (side, side),
            pixels: (pixels, pixels),
            angle_deg: 0.0,
        })
    }

    /// Runs `body` in [`Self::manipulation_frame`] for `points` (if one is needed), then sets the
    /// previous frame back; an error of the body comes first, then one of setting it back.
    pub(super) async fn in_manipulation_frame<R>(
        &mut self,
        points: &[(f64, f64)],
        body: impl AsyncFnOnce(&mut Self) -> crate::instrument::InstrumentResult<R>,
    ) -> crate::instrument::InstrumentResult<R> {
        let keep = self.frame;
        let temporary = self.manipulation_frame(points);
        if let Some(f) = temporary {
            self.frame = self.send_frame(f).await?;
        }
        let mut r = body(self).await;
        if temporary.is_some() {
            let back = self.send_frame(keep).await;
            if let (Ok(_), Err(e)) = (&r, back.as_ref()) {
                r = Err(e.clone());
            }
            self.frame = back.unwrap_or(keep);
        }
        r
    }
}
