//! The plan of a build as front-ends draw it (carried in the snapshot): the sites, filled or
//! open, which block goes to which site, the route of the move under way, progress.

use serde::{Deserialize, Serialize};

/// A lab position, nm.
pub type Point = (f64, f64);

/// One target site.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SiteView {
    /// Where it is, lab nm (after the reference's drift).
    pub at_nm: Point,
    /// A block is on it, within the goal radius.
    pub filled: bool,
    /// Its species (index into [`BuildView::species`]; 0 when there is one).
    #[serde(default)]
    pub species: usize,
}

/// The build's plan, as of the last overview.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BuildView {
    /// Every site of the structure.
    pub sites: Vec<SiteView>,
    /// Planned moves still to do: (where the block is, lab nm; its site index), next first.
    pub links: Vec<(Point, usize)>,
    /// The move under way: the block's start, its waypoints, then its site, lab nm.
    pub route: Vec<Point>,
    /// The site the move under way goes to.
    pub current_site: Option<usize>,
    /// Blocks skipped (left where they are, avoided), lab nm.
    pub skipped: Vec<Point>,
    /// Plans made so far (1 after the first overview).
    pub plans: u32,
    /// The species' names of a mixed build (empty for one species).
    #[serde(default)]
    pub species: Vec<String>,
    /// The species of the block under way (a mixed build).
    #[serde(default)]
    pub moving_species: Option<usize>,
}

impl BuildView {
    /// Sites filled.
    pub fn filled(&self) -> usize {
        self.sites.iter().filter(|s| s.filled).count()
    }

    /// `k of n sites`.
    pub fn progress(&self) -> String {
        format!("{} of {} sites", self.filled(), self.sites.len())
    }

    /// The name of a species of a mixed build (None for one species).
    pub fn species_name(&self, k: usize) -> Option<&str> {
        self.species.get(k).map(String::as_str).filter(|_| self.species.len() > 1)
    }
}

/// What the user asked of a build between two manipulations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Interrupt {
    /// Leave the moving block where it is (an obstacle from now on) and go on with the next.
    Skip,
    /// Stop the move under way, image and plan again.
    Replan,
}

impl Interrupt {
    /// The command's name.
    pub fn name(self) -> &'static str {
        match self {
            Interrupt::Skip => "skip block",
            Interrupt::Replan => "re-plan",
        }
    }

    /// Why the move ended, for the log and the report.
    pub fn why(self) -> &'static str {
        match self {
            Interrupt::Skip => "skipped by the user",
            Interrupt::Replan => "re-plan asked by the user",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_counts_filled_sites() {
        let s = |filled| SiteView {
            at_nm: (0.0, 0.0),
            filled,
            species: 0,
        };
        let v = BuildView {
            sites: vec![s(true), s(false), s(true)],
            ..Default::default()
        };
        assert_eq!(v.progress(), "2 of 3 sites");
        assert_eq!(v.species_name(0), None, "one species is not named");
        let mixed = BuildView {
            species: vec!["Ag".into(), "H2Pc".into()],
            ..v
        };
        assert_eq!(mixed.species_name(1), Some("H2Pc"));
    }
}
