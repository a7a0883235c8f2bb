//! Issue 23, "day one on a real controller": the `.dat` offsets of the public clients (the fake's
//! `.dat` and the live image put every adsorbate in the same place), `DATA.SCAN` flat or 2-D,
//! transitional scan status 1, the Z-limit withdraw, and the rehearsal `transport = "fake"`
//! through the binary.
use crate::spawn_common::Retry;

use mamstm::config::createc::{CreatecApi, CreatecSettings};
use mamstm::config::input::InputFile;
use mamstm::config::settings::Settings;
use mamstm::formats::{self, Direction};
use mamstm::image::{ScanFrame, ScanImage};
use mamstm::instrument::createc::CreatecInstrument;
use mamstm::instrument::createc::fake::{FakeHandle, FakeOptions, FakeStmafm, StatusScript};
use mamstm::instrument::createc::transport::{Exchange, Transport, Value};
use mamstm::instrument::{Channel, DragSpec, Instrument, InstrumentResult, PulseSpec};
use mamstm::session::run::MoietyPlan;
use mamstm::session::simulated::sim_instrument;
use mamstm::vision::{DetectParams, Detection, Shape, detect};
use std::path::Path;

const MOIETIES: [(f64, f64); 3] = [(-2.5, 2.0), (2.5, -2.0), (1.5, 2.8)];

fn fake(opts: FakeOptions) -> (FakeStmafm, FakeHandle) {
    let input = InputFile::default().validate(Path::new(".")).unwrap();
    let plans: Vec<MoietyPlan> = MOIETIES
        .iter()
        .map(|&p| MoietyPlan {
            position_nm: p,
            goals: vec![(0.0, 0.0)],
        })
        .collect();
    let f = FakeStmafm::with_options(sim_instrument(&input, &Settings::default(), &plans, 3, false), 10.0, opts);
    let h = f.handle();
    (f, h)
}

fn settings(api: CreatecApi) -> CreatecSettings {
    CreatecSettings {
        api,
        poll_ms: 10,
        ..Default::default()
    }
}

fn frame(angle_deg: f64) -> ScanFrame {
    ScanFrame {
        centre_nm: (0.7, -0.4),
        size_nm: (10.0, 10.0),
        pixels: (96, 96),
        angle_deg,
    }
}

fn found(img: &ScanImage) -> Vec<Detection> {
    let m = InputFile::default().moiety;
    detect(img, &DetectParams::for_moiety(m.length_nm, m.width_nm, m.isotropic), Shape::Auto).detections
}

#[tokio::test]
async fn the_fakes_dat_file_puts_every_adsorbate_where_the_live_image_does() {
    for api in [CreatecApi::Getp, CreatecApi::Legacy] {
        for angle in [0.0, 30.0] {
            let dir = tempfile::tempdir().unwrap();
            let (f, h) = fake(FakeOptions {
                dat_dir: Some(dir.path().to_path_buf()),
                ..Default::default()
            });
            let mut inst = CreatecInstrument::connect(f, &settings(api)).await.unwrap();
            inst.set_frame(frame(angle)).await.unwrap();
            let live = inst.scan(Channel::Topography).await.unwrap();
            let files = h.dat_files();
            assert_eq!(files.len(), 1, "one .dat per scan");
            let scan = formats::read(&files[0]).unwrap_or_else(|e| panic!("{e}"));
            let img = &scan.channel(None, Direction::Forward).unwrap().image;
            let (a, b) = (&live.frame, &img.frame);
            let px = a.pixel_nm().0;
            assert!(
                (a.centre_nm.0 - b.centre_nm.0).hypot(a.centre_nm.1 - b.centre_nm.1) < 1e-6 && (a.angle_deg - b.angle_deg).abs() < 1e-9,
                "{api:?} {angle}°: live frame {a:?}, .dat frame {b:?}"
            );
            let (l, d) = (found(&live), found(img));
            let mut worst = 0f64;
            assert_eq!(l.len(), MOIETIES.len(), "{api:?} {angle}°: live {l:#?}");
            assert_eq!(d.len(), l.len(), "{api:?} {angle}°: .dat {d:#?}");
            for p in &l {
                let near = d.iter().map(|q| (p.x_nm - q.x_nm).hypot(p.y_nm - q.y_nm)).fold(f64::INFINITY, f64::min);
                assert!(
                    near < px,
                    "{api:?} {angle}°: live ({:.3}, {:.3}) nm has no .dat detection within a pixel: {near:.4} nm",
                    p.x_nm,
                    p.y_nm
                );
                worst = worst.max(near);
            }
            for t in MOIETIES {
                let near = l.iter().map(|q| (t.0 - q.x_nm).hypot(t.1 - q.y_nm)).fold(f64::INFINITY, f64::min);
                assert!(
                    near < 3.0 * px,
                    "{api:?} {angle}°: the simulated moiety at {t:?} is {near:.3} nm from a detection"
                );
            }
            eprintln!(
                "{api:?} {angle}°: {} adsorbates, .dat vs live at most {worst:.2e} nm apart (pixel {px:.3} nm)",
                l.len()
            );
        }
    }
}

