//! Scan files with implausible calibration or sizes (issue 12 item 4), through `mamstm detect`
//! and `mamstm run --overview`: one error line naming the file and the header key, never an
//! abort on a huge allocation, a panic or a frame of "inf × inf nm". The files are synthesised
//! here (a 32 × 32 frame with one Gaussian bump) so that each case differs from a valid file in
//! one header value.
use crate::spawn_common::Retry;

use crate::journal_common;

use journal_common::{bin, err};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Output;

const N: usize = 32;

/// A bump in the middle of a flat frame, in m.
fn pixels() -> Vec<f32> {
    (0..N * N)
        .map(|i| {
            let (x, y) = ((i % N) as f32 - 16.0, (i / N) as f32 - 16.0);
            2e-10 * (-(x * x + y * y) / 8.0).exp()
        })
        .collect()
}

/// An .sxm file with one forward Z channel; `range` is the SCAN_RANGE line (m m).
fn sxm(dir: &Path, range: &str) -> PathBuf {
    let header = format!(
        ":NANONIS_VERSION:\n2\n:SCANIT_TYPE:\n              FLOAT            MSBFIRST\n:SCAN_PIXELS:\n       {N}       {N}\n\
         :SCAN_RANGE:\n{range}\n:SCAN_OFFSET:\n0.0 0.0\n:SCAN_ANGLE:\n0\n:SCAN_DIR:\nup\n\
         :DATA_INFO:\n\tChannel\tName\tUnit\tDirection\tCalibration\tOffset\n\t14\tZ\tm\tforward\t1.000E+0\t0.000E+0\n\n:SCANIT_END:\n"
    );
    let mut b = header.into_bytes();
    b.extend_from_slice(&[0x1A, 0x04]);
    for v in pixels() {
        b.extend_from_slice(&v.to_be_bytes());
    }
    let p = dir.join("scan.sxm");
    std::fs::write(&p, b).unwrap();
    p
}

/// A CreaTec [Paramco32] file; `extra` header lines override the defaults (later lines win
/// only where the reader takes the first match, so defaults are left out when overridden).
fn createc(dir: &Path, delta_x: &str, nx: usize, ny: usize, stream: Option<Vec<u8>>) -> PathBuf {
    let header = format!(
        "[Paramco32]\r\nNum.X / Num.X={nx}\r\nNum.Y / Num.Y={ny}\r\nChannels / Channels=1\r\nChannelselectval=1\r\n\
         Delta X / Delta X [Dac]={delta_x}\r\nDelta Y / Delta Y [Dac]=10\r\nGainX / GainX=10\r\nGainY / GainY=10\r\n\
         Dacto[A]xy=0.003\r\nDacto[A]z=0.001\r\nGainZ / GainZ=10\r\n"
    );
    let mut b = header.into_bytes();
    b.extend_from_slice(b"\nDATA");
    let stream = stream.unwrap_or_else(|| {
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
        z.write_all(&0f32.to_le_bytes()).unwrap();
        for v in pixels() {
            z.write_all(&(v * 1e13).to_le_bytes()).unwrap();
        }
        z.finish().unwrap()
    });
    b.extend(stream);
    let p = dir.join("scan.dat");
    std::fs::write(&p, b).unwrap();
    p
}

fn detect(file: &Path) -> Output {
    bin().args(["detect", file.to_str().unwrap()]).output_retry().unwrap()
}

/// Exit 1 with one line naming the file and `key`.
fn refused(o: &Output, file: &Path, key: &str) -> String {
    let e = err(o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(e.contains(&file.display().to_string()) && e.contains(key), "{key}: {e}");
    assert!(!e.contains("panicked"), "{e}");
    e
}

#[test]
fn the_synthetic_files_are_valid() {
    let t = tempfile::tempdir().unwrap();
    for f in [sxm(t.path(), "1.000000E-8 1.000000E-8"), createc(t.path(), "10", N, N, None)] {
        let o = detect(&f);
        assert_eq!(o.status.code(), Some(0), "{}: {}", f.display(), err(&o));
    }
}

#[test]
fn sxm_scan_ranges_no_instrument_makes_are_refused_naming_the_key() {
    let t = tempfile::tempdir().unwrap();
    // 1e-20 aborted on a 30 TB allocation, 1e-300 panicked, 1e-13 took 11 s, 1e300 gave inf × inf.
    for range in ["1E-20 1E-20", "1E-300 1E-300", "1E-13 1E-13", "1E300 1E300", "1E-8 1E-300"] {
        let f = sxm(t.path(), range);
        let e = refused(&detect(&f), &f, "SCAN_RANGE");
        assert!(e.contains("allowed"), "{e}");
    }
}

#[test]
fn a_bad_overview_scan_is_refused_before_the_run_starts() {
    let t = tempfile::tempdir().unwrap();
    journal_common::small_input(t.path());
    let f = sxm(t.path(), "1E-300 1E-300");
    let o = bin()
        .current_dir(t.path())
        .args(["run", "--headless", "--fast", "--max-steps", "1", "--overview", f.to_str().unwrap()])
        .output_retry()
        .unwrap();
    refused(&o, &f, "SCAN_RANGE");
    assert!(!t.path().join("runs").exists(), "the run started");
}

#[test]
fn createc_pixel_sizes_no_instrument_makes_are_refused_naming_the_key() {
    let t = tempfile::tempdir().unwrap();
    for delta in ["1e-300", "1e300", "1e-9"] {
        let f = createc(t.path(), delta, N, N, None);
        refused(&detect(&f), &f, "Delta X [Dac]");
    }
}

#[test]
fn createc_pixel_data_beyond_the_cap_is_refused_before_inflating() {
    let t = tempfile::tempdir().unwrap();
    // 16384² floats are 1 GiB: the declared size alone is refused; the (tiny) stream is never
    // inflated. Before, the reader inflated up to the declared 1 GiB (4 GiB with 4 channels).
    let f = createc(t.path(), "10", 16384, 16384, Some(vec![0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]));
    let e = refused(&detect(&f), &f, "too large");
    assert!(e.contains("Num.X × Num.Y"), "{e}");
}

#[test]
fn a_scan_declaring_more_pixels_than_any_session_takes_is_refused_before_inflating() {
    // A 5 MB .dat declaring 16000 × 16000 pixels (zeros compress ~1000:1) reached 5.5 GB and ran
    // for minutes, through `detect` and `--overview` alike.
    let t = tempfile::tempdir().unwrap();
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
    z.write_all(&vec![0u8; 64 << 20]).unwrap();
    let f = createc(t.path(), "10", 16000, 16000, Some(z.finish().unwrap()));
    journal_common::small_input(t.path());
    let e = refused(&detect(&f), &f, "too large");
    assert!(e.contains("Num.X × Num.Y = 16000 × 16000") && e.contains("at most 16777216"), "{e}");
    let o = bin()
        .current_dir(t.path())
        .args(["run", "--headless", "--fast", "--max-steps", "1", "--overview", f.to_str().unwrap()])
        .output_retry()
        .unwrap();
    assert!(err(&o).contains("at most 16777216"), "{}", err(&o));
    assert!(!t.path().join("runs").exists(), "a run directory was made");
}
