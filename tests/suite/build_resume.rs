//! `mamstm build --resume RUN_DIR` end to end on the simulator: a build stopped at its
//! manipulation limit, or by SIGTERM mid-move, continues in the same run directory — the same
//! structure, the plans numbered on, the journal consecutive, the agent's table carried over —
//! and finishes with every site filled. Flags that would change the build are refused.
use crate::spawn_common::{Retry, wait_until};

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;
#[cfg(unix)]
use std::time::Instant;

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn mamstm(dir: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mamstm"));
    c.current_dir(dir).stdin(Stdio::null());
    c
}

/// `mamstm build …` headless in `dir`: (exit code, stdout, stderr).
fn build(dir: &Path, args: &[&str]) -> (Option<i32>, String, String) {
    let out = mamstm(dir)
        .arg("build")
        .args(args)
        .args(["--headless", "--fast", "--json", "--input"])
        .arg(repo("input.json"))
        .output_retry()
        .expect("run mamstm");
    let s = |b: Vec<u8>| String::from_utf8(b).unwrap();
    (out.status.code(), s(out.stdout), s(out.stderr))
}

/// The run directory a new build announced on stderr.
fn run_dir(stderr: &str) -> String {
    stderr
        .lines()
        .find_map(|l| l.strip_prefix("run directory: "))
        .unwrap_or_else(|| panic!("no run directory in {stderr}"))
        .to_string()
}

fn last_json(stdout: &str) -> Value {
    let last = stdout.lines().last().expect("a last line");
    serde_json::from_str::<Value>(last).unwrap_or_else(|e| panic!("{e}: {last}"))["build"].clone()
}

