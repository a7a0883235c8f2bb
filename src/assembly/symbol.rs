//! One symbol language for a build, on the TUI map and in the report's SVG alike: each species
//! has its shape (circle, square, diamond, triangle, then round again), a site is drawn open and
//! a block filled.

/// The shape of a species' sites and blocks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// The first species.
    Circle,
    /// The second.
    Square,
    /// The third.
    Diamond,
    /// The fourth (the fifth is a circle again; colour tells them apart).
    Triangle,
}

/// The shape of species `k`.
pub fn shape(k: usize) -> Shape {
    [Shape::Circle, Shape::Square, Shape::Diamond, Shape::Triangle][k % 4]
}

impl Shape {
    /// The open glyph: a site.
    pub fn open(self) -> &'static str {
        match self {
            Self::Circle => "○",
            Self::Square => "□",
            Self::Diamond => "◇",
            Self::Triangle => "△",
        }
    }

    /// The filled glyph: a block.
    pub fn filled(self) -> &'static str {
        match self {
            Self::Circle => "●",
            Self::Square => "■",
            Self::Diamond => "◆",
            Self::Triangle => "▲",
        }
    }
}

/// The mark of a skipped block (it stays where it is, an obstacle from then on).
pub const SKIPPED: &str = "✗";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_species_of_four_has_its_own_shape_and_glyphs() {
        let glyphs: Vec<(&str, &str)> = (0..4).map(|k| (shape(k).open(), shape(k).filled())).collect();
        for (i, a) in glyphs.iter().enumerate() {
            assert_ne!(a.0, a.1);
            for b in &glyphs[i + 1..] {
                assert!(a.0 != b.0 && a.1 != b.1, "{a:?} {b:?}");
            }
        }
        assert_eq!(shape(4), Shape::Circle);
    }
}
