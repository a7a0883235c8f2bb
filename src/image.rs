//! One scan image in physical units, shared by the simulator, the readers, the detector and the UI.

/// A scan frame: where the image lies on the surface.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScanFrame {
    /// Frame centre in lab coordinates, nm.
    pub centre_nm: (f64, f64),
    /// Side lengths (width along the frame's x, height along its y), nm.
    pub size_nm: (f64, f64),
    /// Pixels (columns, rows).
    pub pixels: (usize, usize),
    /// Rotation of the frame, degrees counter-clockwise.
    pub angle_deg: f64,
}

impl ScanFrame {
    /// A square, unrotated frame.
    pub fn square(centre_nm: (f64, f64), side_nm: f64, pixels: usize) -> Self {
        Self {
            centre_nm,
            size_nm: (side_nm, side_nm),
            pixels: (pixels, pixels),
            angle_deg: 0.0,
        }
    }

    /// Pixel size (x, y), nm.
    pub fn pixel_nm(&self) -> (f64, f64) {
        (self.size_nm.0 / self.pixels.0 as f64, self.size_nm.1 / self.pixels.1 as f64)
    }

    /// Lab coordinates (nm) of a point given in frame coordinates (nm from the lower-left corner).
    pub fn to_lab(&self, fx: f64, fy: f64) -> (f64, f64) {
        let (dx, dy) = (fx - self.size_nm.0 / 2.0, fy - self.size_nm.1 / 2.0);
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        (self.centre_nm.0 + c * dx - s * dy, self.centre_nm.1 + s * dx + c * dy)
    }

    /// Frame coordinates (nm from the lower-left corner) of a lab point.
    pub fn to_frame(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.centre_nm.0, y - self.centre_nm.1);
        let (s, c) = self.angle_deg.to_radians().sin_cos();
        (c * dx + s * dy + self.size_nm.0 / 2.0, -s * dx + c * dy + self.size_nm.1 / 2.0)
    }

    /// Frame coordinates (nm) of the centre of pixel (col, row); row 0 is the bottom row.
    pub fn pixel_centre(&self, col: usize, row: usize) -> (f64, f64) {
        let (px, py) = self.pixel_nm();
        ((col as f64 + 0.5) * px, (row as f64 + 0.5) * py)
    }
}

/// A single-channel image: row-major, row 0 at the bottom (y up), in lab orientation.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanImage {
    /// Where it was taken.
    pub frame: ScanFrame,
    /// Channel name (e.g. `Z`, `Current`).
    pub channel: String,
    /// Unit of the values (e.g. `nm`, `pA`, `m`).
    pub unit: String,
    /// Values, `pixels.0 × pixels.1`, row-major from the bottom row.
    pub data: Vec<f32>,
}

impl ScanImage {
    /// Columns.
    pub fn width(&self) -> usize {
        self.frame.pixels.0
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.frame.pixels.1
    }

    /// The value at (col, row), row 0 at the bottom.
    pub fn at(&self, col: usize, row: usize) -> f32 {
        self.data[row * self.width() + col]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_round_trip_with_rotation() {
        let f = ScanFrame {
            centre_nm: (3.0, -2.0),
            size_nm: (6.0, 4.0),
            pixels: (64, 32),
            angle_deg: 30.0,
        };
        let (x, y) = f.to_lab(1.0, 3.5);
        let (fx, fy) = f.to_frame(x, y);
        assert!((fx - 1.0).abs() < 1e-12 && (fy - 3.5).abs() < 1e-12);
        assert_eq!(f.to_lab(3.0, 2.0), (3.0, -2.0));
    }
}
