//! The `.dat` file the fake STMAFM writes of a scan, in the format of real STMAFM files (the
//! fixtures in tests/data/scans): `[Paramco32]`, CRLF `Label / Key=Value` header lines with the
//! keys of real headers, NUL padding, `\nDATA` ending at byte 16384, then a zlib stream of
//! little-endian float32 DAC values: one spare leading float, the forward Z and Current planes
//! in scan order (first line, the top one, first), and a tail of 4 · Num.X + 32 floats.

use crate::image::ScanImage;
use std::io::Write;

/// The fake STMAFM's calibration (values of the real `.dat` headers in tests/data/scans).
pub(crate) const PIEZO_XY: f64 = 96.0;
/// Z piezo constant, Å/V.
pub(crate) const PIEZO_Z: f64 = 19.2;
/// X, Y high-voltage gain.
pub(crate) const GAIN: f64 = 10.0;
/// Volts per step of the 20-bit DACs.
pub(crate) const DAC_STEP_V: f64 = 20.0 / 1_048_576.0;

/// Where the zlib stream starts (py-createc's `g_file_data_bin_offset`).
const DATA_AT: usize = 16384;
/// Z high-voltage gain written to the header.
const GAIN_Z: f64 = 10.0;
/// Preamp gain exponent written to the header.
const GAIN_PRE: i32 = 9;

/// The frame and conditions of the scan, as STMAFM holds them.
#[derive(Debug, Clone, Copy)]
pub struct Geometry {
    /// STMAFM's X, Y of the offset point (x centre, top edge), nm; Y grows downwards.
    pub offset_nm: (f64, f64),
    /// Pixel size, nm.
    pub pixel_nm: (f64, f64),
    /// Num.X, Num.Y.
    pub num: (usize, usize),
    /// `Rotation`, degrees.
    pub rotation_deg: f64,
    /// Imaging bias, mV.
    pub bias_mv: f64,
    /// Imaging setpoint, pA.
    pub setpoint_pa: f64,
}

/// The bytes of a `.dat` file of a topography (nm) and current (pA) image pair (rows from the bottom).
pub fn dat_file(g: &Geometry, topo: &ScanImage, cur: &ScanImage) -> Vec<u8> {
    let xy = DAC_STEP_V * PIEZO_XY; // Å per DAC step at gain 1: Dacto[A]xy
    let z = DAC_STEP_V * PIEZO_Z;
    let dac = |nm: f64| nm * 10.0 / (GAIN * xy);
    let (nx, ny) = g.num;
    let lines = [
        "[Paramco32]".to_string(),
        "DAC-Type=20bit".into(),
        "Titel(File) / Titel=mamstm fake STMAFM".into(),
        format!("Num.X / Num.X={nx}"),
        format!("Num.Y / Num.Y={ny}"),
        format!("Delta X / Delta X [Dac]={}", dac(g.pixel_nm.0)),
        format!("Delta Y / Delta Y [Dac]={}", dac(g.pixel_nm.1)),
        format!("Length x[A]={}", g.pixel_nm.0 * nx as f64 * 10.0),
        format!("Length y[A]={}", g.pixel_nm.1 * ny as f64 * 10.0),
        // The public clients' reading: X centre = −OffsetX · …, Y top = −OffsetY · ….
        format!("Scanrotoffx / OffsetX={}", -dac(g.offset_nm.0)),
        format!("Scanrotoffy / OffsetY={}", -dac(g.offset_nm.1)),
        format!("Rotation / Rotation={}", g.rotation_deg),
        "ScanYDirec / ScanYDirec=1".into(),
        format!("GainX / GainX={GAIN}"),
        format!("GainY / GainY={GAIN}"),
        format!("GainZ / GainZ={GAIN_Z}"),
        format!("Xpiezoconst / Xpiezoconst= {PIEZO_XY:.2}"),
        format!("YPiezoconst / YPiezoconst= {PIEZO_XY:.2}"),
        format!("ZPiezoconst / ZPiezoconst= {PIEZO_Z:.2}"),
        format!("Dacto[A]xy={xy}"),
        format!("Dacto[A]z={z}"),
        format!("Biasvolt[mV]={:.2}", g.bias_mv),
        format!("BiasVoltage / BiasVolt.[mV]={:.2}", g.bias_mv),
        format!("SetPoint={:.2E}", g.setpoint_pa * 1e-12),
        format!("FBLogIset={:.8}", g.setpoint_pa * 10f64.powi(GAIN_PRE - 9)),
        format!("Gainpreamp / GainPre 10^={GAIN_PRE}"),
        "Chan(1,2,4) / ScanChannels=2".into(),
        "Channels / Channels=2".into(),
        "Channelselectval / Channelselectval=3".into(),
    ];
    let mut out = lines.join("\r\n").into_bytes();
    out.extend_from_slice(b"\r\n");
    out.resize(out.len().max(DATA_AT - 5), 0);
    out.extend_from_slice(b"\nDATA");
    // The readers' factors: Z nm = DAC · Dacto[A]z · GainZ / 10; current A = −DAC · 10 V / 2^20 / 10^GainPre.
    let z_dac = 10.0 / (z * GAIN_Z);
    let i_dac = -((1u64 << 20) as f64) * 10f64.powi(GAIN_PRE) / 10.0 * 1e-12;
    let mut floats = vec![0f32];
    for (img, k) in [(topo, z_dac), (cur, i_dac)] {
        floats.extend(img.data.chunks_exact(nx).rev().flatten().map(|v| (*v as f64 * k) as f32));
    }
    floats.resize(floats.len() + 4 * nx + 32, 0.0);
    let mut zlib = flate2::write::ZlibEncoder::new(out, flate2::Compression::fast());
    for f in floats {
        // Writing into a Vec cannot fail.
        let _ = zlib.write_all(&f.to_le_bytes());
    }
    zlib.finish().unwrap_or_default()
}
