//! What a scan file reads into: the [`Scan`] with its channels and setpoint, and the errors of
//! reading one, with the bounds every reader holds it to.

use crate::image::{ScanFrame, ScanImage};
use std::path::PathBuf;

/// Which file format a scan came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Format {
    /// Nanonis `.sxm`.
    Sxm,
    /// CreaTec `[Paramco32]` `.dat`.
    Createc,
    /// Gwyddion Simple Field `.gsf` (one channel; what a run keeps its scans in).
    Gsf,
}

/// Fast-scan direction of a channel's frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Direction {
    /// Left to right.
    Forward,
    /// Right to left (stored mirrored; mirrored back on reading).
    Backward,
}

/// Slow-scan direction: the order in which lines were recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum ScanDirection {
    /// First line at the bottom.
    Up,
    /// First line at the top.
    Down,
}

/// One recorded channel in one fast-scan direction.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// Forward or backward.
    pub direction: Direction,
    /// The image (name in `image.channel`, unit in `image.unit`).
    pub image: ScanImage,
}

/// A feedback setpoint as the header gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct Setpoint {
    /// Value in `unit`.
    pub value: f64,
    /// Unit (e.g. `A`).
    pub unit: String,
}

/// A scan read from a file.
#[derive(Debug, Clone)]
pub struct Scan {
    /// Source format.
    pub format: Format,
    /// Frame in instrument coordinates, nm (centre = scan offset).
    pub frame: ScanFrame,
    /// Slow-scan direction.
    pub scan_dir: ScanDirection,
    /// Sample bias, V, when the header gives it.
    pub bias_v: Option<f64>,
    /// Feedback setpoint, when the header gives it.
    pub setpoint: Option<Setpoint>,
    /// All channels, forward before backward for each name.
    pub channels: Vec<Channel>,
    /// The raw header, key/value pairs in file order.
    pub header: Vec<(String, String)>,
}

impl Scan {
    /// Value of the first header entry with this key.
    pub fn header_value(&self, key: &str) -> Option<&str> {
        self.header.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    /// The channel named `name` (case-insensitive) in `dir`; `None` name picks the Z channel.
    pub fn channel(&self, name: Option<&str>, dir: Direction) -> Option<&Channel> {
        let want = name.unwrap_or("Z");
        self.channels
            .iter()
            .find(|c| c.direction == dir && c.image.channel.eq_ignore_ascii_case(want))
    }

    /// Channel names (each once, in file order).
    pub fn channel_names(&self) -> Vec<&str> {
        let mut names: Vec<&str> = Vec::new();
        for c in &self.channels {
            if !names.contains(&c.image.channel.as_str()) {
                names.push(&c.image.channel);
            }
        }
        names
    }
}

/// What is wrong with a file, without its name.
#[derive(Debug, thiserror::Error)]
pub enum Problem {
    /// The file could not be read.
    #[error("cannot read the file: {0}")]
    Io(#[from] std::io::Error),
    /// Neither format's magic.
    #[error("unknown format: neither a Nanonis .sxm (':NANONIS_VERSION:') nor a CreaTec .dat ('[Paramco32]')")]
    UnknownFormat,
    /// A format variant this reader does not handle.
    #[error("unsupported variant: {0}")]
    Unsupported(String),
    /// A required header key is absent.
    #[error("header key '{0}' is missing")]
    MissingKey(String),
    /// A header value does not parse or is out of range.
    #[error("header key '{key}' has a bad value '{value}'")]
    BadValue {
        /// The key.
        key: String,
        /// Its value as found.
        value: String,
    },
    /// Fewer data bytes than the header announces.
    #[error("truncated: {what} has {got} bytes, the header announces {want}")]
    Truncated {
        /// Which part.
        what: &'static str,
        /// Bytes present.
        got: usize,
        /// Bytes expected.
        want: usize,
    },
    /// The parts of the file disagree.
    #[error("inconsistent: {0}")]
    Inconsistent(String),
    /// A calibration value outside what an instrument can produce.
    #[error("header key '{key}' = {value}: allowed: {allowed}")]
    OutOfRange {
        /// The key.
        key: String,
        /// The value as read (with its unit).
        value: String,
        /// The plausible range.
        allowed: String,
    },
    /// The file or its data would need more memory than a scan may take.
    #[error("too large: {0}")]
    TooLarge(String),
}

/// A reading error: the file and what is wrong with it.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct FormatError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub problem: Problem,
}

/// Largest scan file read, and the most bytes of pixel data a file may decode to (1 GiB; the
/// real scans are 0.1–5 MB, a 4096² × 8-channel float32 file is 512 MiB).
pub const MAX_DATA_BYTES: usize = 1 << 30;

/// Smallest plausible frame side, nm: below an atom's size nothing can be scanned.
pub const MIN_SIDE_NM: f64 = 0.05;
/// Largest plausible frame side, nm (100 µm: beyond any STM scanner's range).
pub const MAX_SIDE_NM: f64 = 1e5;
/// Smallest plausible pixel, nm (1 pm: finer than any scanner's resolution).
pub const MIN_PIXEL_NM: f64 = 1e-3;
/// Largest plausible |frame offset|, nm (1 mm: the whole sample).
pub const MAX_OFFSET_NM: f64 = 1e6;
