//! The Q-table file: `MAMSTMQT`, a version, a JSON header naming the space it was made for, then
//! the values and a checksum.
//!
//! Version 4 (written): the values in the agent's action-major order `Q[a][s]` as zero runs
//! ([`super::zero_runs`]), preceded by their count (u64 LE) and followed by the CRC-32 of count
//! and runs (u32 LE). A table is mostly zeros (the actions never tried lie in whole columns), so
//! a checkpoint costs what was learnt: a paper-size table's 151 MiB took ~0.3 s to transpose and
//! DEFLATE; its runs are a pass over memory.
//! Version 3: the values in state-major order `Q[s][a]` as one raw DEFLATE stream (`flate2`)
//! after their raw length (u64 LE), CRC-32 of the raw values after. Version 2: the raw values,
//! state-major, CRC-32 trailer (`crc32fast`). Version 1: the same with a byte-wise FNV-1a 64
//! trailer (u64 LE). All are still read.

use super::qtable::QTable;
use std::io::Read;
use std::path::Path;

/// Magic bytes of a Q-table file.
pub const MAGIC: &[u8; 8] = b"MAMSTMQT";
/// Format version written: 4 = zero runs in action-major order, CRC-32 of the runs.
pub const VERSION: u32 = 4;
/// State-major values in one DEFLATE stream, CRC-32 of the raw values: still read.
pub const VERSION_DEFLATE: u32 = 3;
/// Raw values with a CRC-32 trailer: still read.
pub const VERSION_RAW: u32 = 2;
/// The first version, FNV-1a 64 trailer: still read.
pub const VERSION_FNV: u32 = 1;
/// The versions this build reads, for messages.
const READS: &str = "1, 2, 3 and 4";

/// FNV-1a 64-bit hash (stable across platforms and versions, unlike `std`'s hasher).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// What a Q-table file was made for.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TableHeader {
    /// Schema tag.
    pub schema: String,
    /// Mode of the table.
    pub mode: String,
    /// |S|.
    pub n_states: usize,
    /// |A|.
    pub n_actions: usize,
    /// Positions per (v, z) pair.
    pub n_pos: usize,
    /// Per-axis description (`min:step:len` in integer units), for messages.
    pub axes: Vec<(String, String)>,
    /// Hash of the space definition and mask.
    pub space_hash: u64,
}

impl TableHeader {
    /// The first difference from another header, in words.
    pub fn differs_from(&self, other: &TableHeader) -> Option<String> {
        for ((name, a), (_, b)) in self.axes.iter().zip(&other.axes) {
            if a != b {
                return Some(format!(
                    "dimension {name} is {a} in the file but {b} in input.json (min:step:count in integer units)"
                ));
            }
        }
        if self.axes.len() != other.axes.len() || self.n_states != other.n_states || self.n_actions != other.n_actions {
            return Some(format!(
                "|S| × |A| is {} × {} in the file but {} × {} now",
                self.n_states, self.n_actions, other.n_states, other.n_actions
            ));
        }
        if self.space_hash != other.space_hash {
            return Some("the space or mask definition differs (hash mismatch)".into());
        }
        if self.mode != other.mode {
            return Some(format!("mode is {} in the file but {} now", self.mode, other.mode));
        }
        None
    }
}

/// Writes action-major values `q[a][s]` of `header`'s space atomically as a version-4 file.
pub fn save_values(path: &Path, header: &TableHeader, values: &[f32]) -> std::io::Result<()> {
    let (n_states, n_actions) = (header.n_states, header.n_actions);
    if values.len() != n_states * n_actions {
        return Err(std::io::Error::other(format!(
            "{} values for a {n_states} × {n_actions} table",
            values.len()
        )));
    }
    let json = serde_json::to_vec(header).map_err(std::io::Error::other)?;
    let mut buf = Vec::with_capacity(json.len() + 64);
    buf.extend_from_slice(MAGIC);
    buf.extend_from_slice(&VERSION.to_le_bytes());
    buf.extend_from_slice(&(json.len() as u32).to_le_bytes());
    buf.extend_from_slice(&json);
    let data_at = buf.len();
    buf.extend_from_slice(&(values.len() as u64).to_le_bytes());
    super::zero_runs::encode(values, &mut buf);
    let crc = crc32fast::hash(&buf[data_at..]);
    buf.extend_from_slice(&crc.to_le_bytes());
    crate::util::atomic_write(path, &buf)
}

