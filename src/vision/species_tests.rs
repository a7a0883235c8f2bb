//! Telling adatoms from molecules in simulated overviews (`sim::render`, default noise and pixel size).

use super::species::{Seat, Sizer, SpeciesProfile, check_distinguishable, detect_species};
use super::*;
use crate::config::input::MoietyFile;
use crate::config::settings::ImagingSettings;
use crate::geom::Pose;
use crate::image::{ScanFrame, ScanImage};
use crate::sim::render::{Noise, RenderMoiety, render};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The adatom of docs/structures/adatom.json.
fn adatom() -> SpeciesProfile {
    let m = MoietyFile {
        length_nm: 0.7,
        width_nm: 0.7,
        isotropic: true,
        keep_out_nm: None,
    };
    SpeciesProfile::of("adatom", &m)
}

/// The default moiety (input.json), a two-lobed molecule.
fn molecule() -> SpeciesProfile {
    SpeciesProfile::of("molecule", &MoietyFile::default())
}

fn profiles() -> Vec<SpeciesProfile> {
    vec![adatom(), molecule()]
}

/// One adsorbate of a scene: lab position, species, orientation (deg).
type Truth = ((f64, f64), usize, f64);

/// A frame of `side_nm` at the default imaging pixel size, centred on the lab origin.
fn frame(side_nm: f64) -> ScanFrame {
    let d = ImagingSettings::default();
    let pixels = (side_nm / (d.frame_nm / d.pixels as f64)).round() as usize;
    ScanFrame::square((0.0, 0.0), side_nm, pixels)
}

fn draw(truth: &[Truth], p: &[SpeciesProfile]) -> Vec<RenderMoiety> {
    truth
        .iter()
        .map(|&((x, y), k, th)| RenderMoiety {
            pose: Pose { x, y, theta_deg: th },
            length_nm: p[k].length_nm,
            width_nm: p[k].width_nm,
            isotropic: p[k].isotropic,
        })
        .collect()
}

/// `atoms` adatoms and `mols` molecules at seeded random positions ≥ `gap` nm apart (centre to
/// centre) and ≥ 1.5 nm from the border of a 24 nm frame, random orientations.
fn scene(atoms: usize, mols: usize, gap: f64, seed: u64) -> (ScanImage, Vec<Truth>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (side, p) = (24.0, profiles());
    let mut truth: Vec<Truth> = Vec::new();
    let kinds: Vec<usize> = std::iter::repeat_n(0, atoms).chain(std::iter::repeat_n(1, mols)).collect();
    for &k in &kinds {
        for _ in 0..10_000 {
            let h = side / 2.0 - 1.5;
            let at = (rng.random_range(-h..h), rng.random_range(-h..h));
            if truth.iter().all(|t| (t.0.0 - at.0).hypot(t.0.1 - at.1) >= gap) {
                truth.push((at, k, rng.random_range(-180.0..180.0)));
                break;
            }
        }
    }
    assert_eq!(truth.len(), kinds.len(), "scene {seed}: no room");
    let img = render(&frame(side), &draw(&truth, &p), &[], &Noise::default(), &mut rng);
    (img, truth)
}

/// (missed, extra, wrong species) of the detections against the truth: one-to-one, nearest
/// first, within half the species' width.
fn score(found: &[(Detection, usize)], truth: &[Truth]) -> (usize, usize, usize) {
    let p = profiles();
    let mut used = vec![false; found.len()];
    let (mut missed, mut wrong) = (0, 0);
    for &((x, y), k, _) in truth {
        let best = (0..found.len())
            .filter(|&j| !used[j])
            .map(|j| (j, (found[j].0.x_nm - x).hypot(found[j].0.y_nm - y)))
            .filter(|&(_, d)| d <= 0.5 * p[k].width_nm)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match best {
            Some((j, _)) => {
                used[j] = true;
                wrong += usize::from(found[j].1 != k);
            }
            None => missed += 1,
        }
    }
    (missed, used.iter().filter(|u| !**u).count(), wrong)
}

