//! The readers and the detector on real instrument files in `tests/data/scans` (provenance and
//! licences beside them).
use crate::spawn_common::Retry;

use mamstm::formats::{self, Direction, Format, ScanDirection};
use mamstm::vision::{DetectParams, detect_all};
use proptest::prelude::*;
use std::path::PathBuf;
use std::sync::OnceLock;

/// The real scans kept in the repository (a fresh clone needs nothing beside it).
fn data_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/scans");
    assert!(dir.is_dir(), "real scan files missing: expected the folder {}", dir.display());
    dir
}

fn file(name: &str) -> PathBuf {
    let p = data_dir().join(name);
    assert!(p.is_file(), "real scan file missing: {}", p.display());
    p
}

fn read(name: &str) -> formats::Scan {
    formats::read(&file(name)).unwrap_or_else(|e| panic!("{e}"))
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn sxm_afm_file_has_all_channels_both_directions() {
    let s = read("A151216.123306-02602.sxm");
    assert_eq!(s.format, Format::Sxm);
    assert_eq!(s.channels.len(), 18);
    assert_eq!(s.channel_names().len(), 9);
    assert_eq!(s.frame.pixels, (128, 128));
    assert!(close(s.frame.size_nm.0, 2.0, 1e-9) && close(s.frame.centre_nm.0, -333.5099, 1e-6));
    assert_eq!(s.scan_dir, ScanDirection::Up);
    assert!(close(s.bias_v.unwrap(), -9e-4, 1e-12));
    let sp = s.setpoint.clone().unwrap();
    assert!(close(sp.value, 5e-11, 1e-20) && sp.unit == "A");
    let z = s.channel(None, Direction::Forward).unwrap();
    assert_eq!(z.image.unit, "nm");
    assert!(z.image.data.iter().all(|v| v.is_finite()));
}

/// Sum of |a − b| with b optionally mirrored in x.
fn mismatch(a: &[f32], b: &[f32], nx: usize, mirror: bool) -> f64 {
    a.iter()
        .enumerate()
        .map(|(i, &v)| {
            let (c, r) = (i % nx, i / nx);
            let j = if mirror { r * nx + nx - 1 - c } else { i };
            (v - b[j]).abs() as f64
        })
        .sum()
}

#[test]
fn sxm_backward_frames_are_unmirrored_and_rotation_read() {
    let s = read("Au_mica_2023_Y_A_diPAMY_195.sxm");
    assert_eq!(s.scan_dir, ScanDirection::Down);
    assert!(close(s.frame.angle_deg, -135.1, 1e-9), "Nanonis clockwise angle becomes CCW");
    let f = &s.channel(Some("Current"), Direction::Forward).unwrap().image;
    let b = &s.channel(Some("current"), Direction::Backward).unwrap().image;
    let nx = f.width();
    assert!(mismatch(&f.data, &b.data, nx, false) < 0.5 * mismatch(&f.data, &b.data, nx, true));
}

#[test]
fn createc_file_scales_pixels_and_names_channels() {
    let s = read("createc_scan_molecular_30nm_pos.dat");
    assert_eq!(s.format, Format::Createc);
    assert_eq!(s.frame.pixels, (512, 512));
    let length_nm = s.header_value("Length x[A]").unwrap().parse::<f64>().unwrap() / 10.0;
    assert!(close(s.frame.pixel_nm().0, length_nm / 512.0, 1e-4), "{:?}", s.frame);
    assert_eq!(s.channel_names(), vec!["Z", "Current"]);
    assert_eq!(s.channels.len(), 4);
    assert!(close(s.bias_v.unwrap(), 1.1552, 1e-9));
    assert!(close(s.setpoint.as_ref().unwrap().value, 4.43e-11, 1e-20));
    assert_eq!(s.channel(None, Direction::Backward).unwrap().image.unit, "nm");
}

#[test]
fn partial_createc_scan_is_cropped_to_its_scanned_lines() {
    let s = read("A250407.141806.dat");
    let z = &s.channel(None, Direction::Forward).unwrap().image;
    assert!(z.height() < 256 && z.height() > 0 && z.width() == 256, "{:?}", z.frame.pixels);
    assert!(
        z.data.chunks(256).all(|row| row.iter().any(|&v| v != 0.0)),
        "no unscanned (zero) line kept"
    );
    assert!(close(z.frame.size_nm.1, z.frame.pixel_nm().0 * z.height() as f64, 1e-3));
}

fn detections(name: &str) -> (formats::Scan, Vec<mamstm::vision::Detection>) {
    let s = read(name);
    let found = detect_all(&s.channel(None, Direction::Forward).unwrap().image, &DetectParams::default());
    (s, found)
}

#[test]
fn molecular_30nm_scan_has_its_point_adsorbates() {
    let (_, found) = detections("createc_scan_molecular_30nm_pos.dat");
    assert_eq!(found.len(), 4, "{found:#?}");
    // Seen in the PNG preview: three inside the frame, one cut by the left edge.
    for (x, y) in [(15.1, 5.1), (16.4, 18.5), (12.0, 21.5)] {
        assert!(
            found.iter().any(|d| !d.edge && (d.frame_x_nm - x).hypot(d.frame_y_nm - y) < 0.7),
            "none near ({x}, {y}): {found:#?}"
        );
    }
    let edge: Vec<_> = found.iter().filter(|d| d.edge).collect();
    assert!(
        edge.len() == 1 && edge[0].frame_x_nm < 1.0 && close(edge[0].frame_y_nm, 16.0, 0.7),
        "{edge:#?}"
    );
}

#[test]
fn zoom_15nm_scan_has_one_adsorbate() {
    let (s, found) = detections("createc_scan_zoom_15nm.dat");
    assert_eq!(found.len(), 1, "{found:#?}");
    let d = &found[0];
    assert!(!d.edge && close(d.frame_x_nm, 7.5, 0.3) && close(d.frame_y_nm, 9.8, 0.3), "{d:?}");
    let (lx, ly) = s.frame.to_lab(d.frame_x_nm, d.frame_y_nm);
    assert!(close(lx, d.x_nm, 1e-6) && close(ly, d.y_nm, 1e-6));
}

#[test]
fn moire_scan_has_no_isolated_adsorbate() {
    let (_, found) = detections("sxm_moire_10nm.sxm");
    assert!(found.is_empty(), "{found:#?}");
}

#[test]
fn detect_json_from_the_binary() {
    let path = file("createc_scan_zoom_15nm.dat");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .arg("detect")
        .arg("--json")
        .arg(&path)
        .output_retry()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["channel"], "Z");
    assert!(close(v["pixel_nm"].as_f64().unwrap(), 14.99 / 512.0, 1e-4));
    let dets = v["detections"].as_array().unwrap();
    assert_eq!(dets.len(), 1);
    for key in [
        "x_nm",
        "y_nm",
        "lab_x_nm",
        "lab_y_nm",
        "height",
        "size_nm",
        "edge",
        "orientation_deg",
        "confidence",
    ] {
        assert!(dets[0].get(key).is_some(), "missing {key}");
    }
    assert!(close(dets[0]["x_nm"].as_f64().unwrap(), 7.5, 0.3));
}

