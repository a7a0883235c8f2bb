//! Where real Nanonis controllers differ (issue 23): the signal index generation resolved by name,
//! TipRec orientation, FrameDataGrab row order against the scan direction, the error section,
//! Scan.PropsGet's grown layout, continuous scan — the driver against every sim-server dialect.

use mamstm::config::settings::{GrabRows, NanonisSettings, ScanDirection, SignalSpace, TipRecRows};
use mamstm::image::ScanFrame;
use mamstm::instrument::nanonis::NanonisInstrument;
use mamstm::instrument::nanonis::codec::{Reader, Writer};
use mamstm::instrument::nanonis::commands::Command;
use mamstm::instrument::nanonis::dialect::{Dialect, GrabOrder, SignalGen};
use mamstm::instrument::nanonis::driver::tiprec_trace;
use mamstm::instrument::nanonis::replies::{Reply, Shape, parse_reply};
use mamstm::instrument::nanonis::scanning::Continuous;
use mamstm::instrument::nanonis::server::{SimServer, default_sim};
use mamstm::instrument::nanonis::signals::{Generation, Signals};
use mamstm::instrument::{Channel, Instrument, InstrumentError};
use std::time::Duration;

const TIMEOUT: Duration = Duration::from_millis(2000); // generous: CI runs these under wine on 2 loaded cores

async fn server(d: Dialect) -> SimServer {
    SimServer::start("127.0.0.1".parse().unwrap(), &[0, 0], default_sim(7), d, None)
        .await
        .unwrap()
}

