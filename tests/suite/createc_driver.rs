//! The CreaTec driver on its own over the fake STMAFM: positions reach STMAFM as the right
//! pixels, failures still restore feedback and imaging conditions, limits refuse before any
//! call, and on Linux `kind = "createc"` stops `mamstm run` with one line before anything else.
#[cfg(unix)] // its process-spawning tests are Unix-only
use crate::spawn_common::Retry;

use mamstm::config::createc::{CreatecApi, CreatecSettings};
use mamstm::config::input::InputFile;
use mamstm::config::settings::Settings;
use mamstm::image::ScanFrame;
use mamstm::instrument::createc::CreatecInstrument;
use mamstm::instrument::createc::fake::{FakeHandle, FakeStmafm};
use mamstm::instrument::createc::transport::{Transport, Value};
use mamstm::instrument::{Channel, DragSpec, Instrument, InstrumentError, InstrumentResult, PulseSpec};
use mamstm::session::run::MoietyPlan;
use mamstm::session::simulated::sim_instrument;
use std::path::Path;

/// The fake, failing every call to one name.
#[derive(Debug)]
struct Faulty {
    inner: FakeStmafm,
    fail: &'static str,
}

impl Transport for Faulty {
    fn describe(&self) -> String {
        "faulty fake".into()
    }
    async fn invoke(&mut self, name: &str, args: Vec<Value>) -> InstrumentResult<Value> {
        if name == self.fail {
            return Err(InstrumentError::Refused {
                command: name.into(),
                detail: "injected".into(),
            });
        }
        self.inner.invoke(name, args).await
    }
}

fn fake() -> (FakeStmafm, FakeHandle) {
    let input = InputFile::default().validate(Path::new(".")).unwrap();
    let plans = [MoietyPlan {
        position_nm: (0.0, 0.0),
        goals: vec![(1.0, 0.0)],
    }];
    let f = FakeStmafm::new(sim_instrument(&input, &Settings::default(), &plans, 3, false), 10.0);
    let h = f.handle();
    (f, h)
}

fn settings(api: CreatecApi) -> CreatecSettings {
    CreatecSettings {
        api,
        poll_ms: 10,
        // The legacy API cannot write the pulse length, drag speed and drag feedback.
        accept_stmafm_settings: api == CreatecApi::Legacy,
        ..Default::default()
    }
}

const FRAME: ScanFrame = ScanFrame {
    centre_nm: (0.5, -0.25),
    size_nm: (6.0, 6.0),
    pixels: (64, 64),
    angle_deg: 0.0,
};

#[tokio::test]
async fn a_pulse_lands_within_half_a_pixel_of_its_target_in_both_apis() {
    for api in [CreatecApi::Getp, CreatecApi::Legacy] {
        let (f, h) = fake();
        let mut inst = CreatecInstrument::connect(f, &settings(api)).await.unwrap();
        inst.set_frame(FRAME).await.unwrap();
        let img = inst.scan(Channel::Topography).await.unwrap();
        let (px, py) = img.frame.pixel_nm();
        for target in [(1.23, 0.77), (-2.0, -3.1), (3.4, 2.6)] {
            inst.move_tip(target, 10.0).await.unwrap();
            let p = PulseSpec {
                approach_nm: 0.2,
                bias_mv: 500.0,
                duration_s: 0.01,
                i_max_pa: 500.0,
            };
            inst.pulse(p).await.unwrap();
            let tip = h.world.world().tip;
            assert!(
                (tip.0 - target.0).abs() <= px / 2.0 + 1e-9 && (tip.1 - target.1).abs() <= py / 2.0 + 1e-9,
                "{api:?}: pulse at {tip:?} for {target:?} (pixel {px:.4} × {py:.4} nm)"
            );
        }
        let pulses = h
            .calls()
            .iter()
            .filter(|c| c.contains("TIP-FORM.CMD.START") || *c == "btn_tipform")
            .count();
        assert_eq!(pulses, 3, "{api:?}");
        assert!(h.world.world().feedback);
    }
}

