//! Benchmark scenes with ground truth, in shapes the session's simulator renderer does not draw:
//! Gaussian, Lorentzian and halo-ringed atoms, two-lobe and four-lobe molecules, dark-core
//! molecules, in pairs and triples at a set spacing, with white noise at a set peak SNR, tilt,
//! per-line offsets, streaks and a double-tip ghost. Every draw comes from the seeded stream.

use super::params::Expected;
use crate::image::{ScanFrame, ScanImage};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::PI;

/// Apparent height of every adsorbate's brightest point, nm.
pub const AMPLITUDE_NM: f64 = 0.1;

/// The shape of an adsorbate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Profile {
    /// Gaussian atom, σ = d / 3.5.
    Gaussian,
    /// Lorentzian atom (long tails), the same width at 22 % of the peak.
    Lorentzian,
    /// Gaussian atom in a dark standing-wave ring (−20 % at 0.85 d).
    Halo,
    /// Molecule: two round lobes 0.6 L apart (the second at 80 %), width 0.6 L.
    TwoLobe,
    /// Molecule: four round lobes on a square, 0.6 D across.
    FourLobe,
    /// Molecule: a bright ring of radius 0.3 D around a dark core.
    DarkCore,
}

impl Profile {
    /// Every profile, atoms first.
    pub const ALL: [Profile; 6] = [
        Self::Gaussian,
        Self::Lorentzian,
        Self::Halo,
        Self::TwoLobe,
        Self::FourLobe,
        Self::DarkCore,
    ];

    /// The name in the benchmark table.
    pub fn name(self) -> &'static str {
        match self {
            Self::Gaussian => "gaussian atom",
            Self::Lorentzian => "lorentzian atom",
            Self::Halo => "halo atom",
            Self::TwoLobe => "two-lobe mol.",
            Self::FourLobe => "four-lobe mol.",
            Self::DarkCore => "dark-core mol.",
        }
    }

    /// The default size: 0.6 nm atoms, 1.5 nm molecules (the "diameter" spacings refer to).
    pub fn size_nm(self) -> f64 {
        match self {
            Self::Gaussian | Self::Lorentzian | Self::Halo => 0.6,
            _ => 1.5,
        }
    }

    /// What the detector is told to expect.
    pub fn expected(self) -> Expected {
        let d = self.size_nm();
        match self {
            Self::TwoLobe => Expected {
                length_nm: d,
                width_nm: 0.6 * d,
                isotropic: false,
            },
            _ => Expected {
                length_nm: d,
                width_nm: d,
                isotropic: true,
            },
        }
    }

    /// Height at (u, v) from the centre in the adsorbate's own axes, relative to the peak.
    fn height(self, u: f64, v: f64, d: f64) -> f64 {
        let r = u.hypot(v);
        let g = |x: f64, y: f64, s: f64| (-0.5 * (x * x + y * y) / (s * s)).exp();
        match self {
            Self::Gaussian => g(u, v, d / 3.5),
            Self::Lorentzian => 1.0 / (1.0 + (r / (d / 3.8)).powi(2)),
            Self::Halo => g(u, v, d / 3.5) - 0.2 * (-0.5 * ((r - 0.85 * d) / (0.15 * d)).powi(2)).exp(),
            Self::TwoLobe => g(u - 0.3 * d, v, 0.6 * d / 3.5) + 0.8 * g(u + 0.3 * d, v, 0.6 * d / 3.5),
            Self::FourLobe => [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]
                .iter()
                .map(|(a, b)| g(u - 0.3 * d * a, v - 0.3 * d * b, d / 7.0))
                .sum(),
            Self::DarkCore => (-0.5 * ((r - 0.3 * d) / (d / 10.0)).powi(2)).exp(),
        }
    }

    /// Beyond this distance (nm) the adsorbate is not drawn.
    fn reach(self, d: f64) -> f64 {
        if self == Self::Lorentzian { 5.0 * d } else { 1.5 * d }
    }
}

/// Scan imperfections of a scene.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Artefacts {
    /// Background plane (20 and −13 pm/nm).
    pub tilt: bool,
    /// Per-line offsets, σ in units of the white-noise σ.
    pub line_offsets: f64,
    /// Streaks (tip changes): this many line segments of +1.5 × the peak height.
    pub streaks: usize,
    /// A second tip 0.7 d away at 25 % of the height: a ghost copy of every adsorbate.
    pub ghost: bool,
    /// A second tip 1.8 d away at 45 % of the height: a ghost beside every adsorbate, a
    /// feature of its own (not in the truth).
    pub far_ghost: bool,
}

/// One benchmark condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Condition {
    /// Adsorbate shape.
    pub profile: Profile,
    /// Centre-to-centre distance in a cluster, in sizes (diameters).
    pub spacing: f64,
    /// Pixel size, nm.
    pub pixel_nm: f64,
    /// Peak height over the white-noise σ.
    pub snr: f64,
    /// Imperfections.
    pub artefacts: Artefacts,
}

/// A rendered scene and where its adsorbates are (frame nm).
pub struct Scene {
    /// The topograph (channel Z, nm).
    pub image: ScanImage,
    /// True centres, frame nm.
    pub truth: Vec<(f64, f64)>,
}

