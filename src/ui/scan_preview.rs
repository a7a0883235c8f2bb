//! The last scan as the UI keeps it: the image and its levelled greyscale, made once per new
//! image (not once per frame drawn).

use crate::image::ScanImage;
use std::sync::Arc;

/// A scan and its greyscale (one byte a pixel, row 0 at the bottom, like the image).
#[derive(Debug, Clone)]
pub struct ScanPreview {
    /// The scan.
    pub image: Arc<ScanImage>,
    /// Plane- and line-levelled, stretched between the 0.5 % and 99.5 % quantiles.
    pub grey: Vec<u8>,
}

impl ScanPreview {
    /// Levels and stretches `image`.
    pub fn of(image: Arc<ScanImage>) -> Self {
        let grey = crate::vision::png_out::greyscale(&image);
        Self { image, grey }
    }

    /// The preview for a snapshot's image: `prev` again when it shows the same image.
    pub fn update(prev: Option<Self>, image: Option<&Arc<ScanImage>>) -> Option<Self> {
        let image = image?;
        match prev {
            Some(p) if Arc::ptr_eq(&p.image, image) => Some(p),
            _ => Some(Self::of(image.clone())),
        }
    }

    /// Mean grey over the frame rectangle `[x0, x1) × [y0, y1)` (nm from the lower-left
    /// corner); the nearest pixel when the rectangle holds none.
    pub fn mean_grey(&self, x: (f64, f64), y: (f64, f64)) -> u8 {
        let (nx, ny) = (self.image.width(), self.image.height());
        if nx == 0 || ny == 0 || self.grey.len() != nx * ny {
            return 0;
        }
        let (px, py) = self.image.frame.pixel_nm();
        let span = |a: f64, b: f64, size: f64, n: usize| {
            let lo = ((a / size).floor().max(0.0) as usize).min(n - 1);
            let hi = ((b / size).ceil().max(0.0) as usize).clamp(lo + 1, n);
            lo..hi
        };
        let (cols, rows) = (span(x.0, x.1, px, nx), span(y.0, y.1, py, ny));
        let (mut sum, mut k) = (0u64, 0u64);
        for r in rows {
            for c in cols.clone() {
                sum += u64::from(self.grey[r * nx + c]);
                k += 1;
            }
        }
        (sum / k.max(1)) as u8
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::ScanFrame;

    fn ramp() -> Arc<ScanImage> {
        // 4 × 4 pixels of 1 nm, value = column: a plane, levelled to flat; use a step instead.
        let data = (0..16).map(|i| if i % 4 >= 2 { 1.0 } else { 0.0 }).collect();
        Arc::new(ScanImage {
            frame: ScanFrame::square((0.0, 0.0), 4.0, 4),
            channel: "Z".into(),
            unit: "nm".into(),
            data,
        })
    }

    #[test]
    fn the_same_image_is_not_levelled_again_and_a_new_one_is() {
        let img = ramp();
        let p = ScanPreview::update(None, Some(&img)).unwrap();
        let grey_ptr = p.grey.as_ptr();
        let again = ScanPreview::update(Some(p), Some(&img)).unwrap();
        assert_eq!(again.grey.as_ptr(), grey_ptr, "same image: kept");
        let other = ramp();
        let new = ScanPreview::update(Some(again), Some(&other)).unwrap();
        assert!(Arc::ptr_eq(&new.image, &other));
        assert!(ScanPreview::update(Some(new), None).is_none());
    }

    #[test]
    fn mean_grey_averages_the_pixels_under_a_rectangle() {
        let p = ScanPreview::of(ramp());
        let left = p.mean_grey((0.0, 2.0), (0.0, 4.0));
        let right = p.mean_grey((2.0, 4.0), (0.0, 4.0));
        let all = p.mean_grey((0.0, 4.0), (0.0, 4.0));
        assert!(right > left, "the raised half is lighter: {left} {right}");
        assert!(all > left && all < right, "{left} {all} {right}");
        // Outside the frame: clamped to the edge pixel, never a panic.
        let _ = p.mean_grey((-5.0, -4.0), (9.0, 10.0));
    }
}
