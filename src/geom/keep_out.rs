//! Keep-out: where the tip may act without touching a neighbour. A pulse acts on what is under
//! the tip, so the tip must be farther than a neighbour's keep-out radius from it and nearer its
//! own block than any neighbour; a drag must pass no neighbour closer than its radius.

use super::{Xy, dist, segment_distance};

/// A moiety the tip must keep away from: its centre and keep-out radius, lab nm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeepOut {
    /// Centre, lab nm.
    pub at: Xy,
    /// No tip action comes closer than this, nm.
    pub radius_nm: f64,
}

/// Whether a pulse with the tip at `tip` on the block at `block` leaves every neighbour alone:
/// the tip is outside each keep-out radius and nearer the block than the neighbour.
pub fn pulse_clear(tip: Xy, block: Xy, others: &[KeepOut]) -> bool {
    let own = dist(tip, block);
    others.iter().all(|o| {
        let d = dist(tip, o.at);
        d >= o.radius_nm && d > own
    })
}

/// Whether a drag from `start` to `end` passes every neighbour outside its keep-out radius.
pub fn drag_clear(start: Xy, end: Xy, others: &[KeepOut]) -> bool {
    others.iter().all(|o| segment_distance(o.at, start, end) >= o.radius_nm)
}

#[cfg(test)]
mod tests {
    use super::*;

    const N: KeepOut = KeepOut {
        at: (2.0, 0.0),
        radius_nm: 1.0,
    };

    #[test]
    fn a_pulse_is_clear_outside_the_radius_and_nearer_its_own_block() {
        assert!(pulse_clear((-0.5, 0.0), (0.0, 0.0), &[N]), "behind the block");
        assert!(pulse_clear((0.5, 0.0), (0.0, 0.0), &[N]), "1.5 nm from the neighbour");
        assert!(!pulse_clear((1.2, 0.0), (0.0, 0.0), &[N]), "inside the neighbour's radius");
        // 1.02 nm from the neighbour (outside its radius) but 1.0 nm from its own block, no
        // nearer: what is nearest the tip is what a pulse moves.
        let far = KeepOut { radius_nm: 0.5, ..N };
        assert!(!pulse_clear((1.0, 0.2), (0.0, 0.0), &[far]));
        assert!(pulse_clear((0.9, 0.0), (0.0, 0.0), &[far]));
        assert!(pulse_clear((5.0, 5.0), (0.0, 0.0), &[]), "nothing to touch");
    }

    #[test]
    fn a_drag_is_clear_when_its_segment_keeps_every_radius() {
        assert!(drag_clear((-2.0, 1.5), (3.0, 1.5), &[N]), "passes 1.5 nm off");
        assert!(!drag_clear((-2.0, 0.5), (3.0, 0.5), &[N]), "passes 0.5 nm off");
        assert!(!drag_clear((-2.0, 0.0), (1.2, 0.0), &[N]), "ends inside the radius");
        assert!(drag_clear((-2.0, 0.0), (0.9, 0.0), &[N]), "ends 1.1 nm short of it");
    }
}