#[test]
fn one_profile_is_exactly_detect_all() {
    let (img, _) = scene(4, 4, 2.5, 21);
    for p in profiles() {
        let plain = detect_all(
            &img,
            &DetectParams::for_input(&MoietyFile {
                length_nm: p.length_nm,
                width_nm: p.width_nm,
                isotropic: p.isotropic,
                keep_out_nm: None,
            }),
        );
        let labelled = detect_species(&img, std::slice::from_ref(&p));
        assert!(!plain.is_empty());
        assert!(labelled.iter().all(|(_, k)| *k == 0));
        assert_eq!(labelled.into_iter().map(|(d, _)| d).collect::<Vec<_>>(), plain, "{}", p.name);
    }
}

#[test]
fn adatoms_and_molecules_are_each_found_once_and_told_apart() {
    for seed in 1..=6 {
        let (img, truth) = scene(6, 6, 2.5, seed);
        let found = detect_species(&img, &profiles());
        assert_eq!(score(&found, &truth), (0, 0, 0), "seed {seed}: {found:?}");
        for (d, k) in &found {
            // Adatoms never oriented; molecules oriented within 10° of the truth.
            let t = truth.iter().min_by(|a, b| {
                let da = (a.0.0 - d.x_nm).hypot(a.0.1 - d.y_nm);
                da.total_cmp(&(b.0.0 - d.x_nm).hypot(b.0.1 - d.y_nm))
            });
            let t = t.expect("matched");
            match (k, d.orientation_deg) {
                (0, o) => assert_eq!(o, None, "seed {seed}: {d:?}"),
                (_, Some(o)) => assert!(wrap_deg(o - t.2).abs() < 10.0, "seed {seed}: {d:?} vs {t:?}"),
                (_, None) => panic!("seed {seed}: molecule without orientation {d:?}"),
            }
            assert!((d.x_nm - t.0.0).hypot(d.y_nm - t.0.1) < 0.1, "seed {seed}: {d:?} vs {t:?}");
        }
    }
}

#[test]
fn a_rotated_frame_keeps_species_and_lab_orientation() {
    let (_, all) = scene(6, 6, 2.5, 8);
    // Inside the circle a frame rotated by 35° still covers, 1.5 nm from its border.
    let truth: Vec<Truth> = all.into_iter().filter(|t| t.0.0.hypot(t.0.1) < 10.5).collect();
    assert!(truth.iter().any(|t| t.1 == 0) && truth.iter().any(|t| t.1 == 1));
    let f = ScanFrame {
        angle_deg: 35.0,
        ..frame(24.0)
    };
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let img = render(&f, &draw(&truth, &profiles()), &[], &Noise::default(), &mut rng);
    let found = detect_species(&img, &profiles());
    assert_eq!(score(&found, &truth), (0, 0, 0), "{found:?}");
    for (d, k) in found.iter().filter(|(_, k)| *k == 1) {
        let t = truth.iter().find(|t| (t.0.0 - d.x_nm).hypot(t.0.1 - d.y_nm) < 0.3).expect("matched");
        let o = d.orientation_deg.expect("oriented");
        assert!(wrap_deg(o - t.2).abs() < 10.0, "species {k}: {d:?} vs {t:?}");
    }
}

#[test]
fn an_empty_overview_has_no_species() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for _ in 0..5 {
        let img = render(&frame(24.0), &[], &[], &Noise::default(), &mut rng);
        assert_eq!(detect_species(&img, &profiles()), vec![]);
    }
    assert_eq!(detect_species(&render(&frame(24.0), &[], &[], &Noise::default(), &mut rng), &[]), vec![]);
}

/// An adatom and a molecule `gap` nm apart (centres) at the given bearing and orientation.
fn pair(gap: f64, bearing_deg: f64, theta_deg: f64, seed: u64) -> (ScanImage, Vec<Truth>) {
    let b = bearing_deg.to_radians();
    let truth = vec![((0.0, 0.0), 1, theta_deg), ((gap * b.cos(), gap * b.sin()), 0, 0.0)];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let img = render(&frame(8.0), &draw(&truth, &profiles()), &[], &Noise::default(), &mut rng);
    (img, truth)
}

