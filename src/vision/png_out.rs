//! PNG preview of an image (levelled, greyscale) with detections marked, via the `png` crate.

use super::found::Detection;
use crate::image::ScanImage;
use anyhow::Context;
use std::path::Path;

/// Marker colours: inside the frame, cut by the edge, head direction.
const INSIDE: [u8; 3] = [255, 40, 40];
const EDGE: [u8; 3] = [40, 200, 255];
const HEAD: [u8; 3] = [255, 220, 0];

/// Writes `img` as an RGB PNG (top row = top of the frame) with each detection circled.
pub fn write_png(img: &ScanImage, detections: &[Detection], path: &Path) -> anyhow::Result<()> {
    let (nx, ny) = (img.width(), img.height());
    let scale = (512 / nx.max(ny)).max(1);
    let (w, h) = (nx * scale, ny * scale);
    let grey = greyscale(img);
    let mut rgb = vec![0u8; w * h * 3];
    for y in 0..h {
        for x in 0..w {
            let g = grey[(ny - 1 - y / scale) * nx + x / scale];
            rgb[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&[g, g, g]);
        }
    }
    let canvas = Canvas { rgb: &mut rgb, w, h };
    mark(canvas, img, detections, scale as f64);
    // Encoded in memory, then written in one call whose every error is seen: a writer dropped
    // unflushed hid a full disk (exit 0 with a 0-byte PNG).
    let mut bytes = Vec::new();
    let mut enc = png::Encoder::new(&mut bytes, w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&rgb).context("encoding the PNG")?;
    std::fs::write(path, &bytes).with_context(|| format!("cannot write {}", path.display()))
}

/// Plane- and line-levelled values stretched between the 0.5 % and 99.5 % quantiles, one byte a
/// pixel in the image's order (row 0 at the bottom); also the TUI's view of the last scan.
pub fn greyscale(img: &ScanImage) -> Vec<u8> {
    if img.data.is_empty() || img.data.len() != img.width() * img.height() {
        return vec![0; img.data.len()];
    }
    let z: Vec<f64> = img.data.iter().map(|&v| if v.is_finite() { v as f64 } else { 0.0 }).collect();
    let v = super::level::level(&z, img.width(), img.height(), None);
    let mut sorted = v.clone();
    sorted.sort_by(f64::total_cmp);
    let q = |f: f64| sorted[((sorted.len() - 1) as f64 * f) as usize];
    let (lo, hi) = (q(0.005), q(0.995));
    let span = (hi - lo).max(1e-30);
    v.iter().map(|&x| (((x - lo) / span).clamp(0.0, 1.0) * 255.0) as u8).collect()
}

struct Canvas<'a> {
    rgb: &'a mut [u8],
    w: usize,
    h: usize,
}

impl Canvas<'_> {
    fn put(&mut self, x: f64, y: f64, c: [u8; 3]) {
        if x >= 0.0 && y >= 0.0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = (y as usize * self.w + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }
}

fn mark(mut canvas: Canvas, img: &ScanImage, detections: &[Detection], scale: f64) {
    let (px, py) = img.frame.pixel_nm();
    let to_png = |fx: f64, fy: f64| (fx / px * scale, (img.height() as f64 - fy / py) * scale);
    for d in detections {
        let (cx, cy) = to_png(d.frame_x_nm, d.frame_y_nm);
        let r = (0.5 * d.size_nm / px * scale).max(4.0) + 2.0;
        let colour = if d.edge { EDGE } else { INSIDE };
        for k in 0..720 {
            let a = (k as f64 / 2.0).to_radians();
            canvas.put(cx + r * a.cos(), cy + r * a.sin(), colour);
        }
        if let Some(o) = d.orientation_deg {
            // The arrow is drawn in the frame, so undo the frame rotation; PNG y points down.
            let a = (o - img.frame.angle_deg).to_radians();
            for t in 0..(r as usize) {
                canvas.put(cx + t as f64 * a.cos(), cy - t as f64 * a.sin(), HEAD);
            }
        }
    }
}
