//! The detector in physical units: the issue's corral of adatoms, the same surface at two pixel
//! sizes, streaks, and the `mamstm detect` size flags.
use crate::spawn_common::Retry;

use mamstm::image::{ScanFrame, ScanImage};
use mamstm::vision::scenes::{Artefacts, Condition, Profile, scene};
use mamstm::vision::score::score;
use mamstm::vision::{DetectParams, Shape, detect, detect_all};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// 7.7 nm × 7.7 nm, 512 × 512: twelve 0.6 nm adatoms on a ring, 1.3 nm apart, one in the
/// centre; bright on a dark background, white noise 2 pm, a band of rows with 8 pm line noise.
fn corral() -> (ScanImage, Vec<(f64, f64)>) {
    let (side, n) = (7.7, 512);
    let radius = 1.3 / (2.0 * (std::f64::consts::PI / 12.0).sin());
    let c = side / 2.0;
    let mut atoms: Vec<(f64, f64)> = (0..12)
        .map(|k| {
            let a = k as f64 * std::f64::consts::PI / 6.0 + 0.1;
            (c + radius * a.cos(), c + radius * a.sin())
        })
        .collect();
    atoms.push((c, c));
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let (white, band) = (Normal::new(0.0, 0.002).unwrap(), Normal::new(0.0, 0.008).unwrap());
    let p = side / n as f64;
    let sigma = 0.6 / 3.5;
    let mut data = Vec::with_capacity(n * n);
    for r in 0..n {
        let offset = if (300..360).contains(&r) { band.sample(&mut rng) } else { 0.0 };
        for col in 0..n {
            let (x, y) = ((col as f64 + 0.5) * p, (r as f64 + 0.5) * p);
            let z: f64 = atoms
                .iter()
                .map(|a| 0.1 * (-0.5 * ((x - a.0).powi(2) + (y - a.1).powi(2)) / (sigma * sigma)).exp())
                .sum();
            data.push((z + offset + white.sample(&mut rng)) as f32);
        }
    }
    let frame = ScanFrame::square((0.0, 0.0), side, n);
    let img = ScanImage {
        frame,
        channel: "Z".into(),
        unit: "nm".into(),
        data,
    };
    (img, atoms)
}

#[test]
fn the_issues_corral_gives_thirteen_atoms() {
    let (img, atoms) = corral();
    for (what, p) in [
        ("atoms of 0.6 nm", DetectParams::for_moiety(0.6, 0.6, true)),
        ("the default 1.5 × 1.0 nm molecule", DetectParams::default()),
    ] {
        let found = detect_all(&img, &p);
        let pos: Vec<(f64, f64)> = found.iter().map(|d| (d.frame_x_nm, d.frame_y_nm)).collect();
        let s = score(&atoms, &pos, 0.2);
        assert_eq!((found.len(), s.tp), (13, 13), "expecting {what}: {found:#?}");
        assert!(s.rmse_nm() < 0.01, "expecting {what}: RMSE {} nm", s.rmse_nm());
        if p.expected.isotropic {
            assert!(found.iter().all(|d| d.orientation_deg.is_none()), "atoms have no orientation");
        }
    }
}

fn gaussian_atoms(pixel_nm: f64, artefacts: Artefacts) -> Condition {
    Condition {
        profile: Profile::Gaussian,
        spacing: 1.5,
        pixel_nm,
        snr: 10.0,
        artefacts,
    }
}

#[test]
fn a_fine_and_a_coarse_scan_of_the_same_surface_agree() {
    let p = DetectParams::for_moiety(0.6, 0.6, true);
    let [fine, coarse] = [0.015, 0.1].map(|px| {
        let sc = scene(&gaussian_atoms(px, Artefacts::default()), 21);
        let found: Vec<(f64, f64)> = detect_all(&sc.image, &p).iter().map(|d| (d.frame_x_nm, d.frame_y_nm)).collect();
        (sc.truth, found)
    });
    assert_eq!(fine.0.len(), coarse.0.len(), "one surface, two pixel sizes");
    assert!(fine.0.len() >= 12, "{} atoms", fine.0.len());
    let s = score(&fine.1, &coarse.1, 0.05);
    assert_eq!((s.fp, s.fn_), (0, 0), "the same adsorbates at both pixel sizes: {s:?}");
    assert!(s.rmse_nm() < 0.03, "positions agree within {} nm", s.rmse_nm());
}

