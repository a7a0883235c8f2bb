//! One observed manipulation, as the agent learns from it, and the virtual-goal geometry that the
//! fast agent and the reference loop share.

/// What one real manipulation did, in the moiety's frame at time t.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// The real state before (bin index).
    pub state: usize,
    /// The action index taken.
    pub action: usize,
    /// Goal vector before, moiety frame (nm): the real (d_t, φ_t) as a vector.
    pub goal_vec_nm: (f64, f64),
    /// Moiety displacement Δ in its frame at t (nm).
    pub disp_nm: (f64, f64),
    /// Moiety rotation Δθ (degrees, counter-clockwise).
    pub rot_deg: f64,
}

impl Transition {
    /// Real distance to the goal before the manipulation.
    pub fn d_before(&self) -> f64 {
        self.goal_vec_nm.0.hypot(self.goal_vec_nm.1)
    }

    /// Real goal vector after, in the new moiety frame: g' = R(−Δθ)(g − Δ).
    pub fn goal_vec_after(&self) -> (f64, f64) {
        let (c, s) = (self.rot_deg.to_radians().cos(), self.rot_deg.to_radians().sin());
        let (x, y) = (self.goal_vec_nm.0 - self.disp_nm.0, self.goal_vec_nm.1 - self.disp_nm.1);
        (c * x + s * y, -s * x + c * y)
    }

    /// Real distance to the goal after.
    pub fn d_after(&self) -> f64 {
        let (x, y) = self.goal_vec_after();
        x.hypot(y)
    }
}

/// The displacement and rotation of one manipulation as f32 constants for a sweep.
#[derive(Debug, Clone, Copy)]
pub struct Motion {
    /// Δx, nm.
    pub dx: f32,
    /// Δy, nm.
    pub dy: f32,
    /// cos Δθ.
    pub cos: f32,
    /// sin Δθ.
    pub sin: f32,
}

impl Motion {
    /// The motion of a transition.
    pub fn of(t: &Transition) -> Self {
        let r = t.rot_deg.to_radians();
        Self {
            dx: t.disp_nm.0 as f32,
            dy: t.disp_nm.1 as f32,
            cos: r.cos() as f32,
            sin: r.sin() as f32,
        }
    }

    /// Virtual goal after the motion: g' = R(−Δθ)(g − Δ), in f32 as every sweep computes it.
    #[inline(always)]
    pub fn apply(&self, gx: f32, gy: f32) -> (f32, f32) {
        let (x, y) = (gx - self.dx, gy - self.dy);
        (self.cos * x + self.sin * y, -self.sin * x + self.cos * y)
    }
}
