//! The figures of docs/journal.md: cost of one fsync'd journal record and of a Q-table
//! checkpoint at the paper's size (input.json of the repository), each checked for correctness.

use mamstm::config::input::{Input, Mode};
use mamstm::learn::Agent;
use mamstm::session::journal::checkpoint::{self, Checkpoint};
use mamstm::session::journal::layout::RunDir;
use mamstm::session::journal::lines::{LineLog, read_lines};
use std::time::Instant;

/// A record-sized line (a real StepRecord serialises to about 600 bytes).
fn line(n: u64) -> String {
    format!("{{\"schema\":1,\"n\":{n},\"pad\":\"{}\"}}", "x".repeat(560))
}

#[test]
fn fsynced_record_append_cost() {
    let t = tempfile::tempdir().unwrap();
    let p = t.path().join("journal.jsonl");
    let mut log = LineLog::open(&p).unwrap();
    let n = 200;
    let mut times: Vec<f64> = (1..=n)
        .map(|k| {
            let t0 = Instant::now();
            log.append(&line(k)).unwrap();
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / n as f64;
    eprintln!(
        "journal append + fdatasync: mean {mean:.3} ms, median {:.3} ms, p99 {:.3} ms, max {:.3} ms ({n} records)",
        times[n as usize / 2],
        times[n as usize * 99 / 100],
        times[n as usize - 1]
    );
    let back = read_lines(&p).unwrap();
    assert_eq!(back.len(), n as usize);
    assert_eq!(back.torn_bytes, 0);
    assert_eq!(back.iter().nth(41), Some(line(42).as_str()));
}

#[test]
fn paper_size_checkpoint_write_and_reload() {
    let input = Input::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/input.json"))).unwrap();
    let mut agent = Agent::new(&input, Mode::Vertical, 1);
    agent.q.set(17, 5, 0.25);
    let t = tempfile::tempdir().unwrap();
    let dir = RunDir {
        path: t.path().to_path_buf(),
    };
    let mut cp = Checkpoint::default();
    checkpoint::save(&dir, &mut cp, &agent, 100).unwrap();
    let entry = cp.table("vertical").unwrap().clone();
    let file = entry.file.clone().expect("the paper agent's table");
    let bytes = std::fs::metadata(dir.file(&file)).unwrap().len();
    let t0 = Instant::now();
    let mut back = Agent::new(&input, Mode::Vertical, 2);
    back.load_table(&dir.file(&file)).unwrap();
    let raw = (input.states.len() * input.actions.len() * 4) as f64;
    eprintln!(
        "checkpoint at paper size ({} states × {} actions, {:.1} MiB in memory): file {:.3} MiB, write + fsync + rename {:.0} ms, reload {:.0} ms",
        input.states.len(),
        input.actions.len(),
        raw / (1 << 20) as f64,
        bytes as f64 / (1 << 20) as f64,
        entry.write_ms,
        t0.elapsed().as_secs_f64() * 1e3
    );
    assert_eq!(back.q.get(17, 5), 0.25);
    // A table of untried entries is zeros: its file must be a small fraction of its memory.
    assert!((bytes as f64) < raw / 100.0, "{bytes} bytes on disk for {raw} in memory");
    // What the checksum costs over the values, and the copy the session makes for a background
    // checkpoint (figures for docs/journal.md).
    let data: Vec<u8> = agent.q.values().iter().flat_map(|v| v.to_le_bytes()).collect();
    let t0 = Instant::now();
    let crc = crc32fast::hash(&data);
    let t_crc = t0.elapsed();
    let t0 = Instant::now();
    let fnv = mamstm::learn::qfile::fnv1a(&data);
    let t_fnv = t0.elapsed();
    let mut copy = Vec::new();
    copy.extend_from_slice(agent.q.values());
    let t0 = Instant::now();
    copy.clear();
    copy.extend_from_slice(agent.q.values());
    let t_copy = t0.elapsed();
    eprintln!(
        "checksum of {:.1} MiB: CRC-32 {:.1} ms, FNV-1a {:.1} ms; session-side copy into the reused buffer {:.1} ms ({crc:x} {fnv:x})",
        data.len() as f64 / (1 << 20) as f64,
        t_crc.as_secs_f64() * 1e3,
        t_fnv.as_secs_f64() * 1e3,
        t_copy.as_secs_f64() * 1e3
    );
    assert_eq!(copy[5 * input.states.len() + 17], 0.25);
    let read = checkpoint::read(&dir).unwrap();
    assert_eq!((read.tables[0].file.as_deref(), read.tables[0].through_n), (Some(file.as_str()), 100));
    // A second checkpoint replaces the first table.
    checkpoint::save(&dir, &mut cp, &agent, 200).unwrap();
    assert!(!dir.file(&file).exists());
}
