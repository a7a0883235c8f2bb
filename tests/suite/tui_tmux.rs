//! End to end in a real terminal: the TUI inside tmux, keys sent as a person would type them,
//! the pane read back, and the shell checked to be usable after quitting.
//!
//! Runs the `tui_demo` example (the UI over the fake session) until the CLI's `run` lands;
//! skipped with a message when tmux or the example binary is missing — except under `CI=true`,
//! where a missing tmux is a failure (a skipped end-to-end test must not pass as green).
//! Unix only: tmux is a Unix program (docs/windows.md lists the exceptions).
#![cfg(unix)]
use crate::spawn_common::Retry;
use crate::tmux_common::{Tmux, tmux_available, under_ci};

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

fn demo_binary() -> Option<PathBuf> {
    // target/<profile>/deps/tui_tmux-… → target/<profile>/examples/tui_demo
    let exe = std::env::current_exe().ok()?;
    let bin = exe.parent()?.parent()?.join("examples").join("tui_demo");
    bin.exists().then_some(bin)
}

/// The demo binary when tmux and the example are both there (says SKIPPED when not).
fn demo_or_skip() -> Option<PathBuf> {
    if !tmux_available() {
        return None;
    }
    let bin = demo_binary();
    assert!(bin.is_some() || !under_ci(), "the tui_demo example is not built, and CI=true");
    if bin.is_none() {
        eprintln!("SKIPPED: build the demo first: cargo build --release --example tui_demo");
    }
    bin
}

#[test]
fn tui_in_tmux_pauses_quits_and_leaves_a_usable_shell() {
    let Some(bin) = demo_or_skip() else { return };
    let tmux = Tmux::shell_in("test", &std::env::temp_dir(), (100, 30));
    // The log in a directory of the test's own: a shared /tmp is refused as a log's directory
    // to anyone but its owner (root), so the test would pass only as root.
    let logs = tempfile::tempdir().unwrap();
    let log = logs.path().join("mamstm-tui-tmux.log");
    tmux.keys(&[&format!("MAMSTM_TUI_LOG={} {}", log.display(), bin.display()), "Enter"]);

    tmux.wait_for("status running", 10);
    // The pane is read while the first frame may still be being drawn (seen on a loaded
    // machine): wait for its last line, the key bar, too.
    let screen = tmux.wait_for("p pause", 10);
    assert!(screen.contains("Surface (nm)") && screen.contains("p pause"), "{screen}");
    tmux.keys(&["p"]);
    let screen = tmux.wait_for_all(&["status paused", "p resume"], 5);
    assert!(screen.contains("p resume"), "{screen}");
    tmux.keys(&["q"]);
    tmux.wait_for("Quit? The run is aborted", 5);
    tmux.keys(&["y"]);
    tmux.wait_for("ui ended: Quit", 10);

    let alt = tmux.run(&["display-message", "-p", "-t", "t", "#{alternate_on}"]);
    assert_eq!(String::from_utf8_lossy(&alt.stdout).trim(), "0", "left the alternate screen");
    tmux.keys(&["echo MODES=$(stty -a | tr ' ' '\\n' | grep -c -x -e icanon -e echo)", "Enter"]);
    let pane = tmux.wait_for("\nMODES=", 5);
    assert!(pane.contains("\nMODES=2"), "canonical mode and echo back on:\n{pane}");
    let logged = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        logged.contains("command: Pause") && logged.contains("command: Abort"),
        "log file:\n{logged}"
    );
    let _ = std::fs::remove_file(log);
}