/// The runs of a version-4 file (after its header: count, runs, CRC-32) decoded into `out`,
/// action-major: the runs must cover the table and end where the checksum starts (which says
/// what is wrong with a cut or padded file), then the checksum must match.
fn decode_runs(rest: &[u8], out: &mut [f32], bad: &dyn Fn(&str) -> String) -> Result<(), String> {
    let count = rest.get(..8).ok_or_else(|| bad("truncated values"))?;
    let count = u64::from_le_bytes(count.try_into().expect("8 bytes"));
    if count != out.len() as u64 {
        return Err(bad(&format!("size: {count} values stated, expected {}", out.len())));
    }
    let used = 8 + super::zero_runs::decode(&rest[8..], out).map_err(|e| bad(&format!("{e} (damaged file)")))?;
    match rest.len().checked_sub(used + 4) {
        None => return Err(bad("truncated values (no checksum)")),
        Some(0) => {}
        Some(k) => return Err(bad(&format!("{k} bytes between the compressed values and the checksum"))),
    }
    let trailer: [u8; 4] = rest[used..].try_into().expect("4 bytes");
    if u32::from_le_bytes(trailer) != crc32fast::hash(&rest[..used]) {
        return Err(bad("checksum mismatch (damaged file)"));
    }
    Ok(())
}

/// The parts of a table file after its fixed start: version, header, and where the values begin.
struct Head {
    version: u32,
    header: TableHeader,
    /// Byte offset of the values (v1, v2) or of the raw length (v3).
    data_at: usize,
}

/// Parses magic, version and header from the start of a file.
fn read_head(mut r: impl Read, bad: &dyn Fn(&str) -> String) -> Result<Head, String> {
    let mut head = Vec::with_capacity(16);
    (&mut r).take(16).read_to_end(&mut head).map_err(|e| bad(&e.to_string()))?;
    if !head.starts_with(MAGIC) {
        return Err(bad("wrong magic (expected MAMSTMQT)"));
    }
    if head.len() < 16 {
        return Err(bad("truncated header"));
    }
    let version = u32::from_le_bytes(head[8..12].try_into().expect("4 bytes"));
    if !(VERSION_FNV..=VERSION).contains(&version) {
        return Err(bad(&format!("format version {version}, this build reads {READS}")));
    }
    let hlen = u32::from_le_bytes(head[12..16].try_into().expect("4 bytes")) as usize;
    if hlen > 1 << 20 {
        return Err(bad("header too large"));
    }
    let mut json = vec![0u8; hlen];
    r.read_exact(&mut json).map_err(|_| bad("truncated header"))?;
    let header: TableHeader = serde_json::from_slice(&json).map_err(|e| bad(&format!("header: {e}")))?;
    Ok(Head {
        version,
        header,
        data_at: 16 + hlen,
    })
}

/// Streams the raw values of a version-3 file (after its header) through `sink`; checks their
/// length and CRC-32 against the file's.
fn inflate(compressed: &[u8], raw_len: u64, bad: &dyn Fn(&str) -> String, mut sink: impl FnMut(&[u8])) -> Result<(), String> {
    let (frame, trailer) = compressed
        .split_at_checked(compressed.len().saturating_sub(4))
        .filter(|(_, t)| t.len() == 4)
        .ok_or_else(|| bad("truncated values"))?;
    let mut dec = flate2::read::DeflateDecoder::new(frame);
    let (mut crc, mut got) = (crc32fast::Hasher::new(), 0u64);
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let k = dec
            .read(&mut buf)
            .map_err(|e| bad(&format!("truncated or damaged file: the compressed values do not decode ({e})")))?;
        if k == 0 {
            break;
        }
        got += k as u64;
        if got > raw_len {
            return Err(bad(&format!("size: more than the {raw_len} bytes of values the file states")));
        }
        crc.update(&buf[..k]);
        sink(&buf[..k]);
    }
    if got != raw_len {
        return Err(bad(&format!("size: {got} bytes of values, expected {raw_len}")));
    }
    // The compressed stream must end where the checksum starts: nothing may hide between.
    if dec.total_in() != frame.len() as u64 {
        return Err(bad(&format!(
            "{} bytes between the compressed values and the checksum",
            frame.len() as u64 - dec.total_in()
        )));
    }
    if u32::from_le_bytes(trailer.try_into().expect("4 bytes")) != crc.finalize() {
        return Err(bad("checksum mismatch (damaged file)"));
    }
    Ok(())
}

