//! The STM image behind a map: the last overview a run took, or where it took none (a run images
//! only small frames around its moiety) a mosaic of its kept frames at their real positions, the
//! newest on top. Resampled onto the map's pixel grid, rotation included.

use super::run_data::Kept;
use crate::figure::canvas::{Rgb, RgbImage};
use crate::figure::colormap::{ColourMap, robust_range};
use crate::image::ScanImage;

/// Most frames read for a mosaic (the newest); older ones lie under them anyway.
const MAX_FRAMES: usize = 400;
/// Largest image file read, bytes.
const MAX_IMAGE_BYTES: u64 = 256 << 20;
/// Where no image covers the map.
const EMPTY: Rgb = Rgb(238, 238, 238);

/// The images a backdrop is made of, read once: newest first, levelled.
pub struct Source {
    images: Vec<ScanImage>,
    values: Vec<Vec<f32>>,
    /// In words: "overview after manipulation 208", "mosaic of the last 223 frames".
    pub what: String,
}

impl Source {
    /// The last overview that can be read, else the newest frames; None when the run kept no
    /// image that can be read.
    pub fn load(kept: &[Kept]) -> Option<Self> {
        let read = |k: &Kept| {
            let bytes = crate::util::read_member(&k.path, MAX_IMAGE_BYTES).ok()?;
            crate::formats::gsf::decode_saved(&bytes).ok()
        };
        let (images, what) = match kept.iter().rev().filter(|k| k.overview).find_map(|k| read(k).map(|i| (k, i))) {
            Some((k, img)) => (vec![img], format!("overview after manipulation {}", k.n)),
            None => {
                let frames: Vec<ScanImage> = kept.iter().rev().filter(|k| !k.overview).take(MAX_FRAMES).filter_map(read).collect();
                let what = format!("mosaic of the last {} frames, the newest on top", frames.len());
                (frames, what)
            }
        };
        if images.is_empty() {
            return None;
        }
        let values = levelled(&images);
        Some(Self { images, values, what })
    }

    /// The lab box (x0, y0, x1, y1 nm) the images cover.
    pub fn extent(&self) -> [f64; 4] {
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for img in &self.images {
            let f = &img.frame;
            for (fx, fy) in [(0.0, 0.0), (f.size_nm.0, 0.0), (0.0, f.size_nm.1), f.size_nm] {
                let (x, y) = f.to_lab(fx, fy);
                b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
            }
        }
        b
    }

    /// The lab box `view` (x0, y0, x1, y1 nm) at `cols` × `rows` pixels in `map` colours, grey
    /// where no image covers it; None when none covers any of it.
    pub fn render(&self, view: [f64; 4], (cols, rows): (usize, usize), map: ColourMap) -> Option<RgbImage> {
        let [x0, y0, x1, y1] = view;
        let (dx, dy) = ((x1 - x0) / cols as f64, (y1 - y0) / rows as f64);
        let samples: Vec<Option<f32>> = (0..rows)
            .flat_map(|r| (0..cols).map(move |c| (c, r)))
            .map(|(c, r)| sample(&self.images, &self.values, x0 + (c as f64 + 0.5) * dx, y1 - (r as f64 + 0.5) * dy))
            .collect();
        let seen: Vec<f32> = samples.iter().flatten().copied().collect();
        if seen.is_empty() {
            return None;
        }
        let (lo, hi) = robust_range(&seen);
        let pixels = samples
            .iter()
            .map(|s| s.map_or(EMPTY, |v| map.at((f64::from(v) - lo) / (hi - lo))))
            .collect();
        Some(RgbImage {
            width: cols,
            height: rows,
            pixels,
        })
    }
}

/// Each image with every scan line less its median (Gwyddion's "align rows": the line-to-line
/// offsets of the feedback go, the adsorbates stay), so that frames taken apart also meet.
fn levelled(images: &[ScanImage]) -> Vec<Vec<f32>> {
    let median = |row: &[f32]| {
        let mut v: Vec<f32> = row.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f32::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    images
        .iter()
        .map(|img| {
            let w = img.frame.pixels.0.max(1);
            img.data
                .chunks(w)
                .flat_map(|row| {
                    let m = median(row);
                    row.iter().map(move |x| x - m)
                })
                .collect()
        })
        .collect()
}

/// The value of the first image that covers lab point (x, y).
fn sample(images: &[ScanImage], values: &[Vec<f32>], x: f64, y: f64) -> Option<f32> {
    images.iter().zip(values).find_map(|(img, v)| {
        let f = &img.frame;
        let (fx, fy) = f.to_frame(x, y);
        if !(fx >= 0.0 && fy >= 0.0 && fx < f.size_nm.0 && fy < f.size_nm.1) {
            return None;
        }
        let (px, py) = f.pixel_nm();
        let (col, row) = ((fx / px) as usize, (fy / py) as usize);
        (col < f.pixels.0 && row < f.pixels.1)
            .then(|| v.get(row * f.pixels.0 + col).copied())
            .flatten()
    })
}