/// The resumed build is complete, its journal consecutive, its plans numbered on.
fn assert_resumed_and_complete(dir: &Path, run: &str, stdout: &str, plans_before: u64) -> String {
    let b = last_json(stdout);
    assert_eq!(b["complete"], true, "{b}");
    for s in b["sites"].as_array().unwrap() {
        assert!(s["error_nm"].as_f64().unwrap() < 0.3, "{s}");
    }
    let run = dir.join(run);
    let journal = std::fs::read_to_string(run.join("journal.jsonl")).unwrap();
    let ns: Vec<u64> = journal
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["n"].as_u64().unwrap())
        .collect();
    assert!(
        ns.iter().enumerate().all(|(i, n)| *n == i as u64 + 1),
        "records numbered on across the resume"
    );
    assert_eq!(b["manipulations"].as_u64().unwrap(), ns.len() as u64, "both segments counted");
    let lines: Vec<Value> = std::fs::read_to_string(run.join("build.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let at = lines.iter().position(|v| v.get("resume").is_some()).expect("a resume line");
    assert_eq!(lines[at]["resume"]["after_plan"].as_u64(), Some(plans_before));
    assert_eq!(lines[at + 1]["plan"]["n"].as_u64(), Some(plans_before + 1), "plans numbered on");
    assert_eq!(lines.iter().filter(|v| v.get("structure").is_some()).count(), 1);
    let html = crate::report_html::check_report(&run);
    assert!(html.contains(&format!("{} manipulations in", ns.len())), "both segments' manipulations");
    html
}

/// The segment count on a report page.
fn segments(html: &str) -> u32 {
    let row = "<td>segments (start and resumes)</td><td>";
    html.split(row)
        .nth(1)
        .and_then(|r| r.split('<').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// Plans in a run's build.jsonl.
fn plans(run: &Path) -> u64 {
    let text = std::fs::read_to_string(run.join("build.jsonl")).unwrap();
    text.lines().filter(|l| l.starts_with("{\"plan\"")).count() as u64
}

#[test]
fn a_build_stopped_at_its_limit_resumes_and_finishes() {
    let t = tempfile::tempdir().unwrap();
    let ring = repo("docs/structures/ring.toml");
    let (code, out, err) = build(t.path(), &[ring.to_str().unwrap(), "--runs-dir", "runs", "--max-steps", "60"]);
    assert_eq!(code, Some(3), "{err}\n{out}");
    let first = last_json(&out);
    assert_eq!(first["stopped"], "the manipulation limit was reached", "{first}");
    assert!(first["filled"].as_u64().unwrap() < 8);
    let run = run_dir(&err);
    let before = plans(&t.path().join(&run));
    // The report says where the moving block is at the limit (its last tracked position), not
    // where the last overview saw it.
    let journal = std::fs::read_to_string(t.path().join(&run).join("journal.jsonl")).unwrap();
    let last: Value = serde_json::from_str(journal.lines().last().unwrap()).unwrap();
    let at = (last["after"]["x_nm"].as_f64().unwrap(), last["after"]["y_nm"].as_f64().unwrap());
    let blocks = first["blocks_nm"].as_array().unwrap();
    assert!(
        blocks
            .iter()
            .any(|b| (b[0].as_f64().unwrap() - at.0).hypot(b[1].as_f64().unwrap() - at.1) < 1e-6),
        "the moving block at {at:?} in {blocks:?}"
    );
    let goals = |run: &str| -> u64 {
        let st: Value = serde_json::from_str(&std::fs::read_to_string(t.path().join(run).join("status.json")).unwrap()).unwrap();
        st["goals_reached"].as_u64().unwrap()
    };
    let goals_before = goals(&run);
    // A line torn by a kill mid-write is dropped, and the resume says so (it was silent).
    let bj = t.path().join(&run).join("build.jsonl");
    let mut f = std::fs::OpenOptions::new().append(true).open(&bj).unwrap();
    let torn = b"{\"plan\":{\"n\":99,";
    std::io::Write::write_all(&mut f, torn).unwrap();
    drop(f);
    let (code, out, err) = build(t.path(), &["--resume", &run]);
    assert_eq!(code, Some(0), "{err}\n{out}");
    assert!(err.contains("resuming build") && err.contains("60 manipulations"), "{err}");
    assert!(
        err.contains(&format!("build.jsonl: dropped a torn last line ({} bytes", torn.len())),
        "{err}"
    );
    // Goals (sites and waypoints) reached count on across the resume, not from the last move.
    let reached = first["moves"].as_array().unwrap().iter().filter(|m| m["reached"] == true).count() as u64;
    assert!(goals_before >= reached, "{goals_before} goals before, {reached} moves reached");
    assert!(
        goals(&run) >= goals_before + 8 - first["filled"].as_u64().unwrap(),
        "{} after",
        goals(&run)
    );
    let html = assert_resumed_and_complete(t.path(), &run, &out, before);
    assert_eq!(segments(&html), 2, "the resumed build's report counts both segments");
    let b = last_json(&out);
    let moves = b["moves"].as_array().unwrap();
    let cut: Vec<&Value> = moves.iter().filter(|m| m["why"] == "interrupted: the manipulation limit").collect();
    assert_eq!(cut.len(), 1, "the move under way at the limit, once: {b}");
    assert_eq!(first["moves"].as_array().unwrap().last(), Some(cut[0]), "the first report ends with it");
    // The time counts both segments: at least the first one's.
    let (t1, t2) = (first["time_s"].as_f64().unwrap(), b["time_s"].as_f64().unwrap());
    assert!(t1 > 0.0 && t2 >= t1, "time_s {t1} s, then {t2} s after the resume");
}

#[cfg(unix)]
#[test]
fn a_build_killed_by_sigterm_mid_move_resumes_and_finishes() {
    let t = tempfile::tempdir().unwrap();
    let ring = repo("docs/structures/ring.toml");
    let mut child = mamstm(t.path())
        .arg("build")
        .arg(&ring)
        .args(["--headless", "--runs-dir", "runs", "--input"])
        .arg(repo("input.json"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn_retry()
        .unwrap();
    let runs = t.path().join("runs");
    let until = Instant::now() + Duration::from_secs(60);
    // No --fast: ui.min_interval_ms apart, so the kill lands mid-build.
    let run = loop {
        let dir = std::fs::read_dir(&runs)
            .ok()
            .and_then(|mut d| d.next())
            .and_then(|e| e.ok())
            .map(|e| e.path());
        let n = dir.as_ref().map_or(0, |d| {
            std::fs::read_to_string(d.join("journal.jsonl")).unwrap_or_default().lines().count()
        });
        // A goal reached first (so the count across the resume is tested), then mid-move.
        let reached = dir.as_ref().is_some_and(|d| {
            std::fs::read_to_string(d.join("events.jsonl"))
                .unwrap_or_default()
                .contains("\"kind\":\"goal_reached\"")
        });
        if n >= 25 && reached {
            break dir.unwrap();
        }
        assert!(
            Instant::now() < until,
            "the build made {n} manipulations in 60 s (a goal reached: {reached})"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    // SAFETY: a signal to the child this test started.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "SIGTERM aborts in the safe state");
    let before = plans(&run);
    let name = format!("runs/{}", run.file_name().unwrap().to_string_lossy());
    // status.json lost too: the goals reached are counted from events.jsonl.
    let events = std::fs::read_to_string(run.join("events.jsonl")).unwrap();
    let reached = events.lines().filter(|l| l.contains("\"kind\":\"goal_reached\"")).count() as u64;
    assert!(reached > 0, "goals reached before the kill: {events}");
    std::fs::remove_file(run.join("status.json")).unwrap();
    let (code, out, err) = build(t.path(), &["--resume", &name]);
    assert_eq!(code, Some(0), "{err}\n{out}");
    let _ = assert_resumed_and_complete(t.path(), &name, &out, before);
    let st: Value = serde_json::from_str(&std::fs::read_to_string(run.join("status.json")).unwrap()).unwrap();
    assert!(st["goals_reached"].as_u64().unwrap() > reached, "{st} after {reached} before");
}

#[test]
fn resume_refuses_what_would_change_the_build() {
    let t = tempfile::tempdir().unwrap();
    let ring = repo("docs/structures/ring.toml");
    let (_, _, err) = build(t.path(), &[ring.to_str().unwrap(), "--runs-dir", "runs", "--max-steps", "5"]);
    let run = run_dir(&err);
    let (code, _, err) = build(t.path(), &["--resume", &run, "--seed", "3"]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("--seed cannot be combined with --resume") && err.lines().count() == 1,
        "{err}"
    );
    let (code, _, err) = build(t.path(), &[ring.to_str().unwrap(), "--resume", &run]);
    assert_eq!(code, Some(2), "STRUCTURE and --resume conflict: {err}");
    let out = mamstm(t.path())
        .args(["run", "--headless", "--fast", "--resume", &run])
        .output_retry()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(err.contains("is a build: continue it with `mamstm build --resume"), "{err}");
    // The run's copy of the structure edited after the start: refused, naming what changed.
    let copy = t.path().join(&run).join("structure.toml");
    let text = std::fs::read_to_string(&copy).unwrap();
    std::fs::write(&copy, text.replace("clearance_nm = 3.0", "clearance_nm = 2.0")).unwrap();
    let (code, _, err) = build(t.path(), &["--resume", &run]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("structure.toml: clearance_nm = 2.0 differs") && err.lines().count() == 1,
        "{err}"
    );
    std::fs::write(&copy, text).unwrap();
    // A plain run's directory is not a build.
    let out = mamstm(t.path())
        .args(["run", "--headless", "--fast", "--max-steps", "3", "--runs-dir", "plain", "--input"])
        .arg(repo("input.json"))
        .output_retry()
        .unwrap();
    let plain = run_dir(&String::from_utf8_lossy(&out.stderr));
    let (code, _, err) = build(t.path(), &["--resume", &plain]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("build.jsonl: missing or empty: not a build's run directory") && err.lines().count() == 1,
        "{err}"
    );
}

#[test]
fn a_build_cut_off_before_its_first_plan_resumes_on_the_surface_it_scattered() {
    // A build killed between its start and its first plan: build.jsonl holds the structure and
    // the simulator's scatter only (made here from a --max-steps 0 run cut back to those lines).
    // line.toml has a reference adsorbate: the resume once took it for a block and dragged it.
    for name in ["ring", "line"] {
        let t = tempfile::tempdir().unwrap();
        let file = repo(&format!("docs/structures/{name}.toml"));
        let structure = mamstm::assembly::structure::Structure::load(&file).unwrap();
        let (_, _, err) = build(t.path(), &[file.to_str().unwrap(), "--runs-dir", "runs", "--max-steps", "0"]);
        let run = run_dir(&err);
        let journal = t.path().join(&run).join("build.jsonl");
        let text = std::fs::read_to_string(&journal).unwrap();
        let head: Vec<&str> = text.lines().take(2).collect();
        assert!(head[0].starts_with("{\"structure\"") && head[1].starts_with("{\"scatter\""), "{text}");
        let blocks = serde_json::from_str::<Value>(head[1]).unwrap()["scatter"]["blocks_nm"]
            .as_array()
            .unwrap()
            .len();
        let sites = structure.sites_nm.len();
        assert_eq!(blocks, sites + 1, "{name}: one more block than sites");
        std::fs::write(&journal, format!("{}\n", head.join("\n"))).unwrap();
        let (code, out, err) = build(t.path(), &["--resume", &run]);
        assert_eq!(code, Some(0), "{name}: {err}\n{out}");
        let b = last_json(&out);
        assert_eq!(b["filled"].as_u64(), Some(sites as u64), "{name}: {b}");
        assert_eq!(
            b["blocks_nm"].as_array().unwrap().len(),
            sites + 1,
            "{name}: the scattered blocks, none lost: {b}"
        );
        let text = std::fs::read_to_string(&journal).unwrap();
        for plan in text
            .lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .filter_map(|v| v.get("plan").cloned())
        {
            assert_eq!(plan["reference_nm"].is_null(), structure.reference_nm.is_none(), "{name}: {plan}");
            if let Some(r) = structure.reference_nm {
                let moved = plan["moves"].as_array().into_iter().flatten().any(|m| {
                    let f = (m["from_nm"][0].as_f64().unwrap(), m["from_nm"][1].as_f64().unwrap());
                    (f.0 - r.0).hypot(f.1 - r.1) < 0.5
                });
                assert!(!moved, "{name}: the reference adsorbate is moved: {plan}");
            }
        }
    }
}

/// Lines of a run's journal.jsonl.
fn journalled(run: &Path) -> u64 {
    std::fs::read_to_string(run.join("journal.jsonl")).map_or(0, |t| t.lines().count() as u64)
}

/// A build cut again and again — at its manipulation limit, by kill -9 mid-move (and by SIGTERM
/// on Unix) — reports every move once: one entry per interruption, the entries' manipulations
/// adding up to the journal's records; build.jsonl ends every move it starts. (After 16 kills
/// the report once showed 14 moves, the interrupted ones merged into one, and a move cut by the
/// limit was missing while its manipulations were counted.)
#[test]
fn a_build_interrupted_again_and_again_reports_every_move_once() {
    let t = tempfile::tempdir().unwrap();
    let input = crate::journal_common::small_input(t.path());
    let input = input.to_str().unwrap();
    let ring = repo("docs/structures/ring.toml");
    let headless = ["--headless", "--fast", "--json", "--input", input];
    let out = mamstm(t.path())
        .arg("build")
        .arg(&ring)
        .args(["--runs-dir", "runs", "--max-steps", "15"])
        .args(headless)
        .output_retry()
        .unwrap();
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    let name = run_dir(&String::from_utf8_lossy(&out.stderr));
    let run = t.path().join(&name);
    let mut kills = 0;
    for k in 0..4u64 {
        let before = journalled(&run);
        let mut child = mamstm(t.path())
            .args(["build", "--resume", &name])
            .args(headless)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn_retry()
            .unwrap();
        // Polled every 2 ms so the kill lands soon after the manipulations, mid-move.
        let want = before + 4 + 3 * k;
        let what = format!("resume {k}, until {want} manipulations are journalled");
        wait_until(&mut child, Duration::from_secs(120), &what, Duration::from_millis(2), || {
            journalled(&run) >= want
        });
        // The last segment on Unix ends by SIGTERM (a move ended as aborted), the others by kill -9.
        #[cfg(unix)]
        if k == 3 {
            // SAFETY: a signal to the child this test started.
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
            assert_eq!(child.wait().unwrap().code(), Some(130));
            continue;
        }
        child.kill().unwrap();
        child.wait().unwrap();
        kills += 1;
    }
    let out = mamstm(t.path()).args(["build", "--resume", &name]).args(headless).output_retry().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(matches!(out.status.code(), Some(0 | 3)), "{stderr}\n{stdout}");
    let b = last_json(&stdout);
    let moves = b["moves"].as_array().unwrap();
    let sum: u64 = moves.iter().map(|m| m["manipulations"].as_u64().unwrap()).sum();
    assert_eq!(b["manipulations"].as_u64(), Some(journalled(&run)), "{b}");
    assert_eq!(sum, journalled(&run), "the moves' manipulations add up to the journal's: {b}");
    let why = |w: &str| moves.iter().filter(|m| m["why"] == w).count();
    assert_eq!(why("interrupted: the manipulation limit"), 1, "{b}");
    assert!(
        why("interrupted (resumed)") >= 1 && why("interrupted (resumed)") <= kills,
        "{kills} kills: {b}"
    );
    if cfg!(unix) {
        assert_eq!(why("interrupted: aborted"), 1, "the SIGTERM: {b}");
    }
    // build.jsonl: every move started is ended once (a resume may find one cut off before its
    // first manipulation, which has nothing to report).
    let text = std::fs::read_to_string(run.join("build.jsonl")).unwrap();
    let (mut open, mut ends) = (false, 0);
    for l in text.lines().map(|l| serde_json::from_str::<Value>(l).unwrap()) {
        if l.get("move_start").is_some() {
            assert!(!open, "a move started while another was under way: {text}");
            open = true;
        } else if l.get("move_end").is_some() {
            assert!(open, "a move ended that never started: {text}");
            (open, ends) = (false, ends + 1);
        } else if l.get("resume").is_some() {
            open = false;
        }
    }
    assert_eq!(ends, moves.len(), "one end line per move of the report");
}

#[test]
fn a_plan_with_more_blocks_than_the_scatter_placed_is_refused() {
    // A tampered build.jsonl brought back 1000 simulated blocks where `--scatter` fits 48.
    let t = tempfile::tempdir().unwrap();
    let ring = repo("docs/structures/ring.toml");
    let (code, out, err) = build(t.path(), &[ring.to_str().unwrap(), "--runs-dir", "runs", "--max-steps", "3"]);
    assert_eq!(code, Some(3), "{err}\n{out}");
    let run = run_dir(&err);
    let bj = t.path().join(&run).join("build.jsonl");
    let text = std::fs::read_to_string(&bj).unwrap();
    let crowded: Vec<String> = text
        .lines()
        .map(|l| {
            let mut v: Value = serde_json::from_str(l).unwrap();
            if let Some(p) = v.get_mut("plan") {
                let blocks: Vec<Value> = (0..999).map(|k| serde_json::json!([-15.0 + 0.03 * k as f64, 14.0])).collect();
                p["blocks_nm"] = Value::Array(blocks);
                p["block_species"] = Value::Array(vec![0.into(); 999]);
            }
            v.to_string()
        })
        .collect();
    std::fs::write(&bj, crowded.join("\n") + "\n").unwrap();
    let (code, out, err) = build(t.path(), &["--resume", &run]);
    assert_eq!(code, Some(1), "{err}\n{out}");
    assert!(err.contains("build.jsonl") && err.contains("simulated blocks: allowed: at most"), "{err}");
}
