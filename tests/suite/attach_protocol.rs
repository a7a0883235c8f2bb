//! The endpoint over a fake session: fuzzed client lines are each answered with an error and
//! never stop the session; a host of another protocol version is refused in one line; another
//! user is refused by the socket's mode and, with the mode opened up, by the peer-uid check.
#![cfg(unix)]
use crate::spawn_common::Retry;

use mamstm::host::{client, endpoint, hub::Hub};
use mamstm::session::Command;
use mamstm::ui::fake;
use proptest::prelude::*;
use std::path::Path;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};

/// A fake session hosted in `dir`; returns what it received and the endpoint (kept alive).
async fn host(dir: &Path) -> (std::sync::Arc<std::sync::Mutex<Vec<Command>>>, endpoint::Endpoint) {
    let (handle, fake) = fake::spawn(fake::demo_snapshot());
    let (_steps_tx, steps) = tokio::sync::mpsc::channel(8);
    let (hub, local, _, _) = Hub::start(handle, steps);
    // The in-process front-end's handle must live, as in a real run.
    std::mem::forget(local);
    std::mem::forget(_steps_tx);
    let ep = endpoint::serve(hub, dir).await.unwrap();
    (fake.received, ep)
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// Sends `lines` then a valid command; returns the replies before the ack and the ack.
async fn exchange(dir: &Path, lines: &[String]) -> (Vec<serde_json::Value>, serde_json::Value) {
    let s = tokio::net::UnixStream::connect(dir.join("control.sock")).await.unwrap();
    let (r, mut w) = s.into_split();
    let mut r = BufReader::new(r);
    w.write_all(b"{\"hello\":{\"protocol\":1,\"watch\":false}}\n").await.unwrap();
    let mut first = String::new();
    r.read_line(&mut first).await.unwrap();
    assert!(first.contains("\"hello\""), "{first}");
    for l in lines {
        w.write_all(l.as_bytes()).await.unwrap();
        w.write_all(b"\n").await.unwrap();
    }
    w.write_all(b"{\"command\":{\"id\":42,\"command\":\"pause\"}}\n").await.unwrap();
    let mut replies = Vec::new();
    loop {
        let mut line = String::new();
        let n = tokio::time::timeout(Duration::from_secs(10), r.read_line(&mut line))
            .await
            .unwrap()
            .unwrap();
        assert!(n > 0, "the host closed the connection");
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        if v.get("ack").is_some() {
            return (replies, v);
        }
        replies.push(v);
    }
}

/// Client lines that are not valid messages: arbitrary text, and valid lines cut short.
fn bad_line() -> impl Strategy<Value = String> {
    let valid = [
        r#"{"hello":{"protocol":1}}"#,
        r#"{"command":{"id":1,"command":{"add_goal":[1.0,2.0]}}}"#,
        r#"{"command":{"id":2,"command":{"move_goal":{"index":0,"to_nm":[1.0,2.0]}}}}"#,
    ];
    prop_oneof![
        any::<String>().prop_map(|s| s.replace(['\n', '\r'], " ")),
        (0usize..3, 1usize..40).prop_map(move |(i, cut)| valid[i][..cut.min(valid[i].len() - 1)].to_string()),
        "[a-z{}\":,0-9\\[\\] ]{1,60}",
    ]
    .prop_filter("blank lines are skipped", |s| !s.trim().is_empty())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
    #[test]
    fn malformed_lines_are_answered_and_the_session_goes_on(lines in prop::collection::vec(bad_line(), 1..12)) {
        let dir = tempfile::tempdir().unwrap();
        let rt = runtime();
        let (received, _ep) = rt.block_on(host(dir.path()));
        let (replies, ack) = rt.block_on(exchange(dir.path(), &lines));
        // `hello` lines after the greeting are errors too ("already greeted").
        prop_assert_eq!(replies.len(), lines.len(), "{:?} → {:?}", lines, replies);
        for r in &replies {
            let e = r["error"].as_str().unwrap_or_default();
            prop_assert!(!e.is_empty() && !e.contains('\n'), "{}", r);
        }
        prop_assert_eq!(&ack["ack"]["id"], 42);
        prop_assert!(received.lock().unwrap().contains(&Command::Pause));
    }
}

#[test]
fn a_host_of_another_protocol_is_refused_in_one_line() {
    let rt = runtime();
    let err = rt.block_on(async {
        let (a, b) = tokio::io::duplex(4096);
        tokio::spawn(async move {
            let (r, mut w) = tokio::io::split(b);
            let mut line = String::new();
            BufReader::new(r).read_line(&mut line).await.unwrap();
            let hello = r#"{"hello":{"protocol":2,"program":"mamstm 9.0.0","run":"x","pid":1,"replay":0}}"#;
            w.write_all(format!("{hello}\n").as_bytes()).await.unwrap();
            tokio::time::sleep(Duration::from_secs(1)).await;
        });
        client::attach_conn(Box::new(a), true, None).await.unwrap_err()
    });
    assert!(
        err.contains("protocol 2") && err.contains("speaks protocol 1") && !err.contains('\n'),
        "{err}"
    );
}

#[test]
fn the_remote_handle_drives_the_session_like_a_local_one() {
    let dir = tempfile::tempdir().unwrap();
    let rt = runtime();
    rt.block_on(async {
        let (received, _ep) = host(dir.path()).await;
        let mut remote = client::attach(dir.path(), true).await.unwrap();
        assert_eq!(remote.handle.snapshots.borrow().counters.manipulations, 125);
        let c = remote.handle.commander();
        c.send(Command::AddGoal((4.0, 4.0))).await.unwrap();
        // The effect is visible once the ack is: the snapshot travels first.
        let goals = remote.handle.snapshots.borrow().moieties[0].goals.clone();
        assert!(goals.contains(&(4.0, 4.0)), "{goals:?}");
        let refused = c.send(Command::SelectMoiety(9)).await.unwrap_err();
        assert!(refused.contains("no such moiety"), "{refused}");
        let ev = tokio::time::timeout(Duration::from_secs(5), remote.handle.events.recv()).await.unwrap();
        assert!(matches!(ev, Some(mamstm::session::Event::Info(_))), "{ev:?}");
        assert_eq!(received.lock().unwrap().len(), 2);
    });
}

/// Removes the test user again.
struct User(String);

impl Drop for User {
    fn drop(&mut self) {
        let _ = std::process::Command::new("userdel").arg(&self.0).output_retry();
    }
}

#[test]
fn another_user_is_refused() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("SKIPPED: creating a second user needs root (docs/attach.md: security)");
        return;
    }
    let name = format!("mamstmt{}", std::process::id() % 100_000);
    let made = std::process::Command::new("useradd")
        .args(["-M", "-N", "-s", "/usr/sbin/nologin", &name])
        .output_retry();
    if !made.as_ref().is_ok_and(|o| o.status.success()) {
        eprintln!("SKIPPED: useradd failed: {made:?}");
        return;
    }
    let user = User(name);
    let uid: u32 = String::from_utf8_lossy(&std::process::Command::new("id").args(["-u", &user.0]).output_retry().unwrap().stdout)
        .trim()
        .parse()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::write(dir.path().join("journal.jsonl"), "").unwrap();
    let rt = runtime();
    let (received, _ep) = rt.block_on(host(dir.path()));
    let sock = dir.path().join("control.sock");
    assert_eq!(std::fs::metadata(&sock).unwrap().permissions().mode() & 0o777, 0o600);
    // The other user runs a copy beside the run: the checkout may lie under a directory only
    // its owner can enter (a fresh clone under `mktemp -d`), and then target/ is out of its reach.
    let exe = dir.path().join("mamstm");
    std::fs::copy(env!("CARGO_BIN_EXE_mamstm"), &exe).unwrap();
    std::fs::set_permissions(&exe, std::fs::Permissions::from_mode(0o755)).unwrap();
    let ctl = |words: &[&str]| {
        use std::os::unix::process::CommandExt;
        std::process::Command::new(&exe)
            .uid(uid)
            .current_dir("/")
            .arg("ctl")
            .arg(dir.path())
            .args(words)
            .args(["--runs-dir", "/"])
            .output_retry()
            .unwrap()
    };
    let out = ctl(&["pause"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("ermission denied"), "the socket's mode refuses: {err}");
    // Even with the mode opened up, the host checks the peer's uid.
    std::fs::set_permissions(&sock, std::fs::Permissions::from_mode(0o666)).unwrap();
    let out = ctl(&["pause"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains(&format!("refused: uid {uid} is not the run's owner")), "{err}");
    assert!(received.lock().unwrap().is_empty(), "a command got through");
    drop(rt);
}

/// The real UI loop over a remote session: it says it is attached and to which run, `q`
/// detaches without asking or aborting, and a broken connection shows as such.
#[test]
fn the_attached_ui_detaches_on_q_and_shows_a_lost_connection() {
    use mamstm::config::settings::{OnHangup, Settings};
    use mamstm::keymap::Bindings;
    use mamstm::ui::{App, ExitReason, Input, LoopOptions, run_loop};
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use ratatui::crossterm::event::{Event, KeyCode, KeyEvent, KeyModifiers};
    let rt = runtime();
    rt.block_on(async {
        let (a, b) = tokio::io::duplex(1 << 20);
        let (r, mut w) = tokio::io::split(b);
        let host = tokio::spawn(async move {
            let mut line = String::new();
            let mut r = BufReader::new(r);
            r.read_line(&mut line).await.unwrap();
            let hello = r#"{"hello":{"protocol":1,"program":"mamstm","run":"20261215T000000Z-beef","pid":1,"replay":0}}"#;
            let snap = mamstm::host::protocol::encode(&mamstm::host::protocol::HostMsg::Snapshot(Box::new(fake::demo_snapshot())));
            w.write_all(format!("{hello}\n{snap}").as_bytes()).await.unwrap();
            // Hold the connection until told to drop it.
            let mut rest = String::new();
            let _ = r.read_line(&mut rest).await;
            (r, w)
        });
        let remote = client::attach_conn(Box::new(a), true, None).await.unwrap();
        let mut handle = remote.handle;
        let draw = |link: &client::Link, handle: &mamstm::session::SessionHandle| {
            let mut app = App::new(handle.snapshots.borrow().clone(), &Settings::default(), Bindings::default());
            app.link = Some(link.clone());
            let mut t = Terminal::new(TestBackend::new(120, 30)).unwrap();
            mamstm::ui::run::draw(&mut t, &app).unwrap();
            let buf = t.backend().buffer().clone();
            (0..buf.area.height)
                .map(|y| (0..buf.area.width).map(|x| buf[(x, y)].symbol()).collect::<String>() + "\n")
                .collect::<String>()
        };
        let screen = draw(&remote.link, &handle);
        assert!(screen.contains("attached beef") && screen.contains("q detach"), "{screen}");

        let mut app = App::new(handle.snapshots.borrow().clone(), &Settings::default(), Bindings::default());
        app.link = Some(remote.link.clone());
        let (tx, mut rx) = tokio::sync::mpsc::channel(4);
        tx.send(Input::Term(Event::Key(KeyEvent::new(KeyCode::Char('q'), KeyModifiers::NONE))))
            .await
            .unwrap();
        let mut term = Terminal::new(TestBackend::new(120, 30)).unwrap();
        let opts = LoopOptions {
            max_fps: 60,
            on_hangup: OnHangup::Abort,
        };
        let reason = tokio::time::timeout(Duration::from_secs(5), run_loop(&mut term, &mut app, &mut rx, &mut handle, opts))
            .await
            .unwrap()
            .unwrap();
        assert_eq!(reason, ExitReason::Quit, "q detaches at once");
        assert!(app.question.is_none() && !app.abort_sent, "no abort asked or sent");

        // The host goes away: the link says so and the UI shows it.
        host.abort();
        let until = tokio::time::Instant::now() + Duration::from_secs(5);
        while remote.link.state() == client::LinkState::Connected {
            assert!(tokio::time::Instant::now() < until, "the lost connection went unnoticed");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        assert!(matches!(remote.link.state(), client::LinkState::Lost(_)), "{:?}", remote.link.state());
        let screen = draw(&remote.link, &handle);
        assert!(screen.contains("CONNECTION LOST"), "{screen}");
        let refused = handle.commander().send(Command::Pause).await.unwrap_err();
        assert!(refused.contains("lost") || refused.contains("ended"), "{refused}");
    });
}
