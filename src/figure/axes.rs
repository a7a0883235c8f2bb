//! Linear axes for the report's charts: a data range mapped onto a pixel box, round ticks, the
//! frame, the numbers and the axis titles.

use super::canvas::{Anchor, Canvas, Paint, Rgb};

/// A closed data range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    /// Low end.
    pub lo: f64,
    /// High end (> lo).
    pub hi: f64,
}

impl Span {
    /// The range of the finite `values` with 5 % margin each side (and `floor` included when
    /// given, e.g. 0 for counts); a point is widened to a unit around it.
    pub fn of(values: impl Iterator<Item = f64>, floor: Option<f64>) -> Self {
        let (mut lo, mut hi) = values
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        if let Some(f) = floor {
            lo = lo.min(f);
            hi = hi.max(f);
        }
        if !(lo.is_finite() && hi.is_finite()) {
            return Self { lo: 0.0, hi: 1.0 };
        }
        if hi - lo < 1e-12 {
            return Self { lo: lo - 0.5, hi: hi + 0.5 };
        }
        let m = (hi - lo) * 0.05;
        Self {
            lo: if floor == Some(lo) { lo } else { lo - m },
            hi: hi + m,
        }
    }

    /// About `n` round ticks inside the range.
    pub fn ticks(&self, n: usize) -> Vec<f64> {
        let step = crate::geom::nice((self.hi - self.lo) / n.max(1) as f64);
        let first = (self.lo / step).ceil() as i64;
        let last = (self.hi / step).floor() as i64;
        (first..=last).take(50).map(|k| k as f64 * step).collect()
    }
}

/// A number as a tick label: no trailing zeros, no `-0`.
pub fn tick_label(v: f64) -> String {
    let v = if v.abs() < 1e-9 { 0.0 } else { v };
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A chart's plotting box (px) and the data ranges it shows.
#[derive(Debug, Clone, Copy)]
pub struct Plot {
    /// Left edge, px.
    pub left: f64,
    /// Top edge, px.
    pub top: f64,
    /// Width, px.
    pub width: f64,
    /// Height, px.
    pub height: f64,
    /// x range.
    pub x: Span,
    /// y range.
    pub y: Span,
    /// Only whole numbers on the x axis (goal numbers, moves).
    pub whole_x: bool,
}

impl Plot {
    /// The pixel x of data x.
    pub fn px(&self, x: f64) -> f64 {
        self.left + (x - self.x.lo) / (self.x.hi - self.x.lo) * self.width
    }

    /// The pixel y of data y (up is up).
    pub fn py(&self, y: f64) -> f64 {
        self.top + (self.y.hi - y) / (self.y.hi - self.y.lo) * self.height
    }

    /// The frame, ticks with their numbers, the axis titles, and grid lines when `grid`.
    pub fn draw_axes(&self, c: &mut dyn Canvas, x_title: &str, y_title: &str, grid: bool) {
        c.begin_group("axes");
        let frame = Paint::stroke(Rgb::BLACK, 1.0);
        c.rect(self.left, self.top, self.width, self.height, &frame);
        let lines = Paint::stroke(Rgb(225, 225, 225), 1.0);
        let bottom = self.top + self.height;
        let xs = self.x.ticks(6).into_iter().filter(|x| !self.whole_x || x.fract() == 0.0);
        for x in xs {
            let px = self.px(x);
            if grid {
                c.line((px, self.top), (px, bottom), &lines);
            }
            c.line((px, bottom), (px, bottom + 4.0), &frame);
            c.text((px, bottom + 16.0), 11.0, Anchor::Middle, Rgb::BLACK, &tick_label(x));
        }
        for y in self.y.ticks(5) {
            let py = self.py(y);
            if grid {
                c.line((self.left, py), (self.left + self.width, py), &lines);
            }
            c.line((self.left - 4.0, py), (self.left, py), &frame);
            c.text((self.left - 7.0, py + 4.0), 11.0, Anchor::End, Rgb::BLACK, &tick_label(y));
        }
        c.text((self.left + self.width / 2.0, bottom + 34.0), 12.0, Anchor::Middle, Rgb::BLACK, x_title);
        c.text((self.left, self.top - 8.0), 12.0, Anchor::Start, Rgb::BLACK, y_title);
        c.end_group();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spans_ticks_and_labels() {
        let s = Span::of([3.0, 7.0].into_iter(), Some(0.0));
        assert_eq!(s.lo, 0.0);
        assert!((s.hi - 7.35).abs() < 1e-9);
        assert_eq!(
            s.ticks(5),
            [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
            "a step of 1: 7.35 / 5 rounded down to 1, 2 or 5"
        );
        assert_eq!(s.ticks(3), [0.0, 2.0, 4.0, 6.0]);
        assert_eq!(Span::of([f64::NAN].into_iter(), None), Span { lo: 0.0, hi: 1.0 });
        assert_eq!(Span::of([2.0, 2.0].into_iter(), None), Span { lo: 1.5, hi: 2.5 });
        assert_eq!(tick_label(0.30000000000000004), "0.3");
        assert_eq!(tick_label(-0.0), "0");
        assert_eq!(tick_label(200.0), "200");
        let p = Plot {
            left: 10.0,
            top: 0.0,
            width: 100.0,
            height: 50.0,
            x: Span { lo: 0.0, hi: 10.0 },
            y: Span { lo: -1.0, hi: 1.0 },
            whole_x: false,
        };
        assert_eq!((p.px(5.0), p.py(1.0), p.py(-1.0)), (60.0, 0.0, 50.0));
    }
}
