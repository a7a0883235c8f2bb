//! `mamstm check` on the fixture files under tests/fixtures/, through the real binary: a valid
//! input.json gives the right summary; every invalid input.json or config gives one exact error
//! line naming the file, the key path, the value and what is allowed — no panic, no backtrace.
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

/// The system's text for "file not found" (os error 2), as the binary prints it.
fn not_found() -> String {
    std::io::Error::from_raw_os_error(2).to_string()
}

/// The repository's own config/mamstm.toml.
fn repo_config() -> PathBuf {
    repo("config/mamstm.toml")
}

/// What one run of the binary left behind.
struct Out {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

/// `mamstm check --input <input> --config <config>` with backtraces enabled (they must not show).
fn check(input: &Path, config: &Path) -> Out {
    let out = Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(std::env::temp_dir())
        .env("RUST_BACKTRACE", "1")
        .arg("check")
        .arg("--input")
        .arg(input)
        .arg("--config")
        .arg(config)
        .output_retry()
        .expect("run mamstm");
    Out {
        code: out.status.code(),
        stdout: String::from_utf8(out.stdout).expect("stdout is UTF-8"),
        stderr: String::from_utf8(out.stderr).expect("stderr is UTF-8"),
    }
}

/// Runs `check`, asserts it failed cleanly (exit 1, one stderr line, nothing on stdout) and returns that line.
fn check_error(input: &Path, config: &Path) -> String {
    let out = check(input, config);
    assert_eq!(out.code, Some(1), "exit code; stdout:\n{}\nstderr:\n{}", out.stdout, out.stderr);
    assert!(!out.stderr.contains("panicked"), "panic:\n{}", out.stderr);
    assert!(
        !out.stderr.contains("backtrace") && !out.stderr.contains("Backtrace"),
        "backtrace:\n{}",
        out.stderr
    );
    assert_eq!(out.stdout, "", "nothing on stdout for an invalid file");
    assert!(out.stderr.ends_with('\n'), "stderr ends with a newline: {:?}", out.stderr);
    let lines: Vec<&str> = out.stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one error line:\n{}", out.stderr);
    lines[0].to_string()
}

/// The error line of `check` on `tests/fixtures/input/<name>` with the repo's config, and the fixture's path.
fn input_error(name: &str) -> (String, String) {
    let path = fixture(&format!("input/{name}"));
    assert!(path.is_file(), "fixture {} exists", path.display());
    (check_error(&path, &repo_config()), path.display().to_string())
}

/// Asserts the exact error line for an input fixture: `error: <file>: <rest>`.
fn assert_input_error(name: &str, rest: &str) {
    let (line, file) = input_error(name);
    assert_eq!(line, format!("error: {file}: {rest}"), "{name}");
}

/// Asserts the exact error line for a config fixture (with the valid input).
fn assert_config_error(name: &str, rest: &str) {
    let path = fixture(&format!("config/{name}"));
    assert!(path.is_file(), "fixture {} exists", path.display());
    let line = check_error(&fixture("input/valid.json"), &path);
    assert_eq!(line, format!("error: {}: {rest}", path.display()), "{name}");
}

/// Number of points of the grid `min, min + step, …, max` (closed) or without max (half-open).
fn grid_len(v: &Value, prefix: &str, unit: &str, half_open: bool) -> usize {
    let get = |k: &str| {
        v[format!("{prefix}_{k}_{unit}")]
            .as_f64()
            .unwrap_or_else(|| panic!("{prefix}_{k}_{unit} in valid.json"))
    };
    let intervals = ((get("max") - get("min")) / get("step")).round() as usize;
    if half_open { intervals } else { intervals + 1 }
}

/// The summary line starting with `label`.
fn summary_line<'a>(stdout: &'a str, label: &str) -> &'a str {
    stdout
        .lines()
        .find(|l| l.starts_with(label))
        .unwrap_or_else(|| panic!("no `{label}` line in:\n{stdout}"))
}

/// All unsigned integers in a line, in order.
fn integers(line: &str) -> Vec<usize> {
    line.split(|c: char| !c.is_ascii_digit())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect()
}

// ---------------------------------------------------------------------------------------------
// valid files

