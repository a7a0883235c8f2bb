//! The Q-table: f32 values for |S| × |A| with exact row maxima kept up to date.
//!
//! Layout: one sub-table per (v, z) mask pair, `q[pair][state][position]` (position = y·|x| + x).
//! Why: the virtual-goal sweep writes one action (vertical) or one pair (lateral) for every state;
//! with pair-major storage those writes stay inside one pair's sub-table (4.5 MB at paper size)
//! instead of striding over all 158 MB. A row is split into blocks, one per pair (121 values,
//! contiguous), with a block maximum per (state, pair) and a row maximum per state. When a row's
//! maximum falls, only its block (121 values) and the row's block maxima (35) are rescanned.

use std::io::{Read, Write};
use std::path::Path;

/// Magic bytes of a Q-table file.
pub const MAGIC: &[u8; 8] = b"MAMSTMQT";
/// Format version of the Q-table file.
pub const VERSION: u32 = 1;

/// Q(s, a) with row maxima.
#[derive(Debug, Clone)]
pub struct QTable {
    n_states: usize,
    n_pairs: usize,
    n_pos: usize,
    q: Vec<f32>,
    block_max: Vec<f32>,
    row_max: Vec<f32>,
}

impl QTable {
    /// An all-zero table.
    pub fn zeros(n_states: usize, n_pairs: usize, n_pos: usize) -> Self {
        Self {
            n_states,
            n_pairs,
            n_pos,
            q: vec![0.0; n_states * n_pairs * n_pos],
            block_max: vec![0.0; n_states * n_pairs],
            row_max: vec![0.0; n_states],
        }
    }

    /// Touches every page so that the first updates do not pay the kernel's zero-fill faults
    /// (~40 k pages at paper size); benchmarks call it to measure the steady state.
    pub fn prefault(&mut self) {
        for chunk in self.q.chunks_mut(1024) {
            // A volatile write the optimiser cannot drop.
            unsafe { std::ptr::write_volatile(&mut chunk[0], 0.0) };
        }
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.n_states
    }

    /// Number of actions.
    pub fn n_actions(&self) -> usize {
        self.n_pairs * self.n_pos
    }

    #[inline(always)]
    fn offset(&self, s: usize, a: usize) -> usize {
        let (p, pos) = (a / self.n_pos, a % self.n_pos);
        (p * self.n_states + s) * self.n_pos + pos
    }

    /// Q(s, a).
    #[inline(always)]
    pub fn get(&self, s: usize, a: usize) -> f32 {
        self.q[self.offset(s, a)]
    }

    /// max_a Q(s, a), exact.
    #[inline(always)]
    pub fn row_max(&self, s: usize) -> f32 {
        self.row_max[s]
    }

    /// All row maxima, indexed by state.
    pub fn row_maxima(&self) -> &[f32] {
        &self.row_max
    }

    /// Sets Q(s, a), keeping block and row maxima exact.
    #[inline]
    pub fn set(&mut self, s: usize, a: usize, value: f32) {
        let i = self.offset(s, a);
        let old = std::mem::replace(&mut self.q[i], value);
        let bi = s * self.n_pairs + a / self.n_pos;
        let bm = self.block_max[bi];
        if value >= bm {
            self.block_max[bi] = value;
            if value > self.row_max[s] {
                self.row_max[s] = value;
            }
        } else if old == bm {
            let start = i - a % self.n_pos;
            let nb = self.q[start..start + self.n_pos].iter().copied().fold(f32::NEG_INFINITY, f32::max);
            self.block_max[bi] = nb;
            if bm == self.row_max[s] && nb < bm {
                let row = &self.block_max[s * self.n_pairs..(s + 1) * self.n_pairs];
                self.row_max[s] = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            }
        }
    }

    /// Every action of row s whose value equals the row maximum (for random tie-breaking).
    pub fn argmax_all(&self, s: usize, out: &mut Vec<usize>) {
        out.clear();
        let m = self.row_max[s];
        for p in 0..self.n_pairs {
            if self.block_max[s * self.n_pairs + p] != m {
                continue;
            }
            let start = (p * self.n_states + s) * self.n_pos;
            for (pos, &v) in self.q[start..start + self.n_pos].iter().enumerate() {
                if v == m {
                    out.push(p * self.n_pos + pos);
                }
            }
        }
    }

    /// Rebuilds block and row maxima from the values (after loading).
    fn rebuild_maxima(&mut self) {
        for s in 0..self.n_states {
            let mut rm = f32::NEG_INFINITY;
            for p in 0..self.n_pairs {
                let start = (p * self.n_states + s) * self.n_pos;
                let m = self.q[start..start + self.n_pos].iter().copied().fold(f32::NEG_INFINITY, f32::max);
                self.block_max[s * self.n_pairs + p] = m;
                rm = rm.max(m);
            }
            self.row_max[s] = rm;
        }
    }

