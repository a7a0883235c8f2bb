//! Readers of STM scan files (Nanonis `.sxm`, CreaTec `[Paramco32]` `.dat`) into one [`Scan`].
//!
//! Every channel becomes a [`ScanImage`] in lab orientation (row 0 at the bottom, x right,
//! forward and backward alike); lengths are converted to nm, other units stay SI.

pub mod createc;
pub mod sxm;

use crate::image::{ScanFrame, ScanImage};
use std::path::{Path, PathBuf};

/// Which file format a scan came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Format {
    /// Nanonis `.sxm`.
    Sxm,
    /// CreaTec `[Paramco32]` `.dat`.
    Createc,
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

/// Reads a scan file; the format is told by its magic, not its extension.
pub fn read(path: &Path) -> Result<Scan, FormatError> {
    let fail = |problem: Problem| FormatError { path: path.into(), problem };
    let len = std::fs::metadata(path).map_err(|e| fail(e.into()))?.len();
    if len > MAX_DATA_BYTES as u64 {
        return Err(fail(Problem::TooLarge(format!(
            "the file has {len} bytes, a scan may have at most {MAX_DATA_BYTES}"
        ))));
    }
    let bytes = crate::util::read_capped(path, MAX_DATA_BYTES as u64).map_err(|e| fail(e.into()))?;
    parse(&bytes, path)
}

/// Refuses a frame no instrument could have scanned; `keys` name the header keys of the size,
/// the offset and the angle.
fn check_frame(f: &ScanFrame, keys: [&str; 3]) -> Result<(), Problem> {
    let [size, offset, angle] = keys;
    let out = |key: &str, value: String, allowed: String| Problem::OutOfRange {
        key: key.into(),
        value,
        allowed,
    };
    let (w, h) = f.size_nm;
    let (nx, ny) = (f.pixels.0 as f64, f.pixels.1 as f64);
    let n = crate::util::short_num;
    for side in [w, h] {
        if !(side.is_finite() && (MIN_SIDE_NM..=MAX_SIDE_NM).contains(&side)) {
            return Err(out(
                size,
                format!("{} × {} nm", n(w), n(h)),
                format!("a frame side of {MIN_SIDE_NM} … {MAX_SIDE_NM} nm"),
            ));
        }
    }
    if w / nx < MIN_PIXEL_NM || h / ny < MIN_PIXEL_NM {
        return Err(out(
            size,
            format!("{} × {} nm over {nx} × {ny} pixels", n(w), n(h)),
            format!("pixels of at least {MIN_PIXEL_NM} nm"),
        ));
    }
    let (cx, cy) = f.centre_nm;
    if !(cx.is_finite() && cy.is_finite() && cx.abs() <= MAX_OFFSET_NM && cy.abs() <= MAX_OFFSET_NM) {
        return Err(out(
            offset,
            format!("({}, {}) nm", n(cx), n(cy)),
            format!("|offset| <= {MAX_OFFSET_NM} nm"),
        ));
    }
    if !(f.angle_deg.is_finite() && f.angle_deg.abs() <= 360.0) {
        return Err(out(angle, format!("{} deg", f.angle_deg), "-360 … 360 deg".into()));
    }
    Ok(())
}

/// Most pixels of one image (4096 × 4096; one side may be up to 16 384 pixels long): far above any
/// scan a manipulation session takes, and what the detector handles in seconds. A header that
/// declares more is refused before anything is inflated or allocated.
pub const MAX_PIXELS: usize = 4096 * 4096;

/// Refuses an image of more than [`MAX_PIXELS`] pixels; `key` names the header's size key.
fn check_pixels(nx: usize, ny: usize, key: &str) -> Result<(), Problem> {
    if nx.saturating_mul(ny) > MAX_PIXELS {
        return Err(Problem::TooLarge(format!(
            "{key} = {nx} × {ny} = {} pixels, a scan may have at most {MAX_PIXELS} (4096 × 4096)",
            nx.saturating_mul(ny)
        )));
    }
    Ok(())
}

/// Refuses pixel data larger than [`MAX_DATA_BYTES`] before anything is allocated for it.
fn check_data_size(floats: u128, what: &str) -> Result<usize, Problem> {
    let bytes = floats.saturating_mul(4);
    if bytes > MAX_DATA_BYTES as u128 {
        return Err(Problem::TooLarge(format!(
            "{what} = {floats} float32 values ({bytes} bytes), a scan may decode to at most {MAX_DATA_BYTES}"
        )));
    }
    Ok(bytes as usize)
}

/// Parses the bytes of a scan file; `path` only names it in errors.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Scan, FormatError> {
    let result = if bytes.starts_with(sxm::MAGIC) {
        sxm::parse(bytes)
    } else if bytes.starts_with(createc::MAGIC) {
        createc::parse(bytes)
    } else if bytes.starts_with(b"[Param") {
        Err(Problem::Unsupported("CreaTec files other than [Paramco32] (compressed 32-bit)".into()))
    } else {
        Err(Problem::UnknownFormat)
    };
    result.map_err(|problem| FormatError { path: path.into(), problem })
}

/// Parses a float header value (decimal comma tolerated), naming the key on failure.
fn num(key: &str, value: &str) -> Result<f64, Problem> {
    let v: f64 = value.trim().replace(',', ".").parse().map_err(|_| Problem::BadValue {
        key: key.into(),
        value: value.trim().into(),
    })?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Problem::BadValue {
            key: key.into(),
            value: value.trim().into(),
        })
    }
}

/// Largest accepted image side: guards allocations against corrupted headers.
const MAX_SIDE: usize = 1 << 14;

/// Parses a pixel count in 1..=MAX_SIDE.
fn pixels(key: &str, value: &str) -> Result<usize, Problem> {
    match value.trim().parse::<usize>() {
        Ok(n) if (1..=MAX_SIDE).contains(&n) => Ok(n),
        _ => Err(Problem::BadValue {
            key: key.into(),
            value: value.trim().into(),
        }),
    }
}

/// Builds a lab-oriented image from scan-order rows: flips rows for `Down`, columns for backward.
fn orient(raw: &[f32], nx: usize, ny: usize, dir: ScanDirection, direction: Direction) -> Vec<f32> {
    let mut out = vec![0.0f32; nx * ny];
    for r in 0..ny {
        let row = if dir == ScanDirection::Down { ny - 1 - r } else { r };
        for c in 0..nx {
            let col = if direction == Direction::Backward { nx - 1 - c } else { c };
            out[row * nx + col] = raw[r * nx + c];
        }
    }
    out
}

/// Converts length channels from m to nm; other units are kept.
fn to_nm(unit: &str, data: &mut [f32]) -> String {
    if unit == "m" {
        data.iter_mut().for_each(|v| *v *= 1e9);
        "nm".into()
    } else {
        unit.into()
    }
}