/// A transport answering `DATA.SCAN` with the first three values only.
#[derive(Debug)]
struct Short(FakeStmafm);

impl Transport for Short {
    fn describe(&self) -> String {
        "short".into()
    }
    async fn invoke(&mut self, name: &str, args: Vec<Value>) -> InstrumentResult<Value> {
        let data = matches!(args.first(), Some(Value::Str(k)) if k == "DATA.SCAN");
        match self.0.invoke(name, args).await? {
            Value::List(xs) if data => Ok(Value::List(xs.into_iter().take(3).collect())),
            v => Ok(v),
        }
    }
}

#[tokio::test]
async fn flat_and_two_dimensional_scan_data_give_the_same_image() {
    let mut images = vec![];
    for flat in [false, true] {
        let (f, h) = fake(FakeOptions {
            flat_scan_data: flat,
            ..Default::default()
        });
        let mut inst = CreatecInstrument::connect(f, &settings(CreatecApi::Getp)).await.unwrap();
        inst.set_frame(frame(0.0)).await.unwrap();
        images.push(inst.scan(Channel::Topography).await.unwrap());
        assert!(h.calls().contains(&"getp DATA.SCAN".to_string()));
    }
    assert!(images[0] == images[1], "flat and 2-D answers differ");
    assert_eq!(found(&images[1]).len(), MOIETIES.len());
    let (f, _) = fake(FakeOptions {
        flat_scan_data: true,
        ..Default::default()
    });
    let mut inst = CreatecInstrument::connect(Short(f), &settings(CreatecApi::Getp)).await.unwrap();
    inst.set_frame(frame(0.0)).await.unwrap();
    let e = inst.scan(Channel::Topography).await.unwrap_err().to_string();
    assert!(e.contains("a flat answer of 3 values does not fit the 96×96 frame: expected 9216"), "{e}");
}

#[tokio::test]
async fn status_one_before_and_after_a_scan_is_waited_out() {
    for api in [CreatecApi::Getp, CreatecApi::Legacy] {
        let (f, _) = fake(FakeOptions::default());
        let mut plain = CreatecInstrument::connect(f, &settings(api)).await.unwrap();
        plain.set_frame(frame(0.0)).await.unwrap();
        let want = plain.scan(Channel::Topography).await.unwrap();
        let (f, h) = fake(FakeOptions {
            status: StatusScript::Transitional,
            ..Default::default()
        });
        let mut inst = CreatecInstrument::connect(f, &settings(api)).await.unwrap();
        inst.set_frame(frame(0.0)).await.unwrap();
        let n0 = h.calls().len();
        let got = inst.scan(Channel::Topography).await.unwrap();
        assert!(got.frame == want.frame && got.data == want.data, "{api:?}: not the plain fake's image");
        let polls = h.calls()[n0..]
            .iter()
            .filter(|c| c.contains("STMAFM.SCANSTATUS") || *c == "scanstatus")
            .count();
        // 1, 1, 2, 2, then 1 for three polls: the scan is over.
        assert_eq!(polls, 7, "{api:?}: {:?}", &h.calls()[n0..]);
    }
    let (f, _) = fake(FakeOptions {
        status: StatusScript::NeverStarts,
        ..Default::default()
    });
    let mut inst = CreatecInstrument::connect(f, &settings(CreatecApi::Getp)).await.unwrap();
    let t0 = std::time::Instant::now();
    let e = inst.scan(Channel::Topography).await.unwrap_err().to_string();
    assert!(e.contains("the scan never started"), "{e}");
    assert!(t0.elapsed().as_secs_f64() < 5.0, "{:?}", t0.elapsed());
}

