//! The third hostile pass (issue 28), through the binary: run directories are untrusted. Links
//! planted at a run directory's fixed names, runs directories other users can write, a control
//! socket that leads to another run. Each case failed before its fix (wrote through the link,
//! accepted the directory, answered for the wrong run).
#![cfg(unix)]

use crate::attach_common;
use crate::journal_common;

use crate::spawn_common::output_within;
use journal_common::{bin, mamstm, one_error_line, small_input};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A short finished headless run under `dir/runs`: its directory.
fn short_run(dir: &Path) -> PathBuf {
    let input = small_input(dir);
    let o = mamstm(
        dir,
        &[
            "run",
            "--headless",
            "--fast",
            "--max-steps",
            "3",
            "--runs-dir",
            "runs",
            "--input",
            input.to_str().unwrap(),
        ],
    );
    assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stderr));
    journal_common::only_run(&dir.join("runs"))
}

/// A copy of a run directory's regular files (as `cp -a` would make it, less the socket). The
/// run may be live: a file it replaced or pruned between the listing and the copy is skipped.
fn copy_run(from: &Path, to: &Path) {
    std::fs::create_dir(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let t = e.file_type().unwrap();
        if t.is_file() {
            match std::fs::copy(e.path(), to.join(e.file_name())) {
                Err(err) if err.kind() == std::io::ErrorKind::NotFound => {}
                r => {
                    r.unwrap();
                }
            }
        } else if t.is_dir() {
            copy_run(&e.path(), &to.join(e.file_name()));
        }
    }
}

/// `run --resume RUN --headless`, at most three more steps.
fn resume(dir: &Path, run: &Path) -> std::process::Output {
    let mut c = bin();
    c.current_dir(dir)
        .args(["run", "--headless", "--fast", "--max-steps", "6", "--resume"])
        .arg(run);
    output_within(c, Duration::from_secs(120))
}

#[test]
fn a_link_at_any_fixed_name_is_refused_and_nothing_outside_is_written() {
    // `ln -s /some/file tar1/run.lock; mamstm run --resume tar1` emptied /some/file and wrote
    // the lock's JSON into it; events.jsonl and journal.jsonl as links were appended to.
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    let precious = t.path().join("precious.txt");
    for name in [
        "run.lock",
        "events.jsonl",
        "journal.jsonl",
        "status.json",
        "plan.json",
        "checkpoint.json",
        "run.lock.holder",
    ] {
        std::fs::write(&precious, b"keep me\n").unwrap();
        let copy = t.path().join(format!("copy-{name}"));
        copy_run(&run, &copy);
        // A link to the copy's own file (so every read still parses) and, for the lock, to a file
        // outside: neither may be written through.
        let target = if name == "run.lock" {
            precious.clone()
        } else {
            t.path().join(format!("{name}.real"))
        };
        if name == "run.lock" {
            std::fs::remove_file(copy.join(name)).unwrap();
        } else {
            std::fs::rename(copy.join(name), &target).unwrap();
        }
        let before = std::fs::read(&target).unwrap();
        std::os::unix::fs::symlink(&target, copy.join(name)).unwrap();
        let o = resume(t.path(), &copy);
        let e = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(std::fs::read(&target).unwrap(), before, "{name}: written through the link: {e}");
        if name == "run.lock.holder" {
            // A copy of the holder line, replaced (never written through) by the rename.
            assert!(
                std::fs::symlink_metadata(copy.join(name)).unwrap().is_file(),
                "{name}: the link is replaced by a file"
            );
            continue;
        }
        // A resume says what it resumes, then the one error.
        assert_eq!(o.status.code(), Some(1), "{name}: {e}");
        let line = e.trim_end().lines().last().unwrap_or_default();
        assert!(
            line.starts_with("error: ") && line.contains(name) && line.contains("symbolic link"),
            "{name}: {e}"
        );
        assert!(!e.contains("panicked"), "{e}");
    }
    assert_eq!(std::fs::read(&precious).unwrap(), b"keep me\n");
}

