//! What an instrument can do by itself after the tip picked the moiety up. The simulator puts the
//! moiety back (its stand-in for re-preparing tip and sample); a real instrument cannot, so the
//! session waits for the user (TUI) or stops safely (headless). The launcher injects it.

use crate::geom::Pose;

/// Puts a picked-up moiety back on the surface.
pub trait Redeposit: Send + Sync + std::fmt::Debug {
    /// Puts moiety `index` (the instrument's own numbering) back at `pose`.
    fn redeposit(&self, index: usize, pose: Pose);
    /// Puts back at `pose` a moiety the tip has picked up, if one is on the tip (the one last
    /// seen nearest `pose`); false when none is. A build's session does not know the
    /// instrument's numbering, and a block merely not found must not be moved.
    fn redeposit_lifted(&self, pose: Pose) -> bool;
}

impl Redeposit for super::sim::SimHandle {
    fn redeposit(&self, index: usize, pose: Pose) {
        super::sim::SimHandle::redeposit(self, index, pose);
    }

    fn redeposit_lifted(&self, pose: Pose) -> bool {
        super::sim::SimHandle::redeposit_lifted(self, pose)
    }
}
