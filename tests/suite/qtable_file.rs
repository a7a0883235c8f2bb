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

/// A trained table saved in a temporary directory: its input, the directory, the file, its
/// bytes and a fresh agent to load it into.
fn saved() -> (Input, tempfile::TempDir, std::path::PathBuf, Vec<u8>, Agent) {
    let input = small(2.0, vec![[600.0, 0.2]]);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.bin");
    trained(&input).save_table(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let a = Agent::new(&input, Mode::Vertical, 1);
    (input, dir, path, bytes, a)
}

#[test]
fn damaged_files_are_refused_with_a_reason() {
    let (_, dir, path, bytes, mut a) = saved();
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("wrong magic", b"NOTATABLE".repeat(4)),
        ("truncated", bytes[..bytes.len() - 10].to_vec()),
        // A flipped bit in the compressed values: it does not decode, or its CRC-32 differs.
        ("damaged", {
            let mut b = bytes.clone();
            let i = b.len() - 12;
            b[i] ^= 0x55;
            b
        }),
        ("checksum mismatch", {
            let mut b = bytes.clone();
            let i = b.len() - 2;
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
        let damaged = want == "damaged" && e.contains("checksum mismatch");
        assert!(e.contains(want) || damaged, "{want}: {e}");
        // The check before a run (--load-q) refuses the same files, before anything is created.
        let e = mamstm::learn::qtable::QTable::check_file(&path, &expect).unwrap_err();
        let damaged = want == "damaged" && e.contains("checksum mismatch");
        assert!(e.contains(want) || damaged, "check_file, {want}: {e}");
    }
    let e = a.load_table(&dir.path().join("missing.bin")).unwrap_err();
    assert!(e.contains("cannot open"), "{e}");
}

/// A raw file of an older version (1: FNV-1a 64 trailer, 2: CRC-32 trailer), written by hand from
/// the format's definition.
fn raw_file(a: &Agent, version: u32) -> Vec<u8> {
    let json = serde_json::to_vec(&a.table_header()).unwrap();
    let mut b = b"MAMSTMQT".to_vec();
    b.extend_from_slice(&version.to_le_bytes());
    b.extend_from_slice(&(json.len() as u32).to_le_bytes());
    b.extend_from_slice(&json);
    let values: Vec<u8> = a.q.to_state_major().iter().flat_map(|v| v.to_le_bytes()).collect();
    b.extend_from_slice(&values);
    match version {
        1 => b.extend_from_slice(&mamstm::learn::qfile::fnv1a(&values).to_le_bytes()),
        _ => b.extend_from_slice(&crc32fast::hash(&values).to_le_bytes()),
    }
    b
}

/// Version 3, written by hand: the state-major values in one raw DEFLATE stream after their
/// length, CRC-32 of the raw values.
fn deflated_file(a: &Agent) -> Vec<u8> {
    use std::io::Write;
    let json = serde_json::to_vec(&a.table_header()).unwrap();
    let mut b = b"MAMSTMQT".to_vec();
    b.extend_from_slice(&3u32.to_le_bytes());
    b.extend_from_slice(&(json.len() as u32).to_le_bytes());
    b.extend_from_slice(&json);
    let values: Vec<u8> = a.q.to_state_major().iter().flat_map(|v| v.to_le_bytes()).collect();
    b.extend_from_slice(&(values.len() as u64).to_le_bytes());
    let mut z = flate2::write::DeflateEncoder::new(b, flate2::Compression::fast());
    z.write_all(&values).unwrap();
    let mut b = z.finish().unwrap();
    b.extend_from_slice(&crc32fast::hash(&values).to_le_bytes());
    b
}

/// The values of a version-4 file by the format's definition: count, then runs of (zeros,
/// literals, literal values) in action-major order, then the CRC-32 of count and runs.
fn runs_of(bytes: &[u8]) -> Vec<f32> {
    let hlen = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let body = &bytes[16 + hlen..bytes.len() - 4];
    assert_eq!(bytes[bytes.len() - 4..], crc32fast::hash(body).to_le_bytes(), "CRC-32 of count and runs");
    let count = u64::from_le_bytes(body[..8].try_into().unwrap()) as usize;
    let word = |at: usize| u32::from_le_bytes(body[at..at + 4].try_into().unwrap()) as usize;
    let (mut v, mut at) = (Vec::new(), 8);
    while v.len() < count {
        let (zeros, literals) = (word(at), word(at + 4));
        v.resize(v.len() + zeros, 0.0);
        v.extend((0..literals).map(|k| f32::from_bits(word(at + 8 + 4 * k) as u32)));
        at += 8 + 4 * literals;
    }
    assert_eq!((v.len(), at), (count, body.len()), "the runs cover the table exactly");
    v
}

#[test]
fn version_4_is_written_as_zero_runs_and_versions_1_to_3_are_still_read() {
    let input = small(2.0, vec![[600.0, 0.2], [-700.0, 0.3]]);
    let a = trained(&input);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("q.bin");
    a.save_table(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 4, "version written");
    let (n_s, n_a) = (input.states.len(), input.actions.len());
    let state_major = a.q.to_state_major();
    let action_major: Vec<f32> = (0..n_a * n_s).map(|k| state_major[(k % n_s) * n_a + k / n_s]).collect();
    assert_eq!(runs_of(&bytes), action_major, "action-major little-endian f32");
    let values = 4 * n_s * n_a;
    assert!(bytes.len() < values / 2, "{} bytes on disk for {values} of values", bytes.len());
    // The older formats load to the same table; each refuses its own damage.
    let old = dir.path().join("old.bin");
    for version in [1, 2, 3] {
        let file = |v| if v == 3 { deflated_file(&a) } else { raw_file(&a, v) };
        std::fs::write(&old, file(version)).unwrap();
        let mut b = Agent::new(&input, Mode::Vertical, 9);
        b.load_table(&old).unwrap();
        assert_eq!(a.q.to_state_major(), b.q.to_state_major(), "version {version}");
        mamstm::learn::qtable::QTable::check_file(&old, &b.table_header()).unwrap();
        let mut damaged = file(version);
        let i = damaged.len() - 2;
        damaged[i] ^= 1;
        std::fs::write(&old, damaged).unwrap();
        assert!(b.load_table(&old).unwrap_err().contains("checksum mismatch"), "version {version}");
    }
    let mut future = raw_file(&a, 2);
    future[8] = 5;
    std::fs::write(&old, future).unwrap();
    let e = Agent::new(&input, Mode::Vertical, 9).load_table(&old).unwrap_err();
    assert!(e.contains("format version 5, this build reads 1, 2, 3 and 4"), "{e}");
}

/// Hostile files (third pass): bytes hidden between the compressed values and the checksum, a
/// sparse file far longer than its header allows (refused before it is read, not after 3 GB of
/// memory), and a FIFO in the table's place (refused, not waited on).
#[test]
fn padded_oversized_and_non_regular_table_files_are_refused_up_front() {
    let (input, tmp, path, bytes, mut a) = saved();
    let expect = a.table_header();
    let check = |p: &Path| mamstm::learn::qtable::QTable::check_file(p, &expect);

    let mut padded = bytes[..bytes.len() - 4].to_vec();
    padded.extend_from_slice(&b"GARBAGE".repeat(10));
    padded.extend_from_slice(&bytes[bytes.len() - 4..]);
    std::fs::write(&path, &padded).unwrap();
    let e = a.load_table(&path).unwrap_err();
    assert!(e.contains("70 bytes between the compressed values and the checksum"), "{e}");
    assert!(check(&path).unwrap_err().contains("between"), "check_file too");

    let f = std::fs::File::options().write(true).open(&path).unwrap();
    f.set_len(8 << 30).unwrap(); // 8 GiB, sparse: nothing is written
    let e = a.load_table(&path).unwrap_err();
    assert!(e.contains("size 8589934592 bytes, more than the"), "{e}");
    assert!(check(&path).unwrap_err().contains("more than the"));

    #[cfg(unix)]
    {
        let fifo = tmp.path().join("fifo.bin");
        assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
        let (tx, rx) = std::sync::mpsc::channel();
        let (input2, fifo2) = (input.clone(), fifo.clone());
        std::thread::spawn(move || {
            let mut b = Agent::new(&input2, Mode::Vertical, 1);
            let _ = tx.send(b.load_table(&fifo2));
        });
        let e = rx
            .recv_timeout(std::time::Duration::from_secs(20))
            .expect("a FIFO must not block the load")
            .unwrap_err();
        assert!(e.contains("not a regular file"), "{e}");
    }
    #[cfg(not(unix))]
    let _ = (input, tmp); // the FIFO case is Unix's
}