#[test]
fn host_log_as_a_link_is_refused_under_detach() {
    // `--resume … --detach` with host.log a link appended the host's lines to the target.
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    let outside = t.path().join("outside.log");
    std::fs::write(&outside, b"mine\n").unwrap();
    std::os::unix::fs::symlink(&outside, run.join("host.log")).unwrap();
    let mut c = bin();
    c.current_dir(t.path())
        .args(["run", "--detach", "--fast", "--max-steps", "4", "--runs-dir", "runs", "--resume"])
        .arg(&run);
    let o = output_within(c, Duration::from_secs(60));
    assert_ne!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stdout));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("host.log") && e.contains("symbolic link"), "{e}");
    assert_eq!(std::fs::read(&outside).unwrap(), b"mine\n");
}

#[test]
fn a_runs_directory_others_can_write_is_refused_unless_sticky_and_mine() {
    // Another user planted mamstm.log (and a predictable temporary) in a world-writable runs
    // directory; the run wrote through them.
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    let runs = t.path().join("shared-runs");
    std::fs::create_dir(&runs).unwrap();
    let args = |runs: &Path| {
        let mut c = bin();
        c.current_dir(t.path())
            .args(["run", "--headless", "--fast", "--max-steps", "2", "--input"])
            .arg(&input)
            .arg("--runs-dir")
            .arg(runs);
        c
    };
    for mode in [0o777, 0o775] {
        std::fs::set_permissions(&runs, std::fs::Permissions::from_mode(mode)).unwrap();
        let e = one_error_line(&output_within(args(&runs), Duration::from_secs(60)));
        assert!(e.contains("shared-runs") && e.contains("other users can write"), "{mode:o}: {e}");
        assert_eq!(std::fs::read_dir(&runs).unwrap().count(), 0, "{mode:o}: a run directory was made");
    }
    std::fs::set_permissions(&runs, std::fs::Permissions::from_mode(0o1777)).unwrap();
    let o = output_within(args(&runs), Duration::from_secs(60));
    assert_eq!(o.status.code(), Some(3), "sticky and mine: {}", String::from_utf8_lossy(&o.stderr));
    // A run directory made writable by others is refused at resume.
    let run = journal_common::only_run(&runs);
    std::fs::set_permissions(&runs, std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::set_permissions(&run, std::fs::Permissions::from_mode(0o777)).unwrap();
    let e = one_error_line(&resume(t.path(), &run));
    assert!(e.contains("run directory") && e.contains("other users can write"), "{e}");
}

#[test]
fn a_socket_that_leads_to_another_run_is_refused() {
    // A control.sock linked to another run's socket made `ctl … abort` abort that run and `runs`
    // show a finished run as attachable.
    let a = attach_common::Run::detach(&["--fast", "--max-steps", "100000"]);
    a.wait_journalled(1, 60);
    let runs = a.dir.path().join("runs");
    for (i, how) in ["symlink", "hard link"].into_iter().enumerate() {
        let b = runs.join(format!("20990101T00000{i}Z-beef"));
        copy_run(&a.path(), &b);
        let _ = std::fs::remove_file(b.join("control.sock"));
        if how == "symlink" {
            std::os::unix::fs::symlink(a.path().join("control.sock"), b.join("control.sock")).unwrap();
        } else {
            std::fs::hard_link(a.path().join("control.sock"), b.join("control.sock")).unwrap();
        }
        let bid = b.file_name().unwrap().to_str().unwrap().to_string();
        // `status` may say what the copy's own files tell; it must not report the other run.
        let o = a.mamstm(&["ctl", &bid, "status"]);
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(!out.contains(&a.id), "{how} status answered for the other run: {out}");
        let o = a.mamstm(&["ctl", &bid, "abort"]);
        assert_ne!(o.status.code(), Some(0), "{how} abort: {}", String::from_utf8_lossy(&o.stdout));
        let e = String::from_utf8_lossy(&o.stderr);
        // A link is not even connected to (the run is then said to have crashed); a hard link
        // connects and is refused by the greeting.
        if how == "hard link" {
            assert!(e.contains("answers as run") && e.contains(&a.id), "{how} abort: {e}");
        }
        assert!(a.host_alive(), "{how}: the other run was aborted");
        let listing = String::from_utf8_lossy(&a.mamstm(&["runs"]).stdout).into_owned();
        let row = listing.lines().find(|l| l.contains(&bid)).unwrap_or_else(|| panic!("{listing}"));
        assert!(!row.trim_end().ends_with("yes"), "{how}: shown attachable: {row}");
        let own = listing.lines().find(|l| l.contains(&a.id)).unwrap_or_else(|| panic!("{listing}"));
        assert!(own.trim_end().ends_with("yes"), "the run itself is attachable: {own}");
    }
    let o = a.ctl("abort");
    assert_eq!(
        o.status.code(),
        Some(0),
        "the run itself still answers: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

// ---------------------------------------------------------------------------------------------
// Panics, aborts and wrong output (issue 28 §12–§15)

#[test]
fn a_scatter_that_cannot_fit_is_refused_before_anything_is_allocated() {
    // `--scatter 18446744073709551615` panicked (capacity overflow), `2147483648` aborted
    // allocating 64 GiB.
    let t = tempfile::tempdir().unwrap();
    let ring = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/structures/ring.toml");
    small_input(t.path());
    for n in ["18446744073709551615", "2147483648", "100000"] {
        let mut c = bin();
        c.current_dir(t.path())
            .args(["build", ring, "--headless", "--runs-dir", "runs", "--scatter", n]);
        let e = one_error_line(&output_within(c, Duration::from_secs(60)));
        assert!(e.contains("--scatter") && e.contains("at most"), "{n}: {e}");
    }
}

#[test]
fn speeds_that_make_endless_durations_are_refused_naming_the_key() {
    // lateral.speed_nm_s = 1e-300 passed check and panicked the run (Duration overflow).
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&input).unwrap()).unwrap();
    v["lateral"]["speed_nm_s"] = 1e-300.into();
    std::fs::write(&input, v.to_string()).unwrap();
    let e = one_error_line(&mamstm(t.path(), &["check", "--input", input.to_str().unwrap()]));
    assert!(e.contains("lateral.speed_nm_s") && e.contains("0.01 … 50"), "{e}");
    let input = small_input(t.path());
    for (table, key) in [
        ("[instrument.nanonis]", "instrument.nanonis.move_speed_nm_s"),
        ("[instrument.createc]", "instrument.createc.move_speed_nm_s"),
    ] {
        let cfg = journal_common::config(t.path(), &format!("{table}\nmove_speed_nm_s = 1e-300\n"));
        let e = one_error_line(&mamstm(
            t.path(),
            &["check", "--input", input.to_str().unwrap(), "--config", cfg.to_str().unwrap()],
        ));
        assert!(e.contains(key) && e.contains("0.1 … 1000"), "{e}");
    }
    let e = one_error_line(&mamstm(t.path(), &["bench", "--input", input.to_str().unwrap(), "--side", "1e300"]));
    assert!(e.contains("--side") && e.contains("0.5 … 100"), "{e}");
}

#[test]
fn a_mask_sweep_that_cannot_tell_a_move_from_noise_is_refused() {
    // `mask --d-lat 1e-300` "moved" in 153 of 170 drags, 0 mV included.
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    for (args, what) in [
        (vec!["--d-lat", "1e-300"], "d_lat × moved fraction"),
        (vec!["--repeats", "4294967295"], "--repeats"),
    ] {
        let mut a = vec!["mask", "--input", input.to_str().unwrap(), "--out", "m"];
        a.extend(args);
        let e = one_error_line(&mamstm(t.path(), &a));
        assert!(e.contains(what) && e.contains("allowed"), "{e}");
    }
}

#[test]
fn detect_bench_at_the_last_seed_still_scores_every_scene() {
    // `--seed 18446744073709551615` reported precision/recall/F1 1.000 from zero scenes.
    let t = tempfile::tempdir().unwrap();
    let o = mamstm(t.path(), &["detect-bench", "--quick", "--json", "--seed", "18446744073709551615"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for r in v["rows"].as_array().unwrap() {
        let seen = r["tp"].as_u64().unwrap() + r["fn"].as_u64().unwrap();
        assert!(seen > 0, "a row scored no adsorbate: {r}");
    }
}

#[test]
fn a_png_that_cannot_be_written_is_an_error() {
    // `detect --png /dev/full` exited 0 with a 0-byte PNG (the writer was dropped unflushed).
    let t = tempfile::tempdir().unwrap();
    let scan = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/scans");
    let any = std::fs::read_dir(scan)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "sxm" || x == "dat"))
        .expect("a scan in tests/data/scans");
    let o = mamstm(t.path(), &["detect", any.to_str().unwrap(), "--atoms", "--png", "/dev/full"]);
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stdout));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("/dev/full"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Clients that misbehave (issue 28 §8, §9)

/// Open descriptors of a process.
fn fds(pid: i32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count())
}

