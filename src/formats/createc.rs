//! CreaTec `[Paramco32]` `.dat`: a CRLF `Label / Key=Value` header (cp1252), `\nDATA`, then a zlib
//! stream of little-endian float32 in DAC units: one leading non-pixel float, then
//! channels × Num.Y × Num.X, then trailing floats that are not pixels.

use super::header::{check_data_size, check_frame, check_pixels, num, orient, pixels};
use super::scan::{Channel, Direction, Format, Problem, Scan, ScanDirection, Setpoint};
use crate::image::{ScanFrame, ScanImage};
use std::io::Read;

/// The first bytes of a compressed 32-bit CreaTec file.
pub const MAGIC: &[u8] = b"[Paramco32]";

/// Where the header ends (not `DATA`: `STMDATA` occurs earlier in the header).
const DATA_TAG: &[u8] = b"\nDATA";

/// Channel names by bit of `Channelselectval`.
const CHANNEL_BITS: [&str; 8] = ["Z", "Current", "ADC1", "ADC2", "ADC3", "ADC4", "ADC5", "ADC6"];

/// Parses a whole `.dat` file.
pub fn parse(bytes: &[u8]) -> Result<Scan, Problem> {
    let end = super::sxm::find(bytes, DATA_TAG).ok_or(Problem::MissingKey("DATA (end of header)".into()))?;
    let header = parse_header(&cp1252(&bytes[..end]));
    let h = Header(&header);
    let (nx, ny) = (pixels("Num.X", h.get("Num.X")?)?, pixels("Num.Y", h.get("Num.Y")?)?);
    check_pixels(nx, ny, "Num.X × Num.Y")?;
    let n_chan = h.num("Channels")?;
    if !(1.0..=64.0).contains(&n_chan) || n_chan.fract() != 0.0 {
        return Err(Problem::BadValue {
            key: "Channels".into(),
            value: h.get("Channels")?.into(),
        });
    }
    let n_chan = n_chan as usize;
    // Calibration first: nothing is inflated for a file whose frame is implausible.
    let full = frame(&h, nx, ny)?;
    let want = check_data_size(1 + n_chan as u128 * nx as u128 * ny as u128, "1 + Channels × Num.X × Num.Y")?;
    let floats = inflate(&bytes[end + DATA_TAG.len()..], want / 4)?;
    let raw = &floats[1..];
    let frame_len = nx * ny;
    let scan_dir = if h.find("ScanYDirec").map(str::trim) == Some("1") {
        ScanDirection::Down
    } else {
        ScanDirection::Up
    };
    let kept = scanned_lines(&raw[..frame_len], nx)?;
    let frame = crop(&full, kept, scan_dir);
    let names = channel_names(&h, n_chan);
    let mut channels = Vec::new();
    for (i, (name, direction)) in names.into_iter().enumerate() {
        let block = &raw[i * frame_len..i * frame_len + kept * nx];
        let mut data = orient(block, nx, kept, scan_dir, direction);
        let unit = scale(&h, &name, &mut data)?;
        channels.push(Channel {
            direction,
            image: ScanImage {
                frame,
                channel: name,
                unit,
                data,
            },
        });
    }
    let bias_v = h.opt_num("Biasvolt[mV]")?.map(|mv| mv * 1e-3);
    let setpoint = h.opt_num("SetPoint")?.map(|value| Setpoint { value, unit: "A".into() });
    Ok(Scan {
        format: Format::Createc,
        frame,
        scan_dir,
        bias_v,
        setpoint,
        channels,
        header,
    })
}

/// Lookup in `Label / Key=Value` lines by the full key, the label or the key.
struct Header<'a>(&'a [(String, String)]);

impl Header<'_> {
    fn find(&self, key: &str) -> Option<&str> {
        let hit = |k: &str| k == key || k.split(" / ").any(|part| part.trim() == key);
        self.0.iter().find(|(k, _)| hit(k)).map(|(_, v)| v.as_str())
    }
    fn get(&self, key: &str) -> Result<&str, Problem> {
        self.find(key).ok_or_else(|| Problem::MissingKey(key.into()))
    }
    fn num(&self, key: &str) -> Result<f64, Problem> {
        num(key, self.get(key)?)
    }
    fn opt_num(&self, key: &str) -> Result<Option<f64>, Problem> {
        self.find(key).map(|v| num(key, v)).transpose()
    }
}