#[test]
fn hangup_restores_and_ends_the_ui_with_the_session_going_on() {
    let Some(bin) = demo_or_skip() else { return };
    let tmux = Tmux {
        socket: format!("mamstm-hup-{}", std::process::id()),
    };
    let logs = tempfile::tempdir().unwrap();
    let log = logs.path().join("mamstm-tui-hup.log");
    let cmd = format!("env MAMSTM_TUI_LOG={} {}", log.display(), bin.display());
    assert!(
        tmux.run(&["new-session", "-d", "-s", "t", "-x", "100", "-y", "30", &cmd])
            .status
            .success()
    );
    tmux.wait_for("status running", 10);
    // Killing the session closes the pty: the process gets SIGHUP, as when SSH drops.
    tmux.run(&["kill-session", "-t", "t"]);
    let until = Instant::now() + Duration::from_secs(5);
    let mut logged = String::new();
    while Instant::now() < until && !logged.contains("ui ended") {
        std::thread::sleep(Duration::from_millis(100));
        logged = std::fs::read_to_string(&log).unwrap_or_default();
    }
    assert!(
        logged.contains("hang-up: Continue") && logged.contains("ui ended: Ok(Hangup)"),
        "log file:\n{logged}"
    );
    let _ = std::fs::remove_file(log);
}

