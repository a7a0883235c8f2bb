//! The second hostile pass over the binary: config values of the simulated instrument and the
//! imaging frame, files that never end, the sim-server's moves and its request record. Each case
//! failed before its fix (panicked, hung, or grew without bound).
#[cfg(unix)] // the process-spawning tests are Unix-only
use crate::spawn_common::{Retry, wait_within};

use crate::journal_common::*;
use crate::spawn_common::output_within;
use std::path::Path;
use std::process::Output;
#[cfg(unix)]
use std::process::Stdio;
use std::time::Duration;

/// `mamstm check` with the repository's input.json and a config of `toml`.
fn check_with(dir: &Path, toml: &str) -> Output {
    let input = small_input(dir);
    let cfg = config(dir, toml);
    let mut c = bin();
    c.current_dir(dir).args(["check", "--input"]).arg(&input).arg("--config").arg(&cfg);
    output_within(c, Duration::from_secs(60))
}

/// A short headless run with a config of `toml`.
fn run_with(dir: &Path, toml: &str) -> Output {
    let input = small_input(dir);
    let cfg = config(dir, toml);
    let mut c = bin();
    c.current_dir(dir)
        .args(["run", "--headless", "--fast", "--max-steps", "3", "--input"])
        .arg(&input)
        .arg("--config")
        .arg(&cfg);
    output_within(c, Duration::from_secs(120))
}

// ---------------------------------------------------------------------------------------------
// [instrument.sim] and [imaging]

#[test]
fn non_finite_or_negative_simulator_values_are_refused_naming_the_key() {
    // noise_pm = nan used to pass check and panic the session in the renderer ("finite σ").
    for (toml, key) in [
        ("[instrument.sim]\nnoise_pm = nan\n", "instrument.sim.noise_pm"),
        ("[instrument.sim]\nline_noise_pm = nan\n", "instrument.sim.line_noise_pm"),
        ("[instrument.sim]\nnoise_pm = -5.0\n", "instrument.sim.noise_pm"),
        ("[instrument.sim]\ntilt_pm_per_nm = [nan, 0.0]\n", "instrument.sim.tilt_pm_per_nm"),
        ("[instrument.sim]\ndrift_nm_per_min = [inf, 0.0]\n", "instrument.sim.drift_nm_per_min"),
        ("[instrument.sim]\nreferences_nm = [[nan, 0.0]]\n", "instrument.sim.references_nm"),
        ("[instrument.sim]\nline_time_s = 1e9\n", "instrument.sim.line_time_s"),
        ("[instrument.sim]\nline_time_s = -1.0\n", "instrument.sim.line_time_s"),
    ] {
        let t = tempfile::tempdir().unwrap();
        let e = one_error_line(&check_with(t.path(), toml));
        assert!(e.contains(key) && e.contains("allowed"), "{toml}: {e}");
    }
    let t = tempfile::tempdir().unwrap();
    let o = run_with(t.path(), "[instrument.sim]\nnoise_pm = nan\n");
    let e = one_error_line(&o);
    assert!(e.contains("instrument.sim.noise_pm"), "{e}");
    assert!(!t.path().join("runs").exists(), "a run directory was created");
}

