//! `[journal] save_images = true` keeps every scan of a run, readable back as images.

use crate::journal_common::{config, mamstm, only_run, records, small_input};

#[test]
fn every_scan_is_saved_and_reads_back() {
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    let cfg = config(t.path(), "[journal]\nsave_images = true\nruns_dir = \"runs\"\n");
    let out = mamstm(
        t.path(),
        &[
            "run",
            "--headless",
            "--fast",
            "--max-steps",
            "4",
            "--input",
            input.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
        ],
    );
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    let run = only_run(&t.path().join("runs"));
    assert_eq!(records(&run).len(), 4);
    let mut files: Vec<_> = std::fs::read_dir(run.join("images")).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    // The first detection, then one re-image after each of the four manipulations.
    assert!(files.len() >= 5, "{files:?}");
    let first = files[0].file_name().unwrap().to_string_lossy().into_owned();
    assert_eq!(first, "m000000-0.f32");
    for f in &files {
        let img = mamstm::image::decode_f32(&std::fs::read(f).unwrap()).unwrap_or_else(|| panic!("{} does not read back", f.display()));
        assert_eq!((img.width(), img.height()), (64, 64));
        assert!(img.data.iter().any(|&v| v > 0.05), "a molecule is visible in {}", f.display());
    }
    // Off by default.
    let t2 = tempfile::tempdir().unwrap();
    let input2 = small_input(t2.path());
    let cfg2 = config(t2.path(), "[journal]\nruns_dir = \"runs\"\n");
    let out = mamstm(
        t2.path(),
        &[
            "run",
            "--headless",
            "--fast",
            "--max-steps",
            "2",
            "--input",
            input2.to_str().unwrap(),
            "--config",
            cfg2.to_str().unwrap(),
        ],
    );
    assert_eq!(out.status.code(), Some(3));
    assert!(!only_run(&t2.path().join("runs")).join("images").exists());
}
