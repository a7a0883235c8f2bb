//! Disk (issue 30 §6): a run's size in `mamstm runs`, `runs --prune` by age and by total size —
//! never a run in use, never through a symbolic link — and `runs` outside a project directory.

use crate::journal_common::*;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Three short runs on the simulator under `dir/runs`, oldest first.
fn three_runs(dir: &Path) -> Vec<PathBuf> {
    small_input(dir);
    for _ in 0..3 {
        let o = mamstm(dir, &["run", "--headless", "--fast", "--max-steps", "3", "--runs-dir", "runs"]);
        assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let mut runs: Vec<PathBuf> = std::fs::read_dir(dir.join("runs")).unwrap().map(|e| e.unwrap().path()).collect();
    runs.sort();
    assert_eq!(runs.len(), 3);
    runs
}

/// Makes a run look idle for `days` (its status and its journal's modification time).
fn age(run: &Path, days: u64) {
    let then = SystemTime::now() - Duration::from_secs(days * 86400);
    let secs = then.duration_since(SystemTime::UNIX_EPOCH).unwrap().as_secs_f64();
    let p = run.join("status.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    v["last_activity_s"] = secs.into();
    std::fs::write(&p, serde_json::to_vec(&v).unwrap()).unwrap();
    std::fs::File::options()
        .write(true)
        .open(run.join("journal.jsonl"))
        .unwrap()
        .set_modified(then)
        .unwrap();
}

fn text(o: &std::process::Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn runs_lists_sizes_and_prune_removes_old_runs_but_not_a_locked_one_nor_through_links() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path();
    let runs = three_runs(dir);
    let listed = text(&mamstm(dir, &["runs", "--runs-dir", "runs"]));
    let size_of = |r: &Path| mamstm::runs::dir_size(r);
    for r in &runs {
        let id = r.file_name().unwrap().to_str().unwrap();
        let line = listed.lines().find(|l| l.starts_with(id)).unwrap_or_else(|| panic!("{listed}"));
        assert!(line.contains(&mamstm::runs::human_size(size_of(r))), "{line}");
    }
    assert!(listed.contains("3 runs"), "{listed}");

    // Outside the runs: a directory a link in a run points to, and a link in runs/ itself.
    let outside = dir.join("precious");
    std::fs::create_dir(&outside).unwrap();
    std::fs::write(outside.join("data.sxm"), b"keep me").unwrap();
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(&outside, runs[0].join("scans-link")).unwrap();
        std::os::unix::fs::symlink(&runs[1], dir.join("runs").join("link-to-a-run")).unwrap();
    }
    age(&runs[0], 40);
    age(&runs[1], 35);
    // runs[1] is held by this process, as a live session holds its run.
    let held = mamstm::session::journal::layout::RunDir::lock(&runs[1]).unwrap();

    let dry = mamstm(dir, &["runs", "--runs-dir", "runs", "--prune", "--older-than", "30d", "--dry-run"]);
    assert_eq!(dry.status.code(), Some(0), "{}", text(&dry));
    assert!(text(&dry).contains("2 of 3 runs selected"), "{}", text(&dry));
    assert!(runs.iter().all(|r| r.exists()), "a dry run removes nothing");

    let o = mamstm(dir, &["runs", "--runs-dir", "runs", "--prune", "--older-than", "30d"]);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(1), "one selected run was kept: {out}");
    assert!(!runs[0].exists(), "the old run is gone: {out}");
    assert!(
        runs[1].exists() && out.contains("in use by another mamstm process"),
        "the held run stays: {out}"
    );
    assert!(runs[2].exists(), "the recent run stays");
    assert_eq!(
        std::fs::read(outside.join("data.sxm")).unwrap(),
        b"keep me",
        "nothing removed through a link"
    );
    #[cfg(unix)]
    assert!(
        std::fs::symlink_metadata(dir.join("runs").join("link-to-a-run")).is_ok(),
        "a link is not a run"
    );
    mamstm::session::journal::lock::release(&held.path);

    // By size: keep what fits in the newest run's size; the held-then-released one goes too.
    let limit = size_of(&runs[2]).to_string();
    let o = mamstm(dir, &["runs", "--runs-dir", "runs", "--prune", "--max-total", &limit]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(!runs[1].exists() && runs[2].exists(), "{}", text(&o));
}

#[test]
fn runs_outside_a_project_says_where_it_looked_and_prune_needs_a_rule() {
    let t = tempfile::tempdir().unwrap();
    let o = mamstm(t.path(), &["runs"]);
    assert_eq!(o.status.code(), Some(1));
    let e = text(&o);
    assert!(
        e.contains("no such directory") && e.contains("--runs-dir") && e.contains(t.path().to_str().unwrap()),
        "{e}"
    );
    std::fs::create_dir(t.path().join("runs")).unwrap();
    let o = mamstm(t.path(), &["runs", "--runs-dir", "runs", "--prune"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o).contains("--older-than AGE") && text(&o).contains("--max-total SIZE"),
        "{}",
        text(&o)
    );
    let o = mamstm(t.path(), &["runs", "--runs-dir", "runs", "--prune", "--older-than", "30"]);
    assert_eq!(o.status.code(), Some(2), "bad usage");
    assert!(text(&o).contains("unit d, h, m or s"), "{}", text(&o));
}

#[test]
fn a_paper_size_checkpoint_is_a_small_file() {
    // The run directory of a short run at the paper's size: its table is compressed.
    let t = tempfile::tempdir().unwrap();
    let input = concat!(env!("CARGO_MANIFEST_DIR"), "/input.json");
    let o = mamstm(
        t.path(),
        &["run", "--headless", "--fast", "--max-steps", "5", "--input", input, "--runs-dir", "runs"],
    );
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    let run = only_run(&t.path().join("runs"));
    let tables: Vec<u64> = std::fs::read_dir(&run)
        .unwrap()
        .map(|e| e.unwrap())
        .filter(|e| e.file_name().to_string_lossy().starts_with("q-"))
        .map(|e| e.metadata().unwrap().len())
        .collect();
    assert_eq!(tables.len(), 1, "one checkpoint per mode");
    let raw = 9360u64 * 4235 * 4;
    assert!(tables[0] < raw / 100, "{} bytes on disk for a {raw}-byte table", tables[0]);
}

/// A folder that only holds a file named like a run's (a project with its own status.json, a
/// directory named journal.jsonl) is not a run: prune leaves it whatever its age; a name that is
/// not UTF-8 is not listed, so its lossy spelling cannot name another directory (hostile pass).
#[test]
fn prune_never_takes_a_folder_that_is_not_a_run() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path();
    let runs = three_runs(dir);
    age(&runs[0], 40);
    let status = std::fs::read(runs[0].join("status.json")).unwrap();
    let project = dir.join("runs/myproject");
    std::fs::create_dir_all(project.join("src")).unwrap();
    std::fs::write(project.join("status.json"), r#"{"build":"ok"}"#).unwrap();
    std::fs::write(project.join("src/main.c"), "int main(){}").unwrap();
    let jdir = dir.join("runs/jdir");
    std::fs::create_dir_all(jdir.join("journal.jsonl")).unwrap();
    std::fs::write(jdir.join("data.txt"), "x").unwrap();
    // A status.json that is a link to a real run's status is not this folder's own.
    let linked = dir.join("runs/linked");
    std::fs::create_dir(&linked).unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(runs[0].join("status.json"), linked.join("status.json")).unwrap();
    let o = mamstm(dir, &["runs", "--runs-dir", "runs", "--prune", "--older-than", "0s"]);
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(
        project.join("src/main.c").exists() && jdir.join("data.txt").exists() && linked.exists(),
        "{out}"
    );
    assert!(!out.contains("myproject") && !out.contains("jdir"), "{out}");
    for r in &runs {
        assert!(!r.exists(), "the real runs go: {out}");
    }
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        let odd = dir.join("runs").join(std::ffi::OsStr::from_bytes(b"old\xff"));
        std::fs::create_dir(&odd).unwrap();
        std::fs::write(odd.join("status.json"), &status).unwrap();
        let listed = text(&mamstm(dir, &["runs", "--runs-dir", "runs"]));
        assert!(!listed.lines().any(|l| l.starts_with("old")) && listed.contains("myproject"), "{listed}");
    }
    #[cfg(not(unix))]
    let _ = status; // names that are not UTF-8 are Unix's
}
