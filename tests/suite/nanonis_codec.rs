//! Codec golden vectors (from the spec's FolMe examples) and fuzzing of every decoder.

use mamstm::instrument::nanonis::codec::{MAX_BODY, Reader, decode_header, split_frame};
use mamstm::instrument::nanonis::commands::Command;
use mamstm::instrument::nanonis::replies::{Reply, Shape, parse_reply};
use proptest::prelude::*;

fn hex(s: &str) -> Vec<u8> {
    let s: String = s.chars().filter(|c| !c.is_whitespace()).collect();
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

const FOLME_GET_NAME: &str = "466F 6C4D 652E 5859 506F 7347 6574 0000 0000 0000 0000 0000 0000 0000 0000 0000";
const FOLME_SET_NAME: &str = "466F 6C4D 652E 5859 506F 7353 6574 0000 0000 0000 0000 0000 0000 0000 0000 0000";

#[test]
fn spec_example_folme_xyposget_request() {
    let want = hex(&format!("{FOLME_GET_NAME} 0000 0004 0001 0000 0000 0001"));
    assert_eq!(Command::FolMeXYPosGet { wait: 1 }.frame(), want);
}

#[test]
fn spec_example_folme_xyposget_response() {
    let frame = hex(&format!(
        "{FOLME_GET_NAME} 0000 0018 0000 0000 3E35 798E E230 8C3A BE35 798E E230 8C3A 0000 0000 0000 0000"
    ));
    let (h, body, used) = split_frame(&frame, MAX_BODY).unwrap().unwrap();
    assert_eq!((h.name.as_str(), h.body_size, used), ("FolMe.XYPosGet", 24, frame.len()));
    let (reply, err) = parse_reply(Shape::Xy, body).unwrap();
    assert_eq!(reply, Reply::Xy(5e-9, -5e-9));
    assert_eq!(err, None);
    // And the server side encodes the same bytes.
    assert_eq!(Reply::Xy(5e-9, -5e-9).body(None), body);
}

#[test]
fn spec_example_folme_xyposset_request_and_response() {
    let want = hex(&format!(
        "{FOLME_SET_NAME} 0000 0014 0001 0000 3E45 798E E230 8C3A 3E50 1B2B 29A4 692B 0000 0001"
    ));
    assert_eq!(
        Command::FolMeXYPosSet {
            x_m: 10e-9,
            y_m: 15e-9,
            wait: 1
        }
        .frame(),
        want
    );
    let resp = hex(&format!("{FOLME_SET_NAME} 0000 0008 0000 0000 0000 0000 0000 0000"));
    let (_, body, _) = split_frame(&resp, MAX_BODY).unwrap().unwrap();
    assert_eq!(parse_reply(Shape::Empty, body).unwrap(), (Reply::Empty, None));
}

/// Golden bodies of the other commands, written out from the spec's argument lists.
#[test]
fn golden_request_bodies() {
    let cases: Vec<(Command, &str)> = vec![
        (Command::BiasSet { v: 0.5 }, "3F00 0000"),
        (
            Command::BiasPulse {
                wait: 0,
                width_s: 0.5,
                bias_v: 1.0,
                z_hold: 1,
                abs_rel: 2,
            },
            "0000 0000 3F00 0000 3F80 0000 0001 0002",
        ),
        (Command::ZCtrlOnOffSet { on: 1 }, "0000 0001"),
        (Command::ZCtrlZPosSet { z_m: 2.0 }, "4000 0000"),
        (Command::ZCtrlWithdraw { wait: 1, timeout_ms: -1 }, "0000 0001 FFFF FFFF"),
        (Command::FolMeSpeedSet { speed_m_s: 1.0, custom: 1 }, "3F80 0000 0000 0001"),
        (Command::ScanAction { action: 0, up: 1 }, "0000 0000 0001"),
        (
            Command::ScanFrameSet {
                cx_m: 0.0,
                cy_m: 1.0,
                w_m: 2.0,
                h_m: 2.0,
                angle_deg: 0.0,
            },
            "0000 0000 3F80 0000 4000 0000 4000 0000 0000 0000",
        ),
        (
            Command::ScanBufferSet {
                channels: vec![14, 0],
                pixels: 64,
                lines: 32,
            },
            "0000 0002 0000 000E 0000 0000 0000 0040 0000 0020",
        ),
        (Command::ScanWaitEndOfScan { timeout_ms: 1000 }, "0000 03E8"),
        (Command::ScanFrameDataGrab { channel: 14, forward: 1 }, "0000 000E 0000 0001"),
        (Command::SignalsValGet { index: 0, wait: 1 }, "0000 0000 0000 0001"),
        (Command::TipRecBufferSizeSet { size: 1000 }, "0000 03E8"),
        (Command::CurrentGet, ""),
        (Command::FolMeStop, ""),
    ];
    for (cmd, body) in cases {
        assert_eq!(cmd.body(), hex(body), "{}", cmd.name());
        assert_eq!(
            Command::parse(cmd.name(), &cmd.body()).unwrap(),
            Some(cmd.clone()),
            "{} round trip",
            cmd.name()
        );
    }
}

#[test]
fn golden_frame_data_and_error_section() {
    let r = Reply::FrameData {
        name: "Z".into(),
        rows: 1,
        cols: 2,
        data: vec![1.0, 2.0],
        up: true,
    };
    let want = hex("0000 0001 5A 0000 0001 0000 0002 3F80 0000 4000 0000 0000 0001 0000 0001 0000 0003 626164");
    assert_eq!(r.body(Some("bad")), want);
    let (back, err) = parse_reply(Shape::FrameData, &want).unwrap();
    assert_eq!((back, err.as_deref()), (r, Some("bad")));
    // An error reply without return values (unknown command) is understood too.
    let only_err = Reply::Empty.body(Some("Unknown command: X.Y"));
    assert_eq!(
        parse_reply(Shape::Xy, &only_err).unwrap(),
        (Reply::Empty, Some("Unknown command: X.Y".into()))
    );
}

fn any_command() -> impl Strategy<Value = Command> {
    prop_oneof![
        any::<f32>().prop_map(|v| Command::BiasSet { v }),
        (any::<u32>(), any::<f32>(), any::<f32>(), 0u16..3, 0u16..3).prop_map(|(wait, width_s, bias_v, z_hold, abs_rel)| Command::BiasPulse {
            wait,
            width_s,
            bias_v,
            z_hold,
            abs_rel
        }),
        (any::<f64>(), any::<f64>(), 0u32..2).prop_map(|(x_m, y_m, wait)| Command::FolMeXYPosSet { x_m, y_m, wait }),
        (proptest::collection::vec(any::<i32>(), 0..8), any::<i32>(), any::<i32>()).prop_map(|(channels, pixels, lines)| Command::ScanBufferSet {
            channels,
            pixels,
            lines
        }),
        (any::<u32>(), any::<u32>()).prop_map(|(channel, forward)| Command::ScanFrameDataGrab { channel, forward }),
    ]
}

proptest! {
    #[test]
    fn command_round_trip(cmd in any_command()) {
        let back = Command::parse(cmd.name(), &cmd.body()).unwrap().unwrap();
        // Compare bytes: NaN != NaN but must survive bit-exactly.
        prop_assert_eq!(back.body(), cmd.body());
    }

    #[test]
    fn frame_data_round_trip(rows in 0usize..6, cols in 0usize..6, up: bool, name in "[A-Za-z ]{0,12}") {
        let data: Vec<f32> = (0..rows * cols).map(|k| k as f32 * 0.5).collect();
        let r = Reply::FrameData { name, rows, cols, data, up };
        prop_assert_eq!(parse_reply(Shape::FrameData, &r.body(None)).unwrap(), (r, None));
    }

    #[test]
    fn decoders_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200), cut in 0usize..200) {
        let _ = decode_header(&bytes, MAX_BODY);
        let _ = split_frame(&bytes, MAX_BODY);
        for shape in [Shape::F32, Shape::Xy, Shape::Buffer, Shape::EndOfScan, Shape::FrameData, Shape::TipRec] {
            let _ = parse_reply(shape, &bytes);
        }
        for name in ["Bias.Pulse", "Scan.BufferSet", "FolMe.XYPosSet", "Nope.Nope"] {
            let _ = Command::parse(name, &bytes[..cut.min(bytes.len())]);
        }
        let mut r = Reader::new(&bytes);
        let _ = r.error_section();
    }

    #[test]
    fn absurd_sizes_are_refused(rows in any::<i32>(), cols in any::<i32>()) {
        let mut body = vec![0, 0, 0, 1, b'Z'];
        body.extend(rows.to_be_bytes());
        body.extend(cols.to_be_bytes());
        body.extend([0u8; 16]);
        // Either small enough to parse or refused; never an allocation of rows × cols.
        let _ = parse_reply(Shape::FrameData, &body);
        let mut hdr = Command::CurrentGet.frame();
        hdr[32..36].copy_from_slice(&rows.to_be_bytes());
        let h = decode_header(&hdr, MAX_BODY);
        prop_assert!(h.is_ok() == (rows >= 0 && rows as usize <= MAX_BODY));
    }
}