#[test]
fn a_pair_at_the_build_clearance_is_two_species() {
    for (i, bearing) in [0.0, 45.0, 90.0, 135.0, 180.0, 270.0].into_iter().enumerate() {
        for theta in [0.0, 60.0, 90.0] {
            let (img, truth) = pair(2.5, bearing, theta, i as u64);
            let found = detect_species(&img, &profiles());
            assert_eq!(score(&found, &truth), (0, 0, 0), "bearing {bearing}° θ {theta}°: {found:?}");
        }
    }
}

#[test]
fn a_close_pair_is_two_species() {
    // 1.5 nm centre to centre: 0.4 nm edge to edge end-on, 0.65 nm on the flank (closer is
    // not reliable: docs/detection.md "Species").
    for (i, bearing) in [0.0, 45.0, 90.0, 135.0, 180.0, 270.0].into_iter().enumerate() {
        for theta in [0.0, 30.0, 60.0, 90.0] {
            let (img, truth) = pair(1.5, bearing, theta, i as u64);
            let found = detect_species(&img, &profiles());
            assert_eq!(score(&found, &truth), (0, 0, 0), "bearing {bearing}° θ {theta}°: {found:?}");
        }
    }
}

/// The true seats of a scene's adsorbates (peak heights of the renderer).
fn seats(img: &ScanImage, truth: &[Truth]) -> Vec<Seat> {
    let p = profiles();
    truth
        .iter()
        .map(|t| {
            let (l, w) = p[t.1].axes();
            Seat {
                centre: img.frame.to_frame(t.0.0, t.0.1),
                height: if t.1 == 0 { 0.12 } else { 0.18 },
                sigma: (l / 3.5, w / 3.5),
                axis: t.2.to_radians(),
            }
        })
        .collect()
}

#[test]
fn apparent_size_matches_each_moiety() {
    let (img, truth) = scene(6, 6, 2.5, 4);
    let p = profiles();
    let sizer = Sizer::new(&img, &p, 0).expect("prepared");
    let centres = seats(&img, &truth);
    for (k, t) in truth.iter().enumerate() {
        let (l, w) = sizer.apparent(&centres, k).expect("measured");
        let (el, ew) = p[t.1].axes();
        assert!(
            (l / el).ln().abs() < 0.2 && (w / ew).ln().abs() < 0.2,
            "{}: {l:.2} × {w:.2} nm, expected {el} × {ew}",
            p[t.1].name
        );
    }
}

#[test]
fn alike_species_are_refused_in_one_line() {
    assert_eq!(check_distinguishable(&profiles()), Ok(()));
    assert_eq!(check_distinguishable(&[adatom()]), Ok(()));
    let twin = SpeciesProfile {
        name: "twin".into(),
        ..adatom()
    };
    let e = check_distinguishable(&[adatom(), molecule(), twin]).unwrap_err();
    assert!(
        !e.contains('\n') && e.contains("`adatom`") && e.contains("`twin`") && e.contains("0.70 × 0.70 nm"),
        "{e}"
    );
    let near = SpeciesProfile {
        name: "big adatom".into(),
        length_nm: 0.8,
        width_nm: 0.8,
        ..adatom()
    };
    let e = check_distinguishable(&[adatom(), near]).unwrap_err();
    assert!(e.contains("`big adatom`") && e.contains("35 %"), "{e}");
    // Same size, one round, one oriented: the classifier measures size, so they are alike.
    let round_mol = SpeciesProfile {
        isotropic: true,
        ..molecule()
    };
    let square_mol = SpeciesProfile { width_nm: 1.5, ..molecule() };
    assert!(check_distinguishable(&[square_mol, SpeciesProfile { width_nm: 1.5, ..round_mol }]).is_err());
}

