//! The detection benchmark (docs/detection.md, `src/vision/benchmark.rs`): scenes with ground
//! truth that the session's renderer does not draw, scored per condition. `fast_targets_hold`
//! runs in CI on a few seeded conditions; `full_table` (ignored) prints the whole table, as
//! `mamstm detect-bench` does:
//! `cargo test --release --test detect_bench -- --ignored --nocapture`.

use crate::spawn_common::Retry;
use mamstm::vision::benchmark::{HEADER, Row, atoms, ghost_far, run, table};
use mamstm::vision::scenes::{Condition, Profile};

fn row(c: &Condition, seed: u64) -> Row {
    let r = Row {
        set: "fast",
        condition: *c,
        score: run(c, seed, 1),
    };
    println!("{}", r.markdown());
    r
}

#[test]
fn fast_targets_hold() {
    // 0.2 nm/px at SNR 5 is beyond the Cramér–Rao bound for 0.03 nm (docs/detection.md): there
    // only detection is asserted.
    for (spacing, pixel, snr) in [(1.5, 0.01, 5.0), (1.5, 0.05, 5.0), (2.0, 0.2, 10.0), (1.5, 0.1, 5.0), (2.0, 0.2, 5.0)] {
        let c = atoms(spacing, pixel, snr);
        let s = row(&c, 100).score;
        assert!(s.tp >= 10, "too few atoms to judge: {s:?}");
        assert!(s.f1() >= 0.98, "{c:?}: {s:?}");
        assert!(pixel >= 0.2 && snr < 10.0 || s.rmse_nm() <= 0.03, "{c:?}: {s:?}");
        assert!(spacing < 2.0 || s.merged == 0, "{c:?}: {s:?}");
    }
    // Two-lobe molecules 2 lengths apart: one detection each, at the midpoint between the lobes.
    let c = Condition {
        profile: Profile::TwoLobe,
        ..atoms(2.0, 0.05, 10.0)
    };
    let s = row(&c, 100).score;
    assert!(s.tp >= 5 && s.f1() >= 0.98 && s.rmse_nm() <= 0.03 && s.merged == 0, "{c:?}: {s:?}");
}

#[test]
fn two_lobe_molecules_1_3_lengths_apart_are_each_found_once() {
    // Pairs and triples 1.3 L apart at random orientations: a lobe of one molecule lies within
    // 0.75 L of a neighbour's, so the lobe grouping chains them. Before `split::pair_lobes`
    // the chain was cut into single lobes (F1 0.879, RMSE 0.126 nm at 0.05 nm/px).
    for (pixel, seed) in [(0.02, 100), (0.05, 200), (0.1, 300)] {
        let c = Condition {
            profile: Profile::TwoLobe,
            ..atoms(1.3, pixel, 10.0)
        };
        let s = row(&c, seed).score;
        assert!(s.tp >= 10 && s.f1() >= 0.98 && s.rmse_nm() <= 0.03 && s.merged == 0, "{c:?}: {s:?}");
    }
}

#[test]
fn double_tip_ghosts_are_rejected() {
    // Every atom has a 45 % copy 1.8 sizes away: without the rejection each is a false detection.
    let c = Condition {
        artefacts: ghost_far(),
        ..atoms(2.0, 0.05, 10.0)
    };
    let s = row(&c, 100).score;
    // Without the rejection: precision 0.54–0.56 (every visible ghost a detection).
    assert!(s.tp >= 10 && s.precision() >= 0.9 && s.recall() >= 0.98, "{c:?}: {s:?}");
}

#[test]
fn detect_bench_subcommand_prints_json_rows() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .args(["detect-bench", "--quick", "--json"])
        .output_retry()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), mamstm::vision::benchmark::conditions(true).len());
    for key in [
        "set",
        "profile",
        "spacing",
        "pixel_nm",
        "snr",
        "precision",
        "recall",
        "f1",
        "rmse_nm",
        "crb_nm",
        "merged",
    ] {
        assert!(rows.iter().all(|r| r.get(key).is_some()), "{key} missing");
    }
    assert_eq!(v["targets_met"], true, "{v}");
}

#[test]
#[ignore = "the full benchmark table; run with --ignored --nocapture"]
fn full_table() {
    println!("{HEADER}");
    for r in table(false, 1) {
        println!("{}", r.markdown());
    }
}
