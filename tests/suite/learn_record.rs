//! Through the binary: the first record of a fresh run is the real sample learnt, in both modes:
//! q_after − q_before = α · reward exactly (f32), the reward of the real goal (the demo's 10 nm
//! goal lies beyond d_max: the bin-centre goal would give another reward, or nothing in lateral
//! mode), and the journal holds the same values as stdout.

use crate::journal_common::*;

/// The JSON step records a headless run printed on stdout.
fn steps(stdout: &[u8]) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v.get("step").cloned())
        .collect()
}

fn f32_of(v: &serde_json::Value, key: &str) -> f32 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} in {v}")) as f32
}

fn first_record_is_the_real_sample(mode: &str, seed: u64) {
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&input).unwrap()).unwrap();
    v["mode"] = mode.into();
    std::fs::write(&input, v.to_string()).unwrap();
    let alpha = v["q_learning"]["alpha"].as_f64().unwrap() as f32;
    let seed = seed.to_string();
    let args = [
        "run",
        "--headless",
        "--json",
        "--fast",
        "--max-steps",
        "2",
        "--seed",
        &seed,
        "--runs-dir",
        "runs",
    ];
    let o = mamstm(t.path(), &args);
    let printed = steps(&o.stdout);
    assert!(!printed.is_empty(), "{mode}: no step printed: {}", err(&o));
    let r = &printed[0];
    assert_eq!(r["n"], 1);
    assert_eq!(r["mode"], mode);
    let (reward, q0, q1) = (f32_of(r, "reward"), f32_of(r, "q_before"), f32_of(r, "q_after"));
    assert_eq!(q0, 0.0, "{mode}: a fresh table");
    assert_ne!(q1, 0.0, "{mode}: the real sample was not learnt: {r}");
    assert_eq!(
        q1 - q0,
        alpha * reward,
        "{mode} seed {seed}: Δq = {} but α·r = {}",
        q1 - q0,
        alpha * reward
    );
    // The reward is that of the real distances (what the record says), not of a bin centre.
    assert!(r["d_nm"].as_f64().unwrap() > 5.0, "the demo's first goal lies beyond d_max");
    let j = &records(&only_run(&t.path().join("runs")))[0];
    for key in ["state", "action", "n"] {
        assert_eq!(j[key], r[key], "{mode}: journal and stdout differ in {key}");
    }
    for key in ["reward", "q_before", "q_after"] {
        assert_eq!(f32_of(j, key), f32_of(r, key), "{mode}: journal and stdout differ in {key}");
    }
}

#[test]
fn vertical_first_record_learns_alpha_times_reward() {
    for seed in [1, 5] {
        first_record_is_the_real_sample("vertical", seed);
    }
}

#[test]
fn lateral_first_record_learns_alpha_times_reward() {
    for seed in [1, 5] {
        first_record_is_the_real_sample("lateral", seed);
    }
}