fn settings(s: &SimServer) -> NanonisSettings {
    NanonisSettings {
        port: s.addrs()[0].port(),
        control_port: s.addrs()[1].port(),
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn default_settings_resolve_z_and_current_by_name_in_both_generations() {
    for (generation, want, found) in [(SignalGen::Slots, (14, 0), Generation::Slots), (SignalGen::Rt, (30, 3), Generation::Rt)] {
        let srv = server(Dialect::of(generation)).await;
        let inst = NanonisInstrument::connect(&settings(&srv), TIMEOUT).await.unwrap();
        let sig = inst.signals();
        assert_eq!((sig.generation, sig.z, sig.current), (found, want.0, want.1), "{generation:?}");
        assert_eq!(
            sig.version.is_some(),
            generation == SignalGen::Rt,
            "Util.VersionGet only on the newer one"
        );
        assert_eq!(inst.acq_period_s().map(|t| (t * 1e3).round()), Some(20.0));
        // The scan buffer set by the session holds exactly those indexes.
        let names: Vec<String> = srv.handle().records().iter().map(|r| r.name.clone()).collect();
        assert!(names.contains(&"Signals.NamesGet".to_string()) || generation == SignalGen::Slots);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_missing_signal_name_or_an_override_out_of_range_is_one_clear_error() {
    let srv = server(Dialect::of(SignalGen::Rt)).await;
    let mut s = settings(&srv);
    s.z_signal = "Height (m)".into();
    let e = NanonisInstrument::connect(&s, TIMEOUT).await.unwrap_err().to_string();
    assert!(e.contains("z_signal") && e.contains("\"Z (m)\"") && e.contains("topo_channel"), "{e}");
    let mut s = settings(&srv);
    s.signals = SignalSpace::Slots;
    let e = NanonisInstrument::connect(&s, TIMEOUT).await.unwrap_err().to_string();
    assert!(e.contains("no slot list"), "{e}");
    let mut s = settings(&srv);
    s.current_channel = Some(200);
    let e = NanonisInstrument::connect(&s, TIMEOUT).await.unwrap_err().to_string();
    assert!(e.contains("current_channel = 200") && e.contains("0 … 127"), "{e}");
    // Names match ignoring case and blanks; an override wins over the name.
    let mut s = settings(&srv);
    (s.z_signal, s.current_channel) = (" z (M) ".into(), Some(0));
    let inst = NanonisInstrument::connect(&s, TIMEOUT).await.unwrap();
    assert_eq!((inst.signals().z, inst.signals().current), (30, 0));
}

/// Brightest pixel (col, row) of a topography scan.
async fn brightest(inst: &mut NanonisInstrument) -> (usize, usize) {
    let frame = ScanFrame {
        centre_nm: (0.0, 0.0),
        size_nm: (8.0, 8.0),
        pixels: (32, 32),
        angle_deg: 0.0,
    };
    inst.set_frame(frame).await.unwrap();
    let img = inst.scan(Channel::Topography).await.unwrap();
    let k = img.data.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0;
    (k % 32, k / 32)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_scanned_up_and_down_put_the_molecule_in_the_same_place_for_each_row_order() {
    // The molecule sits off-centre (an asymmetric frame): a flipped image moves it.
    for grab in [GrabOrder::Acquisition, GrabOrder::TopFirst] {
        let mut d = Dialect::of(SignalGen::Rt);
        d.grab = grab;
        let srv = server(d).await;
        let world = srv.handle().world();
        world.world().moieties[0].pose.y = 2.0;
        let setting = match grab {
            GrabOrder::Acquisition => GrabRows::Acquisition,
            GrabOrder::TopFirst => GrabRows::TopFirst,
        };
        let mut at = vec![];
        for dir in [ScanDirection::Up, ScanDirection::Down] {
            let mut s = settings(&srv);
            (s.grab_rows, s.scan_direction) = (setting, dir);
            let mut inst = NanonisInstrument::connect(&s, TIMEOUT).await.unwrap();
            at.push(brightest(&mut inst).await);
        }
        assert_eq!(at[0], at[1], "{grab:?}: up and down disagree");
        assert!(
            at[0].1 > 16,
            "{grab:?}: y = +2 nm must be in the upper half (row 0 at the bottom): {at:?}"
        );
        // The wrong setting puts it in the lower half on a scan up: the test can fail.
        let mut s = settings(&srv);
        s.grab_rows = if setting == GrabRows::TopFirst {
            GrabRows::BottomFirst
        } else {
            GrabRows::TopFirst
        };
        let mut inst = NanonisInstrument::connect(&s, TIMEOUT).await.unwrap();
        assert!(brightest(&mut inst).await.1 < 16, "{grab:?}: a mismatched row order must show");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn continuous_scan_is_reported_read_only_and_switched_off_for_a_session() {
    for generation in [SignalGen::Slots, SignalGen::Rt] {
        let mut d = Dialect::of(generation);
        d.continuous = true;
        let srv = server(d).await;
        let s = settings(&srv);
        let probe = NanonisInstrument::open(&s, TIMEOUT).await.unwrap();
        assert_eq!(probe.continuous(), Continuous::On);
        assert!(srv.handle().records().iter().all(|r| r.name != "Scan.PropsSet"), "open() changed nothing");
        drop(probe);
        let mut inst = NanonisInstrument::connect(&s, TIMEOUT).await.unwrap();
        assert!(matches!(inst.continuous(), Continuous::SwitchedOff(_)), "{:?}", inst.continuous());
        // Two frames in a row grab finished data.
        brightest(&mut inst).await;
        brightest(&mut inst).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_half_filled_frame_is_refused_not_read() {
    // A controller that keeps continuous scan on (PropsSet refused by a fault): connect fails,
    // naming what to do; a session never grabs a half-filled frame.
    let mut d = Dialect::of(SignalGen::Rt);
    d.continuous = true;
    let srv = server(d).await;
    for _ in 0..3 {
        srv.handle().inject(mamstm::instrument::nanonis::server::Fault {
            command: "Scan.PropsSet".into(),
            action: mamstm::instrument::nanonis::server::FaultAction::Error("not now".into()),
            while_dragging: false,
        });
    }
    let e = NanonisInstrument::connect(&settings(&srv), TIMEOUT).await.unwrap_err().to_string();
    assert!(e.contains("continuous scan is on") && e.contains("props_layout"), "{e}");
    // Read-only, the scan itself refuses the unfinished frame.
    let mut inst = NanonisInstrument::open(&settings(&srv), TIMEOUT).await.unwrap();
    let f = inst.frame();
    inst.set_frame(f).await.unwrap();
    let e = inst.scan(Channel::Topography).await.unwrap_err();
    assert!(
        matches!(&e, InstrumentError::Refused { detail, .. } if detail.contains("not finished")),
        "{e}"
    );
}

#[test]
fn tiprec_orientation_is_read_from_the_channel_count() {
    let s = NanonisSettings::default();
    let sig = Signals {
        generation: Generation::Rt,
        z: 30,
        current: 3,
        how: [String::new(), String::new()],
        version: None,
    };
    // Three samples of current (1, 2, 3 nA) and Z, both layouts.
    let rows_channels = [1e-9, 2e-9, 3e-9, 5e-9, 5.1e-9, 5.2e-9];
    let rows_samples = [1e-9, 5e-9, 2e-9, 5.1e-9, 3e-9, 5.2e-9];
    let a = tiprec_trace(&[3, 30], 2, 3, &rows_channels, &s, &sig, 1.0).unwrap();
    let b = tiprec_trace(&[3, 30], 3, 2, &rows_samples, &s, &sig, 1.0).unwrap();
    assert_eq!(a.current_pa, b.current_pa);
    assert_eq!(a.z_nm, b.z_nm);
    assert!((a.current_pa[2] - 3000.0).abs() < 1e-2 && (a.z_nm[2] - 0.2).abs() < 1e-4, "{a:?}");
    // Square and ambiguous: the setting decides; a shape matching neither is an error.
    let mut fixed = s.clone();
    fixed.tiprec_rows = TipRecRows::Samples;
    let c = tiprec_trace(&[3, 30], 2, 2, &[1e-9, 5e-9, 2e-9, 5.1e-9], &fixed, &sig, 1.0).unwrap();
    assert!((c.current_pa[1] - 2000.0).abs() < 1e-2, "{c:?}");
    assert!(tiprec_trace(&[3, 30], 4, 5, &[0.0; 20], &s, &sig, 1.0).is_err());
}

fn error_body(status: u32, text: &str) -> Vec<u8> {
    let mut w = Writer::new();
    w.f32(1.5).u32(status).sized_str(text);
    w.0
}

#[test]
fn error_section_every_nonzero_status_and_any_description_is_an_error() {
    assert_eq!(parse_reply(Shape::F32, &error_body(0, "")).unwrap(), (Reply::F32(1.5), None));
    let (_, e) = parse_reply(Shape::F32, &error_body(1, "")).unwrap();
    assert!(e.unwrap().contains("no description"));
    let (_, e) = parse_reply(Shape::F32, &error_body(7, "odd")).unwrap();
    assert_eq!(e.as_deref(), Some("error status 7: odd"));
    let (_, e) = parse_reply(Shape::F32, &error_body(0, "Z-Controller busy")).unwrap();
    assert_eq!(e.as_deref(), Some("Z-Controller busy"));
    // status0_description = "ignore": the description under status 0 is logged, not an error.
    let body = error_body(0, "Z-Controller busy");
    let mut r = Reader::new(&body[4..]);
    assert_eq!(r.error_section_with(true).unwrap(), None);
}

#[test]
fn props_get_reads_the_short_and_the_grown_layout() {
    let mut short = Writer::new();
    short.u32(1).u32(0).u32(2).sized_str("img").sized_str("").u32(0).sized_str("");
    assert_eq!(
        parse_reply(Shape::Props, &short.0).unwrap().0,
        Reply::Props {
            continuous: 1,
            bouncy: 0,
            autosave: 2
        }
    );
    let mut long = Writer::new();
    long.u32(0).u32(1).u32(0).sized_str("img").sized_str("c");
    long.strings(&["Z".into(), "I".into()])
        .i32(2)
        .i32s(&[1, 1])
        .i32(2)
        .i32(1)
        .sized_str("p1")
        .sized_str("p2")
        .u32(1);
    long.u32(0).sized_str("");
    assert_eq!(
        parse_reply(Shape::Props, &long.0).unwrap().0,
        Reply::Props {
            continuous: 0,
            bouncy: 1,
            autosave: 0
        }
    );
    // The three PropsSet layouts parse back to themselves.
    use mamstm::instrument::nanonis::commands::PropsLayout::*;
    for layout in [R10862, R13742, R14718] {
        let c = Command::ScanPropsSet {
            continuous: 2,
            bouncy: 0,
            autosave: 0,
            series: String::new(),
            comment: String::new(),
            layout,
        };
        assert_eq!(Command::parse("Scan.PropsSet", &c.body()).unwrap(), Some(c));
    }
}

/// The I_max watch reads the current once per acquisition period (20 ms here), not every
/// `poll_ms` (2 ms): Current.Get returns the value published once a period.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_current_watch_polls_once_per_acquisition_period() {
    let srv = server(Dialect::of(SignalGen::Rt)).await;
    let mut inst = NanonisInstrument::connect(&settings(&srv), TIMEOUT).await.unwrap();
    let n0 = srv.handle().records().len();
    let p = mamstm::instrument::PulseSpec {
        approach_nm: 0.1,
        bias_mv: 300.0,
        duration_s: 0.2,
        i_max_pa: 1e6,
    };
    let t0 = std::time::Instant::now();
    inst.pulse(p).await.unwrap();
    let took_s = t0.elapsed().as_secs_f64();
    let polls = srv.handle().records()[n0..].iter().filter(|r| r.name == "Current.Get").count();
    // 0.2 s / 20 ms = 10 (a 2 ms poll would make ~100). A loaded machine wakes the watch late,
    // so fewer may come, never more than one a period of the time the pulse really took.
    let most = (took_s / 0.020).ceil() as usize + 2;
    assert!(
        (1..=most.min(15)).contains(&polls),
        "{polls} Current.Get during a 0.2 s pulse that took {took_s:.3} s"
    );
}

/// The sessions here run with `NanonisSettings::default()`: that is the shipped config's
/// `[instrument.nanonis]` (and its `[safety]` the default envelope), so they test what ships.
#[test]
fn the_shipped_config_is_the_default_nanonis_settings() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/mamstm.toml");
    let s = mamstm::config::settings::Settings::load(&path, true).unwrap();
    assert_eq!(s.instrument.nanonis, NanonisSettings::default());
    assert_eq!(s.safety, mamstm::config::envelope::SafetySettings::default());
}
