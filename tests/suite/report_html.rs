//! `mamstm report RUN_DIR`: the HTML page and the figures (SVG and PNG) of a run, a build and a
//! resumed build; the page references only files that exist or inline data; hostile run
//! directories (a link planted at `report`, torn journal lines, no run at all) are refused or
//! said, never written through.

use crate::journal_common::{config, mamstm, only_run, small_input};
use std::path::{Path, PathBuf};

/// The figures every report has.
pub const FIGURES: [&str; 5] = ["map", "per-goal", "reward", "distance", "instrument-time"];

/// Every `attr="…"` value in `html`.
fn attribute_values<'a>(html: &'a str, attr: &str) -> Vec<&'a str> {
    let key = format!(" {attr}=\"");
    html.match_indices(&key)
        .map(|(i, _)| {
            let rest = &html[i + key.len()..];
            &rest[..rest.find('"').unwrap()]
        })
        .collect()
}

/// Checks the report in `run/report`: the page, each figure as SVG that parses and PNG that
/// decodes, and every link or source of the page inline or a file beside it. The page's text.
pub fn check_report(run: &Path) -> String {
    let out = run.join("report");
    let html = std::fs::read_to_string(out.join("report.html")).unwrap_or_else(|e| panic!("{}: {e}", out.display()));
    assert!(html.starts_with("<!DOCTYPE html>") && html.trim_end().ends_with("</html>"), "{html}");
    for f in FIGURES {
        let svg = std::fs::read_to_string(out.join(format!("{f}.svg"))).unwrap();
        roxmltree::Document::parse(&svg).unwrap_or_else(|e| panic!("{f}.svg: {e}"));
        let png = std::fs::read(out.join(format!("{f}.png"))).unwrap();
        let reader = png::Decoder::new(std::io::Cursor::new(png))
            .read_info()
            .unwrap_or_else(|e| panic!("{f}.png: {e}"));
        assert!(reader.info().width >= 600, "{f}.png is drawn at twice the SVG's size");
        assert!(html.contains(&format!("<figure id=\"{f}\">")), "{f} is on the page");
    }
    for v in attribute_values(&html, "href").into_iter().chain(attribute_values(&html, "src")) {
        let inline = v.starts_with("data:image/png;base64,") || v.starts_with('#');
        assert!(
            inline || (!v.contains('/') && !v.contains('\\') && out.join(v).is_file()),
            "the page references {v:?}"
        );
    }
    assert!(
        !html.contains("http://") || html.matches("http://").all(|_| html.contains("xmlns=\"http://www.w3.org/2000/svg\"")),
        "no address but the SVG namespace"
    );
    html
}

/// A headless `--fast` run of `steps` manipulations in `dir`; its directory.
pub fn headless(dir: &Path, steps: u32) -> PathBuf {
    let input = small_input(dir);
    let cfg = config(dir, "");
    let out = mamstm(
        dir,
        &[
            "run",
            "--headless",
            "--fast",
            "--max-steps",
            &steps.to_string(),
            "--input",
            input.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
        ],
    );
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    only_run(&dir.join("runs"))
}

/// `mamstm report` on `run` with extra arguments.
pub fn report(dir: &Path, run: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["report", run.to_str().unwrap()];
    args.extend_from_slice(extra);
    mamstm(dir, &args)
}

#[test]
fn a_run_report_draws_its_paths_goals_end_and_images() {
    let t = tempfile::tempdir().unwrap();
    let run = headless(t.path(), 30);
    let o = report(t.path(), &run, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("report.html"));
    let html = check_report(&run);
    assert!(html.contains("30 manipulations") && html.contains("step limit"), "the outcome in words");
    let svg = std::fs::read_to_string(run.join("report/map.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let count = |class: &str| doc.descendants().filter(|n| n.attribute("class") == Some(class)).count();
    let plan: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("plan.json")).unwrap()).unwrap();
    assert_eq!(count("goal"), plan["moieties"][0]["goals"].as_array().unwrap().len(), "every goal drawn");
    assert!(count("path") >= 1 && count("final") == 1, "{svg}");
    let image = doc
        .descendants()
        .find(|n| n.has_tag_name("image"))
        .expect("the kept frames behind the map");
    assert!(image.attribute("href").unwrap().starts_with("data:image/png;base64,"));
    assert!(html.contains("mosaic of the last"), "says what the image is");
}

