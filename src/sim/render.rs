//! Simulated constant-current STM images: moieties, reference adsorbates, tilt, line and white noise.

use crate::geom::{Pose, Rotation};
use crate::image::{ScanFrame, ScanImage};
use rand_distr::{Distribution, Normal};

/// Apparent height of a moiety's bright "head" lobe, nm.
pub const HEAD_NM: f64 = 0.18;
/// Apparent height of its dimmer "tail" lobe, nm.
pub const TAIL_NM: f64 = 0.11;
/// Apparent height of an isotropic moiety (adatom), nm.
pub const ADATOM_NM: f64 = 0.12;
/// Apparent height of a fixed reference adsorbate, nm.
pub const REFERENCE_NM: f64 = 0.10;
/// Gaussian σ of a reference adsorbate, nm.
pub const REFERENCE_SIGMA_NM: f64 = 0.3;

/// A moiety to draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderMoiety {
    /// Centre and orientation (the head points along +θ), lab frame.
    pub pose: Pose,
    /// Extent along the axis, nm.
    pub length_nm: f64,
    /// Extent across the axis, nm.
    pub width_nm: f64,
    /// Drawn as a round Gaussian of diameter `width_nm` (an adatom) instead of two lobes.
    pub isotropic: bool,
}

/// Image imperfections.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// White noise per pixel, pm (σ).
    pub white_pm: f64,
    /// Random offset per scan line, pm (σ).
    pub line_pm: f64,
    /// Background plane slope along frame x and y, pm per nm.
    pub tilt_pm_per_nm: [f64; 2],
}

impl Default for Noise {
    fn default() -> Self {
        Self {
            white_pm: 5.0,
            line_pm: 5.0,
            tilt_pm_per_nm: [3.0, -2.0],
        }
    }
}

impl Noise {
    /// No noise and no tilt.
    pub fn none() -> Self {
        Self {
            white_pm: 0.0,
            line_pm: 0.0,
            tilt_pm_per_nm: [0.0, 0.0],
        }
    }
}

/// Height (nm) of one moiety at lab point (x, y).
pub fn moiety_height(m: &RenderMoiety, x: f64, y: f64) -> f64 {
    height_by(m, Rotation::of(m.pose.theta_deg), x, y)
}

/// [`moiety_height`] with the moiety's rotation taken once for a whole image.
fn height_by(m: &RenderMoiety, rotation: Rotation, x: f64, y: f64) -> f64 {
    let (dx, dy) = (x - m.pose.x, y - m.pose.y);
    if m.isotropic {
        return ADATOM_NM * gauss2(dx, dy, m.width_nm / 3.5, m.width_nm / 3.5);
    }
    let (u, v) = rotation.invert((dx, dy));
    let (off, sl, sw) = (m.length_nm / 4.0, m.length_nm / 6.0, m.width_nm / 3.5);
    HEAD_NM * gauss2(u - off, v, sl, sw) + TAIL_NM * gauss2(u + off, v, sl, sw)
}

/// Beyond this many σ² (e^-69 ≈ 10⁻³⁰ of the peak) a lobe adds nothing an f32 height can hold.
const FAR_SIGMA2: f64 = 138.0;

fn gauss2(u: f64, v: f64, su: f64, sv: f64) -> f64 {
    let q = (u / su).powi(2) + (v / sv).powi(2);
    // Most pixels are far from most adsorbates: skipping their exp() halves a simulated scan.
    if q > FAR_SIGMA2 { 0.0 } else { (-0.5 * q).exp() }
}

/// Renders the height map (channel `Z`, nm) of `frame`.
pub fn render(frame: &ScanFrame, moieties: &[RenderMoiety], references_nm: &[(f64, f64)], noise: &Noise, rng: &mut impl rand::Rng) -> ScanImage {
    let (nx, ny) = frame.pixels;
    let white = Normal::new(0.0, noise.white_pm * 1e-3).expect("finite σ");
    let line = Normal::new(0.0, noise.line_pm * 1e-3).expect("finite σ");
    let mut data = Vec::with_capacity(nx * ny);
    // Sines and cosines once per image, not once per pixel (they were a tenth of a simulated run).
    let turn = Rotation::of(frame.angle_deg);
    let turns: Vec<Rotation> = moieties.iter().map(|m| Rotation::of(m.pose.theta_deg)).collect();
    for row in 0..ny {
        let offset = line.sample(rng);
        for col in 0..nx {
            let (fx, fy) = frame.pixel_centre(col, row);
            let (x, y) = frame.to_lab_by(turn, fx, fy);
            let mut z = offset + white.sample(rng);
            z += 1e-3 * (noise.tilt_pm_per_nm[0] * fx + noise.tilt_pm_per_nm[1] * fy);
            z += moieties.iter().zip(&turns).map(|(m, &r)| height_by(m, r, x, y)).sum::<f64>();
            z += references_nm
                .iter()
                .map(|&(rx, ry)| REFERENCE_NM * gauss2(x - rx, y - ry, REFERENCE_SIGMA_NM, REFERENCE_SIGMA_NM))
                .sum::<f64>();
            data.push(z as f32);
        }
    }
    ScanImage {
        frame: *frame,
        channel: "Z".into(),
        unit: "nm".into(),
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn head_is_brighter_than_tail_along_theta() {
        let m = RenderMoiety {
            pose: Pose {
                x: 1.0,
                y: 2.0,
                theta_deg: 90.0,
            },
            length_nm: 1.5,
            width_nm: 1.0,
            isotropic: false,
        };
        let head = moiety_height(&m, 1.0, 2.0 + 0.375);
        let tail = moiety_height(&m, 1.0, 2.0 - 0.375);
        assert!(head > tail * 1.3, "head {head} tail {tail}");
    }

    #[test]
    fn noiseless_render_peaks_at_the_adatom() {
        let frame = ScanFrame::square((0.0, 0.0), 6.0, 64);
        let m = RenderMoiety {
            pose: Pose {
                x: 0.5,
                y: -0.5,
                theta_deg: 0.0,
            },
            length_nm: 1.0,
            width_nm: 1.0,
            isotropic: true,
        };
        let img = render(&frame, &[m], &[], &Noise::none(), &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
        let (i, _) = img.data.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap();
        let (fx, fy) = frame.pixel_centre(i % 64, i / 64);
        let (x, y) = frame.to_lab(fx, fy);
        assert!((x - 0.5).abs() < 0.1 && (y + 0.5).abs() < 0.1, "peak at {x}, {y}");
    }
}
