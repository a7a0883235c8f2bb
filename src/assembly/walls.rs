//! A skipped block stays where it is, an obstacle from then on. Lying closer to an open site
//! than a block needs (the structure's clearance plus the goal radius), it may wall that site
//! in: the plan then leaves the site open. Said once per block and site, as a warning (its text
//! starts with [`WARNING`]), so the user can move the block by hand (`R` over it) or accept the
//! gap.

use crate::session::director::WARNING;

type Point = (f64, f64);

/// Skipped blocks already warned about, with the site each was warned for.
#[derive(Debug, Clone, Default)]
pub struct WallWatch {
    warned: Vec<(Point, usize)>,
}

/// Two positions of one skipped block closer than this are the same block, nm.
const SAME_NM: f64 = 0.3;

impl WallWatch {
    /// The warnings for skipped blocks now within `need_nm` of an open site (sites not in
    /// `filled`), each block and site once.
    pub fn check(&mut self, skipped: &[Point], sites: &[Point], filled: &[usize], need_nm: f64) -> Vec<String> {
        let mut out = Vec::new();
        for &b in skipped {
            for (i, &s) in sites.iter().enumerate() {
                let d = (b.0 - s.0).hypot(b.1 - s.1);
                let known = self.warned.iter().any(|(p, k)| *k == i && (p.0 - b.0).hypot(p.1 - b.1) < SAME_NM);
                if d < need_nm && !filled.contains(&i) && !known {
                    self.warned.push((b, i));
                    out.push(format!(
                        "{WARNING} ({:.2}, {:.2}) nm is {d:.2} nm from open site {i}, \
                         closer than the {need_nm:.2} nm a block needs there: site {i} may stay open \
                         (move the block away by hand, R over it, or accept the gap)",
                        b.0, b.1
                    ));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_skipped_block_near_an_open_site_is_said_once() {
        let mut w = WallWatch::default();
        let sites = [(0.0, 0.0), (3.0, 0.0)];
        let out = w.check(&[(0.65, 0.0)], &sites, &[], 1.5);
        assert_eq!(out.len(), 1);
        assert!(out[0].contains("0.65 nm from open site 0") && out[0].starts_with(WARNING), "{}", out[0]);
        assert!(w.check(&[(0.7, 0.0)], &sites, &[], 1.5).is_empty(), "once per block and site");
        assert!(w.check(&[(2.5, 0.0)], &sites, &[1], 1.5).is_empty(), "a filled site is not walled in");
        assert!(w.check(&[(6.0, 0.0)], &sites, &[], 1.5).is_empty(), "far away");
    }
}