/// The classification error rate over many seeded overviews, and the apparent-size scatter.
/// `cargo test --release --lib species_error_rate -- --ignored --nocapture`
#[test]
#[ignore]
fn species_error_rate() {
    let (mut n, mut missed, mut extra, mut wrong) = (0, 0, 0, 0);
    let seeds = 200;
    for seed in 0..seeds {
        let (img, truth) = scene(6, 6, 2.5, 1000 + seed);
        let (m, e, w) = score(&detect_species(&img, &profiles()), &truth);
        (n, missed, extra, wrong) = (n + truth.len(), missed + m, extra + e, wrong + w);
    }
    eprintln!(
        "{seeds} overviews, {n} adsorbates: missed {missed}, extra {extra}, wrong species {wrong} ({:.4} % misclassified)",
        100.0 * wrong as f64 / n as f64
    );
    let p = profiles();
    let mut logs: Vec<Vec<(f64, f64)>> = vec![Vec::new(); 2];
    for seed in 0..40 {
        let (img, truth) = scene(6, 6, 2.5, 5000 + seed);
        let sizer = Sizer::new(&img, &p, 0).expect("prepared");
        let centres = seats(&img, &truth);
        for (k, t) in truth.iter().enumerate() {
            let (l, w) = sizer.apparent(&centres, k).expect("measured");
            let (el, ew) = p[t.1].axes();
            logs[t.1].push(((l / el).ln(), (w / ew).ln()));
        }
    }
    for (k, v) in logs.iter().enumerate() {
        let m = |f: fn(&(f64, f64)) -> f64| v.iter().map(f).sum::<f64>() / v.len() as f64;
        let (ml, mw) = (m(|x| x.0), m(|x| x.1));
        let sd = |f: fn(&(f64, f64)) -> f64, mu: f64| (v.iter().map(|x| (f(x) - mu).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        eprintln!(
            "{}: ln(L/L0) mean {ml:+.3} sd {:.3}, ln(W/W0) mean {mw:+.3} sd {:.3} ({} adsorbates)",
            p[k].name,
            sd(|x| x.0, ml),
            sd(|x| x.1, mw),
            v.len()
        );
    }
    assert_eq!((missed, extra, wrong), (0, 0, 0));
}

/// Pairs closer than the build's clearance, down to touching: how many of 24 layouts fail.
/// `cargo test --release --lib species_touching -- --ignored --nocapture`
#[test]
#[ignore]
fn species_touching() {
    for gap in [0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.8, 2.0, 2.5] {
        let mut bad = Vec::new();
        for (i, bearing) in [0.0, 45.0, 90.0, 135.0, 180.0, 270.0].into_iter().enumerate() {
            for theta in [0.0, 30.0, 60.0, 90.0] {
                let (img, truth) = pair(gap, bearing, theta, i as u64);
                let s = score(&detect_species(&img, &profiles()), &truth);
                if s != (0, 0, 0) {
                    bad.push((bearing, theta, s));
                }
            }
        }
        eprintln!(
            "gap {gap} nm: {} of 24 layouts wrong (bearing, θ, (missed, extra, wrong species)): {bad:?}",
            bad.len()
        );
        assert!(gap < 1.4 || bad.is_empty());
    }
}

/// The cost on a large build overview: 60 nm at the default pixel (640 px), 15 adatoms and 15
/// molecules. `cargo test --release --lib species_overview_time -- --ignored --nocapture`
#[test]
#[ignore]
fn species_overview_time() {
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let mut truth: Vec<Truth> = Vec::new();
    while truth.len() < 30 {
        let at = (rng.random_range(-28.0..28.0), rng.random_range(-28.0..28.0));
        if truth.iter().all(|t| (t.0.0 - at.0).hypot(t.0.1 - at.1) >= 3.0) {
            truth.push((at, truth.len() % 2, rng.random_range(-180.0..180.0)));
        }
    }
    let img = render(&frame(60.0), &draw(&truth, &profiles()), &[], &Noise::default(), &mut rng);
    let t0 = std::time::Instant::now();
    let plain = detect_all(&img, &molecule().params());
    let t1 = t0.elapsed();
    let found = detect_species(&img, &profiles());
    let t2 = t0.elapsed() - t1;
    eprintln!(
        "{} px overview, 30 adsorbates: detect_all {:.2} s, detect_species {:.2} s ({} found)",
        img.width(),
        t1.as_secs_f64(),
        t2.as_secs_f64(),
        found.len()
    );
    assert_eq!(plain.len(), 30);
    assert_eq!(score(&found, &truth), (0, 0, 0));
}
