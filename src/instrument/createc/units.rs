//! CreaTec units as pure functions: DAC ↔ volts ↔ nm for positions, setpoints scaled by the
//! preamp gain, scan speed and image time, and STMAFM image pixels ↔ lab nm. Lab nm are
//! STMAFM's with y negated (see [`stmafm_y`]): images then look as STMAFM shows them.
//!
//! The constants are those of the `.dat` headers (`DAC-Type=20bit`, `Dacto[A]xy`, `GainX`,
//! `Xpiezoconst` in Å/V, `FBLogIset` with `GainPre 10^`, `DX/DDeltaX`) and are checked against
//! real files in `tests/suite/createc_units.rs`.

use crate::image::ScanFrame;

/// Full range of the bipolar DACs, V (±10 V).
pub const DAC_RANGE_V: f64 = 20.0;
/// The preamp gain exponent at which `FBLogIset`-style values read in pA.
pub const REFERENCE_GAIN_EXP: i32 = 9;
/// Duration of one DSP step, s (`DX/DDeltaX` steps make one pixel).
pub const DSP_STEP_S: f64 = 20e-6;

/// Volts per DAC step of a ±10 V DAC with `bits` bits.
pub fn volts_per_dac(bits: u32) -> f64 {
    DAC_RANGE_V / (1u64 << bits) as f64
}

/// Å per DAC step at gain 1: the header's `Dacto[A]xy` / `Dacto[A]z` (piezo constant in Å/V).
pub fn dac_to_angstrom(piezo_a_per_v: f64, bits: u32) -> f64 {
    piezo_a_per_v * volts_per_dac(bits)
}

/// Pixel size, nm, of `Delta X [Dac]` DAC steps per pixel at an HV gain.
pub fn pixel_nm(delta_dac: f64, gain: f64, piezo_a_per_v: f64, bits: u32) -> f64 {
    delta_dac * gain * dac_to_angstrom(piezo_a_per_v, bits) / 10.0
}

/// The `Delta X [Dac]` (an integer ≥ 1) nearest to a pixel size, nm.
pub fn delta_dac(pixel_nm: f64, gain: f64, piezo_a_per_v: f64, bits: u32) -> u32 {
    let d = pixel_nm * 10.0 / (gain * dac_to_angstrom(piezo_a_per_v, bits));
    d.round().clamp(1.0, u32::MAX as f64) as u32
}

/// Piezo volts (what `setxyoffvolt` / `STMAFM.CMD.SETXYOFF.VOLT` take) for an offset, nm.
pub fn offset_volts(nm: f64, piezo_a_per_v: f64) -> f64 {
    nm * 10.0 / piezo_a_per_v
}

/// Offset, nm, from piezo volts.
pub fn offset_nm_from_volts(v: f64, piezo_a_per_v: f64) -> f64 {
    v * piezo_a_per_v / 10.0
}

/// Offset, nm, from the `OffsetX`/`OffsetY` DAC value (negated, as the public clients read it).
pub fn offset_nm_from_dac(dac: f64, gain: f64, piezo_a_per_v: f64, bits: u32) -> f64 {
    -dac * gain * dac_to_angstrom(piezo_a_per_v, bits) / 10.0
}

/// pA from an `FBLogIset` / `Latmanlgi` value at a preamp gain exponent (`GainPre 10^`).
pub fn pa_from_logiset(value: f64, gain_exp: i32) -> f64 {
    value * 10f64.powi(REFERENCE_GAIN_EXP - gain_exp)
}

/// The `FBLogIset` / `Latmanlgi` value for a current, pA, at a preamp gain exponent.
pub fn logiset_from_pa(pa: f64, gain_exp: i32) -> f64 {
    pa * 10f64.powi(gain_exp - REFERENCE_GAIN_EXP)
}

/// Z piezo mV (`TipForm_Z`) for an approach, nm (`ZPiezoconst` in Å/V).
pub fn z_mv_from_nm(nm: f64, z_piezo_a_per_v: f64) -> f64 {
    1000.0 * nm * 10.0 / z_piezo_a_per_v
}

/// Scan speed, nm/s: one pixel of `Delta X [Dac]` steps takes `DX/DDeltaX` DSP steps.
pub fn scan_speed_nm_s(delta_dac: f64, gain: f64, piezo_a_per_v: f64, bits: u32, dx_ddeltax: f64) -> f64 {
    pixel_nm(delta_dac, gain, piezo_a_per_v, bits) / (dx_ddeltax * DSP_STEP_S)
}

/// Time of one image, forward and backward lines (the header's `Sec/Image:`), s.
pub fn image_time_s(num_x: f64, num_y: f64, dx_ddeltax: f64) -> f64 {
    2.0 * num_x * num_y * dx_ddeltax * DSP_STEP_S
}

/// The lateral-manipulation setpoint, pA, equivalent to approaching `z_nm` below imaging height.
pub fn latman_setpoint_pa(imaging_pa: f64, z_nm: f64, kappa_per_nm: f64) -> f64 {
    imaging_pa * (2.0 * kappa_per_nm * z_nm).exp()
}

