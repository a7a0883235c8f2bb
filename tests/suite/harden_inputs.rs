//! Hostile inputs through the binary (issue 12): input.json and mask files, Q-table size and
//! memory limit, the hard safety bounds, Q-table files, detect flags, sim-server ports. Each
//! case failed before its fix (accepted, hung, panicked or named the wrong file).
use crate::spawn_common::{Retry, output_within};

use crate::journal_common::*;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::Duration;

fn repo_input() -> serde_json::Value {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/input.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn write_json(dir: &Path, name: &str, v: &serde_json::Value) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_string_pretty(v).unwrap()).unwrap();
    p
}

/// `mamstm check` with files in `dir` (config: none unless `toml` is given).
fn check_in(dir: &Path, input: &Path, toml: Option<&str>) -> Output {
    let mut args = vec!["check".to_string(), "--input".into(), input.display().to_string()];
    if let Some(t) = toml {
        args.extend(["--config".into(), config(dir, t).display().to_string()]);
    }
    bin().current_dir(dir).args(&args).output_retry().unwrap()
}

// ---------------------------------------------------------------------------------------------
// input.json

#[test]
fn text_after_the_closing_brace_is_refused() {
    let t = tempfile::tempdir().unwrap();
    let p = t.path().join("input.json");
    std::fs::write(&p, format!("{}\n}} garbage", serde_json::to_string(&repo_input()).unwrap())).unwrap();
    let e = one_error_line(&check_in(t.path(), &p, None));
    assert!(e.contains("input.json") && e.contains("text after the end of the JSON document"), "{e}");
    // The run refuses it too, before creating a run directory.
    let o = bin()
        .current_dir(t.path())
        .args(["run", "--headless", "--fast", "--max-steps", "1"])
        .output_retry()
        .unwrap();
    assert!(err(&o).contains("text after the end"), "{}", err(&o));
    assert!(!t.path().join("runs").exists(), "a run directory was created");
}

#[test]
fn a_utf8_byte_order_mark_is_accepted() {
    let t = tempfile::tempdir().unwrap();
    let p = t.path().join("input.json");
    let mut bytes = b"\xEF\xBB\xBF".to_vec();
    bytes.extend(serde_json::to_vec_pretty(&repo_input()).unwrap());
    std::fs::write(&p, bytes).unwrap();
    let o = check_in(t.path(), &p, None);
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
}

// ---------------------------------------------------------------------------------------------
// mask files

/// A mask file with the given pairs `[v, z, verdict]` and extra top-level JSON.
fn mask_file(dir: &Path, pairs: &[(f64, f64, &str)], extra: serde_json::Value) -> PathBuf {
    let pairs: Vec<serde_json::Value> = pairs
        .iter()
        .map(|(v, z, verdict)| serde_json::json!({"v_mV": v, "z_nm": z, "moved": 2, "unchanged": 0, "picked_up": 0, "verdict": verdict}))
        .collect();
    let mut doc = serde_json::json!({"schema": "mamstm.mask/1", "d_lat_nm": 1.0, "repeats": 2, "moved_fraction": 0.5, "pairs": pairs});
    if let (Some(o), serde_json::Value::Object(x)) = (doc.as_object_mut(), extra) {
        o.extend(x);
    }
    write_json(dir, "mask.json", &doc)
}

fn input_with_mask(dir: &Path) -> PathBuf {
    let mut v = repo_input();
    v["mask"] = "mask.json".into();
    write_json(dir, "input.json", &v)
}

#[test]
fn unknown_keys_in_a_mask_file_are_refused_naming_the_mask_file() {
    let t = tempfile::tempdir().unwrap();
    let mask = mask_file(t.path(), &[(500.0, 0.1, "moved")], serde_json::json!({"pairz": []}));
    let e = one_error_line(&check_in(t.path(), &input_with_mask(t.path()), None));
    assert!(e.contains(&mask.display().to_string()) && e.contains("pairz"), "{e}");
}

#[test]
fn an_off_grid_mask_file_pair_is_named_in_the_mask_file() {
    let t = tempfile::tempdir().unwrap();
    // Pair 2 of the file (the first two are fine; pair 1 is not moved and so not in the mask).
    let mask = mask_file(
        t.path(),
        &[(500.0, 0.1, "moved"), (600.0, 0.1, "unchanged"), (550.0, 0.1, "moved")],
        serde_json::json!({}),
    );
    let e = one_error_line(&check_in(t.path(), &input_with_mask(t.path()), None));
    assert!(e.contains(&format!("{}: pairs[2] = [550, 0.1]", mask.display())), "{e}");
}

