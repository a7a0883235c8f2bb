//! A run keeps every scan it takes as a Gwyddion Simple Field file (`images/*.gsf`) by default,
//! within `[journal] images_max_mib`; `save_images = false` keeps none. An independent reader,
//! Python's gsffile, opens them with the right size, real dimensions, offsets and values.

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

/// `[imaging] strategy = "fixed"`: every frame is the configured one.
const FIXED: &str = "[imaging]\nstrategy = \"fixed\"\n";

#[test]
fn every_scan_is_kept_by_default_as_gsf() {
    let t = tempfile::tempdir().unwrap();
    let run = headless(t.path(), FIXED, 4);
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
fn the_default_local_frames_are_kept_at_their_own_size() {
    let t = tempfile::tempdir().unwrap();
    let run = headless(t.path(), "", 6);
    let files = images(&run);
    let mut small = 0;
    for f in &files {
        let field = gsf::read(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        // 3 nm at 0.15 nm (the local frame), 6 nm at 0.15 nm (not found there), 6 nm at 64 px.
        let size = (field.xres, (field.xreal * 1e9 * 1e6).round() / 1e6);
        assert!([(20, 3.0), (40, 6.0), (64, 6.0)].contains(&size), "{}: {size:?}", f.display());
        assert_eq!((field.xres, field.xreal), (field.yres, field.yreal), "{}: square", f.display());
        small += usize::from(size.0 == 20);
    }
    assert!(small * 2 > files.len(), "most frames are the local one: {small} of {}", files.len());
}

#[test]
fn the_budget_deletes_the_oldest_frames_and_says_so_once() {
    let t = tempfile::tempdir().unwrap();
    // 256 × 256 pixels: 256 KiB an image, three fit in 1 MiB.
    let run = headless(
        t.path(),
        "[imaging]\npixels = 256\nstrategy = \"fixed\"\n[journal]\nimages_max_mib = 1",
        6,
    );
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

/// The Python interpreter with gsffile: `MAMSTM_PYTHON` (CI installs it in a venv), else
/// `python3`. None, with the reason, when gsffile cannot be imported and CI did not ask for it.
fn python_with_gsffile() -> Option<String> {
    let wanted = std::env::var("MAMSTM_PYTHON").ok();
    let py = wanted.clone().unwrap_or_else(|| "python3".into());
    let ok = std::process::Command::new(&py)
        .args(["-c", "import gsffile"])
        .output()
        .is_ok_and(|o| o.status.success());
    match (ok, wanted) {
        (true, _) => Some(py),
        (false, Some(p)) => panic!("MAMSTM_PYTHON={p} cannot import gsffile (.ci/run installs it)"),
        (false, None) => {
            println!("skipped: python3 cannot import gsffile (pip install gsffile, or set MAMSTM_PYTHON)");
            None
        }
    }
}

#[test]
fn an_independent_reader_opens_the_scans() {
    let Some(py) = python_with_gsffile() else { return };
    let t = tempfile::tempdir().unwrap();
    let run = headless(t.path(), "", 2);
    let files = images(&run);
    let script = r#"
import json, sys
from gsffile import read_gsf
out = []
for path in sys.argv[1:]:
    data, meta = read_gsf(path)
    out.append({"shape": list(data.shape), "XReal": meta["XReal"], "YReal": meta["YReal"],
                "XOffset": meta["XOffset"], "YOffset": meta["YOffset"], "XYUnits": meta["XYUnits"],
                "ZUnits": meta["ZUnits"], "purpose": meta["mamstm_purpose"],
                "top_left": float(data[0, 0]), "bottom_right": float(data[-1, -1]), "max": float(data.max())})
print(json.dumps(out))
"#;
    let out = std::process::Command::new(&py).arg("-c").arg(script).args(&files).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let read: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(read.len(), files.len());
    let (x, y) = planned(&run);
    for (i, (f, r)) in files.iter().zip(&read).enumerate() {
        let ours = gsf::to_image(&gsf::read(f).unwrap()).unwrap();
        let num = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{k} in {r}"));
        // The default strategy keeps frames of several sizes: each as its own reader sees it.
        let ((nx, ny), (w, h)) = (ours.frame.pixels, ours.frame.size_nm);
        assert_eq!(r["shape"], serde_json::json!([ny, nx]), "{}", f.display());
        assert!((num("XReal") - w * 1e-9).abs() < 1e-15 && (num("YReal") - h * 1e-9).abs() < 1e-15, "{r}");
        assert_eq!((r["XYUnits"].as_str(), r["ZUnits"].as_str()), (Some("m"), Some("m")));
        let (cx, cy) = ours.frame.centre_nm;
        assert!((num("XOffset") - (cx - w / 2.0) * 1e-9).abs() < 1e-15, "{r}");
        assert!((num("YOffset") - (cy - h / 2.0) * 1e-9).abs() < 1e-15, "{r}");
        if i == 0 {
            let (dx, dy) = (num("XOffset") - (x - w / 2.0) * 1e-9, num("YOffset") - (y - h / 2.0) * 1e-9);
            assert!(dx.abs() < 1e-15 && dy.abs() < 1e-15, "the first frame is centred on the plan: {r}");
        }
        // Its first row is the top one: our last row; values in metres.
        let close = |a: f64, b: f32| (a - b as f64 * 1e-9).abs() <= 1e-6 * a.abs().max(1e-12);
        assert!(close(num("top_left"), ours.at(0, ny - 1)), "{r} vs {}", ours.at(0, ny - 1));
        assert!(close(num("bottom_right"), ours.at(nx - 1, 0)), "{r} vs {}", ours.at(nx - 1, 0));
        assert!(num("max") > 0.05e-9, "a molecule is visible: {r}");
        assert_eq!(r["purpose"].as_str(), parse_name(&name(f)).map(|p| p.2.name()));
    }
    println!("gsffile read {} images", files.len());
}

/// `mamstm detect` reads a kept image like a Nanonis or CreaTec scan: the first frame is centred
/// on the planned moiety, and the detector finds it there, within a pixel's size or so.
#[test]
fn detect_reads_a_kept_image() {
    let t = tempfile::tempdir().unwrap();
    let run = headless(t.path(), "", 1);
    let first = run.join("images").join("m000000-0-frame.gsf");
    let scan = mamstm::formats::read(&first).unwrap();
    assert_eq!(scan.format, mamstm::formats::Format::Gsf);
    let saved = gsf::decode_saved(&std::fs::read(&first).unwrap()).unwrap();
    let z = scan.channel(None, mamstm::formats::Direction::Forward).expect("the Z channel");
    assert_eq!(z.image, saved);
    let input = t.path().join("input.json");
    let out = mamstm(
        t.path(),
        &["detect", first.to_str().unwrap(), "--json", "--input", input.to_str().unwrap()],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let found: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (px, py) = planned(&run);
    let near = found["detections"].as_array().expect("detections").iter().any(|a| {
        let (x, y) = (a["lab_x_nm"].as_f64().unwrap(), a["lab_y_nm"].as_f64().unwrap());
        (x - px).hypot(y - py) < 0.5
    });
    assert!(near, "no adsorbate near the planned ({px}, {py}) in {found}");
}