async fn setp(f: &mut FakeStmafm, key: &str, v: Value) -> Value {
    f.invoke("setp", vec![Value::Str(key.into()), v]).await.unwrap()
}

/// The spread of the topography STMAFM returns for a scan started by hand.
async fn raw_scan_spread(f: &mut FakeStmafm) -> f64 {
    setp(f, "STMAFM.BTN.START", Value::Str(String::new())).await;
    let pair = Value::List(vec![Value::Int(1), Value::Int(4)]);
    match f.invoke("getp", vec![Value::Str("DATA.SCAN".into()), pair]).await.unwrap() {
        Value::Matrix { data, .. } => {
            let (lo, hi) = data.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
            hi - lo
        }
        other => panic!("{other}"),
    }
}

#[tokio::test]
async fn withdraw_holds_the_tip_back_until_the_operator_releases_it() {
    let (f, h) = fake(FakeOptions::default());
    let mut inst = CreatecInstrument::connect(f, &settings(CreatecApi::Getp)).await.unwrap();
    inst.set_frame(frame(0.0)).await.unwrap();
    inst.move_tip((0.0, 0.0), 5.0).await.unwrap();
    inst.withdraw().await.unwrap();
    assert!(h.zlimit_on() && inst.is_withdrawn());
    let calls = h.calls();
    let at = calls.iter().position(|c| c == "setp STMAFM.BTN.STOP").expect("STOP first");
    assert_eq!(
        &calls[at..],
        [
            "setp STMAFM.BTN.STOP",
            "setp SLIDER.ZLIMIT.RETRACT.NM",
            "setp SLIDER.ZLIMIT.ON",
            "getp SLIDER.ZLIMIT.ON"
        ],
        "ScanFlow's emergency stop, read back"
    );
    let n = h.calls().len();
    let pulse = PulseSpec {
        approach_nm: 0.2,
        bias_mv: 500.0,
        duration_s: 0.01,
        i_max_pa: 500.0,
    };
    let drag = DragSpec {
        approach_nm: 0.1,
        bias_mv: 20.0,
        start_nm: (-1.0, 0.0),
        end_nm: (1.0, 0.0),
        speed_nm_s: 2.0,
    };
    for e in [
        inst.scan(Channel::Topography).await.map(|_| ()),
        inst.pulse(pulse).await.map(|_| ()),
        inst.drag(drag).await.map(|_| ()),
        inst.set_frame(frame(0.0)).await,
        inst.move_tip((1.0, 0.0), 5.0).await,
    ] {
        let e = e.unwrap_err().to_string();
        assert!(e.contains("the tip is withdrawn") && e.contains("never releases it"), "{e}");
    }
    assert_eq!(h.calls().len(), n, "nothing reached STMAFM");
    inst.safe_state().await.unwrap();
    assert!(h.zlimit_on(), "safe_state keeps the Z limit on");
    assert!(
        !h.calls()[n..].iter().any(|c| c.contains("ZLIMIT") || c.contains("BIAS")),
        "{:?}",
        &h.calls()[n..]
    );
    // STMAFM scans flat while the tip is held back, and a new run refuses to start.
    let mut f = inst.into_transport();
    assert!(raw_scan_spread(&mut f).await < 1e-9, "flat while retracted");
    let e = CreatecInstrument::connect(f, &settings(CreatecApi::Getp)).await.unwrap_err().to_string();
    assert!(e.contains("the Z limit is on") && e.contains("release it in STMAFM"), "{e}");
    // The operator releases it in STMAFM: the tip tunnels again and a run may start.
    let (mut f, h) = fake(FakeOptions::default());
    setp(&mut f, "SLIDER.ZLIMIT.ON", Value::Str("ON".into())).await;
    assert!(h.zlimit_on());
    setp(&mut f, "SLIDER.ZLIMIT.ON", Value::Str("OFF".into())).await;
    assert!(raw_scan_spread(&mut f).await > 1e-6, "an image again");
    let mut inst = CreatecInstrument::connect(f, &settings(CreatecApi::Getp)).await.unwrap();
    inst.set_frame(frame(0.0)).await.unwrap();
    assert_eq!(found(&inst.scan(Channel::Topography).await.unwrap()).len(), MOIETIES.len());
    // The legacy API has no Z-limit name: refused before anything is sent.
    let (f, h) = fake(FakeOptions::default());
    let mut inst = CreatecInstrument::connect(f, &settings(CreatecApi::Legacy)).await.unwrap();
    let n = h.calls().len();
    let e = inst.withdraw().await.unwrap_err().to_string();
    assert!(e.contains("no Z-limit name is known") && e.contains("legacy"), "{e}");
    assert_eq!(h.calls().len(), n);
}

