//! The Nanonis driver against the in-process sim-server on ephemeral loopback ports: manipulation,
//! scans, the safety envelope, faults, abort latency and the I_max watch.

use mamstm::config::envelope::SafetySettings;
use mamstm::config::settings::GrabRows;
use mamstm::image::ScanFrame;
use mamstm::instrument::nanonis::NanonisInstrument;
use mamstm::instrument::nanonis::commands::Command;
use mamstm::instrument::nanonis::dialect::Dialect;
use mamstm::instrument::nanonis::scanning::to_lab_rows;
use mamstm::instrument::nanonis::server::{Fault, FaultAction, Recorded, ServerHandle, SimServer, default_sim};
use mamstm::instrument::safety::Guarded;
use mamstm::instrument::{Channel, DragSpec, Instrument, InstrumentError, PulseSpec};
use std::time::{Duration, Instant};

// Long enough for a loaded CI machine under wine (a 400 ms bound once expired before a dropped
// connection was seen); the stall test waits it out once.
const TIMEOUT: Duration = Duration::from_millis(2000);

async fn setup() -> (SimServer, NanonisInstrument) {
    let server = SimServer::start("127.0.0.1".parse().unwrap(), &[0, 0], default_sim(7), Dialect::default(), None)
        .await
        .unwrap();
    let s = server.nanonis_settings();
    let inst = NanonisInstrument::connect(&s, TIMEOUT).await.unwrap();
    (server, inst)
}

fn pulse(duration_s: f64, i_max_pa: f64) -> PulseSpec {
    PulseSpec {
        approach_nm: 0.2,
        bias_mv: 500.0,
        duration_s,
        i_max_pa,
    }
}

fn drag(from: (f64, f64), to: (f64, f64), speed: f64) -> DragSpec {
    DragSpec {
        approach_nm: 0.3,
        bias_mv: 800.0,
        start_nm: from,
        end_nm: to,
        speed_nm_s: speed,
    }
}

/// Index of the last `ZCtrl.OnOffSet on=1` and of the last `on=0`.
fn last_feedback(recs: &[Recorded]) -> (Option<usize>, Option<usize>) {
    let find = |v: u32| recs.iter().rposition(|r| r.command == Some(Command::ZCtrlOnOffSet { on: v }));
    (find(1), find(0))
}

