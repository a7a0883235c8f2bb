//! The raster back-end: a white pixel buffer, anti-aliased by coverage (the distance of each
//! pixel's centre to the mark), drawn at `k` device pixels per figure pixel and written as PNG.
//! Text is the 8 × 8 bitmap font of `font8x8` (public domain), scaled by whole pixels.

use super::canvas::{Anchor, Canvas, Paint, Rgb, RgbImage};

/// A pixel buffer being drawn.
pub struct Raster {
    width: f64,
    height: f64,
    k: f64,
    cols: usize,
    rows: usize,
    px: Vec<[f32; 3]>,
}

impl Raster {
    /// A white buffer for a figure of `width` × `height` px at `k` device pixels per px.
    pub fn new(width: f64, height: f64, k: f64) -> Self {
        let (cols, rows) = ((width * k).ceil().max(1.0) as usize, (height * k).ceil().max(1.0) as usize);
        Self {
            width,
            height,
            k,
            cols,
            rows,
            px: vec![[255.0; 3]; cols * rows],
        }
    }

    /// The finished image.
    pub fn finish(self) -> RgbImage {
        let pixels = self
            .px
            .iter()
            .map(|p| Rgb(p[0].round() as u8, p[1].round() as u8, p[2].round() as u8))
            .collect();
        RgbImage {
            width: self.cols,
            height: self.rows,
            pixels,
        }
    }

    /// Mixes `c` into device pixel (col, row) with weight `a` (0–1).
    fn blend(&mut self, col: i64, row: i64, c: Rgb, a: f64) {
        if a <= 0.0 || col < 0 || row < 0 || col as usize >= self.cols || row as usize >= self.rows {
            return;
        }
        let a = a.min(1.0) as f32;
        let p = &mut self.px[row as usize * self.cols + col as usize];
        for (ch, v) in p.iter_mut().zip([c.0, c.1, c.2]) {
            *ch += (f32::from(v) - *ch) * a;
        }
    }

    /// Calls `f(col, row, x, y)` for every device pixel of the device box `lo..hi`, with its
    /// centre (x, y) in device pixels.
    fn each(&mut self, lo: (f64, f64), hi: (f64, f64), mut f: impl FnMut(&mut Self, i64, i64, f64, f64)) {
        let c0 = lo.0.floor().max(0.0) as i64;
        let r0 = lo.1.floor().max(0.0) as i64;
        let c1 = (hi.0.ceil() as i64).min(self.cols as i64);
        let r1 = (hi.1.ceil() as i64).min(self.rows as i64);
        for row in r0..r1 {
            for col in c0..c1 {
                f(self, col, row, col as f64 + 0.5, row as f64 + 0.5);
            }
        }
    }

    /// A segment a→b (device px) of width `w` in colour `c` at opacity `o`.
    fn segment(&mut self, a: (f64, f64), b: (f64, f64), w: f64, c: Rgb, o: f64) {
        let half = (w / 2.0).max(0.5);
        let lo = (a.0.min(b.0) - half - 1.0, a.1.min(b.1) - half - 1.0);
        let hi = (a.0.max(b.0) + half + 1.0, a.1.max(b.1) + half + 1.0);
        self.each(lo, hi, |s, col, row, x, y| {
            let d = crate::geom::segment_distance((x, y), a, b);
            s.blend(col, row, c, o * (half + 0.5 - d).clamp(0.0, 1.0));
        });
    }

    /// Device coordinates of figure point `p`.
    fn dev(&self, p: (f64, f64)) -> (f64, f64) {
        (p.0 * self.k, p.1 * self.k)
    }
}

/// Whether `p` lies inside the polygon (even-odd rule).
fn inside(p: (f64, f64), poly: &[(f64, f64)]) -> bool {
    let mut odd = false;
    let mut j = poly.len().wrapping_sub(1);
    for (i, &a) in poly.iter().enumerate() {
        let b = poly[j];
        if (a.1 > p.1) != (b.1 > p.1) && p.0 < (b.0 - a.0) * (p.1 - a.1) / (b.1 - a.1) + a.0 {
            odd = !odd;
        }
        j = i;
    }
    odd
}

