//! Gwyddion Simple Field (`.gsf`) files, the plain format of Gwyddion
//! (gwyddion.net/documentation/user-guide-en/gsf.html): the magic line, `Key = Value` header
//! lines, 1–4 NUL bytes that end the header on a multiple of 4, then `XRes × YRes` little-endian
//! float32 values, row by row from the top of the image, in SI base units.
//!
//! [`Field`] is a file's content as stored; [`from_image`] and [`to_image`] convert a
//! [`ScanImage`] (row 0 at the bottom, lengths in nm) to and from it, mamstm's own facts (the
//! manipulation, the scan's purpose, the frame's angle) in free keys `mamstm_*`.

use super::header::{check_data_size, check_frame, check_pixels};
use super::scan::{Channel, Direction, Format, MAX_DATA_BYTES, Problem, Scan, ScanDirection};
use crate::image::{ScanFrame, ScanImage};
use std::path::Path;

/// The first line of every GSF file.
pub const MAGIC: &[u8] = b"Gwyddion Simple Field 1.0\n";

/// Schema of mamstm's free keys (`mamstm_schema`).
pub const SCHEMA: &str = "mamstm.gsf/1";

/// Longest header read (64 KiB): a header longer than that is not a scan's.
pub const MAX_HEADER_BYTES: usize = 1 << 16;

/// A GSF file's content as stored: the standard fields, the free keys, the values top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    /// Columns (`XRes`).
    pub xres: usize,
    /// Rows (`YRes`).
    pub yres: usize,
    /// Width in `xy_units` (`XReal`; the format's default 1).
    pub xreal: f64,
    /// Height in `xy_units` (`YReal`; default 1).
    pub yreal: f64,
    /// Horizontal offset of the left edge (`XOffset`; default 0).
    pub xoffset: f64,
    /// Vertical offset (`YOffset`; default 0).
    pub yoffset: f64,
    /// Lateral unit (`XYUnits`), a base unit such as `m`.
    pub xy_units: Option<String>,
    /// Unit of the values (`ZUnits`), a base unit such as `m` or `A`.
    pub z_units: Option<String>,
    /// The channel's title (`Title`).
    pub title: Option<String>,
    /// Every other header line, in file order.
    pub extra: Vec<(String, String)>,
    /// `xres × yres` values, row-major, the first row the top one.
    pub data: Vec<f32>,
}