/// Offset of the far ghost, in adsorbate sizes (1.8 sizes away).
const FAR_GHOST: (f64, f64) = (1.5, -1.0);

/// Side of every scene, in adsorbate sizes.
const FRAME_SIZES: f64 = 14.0;

/// Renders condition `c` with the stream of `seed`.
pub fn scene(c: &Condition, seed: u64) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let d = c.profile.size_nm();
    let side = FRAME_SIZES * d;
    let n = (side / c.pixel_nm).round() as usize;
    let frame = ScanFrame::square((side / 2.0, side / 2.0), n as f64 * c.pixel_nm, n);
    let placed = layout(side, d, c.spacing * d, &mut rng);
    let mut z = vec![0.0f64; n * n];
    for &(x, y, th) in &placed {
        draw(&mut z, n, c, (x, y), th, 1.0);
        if c.artefacts.ghost {
            draw(&mut z, n, c, (x + 0.6 * d, y + 0.35 * d), th, 0.25);
        }
        if c.artefacts.far_ghost {
            draw(&mut z, n, c, (x + FAR_GHOST.0 * d, y + FAR_GHOST.1 * d), th, 0.45);
        }
    }
    add_noise(&mut z, n, c, &mut rng);
    Scene {
        image: ScanImage {
            frame,
            channel: "Z".into(),
            unit: "nm".into(),
            data: z.iter().map(|&v| v as f32).collect(),
        },
        truth: placed.iter().map(|p| (p.0, p.1)).collect(),
    }
}

/// Clusters of two or three adsorbates `gap` apart (random angles), clusters at least
/// max(gap, 2.5 d) from each other and d from the border; (x, y, orientation).
fn layout(side: f64, d: f64, gap: f64, rng: &mut ChaCha8Rng) -> Vec<(f64, f64, f64)> {
    let mut out: Vec<(f64, f64, f64)> = Vec::new();
    let clear = gap.max(2.5 * d);
    for _ in 0..400 {
        let (x0, y0) = (rng.random_range(d..side - d), rng.random_range(d..side - d));
        let a = rng.random_range(0.0..2.0 * PI);
        let bend = rng.random_range(-1.2..1.2);
        let k = if rng.random_bool(0.5) { 2 } else { 3 };
        let mut members = vec![(x0, y0)];
        members.push((x0 + gap * a.cos(), y0 + gap * a.sin()));
        if k == 3 {
            members.push((x0 - gap * (a + bend).cos(), y0 - gap * (a + bend).sin()));
        }
        let inside = members.iter().all(|&(x, y)| x > d && y > d && x < side - d && y < side - d);
        let apart = members.iter().all(|&(x, y)| out.iter().all(|o| (o.0 - x).hypot(o.1 - y) >= clear));
        let compact = k == 2 || (members[1].0 - members[2].0).hypot(members[1].1 - members[2].1) >= gap;
        if inside && apart && compact {
            out.extend(members.into_iter().map(|(x, y)| (x, y, rng.random_range(-PI..PI))));
        }
    }
    out
}

/// Adds one adsorbate (peak `scale` × the amplitude) centred at `at` (frame nm).
fn draw(z: &mut [f64], n: usize, c: &Condition, at: (f64, f64), theta: f64, scale: f64) {
    let d = c.profile.size_nm();
    let reach = c.profile.reach(d);
    let p = c.pixel_nm;
    let lo = |v: f64| ((v - reach) / p).floor().max(0.0) as usize;
    let hi = |v: f64| (((v + reach) / p).ceil().max(0.0) as usize).min(n);
    let (s, co) = theta.sin_cos();
    for r in lo(at.1)..hi(at.1) {
        for col in lo(at.0)..hi(at.0) {
            let (dx, dy) = ((col as f64 + 0.5) * p - at.0, (r as f64 + 0.5) * p - at.1);
            let (u, v) = (co * dx + s * dy, -s * dx + co * dy);
            z[r * n + col] += scale * AMPLITUDE_NM * c.profile.height(u, v, d);
        }
    }
}

fn add_noise(z: &mut [f64], n: usize, c: &Condition, rng: &mut ChaCha8Rng) {
    let sigma = AMPLITUDE_NM / c.snr;
    let white = Normal::new(0.0, sigma).expect("finite σ");
    let line = Normal::new(0.0, (c.artefacts.line_offsets * sigma).max(0.0)).expect("finite σ");
    let p = c.pixel_nm;
    let mut streak_rows: Vec<(usize, usize, usize)> = (0..c.artefacts.streaks)
        .map(|_| {
            let start = rng.random_range(0..n / 2);
            (rng.random_range(0..n), start, rng.random_range(start + n / 3..n))
        })
        .collect();
    streak_rows.sort();
    for r in 0..n {
        let offset = line.sample(rng);
        for col in 0..n {
            let v = &mut z[r * n + col];
            *v += offset + white.sample(rng);
            if c.artefacts.tilt {
                *v += 0.020 * (col as f64 * p) - 0.013 * (r as f64 * p);
            }
        }
        for &(_, a, b) in streak_rows.iter().filter(|s| s.0 == r) {
            z[r * n + a..r * n + b].iter_mut().for_each(|v| *v += 1.5 * AMPLITUDE_NM);
        }
    }
}