#[test]
fn a_mask_file_pair_beyond_the_envelope_is_named_in_the_mask_file() {
    let t = tempfile::tempdir().unwrap();
    let mask = mask_file(t.path(), &[(500.0, 0.1, "moved"), (800.0, 0.5, "moved")], serde_json::json!({}));
    let e = one_error_line(&check_in(t.path(), &input_with_mask(t.path()), Some("[safety]\nmax_bias_mV = 700.0\n")));
    assert!(e.contains(&format!("{}: pairs[1] = [800, 0.5]", mask.display())), "{e}");
    assert!(!e.contains("input.json"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Q-table size

#[test]
fn a_table_beyond_physical_memory_is_refused_by_check_with_size_and_keys() {
    let t = tempfile::tempdir().unwrap();
    let mut v = repo_input();
    v["state_space"]["d_max_nm"] = 1e6.into();
    let p = write_json(t.path(), "input.json", &v);
    let e = one_error_line(&check_in(t.path(), &p, None));
    assert!(e.contains("Q-table would need") && e.contains("MiB per mode"), "{e}");
    assert!(e.contains("state_space.d_max_nm") && e.contains("d_step_nm"), "{e}");
}

#[test]
fn a_fine_v_step_with_mask_all_is_refused_at_once_not_hung() {
    let t = tempfile::tempdir().unwrap();
    let mut v = repo_input();
    v["action_space"]["v_step_mV"] = 0.001.into();
    v["mask"] = "all".into();
    let p = write_json(t.path(), "input.json", &v);
    let mut cmd = bin();
    cmd.current_dir(t.path()).args(["check", "--input", p.to_str().unwrap()]);
    let o = output_within(cmd, Duration::from_secs(60));
    let e = one_error_line(&o);
    assert!(e.contains("Q-table would need") && e.contains("v_step_mV"), "{e}");
}

#[test]
fn the_configured_memory_limit_refuses_check_and_run() {
    let t = tempfile::tempdir().unwrap();
    let p = write_json(t.path(), "input.json", &repo_input());
    // The paper's table is 151.2 MiB.
    let toml = "[memory]\nmax_qtable_mib = 100\n";
    let e = one_error_line(&check_in(t.path(), &p, Some(toml)));
    assert!(e.contains("151.2 MiB") && e.contains("max_qtable_mib = 100 MiB"), "{e}");
    let cfg = config(t.path(), toml);
    let o = mamstm(
        t.path(),
        &["run", "--headless", "--fast", "--max-steps", "1", "--config", cfg.to_str().unwrap()],
    );
    let e = one_error_line(&o);
    assert!(e.contains("151.2 MiB"), "{e}");
    assert!(!t.path().join("runs").exists(), "the run started");
    // Within the limit all is well, and check reports the limit (the lateral table of the
    // built-in lateral mask, 62 pairs, is 267.9 MiB: each mode's table is checked).
    let o = check_in(t.path(), &p, Some("[memory]\nmax_qtable_mib = 300\n"));
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("memory:  limit 300 MiB per Q-table"));
}

// ---------------------------------------------------------------------------------------------
// hard safety bounds

#[test]
fn safety_limits_beyond_the_hard_bounds_are_refused() {
    let t = tempfile::tempdir().unwrap();
    let p = write_json(t.path(), "input.json", &repo_input());
    for (key, value, bound) in [
        ("max_bias_mV", "1e9", "10000"),
        ("max_approach_nm", "100.0", "2"),
        ("i_max_pA", "1e7", "100000"),
        ("max_drag_speed_nm_s", "1000.0", "50"),
    ] {
        let e = one_error_line(&check_in(t.path(), &p, Some(&format!("[safety]\n{key} = {value}\n"))));
        assert!(e.contains(&format!("safety.{key}")) && e.contains(&format!("<= {bound}")), "{key}: {e}");
    }
}

#[test]
fn check_warns_about_limits_far_beyond_the_usual() {
    let t = tempfile::tempdir().unwrap();
    let p = write_json(t.path(), "input.json", &repo_input());
    let o = check_in(t.path(), &p, Some("[safety]\nmax_bias_mV = 8000.0\nmax_approach_nm = 1.5\n"));
    assert_eq!(o.status.code(), Some(0), "{}", err(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("warning: safety.max_bias_mV = 8000 mV is far beyond the usual"), "{out}");
    assert!(out.contains("warning: safety.max_approach_nm = 1.5 nm"), "{out}");
    assert!(!out.contains("warning: safety.i_max_pA"), "{out}");
}

// ---------------------------------------------------------------------------------------------
// Q-table files

/// A table written by a short run, then the run directory.
fn table_of_a_short_run(dir: &Path) -> PathBuf {
    small_input(dir);
    let o = mamstm(dir, &["run", "--headless", "--fast", "--max-steps", "2", "--runs-dir", "runs"]);
    assert_eq!(o.status.code(), Some(3), "{}", err(&o));
    let run = only_run(&dir.join("runs"));
    let cp: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("checkpoint.json")).unwrap()).unwrap();
    run.join(cp["tables"][0]["file"].as_str().unwrap())
}

#[test]
fn a_table_of_nans_with_a_valid_checksum_is_refused_at_load() {
    let t = tempfile::tempdir().unwrap();
    let table = table_of_a_short_run(t.path());
    let written = std::fs::read(&table).unwrap();
    let hlen = u32::from_le_bytes(written[12..16].try_into().unwrap()) as usize;
    let at = 16 + hlen;
    // Version 4 as written: the count, then the values as zero runs (here one run of NaNs), a
    // CRC-32 of count and runs — all valid, the values all NaN.
    let n = u64::from_le_bytes(written[at..at + 8].try_into().unwrap()) as usize;
    let mut runs = written[at..at + 8].to_vec();
    runs.extend_from_slice(&0u32.to_le_bytes());
    runs.extend_from_slice(&(n as u32).to_le_bytes());
    runs.extend(std::iter::repeat_n(f32::NAN.to_le_bytes(), n).flatten());
    let mut v4 = written[..at].to_vec();
    v4.extend_from_slice(&runs);
    v4.extend_from_slice(&crc32fast::hash(&runs).to_le_bytes());
    // Version 3: header, raw length, the values as DEFLATE, a CRC-32 of the raw values.
    let raw: Vec<u8> = std::iter::repeat_n(f32::NAN.to_le_bytes(), n).flatten().collect();
    let mut v3 = written[..at].to_vec();
    v3[8..12].copy_from_slice(&3u32.to_le_bytes());
    v3.extend_from_slice(&((4 * n) as u64).to_le_bytes());
    let mut z = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut z, &raw).unwrap();
    v3.extend_from_slice(&z.finish().unwrap());
    v3.extend_from_slice(&crc32fast::hash(&raw).to_le_bytes());
    for (version, bytes) in [(4, v4), (3, v3)] {
        let nan = t.path().join("nan.bin");
        std::fs::write(&nan, &bytes).unwrap();
        let runs = format!("runs-{version}");
        let args = [
            "run",
            "--headless",
            "--fast",
            "--max-steps",
            "2",
            "--runs-dir",
            &runs,
            "--load-q",
            "nan.bin",
        ];
        let o = mamstm(t.path(), &args);
        // The session reports its failure on stdout (headless lines), the run directory on stderr.
        let e = format!("{}{}", String::from_utf8_lossy(&o.stdout), err(&o));
        assert_eq!(o.status.code(), Some(1), "version {version}: {e}");
        assert!(
            e.contains("nan.bin") && e.contains("every value must be finite"),
            "version {version}: {e}"
        );
        assert!(!e.contains("panicked"), "{e}");
    }
}

