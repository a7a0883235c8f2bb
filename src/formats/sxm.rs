//! Nanonis `.sxm`: `:KEY:` header lines, `:SCANIT_END:`, bytes 0x1A 0x04, then float32 frames.

use super::header::{check_data_size, check_frame, check_pixels, num, orient, pixels, to_nm};
use super::scan::{Channel, Direction, Format, Problem, Scan, ScanDirection, Setpoint};
use crate::image::{ScanFrame, ScanImage};

/// The first bytes of every `.sxm` file.
pub const MAGIC: &[u8] = b":NANONIS_VERSION:";

const END: &[u8] = b":SCANIT_END:";

/// One row of DATA_INFO.
struct ChannelInfo {
    name: String,
    unit: String,
    both: bool,
}

/// Parses a whole `.sxm` file.
pub fn parse(bytes: &[u8]) -> Result<Scan, Problem> {
    let end = find(bytes, END).ok_or(Problem::MissingKey("SCANIT_END".into()))?;
    let header = parse_header(&latin1(&bytes[..end]));
    let after = end + END.len();
    let tag = find(&bytes[after..], &[0x1A, 0x04])
        .filter(|&p| p <= 16)
        .ok_or_else(|| Problem::Inconsistent("no 0x1A 0x04 marker after :SCANIT_END:".into()))?;
    let data = &bytes[after + tag + 2..];
    build(header, data)
}

fn build(header: Vec<(String, String)>, data: &[u8]) -> Result<Scan, Problem> {
    let get = |k: &str| value(&header, k).ok_or_else(|| Problem::MissingKey(k.into()));
    let big_endian = endianness(get("SCANIT_TYPE")?)?;
    let (nx, ny) = pair(get("SCAN_PIXELS")?, "SCAN_PIXELS", pixels)?;
    check_pixels(nx, ny, "SCAN_PIXELS")?;
    let (w, h) = pair(get("SCAN_RANGE")?, "SCAN_RANGE", num)?;
    if w <= 0.0 || h <= 0.0 {
        return Err(Problem::BadValue {
            key: "SCAN_RANGE".into(),
            value: get("SCAN_RANGE")?.into(),
        });
    }
    let (ox, oy) = value(&header, "SCAN_OFFSET").map_or(Ok((0.0, 0.0)), |v| pair(v, "SCAN_OFFSET", num))?;
    let angle = value(&header, "SCAN_ANGLE").map_or(Ok(0.0), |v| num("SCAN_ANGLE", v))?;
    let scan_dir = match get("SCAN_DIR")?.trim() {
        "up" => ScanDirection::Up,
        "down" => ScanDirection::Down,
        other => {
            return Err(Problem::BadValue {
                key: "SCAN_DIR".into(),
                value: other.into(),
            });
        }
    };
    let infos = data_info(get("DATA_INFO")?)?;
    let frames: usize = infos.iter().map(|c| if c.both { 2 } else { 1 }).sum();
    let want = check_data_size(frames as u128 * nx as u128 * ny as u128, "DATA_INFO frames × SCAN_PIXELS")?;
    let frame_bytes = nx * ny * 4;
    if data.len() < want {
        return Err(Problem::Truncated {
            what: "the data block",
            got: data.len(),
            want,
        });
    }
    if data.len() > want {
        return Err(Problem::Inconsistent(format!(
            "the data block has {} bytes, {} channel frames of {nx}×{ny} float32 need {want}",
            data.len(),
            frames
        )));
    }
    // Nanonis angles are clockwise; ScanFrame angles counter-clockwise.
    let frame = ScanFrame {
        centre_nm: (ox * 1e9, oy * 1e9),
        size_nm: (w * 1e9, h * 1e9),
        pixels: (nx, ny),
        angle_deg: -angle,
    };
    check_frame(&frame, ["SCAN_RANGE", "SCAN_OFFSET", "SCAN_ANGLE"])?;
    let mut channels = Vec::new();
    let mut chunks = data.chunks_exact(frame_bytes);
    for info in &infos {
        let dirs: &[Direction] = if info.both {
            &[Direction::Forward, Direction::Backward]
        } else {
            &[Direction::Forward]
        };
        for &direction in dirs {
            let raw = floats(chunks.next().expect("size checked above"), big_endian);
            let mut img = orient(&raw, nx, ny, scan_dir, direction);
            let unit = to_nm(&info.unit, &mut img);
            channels.push(Channel {
                direction,
                image: ScanImage {
                    frame,
                    channel: info.name.clone(),
                    unit,
                    data: img,
                },
            });
        }
    }
    let bias_v = value(&header, "BIAS").map(|v| num("BIAS", v)).transpose()?;
    let setpoint = value(&header, "Z-CONTROLLER").and_then(setpoint);
    Ok(Scan {
        format: Format::Sxm,
        frame,
        scan_dir,
        bias_v,
        setpoint,
        channels,
        header,
    })
}