fn parse_header(text: &str) -> Vec<(String, String)> {
    text.lines()
        .skip(1) // [Paramco32]
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect()
}

/// Inflates the zlib stream, reading no more than the pixels need; the rest is not pixels.
fn inflate(compressed: &[u8], want_floats: usize) -> Result<Vec<f32>, Problem> {
    let want = want_floats * 4;
    let mut out = Vec::new();
    // Bounded twice: by the header's declared size (take) and, through it, by MAX_DATA_BYTES.
    out.try_reserve_exact(want)
        .map_err(|e| Problem::TooLarge(format!("cannot allocate {want} bytes for the pixels: {e}")))?;
    flate2::read::ZlibDecoder::new(compressed)
        .take(want as u64)
        .read_to_end(&mut out)
        .map_err(|e| Problem::Inconsistent(format!("the zlib data stream is corrupt: {e}")))?;
    if out.len() < want {
        return Err(Problem::Truncated {
            what: "the decompressed data",
            got: out.len(),
            want,
        });
    }
    Ok(out.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect())
}

/// Lines actually scanned: unscanned lines are zeros; a last line cut short is dropped too.
fn scanned_lines(first: &[f32], nx: usize) -> Result<usize, Problem> {
    let rows: Vec<&[f32]> = first.chunks_exact(nx).collect();
    let last = rows
        .iter()
        .rposition(|r| r.iter().any(|&v| v != 0.0))
        .ok_or_else(|| Problem::Inconsistent("no scanned line: the first channel is all zeros".into()))?;
    let complete = rows[last][nx - 1] != 0.0;
    match if complete { last + 1 } else { last } {
        0 => Err(Problem::Inconsistent("no complete scanned line".into())),
        n => Ok(n),
    }
}

/// The full frame in nm: pixel Å = `Delta X [Dac]` × `GainX` × `Dacto[A]xy`, offsets likewise.
fn frame(h: &Header, nx: usize, ny: usize) -> Result<ScanFrame, Problem> {
    let dac = h.num("Dacto[A]xy")?;
    let gx = h.opt_num("GainX")?.unwrap_or(1.0);
    let gy = h.opt_num("GainY")?.unwrap_or(gx);
    let step = |delta: &str, gain: f64, len: &str, n: usize| -> Result<f64, Problem> {
        match h.opt_num(delta)? {
            Some(d) => Ok(d * gain * dac * 0.1),
            None => Ok(h.num(len)? * 0.1 / n as f64),
        }
    };
    let (px, py) = (
        step("Delta X [Dac]", gx, "Length x[A]", nx)?,
        step("Delta Y [Dac]", gy, "Length y[A]", ny)?,
    );
    if !(px > 0.0 && py > 0.0) {
        return Err(Problem::BadValue {
            key: "Delta X [Dac]".into(),
            value: format!("{px} nm per pixel"),
        });
    }
    // The public clients' convention (docs/createc.md): STMAFM's offset point is the x centre
    // and the top edge of the image, X = −OffsetX · gain · Dacto[A]xy, Y = −OffsetY · …, with
    // STMAFM's Y growing downwards (the lab's y is −Y); the frame turns about that point.
    let ox = -h.opt_num("OffsetX")?.unwrap_or(0.0) * gx * dac * 0.1;
    let top = h.opt_num("OffsetY")?.unwrap_or(0.0) * gy * dac * 0.1;
    let angle = h.opt_num("Rotation")?.unwrap_or(0.0);
    let (s, c) = angle.to_radians().sin_cos();
    let half = py * ny as f64 / 2.0;
    let f = ScanFrame {
        centre_nm: (ox + s * half, top - c * half),
        size_nm: (px * nx as f64, py * ny as f64),
        pixels: (nx, ny),
        angle_deg: angle,
    };
    let size_key = if h.find("Delta X [Dac]").is_some() {
        "Delta X [Dac] × GainX × Dacto[A]xy"
    } else {
        "Length x[A]"
    };
    check_frame(&f, [size_key, "OffsetX, OffsetY × gain × Dacto[A]xy", "Rotation"])?;
    Ok(f)
}

