//! A run keeps every scan it takes as a Gwyddion Simple Field file (`images/*.gsf`) by default,
//! within `[journal] images_max_mib`; `save_images = false` keeps none.

use crate::journal_common::{config, mamstm, only_run, records, small_input};
use mamstm::formats::gsf;
use mamstm::session::journal::images::parse_name;
use std::path::{Path, PathBuf};

/// A headless `--fast` run of `steps` manipulations in `dir` (its runs go to `dir/runs`) with
/// `toml` as its config; its directory.
fn headless(dir: &Path, toml: &str, steps: u32) -> PathBuf {
    let input = small_input(dir);
    let cfg = config(dir, toml);
    let steps = steps.to_string();
    let args = [
        "run",
        "--headless",
        "--fast",
        "--max-steps",
        &steps,
        "--input",
        input.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ];
    let out = mamstm(dir, &args);
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    only_run(&dir.join("runs"))
}

/// The files in `images/`, sorted by name.
fn images(run: &Path) -> Vec<PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(run.join("images")).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files
}

fn name(p: &Path) -> String {
    p.file_name().unwrap().to_string_lossy().into_owned()
}

/// Moiety 0's planned position, nm (the first scan's centre).
fn planned(run: &Path) -> (f64, f64) {
    let plan: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("plan.json")).unwrap()).unwrap();
    let p = &plan["moieties"][0]["position_nm"];
    (p[0].as_f64().unwrap(), p[1].as_f64().unwrap())
}

#[test]
fn every_scan_is_kept_by_default_as_gsf() {
    let t = tempfile::tempdir().unwrap();
    let run = headless(t.path(), "", 4);
    assert_eq!(records(&run).len(), 4);
    let files = images(&run);
    // The first detection, then one re-image after each of the four manipulations.
    assert!(files.len() >= 5, "{files:?}");
    assert_eq!(name(&files[0]), "m000000-0-frame.gsf");
    let mut bytes = 0;
    for f in &files {
        let (n, _, purpose) = parse_name(&name(f)).unwrap_or_else(|| panic!("a name of the journal's: {}", f.display()));
        let field = gsf::read(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert_eq!((field.xres, field.yres), (64, 64));
        assert!(
            (field.xreal - 6e-9).abs() < 1e-15 && (field.yreal - 6e-9).abs() < 1e-15,
            "{} m",
            field.xreal
        );
        assert_eq!((field.xy_units.as_deref(), field.z_units.as_deref()), (Some("m"), Some("m")));
        assert_eq!(field.extra("mamstm_manipulation"), Some(n.to_string().as_str()));
        assert_eq!(field.extra("mamstm_purpose"), Some(purpose.name()));
        let img = gsf::to_image(&field).unwrap();
        assert_eq!(img.unit, "nm");
        assert!(img.data.iter().any(|&v| v > 0.05), "a molecule is visible in {}", f.display());
        bytes += std::fs::metadata(f).unwrap().len();
    }
    eprintln!("{} images, {bytes} bytes", files.len());
    // The first frame lies around the planned position.
    let first = gsf::read(&files[0]).unwrap();
    let (x, y) = planned(&run);
    assert!((first.xoffset - (x - 3.0) * 1e-9).abs() < 1e-15, "{} vs {x} nm", first.xoffset);
    assert!((first.yoffset - (y - 3.0) * 1e-9).abs() < 1e-15, "{} vs {y} nm", first.yoffset);
    // Off: no images at all.
    let t2 = tempfile::tempdir().unwrap();
    let run2 = headless(t2.path(), "[journal]\nsave_images = false", 2);
    assert!(!run2.join("images").exists());
}

#[test]
fn the_budget_deletes_the_oldest_frames_and_says_so_once() {
    let t = tempfile::tempdir().unwrap();
    // 256 × 256 pixels: 256 KiB an image, three fit in 1 MiB.
    let run = headless(t.path(), "[imaging]\npixels = 256\n[journal]\nimages_max_mib = 1", 6);
    let files = images(&run);
    let total: u64 = files.iter().map(|f| std::fs::metadata(f).unwrap().len()).sum();
    assert!(total <= 1 << 20, "{total} bytes in {files:?}");
    assert_eq!(files.len(), 3, "{files:?}");
    assert_ne!(name(&files[0]), "m000000-0-frame.gsf", "the oldest frame went");
    let last = files.iter().filter_map(|f| parse_name(&name(f))).map(|(n, _, _)| n).max();
    assert_eq!(last, Some(6), "the newest frames are kept");
    let events = std::fs::read_to_string(run.join("events.jsonl")).unwrap();
    let said: Vec<&str> = events.lines().filter(|l| l.contains("images_max_mib")).collect();
    assert_eq!(said.len(), 1, "{events}");
    assert!(said[0].contains("the oldest frames are deleted"), "{}", said[0]);
}
