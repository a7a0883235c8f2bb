//! docs/structures/adatom.json, the adatom species of a mixed build: a valid input for both
//! modes, adatom-sized and round, and it learns on the simulator (vertical and lateral).
use crate::spawn_common::Retry;

use mamstm::config::input::Input;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn adatom() -> PathBuf {
    root().join("docs/structures/adatom.json")
}

/// `mamstm ARGS` in `dir` with the repository's config: (exit code, stdout + stderr).
fn mamstm(dir: &Path, args: &[&str]) -> (Option<i32>, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir)
        .arg(args[0])
        .arg("--config")
        .arg(root().join("config/mamstm.toml"))
        .args(&args[1..])
        .output_retry()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr);
    (o.status.code(), text)
}

/// The adatom input switched to lateral mode, written into `dir`.
fn lateral(dir: &Path) -> PathBuf {
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(adatom()).unwrap()).unwrap();
    v["mode"] = "lateral".into();
    let p = dir.join("adatom-lateral.json");
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    p
}

#[test]
fn adatom_input_is_a_round_adatom_valid_in_both_modes() {
    let input = Input::load(&adatom()).expect("adatom.json loads");
    let m = &input.raw.moiety;
    assert!(m.isotropic && m.length_nm == m.width_nm && (0.5..=0.8).contains(&m.width_nm), "{m:?}");
    // Fixed points around the adatom, none on it (the lab frame: no head, no tail).
    let r: Vec<f64> = input.raw.simulation.fixed_points_nm.iter().map(|p| p[0].hypot(p[1])).collect();
    assert!(
        r.len() >= 4 && r.iter().all(|&x| x > m.width_nm / 2.0 && (x - r[0]).abs() < 1e-3),
        "{r:?}"
    );
    let dir = tempfile::tempdir().unwrap();
    Input::load(&lateral(dir.path())).expect("adatom.json in lateral mode loads");
    for file in [adatom(), lateral(dir.path())] {
        let (code, out) = mamstm(dir.path(), &["check", "--input", file.to_str().unwrap()]);
        assert_eq!(code, Some(0), "{out}");
        assert!(!out.to_lowercase().contains("error"), "{out}");
    }
}

#[test]
fn adatom_reaches_its_goals_in_both_modes() {
    let dir = tempfile::tempdir().unwrap();
    for file in [adatom(), lateral(dir.path())] {
        let (code, out) = mamstm(
            dir.path(),
            &["run", "--input", file.to_str().unwrap(), "--headless", "--fast", "--runs-dir", "runs"],
        );
        assert_eq!(code, Some(0), "{out}");
        assert!(out.contains("all goals reached"), "{out}");
    }
}

#[test]
fn adatom_learns_on_the_bench() {
    let dir = tempfile::tempdir().unwrap();
    let a = adatom();
    let args = ["bench", "--input", a.to_str().unwrap(), "--quick", "--no-oracle", "--out", "out"];
    let (code, out) = mamstm(dir.path(), &args);
    assert_eq!(code, Some(0), "{out}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("out/summary.json")).unwrap()).unwrap();
    let (m0, m1) = (s["m0"]["mean"].as_f64().unwrap(), s["m_last"]["mean"].as_f64().unwrap());
    // Untrained it never finishes the square (capped at 1000); trained it does in under 600.
    assert!(m0 > 900.0 && m1 < 600.0, "{s}");
}