#[test]
fn valid_input_prints_the_summary_with_its_sizes() {
    let path = fixture("input/valid.json");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let (s, a) = (&v["state_space"], &v["action_space"]);
    let (n_d, n_phi) = (grid_len(s, "d", "nm", false), grid_len(s, "phi", "deg", true));
    let (n_v, n_z) = (grid_len(a, "v", "mV", false), grid_len(a, "z", "nm", false));
    let (n_x, n_y) = (grid_len(a, "x", "nm", false), grid_len(a, "y", "nm", false));
    let pairs = v["mask"].as_array().unwrap().len();
    let (n_s, n_a) = (n_d * n_phi, pairs * n_x * n_y);
    // The fixture's own numbers, so that a change to it is noticed here too.
    assert_eq!((n_d, n_phi, n_v, n_z, n_x, n_y, pairs), (17, 72, 7, 5, 6, 5, 6));

    let out = check(&path, &repo_config());
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert_eq!(out.stderr, "");
    let o = &out.stdout;
    assert_eq!(summary_line(o, "mode:"), "mode:    lateral");
    assert_eq!(summary_line(o, "|S|:"), format!("|S|:     {n_s} = {n_d} d × {n_phi} φ"));
    let a_line = summary_line(o, "|A| lateral");
    let nums = integers(a_line);
    assert_eq!(nums.first(), Some(&n_a), "{a_line}");
    for n in [pairs, n_v * n_z, n_x * n_y, n_v * n_z * n_x * n_y] {
        assert!(nums.contains(&n), "{n} in {a_line}");
    }
    let mib = (n_s * n_a * 4) as f64 / (1024.0 * 1024.0);
    assert!(a_line.ends_with(&format!("Q-table {mib:.1} MiB in memory (f32)")), "{a_line}");
    // The other mode has its own line (the same pairs here: no per-mode mask in the fixture).
    assert_eq!(integers(summary_line(o, "|A| vertical")).first(), Some(&n_a), "{o}");
    assert_eq!(summary_line(o, "a_max:"), "a_max:   1.5 nm");
    assert_eq!(summary_line(o, "goal:"), "goal:    radius 0.25 nm");
    assert_eq!(summary_line(o, "safety:"), "safety:  |v| <= 1000 mV, z <= 0.6 nm, I <= 1000 pA");
    // Lateral mode with explicit pairs: the one warning says the mask was not measured for it.
    let warnings: Vec<&str> = o.lines().filter(|l| l.starts_with("warning:")).collect();
    assert_eq!(warnings.len(), 1, "{o}");
    assert!(
        warnings[0].contains("not measured for lateral manipulation") && warnings[0].contains("mamstm mask"),
        "{o}"
    );
}

#[test]
fn repo_input_is_the_paper_benchmark() {
    let out = check(&repo("input.json"), &repo_config());
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let o = &out.stdout;
    assert_eq!(summary_line(o, "mode:"), "mode:    vertical");
    assert_eq!(summary_line(o, "|S|:"), "|S|:     9360 = 26 d × 360 φ");
    let vertical = summary_line(o, "|A| vertical");
    assert_eq!(integers(vertical).first(), Some(&4235)); // 35 × 121, as in the paper
    assert!(vertical.ends_with("Q-table 151.2 MiB in memory (f32)"), "{vertical}");
    // The lateral table is the built-in lateral mask's: its size was said wrongly before (issue 30 §6).
    let lateral = summary_line(o, "|A| lateral");
    let n_lat = integers(lateral)[0];
    let mib = (9360 * n_lat * 4) as f64 / (1024.0 * 1024.0);
    assert!(
        n_lat != 4235 && lateral.ends_with(&format!("Q-table {mib:.1} MiB in memory (f32)")),
        "{lateral}"
    );
    assert_eq!(summary_line(o, "a_max:"), "a_max:   1.25 nm");
    assert!(o.contains("warning: mask: the paper's benchmark mask"), "{o}");
}

#[test]
fn valid_partial_config_sets_the_safety_envelope() {
    let out = check(&fixture("input/valid.json"), &fixture("config/valid_minimal.toml"));
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert_eq!(summary_line(&out.stdout, "safety:"), "safety:  |v| <= 900 mV, z <= 0.6 nm, I <= 800 pA");
}

