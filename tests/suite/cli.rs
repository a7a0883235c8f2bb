//! The command line through the real binary: --version, --help of every subcommand,
//! `check --explain` against docs/input.md, `run` without a terminal, headless runs (text and
//! JSON lines, step limit, goals file, seeds) and their error messages.
use crate::spawn_common::Retry;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A path under the crate root.
fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// A fixture file.
fn fixture(rel: &str) -> PathBuf {
    repo("tests/fixtures").join(rel)
}

/// What one run of the binary left behind.
struct Out {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

/// Runs the binary in `dir` (runs/ and logs go there) with stdin empty and stdout/stderr piped.
fn mamstm_in(dir: &Path, args: &[&str]) -> Out {
    let out = Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir)
        .stdin(std::process::Stdio::null())
        .args(args)
        .output_retry()
        .expect("run mamstm");
    Out {
        code: out.status.code(),
        stdout: String::from_utf8(out.stdout).expect("stdout is UTF-8"),
        stderr: String::from_utf8(out.stderr).expect("stderr is UTF-8"),
    }
}

/// Runs the binary in a fresh temporary directory.
fn mamstm(args: &[&str]) -> Out {
    let dir = tempfile::tempdir().unwrap();
    mamstm_in(dir.path(), args)
}

/// Text of a path for an argument list.
fn s(p: &Path) -> String {
    p.display().to_string()
}

/// `mamstm run --headless --fast` on the repo's input.json and config with extra arguments.
fn headless(extra: &[&str]) -> Out {
    let (input, config) = (s(&repo("input.json")), s(&repo("config/mamstm.toml")));
    let mut args = vec!["run", "--headless", "--fast", "--input", &input, "--config", &config];
    args.extend_from_slice(extra);
    mamstm(&args)
}

/// Asserts `--help` output lists `flag` with an explanation after it on its line.
fn assert_flag_explained(help: &str, flag: &str) {
    let line = help
        .lines()
        .find(|l| l.split_whitespace().any(|w| w == flag || w.starts_with(&format!("{flag}="))))
        .unwrap_or_else(|| panic!("`{flag}` is not listed in:\n{help}"));
    let after = line.split_once(flag).unwrap().1.trim_start();
    let after = if after.starts_with('<') {
        after.split_once('>').map_or("", |x| x.1)
    } else {
        after
    };
    assert!(after.split_whitespace().count() >= 2, "`{flag}` has no explanation: {line:?}");
}

/// `mamstm <sub> --help`, asserting success.
fn help(sub: &[&str]) -> String {
    let mut args = sub.to_vec();
    args.push("--help");
    let out = mamstm(&args);
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    out.stdout
}

/// Step lines of the text format (`#<n> moiety …`).
fn step_lines(stdout: &str) -> Vec<&str> {
    stdout.lines().filter(|l| l.starts_with('#')).collect()
}

/// Parses every stdout line as a JSON object.
fn json_lines(stdout: &str) -> Vec<Value> {
    stdout
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect()
}

// ---------------------------------------------------------------------------------------------
// version and help

#[test]
fn version_is_the_crate_version() {
    let out = mamstm(&["--version"]);
    assert_eq!(out.code, Some(0));
    assert_eq!(out.stdout, format!("mamstm {}\n", env!("CARGO_PKG_VERSION")));
}

#[test]
fn top_level_help_lists_the_subcommands() {
    let h = help(&[]);
    for sub in ["check", "run", "bench", "detect", "sim-server", "mask"] {
        let line = h.lines().find(|l| l.split_whitespace().next() == Some(sub));
        let line = line.unwrap_or_else(|| panic!("`{sub}` not in:\n{h}"));
        assert!(line.split_whitespace().count() >= 4, "`{sub}` has no explanation: {line:?}");
    }
    assert_flag_explained(&h, "--version");
}

#[test]
fn run_help_explains_its_flags() {
    let h = help(&["run"]);
    for f in [
        "--input",
        "--config",
        "--headless",
        "--json",
        "--laps",
        "--max-steps",
        "--goals",
        "--load-q",
        "--seed",
        "--fast",
    ] {
        assert_flag_explained(&h, f);
    }
}

#[test]
fn bench_help_explains_its_flags() {
    let h = help(&["bench"]);
    for f in ["--input", "--config", "--seed", "--seeds", "--out"] {
        assert_flag_explained(&h, f);
    }
}

#[test]
fn check_help_explains_its_flags() {
    let h = help(&["check"]);
    for f in ["--input", "--config", "--explain"] {
        assert_flag_explained(&h, f);
    }
}

// ---------------------------------------------------------------------------------------------
// check --explain