#[tokio::test]
async fn a_failed_drag_still_restores_feedback_and_imaging() {
    let (f, h) = fake();
    let mut inst = CreatecInstrument::connect(Faulty { inner: f, fail: "latmanip" }, &settings(CreatecApi::Getp))
        .await
        .unwrap();
    inst.set_frame(FRAME).await.unwrap();
    let imaging = inst.imaging().await.unwrap();
    h.world.world().feedback = false; // as if STMAFM had left it off
    h.world.world().imaging.bias_mv = 60.0; // and the bias elsewhere
    let d = DragSpec {
        approach_nm: 0.1,
        bias_mv: 20.0,
        start_nm: (-1.0, 0.0),
        end_nm: (1.0, 0.0),
        speed_nm_s: 2.0,
    };
    let e = inst.drag(d).await.unwrap_err();
    assert!(matches!(e, InstrumentError::Refused { ref detail, .. } if detail == "injected"), "{e}");
    let calls = h.calls();
    // Feedback on, then the bias read and ramped back (docs/safety.md, "Ramps").
    let fb = calls.iter().rposition(|c| c == "setp DSP.CHK.FBON").expect("feedback switched on");
    let tail = &calls[fb..];
    assert!(tail.iter().filter(|c| *c == "setp SCAN.BIASVOLTAGE.VOLT").count() >= 2, "{tail:?}");
    assert!(h.world.world().feedback, "feedback back on");
    assert_eq!(h.world.world().imaging, imaging);
}

#[tokio::test]
async fn a_drag_leaving_the_frame_gets_a_wider_frame_and_the_old_one_back() {
    let (f, h) = fake();
    let mut inst = CreatecInstrument::connect(f, &settings(CreatecApi::Getp)).await.unwrap();
    inst.set_frame(FRAME).await.unwrap();
    let d = DragSpec {
        approach_nm: 0.1,
        bias_mv: 20.0,
        start_nm: (0.0, 0.0),
        end_nm: (9.0, 0.0),
        speed_nm_s: 2.0,
    };
    inst.drag(d).await.unwrap();
    let tip = h.world.world().tip;
    // The temporary frame is 11 nm over 64 pixels: within half a pixel of the end.
    assert!(
        (tip.0 - 9.0).abs() <= 11.0 / 128.0 + 1e-9 && tip.1.abs() <= 11.0 / 128.0 + 1e-9,
        "tip {tip:?}"
    );
    let offsets = h.calls().iter().filter(|c| c.as_str() == "setp STMAFM.CMD.SETXYOFF.VOLT").count();
    assert_eq!(offsets, 3, "the frame, the wide frame, the frame again");
    let img = inst.scan(Channel::Topography).await.unwrap();
    assert_eq!(img.frame, FRAME, "the session's frame is back");
}

/// After the local strategy's 3 nm, 20-pixel frame (0.15 nm a pixel) a pulse 2 nm away lies
/// outside it: it gets a frame of its own at ≤ 0.1 nm a pixel, lands within half of that, and
/// the session's frame comes back.
#[tokio::test]
async fn a_pulse_outside_a_small_frame_gets_a_fine_frame_and_the_old_one_back() {
    for api in [CreatecApi::Getp, CreatecApi::Legacy] {
        let (f, h) = fake();
        let mut inst = CreatecInstrument::connect(f, &settings(api)).await.unwrap();
        let small = ScanFrame::square((0.0, 0.0), 3.0, 20);
        inst.set_frame(small).await.unwrap();
        let kept = inst.scan(Channel::Topography).await.unwrap().frame;
        inst.move_tip((2.0, 0.5), 10.0).await.unwrap();
        let p = PulseSpec {
            approach_nm: 0.2,
            bias_mv: 600.0,
            duration_s: 0.05,
            i_max_pa: 500.0,
        };
        inst.pulse(p).await.unwrap();
        let tip = h.world.world().tip;
        assert!(
            (tip.0 - 2.0).abs() <= 0.05 + 1e-3 && (tip.1 - 0.5).abs() <= 0.05 + 1e-3,
            "{api:?}: tip {tip:?}"
        );
        let img = inst.scan(Channel::Topography).await.unwrap();
        assert_eq!(img.frame, kept, "{api:?}: the session's frame is back");
    }
}

#[tokio::test]
async fn limits_refuse_before_anything_is_sent() {
    let (f, h) = fake();
    let mut inst = CreatecInstrument::connect(f, &settings(CreatecApi::Getp)).await.unwrap();
    inst.set_frame(FRAME).await.unwrap();
    let n = h.calls().len();
    // A tip target is only remembered (the pulse there gets a frame that holds it).
    inst.move_tip((10.0, 0.0), 5.0).await.unwrap();
    let d = DragSpec {
        approach_nm: 0.6, // 50 pA · exp(12) ≫ the 50 nA cap
        bias_mv: 20.0,
        start_nm: (0.0, 0.0),
        end_nm: (1.0, 0.0),
        speed_nm_s: 2.0,
    };
    let e = inst.drag(d).await.unwrap_err();
    assert!(e.to_string().contains("instrument.createc.max_latman_setpoint_pA"), "{e}");
    assert_eq!(h.calls().len(), n, "nothing reached STMAFM");
}

