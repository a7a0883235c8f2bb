//! The report as a person sees it: headless Chromium opens report.html from disk (no network) at
//! a laptop's width, and the screenshot shows the page with its figures drawn, two a row.

use crate::report_html::{headless, report};
use std::path::Path;
use std::process::Command;

/// Debian's Chromium, where .ci/run installs it.
const CHROMIUM: &str = "/usr/bin/chromium";
/// A laptop's screen, px.
const LAPTOP: (u32, u32) = (1366, 1800);

/// Whether the run is CI's (`CI=true`), where nothing may be skipped.
fn under_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// A screenshot of `page` at the laptop's size, as RGB rows.
fn screenshot(page: &Path, dir: &Path) -> (u32, u32, Vec<u8>) {
    let shot = dir.join("shot.png");
    let profile = tempfile::tempdir().unwrap();
    // The flags a closed network needs (docs: no background connections, no first run).
    let o = Command::new(CHROMIUM)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("--window-size={},{}", LAPTOP.0, LAPTOP.1))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}", page.display()))
        .output()
        .unwrap();
    assert!(shot.is_file(), "no screenshot: {}", String::from_utf8_lossy(&o.stderr));
    let mut reader = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()))
        .read_info()
        .unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let rgb = buf.chunks(channels).flat_map(|p| [p[0], p[1], p[2]]).collect();
    (info.width, info.height, rgb)
}

#[test]
fn the_report_renders_in_a_browser_at_a_laptops_width() {
    if !Path::new(CHROMIUM).exists() {
        assert!(!under_ci(), "chromium is not installed, and CI=true: .ci/run must install it");
        eprintln!("SKIPPED: {CHROMIUM} is not installed");
        return;
    }
    let t = tempfile::tempdir().unwrap();
    let run = headless(t.path(), 40);
    assert!(report(t.path(), &run, &[]).status.success());
    let page = std::fs::canonicalize(run.join("report/report.html")).unwrap();
    let (w, h, rgb) = screenshot(&page, t.path());
    assert_eq!((w, h), LAPTOP);
    let px = |x: u32, y: u32| {
        let i = 3 * (y * w + x) as usize;
        (rgb[i], rgb[i + 1], rgb[i + 2])
    };
    // The map's STM image is a grey area of the left column (a row of it holds a long unbroken
    // run of grey, which no text, axis or grid line makes); the right column holds the distance
    // trace in its blue: the figures sit two a row, none cut off or missing.
    let mut longest_grey = 0;
    let mut blue_right = 0u32;
    for y in 0..h {
        let mut run = 0;
        for x in 0..w {
            let (r, g, b) = px(x, y);
            if x < w / 2 {
                run = if r == g && g == b && (40..220).contains(&r) { run + 1 } else { 0 };
                longest_grey = longest_grey.max(run);
            } else if r.abs_diff(31) < 40 && g.abs_diff(95) < 40 && b.abs_diff(168) < 40 {
                blue_right += 1;
            }
        }
    }
    assert!(
        longest_grey >= 300,
        "the map's image is drawn on the left: longest grey run {longest_grey} px"
    );
    assert!(blue_right > 100, "the distance trace is drawn on the right: {blue_right} blue pixels");
}