#[test]
fn streaks_are_flagged_and_invent_nothing() {
    let sc = scene(
        &gaussian_atoms(
            0.02,
            Artefacts {
                tilt: true,
                line_offsets: 1.0,
                streaks: 4,
                ..Artefacts::default()
            },
        ),
        5,
    );
    let p = DetectParams::for_moiety(0.6, 0.6, true);
    let report = detect(&sc.image, &p, Shape::Auto);
    assert!(!report.streak_rows.is_empty(), "no streak flagged");
    let pos: Vec<(f64, f64)> = report.detections.iter().map(|d| (d.frame_x_nm, d.frame_y_nm)).collect();
    let s = score(&sc.truth, &pos, 0.18);
    assert!(s.f1() >= 0.98, "{s:?}");
}

#[test]
fn halo_atoms_are_bumps_with_a_confidence_below_a_clean_gaussians() {
    let p = DetectParams::for_moiety(0.6, 0.6, true);
    let conf = |profile| {
        let c = Condition {
            profile,
            ..gaussian_atoms(0.03, Artefacts::default())
        };
        let r = detect(&scene(&c, 3).image, &p, Shape::Auto);
        assert_eq!(r.sign, 1.0, "{profile:?}: polarity from the data");
        r.detections.iter().map(|d| d.confidence).sum::<f64>() / r.detections.len() as f64
    };
    let (gauss, halo) = (conf(Profile::Gaussian), conf(Profile::Halo));
    assert!(halo < gauss, "the halo fits the round model worse: {halo} vs {gauss}");
}

fn mamstm(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .args(args)
        .output_retry()
        .unwrap()
}

#[test]
fn bad_size_flags_are_one_error_line_naming_the_flag() {
    let missing = std::env::temp_dir().join("mamstm-no-such-scan.dat");
    for (flag, value) in [
        ("--size-nm", "0"),
        ("--size-nm", "1,2,3"),
        ("--size-nm", "abc"),
        ("--size-nm", "50"),
        ("--min-size-nm", "-1"),
        ("--threshold-sigma", "0"),
    ] {
        let out = mamstm(&["detect", &format!("{flag}={value}"), missing.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{flag} {value} accepted");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(flag) && err.contains("(0, "), "{flag} {value}: {err}");
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

    /// Any image — tiny, constant, NaN or infinite pixels, any pixel and moiety size — gives
    /// detections or none, never a panic.
    #[test]
    fn odd_images_never_panic(
        nx in 1usize..48,
        ny in 1usize..48,
        pixel in 0.005f64..0.5,
        size in 0.2f64..4.0,
        isotropic in proptest::bool::ANY,
        values in proptest::collection::vec(proptest::prelude::prop_oneof![
            4 => -1.0f32..1.0,
            1 => proptest::prelude::Just(f32::NAN),
            1 => proptest::prelude::Just(f32::INFINITY),
            1 => proptest::prelude::Just(0.0f32),
        ], 1..48 * 48),
    ) {
        let data: Vec<f32> = (0..nx * ny).map(|i| values[i % values.len()]).collect();
        let frame = ScanFrame {
            centre_nm: (0.0, 0.0),
            size_nm: (nx as f64 * pixel, ny as f64 * pixel),
            pixels: (nx, ny),
            angle_deg: 0.0,
        };
        let img = ScanImage { frame, channel: "Z".into(), unit: "nm".into(), data };
        let p = DetectParams::for_moiety(size, 0.7 * size, isotropic);
        for d in detect_all(&img, &p) {
            proptest::prop_assert!(d.x_nm.is_finite() && d.y_nm.is_finite() && (0.0..=1.0).contains(&d.confidence));
        }
    }
}