#[test]
fn every_input_fixture_is_pinned() {
    // A new fixture must get a test here; valid.json is the only valid one.
    let mut names: Vec<String> = std::fs::read_dir(fixture("input"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".json"))
        .collect();
    names.sort();
    let pinned = [
        "alpha_zero.json",
        "d_max_off_grid.json",
        "epsilon_above_one.json",
        "gamma_one.json",
        "goal_radius_huge.json",
        "goal_radius_negative.json",
        "goal_radius_tiny.json",
        "i_max_above_safety.json",
        "mask_beyond_safety.json",
        "mask_duplicate.json",
        "mask_empty.json",
        "mask_off_grid.json",
        "mask_path_missing.json",
        "mask_path_not_a_mask.json",
        "min_not_below_max.json",
        "mode_unknown.json",
        "phi_span.json",
        "trailing_comma.json",
        "unknown_nested_key.json",
        "unknown_top_key.json",
        "v_step_zero.json",
        "valid.json",
        "wrong_type.json",
        "z_max_off_grid.json",
    ];
    assert_eq!(names, pinned);
    for n in pinned.iter().filter(|n| **n != "valid.json") {
        let out = check(&fixture(&format!("input/{n}")), &repo_config());
        assert_eq!(out.code, Some(1), "{n} is rejected");
    }
}

#[test]
fn missing_input_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("input.json");
    let line = check_error(&path, &repo_config());
    assert_eq!(line, format!("error: {}: cannot read: {}", path.display(), not_found()));
}

#[test]
fn missing_explicit_config_file_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mamstm.toml");
    let line = check_error(&fixture("input/valid.json"), &path);
    assert_eq!(line, format!("error: {}: cannot read: {}", path.display(), not_found()));
}

// ---------------------------------------------------------------------------------------------
// invalid input.json: parsing

#[test]
fn unknown_top_level_key() {
    assert_input_error(
        "unknown_top_key.json",
        "learning_rate: unknown field `learning_rate`, expected one of `state_space`, `action_space`, `mask`, `q_learning`, \
         `agent`, `goal`, `mode`, `vertical`, `lateral`, `moiety`, `reward`, `simulation` at line 3 column 17",
    );
}

#[test]
fn unknown_nested_key() {
    assert_input_error(
        "unknown_nested_key.json",
        "q_learning.epsilom: unknown field `epsilom`, expected one of `epsilon`, `alpha`, `gamma`, `virtual_goals`, `q_init`, `seed` \
         at line 2 column 43",
    );
}

#[test]
fn string_for_a_number() {
    assert_input_error(
        "wrong_type.json",
        "state_space.d_max_nm: invalid type: string \"5.0\", expected a number at line 2 column 36",
    );
}

#[test]
fn unknown_mode() {
    assert_input_error(
        "mode_unknown.json",
        "mode: unknown variant `diagonal`, expected `vertical` or `lateral` at line 2 column 20",
    );
}

#[test]
fn trailing_comma_gives_line_and_column() {
    let (line, file) = input_error("trailing_comma.json");
    assert!(line.starts_with(&format!("error: {file}: ")), "{line}");
    assert!(line.ends_with("trailing comma at line 4 column 3"), "{line}");
}

#[test]
fn trailing_comma_key_path_has_no_question_mark() {
    let (line, file) = input_error("trailing_comma.json");
    assert!(!line.contains(".?") && !line.contains(" ?:"), "{line}");
    assert!(line.starts_with(&format!("error: {file}: goal")), "{line}");
}

// ---------------------------------------------------------------------------------------------
// invalid input.json: grids

#[test]
fn zero_step() {
    assert_input_error("v_step_zero.json", "action_space.v_step_mV = 0: allowed: > 0");
}

#[test]
fn d_max_off_grid_names_the_neighbours() {
    assert_input_error(
        "d_max_off_grid.json",
        "state_space.d_max_nm = 5.1: allowed: a value on the grid state_space.d_min_nm + k × state_space.d_step_nm, e.g. 5 or 5.2",
    );
}

#[test]
fn z_max_off_grid_names_the_neighbours() {
    assert_input_error(
        "z_max_off_grid.json",
        "action_space.z_max_nm = 0.33: allowed: a value on the grid action_space.z_min_nm + k × action_space.z_step_nm, e.g. 0.3 or 0.35",
    );
}

#[test]
fn min_not_below_max() {
    assert_input_error(
        "min_not_below_max.json",
        "action_space.x_max_nm = 1.25: allowed: > action_space.x_min_nm = 1.25",
    );
}

#[test]
fn phi_span_not_360() {
    assert_input_error(
        "phi_span.json",
        "state_space.phi_max_deg = 170: allowed: phi_min_deg + 360 (or + 360/n for an n-fold symmetric moiety)",
    );
}

// ---------------------------------------------------------------------------------------------
// invalid input.json: learning and goal parameters

