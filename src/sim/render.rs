//! PLACEHOLDER (replaced by the vision branch): renders a frame of moieties.

use crate::image::{ScanFrame, ScanImage};
use crate::sim::model::Pose;

/// A moiety to draw.
#[derive(Debug, Clone, Copy)]
pub struct RenderMoiety {
    /// Pose, lab.
    pub pose: Pose,
    /// Length, nm.
    pub length_nm: f64,
    /// Width, nm.
    pub width_nm: f64,
    /// Round.
    pub isotropic: bool,
}

/// Image noise.
#[derive(Debug, Clone, Copy)]
pub struct Noise {
    /// White noise, pm.
    pub white_pm: f64,
    /// Line offsets, pm.
    pub line_pm: f64,
    /// Tilt, pm/nm.
    pub tilt_pm_per_nm: [f64; 2],
}

/// Renders a frame.
pub fn render(
    frame: &ScanFrame,
    moieties: &[RenderMoiety],
    _refs: &[(f64, f64)],
    _noise: &Noise,
    _rng: &mut impl rand::Rng,
) -> ScanImage {
    let (nx, ny) = frame.pixels;
    let mut data = vec![0f32; nx * ny];
    for r in 0..ny {
        for c in 0..nx {
            let (fx, fy) = frame.pixel_centre(c, r);
            let (x, y) = frame.to_lab(fx, fy);
            for m in moieties {
                let d2 = (x - m.pose.x).powi(2) + (y - m.pose.y).powi(2);
                data[r * nx + c] += (0.15 * (-d2 / 0.2).exp()) as f32;
            }
        }
    }
    ScanImage {
        frame: *frame,
        channel: "Z".into(),
        unit: "nm".into(),
        data,
    }
}