#[test]
fn an_imaging_frame_smaller_than_a_moiety_could_need_is_refused_not_hung() {
    // frame_nm = 1e-9 passed check; the search along a drag path then took len / (0.8 nm × 1e-9)
    // frames: the run hung.
    let t = tempfile::tempdir().unwrap();
    let e = one_error_line(&check_with(t.path(), "[imaging]\nframe_nm = 1e-9\n"));
    assert!(e.contains("imaging.frame_nm") && e.contains("allowed"), "{e}");
    let e = one_error_line(&run_with(t.path(), "[imaging]\nframe_nm = 1e-9\n"));
    assert!(e.contains("imaging.frame_nm"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Goals files

#[test]
fn goals_that_are_not_finite_or_outside_the_area_are_refused_naming_the_file() {
    // goals_nm = [[nan, 0]] ran, counted the goal as reached and exited 0 ("all goals
    // reached"); a goal at 100 nm (area ±20 nm) was chased with moves the envelope refused.
    for (goals, what) in [
        ("goals_nm = [[nan, 0.0]]\n", "goal 1"),
        ("goals_nm = [[1.0, 0.0], [100.0, 0.0]]\n", "goal 2"),
        ("[[moiety]]\nposition_nm = [0.0, inf]\ngoals_nm = [[1.0, 0.0]]\n", "position"),
        ("goals_nm = [[1.0, 0.0]]\nreference_nm = [nan, 0.0]\n", "reference_nm"),
    ] {
        let t = tempfile::tempdir().unwrap();
        let input = small_input(t.path());
        let g = t.path().join("goals.toml");
        std::fs::write(&g, goals).unwrap();
        let mut c = bin();
        c.current_dir(t.path())
            .args(["run", "--headless", "--fast", "--max-steps", "3", "--input"])
            .arg(&input)
            .arg("--goals")
            .arg(&g);
        let e = one_error_line(&output_within(c, Duration::from_secs(60)));
        assert!(
            e.contains("goals.toml") && e.contains(what) && e.contains("safety.area_nm"),
            "{goals}: {e}"
        );
        assert!(!t.path().join("runs").exists(), "{goals}: a run directory was created");
    }
}

// ---------------------------------------------------------------------------------------------
// Files that never end

#[cfg(unix)]
#[test]
fn an_endless_file_is_refused_not_read_until_memory_runs_out() {
    // /dev/zero as a file argument used to be read into memory until the process was killed.
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["check".into(), "--input".into(), "/dev/zero".into()], "/dev/zero"),
        (
            vec![
                "check".into(),
                "--input".into(),
                input.display().to_string(),
                "--config".into(),
                "/dev/zero".into(),
            ],
            "/dev/zero",
        ),
        (
            vec![
                "run".into(),
                "--headless".into(),
                "--input".into(),
                input.display().to_string(),
                "--goals".into(),
                "/dev/zero".into(),
            ],
            "/dev/zero",
        ),
        (vec!["detect".into(), "/dev/zero".into()], "/dev/zero"),
    ];
    for (args, name) in cases {
        let mut c = bin();
        c.current_dir(t.path()).args(&args);
        let o = output_within(c, Duration::from_secs(60));
        let e = one_error_line(&o);
        assert!(e.contains(name) && e.contains("not a regular file"), "{args:?}: {e}");
    }
}

// ---------------------------------------------------------------------------------------------
// mamstm mask

/// `mamstm mask` in `dir` with the repository's input.json (no config: the defaults).
fn mask(dir: &Path, args: &[&str]) -> Output {
    let input = small_input(dir);
    let mut c = bin();
    c.current_dir(dir).args(["mask", "--input"]).arg(&input).args(args);
    output_within(c, Duration::from_secs(120))
}

#[test]
fn an_unwritable_mask_output_is_refused_before_the_sweep_not_after() {
    // --out naming a file ran the whole sweep (hours on an instrument), then failed to write it.
    let t = tempfile::tempdir().unwrap();
    let file = t.path().join("taken");
    std::fs::write(&file, "x").unwrap();
    let o = mask(t.path(), &["--out", file.to_str().unwrap()]);
    let e = one_error_line(&o);
    assert!(e.contains("--out") && e.contains("taken"), "{e}");
    assert!(!String::from_utf8_lossy(&o.stdout).contains("v_mV"), "the sweep ran: {e}");
}

#[test]
fn a_drag_length_beyond_the_allowed_area_is_refused_in_one_line() {
    // --d-lat 1e9 placed the simulated moiety at -5e8 nm, far outside the 40 nm area, ran a
    // sweep of nothing and wrote a mask of 187 "not measured" pairs.
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("m");
    for d in ["1e9", "40", "nan", "0"] {
        let o = mask(t.path(), &["--d-lat", d, "--out", out.to_str().unwrap()]);
        let e = one_error_line(&o);
        assert!(e.contains("d_lat") && e.contains("allowed"), "--d-lat {d}: {e}");
        assert!(!out.join("mask.json").exists(), "--d-lat {d}: a mask was written");
    }
}

// ---------------------------------------------------------------------------------------------
// A reader that went away (`mamstm runs | head -1`)

/// Runs mamstm with stdout (and, with `both`, stderr) a pipe whose reader has gone.
#[cfg(unix)]
fn with_closed_pipes(dir: &Path, args: &[&str], both: bool) -> std::process::ExitStatus {
    let mut c = bin();
    c.current_dir(dir).args(args).stdout(Stdio::piped());
    c.stderr(if both { Stdio::piped() } else { Stdio::null() });
    let mut child = c.spawn_retry().unwrap();
    drop(child.stdout.take());
    drop(child.stderr.take());
    wait_within(&mut child, Duration::from_secs(120), &format!("{args:?}"))
}

#[cfg(unix)]
#[test]
fn a_closed_output_pipe_ends_a_command_quietly_not_with_a_panic() {
    // `mamstm runs | head -0` panicked ("failed printing to stdout: Broken pipe", exit 101), and
    // so did check, check --explain, detect and mask; mask's progress on a closed stderr
    // panicked mid-sweep, before anything was written.
    use std::os::unix::process::ExitStatusExt;
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    std::fs::create_dir(t.path().join("runs")).unwrap();
    let scan = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/scans/A151216.123306-02602.sxm");
    let i = input.to_str().unwrap();
    for args in [
        vec!["runs"],
        vec!["check", "--input", i],
        vec!["check", "--explain"],
        vec!["detect", scan, "--input", i],
    ] {
        let s = with_closed_pipes(t.path(), &args, false);
        assert!(s.success() || s.signal() == Some(libc::SIGPIPE), "{args:?}: {s:?}");
    }
    let out = t.path().join("m");
    let s = with_closed_pipes(t.path(), &["mask", "--input", i, "--out", out.to_str().unwrap()], true);
    assert!(s.success(), "mask: {s:?}");
    assert!(out.join("mask.json").exists(), "the sweep was lost");
}

/// A full stdout (`> /dev/full`) or a pipe closed under a command that ignores SIGPIPE (build):
/// one error line and exit 1, never a panic's message and 101 (hostile pass, stop 27).
#[cfg(target_os = "linux")]
#[test]
fn a_full_stdout_is_one_error_line_not_a_panic() {
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    std::fs::create_dir(t.path().join("runs")).unwrap();
    let i = input.to_str().unwrap();
    let ring = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/structures/ring.toml");
    let build = ["build", ring, "--headless", "--fast", "--max-steps", "2", "--input", i, "--runs-dir", "b"];
    for args in [&["runs"][..], &["check", "--input", i], &build] {
        let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
        let o = bin().current_dir(t.path()).args(args).stdout(full).output_retry().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        let last = err.lines().last().unwrap_or("");
        assert!(
            last.starts_with("error: cannot write to stdout: No space left on device"),
            "{args:?}: {err}"
        );
    }
}

#[cfg(unix)]
#[test]
fn a_closed_output_pipe_neither_kills_the_sim_server_nor_leaves_attach_json_running() {
    // sim-server panicked on its "listening on" line (the simulated instrument gone);
    // `attach --json` ignored its write errors and followed the run for ever; `ctl` panicked.
    use std::os::unix::process::ExitStatusExt;
    let t = tempfile::tempdir().unwrap();
    let mut c = bin();
    c.current_dir(t.path())
        .args(["sim-server", "--port", "0", "--ports", "1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null());
    let mut server = c.spawn_retry().unwrap();
    drop(server.stdout.take());
    std::thread::sleep(Duration::from_millis(1500));
    let alive = server.try_wait().unwrap();
    let _ = server.kill();
    let _ = server.wait();
    assert_eq!(alive, None, "the sim-server died: {alive:?}");

    let input = small_input(t.path());
    let runs = t.path().join("runs");
    let (i, r) = (input.to_str().unwrap(), runs.to_str().unwrap());
    let o = mamstm(t.path(), &["run", "--detach", "--input", i, "--runs-dir", r]);
    assert!(o.status.success(), "{}", err(&o));
    let run = only_run(&runs);
    let run_s = run.to_str().unwrap();
    let s = with_closed_pipes(t.path(), &["ctl", run_s, "status"], false);
    let json = with_closed_pipes(t.path(), &["attach", "--json", run_s], false);
    let _ = mamstm(t.path(), &["ctl", run_s, "abort"]);
    assert!(s.success() || s.signal() == Some(libc::SIGPIPE), "ctl: {s:?}");
    assert!(json.code().is_some(), "attach --json: {json:?}");
}

// ---------------------------------------------------------------------------------------------
// The TUI in a real terminal (tmux)

#[cfg(unix)]
mod tui {
    use super::*;

    use crate::tmux_common::{Tmux, tmux_available};

    #[test]
    fn pasted_text_is_not_typed_as_keys() {
        // A paste of "hello qy world" into the TUI used to arrive as keystrokes: q asked to
        // quit, y confirmed, and the run was aborted (x … y, g, m, Enter would abort, edit goals,
        // switch the mode just the same).
        if !tmux_available() {
            return;
        }
        let t = tempfile::tempdir().unwrap();
        let input = small_input(t.path());
        let tmux = Tmux {
            socket: format!("mamstm-paste-{}", std::process::id()),
        };
        let cmd = format!(
            "cd {} && {} run --max-steps 100000 --input {}; echo EXIT=$?; sleep 60",
            t.path().display(),
            env!("CARGO_BIN_EXE_mamstm"),
            input.display()
        );
        assert!(
            tmux.run(&["new-session", "-d", "-s", "t", "-x", "120", "-y", "40", &cmd])
                .status
                .success()
        );
        tmux.wait_for("status running", 20);
        assert!(tmux.run(&["set-buffer", "hello qy world, x y g m"]).status.success());
        // -p: bracketed, as a terminal pastes when the program asked for it.
        assert!(tmux.run(&["paste-buffer", "-p", "-t", "t"]).status.success());
        std::thread::sleep(Duration::from_millis(1500));
        let pane = tmux.pane();
        assert!(pane.contains("status running") && !pane.contains("EXIT="), "the paste acted:\n{pane}");
        let run = only_run(&t.path().join("runs"));
        assert_eq!(status_state(&run), "running");
        // Typed keys still work: q, y quits (the run is aborted).
        assert!(tmux.run(&["send-keys", "-t", "t", "q"]).status.success());
        tmux.wait_for("Quit?", 5);
        assert!(tmux.run(&["send-keys", "-t", "t", "y"]).status.success());
        tmux.wait_for("EXIT=", 20);
    }

    #[test]
    fn sigint_from_outside_aborts_the_tui_safely_and_restores_the_terminal() {
        // In raw mode Ctrl-C is a key, so the TUI installed no SIGINT handler on Unix: a
        // `kill -INT` (a script, `timeout -s INT`) took the default action — the terminal left
        // in raw mode on the alternate screen, status.json "running", no safe state.
        if !tmux_available() {
            return;
        }
        let t = tempfile::tempdir().unwrap();
        let input = small_input(t.path());
        let tmux = Tmux {
            socket: format!("mamstm-sigint-{}", std::process::id()),
        };
        let shell = "env -i PATH=/usr/bin:/bin TERM=xterm-256color PS1='READY$ ' bash --norc --noprofile";
        assert!(
            tmux.run(&["new-session", "-d", "-s", "t", "-x", "120", "-y", "40", shell])
                .status
                .success()
        );
        tmux.wait_for("READY$", 10);
        let cmd = format!(
            "cd {} && {} run --max-steps 100000 --input {}; echo EXIT=$((1000 + $?))",
            t.path().display(),
            env!("CARGO_BIN_EXE_mamstm"),
            input.display()
        );
        assert!(tmux.run(&["send-keys", "-t", "t", &cmd, "Enter"]).status.success());
        tmux.wait_for("status running", 20);
        let run = only_run(&t.path().join("runs"));
        let holder: serde_json::Value = serde_json::from_slice(&std::fs::read(run.join("run.lock.holder")).unwrap()).unwrap();
        let pid = holder["pid"].as_i64().unwrap() as i32;
        // SAFETY: kill(2) on the run's own process.
        assert_eq!(unsafe { libc::kill(pid, libc::SIGINT) }, 0);
        let pane = tmux.wait_for("EXIT=1", 20);
        // A signal's abort exits 130, as headless does (a user's q or x exits 0).
        assert!(pane.contains("EXIT=1130"), "exit code 130:\n{pane}");
        let alt = tmux.run(&["display-message", "-p", "-t", "t", "#{alternate_on}"]);
        assert_eq!(String::from_utf8_lossy(&alt.stdout).trim(), "0", "left the alternate screen");
        assert_eq!(status_state(&run), "aborted");
    }
}

// ---------------------------------------------------------------------------------------------
// sim-server

mod server {
    use mamstm::instrument::nanonis::codec::{Reader, decode_header, request_frame};
    use mamstm::instrument::nanonis::commands::Command;
    use mamstm::instrument::nanonis::dialect::Dialect;
    use mamstm::instrument::nanonis::server::{RECORD_KEEP, SimServer, default_sim};
    use std::time::Duration;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    use tokio::net::TcpStream;

    async fn server() -> SimServer {
        let channels = Dialect::default();
        SimServer::start("127.0.0.1".parse().unwrap(), &[0], default_sim(3), channels, None)
            .await
            .unwrap()
    }

    /// Reads one reply and returns its error description (None: success).
    async fn reply_error(s: &mut TcpStream, name: &str) -> Option<String> {
        let mut h = [0u8; 40];
        tokio::time::timeout(Duration::from_secs(10), s.read_exact(&mut h))
            .await
            .expect("a reply, not a dropped or stalled connection")
            .expect("a reply, not a dropped connection");
        let header = decode_header(&h, 64 << 20).unwrap();
        assert_eq!(header.name, name);
        let mut b = vec![0u8; header.body_size];
        s.read_exact(&mut b).await.unwrap();
        // Every command used here returns nothing before its error section.
        Reader::new(&b).error_section().unwrap()
    }

    async fn call(s: &mut TcpStream, cmd: &Command) -> Option<String> {
        s.write_all(&request_frame(cmd.name(), &cmd.body())).await.unwrap();
        reply_error(s, cmd.name()).await
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_move_that_would_never_end_is_refused_and_the_connection_lives() {
        let server = server().await;
        let mut s = TcpStream::connect(server.addrs()[0]).await.unwrap();
        // A speed of 1e-38 m/s, then a waiting 1 nm move: 1e29 s used to panic a worker
        // (Duration from too big a float) and drop the connection; so did a target at 1e300 m.
        let slow = Command::FolMeSpeedSet { speed_m_s: 1e-38, custom: 1 };
        assert_eq!(call(&mut s, &slow).await, None);
        let step = Command::FolMeXYPosSet {
            x_m: 1e-9,
            y_m: 0.0,
            wait: 1,
        };
        let e = call(&mut s, &step).await.expect("an error reply");
        assert!(e.contains("would take"), "{e}");
        let normal = Command::FolMeSpeedSet { speed_m_s: 2e-8, custom: 1 };
        assert_eq!(call(&mut s, &normal).await, None);
        let far = Command::FolMeXYPosSet {
            x_m: 1e300,
            y_m: 0.0,
            wait: 1,
        };
        let e = call(&mut s, &far).await.expect("an error reply");
        assert!(e.contains("would take"), "{e}");
        // The tip did not start towards either target: a short move still arrives at once.
        let home = Command::FolMeXYPosSet {
            x_m: 1e-10,
            y_m: 0.0,
            wait: 1,
        };
        assert_eq!(call(&mut s, &home).await, None);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn the_request_record_keeps_only_the_most_recent_requests() {
        // Every request used to be kept in memory for the server's life: a client polling
        // Bias.Get grew the server by ~100 bytes a request (167 MB in 15 s of polling).
        // The bound the server keeps is RECORD_KEEP; a hundredth of it is tried here (under wine
        // each round trip costs ~0.6 ms, and 100 500 of them took a minute).
        let server = server().await;
        let keep = RECORD_KEEP / 100;
        server.handle().keep_records(keep);
        let mut s = TcpStream::connect(server.addrs()[0]).await.unwrap();
        let n = keep + 500;
        let get = request_frame("Bias.Get", &[]);
        let batch = 500;
        let mut reply = [0u8; 40 + 4 + 8];
        for _ in 0..n / batch {
            s.write_all(&get.repeat(batch)).await.unwrap();
            for _ in 0..batch {
                s.read_exact(&mut reply).await.unwrap();
            }
        }
        let set = Command::BiasSet { v: 0.25 };
        assert_eq!(call(&mut s, &set).await, None);
        let recs = server.handle().records();
        assert_eq!(recs.len(), keep);
        assert_eq!(recs.last().unwrap().name, "Bias.Set", "the newest request is kept");
    }
}