#[test]
fn explain_equals_docs_input_md() {
    let out = mamstm(&["check", "--explain"]);
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let docs = repo("docs/input.md");
    let Ok(file) = std::fs::read_to_string(&docs) else {
        panic!(
            "{} is missing; create it with `cargo run --release -- check --explain > docs/input.md`. It should read:\n{}",
            docs.display(),
            out.stdout
        );
    };
    assert!(
        file == out.stdout,
        "docs/input.md differs from `mamstm check --explain`; regenerate it with \
         `cargo run --release -- check --explain > docs/input.md`"
    );
}

/// Dotted paths of every leaf (non-object value) of a JSON object.
fn leaf_keys(prefix: &str, v: &Value, out: &mut Vec<String>) {
    match v.as_object() {
        Some(o) => {
            for (k, v) in o {
                let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                leaf_keys(&path, v, out);
            }
        }
        None => out.push(prefix.to_string()),
    }
}

/// Cells of a markdown table row; `|` inside backticks or escaped as `\|` does not split.
fn cells(row: &str) -> Vec<String> {
    let (mut cells, mut cell, mut code, mut prev) = (Vec::new(), String::new(), false, ' ');
    for c in row.trim().trim_start_matches('|').chars() {
        match c {
            '`' => code = !code,
            '|' if !code && prev != '\\' => cells.push(std::mem::take(&mut cell)),
            _ => {}
        }
        if c != '|' || code || prev == '\\' {
            cell.push(c);
        }
        prev = c;
    }
    cells
}

#[test]
fn explain_lists_every_key_of_input_json() {
    let out = mamstm(&["check", "--explain"]);
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let input: Value = serde_json::from_str(&std::fs::read_to_string(repo("input.json")).unwrap()).unwrap();
    let mut keys = Vec::new();
    leaf_keys("", &input, &mut keys);
    assert!(keys.len() > 40, "{keys:?}");
    for k in keys {
        assert!(out.stdout.contains(&format!("| `{k}` |")), "`{k}` has no row in --explain");
    }
}

#[test]
fn explain_table_rows_have_the_header_cells() {
    let out = mamstm(&["check", "--explain"]);
    let rows: Vec<&str> = out.stdout.lines().filter(|l| l.starts_with('|')).collect();
    let n = cells(rows[0]).len();
    assert_eq!(n, 6, "header: {}", rows[0]);
    for r in &rows {
        assert_eq!(cells(r).len(), n, "row: {r}");
    }
}

// ---------------------------------------------------------------------------------------------
// run

#[test]
fn run_without_a_terminal_suggests_headless() {
    let (input, config) = (s(&repo("input.json")), s(&repo("config/mamstm.toml")));
    let out = mamstm(&["run", "--input", &input, "--config", &config]);
    assert_ne!(out.code, Some(0));
    assert_eq!(out.stdout, "");
    assert_eq!(
        out.stderr,
        "error: stdout is not a terminal: the TUI needs one. Use `mamstm run --headless` (add --json for JSON lines)\n"
    );
}

#[test]
fn headless_step_limit_prints_the_steps_and_exits_3() {
    let out = headless(&["--max-steps", "5"]);
    assert_eq!(out.code, Some(3), "step limit; stderr:\n{}", out.stderr);
    let steps = step_lines(&out.stdout);
    assert_eq!(steps.len(), 5, "{}", out.stdout);
    for (k, l) in steps.iter().enumerate() {
        assert!(l.starts_with(&format!("#{:<5} moiety 0 goal 1 d ", k + 1)), "{l}");
        assert!(l.contains(" mV z ") && (l.contains("explore") || l.contains("exploit")), "{l}");
    }
    assert!(out.stdout.contains("-- manipulation limit 5 reached\n"), "{}", out.stdout);
}

#[test]
fn headless_step_limit_does_not_claim_all_goals_reached() {
    let out = headless(&["--max-steps", "5"]);
    assert_eq!(out.code, Some(3));
    assert!(!out.stdout.contains("all goals reached"), "{}", out.stdout);
    assert!(
        out.stdout
            .ends_with("-- stopped at the manipulation limit: instrument in the safe state\n"),
        "{}",
        out.stdout
    );
}

#[test]
fn headless_json_lines_parse() {
    let out = headless(&["--json", "--max-steps", "5"]);
    assert_eq!(out.code, Some(3), "{}", out.stderr);
    let lines = json_lines(&out.stdout);
    assert!(
        lines.iter().all(|v| v.get("step").is_some() || v.get("event").is_some()),
        "{}",
        out.stdout
    );
    let steps: Vec<&Value> = lines.iter().filter_map(|v| v.get("step")).collect();
    assert_eq!(steps.len(), 5);
    for (k, st) in steps.iter().enumerate() {
        assert_eq!(st["n"].as_u64(), Some(k as u64 + 1), "{st}");
        assert!(st["d_nm"].is_f64() && st["reward"].is_f64(), "{st}");
        assert_eq!(st["action_values"].as_array().map(Vec::len), Some(4), "{st}");
    }
    assert!(lines.iter().any(|v| v["event"] == "manipulation limit 5 reached"), "{}", out.stdout);
}