/// Resident memory of a process, KiB.
fn rss_kib(pid: i32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

#[test]
fn watchers_that_leave_give_their_descriptors_back_and_the_host_has_a_client_limit() {
    // `attach ID --json | head -1` thirty times on a paused run took the host from 16 to 54
    // descriptors, kept until the next write.
    let run = attach_common::Run::detach(&["--fast", "--max-steps", "100000"]);
    run.wait_journalled(1, 60);
    assert_eq!(run.ctl("pause").status.code(), Some(0));
    std::thread::sleep(Duration::from_millis(300));
    let before = fds(run.pid);
    for _ in 0..30 {
        let mut c = run.client();
        c.hello(true);
        c.next();
    }
    let until = std::time::Instant::now() + Duration::from_secs(10);
    while fds(run.pid) > before + 2 && std::time::Instant::now() < until {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(fds(run.pid) <= before + 2, "descriptors {before} → {}", fds(run.pid));
    // More clients than the limit at once: the extra ones are told so, the run still answers.
    let mut held = Vec::new();
    for _ in 0..mamstm::host::endpoint::MAX_CLIENTS {
        let mut c = run.client();
        c.hello(true);
        held.push(c);
    }
    let mut extra = run.client();
    let first = extra.next().expect("a refusal");
    assert!(first["error"].as_str().is_some_and(|e| e.contains("clients are connected")), "{first}");
    drop(held);
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(run.ctl("resume").status.code(), Some(0));
}

#[test]
fn a_client_that_sends_without_reading_cannot_grow_the_host() {
    // set_epsilon for 20 s took the host from 9.8 MB to 2.9 GB RSS and host.log to 96 MB.
    use std::io::Write;
    // The small input: its table is touched in full at once, so RSS measures the host alone.
    let dir = tempfile::tempdir().unwrap();
    let input = small_input(dir.path()).display().to_string();
    let args = [
        "run",
        "--detach",
        "--input",
        &input,
        "--runs-dir",
        "runs",
        "--fast",
        "--max-steps",
        "100000",
    ];
    let run = attach_common::Run::started(dir, &args);
    run.wait_journalled(1, 60);
    std::thread::sleep(Duration::from_millis(500));
    let before = rss_kib(run.pid);
    let c = run.client();
    let mut s = c.stream.try_clone().unwrap();
    s.set_write_timeout(Some(Duration::from_millis(100))).unwrap();
    let _ = s.write_all(b"{\"hello\":{\"protocol\":1,\"watch\":true}}\n");
    let line = b"{\"command\":{\"id\":1,\"command\":{\"set_epsilon\":0.2}}}\n".repeat(64);
    let until = std::time::Instant::now() + Duration::from_secs(4);
    let mut sent = 0usize;
    while std::time::Instant::now() < until {
        if s.write_all(&line).is_ok() {
            sent += 64;
        }
    }
    let after = rss_kib(run.pid);
    let log = std::fs::metadata(run.path().join("host.log")).map_or(0, |m| m.len());
    assert!(after < before + 30 * 1024, "RSS {before} → {after} KiB after {sent} commands");
    assert!(log < 1 << 20, "host.log {log} bytes after {sent} commands");
    drop(c);
    assert_eq!(run.ctl("abort").status.code(), Some(0));
}

// ---------------------------------------------------------------------------------------------
// Outputs that overwrite (issue 28 §7)

#[test]
fn sim_server_record_never_truncates_an_existing_file() {
    let t = tempfile::tempdir().unwrap();
    let rec = t.path().join("transcript.jsonl");
    std::fs::write(&rec, b"yesterday's session\n").unwrap();
    let mut c = bin();
    c.current_dir(t.path())
        .args(["sim-server", "--port", "0", "--ports", "1", "--record"])
        .arg(&rec);
    let o = output_within(c, Duration::from_secs(30));
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--record"));
    assert_eq!(std::fs::read(&rec).unwrap(), b"yesterday's session\n");
}

#[test]
fn build_svg_never_names_a_file_the_build_reads() {
    // `--svg` could overwrite the structure file or an input through its name or a link.
    let t = tempfile::tempdir().unwrap();
    let input = small_input(t.path());
    let ring = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/structures/ring.toml")).unwrap();
    std::fs::write(t.path().join("ring.svg"), &ring).unwrap();
    std::os::unix::fs::symlink(&input, t.path().join("link.svg")).unwrap();
    std::fs::hard_link(&input, t.path().join("hard.svg")).unwrap();
    let before = std::fs::read(&input).unwrap();
    for svg in ["ring.svg", "link.svg", "hard.svg"] {
        let mut c = bin();
        c.current_dir(t.path()).args([
            "build",
            "ring.svg",
            "--headless",
            "--fast",
            "--max-steps",
            "1",
            "--runs-dir",
            "runs",
            "--svg",
            svg,
        ]);
        let e = one_error_line(&output_within(c, Duration::from_secs(60)));
        assert!(e.contains("--svg") && e.contains("a file the build reads"), "{svg}: {e}");
    }
    assert_eq!(std::fs::read(&input).unwrap(), before);
    assert_eq!(std::fs::read_to_string(t.path().join("ring.svg")).unwrap(), ring);
}

// ---------------------------------------------------------------------------------------------
// FIFOs (issue 28 §10)

/// Makes a FIFO at `p`.
fn mkfifo(p: &Path) {
    let c = std::ffi::CString::new(p.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "{}", p.display());
}

#[test]
fn fifos_given_as_files_or_planted_in_run_directories_never_hang() {
    // `--goals`, `--overview`, a structure's `inputs` and FIFOs at a run directory's fixed names
    // hung the tool — `runs` and `attach` for every user of the runs directory.
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    for name in ["journal.jsonl", "status.json", "run.lock", "events.jsonl"] {
        let copy = t.path().join("runs").join(format!("20990101T000000Z-{:04x}", name.len()));
        copy_run(&run, &copy);
        std::fs::remove_file(copy.join(name)).unwrap();
        mkfifo(&copy.join(name));
    }
    for args in [vec!["runs", "--runs-dir", "runs"], vec!["attach", "--runs-dir", "runs"]] {
        let mut c = bin();
        c.current_dir(t.path()).args(&args);
        let o = output_within(c, Duration::from_secs(60));
        assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"), "{args:?}");
    }
    mkfifo(&t.path().join("fifo"));
    for flag in ["--goals", "--overview", "--load-q"] {
        let mut c = bin();
        c.current_dir(t.path())
            .args(["run", "--headless", "--fast", "--max-steps", "1", "--runs-dir", "fresh", flag, "fifo"]);
        let e = one_error_line(&output_within(c, Duration::from_secs(60)));
        assert!(e.contains("fifo") && e.contains("not a regular file"), "{flag}: {e}");
    }
    let ring = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/structures/fig1.toml")).unwrap();
    let s = t.path().join("s.toml");
    std::fs::write(&s, ring.replace("adatom.json", "fifo")).unwrap();
    let mut c = bin();
    c.current_dir(t.path())
        .args(["build", "s.toml", "--headless", "--fast", "--runs-dir", "fresh"]);
    let e = one_error_line(&output_within(c, Duration::from_secs(60)));
    assert!(e.contains("fifo") && e.contains("not a regular file"), "{e}");
    assert!(!t.path().join("fresh").exists(), "a run directory was made");
}

// ---------------------------------------------------------------------------------------------
// Found by this stop's own hostile pass

#[test]
fn a_linked_images_directory_and_structure_copy_are_refused_and_stderr_on_a_full_disk_is_no_crash() {
    let t = tempfile::tempdir().unwrap();
    let run = short_run(t.path());
    // `images` as a link: the scans went to its target.
    let outside = t.path().join("elsewhere");
    std::fs::create_dir(&outside).unwrap();
    let _ = std::fs::remove_dir_all(run.join("images"));
    std::os::unix::fs::symlink(&outside, run.join("images")).unwrap();
    let cfg = journal_common::config(t.path(), "[journal]\nsave_images = true\n");
    let mut c = bin();
    c.current_dir(t.path())
        .args(["run", "--headless", "--fast", "--max-steps", "5", "--config"])
        .arg(&cfg)
        .arg("--resume")
        .arg(&run);
    let o = output_within(c, Duration::from_secs(120));
    assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_dir(&outside).unwrap().count(), 0, "scans written through the link");
    // The session's notes on a stderr that cannot be written: exit 3 as usual, not a panic (101).
    let input = small_input(t.path());
    let mut c = bin();
    c.current_dir(t.path())
        .args(["run", "--headless", "--fast", "--max-steps", "2", "--runs-dir", "full", "--input"])
        .arg(&input)
        .stderr(std::fs::File::options().write(true).open("/dev/full").unwrap());
    let status = c.status().unwrap();
    assert_eq!(status.code(), Some(3), "stderr on /dev/full");
    // A build's structure copy as a link is refused on resume.
    let ring = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/structures/ring.toml");
    let mut c = bin();
    c.current_dir(t.path())
        .args(["build", ring, "--headless", "--fast", "--max-steps", "2", "--runs-dir", "b"]);
    let _ = output_within(c, Duration::from_secs(120));
    let b = journal_common::only_run(&t.path().join("b"));
    let copy = b.join("structure.toml");
    std::fs::rename(&copy, t.path().join("real.toml")).unwrap();
    std::os::unix::fs::symlink(t.path().join("real.toml"), &copy).unwrap();
    let mut c = bin();
    c.current_dir(t.path())
        .args(["build", "--headless", "--fast", "--max-steps", "2", "--resume"])
        .arg(&b);
    let o = output_within(c, Duration::from_secs(60));
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("structure.toml") && e.contains("symbolic link"), "{e}");
}