fn assert_feedback_restored(h: &ServerHandle) {
    let recs = h.records();
    let (on, off) = last_feedback(&recs);
    assert!(on > off, "feedback not switched back on after the last off: on {on:?}, off {off:?}");
    assert!(h.world().world().feedback, "simulated controller has feedback off");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pulse_moves_the_molecule_and_restores_feedback() {
    let (server, mut inst) = setup().await;
    let h = server.handle();
    inst.move_tip((0.5, 0.5), 50.0).await.unwrap();
    let before = h.world().world().moieties[0].pose;
    let mut moved = false;
    for _ in 0..10 {
        let tr = inst.pulse(pulse(0.03, 900.0)).await.unwrap();
        assert!(!tr.current_pa.is_empty() && !tr.stopped_early);
        moved |= h.world().world().moieties[0].pose != before;
        assert_feedback_restored(&h);
        if moved {
            break;
        }
    }
    assert!(moved, "ten pulses at a fixed point did not move the molecule");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn drag_moves_the_molecule() {
    let (server, mut inst) = setup().await;
    let h = server.handle();
    let mut moved_to_end = false;
    for _ in 0..5 {
        let p = h.world().world().moieties[0].pose;
        let tr = inst.drag(drag((p.x - 1.0, p.y), (p.x + 1.5, p.y), 20.0)).await.unwrap();
        assert!(!tr.current_pa.is_empty(), "drag trace from TipRec is empty");
        assert_feedback_restored(&h);
        let q = h.world().world().moieties[0].pose;
        if (q.x - (p.x + 1.5)).abs() < 0.5 {
            moved_to_end = true;
            break;
        }
    }
    assert!(moved_to_end, "five drags never moved the molecule to the end point");
    let recs = h.records();
    assert!(recs.iter().any(|r| matches!(r.command, Some(Command::FolMeSpeedSet { custom: 1, .. }))));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scan_comes_back_in_lab_orientation() {
    let (server, mut inst) = setup().await;
    let h = server.handle();
    h.world().world().moieties[0].pose.x = 1.5;
    h.world().world().moieties[0].pose.y = 1.5;
    let frame = ScanFrame {
        centre_nm: (0.0, 0.0),
        size_nm: (6.0, 6.0),
        pixels: (32, 16),
        angle_deg: 0.0,
    };
    inst.set_frame(frame).await.unwrap();
    let img = inst.scan(Channel::Topography).await.unwrap();
    assert_eq!((img.width(), img.height(), img.unit.as_str()), (32, 16, "nm"));
    let k = img.data.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0;
    let (col, row) = (k % 32, k / 32);
    // The molecule is up and to the right of the centre: row 0 is the bottom.
    assert!(col > 16 && row > 8, "brightest pixel at col {col}, row {row}");
    let cur = inst.scan(Channel::Current).await.unwrap();
    assert!(cur.unit == "pA" && cur.data.iter().all(|v| *v > 1.0 && *v < 1e5), "current not in pA");
}

#[test]
fn downward_scan_rows_are_flipped() {
    let acq = GrabRows::Acquisition;
    assert_eq!(to_lab_rows(2, 2, vec![1.0, 2.0, 3.0, 4.0], false, acq), vec![3.0, 4.0, 1.0, 2.0]);
    assert_eq!(to_lab_rows(2, 2, vec![1.0, 2.0, 3.0, 4.0], true, acq), vec![1.0, 2.0, 3.0, 4.0]);
    // Fixed orders ignore the direction.
    assert_eq!(
        to_lab_rows(2, 2, vec![1.0, 2.0, 3.0, 4.0], true, GrabRows::TopFirst),
        vec![3.0, 4.0, 1.0, 2.0]
    );
    assert_eq!(
        to_lab_rows(2, 2, vec![1.0, 2.0, 3.0, 4.0], false, GrabRows::BottomFirst),
        vec![1.0, 2.0, 3.0, 4.0]
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn guarded_nanonis_refuses_out_of_limits_and_works_inside() {
    let (server, inst) = setup().await;
    let h = server.handle();
    let mut g = Guarded::new(inst, SafetySettings::default(), Duration::from_secs(2));
    let too_much = PulseSpec {
        bias_mv: 5000.0,
        ..pulse(0.02, 500.0)
    };
    assert!(matches!(g.pulse(too_much).await, Err(InstrumentError::OutOfLimits(_))));
    assert!(
        !h.records().iter().any(|r| r.name == "Bias.Pulse"),
        "an out-of-limits pulse reached the controller"
    );
    g.pulse(pulse(0.02, 900.0)).await.unwrap();
    g.safe_state().await.unwrap();
    assert_feedback_restored(&h);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn server_drops_mid_drag() {
    let (server, mut inst) = setup().await;
    let h = server.handle();
    h.inject(Fault {
        command: "FolMe.XYPosGet".into(),
        action: FaultAction::Drop,
        while_dragging: true,
    });
    let err = inst.drag(drag((-1.0, 0.0), (1.5, 0.0), 10.0)).await.unwrap_err();
    assert!(
        matches!(&err, InstrumentError::ConnectionLost { command, .. } if command == "FolMe.XYPosGet"),
        "{err}"
    );
    // The main connection died; the control connection restored feedback.
    let recs = h.records();
    let on = recs.iter().rposition(|r| r.command == Some(Command::ZCtrlOnOffSet { on: 1 })).unwrap();
    assert_ne!(recs[on].conn, recs.iter().find(|r| r.name == "FolMe.XYPosGet").unwrap().conn);
    assert_feedback_restored(&h);
    // The next call reconnects.
    inst.tip_position().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nanonis_error_reply_is_typed_and_feedback_restored() {
    let (server, mut inst) = setup().await;
    let h = server.handle();
    h.inject(Fault {
        command: "Bias.Pulse".into(),
        action: FaultAction::Error("Pulse generator busy".into()),
        while_dragging: false,
    });
    let err = inst.pulse(pulse(0.02, 900.0)).await.unwrap_err();
    assert_eq!(
        err,
        InstrumentError::Refused {
            command: "Bias.Pulse".into(),
            detail: "Pulse generator busy".into()
        }
    );
    assert_feedback_restored(&h);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stall_past_the_timeout_is_typed_and_feedback_restored() {
    let (server, mut inst) = setup().await;
    let h = server.handle();
    h.inject(Fault {
        command: "TipRec.DataGet".into(),
        action: FaultAction::Stall,
        while_dragging: false,
    });
    let err = inst.drag(drag((-1.0, 0.0), (1.0, 0.0), 20.0)).await.unwrap_err();
    assert_eq!(
        err,
        InstrumentError::Timeout {
            command: "TipRec.DataGet".into(),
            ms: TIMEOUT.as_millis() as u64
        }
    );
    assert_feedback_restored(&h);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_command_gets_a_nanonis_error() {
    let (server, _inst) = setup().await;
    let mut c = mamstm::instrument::nanonis::client::Connection::open(server.addrs()[0].to_string(), TIMEOUT)
        .await
        .unwrap();
    // A known command on a typed connection works alongside the raw one below.
    c.call(&Command::ScanAction { action: 0, up: 1 }).await.unwrap();
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(server.addrs()[0]).await.unwrap();
    s.write_all(&mamstm::instrument::nanonis::codec::request_frame("Foo.Bar", &[]))
        .await
        .unwrap();
    let mut buf = vec![0u8; 40 + 8 + 24];
    s.read_exact(&mut buf).await.unwrap();
    assert_eq!(&buf[48..], b"Unknown command: Foo.Bar");
    // A bad body (Bias.Set wants 4 bytes) is refused with a description; the connection survives.
    s.write_all(&mamstm::instrument::nanonis::codec::request_frame("Bias.Set", &[1, 2]))
        .await
        .unwrap();
    let mut h = [0u8; 40];
    s.read_exact(&mut h).await.unwrap();
    let n = i32::from_be_bytes([h[32], h[33], h[34], h[35]]) as usize;
    let mut body = vec![0u8; n];
    s.read_exact(&mut body).await.unwrap();
    assert_eq!(&body[..4], &[0, 0, 0, 1], "error status");
    assert!(String::from_utf8_lossy(&body[8..]).contains("Bias.Set"));
    // Garbage header: that connection is closed, the server goes on.
    s.write_all(&[0xFFu8; 40]).await.unwrap();
    assert_eq!(s.read(&mut h).await.unwrap(), 0);
    c.call(&Command::BiasGet).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn abort_mid_drag_reaches_safe_state_before_the_drag_would_end() {
    let (server, mut inst) = setup().await;
    let h = server.handle();
    let d = drag((-1.0, 0.0), (2.0, 0.0), 5.0); // 0.6 s of motion
    let r = tokio::time::timeout(Duration::from_millis(300), inst.drag(d)).await;
    assert!(r.is_err(), "the drag finished before the abort");
    let t0 = Instant::now(); // the drag future has just been dropped
    inst.safe_state().await.unwrap();
    let dt = t0.elapsed();
    println!("abort mid-drag → safe state: {:.2} ms", dt.as_secs_f64() * 1e3);
    // Ordered, not timed: the safe state is reached while the drag (0.6 s of motion, 0.3 s gone)
    // would still be running, so the tip never arrives at its end (checked below).
    assert_feedback_restored(&h);
    let recs = h.records();
    let off = last_feedback(&recs).1.unwrap();
    assert!(recs[off..].iter().any(|r| r.command == Some(Command::FolMeStop)), "motion not stopped");
    let tip = h.world().world().tip;
    assert!(tip.0 < 1.9, "tip ran on to the end after the abort: {tip:?}");
    assert!(!inst.restore_pending());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pulse_ends_early_above_i_max() {
    let (server, mut inst) = setup().await;
    let h = server.handle();
    h.set_pulse_spike(Some((0.1, 20.0))).await;
    let t_call = Instant::now();
    let tr = inst.pulse(pulse(0.5, 900.0)).await.unwrap();
    let took = t_call.elapsed();
    assert!(tr.stopped_early, "the pulse ran to its end");
    assert!(*tr.current_pa.last().unwrap() > 900.0 && tr.current_pa[0] < 900.0);
    let recs = h.records();
    let start = recs.iter().find(|r| r.name == "Bias.Pulse").unwrap().t_ms;
    let end = recs
        .iter()
        .filter(|r| r.name == "Bias.Set" && r.t_ms > start)
        .map(|r| r.t_ms)
        .next()
        .unwrap();
    let reaction = end - (start + 100.0);
    println!(
        "I_max crossing → bias restored: {reaction:.2} ms (poll 2 ms); pulse call {:.0} ms",
        took.as_secs_f64() * 1e3
    );
    // Ordered, not timed: the bias is restored after the crossing and well before the pulse's
    // own end (0.5 s), so the I_max stop, not the pulse length, ended it.
    assert!(reaction >= 0.0, "bias restored before the crossing ({reaction} ms)");
    assert!(
        end < start + 450.0,
        "bias restored only at the pulse's end ({reaction} ms after the crossing)"
    );
    assert_feedback_restored(&h);
}