#[test]
fn errors_name_the_file_and_the_problem() {
    let err = formats::read(&data_dir().join("PROVENANCE.md")).unwrap_err().to_string();
    assert!(err.contains("PROVENANCE.md") && err.contains("unknown format"), "{err}");
    let bytes = std::fs::read(file("sxm_moire_10nm.sxm")).unwrap();
    let err = formats::parse(&bytes[..bytes.len() - 10], "cut.sxm".as_ref()).unwrap_err().to_string();
    assert!(err.contains("cut.sxm") && err.contains("truncated"), "{err}");
    let needle = b":SCAN_PIXELS:\n       160       160";
    let at = bytes.windows(needle.len()).position(|w| w == needle).expect("SCAN_PIXELS in header");
    let mut bad = bytes.clone();
    bad[at + needle.len() - 1] = b'1';
    let err = formats::parse(&bad, "bad.sxm".as_ref()).unwrap_err().to_string();
    assert!(err.contains("bad.sxm") && err.contains("truncated"), "{err}");
}

fn real(name: &'static str) -> &'static [u8] {
    static FILES: OnceLock<Vec<(&'static str, Vec<u8>)>> = OnceLock::new();
    let all = FILES.get_or_init(|| {
        ["sxm_moire_10nm.sxm", "createc_scan_zoom_15nm.dat", "A250407.141806.dat"]
            .map(|n| (n, std::fs::read(file(n)).unwrap()))
            .into()
    });
    &all.iter().find(|(n, _)| *n == name).unwrap().1
}

const NAMES: [&str; 3] = ["sxm_moire_10nm.sxm", "createc_scan_zoom_15nm.dat", "A250407.141806.dat"];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn random_bytes_are_an_error_not_a_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096), prefix in 0usize..3) {
        let mut data = [&b""[..], formats::sxm::MAGIC, formats::createc::MAGIC][prefix].to_vec();
        data.extend(bytes);
        prop_assert!(formats::parse(&data, "random.bin".as_ref()).is_err());
    }

    #[test]
    fn truncated_real_files_are_errors(which in 0usize..3, frac in 0.0f64..0.999) {
        let bytes = real(NAMES[which]);
        let cut = (bytes.len() as f64 * frac) as usize;
        let err = formats::parse(&bytes[..cut], "cut.file".as_ref());
        prop_assert!(err.is_err());
        prop_assert!(err.unwrap_err().to_string().starts_with("cut.file: "));
    }

    #[test]
    fn corrupted_headers_never_panic(which in 0usize..3, edits in proptest::collection::vec((0usize..6000, any::<u8>()), 1..8)) {
        let mut bytes = real(NAMES[which]).to_vec();
        for (at, b) in edits {
            bytes[at] = b;
        }
        // Either a scan with consistent sizes or an error; never a panic.
        if let Ok(s) = formats::parse(&bytes, "edited.file".as_ref()) {
            prop_assert!(s.channels.iter().all(|c| c.image.data.len() == c.image.width() * c.image.height()));
        }
    }
}
