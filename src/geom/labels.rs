//! Labels that never overlap: boxes placed greedily, first come first placed, each at the first
//! of its candidate places that overlaps nothing placed before (or not at all). Units are the
//! caller's: terminal cells for the TUI map, pixels for the build report's SVG.

/// An axis-aligned box `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelBox {
    /// Left edge.
    pub x0: f64,
    /// Top (or bottom) edge.
    pub y0: f64,
    /// Right edge (exclusive).
    pub x1: f64,
    /// The other edge (exclusive).
    pub y1: f64,
}

impl LabelBox {
    /// A box of size `w` × `h` with its corner at (x, y).
    pub fn at(x: f64, y: f64, w: f64, h: f64) -> Self {
        Self {
            x0: x,
            y0: y,
            x1: x + w,
            y1: y + h,
        }
    }

    fn overlaps(&self, o: &Self) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }

    fn inside(&self, o: &Self) -> bool {
        self.x0 >= o.x0 && self.x1 <= o.x1 && self.y0 >= o.y0 && self.y1 <= o.y1
    }
}

/// The boxes taken so far, within an optional bounding area.
#[derive(Debug, Clone, Default)]
pub struct LabelPlacer {
    taken: Vec<LabelBox>,
    area: Option<LabelBox>,
}

impl LabelPlacer {
    /// A placer whose labels must lie inside `area`.
    pub fn within(area: LabelBox) -> Self {
        Self {
            taken: Vec::new(),
            area: Some(area),
        }
    }

    /// Takes `b` whatever lies there (a mark that has its one place).
    pub fn reserve(&mut self, b: LabelBox) {
        self.taken.push(b);
    }

    /// Whether `b` lies inside the area and overlaps nothing taken.
    pub fn is_free(&self, b: &LabelBox) -> bool {
        self.area.is_none_or(|a| b.inside(&a)) && !self.taken.iter().any(|t| t.overlaps(b))
    }

    /// Takes the first free candidate and returns it; None (nothing taken) when none is free.
    pub fn place(&mut self, candidates: impl IntoIterator<Item = LabelBox>) -> Option<LabelBox> {
        let b = candidates.into_iter().find(|b| self.is_free(b))?;
        self.taken.push(b);
        Some(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_label_takes_the_first_free_place_and_none_when_all_are_taken() {
        let mut p = LabelPlacer::within(LabelBox::at(0.0, 0.0, 10.0, 5.0));
        p.reserve(LabelBox::at(2.0, 2.0, 1.0, 1.0));
        let right = LabelBox::at(3.0, 2.0, 2.0, 1.0);
        let left = LabelBox::at(0.0, 2.0, 2.0, 1.0);
        assert_eq!(p.place([right, left]), Some(right));
        assert_eq!(p.place([right, left]), Some(left), "the right side is taken now");
        assert_eq!(p.place([right, left]), None);
        assert_eq!(p.place([LabelBox::at(9.0, 0.0, 2.0, 1.0)]), None, "outside the area");
        // Touching edges do not overlap.
        assert!(p.is_free(&LabelBox::at(5.0, 2.0, 1.0, 1.0)));
    }
}
