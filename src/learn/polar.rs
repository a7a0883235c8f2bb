//! Fast polar binning of goal vectors, identical to [`StateSpace::bin_vec`] by construction.
//!
//! The virtual-goal sweep bins ~10⁴ vectors per manipulation; `f64::atan2` and `sqrt` dominate a
//! naive loop. Here both are computed in f32 with a cheap atan polynomial (error < 1e-6 rad).
//! Whenever a result lies within a safety margin of a bin boundary — far wider than the
//! approximation and rounding errors — the exact f64 reference decides, so the answer is always
//! the reference's.

use crate::config::space::StateSpace;

/// Bins goal vectors (moiety frame, nm) into states, fast.
#[derive(Debug, Clone)]
pub struct PolarBinner {
    space: StateSpace,
    d_min: f32,
    inv_d_step: f32,
    n_d: usize,
    phi_min_deg: f32,
    inv_phi_step: f32,
    n_phi: usize,
    /// Whole periods (in bins) added to the angle so that it is positive.
    phi_shift: f32,
    /// Fraction of a bin near a boundary where the exact path decides.
    margin_d: f32,
    margin_phi: f32,
    /// The vector path's d and φ in bins, folded: d · inv_d_step + d_off, angle · phi_scale + phi_off.
    d_off: f32,
    phi_scale: f32,
    phi_off: f32,
}

/// The fast binning of one vector: a state, or a mark that the caller must decide otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(transparent)]
pub struct Candidate(u32);

impl Candidate {
    /// Too close to a bin boundary for f32: the exact [`StateSpace::bin_vec`] decides.
    pub const UNDECIDED: Self = Self(u32::MAX);

    /// The state, when the fast path decided one.
    #[inline(always)]
    pub fn state(self) -> Option<usize> {
        (self != Self::UNDECIDED).then_some(self.0 as usize)
    }
}

/// Truncation toward zero of a value in [0, 2^23), without a libm call; one vector instruction
/// (a saturating `as i32` would be converted lane by lane).
#[inline(always)]
fn trunc_i32(x: f32) -> i32 {
    // SAFETY: callers pass finite values of magnitude below 2^23, which an i32 holds: the only
    // public way in, `Agent::learn`, rejects non-finite and out-of-range transitions first
    // (`Transition::check`), and `candidate` clamps d.
    unsafe { x.to_int_unchecked::<i32>() }
}

/// min(|x|, |y|) / max(|x|, |y|), in [0, 1] (0 for the zero vector).
#[inline(always)]
fn octant_ratio(x: f32, y: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    // max and min, not a select of the pair: that was compiled into the rest for both orders.
    let (mx, mn) = (ax.max(ay), ax.min(ay));
    if mx > 0.0 { mn / mx } else { 0.0 }
}

/// atan(t) for t in [0, 1]: the minimax odd polynomial of degree 13 (|error| < 2.5e-7 rad, 5.5e-7
/// in f32). Without the Cephes reduction at tan(π/8) it is 5 operations and a select shorter.
#[inline(always)]
fn atan_unit(t: f32) -> f32 {
    let z = t * t;
    let p = (((((6.811_795_7e-3 * z - 3.360_422_8e-2) * z + 7.962_368e-2) * z - 1.323_334_3e-1) * z + 1.980_781_6e-1) * z - 3.331_737e-1) * z
        + 9.999_961e-1;
    t * p
}

/// The angle of (x, y) in (−π, π] from a = atan of its octant ratio.
#[inline(always)]
fn unfold(a: f32, x: f32, y: f32) -> f32 {
    let mut r = if y.abs() > x.abs() { std::f32::consts::FRAC_PI_2 - a } else { a };
    // Sign bits, not comparisons, so that signed zeros follow atan2 (atan2(-0, -0) = -π).
    if x.is_sign_negative() {
        r = std::f32::consts::PI - r;
    }
    if y.is_sign_negative() { -r } else { r }
}

/// atan2(y, x) in radians, |error| < 1e-6; atan2(0, 0) = 0.
#[inline(always)]
pub fn atan2_approx(y: f32, x: f32) -> f32 {
    unfold(atan_unit(octant_ratio(x, y)), x, y)
}

