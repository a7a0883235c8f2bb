//! What both readers share: header values parsed and bounded (frame, pixels, data size), and
//! rows put into lab orientation with lengths in nm.

use super::scan::{Direction, MAX_DATA_BYTES, MAX_OFFSET_NM, MAX_SIDE_NM, MIN_PIXEL_NM, MIN_SIDE_NM, Problem, ScanDirection};
use crate::image::ScanFrame;

/// Refuses a frame no instrument could have scanned; `keys` name the header keys of the size,
/// the offset and the angle.
pub fn check_frame(f: &ScanFrame, keys: [&str; 3]) -> Result<(), Problem> {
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
pub fn check_pixels(nx: usize, ny: usize, key: &str) -> Result<(), Problem> {
    if nx.saturating_mul(ny) > MAX_PIXELS {
        return Err(Problem::TooLarge(format!(
            "{key} = {nx} × {ny} = {} pixels, a scan may have at most {MAX_PIXELS} (4096 × 4096)",
            nx.saturating_mul(ny)
        )));
    }
    Ok(())
}

/// Refuses pixel data larger than [`MAX_DATA_BYTES`] before anything is allocated for it.
pub fn check_data_size(floats: u128, what: &str) -> Result<usize, Problem> {
    let bytes = floats.saturating_mul(4);
    if bytes > MAX_DATA_BYTES as u128 {
        return Err(Problem::TooLarge(format!(
            "{what} = {floats} float32 values ({bytes} bytes), a scan may decode to at most {MAX_DATA_BYTES}"
        )));
    }
    Ok(bytes as usize)
}

/// Parses a float header value (decimal comma tolerated), naming the key on failure.
pub fn num(key: &str, value: &str) -> Result<f64, Problem> {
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
pub const MAX_SIDE: usize = 1 << 14;

/// Parses a pixel count in 1..=MAX_SIDE.
pub fn pixels(key: &str, value: &str) -> Result<usize, Problem> {
    match value.trim().parse::<usize>() {
        Ok(n) if (1..=MAX_SIDE).contains(&n) => Ok(n),
        _ => Err(Problem::BadValue {
            key: key.into(),
            value: value.trim().into(),
        }),
    }
}

/// Builds a lab-oriented image from scan-order rows: flips rows for `Down`, columns for backward.
pub fn orient(raw: &[f32], nx: usize, ny: usize, dir: ScanDirection, direction: Direction) -> Vec<f32> {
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
pub fn to_nm(unit: &str, data: &mut [f32]) -> String {
    if unit == "m" {
        data.iter_mut().for_each(|v| *v *= 1e9);
        "nm".into()
    } else {
        unit.into()
    }
}
