//! Where two adsorbates touch: each is an ellipse on the surface, its length along its axis
//! and its width across (a circle of its width for an adatom), and a hop stops where the
//! moving one first touches another (docs/simulator.md, "Neighbours").

use crate::geom::Pose;

/// A moiety's footprint on the surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Centre and orientation (the axis along +θ), surface frame.
    pub pose: Pose,
    /// Extent along the axis, nm.
    pub length_nm: f64,
    /// Extent across it, nm.
    pub width_nm: f64,
    /// Round: a circle of `width_nm`.
    pub isotropic: bool,
}

impl Footprint {
    /// Its extent from the centre towards lab direction `dir` (radians): the ellipse's radius there.
    pub fn reach_nm(&self, dir: f64) -> f64 {
        let b = self.width_nm / 2.0;
        if self.isotropic {
            return b;
        }
        let a = self.length_nm / 2.0;
        let (s, c) = (dir - self.pose.theta_deg.to_radians()).sin_cos();
        a * b / ((b * c).powi(2) + (a * s).powi(2)).sqrt()
    }

    /// The same footprint at another pose.
    fn at(self, pose: Pose) -> Self {
        Self { pose, ..self }
    }
}

/// The distance between centres at which two footprints touch along the line joining them:
/// the sum of their reaches towards each other (exact for circles; for ellipses a close
/// approximation: end to end L, side by side W).
pub fn contact_nm(a: &Footprint, b: &Footprint) -> f64 {
    let dir = (b.pose.y - a.pose.y).atan2(b.pose.x - a.pose.x);
    a.reach_nm(dir) + b.reach_nm(dir + std::f64::consts::PI)
}

/// How far apart two footprints are beyond touching, nm (negative when they overlap).
fn clearance(a: &Footprint, b: &Footprint) -> f64 {
    (a.pose.x - b.pose.x).hypot(a.pose.y - b.pose.y) - contact_nm(a, b)
}

/// Steps along a hop in which a touch is looked for; the first is then found by bisection.
const STEPS: usize = 48;

/// `mover`'s new pose after a straight hop to `new` (its orientation `new`'s all the way),
/// stopped where it first touches one of `others`. One it overlaps at the start is passed; one
/// it touches (where an earlier hop stopped it) stops it again unless it moves away.
pub fn stop_at_contact(mover: &Footprint, new: Pose, others: &[Footprint]) -> Pose {
    let old = mover.pose;
    let at = |t: f64| {
        mover.at(Pose {
            x: old.x + t * (new.x - old.x),
            y: old.y + t * (new.y - old.y),
            theta_deg: new.theta_deg,
        })
    };
    let mut first = 1.0f64;
    for o in others.iter().filter(|o| clearance(&at(0.0), o) >= 0.0) {
        let Some(k) = (1..=STEPS).find(|&k| clearance(&at(k as f64 / STEPS as f64), o) < 0.0) else {
            continue;
        };
        let (mut lo, mut hi) = ((k - 1) as f64 / STEPS as f64, k as f64 / STEPS as f64);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if clearance(&at(mid), o) < 0.0 { hi = mid } else { lo = mid }
        }
        first = first.min(lo);
    }
    if first >= 1.0 { new } else { at(first).pose }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mol(x: f64, y: f64, theta_deg: f64) -> Footprint {
        Footprint {
            pose: Pose { x, y, theta_deg },
            length_nm: 1.5,
            width_nm: 1.0,
            isotropic: false,
        }
    }

    #[test]
    fn molecules_touch_end_to_end_at_their_length_and_side_by_side_at_their_width() {
        assert!((contact_nm(&mol(0.0, 0.0, 0.0), &mol(3.0, 0.0, 180.0)) - 1.5).abs() < 1e-12);
        assert!((contact_nm(&mol(0.0, 0.0, 90.0), &mol(0.0, -2.0, 0.0)) - 1.25).abs() < 1e-12);
        assert!((contact_nm(&mol(0.0, 0.0, 0.0), &mol(0.0, 2.0, 0.0)) - 1.0).abs() < 1e-12);
        let adatom = Footprint {
            isotropic: true,
            width_nm: 0.7,
            ..mol(-2.0, 0.0, 37.0)
        };
        assert!((contact_nm(&adatom, &mol(0.0, 0.0, 0.0)) - 1.1).abs() < 1e-12);
        // At 45° to its axis an ellipse of 0.75 × 0.5 reaches 0.375 / √(0.125 + 0.28125).
        let r = mol(0.0, 0.0, 0.0).reach_nm(std::f64::consts::FRAC_PI_4);
        assert!((r - 0.375 / 0.40625f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn a_hop_stops_at_the_first_touch_and_a_touching_pair_can_part() {
        let wall = [mol(2.0, 0.0, 0.0), mol(4.0, 0.0, 0.0)];
        let stop = stop_at_contact(
            &mol(0.0, 0.0, 0.0),
            Pose {
                x: 5.0,
                y: 0.0,
                theta_deg: 0.0,
            },
            &wall,
        );
        assert!((stop.x - 0.5).abs() < 1e-9 && stop.y == 0.0, "{stop:?}");
        // Turned across its way it reaches 0.5 nm, so it gets 0.25 nm farther.
        let turned = stop_at_contact(
            &mol(0.0, 0.0, 0.0),
            Pose {
                x: 5.0,
                y: 0.0,
                theta_deg: 90.0,
            },
            &wall,
        );
        assert!((turned.x - 0.75).abs() < 1e-9, "{turned:?}");
        let apart = stop_at_contact(
            &mol(0.5, 0.0, 0.0),
            Pose {
                x: -1.0,
                y: 0.3,
                theta_deg: 0.0,
            },
            &wall,
        );
        assert_eq!(
            apart,
            Pose {
                x: -1.0,
                y: 0.3,
                theta_deg: 0.0
            }
        );
        let past = stop_at_contact(
            &mol(0.0, 3.0, 0.0),
            Pose {
                x: 5.0,
                y: 3.0,
                theta_deg: 0.0,
            },
            &wall,
        );
        assert_eq!(past.x, 5.0, "a way 3 nm off the wall is free");
    }
}