/// Splits the header into `(KEY, value)`; a value is the lines up to the next `:KEY:` line.
fn parse_header(text: &str) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = Vec::new();
    for line in text.lines() {
        let t = line.trim_end_matches('\r');
        if t.len() >= 2 && t.starts_with(':') && t.ends_with(':') && !t.contains('\t') {
            out.push((t[1..t.len() - 1].to_string(), String::new()));
        } else if let Some((_, v)) = out.last_mut() {
            if !v.is_empty() {
                v.push('\n');
            }
            v.push_str(t);
        }
    }
    out
}

fn value<'a>(header: &'a [(String, String)], key: &str) -> Option<&'a str> {
    header.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
}

fn endianness(v: &str) -> Result<bool, Problem> {
    let words: Vec<&str> = v.split_whitespace().collect();
    match words.as_slice() {
        ["FLOAT", "MSBFIRST"] => Ok(true),
        ["FLOAT", "LSBFIRST"] => Ok(false),
        _ => Err(Problem::Unsupported(format!("SCANIT_TYPE '{}' (only FLOAT MSBFIRST/LSBFIRST)", v.trim()))),
    }
}

/// Two whitespace-separated values.
fn pair<T>(v: &str, key: &str, f: impl Fn(&str, &str) -> Result<T, Problem>) -> Result<(T, T), Problem> {
    let words: Vec<&str> = v.split_whitespace().collect();
    match words.as_slice() {
        [a, b] => Ok((f(key, a)?, f(key, b)?)),
        _ => Err(Problem::BadValue {
            key: key.into(),
            value: v.trim().into(),
        }),
    }
}

/// DATA_INFO: a tab-separated table `Channel Name Unit Direction Calibration Offset`.
fn data_info(v: &str) -> Result<Vec<ChannelInfo>, Problem> {
    let bad = || Problem::BadValue {
        key: "DATA_INFO".into(),
        value: v.trim().into(),
    };
    let mut rows = v.lines().map(str::trim).filter(|l| !l.is_empty());
    let head: Vec<&str> = rows.next().ok_or_else(bad)?.split('\t').map(str::trim).collect();
    let col = |name: &str| head.iter().position(|h| *h == name).ok_or_else(bad);
    let (ni, ui, di) = (col("Name")?, col("Unit")?, col("Direction")?);
    let mut out = Vec::new();
    for row in rows {
        let cells: Vec<&str> = row.split('\t').map(str::trim).collect();
        let cell = |i: usize| cells.get(i).copied().ok_or_else(bad);
        let both = match cell(di)? {
            "both" => true,
            "forward" | "backward" => false,
            _ => return Err(bad()),
        };
        out.push(ChannelInfo {
            name: cell(ni)?.to_string(),
            unit: cell(ui)?.to_string(),
            both,
        });
    }
    if out.is_empty() { Err(bad()) } else { Ok(out) }
}

/// Z-CONTROLLER: a header row and a value row; the setpoint cell reads e.g. `5.000E-11 A`.
fn setpoint(v: &str) -> Option<Setpoint> {
    let mut rows = v.lines().map(str::trim).filter(|l| !l.is_empty());
    let head: Vec<&str> = rows.next()?.split('\t').collect();
    let vals: Vec<&str> = rows.next()?.split('\t').collect();
    let cell = vals.get(head.iter().position(|h| *h == "Setpoint")?)?;
    let mut words = cell.split_whitespace();
    let value = num("Setpoint", words.next()?).ok()?;
    Some(Setpoint {
        value,
        unit: words.next().unwrap_or("").to_string(),
    })
}

fn floats(chunk: &[u8], big_endian: bool) -> Vec<f32> {
    chunk
        .chunks_exact(4)
        .map(|b| {
            let b = [b[0], b[1], b[2], b[3]];
            if big_endian { f32::from_be_bytes(b) } else { f32::from_le_bytes(b) }
        })
        .collect()
}

pub(super) fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

fn latin1(bytes: &[u8]) -> String {
    bytes.iter().map(|&b| b as char).collect()
}
