//! Plane geometry every layer takes from here: lab points in nm, rotations, angle wrapping and a
//! moiety's pose. Angles are degrees, counter-clockwise from lab x.

pub mod frames;
pub mod keep_out;
pub mod labels;

use serde::{Deserialize, Serialize};

/// A lab point or vector, nm.
pub type Xy = (f64, f64);

/// Rotates `v` counter-clockwise by `deg` degrees: R(deg)·v.
pub fn rotate(v: Xy, deg: f64) -> Xy {
    Rotation::of(deg).apply(v)
}

/// Rotates `v` clockwise by `deg` degrees: R(−deg)·v, the inverse of [`rotate`].
pub fn unrotate(v: Xy, deg: f64) -> Xy {
    Rotation::of(deg).invert(v)
}

/// A rotation by a fixed angle with its sine and cosine taken once, for the many points of an
/// image (the same bits as [`rotate`] and [`unrotate`], which go through it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotation {
    sin: f64,
    cos: f64,
}

impl Rotation {
    /// The rotation by `deg` degrees counter-clockwise.
    pub fn of(deg: f64) -> Self {
        let (sin, cos) = deg.to_radians().sin_cos();
        Self { sin, cos }
    }

    /// R(deg)·v.
    pub fn apply(self, v: Xy) -> Xy {
        let (s, c) = (self.sin, self.cos);
        (c * v.0 - s * v.1, s * v.0 + c * v.1)
    }

    /// R(−deg)·v.
    pub fn invert(self, v: Xy) -> Xy {
        let (s, c) = (self.sin, self.cos);
        (c * v.0 + s * v.1, -s * v.0 + c * v.1)
    }
}

/// The unit vector R(deg)·e_x.
pub fn unit(deg: f64) -> Xy {
    rotate((1.0, 0.0), deg)
}

/// |a − b|.
pub fn dist(a: Xy, b: Xy) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// Wraps degrees into [−180, 180) (exactly: 180 maps to −180, never to 180).
pub fn wrap_deg(a: f64) -> f64 {
    let w = (a + 180.0).rem_euclid(360.0) - 180.0;
    if w >= 180.0 { -180.0 } else { w }
}

/// A moiety's pose in the lab frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Centre x, nm.
    pub x: f64,
    /// Centre y, nm.
    pub y: f64,
    /// Orientation θ, degrees (counter-clockwise from lab x).
    pub theta_deg: f64,
}

impl Pose {
    /// Rotates a vector from the moiety frame into the lab frame.
    pub fn to_lab(&self, v: Xy) -> Xy {
        rotate(v, self.theta_deg)
    }

    /// Rotates a lab vector into the moiety frame.
    pub fn to_frame(&self, v: Xy) -> Xy {
        unrotate(v, self.theta_deg)
    }
}

/// The largest 1-2-5 × 10ⁿ not above `x`.
pub fn nice(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(x.log10().floor());
    let m = x / p;
    p * if m >= 5.0 {
        5.0
    } else if m >= 2.0 {
        2.0
    } else {
        1.0
    }
}

/// Distance from `c` to the segment a–b (to `a` when the segment is a point).
pub fn segment_distance(c: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (vx, vy) = (b.0 - a.0, b.1 - a.1);
    let len2 = vx * vx + vy * vy;
    let t = if len2 > 0.0 {
        (((c.0 - a.0) * vx + (c.1 - a.1) * vy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (c.0 - a.0 - t * vx).hypot(c.1 - a.1 - t * vy)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Xy, b: Xy) -> bool {
        dist(a, b) < 1e-12
    }

    #[test]
    fn rotation_is_counter_clockwise_and_inverted_by_unrotate() {
        assert!(close(rotate((1.0, 0.0), 90.0), (0.0, 1.0)));
        assert!(close(rotate((0.0, 1.0), 90.0), (-1.0, 0.0)));
        for deg in [-170.0, -33.0, 0.0, 12.5, 179.0] {
            assert!(close(unrotate(rotate((0.3, -1.7), deg), deg), (0.3, -1.7)));
        }
    }

    #[test]
    fn wrap_stays_in_the_half_open_range() {
        assert_eq!(wrap_deg(180.0), -180.0);
        assert_eq!(wrap_deg(-180.0), -180.0);
        assert_eq!(wrap_deg(540.0), -180.0);
        assert_eq!(wrap_deg(190.0), -170.0);
        assert_eq!(wrap_deg(-190.0), 170.0);
        assert_eq!(wrap_deg(359.0), -1.0);
        for a in [-1e6, -720.5, 0.0, 179.999_999, 1e6 + 0.25] {
            let w = wrap_deg(a);
            assert!((-180.0..180.0).contains(&w), "{a} → {w}");
        }
    }

    #[test]
    fn pose_frames_round_trip() {
        let p = Pose {
            x: 1.0,
            y: 2.0,
            theta_deg: 30.0,
        };
        assert!(close(p.to_frame(p.to_lab((0.5, 0.25))), (0.5, 0.25)));
        assert!(close(p.to_lab((1.0, 0.0)), unit(30.0)));
    }
}