#[test]
fn connections_that_never_say_hello_do_not_hold_the_clients_places() {
    // 64 connections without a hello held every place for good: `ctl abort` was refused.
    let run = attach_common::Run::detach(&["--fast", "--max-steps", "100000"]);
    run.wait_journalled(1, 60);
    let silent: Vec<_> = (0..mamstm::host::endpoint::MAX_CLIENTS)
        .map(|_| std::os::unix::net::UnixStream::connect(run.path().join("control.sock")).unwrap())
        .collect();
    std::thread::sleep(Duration::from_secs(11));
    let o = run.ctl("status");
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    drop(silent);
    assert_eq!(run.ctl("abort").status.code(), Some(0));
}

/// Issue 28 §21: a resume hint carries the `--config` it was given, and works as printed.
#[test]
fn a_resume_hint_repeats_the_config_it_was_given_and_resumes_as_printed() {
    let t = tempfile::tempdir().unwrap();
    let conf = t.path().join("conf");
    std::fs::create_dir(&conf).unwrap();
    journal_common::small_input(&conf);
    journal_common::config(&conf, "[journal]\nruns_dir = \"runs\"\n");
    let first = [
        "run",
        "--headless",
        "--fast",
        "--max-steps",
        "5",
        "--config",
        "conf/mamstm.toml",
        "--input",
        "conf/input.json",
    ];
    let o = journal_common::mamstm(t.path(), &first);
    assert_eq!(o.status.code(), Some(3), "{}", journal_common::err(&o));
    let run = journal_common::only_run(&t.path().join("runs"));
    let id = run.file_name().unwrap().to_string_lossy().into_owned();
    let o = journal_common::mamstm(t.path(), &["ctl", &id, "status", "--config", "conf/mamstm.toml"]);
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let hint = out
        .split("continue with `")
        .nth(1)
        .and_then(|s| s.split('`').next())
        .unwrap_or_else(|| panic!("no hint: {out}"));
    // The flags the run was started with (launch.json), as absolute paths.
    let abs = |p: &str| std::path::absolute(t.path().join(p)).unwrap().display().to_string();
    assert!(
        hint.starts_with("mamstm run --resume runs/")
            && hint.ends_with(&format!(" --config {} --input {}", abs("conf/mamstm.toml"), abs("conf/input.json"))),
        "{hint}"
    );
    let mut args: Vec<&str> = hint.split_whitespace().skip(1).collect();
    args.extend(["--headless", "--fast", "--max-steps", "8"]);
    let o = journal_common::mamstm(t.path(), &args);
    assert_eq!(o.status.code(), Some(3), "{}", journal_common::err(&o));
    let recs = journal_common::records(&run);
    journal_common::assert_consecutive(&recs);
    assert_eq!(recs.len(), 5 + 8, "the run went on from record 5, for --max-steps 8 more");
}