impl PolarBinner {
    /// Prepares the binner for a state space.
    pub fn new(space: &StateSpace) -> Self {
        let phi_step = space.phi.step as f32;
        let phi_shift = (space.phi.len * (1 + (360.0 / space.phi_span).ceil() as usize)) as f32;
        Self {
            space: space.clone(),
            d_min: space.d.min as f32,
            inv_d_step: 1.0 / space.d.step as f32,
            n_d: space.d.len,
            phi_min_deg: space.phi.min as f32,
            inv_phi_step: 1.0 / phi_step,
            n_phi: space.phi.len,
            phi_shift,
            // f32 errors are ~1e-5 of a bin for d and ~1e-5 deg for φ; margins are 100× that.
            margin_d: 1e-3,
            margin_phi: (1e-3f32 / phi_step).max(1e-3),
            d_off: 0.5 - space.d.min as f32 / space.d.step as f32,
            phi_scale: 180.0 / std::f32::consts::PI / phi_step,
            phi_off: 0.5 + phi_shift - space.phi.min as f32 / phi_step,
        }
    }

    /// The state of goal vector (gx, gy); equal to `StateSpace::bin_vec(gx, gy)`.
    #[inline]
    pub fn bin(&self, gx: f32, gy: f32) -> usize {
        match self.try_bin(gx, gy) {
            Some(s) => s,
            None => self.space.bin_vec(gx, gy),
        }
    }

    /// Branch-free fast path for vectorised loops: the state of each vector (gx, gy) of length d,
    /// or [`Candidate::UNDECIDED`] when it is too close to a bin boundary; gx, gy must be finite.
    /// `t` is scratch of the same length. In stages, each a loop with a short dependency chain:
    /// one loop doing all of it was ~120 cycles of latency per 8 vectors, too long for the
    /// out-of-order window to overlap the next 8 with.
    #[inline(always)]
    pub fn candidates(&self, gx: &[f32], gy: &[f32], d: &[f32], t: &mut [f32], out: &mut [Candidate]) {
        for ((t, &x), &y) in t.iter_mut().zip(gx).zip(gy) {
            *t = octant_ratio(x, y);
        }
        for t in t.iter_mut() {
            *t = atan_unit(*t);
        }
        for ((t, &x), &y) in t.iter_mut().zip(gx).zip(gy) {
            *t = unfold(*t, x, y) * self.phi_scale + self.phi_off;
        }
        for ((&u, &d), out) in t.iter().zip(d).zip(out) {
            *out = self.candidate(u, d);
        }
    }

    /// The state for φ in bins u (shifted positive) and length d, or [`Candidate::UNDECIDED`].
    #[inline(always)]
    fn candidate(&self, u: f32, d: f32) -> Candidate {
        let top = self.n_d as f32;
        // Clamped into [0.5, n_d − 0.5]: truncation is floor, d beyond d_max falls in the last
        // bin, and a clamped value lies mid-bin (never near a boundary).
        let ud = (d * self.inv_d_step + self.d_off).max(0.5).min(top - 0.5);
        let kd = trunc_i32(ud);
        let d_amb = (ud - kd as f32 - 0.5).abs() > 0.5 - self.margin_d;
        // u mod n_phi in floats (an integer % would not vectorise).
        let n = self.n_phi as f32;
        let um = u - n * trunc_i32(u * (1.0 / n)) as f32;
        let k = trunc_i32(um);
        let p_amb = ((um - k as f32 - 0.5).abs() > 0.5 - self.margin_phi) | (um >= n);
        // In integers: an f32 → u32 conversion has no vector instruction (it went lane by lane).
        let s = kd.wrapping_mul(self.n_phi as i32).wrapping_add(k);
        if d_amb | p_amb { Candidate::UNDECIDED } else { Candidate(s as u32) }
    }

