//! Colour maps for STM images: grey, and viridis (perceptually uniform, readable in grey and by
//! most colour-blind readers; matplotlib's map, CC0, as 9 anchors interpolated linearly).

use super::canvas::Rgb;

/// A colour map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColourMap {
    /// Black to white.
    Grey,
    /// Dark blue through green to yellow.
    Viridis,
}

/// Viridis at 0, 1/8, …, 1.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (68, 1, 84),
    (71, 44, 122),
    (59, 82, 139),
    (44, 113, 142),
    (33, 145, 140),
    (40, 174, 128),
    (94, 201, 98),
    (170, 220, 50),
    (253, 231, 37),
];

impl ColourMap {
    /// The colour of `t` in 0–1 (clamped; NaN is the low end).
    pub fn at(self, t: f64) -> Rgb {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        match self {
            Self::Grey => {
                let v = (t * 255.0).round() as u8;
                Rgb(v, v, v)
            }
            Self::Viridis => {
                let s = t * 8.0;
                let i = (s.floor() as usize).min(7);
                let f = s - i as f64;
                let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
                let mix = |p: u8, q: u8| (f64::from(p) + (f64::from(q) - f64::from(p)) * f).round() as u8;
                Rgb(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
            }
        }
    }
}

/// The range that maps `values` to colours: from the 1st to the 99th percentile of the finite
/// ones (a spike or a dropout does not flatten the rest), widened where all are equal.
pub fn robust_range(values: &[f32]) -> (f64, f64) {
    let mut v: Vec<f32> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (0.0, 1.0);
    }
    v.sort_by(f32::total_cmp);
    let q = |p: f64| f64::from(v[((v.len() - 1) as f64 * p).round() as usize]);
    let (lo, hi) = (q(0.01), q(0.99));
    if hi > lo { (lo, hi) } else { (lo - 0.5, lo + 0.5) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_and_middle_of_the_maps() {
        assert_eq!(ColourMap::Grey.at(0.0), Rgb::BLACK);
        assert_eq!(ColourMap::Grey.at(2.0), Rgb::WHITE);
        assert_eq!(ColourMap::Viridis.at(0.0), Rgb(68, 1, 84));
        assert_eq!(ColourMap::Viridis.at(1.0), Rgb(253, 231, 37));
        assert_eq!(ColourMap::Viridis.at(0.5), Rgb(33, 145, 140));
        assert_eq!(ColourMap::Viridis.at(f64::NAN), Rgb(68, 1, 84));
        // Lightness rises along viridis: its green channel does, monotonically.
        let g: Vec<u8> = (0..=64).map(|i| ColourMap::Viridis.at(f64::from(i) / 64.0).1).collect();
        assert!(g.windows(2).all(|w| w[0] <= w[1]), "{g:?}");
    }

    #[test]
    fn a_spike_does_not_set_the_range() {
        let mut v: Vec<f32> = (0..1000).map(|i| (i % 10) as f32).collect();
        v[3] = 1e6;
        v[4] = f32::NAN;
        let (lo, hi) = robust_range(&v);
        assert!(lo == 0.0 && hi == 9.0, "{lo} {hi}");
        assert_eq!(robust_range(&[2.0; 5]), (1.5, 2.5));
    }
}