    /// Writes the table atomically: header (magic, version, JSON description), then the values
    /// in state-major order `Q[s][a]` as little-endian f32, then an FNV-1a checksum.
    pub fn save(&self, path: &Path, header: &TableHeader) -> std::io::Result<()> {
        let mut buf = Vec::with_capacity(self.q.len() * 4 + 4096);
        let json = serde_json::to_vec(header).map_err(std::io::Error::other)?;
        buf.extend_from_slice(MAGIC);
        buf.extend_from_slice(&VERSION.to_le_bytes());
        buf.extend_from_slice(&(json.len() as u32).to_le_bytes());
        buf.extend_from_slice(&json);
        let data_start = buf.len();
        for s in 0..self.n_states {
            for p in 0..self.n_pairs {
                let start = (p * self.n_states + s) * self.n_pos;
                for v in &self.q[start..start + self.n_pos] {
                    buf.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        let sum = fnv1a(&buf[data_start..]);
        buf.extend_from_slice(&sum.to_le_bytes());
        crate::util::atomic_write(path, &buf)
    }

    /// Reads a table, refusing one whose header differs from `expect` (naming what differs).
    pub fn load(path: &Path, expect: &TableHeader) -> Result<Self, String> {
        let mut f = std::fs::File::open(path).map_err(|e| format!("{}: cannot open: {e}", path.display()))?;
        let mut bytes = Vec::new();
        f.read_to_end(&mut bytes).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
        let bad = |m: &str| format!("{}: not a valid Q-table file: {m}", path.display());
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(bad("wrong magic (expected MAMSTMQT)"));
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
        if version != VERSION {
            return Err(bad(&format!("format version {version}, this build reads {VERSION}")));
        }
        let hlen = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        let hend = 16usize.checked_add(hlen).filter(|&e| e <= bytes.len()).ok_or_else(|| bad("truncated header"))?;
        let header: TableHeader = serde_json::from_slice(&bytes[16..hend]).map_err(|e| bad(&format!("header: {e}")))?;
        if let Some(diff) = header.differs_from(expect) {
            return Err(format!("{}: made for another space: {diff}", path.display()));
        }
        let n = header.n_states * header.n_actions;
        let need = hend + n * 4 + 8;
        if bytes.len() != need {
            return Err(bad(&format!("size {} bytes, expected {need}", bytes.len())));
        }
        let data = &bytes[hend..hend + n * 4];
        let sum = u64::from_le_bytes(bytes[need - 8..].try_into().unwrap());
        if sum != fnv1a(data) {
            return Err(bad("checksum mismatch (damaged file)"));
        }
        let n_pos = expect.n_pos;
        let n_pairs = header.n_actions / n_pos;
        let mut t = Self::zeros(header.n_states, n_pairs, n_pos);
        for (k, c) in data.chunks_exact(4).enumerate() {
            let (s, a) = (k / header.n_actions, k % header.n_actions);
            let off = t.offset(s, a);
            t.q[off] = f32::from_le_bytes(c.try_into().unwrap());
        }
        t.rebuild_maxima();
        Ok(t)
    }

    /// Appends the table values in state-major order, for equality checks.
    pub fn to_state_major(&self) -> Vec<f32> {
        let mut v = Vec::with_capacity(self.q.len());
        for s in 0..self.n_states {
            for a in 0..self.n_actions() {
                v.push(self.get(s, a));
            }
        }
        v
    }

    /// Writes the state-major values to any writer (used by exports).
    pub fn write_values(&self, w: &mut impl Write) -> std::io::Result<()> {
        for v in self.to_state_major() {
            w.write_all(&v.to_le_bytes())?;
        }
        Ok(())
    }
}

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
                return Some(format!("dimension {name} is {a} in the file but {b} in input.json (min:step:count in integer units)"));
            }
        }
        if self.axes.len() != other.axes.len() || self.n_states != other.n_states || self.n_actions != other.n_actions {
            return Some(format!("|S| × |A| is {} × {} in the file but {} × {} now", self.n_states, self.n_actions, other.n_states, other.n_actions));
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute_max(t: &QTable, s: usize) -> f32 {
        (0..t.n_actions()).map(|a| t.get(s, a)).fold(f32::NEG_INFINITY, f32::max)
    }

    proptest! {
        #[test]
        fn maxima_stay_exact(ops in proptest::collection::vec((0usize..6, 0usize..12, -3i32..3), 1..300)) {
            let mut t = QTable::zeros(6, 3, 4);
            for (s, a, v) in ops {
                t.set(s, a, v as f32 * 0.5);
                for s in 0..6 {
                    prop_assert_eq!(t.row_max(s), brute_max(&t, s));
                }
            }
            let mut out = Vec::new();
            for s in 0..6 {
                t.argmax_all(s, &mut out);
                let m = brute_max(&t, s);
                let want: Vec<usize> = (0..12).filter(|&a| t.get(s, a) == m).collect();
                prop_assert_eq!(&out, &want);
            }
        }
    }
}
