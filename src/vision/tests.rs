//! Detector accuracy on simulated images (`sim::render`) at the default noise.

use super::*;
use crate::geom::Pose;
use crate::image::ScanFrame;
use crate::sim::render::{Noise, RenderMoiety, render};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn moiety(pose: Pose) -> RenderMoiety {
    RenderMoiety {
        pose,
        length_nm: 1.5,
        width_nm: 1.0,
        isotropic: false,
    }
}

/// Position and orientation errors over `n` random images in frames rotated by `angle_deg`.
fn errors(n: usize, angle_deg: f64, seed: u64) -> (Vec<f64>, Vec<f64>, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut pos, mut ori, mut missed) = (Vec::new(), Vec::new(), 0);
    for _ in 0..n {
        let frame = ScanFrame {
            angle_deg,
            ..ScanFrame::square((12.0, -7.0), 6.0, 64)
        };
        let (dx, dy) = (rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5));
        let (x, y) = frame.to_lab(3.0 + dx, 3.0 + dy);
        let pose = Pose {
            x,
            y,
            theta_deg: rng.random_range(-180.0..180.0),
        };
        let img = render(&frame, &[moiety(pose)], &[], &Noise::default(), &mut rng);
        match find_moiety(&img, (x + 0.3, y - 0.2), 1.0, false, &DetectParams::default()) {
            Some(d) => {
                pos.push((d.x_nm - x).hypot(d.y_nm - y));
                ori.push(wrap_deg(d.orientation_deg.expect("oriented") - pose.theta_deg).abs());
            }
            None => missed += 1,
        }
    }
    (pos, ori, missed)
}

#[test]
fn accuracy_on_simulated_images_meets_the_targets() {
    let (pos, ori, missed) = errors(300, 0.0, 7);
    let flips = ori.iter().filter(|&&e| e > 90.0).count();
    let (mp, mo) = (median(pos.clone()), median(ori.clone()));
    let p90 = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s[s.len() * 9 / 10]
    };
    eprintln!(
        "300 images: median position error {mp:.4} nm (90th pct {:.4}), median orientation error {mo:.3}° (90th pct {:.3}°), head/tail flips {flips}, missed {missed}",
        p90(&pos),
        p90(&ori)
    );
    assert_eq!(missed, 0);
    assert!(mp <= 0.05, "median position error {mp} nm");
    assert!(mo <= 3.0, "median orientation error {mo}°");
    assert!(flips <= 3, "{flips} head/tail flips");
}

#[test]
fn rotated_frame_keeps_lab_orientation() {
    let (pos, ori, missed) = errors(60, 35.0, 11);
    let (mp, mo) = (median(pos), median(ori));
    eprintln!("rotated frame: median position error {mp:.4} nm, orientation {mo:.3}°");
    assert!(missed == 0 && mp <= 0.05 && mo <= 3.0, "{mp} nm {mo}° missed {missed}");
}

#[test]
fn empty_frame_has_no_detection() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..20 {
        let frame = ScanFrame::square((0.0, 0.0), 6.0, 64);
        let img = render(&frame, &[], &[], &Noise::default(), &mut rng);
        assert_eq!(detect_all(&img, &DetectParams::default()), vec![]);
        assert_eq!(find_moiety(&img, (0.0, 0.0), 3.0, false, &DetectParams::default()), None);
    }
}

#[test]
fn moiety_cut_by_the_edge_is_flagged() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let frame = ScanFrame::square((0.0, 0.0), 6.0, 64);
    let edge = moiety(Pose {
        x: 2.9,
        y: 0.4,
        theta_deg: 0.0,
    });
    let inside = moiety(Pose {
        x: -1.0,
        y: -0.5,
        theta_deg: 60.0,
    });
    let img = render(&frame, &[edge, inside], &[], &Noise::default(), &mut rng);
    let found = detect_all(&img, &DetectParams::default());
    assert_eq!(found.len(), 2, "{found:?}");
    let at_edge = found.iter().find(|d| d.x_nm > 2.0).expect("edge moiety found");
    assert!(at_edge.edge && at_edge.confidence < 0.6, "{at_edge:?}");
    assert!(found.iter().any(|d| d.x_nm < 0.0 && !d.edge));
}

#[test]
fn adatom_is_round_and_references_are_found() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let frame = ScanFrame::square((0.0, 0.0), 6.0, 64);
    let adatom = RenderMoiety {
        pose: Pose {
            x: 0.7,
            y: -0.4,
            theta_deg: 0.0,
        },
        length_nm: 0.8,
        width_nm: 0.8,
        isotropic: true,
    };
    let img = render(&frame, &[adatom], &[(-1.5, 1.5)], &Noise::default(), &mut rng);
    let d = find_moiety(&img, (0.5, -0.5), 1.0, true, &DetectParams::default()).expect("adatom found");
    assert!(d.orientation_deg.is_none());
    assert!((d.x_nm - 0.7).hypot(d.y_nm + 0.4) < 0.05, "{d:?}");
    let all = detect_all(&img, &DetectParams::default());
    assert_eq!(all.len(), 2, "{all:?}");
    assert!(
        all.iter()
            .any(|r| (r.x_nm + 1.5).hypot(r.y_nm - 1.5) < 0.1 && r.orientation_deg.is_none())
    );
}

