//! The Q-table file: `MAMSTMQT`, a version, a JSON header naming the space it was made for, the
//! values in state-major order `Q[s][a]` as little-endian f32, then a checksum of the values.
//!
//! Version 2 (written): CRC-32 (`crc32fast`, u32 LE) — hardware-assisted, ~10× faster over a
//! 151 MiB paper-size table than version 1's byte-wise FNV-1a 64 (u64 LE), which is still read.

use super::qtable::QTable;
use std::io::Read;
use std::path::Path;

/// Magic bytes of a Q-table file.
pub const MAGIC: &[u8; 8] = b"MAMSTMQT";
/// Format version written: 2 = CRC-32 trailer.
pub const VERSION: u32 = 2;
/// The first version, FNV-1a 64 trailer: still read.
pub const VERSION_FNV: u32 = 1;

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

/// Writes action-major values `q[a][s]` of `header`'s space atomically as a version-2 file.
pub fn save_values(path: &Path, header: &TableHeader, values: &[f32]) -> std::io::Result<()> {
    let (n_states, n_actions) = (header.n_states, header.n_actions);
    if values.len() != n_states * n_actions {
        return Err(std::io::Error::other(format!(
            "{} values for a {n_states} × {n_actions} table",
            values.len()
        )));
    }
    let json = serde_json::to_vec(header).map_err(std::io::Error::other)?;
    let mut buf = Vec::with_capacity(values.len() * 4 + json.len() + 32);
    buf.extend_from_slice(MAGIC);
    buf.extend_from_slice(&VERSION.to_le_bytes());
    buf.extend_from_slice(&(json.len() as u32).to_le_bytes());
    buf.extend_from_slice(&json);
    let data_start = buf.len();
    for s in 0..n_states {
        for a in 0..n_actions {
            buf.extend_from_slice(&values[a * n_states + s].to_le_bytes());
        }
    }
    let sum = crc32fast::hash(&buf[data_start..]);
    buf.extend_from_slice(&sum.to_le_bytes());
    crate::util::atomic_write(path, &buf)
}

impl QTable {
    /// Writes the table atomically (version 2).
    pub fn save(&self, path: &Path, header: &TableHeader) -> std::io::Result<()> {
        save_values(path, header, self.values())
    }

    /// Checks a table file's header against `expect`, its size and (version 2) its checksum,
    /// streaming the values without keeping them: for refusing a wrong or damaged `--load-q`
    /// before a run starts.
    pub fn check_file(path: &Path, expect: &TableHeader) -> Result<(), String> {
        if path.is_dir() {
            return Err(format!("{}: is a directory, expected a Q-table file (q-<mode>-<n>.bin)", path.display()));
        }
        let mut f = std::fs::File::open(path).map_err(|e| format!("{}: cannot open: {e}", path.display()))?;
        let bad = |m: &str| format!("{}: not a valid Q-table file: {m}", path.display());
        let mut head = [0u8; 16];
        f.read_exact(&mut head).map_err(|_| bad("truncated header"))?;
        if &head[..8] != MAGIC {
            return Err(bad("wrong magic (expected MAMSTMQT)"));
        }
        let hlen = u32::from_le_bytes(head[12..16].try_into().expect("4 bytes")) as usize;
        if hlen > 1 << 20 {
            return Err(bad("header too large"));
        }
        let mut json = vec![0u8; hlen];
        f.read_exact(&mut json).map_err(|_| bad("truncated header"))?;
        let header: TableHeader = serde_json::from_slice(&json).map_err(|e| bad(&format!("header: {e}")))?;
        if let Some(diff) = header.differs_from(expect) {
            return Err(format!("{}: made for another space: {diff}", path.display()));
        }
        let version = u32::from_le_bytes(head[8..12].try_into().expect("4 bytes"));
        let sum_len = match version {
            VERSION => 4,
            VERSION_FNV => 8,
            v => return Err(bad(&format!("format version {v}, this build reads {VERSION_FNV} and {VERSION}"))),
        };
        let data_len = (header.n_states * header.n_actions * 4) as u64;
        let need = 16 + hlen as u64 + data_len + sum_len;
        let len = f.metadata().map_err(|e| format!("{}: {e}", path.display()))?.len();
        if len != need {
            return Err(bad(&format!("size {len} bytes, expected {need}")));
        }
        if version == VERSION {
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

    /// Reads a table (version 1 or 2), refusing one whose header differs from `expect` (naming
    /// what differs) or whose checksum does not match.
    pub fn load(path: &Path, expect: &TableHeader) -> Result<Self, String> {
        if path.is_dir() {
            return Err(format!("{}: is a directory, expected a Q-table file (q-<mode>-<n>.bin)", path.display()));
        }
        let bytes = std::fs::read(path).map_err(|e| format!("{}: cannot open: {e}", path.display()))?;
        let bad = |m: &str| format!("{}: not a valid Q-table file: {m}", path.display());
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(bad("wrong magic (expected MAMSTMQT)"));
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        let sum_len = match version {
            VERSION => 4,
            VERSION_FNV => 8,
            v => return Err(bad(&format!("format version {v}, this build reads {VERSION_FNV} and {VERSION}"))),
        };
        let hlen = u32::from_le_bytes(bytes[12..16].try_into().expect("4 bytes")) as usize;
        let hend = 16usize
            .checked_add(hlen)
            .filter(|&e| e <= bytes.len())
            .ok_or_else(|| bad("truncated header"))?;
        let header: TableHeader = serde_json::from_slice(&bytes[16..hend]).map_err(|e| bad(&format!("header: {e}")))?;
        if let Some(diff) = header.differs_from(expect) {
            return Err(format!("{}: made for another space: {diff}", path.display()));
        }
        let n = header.n_states * header.n_actions;
        let need = hend + n * 4 + sum_len;
        if bytes.len() != need {
            return Err(bad(&format!("size {} bytes, expected {need}", bytes.len())));
        }
        let (data, trailer) = bytes[hend..].split_at(n * 4);
        let intact = match version {
            VERSION => u32::from_le_bytes(trailer.try_into().expect("4 bytes")) == crc32fast::hash(data),
            _ => u64::from_le_bytes(trailer.try_into().expect("8 bytes")) == fnv1a(data),
        };
        if !intact {
            return Err(bad("checksum mismatch (damaged file)"));
        }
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
