//! The CreaTec unit conversions against the headers of real `.dat` files (tests/data/scans,
//! see PROVENANCE.md there): every relation below is one the header states twice.

use mamstm::instrument::createc::units;
use std::path::PathBuf;

const FILES: [&str; 3] = ["createc_scan_molecular_30nm_pos.dat", "createc_scan_zoom_15nm.dat", "A250407.141806.dat"];

/// The header of a file as (key, value) with the `Label / ` part dropped.
fn header(name: &str) -> Vec<(String, String)> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/scans").join(name);
    let scan = mamstm::formats::read(&path).unwrap_or_else(|e| panic!("{e}"));
    scan.header
        .into_iter()
        .map(|(k, v)| (k.rsplit(" / ").next().unwrap_or(&k).trim().to_string(), v))
        .collect()
}

fn get(h: &[(String, String)], key: &str) -> f64 {
    let v = h.iter().find(|(k, _)| k == key).unwrap_or_else(|| panic!("no {key}")).1.trim();
    v.parse().unwrap_or_else(|_| panic!("{key} = {v:?}"))
}

fn close(what: &str, got: f64, want: f64, rel: f64) {
    assert!((got - want).abs() <= rel * want.abs(), "{what}: computed {got}, header says {want}");
}

#[test]
fn dac_constants_are_the_piezo_constants_over_twenty_bits() {
    for f in FILES {
        let h = header(f);
        assert_eq!(h.iter().find(|(k, _)| k == "DAC-Type").map(|(_, v)| v.as_str()), Some("20bit"), "{f}");
        // The header rounds to 5 decimals.
        let xy = units::dac_to_angstrom(get(&h, "Xpiezoconst"), 20);
        assert!((xy - get(&h, "Dacto[A]xy")).abs() < 5e-6, "{f}: Dacto[A]xy {xy}");
        let z = units::dac_to_angstrom(get(&h, "ZPiezoconst"), 20);
        assert!((z - get(&h, "Dacto[A]z")).abs() < 5e-6, "{f}: Dacto[A]z {z}");
    }
}

#[test]
fn delta_dac_gain_and_piezo_give_the_image_length() {
    for f in FILES {
        let h = header(f);
        for (d, n, g, p, len) in [
            ("Delta X [Dac]", "Num.X", "GainX", "Xpiezoconst", "Length x[A]"),
            ("Delta Y [Dac]", "Num.Y", "GainY", "YPiezoconst", "Length y[A]"),
        ] {
            let px = units::pixel_nm(get(&h, d), get(&h, g), get(&h, p), 20);
            close(&format!("{f}: {len}"), px * get(&h, n) * 10.0, get(&h, len), 1e-4);
            assert_eq!(units::delta_dac(px, get(&h, g), get(&h, p), 20) as f64, get(&h, d), "{f}: {d} back");
        }
    }
}

#[test]
fn the_setpoint_is_fblogiset_scaled_by_the_preamp_gain() {
    for f in FILES {
        let h = header(f);
        let pa = units::pa_from_logiset(get(&h, "FBLogIset"), get(&h, "GainPre 10^") as i32);
        // SetPoint is printed with three digits.
        close(&format!("{f}: SetPoint"), pa * 1e-12, get(&h, "SetPoint"), 5e-3);
        close(&format!("{f}: bias"), get(&h, "BiasVolt.[mV]"), get(&h, "Biasvolt[mV]"), 1e-9);
    }
}

#[test]
fn image_time_and_scan_speed_follow_from_dx_ddeltax() {
    for f in FILES {
        let h = header(f);
        let (nx, ny, dd) = (get(&h, "Num.X"), get(&h, "Num.Y"), get(&h, "DX/DDeltaX"));
        let t = units::image_time_s(nx, ny, dd);
        close(&format!("{f}: Sec/Image:"), t, get(&h, "Sec/Image:"), 1e-5);
        // Forward and backward lines of Length x[A] at the scan speed take Sec/Image.
        let v = units::scan_speed_nm_s(get(&h, "Delta X [Dac]"), get(&h, "GainX"), get(&h, "Xpiezoconst"), 20, dd);
        close(&format!("{f}: scan speed"), 2.0 * ny * get(&h, "Length x[A]") / 10.0 / v, t, 1e-4);
    }
}