fn mamstm(dir: &Path, config: &str, extra: &[&str]) -> std::process::Output {
    std::fs::write(dir.join("c.toml"), config).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (input, goals) = (root.join("input.json"), root.join("tests/fixtures/goals/one_goal.toml"));
    let mut args = vec!["run", "--headless", "--fast", "--config", "c.toml", "--runs-dir", "runs"];
    args.extend([
        "--input",
        input.to_str().unwrap(),
        "--goals",
        goals.to_str().unwrap(),
        "--max-steps",
        "400",
    ]);
    args.extend(extra);
    std::process::Command::new(env!("CARGO_BIN_EXE_mamstm"))
        .current_dir(dir)
        .stdin(std::process::Stdio::null())
        .args(args)
        .output_retry()
        .unwrap()
}

#[test]
fn a_createc_rehearsal_runs_over_the_fake_from_the_command_line_and_records_every_call() {
    let dir = tempfile::tempdir().unwrap();
    let config = "[instrument]\nkind = \"createc\"\n[instrument.createc]\ntransport = \"fake\"\npoll_ms = 10\n";
    let out = mamstm(dir.path(), config, &["--record", "stmafm.jsonl"]);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(0), "{stdout}\n{stderr}");
    assert!(stdout.contains("all goals reached"), "{stdout}");
    let text = std::fs::read_to_string(dir.path().join("stmafm.jsonl")).unwrap();
    let calls: Vec<Exchange> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let has = |k: &str| calls.iter().any(|c| c.args.first() == Some(&Value::Str(k.into())) || c.name == k);
    assert!(has("STMAFM.BTN.START") && has("DATA.SCAN"), "{} calls", calls.len());
    assert!(has("TIP-FORM.CMD.START") || has("latmanip"), "a manipulation reached the fake STMAFM");
    assert!(calls.len() > 50, "{} calls", calls.len());
    eprintln!("rehearsal: {} STMAFM calls recorded", calls.len());
    // The new key is checked with one line naming it and its values.
    let out = mamstm(dir.path(), &config.replace("\"fake\"", "\"usb\""), &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("instrument.createc.transport") && err.contains("com") && err.contains("fake"),
        "{err}"
    );
}

#[tokio::test]
async fn legacy_manipulations_whose_safety_parameters_cannot_be_written_are_refused() {
    let (f, h) = fake(FakeOptions::default());
    let mut inst = CreatecInstrument::connect(f, &settings(CreatecApi::Legacy)).await.unwrap();
    inst.set_frame(frame(0.0)).await.unwrap();
    inst.move_tip((0.0, 0.0), 5.0).await.unwrap();
    let n = h.calls().len();
    let pulse = PulseSpec {
        approach_nm: 0.2,
        bias_mv: 500.0,
        duration_s: 0.01,
        i_max_pa: 500.0,
    };
    let e = inst.pulse(pulse).await.unwrap_err().to_string();
    assert!(e.contains("tip-form pulse length (s)") && e.contains("accept_stmafm_settings"), "{e}");
    let drag = DragSpec {
        approach_nm: 0.1,
        bias_mv: 20.0,
        start_nm: (-1.0, 0.0),
        end_nm: (1.0, 0.0),
        speed_nm_s: 2.0,
    };
    let e = inst.drag(drag).await.unwrap_err().to_string();
    assert!(e.contains("lateral-manipulation tip speed (nm/s), feedback during the drag"), "{e}");
    assert_eq!(h.calls().len(), n, "nothing reached STMAFM");
    // Accepted explicitly, they run with STMAFM's own values.
    let (f, h) = fake(FakeOptions::default());
    let s = CreatecSettings {
        accept_stmafm_settings: true,
        ..settings(CreatecApi::Legacy)
    };
    let mut inst = CreatecInstrument::connect(f, &s).await.unwrap();
    inst.set_frame(frame(0.0)).await.unwrap();
    inst.move_tip((0.0, 0.0), 5.0).await.unwrap();
    inst.pulse(pulse).await.unwrap();
    inst.drag(drag).await.unwrap();
    assert!(h.calls().contains(&"btn_tipform".to_string()) && h.calls().contains(&"latmanip".to_string()));
}
