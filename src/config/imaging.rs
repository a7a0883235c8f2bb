//! `[imaging]`: the frame the session images around the moiety and how it images after a
//! manipulation (`strategy`): the same frame every time, or a small one around the predicted
//! position grown only when the moiety is not found (docs/simulator.md, "Instrument time").

use super::error::{ConfigError, within};
use serde::{Deserialize, Serialize};

/// How the session images after a manipulation.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum Strategy {
    /// Every time the frame of `frame_nm` × `pixels` (and larger ones when not found): the
    /// behaviour before issue 26.
    Fixed,
    /// The default: a frame of `local_frame_nm` at `local_pixel_nm` around the predicted position
    /// (`learn/landing.rs`); a second one around the moiety when it touches the frame's edge, or
    /// of `frame_nm` at the same pixels when it is not in the frame; the full frame only after
    /// that, or for a confidence below `min_confidence`; a build's overview at
    /// `overview_pixel_nm`.
    #[default]
    Local,
}

impl Strategy {
    /// The name in the config.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Fixed => "fixed",
            Strategy::Local => "local",
        }
    }
}

/// `[imaging]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ImagingSettings {
    /// Side of the square scan frame around the moiety, nm.
    pub frame_nm: f64,
    /// Pixels per side of a scan.
    pub pixels: usize,
    /// `fixed` or `local`.
    pub strategy: Strategy,
    /// `local`: side of the first frame after a manipulation, nm.
    pub local_frame_nm: f64,
    /// `local`: pixel size of that frame, nm (docs/detection.md: at SNR 10 the Cramér–Rao bound
    /// of the position is ~0.017 nm at 0.15 nm/px, far inside a goal radius).
    pub local_pixel_nm: f64,
    /// `local`: a detection less confident than this is re-imaged at full size.
    pub min_confidence: f64,
    /// `local`: pixel size of a build's overview, nm (that of the local frames by default, so
    /// detection sees blocks as it sees them there; at 0.2 nm it split a molecule of a mixed
    /// build into two, docs/build.md).
    pub overview_pixel_nm: f64,
}

impl Default for ImagingSettings {
    fn default() -> Self {
        Self {
            frame_nm: 6.0,
            pixels: 64,
            strategy: Strategy::Local,
            local_frame_nm: 3.0,
            local_pixel_nm: 0.15,
            min_confidence: 0.5,
            overview_pixel_nm: 0.15,
        }
    }
}

impl ImagingSettings {
    /// Checks the keys of the `local` strategy (frame_nm and pixels: `Settings::validate`).
    pub fn validate_strategy(&self) -> Result<(), ConfigError> {
        within(
            "imaging.local_frame_nm",
            self.local_frame_nm,
            1.0,
            self.frame_nm.max(1.0),
            "nm (at most frame_nm)",
        )?;
        within("imaging.local_pixel_nm", self.local_pixel_nm, 0.01, 0.5, "nm")?;
        within("imaging.min_confidence", self.min_confidence, 0.0, 1.0, "")?;
        within("imaging.overview_pixel_nm", self.overview_pixel_nm, 0.01, 1.0, "nm")
    }
}