/// STMAFM's Y for a lab y and back: STMAFM's Y grows downwards through its image (the first
/// line is the top one), the lab's y upwards, so one is the negative of the other.
pub fn stmafm_y(y: f64) -> f64 {
    -y
}

/// STMAFM's frame offset point of a frame, in lab nm: the x centre of the first scan line and
/// that line's outer edge, the top of the image (py-createc, AutoOSS, MacroQueue, ScanFlow).
pub fn offset_point(frame: &ScanFrame) -> (f64, f64) {
    frame.to_lab(frame.size_nm.0 / 2.0, frame.size_nm.1)
}

/// The frame whose offset point (see [`offset_point`]) is `offset` (lab nm); it turns about it.
pub fn frame_at_offset(offset: (f64, f64), size_nm: (f64, f64), pixels: (usize, usize), angle_deg: f64) -> ScanFrame {
    let probe = ScanFrame {
        centre_nm: (0.0, 0.0),
        size_nm,
        pixels,
        angle_deg,
    };
    let o = offset_point(&probe);
    ScanFrame {
        centre_nm: (offset.0 - o.0, offset.1 - o.1),
        ..probe
    }
}

/// The STMAFM image pixel (column from the left, row from the first scan line, the top one)
/// holding a lab point.
pub fn to_pixel(frame: &ScanFrame, lab: (f64, f64)) -> (i64, i64) {
    let (fx, fy) = frame.to_frame(lab.0, lab.1);
    let (px, py) = frame.pixel_nm();
    ((fx / px).floor() as i64, ((frame.size_nm.1 - fy) / py).floor() as i64)
}

/// Whether a pixel lies inside the frame.
pub fn in_frame(frame: &ScanFrame, pixel: (i64, i64)) -> bool {
    (0..frame.pixels.0 as i64).contains(&pixel.0) && (0..frame.pixels.1 as i64).contains(&pixel.1)
}

/// Lab nm of an STMAFM pixel's centre (row from the first, top, line).
pub fn pixel_to_lab(frame: &ScanFrame, pixel: (i64, i64)) -> (f64, f64) {
    let (px, py) = frame.pixel_nm();
    frame.to_lab((pixel.0 as f64 + 0.5) * px, frame.size_nm.1 - (pixel.1 as f64 + 0.5) * py)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dac_and_offsets_round_trip() {
        // 20 V / 2^20 × 96 Å/V: the header's Dacto[A]xy = 0.00183.
        assert!((dac_to_angstrom(96.0, 20) - 0.00183).abs() < 5e-6);
        let v = offset_volts(12.5, 96.0);
        assert!((offset_nm_from_volts(v, 96.0) - 12.5).abs() < 1e-12);
        assert_eq!(delta_dac(pixel_nm(51.0, 10.0, 96.0, 20), 10.0, 96.0, 20), 51);
        assert_eq!(delta_dac(1e-9, 10.0, 96.0, 20), 1, "at least one DAC step");
    }

    #[test]
    fn setpoints_scale_with_the_preamp_gain() {
        assert_eq!(pa_from_logiset(44.3, 9), 44.3);
        assert!((pa_from_logiset(4.43, 8) - 44.3).abs() < 1e-9);
        assert!((logiset_from_pa(pa_from_logiset(7.0, 10), 10) - 7.0).abs() < 1e-12);
        assert!((latman_setpoint_pa(50.0, 0.0, 10.0) - 50.0).abs() < 1e-12);
        assert!((latman_setpoint_pa(50.0, 0.1, 10.0) - 50.0 * 2f64.exp()).abs() < 1e-9);
    }

    #[test]
    fn pixels_map_to_lab_and_back() {
        let f = ScanFrame {
            centre_nm: (1.0, -2.0),
            size_nm: (6.0, 4.0),
            pixels: (60, 40),
            angle_deg: 30.0,
        };
        let o = offset_point(&f);
        let back = frame_at_offset(o, f.size_nm, f.pixels, f.angle_deg);
        assert!((back.centre_nm.0 - 1.0).abs() < 1e-12 && (back.centre_nm.1 + 2.0).abs() < 1e-12);
        for p in [(0, 0), (59, 39), (17, 3)] {
            assert_eq!(to_pixel(&f, pixel_to_lab(&f, p)), p);
            assert!(in_frame(&f, p));
        }
        assert!(!in_frame(&f, (60, 0)) && !in_frame(&f, (0, -1)));
        let unrotated = ScanFrame { angle_deg: 0.0, ..f };
        assert_eq!(offset_point(&unrotated), (1.0, 0.0), "centre x, first (top) line");
        assert_eq!(to_pixel(&unrotated, (-1.95, -0.05)), (0, 0), "row 0 is the top line");
        assert_eq!(to_pixel(&unrotated, (-1.95, -3.95)), (0, 39));
        // Turned about the offset point: a quarter turn puts the image right of it, as
        // py-createc's map (centre = offset + (sin, cos) · height / 2 in STMAFM's Y-down axes).
        let turned = frame_at_offset((0.0, 0.0), (6.0, 4.0), (60, 40), 90.0);
        assert!((turned.centre_nm.0 - 2.0).abs() < 1e-12 && turned.centre_nm.1.abs() < 1e-12, "{turned:?}");
    }
}