    /// The fast path: `None` when the vector is too close to a bin boundary to decide in f32.
    #[inline(always)]
    fn try_bin(&self, gx: f32, gy: f32) -> Option<usize> {
        let d = (gx * gx + gy * gy).sqrt();
        let ud = (d - self.d_min) * self.inv_d_step + 0.5;
        let top = (self.n_d - 1) as f32;
        let d_bin = if ud >= top + 1.0 {
            self.n_d - 1
        } else if ud <= 0.0 {
            0
        } else {
            // ud is in (0, n_d): truncation is floor, and much cheaper than a libm call.
            let kd = (ud as u32) as f32;
            let f = ud - kd;
            if f < self.margin_d || f > 1.0 - self.margin_d {
                return None;
            }
            (kd as usize).min(self.n_d - 1)
        };
        let deg = atan2_approx(gy, gx) * (180.0 / std::f32::consts::PI);
        // Shift by whole periods so u > 0 and truncation is floor.
        let u = (deg - self.phi_min_deg) * self.inv_phi_step + 0.5 + self.phi_shift;
        let k = u as u32;
        let f = u - k as f32;
        if f < self.margin_phi || f > 1.0 - self.margin_phi {
            return None;
        }
        let phi_bin = k as usize % self.n_phi;
        Some(d_bin * self.n_phi + phi_bin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::input::Input;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn atan2_approx_error_is_below_margin() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut worst = 0.0f64;
        for _ in 0..2_000_000 {
            let x: f32 = rng.random_range(-8.0..8.0);
            let y: f32 = rng.random_range(-8.0..8.0);
            let e = (atan2_approx(y, x) as f64 - (y as f64).atan2(x as f64)).abs();
            // ±π are the same direction.
            let e = e.min((e - 2.0 * std::f64::consts::PI).abs());
            worst = worst.max(e);
        }
        // The margin is 1e-3 deg = 1.7e-5 rad.
        assert!(worst < 1e-6, "worst atan2 error {worst}");
    }

    #[test]
    fn agrees_on_boundaries_and_axes() {
        let sp = Input::paper().states;
        let b = PolarBinner::new(&sp);
        for k in 0..720 {
            let phi = (-180.0 + 0.5 * k as f64).to_radians();
            for d in [0.0, 0.1, 0.3, 0.29999, 1.0999999, 4.9, 5.1, 7.0] {
                let (x, y) = ((d * phi.cos()) as f32, (d * phi.sin()) as f32);
                assert_eq!(b.bin(x, y), sp.bin_vec(x, y), "d={d} phi={}", phi.to_degrees());
            }
        }
        assert_eq!(b.bin(0.0, 0.0), sp.bin_vec(0.0, 0.0));
        assert_eq!(b.bin(-1.0, 0.0), sp.bin_vec(-1.0, 0.0));
        assert_eq!(b.bin(-1.0, -0.0), sp.bin_vec(-1.0, -0.0));
    }

    #[test]
    fn candidates_agree_with_the_reference() {
        let sp = Input::paper().states;
        let b = PolarBinner::new(&sp);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let random: Vec<(f32, f32)> = (0..20_000).map(|_| (rng.random_range(-8.0..8.0), rng.random_range(-8.0..8.0))).collect();
        // On and next to the boundaries of d and φ bins, and on the axes.
        let mut edges = vec![(0.0, 0.0), (-1.0, 0.0), (-1.0, -0.0), (0.0, -2.0)];
        for k in 0..720 {
            let phi = (-180.0 + 0.5 * k as f64).to_radians();
            for d in [0.1, 0.3, 0.29999, 1.0999999, 4.9, 5.1, 7.0] {
                edges.push(((d * phi.cos()) as f32, (d * phi.sin()) as f32));
            }
        }
        for (v, undecided_at_most) in [(random, 200), (edges, usize::MAX)] {
            let (x, y): (Vec<f32>, Vec<f32>) = v.iter().copied().unzip();
            let d: Vec<f32> = v.iter().map(|&(x, y)| (x * x + y * y).sqrt()).collect();
            let (mut t, mut out) = (vec![0.0; v.len()], vec![Candidate::UNDECIDED; v.len()]);
            b.candidates(&x, &y, &d, &mut t, &mut out);
            for (i, c) in out.iter().enumerate() {
                if let Some(s) = c.state() {
                    assert_eq!(s, sp.bin_vec(x[i], y[i]), "({}, {})", x[i], y[i]);
                }
            }
            let undecided = out.iter().filter(|c| c.state().is_none()).count();
            assert!(undecided <= undecided_at_most, "{undecided} of {} undecided", v.len());
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]
        #[test]
        fn agrees_with_reference(x in -8.0f32..8.0, y in -8.0f32..8.0) {
            let sp = Input::paper().states;
            let b = PolarBinner::new(&sp);
            prop_assert_eq!(b.bin(x, y), sp.bin_vec(x, y));
        }
    }
}
