//! A tmux server for the end-to-end terminal tests: keys in as a person types them, the pane back.
#![cfg(unix)]
#![allow(dead_code)]

use crate::spawn_common::Retry;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// One tmux server of a test's own (`-L socket`), its one session named `t`; killed on drop.
pub struct Tmux {
    /// The server's socket name.
    pub socket: String,
}

impl Tmux {
    /// A tmux command against this server.
    pub fn run(&self, args: &[&str]) -> Output {
        Command::new("tmux")
            .arg("-L")
            .arg(&self.socket)
            .args(args)
            .output_retry()
            .expect("running tmux")
    }

    /// What the pane shows now.
    pub fn pane(&self) -> String {
        String::from_utf8_lossy(&self.run(&["capture-pane", "-p", "-t", "t"]).stdout).into_owned()
    }

    /// Keys sent to the pane, as tmux send-keys names them.
    pub fn keys(&self, keys: &[&str]) {
        let mut args = vec!["send-keys", "-t", "t"];
        args.extend_from_slice(keys);
        assert!(self.run(&args).status.success());
    }

    /// Waits until the pane shows `what`; panics with the pane after `secs`.
    pub fn wait_for(&self, what: &str, secs: u64) -> String {
        self.wait_for_all(&[what], secs)
    }

    /// Waits until the pane shows every one of `all` at once; panics with the pane after `secs`.
    /// A frame reaches the pane in pieces (top to bottom), so a capture can hold one line of a
    /// new frame and not the next: wait for every string a check needs, not only the first.
    pub fn wait_for_all(&self, all: &[&str], secs: u64) -> String {
        let until = Instant::now() + Duration::from_secs(secs);
        loop {
            let pane = self.pane();
            if all.iter().all(|what| pane.contains(what)) {
                return pane;
            }
            assert!(Instant::now() < until, "waited {secs} s for all of {all:?}; the pane shows:\n{pane}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// A tmux server of this test's own (`mamstm-NAME-PID`) with a clean bash in `dir`, the
    /// window `cols` × `rows`, its prompt `READY$ ` already shown.
    pub fn shell_in(name: &str, dir: &std::path::Path, (cols, rows): (u16, u16)) -> Tmux {
        let tmux = Tmux {
            socket: format!("mamstm-{name}-{}", std::process::id()),
        };
        let shell = "env -i PATH=/usr/bin:/bin TERM=xterm-256color PS1='READY$ ' bash --norc --noprofile";
        let (x, y) = (cols.to_string(), rows.to_string());
        let started = tmux.run(&["new-session", "-d", "-s", "t", "-x", &x, "-y", &y, "-c", dir.to_str().unwrap(), shell]);
        assert!(started.status.success(), "tmux did not start: {started:?}");
        tmux.wait_for("READY$", 5);
        tmux
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.run(&["kill-server"]);
    }
}

/// Whether the run is CI's (`CI=true`), where nothing may be skipped.
pub fn under_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// Whether tmux runs here (says SKIPPED when not; fails under CI).
pub fn tmux_available() -> bool {
    let ok = Command::new("tmux").arg("-V").output_retry().is_ok_and(|o| o.status.success());
    assert!(ok || !under_ci(), "tmux is not installed, and CI=true: .ci/run must install it");
    if !ok {
        eprintln!("SKIPPED: tmux is not installed");
    }
    ok
}
