//! The Gwyddion Simple Field writer and reader (src/formats/gsf.rs): the format's rules, round
//! trips through the project's own reader, and hostile files refused with an error, never a panic.

use mamstm::formats::Problem;
use mamstm::formats::gsf::{self, Field, MAGIC, Provenance};
use mamstm::image::{ScanFrame, ScanImage, decode_f32, encode_f32};
use proptest::prelude::*;

/// A 5 × 3 image whose value is 10·row + col (row 0 at the bottom), in `unit`.
fn image(channel: &str, unit: &str) -> ScanImage {
    let frame = ScanFrame {
        centre_nm: (3.5, -2.0),
        size_nm: (6.0, 4.0),
        pixels: (5, 3),
        angle_deg: 30.0,
    };
    let data = (0..3).flat_map(|r| (0..5).map(move |c| (10 * r + c) as f32)).collect();
    ScanImage {
        frame,
        channel: channel.into(),
        unit: unit.into(),
        data,
    }
}

const PROV: Provenance = Provenance {
    manipulation: 12,
    scan: 1,
    purpose: "frame",
};

fn bytes_of(img: &ScanImage) -> Vec<u8> {
    gsf::encode(&gsf::from_image(img, &PROV)).unwrap()
}

/// The header text (magic line included) and where its first NUL is.
fn header(bytes: &[u8]) -> (String, usize) {
    let nul = bytes.iter().position(|&b| b == 0).expect("a NUL ends the header");
    (String::from_utf8(bytes[..nul].to_vec()).unwrap(), nul)
}

fn value<'a>(text: &'a str, key: &str) -> &'a str {
    let hits: Vec<&str> = text.lines().filter_map(|l| l.strip_prefix(&format!("{key} = "))).collect();
    assert_eq!(hits.len(), 1, "{key} once in:\n{text}");
    hits[0]
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1e-30)
}

#[test]
fn a_scan_round_trips_through_our_reader() {
    for (channel, unit) in [("Topography", "nm"), ("Current", "pA"), ("Odd", "furlong")] {
        let img = image(channel, unit);
        let back = gsf::to_image(&gsf::parse(&bytes_of(&img)).unwrap()).unwrap();
        assert_eq!(back.channel, channel);
        assert_eq!(back.unit, unit);
        assert_eq!(back.frame.pixels, img.frame.pixels);
        assert_eq!(back.frame.angle_deg, 30.0);
        for (a, b) in [
            (back.frame.centre_nm.0, 3.5),
            (back.frame.centre_nm.1, -2.0),
            (back.frame.size_nm.0, 6.0),
            (back.frame.size_nm.1, 4.0),
        ] {
            assert!(close(a, b), "{a} vs {b}");
        }
        for (a, b) in back.data.iter().zip(&img.data) {
            assert!(close(*a as f64, *b as f64), "{a} vs {b} ({unit})");
        }
        // The same through the reader of saved images, which takes the old .f32 form as well.
        assert_eq!(gsf::decode_saved(&bytes_of(&img)).unwrap().unit, unit);
    }
    let old = image("Z", "nm");
    assert_eq!(gsf::decode_saved(&encode_f32(&old)).unwrap(), old);
    assert_eq!(decode_f32(&encode_f32(&old)), Some(old));
    assert!(gsf::decode_saved(b"neither").is_err());
}

#[test]
fn the_file_follows_the_format_rules() {
    let img = image("Topography", "nm");
    let b = bytes_of(&img);
    assert!(b.starts_with(b"Gwyddion Simple Field 1.0\n"));
    assert_eq!(MAGIC, b"Gwyddion Simple Field 1.0\n");
    let (text, nul) = header(&b);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "Gwyddion Simple Field 1.0");
    assert_eq!(&lines[1..3], ["XRes = 5", "YRes = 3"], "the required keys first");
    for l in &lines[1..] {
        let (k, v) = l.split_once(" = ").unwrap_or_else(|| panic!("'Key = Value': {l}"));
        assert!(k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'), "{k}");
        assert!(!v.contains('='), "{l}");
    }
    assert_eq!(value(&text, "XReal"), "6e-9", "6 nm, correctly rounded");
    assert!(close(value(&text, "YReal").parse().unwrap(), 4e-9));
    assert!(close(value(&text, "XOffset").parse().unwrap(), 0.5e-9), "centre − half the width");
    assert!(close(value(&text, "YOffset").parse().unwrap(), -4e-9));
    assert_eq!(value(&text, "XYUnits"), "m");
    assert_eq!(value(&text, "ZUnits"), "m", "nm values are stored in metres");
    assert_eq!(value(&text, "Title"), "Topography m000012-1 frame");
    assert_eq!(value(&text, "mamstm_schema"), gsf::SCHEMA);
    assert_eq!(value(&text, "mamstm_manipulation"), "12");
    assert_eq!(value(&text, "mamstm_scan"), "1");
    assert_eq!(value(&text, "mamstm_purpose"), "frame");
    assert_eq!(value(&text, "mamstm_angle_deg"), "30");
    assert_eq!(value(&text, "mamstm_channel"), "Topography");
    assert_eq!(value(&text, "mamstm_unit"), "nm");
    assert_eq!(b[nul - 1], b'\n', "the last header line ends in a line feed");
    // 1–4 NULs, header + padding a multiple of 4, then exactly 4 · XRes · YRes bytes.
    let start = b.len() - 4 * 5 * 3;
    assert_eq!(start % 4, 0);
    assert!((1..=4).contains(&(start - nul)), "{} NULs", start - nul);
    assert!(b[nul..start].iter().all(|&x| x == 0));
    // Top row first: the first value is the top-left pixel (row 2, col 0 = 20 nm), in metres.
    let f = |i: usize| f32::from_le_bytes(b[start + 4 * i..start + 4 * i + 4].try_into().unwrap());
    assert!(close(f(0) as f64, 20e-9), "{}", f(0));
    assert!(close(f(4) as f64, 24e-9));
    assert!(close(f(14) as f64, 4e-9), "the last value is the bottom-right pixel");
    // Currents in amperes.
    let (text, _) = header(&bytes_of(&image("Current", "pA")));
    assert_eq!(value(&text, "ZUnits"), "A");
}

