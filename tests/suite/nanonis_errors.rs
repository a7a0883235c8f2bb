//! Error replies of the simulated Nanonis server (issue 11 section 3, issue 12 item 6): like the
//! controller (TCP Programming Interface: "after the return arguments values, the body includes
//! the error information"), a failed command carries its zero-valued return values before the
//! error section — for every command of the subset — and non-finite arguments are refused with
//! a Nanonis-style error, never executed. Our driver reads both layouts and never sends a NaN.
#[cfg(unix)] // its process-spawning tests are Unix-only
use crate::spawn_common::Retry;

use mamstm::instrument::InstrumentError;
use mamstm::instrument::nanonis::client::Connection;
use mamstm::instrument::nanonis::codec::{Reader, Writer, decode_header, request_frame};
use mamstm::instrument::nanonis::commands::Command;
use mamstm::instrument::nanonis::dialect::Dialect;
use mamstm::instrument::nanonis::replies::{Reply, Shape, parse_reply};
use mamstm::instrument::nanonis::server::{Fault, FaultAction, SimServer, default_sim};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// One command of each name in the subset, with arguments that succeed on a fresh server.
fn subset() -> Vec<Command> {
    use Command::*;
    vec![
        BiasSet { v: 0.1 },
        BiasGet,
        BiasPulse {
            wait: 0,
            width_s: 0.01,
            bias_v: 0.5,
            z_hold: 0,
            abs_rel: 2,
        },
        ZCtrlOnOffSet { on: 1 },
        ZCtrlOnOffGet,
        ZCtrlZPosGet,
        ZCtrlSetpntSet { setpoint: 5e-11 },
        ZCtrlSetpntGet,
        ZCtrlStatusGet,
        FolMeXYPosSet { x_m: 0.0, y_m: 0.0, wait: 0 },
        FolMeXYPosGet { wait: 1 },
        FolMeSpeedSet { speed_m_s: 2e-9, custom: 1 },
        FolMeStop,
        ScanAction { action: 0, up: 1 },
        ScanFrameSet {
            cx_m: 0.0,
            cy_m: 0.0,
            w_m: 6e-9,
            h_m: 6e-9,
            angle_deg: 0.0,
        },
        ScanFrameGet,
        ScanBufferSet {
            channels: vec![14, 0],
            pixels: 64,
            lines: 64,
        },
        ScanBufferGet,
        ScanWaitEndOfScan { timeout_ms: 100 },
        ScanFrameDataGrab { channel: 14, forward: 1 },
        CurrentGet,
        SignalsValGet { index: 0, wait: 1 },
        TipRecBufferSizeSet { size: 1000 },
        TipRecBufferClear,
        TipRecDataGet,
        // Last: it leaves the controller withdrawn, and ZPosSet needs the feedback off.
        ZCtrlOnOffSet { on: 0 },
        ZCtrlZPosSet { z_m: 5e-9 },
        ZCtrlWithdraw { wait: 1, timeout_ms: 1000 },
    ]
}

async fn server() -> SimServer {
    SimServer::start("127.0.0.1".parse().unwrap(), &[0], default_sim(3), Dialect::default(), None)
        .await
        .unwrap()
}

/// Sends a raw request and returns the reply body.
async fn exchange(s: &mut TcpStream, name: &str, body: &[u8]) -> Vec<u8> {
    s.write_all(&request_frame(name, body)).await.unwrap();
    let mut h = [0u8; 40];
    tokio::time::timeout(Duration::from_secs(10), s.read_exact(&mut h))
        .await
        .expect("a reply")
        .unwrap();
    let header = decode_header(&h, 64 << 20).unwrap();
    assert_eq!(header.name, name);
    let mut b = vec![0u8; header.body_size];
    s.read_exact(&mut b).await.unwrap();
    b
}