/// The 8 × 8 glyph of `c` (rows top first, bit 0 leftmost); `?` for what the font lacks.
fn glyph(c: char) -> [u8; 8] {
    use font8x8::legacy::{BASIC_LEGACY, GREEK_LEGACY, LATIN_LEGACY};
    let u = c as usize;
    let mapped = match c {
        '–' | '—' | '−' => '-',
        '…' => '~',
        _ => c,
    };
    match u {
        _ if mapped.is_ascii() => BASIC_LEGACY[mapped as usize],
        0xA0..=0xFF => LATIN_LEGACY[u - 0xA0],
        0x390..=0x3C9 => GREEK_LEGACY[u - 0x390],
        _ => BASIC_LEGACY[b'?' as usize],
    }
}

impl Canvas for Raster {
    fn size(&self) -> (f64, f64) {
        (self.width, self.height)
    }

    fn polyline(&mut self, pts: &[(f64, f64)], paint: &Paint) {
        let Some(c) = paint.stroke else { return };
        let w = paint.width * self.k;
        for pair in pts.windows(2) {
            let (a, b) = (self.dev(pair[0]), self.dev(pair[1]));
            self.segment(a, b, w, c, paint.opacity);
        }
    }

    fn polygon(&mut self, pts: &[(f64, f64)], paint: &Paint) {
        if pts.is_empty() {
            return;
        }
        let dev: Vec<(f64, f64)> = pts.iter().map(|&p| self.dev(p)).collect();
        if let Some(c) = paint.fill {
            let lo = dev.iter().fold((f64::INFINITY, f64::INFINITY), |m, p| (m.0.min(p.0), m.1.min(p.1)));
            let hi = dev
                .iter()
                .fold((f64::NEG_INFINITY, f64::NEG_INFINITY), |m, p| (m.0.max(p.0), m.1.max(p.1)));
            self.each(lo, hi, |s, col, row, x, y| {
                // 2 × 2 samples a pixel: edges anti-aliased.
                let hits = [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)]
                    .iter()
                    .filter(|(dx, dy)| inside((x + dx, y + dy), &dev))
                    .count();
                s.blend(col, row, c, paint.opacity * hits as f64 / 4.0);
            });
        }
        if let Some(c) = paint.stroke {
            let w = paint.width * self.k;
            for i in 0..dev.len() {
                self.segment(dev[i], dev[(i + 1) % dev.len()], w, c, paint.opacity);
            }
        }
    }

    fn circle(&mut self, c: (f64, f64), r: f64, paint: &Paint) {
        let (c, r) = (self.dev(c), r * self.k);
        let half = paint.width * self.k / 2.0;
        let reach = r + half + 1.0;
        self.each((c.0 - reach, c.1 - reach), (c.0 + reach, c.1 + reach), |s, col, row, x, y| {
            let d = (x - c.0).hypot(y - c.1);
            if let Some(f) = paint.fill {
                s.blend(col, row, f, paint.opacity * (r + 0.5 - d).clamp(0.0, 1.0));
            }
            if let Some(k) = paint.stroke {
                s.blend(col, row, k, paint.opacity * (half.max(0.5) + 0.5 - (d - r).abs()).clamp(0.0, 1.0));
            }
        });
    }

    fn text(&mut self, at: (f64, f64), size: f64, anchor: Anchor, colour: Rgb, text: &str) {
        let scale = (size * self.k / 10.0).round().max(1.0) as i64;
        let n = text.chars().count() as i64;
        let (x, y) = self.dev(at);
        let width = (8 * scale * n) as f64;
        let left = match anchor {
            Anchor::Start => x,
            Anchor::Middle => x - width / 2.0,
            Anchor::End => x - width,
        }
        .round() as i64;
        // The font's baseline is its seventh row.
        let top = y.round() as i64 - 7 * scale;
        for (i, ch) in text.chars().enumerate() {
            for (gy, bits) in glyph(ch).iter().enumerate() {
                for gx in 0..8 {
                    if bits >> gx & 1 == 1 {
                        for sy in 0..scale {
                            for sx in 0..scale {
                                let col = left + (i as i64 * 8 + gx) * scale + sx;
                                self.blend(col, top + gy as i64 * scale + sy, colour, 1.0);
                            }
                        }
                    }
                }
            }
        }
    }

    fn image(&mut self, img: &RgbImage, x: f64, y: f64, w: f64, h: f64) {
        if img.width == 0 || img.height == 0 || w <= 0.0 || h <= 0.0 {
            return;
        }
        let (lo, hi) = (self.dev((x, y)), self.dev((x + w, y + h)));
        let (dw, dh) = (hi.0 - lo.0, hi.1 - lo.1);
        self.each(lo, hi, |s, col, row, cx, cy| {
            let u = (((cx - lo.0) / dw * img.width as f64) as usize).min(img.width - 1);
            let v = (((cy - lo.1) / dh * img.height as f64) as usize).min(img.height - 1);
            s.blend(col, row, img.pixels[v * img.width + u], 1.0);
        });
    }

    fn begin_group(&mut self, _class: &str) {}

    fn end_group(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(img: &RgbImage, col: usize, row: usize) -> Rgb {
        img.pixels[row * img.width + col]
    }

    #[test]
    fn marks_land_where_they_are_drawn_and_nowhere_else() {
        let mut r = Raster::new(40.0, 20.0, 2.0);
        r.line((0.0, 5.0), (40.0, 5.0), &Paint::stroke(Rgb::BLACK, 1.0));
        r.circle((30.0, 14.0), 3.0, &Paint::fill(Rgb(255, 0, 0)));
        r.rect(2.0, 12.0, 4.0, 4.0, &Paint::fill(Rgb(0, 0, 255)));
        let img = r.finish();
        assert_eq!((img.width, img.height), (80, 40));
        assert_eq!(at(&img, 40, 10), Rgb::BLACK, "on the line");
        assert_eq!(at(&img, 40, 4), Rgb::WHITE, "well off the line");
        assert_eq!(at(&img, 60, 28), Rgb(255, 0, 0), "the circle's centre");
        assert_eq!(at(&img, 60, 38), Rgb::WHITE, "outside the circle");
        assert_eq!(at(&img, 8, 28), Rgb(0, 0, 255), "inside the square");
        assert_eq!(at(&img, 14, 28), Rgb::WHITE, "beside the square");
    }

    #[test]
    fn text_is_drawn_from_its_anchor_and_an_image_is_stretched() {
        let mut r = Raster::new(100.0, 20.0, 1.0);
        r.text((50.0, 15.0), 10.0, Anchor::End, Rgb::BLACK, "10 nm");
        let img = r.finish();
        let inked: Vec<usize> = (0..100).filter(|&c| (0..20).any(|y| at(&img, c, y) != Rgb::WHITE)).collect();
        assert!(!inked.is_empty() && *inked.last().unwrap() < 50 && inked[0] >= 10, "{inked:?}");
        let mut r = Raster::new(10.0, 10.0, 1.0);
        let src = RgbImage {
            width: 2,
            height: 1,
            pixels: vec![Rgb::BLACK, Rgb(0, 255, 0)],
        };
        r.image(&src, 0.0, 0.0, 10.0, 10.0);
        let img = r.finish();
        assert_eq!((at(&img, 2, 5), at(&img, 7, 5)), (Rgb::BLACK, Rgb(0, 255, 0)));
        assert!(glyph('φ') != glyph('?') && glyph('°') != glyph('?') && glyph('✗') == glyph('?'));
    }
}