impl Field {
    /// The value of free key `key`.
    pub fn extra(&self, key: &str) -> Option<&str> {
        self.extra.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
}

/// A header value as one line: line breaks, NULs, other control characters and `=` (which some
/// readers split on) become spaces, outer whitespace goes.
pub fn sanitise(value: &str) -> String {
    let v: String = value.chars().map(|c| if c.is_control() || c == '=' { ' ' } else { c }).collect();
    v.trim().to_string()
}

/// A header key as the format wants it: an identifier (ASCII letters, digits, `_`, not a digit
/// first).
fn is_identifier(key: &str) -> bool {
    let mut c = key.chars();
    c.next().is_some_and(|f| f.is_ascii_alphabetic() || f == '_') && c.all(|x| x.is_ascii_alphanumeric() || x == '_')
}

/// The standard keys, never free ones.
const STANDARD: [&str; 9] = ["XRes", "YRes", "XReal", "YReal", "XOffset", "YOffset", "XYUnits", "ZUnits", "Title"];

/// The bytes of a GSF file. Refused: no pixels, a data length other than `xres × yres`, a
/// size or offset that is not finite (or a size not positive), a free key that is not an
/// identifier or is a standard key; values are [`sanitise`]d.
pub fn encode(f: &Field) -> Result<Vec<u8>, Problem> {
    if f.xres == 0 || f.yres == 0 || f.data.len() != f.xres.saturating_mul(f.yres) {
        return Err(Problem::Inconsistent(format!(
            "{} values for {} × {} pixels",
            f.data.len(),
            f.xres,
            f.yres
        )));
    }
    let sizes = [
        ("XReal", f.xreal, true),
        ("YReal", f.yreal, true),
        ("XOffset", f.xoffset, false),
        ("YOffset", f.yoffset, false),
    ];
    for (key, v, positive) in sizes {
        if !v.is_finite() || (positive && v <= 0.0) {
            return Err(Problem::BadValue {
                key: key.into(),
                value: v.to_string(),
            });
        }
    }
    let mut h = String::from_utf8_lossy(MAGIC).into_owned();
    let mut line = |k: &str, v: &str| h.push_str(&format!("{k} = {}\n", sanitise(v)));
    line("XRes", &f.xres.to_string());
    line("YRes", &f.yres.to_string());
    for (key, v, _) in sizes {
        line(key, &format!("{v:e}"));
    }
    let optional = [("XYUnits", &f.xy_units), ("ZUnits", &f.z_units), ("Title", &f.title)];
    for (key, v) in optional {
        if let Some(v) = v {
            line(key, v);
        }
    }
    for (k, v) in &f.extra {
        if !is_identifier(k) || STANDARD.contains(&k.as_str()) {
            return Err(Problem::BadValue {
                key: k.clone(),
                value: v.clone(),
            });
        }
        line(k, v);
    }
    let mut out = h.into_bytes();
    // At least one NUL, and the data start on a multiple of 4.
    let pad = 4 - out.len() % 4;
    out.resize(out.len() + pad, 0);
    out.reserve(4 * f.data.len());
    out.extend(f.data.iter().flat_map(|v| v.to_le_bytes()));
    Ok(out)
}

/// Reads the bytes of a GSF file, strictly: the magic line, a UTF-8 header of `Key = Value`
/// lines (keys identifiers, each once) ending in a line feed, `XRes` and `YRes` present, the
/// padding the format prescribes, and exactly `4 · XRes · YRes` data bytes after it.
pub fn parse(bytes: &[u8]) -> Result<Field, Problem> {
    if !bytes.starts_with(MAGIC) {
        return Err(Problem::Inconsistent(
            "not a Gwyddion Simple Field: the first line is not exactly 'Gwyddion Simple Field 1.0'".into(),
        ));
    }
    let within = &bytes[..bytes.len().min(MAX_HEADER_BYTES)];
    let Some(end) = within.iter().position(|&b| b == 0) else {
        return Err(if bytes.len() > MAX_HEADER_BYTES {
            Problem::TooLarge(format!("no NUL ends the header within {MAX_HEADER_BYTES} bytes"))
        } else {
            Problem::Truncated {
                what: "the header (no NUL ends it)",
                got: bytes.len(),
                want: bytes.len() + 1,
            }
        });
    };
    if bytes[end - 1] != b'\n' {
        return Err(Problem::Inconsistent(
            "the last header line does not end in a line feed before the NUL padding".into(),
        ));
    }
    let text = std::str::from_utf8(&bytes[MAGIC.len()..end]).map_err(|e| Problem::Inconsistent(format!("the header is not UTF-8: {e}")))?;
    let mut pairs: Vec<(String, String)> = Vec::new();
    for (i, l) in text.lines().enumerate() {
        if l.trim().is_empty() {
            continue;
        }
        let Some((k, v)) = l.split_once('=') else {
            return Err(Problem::Inconsistent(format!("header line {} has no '=': '{}'", i + 2, short(l))));
        };
        let (k, v) = (k.trim(), v.trim());
        if !is_identifier(k) {
            return Err(Problem::BadValue {
                key: short(k),
                value: short(v),
            });
        }
        if pairs.iter().any(|(p, _)| p == k) {
            return Err(Problem::Inconsistent(format!("header key '{k}' appears twice")));
        }
        pairs.push((k.into(), v.into()));
    }
    let take = |key: &str| pairs.iter().position(|(k, _)| k == key).map(|i| pairs[i].1.clone());
    let res = |key: &str| -> Result<usize, Problem> {
        let v = take(key).ok_or_else(|| Problem::MissingKey(key.into()))?;
        match v.parse::<usize>() {
            Ok(n) if n >= 1 => Ok(n),
            _ => Err(Problem::BadValue {
                key: key.into(),
                value: short(&v),
            }),
        }
    };
    let (xres, yres) = (res("XRes")?, res("YRes")?);
    check_pixels(xres, yres, "XRes × YRes")?;
    let real = |key: &str, default: f64, positive: bool| -> Result<f64, Problem> {
        let Some(v) = take(key) else { return Ok(default) };
        match v.parse::<f64>() {
            Ok(x) if x.is_finite() && (!positive || x > 0.0) => Ok(x),
            _ => Err(Problem::BadValue {
                key: key.into(),
                value: short(&v),
            }),
        }
    };
    let (xreal, yreal) = (real("XReal", 1.0, true)?, real("YReal", 1.0, true)?);
    let (xoffset, yoffset) = (real("XOffset", 0.0, false)?, real("YOffset", 0.0, false)?);
    let pad = 4 - end % 4;
    let start = end + pad;
    if bytes.len() < start || bytes[end..start].iter().any(|&b| b != 0) {
        return Err(Problem::Inconsistent(format!(
            "the header of {end} bytes must be followed by {pad} NUL bytes (a header with its padding is a multiple of 4)"
        )));
    }
    let want = check_data_size(xres as u128 * yres as u128, "XRes × YRes")?;
    let got = bytes.len() - start;
    if got < want {
        return Err(Problem::Truncated { what: "the data", got, want });
    }
    if got > want {
        return Err(Problem::Inconsistent(format!(
            "{got} data bytes, XRes × YRes = {xres} × {yres} takes {want}"
        )));
    }
    let data = bytes[start..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let extra = pairs.iter().filter(|(k, _)| !STANDARD.contains(&k.as_str())).cloned().collect();
    Ok(Field {
        xres,
        yres,
        xreal,
        yreal,
        xoffset,
        yoffset,
        xy_units: take("XYUnits"),
        z_units: take("ZUnits"),
        title: take("Title"),
        extra,
        data,
    })
}

/// At most 60 characters of a hostile value, for an error.
fn short(s: &str) -> String {
    match s.char_indices().nth(60) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_string(),
    }
}

/// Reads a GSF file (at most [`MAX_HEADER_BYTES`] of header and a scan's largest data).
pub fn read(path: &Path) -> Result<Field, Problem> {
    let cap = (MAX_DATA_BYTES + MAX_HEADER_BYTES) as u64;
    let len = std::fs::metadata(path)?.len();
    if len > cap {
        return Err(Problem::TooLarge(format!("the file has {len} bytes, a GSF scan may have at most {cap}")));
    }
    parse(&crate::util::read_capped(path, cap)?)
}

/// Where a saved scan came from, for its free keys.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Provenance<'a> {
    /// Manipulations done when the scan was taken (`mamstm_manipulation`).
    pub manipulation: u64,
    /// The scan's number among those taken since (`mamstm_scan`).
    pub scan: u32,
    /// Why it was taken (`mamstm_purpose`, e.g. `frame`, `overview`).
    pub purpose: &'a str,
}

