//! Readers of STM scan files (Nanonis `.sxm`, CreaTec `[Paramco32]` `.dat`, and the Gwyddion
//! Simple Field `.gsf` files a run keeps its scans in: [`gsf`]) into one [`Scan`].
//!
//! Every channel becomes a [`ScanImage`] in lab orientation (row 0 at the bottom, x right,
//! forward and backward alike); lengths are converted to nm, other units stay SI.

pub mod createc;
pub mod gsf;
pub mod header;
pub mod scan;
pub mod sxm;

pub use header::MAX_PIXELS;
pub use scan::{
    Channel, Direction, Format, FormatError, MAX_DATA_BYTES, MAX_OFFSET_NM, MAX_SIDE_NM, MIN_PIXEL_NM, MIN_SIDE_NM, Problem, Scan, ScanDirection,
    Setpoint,
};

use std::path::Path;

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

/// Parses the bytes of a scan file; `path` only names it in errors.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Scan, FormatError> {
    let result = if bytes.starts_with(sxm::MAGIC) {
        sxm::parse(bytes)
    } else if bytes.starts_with(createc::MAGIC) {
        createc::parse(bytes)
    } else if bytes.starts_with(gsf::MAGIC) {
        gsf::parse(bytes).and_then(|f| gsf::to_scan(&f))
    } else if bytes.starts_with(b"[Param") {
        Err(Problem::Unsupported("CreaTec files other than [Paramco32] (compressed 32-bit)".into()))
    } else {
        Err(Problem::UnknownFormat)
    };
    result.map_err(|problem| FormatError { path: path.into(), problem })
}