/// Opens a table file for reading: a regular file only (a FIFO would block the open, a device
/// would never end), with its length.
fn open_regular(path: &Path) -> Result<(std::fs::File, u64), String> {
    let f = crate::plain_file::input(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::InvalidInput => format!("{}: {e}; expected a Q-table file (q-<mode>-<n>.bin)", path.display()),
        _ => format!("{}: cannot open: {e}", path.display()),
    })?;
    let len = f.metadata().map_err(|e| format!("{}: {e}", path.display()))?.len();
    Ok((f, len))
}

/// The longest a file of this version and header can be: exact for versions 1 and 2; for
/// version 3 the raw length, the CRC and DEFLATE's worst case (stored blocks: 5 bytes a block
/// of at most 65 535 bytes, and a margin). A longer file is refused before it is read.
fn longest(h: &Head) -> u64 {
    let raw = (h.header.n_states * h.header.n_actions * 4) as u64;
    match h.version {
        VERSION => h.data_at as u64 + 8 + super::zero_runs::longest(raw / 4) + 4,
        VERSION_DEFLATE => h.data_at as u64 + 8 + raw + 5 * (raw / 16_383 + 1) + 1024 + 4,
        VERSION_RAW => h.data_at as u64 + raw + 4,
        _ => h.data_at as u64 + raw + 8,
    }
}

/// Reads the rest of a table file after its header, once its length is within [`longest`].
fn read_rest(mut f: std::fs::File, len: u64, h: &Head, bad: &dyn Fn(&str) -> String) -> Result<Vec<u8>, String> {
    let most = longest(h);
    if len > most {
        return Err(bad(&format!("size {len} bytes, more than the {most} a table of this size can take")));
    }
    let mut rest = Vec::with_capacity((len as usize).saturating_sub(h.data_at));
    f.read_to_end(&mut rest).map_err(|e| bad(&e.to_string()))?;
    Ok(rest)
}

/// The raw length a version-3 file states, checked against its header's table size.
fn raw_len_of(bytes: &[u8], at: usize, header: &TableHeader, bad: &dyn Fn(&str) -> String) -> Result<u64, String> {
    let raw = bytes.get(at..at + 8).ok_or_else(|| bad("truncated values"))?;
    let raw_len = u64::from_le_bytes(raw.try_into().expect("8 bytes"));
    let need = (header.n_states * header.n_actions * 4) as u64;
    if raw_len != need {
        return Err(bad(&format!("size: {raw_len} bytes of values stated, expected {need}")));
    }
    Ok(raw_len)
}

impl QTable {
    /// Writes the table atomically (version 2).
    pub fn save(&self, path: &Path, header: &TableHeader) -> std::io::Result<()> {
        save_values(path, header, self.values())
    }

    /// Checks a table file's header against `expect`, its size and its checksum, streaming the
    /// raw values of a version-2 file without keeping them: for refusing a wrong or damaged
    /// `--load-q` before a run starts.
    pub fn check_file(path: &Path, expect: &TableHeader) -> Result<(), String> {
        let (mut f, len) = open_regular(path)?;
        let bad = |m: &str| format!("{}: not a valid Q-table file: {m}", path.display());
        let h = read_head(&mut f, &bad)?;
        if let Some(diff) = h.header.differs_from(expect) {
            return Err(format!("{}: made for another space: {diff}", path.display()));
        }
        if h.version == VERSION {
            // The values decoded and dropped: a table the run could not load is refused here.
            let rest = read_rest(f, len, &h, &bad)?;
            return load_runs(&rest, &h.header, expect.n_pos, &bad).map(drop);
        }
        if h.version == VERSION_DEFLATE {
            // Small on disk: read the rest and stream the decoded values through the checksum.
            let rest = read_rest(f, len, &h, &bad)?;
            let raw_len = raw_len_of(&rest, 0, &h.header, &bad)?;
            return inflate(&rest[8..], raw_len, &bad, |_| {});
        }
        let sum_len = if h.version == VERSION_RAW { 4 } else { 8 };
        let data_len = (h.header.n_states * h.header.n_actions * 4) as u64;
        let need = h.data_at as u64 + data_len + sum_len;
        if len != need {
            return Err(bad(&format!("size {len} bytes, expected {need}")));
        }
        if h.version == VERSION_RAW {
            let mut crc = crc32fast::Hasher::new();
            let mut left = data_len;
            let mut buf = vec![0u8; 1 << 20];
            while left > 0 {
                let k = left.min(buf.len() as u64) as usize;
                f.read_exact(&mut buf[..k]).map_err(|e| format!("{}: {e}", path.display()))?;
                crc.update(&buf[..k]);
                left -= k as u64;
            }
            let mut sum = [0u8; 4];
            f.read_exact(&mut sum).map_err(|e| format!("{}: {e}", path.display()))?;
            if u32::from_le_bytes(sum) != crc.finalize() {
                return Err(bad("checksum mismatch (damaged file)"));
            }
        }
        Ok(())
    }

