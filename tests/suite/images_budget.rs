//! The images a run keeps and their disk budget (src/session/journal/images.rs), in-process: the
//! oldest frames go first, overviews stay, it is said once, a resumed segment counts and never
//! overwrites the files of the one before, and nothing but the journal's own files is touched.

use mamstm::config::settings::JournalSettings;
use mamstm::formats::gsf;
use mamstm::image::{ScanFrame, ScanImage, ScanPurpose};
use mamstm::session::journal::images::{Images, file_name, parse_name};
use mamstm::session::journal::layout::RunDir;
use std::path::{Path, PathBuf};

/// A 256 × 256 image: 256 KiB of values, so that three fit in 1 MiB, not four.
fn image() -> ScanImage {
    ScanImage {
        frame: ScanFrame::square((1.0, 2.0), 6.0, 256),
        channel: "Topography".into(),
        unit: "nm".into(),
        data: vec![0.25; 256 * 256],
    }
}

fn settings(save: bool, mib: u64) -> JournalSettings {
    JournalSettings {
        save_images: save,
        images_max_mib: mib,
        ..JournalSettings::default()
    }
}

/// The names in `images/`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir.join("images"))
        .map(|r| r.map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

fn run_dir() -> (tempfile::TempDir, RunDir, PathBuf) {
    let t = tempfile::tempdir().unwrap();
    let path = t.path().join("run");
    std::fs::create_dir(&path).unwrap();
    (t, RunDir { path: path.clone() }, path)
}

#[test]
fn names_parse_back() {
    assert_eq!(file_name(12, 0, ScanPurpose::Frame), "m000012-0-frame.gsf");
    assert_eq!(file_name(1234567, 3, ScanPurpose::Overview), "m1234567-3-overview.gsf");
    assert_eq!(parse_name("m000012-0-frame.gsf"), Some((12, 0, ScanPurpose::Frame)));
    for p in ScanPurpose::ALL {
        assert_eq!(parse_name(&file_name(7, 2, p)), Some((7, 2, p)));
    }
    for bad in [
        "m000012-0.f32",
        "m000012-0-frame.gsf.tmp",
        "m-0-frame.gsf",
        "m1-x-frame.gsf",
        "m1-0-nope.gsf",
        "x000012-0-frame.gsf",
        "m+1-0-frame.gsf",
    ] {
        assert_eq!(parse_name(bad), None, "{bad}");
    }
}

#[test]
fn the_oldest_frames_go_first_and_overviews_stay() {
    let (_t, run, dir) = run_dir();
    let mut im = Images::open(&run, &settings(true, 1));
    let img = image();
    let mut notes = Vec::new();
    // An overview, three frames, an overview, then frames: 4 never fit in 1 MiB.
    let plan = [
        (0, ScanPurpose::Overview),
        (0, ScanPurpose::Frame),
        (1, ScanPurpose::Frame),
        (2, ScanPurpose::Search),
        (3, ScanPurpose::Overview),
        (4, ScanPurpose::Frame),
        (5, ScanPurpose::Path),
    ];
    for (n, p) in plan {
        notes.extend(im.save(&img, n, p).unwrap());
        assert!(im.used() <= 1 << 20, "{} bytes kept", im.used());
    }
    assert_eq!(
        names(&dir),
        ["m000000-0-overview.gsf", "m000003-0-overview.gsf", "m000005-0-path.gsf"],
        "the overviews and the newest frame"
    );
    assert_eq!(notes.len(), 1, "said once: {notes:?}");
    assert!(
        notes[0].contains("images_max_mib = 1 MiB") && notes[0].contains("oldest frames"),
        "{}",
        notes[0]
    );
    // Overviews fill the budget: a scan that does not fit is not kept, and that is said once.
    notes.clear();
    for n in 6..9 {
        notes.extend(im.save(&img, n, ScanPurpose::Overview).unwrap());
    }
    assert_eq!(
        names(&dir),
        ["m000000-0-overview.gsf", "m000003-0-overview.gsf", "m000006-0-overview.gsf"],
        "the oldest overviews"
    );
    // (The frame went for the first of them without a word: deleting was said already.)
    assert_eq!(notes.len(), 1, "{notes:?}");
    assert!(notes[0].contains("m000007-0-overview.gsf is not kept"), "{}", notes[0]);
    // Every file kept reads back.
    for name in names(&dir) {
        let f = gsf::read(&dir.join("images").join(&name)).unwrap();
        assert_eq!((f.xres, f.yres), (256, 256));
        assert_eq!(
            f.extra("mamstm_purpose"),
            Some(if name.contains("overview") { "overview" } else { "path" })
        );
    }
}

#[test]
fn off_means_no_directory() {
    let (_t, run, dir) = run_dir();
    let mut im = Images::open(&run, &settings(false, 256));
    assert_eq!(im.save(&image(), 0, ScanPurpose::Frame).unwrap(), None);
    assert!(!dir.join("images").exists());
}

#[test]
fn a_resumed_segment_counts_the_files_before_and_overwrites_none() {
    let (_t, run, dir) = run_dir();
    let img = image();
    let mut first = Images::open(&run, &settings(true, 1));
    first.save(&img, 4, ScanPurpose::Frame).unwrap();
    first.save(&img, 4, ScanPurpose::Search).unwrap();
    let before = std::fs::read(dir.join("images/m000004-0-frame.gsf")).unwrap();
    drop(first);
    // A kill left a temporary behind.
    std::fs::write(dir.join("images/.m000004-2-frame.gsf.tmp-1-00ff"), b"partial").unwrap();
    let mut second = Images::open(&run, &settings(true, 1));
    assert!(second.used() > 2 * 256 * 256 * 4, "the first segment's files count: {}", second.used());
    assert!(!dir.join("images/.m000004-2-frame.gsf.tmp-1-00ff").exists(), "temporary removed");
    // The resumed session re-images at the same manipulation count: a new number, not a rewrite.
    second.save(&img, 4, ScanPurpose::Frame).unwrap();
    assert_eq!(std::fs::read(dir.join("images/m000004-0-frame.gsf")).unwrap(), before);
    assert!(dir.join("images/m000004-2-frame.gsf").exists(), "{:?}", names(&dir));
    // The budget holds across both: the oldest frame of the first segment went.
    second.save(&img, 5, ScanPurpose::Frame).unwrap();
    assert_eq!(names(&dir), ["m000004-1-search.gsf", "m000004-2-frame.gsf", "m000005-0-frame.gsf"]);
}

#[cfg(unix)]
#[test]
fn links_and_foreign_files_are_neither_counted_nor_deleted() {
    let (t, run, dir) = run_dir();
    let images = dir.join("images");
    std::fs::create_dir(&images).unwrap();
    // A link named like the journal's own file, to a file outside the run; a file of the user's.
    let outside = t.path().join("precious.gsf");
    std::fs::write(&outside, vec![7u8; 2 << 20]).unwrap();
    std::os::unix::fs::symlink(&outside, images.join("m000000-0-frame.gsf")).unwrap();
    std::fs::write(images.join("notes.txt"), b"mine").unwrap();
    std::fs::write(images.join("m000000-0.f32"), vec![0u8; 2 << 20]).unwrap();
    let mut im = Images::open(&run, &settings(true, 1));
    assert_eq!(im.used(), 0, "only the journal's own regular files count");
    let img = image();
    for n in 1..6 {
        im.save(&img, n, ScanPurpose::Frame).unwrap();
    }
    assert_eq!(std::fs::read(&outside).unwrap().len(), 2 << 20, "the link's target is intact");
    assert!(
        std::fs::symlink_metadata(images.join("m000000-0-frame.gsf"))
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert!(images.join("notes.txt").exists() && images.join("m000000-0.f32").exists());
    assert_eq!(names(&dir).iter().filter(|n| n.ends_with("-frame.gsf")).count(), 4, "{:?}", names(&dir));
    // `images` itself a link: refused, nothing written through it.
    let (t2, run2, dir2) = run_dir();
    let elsewhere = t2.path().join("elsewhere");
    std::fs::create_dir(&elsewhere).unwrap();
    std::os::unix::fs::symlink(&elsewhere, dir2.join("images")).unwrap();
    let mut im = Images::open(&run2, &settings(true, 256));
    assert!(im.save(&img, 0, ScanPurpose::Frame).unwrap_err().contains("not a directory of its own"));
    assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), 0);
}