#[test]
fn same_seed_same_run_other_seed_other_run() {
    // Step records without their wall-clock time.
    let run = |seed: &str| {
        let out = headless(&["--json", "--max-steps", "5", "--seed", seed]);
        assert_eq!(out.code, Some(3), "{}", out.stderr);
        let mut lines = json_lines(&out.stdout);
        for l in &mut lines {
            if let Some(st) = l.get_mut("step").and_then(Value::as_object_mut) {
                assert!(st.remove("time_s").is_some(), "time_s in {st:?}");
            }
        }
        lines
    };
    let (a, b, c) = (run("11"), run("11"), run("12"));
    assert_eq!(a.len(), 7, "5 steps and 2 events: {a:?}");
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn goals_file_is_used() {
    let goals = s(&fixture("goals/one_goal.toml"));
    let out = headless(&["--json", "--max-steps", "300", "--goals", &goals]);
    assert_eq!(
        out.code,
        Some(0),
        "one near goal is reached; stdout:\n{}\nstderr:\n{}",
        out.stdout,
        out.stderr
    );
    let lines = json_lines(&out.stdout);
    let steps: Vec<&Value> = lines.iter().filter_map(|v| v.get("step")).collect();
    // The moiety starts at the origin: the first distance is the goal's 1 nm, not the square's 10 nm.
    let d0 = steps[0]["d_nm"].as_f64().unwrap();
    assert!((d0 - 1.0).abs() < 0.1, "first d = {d0}");
    assert!(steps.iter().all(|st| st["goal_index"] == 0 && st["moiety"] == 0), "one moiety, one goal");
    let events: Vec<&str> = lines.iter().filter_map(|v| v["event"].as_str()).collect();
    assert!(events.iter().any(|e| e.starts_with("moiety 0 reached goal 1 in ")), "{events:?}");
}

#[test]
fn goals_file_with_an_unknown_key() {
    let goals = fixture("goals/unknown_key.toml");
    let out = headless(&["--max-steps", "5", "--goals", &s(&goals)]);
    assert_eq!(out.code, Some(1));
    assert_eq!(out.stdout, "");
    // The list of known keys grows; the line names the file, the key and the key meant.
    let prefix = format!("error: {}: goals: unknown field `goals`, expected ", goals.display());
    assert!(out.stderr.starts_with(&prefix), "{}", out.stderr);
    assert!(out.stderr.contains("`goals_nm`") && out.stderr.lines().count() == 1, "{}", out.stderr);
}

#[test]
fn goals_file_without_goals() {
    let goals = fixture("goals/empty.toml");
    let out = headless(&["--max-steps", "5", "--goals", &s(&goals)]);
    assert_eq!(out.code, Some(1));
    assert_eq!(out.stdout, "");
    assert_eq!(
        out.stderr,
        format!("error: {}: goals_nm: at least one goal [x, y] for each moiety\n", goals.display())
    );
}

#[test]
fn missing_goals_file() {
    let dir = tempfile::tempdir().unwrap();
    let goals = dir.path().join("goals.toml");
    let out = headless(&["--max-steps", "5", "--goals", &s(&goals)]);
    assert_eq!(out.code, Some(1));
    assert_eq!(
        out.stderr,
        format!("error: {}: cannot read: {}\n", goals.display(), std::io::Error::from_raw_os_error(2))
    );
}

#[test]
fn load_q_of_a_missing_file_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let q = dir.path().join("q.bin");
    let out = headless(&["--max-steps", "5", "--load-q", &s(&q)]);
    assert_eq!(out.code, Some(1), "stdout:\n{}\nstderr:\n{}", out.stdout, out.stderr);
    let all = format!("{}{}", out.stdout, out.stderr);
    let not_found = std::io::Error::from_raw_os_error(2);
    assert!(all.contains(&format!("{}: cannot open: {not_found}", q.display())), "{all}");
    assert!(
        step_lines(&out.stdout).is_empty(),
        "no manipulation before the Q-table is read:\n{}",
        out.stdout
    );
}

#[test]
fn load_q_of_a_missing_file_is_reported_on_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let q = dir.path().join("q.bin");
    let out = headless(&["--max-steps", "5", "--load-q", &s(&q)]);
    assert_eq!(out.code, Some(1));
    assert!(
        out.stderr.starts_with("error: ") && out.stderr.contains(&s(&q)),
        "stderr: {:?}",
        out.stderr
    );
}