#[tokio::test]
async fn unknown_names_and_bad_answers_are_errors() {
    let (f, _) = fake();
    let mut inst = CreatecInstrument::connect(Faulty { inner: f, fail: "scandata" }, &settings(CreatecApi::Legacy))
        .await
        .unwrap();
    inst.set_frame(FRAME).await.unwrap();
    let e = inst.scan(Channel::Topography).await.unwrap_err();
    assert!(e.to_string().contains("injected"), "{e}");
    let (f, _) = fake();
    let e = CreatecInstrument::connect(Faulty { inner: f, fail: "getparam" }, &settings(CreatecApi::Legacy))
        .await
        .unwrap_err();
    assert!(e.to_string().contains("injected"), "{e}");
}

#[cfg(not(windows))]
#[test]
fn run_with_kind_createc_stops_with_one_line_before_anything_else() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("c.toml"), "[instrument]\nkind = \"createc\"\n").unwrap();
    let input = Path::new(env!("CARGO_MANIFEST_DIR")).join("input.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir.path())
        .stdin(std::process::Stdio::null())
        .args(["run", "--headless", "--config", "c.toml", "--input", input.to_str().unwrap()])
        .output_retry()
        .unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("instrument.kind = \"createc\" needs Windows"), "{err}");
    assert!(!dir.path().join("runs").exists(), "no run directory was made");
    std::fs::write(dir.path().join("s.toml"), "[instrument]\nkind = \"sim\"\n").unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir.path())
        .args([
            "run",
            "--headless",
            "--config",
            "s.toml",
            "--input",
            input.to_str().unwrap(),
            "--record",
            "t.jsonl",
        ])
        .output_retry()
        .unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("--record: only with instrument.kind = \"createc\""), "{err}");
}

/// The driver script of the committed transcript: what a short real session does.
async fn script<T: Transport>(inst: &mut CreatecInstrument<T>) -> InstrumentResult<Vec<f32>> {
    let frame = ScanFrame::square((0.0, 0.0), 4.0, 16);
    inst.set_frame(frame).await?;
    let img = inst.scan(Channel::Topography).await?;
    inst.move_tip((0.4, 0.3), 10.0).await?;
    let p = PulseSpec {
        approach_nm: 0.2,
        bias_mv: 600.0,
        duration_s: 0.05,
        i_max_pa: 500.0,
    };
    inst.pulse(p).await?;
    let d = DragSpec {
        approach_nm: 0.2,
        bias_mv: 20.0,
        start_nm: (-1.0, 0.0),
        end_nm: (1.0, 0.5),
        speed_nm_s: 2.0,
    };
    inst.drag(d).await?;
    inst.safe_state().await?;
    Ok(img.data)
}

const TRANSCRIPT: &str = "tests/fixtures/createc/short_session.jsonl";

/// Writes the committed transcript (run by hand after a deliberate change of the driver's calls:
/// `cargo test --release --test createc_driver -- --ignored record_the_transcript`).
#[tokio::test]
#[ignore]
async fn record_the_transcript() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(TRANSCRIPT);
    let _ = std::fs::remove_file(&path);
    let (f, _) = fake();
    let rec = mamstm::instrument::createc::transport::Recorder::create(f, &path).unwrap();
    let mut inst = CreatecInstrument::connect(rec, &settings(CreatecApi::Getp)).await.unwrap();
    script(&mut inst).await.unwrap();
}

/// A transcript recorded once (as a user would send one) replays call for call, results included.
#[tokio::test]
async fn the_committed_transcript_replays_call_for_call() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(TRANSCRIPT);
    let replay = mamstm::instrument::createc::replay::Replay::load(&path).unwrap();
    let total = replay.remaining();
    let mut inst = CreatecInstrument::connect(replay, &settings(CreatecApi::Getp)).await.unwrap();
    let img = script(&mut inst).await.unwrap();
    assert_eq!(img.len(), 16 * 16);
    // The same script over the live fake gives the same image: the transcript holds real answers.
    let (f, _) = fake();
    let mut live = CreatecInstrument::connect(f, &settings(CreatecApi::Getp)).await.unwrap();
    assert_eq!(script(&mut live).await.unwrap(), img);
    assert!(total > 40, "{total} exchanges");
    let text = std::fs::read_to_string(&path).unwrap();
    let edited = text.replacen("TIP-FORM.VOLTAGE.VOLT", "TIP-FORM.VOLTAGE.MV", 1);
    let mut r = CreatecInstrument::connect(
        mamstm::instrument::createc::replay::Replay::parse("edited", &edited).unwrap(),
        &settings(CreatecApi::Getp),
    )
    .await
    .unwrap();
    let e = script(&mut r).await.unwrap_err().to_string();
    assert!(e.contains("recorded setp(\"TIP-FORM.VOLTAGE.MV\""), "{e}");
}
