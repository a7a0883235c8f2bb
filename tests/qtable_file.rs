//! Q-table files: round trip, refusal of another space naming the dimension, damaged files.

use mamstm::config::input::{Input, InputFile, MaskFile, Mode};
use mamstm::learn::{Agent, Transition};
use std::path::Path;

fn small(d_max: f64, mask: Vec<[f64; 2]>) -> Input {
    let mut f = InputFile::default();
    f.state_space.d_max_nm = d_max;
    f.state_space.phi_step_deg = 10.0;
    f.mask = MaskFile::Pairs(mask);
    f.validate(Path::new(".")).unwrap()
}

fn trained(input: &Input) -> Agent {
    let mut a = Agent::new(input, Mode::Vertical, 3);
    for k in 0..50 {
        let s = (k * 37) % input.states.len();
        let c = a.choose(s);
        let (d, phi) = input.states.centre(s);
        let g = (d * phi.to_radians().cos(), d * phi.to_radians().sin());
        a.learn(&Transition {
            state: s,
            action: c.action,
            goal_vec_nm: g,
            disp_nm: (0.3, -0.1 * k as f64 / 50.0),
            rot_deg: 0.0,
        })
        .unwrap();
    }
    a
}

#[test]
fn a_saved_table_loads_back_identically() {
    let input = small(2.0, vec![[600.0, 0.2], [-700.0, 0.3]]);
    let a = trained(&input);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.bin");
    a.save_table(&path).unwrap();
    let mut b = Agent::new(&input, Mode::Vertical, 9);
    b.load_table(&path).unwrap();
    assert_eq!(a.q.to_state_major(), b.q.to_state_major());
    assert!(a.q.to_state_major().iter().any(|&v| v != 0.0));
    for s in 0..input.states.len() {
        assert_eq!(a.q.row_max(s), b.q.row_max(s), "row max {s} rebuilt");
    }
    // No temporary file is left behind by the atomic write.
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 1, "{names:?}");
}

#[test]
fn a_table_for_another_space_is_refused_naming_the_dimension() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.bin");
    trained(&small(2.0, vec![[600.0, 0.2]])).save_table(&path).unwrap();
    let mut other = Agent::new(&small(3.0, vec![[600.0, 0.2]]), Mode::Vertical, 1);
    let e = other.load_table(&path).unwrap_err();
    assert!(e.contains("made for another space") && e.contains("dimension d"), "{e}");
    let mut other = Agent::new(&small(2.0, vec![[600.0, 0.2], [700.0, 0.2]]), Mode::Vertical, 1);
    let e = other.load_table(&path).unwrap_err();
    assert!(e.contains("mask pairs"), "{e}");
    let mut lateral = Agent::new(&small(2.0, vec![[600.0, 0.2]]), Mode::Lateral, 1);
    let e = lateral.load_table(&path).unwrap_err();
    assert!(e.contains("mode is vertical in the file but lateral now"), "{e}");
}

#[test]
fn damaged_files_are_refused_with_a_reason() {
    let input = small(2.0, vec![[600.0, 0.2]]);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.bin");
    trained(&input).save_table(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let mut a = Agent::new(&input, Mode::Vertical, 1);
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("wrong magic", b"NOTATABLE".repeat(4)),
        ("truncated", bytes[..bytes.len() - 100].to_vec()),
        ("checksum mismatch", {
            let mut b = bytes.clone();
            let i = b.len() - 50;
            b[i] ^= 0x55;
            b
        }),
        ("truncated header", bytes[..20].to_vec()),
    ];
    let expect = a.table_header();
    mamstm::learn::qtable::QTable::check_file(&path, &expect).expect("the intact file passes the pre-run check");
    for (want, data) in cases {
        std::fs::write(&path, &data).unwrap();
        let e = a.load_table(&path).unwrap_err();
        assert!(e.contains(want) || (want == "truncated" && e.contains("size")), "{want}: {e}");
        // The check before a run (--load-q) refuses the same files, before anything is created.
        let e = mamstm::learn::qtable::QTable::check_file(&path, &expect).unwrap_err();
        assert!(e.contains(want) || (want == "truncated" && e.contains("size")), "check_file, {want}: {e}");
    }
    let e = a.load_table(&dir.path().join("missing.bin")).unwrap_err();
    assert!(e.contains("cannot open"), "{e}");
}

/// A version-1 file (FNV-1a 64 trailer) of a table, written by hand from the format's definition.
fn version_1_file(a: &Agent) -> Vec<u8> {
    let json = serde_json::to_vec(&a.table_header()).unwrap();
    let mut b = b"MAMSTMQT".to_vec();
    b.extend_from_slice(&1u32.to_le_bytes());
    b.extend_from_slice(&(json.len() as u32).to_le_bytes());
    b.extend_from_slice(&json);
    let values: Vec<u8> = a.q.to_state_major().iter().flat_map(|v| v.to_le_bytes()).collect();
    b.extend_from_slice(&values);
    b.extend_from_slice(&mamstm::learn::qtable::fnv1a(&values).to_le_bytes());
    b
}

#[test]
fn version_2_is_written_with_crc32_and_version_1_is_still_read() {
    let input = small(2.0, vec![[600.0, 0.2], [-700.0, 0.3]]);
    let a = trained(&input);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.bin");
    a.save_table(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 2, "version written");
    let values = 4 * input.states.len() * input.actions.len();
    let (data, trailer) = bytes[bytes.len() - values - 4..].split_at(values);
    assert_eq!(trailer, crc32fast::hash(data).to_le_bytes(), "CRC-32 of the values");
    // The old format loads to the same table.
    let old = dir.path().join("old.bin");
    std::fs::write(&old, version_1_file(&a)).unwrap();
    let mut b = Agent::new(&input, Mode::Vertical, 9);
    b.load_table(&old).unwrap();
    assert_eq!(a.q.to_state_major(), b.q.to_state_major());
    // A damaged version-1 file is refused by its own checksum.
    let mut damaged = version_1_file(&a);
    let i = damaged.len() - 20;
    damaged[i] ^= 1;
    std::fs::write(&old, damaged).unwrap();
    assert!(b.load_table(&old).unwrap_err().contains("checksum mismatch"));
    let mut future = version_1_file(&a);
    future[8] = 3;
    std::fs::write(&old, future).unwrap();
    let e = b.load_table(&old).unwrap_err();
    assert!(e.contains("format version 3, this build reads 1 and 2"), "{e}");
}
