//! Text on the map that never overlaps: every label goes through one placer in cell units, in
//! priority order (axes and the scale bar first, then marks, then the names beside them), so a
//! site number is never covered by a skipped block's ✗ or the tip's label by a goal number.

use crate::geom::labels::{LabelBox, LabelPlacer};
use crate::ui::viewport::Bounds;
use ratatui::text::Line as TextLine;
use ratatui::widgets::canvas::Context;

/// The labels of one map frame.
pub struct MapLabels {
    placer: LabelPlacer,
    b: Bounds,
    cols: f64,
    rows: f64,
}

impl MapLabels {
    /// Labels for a canvas of `cols` × `rows` cells showing `b`.
    pub fn new(b: Bounds, cols: u16, rows: u16) -> Self {
        let (cols, rows) = (f64::from(cols.max(2)), f64::from(rows.max(2)));
        Self {
            placer: LabelPlacer::within(LabelBox::at(0.0, 0.0, cols, rows)),
            b,
            cols,
            rows,
        }
    }

    /// The cell of a lab point, as ratatui's canvas puts text there (it truncates).
    fn cell(&self, x: f64, y: f64) -> (f64, f64) {
        let col = ((x - self.b.x[0]) * (self.cols - 1.0) / (self.b.x[1] - self.b.x[0])).floor();
        let row = ((self.b.y[1] - y) * (self.rows - 1.0) / (self.b.y[1] - self.b.y[0])).floor();
        (col, row)
    }

    /// A lab point that the canvas puts in cell (col, row).
    fn world(&self, col: f64, row: f64) -> (f64, f64) {
        let (w, h) = (self.b.x[1] - self.b.x[0], self.b.y[1] - self.b.y[0]);
        let x = self.b.x[0] + ((col + 0.5) * w / (self.cols - 1.0)).min(w);
        let y = self.b.y[1] - ((row + 0.5) * h / (self.rows - 1.0)).min(h);
        (x, y)
    }

    /// Prints `line` at (x, y) whatever lies there (a mark with one place), and takes its cells.
    pub fn fixed(&mut self, ctx: &mut Context, x: f64, y: f64, line: TextLine<'static>) {
        let (c, r) = self.cell(x, y);
        self.placer.reserve(LabelBox::at(c, r, line.width() as f64, 1.0));
        ctx.print(x, y, line);
    }

    /// Prints `line` in the top row from the second column (the first holds the y ticks).
    pub fn top_left(&mut self, ctx: &mut Context, line: TextLine<'static>) {
        self.placer.reserve(LabelBox::at(1.0, 0.0, line.width() as f64, 1.0));
        let (x, y) = self.world(1.0, 0.0);
        ctx.print(x, y, line);
    }

    /// Prints `line` at (x, y) when its cells are free; otherwise beside the point (see
    /// [`Self::beside`]); where it went, or None (nothing printed) when all are taken.
    pub fn near(&mut self, ctx: &mut Context, x: f64, y: f64, line: TextLine<'static>) -> Option<(f64, f64)> {
        self.put(ctx, (x, y), true, line)
    }

    /// Prints `line` beside the point (x, y), never on it (the point holds a mark already):
    /// right, left, above, below, then the diagonals.
    pub fn beside(&mut self, ctx: &mut Context, x: f64, y: f64, line: TextLine<'static>) -> Option<(f64, f64)> {
        self.put(ctx, (x, y), false, line)
    }

    /// Prints at the first free spot around (x, y) (on it first when `on`); where it went (lab
    /// nm), or None when none was free.
    fn put(&mut self, ctx: &mut Context, (x, y): (f64, f64), on: bool, line: TextLine<'static>) -> Option<(f64, f64)> {
        let (c, r) = self.cell(x, y);
        let w = line.width() as f64;
        let around = [
            (1.0, 0.0),
            (-w, 0.0),
            (0.0, -1.0),
            (0.0, 1.0),
            (1.0, -1.0),
            (-w, -1.0),
            (1.0, 1.0),
            (-w, 1.0),
        ];
        let spots = on.then_some((0.0, 0.0)).into_iter().chain(around);
        let b = self.placer.place(spots.map(|(dc, dr)| LabelBox::at(c + dc, r + dr, w, 1.0)))?;
        let (x, y) = self.world(b.x0, b.y0);
        ctx.print(x, y, line);
        Some((x, y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_and_cell_agree() {
        let l = MapLabels::new(
            Bounds {
                x: [-5.0, 5.0],
                y: [-3.0, 3.0],
            },
            40,
            12,
        );
        for (c, r) in [(0.0, 0.0), (39.0, 11.0), (17.0, 5.0)] {
            let (x, y) = l.world(c, r);
            assert_eq!(l.cell(x, y), (c, r), "cell ({c}, {r}) at ({x}, {y})");
        }
    }
}