/// SI base unit of `unit` and the power of ten to it (`nm` → `m`, -9; `pA` → `A`, -12; `Å` →
/// `m`, -10); a unit this does not know stays, power 0.
pub fn si_base(unit: &str) -> (String, i32) {
    const BASES: [&str; 7] = ["m", "A", "V", "Hz", "N", "s", "W"];
    const PREFIXES: [(&str, i32); 10] = [
        ("f", -15),
        ("p", -12),
        ("n", -9),
        ("u", -6),
        ("µ", -6),
        ("μ", -6),
        ("m", -3),
        ("k", 3),
        ("M", 6),
        ("G", 9),
    ];
    if BASES.contains(&unit) {
        return (unit.into(), 0);
    }
    if unit == "Å" {
        return ("m".into(), -10);
    }
    for (p, e) in PREFIXES {
        if let Some(base) = unit.strip_prefix(p).filter(|b| BASES.contains(b)) {
            return (base.into(), e);
        }
    }
    (unit.into(), 0)
}

/// `v · 10^e`, correctly rounded (a division by an exact power for e < 0: `6 nm` is `6e-9 m`, not
/// `6.000000000000001e-9`).
fn times_ten_to(v: f64, e: i32) -> f64 {
    if e < 0 { v / 10f64.powi(-e) } else { v * 10f64.powi(e) }
}

/// A scan as a [`Field`]: top row first, values in SI base units, the frame as `XReal × YReal`
/// (m) with its lower-left corner at `XOffset, YOffset` as if unrotated about its centre (the
/// centre is the offset plus half the size), the angle, channel and unit as the session had them
/// in free keys.
pub fn from_image(img: &ScanImage, p: &Provenance) -> Field {
    let f = &img.frame;
    let (w, h) = (f.pixels.0.max(1), f.pixels.1);
    let (z_unit, e) = si_base(&img.unit);
    let data = img.data.chunks(w).rev().flatten().map(|&v| times_ten_to(v as f64, e) as f32).collect();
    let m = |nm: f64| times_ten_to(nm, -9);
    let (sx, sy) = (m(f.size_nm.0), m(f.size_nm.1));
    let title = format!("{} m{:06}-{} {}", img.channel, p.manipulation, p.scan, p.purpose);
    let extra = [
        ("mamstm_schema", SCHEMA.to_string()),
        ("mamstm_manipulation", p.manipulation.to_string()),
        ("mamstm_scan", p.scan.to_string()),
        ("mamstm_purpose", p.purpose.to_string()),
        ("mamstm_channel", img.channel.clone()),
        ("mamstm_unit", img.unit.clone()),
        ("mamstm_angle_deg", f.angle_deg.to_string()),
    ];
    Field {
        xres: w,
        yres: h,
        xreal: sx,
        yreal: sy,
        xoffset: m(f.centre_nm.0 - f.size_nm.0 / 2.0),
        yoffset: m(f.centre_nm.1 - f.size_nm.1 / 2.0),
        xy_units: Some("m".into()),
        z_units: Some(z_unit),
        title: Some(title),
        extra: extra.into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
        data,
    }
}