/// Parses a body with the success layout only: the return values, the error section, nothing more.
fn strict(shape: Shape, body: &[u8]) -> (Reply, Option<String>) {
    let mut r = Reader::new(body);
    let reply = Reply::read(shape, &mut r).unwrap_or_else(|e| panic!("{shape:?}: return values: {e}"));
    let err = r.error_section().unwrap_or_else(|e| panic!("{shape:?}: error section: {e}"));
    r.finish().unwrap_or_else(|e| panic!("{shape:?}: {e}"));
    (reply, err)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_error_reply_has_the_layout_of_a_success() {
    let server = server().await;
    let mut s = TcpStream::connect(server.addrs()[0]).await.unwrap();
    for cmd in subset() {
        let (name, shape) = (cmd.name(), cmd.shape());
        assert_eq!(Shape::of_name(name), Some(shape), "{name}");
        // A success first, read with the same strict layout.
        let (_, err) = strict(shape, &exchange(&mut s, name, &cmd.body()).await);
        assert_eq!(err, None, "{name} should succeed here");
        // The same command failing (an injected controller error): zeros, then the error.
        server.handle().inject(Fault {
            command: name.into(),
            action: FaultAction::Error("injected".into()),
            while_dragging: false,
        });
        let (reply, err) = strict(shape, &exchange(&mut s, name, &cmd.body()).await);
        assert_eq!((reply, err.as_deref()), (shape.zero(), Some("injected")), "{name}");
        // A bad body (one byte too many) fails with the same layout.
        let mut long = cmd.body();
        long.push(0);
        let (reply, err) = strict(shape, &exchange(&mut s, name, &long).await);
        assert_eq!(reply, shape.zero(), "{name}");
        assert!(err.is_some_and(|e| e.contains("invalid arguments")), "{name}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frame_data_grab_before_any_scan_carries_empty_values() {
    let server = server().await;
    let mut s = TcpStream::connect(server.addrs()[0]).await.unwrap();
    let cmd = Command::ScanFrameDataGrab { channel: 14, forward: 1 };
    let (reply, err) = strict(Shape::FrameData, &exchange(&mut s, cmd.name(), &cmd.body()).await);
    assert_eq!(reply, Shape::FrameData.zero());
    assert!(err.is_some_and(|e| e.contains("no scan data")));
}

#[test]
fn the_driver_reads_both_error_layouts() {
    for shape in subset().iter().map(Command::shape) {
        let with_values = shape.zero().body(Some("boom"));
        let mut w = Writer::new();
        w.error_section(Some("boom"));
        for body in [with_values, w.0] {
            let (_, err) = parse_reply(shape, &body).unwrap_or_else(|e| panic!("{shape:?}: {e}"));
            assert_eq!(err.as_deref(), Some("boom"), "{shape:?}");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn non_finite_arguments_are_refused_and_the_connection_survives() {
    let server = server().await;
    let mut s = TcpStream::connect(server.addrs()[0]).await.unwrap();
    let get_bias = |b: Vec<u8>| match strict(Shape::F32, &b) {
        (Reply::F32(v), None) => v,
        other => panic!("{other:?}"),
    };
    let before = get_bias(exchange(&mut s, "Bias.Get", &[]).await);
    for v in [f32::NAN, f32::INFINITY] {
        let (_, err) = strict(Shape::Empty, &exchange(&mut s, "Bias.Set", &Command::BiasSet { v }.body()).await);
        assert!(err.is_some_and(|e| e.contains("not a finite number")), "Bias.Set {v}");
    }
    assert_eq!(get_bias(exchange(&mut s, "Bias.Get", &[]).await), before);
    // FolMe.XYPosSet(NaN) used to be accepted; the next waiting move then panicked a worker.
    let nan_move = Command::FolMeXYPosSet {
        x_m: f64::NAN,
        y_m: 0.0,
        wait: 0,
    };
    let (_, err) = strict(Shape::Empty, &exchange(&mut s, nan_move.name(), &nan_move.body()).await);
    assert!(err.is_some_and(|e| e.contains("X = NaN")));
    let home = Command::FolMeXYPosSet {
        x_m: 1e-9,
        y_m: 0.0,
        wait: 1,
    };
    assert_eq!(strict(Shape::Empty, &exchange(&mut s, home.name(), &home.body()).await).1, None);
    match strict(
        Shape::Xy,
        &exchange(&mut s, "FolMe.XYPosGet", &Command::FolMeXYPosGet { wait: 1 }.body()).await,
    ) {
        (Reply::Xy(x, y), None) => assert!(x.is_finite() && y.is_finite() && (x - 1e-9).abs() < 1e-10, "({x}, {y})"),
        other => panic!("{other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_driver_never_sends_a_non_finite_argument() {
    let server = server().await;
    let mut c = Connection::open(server.addrs()[0].to_string(), Duration::from_secs(2)).await.unwrap();
    let r = c.call(&Command::ZCtrlZPosSet { z_m: f32::NAN }).await;
    assert!(matches!(r, Err(InstrumentError::OutOfLimits(ref m)) if m.contains("Z = NaN")), "{r:?}");
    c.call(&Command::BiasGet).await.unwrap();
    let names: Vec<String> = server.handle().records().into_iter().map(|r| r.name).collect();
    assert_eq!(names, vec!["Bias.Get".to_string()], "the NaN reached the server");
}

/// The accept loop out of file descriptors: it must pause, not spin (Linux: CPU time from /proc).
#[cfg(target_os = "linux")]
#[test]
fn accept_backs_off_when_file_descriptors_run_out() {
    use std::io::BufRead;
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    // Few descriptors: the runtime takes some, the connections below the rest.
    let mut child = std::process::Command::new("sh")
        .args([
            "-c",
            &format!("ulimit -n 40 && exec {} sim-server --port {port} --ports 1", env!("CARGO_BIN_EXE_mamstm")),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn_retry()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    assert!(line.contains("listening"), "{line}");
    let conns: Vec<std::net::TcpStream> = (0..60).filter_map(|_| std::net::TcpStream::connect(("127.0.0.1", port)).ok()).collect();
    assert!(conns.len() > 40, "more connections than descriptors: {}", conns.len());
    let cpu = |pid: u32| -> f64 {
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
        let f: Vec<&str> = stat.rsplit_once(')').unwrap().1.split_whitespace().collect();
        // utime and stime (fields 14, 15), in clock ticks of 1/100 s on Linux.
        (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
    };
    std::thread::sleep(Duration::from_millis(500));
    let c0 = cpu(child.id());
    std::thread::sleep(Duration::from_secs(3));
    let used = cpu(child.id()) - c0;
    let _ = child.kill();
    let _ = child.wait();
    drop(conns);
    // Spinning took a whole core (≈ 3 s here, still > 0.3 s on a loaded machine); with the back-off it is ~0.
    assert!(used < 0.2, "the accept loop used {used:.2} s of CPU in 3 s while out of descriptors");
}