/// Terminal escapes planted in a run directory (its status.json's state, its name) reached the
/// terminal raw through `runs` and `ctl ID status` (hostile pass, stop 27): now escaped.
#[test]
fn escapes_planted_in_a_run_directory_never_reach_the_terminal() {
    let t = tempfile::tempdir().unwrap();
    journal_common::small_input(t.path());
    let o = journal_common::mamstm(t.path(), &["run", "--headless", "--fast", "--max-steps", "1", "--runs-dir", "runs"]);
    assert_eq!(o.status.code(), Some(3), "{}", journal_common::err(&o));
    let mut run = journal_common::only_run(&t.path().join("runs"));
    let status = run.join("status.json");
    let text = std::fs::read_to_string(&status).unwrap();
    let planted = text.replace("\"step_limit\"", "\"\\u001b]0;pwn\\u0007\\u001b[2Jfinished\"");
    assert_ne!(planted, text, "{text}");
    std::fs::write(&status, planted).unwrap();
    if cfg!(unix) {
        let renamed = run.with_file_name(format!("{}-\u{1b}[31m", run.file_name().unwrap().to_string_lossy()));
        std::fs::rename(&run, &renamed).unwrap();
        run = renamed;
    }
    let id = run.file_name().unwrap().to_string_lossy().into_owned();
    for args in [vec!["runs", "--runs-dir", "runs"], vec!["ctl", &id, "status", "--runs-dir", "runs"]] {
        let o = journal_common::mamstm(t.path(), &args);
        let out = format!("{}{}", String::from_utf8_lossy(&o.stdout), journal_common::err(&o));
        assert!(!out.contains('\u{1b}') && !out.contains('\u{7}'), "{args:?}: {out:?}");
        assert!(out.contains("\\u{1b}"), "{args:?}: the escape is shown, escaped: {out:?}");
    }
}