#[test]
fn depressions_are_found_with_auto_polarity() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let frame = ScanFrame::square((0.0, 0.0), 6.0, 64);
    let mut img = render(
        &frame,
        &[moiety(Pose {
            x: 0.2,
            y: 0.3,
            theta_deg: 45.0,
        })],
        &[],
        &Noise::default(),
        &mut rng,
    );
    img.data.iter_mut().for_each(|v| *v = -*v);
    let d = find_moiety(&img, (0.0, 0.0), 1.0, false, &DetectParams::default()).expect("found");
    assert!(d.height < 0.0 && (d.x_nm - 0.2).hypot(d.y_nm - 0.3) < 0.05, "{d:?}");
    assert!(wrap_deg(d.orientation_deg.unwrap() - 45.0).abs() < 5.0, "{d:?}");
}

#[test]
fn a_scan_without_contrast_has_no_adsorbates() {
    // A flat 2048² scan gave 3 phantom detections (heights ~1e-13 nm), 4096² gave 88: a
    // saturated or clipped Z channel is realistic.
    for (n, level) in [(256usize, 0.0f32), (2048, 1.7), (1024, -350.0)] {
        let img = crate::image::ScanImage {
            frame: ScanFrame::square((0.0, 0.0), 40.0, n),
            channel: "Z".into(),
            unit: "nm".into(),
            data: vec![level; n * n],
        };
        let p = DetectParams::for_moiety(1.5, 1.0, false);
        assert!(detect_all(&img, &p).is_empty(), "{n}² at {level} nm");
    }
    // One adsorbate on an otherwise flat, noiseless scan is still found.
    let frame = ScanFrame::square((0.0, 0.0), 10.0, 100);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let pose = Pose {
        x: 0.0,
        y: 0.0,
        theta_deg: 0.0,
    };
    let noise = Noise {
        white_pm: 0.0,
        line_pm: 0.0,
        tilt_pm_per_nm: [0.0, 0.0],
    };
    let img = render(&frame, &[moiety(pose)], &[], &noise, &mut rng);
    assert_eq!(detect_all(&img, &DetectParams::for_moiety(1.5, 1.0, false)).len(), 1);
}

/// Two molecules touching (`sim::contact`: the simulator stops a hop there) or 0.2 or 0.5 nm
/// short of it, side by side, end to end, at 45° or at random orientations, in the build's
/// overview pixels (0.15 nm): both found, each within 0.1 nm, in 29 of 30 images of every
/// arrangement, median error ≤ 0.03 nm. Before `split::cut_pairs` and the joint fit, side by
/// side at 1.0 nm was one detection in 34 of 40 images, and its halves were off by 0.36 nm.
#[test]
fn touching_molecules_are_two_detections() {
    use crate::sim::contact::{Footprint, contact_nm};
    let frame = ScanFrame::square((0.0, 0.0), 18.0, 120);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let foot = |pose: Pose| Footprint {
        pose,
        length_nm: 1.5,
        width_nm: 1.0,
        isotropic: false,
    };
    let mut bad = Vec::new();
    for extra in [0.0, 0.2, 0.5] {
        for rel in [Some(0.0), Some(90.0), Some(45.0), None] {
            let (mut both, mut errs) = (0, Vec::new());
            for _ in 0..30 {
                let t1: f64 = rng.random_range(-180.0..180.0);
                let t2 = rel.map_or_else(|| rng.random_range(-180.0..180.0), |_| t1);
                let (s, c) = (t1 + rel.unwrap_or_else(|| rng.random_range(-180.0..180.0))).to_radians().sin_cos();
                let a = Pose {
                    x: 0.3,
                    y: -0.2,
                    theta_deg: t1,
                };
                let toward = |d: f64| Pose {
                    x: a.x + d * c,
                    y: a.y + d * s,
                    theta_deg: t2,
                };
                let gap = contact_nm(&foot(a), &foot(toward(5.0))) + extra;
                let b = toward(gap);
                let img = render(&frame, &[moiety(a), moiety(b)], &[], &Noise::default(), &mut rng);
                let dets = detect_all(&img, &DetectParams::default());
                let err = |t: Pose| dets.iter().map(|d| (d.x_nm - t.x).hypot(d.y_nm - t.y)).fold(f64::MAX, f64::min);
                let (ea, eb) = (err(a), err(b));
                both += usize::from(ea < 0.1 && eb < 0.1);
                errs.extend([ea, eb]);
            }
            let m = median(errs);
            eprintln!("touching + {extra} nm, relative bearing {rel:?}: both found in {both} of 30, median error {m:.4} nm");
            if both < 29 || m > 0.03 {
                bad.push(format!(
                    "touching + {extra} nm, bearing {rel:?}: both found in {both} of 30, median error {m:.4} nm"
                ));
            }
        }
    }
    assert!(bad.is_empty(), "{bad:#?}");
}
