//! What the move under way keeps its tip off (every other moiety with its species' keep-out
//! radius) and the parking moves of blocks that wall in a site.

use super::super::labelled::Labelled;
use super::super::park::park_move;
use super::super::plan::{Move, Plan};
use super::{BuildDirector, Point, SAME_BLOCK_NM};
use crate::geom::keep_out::KeepOut;
use crate::vision::pipeline::NEIGHBOUR_NM;

impl BuildDirector {
    /// The keep-out radius of species k, nm (the largest for an adsorbate of no species).
    fn radius_of(&self, k: Option<usize>) -> f64 {
        let r = &self.p.keep_out_nm;
        k.and_then(|k| r.get(k).copied()).unwrap_or_else(|| r.iter().copied().fold(0.0, f64::max))
    }

    /// What the tip keeps away from during move `m`: every other block, the skipped ones, the
    /// reference and the filled sites, each with its species' radius.
    pub(super) fn tip_keep_out(&self, m: &Move, blocks: &Labelled, skipped: &Labelled, plan: &Plan, sites: &[Point]) -> Vec<KeepOut> {
        let ko = |at: Point, k: Option<usize>| KeepOut {
            at,
            radius_nm: self.radius_of(k),
        };
        let others = (0..blocks.at.len())
            .filter(|&j| j != m.block)
            .map(|j| ko(blocks.at[j], blocks.species.get(j).copied()));
        let skipped = skipped.at.iter().zip(&skipped.species).map(|(&p, &k)| ko(p, Some(k)));
        // The site the moving block leaves (a repair moves a filled neighbour) is no obstacle.
        let filled = (plan.filled.iter().filter(|f| f.1 != m.block)).map(|&(s, _)| ko(sites[s], self.structure.site_species.get(s).copied()));
        let all = others.chain(skipped).chain(self.reference.map(|r| ko(r, None))).chain(filled);
        // A parked skipped block is among the skipped: it is not its own obstacle.
        all.filter(|k| (k.at.0 - m.from_nm.0).hypot(k.at.1 - m.from_nm.1) >= NEIGHBOUR_NM)
            .collect()
    }

    /// A parking move when the plan is blocked by a block that moves in no plan (`park.rs`);
    /// at most two a site, so parking never loops.
    pub(super) fn park(&mut self, plan: &Plan, blocks: &[Point], fixed: &[Point], sites: &[Point]) -> Option<Move> {
        if self.parks >= 2 * sites.len() {
            return None;
        }
        let room = (self.structure.clearance_nm, self.p.radius_nm);
        let m = park_move(plan, blocks, fixed, usize::from(self.reference.is_some()), sites, room, self.p.bounds)?;
        let near = |p: &Point| (p.0 - m.from_nm.0).hypot(p.1 - m.from_nm.1) < SAME_BLOCK_NM;
        if m.block >= blocks.len() && self.user_skips.iter().any(near) {
            // The user said to leave it where it is.
            return None;
        }
        self.parks += 1;
        if m.block >= blocks.len() {
            // A skipped block gets its chance again: from here on it is a block like any other.
            let d = |p: &Point| (p.0 - m.from_nm.0).hypot(p.1 - m.from_nm.1);
            self.skipped.retain(|p| d(p) >= SAME_BLOCK_NM);
            let mut r = self.report.lock().unwrap_or_else(|p| p.into_inner());
            r.skipped_nm.retain(|p| d(&(p[0], p[1])) >= SAME_BLOCK_NM);
        }
        Some(m)
    }
}
