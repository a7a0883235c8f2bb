//! State space (d, φ) and action space (v, z, y, x), with binning by nearest grid point.

use super::grid::Grid;

/// The state space: distance d to the goal and angle φ between orientation and goal direction.
#[derive(Debug, Clone)]
pub struct StateSpace {
    /// Distance grid, nm (closed).
    pub d: Grid,
    /// Angle grid, degrees (half-open, periodic).
    pub phi: Grid,
    /// Period of φ in degrees (360, or 360/n for an n-fold symmetric moiety).
    pub phi_span: f64,
}

impl StateSpace {
    /// Builds the space from validated grids.
    pub fn new(d: Grid, phi: Grid) -> Self {
        let phi_span = phi.step * phi.len as f64;
        Self { d, phi, phi_span }
    }

    /// Number of states |S|.
    pub fn len(&self) -> usize {
        self.d.len * self.phi.len
    }

    /// Always false: a validated space has states.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Flat index of (distance bin, angle bin).
    pub fn index(&self, d_bin: usize, phi_bin: usize) -> usize {
        d_bin * self.phi.len + phi_bin
    }

    /// (distance bin, angle bin) of a flat index.
    pub fn split(&self, s: usize) -> (usize, usize) {
        (s / self.phi.len, s % self.phi.len)
    }

    /// Wraps an angle into [phi_min, phi_min + span).
    pub fn wrap_phi(&self, phi_deg: f64) -> f64 {
        let w = (phi_deg - self.phi.min).rem_euclid(self.phi_span) + self.phi.min;
        // rem_euclid can return exactly span for tiny negative inputs.
        if w >= self.phi.min + self.phi_span { self.phi.min } else { w }
    }

    /// Distance bin: nearest grid point, beyond d_max in the last bin.
    pub fn d_bin(&self, d_nm: f64) -> usize {
        let u = (d_nm - self.d.min) / self.d.step + 0.5;
        if u <= 0.0 { 0 } else { (u.floor() as usize).min(self.d.len - 1) }
    }

    /// Angle bin: nearest grid point on the circle.
    pub fn phi_bin(&self, phi_deg: f64) -> usize {
        let u = (self.wrap_phi(phi_deg) - self.phi.min) / self.phi.step + 0.5;
        (u.floor() as usize) % self.phi.len
    }

    /// The state of a continuous (d, φ).
    pub fn bin(&self, d_nm: f64, phi_deg: f64) -> usize {
        self.index(self.d_bin(d_nm), self.phi_bin(phi_deg))
    }

    /// The state of a goal vector g (nm) in the moiety frame: d = |g|, φ = atan2(g_y, g_x).
    /// This is the reference binning; [`crate::learn::polar::PolarBinner`] must agree with it.
    pub fn bin_vec(&self, gx: f32, gy: f32) -> usize {
        let (x, y) = (gx as f64, gy as f64);
        self.bin((x * x + y * y).sqrt(), y.atan2(x).to_degrees())
    }

    /// Bin centre (d nm, φ deg) of a state.
    pub fn centre(&self, s: usize) -> (f64, f64) {
        let (i, j) = self.split(s);
        (self.d.value(i), self.phi.value(j))
    }

    /// Bin centre as a goal vector in the moiety frame, nm.
    pub fn centre_vec(&self, s: usize) -> (f32, f32) {
        let (d, phi) = self.centre(s);
        let r = phi.to_radians();
        ((d * r.cos()) as f32, (d * r.sin()) as f32)
    }

    /// Canonical description for hashes and file headers.
    pub fn describe(&self) -> String {
        format!("d={} phi={}", self.d.describe(), self.phi.describe())
    }
}

/// A (v, z) pair as indices into the v and z grids.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct VzPair {
    /// Index into the bias grid.
    pub v: usize,
    /// Index into the approach grid.
    pub z: usize,
}

/// The allowed (v, z) pairs, in the order they index the action space.
#[derive(Debug, Clone, PartialEq)]
pub struct Mask {
    /// Allowed pairs.
    pub pairs: Vec<VzPair>,
}

impl Mask {
    /// A mask from its pairs.
    pub fn new(pairs: Vec<VzPair>) -> Self {
        Self { pairs }
    }

    /// Whether a pair is allowed.
    pub fn allows(&self, p: VzPair) -> bool {
        self.pairs.contains(&p)
    }
}

/// One action in physical units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Action {
    /// Bias, mV.
    pub v_mv: f64,
    /// Approach from imaging height, nm.
    pub z_nm: f64,
    /// Tip x in the moiety frame (vertical) or drag end relative to the goal (lateral), nm.
    pub x_nm: f64,
    /// Tip y, same frame, nm.
    pub y_nm: f64,
}