/// A [`Field`] as a scan: lengths in nm, row 0 at the bottom, the values back in the unit the
/// session had (`mamstm_unit`) or, for another program's file, in `ZUnits` (`m` as nm). Refused:
/// lateral units other than `m`, a frame no instrument scans.
pub fn to_image(f: &Field) -> Result<ScanImage, Problem> {
    if let Some(u) = f.xy_units.as_deref().filter(|u| *u != "m") {
        return Err(Problem::Unsupported(format!("XYUnits = {u} (only m)")));
    }
    let angle_deg = match f.extra("mamstm_angle_deg") {
        None => 0.0,
        Some(a) => a.parse::<f64>().map_err(|_| Problem::BadValue {
            key: "mamstm_angle_deg".into(),
            value: short(a),
        })?,
    };
    let nm = |m: f64| times_ten_to(m, 9);
    let frame = ScanFrame {
        centre_nm: (nm(f.xoffset) + nm(f.xreal) / 2.0, nm(f.yoffset) + nm(f.yreal) / 2.0),
        size_nm: (nm(f.xreal), nm(f.yreal)),
        pixels: (f.xres, f.yres),
        angle_deg,
    };
    check_frame(&frame, ["XReal", "XOffset", "mamstm_angle_deg"])?;
    if f.data.len() != f.xres.saturating_mul(f.yres) {
        return Err(Problem::Inconsistent(format!(
            "{} values for {} × {} pixels",
            f.data.len(),
            f.xres,
            f.yres
        )));
    }
    let z = f.z_units.clone().unwrap_or_default();
    let (unit, e) = match f.extra("mamstm_unit").map(|u| (u, si_base(u))) {
        Some((u, (base, e))) if base == z => (u.to_string(), e),
        _ if z == "m" => ("nm".to_string(), -9),
        _ => (z, 0),
    };
    let data = f
        .data
        .chunks(f.xres)
        .rev()
        .flatten()
        .map(|&v| times_ten_to(v as f64, -e) as f32)
        .collect();
    let channel = f.extra("mamstm_channel").or(f.title.as_deref()).unwrap_or("").to_string();
    Ok(ScanImage { frame, channel, unit, data })
}

/// A [`Field`] as a [`Scan`] of one forward channel (`mamstm detect` on a kept image): the
/// header's lines as the scan's header, no bias or setpoint (the format has no key for them).
pub fn to_scan(f: &Field) -> Result<Scan, Problem> {
    let image = to_image(f)?;
    let mut header = vec![
        ("XRes".to_string(), f.xres.to_string()),
        ("YRes".to_string(), f.yres.to_string()),
        ("XReal".to_string(), f.xreal.to_string()),
        ("YReal".to_string(), f.yreal.to_string()),
    ];
    header.extend(f.extra.iter().cloned());
    Ok(Scan {
        format: Format::Gsf,
        frame: image.frame,
        scan_dir: ScanDirection::Down,
        bias_v: None,
        setpoint: None,
        channels: vec![Channel {
            direction: Direction::Forward,
            image,
        }],
        header,
    })
}

/// A scan a run kept in `images/`: a `.gsf` file, or the `.f32` form of runs from before (one
/// JSON header line, then the values; [`crate::image::decode_f32`]), told apart by the magic.
pub fn decode_saved(bytes: &[u8]) -> Result<ScanImage, Problem> {
    if bytes.starts_with(MAGIC) {
        return to_image(&parse(bytes)?);
    }
    crate::image::decode_f32(bytes).ok_or_else(|| Problem::Inconsistent("neither a Gwyddion Simple Field nor mamstm's older .f32 image".into()))
}
