//! Strays: a moving block that comes closer to another moiety than half of what its route keeps
//! from it (at most half the clearance) ends its move, and the rest is planned again.

use super::plan::Move;
use super::route::min_clearance;

/// A lab position, nm.
type Point = (f64, f64);

/// A move stops when the block comes closer to another moiety than this fraction of what its
/// route keeps from it.
const STRAY_FRACTION: f64 = 0.5;

/// Every other moiety of the overview with the least distance the moving block may come to it:
/// half of what its route keeps (at most half the clearance). Closer, a pulse meant for the block
/// may move the neighbour (the simulator's pulse reaches 3 nm) and the two end up touching, where
/// detection and tracking can no longer tell them apart.
pub fn stray_limits(m: &Move, blocks: &[Point], fixed: &[Point], clearance: f64) -> Vec<(Point, f64)> {
    blocks
        .iter()
        .enumerate()
        .filter(|&(j, _)| j != m.block)
        .map(|(_, &c)| c)
        .chain(fixed.iter().copied())
        // A parked skipped block is among `fixed`: it does not stray from itself.
        .filter(|c| (c.0 - m.from_nm.0).hypot(c.1 - m.from_nm.1) > 0.0)
        .map(|c| (c, STRAY_FRACTION * clearance.min(min_clearance(m.from_nm, &m.path_nm, c))))
        .collect()
}

/// How the reason of a stray starts (a stray counts a third of a failure towards skipping).
pub const STRAYED: &str = "strayed to";

/// Why a block at `at` has strayed: the first moiety it is closer to than allowed.
pub fn stray(keep_out: &[(Point, f64)], at: Point) -> Option<String> {
    let (c, lim) = keep_out.iter().find(|(c, lim)| (c.0 - at.0).hypot(c.1 - at.1) < *lim)?;
    Some(format!(
        "strayed to ({:.2}, {:.2}) nm, {:.2} nm from the moiety at ({:.2}, {:.2}) nm (kept: ≥ {lim:.2} nm)",
        at.0,
        at.1,
        (c.0 - at.0).hypot(c.1 - at.1),
        c.0,
        c.1
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_move_strays_within_half_of_what_its_route_keeps() {
        let m = Move {
            block: 0,
            site: 0,
            from_nm: (0.0, 0.0),
            path_nm: vec![(10.0, 0.0)],
        };
        // Block 1 is passed at 3 nm (limit: half the 2.5 nm clearance), block 2 starts 1.2 nm
        // off (limit 0.6 nm), the fixed adsorbate is 5.4 nm from the route's end.
        let blocks = [(0.0, 0.0), (5.0, 3.0), (0.0, -1.2)];
        let k = stray_limits(&m, &blocks, &[(12.0, 5.0)], 2.5);
        let lims: Vec<f64> = k.iter().map(|c| c.1).collect();
        assert_eq!(lims.len(), 3, "the moving block is not its own obstacle");
        assert!(
            (lims[0] - 1.25).abs() < 1e-9 && (lims[1] - 0.6).abs() < 1e-9 && (lims[2] - 1.25).abs() < 1e-9,
            "{lims:?}"
        );
        assert_eq!(stray(&k, (0.0, 0.0)), None, "where it starts");
        assert_eq!(stray(&k, (5.0, 1.5)), None, "inside the clearance, but not half way");
        let why = stray(&k, (5.0, 2.0)).expect("1 nm from block 1");
        assert!(why.contains("(5.00, 3.00)"), "{why}");
        assert!(stray(&k, (0.3, -0.8)).expect("0.5 nm from block 2").contains("(0.00, -1.20)"));
    }
}
