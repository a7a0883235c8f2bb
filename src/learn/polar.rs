//! Fast polar binning of goal vectors, identical to [`StateSpace::bin_vec`] by construction.
//!
//! The virtual-goal sweep bins ~10⁴ vectors per manipulation; `f64::atan2` and `sqrt` dominate a
//! naive loop. Here both are computed in f32 with a cheap atan polynomial (Cephes `atanf`, error
//! < 2e-7 rad). Whenever a result lies within a safety margin of a bin boundary — far wider than
//! the approximation error — the exact f64 reference decides, so the answer is always the
//! reference's.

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
}

/// The fast binning of one vector: a state, or a mark that the caller must decide otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(transparent)]
pub struct Candidate(u32);

impl Candidate {
    /// Too close to a bin boundary for f32: the exact [`StateSpace::bin_vec`] decides.
    pub const UNDECIDED: Self = Self(u32::MAX);
    /// Set by the virtual-goal sweep: the goal is reached, no next state is needed.
    pub const TERMINAL: Self = Self(u32::MAX - 1);

    /// The state, when the fast path decided one.
    #[inline(always)]
    pub fn state(self) -> Option<usize> {
        (self.0 < u32::MAX - 1).then_some(self.0 as usize)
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

/// atan(n / m) for 0 ≤ n ≤ m, m > 0 (Cephes atanf reduction and polynomial). The reduction
/// above tan(π/8), x = (t − 1)/(t + 1) with t = n/m, is taken as (n − m)/(n + m): one
/// division instead of two, and no rounding of t.
#[inline(always)]
fn atan_ratio(n: f32, m: f32) -> f32 {
    const TAN_PI_8: f32 = 0.414_213_57;
    let big = n > TAN_PI_8 * m;
    let (num, den) = if big { (n - m, n + m) } else { (n, m) };
    let x = num / den;
    let base = if big { std::f32::consts::FRAC_PI_4 } else { 0.0 };
    let z = x * x;
    let p = (((8.053_744_5e-2 * z - 1.387_768_6e-1) * z + 1.997_771_1e-1) * z - 3.333_295e-1) * z * x + x;
    base + p
}

/// atan2(y, x) in radians, |error| < 1e-6; atan2(0, 0) = 0.
#[inline(always)]
pub fn atan2_approx(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let (mx, mn) = if ay > ax { (ay, ax) } else { (ax, ay) };
    let mut r = if mx > 0.0 { atan_ratio(mn, mx) } else { 0.0 };
    if ay > ax {
        r = std::f32::consts::FRAC_PI_2 - r;
    }
    // Sign bits, not comparisons, so that signed zeros follow atan2 (atan2(-0, -0) = -π).
    if x.is_sign_negative() {
        r = std::f32::consts::PI - r;
    }
    if y.is_sign_negative() { -r } else { r }
}

impl PolarBinner {
    /// Prepares the binner for a state space.
    pub fn new(space: &StateSpace) -> Self {
        let phi_step = space.phi.step as f32;
        Self {
            space: space.clone(),
            d_min: space.d.min as f32,
            inv_d_step: 1.0 / space.d.step as f32,
            n_d: space.d.len,
            phi_min_deg: space.phi.min as f32,
            inv_phi_step: 1.0 / phi_step,
            n_phi: space.phi.len,
            phi_shift: (space.phi.len * (1 + (360.0 / space.phi_span).ceil() as usize)) as f32,
            // f32 errors are ~1e-5 of a bin for d and ~1e-5 deg for φ; margins are 100× that.
            margin_d: 1e-3,
            margin_phi: (1e-3f32 / phi_step).max(1e-3),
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

    /// Branch-free fast path for vectorised loops: the state, or [`Candidate::UNDECIDED`] when
    /// the vector is too close to a bin boundary. `d` is |g|; gx, gy must be finite.
    #[inline(always)]
    pub fn candidate(&self, gx: f32, gy: f32, d: f32) -> Candidate {
        let top = self.n_d as f32;
        // Clamped into [0, n_d − 0.5] so that truncation is floor and the last bin absorbs d > d_max.
        let ud_raw = (d - self.d_min) * self.inv_d_step + 0.5;
        let ud = ud_raw.max(0.0).min(top - 0.5);
        let kd_i = trunc_i32(ud);
        let fd = ud - kd_i as f32;
        // A boundary only matters strictly inside the grid.
        let d_amb = (fd < self.margin_d) & (ud_raw > 0.0) | (fd > 1.0 - self.margin_d) & (ud_raw < top - 0.5);
        let deg = atan2_approx(gy, gx) * (180.0 / std::f32::consts::PI);
        let u = (deg - self.phi_min_deg) * self.inv_phi_step + 0.5 + self.phi_shift;
        // u mod n_phi in floats (an integer % would not vectorise).
        let n = self.n_phi as f32;
        let um = u - n * trunc_i32(u * (1.0 / n)) as f32;
        let k = trunc_i32(um);
        let f = um - k as f32;
        let p_amb = (f < self.margin_phi) | (f > 1.0 - self.margin_phi) | (um >= n);
        // In integers: an f32 → u32 conversion has no vector instruction (it went lane by lane).
        let s = kd_i.wrapping_mul(self.n_phi as i32).wrapping_add(k);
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