/// The real `mamstm` binary on the simulator: the keys a person would press, what they would see.
#[test]
fn real_binary_in_tmux_pause_mode_abort_quit() {
    if !tmux_available() {
        return;
    }
    let root = env!("CARGO_MANIFEST_DIR");
    let dir = std::env::temp_dir().join(format!("mamstm-tmux-real-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let tmux = Tmux::shell_in("real", &dir, (100, 30));
    let cmd = format!(
        "{} run --input {root}/input.json --config {root}/config/mamstm.toml; echo EXIT=$?",
        env!("CARGO_BIN_EXE_mamstm")
    );
    tmux.keys(&[&cmd, "Enter"]);

    let screen = tmux.wait_for("status running", 15);
    assert!(screen.contains("Surface (nm)") && screen.contains("mode vertical"), "{screen}");
    // The instrument line: imaging conditions and the pulse (issue 30 §3).
    assert!(screen.contains("setpoint ") && screen.contains("pulse ≤ 100 ms"), "{screen}");
    tmux.wait_for("manipulations 3", 15);
    tmux.keys(&["p"]);
    tmux.wait_for("status paused", 5);
    tmux.keys(&["m"]);
    tmux.wait_for("mode lateral", 5);
    // The counters and the ASM page follow the mode: the lateral mask has 62 pairs × 121 positions.
    tmux.wait_for("of 7502 actions", 5);
    tmux.keys(&["2"]);
    tmux.wait_for("Action space mask, lateral", 5);
    tmux.keys(&["1"]);
    tmux.keys(&["p"]);
    tmux.wait_for("status running", 5);
    tmux.keys(&["x"]);
    tmux.wait_for("Abort the run?", 5);
    tmux.keys(&["y"]);
    tmux.wait_for("instrument in the safe state", 10);
    tmux.keys(&["q"]);
    // The typed command shows `EXIT=$?` already: wait for the printed status itself.
    let pane = tmux.wait_for("EXIT=0", 10);
    // Quitting says how the run ended and how to continue it (issue 30 §5).
    let joined = pane.replace('\n', ""); // the pane wraps long lines
    assert!(
        joined.contains("aborted after") && joined.contains("continue with:") && joined.contains("mamstm run --resume runs/"),
        "{pane}"
    );
    assert!(pane.contains("EXIT=0"), "{pane}");

    let alt = tmux.run(&["display-message", "-p", "-t", "t", "#{alternate_on}"]);
    assert_eq!(String::from_utf8_lossy(&alt.stdout).trim(), "0", "left the alternate screen");
    tmux.keys(&["echo MODES=$(stty -a | tr ' ' '\\n' | grep -c -x -e icanon -e echo)", "Enter"]);
    let pane = tmux.wait_for("\nMODES=", 5);
    assert!(pane.contains("\nMODES=2"), "canonical mode and echo back on:\n{pane}");
    let log = std::fs::read_to_string(dir.join("runs/mamstm.log")).unwrap_or_default();
    assert!(log.contains("aborted: instrument in the safe state"), "log file:\n{log}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Kills a detached host left behind by a failing test.
struct HostGuard(std::path::PathBuf);

impl Drop for HostGuard {
    fn drop(&mut self) {
        let Ok(runs) = std::fs::read_dir(self.0.join("runs")) else { return };
        for r in runs.flatten() {
            let status = std::fs::read_to_string(r.path().join("status.json")).unwrap_or_default();
            let pid = serde_json::from_str::<serde_json::Value>(&status).ok().and_then(|v| v["pid"].as_i64());
            if let Some(pid) = pid.filter(|p| *p > 0 && std::path::Path::new(&format!("/proc/{p}")).exists()) {
                // SAFETY: signalling the host this test started.
                unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            }
        }
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// `run --detach`, `attach` in tmux, `q` detaches (the run goes on), attach again, `x` + `y` aborts.
#[test]
fn detach_then_attach_in_tmux_q_detaches_x_aborts() {
    if !tmux_available() {
        return;
    }
    let root = env!("CARGO_MANIFEST_DIR");
    let bin = env!("CARGO_BIN_EXE_mamstm");
    let dir = std::env::temp_dir().join(format!("mamstm-tmux-attach-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let _guard = HostGuard(dir.clone());
    let tmux = Tmux::shell_in("attach", &dir, (100, 30));
    let files = format!("--input {root}/input.json --config {root}/config/mamstm.toml");
    tmux.keys(&[&format!("{bin} run --detach {files}; echo DETACH=$?"), "Enter"]);
    let pane = tmux.wait_for("DETACH=0", 20);
    assert!(pane.contains("attach with: mamstm attach"), "{pane}");
    assert!(
        pane.contains("abort: mamstm ctl ") && pane.contains(" abort"),
        "detach names the abort: {pane}"
    );
    let id = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .flatten()
        .find(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .unwrap();
    let short = id.rsplit('-').next().unwrap().to_string();
    let attach = format!("clear; {bin} attach {id} --config {root}/config/mamstm.toml; echo ATTACH=$?");
    tmux.keys(&[&attach, "Enter"]);
    let attached = format!("attached {short}");
    let screen = tmux.wait_for_all(&["status running", &attached, "q detach"], 15);
    assert!(screen.contains(&attached) && screen.contains("q detach"), "{screen}");
    tmux.keys(&["q"]);
    let pane = tmux.wait_for("ATTACH=0", 10);
    assert!(pane.contains(&format!("detached from run {id}")), "{pane}");
    let status = Command::new(bin).current_dir(&dir).args(["ctl", &id, "status"]).output_retry().unwrap();
    let status = String::from_utf8_lossy(&status.stdout).into_owned();
    assert!(status.contains("running"), "the run goes on after q: {status}");

    tmux.keys(&["clear", "Enter"]);
    tmux.keys(&[&attach, "Enter"]);
    tmux.wait_for(&format!("attached {short}"), 15);
    tmux.keys(&["x"]);
    tmux.wait_for("Abort the run?", 5);
    tmux.keys(&["y"]);
    tmux.wait_for("instrument in the safe state", 15);
    tmux.keys(&["q"]);
    tmux.wait_for("ATTACH=0", 10);
    let runs = Command::new(bin).current_dir(&dir).args(["runs"]).output_retry().unwrap();
    let runs = String::from_utf8_lossy(&runs.stdout).into_owned();
    let until = Instant::now() + Duration::from_secs(10);
    let mut line = runs.lines().find(|l| l.contains(&id)).unwrap_or_default().to_string();
    // The host lingers up to 2 s after the end so clients get their last lines: wait for both.
    while !(line.contains("aborted") && line.ends_with('-')) && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(200));
        let runs = Command::new(bin).current_dir(&dir).args(["runs"]).output_retry().unwrap();
        line = String::from_utf8_lossy(&runs.stdout)
            .lines()
            .find(|l| l.contains(&id))
            .unwrap_or_default()
            .to_string();
    }
    assert!(line.contains("aborted") && line.ends_with('-'), "{line}");
}

/// `on_hangup = "continue"`: a TUI run whose terminal goes away stays attachable.
#[test]
fn a_hung_up_tui_run_goes_on_and_can_be_attached() {
    if !tmux_available() {
        return;
    }
    let root = env!("CARGO_MANIFEST_DIR");
    let bin = env!("CARGO_BIN_EXE_mamstm");
    let dir = std::env::temp_dir().join(format!("mamstm-tmux-hup-attach-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let _guard = HostGuard(dir.clone());
    let tmux = Tmux {
        socket: format!("mamstm-hupa-{}", std::process::id()),
    };
    let cmd = format!("{bin} run --input {root}/input.json --config {root}/config/mamstm.toml");
    let args = ["new-session", "-d", "-s", "t", "-x", "100", "-y", "30", "-c", dir.to_str().unwrap(), &cmd];
    assert!(tmux.run(&args).status.success());
    tmux.wait_for("status running", 15);
    // The pty closes: SIGHUP, as when SSH drops.
    tmux.run(&["kill-session", "-t", "t"]);
    std::thread::sleep(Duration::from_millis(500));
    let id = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .flatten()
        .find(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .unwrap();
    let out = Command::new(bin).current_dir(&dir).args(["ctl", &id, "status"]).output_retry().unwrap();
    let status = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success() && status.contains("running"),
        "{status}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(bin).current_dir(&dir).args(["ctl", &id, "abort"]).output_retry().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// The demo with `--fast`, switched to lateral with `m`: 500 manipulations go by without the run
/// ever waiting for a user (the built-in lateral mask, dropped moieties found on the path,
/// picked-up ones put back by the simulator).
#[test]
fn lateral_demo_in_tmux_runs_500_manipulations_without_waiting() {
    if !tmux_available() {
        return;
    }
    let root = env!("CARGO_MANIFEST_DIR");
    let dir = std::env::temp_dir().join(format!("mamstm-tmux-lateral-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let tmux = Tmux::shell_in("lateral", &dir, (100, 30));
    let cmd = format!(
        "{} run --fast --input {root}/input.json --config {root}/config/mamstm.toml; echo EXIT=$?",
        env!("CARGO_BIN_EXE_mamstm")
    );
    tmux.keys(&[&cmd, "Enter"]);
    tmux.wait_for("status running", 15);
    tmux.keys(&["m"]);
    tmux.wait_for("mode lateral", 10);
    let manipulations = |pane: &str| -> u64 {
        let Some(i) = pane.find("manipulations ") else { return 0 };
        pane[i + 14..]
            .chars()
            .take_while(char::is_ascii_digit)
            .collect::<String>()
            .parse()
            .unwrap_or(0)
    };
    let until = Instant::now() + Duration::from_secs(240);
    let mut pane = tmux.pane();
    while manipulations(&pane) < 500 {
        assert!(
            !pane.contains("waiting") && !pane.contains("re-prepare"),
            "the run waits for a user:\n{pane}"
        );
        assert!(Instant::now() < until, "fewer than 500 manipulations after 240 s:\n{pane}");
        std::thread::sleep(Duration::from_millis(250));
        pane = tmux.pane();
    }
    assert!(pane.contains("mode lateral"), "{pane}");
    tmux.keys(&["x"]);
    tmux.wait_for("Abort the run?", 5);
    tmux.keys(&["y"]);
    tmux.wait_for("instrument in the safe state", 10);
    tmux.keys(&["q"]);
    // The typed command shows `EXIT=$?` already: wait for the printed status itself.
    let pane = tmux.wait_for("EXIT=0", 10);
    assert!(pane.contains("EXIT=0"), "{pane}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `mamstm build` in the TUI: the map shows the plan and `k of n sites`; `n` skips the moving
/// block, `b` re-plans, `p` pauses, `x` + `y` aborts; the shell gets exit 3 (stopped short).
#[test]
fn build_in_tmux_shows_the_plan_skip_replan_abort() {
    if !tmux_available() {
        return;
    }
    let root = env!("CARGO_MANIFEST_DIR");
    let dir = std::env::temp_dir().join(format!("mamstm-tmux-build-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let _guard = HostGuard(dir.clone());
    let tmux = Tmux::shell_in("build", &dir, (160, 48));
    let cmd = format!(
        "{} build {root}/docs/structures/ring.toml --input {root}/input.json --config {root}/config/mamstm.toml; echo EXIT=$?",
        env!("CARGO_BIN_EXE_mamstm")
    );
    tmux.keys(&[&cmd, "Enter"]);
    let screen = tmux.wait_for_all(&["of 8 sites filled · plan 1", "n skip", "b re-plan", "○", "●"], 20);
    assert!(screen.contains("n skip") && screen.contains("b re-plan"), "{screen}");
    assert!(
        screen.contains("○") && screen.contains("●"),
        "open sites and planned blocks drawn:\n{screen}"
    );
    tmux.wait_for("manipulations 2", 15);
    tmux.keys(&["n"]);
    tmux.wait_for("skipped by the user", 15);
    let screen = tmux.wait_for_all(&["plan 2 ·", "✗"], 15);
    assert!(screen.contains("✗"), "the skipped block is marked:\n{screen}");
    tmux.keys(&["b"]);
    tmux.wait_for("re-plan asked by the user", 15);
    tmux.wait_for("plan 3 ·", 15);
    tmux.keys(&["p"]);
    tmux.wait_for("status paused", 5);
    tmux.keys(&["p"]);
    tmux.wait_for("status running", 5);
    tmux.keys(&["x"]);
    tmux.wait_for("Abort the run?", 5);
    tmux.keys(&["y"]);
    tmux.wait_for("instrument in the safe state", 10);
    tmux.keys(&["q"]);
    // The typed command shows `EXIT=$?` already: wait for the printed status itself.
    let pane = tmux.wait_for("EXIT=3", 15);
    assert!(pane.contains("EXIT=3"), "stopped short: {pane}");
    assert!(pane.contains("sites filled"), "the report follows the TUI: {pane}");
}

/// The pid of the one run under `dir/runs` once its status.json names it.
fn run_pid(dir: &std::path::Path, secs: u64) -> i32 {
    let until = Instant::now() + Duration::from_secs(secs);
    loop {
        let runs = std::fs::read_dir(dir.join("runs")).into_iter().flatten().flatten();
        for r in runs.filter(|r| r.path().is_dir()) {
            let status = std::fs::read_to_string(r.path().join("status.json")).unwrap_or_default();
            if let Some(pid) = serde_json::from_str::<serde_json::Value>(&status).ok().and_then(|v| v["pid"].as_i64()) {
                return pid as i32;
            }
        }
        assert!(Instant::now() < until, "no run with a pid under {}", dir.display());
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// A TUI build ended by a hang-up exits 130 (a signal ended it), as headless does: at once with
/// `on_hangup = "abort"`; with "continue" the build goes on, and a later SIGTERM aborts it.
#[test]
fn a_hung_up_tui_build_exits_130_when_a_signal_ends_it() {
    if !tmux_available() {
        return;
    }
    let root = env!("CARGO_MANIFEST_DIR");
    for (policy, then_term) in [("abort", false), ("continue", true)] {
        let dir = std::env::temp_dir().join(format!("mamstm-tmux-hup-{policy}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let _guard = HostGuard(dir.clone());
        let cfg = std::fs::read_to_string(format!("{root}/config/mamstm.toml")).unwrap();
        let cfg = cfg.replace("on_hangup = \"continue\"", &format!("on_hangup = \"{policy}\""));
        std::fs::write(dir.join("cfg.toml"), cfg).unwrap();
        let tmux = Tmux::shell_in(&format!("hup-{policy}"), &dir, (100, 30));
        let cmd = format!(
            "{} build {root}/docs/structures/ring.toml --input {root}/input.json --config cfg.toml; echo EXIT=$?",
            env!("CARGO_BIN_EXE_mamstm")
        );
        tmux.keys(&[&cmd, "Enter"]);
        tmux.wait_for("Build:", 20);
        let pid = run_pid(&dir, 10);
        // SAFETY: signalling the process this test started.
        unsafe { libc::kill(pid, libc::SIGHUP) };
        if then_term {
            // Going on headless: the terminal is back, the build still running.
            tmux.wait_for("READY$", 10);
            std::thread::sleep(Duration::from_millis(500));
            assert!(
                std::path::Path::new(&format!("/proc/{pid}")).exists(),
                "the build goes on after the hang-up"
            );
            // SAFETY: as above.
            unsafe { libc::kill(pid, libc::SIGTERM) };
        }
        let pane = tmux.wait_for("EXIT=1", 20);
        assert!(pane.contains("EXIT=130"), "{policy}: {pane}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Issue 30 §1: one goal, `--laps 0`, in the TUI: once the goal is reached the run waits (it does
/// not lap in place), and `x` `y` aborts it at once; `q` then leaves with 0.
#[test]
fn one_goal_until_stopped_waits_and_aborts_in_tmux() {
    if !tmux_available() {
        return;
    }
    let root = env!("CARGO_MANIFEST_DIR");
    let dir = std::env::temp_dir().join(format!("mamstm-tmux-idle-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("g1.toml"), "goals_nm = [[1.5, 0.0]]\n").unwrap();
    let tmux = Tmux::shell_in("idle", &dir, (120, 40));
    let cmd = format!(
        "{} run --goals g1.toml --laps 0 --fast --input {root}/input.json --config {root}/config/mamstm.toml; echo EXIT=$?",
        env!("CARGO_BIN_EXE_mamstm")
    );
    tmux.keys(&[&cmd, "Enter"]);
    tmux.wait_for("every goal is reached", 60);
    let events = || {
        let runs = std::fs::read_dir(dir.join("runs")).unwrap();
        let run = runs.flatten().find(|e| e.path().is_dir()).expect("a run directory");
        std::fs::metadata(run.path().join("events.jsonl")).map(|m| m.len()).unwrap_or(0)
    };
    let before = events();
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(events(), before, "events.jsonl grows while the run waits");
    tmux.keys(&["x"]);
    tmux.wait_for("Abort the run?", 5);
    tmux.keys(&["y"]);
    tmux.wait_for("instrument in the safe state", 5);
    tmux.keys(&["q"]);
    tmux.wait_for("EXIT=0", 10);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 28 §18: a TUI run ended by SIGTERM or by a SIGINT from outside (`kill -INT`, not a typed
/// Ctrl-C, which is a key) says it was interrupted: exit 130, as headless.
#[test]
fn a_tui_run_ended_by_sigterm_or_sigint_exits_130() {
    if !tmux_available() {
        return;
    }
    let root = env!("CARGO_MANIFEST_DIR");
    for (name, sig) in [("term", libc::SIGTERM), ("int", libc::SIGINT)] {
        let dir = std::env::temp_dir().join(format!("mamstm-tmux-sig{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let _guard = HostGuard(dir.clone());
        let tmux = Tmux::shell_in(&format!("sig{name}"), &dir, (100, 30));
        let cmd = format!(
            "{} run --input {root}/input.json --runs-dir runs; echo EXIT=$?",
            env!("CARGO_BIN_EXE_mamstm")
        );
        tmux.keys(&[&cmd, "Enter"]);
        let pid = run_pid(&dir, 20);
        tmux.wait_for("running", 20);
        // SAFETY: signalling the process this test started.
        unsafe { libc::kill(pid, sig) };
        let pane = tmux.wait_for("EXIT=1", 20);
        assert!(pane.contains("EXIT=130"), "{name}: {pane}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