#[test]
fn epsilon_above_one() {
    assert_input_error("epsilon_above_one.json", "q_learning.epsilon = 1.5: allowed: 0 <= epsilon <= 1");
}

#[test]
fn alpha_zero() {
    assert_input_error("alpha_zero.json", "q_learning.alpha = 0: allowed: 0 < alpha <= 1");
}

#[test]
fn gamma_one() {
    assert_input_error("gamma_one.json", "q_learning.gamma = 1: allowed: 0 <= gamma < 1");
}

#[test]
fn negative_goal_radius() {
    assert_input_error("goal_radius_negative.json", "goal.radius_nm = -1: allowed: 0.01 … 10 nm");
}

#[test]
fn input_goal_radius_huge_is_refused_and_said_short() {
    // 1e308 passed (every goal reached before a manipulation) and was printed as 309 digits.
    assert_input_error("goal_radius_huge.json", "goal.radius_nm = 1e308: allowed: 0.01 … 10 nm");
}

// ---------------------------------------------------------------------------------------------
// invalid input.json: the mask

#[test]
fn mask_pair_off_the_grid() {
    assert_input_error(
        "mask_off_grid.json",
        "mask[1] = [-750, 0.1]: allowed: v on the action_space v grid (-800 … 800 mV step 100)",
    );
}

#[test]
fn empty_mask() {
    assert_input_error("mask_empty.json", "mask: no (v, z) pair is allowed: the action space is empty");
}

#[test]
fn duplicate_mask_pair() {
    assert_input_error("mask_duplicate.json", "mask[2] = [-800, 0.1]: allowed: each pair once");
}

#[test]
fn mask_path_that_does_not_exist() {
    let (line, _) = input_error("mask_path_missing.json");
    // Joined as the binary joins it (Windows keeps each separator as written).
    let mask = fixture("input").join("no-such-mask.json");
    assert_eq!(
        line,
        format!("error: {}: mask: cannot read the mask file: {}", mask.display(), not_found())
    );
}

#[test]
fn mask_path_that_does_not_exist_names_it() {
    let (line, _) = input_error("mask_path_missing.json");
    let mask = fixture("input").join("no-such-mask.json");
    assert!(line.contains(&mask.display().to_string()), "the resolved mask path in: {line}");
}

#[test]
fn mask_file_that_is_not_a_mask() {
    let (line, _) = input_error("mask_path_not_a_mask.json");
    let mask = fixture("input").join("masks/not_a_mask.json");
    assert_eq!(
        line,
        format!("error: {}: mask: schema `mamstm.run/1`, expected `mamstm.mask/1`", mask.display())
    );
}

#[test]
fn mask_file_that_is_not_a_mask_names_it() {
    let (line, _) = input_error("mask_path_not_a_mask.json");
    let mask = fixture("input").join("masks/not_a_mask.json");
    assert!(line.contains(&mask.display().to_string()), "the resolved mask path in: {line}");
}

// ---------------------------------------------------------------------------------------------
// input.json against the config's safety envelope

#[test]
fn vertical_i_max_above_the_safety_cap() {
    assert_input_error("i_max_above_safety.json", "vertical.i_max_pA = 1500: allowed: <= safety.i_max_pA = 1000");
}

#[test]
fn mask_pair_beyond_the_bias_limit() {
    assert_input_error(
        "mask_beyond_safety.json",
        "mask[1] = [1200, 0.2]: allowed: |v| <= safety.max_bias_mV = 1000 and z <= safety.max_approach_nm = 0.6",
    );
}

#[test]
fn mask_pair_beyond_the_approach_limit_of_another_config() {
    // valid.json with a config whose envelope is tighter: the error names input.json, not the config.
    let input = fixture("input/valid.json");
    let line = check_error(&input, &fixture("config/approach_0.3.toml"));
    assert_eq!(
        line,
        format!(
            "error: {}: mask[2] = [-400, 0.4]: allowed: |v| <= safety.max_bias_mV = 1000 and z <= safety.max_approach_nm = 0.3",
            input.display()
        )
    );
}

// ---------------------------------------------------------------------------------------------
// invalid config/mamstm.toml

#[test]
fn config_unknown_section() {
    assert_config_error(
        "unknown_section.toml",
        "display: unknown field `display`, expected one of `instrument`, `safety`, `imaging`, `keys`, `ui`, `journal`, `memory` at line 4, column 2 (`[display]`)",
    );
}