/// The part of `full` covered by the first `kept` lines (at the top when scanning down).
fn crop(full: &ScanFrame, kept: usize, dir: ScanDirection) -> ScanFrame {
    let (w, h) = full.size_nm;
    let hk = h * kept as f64 / full.pixels.1 as f64;
    let cy = if dir == ScanDirection::Down { h - hk / 2.0 } else { hk / 2.0 };
    ScanFrame {
        centre_nm: full.to_lab(w / 2.0, cy),
        size_nm: (w, hk),
        pixels: (full.pixels.0, kept),
        ..*full
    }
}

/// Names and directions of the stored channels: the selected ones forward, then backward.
fn channel_names(h: &Header, n: usize) -> Vec<(String, Direction)> {
    let mask = h.find("Channelselectval").and_then(|v| v.trim().parse::<u32>().ok()).unwrap_or(0);
    let selected: Vec<&str> = (0..CHANNEL_BITS.len())
        .filter(|b| mask & (1 << b) != 0)
        .map(|b| CHANNEL_BITS[b])
        .collect();
    let k = selected.len();
    (0..n)
        .map(|i| match k {
            0 => (format!("Channel{i}"), Direction::Forward),
            _ if n == 2 * k => (selected[i % k].to_string(), if i < k { Direction::Forward } else { Direction::Backward }),
            _ if n == k => (selected[i].to_string(), Direction::Forward),
            _ => (format!("Channel{i}"), Direction::Forward),
        })
        .collect()
}

/// DAC units to physical: Z by `Dacto[A]z` × `GainZ` (Å per DAC) to nm, current to A.
fn scale(h: &Header, name: &str, data: &mut [f32]) -> Result<String, Problem> {
    let bits = h
        .find("DAC-Type")
        .and_then(|v| v.trim_end_matches("bit").trim().parse::<i32>().ok())
        .unwrap_or(20);
    let (factor, unit, key) = match name {
        "Z" => (h.num("Dacto[A]z")? * h.opt_num("GainZ")?.unwrap_or(1.0) * 0.1, "nm", "Dacto[A]z × GainZ"),
        // The current amplifier inverts: positive DAC counts are negative current.
        "Current" => (
            -10.0 / 2f64.powi(bits) / 10f64.powf(h.opt_num("GainPre 10^")?.unwrap_or(9.0)),
            "A",
            "GainPre 10^ and DAC-Type",
        ),
        _ => (1.0, "DAC", ""),
    };
    if !(factor.is_finite() && factor != 0.0) {
        return Err(Problem::OutOfRange {
            key: key.into(),
            value: format!("{factor} {unit} per DAC unit"),
            allowed: "a finite, non-zero calibration".into(),
        });
    }
    data.iter_mut().for_each(|v| *v = (*v as f64 * factor) as f32);
    Ok(unit.into())
}

/// Windows-1252 decoding (bytes 0x80–0x9F differ from Latin-1; undefined ones become U+FFFD).
fn cp1252(bytes: &[u8]) -> String {
    const HIGH: [char; 32] = [
        '€', '\u{FFFD}', '‚', 'ƒ', '„', '…', '†', '‡', 'ˆ', '‰', 'Š', '‹', 'Œ', '\u{FFFD}', 'Ž', '\u{FFFD}', '\u{FFFD}', '‘', '’', '“', '”', '•',
        '–', '—', '˜', '™', 'š', '›', 'œ', '\u{FFFD}', 'ž', 'Ÿ',
    ];
    bytes
        .iter()
        .map(|&b| {
            if (0x80..0xA0).contains(&b) {
                HIGH[(b - 0x80) as usize]
            } else {
                b as char
            }
        })
        .collect()
}
