//! What a detection pass finds: the features, and what it saw of the image on the way.

/// One detected feature.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Detection {
    /// Position, lab frame, nm.
    pub x_nm: f64,
    /// Position, lab frame, nm.
    pub y_nm: f64,
    /// Position from the frame's lower-left corner along the frame's x, nm.
    pub frame_x_nm: f64,
    /// Position from the frame's lower-left corner along the frame's y, nm.
    pub frame_y_nm: f64,
    /// Apparent height above the levelled background, image units (negative for depressions).
    pub height: f64,
    /// Equivalent diameter of the thresholded region, nm.
    pub size_nm: f64,
    /// Head direction, degrees CCW from lab x in [−180, 180); `None` for round features.
    pub orientation_deg: Option<f64>,
    /// Cut by the frame border.
    pub edge: bool,
    /// In [0, 1]: peak signal-to-noise times how well the expected shape fits, halved at the edge.
    pub confidence: f64,
}

/// Everything one detection pass found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Report {
    /// The features.
    pub detections: Vec<Detection>,
    /// Scan lines where a streak (tip change) was found and repaired.
    pub streak_rows: Vec<usize>,
    /// Features were bumps (+1) or depressions (−1).
    pub sign: f64,
    /// A double tip: its ghosts were dropped from `detections`.
    pub ghost: Option<Ghost>,
}

/// How to read a feature's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// Orientation only when elongated enough (and the moiety is anisotropic).
    Auto,
    /// Never an orientation.
    Round,
    /// Always fit the two-lobe model.
    Elongated,
}

/// The double tip found in one image.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Ghost {
    /// Offset from an adsorbate to its ghost, frame nm.
    pub offset_nm: (f64, f64),
    /// Mean ghost height over adsorbate height.
    pub ratio: f64,
    /// Ghost detections dropped.
    pub dropped: usize,
}
