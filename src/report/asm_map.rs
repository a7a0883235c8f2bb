//! The Action Space Mask as a (v, z) map: one cell per measured pair, coloured by its verdict.

use crate::config::mask_file::{MaskFileDoc, Verdict};
use crate::figure::axes::{Plot, Span};
use crate::figure::canvas::{Anchor, Canvas, Paint, Rgb};

/// The figure's size, px.
pub const SIZE: (f64, f64) = (640.0, 340.0);

/// A verdict's colour and name in the legend.
fn look(v: Verdict) -> (Rgb, &'static str) {
    match v {
        Verdict::Moved => (Rgb(0, 150, 60), "moved"),
        Verdict::Unchanged => (Rgb(170, 170, 170), "unchanged"),
        Verdict::PickedUp => (Rgb(192, 57, 43), "picked up"),
        Verdict::NotMeasured => (Rgb(245, 245, 245), "not measured"),
    }
}

/// The distinct values of `v`, sorted.
fn levels(v: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut l: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    l.sort_by(f64::total_cmp);
    l.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    l
}

/// The smallest gap between neighbours (1 for a single level).
fn step(l: &[f64]) -> f64 {
    let s = l.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
    if s.is_finite() && s > 0.0 { s } else { 1.0 }
}

/// Draws the mask: bias across, approach up, a legend of the verdicts with their counts.
pub fn draw(c: &mut dyn Canvas, m: &MaskFileDoc) {
    let vs = levels(m.pairs.iter().map(|p| p.v_mV));
    let zs = levels(m.pairs.iter().map(|p| p.z_nm));
    let (dv, dz) = (step(&vs), step(&zs));
    let span = |l: &[f64], d: f64| Span {
        lo: l.first().copied().unwrap_or(0.0) - d / 2.0,
        hi: l.last().copied().unwrap_or(1.0) + d / 2.0,
    };
    let p = Plot {
        left: 64.0,
        top: 30.0,
        width: SIZE.0 - 84.0,
        height: SIZE.1 - 110.0,
        x: span(&vs, dv),
        y: span(&zs, dz),
        whole_x: false,
    };
    c.begin_group("asm");
    for pair in &m.pairs {
        let (colour, name) = look(pair.verdict);
        let (x0, x1) = (p.px(pair.v_mV - dv / 2.0), p.px(pair.v_mV + dv / 2.0));
        let (y0, y1) = (p.py(pair.z_nm + dz / 2.0), p.py(pair.z_nm - dz / 2.0));
        c.rect(
            x0,
            y0,
            x1 - x0,
            y1 - y0,
            &Paint {
                stroke: Some(Rgb::WHITE),
                ..Paint::fill(colour)
            }
            .class(name),
        );
    }
    c.end_group();
    p.draw_axes(c, "bias v (mV)", "approach z (nm)", false);
    let mut x = p.left;
    let y = SIZE.1 - 18.0;
    for v in [Verdict::Moved, Verdict::Unchanged, Verdict::PickedUp, Verdict::NotMeasured] {
        let (colour, name) = look(v);
        let n = m.pairs.iter().filter(|p| p.verdict == v).count();
        c.rect(
            x,
            y - 10.0,
            12.0,
            12.0,
            &Paint {
                stroke: Some(Rgb::GREY),
                ..Paint::fill(colour)
            },
        );
        let label = format!("{name} ({n})");
        c.text((x + 16.0, y), 11.0, Anchor::Start, Rgb::BLACK, &label);
        x += 30.0 + 6.5 * label.len() as f64;
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn levels_and_their_step() {
        let l = super::levels([200.0, 100.0, 200.0, 400.0, f64::NAN].into_iter());
        assert_eq!(l, [100.0, 200.0, 400.0]);
        assert_eq!(super::step(&l), 100.0);
        assert_eq!(super::step(&[5.0]), 1.0);
    }
}