#[test]
fn load_q_of_a_directory_says_so() {
    let t = tempfile::tempdir().unwrap();
    small_input(t.path());
    std::fs::create_dir(t.path().join("tables")).unwrap();
    let o = mamstm(t.path(), &["run", "--headless", "--fast", "--max-steps", "1", "--load-q", "tables"]);
    let e = one_error_line(&o);
    assert!(e.contains("tables: is a directory") && e.contains("expected a Q-table file"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// detect flags

#[test]
fn detect_refuses_meaningless_thresholds_and_sizes() {
    let t = tempfile::tempdir().unwrap();
    // The flags are checked before the file is read: a missing file shows they come first.
    for (flags, needle) in [
        (vec!["--threshold-sigma", "NaN"], "--threshold-sigma = NaN: must be in (0, 1000]"),
        (vec!["--threshold-sigma", "0"], "--threshold-sigma = 0: must be in (0, 1000]"),
        (vec!["--threshold-sigma", "inf"], "--threshold-sigma = inf: must be in (0, 1000]"),
        (
            vec!["--min-size-nm", "3", "--max-size-nm", "1"],
            "--min-size-nm 3 must be below --max-size-nm 1",
        ),
        (vec!["--min-size-nm=-1"], "--min-size-nm = -1: must be in (0, 100]"),
    ] {
        let mut args = vec!["detect", "no-such-scan.sxm"];
        args.extend(flags.iter());
        let e = one_error_line(&mamstm(t.path(), &args));
        assert!(e.contains(needle), "{flags:?}: {e}");
    }
}

// ---------------------------------------------------------------------------------------------
// sim-server ports

#[test]
fn sim_server_refuses_a_port_range_outside_1_to_65535() {
    let t = tempfile::tempdir().unwrap();
    for (port, ports) in [("0", "4"), ("65533", "4")] {
        let mut cmd = bin();
        cmd.current_dir(t.path()).args(["sim-server", "--port", port, "--ports", ports]);
        let o = output_within(cmd, Duration::from_secs(20));
        let e = one_error_line(&o);
        assert!(e.contains("1 … 65535") && !e.contains("bind"), "{port} {ports}: {e}");
    }
}