#[test]
fn every_padding_length_occurs_and_is_right() {
    let mut seen = [false; 5];
    // The manipulation number is written once in full (the title has it in 6 digits): each
    // digit more lengthens the header by one byte.
    for manipulation in [1, 12, 123, 1234, 12345, 123456, 1234567] {
        let prov = Provenance { manipulation, ..PROV };
        let b = gsf::encode(&gsf::from_image(&image("Z", "nm"), &prov)).unwrap();
        let (_, nul) = header(&b);
        let pad = b.len() - 60 - nul;
        assert!((1..=4).contains(&pad) && (nul + pad).is_multiple_of(4), "{pad} NULs after {nul}");
        seen[pad] = true;
        assert_eq!(
            gsf::parse(&b).unwrap().extra("mamstm_manipulation"),
            Some(manipulation.to_string().as_str())
        );
    }
    assert_eq!(seen, [false, true, true, true, true], "1, 2, 3 and 4 NULs");
}

#[test]
fn header_values_are_one_line_each() {
    let b = bytes_of(&image("Z\nXRes = 9\r\0=x", "nm"));
    let (text, _) = header(&b);
    assert_eq!(value(&text, "XRes"), "5");
    assert_eq!(value(&text, "mamstm_channel"), "Z XRes   9   x");
    let back = gsf::to_image(&gsf::parse(&b).unwrap()).unwrap();
    assert_eq!(back.channel, "Z XRes   9   x");
    // Free keys must be identifiers and not standard keys.
    let mut f = gsf::from_image(&image("Z", "nm"), &PROV);
    f.extra.push(("bad key".into(), "v".into()));
    assert!(gsf::encode(&f).is_err());
    f.extra.pop();
    f.extra.push(("XRes".into(), "9".into()));
    assert!(gsf::encode(&f).is_err());
    f.extra.pop();
    f.data.pop();
    assert!(gsf::encode(&f).is_err(), "data of the wrong length");
}

/// A valid file of `xres × yres` with `lines` as its header after the magic line.
fn file(lines: &str, values: usize) -> Vec<u8> {
    let mut b = MAGIC.to_vec();
    b.extend_from_slice(lines.as_bytes());
    let pad = 4 - b.len() % 4;
    b.resize(b.len() + pad, 0);
    b.extend(std::iter::repeat_n(1.5f32.to_le_bytes(), values).flatten());
    b
}

fn problem(b: &[u8]) -> String {
    match gsf::parse(b) {
        Ok(f) => panic!("accepted: {}×{}", f.xres, f.yres),
        Err(e) => e.to_string(),
    }
}