#[test]
fn bench_seeds_that_run_past_the_last_seed_are_refused() {
    // `bench --seed 18446744073709551615 --seeds 2` wrapped: the second seed was 0.
    let t = tempfile::tempdir().unwrap();
    let input = concat!(env!("CARGO_MANIFEST_DIR"), "/input.json");
    for (seeds, says) in [
        ("2", "--seed 18446744073709551615 with --seeds 2"),
        ("0", "--seeds 0: allowed: 1 … 1000"),
        ("1001", "--seeds 1001: allowed: 1 … 1000"),
    ] {
        let o = mamstm(t.path(), &["bench", "--input", input, "--seed", "18446744073709551615", "--seeds", seeds]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "--seeds {seeds}: {e}");
        assert!(e.contains(says) && e.contains("allowed") && e.trim().lines().count() == 1, "{e}");
    }
    // `--runs 4294967295` aborted allocating 32 GiB; `--cap 2^64-1` ran on for ever.
    for (flag, v, says) in [
        ("--runs", "4294967295", "--runs 4294967295: allowed: 1 … 1000"),
        ("--cap", "18446744073709551615", "--cap 18446744073709551615: allowed: 1 … 100000"),
        ("--every", "0", "--every 0: allowed: 1 … 1000000"),
        ("--max-actions", "0", "--max-actions 0: allowed: 1 … "),
        ("--threads", "0", "--threads 0: allowed: 1 … "),
    ] {
        let o = mamstm(t.path(), &["bench", "--input", input, "--quick", "--out", "b", flag, v]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{flag} {v}: {e}");
        assert!(e.contains(says) && e.trim().lines().count() == 1, "{e}");
    }
}

// §21: a hint printed by another process (ctl, attach, runs) left out the --input the run was
// started with; run from a directory with another input.json, the resume it gave was refused.
#[test]
fn the_resume_hint_of_another_process_names_the_runs_input_and_works_as_given() {
    let t = tempfile::tempdir().unwrap();
    let (a, b) = (t.path().join("a"), t.path().join("b"));
    std::fs::create_dir_all(a.join("inputs")).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let small = small_input(&a.join("inputs"));
    let runs = a.join("runs");
    let first: Vec<&str> = "run --headless --fast --max-steps 2 --input inputs/input.json --runs-dir runs"
        .split(' ')
        .collect();
    let o = mamstm(&a, &first);
    assert_eq!(o.status.code(), Some(3), "{}", String::from_utf8_lossy(&o.stderr));
    let id = std::fs::read_dir(&runs)
        .unwrap()
        .flatten()
        .find(|e| e.path().is_dir())
        .unwrap()
        .file_name();
    let id = id.to_string_lossy().into_owned();
    // Elsewhere, beside the paper-size input.json: its space differs from the run's.
    std::fs::copy(concat!(env!("CARGO_MANIFEST_DIR"), "/input.json"), b.join("input.json")).unwrap();
    let o = mamstm(&b, &["ctl", &id, "status", "--runs-dir", runs.to_str().unwrap()]);
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let hint = text.split('`').nth(1).unwrap_or_else(|| panic!("no hint in {text}"));
    let abs = std::path::absolute(&small).unwrap();
    assert!(hint.contains(&format!("--input {}", abs.display())), "{hint}");
    let words: Vec<&str> = hint.split_whitespace().collect();
    assert_eq!(words[..2], ["mamstm", "run"], "{hint}");
    let mut args = words[1..].to_vec();
    args.extend(["--headless", "--fast", "--max-steps", "3"]);
    let o = mamstm(&b, &args);
    assert_eq!(o.status.code(), Some(3), "the hint as given: {}", String::from_utf8_lossy(&o.stderr));
}