/// The action space: mask pairs × (y, x) positions. Index a = pair · |pos| + y · |x| + x.
#[derive(Debug, Clone)]
pub struct ActionSpace {
    /// Bias grid, mV.
    pub v: Grid,
    /// Approach grid, nm.
    pub z: Grid,
    /// y grid, nm.
    pub y: Grid,
    /// x grid, nm.
    pub x: Grid,
    /// Allowed (v, z) pairs.
    pub mask: Mask,
}

impl ActionSpace {
    /// Builds the space.
    pub fn new(v: Grid, z: Grid, y: Grid, x: Grid, mask: Mask) -> Self {
        Self { v, z, y, x, mask }
    }

    /// Number of tip positions per (v, z) pair.
    pub fn n_pos(&self) -> usize {
        self.x.len * self.y.len
    }

    /// Number of actions |A| after the mask.
    pub fn len(&self) -> usize {
        self.mask.pairs.len() * self.n_pos()
    }

    /// Always false: a validated space has actions.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of actions without the mask.
    pub fn unmasked_len(&self) -> usize {
        self.v.len * self.z.len * self.n_pos()
    }

    /// The action at an index.
    pub fn action(&self, a: usize) -> Action {
        let p = self.mask.pairs[a / self.n_pos()];
        let pos = a % self.n_pos();
        Action {
            v_mv: self.v.value(p.v),
            z_nm: self.z.value(p.z),
            y_nm: self.y.value(pos / self.x.len),
            x_nm: self.x.value(pos % self.x.len),
        }
    }

    /// Index of the action with pair `pair` (mask index) at the nearest grid position to
    /// (x, y), or `None` when (x, y) lies outside the box by more than half a step.
    pub fn snap(&self, pair: usize, x_nm: f64, y_nm: f64) -> Option<usize> {
        let xi = self.x.nearest_within(x_nm)?;
        let yi = self.y.nearest_within(y_nm)?;
        Some(pair * self.n_pos() + yi * self.x.len + xi)
    }

    /// Canonical description for hashes and file headers.
    pub fn describe(&self) -> String {
        let pairs: Vec<String> = self.mask.pairs.iter().map(|p| format!("{}/{}", p.v, p.z)).collect();
        format!(
            "v={} z={} y={} x={} mask={}",
            self.v.describe(),
            self.z.describe(),
            self.y.describe(),
            self.x.describe(),
            pairs.join(",")
        )
    }
}

#[cfg(test)]
mod tests {
    use crate::config::input::Input;
    use proptest::prelude::*;

    #[test]
    fn paper_sizes() {
        let i = Input::paper();
        assert_eq!(i.states.len(), 9360);
        assert_eq!(i.actions.len(), 4235);
        assert_eq!(i.actions.unmasked_len(), 17 * 11 * 121);
    }

    #[test]
    fn phi_wraps_at_plus_minus_180() {
        let s = Input::paper().states;
        assert_eq!(s.phi_bin(-180.0), 0);
        assert_eq!(s.phi_bin(180.0), 0);
        assert_eq!(s.phi_bin(179.6), 0);
        assert_eq!(s.phi_bin(179.4), 359);
        assert_eq!(s.phi_bin(-179.6), 0);
        assert_eq!(s.phi_bin(540.0), 0);
        assert_eq!(s.phi_bin(0.0), 180);
    }

    #[test]
    fn d_beyond_max_is_last_bin() {
        let s = Input::paper().states;
        assert_eq!(s.d_bin(5.0), 25);
        assert_eq!(s.d_bin(50.0), 25);
        assert_eq!(s.d_bin(0.09), 0);
        assert_eq!(s.d_bin(0.11), 1);
    }

    proptest! {
        #[test]
        fn centre_of_a_bin_bins_to_itself(s in 0usize..9360) {
            let sp = Input::paper().states;
            let (d, phi) = sp.centre(s);
            prop_assert_eq!(sp.bin(d, phi), s);
            if d > 0.0 {
                let (x, y) = sp.centre_vec(s);
                prop_assert_eq!(sp.bin_vec(x, y), s);
            }
        }

        #[test]
        fn binning_is_nearest(d in 0.0f64..5.0, phi in -720.0f64..720.0) {
            let sp = Input::paper().states;
            let (cd, cphi) = sp.centre(sp.bin(d, phi));
            prop_assert!((cd - d).abs() <= 0.1 + 1e-9);
            let dphi = (cphi - phi).rem_euclid(360.0);
            prop_assert!(dphi.min(360.0 - dphi) <= 0.5 + 1e-9);
        }

        #[test]
        fn wrapped_angle_is_in_range(phi in -1e4f64..1e4) {
            let sp = Input::paper().states;
            let w = sp.wrap_phi(phi);
            prop_assert!((-180.0..180.0).contains(&w), "{w}");
        }
    }
}