#[test]
fn hostile_files_are_refused_with_a_reason() {
    let good = file("XRes = 2\nYRes = 3\n", 6);
    let f: Field = gsf::parse(&good).unwrap();
    assert_eq!((f.xres, f.yres, f.xreal, f.xoffset), (2, 3, 1.0, 0.0), "the format's defaults");
    // Truncated anywhere, or one byte too many.
    for cut in [0, 10, MAGIC.len(), MAGIC.len() + 5, good.len() - 24, good.len() - 1] {
        assert!(gsf::parse(&good[..cut]).is_err(), "cut at {cut}");
    }
    assert!(problem(&good[..good.len() - 1]).contains("truncated"));
    let mut long = good.clone();
    long.push(0);
    assert!(problem(&long).contains("25 data bytes"), "{}", problem(&long));
    // Wrong padding: one NUL too many or too few (the data then start off the multiple of 4).
    let (_, nul) = header(&good);
    let pad = |n: usize| {
        let mut b = good[..nul].to_vec();
        b.resize(nul + n, 0);
        b.extend(std::iter::repeat_n(1.5f32.to_le_bytes(), 6).flatten());
        b
    };
    let right = 4 - nul % 4;
    assert!(gsf::parse(&pad(right)).is_ok());
    for n in (1..=8).filter(|&n| n != right) {
        assert!(gsf::parse(&pad(n)).is_err(), "{n} NULs where {right} belong");
    }
    // Sizes nothing can hold, or no size at all.
    let huge = file("XRes = 100000000\nYRes = 100000000\n", 4);
    assert!(matches!(gsf::parse(&huge), Err(Problem::TooLarge(_))), "{}", problem(&huge));
    assert!(problem(&file("XRes = 99999999999999999999999\nYRes = 1\n", 1)).contains("XRes"));
    assert!(problem(&file("XRes = -2\nYRes = 3\n", 6)).contains("XRes"));
    assert!(problem(&file("XRes = 0\nYRes = 3\n", 0)).contains("XRes"));
    assert!(problem(&file("XRes = 2\n", 2)).contains("'YRes' is missing"));
    assert!(problem(&file("XRes = 2\nYRes = 3\nXReal = nan\n", 6)).contains("XReal"));
    assert!(problem(&file("XRes = 2\nYRes = 3\nYReal = -1e-9\n", 6)).contains("YReal"));
    assert!(problem(&file("XRes = 2\nYRes = 3\nXOffset = inf\n", 6)).contains("XOffset"));
    // A header that is not the format's.
    assert!(problem(&file("XRes = 2\nXRes = 2\nYRes = 3\n", 6)).contains("twice"));
    assert!(problem(&file("XRes = 2\nYRes = 3\nno equals sign\n", 6)).contains("no '='"));
    assert!(problem(&file("XRes = 2\nYRes = 3\nbad key = 1\n", 6)).contains("bad key"));
    assert!(problem(&file("XRes = 2\nYRes = 3\nTitle = \u{7f}\u{ff}x", 6)).contains("line feed"));
    let mut latin1 = file("XRes = 2\nYRes = 3\nTitle = ab\n", 6);
    latin1[MAGIC.len() + 26] = 0xe9;
    assert!(problem(&latin1).contains("UTF-8"));
    for magic in [&b"Gwyddion Simple Field 1.0\r\n"[..], b"Gwyddion Simple Field 2.0\n", b"", b"\0\0\0\0"] {
        let mut b = magic.to_vec();
        b.extend_from_slice(&good[MAGIC.len()..]);
        assert!(problem(&b).contains("first line"), "{magic:?}");
    }
    let mut no_nul = MAGIC.to_vec();
    no_nul.extend(std::iter::repeat_n(b'x', 70_000));
    assert!(problem(&no_nul).contains("NUL"));
    // A frame no instrument scans, or lateral units other than metres: refused as an image.
    let f = gsf::parse(&file("XRes = 2\nYRes = 3\nXReal = 1e-3\nYReal = 1e-3\n", 6)).unwrap();
    assert!(gsf::to_image(&f).is_err());
    let f = gsf::parse(&file("XRes = 2\nYRes = 3\nXReal = 1e-9\nYReal = 1e-9\nXYUnits = px\n", 6)).unwrap();
    assert!(gsf::to_image(&f).is_err());
    let f = gsf::parse(&file("XRes = 2\nYRes = 3\nXReal = 1e-9\nYReal = 1e-9\nmamstm_angle_deg = x\n", 6)).unwrap();
    assert!(gsf::to_image(&f).is_err());
    let f = gsf::parse(&file("XRes = 2\nYRes = 3\nXReal = 1e-9\nYReal = 1e-9\nZUnits = m\n", 6)).unwrap();
    let img = gsf::to_image(&f).unwrap();
    assert_eq!(img.unit, "nm", "another program's metres read as nm");
    assert!(close(img.data[0] as f64, 1.5e9));
}

#[test]
fn si_base_units() {
    assert_eq!(gsf::si_base("nm"), ("m".into(), -9));
    assert_eq!(gsf::si_base("pA"), ("A".into(), -12));
    assert_eq!(gsf::si_base("m"), ("m".into(), 0));
    assert_eq!(gsf::si_base("mm"), ("m".into(), -3));
    assert_eq!(gsf::si_base("mV"), ("V".into(), -3));
    assert_eq!(gsf::si_base("Å"), ("m".into(), -10));
    assert_eq!(gsf::si_base("deg"), ("deg".into(), 0));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    /// Any byte changed, cut or added in a valid file: an answer, never a panic.
    #[test]
    fn mutated_files_never_panic(at in 0usize..200, byte in any::<u8>(), cut in 0usize..200, extra in proptest::collection::vec(any::<u8>(), 0..8)) {
        let mut b = bytes_of(&image("Topography", "nm"));
        let i = at % b.len();
        b[i] = byte;
        b.truncate(b.len() - cut % b.len());
        b.extend(extra);
        if let Ok(f) = gsf::parse(&b) {
            let _ = gsf::to_image(&f);
        }
    }
}