    /// Reads a table (version 1, 2 or 3), refusing one whose header differs from `expect`
    /// (naming what differs) or whose checksum does not match.
    pub fn load(path: &Path, expect: &TableHeader) -> Result<Self, String> {
        let (mut f, len) = open_regular(path)?;
        let bad = |m: &str| format!("{}: not a valid Q-table file: {m}", path.display());
        let h = read_head(&mut f, &bad)?;
        if let Some(diff) = h.header.differs_from(expect) {
            return Err(format!("{}: made for another space: {diff}", path.display()));
        }
        // After the header: the values (and for versions 3 and 4 their length first).
        let rest = read_rest(f, len, &h, &bad)?;
        let header = h.header;
        if h.version == VERSION {
            return load_runs(&rest, &header, expect.n_pos, &bad);
        }
        let n = header.n_states * header.n_actions;
        let inflated;
        let data: &[u8] = if h.version == VERSION_DEFLATE {
            let raw_len = raw_len_of(&rest, 0, &header, &bad)?;
            let mut out = Vec::with_capacity(raw_len as usize);
            inflate(&rest[8..], raw_len, &bad, |c| out.extend_from_slice(c))?;
            inflated = out;
            &inflated
        } else {
            let sum_len = if h.version == VERSION_RAW { 4 } else { 8 };
            let need = n * 4 + sum_len;
            if rest.len() != need {
                return Err(bad(&format!("size {} bytes, expected {}", len, h.data_at + need)));
            }
            let (data, trailer) = rest.split_at(n * 4);
            let intact = match h.version {
                VERSION_RAW => u32::from_le_bytes(trailer.try_into().expect("4 bytes")) == crc32fast::hash(data),
                _ => u64::from_le_bytes(trailer.try_into().expect("8 bytes")) == fnv1a(data),
            };
            if !intact {
                return Err(bad("checksum mismatch (damaged file)"));
            }
            data
        };
        let (n_s, n_a, n_pos) = (header.n_states, header.n_actions, expect.n_pos);
        // A checksum proves the bytes were not damaged, not that a writer was sane.
        if let Some(k) = data
            .chunks_exact(4)
            .position(|c| !f32::from_le_bytes(c.try_into().expect("4 bytes")).is_finite())
        {
            let v = f32::from_le_bytes(data[4 * k..4 * k + 4].try_into().expect("4 bytes"));
            return Err(bad(&format!("Q(s = {}, a = {}) = {v}: every value must be finite", k / n_a, k % n_a)));
        }
        QTable::filled(n_s, n_a / n_pos, n_pos, |q| {
            for (k, c) in data.chunks_exact(4).enumerate() {
                let (s, a) = (k / n_a, k % n_a);
                q[a * n_s + s] = f32::from_le_bytes(c.try_into().expect("4 bytes"));
            }
        })
    }
}

/// A version-4 table from the bytes after its header.
fn load_runs(rest: &[u8], header: &TableHeader, n_pos: usize, bad: &dyn Fn(&str) -> String) -> Result<QTable, String> {
    let (n_s, n_a) = (header.n_states, header.n_actions);
    let mut decoded = Ok(());
    let t = QTable::filled(n_s, n_a / n_pos, n_pos, |q| {
        decoded = decode_runs(rest, q, bad).and_then(|()| match q.iter().position(|v| !v.is_finite()) {
            // A checksum proves the bytes were not damaged, not that a writer was sane.
            Some(k) => Err(bad(&format!(
                "Q(s = {}, a = {}) = {}: every value must be finite",
                k % n_s,
                k / n_s,
                q[k]
            ))),
            None => Ok(()),
        });
    })?;
    decoded.map(|()| t)
}