#[test]
fn config_unknown_key() {
    assert_config_error(
        "unknown_key.toml",
        "ui.max_fsp: unknown field `max_fsp`, expected one of `marker`, `min_interval_ms`, `max_fps`, `on_hangup` at line 3, column 1 (`max_fsp = 30`)",
    );
}

#[test]
fn config_negative_bias_limit() {
    assert_config_error("max_bias_negative.toml", "safety.max_bias_mV = -1: allowed: > 0");
}

#[test]
fn config_inverted_area() {
    assert_config_error(
        "area_inverted.toml",
        "safety.area_nm = [20.0, -20.0, -20.0, 20.0]: allowed: [x_min, y_min, x_max, y_max] with x_min < x_max, y_min < y_max",
    );
}

#[test]
fn config_unknown_instrument() {
    assert_config_error(
        "instrument_kind.toml",
        "instrument.kind: unknown variant `omicron`, expected one of `sim`, `nanonis`, `createc` at line 2, column 8 (`kind = \"omicron\"`)",
    );
}

#[test]
fn config_unknown_marker() {
    assert_config_error(
        "marker_unknown.toml",
        "ui.marker: unknown variant `fancy`, expected one of `braille`, `half-block`, `dot` at line 2, column 10 (`marker = \"fancy\"`)",
    );
}

#[test]
fn config_duplicate_binding_names_both_actions() {
    assert_config_error("duplicate_key.toml", "keys: `p` is bound to both `pause` and `mode`");
}

#[test]
fn config_unknown_action() {
    let path = fixture("config/unknown_action.toml");
    let line = check_error(&fixture("input/valid.json"), &path);
    let prefix = format!(
        "error: {}: keys.teleport: unknown action (known: pause, mode, goal_edit, ",
        path.display()
    );
    assert!(line.starts_with(&prefix), "{line}");
    assert!(line.ends_with(", log_newest, log_filter, scan_view)"), "{line}");
}

#[test]
fn config_unparsable_key() {
    assert_config_error(
        "bad_key.toml",
        "keys.pause: `Ctrl-Banana` is not a key (a character, F1…F12, Enter, Esc, Tab, BackTab, Backspace, Space, Up, Down, \
         Left, Right, Home, End, PageUp, PageDown, Delete, Insert; prefixes Ctrl-, Alt-, Shift-)",
    );
}

#[test]
fn config_too_few_sim_pixels() {
    assert_config_error("imaging_pixels.toml", "imaging.pixels = 3: allowed: 8 … 1024");
}

#[test]
fn config_nanonis_port_zero() {
    assert_config_error("nanonis_port_zero.toml", "instrument.nanonis.port = 0: allowed: 1 … 65535");
}

#[test]
fn config_syntax_error_names_the_file() {
    assert_config_error(
        "syntax_error.toml",
        "extra `=`, expected nothing at line 3, column 19 (`max_approach_nm = = 0.6`)",
    );
}

#[test]
fn config_syntax_error_gives_line_and_column() {
    let path = fixture("config/syntax_error.toml");
    let line = check_error(&fixture("input/valid.json"), &path);
    assert!(line.contains("line 3"), "{line}");
}

#[test]
fn config_negative_frame_rate_names_the_range() {
    assert_config_error(
        "max_fps_negative.toml",
        "ui.max_fps: invalid value: integer `-1`, expected a whole number at line 3, column 11 (`max_fps = -1`); allowed: 1 … 240",
    );
}

#[test]
fn config_empty_runs_dir() {
    assert_config_error(
        "runs_dir_empty.toml",
        "journal.runs_dir = \"\": allowed: a directory, e.g. \"runs\" (an empty one would put run directories anywhere)",
    );
}

#[test]
fn input_goal_radius_tiny_is_refused_and_said_short() {
    // 1e-320 passed: no goal could ever be reached; `check` printed it as 320 digits.
    assert_input_error("goal_radius_tiny.json", "goal.radius_nm = 1e-320: allowed: 0.01 … 10 nm");
}

#[test]
fn config_whole_number_given_a_huge_float_is_said_short() {
    let path = fixture("config/max_fps_float.toml");
    let line = check_error(&fixture("input/valid.json"), &path);
    assert!(
        line.contains("ui.max_fps") && line.contains("1e308") && line.contains("allowed: 1 … 240"),
        "{line}"
    );
    assert!(line.len() < 300, "{} characters: {line}", line.len());
}
