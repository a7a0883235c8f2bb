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
        self.to_lab_by(crate::geom::Rotation::of(self.angle_deg), fx, fy)
    }

    /// [`Self::to_lab`] with the frame's rotation taken once by the caller (a whole image of points).
    pub fn to_lab_by(&self, rotation: crate::geom::Rotation, fx: f64, fy: f64) -> (f64, f64) {
        let (x, y) = rotation.apply((fx - self.size_nm.0 / 2.0, fy - self.size_nm.1 / 2.0));
        (self.centre_nm.0 + x, self.centre_nm.1 + y)
    }

    /// Frame coordinates (nm from the lower-left corner) of a lab point.
    pub fn to_frame(&self, x: f64, y: f64) -> (f64, f64) {
        let (u, v) = crate::geom::unrotate((x - self.centre_nm.0, y - self.centre_nm.1), self.angle_deg);
        (u + self.size_nm.0 / 2.0, v + self.size_nm.1 / 2.0)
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

/// Why the session took a scan: names the file the journal keeps it in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanPurpose {
    /// The usual frame around the moiety (before and after a manipulation).
    Frame,
    /// A larger frame, looking for a moiety not found in the usual one.
    Search,
    /// One of the frames along a drag's path, looking for a dropped moiety.
    Path,
    /// The frame around the reference adsorbate (drift).
    Reference,
    /// The frame where the user picked an adsorbate.
    Pick,
    /// The controller's own frame, where a moiety is located on a real instrument.
    Locate,
    /// A build's overview of the whole structure.
    Overview,
}

impl ScanPurpose {
    /// Every purpose.
    pub const ALL: [Self; 7] = [
        Self::Frame,
        Self::Search,
        Self::Path,
        Self::Reference,
        Self::Pick,
        Self::Locate,
        Self::Overview,
    ];

    /// Its name in file names and headers.
    pub fn name(self) -> &'static str {
        match self {
            Self::Frame => "frame",
            Self::Search => "search",
            Self::Path => "path",
            Self::Reference => "reference",
            Self::Pick => "pick",
            Self::Locate => "locate",
            Self::Overview => "overview",
        }
    }

    /// The purpose named `name`.
    pub fn of_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// An image of the whole work area (an overview, the controller's frame): what a disk budget
    /// keeps longest.
    pub fn is_overview(self) -> bool {
        matches!(self, Self::Overview | Self::Locate)
    }
}

/// A compact file form of an image: one JSON header line (frame, channel, unit), then the
/// values as little-endian f32, row 0 at the bottom. Read back with [`decode_f32`].
pub fn encode_f32(img: &ScanImage) -> Vec<u8> {
    let header = serde_json::json!({"schema": "mamstm.image/1", "frame": img.frame, "channel": img.channel, "unit": img.unit});
    let mut out = header.to_string().into_bytes();
    out.push(b'\n');
    out.extend(img.data.iter().flat_map(|v| v.to_le_bytes()));
    out
}

/// Reads [`encode_f32`]'s form; `None` when the bytes are not such a file.
pub fn decode_f32(bytes: &[u8]) -> Option<ScanImage> {
    let nl = bytes.iter().position(|&b| b == b'\n')?;
    let h: serde_json::Value = serde_json::from_slice(&bytes[..nl]).ok()?;
    let frame: ScanFrame = serde_json::from_value(h.get("frame")?.clone()).ok()?;
    let data: Vec<f32> = bytes[nl + 1..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    (data.len() == frame.pixels.0 * frame.pixels.1).then(|| ScanImage {
        frame,
        channel: h["channel"].as_str().unwrap_or("").into(),
        unit: h["unit"].as_str().unwrap_or("").into(),
        data,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_file_round_trip() {
        let frame = ScanFrame::square((1.0, -2.0), 6.0, 4);
        let img = ScanImage {
            frame,
            channel: "Z".into(),
            unit: "nm".into(),
            data: (0..16).map(|k| k as f32 * 0.25).collect(),
        };
        assert_eq!(decode_f32(&encode_f32(&img)), Some(img.clone()));
        assert_eq!(decode_f32(&encode_f32(&img)[..50]), None);
    }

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