/// Issue 27: the instrument time the journal records, in all and on imaging, is what the report
/// states and draws; a journal from before the accounting gets no such figure.
#[test]
fn the_instrument_time_is_the_journal_s_and_absent_from_old_journals() {
    let t = tempfile::tempdir().unwrap();
    let run = headless(t.path(), 12);
    let journal = std::fs::read_to_string(run.join("journal.jsonl")).unwrap();
    let recs: Vec<serde_json::Value> = journal.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let sum = |k: &str| recs.iter().map(|r| r[k].as_f64().unwrap()).sum::<f64>();
    let (total, imaging) = (sum("instrument_s"), sum("imaging_s"));
    assert!(total > imaging && imaging > 0.0, "{total} s, {imaging} s imaging");
    assert!(report(t.path(), &run, &[]).status.success());
    let html = check_report(&run);
    let d = mamstm::instrument::ledger::duration;
    let row = format!("{}, of it imaging {} ({:.0} %)", d(total), d(imaging), 100.0 * imaging / total);
    assert!(html.contains(&row), "{row} in the key figures");
    let svg = std::fs::read_to_string(run.join("report/instrument-time.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    assert!(
        ["imaging", "other"]
            .iter()
            .all(|c| doc.descendants().any(|n| n.attribute("class") == Some(*c))),
        "{svg}"
    );
    // The same journal without the fields (records written before they were kept).
    let old: Vec<String> = recs
        .iter()
        .map(|r| {
            let mut r = r.clone();
            for k in ["instrument_s", "imaging_s", "scans"] {
                r.as_object_mut().unwrap().remove(k);
            }
            r.to_string()
        })
        .collect();
    std::fs::write(run.join("journal.jsonl"), old.join("\n") + "\n").unwrap();
    let out = t.path().join("old");
    assert!(report(t.path(), &run, &["--out", out.to_str().unwrap()]).status.success());
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(!html.contains("instrument time") && !out.join("instrument-time.svg").exists(), "{html}");
    assert!(html.contains("12 manipulations"), "the old journal still reports");
    // Damaged records (an impossible, a negative time) count as 0, not as ∞ or a negative sum.
    let mut bad = recs.clone();
    bad[2]["instrument_s"] = serde_json::json!(1e308);
    bad[3]["instrument_s"] = serde_json::json!(-1e308);
    bad[3]["imaging_s"] = serde_json::json!(-5.0);
    let lines: Vec<String> = bad.iter().map(|r| r.to_string()).collect();
    std::fs::write(run.join("journal.jsonl"), lines.join("\n") + "\n").unwrap();
    let out = t.path().join("bad");
    assert!(report(t.path(), &run, &["--out", out.to_str().unwrap()]).status.success());
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let sane = |k: &str| {
        recs.iter()
            .enumerate()
            .filter(|(i, _)| ![2, 3].contains(i))
            .map(|(_, r)| r[k].as_f64().unwrap())
            .sum::<f64>()
    };
    let (total, imaging) = (
        sane("instrument_s") + recs[2]["imaging_s"].as_f64().unwrap(),
        sane("imaging_s") + recs[2]["imaging_s"].as_f64().unwrap(),
    );
    let row = format!("{}, of it imaging {} ({:.0} %)", d(total), d(imaging), 100.0 * imaging / total);
    assert!(html.contains(&row), "{row} in the key figures");
}

#[test]
fn hostile_run_directories_are_refused_or_said() {
    let t = tempfile::tempdir().unwrap();
    let run = headless(t.path(), 5);
    // A link planted at the fixed name `report`: nothing is written through it.
    let elsewhere = t.path().join("elsewhere");
    std::fs::create_dir(&elsewhere).unwrap();
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(&elsewhere, run.join("report")).unwrap();
        let o = report(t.path(), &run, &[]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains("a link"), "{err}");
        assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), 0, "nothing written through the link");
        std::fs::remove_file(run.join("report")).unwrap();
    }
    // Torn and foreign lines in the journal: counted and left out, the rest drawn.
    let mut journal = std::fs::read_to_string(run.join("journal.jsonl")).unwrap();
    // A record naming the largest moiety number there is: drawn, not a crash or an allocation.
    let last = journal
        .lines()
        .last()
        .unwrap()
        .replace("\"moiety\":0", &format!("\"moiety\":{}", u64::MAX));
    assert!(last.contains(&u64::MAX.to_string()), "{last}");
    journal.push_str(&format!("{last}\n"));
    journal.push_str("{\"n\": 6, \"goal\nnot json at all\n");
    std::fs::write(run.join("journal.jsonl"), journal).unwrap();
    let out = t.path().join("out");
    let o = report(t.path(), &run, &["--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        html.contains("lines that did not parse") && html.contains("<td>2 (left out)</td>"),
        "{html}"
    );
    assert!(
        html.contains("<td>manipulations journalled</td><td>6</td>"),
        "the five records and the one of moiety u64::MAX: {html}"
    );
    // Not a run directory at all: one error naming it.
    let o = report(t.path(), &elsewhere, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("not a run directory") && err.lines().count() == 1,
        "{err}"
    );
    // Settings from the run directory are text on the page, never markup.
    std::fs::write(run.join("config.toml"), "# </pre><script>alert(1)</script>\n").unwrap();
    assert!(report(t.path(), &run, &["--out", out.to_str().unwrap()]).status.success());
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(!html.contains("<script>") && html.contains("&lt;script&gt;"));
}
