//! Positions with their species side by side, as the director sorts an overview's detections.

/// A lab position, nm.
type Point = (f64, f64);

/// Positions with their species, side by side (the planner takes them apart).
#[derive(Debug, Default)]
pub struct Labelled {
    /// Positions, lab nm.
    pub at: Vec<Point>,
    /// The species of each.
    pub species: Vec<usize>,
}

impl Labelled {
    /// One more position and its species.
    pub fn push(&mut self, p: Point, k: usize) {
        self.at.push(p);
        self.species.push(k);
    }
}
